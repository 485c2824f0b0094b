//! Names, units and types: evaluating expressions to SI values in `base`.
//!
//! Evaluation runs in a context ([`Cx`]): the file whose scope names resolve in, the gripper
//! positions when a strategy is being simulated (`None` while checking a definition on its own),
//! the arm a pose is for (what `home` means), and whether errors are reported here. Each
//! expression is reported on once: definitions are checked where they are written (with
//! `report`), and evaluated silently where they are used.

use std::collections::{HashMap, HashSet};

use drape_core::Arm;
use drape_grammar::ast::{self, ConstExpr, DeclKind, Direction, Item, Orientation as AstOrientation, PosBase, Scalar};
use drape_grammar::diagnostics::{Code, Diagnostic, FileId};
use drape_grammar::{Node, Span};
use drape_robot::Table;

use crate::check::{Binding, Category, Db, DeclId, did_you_mean};
use crate::geometry::{self, add_scaled, quat_array, unit};
use crate::ir::{Correction, Feature, FineTune, Orientation, PerArm, Vec3};
use crate::units::{self, Kind};

/// Why evaluation stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Fail {
    /// An error was reported (or, in a silent context, would have been reported elsewhere).
    Bad,
    /// `home` was used for an arm that has no home pose in this scope; the statement reports it.
    NoHome(Arm),
}

pub(crate) type Ev<T> = Result<T, Fail>;

/// Evaluation context.
#[derive(Clone, Copy)]
pub(crate) struct Cx<'s> {
    pub(crate) file: FileId,
    /// Gripper positions while simulating a strategy; `None` while checking a definition.
    pub(crate) grippers: Option<&'s PerArm<Option<Vec3>>>,
    /// The arm the pose is for (`home`), if known.
    pub(crate) arm: Option<Arm>,
    pub(crate) report: bool,
    pub(crate) table: &'s Table,
    /// In a `start` statement the grippers have no position yet.
    pub(crate) in_start: bool,
}

impl<'s> Cx<'s> {
    pub(crate) fn silent(self) -> Cx<'s> {
        Cx { report: false, ..self }
    }

    pub(crate) fn in_file(self, file: FileId) -> Cx<'s> {
        Cx { file, ..self }
    }

    pub(crate) fn for_arm(self, arm: Arm) -> Cx<'s> {
        Cx { arm: Some(arm), ..self }
    }
}

/// The value of a `const` or `tune`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Value {
    /// `kind` is `None` for a bare `0` (fits any kind).
    Scalar {
        kind: Option<Kind>,
        si: f64,
    },
    Vector(Vec3),
    Direction(Vec3),
    Orientation(Orientation),
    Tune(TuneVal),
}

impl Value {
    fn describe(&self) -> String {
        match self {
            Value::Scalar { kind: Some(k), .. } => k.article().to_string(),
            Value::Scalar { kind: None, .. } => "a bare zero".to_string(),
            Value::Vector(_) => "a vector".to_string(),
            Value::Direction(_) => "a direction".to_string(),
            Value::Orientation(_) => "an orientation".to_string(),
            Value::Tune(_) => "a tune".to_string(),
        }
    }
}

/// A tune's parameters as written so far (completed where it is used by a grasp).
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct TuneVal {
    pub(crate) pick: Option<Feature>,
    pub(crate) search: Option<Correction>,
    pub(crate) max: Option<Correction>,
    pub(crate) offset: Option<Vec3>,
}

/// A position with the orientation it carries (from a named pose or an explicit clause).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PoseVal {
    pub(crate) position: Vec3,
    pub(crate) orientation: Option<Orientation>,
}

/// Values of consts and tunes, and cycle detection.
#[derive(Debug, Default)]
pub(crate) struct Memo {
    values: HashMap<DeclId, Option<Value>>,
    in_progress: HashSet<DeclId>,
    cycle_reported: HashSet<DeclId>,
    /// `E0213` was reported for a chain of definitions (once per check).
    depth_reported: bool,
    /// The routines that are part of a cycle of `do` calls (computed once).
    pub(crate) cyclic_routines: Option<HashSet<DeclId>>,
}

impl Memo {
    /// Marks `d` as being evaluated; `false` (and `E0210`, once) if it already is.
    pub(crate) fn enter(&mut self, db: &mut Db, d: DeclId, via: Option<(FileId, Span)>) -> bool {
        if self.in_progress.len() >= crate::bounds::MAX_NESTING && !self.in_progress.contains(&d) {
            // A chain this deep is generated, not written: stop (bounded stack and time).
            if !self.depth_reported {
                self.depth_reported = true;
                let info = db.decl(d).clone();
                db.report(
                    Diagnostic::new(
                        Code::NestingTooDeep,
                        format!(
                            "{} `{}` is reached through a chain of more than {} definitions",
                            info.category.noun(),
                            info.name,
                            crate::bounds::MAX_NESTING
                        ),
                    )
                    .with_primary(info.file, info.name_span, "this definition is too deep in the chain")
                    .with_help("define values directly instead of each from the one before"),
                );
            }
            return false;
        }
        if self.in_progress.insert(d) {
            return true;
        }
        if self.cycle_reported.insert(d) {
            let info = db.decl(d).clone();
            let mut diag = Diagnostic::new(
                Code::RecursiveDefinition,
                format!("{} `{}` is defined in terms of itself", info.category.noun(), info.name),
            )
            .with_primary(info.file, info.name_span, "this definition refers back to itself")
            .with_help("define it directly, without the chain of references that leads back to it");
            if let Some((f, s)) = via {
                diag = diag.with_secondary(f, s, "the cycle closes here");
            }
            db.report(diag);
        }
        false
    }

    pub(crate) fn leave(&mut self, d: DeclId) {
        self.in_progress.remove(&d);
    }
}

fn fail(db: &mut Db, cx: Cx, d: Diagnostic) -> Fail {
    if cx.report {
        db.report(d);
    }
    Fail::Bad
}

// ------------------------------------------------------------------------------------------ names

