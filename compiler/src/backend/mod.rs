//! The back end: lowering checked strategies to reachability-checked, time-parameterised plans.
//!
//! For every step of a [`CheckedStrategy`](crate::ir::CheckedStrategy):
//!
//! - **Targets** become IK problems for Baxter's arms ([`Target`]): a fixed orientation is matched
//!   in full, `pointing D` only along the tool z axis (yaw free), no orientation at all is taken
//!   as `pointing down`. Goals of free-space motions (`move`, the pre-grasp) are solved from the
//!   arm's current joints, closest to them, and re-solved away from collisions when needed.
//! - **Straight lines** (approach, retreat, stretch, slide) are sampled adaptively: a segment is
//!   split until the joint-space interpolation between its ends stays within 1 mm of the line
//!   and no sample is more than 5 cm from the next; every sample is solved from the previous one,
//!   so joint paths are continuous; a jump that cannot be avoided is `E0402`.
//! - **Checks** at every waypoint: collisions (arm-arm, arm-body, arm-table: `E0403`), gripper
//!   clearance (`E0404`), joints within 3 degrees of a limit (`W0401`), manipulability (`W0402`);
//!   between waypoints the joint-space interpolation is sampled every 0.05 rad for collisions;
//!   slide paths stay above the table top (`E0405`); fine-tune envelopes are verified on a grid
//!   ([`crate::plan::VerifiedEnvelope`], `E0406`). Unreachable targets are `E0401`.
//! - **Timing** ([`BackendOptions`]): joint velocities at `velocity_scale` of Baxter's URDF limits,
//!   joint accelerations at most `acceleration`, straight lines at the strategy's speed (or
//!   `cartesian_speed`), and `gripper_time` per gripper command.
//!
//! Strategies are lowered in parallel (rayon); one strategy's diagnostics never depend on another.

mod checks;
pub(crate) mod envelope;
mod ik;
mod options;
mod reporting;
mod sampling;
mod timing;
mod trajectory;

pub(crate) use ik::ik_target;
pub use options::{BackendOptions, Stats};
pub(crate) use reporting::fmt_cm;

use std::collections::HashSet;
use std::path::PathBuf;
use std::time::Instant;

use drape_core::Arm;
use drape_grammar::diagnostics::{Code, Diagnostic};
use drape_robot::Joints;
use rayon::prelude::*;

use crate::geometry::sub;
use crate::ir::{self, CheckedStrategy, SourceRef, Vec3};
use crate::plan::{self, PerArm, Plan};
use crate::target::Target;
use crate::{Options, Report, check};
use envelope::Pending;
use ik::UNTUCKED;

/// The result of [`compile`]: every diagnostic (front end and kinematics) and one plan per
/// strategy without errors.
#[derive(Debug, Clone)]
pub struct Compiled {
    /// The front end's report with the back end's diagnostics added (sorted).
    pub report: Report,
    /// The plans, in the order of `report.strategies` (strategies with kinematic errors have none).
    pub plans: Vec<Plan>,
    /// Where the time went.
    pub stats: Stats,
}

/// One strategy lowered: its plan (when no error was found) and its diagnostics.
#[derive(Debug, Clone)]
pub struct Lowered {
    /// The plan; `None` when a diagnostic of this strategy is an error.
    pub plan: Option<Plan>,
    /// The plan as lowered whatever the errors (best-effort joints where IK failed): for
    /// inspection, rendering and CSV export of strategies that do not check, never to execute.
    pub draft: Plan,
    /// The back end's diagnostics of this strategy.
    pub diagnostics: Vec<Diagnostic>,
    /// Where the time went.
    pub stats: Stats,
}

/// Front end + lowering + kinematic checks of every strategy under `paths`, against `target`
/// (whose workcell also resolves table references; `options.workcell` is ignored).
pub fn compile(paths: &[PathBuf], options: &Options, target: &Target) -> Compiled {
    let t0 = Instant::now();
    let mut front = options.clone();
    front.workcell = Some(target.workcell.clone());
    let report = check(paths, &front);
    let front_end = t0.elapsed().as_secs_f64();
    compile_report(report, options, target, front_end)
}

