//! Text to [`ast::File`], and pest's errors to human phrases.

use pest::Parser as _;
use pest::iterators::Pair;

use crate::ast::*;
use crate::diagnostics::{Code, Diagnostic, FileId};
use crate::span::{Node, Span};

#[derive(pest_derive::Parser)]
#[grammar = "drape.pest"]
struct DrapeParser;

/// A file that does not parse: where, what was expected, what to change.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SyntaxError {
    /// Where the parser stopped (empty at the end of the file).
    pub span: Span,
    /// "expected `at`, found `lift`".
    pub message: String,
    /// The label at the span ("expected `at`").
    pub label: String,
    /// What to change, when the parser can tell.
    pub help: Option<String>,
}

impl SyntaxError {
    /// The `E0101` diagnostic for this error in `file`.
    pub fn to_diagnostic(&self, file: FileId) -> Diagnostic {
        let mut d = Diagnostic::new(Code::SyntaxError, &self.message).with_primary(file, self.span, &self.label);
        if let Some(h) = &self.help {
            d = d.with_help(h);
        }
        d
    }
}

impl std::fmt::Display for SyntaxError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} (at byte {})", self.message, self.span.start)
    }
}

impl std::error::Error for SyntaxError {}

/// Parses a whole file.
///
/// ```
/// let file = drape_grammar::parse("const reach = 8 cm\n").unwrap();
/// assert_eq!(file.items.len(), 1);
/// let err = drape_grammar::parse("const reach 8 cm").unwrap_err();
/// assert_eq!(err.message, "expected `=`, found `8`");
/// ```
pub fn parse(text: &str) -> Result<File, SyntaxError> {
    // Collects the tokens expected at the furthest position, for the error messages below.
    pest::set_error_detail(true);
    let mut pairs = DrapeParser::parse(Rule::file, text).map_err(|e| convert_error(e, text))?;
    let file = pairs.next().ok_or_else(|| internal(Span::point(0)))?;
    build_file(file)
}

// ------------------------------------------------------------------------------------------ errors

/// What each rule means to a person, for "expected ..." messages. `None`: not worth mentioning.
fn rule_phrase(rule: Rule) -> Option<&'static str> {
    use Rule as R;
    Some(match rule {
        R::decl => "a declaration (`pose`, `const`, `tune`, `garment`, `home`, `routine`, `strategy`)",
        R::use_decl => "`use`",
        R::stmt => "a statement (`start`, `grasp`, `release`, `stretch`, `slide`, `move`, `wait`, `do`)",
        R::pose_expr | R::position | R::literal_pos => {
            "a position such as `(55 cm, 1 cm, 40 cm)`, `table.near_edge`, `left + (0, 0, 10 cm)` or a pose name"
        }
        R::pos_offset | R::offset_op => "an offset `+ (dx, dy, dz)`",
        R::vector_expr => "a vector such as `(0, 0, 10 cm)` or a const name",
        R::orientation => "an orientation (`pointing down`, `rpy (r, p, y)`, `quat (x, y, z, w)`, `oriented NAME`)",
        R::pointing => "`pointing DIRECTION`",
        R::direction | R::axis | R::dir_word => "a direction such as `down`, `-x` or `(0, 0, -1)`",
        R::const_expr => "a value such as `8 cm`, `(0, 0, 1 cm)`, `-x` or `pointing down`",
        R::tune_body => "a tune name or `search RADIUS`",
        R::search => "`search RADIUS`",
        R::pick => "`pick lowest`, `pick corner`, `pick learned_corner`, `pick extreme DIRECTION` or `pick nearest`",
        R::feature_name => "a feature (`nearest`, `lowest`, `extreme`)",
        R::max_clause => "`max LENGTH`",
        R::offset => "`offset VECTOR`",
        R::approach => "`approach from DIRECTION by LENGTH`",
        R::retreat => "`retreat DIRECTION by LENGTH`",
        R::fine_tune => "`fine_tune ...`",
        R::length => "a length such as `8 cm`",
        R::angle => "an angle such as `90 deg`",
        R::duration => "a duration such as `2 s`",
        R::speed_value => "a speed such as `10 cm/s`",
        R::field_value => "a value such as `95 cm`",
        R::speed => "`at SPEED`",
        R::advance => "`advance LENGTH`",
        R::slide_over => "`over table.EDGE`",
        R::table_ref => "a table edge such as `table.near_edge`",
        R::stretch_to | R::stretch_by => "`to SEPARATION`, `to P% of span` or `by DISTANCE`",
        R::span_fraction => "`P% of span`",
        R::percent => "a percentage such as `80%`",
        R::via => "`via POSE, ...`",
        R::move_target | R::move_to | R::move_by => "`ARM to POSE` or `ARM by VECTOR`",
        R::tuple => "a tuple such as `(55 cm, 1 cm, 40 cm)`",
        R::component | R::quantity | R::number | R::neg_name => {
            "a number with its unit such as `8 cm`, or a const name"
        }
        R::unit => "a unit",
        R::ident | R::name_ref => "a name",
        R::module_path => "a module path such as `common`",
        R::use_list => "`::{name, ...}`",
        R::strategy_id => "a strategy id such as `towel/3`",
        R::shape_name => "a garment shape (jeans, shirt, sweater, towel, tshirt)",
        R::config_number => "a configuration number from 1 to 10",
        R::block => "`{`",
        R::garment_field => "a garment field such as `max_stretch 95 cm`",
        R::arm => "an arm (`left` or `right`)",
        R::arm_or_both => "`left`, `right` or `both`",
        R::frame => "a frame (`base` or `table`)",
        R::start_other => "`ARM at POSE`",
        R::outer_doc | R::inner_doc | R::doc_text => "a doc comment",
        R::EOI => "end of file",
        _ => return keyword_of(rule).map(|k| k.1),
    })
}