/// What a place expects, for messages.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Want {
    Pose,
    Const(&'static str),
    Tune,
    Routine,
}

impl Want {
    fn text(self) -> &'static str {
        match self {
            Want::Pose => "a pose",
            Want::Const(what) => what,
            Want::Tune => "a tune",
            Want::Routine => "a routine",
        }
    }

    fn category(self) -> Category {
        match self {
            Want::Pose => Category::Pose,
            Want::Const(_) => Category::Const,
            Want::Tune => Category::Tune,
            Want::Routine => Category::Routine,
        }
    }
}

/// Resolves `name` in the context's file and checks its category.
pub(crate) fn resolve(db: &mut Db, cx: Cx, name: &ast::Ident, want: Want) -> Ev<DeclId> {
    let binding = db.file(cx.file).scope.get(&name.node).cloned();
    let decl = match binding {
        Some(Binding::Local(d)) => d,
        Some(Binding::Imported { decl, .. }) => {
            if let Some(Binding::Imported { used, .. }) = db.file(cx.file).scope.get(&name.node) {
                used.set(true);
            }
            decl.ok_or(Fail::Bad)?
        }
        None => {
            let names: Vec<String> = db.file(cx.file).scope.keys().cloned().collect();
            let mut d = Diagnostic::new(Code::UnknownName, format!("`{}` is not defined", name.node)).with_primary(
                cx.file,
                name.span,
                format!("expected {}", want.text()),
            );
            d = match did_you_mean(&name.node, names.iter().map(String::as_str)) {
                Some(s) => d.with_help(format!("did you mean `{s}`?")),
                None => d.with_help(format!("define it here, or import it with `use module::{{{}}}`", name.node)),
            };
            return Err(fail(db, cx, d));
        }
    };
    let info = db.decl(decl).clone();
    if info.category != want.category() {
        let d = Diagnostic::new(
            Code::TypeMismatch,
            format!("expected {}, found {} `{}`", want.text(), info.category.noun(), info.name),
        )
        .with_primary(cx.file, name.span, format!("expected {}", want.text()))
        .with_secondary(
            info.file,
            info.name_span,
            format!("`{}` is a {} defined here", info.name, info.category.noun()),
        );
        return Err(fail(db, cx, d));
    }
    Ok(decl)
}

/// The AST of a declaration.
fn decl_kind(db: &Db, d: DeclId) -> Option<(std::rc::Rc<ast::File>, usize)> {
    db.decl_ast(d)
}

fn with_decl<T>(db: &Db, d: DeclId, f: impl FnOnce(&ast::DeclKind) -> T) -> Option<T> {
    let (ast, item) = decl_kind(db, d)?;
    match &ast.items.get(item)?.node {
        Item::Decl(decl) => Some(f(&decl.kind.node)),
        Item::Use(_) => None,
    }
}

// ------------------------------------------------------------------------------------------ consts

fn table_of(db: &Db, file: FileId) -> Table {
    db.file(file).workcell.table.clone()
}

/// The value of a `const` or `tune` declaration (evaluated once, reporting in its own file).
pub(crate) fn decl_value(db: &mut Db, memo: &mut Memo, d: DeclId, via: Option<(FileId, Span)>) -> Option<Value> {
    if let Some(v) = memo.values.get(&d) {
        return v.clone();
    }
    if !memo.enter(db, d, via) {
        return None;
    }
    let file = db.decl(d).file;
    let table = table_of(db, file);
    let cx = Cx { file, grippers: None, arm: None, report: true, table: &table, in_start: false };
    let kind = with_decl(db, d, |k| k.clone());
    let value = match kind {
        Some(DeclKind::Const { value, .. }) => eval_const(db, memo, cx, &value).ok(),
        Some(DeclKind::Tune { body, .. }) => eval_tune_body(db, memo, cx, &body).ok().map(Value::Tune),
        _ => None,
    };
    memo.leave(d);
    memo.values.insert(d, value.clone());
    value
}

fn const_of(db: &mut Db, memo: &mut Memo, cx: Cx, name: &ast::Ident, what: &'static str) -> Ev<(DeclId, Value)> {
    let d = resolve(db, cx, name, Want::Const(what))?;
    match decl_value(db, memo, d, Some((cx.file, name.span))) {
        Some(v) => Ok((d, v)),
        None => Err(Fail::Bad),
    }
}

fn mismatch(db: &mut Db, cx: Cx, name: &ast::Ident, d: DeclId, want: &str, found: &Value, code: Code) -> Fail {
    let info = db.decl(d).clone();
    let diag = Diagnostic::new(code, format!("expected {want}, found `{}`, {}", name.node, found.describe()))
        .with_primary(cx.file, name.span, format!("expected {want}"))
        .with_secondary(info.file, info.name_span, format!("`{}` is {} defined here", info.name, found.describe()));
    fail(db, cx, diag)
}

