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
//!
//! This module is the driver: [`compile`], [`compile_report`] and [`lower_strategy`] lower each
//! strategy with a `Lowerer`, whose work is split by concern:
//!
//! - `assemble`: the plan of one strategy (start state, steps in order, header, labels, spans);
//! - `steps`: the actions of each step;
//! - `trajectory`: free-space motions, and the timed trajectory of every motion (`timing`);
//! - `sampling`: straight lines, sampled adaptively;
//! - `ik`: IK targets, seeded solves and their statistics;
//! - `checks`: the checks of every motion and their diagnostics;
//! - `envelope`: fine-tune envelopes verified on a grid;
//! - `reporting`: diagnostics, one per code and arm in a step;
//! - `options`: the settings and statistics.
//!
//! The plan's staleness (the hashes it records and their re-check) is [`crate::plan`]'s.

mod assemble;
mod checks;
pub(crate) mod envelope;
mod ik;
mod options;
mod reporting;
mod sampling;
mod steps;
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

use self::envelope::Pending;
use self::ik::UNTUCKED;
use crate::ir::{CheckedStrategy, SourceRef};
use crate::plan::{self, PerArm, Plan};
use crate::target::Target;
use crate::{Options, Report, check};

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
    let mut draft = l.assemble();
    l.verify_carried_slots(&mut draft);
    // The carried slots' samples are part of the content the digest covers.
    draft.seal();
    let plan = if l.failed { None } else { Some(draft.clone()) };
    Lowered { plan, draft, diagnostics: l.diags, stats: l.stats }
}

/// The lowering of one strategy: the arms' current joints, the step being lowered, the fine-tune
/// slots so far, the diagnostics and statistics.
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