/// The keyword rules and their text as a phrase.
fn keyword_of(rule: Rule) -> Option<(&'static str, &'static str)> {
    use Rule as R;
    Some(match rule {
        R::k_use => ("use", "`use`"),
        R::k_pose => ("pose", "`pose`"),
        R::k_const => ("const", "`const`"),
        R::k_tune => ("tune", "`tune`"),
        R::k_garment => ("garment", "`garment`"),
        R::k_home => ("home", "`home`"),
        R::k_routine => ("routine", "`routine`"),
        R::k_strategy => ("strategy", "`strategy`"),
        R::k_start => ("start", "`start`"),
        R::k_holds => ("holds", "`holds`"),
        R::k_at => ("at", "`at`"),
        R::k_in => ("in", "`in`"),
        R::k_base => ("base", "`base`"),
        R::k_table => ("table", "`table`"),
        R::k_pointing => ("pointing", "`pointing`"),
        R::k_yaw => ("yaw", "`yaw`"),
        R::k_rpy => ("rpy", "`rpy`"),
        R::k_quat => ("quat", "`quat`"),
        R::k_oriented => ("oriented", "`oriented`"),
        R::k_grasp => ("grasp", "`grasp`"),
        R::k_approach => ("approach", "`approach`"),
        R::k_from => ("from", "`from`"),
        R::k_by => ("by", "`by`"),
        R::k_retreat => ("retreat", "`retreat`"),
        R::k_fine_tune => ("fine_tune", "`fine_tune`"),
        R::k_search => ("search", "`search`"),
        R::k_pick => ("pick", "`pick`"),
        R::k_span => ("span", "`span`"),
        R::k_of => ("of", "`of`"),
        R::k_max => ("max", "`max`"),
        R::k_offset => ("offset", "`offset`"),
        R::k_release => ("release", "`release`"),
        R::k_both => ("both", "`both`"),
        R::k_left => ("left", "`left`"),
        R::k_right => ("right", "`right`"),
        R::k_stretch => ("stretch", "`stretch`"),
        R::k_to => ("to", "`to`"),
        R::k_along => ("along", "`along`"),
        R::k_slide => ("slide", "`slide`"),
        R::k_over => ("over", "`over`"),
        R::k_onto => ("onto", "`onto`"),
        R::k_advance => ("advance", "`advance`"),
        R::k_move => ("move", "`move`"),
        R::k_via => ("via", "`via`"),
        R::k_wait => ("wait", "`wait`"),
        R::k_do => ("do", "`do`"),
        _ => return None,
    })
}

fn is_keyword_rule(rule: Rule) -> bool {
    keyword_of(rule).is_some()
}

/// The token at `pos` as a person would name it.
fn found_at(text: &str, pos: usize) -> (String, Span) {
    let rest = text.get(pos..).unwrap_or("");
    let Some(first) = rest.chars().next() else {
        return ("end of file".to_string(), Span::point(text.len()));
    };
    let len = if rest.starts_with("///") || rest.starts_with("//!") {
        3
    } else if first.is_ascii_alphanumeric()
        || first == '_'
        || first == '.' && rest[1..].starts_with(|c: char| c.is_ascii_digit())
    {
        rest.find(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == '.')).unwrap_or(rest.len())
    } else if rest.starts_with("::") {
        2
    } else {
        first.len_utf8()
    };
    let token = &rest[..len];
    let shown = match first {
        '\n' | '\r' => "end of line".to_string(),
        c if c.is_whitespace() => "whitespace".to_string(),
        _ => format!("`{token}`"),
    };
    (shown, Span::new(pos, pos + len))
}

fn join_alternatives(mut items: Vec<String>) -> String {
    items.dedup();
    match items.len() {
        0 => "something else".to_string(),
        1 => items.remove(0),
        _ => {
            let last = items.pop().unwrap_or_default();
            format!("{} or {}", items.join(", "), last)
        }
    }
}

