//! Gripper state and library rules: simulating a strategy's designed poses step by step, and
//! building its checked IR.

use std::collections::{HashMap, HashSet};

use drape_core::{Arm, StrategyId};
use drape_grammar::ast::{self, Arms, DeclKind, GraspClause, Item, Motion, SlideClause, Stmt, StretchAmount};
use drape_grammar::diagnostics::{Code, Diagnostic, FileId};
use drape_grammar::{Node, Span};
use drape_robot::Table;

use crate::check::{Binding, Category, Db, DeclId};
use crate::eval::{
    self, Cx, Ev, Fail, Memo, PoseVal, TABLE_MEMBERS, Want, eval_direction, eval_orientation, eval_pose, eval_position,
    eval_positive, eval_tune_body, eval_vector, finish_tune, no_home, round3, warn_useless_max,
};
use crate::geometry::{add_scaled, dot, norm, sub};
use crate::ir::{
    Action, Approach, ArmMotion, ArmPose, ArmState, CheckedStrategy, GarmentLimits, Grasp, Move, Orientation, PerArm,
    Retreat, Segment, Slide, SlidePath, SourceRef, StartState, Step, Stretch, TableEdge, Vec3,
};
use crate::units::Kind;

/// The last gripper may open at most this far above the table top (and over it), unless the
/// shape's `garment` block gives its own `release_height`.
pub const RELEASE_HEIGHT: f64 = 0.05;

/// Where an arm's holding state began, for secondary labels.
#[derive(Debug, Clone)]
struct Origin {
    at: SourceRef,
    what: String,
}

#[derive(Debug, Clone)]
struct Sim {
    pos: PerArm<Option<Vec3>>,
    orient: PerArm<Orientation>,
    holding: PerArm<bool>,
    origin: PerArm<Origin>,
}

struct Lowerer<'a, 'l> {
    db: &'a mut Db<'l>,
    memo: &'a mut Memo,
    table: Table,
    /// `None` while checking a routine on its own (types only).
    sim: Option<Sim>,
    /// max_stretch, the garment block's file and the field's span.
    max_stretch: Option<(f64, FileId, Span)>,
    /// The garment block's release_height, its file and the field's span.
    release_height: Option<(f64, FileId, Span)>,
    shape: Option<drape_core::Shape>,
    steps: Vec<Step>,
    calls: Vec<SourceRef>,
    routines: Vec<DeclId>,
    /// Every value of every step is known, so the IR can be built.
    complete: bool,
    stretch_warned: bool,
}

fn arms_of(a: Arms) -> Vec<Arm> {
    match a {
        Arms::One(a) => vec![a.arm()],
        Arms::Both => vec![Arm::Left, Arm::Right],
    }
}

fn both<T: Copy>(v: T) -> PerArm<T> {
    PerArm { left: v, right: v }
}

fn fmt_point(p: Vec3) -> String {
    format!("({}, {}, {}) m", round3(p[0]), round3(p[1]), round3(p[2]))
}

impl<'a, 'l> Lowerer<'a, 'l> {
    fn new(db: &'a mut Db<'l>, memo: &'a mut Memo, table: Table) -> Lowerer<'a, 'l> {
        Lowerer {
            db,
            memo,
            table,
            sim: None,
            max_stretch: None,
            release_height: None,
            shape: None,
            steps: Vec::new(),
            calls: Vec::new(),
            routines: Vec::new(),
            complete: true,
            stretch_warned: false,
        }
    }

    /// Adds the routine call sites (innermost last) as secondary labels.
    fn in_context(&self, mut d: Diagnostic) -> Diagnostic {
        for (i, call) in self.calls.iter().enumerate().rev() {
            let label = if i + 1 == self.calls.len() { "in the routine called here" } else { "called from here" };
            d = d.with_secondary(call.file, call.span, label);
        }
        d
    }

    fn rule(&mut self, d: Diagnostic) {
        let d = self.in_context(d);
        self.db.report(d);
        self.complete = false;
    }

    /// Reports a broken rule after which the lowered strategy is still whole (a release too high,
    /// a stretch too far): it is never planned, but its kinematic checks still run, so that one
    /// `drape check` shows every problem.
    fn rule_kept_whole(&mut self, d: Diagnostic) {
        let d = self.in_context(d);
        self.db.report(d);
    }

    /// Reports a missing `home` found while evaluating silently.
    fn handle<T>(&mut self, r: Ev<T>, file: FileId, span: Span, report: bool) -> Option<T> {
        match r {
            Ok(v) => Some(v),
            Err(Fail::NoHome(arm)) => {
                if report {
                    let d = no_home(self.db, file, arm, span);
                    self.db.report(d);
                }
                self.complete = false;
                None
            }
            Err(Fail::Bad) => {
                self.complete = false;
                None
            }
        }
    }

    fn source(file: FileId, span: Span) -> SourceRef {
        SourceRef { file, span }
    }

    fn push_step(&mut self, action: Option<Action>, file: FileId, span: Span) {
        let (Some(action), Some(sim)) = (action, &self.sim) else {
            self.complete = false;
            return;
        };
        let mut after =
            both(ArmState { pose: ArmPose { position: [0.0; 3], orientation: Orientation::Free }, holding: false });
        for arm in Arm::BOTH {
            let Some(p) = *sim.pos.get(arm) else {
                self.complete = false;
                return;
            };
            *after.get_mut(arm) = ArmState {
                pose: ArmPose { position: p, orientation: *sim.orient.get(arm) },
                holding: *sim.holding.get(arm),
            };
        }
        self.steps.push(Step { action, source: Self::source(file, span), called_from: self.calls.clone(), after });
    }

