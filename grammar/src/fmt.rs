//! The formatter: one canonical layout for every file.
//!
//! Laws (tested on every file of the repository, every UI test, and generated trees):
//! `format(format(x)) == format(x)`, `parse(format(x)) == parse(x)` ignoring spans, and every
//! comment of `x` is in `format(x)`.
//!
//! Layout: 4-space indentation; one space around `=` `+` `-` and between a number and its unit;
//! `, ` in lists; `//!` file docs first, then a blank line; a blank line around every block
//! declaration (`garment`, `routine`, `strategy`); other blank lines kept, at most one in a row; a
//! statement on one line unless it is longer than [`MAX_WIDTH`], is a `grasp` with two or more
//! clauses, or has a comment between its parts, in which case each clause gets its own line,
//! indented once more. Comments stay where they are when they end a line; a comment inside an
//! expression moves to its own line before the statement or declaration.

use crate::ast::*;
use crate::comments::{Comment, comments};
use crate::parser::{SyntaxError, parse};
use crate::span::{Node, Span};

/// Lines longer than this are broken at statement clauses.
pub const MAX_WIDTH: usize = 100;

const INDENT: &str = "    ";

/// Formats `text`, or says why it does not parse.
///
/// ```
/// let ugly = "pose  lift=(55cm,1 cm,40 cm)pointing down // the lift\n";
/// assert_eq!(drape_grammar::format(ugly).unwrap(), "pose lift = (55 cm, 1 cm, 40 cm) pointing down // the lift\n");
/// ```
pub fn format(text: &str) -> Result<String, SyntaxError> {
    let file = parse(text)?;
    Ok(format_file(&file, text))
}

/// Formats a parsed file; `text` is the source it was parsed from (for comments and blank lines).
pub fn format_file(file: &File, text: &str) -> String {
    let mut p = Printer { src: text, comments: comments(text), next: 0, out: String::new(), last_end: 0, fresh: true };
    for d in &file.docs {
        p.line(0, &format!("//!{}", d.node), d.span, Blank::Keep);
    }
    let mut prev: Option<&Item> = None;
    for item in &file.items {
        let blank = match prev {
            None if !file.docs.is_empty() => Blank::Force,
            None => Blank::Keep,
            Some(prev) if is_block(prev) || is_block(&item.node) || kind_changes(prev, &item.node) => Blank::Force,
            Some(_) => Blank::Keep,
        };
        match &item.node {
            Item::Use(u) => p.line(0, &use_text(u), item.span, blank),
            Item::Decl(d) => p.decl(d, blank),
        }
        prev = Some(&item.node);
    }
    p.rest();
    p.out
}

fn is_block(item: &Item) -> bool {
    matches!(
        item,
        Item::Decl(Decl {
            kind: Node { node: DeclKind::Garment { .. } | DeclKind::Routine { .. } | DeclKind::Strategy { .. }, .. },
            ..
        })
    )
}

/// `use` lines are kept apart from declarations by a blank line.
fn kind_changes(a: &Item, b: &Item) -> bool {
    matches!(a, Item::Use(_)) != matches!(b, Item::Use(_))
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Blank {
    /// A blank line before this line if the source has one (never at the start of a block).
    Keep,
    /// Always a blank line before (except at the very start of the file).
    Force,
    /// Never.
    Never,
}

struct Printer<'a> {
    src: &'a str,
    comments: Vec<Comment>,
    next: usize,
    out: String,
    /// End of the last emitted source element, for blank-line detection.
    last_end: usize,
    /// Nothing emitted since the start of the file or of a block.
    fresh: bool,
}