fn eval_const(db: &mut Db, memo: &mut Memo, cx: Cx, c: &Node<ConstExpr>) -> Ev<Value> {
    match &c.node {
        ConstExpr::Scalar(Scalar::Quantity(q)) => {
            let n = number(db, cx, &q.number)?;
            match &q.unit {
                None if n == 0.0 => Ok(Value::Scalar { kind: None, si: 0.0 }),
                None => Err(fail(
                    db,
                    cx,
                    Diagnostic::new(Code::MissingUnit, format!("the number `{}` has no unit", q.number.node))
                        .with_primary(cx.file, q.number.span, "add a unit")
                        .with_help(format!(
                            "write the unit you mean, e.g. `{} cm` (lengths m cm mm, angles deg rad, durations s ms, speeds m/s cm/s mm/s)",
                            q.number.node
                        )),
                )),
                Some(u) => {
                    let (kind, conv) = unit_of(db, cx, u, None)?;
                    let si = bounded(db, cx, conv.to_si(n), kind, c.span)?;
                    Ok(Value::Scalar { kind: Some(kind), si })
                }
            }
        }
        ConstExpr::Scalar(Scalar::Name { negated, name }) => {
            let (_, v) = const_of(db, memo, cx, name, "a const")?;
            if !negated {
                return Ok(v);
            }
            match v {
                Value::Scalar { kind, si } => Ok(Value::Scalar { kind, si: -si }),
                Value::Vector(a) => Ok(Value::Vector(a.map(|x| -x))),
                Value::Direction(a) => Ok(Value::Direction(a.map(|x| -x))),
                other => Err(fail(
                    db,
                    cx,
                    Diagnostic::new(Code::TypeMismatch, format!("cannot negate `{}`, {}", name.node, other.describe()))
                        .with_primary(cx.file, name.span, "only quantities, vectors and directions can be negated"),
                )),
            }
        }
        ConstExpr::Tuple(t) => {
            let node = Node::new(t.clone(), c.span);
            let all_bare = t.items.iter().all(|i| matches!(&i.node, Scalar::Quantity(q) if q.unit.is_none()));
            let all_zero = all_bare
                && t.items.iter().all(
                    |i| matches!(&i.node, Scalar::Quantity(q) if q.number.node.parse::<f64>().is_ok_and(|v| v == 0.0)),
                );
            if all_bare && !all_zero {
                Ok(Value::Direction(eval_direction_tuple(db, cx, &node)?))
            } else {
                Ok(Value::Vector(eval_vector_tuple(db, memo, cx, &node, "a vector")?))
            }
        }
        ConstExpr::Direction(d) => Ok(Value::Direction(eval_direction(db, memo, cx, &Node::new(d.clone(), c.span))?)),
        ConstExpr::Orientation(o) => {
            Ok(Value::Orientation(eval_orientation(db, memo, cx, &Node::new(o.clone(), c.span))?))
        }
    }
}

// ------------------------------------------------------------------------------------------ scalars

fn number(db: &mut Db, cx: Cx, n: &Node<String>) -> Ev<f64> {
    match n.node.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(fail(
            db,
            cx,
            Diagnostic::new(Code::InvalidNumber, format!("the number `{}` is out of range", n.node))
                .with_primary(cx.file, n.span, "too large to represent")
                .with_help("write it in a unit that keeps it in a sensible range, e.g. `8 cm` or `0.08 m`"),
        )),
    }
}

fn unit_of(db: &mut Db, cx: Cx, u: &Node<String>, expected: Option<Kind>) -> Ev<(Kind, units::Conversion)> {
    match units::unit(&u.node) {
        Some(k) => Ok(k),
        None => {
            let mut d = Diagnostic::new(Code::UnknownUnit, format!("unknown unit `{}`", u.node)).with_primary(
                cx.file,
                u.span,
                "not a unit drape knows",
            );
            d = match units::suggest(&u.node, expected) {
                Some(s) => {
                    d.with_help(format!("did you mean `{s}`? The units are m cm mm, deg rad, s ms, m/s cm/s mm/s"))
                }
                None => d.with_help(
                    "the units are m cm mm (length), deg rad (angle), s ms (duration), m/s cm/s mm/s (speed)",
                ),
            };
            Err(fail(db, cx, d))
        }
    }
}

/// The largest magnitude a literal of `kind` may have, SI ([`crate::bounds`]).
pub(crate) fn max_magnitude(kind: Kind) -> f64 {
    match kind {
        Kind::Length => crate::bounds::MAX_LENGTH,
        Kind::Angle => crate::bounds::MAX_ANGLE,
        Kind::Duration => crate::bounds::MAX_DURATION,
        Kind::Speed => crate::bounds::MAX_SPEED,
    }
}

/// `E0212` for a quantity larger than drape accepts (a `wait 1e308 s` would never end).
fn bounded(db: &mut Db, cx: Cx, v: f64, kind: Kind, span: Span) -> Ev<f64> {
    let max = max_magnitude(kind);
    if v.abs() <= max {
        return Ok(v);
    }
    Err(fail(
        db,
        cx,
        Diagnostic::new(
            Code::InvalidValue,
            format!(
                "{} of {} is more than drape accepts (at most {})",
                kind.article(),
                fmt_si(v, kind),
                fmt_si(max, kind)
            ),
        )
        .with_primary(cx.file, span, "too large")
        .with_help(format!("give {} of at most {}", kind.article(), fmt_si(max, kind))),
    ))
}

/// A scalar of `kind`, in SI.
pub(crate) fn eval_scalar(db: &mut Db, memo: &mut Memo, cx: Cx, s: &Node<Scalar>, kind: Kind) -> Ev<f64> {
    match &s.node {
        Scalar::Quantity(q) => {
            let n = number(db, cx, &q.number)?;
            match &q.unit {
                None if n == 0.0 => Ok(0.0),
                None => Err(fail(
                    db,
                    cx,
                    Diagnostic::new(Code::MissingUnit, format!("the number `{}` has no unit", q.number.node))
                        .with_primary(
                            cx.file,
                            s.span,
                            format!("expected {} such as `{}`", kind.article(), kind.example()),
                        )
                        .with_help(format!(
                            "write `{} {}` (or another {} unit: {}); only 0 may be written without a unit",
                            q.number.node,
                            kind.example().split(' ').nth(1).unwrap_or("m"),
                            kind,
                            kind.units().join(" ")
                        )),
                )),
                Some(u) => {
                    let (found, conv) = unit_of(db, cx, u, Some(kind))?;
                    if found != kind {
                        return Err(fail(
                            db,
                            cx,
                            Diagnostic::new(
                                Code::UnitMismatch,
                                format!(
                                    "expected {}, found {} `{} {}`",
                                    kind.article(),
                                    found.article(),
                                    q.number.node,
                                    u.node
                                ),
                            )
                            .with_primary(cx.file, s.span, format!("expected {}", kind.article()))
                            .with_help(format!(
                                "use a {kind} unit ({}), e.g. `{}`",
                                kind.units().join(" "),
                                kind.example()
                            )),
                        ));
                    }
                    bounded(db, cx, conv.to_si(n), kind, s.span)
                }
            }
        }
        Scalar::Name { negated, name } => {
            let (d, v) = const_of(db, memo, cx, name, kind.article())?;
            let sign = if *negated { -1.0 } else { 1.0 };
            match v {
                Value::Scalar { kind: None, .. } => Ok(0.0),
                Value::Scalar { kind: Some(k), si } if k == kind => Ok(sign * si),
                ref other @ Value::Scalar { .. } => {
                    Err(mismatch(db, cx, name, d, kind.article(), other, Code::UnitMismatch))
                }
                ref other => Err(mismatch(db, cx, name, d, kind.article(), other, Code::TypeMismatch)),
            }
        }
    }
}