    /// The distance between the grippers, when both are known.
    fn separation(&self) -> Option<f64> {
        let sim = self.sim.as_ref()?;
        Some(norm(sub(sim.pos.left?, sim.pos.right?)))
    }

    /// The over-stretch rule, after a step that moves arms while both hold: reported where the
    /// distance grows past the garment's limit (not again at later steps that keep it).
    fn check_stretch(&mut self, file: FileId, span: Span, before: Option<f64>) {
        let Some(sim) = &self.sim else { return };
        if !(sim.holding.left && sim.holding.right) {
            return;
        }
        let (Some(d), Some((max, gfile, gspan))) = (self.separation(), self.max_stretch) else {
            return;
        };
        let grew = before.is_none_or(|b| d > b + 1e-9);
        if d > max + 1e-9 && grew {
            let shape = self.shape.map(|s| s.to_string()).unwrap_or_default();
            self.rule_kept_whole(
                Diagnostic::new(
                    Code::OverStretch,
                    format!(
                        "the grippers end {} m apart, more than the {shape}'s max_stretch of {} m",
                        round3(d),
                        round3(max)
                    ),
                )
                .with_primary(file, span, "pulls the garment too far apart")
                .with_secondary(gfile, gspan, "the limit is set here")
                .with_help("stretch less (the distance between the grippers counts, in every direction)"),
            );
        }
    }

    /// After a statement that could not be evaluated, the arms it moves are somewhere unknown:
    /// later position checks on them are skipped rather than reported from a stale position.
    fn poison(&mut self, arms: &[Arm]) {
        self.complete = false;
        if let Some(sim) = &mut self.sim {
            for a in arms {
                *sim.pos.get_mut(*a) = None;
            }
        }
    }

    fn origin_label(&self, arm: Arm) -> Option<(SourceRef, String)> {
        self.sim.as_ref().map(|s| {
            let o = s.origin.get(arm);
            (o.at, o.what.clone())
        })
    }

    // -------------------------------------------------------------------- statements