impl Printer<'_> {
    fn has_blank_between(&self, a: usize, b: usize) -> bool {
        let (a, b) = (a.min(self.src.len()), b.min(self.src.len()));
        a < b && self.src.get(a..b).is_some_and(|s| s.matches('\n').count() >= 2)
    }

    fn blank(&mut self, before: usize, mode: Blank) {
        let want = match mode {
            Blank::Never => false,
            Blank::Force => true,
            Blank::Keep => self.has_blank_between(self.last_end, before),
        };
        if want && !self.fresh && !self.out.is_empty() && !self.out.ends_with("\n\n") {
            self.out.push('\n');
        }
    }

    fn push_line(&mut self, indent: usize, text: &str) {
        for _ in 0..indent {
            self.out.push_str(INDENT);
        }
        self.out.push_str(text);
    }

    /// Own-line comments that start before `upto`, at `indent`.
    fn leading(&mut self, upto: usize, indent: usize, mode: Blank) {
        while let Some(c) = self.comments.get(self.next) {
            if c.span.start >= upto {
                break;
            }
            let c = c.clone();
            self.next += 1;
            self.blank(c.span.start, if mode == Blank::Never { Blank::Never } else { Blank::Keep });
            self.push_line(indent, &c.text);
            self.out.push('\n');
            self.last_end = c.span.end;
            self.fresh = false;
        }
    }

    /// One output line standing for the source `span`.
    fn line(&mut self, indent: usize, text: &str, span: Span, mode: Blank) {
        // A forced blank line goes before the leading comments, which belong to this line.
        let forced = mode == Blank::Force;
        if forced {
            self.blank(span.start, Blank::Force);
        }
        let before = self.next;
        self.leading(span.end, indent, if forced { Blank::Keep } else { mode });
        let had_leading = self.next > before;
        if !forced {
            self.blank(span.start, mode);
        } else if had_leading {
            self.blank(span.start, Blank::Keep);
        }
        self.push_line(indent, text);
        self.fresh = false;
        self.last_end = span.end;
        self.trailing(span.end);
        self.out.push('\n');
    }

    /// A comment after `end` on the same line, with only spaces between.
    fn trailing(&mut self, end: usize) {
        if let Some(c) = self.comments.get(self.next) {
            let between = self.src.get(end.min(c.span.start)..c.span.start).unwrap_or("\n");
            if c.span.start >= end && between.chars().all(|ch| matches!(ch, ' ' | '\t' | ',')) {
                self.out.push(' ');
                self.out.push_str(&c.text);
                self.last_end = c.span.end;
                self.next += 1;
            }
        }
    }

    /// Comments left at the end of the file.
    fn rest(&mut self) {
        self.leading(usize::MAX, 0, Blank::Keep);
    }

    fn decl(&mut self, d: &Decl, blank: Blank) {
        let mut first = true;
        let mode = |first: &mut bool| {
            let m = if *first { blank } else { Blank::Never };
            *first = false;
            m
        };
        for doc in &d.docs {
            let m = mode(&mut first);
            self.line(0, &format!("///{}", doc.node), doc.span, m);
        }
        let kind = &d.kind;
        let m = mode(&mut first);
        match &kind.node {
            DeclKind::Pose { name, value } => {
                self.line(0, &format!("pose {} = {}", name.node, pose_expr(value)), kind.span, m)
            }
            DeclKind::Const { name, value } => {
                self.line(0, &format!("const {} = {}", name.node, const_expr(value)), kind.span, m)
            }
            DeclKind::Tune { name, body } => {
                self.line(0, &format!("tune {} = {}", name.node, tune_body(body)), kind.span, m)
            }
            DeclKind::Home { arm, value } => {
                self.line(0, &format!("home {} = {}", arm.node.as_str(), pose_expr(value)), kind.span, m)
            }
            DeclKind::Garment { shape, fields } => {
                let open = find_open_brace(self.src, shape.span.end);
                self.line(0, &format!("garment {} {{", shape.node), Span::new(kind.span.start, open + 1), m);
                self.fresh = true;
                for f in fields {
                    self.line(1, &format!("{} {}", f.name.node, scalar(&f.value)), f.span, Blank::Keep);
                }
                self.close(kind.span.end.saturating_sub(1), 0);
            }
            DeclKind::Routine { name, body } => {
                self.line(0, &format!("routine {} {{", name.node), Span::new(kind.span.start, body.span.start + 1), m);
                self.block(body, 1);
            }
            DeclKind::Strategy { id, body } => {
                let header = format!("strategy {}/{} {{", id.shape.node, id.configuration.node);
                self.line(0, &header, Span::new(kind.span.start, body.span.start + 1), m);
                self.block(body, 1);
            }
        }
    }

    fn block(&mut self, body: &Node<Block>, indent: usize) {
        self.fresh = true;
        for s in &body.stmts {
            self.stmt(s, indent);
        }
        self.close(body.span.end.saturating_sub(1), indent - 1);
    }

    /// The closing brace at `at`, after the comments left inside the block.
    fn close(&mut self, at: usize, indent: usize) {
        self.leading(at, indent + 1, Blank::Keep);
        self.push_line(indent, "}");
        self.fresh = false;
        self.last_end = at + 1;
        self.trailing(at + 1);
        self.out.push('\n');
    }

    fn stmt(&mut self, s: &Node<Stmt>, indent: usize) {
        let parts = stmt_parts(&s.node, s.span);
        let one_line = parts.iter().map(|(t, _)| t.as_str()).collect::<Vec<_>>().join(" ");
        let clause_count = parts.len() - 1;
        let too_long = one_line.len() + indent * INDENT.len() > MAX_WIDTH;
        let grasp_clauses = matches!(s.node, Stmt::Grasp { .. }) && clause_count >= 2;
        let split = clause_count > 0 && (too_long || grasp_clauses || self.comment_between_parts(&parts));
        if !split {
            self.line(indent, &one_line, s.span, Blank::Keep);
            return;
        }
        for (i, (text, span)) in parts.iter().enumerate() {
            if i == 0 {
                self.line(indent, text, *span, Blank::Keep);
            } else {
                self.line(indent + 1, text, *span, Blank::Never);
            }
        }
    }

    /// Whether an unemitted comment lies between two parts of a statement (not inside one).
    fn comment_between_parts(&self, parts: &[(String, Span)]) -> bool {
        let (Some(first), Some(last)) = (parts.first(), parts.last()) else { return false };
        self.comments[self.next..].iter().take_while(|c| c.span.start < last.1.end).any(|c| {
            c.span.start >= first.1.start
                && !parts.iter().any(|(_, sp)| sp.start <= c.span.start && c.span.start < sp.end)
        })
    }
}