/// Lowers the strategies of a front-end report (see [`compile`]).
pub fn compile_report(mut report: Report, options: &Options, target: &Target, front_end: f64) -> Compiled {
    let t1 = Instant::now();
    let mut stats = Stats { front_end, ..Stats::default() };
    if !options.backend.kinematics {
        return Compiled { report, plans: Vec::new(), stats };
    }
    let lowered: Vec<Lowered> =
        report.strategies.par_iter().map(|s| lower_strategy(s, &report, target, &options.backend)).collect();
    // The kinematic problems of strategies with front-end errors too (one run shows them all);
    // their plans are dropped: a strategy with an error is never planned.
    let checked_only: Vec<Lowered> =
        report.with_errors.par_iter().map(|s| lower_strategy(s, &report, target, &options.backend)).collect();
    let mut plans = Vec::new();
    let mut diagnostics = Vec::new();
    for l in lowered {
        stats.add(&l.stats);
        diagnostics.extend(l.diagnostics);
        plans.extend(l.plan);
    }
    for l in checked_only {
        stats.add(&l.stats);
        diagnostics.extend(l.diagnostics);
    }
    report.extend_diagnostics(diagnostics);
    stats.back_end = t1.elapsed().as_secs_f64();
    Compiled { report, plans, stats }
}

/// Lowers one checked strategy of `report` against `target`.
pub fn lower_strategy(strategy: &CheckedStrategy, report: &Report, target: &Target, opts: &BackendOptions) -> Lowered {
    let mut l = Lowerer::new(strategy, report, target, opts);
    let mut draft = l.run();
    l.verify_carried_slots(&mut draft);
    // The carried slots' samples are part of the content the digest covers.
    draft.seal();
    let plan = if l.failed { None } else { Some(draft.clone()) };
    Lowered { plan, draft, diagnostics: l.diags, stats: l.stats }
}

struct Lowerer<'a> {
    strategy: &'a CheckedStrategy,
    report: &'a Report,
    target: &'a Target,
    opts: &'a BackendOptions,
    q: PerArm<Joints>,
    diags: Vec<Diagnostic>,
    stats: Stats,
    failed: bool,
    src: (SourceRef, Vec<SourceRef>),
    reported: HashSet<(Code, Option<Arm>)>,
    slots: Vec<plan::FineTuneSlot>,
    pending: Option<Pending>,
    /// The line being sampled already has an error.
    line_broken: bool,
    /// The garment's max_stretch while both arms hold it through the current step.
    stretch_limit: Option<f64>,
    /// A span-relative stretch's slot and arm: every later trajectory of that arm is tagged with it
    /// until the arm lets go.
    carry: Option<(usize, Arm)>,
    /// Where each carried slot's statement is (for its diagnostics after lowering).
    slot_sources: std::collections::HashMap<usize, (SourceRef, Vec<SourceRef>)>,
}

impl<'a> Lowerer<'a> {
    fn new(strategy: &'a CheckedStrategy, report: &'a Report, target: &'a Target, opts: &'a BackendOptions) -> Self {
        Lowerer {
            strategy,
            report,
            target,
            opts,
            q: UNTUCKED,
            diags: Vec::new(),
            stats: Stats::default(),
            failed: false,
            src: (strategy.start.source, Vec::new()),
            reported: HashSet::new(),
            slots: Vec::new(),
            pending: None,
            line_broken: false,
            stretch_limit: None,
            carry: None,
            slot_sources: std::collections::HashMap::new(),
        }
    }