fn convert_error(e: pest::error::Error<Rule>, text: &str) -> SyntaxError {
    // pest's classic report names the rules expected at the furthest position a *rule* failed;
    // its parse attempts also know the literal tokens (`=`, `}`) expected further on. Use the
    // tokens when they are further, except inside a comment (lookaheads of the doc-comment rule).
    let (classic_pos, classic_rules) = {
        let pos = match e.location {
            pest::error::InputLocation::Pos(p) => p,
            pest::error::InputLocation::Span((s, _)) => s,
        };
        let rules = match &e.variant {
            pest::error::ErrorVariant::ParsingError { positives, .. } => positives.clone(),
            pest::error::ErrorVariant::CustomError { .. } => Vec::new(),
        };
        (pos, rules)
    };
    let (attempt_pos, tokens) = match e.parse_attempts() {
        Some(a) => {
            let tokens: Vec<String> = a
                .expected_tokens()
                .iter()
                .map(|t| t.to_string())
                .filter(|t| is_punctuation_token(t))
                .map(|t| format!("`{t}`"))
                .collect();
            (a.max_position, tokens)
        }
        None => (0, Vec::new()),
    };
    let mut expected: Vec<String> = Vec::new();
    let mut push = |s: String| {
        if !expected.contains(&s) {
            expected.push(s);
        }
    };
    let pos = if attempt_pos > classic_pos && !tokens.is_empty() && !in_comment(text, attempt_pos) {
        tokens.into_iter().for_each(&mut push);
        attempt_pos
    } else {
        let rules = classic_rules.iter().filter(|r| **r != Rule::file);
        rules.filter_map(|r| rule_phrase(*r)).map(str::to_string).for_each(&mut push);
        if attempt_pos == classic_pos {
            // Only closers add information to the rules' phrases.
            tokens.into_iter().filter(|t| matches!(t.as_str(), "`}`" | "`)`" | "`,`" | "`=`")).for_each(&mut push);
        }
        classic_pos
    };
    let pos = pos.min(text.len());
    // A statement or a declaration subsumes its keywords (and a declaration its doc comment).
    const STMT_KEYWORDS: &[&str] =
        &["`start`", "`grasp`", "`release`", "`stretch`", "`slide`", "`move`", "`wait`", "`do`"];
    const DECL_KEYWORDS: &[&str] = &["`pose`", "`const`", "`tune`", "`garment`", "`home`", "`routine`", "`strategy`"];
    for (phrase, keywords) in [(Rule::stmt, STMT_KEYWORDS), (Rule::decl, DECL_KEYWORDS)] {
        let phrase = rule_phrase(phrase).unwrap_or_default();
        let mentioned = expected.iter().filter(|e| keywords.contains(&e.as_str())).count();
        if mentioned >= 3 || expected.iter().any(|e| e == phrase) {
            let at = expected.iter().position(|e| keywords.contains(&e.as_str()) || e == phrase).unwrap_or(0);
            expected.retain(|e| !keywords.contains(&e.as_str()) && e != phrase && e != "a doc comment");
            expected.insert(at.min(expected.len()), phrase.to_string());
        }
    }
    order_expected(&mut expected);
    let (found, mut span) = found_at(text, pos);
    if found == "end of file" {
        // An empty span at the very end cannot be drawn: point at the last character instead.
        let end = text.trim_end().len();
        let last = text[..end].chars().next_back().map_or(0, char::len_utf8);
        span = Span::new(end - last, end);
    }
    let wanted = join_alternatives(expected);
    let mut help = None;
    let line_start = text[..floor_boundary(text, pos)].rfind('\n').map_or(0, |i| i + 1);
    let line = text.get(line_start..).unwrap_or("").lines().next().unwrap_or("").trim_start();
    let prev_line = text[..line_start.saturating_sub(1)].lines().next_back().unwrap_or("").trim_start();
    let is_doc = |l: &str| (l.starts_with("///") && !l.starts_with("////")) || l.starts_with("//!");
    let (span, message, label) = if is_doc(line) {
        let at = line_start + (text[line_start..].len() - text[line_start..].trim_start().len());
        let end = text[at..].find('\n').map_or(text.len(), |i| at + i);
        let what = if line.starts_with("//!") { "file doc comment (`//!`)" } else { "doc comment (`///`)" };
        help = Some(if line.starts_with("//!") {
            "file docs (`//!`) go at the very top of the file; use `//` for a plain comment".to_string()
        } else {
            "a doc comment documents the declaration right after it (`pose`, `const`, `tune`, `garment`, `home`, \
             `routine`, `strategy`); use `//` for a plain comment"
                .to_string()
        });
        (Span::new(at, end.max(at)), format!("this {what} documents nothing"), "not before a declaration".to_string())
    } else {
        let found_word = found.trim_matches('`');
        if expected_name(&wanted) && KEYWORDS.contains(&found_word) {
            help = Some(format!("`{found_word}` is a reserved word of the language; choose another name"));
        } else if is_doc(prev_line) && wanted.contains("a declaration") {
            help = Some("a doc comment (`///`) must be followed by a declaration; use `//` for a plain comment".into());
        } else if found == "end of file" && wanted.contains("`}`") {
            help = Some("a block is not closed: add the missing `}`".to_string());
        }
        // The message has the whole list; a long one would only be repeated beside the code.
        let label = if wanted.len() <= 60 {
            format!("expected {wanted}")
        } else if found == "end of file" {
            "the file ends here".to_string()
        } else {
            format!("unexpected {found}")
        };
        (span, format!("expected {wanted}, found {found}"), label)
    };
    SyntaxError { span, message, label, help }
}