    fn stmt(&mut self, file: FileId, s: &Node<Stmt>, report: bool) {
        let grippers = self.sim.as_ref().map(|s| s.pos);
        let before = self.separation();
        let table = self.table.clone();
        let cx = Cx { file, grippers: grippers.as_ref(), arm: None, report, table: &table, in_start: false };
        match &s.node {
            Stmt::Start { .. } => {
                if report {
                    let d =
                        Diagnostic::new(Code::MisplacedStart, "`start` can only be the first statement of a strategy")
                            .with_primary(file, s.span, "not the first statement of a strategy")
                            .with_help("keep one `start` at the top of the strategy; use `move` to change poses later");
                    self.db.report(d);
                }
                self.complete = false;
            }
            Stmt::Grasp { arm, at, clauses } => {
                let a = arm.node.arm();
                let target = eval_pose(self.db, self.memo, cx.for_arm(a), at);
                let target = self.handle(target, file, at.span, report);
                let mut approach = None;
                let mut retreat = None;
                let mut fine_tune = None;
                let mut ok = true;
                for c in clauses {
                    match &c.node {
                        GraspClause::Approach { from, distance } => {
                            let d = eval_direction(self.db, self.memo, cx, from);
                            let l = eval_positive(
                                self.db,
                                self.memo,
                                cx,
                                distance,
                                Kind::Length,
                                "the approach distance",
                                false,
                            );
                            match (d, l) {
                                (Ok(d), Ok(l)) => approach = Some((d, l)),
                                _ => ok = false,
                            }
                        }
                        GraspClause::Retreat { direction, distance } => {
                            let d = eval_direction(self.db, self.memo, cx, direction);
                            let l = eval_positive(
                                self.db,
                                self.memo,
                                cx,
                                distance,
                                Kind::Length,
                                "the retreat distance",
                                false,
                            );
                            match (d, l) {
                                (Ok(d), Ok(l)) => retreat = Some((d, l)),
                                _ => ok = false,
                            }
                        }
                        GraspClause::FineTune(body) => {
                            let t = eval_tune_body(self.db, self.memo, cx, body);
                            match t.and_then(|t| {
                                if !body.clauses.is_empty() {
                                    warn_useless_max(self.db, cx, &t, body.span);
                                }
                                finish_tune(self.db, cx, &t, body.span)
                            }) {
                                Ok(f) => fine_tune = Some(f),
                                Err(_) => ok = false,
                            }
                        }
                    }
                }
                if !ok {
                    self.complete = false;
                }
                let Some(sim) = &mut self.sim else { return };
                let was_holding = *sim.holding.get(a);
                let orientation = target.and_then(|t| t.orientation).unwrap_or(*sim.orient.get(a));
                let target_pose = target.map(|t| ArmPose { position: t.position, orientation });
                if was_holding {
                    let (at_ref, what) = self.origin_label(a).unwrap_or((Self::source(file, s.span), String::new()));
                    self.rule(
                        Diagnostic::new(
                            Code::GraspWhileHolding,
                            format!("{a} grasps while it already holds the garment"),
                        )
                        .with_primary(file, arm.span, format!("{a} is still closed on the garment"))
                        .with_secondary(at_ref.file, at_ref.span, what)
                        .with_help(format!("`release {a}` first, or grasp with {}", a.other())),
                    );
                }
                let Some(sim) = &mut self.sim else { return };
                let action = target_pose.map(|t| {
                    let approach = approach.map(|(from, distance)| Approach {
                        from,
                        distance,
                        pre_grasp: add_scaled(t.position, from, distance),
                    });
                    let retreat = retreat.map(|(direction, distance)| Retreat {
                        direction,
                        distance,
                        end: add_scaled(t.position, direction, distance),
                    });
                    Grasp { arm: a, target: t, approach, retreat, fine_tune }
                });
                *sim.pos.get_mut(a) = action.as_ref().map(|g| g.retreat.as_ref().map_or(g.target.position, |r| r.end));
                *sim.orient.get_mut(a) = orientation;
                *sim.holding.get_mut(a) = true;
                if !was_holding {
                    *sim.origin.get_mut(a) =
                        Origin { at: Self::source(file, s.span), what: format!("{a} grasped here") };
                }
                self.push_step(action.map(Action::Grasp), file, s.span);
                self.check_stretch(file, s.span, before);
            }
            Stmt::Release { arms } => {
                let which = arms_of(arms.node);
                let Some(sim) = &self.sim else { return };
                let held_before = sim.holding.left || sim.holding.right;
                let mut released = Vec::new();
                for a in &which {
                    let sim = self.sim.as_ref().map(|s| *s.holding.get(*a));
                    if sim == Some(false) {
                        let (at_ref, what) =
                            self.origin_label(*a).unwrap_or((Self::source(file, s.span), String::new()));
                        self.rule_kept_whole(
                            Diagnostic::new(Code::ReleaseWhileOpen, format!("{a} releases, but it holds nothing"))
                                .with_primary(file, arms.span, format!("{a} is already open"))
                                .with_secondary(at_ref.file, at_ref.span, what)
                                .with_help("release the arm that holds the garment, or remove this statement"),
                        );
                    } else {
                        released.push(*a);
                    }
                }
                let Some(sim) = &mut self.sim else { return };
                for a in &released {
                    *sim.holding.get_mut(*a) = false;
                    *sim.origin.get_mut(*a) =
                        Origin { at: Self::source(file, s.span), what: format!("{a} released here") };
                }
                let held_after = sim.holding.left || sim.holding.right;
                if held_before && !held_after {
                    for a in &released {
                        let Some(p) = self.sim.as_ref().and_then(|s| *s.pos.get(*a)) else { continue };
                        if let Some(problem) = self.off_table(p) {
                            let h = self.release_height();
                            let mut d = Diagnostic::new(
                                Code::GarmentDropped,
                                format!("the garment is dropped: {a}, the last gripper holding it, opens {problem}"),
                            )
                            .with_primary(file, s.span, format!("the garment falls from {}", fmt_point(p)))
                            .with_help(format!(
                                "lay the garment on the table first: `slide onto table.near_edge + (5 cm, 0, 2 cm)`, or move \
                                 the gripper over the table to at most {} cm above its top (z <= {} m)",
                                round3(h * 100.0),
                                round3(self.table.top_z() + h)
                            ));
                            // Too high, not beside the table: say where the height comes from.
                            let over = self.table.contains_xy(p[0], p[1]);
                            d = match (self.release_height, self.shape) {
                                _ if !over => d,
                                (Some((_, gfile, gspan)), _) => {
                                    d.with_secondary(gfile, gspan, "the release height is set here")
                                }
                                (None, Some(shape)) => d.with_note(format!(
                                    "if the {shape} already lies on the table from higher up (it hangs lower than the \
                                     gripper is high), say how high: `garment {shape} {{ release_height 10 cm }}`"
                                )),
                                (None, None) => d,
                            };
                            self.rule_kept_whole(d);
                        }
                    }
                }
                let action = (!released.is_empty()).then_some(Action::Release { arms: released });
                self.push_step(action, file, s.span);
            }
            Stmt::Stretch { amount, along, speed } => {
                let axis = eval_direction(self.db, self.memo, cx, along);
                let mut span_fraction = None;
                let value = match &amount.node {
                    StretchAmount::To(v) => {
                        eval_positive(self.db, self.memo, cx, v, Kind::Length, "the separation", false)
                            .map(|v| (true, v))
                    }
                    StretchAmount::ToSpan(pct) => {
                        let f = pct.node.parse::<f64>().ok().filter(|p| *p > 0.0 && *p <= 100.0).map(|p| p / 100.0);
                        match (f, self.max_stretch) {
                            (Some(f), Some((max, _, _))) => {
                                span_fraction = Some(f);
                                Ok((true, max))
                            }
                            // A routine checked on its own: the strategies that call it know the shape.
                            (Some(f), None) if self.shape.is_none() => {
                                span_fraction = Some(f);
                                Ok((true, 0.0))
                            }
                            (None, _) => {
                                self.db.report(
                                    Diagnostic::new(
                                        Code::InvalidValue,
                                        format!("{}% of the span is not a fraction of it", pct.node),
                                    )
                                    .with_primary(file, pct.span, "must be more than 0% and at most 100%")
                                    .with_help(
                                        "stretch to 80% of span: the grippers end at 80% of the cloth between them",
                                    ),
                                );
                                Err(crate::eval::Fail::Bad)
                            }
                            (Some(_), None) => {
                                let shape = self.shape.map_or_else(|| "this shape".to_string(), |s| s.to_string());
                                self.db.report(
                                    Diagnostic::new(
                                        Code::InvalidValue,
                                        format!("a span-relative stretch needs the {shape}'s max_stretch"),
                                    )
                                    .with_primary(file, amount.span, "how far apart may the grippers go?")
                                    .with_help(format!(
                                        "add `garment {shape} {{ max_stretch 95 cm }}` to the shared module: the runtime stretches at most that far"
                                    )),
                                );
                                Err(crate::eval::Fail::Bad)
                            }
                        }
                    }
                    StretchAmount::By(v) => {
                        eval_positive(self.db, self.memo, cx, v, Kind::Length, "the stretch distance", false)
                            .map(|v| (false, v))
                    }
                };
                let speed = self.speed(cx, speed.as_ref());
                let (Ok(axis), Ok((is_to, value)), Ok(speed)) = (axis, value, speed) else {
                    self.poison(&Arm::BOTH);
                    return;
                };
                if self.sim.is_none() {
                    return;
                }
                if !self.both_holding(file, s.span, "stretch") {
                    return;
                }
                if self.max_stretch.is_none() && !self.stretch_warned {
                    self.stretch_warned = true;
                    let shape = self.shape.map_or_else(|| "this shape".to_string(), |s| s.to_string());
                    let d = Diagnostic::new(
                        Code::UncheckedStretch,
                        format!("no `garment {shape}` block gives a max_stretch"),
                    )
                    .with_primary(file, s.span, "this stretch is not checked against the garment's size")
                    .with_help(format!(
                        "add `garment {shape} {{ max_stretch 95 cm }}` to the shared module (with its real size)"
                    ));
                    let d = self.in_context(d);
                    self.db.report(d);
                }
                let Some(sim) = &self.sim else { return };
                let (Some(l), Some(r)) = (sim.pos.left, sim.pos.right) else {
                    self.complete = false;
                    return;
                };
                let s0 = dot(sub(l, r), axis);
                if s0.abs() < 1e-4 {
                    self.rule(
                        Diagnostic::new(
                            Code::StretchAmbiguous,
                            "the grippers are level along the stretch axis, so \"apart\" is undefined",
                        )
                        .with_primary(
                            file,
                            along.span,
                            format!("both grippers at {} m along this axis", round3(dot(l, axis))),
                        )
                        .with_help(
                            "stretch along the axis the grippers are apart on, or move them apart along it first",
                        ),
                    );
                    return;
                }
                let current = s0.abs();
                // A span-relative stretch is designed to the middle of what it may reach: from
                // here to the garment's max_stretch (the runtime picks within that range).
                let max_separation = span_fraction.map(|_| value.max(current));
                let target = match max_separation {
                    Some(max) => (current + max) / 2.0,
                    None if is_to => value,
                    None => current + value,
                };
                if target < current - 1e-9 {
                    self.rule(
                        Diagnostic::new(
                            Code::StretchInward,
                            format!(
                                "the grippers are already {} m apart along this axis; stretching to {} m would bring them together",
                                round3(current),
                                round3(target)
                            ),
                        )
                        .with_primary(file, amount.span, "smaller than the current separation")
                        .with_help("give a larger separation, or use `move` to bring the arms together"),
                    );
                    return;
                }
                let half = (target - current) / 2.0;
                let (plus, minus) = if s0 > 0.0 { (Arm::Left, Arm::Right) } else { (Arm::Right, Arm::Left) };
                let Some(sim) = &mut self.sim else { return };
                let start = PerArm { left: l, right: r };
                let p_plus = add_scaled(*start.get(plus), axis, half);
                let p_minus = add_scaled(*start.get(minus), axis, -half);
                *sim.pos.get_mut(plus) = Some(p_plus);
                *sim.pos.get_mut(minus) = Some(p_minus);
                let mut motion = PerArm { left: Segment { start: l, end: l }, right: Segment { start: r, end: r } };
                motion.get_mut(plus).end = p_plus;
                motion.get_mut(minus).end = p_minus;
                let action = Action::Stretch(Stretch {
                    axis,
                    from_separation: current,
                    to_separation: target,
                    span_fraction,
                    max_separation,
                    speed,
                    motion,
                });
                self.push_step(Some(action), file, s.span);
                self.check_stretch(file, s.span, before);
            }
            Stmt::Slide { over, onto, clauses } => {
                let edge = match over {
                    None => Some(TableEdge::Near),
                    Some(t) => self.edge(cx, t),
                };
                let end = eval_position(self.db, self.memo, cx, onto);
                let end = self.handle(end, file, onto.span, report);
                let mut advance = None;
                let mut speed = Ok(None);
                let mut turn = None;
                for c in clauses {
                    match &c.node {
                        SlideClause::Advance(v) => {
                            match eval_positive(self.db, self.memo, cx, v, Kind::Length, "the advance", true) {
                                Ok(v) => advance = Some(v),
                                Err(_) => self.complete = false,
                            }
                        }
                        SlideClause::Speed(v) => speed = self.speed(cx, Some(v)),
                        SlideClause::Orientation(o) => match eval_orientation(self.db, self.memo, cx, o) {
                            Ok(o) => turn = Some(o),
                            Err(_) => self.complete = false,
                        },
                    }
                }
                let (Some(edge), Some(end), Ok(speed)) = (edge, end, speed) else {
                    self.poison(&Arm::BOTH);
                    return;
                };
                if self.sim.is_none() || !self.both_holding(file, s.span, "slide") {
                    return;
                }
                let Some(sim) = &mut self.sim else { return };
                let (Some(l), Some(r)) = (sim.pos.left, sim.pos.right) else {
                    self.complete = false;
                    return;
                };
                let p = end.position;
                let mid = add_scaled(l, sub(r, l), 0.5);
                let inward = match edge {
                    TableEdge::Near => [1.0, 0.0, 0.0],
                    TableEdge::Far => [-1.0, 0.0, 0.0],
                    TableEdge::Left => [0.0, -1.0, 0.0],
                    TableEdge::Right => [0.0, 1.0, 0.0],
                };
                let advance = advance.unwrap_or_else(|| (mid[2] - p[2]).max(0.0));
                let m1 = [p[0] + inward[0] * advance, p[1] + inward[1] * advance, mid[2]];
                let path = |q: Vec3| {
                    let o = sub(q, mid);
                    SlidePath { start: q, over: add_scaled(m1, o, 1.0), end: [p[0] + o[0], p[1] + o[1], p[2]] }
                };
                let paths = PerArm { left: path(l), right: path(r) };
                sim.pos.left = Some(paths.left.end);
                sim.pos.right = Some(paths.right.end);
                let start_orientation = sim.orient;
                if let Some(o) = turn {
                    sim.orient = both(o);
                }
                let action = Action::Slide(Slide { edge, inward, advance, speed, paths, start_orientation, turn });
                self.push_step(Some(action), file, s.span);
                self.check_stretch(file, s.span, before);
            }
            Stmt::Move { targets, speed } => {
                self.move_stmt(cx, file, s.span, targets, speed.as_ref(), report);
                self.check_stretch(file, s.span, before);
            }
            Stmt::Wait { duration } => {
                match eval_positive(self.db, self.memo, cx, duration, Kind::Duration, "the wait", true) {
                    Ok(seconds) => self.push_step(Some(Action::Wait { seconds }), file, s.span),
                    Err(_) => self.complete = false,
                }
            }
            Stmt::Do { routine } => {
                let Ok(d) = eval::resolve(self.db, cx, routine, Want::Routine) else {
                    self.complete = false;
                    return;
                };
                if self.sim.is_none() {
                    // Checking a definition: the callee is checked where it is written.
                    return;
                }
                if self.routines.contains(&d) {
                    // A recursive routine (reported where it is defined).
                    self.complete = false;
                    return;
                }
                if self.calls.len() >= crate::bounds::MAX_NESTING {
                    self.db.report(
                        Diagnostic::new(
                            Code::NestingTooDeep,
                            format!("routine calls nest more than {} deep here", crate::bounds::MAX_NESTING),
                        )
                        .with_primary(file, s.span, "this `do` is too deep in a chain of routines")
                        .with_help("flatten the chain: call the routines one after the other from fewer levels"),
                    );
                    self.complete = false;
                    return;
                }
                let rfile = self.db.decl(d).file;
                let Some((ast, item)) = self.db.decl_ast(d) else { return };
                let Some(Item::Decl(decl)) = ast.items.get(item).map(|i| &i.node) else { return };
                let DeclKind::Routine { body, .. } = &decl.kind.node else { return };
                self.routines.push(d);
                self.calls.push(Self::source(file, s.span));
                for st in &body.stmts {
                    self.stmt(rfile, st, false);
                }
                self.calls.pop();
                self.routines.pop();
            }
        }
    }