    fn run(&mut self) -> Plan {
        let s = self.strategy;
        // Start poses: from the untucked configuration, collision-free if possible.
        for arm in Arm::BOTH {
            let p = s.start.poses.get(arm);
            let other = *self.q.get(arm.other());
            let q = self.solve_goal(
                arm,
                &ik_target(p.position, &p.orientation),
                &UNTUCKED.get(arm).clone(),
                &other,
                &format!("its start pose {}", fmt_cm(p.position)),
            );
            *self.q.get_mut(arm) = q;
        }
        let q0 = self.q;
        self.check_collision(&q0, &Arm::BOTH, "at the start");
        self.check_joints(&q0, &Arm::BOTH, "at the start");
        let start = plan::StartState {
            holding: s.start.holder,
            joints: self.q,
            poses: PerArm {
                left: self.designed_pose(
                    Arm::Left,
                    s.start.poses.left.position,
                    &s.start.poses.left.orientation,
                    &q0.left,
                ),
                right: self.designed_pose(
                    Arm::Right,
                    s.start.poses.right.position,
                    &s.start.poses.right.orientation,
                    &q0.right,
                ),
            },
        };
        let mut steps = Vec::new();
        let mut time = 0.0;
        let mut holding = PerArm { left: s.start.holder == Arm::Left, right: s.start.holder == Arm::Right };
        let max_stretch = s.garment.as_ref().and_then(|g| g.max_stretch);
        for (index, step) in s.steps.iter().enumerate() {
            self.src = (step.source, step.called_from.clone());
            self.reported.clear();
            let both_after = step.after.left.holding && step.after.right.holding;
            self.stretch_limit = max_stretch.filter(|_| holding.left && holding.right && both_after);
            holding = PerArm { left: step.after.left.holding, right: step.after.right.holding };
            let (kind, actions) = self.step(index, step);
            let duration: f64 = actions
                .iter()
                .map(|a| match a {
                    plan::Action::Move(t) => t.duration(),
                    plan::Action::Gripper { .. } => self.opts.gripper_time,
                    plan::Action::Wait { duration } => *duration,
                    plan::Action::FineTune { .. } => 0.0,
                })
                .sum();
            steps.push(plan::Step {
                index,
                kind,
                label: self.label(&step.source),
                span: self.span(&step.source, &step.called_from),
                start_time: time,
                duration,
                actions,
            });
            time += duration;
        }
        let header = plan::Header {
            drape_version: env!("CARGO_PKG_VERSION").to_string(),
            strategy: s.id,
            description: s.docs.clone(),
            source: s.path.clone(),
            hashes: plan::Hashes {
                source: plan::source_hash(self.report, s),
                robot: self.target.robot_hash.clone(),
                workcell: self.target.workcell_hash.clone(),
            },
            tool_offset: self.target.robot.tool_offset(),
            timing: plan::Timing {
                velocity_scale: self.opts.velocity_scale,
                acceleration: self.opts.acceleration,
                cartesian_speed: self.opts.cartesian_speed,
                gripper_time: self.opts.gripper_time,
            },
            duration: time,
            digest: String::new(),
        };
        let mut plan =
            Plan { schema: plan::PLAN_SCHEMA, header, start, steps, fine_tune_slots: std::mem::take(&mut self.slots) };
        plan.seal();
        plan
    }

