//! What a file declares, imports and refers to, from its syntax tree: the basis of hover,
//! definition, references, symbols and completion.
//!
//! The compiler resolves names too, but keeps its tables private and stops at the first error of
//! an expression; the editor needs every name of the file with its span, also in files that do not
//! check. This walk is the same resolution rule (a file's own names, then its `use` imports; names
//! resolve where they are written), over the syntax tree alone.

use std::sync::Arc;

use drape_grammar::Span;
use drape_grammar::ast::{self, DeclKind, Item};

/// What a declaration is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DefKind {
    /// `pose NAME = ...`
    Pose,
    /// `const NAME = ...`
    Const,
    /// `tune NAME = ...`
    Tune,
    /// `routine NAME { ... }`
    Routine,
    /// `home ARM = ...`
    Home,
    /// `garment SHAPE { ... }`
    Garment,
    /// `strategy SHAPE/N { ... }`
    Strategy,
}

impl DefKind {
    /// The keyword that declares it.
    pub fn keyword(self) -> &'static str {
        match self {
            DefKind::Pose => "pose",
            DefKind::Const => "const",
            DefKind::Tune => "tune",
            DefKind::Routine => "routine",
            DefKind::Home => "home",
            DefKind::Garment => "garment",
            DefKind::Strategy => "strategy",
        }
    }

    /// Whether it has a name others can refer to (poses, consts, tunes, routines).
    pub fn is_named(self) -> bool {
        matches!(self, DefKind::Pose | DefKind::Const | DefKind::Tune | DefKind::Routine)
    }
}

/// A declaration.
#[derive(Debug, Clone)]
pub struct Def {
    /// Its name (`lift`; `home left`, `garment towel`, `towel/3` for the unnamed kinds).
    pub name: String,
    /// What it is.
    pub kind: DefKind,
    /// The name as written.
    pub name_span: Span,
    /// The whole declaration, without its docs.
    pub span: Span,
    /// Its `///` docs, one line per line.
    pub docs: String,
    /// Index into the file's items.
    pub item: usize,
}

/// A name used in an expression or statement.
#[derive(Debug, Clone)]
pub struct Ref {
    /// The name.
    pub name: String,
    /// Where.
    pub span: Span,
    /// What the place expects.
    pub want: DefKind,
}

/// A `use` line.
#[derive(Debug, Clone)]
pub struct Import {
    /// Its segments (`["common"]`).
    pub path: Vec<String>,
    /// The segments as written.
    pub path_span: Span,
    /// The whole `use` item.
    pub span: Span,
    /// The imported names.
    pub names: Vec<(String, Span)>,
}

impl Import {
    /// `common/sizes.drape` for `use common::sizes`.
    pub fn relative_path(&self) -> std::path::PathBuf {
        let mut p = std::path::PathBuf::new();
        for (i, seg) in self.path.iter().enumerate() {
            if i + 1 == self.path.len() {
                p.push(format!("{seg}.drape"));
            } else {
                p.push(seg);
            }
        }
        p
    }
}

/// A statement of a strategy or routine.
#[derive(Debug, Clone)]
pub struct StmtInfo {
    /// Its keyword.
    pub keyword: &'static str,
    /// The statement.
    pub span: Span,
    /// The routine or strategy it is in.
    pub parent: usize,
}

/// Everything the editor needs from one file's syntax.
#[derive(Debug, Clone, Default)]
pub struct FileIndex {
    /// The syntax tree (`None` when the file does not parse).
    pub ast: Option<Arc<ast::File>>,
    /// Declarations in source order.
    pub defs: Vec<Def>,
    /// Names used, in source order.
    pub refs: Vec<Ref>,
    /// `use` lines.
    pub imports: Vec<Import>,
    /// Statements, in source order.
    pub stmts: Vec<StmtInfo>,
}

impl FileIndex {
    /// Parses and indexes `text` (an empty index when it does not parse).
    pub fn new(text: &str) -> FileIndex {
        match drape_grammar::parse(text) {
            Ok(file) => FileIndex::of(Arc::new(file)),
            Err(_) => FileIndex::default(),
        }
    }

    /// Indexes a parsed file.
    pub fn of(file: Arc<ast::File>) -> FileIndex {
        let mut w = Walker::default();
        for (i, item) in file.items.iter().enumerate() {
            match &item.node {
                Item::Use(u) => {
                    let path_span = match (u.path.first(), u.path.last()) {
                        (Some(a), Some(b)) => a.span.join(b.span),
                        _ => item.span,
                    };
                    w.imports.push(Import {
                        path: u.path.iter().map(|s| s.node.clone()).collect(),
                        path_span,
                        span: item.span,
                        names: u.names.iter().map(|n| (n.node.clone(), n.span)).collect(),
                    });
                }
                Item::Decl(d) => w.decl(i, d),
            }
        }
        FileIndex { ast: Some(file), defs: w.defs, refs: w.refs, imports: w.imports, stmts: w.stmts }
    }