    fn speed(&mut self, cx: Cx, s: Option<&Node<ast::Scalar>>) -> Ev<Option<f64>> {
        match s {
            None => Ok(None),
            Some(s) => eval_positive(self.db, self.memo, cx, s, Kind::Speed, "the speed", false).map(Some),
        }
    }

    fn edge(&mut self, cx: Cx, t: &Node<ast::TableRef>) -> Option<TableEdge> {
        let member = t.member.as_ref().map(|m| m.node.as_str());
        let edge = match member {
            Some("near_edge") => Some(TableEdge::Near),
            Some("far_edge") => Some(TableEdge::Far),
            Some("left_edge") => Some(TableEdge::Left),
            Some("right_edge") => Some(TableEdge::Right),
            _ => None,
        };
        if edge.is_none() && cx.report {
            let known = member.is_none_or(|m| TABLE_MEMBERS.contains(&m));
            let d = if known {
                Diagnostic::new(Code::TypeMismatch, "`over` takes a table edge")
                    .with_primary(cx.file, t.span, "not an edge")
                    .with_help("write `over table.near_edge` (or far_edge, left_edge, right_edge)")
            } else {
                let written = member.unwrap_or("");
                let mut d = Diagnostic::new(Code::UnknownName, format!("the table has no edge `{written}`"))
                    .with_primary(cx.file, t.member.as_ref().map_or(t.span, |m| m.span), "unknown edge");
                let edges = ["near_edge", "far_edge", "left_edge", "right_edge"];
                d = match crate::check::did_you_mean(written, edges.into_iter()) {
                    Some(s) => d.with_help(format!("did you mean `table.{s}`?")),
                    None => d.with_help(
                        "the edges are `table.near_edge`, `table.far_edge`, `table.left_edge`, `table.right_edge`",
                    ),
                };
                d
            };
            self.db.report(d);
        }
        edge
    }

