//! Consts, scalars, vectors, directions, orientations and tunes. One file because they are one
//! recursion: a `const` or `tune` is evaluated where it is first named, and its value may name
//! others.

use drape_grammar::ast::{self, ConstExpr, DeclKind, Direction, Orientation as AstOrientation, Scalar};
use drape_grammar::diagnostics::{Code, Diagnostic, FileId};
use drape_grammar::{Node, Span};

use super::context::{
    Cx, Ev, Fail, Memo, TuneVal, Value, Want, arity, bounded, fail, fmt_si, number, resolve, table_of, unit_of,
    with_decl,
};
use crate::front::db::{Db, DeclId};
use crate::front::suggest::did_you_mean;
use crate::geometry::{self, quat_array, unit};
use crate::ir::{Correction, Feature, Orientation, Vec3};
use crate::units::Kind;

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

// ------------------------------------------------------------------------------------------ tuples

pub(crate) fn eval_vector_tuple(db: &mut Db, memo: &mut Memo, cx: Cx, t: &Node<ast::Tuple>, what: &str) -> Ev<Vec3> {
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
const FEATURES: [&str; 5] = ["nearest", "lowest", "extreme", "corner", "learned_corner"];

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
        ("learned_corner", None) => Ok(Feature::LearnedCorner),
        ("extreme", Some(d)) => eval_direction(db, memo, cx, d).map(|direction| Feature::Extreme { direction }),
        ("extreme", None) => Err(unknown(
            db,
            "`pick extreme` needs a direction".into(),
            "extreme along what?",
            "say which way, e.g. `pick extreme -y` (the point furthest towards the right arm)".into(),
        )),
        ("nearest" | "lowest" | "corner" | "learned_corner", Some(d)) => Err(fail(
            db,
            cx,
            Diagnostic::new(Code::UnknownFeature, format!("`pick {}` takes no direction", name.node))
                .with_primary(cx.file, d.span, "not used")
                .with_help("only `extreme` takes a direction; remove it, or write `pick extreme DIRECTION`"),
        )),
        (other, _) => {
            let help = match did_you_mean(other, FEATURES.into_iter()) {
                Some(s) => format!(
                    "did you mean `{s}`? The features are `nearest`, `lowest`, `corner`, `learned_corner` and `extreme DIRECTION`"
                ),
                None => "the features are `nearest`, `lowest`, `corner`, `learned_corner` and `extreme DIRECTION`"
                    .to_string(),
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