/// The `{` after `from`, skipping whitespace and comments (a comment may contain `{`).
fn find_open_brace(src: &str, from: usize) -> usize {
    let mut i = from.min(src.len());
    let bytes = src.as_bytes();
    while i < bytes.len() {
        match bytes[i] {
            b'{' => return i,
            b'/' if bytes.get(i + 1) == Some(&b'/') => {
                while i < bytes.len() && bytes[i] != b'\n' {
                    i += 1;
                }
            }
            _ => i += 1,
        }
    }
    from
}

/// A statement as its head and clauses, each with the source span it stands for.
fn stmt_parts(s: &Stmt, span: Span) -> Vec<(String, Span)> {
    match s {
        Stmt::Start { holder, at, other } => {
            let head = format!("start {} holds at {}", holder.node.as_str(), pose_expr(at));
            match other {
                None => vec![(head, span)],
                Some(o) => vec![
                    (format!("{head},"), Span::new(span.start, at.span.end)),
                    (format!("{} at {}", o.arm.node.as_str(), pose_expr(&o.at)), o.span),
                ],
            }
        }
        Stmt::Grasp { arm, at, clauses } => {
            let mut parts =
                vec![(format!("grasp {} at {}", arm.node.as_str(), pose_expr(at)), Span::new(span.start, at.span.end))];
            parts.extend(clauses.iter().map(|c| (grasp_clause(&c.node), c.span)));
            parts
        }
        Stmt::Release { arms } => vec![(format!("release {}", arms.node.as_str()), span)],
        Stmt::Stretch { amount, along, speed } => {
            let amount_text = match &amount.node {
                StretchAmount::To(v) => format!("to {}", scalar(v)),
                StretchAmount::ToSpan(p) => format!("to {}% of span", p.node),
                StretchAmount::By(v) => format!("by {}", scalar(v)),
            };
            let head =
                (format!("stretch {amount_text} along {}", direction(along)), Span::new(span.start, along.span.end));
            match speed {
                None => vec![(head.0, span)],
                Some(sp) => vec![head, (format!("at {}", scalar(sp)), Span::new(along.span.end, sp.span.end))],
            }
        }
        Stmt::Slide { over, onto, clauses } => {
            let mut head = "slide".to_string();
            if let Some(o) = over {
                head.push_str(" over ");
                head.push_str(&table_ref(&o.node));
            }
            head.push_str(" onto ");
            head.push_str(&position(onto));
            let mut parts = vec![(head, Span::new(span.start, onto.span.end))];
            parts.extend(clauses.iter().map(|c| {
                let t = match &c.node {
                    SlideClause::Advance(v) => format!("advance {}", scalar(v)),
                    SlideClause::Speed(v) => format!("at {}", scalar(v)),
                    SlideClause::Orientation(o) => orientation(&o.node),
                };
                (t, c.span)
            }));
            if parts.len() == 1 {
                parts[0].1 = span;
            }
            parts
        }
        Stmt::Move { targets, speed } => {
            let mut parts: Vec<(String, Span)> = Vec::new();
            let n = targets.len();
            for (i, t) in targets.iter().enumerate() {
                let mut text = if i == 0 { format!("move {}", move_target(&t.node)) } else { move_target(&t.node) };
                if i + 1 < n {
                    text.push(',');
                }
                let sp = if i == 0 { Span::new(span.start, t.span.end) } else { t.span };
                parts.push((text, sp));
            }
            if let Some(sp) = speed {
                let from = targets.last().map_or(span.start, |t| t.span.end);
                parts.push((format!("at {}", scalar(sp)), Span::new(from, sp.span.end)));
            }
            if parts.len() == 1 {
                parts[0].1 = span;
            }
            parts
        }
        Stmt::Wait { duration } => vec![(format!("wait {}", scalar(duration)), span)],
        Stmt::Do { routine } => vec![(format!("do {}", routine.node), span)],
    }
}