    fn both_holding(&mut self, file: FileId, span: Span, what: &str) -> bool {
        let Some(sim) = &self.sim else { return false };
        let open: Vec<Arm> = Arm::BOTH.into_iter().filter(|a| !*sim.holding.get(*a)).collect();
        if open.is_empty() {
            return true;
        }
        let names = open.iter().map(|a| a.to_string()).collect::<Vec<_>>().join(" and ");
        let mut d = Diagnostic::new(
            Code::NeedsBothHolding,
            format!("`{what}` needs both arms holding the garment, but {names} holds nothing"),
        )
        .with_primary(file, span, format!("{names} is open here"))
        .with_help(format!("grasp the garment with {names} before this `{what}`"));
        for a in &open {
            if let Some((at, what)) = self.origin_label(*a) {
                d = d.with_secondary(at.file, at.span, what);
            }
        }
        self.rule(d);
        false
    }

    fn off_table(&self, p: Vec3) -> Option<String> {
        let t = &self.table;
        if !t.contains_xy(p[0], p[1]) {
            return Some(format!("at {}, which is not over the table", fmt_point(p)));
        }
        let height = p[2] - t.top_z();
        (height > self.release_height() + 1e-9).then(|| format!("{} m above the table top", round3(height)))
    }

    /// How high above the table top the last gripper may open.
    fn release_height(&self) -> f64 {
        self.release_height.map_or(RELEASE_HEIGHT, |r| r.0)
    }