/// A scalar that must be `> 0` (or `>= 0` with `allow_zero`).
pub(crate) fn eval_positive(
    db: &mut Db,
    memo: &mut Memo,
    cx: Cx,
    s: &Node<Scalar>,
    kind: Kind,
    what: &str,
    allow_zero: bool,
) -> Ev<f64> {
    let v = eval_scalar(db, memo, cx, s, kind)?;
    let ok = if allow_zero { v >= 0.0 } else { v > 0.0 };
    if !ok {
        let bound = if allow_zero { "zero or more" } else { "more than zero" };
        return Err(fail(
            db,
            cx,
            Diagnostic::new(Code::InvalidValue, format!("{what} must be {bound}"))
                .with_primary(cx.file, s.span, format!("{what} is {}", fmt_si(v, kind)))
                .with_help(format!("give {what} {bound}, e.g. `{}`", kind.example())),
        ));
    }
    Ok(v)
}

/// `0.08 m`-style rendering of an SI value, for messages.
pub(crate) fn fmt_si(v: f64, kind: Kind) -> String {
    let unit = match kind {
        Kind::Length => "m",
        Kind::Angle => "rad",
        Kind::Duration => "s",
        Kind::Speed => "m/s",
    };
    if v.is_finite() && v.abs() >= 1e6 { format!("{v:.3e} {unit}") } else { format!("{} {unit}", round3(v)) }
}

pub(crate) fn round3(v: f64) -> f64 {
    let r = (v * 1000.0).round() / 1000.0;
    if r == 0.0 { 0.0 } else { r }
}

// ------------------------------------------------------------------------------------------ tuples

fn arity(db: &mut Db, cx: Cx, t: &Node<ast::Tuple>, n: usize, what: &str, names: &str) -> Ev<()> {
    if t.items.len() == n {
        return Ok(());
    }
    Err(fail(
        db,
        cx,
        Diagnostic::new(Code::TypeMismatch, format!("{what} has {n} components {names}, found {}", t.items.len()))
            .with_primary(cx.file, t.span, format!("expected {n} components"))
            .with_help(format!("write {n} components {names}")),
    ))
}

fn eval_vector_tuple(db: &mut Db, memo: &mut Memo, cx: Cx, t: &Node<ast::Tuple>, what: &str) -> Ev<Vec3> {
    arity(db, cx, t, 3, what, "(x, y, z)")?;
    let mut out = [0.0; 3];
    let mut bad = false;
    for (i, item) in t.items.iter().enumerate() {
        match eval_scalar(db, memo, cx, item, Kind::Length) {
            Ok(v) => out[i] = v,
            Err(_) => bad = true,
        }
    }
    if bad { Err(Fail::Bad) } else { Ok(out) }
}

fn eval_direction_tuple(db: &mut Db, cx: Cx, t: &Node<ast::Tuple>) -> Ev<Vec3> {
    arity(db, cx, t, 3, "a direction", "(x, y, z)")?;
    let mut out = [0.0; 3];
    for (i, item) in t.items.iter().enumerate() {
        match &item.node {
            Scalar::Quantity(q) if q.unit.is_none() => out[i] = number(db, cx, &q.number)?,
            _ => {
                return Err(fail(
                    db,
                    cx,
                    Diagnostic::new(Code::TypeMismatch, "a direction's components are plain numbers")
                        .with_primary(cx.file, item.span, "expected a unitless number")
                        .with_help("directions have no units: write e.g. `(1, 0, -1)` (it is normalised)"),
                ));
            }
        }
    }
    // Scale first: `(1e308, 1e308, 0)` is a direction, not an overflow to "zero".
    let m = out.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let scaled = if m > 0.0 { out.map(|x| x / m) } else { out };
    unit(scaled).ok_or_else(|| {
        fail(
            db,
            cx,
            Diagnostic::new(Code::InvalidValue, "a zero direction points nowhere")
                .with_primary(cx.file, t.span, "all components are zero")
                .with_help("give a non-zero direction such as `(0, 0, -1)` or `down`"),
        )
    })
}

/// A vector expression (tuple of lengths or a vector const).
pub(crate) fn eval_vector(db: &mut Db, memo: &mut Memo, cx: Cx, v: &Node<ast::VectorExpr>) -> Ev<Vec3> {
    match &v.node {
        ast::VectorExpr::Tuple(t) => eval_vector_tuple(db, memo, cx, &Node::new(t.clone(), v.span), "a vector"),
        ast::VectorExpr::Name { negated, name } => {
            let (d, value) = const_of(db, memo, cx, name, "a vector")?;
            match value {
                Value::Vector(a) => Ok(if *negated { a.map(|x| -x) } else { a }),
                ref other => {
                    let f = mismatch(db, cx, name, d, "a vector", other, Code::TypeMismatch);
                    if matches!(other, Value::Direction(_))
                        && cx.report
                        && let Some(last) = db.diagnostics.last_mut()
                    {
                        last.help = Some(
                            "a unitless tuple is a direction; give lengths to make it a vector, e.g. `(0, 0, 10 cm)`"
                                .into(),
                        );
                    }
                    Err(f)
                }
            }
        }
    }
}

// ------------------------------------------------------------------------------------------ directions