fn use_text(u: &Use) -> String {
    let path: Vec<&str> = u.path.iter().map(|p| p.node.as_str()).collect();
    let mut s = format!("use {}", path.join("::"));
    if !u.names.is_empty() {
        let names: Vec<&str> = u.names.iter().map(|n| n.node.as_str()).collect();
        s.push_str(&format!("::{{{}}}", names.join(", ")));
    }
    s
}

fn grasp_clause(c: &GraspClause) -> String {
    match c {
        GraspClause::Approach { from, distance } => {
            format!("approach from {} by {}", direction(from), scalar(distance))
        }
        GraspClause::Retreat { direction: d, distance } => format!("retreat {} by {}", direction(d), scalar(distance)),
        GraspClause::FineTune(body) => format!("fine_tune {}", tune_body(body)),
    }
}

fn move_target(t: &MoveTarget) -> String {
    match &t.motion {
        Motion::To { target, via } => {
            let mut s = format!("{} to {}", t.arms.node.as_str(), pose_expr(target));
            if !via.is_empty() {
                let v: Vec<String> = via.iter().map(|p| pose_expr(p)).collect();
                s.push_str(" via ");
                s.push_str(&v.join(", "));
            }
            s
        }
        Motion::By(v) => format!("{} by {}", t.arms.node.as_str(), vector_expr(v)),
    }
}