    fn move_stmt(
        &mut self,
        cx: Cx,
        file: FileId,
        span: Span,
        targets: &[Node<ast::MoveTarget>],
        speed: Option<&Node<ast::Scalar>>,
        report: bool,
    ) {
        let speed = self.speed(cx, speed);
        let mut seen: Vec<(Arm, Span)> = Vec::new();
        let mut motions: Vec<Option<ArmMotion>> = Vec::new();
        let mut both_targets: Vec<(Span, Vec<usize>)> = Vec::new();
        for t in targets {
            let arms = arms_of(t.arms.node);
            let mut indices = Vec::new();
            for arm in arms {
                if let Some((_, first)) = seen.iter().find(|(a, _)| *a == arm) {
                    let first = *first;
                    if report {
                        let d = Diagnostic::new(Code::ArmConflict, format!("{arm} is given two targets in one `move`"))
                            .with_primary(file, t.arms.span, format!("{arm} again"))
                            .with_secondary(file, first, "first target here")
                            .with_help("give each arm one target; use two `move` statements to go on");
                        self.db.report(d);
                    }
                    self.complete = false;
                    continue;
                }
                seen.push((arm, t.arms.span));
                let current = self.sim.as_ref().map(|s| (*s.pos.get(arm), *s.orient.get(arm)));
                let keep = current.map_or(Orientation::Free, |c| c.1);
                let motion = match &t.motion {
                    Motion::To { target, via } => {
                        let tv = eval_pose(self.db, self.memo, cx.for_arm(arm), target);
                        let tv = self.handle(tv, file, target.span, report);
                        let mut waypoints = Vec::new();
                        let mut ok = tv.is_some();
                        let mut last_orientation = keep;
                        for v in via {
                            let wv = eval_pose(self.db, self.memo, cx.for_arm(arm), v);
                            match self.handle(wv, file, v.span, report) {
                                Some(PoseVal { position, orientation }) => {
                                    last_orientation = orientation.unwrap_or(last_orientation);
                                    waypoints.push(ArmPose { position, orientation: last_orientation });
                                }
                                None => ok = false,
                            }
                        }
                        match (tv, ok) {
                            (Some(tv), true) => Some(ArmMotion {
                                arm,
                                via: waypoints,
                                target: ArmPose { position: tv.position, orientation: tv.orientation.unwrap_or(keep) },
                            }),
                            _ => None,
                        }
                    }
                    Motion::By(v) => {
                        let offset = eval_vector(self.db, self.memo, cx, v);
                        let from = match (&self.sim, current) {
                            (None, _) => Some([0.0; 3]),
                            (Some(_), Some((p, _))) => p,
                            _ => None,
                        };
                        match (offset, from) {
                            (Ok(o), Some(p)) => Some(ArmMotion {
                                arm,
                                via: Vec::new(),
                                target: ArmPose { position: add_scaled(p, o, 1.0), orientation: keep },
                            }),
                            _ => None,
                        }
                    }
                };
                if motion.is_none() {
                    self.complete = false;
                }
                indices.push(motions.len());
                motions.push(motion);
            }
            if t.arms.node == Arms::Both {
                both_targets.push((t.arms.span, indices));
            }
        }
        // `move both to POSE` is fine for per-arm poses (`home`), not for one point.
        for (bspan, idx) in both_targets {
            if let [i, j] = idx[..]
                && let (Some(Some(a)), Some(Some(b))) = (motions.get(i), motions.get(j))
                && norm(sub(a.target.position, b.target.position)) < 1e-3
                && self.sim.is_some()
            {
                let d = Diagnostic::new(Code::ArmConflict, "both grippers would go to the same point")
                    .with_primary(file, bspan, format!("both to {}", fmt_point(a.target.position)))
                    .with_help("give each arm its own target (`move left to p, right to q`); `move both` works with `home` and `by`");
                self.rule(d);
            }
        }
        let Ok(speed) = speed else {
            let arms: Vec<Arm> = seen.iter().map(|(a, _)| *a).collect();
            self.poison(&arms);
            return;
        };
        let Some(sim) = &mut self.sim else { return };
        for m in motions.iter().flatten() {
            *sim.pos.get_mut(m.arm) = Some(m.target.position);
            *sim.orient.get_mut(m.arm) = m.target.orientation;
        }
        for (i, m) in motions.iter().enumerate() {
            if m.is_none()
                && let Some((arm, _)) = seen.get(i)
            {
                *sim.pos.get_mut(*arm) = None;
            }
        }
        let all: Option<Vec<ArmMotion>> = motions.into_iter().collect();
        let action = all.filter(|m| !m.is_empty()).map(|motions| Action::Move(Move { speed, motions }));
        self.push_step(action, file, span);
    }
}

// ------------------------------------------------------------------------------------------ entry points

/// Checks a routine's statements where it is written: names, units, types, and no `start`.
pub(crate) fn check_routine(db: &mut Db, memo: &mut Memo, file: FileId, table: &Table, body: &Node<ast::Block>) {
    let mut l = Lowerer::new(db, memo, table.clone());
    for s in &body.stmts {
        l.stmt(file, s, true);
    }
}