fn floor_boundary(s: &str, mut i: usize) -> usize {
    i = i.min(s.len());
    while i > 0 && !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

/// Whether `pos` is inside a `//` comment of its line.
fn in_comment(text: &str, pos: usize) -> bool {
    let pos = floor_boundary(text, pos);
    let line_start = text[..pos].rfind('\n').map_or(0, |i| i + 1);
    text[line_start..pos].contains("//")
}

/// Literal tokens worth showing: punctuation, not whitespace, comment starts or character classes.
fn is_punctuation_token(t: &str) -> bool {
    !t.trim().is_empty()
        && !t.chars().any(|c| c.is_ascii_alphanumeric() || c == '_' || c == '\u{FEFF}')
        && !t.starts_with("//")
        && t != "BUILTIN_RULE"
}

fn expected_name(wanted: &str) -> bool {
    wanted == "a name" || wanted.starts_with("a name,") || wanted.contains("or a const name")
}

/// Every reserved word (the `keyword` rule of the grammar).
pub const KEYWORDS: &[&str] = &[
    "use",
    "pose",
    "const",
    "tune",
    "garment",
    "home",
    "routine",
    "strategy",
    "start",
    "holds",
    "at",
    "in",
    "base",
    "table",
    "pointing",
    "yaw",
    "rpy",
    "quat",
    "oriented",
    "grasp",
    "approach",
    "from",
    "by",
    "retreat",
    "fine_tune",
    "search",
    "pick",
    "span",
    "of",
    "max",
    "offset",
    "release",
    "both",
    "left",
    "right",
    "stretch",
    "to",
    "along",
    "slide",
    "over",
    "onto",
    "advance",
    "move",
    "via",
    "wait",
    "do",
    "x",
    "y",
    "z",
    "up",
    "down",
    "forward",
    "back",
    "above",
    "below",
];

/// Puts phrases before punctuation and end of file, keeping a stable order.
fn order_expected(items: &mut [String]) {
    items.sort_by_key(|s| {
        if s == "end of file" {
            3
        } else if s.starts_with('`') && !s.contains(' ') {
            if s.chars().nth(1).is_some_and(|c| c.is_ascii_alphabetic()) { 1 } else { 2 }
        } else {
            0
        }
    });
}

fn internal(span: Span) -> SyntaxError {
    SyntaxError {
        span,
        message: "the parser's tree does not match its grammar (a bug in drape)".to_string(),
        label: "here".to_string(),
        help: Some("please report this file to the drape maintainers".to_string()),
    }
}

// ------------------------------------------------------------------------------------------ building

type Res<T> = Result<T, SyntaxError>;

/// The pair's span without trailing whitespace and comments: pest includes the trivia skipped
/// before an optional or repeated part that then did not match.
fn span_of(p: &Pair<Rule>) -> Span {
    let s = p.as_span();
    if matches!(p.as_rule(), Rule::inner_doc | Rule::outer_doc | Rule::doc_text) {
        return Span::new(s.start(), s.end());
    }
    Span::new(s.start(), s.start() + trim_trivia_end(p.as_str()).len())
}

/// `text` without trailing whitespace and `//` comments (the language has no string literals, so
/// the first `//` of a line starts a comment).
fn trim_trivia_end(mut text: &str) -> &str {
    loop {
        let trimmed = text.trim_end_matches([' ', '\t', '\r', '\n', '\u{FEFF}']);
        let line_start = trimmed.rfind('\n').map_or(0, |i| i + 1);
        match trimmed[line_start..].find("//") {
            Some(i) => text = &trimmed[..line_start + i],
            None => return trimmed,
        }
    }
}

/// The inner pairs of `p`, without keyword tokens.
struct Inner<'i> {
    span: Span,
    it: pest::iterators::Pairs<'i, Rule>,
}

impl<'i> Inner<'i> {
    fn of(p: Pair<'i, Rule>) -> Inner<'i> {
        Inner { span: span_of(&p), it: p.into_inner() }
    }

    fn next(&mut self) -> Option<Pair<'i, Rule>> {
        self.it.by_ref().find(|p| !is_keyword_rule(p.as_rule()))
    }

    fn expect(&mut self) -> Res<Pair<'i, Rule>> {
        self.next().ok_or_else(|| internal(self.span))
    }
}

fn text_node(p: &Pair<Rule>) -> Node<String> {
    Node::new(p.as_str().to_string(), span_of(p))
}