/// A unit direction in `base`.
pub(crate) fn eval_direction(db: &mut Db, memo: &mut Memo, cx: Cx, d: &Node<Direction>) -> Ev<Vec3> {
    match &d.node {
        Direction::Axis { negative, axis, .. } => {
            let mut v = match axis {
                ast::AxisName::X => [1.0, 0.0, 0.0],
                ast::AxisName::Y => [0.0, 1.0, 0.0],
                ast::AxisName::Z => [0.0, 0.0, 1.0],
            };
            if *negative {
                v = v.map(|x| -x);
            }
            Ok(v)
        }
        Direction::Word(w) => Ok(w.vector()),
        Direction::Tuple(t) => eval_direction_tuple(db, cx, &Node::new(t.clone(), d.span)),
        Direction::Named(name) => {
            let (decl, value) = const_of(db, memo, cx, name, "a direction")?;
            match value {
                Value::Direction(v) => Ok(v),
                ref other => Err(mismatch(db, cx, name, decl, "a direction", other, Code::TypeMismatch)),
            }
        }
    }
}

// ------------------------------------------------------------------------------------------ orientations

/// An orientation constraint.
pub(crate) fn eval_orientation(db: &mut Db, memo: &mut Memo, cx: Cx, o: &Node<AstOrientation>) -> Ev<Orientation> {
    match &o.node {
        AstOrientation::Pointing { direction, yaw } => {
            let d = eval_direction(db, memo, cx, direction)?;
            match yaw {
                None => Ok(Orientation::Axis { axis: d }),
                Some(y) => {
                    let a = eval_scalar(db, memo, cx, y, Kind::Angle)?;
                    Ok(Orientation::Fixed { quaternion: quat_array(&geometry::pointing(d, a)) })
                }
            }
        }
        AstOrientation::Rpy(t) => {
            arity(db, cx, t, 3, "`rpy`", "(roll, pitch, yaw)")?;
            let mut a = [0.0; 3];
            for (i, item) in t.items.iter().enumerate() {
                a[i] = eval_scalar(db, memo, cx, item, Kind::Angle)?;
            }
            Ok(Orientation::Fixed { quaternion: quat_array(&geometry::rpy(a[0], a[1], a[2])) })
        }
        AstOrientation::Quat(t) => {
            arity(db, cx, t, 4, "`quat`", "(x, y, z, w)")?;
            let mut q = [0.0; 4];
            for (i, item) in t.items.iter().enumerate() {
                match &item.node {
                    Scalar::Quantity(qq) if qq.unit.is_none() => q[i] = number(db, cx, &qq.number)?,
                    _ => {
                        return Err(fail(
                            db,
                            cx,
                            Diagnostic::new(Code::TypeMismatch, "a quaternion's components are plain numbers")
                                .with_primary(cx.file, item.span, "expected a unitless number")
                                .with_help("write `quat (x, y, z, w)` with four numbers"),
                        ));
                    }
                }
            }
            let n = (q.iter().map(|x| x * x).sum::<f64>()).sqrt();
            if !(n.is_finite() && n > 1e-9) {
                return Err(fail(
                    db,
                    cx,
                    Diagnostic::new(Code::InvalidValue, "a zero quaternion is no rotation")
                        .with_primary(cx.file, t.span, "all components are zero")
                        .with_help("the identity is `quat (0, 0, 0, 1)`; pointing down is `quat (1, 0, 0, 0)`"),
                ));
            }
            if (n - 1.0).abs() > 1e-3 && cx.report {
                let normal: Vec<String> = q.iter().map(|x| format!("{}", (x / n * 1e4).round() / 1e4)).collect();
                db.report(
                    Diagnostic::new(
                        Code::QuaternionNotNormalised,
                        format!("this quaternion has length {:.4}, not 1", n),
                    )
                    .with_primary(cx.file, t.span, "normalised to unit length")
                    .with_help(format!("write the unit quaternion `quat ({})`", normal.join(", "))),
                );
            }
            let mut u = q.map(|x| x / n);
            if u[3] < 0.0 {
                u = u.map(|x| -x);
            }
            Ok(Orientation::Fixed { quaternion: u })
        }
        AstOrientation::Named(name) => {
            let (d, value) = const_of(db, memo, cx, name, "an orientation")?;
            match value {
                Value::Orientation(o) => Ok(o),
                ref other => Err(mismatch(db, cx, name, d, "an orientation", other, Code::TypeMismatch)),
            }
        }
    }
}

// ------------------------------------------------------------------------------------------ positions

/// Named points of the table.
pub(crate) const TABLE_MEMBERS: &[&str] = &["center", "near_edge", "far_edge", "left_edge", "right_edge"];

/// A table point (top surface), and whether it is an edge.
pub(crate) fn table_point(table: &Table, member: Option<&str>) -> Option<Vec3> {
    let [cx, cy, cz] = table.top_center;
    let [depth, width] = table.size;
    Some(match member {
        None | Some("center") => [cx, cy, cz],
        Some("near_edge") => [cx - depth / 2.0, cy, cz],
        Some("far_edge") => [cx + depth / 2.0, cy, cz],
        Some("left_edge") => [cx, cy + width / 2.0, cz],
        Some("right_edge") => [cx, cy - width / 2.0, cz],
        Some(_) => return None,
    })
}

fn eval_table(db: &mut Db, cx: Cx, t: &ast::TableRef, span: Span) -> Ev<Vec3> {
    let member = t.member.as_ref().map(|m| m.node.as_str());
    match table_point(cx.table, member) {
        Some(p) => Ok(p),
        None => {
            let m = t.member.as_ref().map_or(Span::point(span.end), |m| m.span);
            let written = member.unwrap_or("");
            let mut d = Diagnostic::new(Code::UnknownName, format!("the table has no point `{written}`")).with_primary(
                cx.file,
                m,
                "unknown table point",
            );
            d = match did_you_mean(written, TABLE_MEMBERS.iter().copied()) {
                Some(s) => d.with_help(format!("did you mean `table.{s}`? The table points are {}", members_list())),
                None => d.with_help(format!("the table points are {}", members_list())),
            };
            Err(fail(db, cx, d))
        }
    }
}