/// `E0210` when routine `id` can reach itself through `do` statements.
pub(crate) fn routine_cycles(db: &mut Db, memo: &mut Memo, id: DeclId) {
    // Only a routine in a cycle needs the search below: one pass over the call graph finds them
    // all, so a long chain of routines costs O(n), not O(n^2).
    let cyclic = memo.cyclic_routines.get_or_insert_with(|| cyclic_routines(db));
    if !cyclic.contains(&id) {
        return;
    }
    let mut stack = vec![(id, None::<(FileId, Span)>)];
    let mut seen = HashSet::new();
    while let Some((r, _)) = stack.pop() {
        for (callee, call) in callees(db, r) {
            if callee == id {
                let info = db.decl(id).clone();
                db.report(
                    Diagnostic::new(Code::RecursiveDefinition, format!("routine `{}` calls itself", info.name))
                        .with_primary(info.file, info.name_span, "this routine ends up calling itself")
                        .with_secondary(call.0, call.1, "the call that closes the cycle")
                        .with_help("a strategy is a finite list of steps: remove the recursive `do`"),
                );
                return;
            }
            if seen.insert(callee) {
                stack.push((callee, Some(call)));
            }
        }
    }
}

/// The routines that lie on a cycle of `do` calls: the strongly connected components with more
/// than one routine or a routine that calls itself (Tarjan's algorithm, iteratively).
fn cyclic_routines(db: &Db) -> HashSet<DeclId> {
    let routines: Vec<DeclId> =
        (0..db.decls.len()).map(|i| DeclId(i as u32)).filter(|d| db.decl(*d).category == Category::Routine).collect();
    let edges: HashMap<DeclId, Vec<DeclId>> =
        routines.iter().map(|r| (*r, callees(db, *r).into_iter().map(|c| c.0).collect())).collect();
    let mut index: HashMap<DeclId, usize> = HashMap::new();
    let mut low: HashMap<DeclId, usize> = HashMap::new();
    let mut on_stack: HashSet<DeclId> = HashSet::new();
    let mut stack: Vec<DeclId> = Vec::new();
    let mut out = HashSet::new();
    let mut next = 0;
    for &root in &routines {
        if index.contains_key(&root) {
            continue;
        }
        let mut work: Vec<(DeclId, usize)> = vec![(root, 0)];
        index.insert(root, next);
        low.insert(root, next);
        next += 1;
        stack.push(root);
        on_stack.insert(root);
        while let Some(&mut (v, ref mut e)) = work.last_mut() {
            let succ = edges.get(&v).map_or(&[][..], Vec::as_slice);
            if *e < succ.len() {
                let w = succ[*e];
                *e += 1;
                if let std::collections::hash_map::Entry::Vacant(slot) = index.entry(w) {
                    slot.insert(next);
                    low.insert(w, next);
                    next += 1;
                    stack.push(w);
                    on_stack.insert(w);
                    work.push((w, 0));
                } else if on_stack.contains(&w) {
                    let lw = index[&w];
                    let lv = low.get_mut(&v).expect("visited");
                    *lv = (*lv).min(lw);
                }
                continue;
            }
            work.pop();
            if let Some(&(parent, _)) = work.last() {
                let lv = low[&v];
                let lp = low.get_mut(&parent).expect("visited");
                *lp = (*lp).min(lv);
            }
            if low[&v] == index[&v] {
                let mut component = Vec::new();
                while let Some(w) = stack.pop() {
                    on_stack.remove(&w);
                    component.push(w);
                    if w == v {
                        break;
                    }
                }
                let self_loop = edges.get(&v).is_some_and(|s| s.contains(&v));
                if component.len() > 1 || self_loop {
                    out.extend(component);
                }
            }
        }
    }
    out
}

/// The routines a routine calls directly, with the `do` spans (names resolved silently).
fn callees(db: &Db, r: DeclId) -> Vec<(DeclId, (FileId, Span))> {
    let file = db.decl(r).file;
    let Some((ast, item)) = db.decl_ast(r) else { return Vec::new() };
    let Some(Item::Decl(decl)) = ast.items.get(item).map(|i| &i.node) else { return Vec::new() };
    let DeclKind::Routine { body, .. } = &decl.kind.node else { return Vec::new() };
    let mut out = Vec::new();
    for s in &body.stmts {
        if let Stmt::Do { routine } = &s.node {
            let d = match db.file(file).scope.get(&routine.node) {
                Some(Binding::Local(d)) => Some(*d),
                Some(Binding::Imported { decl, .. }) => *decl,
                None => None,
            };
            if let Some(d) = d.filter(|d| db.decl(*d).category == Category::Routine) {
                out.push((d, (file, s.span)));
            }
        }
    }
    out
}