fn doc_node(p: Pair<Rule>) -> Node<String> {
    let span = span_of(&p);
    let text = p.into_inner().find(|q| q.as_rule() == Rule::doc_text).map(|q| q.as_str()).unwrap_or("");
    Node::new(
        text.trim_end().to_string(),
        Span::new(span.start, span.start + span.len().min(3 + text.trim_end().len())),
    )
}

fn build_file(p: Pair<Rule>) -> Res<File> {
    let mut docs = Vec::new();
    let mut items = Vec::new();
    for q in p.into_inner() {
        match q.as_rule() {
            Rule::inner_doc => docs.push(doc_node(q)),
            Rule::use_decl => {
                let span = span_of(&q);
                items.push(Node::new(Item::Use(build_use(q)?), span));
            }
            Rule::decl => {
                let span = span_of(&q);
                items.push(Node::new(Item::Decl(build_decl(q)?), span));
            }
            Rule::EOI => {}
            _ => return Err(internal(span_of(&q))),
        }
    }
    Ok(File { docs, items })
}

fn build_use(p: Pair<Rule>) -> Res<Use> {
    let mut inner = Inner::of(p);
    let path_pair = inner.expect()?;
    let path: Vec<Ident> =
        path_pair.into_inner().filter(|q| q.as_rule() == Rule::ident).map(|q| text_node(&q)).collect();
    let names = match inner.next() {
        Some(list) => list.into_inner().filter(|q| q.as_rule() == Rule::ident).map(|q| text_node(&q)).collect(),
        None => Vec::new(),
    };
    Ok(Use { path, names })
}

fn build_decl(p: Pair<Rule>) -> Res<Decl> {
    let mut docs = Vec::new();
    let mut kind = None;
    for q in p.into_inner() {
        match q.as_rule() {
            Rule::outer_doc => docs.push(doc_node(q)),
            _ => {
                let span = span_of(&q);
                kind = Some(Node::new(build_decl_kind(q)?, span));
            }
        }
    }
    let kind = kind.ok_or_else(|| internal(Span::point(0)))?;
    Ok(Decl { docs, kind })
}

fn build_decl_kind(p: Pair<Rule>) -> Res<DeclKind> {
    let rule = p.as_rule();
    let mut inner = Inner::of(p);
    Ok(match rule {
        Rule::pose_decl => {
            let name = text_node(&inner.expect()?);
            DeclKind::Pose { name, value: pose_expr(inner.expect()?)? }
        }
        Rule::const_decl => {
            let name = text_node(&inner.expect()?);
            let value = inner.expect()?;
            DeclKind::Const { name, value: const_expr(value)? }
        }
        Rule::tune_decl => {
            let name = text_node(&inner.expect()?);
            DeclKind::Tune { name, body: tune_body(inner.expect()?)? }
        }
        Rule::garment_decl => {
            let shape = text_node(&inner.expect()?);
            let mut fields = Vec::new();
            while let Some(f) = inner.next() {
                let span = span_of(&f);
                let mut fi = Inner::of(f);
                let name = text_node(&fi.expect()?);
                let value = wrapped_scalar(fi.expect()?)?;
                fields.push(Node::new(Field { name, value }, span));
            }
            DeclKind::Garment { shape, fields }
        }
        Rule::home_decl => {
            let arm = arm_name(inner.expect()?)?;
            DeclKind::Home { arm, value: pose_expr(inner.expect()?)? }
        }
        Rule::routine_decl => {
            let name = text_node(&inner.expect()?);
            DeclKind::Routine { name, body: block(inner.expect()?)? }
        }
        Rule::strategy_decl => {
            let id_pair = inner.expect()?;
            let id_span = span_of(&id_pair);
            let mut ii = Inner::of(id_pair);
            let shape = text_node(&ii.expect()?);
            let configuration = text_node(&ii.expect()?);
            let id = Node::new(StrategyIdAst { shape, configuration }, id_span);
            DeclKind::Strategy { id, body: block(inner.expect()?)? }
        }
        _ => return Err(internal(inner.span)),
    })
}

fn block(p: Pair<Rule>) -> Res<Node<Block>> {
    let span = span_of(&p);
    let mut stmts = Vec::new();
    for s in p.into_inner() {
        stmts.push(stmt(s)?);
    }
    Ok(Node::new(Block { stmts }, span))
}

fn arm_name(p: Pair<Rule>) -> Res<Node<ArmName>> {
    let span = span_of(&p);
    match p.as_str() {
        "left" => Ok(Node::new(ArmName::Left, span)),
        "right" => Ok(Node::new(ArmName::Right, span)),
        _ => Err(internal(span)),
    }
}

fn arms(p: Pair<Rule>) -> Res<Node<Arms>> {
    let span = span_of(&p);
    match p.as_str() {
        "left" => Ok(Node::new(Arms::One(ArmName::Left), span)),
        "right" => Ok(Node::new(Arms::One(ArmName::Right), span)),
        "both" => Ok(Node::new(Arms::Both, span)),
        _ => Err(internal(span)),
    }
}