fn members_list() -> String {
    TABLE_MEMBERS.iter().map(|m| format!("`table.{m}`")).collect::<Vec<_>>().join(", ")
}

/// A position (and the orientation a named pose carries).
pub(crate) fn eval_position(db: &mut Db, memo: &mut Memo, cx: Cx, p: &Node<ast::Position>) -> Ev<PoseVal> {
    let base = &p.base;
    let mut value = match &base.node {
        PosBase::Literal { tuple, frame } => {
            let v = eval_vector_tuple(db, memo, cx, tuple, "a position")?;
            match frame.as_ref().map(|f| f.node) {
                Some(ast::FrameName::Table) => {
                    PoseVal { position: add_scaled(cx.table.top_center, v, 1.0), orientation: None }
                }
                _ => PoseVal { position: v, orientation: None },
            }
        }
        PosBase::Gripper(a) => {
            let arm = a.arm();
            if cx.in_start {
                return Err(fail(
                    db,
                    cx,
                    Diagnostic::new(
                        Code::TypeMismatch,
                        format!("`{}` has no position before the strategy starts", a.as_str()),
                    )
                    .with_primary(cx.file, base.span, "the grippers are placed by this statement")
                    .with_help("give start poses in `base`, in `table` or as named poses"),
                ));
            }
            let position = match cx.grippers {
                None => [0.0; 3],
                Some(g) => (*g.get(arm)).ok_or(Fail::Bad)?,
            };
            PoseVal { position, orientation: None }
        }
        PosBase::Table(t) => PoseVal { position: eval_table(db, cx, t, base.span)?, orientation: None },
        PosBase::Home => eval_home(db, memo, cx, base.span)?,
        PosBase::Named(name) => {
            let d = resolve(db, cx, name, Want::Pose)?;
            eval_named_pose(db, memo, cx, d, name.span)?
        }
    };
    let mut bad = false;
    for o in &p.offsets {
        match eval_vector(db, memo, cx, &o.vector) {
            Ok(v) => value.position = add_scaled(value.position, v, if o.negative { -1.0 } else { 1.0 }),
            Err(Fail::NoHome(a)) => return Err(Fail::NoHome(a)),
            Err(Fail::Bad) => bad = true,
        }
    }
    if bad { Err(Fail::Bad) } else { Ok(value) }
}

fn eval_home(db: &mut Db, memo: &mut Memo, cx: Cx, span: Span) -> Ev<PoseVal> {
    let Some(arm) = cx.arm else {
        // Checking a definition on its own: the arm is not known yet.
        return Ok(PoseVal { position: [0.0; 3], orientation: None });
    };
    match db.file(cx.file).homes[arm as usize] {
        Some(h) => eval_named_pose(db, memo, cx, h, span),
        None if db.file(cx.file).homes_uncertain => Err(Fail::Bad),
        None if cx.report => {
            let d = no_home(db, cx.file, arm, span);
            db.report(d);
            Err(Fail::Bad)
        }
        None => Err(Fail::NoHome(arm)),
    }
}

/// `E0201` for a missing `home ARM`, at `span` in `file`.
pub(crate) fn no_home(db: &Db, file: FileId, arm: Arm, span: Span) -> Diagnostic {
    let name = db.sources.get(file).map(|f| f.name().to_string()).unwrap_or_default();
    Diagnostic::new(Code::UnknownName, format!("the {arm} arm has no home pose"))
        .with_primary(file, span, format!("`home` for the {arm} arm"))
        .with_help(format!(
            "define `home {arm} = POSE` in `{name}` or a module it imports, or give the pose explicitly"
        ))
}

/// A named pose (or a `home`), evaluated silently in its own file for the context's arm.
fn eval_named_pose(db: &mut Db, memo: &mut Memo, cx: Cx, d: DeclId, via: Span) -> Ev<PoseVal> {
    if !memo.enter(db, d, Some((cx.file, via))) {
        return Err(Fail::Bad);
    }
    let file = db.decl(d).file;
    let value = with_decl(db, d, |k| match k {
        DeclKind::Pose { value, .. } | DeclKind::Home { value, .. } => Some(value.clone()),
        _ => None,
    })
    .flatten();
    let result = match value {
        Some(v) => eval_pose(db, memo, cx.in_file(file).silent(), &v),
        None => Err(Fail::Bad),
    };
    memo.leave(d);
    result
}

/// A pose expression: its position, and its orientation when it has one.
pub(crate) fn eval_pose(db: &mut Db, memo: &mut Memo, cx: Cx, p: &Node<ast::PoseExpr>) -> Ev<PoseVal> {
    let pos = eval_position(db, memo, cx, &p.position);
    let orient = match &p.orientation {
        Some(o) => eval_orientation(db, memo, cx, o).map(Some),
        None => Ok(None),
    };
    let mut v = pos?;
    if let Some(o) = orient? {
        v.orientation = Some(o);
    }
    Ok(v)
}

// ------------------------------------------------------------------------------------------ tunes

pub(crate) fn eval_tune_body(db: &mut Db, memo: &mut Memo, cx: Cx, body: &Node<ast::TuneBody>) -> Ev<TuneVal> {
    let mut t = TuneVal::default();
    let mut bad = false;
    if let Some(base) = &body.base {
        let d = resolve(db, cx, base, Want::Tune)?;
        match decl_value(db, memo, d, Some((cx.file, base.span))) {
            Some(Value::Tune(v)) => t = v,
            _ => bad = true,
        }
    }
    for c in &body.clauses {
        let r: Ev<()> = match &c.node {
            ast::TuneClause::Pick(p) => eval_pick(db, memo, cx, p).map(|f| t.pick = Some(f)),
            ast::TuneClause::Search(m) => eval_region(db, memo, cx, m, "the search radius", "a per-axis search region")
                .map(|v| t.search = Some(v)),
            ast::TuneClause::Max(m) => {
                eval_region(db, memo, cx, m, "the max correction", "a per-axis max correction").map(|v| t.max = Some(v))
            }
            ast::TuneClause::Offset(v) => eval_vector(db, memo, cx, v).map(|v| t.offset = Some(v)),
        };
        if r.is_err() {
            bad = true;
        }
    }
    if bad { Err(Fail::Bad) } else { Ok(t) }
}