fn tune_body(b: &TuneBody) -> String {
    let mut parts: Vec<String> = b.base.iter().map(|n| n.node.clone()).collect();
    for c in &b.clauses {
        parts.push(match &c.node {
            TuneClause::Pick(p) => match &p.node.direction {
                Some(d) => format!("pick {} {}", p.node.feature.node, direction(&d.node)),
                None => format!("pick {}", p.node.feature.node),
            },
            TuneClause::Search(m) => format!("search {}", max_value(&m.node)),
            TuneClause::Max(m) => format!("max {}", max_value(&m.node)),
            TuneClause::Offset(v) => format!("offset {}", vector_expr(v)),
        });
    }
    parts.join(" ")
}

fn max_value(m: &MaxValue) -> String {
    match m {
        MaxValue::Scalar(s) => scalar_node(s),
        MaxValue::Tuple(t) => tuple(t),
    }
}

/// A pose expression in canonical form.
pub fn pose_expr(p: &PoseExpr) -> String {
    let mut s = position(&p.position);
    if let Some(o) = &p.orientation {
        s.push(' ');
        s.push_str(&orientation(o));
    }
    s
}

fn position(p: &Position) -> String {
    let mut s = match &p.base.node {
        PosBase::Literal { tuple: t, frame } => {
            let mut s = tuple(t);
            if let Some(f) = frame {
                s.push_str(match f.node {
                    FrameName::Base => " in base",
                    FrameName::Table => " in table",
                });
            }
            s
        }
        PosBase::Gripper(a) => a.as_str().to_string(),
        PosBase::Table(t) => table_ref(t),
        PosBase::Home => "home".to_string(),
        PosBase::Named(n) => n.node.clone(),
    };
    for o in &p.offsets {
        s.push_str(if o.negative { " - " } else { " + " });
        s.push_str(&vector_expr(&o.vector));
    }
    s
}

fn table_ref(t: &TableRef) -> String {
    match &t.member {
        Some(m) => format!("table.{}", m.node),
        None => "table".to_string(),
    }
}

fn vector_expr(v: &VectorExpr) -> String {
    match v {
        VectorExpr::Tuple(t) => tuple(t),
        VectorExpr::Name { negated, name } => format!("{}{}", if *negated { "-" } else { "" }, name.node),
    }
}

fn orientation(o: &Orientation) -> String {
    match o {
        Orientation::Pointing { direction: d, yaw } => match yaw {
            Some(y) => format!("pointing {} yaw {}", direction(d), scalar(y)),
            None => format!("pointing {}", direction(d)),
        },
        Orientation::Rpy(t) => format!("rpy {}", tuple(t)),
        Orientation::Quat(t) => format!("quat {}", tuple(t)),
        Orientation::Named(n) => format!("oriented {}", n.node),
    }
}

fn direction(d: &Direction) -> String {
    match d {
        Direction::Axis { negative, explicit_plus, axis } => {
            let sign = if *negative {
                "-"
            } else if *explicit_plus {
                "+"
            } else {
                ""
            };
            let a = match axis {
                AxisName::X => "x",
                AxisName::Y => "y",
                AxisName::Z => "z",
            };
            format!("{sign}{a}")
        }
        Direction::Word(w) => w.as_str().to_string(),
        Direction::Tuple(t) => tuple(t),
        Direction::Named(n) => n.node.clone(),
    }
}

fn const_expr(c: &ConstExpr) -> String {
    match c {
        ConstExpr::Scalar(s) => scalar_node(s),
        ConstExpr::Tuple(t) => tuple(t),
        ConstExpr::Direction(d) => direction(d),
        ConstExpr::Orientation(o) => orientation(o),
    }
}

fn tuple(t: &Tuple) -> String {
    let items: Vec<String> = t.items.iter().map(scalar).collect();
    format!("({})", items.join(", "))
}

fn scalar(s: &Node<Scalar>) -> String {
    scalar_node(&s.node)
}

fn scalar_node(s: &Scalar) -> String {
    match s {
        Scalar::Quantity(q) => match &q.unit {
            Some(u) => format!("{} {}", q.number.node, u.node),
            None => q.number.node.clone(),
        },
        Scalar::Name { negated, name } => format!("{}{}", if *negated { "-" } else { "" }, name.node),
    }
}