    /// The file's own named declaration `name`.
    pub fn def(&self, name: &str) -> Option<&Def> {
        self.defs.iter().find(|d| d.kind.is_named() && d.name == name)
    }

    /// The import that brings `name` in, and the span of the name in it.
    pub fn import_of(&self, name: &str) -> Option<(&Import, Span)> {
        self.imports.iter().find_map(|i| i.names.iter().find(|(n, _)| n == name).map(|(_, s)| (i, *s)))
    }

    /// The innermost statement at `offset`.
    pub fn stmt_at(&self, offset: usize) -> Option<&StmtInfo> {
        self.stmts.iter().filter(|s| s.span.start <= offset && offset <= s.span.end).min_by_key(|s| s.span.len())
    }
}

#[derive(Default)]
struct Walker {
    defs: Vec<Def>,
    refs: Vec<Ref>,
    imports: Vec<Import>,
    stmts: Vec<StmtInfo>,
}

impl Walker {
    fn name(&mut self, id: &ast::Ident, want: DefKind) {
        self.refs.push(Ref { name: id.node.clone(), span: id.span, want });
    }

    fn decl(&mut self, item: usize, d: &ast::Decl) {
        let docs = d.docs.iter().map(|l| l.node.strip_prefix(' ').unwrap_or(&l.node)).collect::<Vec<_>>().join("\n");
        let (name, kind, name_span) = match &d.kind.node {
            DeclKind::Pose { name, value } => {
                self.pose(value);
                (name.node.clone(), DefKind::Pose, name.span)
            }
            DeclKind::Const { name, value } => {
                match &value.node {
                    ast::ConstExpr::Scalar(s) => self.scalar_node(s),
                    ast::ConstExpr::Tuple(t) => self.tuple(t),
                    ast::ConstExpr::Direction(dir) => self.direction_node(dir),
                    ast::ConstExpr::Orientation(o) => self.orientation(o),
                }
                (name.node.clone(), DefKind::Const, name.span)
            }
            DeclKind::Tune { name, body } => {
                self.tune(body);
                (name.node.clone(), DefKind::Tune, name.span)
            }
            DeclKind::Garment { shape, fields } => {
                for f in fields {
                    self.scalar(&f.value);
                }
                (format!("garment {}", shape.node), DefKind::Garment, shape.span)
            }
            DeclKind::Home { arm, value } => {
                self.pose(value);
                (format!("home {}", arm.node.as_str()), DefKind::Home, arm.span)
            }
            DeclKind::Routine { name, body } => {
                self.block(item, body);
                (name.node.clone(), DefKind::Routine, name.span)
            }
            DeclKind::Strategy { id, body } => {
                self.block(item, body);
                (format!("{}/{}", id.shape.node, id.configuration.node), DefKind::Strategy, id.span)
            }
        };
        self.defs.push(Def { name, kind, name_span, span: d.kind.span, docs, item });
    }

    fn block(&mut self, parent: usize, b: &ast::Block) {
        for s in &b.stmts {
            self.stmts.push(StmtInfo { keyword: s.node.keyword(), span: s.span, parent });
            self.stmt(&s.node);
        }
    }

    fn stmt(&mut self, s: &ast::Stmt) {
        use ast::Stmt::*;
        match s {
            Start { at, other, .. } => {
                self.pose(at);
                if let Some(o) = other {
                    self.pose(&o.at);
                }
            }
            Grasp { at, clauses, .. } => {
                self.pose(at);
                for c in clauses {
                    match &c.node {
                        ast::GraspClause::Approach { from, distance } => {
                            self.direction_node(from);
                            self.scalar(distance);
                        }
                        ast::GraspClause::Retreat { direction, distance } => {
                            self.direction_node(direction);
                            self.scalar(distance);
                        }
                        ast::GraspClause::FineTune(t) => self.tune(t),
                    }
                }
            }
            Release { .. } => {}
            Stretch { amount, along, speed } => {
                match &amount.node {
                    ast::StretchAmount::To(s) | ast::StretchAmount::By(s) => self.scalar(s),
                    ast::StretchAmount::ToSpan(_) => {}
                }
                self.direction_node(along);
                if let Some(s) = speed {
                    self.scalar(s);
                }
            }
            Slide { onto, clauses, .. } => {
                self.position(onto);
                for c in clauses {
                    match &c.node {
                        ast::SlideClause::Advance(s) | ast::SlideClause::Speed(s) => self.scalar(s),
                        ast::SlideClause::Orientation(o) => self.orientation(&o.node),
                    }
                }
            }
            Move { targets, speed } => {
                for t in targets {
                    match &t.motion {
                        ast::Motion::To { target, via } => {
                            self.pose(target);
                            for v in via {
                                self.pose(v);
                            }
                        }
                        ast::Motion::By(v) => self.vector(v),
                    }
                }
                if let Some(s) = speed {
                    self.scalar(s);
                }
            }
            Wait { duration } => self.scalar(duration),
            Do { routine } => self.name(routine, DefKind::Routine),
        }
    }