fn duplicate_clause(first: Span, again: Span, keyword: &str) -> SyntaxError {
    let _ = first;
    SyntaxError {
        span: again,
        message: format!("`{keyword}` is given twice"),
        label: format!("second `{keyword}`"),
        help: Some(format!("keep one `{keyword}` clause")),
    }
}

fn check_unique<T>(clauses: &[Node<T>], keyword: impl Fn(&T) -> &'static str) -> Res<()> {
    for (i, c) in clauses.iter().enumerate() {
        if let Some(first) = clauses[..i].iter().find(|d| keyword(&d.node) == keyword(&c.node)) {
            return Err(duplicate_clause(first.span, c.span, keyword(&c.node)));
        }
    }
    Ok(())
}

fn stmt(p: Pair<Rule>) -> Res<Node<Stmt>> {
    let span = span_of(&p);
    let p = Inner::of(p).expect()?;
    let rule = p.as_rule();
    let mut inner = Inner::of(p);
    let s = match rule {
        Rule::start_stmt => {
            let holder = arm_name(inner.expect()?)?;
            let at = pose_expr(inner.expect()?)?;
            let other = match inner.next() {
                Some(o) => {
                    let ospan = span_of(&o);
                    let mut oi = Inner::of(o);
                    let arm = arm_name(oi.expect()?)?;
                    let at = pose_expr(oi.expect()?)?;
                    Some(Node::new(StartOther { arm, at }, ospan))
                }
                None => None,
            };
            Stmt::Start { holder, at, other }
        }
        Rule::grasp_stmt => {
            let arm = arm_name(inner.expect()?)?;
            let at = pose_expr(inner.expect()?)?;
            let mut clauses = Vec::new();
            while let Some(c) = inner.next() {
                let cspan = span_of(&c);
                let crule = c.as_rule();
                let mut ci = Inner::of(c);
                let clause = match crule {
                    Rule::approach => {
                        let from = direction(ci.expect()?)?;
                        GraspClause::Approach { from, distance: wrapped_scalar(ci.expect()?)? }
                    }
                    Rule::retreat => {
                        let direction = direction(ci.expect()?)?;
                        GraspClause::Retreat { direction, distance: wrapped_scalar(ci.expect()?)? }
                    }
                    Rule::fine_tune => GraspClause::FineTune(tune_body(ci.expect()?)?),
                    _ => return Err(internal(cspan)),
                };
                clauses.push(Node::new(clause, cspan));
            }
            check_unique(&clauses, GraspClause::keyword)?;
            Stmt::Grasp { arm, at, clauses }
        }
        Rule::release_stmt => Stmt::Release { arms: arms(inner.expect()?)? },
        Rule::stretch_stmt => {
            let amount_pair = inner.expect()?;
            let aspan = span_of(&amount_pair);
            let arule = amount_pair.as_rule();
            let value = Inner::of(amount_pair).expect()?;
            let amount = match (arule, value.as_rule()) {
                (Rule::stretch_to, Rule::span_fraction) => {
                    let pct = Inner::of(value).expect()?;
                    let t = text_node(&pct);
                    StretchAmount::ToSpan(Node::new(t.node.trim_end_matches('%').to_string(), t.span))
                }
                (Rule::stretch_to, _) => StretchAmount::To(wrapped_scalar(value)?),
                _ => StretchAmount::By(wrapped_scalar(value)?),
            };
            let along = direction(inner.expect()?)?;
            let speed = match inner.next() {
                Some(sp) => Some(wrapped_scalar(Inner::of(sp).expect()?)?),
                None => None,
            };
            Stmt::Stretch { amount: Node::new(amount, aspan), along, speed }
        }
        Rule::slide_stmt => {
            let mut over = None;
            let mut onto = None;
            let mut clauses = Vec::new();
            while let Some(q) = inner.next() {
                let qspan = span_of(&q);
                match q.as_rule() {
                    Rule::slide_over => over = Some(table_ref(Inner::of(q).expect()?)?),
                    Rule::position => onto = Some(position(q)?),
                    Rule::advance => {
                        clauses.push(Node::new(SlideClause::Advance(wrapped_scalar(Inner::of(q).expect()?)?), qspan))
                    }
                    Rule::speed => {
                        clauses.push(Node::new(SlideClause::Speed(wrapped_scalar(Inner::of(q).expect()?)?), qspan))
                    }
                    Rule::orientation => clauses.push(Node::new(SlideClause::Orientation(orientation(q)?), qspan)),
                    _ => return Err(internal(qspan)),
                }
            }
            check_unique(&clauses, SlideClause::keyword)?;
            Stmt::Slide { over, onto: onto.ok_or_else(|| internal(span))?, clauses }
        }
        Rule::move_stmt => {
            let mut targets = Vec::new();
            let mut speed = None;
            while let Some(q) = inner.next() {
                let qspan = span_of(&q);
                match q.as_rule() {
                    Rule::move_target => {
                        let mut ti = Inner::of(q);
                        let which = arms(ti.expect()?)?;
                        let m = ti.expect()?;
                        let mrule = m.as_rule();
                        let mut mi = Inner::of(m);
                        let motion = match mrule {
                            Rule::move_to => {
                                let target = pose_expr(mi.expect()?)?;
                                let via = match mi.next() {
                                    Some(v) => Inner::of(v)
                                        .it
                                        .filter(|x| x.as_rule() == Rule::pose_expr)
                                        .map(pose_expr)
                                        .collect::<Res<Vec<_>>>()?,
                                    None => Vec::new(),
                                };
                                Motion::To { target, via }
                            }
                            _ => Motion::By(vector_expr(mi.expect()?)?),
                        };
                        targets.push(Node::new(MoveTarget { arms: which, motion }, qspan));
                    }
                    Rule::speed => speed = Some(wrapped_scalar(Inner::of(q).expect()?)?),
                    _ => return Err(internal(qspan)),
                }
            }
            Stmt::Move { targets, speed }
        }
        Rule::wait_stmt => Stmt::Wait { duration: wrapped_scalar(inner.expect()?)? },
        Rule::do_stmt => Stmt::Do { routine: name_ref(inner.expect()?)? },
        _ => return Err(internal(span)),
    };
    Ok(Node::new(s, span))
}