/// Simulates one strategy; its IR when every value is known (errors are reported either way).
pub(crate) fn lower_strategy(
    db: &mut Db,
    memo: &mut Memo,
    file: FileId,
    item: usize,
    id: Option<StrategyId>,
) -> Option<CheckedStrategy> {
    let ast = db.file(file).ast.clone()?;
    let Item::Decl(decl) = &ast.items.get(item)?.node else { return None };
    let DeclKind::Strategy { id: id_node, body } = &decl.kind.node else { return None };
    let table = db.file(file).workcell.table.clone();
    let garment_decl = id.and_then(|id| db.file(file).garments.get(&id.shape).copied());
    let max_stretch = garment_decl
        .and_then(|g| eval::garment_length(db, memo, g, "max_stretch").map(|(v, s)| (v, db.decl(g).file, s)));
    let release_height = garment_decl
        .and_then(|g| eval::garment_length(db, memo, g, "release_height").map(|(v, s)| (v, db.decl(g).file, s)));
    let garment = garment_decl.map(|g| GarmentLimits {
        max_stretch: max_stretch.map(|m| m.0),
        source: SourceRef { file: db.decl(g).file, span: db.decl(g).name_span },
    });
    let mut l = Lowerer::new(db, memo, table);
    l.max_stretch = max_stretch;
    l.release_height = release_height;
    l.shape = id.map(|i| i.shape);
    let Some(first) = body.stmts.first().filter(|s| matches!(s.node, Stmt::Start { .. })) else {
        l.db.report(
            Diagnostic::new(Code::MissingStart, "the strategy does not begin with `start`")
                .with_primary(file, id_node.span, "no `start` statement first")
                .with_help("begin with `start ARM holds at POSE`, e.g. `start right holds at lift`"),
        );
        for s in &body.stmts {
            l.stmt(file, s, true);
        }
        return None;
    };
    let start = start_state(&mut l, file, first);
    for s in &body.stmts[1..] {
        l.stmt(file, s, true);
    }
    // Nothing may be held at the end.
    let close = Span::new(body.span.end.saturating_sub(1), body.span.end);
    for arm in Arm::BOTH {
        let holding = l.sim.as_ref().is_some_and(|s| *s.holding.get(arm));
        if holding {
            let (at, what) = l.origin_label(arm).unwrap_or((SourceRef { file, span: close }, String::new()));
            l.db.report(
                Diagnostic::new(Code::EndsHolding, format!("the strategy ends with {arm} still holding the garment"))
                    .with_primary(file, close, "the strategy ends here")
                    .with_secondary(at.file, at.span, what)
                    .with_help("lay the garment on the table and release it: `slide onto ...` then `release both`"),
            );
            l.complete = false;
        }
    }
    let (id, start) = (id?, start?);
    if !l.complete {
        return None;
    }
    let docs = decl
        .docs
        .iter()
        .map(|d| d.node.strip_prefix(' ').unwrap_or(&d.node).to_string())
        .collect::<Vec<_>>()
        .join("\n");
    Some(CheckedStrategy {
        id,
        docs,
        path: l.db.file(file).path.clone(),
        source: SourceRef { file, span: id_node.span },
        garment,
        start,
        steps: l.steps,
    })
}

fn start_state(l: &mut Lowerer, file: FileId, s: &Node<Stmt>) -> Option<StartState> {
    let Stmt::Start { holder, at, other } = &s.node else { return None };
    let table = l.table.clone();
    let cx = Cx { file, grippers: None, arm: None, report: true, table: &table, in_start: true };
    let h = holder.node.arm();
    let free = h.other();
    let hv = eval_pose(l.db, l.memo, cx.for_arm(h), at);
    let hv = l.handle(hv, file, at.span, true);
    let fv = match other {
        Some(o) if o.arm.node.arm() == h => {
            l.db.report(
                Diagnostic::new(Code::ArmConflict, format!("{h} is given two start poses"))
                    .with_primary(file, o.arm.span, format!("{h} again"))
                    .with_secondary(file, holder.span, format!("{h} holds the garment at the first pose"))
                    .with_help(format!("the second pose is for the free arm: `, {free} at POSE`")),
            );
            l.complete = false;
            None
        }
        Some(o) => {
            let v = eval_pose(l.db, l.memo, cx.for_arm(free), &o.at);
            l.handle(v, file, o.at.span, true)
        }
        None => match eval_pose_home(l, cx.for_arm(free)) {
            Ok(v) => Some(v),
            Err(Fail::NoHome(_)) if !l.db.file(file).homes_uncertain => {
                let name = l.db.sources.get(file).map(|f| f.name().to_string()).unwrap_or_default();
                l.db.report(
                    Diagnostic::new(Code::UnknownName, format!("the {free} arm has no start pose"))
                        .with_primary(file, s.span, format!("where does {free} start?"))
                        .with_help(format!(
                            "add `, {free} at POSE` to this statement, or define `home {free} = POSE` in `{name}` or a module it imports"
                        )),
                );
                l.complete = false;
                None
            }
            Err(_) => {
                l.complete = false;
                None
            }
        },
    };
    let here = SourceRef { file, span: s.span };
    let pose = |v: Option<PoseVal>| {
        v.map(|v| ArmPose { position: v.position, orientation: v.orientation.unwrap_or(Orientation::Free) })
    };
    let (hp, fp) = (pose(hv), pose(fv));
    let mut sim = Sim {
        pos: both(None),
        orient: both(Orientation::Free),
        holding: both(false),
        origin: PerArm {
            left: Origin { at: here, what: String::new() },
            right: Origin { at: here, what: String::new() },
        },
    };
    *sim.pos.get_mut(h) = hp.map(|p| p.position);
    *sim.pos.get_mut(free) = fp.map(|p| p.position);
    *sim.orient.get_mut(h) = hp.map_or(Orientation::Free, |p| p.orientation);
    *sim.orient.get_mut(free) = fp.map_or(Orientation::Free, |p| p.orientation);
    *sim.holding.get_mut(h) = true;
    *sim.origin.get_mut(h) = Origin { at: here, what: format!("{h} holds the garment from the start") };
    *sim.origin.get_mut(free) = Origin { at: here, what: format!("{free} starts open") };
    l.sim = Some(sim);
    let (hp, fp) = (hp?, fp?);
    let mut poses = PerArm { left: hp, right: hp };
    *poses.get_mut(h) = hp;
    *poses.get_mut(free) = fp;
    Some(StartState { holder: h, poses, source: here })
}

/// The free arm's `home` at the start (silently, so that the caller can say what to add).
fn eval_pose_home(l: &mut Lowerer, cx: Cx) -> Ev<PoseVal> {
    let home = Node::new(
        ast::PoseExpr {
            position: Node::new(
                ast::Position { base: Node::new(ast::PosBase::Home, Span::point(0)), offsets: Vec::new() },
                Span::point(0),
            ),
            orientation: None,
        },
        Span::point(0),
    );
    eval_pose(l.db, l.memo, cx.silent(), &home)
}