    fn tune(&mut self, t: &drape_grammar::Node<ast::TuneBody>) {
        if let Some(b) = &t.base {
            self.name(b, DefKind::Tune);
        }
        for c in &t.clauses {
            match &c.node {
                ast::TuneClause::Pick(p) => {
                    if let Some(d) = &p.direction {
                        self.direction_node(d);
                    }
                }
                ast::TuneClause::Search(m) | ast::TuneClause::Max(m) => match &m.node {
                    ast::MaxValue::Scalar(s) => self.scalar_node(s),
                    ast::MaxValue::Tuple(t) => self.tuple(t),
                },
                ast::TuneClause::Offset(v) => self.vector(v),
            }
        }
    }

    fn pose(&mut self, p: &drape_grammar::Node<ast::PoseExpr>) {
        self.position(&p.position);
        if let Some(o) = &p.orientation {
            self.orientation(o);
        }
    }

    fn position(&mut self, p: &drape_grammar::Node<ast::Position>) {
        match &p.base.node {
            ast::PosBase::Literal { tuple, .. } => self.tuple(tuple),
            ast::PosBase::Named(n) => self.name(n, DefKind::Pose),
            ast::PosBase::Gripper(_) | ast::PosBase::Table(_) | ast::PosBase::Home => {}
        }
        for o in &p.offsets {
            self.vector(&o.vector);
        }
    }

    fn vector(&mut self, v: &drape_grammar::Node<ast::VectorExpr>) {
        match &v.node {
            ast::VectorExpr::Tuple(t) => self.tuple(t),
            ast::VectorExpr::Name { name, .. } => self.name(name, DefKind::Const),
        }
    }

    fn orientation(&mut self, o: &ast::Orientation) {
        match o {
            ast::Orientation::Pointing { direction, yaw } => {
                self.direction_node(direction);
                if let Some(y) = yaw {
                    self.scalar(y);
                }
            }
            ast::Orientation::Rpy(t) | ast::Orientation::Quat(t) => self.tuple(t),
            ast::Orientation::Named(n) => self.name(n, DefKind::Const),
        }
    }

    fn direction_node(&mut self, d: &ast::Direction) {
        match d {
            ast::Direction::Tuple(t) => self.tuple(t),
            ast::Direction::Named(n) => self.name(n, DefKind::Const),
            ast::Direction::Axis { .. } | ast::Direction::Word(_) => {}
        }
    }

    fn tuple(&mut self, t: &ast::Tuple) {
        for s in &t.items {
            self.scalar(s);
        }
    }

    fn scalar(&mut self, s: &drape_grammar::Node<ast::Scalar>) {
        self.scalar_node(&s.node);
    }

    fn scalar_node(&mut self, s: &ast::Scalar) {
        if let ast::Scalar::Name { name, .. } = s {
            self.name(name, DefKind::Const);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indexes_names() {
        let text = "use common::{lift, reach}\n\nconst up2 = (0, 0, 2 cm)\n/// Docs.\nroutine r {\n    move left to lift + up2\n}\n\nstrategy towel/3 {\n    start right holds at lift\n    grasp left at right pointing down approach from above by reach\n    do r\n}\n";
        let ix = FileIndex::new(text);
        let names: Vec<_> = ix.defs.iter().map(|d| (d.name.as_str(), d.kind)).collect();
        assert_eq!(names, [("up2", DefKind::Const), ("r", DefKind::Routine), ("towel/3", DefKind::Strategy)]);
        assert_eq!(ix.def("r").unwrap().docs, "Docs.");
        let refs: Vec<_> = ix.refs.iter().map(|r| (r.name.as_str(), &text[r.span.start..r.span.end])).collect();
        assert_eq!(refs, [("lift", "lift"), ("up2", "up2"), ("lift", "lift"), ("reach", "reach"), ("r", "r")]);
        assert_eq!(ix.imports[0].relative_path(), std::path::PathBuf::from("common.drape"));
        assert!(ix.import_of("reach").is_some());
        let grasp = text.find("grasp").unwrap();
        assert_eq!(ix.stmt_at(grasp + 3).unwrap().keyword, "grasp");
        assert!(FileIndex::new("pose = (").defs.is_empty());
    }
}