    fn step(&mut self, index: usize, step: &ir::Step) -> (plan::StepKind, Vec<plan::Action>) {
        use plan::Action as A;
        match &step.action {
            ir::Action::Grasp(g) => (plan::StepKind::Grasp, self.grasp(index, g)),
            ir::Action::Release { arms } => (
                {
                    if self.carry.is_some_and(|(_, arm)| arms.contains(&arm)) {
                        self.carry = None;
                    }
                    plan::StepKind::Release
                },
                arms.iter().map(|a| A::Gripper { arm: *a, command: plan::GripperCommand::Open }).collect(),
            ),
            ir::Action::Stretch(st) => {
                let arms: Vec<_> = Arm::BOTH
                    .iter()
                    .map(|a| {
                        let m = st.motion.get(*a);
                        let o = step_orientation(step, *a);
                        (*a, m.start, m.end, o, o)
                    })
                    .collect();
                let mut actions = Vec::new();
                let slot = match (st.span_fraction, st.max_separation) {
                    (Some(fraction), Some(max)) => {
                        let s = self.span_slot(index, st, fraction, max);
                        actions.push(A::FineTune { slot: s });
                        Some(s)
                    }
                    _ => None,
                };
                actions.push(A::Move(self.line(&arms, st.speed, slot, "stretch")));
                (plan::StepKind::Stretch, actions)
            }
            ir::Action::Slide(sl) => {
                // Over the table the grippers keep their orientation; going down they turn to the
                // slide's own, if it has one (`step.after`).
                let o0 = |a: Arm| *sl.start_orientation.get(a);
                let phase1: Vec<_> = Arm::BOTH
                    .iter()
                    .map(|a| (*a, sl.paths.get(*a).start, sl.paths.get(*a).over, o0(*a), o0(*a)))
                    .collect();
                let phase2: Vec<_> = Arm::BOTH
                    .iter()
                    .map(|a| (*a, sl.paths.get(*a).over, sl.paths.get(*a).end, o0(*a), step_orientation(step, *a)))
                    .collect();
                let t1 = self.line(&phase1, sl.speed, None, "slide over the table");
                let t2 = self.line(&phase2, sl.speed, None, "slide down onto the table");
                self.check_slide(&[&t1, &t2]);
                (plan::StepKind::Slide, vec![A::Move(t1), A::Move(t2)])
            }
            ir::Action::Move(m) => {
                let goals: Vec<(Arm, Vec<ir::ArmPose>)> = m
                    .motions
                    .iter()
                    .map(|am| (am.arm, am.via.iter().copied().chain(std::iter::once(am.target)).collect()))
                    .collect();
                (plan::StepKind::Move, vec![A::Move(self.joint_move(&goals, m.speed, None, "move target"))])
            }
            ir::Action::Wait { seconds } => (plan::StepKind::Wait, vec![A::Wait { duration: *seconds }]),
        }
    }

    /// The slot of a span-relative stretch: the arm on the stretch axis's minus side takes the
    /// whole change of separation the runtime measures (from `from_separation` to `max`, designed
    /// to their middle), and carries it through its later motions until it lets go.
    fn span_slot(&mut self, index: usize, st: &ir::Stretch, fraction: f64, max: f64) -> usize {
        let l = st.motion.left.end;
        let r = st.motion.right.end;
        let minus = if crate::geometry::dot(sub(l, r), st.axis) > 0.0 { Arm::Right } else { Arm::Left };
        // From the other gripper towards this one.
        let axis: Vec3 = st.axis.map(|a| -a);
        let half = (max - st.from_separation) / 2.0;
        let extent = axis.map(|a| (a * half).abs());
        let id = self.slots.len();
        self.slots.push(plan::FineTuneSlot {
            id,
            step: index,
            arm: minus,
            designed: st.motion.get(minus).end,
            feature: plan::Feature::Span { fraction, axis, designed_separation: st.to_separation },
            search: plan::Envelope::Box { half_extents: extent },
            offset: [0.0; 3],
            envelope: plan::Envelope::Box { half_extents: extent },
            // Filled in once the plan is assembled (see `verify_carried_slots`).
            verified: plan::VerifiedEnvelope { resolution: 0.0, samples: Vec::new() },
            ramp: true,
        });
        self.carry = Some((id, minus));
        self.slot_sources.insert(id, self.src.clone());
        id
    }