fn name_ref(p: Pair<Rule>) -> Res<Ident> {
    let q = Inner::of(p).expect()?;
    Ok(text_node(&q))
}

fn tune_body(p: Pair<Rule>) -> Res<Node<TuneBody>> {
    let span = span_of(&p);
    let mut base = None;
    let mut clauses = Vec::new();
    for q in Inner::of(p).it {
        let qspan = span_of(&q);
        let clause = match q.as_rule() {
            Rule::name_ref => {
                base = Some(name_ref(q)?);
                continue;
            }
            Rule::pick => {
                let mut pi = Inner::of(q);
                let feature = text_node(&Inner::of(pi.expect()?).expect()?);
                let direction = match pi.next() {
                    Some(d) => Some(direction(d)?),
                    None => None,
                };
                TuneClause::Pick(Node::new(Pick { feature, direction }, qspan))
            }
            Rule::search => TuneClause::Search(max_value(Inner::of(q).expect()?)?),
            Rule::max_clause => TuneClause::Max(max_value(Inner::of(q).expect()?)?),
            Rule::offset => TuneClause::Offset(vector_expr(Inner::of(q).expect()?)?),
            _ => return Err(internal(qspan)),
        };
        clauses.push(Node::new(clause, qspan));
    }
    check_unique(&clauses, TuneClause::keyword)?;
    Ok(Node::new(TuneBody { base, clauses }, span))
}

/// A length or a per-axis tuple (`max`, `search`).
fn max_value(v: Pair<Rule>) -> Res<Node<MaxValue>> {
    let vspan = span_of(&v);
    let value = match v.as_rule() {
        Rule::tuple => MaxValue::Tuple(tuple(v)?.node),
        _ => MaxValue::Scalar(wrapped_scalar(v)?.node),
    };
    Ok(Node::new(value, vspan))
}

fn pose_expr(p: Pair<Rule>) -> Res<Node<PoseExpr>> {
    let span = span_of(&p);
    let mut inner = Inner::of(p);
    let position = position(inner.expect()?)?;
    let orientation = match inner.next() {
        Some(o) => Some(orientation(o)?),
        None => None,
    };
    Ok(Node::new(PoseExpr { position, orientation }, span))
}

fn position(p: Pair<Rule>) -> Res<Node<Position>> {
    let span = span_of(&p);
    let mut inner = Inner::of(p);
    let b = inner.expect()?;
    let bspan = span_of(&b);
    let base = match b.as_rule() {
        Rule::literal_pos => {
            let mut li = Inner::of(b);
            let t = tuple(li.expect()?)?;
            let frame = match li.next() {
                Some(f) => {
                    let fspan = span_of(&f);
                    let name = if f.as_str() == "table" { FrameName::Table } else { FrameName::Base };
                    Some(Node::new(name, fspan))
                }
                None => None,
            };
            PosBase::Literal { tuple: t, frame }
        }
        Rule::gripper_ref => PosBase::Gripper(arm_name(Inner::of(b).expect()?)?.node),
        Rule::table_ref => PosBase::Table(table_ref(b)?.node),
        Rule::home_ref => PosBase::Home,
        Rule::name_ref => PosBase::Named(name_ref(b)?),
        _ => return Err(internal(bspan)),
    };
    let mut offsets = Vec::new();
    while let Some(o) = inner.next() {
        let ospan = span_of(&o);
        let mut oi = Inner::of(o);
        let negative = oi.expect()?.as_str() == "-";
        let vector = vector_expr(oi.expect()?)?;
        offsets.push(Node::new(Offset { negative, vector }, ospan));
    }
    Ok(Node::new(Position { base: Node::new(base, bspan), offsets }, span))
}