/// The feature names `pick` accepts.
const FEATURES: [&str; 4] = ["nearest", "lowest", "extreme", "corner"];

/// `pick FEATURE [DIRECTION]`.
fn eval_pick(db: &mut Db, memo: &mut Memo, cx: Cx, p: &Node<ast::Pick>) -> Ev<Feature> {
    let name = &p.node.feature;
    let unknown = |db: &mut Db, message: String, label: &str, help: String| {
        fail(
            db,
            cx,
            Diagnostic::new(Code::UnknownFeature, message).with_primary(cx.file, name.span, label).with_help(help),
        )
    };
    match (name.node.as_str(), &p.node.direction) {
        ("nearest", None) => Ok(Feature::Nearest),
        ("lowest", None) => Ok(Feature::Lowest),
        ("corner", None) => Ok(Feature::Corner),
        ("extreme", Some(d)) => eval_direction(db, memo, cx, d).map(|direction| Feature::Extreme { direction }),
        ("extreme", None) => Err(unknown(
            db,
            "`pick extreme` needs a direction".into(),
            "extreme along what?",
            "say which way, e.g. `pick extreme -y` (the point furthest towards the right arm)".into(),
        )),
        ("nearest" | "lowest" | "corner", Some(d)) => Err(fail(
            db,
            cx,
            Diagnostic::new(Code::UnknownFeature, format!("`pick {}` takes no direction", name.node))
                .with_primary(cx.file, d.span, "not used")
                .with_help("only `extreme` takes a direction; remove it, or write `pick extreme DIRECTION`"),
        )),
        (other, _) => {
            let help = match did_you_mean(other, FEATURES.into_iter()) {
                Some(s) => format!(
                    "did you mean `{s}`? The features are `nearest`, `lowest`, `corner` and `extreme DIRECTION`"
                ),
                None => "the features are `nearest`, `lowest`, `corner` and `extreme DIRECTION`".to_string(),
            };
            Err(unknown(db, format!("unknown grasp feature `{other}`"), "not a feature", help))
        }
    }
}

/// A radius or a per-axis box (`search`, `max`), every part positive.
fn eval_region(
    db: &mut Db,
    memo: &mut Memo,
    cx: Cx,
    m: &Node<ast::MaxValue>,
    what: &'static str,
    what_box: &'static str,
) -> Ev<Correction> {
    match &m.node {
        ast::MaxValue::Scalar(s) => {
            let s = Node::new(s.clone(), m.span);
            eval_positive(db, memo, cx, &s, Kind::Length, what, false).map(|radius| Correction::Sphere { radius })
        }
        ast::MaxValue::Tuple(tu) => {
            let tu = Node::new(tu.clone(), m.span);
            eval_vector_tuple(db, memo, cx, &tu, what_box).and_then(|v| {
                if v.iter().all(|x| *x > 0.0) {
                    Ok(Correction::Box { half_extents: v })
                } else {
                    Err(fail(
                        db,
                        cx,
                        Diagnostic::new(Code::InvalidValue, format!("every part of {what_box} must be more than zero"))
                            .with_primary(cx.file, m.span, "a limit is zero or negative")
                            .with_help("give a positive limit per axis, e.g. `(30 cm, 30 cm, 30 cm)`"),
                    ))
                }
            })
        }
    }
}

/// Completes a tune for a grasp: a search region is required; `max` defaults to it.
pub(crate) fn finish_tune(db: &mut Db, cx: Cx, t: &TuneVal, span: Span) -> Ev<FineTune> {
    let Some(search) = t.search else {
        return Err(fail(
            db,
            cx,
            Diagnostic::new(Code::InvalidValue, "this fine-tune has no search radius")
                .with_primary(cx.file, span, "no `search`")
                .with_help("add `search 5 cm` (only cloud points that close to the designed point count)"),
        ));
    };
    let max_correction = t.max.unwrap_or(search);
    let offset = t.offset.unwrap_or([0.0; 3]);
    use crate::bounds::{MAX_ENVELOPE, MAX_OFFSET, MAX_SEARCH_RADIUS};
    let widest =
        |e: &Correction| crate::plan::Envelope::from(*e).half_extents().iter().fold(0.0, |m: f64, h| m.max(*h));
    let reach = widest(&max_correction);
    let worst_offset = offset.iter().fold(0.0, |m: f64, x| m.max(x.abs()));
    let problem = if widest(&search) > MAX_SEARCH_RADIUS {
        let what = match search {
            Correction::Sphere { .. } => "the search radius",
            Correction::Box { .. } => "the search box's largest half extent",
        };
        Some(format!(
            "{what} {} is larger than drape accepts ({})",
            fmt_si(widest(&search), Kind::Length),
            fmt_si(MAX_SEARCH_RADIUS, Kind::Length)
        ))
    } else if reach > MAX_ENVELOPE {
        let what = if t.max.is_some() {
            "the max correction"
        } else {
            "the max correction (the search region, as no `max` is given)"
        };
        Some(format!(
            "{what} {} is larger than the {} envelope drape verifies",
            fmt_si(reach, Kind::Length),
            fmt_si(MAX_ENVELOPE, Kind::Length)
        ))
    } else if worst_offset > MAX_OFFSET {
        Some(format!(
            "the offset {} is larger than drape accepts ({})",
            fmt_si(worst_offset, Kind::Length),
            fmt_si(MAX_OFFSET, Kind::Length)
        ))
    } else {
        None
    };
    if let Some(message) = problem {
        return Err(fail(
            db,
            cx,
            Diagnostic::new(Code::InvalidValue, message)
                .with_primary(cx.file, span, "this fine-tune")
                .with_help("the thesis's rule is `search 30 cm max (30 cm, 30 cm, 30 cm)`; most grasps need a few cm"),
        ));
    }
    Ok(FineTune { feature: t.pick.unwrap_or_default(), search, max_correction, offset })
}