    fn grasp(&mut self, index: usize, g: &ir::Grasp) -> Vec<plan::Action> {
        use plan::Action as A;
        let mut actions = Vec::new();
        let slot = g.fine_tune.as_ref().map(|_| self.slots.len());
        if let Some(slot) = slot {
            actions.push(A::FineTune { slot });
        }
        let o = g.target.orientation;
        let first = match &g.approach {
            Some(a) => ir::ArmPose { position: a.pre_grasp, orientation: o },
            None => g.target,
        };
        let what = if g.approach.is_some() { "pre-grasp point" } else { "grasp point" };
        let mut trajs = vec![self.joint_move(&[(g.arm, vec![first])], None, slot, what)];
        let mut names = vec![if g.approach.is_some() { "pre-grasp" } else { "grasp" }];
        if let Some(a) = &g.approach {
            trajs.push(self.line(&[(g.arm, a.pre_grasp, g.target.position, o, o)], None, slot, "approach"));
            names.push("approach");
        }
        let close_at = trajs.len();
        if let Some(r) = &g.retreat {
            trajs.push(self.line(&[(g.arm, g.target.position, r.end, o, o)], None, slot, "retreat"));
            names.push("retreat");
        }
        if let (Some(slot), Some(ft)) = (slot, &g.fine_tune) {
            let verified = self.verify_envelope(slot, g.arm, ft, &trajs, &names);
            self.slots.push(plan::FineTuneSlot {
                id: slot,
                step: index,
                arm: g.arm,
                designed: g.target.position,
                feature: ft.feature,
                search: ft.search.into(),
                offset: ft.offset,
                envelope: ft.max_correction.into(),
                verified,
                ramp: false,
            });
        }
        let count = trajs.len();
        for (i, t) in trajs.into_iter().enumerate() {
            if i == close_at {
                actions.push(A::Gripper { arm: g.arm, command: plan::GripperCommand::Close });
            }
            actions.push(A::Move(t));
        }
        if close_at == count {
            actions.push(A::Gripper { arm: g.arm, command: plan::GripperCommand::Close });
        }
        actions
    }

    fn label(&self, src: &SourceRef) -> String {
        let text = self.report.sources.get(src.file).map(|f| f.text()).unwrap_or("");
        let raw = text.get(src.span.start..src.span.end).unwrap_or("");
        let words: Vec<&str> = raw.split_whitespace().collect();
        let mut s = words.join(" ");
        if s.len() > 120 {
            let cut = (0..=117).rev().find(|i| s.is_char_boundary(*i)).unwrap_or(0);
            s.truncate(cut);
            s.push_str("...");
        }
        s
    }

    fn span(&self, src: &SourceRef, called_from: &[SourceRef]) -> plan::SourceSpan {
        let one = |r: &SourceRef, parent: Option<Box<plan::SourceSpan>>| {
            let loc = self.report.sources.location(r.file, r.span);
            let file = self.report.sources.get(r.file).map(|f| f.path().to_path_buf()).unwrap_or_default();
            let (line, column, end_line, end_column) =
                loc.map(|l| (l.line, l.column, l.end_line, l.end_column)).unwrap_or((0, 0, 0, 0));
            plan::SourceSpan {
                file,
                line: line as u32,
                column: column as u32,
                end_line: end_line as u32,
                end_column: end_column as u32,
                called_from: parent,
            }
        };
        // The innermost `do` is the direct caller.
        let mut parent: Option<Box<plan::SourceSpan>> = None;
        for call in called_from {
            parent = Some(Box::new(one(call, parent)));
        }
        one(src, parent)
    }
}

/// The orientation constraint an arm keeps during a step (its state after the step).
fn step_orientation(step: &ir::Step, arm: Arm) -> ir::Orientation {
    step.after.get(arm).pose.orientation
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::MemoryLoader;

    fn compile_text(text: &str) -> Compiled {
        let mut files = MemoryLoader::new();
        files.insert("lib/towel/3.drape", text);
        let target = Target::builtin();
        let options = Options { workcell: Some(target.workcell.clone()), ..Options::default() };
        let report = crate::check_with(&files, &["lib".into()], &options);
        compile_report(report, &options, &target, 0.0)
    }

    #[test]
    fn an_unreachable_grasp_is_e0401_with_numbers() {
        let c = compile_text(
            "home left = (75 cm, 60 cm, 5 cm) pointing down
            strategy towel/3 {
                start right holds at (55 cm, 1 cm, 40 cm) pointing down
                grasp left at (1.6 m, 20 cm, 0) pointing down
                release right
                move left to (60 cm, 20 cm, -21 cm)
                release left
            }",
        );
        let d = c.report.diagnostics.iter().find(|d| d.code == Code::UnreachablePose).expect("E0401");
        assert!(d.message.contains("mm and") && d.message.contains("deg off"), "{}", d.message);
        assert!(c.plans.is_empty());
    }
}