fn table_ref(p: Pair<Rule>) -> Res<Node<TableRef>> {
    let span = span_of(&p);
    let member = Inner::of(p).next().map(|m| text_node(&m));
    Ok(Node::new(TableRef { member }, span))
}

fn vector_expr(p: Pair<Rule>) -> Res<Node<VectorExpr>> {
    let span = span_of(&p);
    let q = Inner::of(p).expect()?;
    let v = match q.as_rule() {
        Rule::tuple => VectorExpr::Tuple(tuple(q)?.node),
        Rule::neg_name => VectorExpr::Name { negated: true, name: text_node(&Inner::of(q).expect()?) },
        Rule::name_ref => VectorExpr::Name { negated: false, name: name_ref(q)? },
        _ => return Err(internal(span)),
    };
    Ok(Node::new(v, span))
}

fn orientation(p: Pair<Rule>) -> Res<Node<Orientation>> {
    let span = span_of(&p);
    let q = Inner::of(p).expect()?;
    let rule = q.as_rule();
    let mut qi = Inner::of(q);
    let o = match rule {
        Rule::pointing => {
            let d = direction(qi.expect()?)?;
            let yaw = match qi.next() {
                Some(y) => Some(wrapped_scalar(Inner::of(y).expect()?)?),
                None => None,
            };
            Orientation::Pointing { direction: d, yaw }
        }
        Rule::rpy => Orientation::Rpy(tuple(qi.expect()?)?),
        Rule::quat => Orientation::Quat(tuple(qi.expect()?)?),
        Rule::oriented => Orientation::Named(name_ref(qi.expect()?)?),
        _ => return Err(internal(span)),
    };
    Ok(Node::new(o, span))
}

fn direction(p: Pair<Rule>) -> Res<Node<Direction>> {
    let span = span_of(&p);
    let q = Inner::of(p).expect()?;
    Ok(Node::new(direction_inner(q)?, span))
}

fn direction_inner(q: Pair<Rule>) -> Res<Direction> {
    let span = span_of(&q);
    Ok(match q.as_rule() {
        Rule::axis => {
            let s = q.as_str();
            let negative = s.starts_with('-');
            let explicit_plus = s.starts_with('+');
            let axis = match s.trim_start_matches(['+', '-']) {
                "x" => AxisName::X,
                "y" => AxisName::Y,
                "z" => AxisName::Z,
                _ => return Err(internal(span)),
            };
            Direction::Axis { negative, explicit_plus, axis }
        }
        Rule::dir_word => Direction::Word(match q.as_str() {
            "up" => DirWord::Up,
            "down" => DirWord::Down,
            "forward" => DirWord::Forward,
            "back" => DirWord::Back,
            "left" => DirWord::Left,
            "right" => DirWord::Right,
            "above" => DirWord::Above,
            "below" => DirWord::Below,
            _ => return Err(internal(span)),
        }),
        Rule::tuple => Direction::Tuple(tuple(q)?.node),
        Rule::name_ref => Direction::Named(name_ref(q)?),
        _ => return Err(internal(span)),
    })
}

fn const_expr(p: Pair<Rule>) -> Res<Node<ConstExpr>> {
    let span = span_of(&p);
    let q = Inner::of(p).expect()?;
    let v = match q.as_rule() {
        Rule::orientation => ConstExpr::Orientation(orientation(q)?.node),
        Rule::tuple => ConstExpr::Tuple(tuple(q)?.node),
        Rule::axis | Rule::dir_word => ConstExpr::Direction(direction_inner(q)?),
        Rule::quantity | Rule::neg_name | Rule::name_ref => ConstExpr::Scalar(scalar(q)?.node),
        _ => return Err(internal(span)),
    };
    Ok(Node::new(v, span))
}

fn tuple(p: Pair<Rule>) -> Res<Node<Tuple>> {
    let span = span_of(&p);
    let items =
        Inner::of(p).it.filter(|q| q.as_rule() == Rule::component).map(wrapped_scalar).collect::<Res<Vec<_>>>()?;
    Ok(Node::new(Tuple { items }, span))
}

/// `length`, `angle`, `component`, ... wrap a (silent) scalar.
fn wrapped_scalar(p: Pair<Rule>) -> Res<Node<Scalar>> {
    scalar(Inner::of(p).expect()?)
}

/// A `quantity`, `neg_name` or `name_ref` pair.
fn scalar(q: Pair<Rule>) -> Res<Node<Scalar>> {
    let span = span_of(&q);
    let s = match q.as_rule() {
        Rule::quantity => {
            let mut qi = Inner::of(q);
            let number = text_node(&qi.expect()?);
            let unit = qi.next().map(|u| text_node(&u));
            Scalar::Quantity(Quantity { number, unit })
        }
        Rule::neg_name => Scalar::Name { negated: true, name: text_node(&Inner::of(q).expect()?) },
        Rule::name_ref => Scalar::Name { negated: false, name: name_ref(q)? },
        _ => return Err(internal(span)),
    };
    Ok(Node::new(s, span))
}