/// `W0301` when the max correction can never matter.
pub(crate) fn warn_useless_max(db: &mut Db, cx: Cx, t: &TuneVal, span: Span) {
    let (Some(search), Some(max)) = (t.search, t.max) else { return };
    // Corrections are bounded by the search region: a max that contains all of it never applies.
    let bound = |c: &Correction| match *c {
        Correction::Sphere { radius } => [radius; 3],
        Correction::Box { half_extents } => half_extents,
    };
    let (s, m) = (bound(&search), bound(&max));
    let useless = match (search, max) {
        (Correction::Sphere { radius: rs }, Correction::Sphere { radius: rm }) => rm > rs,
        (Correction::Sphere { radius: rs }, Correction::Box { half_extents }) => half_extents.iter().all(|h| *h > rs),
        (Correction::Box { half_extents: h }, Correction::Sphere { radius }) => radius > crate::geometry::norm(h),
        _ => (0..3).all(|i| m[i] > s[i]),
    };
    if useless && cx.report {
        db.report(
            Diagnostic::new(
                Code::MaxExceedsSearch,
                "the max correction is larger than the search radius, so it never applies",
            )
            .with_primary(
                cx.file,
                span,
                match search {
                    Correction::Sphere { radius } => format!("search radius {} m", round3(radius)),
                    Correction::Box { half_extents: h } => {
                        format!("search region +-({}, {}, {}) m", round3(h[0]), round3(h[1]), round3(h[2]))
                    }
                },
            )
            .with_help(
                "only points within the search radius are candidates: make `max` smaller than `search`, or swap them",
            ),
        );
    }
}

// ------------------------------------------------------------------------------------------ definitions

/// Checks every declaration of a file where it is written.
pub(crate) fn check_file_decls(db: &mut Db, memo: &mut Memo, file: FileId) {
    let Some(ast) = db.file(file).ast.clone() else { return };
    let table = table_of(db, file);
    let cx = Cx { file, grippers: None, arm: None, report: true, table: &table, in_start: false };
    let ids: HashMap<usize, DeclId> =
        db.decls.iter().enumerate().filter(|(_, d)| d.file == file).map(|(i, d)| (d.item, DeclId(i as u32))).collect();
    for (i, item) in ast.items.iter().enumerate() {
        let Item::Decl(decl) = &item.node else { continue };
        let id = ids.get(&i).copied();
        match &decl.kind.node {
            DeclKind::Pose { value, .. } => {
                if let Some(id) = id
                    && memo.enter(db, id, None)
                {
                    let _ = eval_pose(db, memo, cx, value);
                    memo.leave(id);
                }
            }
            DeclKind::Home { arm, value } => {
                if let Some(id) = id
                    && memo.enter(db, id, None)
                {
                    let _ = eval_pose(db, memo, cx.for_arm(arm.node.arm()), value);
                    memo.leave(id);
                }
            }
            DeclKind::Const { .. } => {
                if let Some(id) = id {
                    decl_value(db, memo, id, None);
                }
            }
            DeclKind::Tune { body, .. } => {
                if let Some(id) = id
                    && let Some(Value::Tune(t)) = decl_value(db, memo, id, None)
                {
                    warn_useless_max(db, cx, &t, body.span);
                }
            }
            DeclKind::Garment { fields, .. } => {
                let mut seen: HashMap<&str, Span> = HashMap::new();
                for f in fields {
                    if let Some(first) = seen.insert(&f.name.node, f.name.span) {
                        db.report(
                            Diagnostic::new(Code::DuplicateDefinition, format!("`{}` is given twice", f.name.node))
                                .with_primary(file, f.name.span, "given again here")
                                .with_secondary(file, first, "first given here")
                                .with_help("keep one of them"),
                        );
                        continue;
                    }
                    match f.name.node.as_str() {
                        name @ ("max_stretch" | "release_height") => {
                            let _ = eval_positive(db, memo, cx, &f.value, Kind::Length, name, false);
                        }
                        other => {
                            let mut d =
                                Diagnostic::new(Code::UnknownName, format!("garment blocks have no field `{other}`"))
                                    .with_primary(file, f.name.span, "unknown field");
                            d = match did_you_mean(other, GARMENT_FIELDS.iter().copied()) {
                                Some(s) => d.with_help(format!("did you mean `{s}`?")),
                                None => d.with_help(format!("the fields are: {}", GARMENT_FIELDS.join(", "))),
                            };
                            db.report(d);
                        }
                    }
                }
            }
            DeclKind::Routine { body, .. } => {
                crate::lower::check_routine(db, memo, file, &table, body);
                if let Some(id) = id {
                    crate::lower::routine_cycles(db, memo, id);
                }
            }
            DeclKind::Strategy { .. } => {}
        }
    }
}

/// Fields of a `garment` block.
pub(crate) const GARMENT_FIELDS: &[&str] = &["max_stretch", "release_height"];

/// A length field of a garment block (`max_stretch`, `release_height`), silently (it is checked
/// where it is written), and the field's span.
pub(crate) fn garment_length(db: &mut Db, memo: &mut Memo, d: DeclId, name: &str) -> Option<(f64, Span)> {
    let file = db.decl(d).file;
    let fields = with_decl(db, d, |k| match k {
        DeclKind::Garment { fields, .. } => Some(fields.clone()),
        _ => None,
    })
    .flatten()?;
    let table = table_of(db, file);
    let cx = Cx { file, grippers: None, arm: None, report: false, table: &table, in_start: false };
    let f = fields.iter().find(|f| f.name.node == name)?;
    eval_scalar(db, memo, cx, &f.value, Kind::Length).ok().filter(|v| *v > 0.0).map(|v| (v, f.span))
}
