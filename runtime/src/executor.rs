//! The executor: steps through a plan on a [`RobotBackend`], checks what the robot did after
//! every command, and on any failure holds position and stops.
//!
//! Safety is structural: the executor only runs a [`VerifiedPlan`] (a plan file re-verified
//! whole against the robot and workcell before the first command; see
//! [`drape_compiler::verify`]), the only thing it sends is an [`Approved`] trajectory, and an
//! [`Approved`] can only be made here from a trajectory of the plan being run, from the
//! fine-tune code's shift of a slot's trajectories inside its verified envelope, or as a hold at
//! the last target sent. There is no way to hand the executor an arbitrary target.
//!
//! After a fine-tuned grasp the arm is at the shifted final waypoint, not the designed one; the
//! next trajectory that moves that arm then starts from where the arm is (its first waypoint,
//! which is the current position, is replaced by the shifted joints), as the compiler verified
//! (the motion from each shifted final waypoint to the next trajectory's second waypoint).

use drape_perception::corner::OnnxCornerNet;
use drape_robot::Joints;
use std::collections::HashMap;
use std::path::PathBuf;

use drape_compiler::plan::{Action, GripperCommand, Motion, PerArm, Plan, Trajectory, Waypoint};
use drape_compiler::{BackendOptions, VerifiedPlan};
use drape_core::Arm;
use drape_robot::CollisionModel;
use drape_robot::{CameraRole, Robot, Workcell};
use serde::{Deserialize, Serialize};

use crate::backend::{BackendError, RobotBackend, RobotState, Tolerances};
use crate::finetune::{self, Correction, FineTuneOptions};
use crate::trace::{Record, TraceWriter};

/// Where an approved trajectory came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Origin {
    /// Taken unchanged from the plan.
    Plan,
    /// A slot's trajectory shifted inside its verified envelope.
    FineTune,
    /// Standing still at the last target sent (a plan `wait`).
    Hold,
}

/// A trajectory the executor may send. Constructed only in this crate (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Approved {
    trajectory: Trajectory,
    origin: Origin,
}

impl Approved {
    /// The trajectory.
    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    /// Where it came from.
    pub fn origin(&self) -> Origin {
        self.origin
    }
}

/// How fine-tune slots are handled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FineTuneMode {
    /// Measure the garment and correct (the default).
    Measure,
    /// Grasp at the designed points (a backend without a camera, e.g. CSV); traced as a note.
    Designed,
}

/// Executor settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ExecutorOptions {
    /// Tracking tolerances and timeouts.
    pub tolerances: Tolerances,
    /// Largest joint distance between the robot and a trajectory's first waypoint, radians.
    pub start_tolerance: f64,
    /// Fine-tune point selection and IK checks.
    pub fine_tune: FineTuneOptions,
    /// Measure or use the designed points.
    pub fine_tune_mode: FineTuneMode,
    /// The camera fine-tuning looks through.
    pub camera: CameraRole,
    /// The compiler's check settings, applied to fine-tune corrections at run time.
    pub checks: BackendOptions,
}

impl Default for ExecutorOptions {
    fn default() -> ExecutorOptions {
        ExecutorOptions {
            tolerances: Tolerances::default(),
            start_tolerance: 0.05,
            fine_tune: FineTuneOptions::default(),
            fine_tune_mode: FineTuneMode::Measure,
            camera: CameraRole::Configuration,
            checks: BackendOptions::default(),
        }
    }
}

/// How an execution ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "outcome", rename_all = "snake_case")]
pub enum Outcome {
    /// Every step done.
    Completed,
    /// Stopped, robot holding.
    Aborted {
        /// The step, if the failure was in one.
        step: Option<usize>,
        /// What happened and what to do.
        reason: String,
    },
}

impl Outcome {
    /// `completed` or `aborted`.
    pub fn name(&self) -> &'static str {
        match self {
            Outcome::Completed => "completed",
            Outcome::Aborted { .. } => "aborted",
        }
    }
}

/// What an execution did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Execution {
    /// The end.
    pub outcome: Outcome,
    /// Steps completed.
    pub steps_completed: usize,
    /// Trajectories sent.
    pub trajectories_sent: usize,
    /// Gripper commands sent.
    pub gripper_commands: usize,
    /// Corrections applied.
    pub corrections: Vec<Correction>,
    /// Backend clock from the first to the last state read, seconds (simulated time on `sim`).
    pub robot_time: f64,
}

enum Stop {
    Fail(String),
}

impl From<BackendError> for Stop {
    fn from(e: BackendError) -> Stop {
        Stop::Fail(e.to_string())
    }
}

impl From<crate::trace::TraceError> for Stop {
    fn from(e: crate::trace::TraceError) -> Stop {
        Stop::Fail(format!("the run trace cannot be written ({e}); stopped rather than run untraced"))
    }
}

fn max_error(a: &Joints, b: &Joints) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// Runs `plan` on `backend`.
pub struct Executor<'a> {
    plan: &'a Plan,
    /// The robot description and workcell hashes the plan was verified against.
    verified_for: (&'a str, &'a str),
    robot: &'a Robot,
    workcell: &'a Workcell,
    opts: ExecutorOptions,
    corrected: HashMap<(usize, usize), Approved>,
    /// Built on the first fine-tune (the run-time checks of corrections).
    collision: Option<CollisionModel>,
    /// Distance between the gripper points when the second gripper closed on the garment while
    /// the other held it (the cloth between them hung free then): what span-relative stretches
    /// measure against.
    held_span: Option<f64>,
    last_target: PerArm<Joints>,
    /// Where an arm really is after a fine-tuned trajectory (replaces the next first waypoint).
    entry: PerArm<Option<Joints>>,
    report: Execution,
    first_time: Option<f64>,
    last_time: f64,
    /// Where measured fine-tunes' clouds go ([`Executor::with_clouds`]).
    clouds: Option<PathBuf>,
    /// What `learned_corner` slots pick with ([`Executor::with_corner_net`]).
    corner_net: Option<&'a OnnxCornerNet>,
}

impl<'a> Executor<'a> {
    /// An executor for `plan`, verified for `robot` in `workcell` (a run with another robot
    /// description or workcell than the plan was verified against stops before any command).
    pub fn new(
        plan: &'a VerifiedPlan,
        robot: &'a Robot,
        workcell: &'a Workcell,
        opts: ExecutorOptions,
    ) -> Executor<'a> {
        Executor {
            verified_for: plan.verified_for(),
            plan: plan.plan(),
            robot,
            workcell,
            opts,
            corrected: HashMap::new(),
            collision: None,
            held_span: None,
            last_target: plan.start.joints,
            entry: PerArm { left: None, right: None },
            report: Execution {
                outcome: Outcome::Completed,
                steps_completed: 0,
                trajectories_sent: 0,
                gripper_commands: 0,
                corrections: Vec::new(),
                robot_time: 0.0,
            },
            first_time: None,
            last_time: 0.0,
            clouds: None,
            corner_net: None,
        }
    }

    /// Writes each measured fine-tune's cloud, pick and (in the simulator) the garment's true
    /// position into `dir` as `step-NNN.json` ([`finetune::FineTuneCloud`]).
    pub fn with_clouds(mut self, dir: PathBuf) -> Executor<'a> {
        self.clouds = Some(dir);
        self
    }

    /// The corner network the plan's `learned_corner` slots pick with (a run without one stops at
    /// such a slot, before the grasp).
    pub fn with_corner_net(mut self, net: Option<&'a OnnxCornerNet>) -> Executor<'a> {
        self.corner_net = net;
        self
    }

    /// Executes the whole plan, tracing every command and state; on a failure the backend holds
    /// and the outcome says why. A trace that cannot be written also stops the run.
    pub fn run(mut self, backend: &mut dyn RobotBackend, trace: &mut TraceWriter) -> Execution {
        let mut at_step = None;
        let result = self.run_inner(backend, trace, &mut at_step);
        if let Err(Stop::Fail(reason)) = result {
            let hold = backend.hold();
            let reason = match hold {
                Ok(()) => reason,
                Err(e) => format!("{reason}; holding position also failed: {e}"),
            };
            self.report.outcome = Outcome::Aborted { step: at_step, reason };
        }
        self.report.robot_time = self.last_time - self.first_time.unwrap_or(self.last_time);
        self.report
    }

    fn observe(&mut self, state: &RobotState) {
        self.first_time.get_or_insert(state.time);
        self.last_time = state.time;
    }

    fn run_inner(
        &mut self,
        backend: &mut dyn RobotBackend,
        trace: &mut TraceWriter,
        at_step: &mut Option<usize>,
    ) -> Result<(), Stop> {
        let robot_hash = drape_core::sha256_hex(self.robot.description().to_ron().as_bytes());
        let workcell_hash = drape_compiler::target::workcell_hash(self.workcell);
        if (robot_hash.as_str(), workcell_hash.as_str()) != self.verified_for {
            return Err(Stop::Fail(
                "the plan was verified against another robot description or workcell than this run uses; verify it against this one (load it into the library for this target)".into(),
            ));
        }
        let state = backend.state()?;
        self.observe(&state);
        for arm in Arm::BOTH {
            let e = max_error(state.joints.get(arm), self.plan.start.joints.get(arm));
            if e > self.opts.start_tolerance {
                return Err(Stop::Fail(format!(
                    "the robot is not at the plan's start: the {arm} arm is {e:.3} rad from it (limit {:.3}); move it there first",
                    self.opts.start_tolerance
                )));
            }
        }
        let holding = self.plan.start.holding;
        if backend.verifies_grasps() && !state.grippers.get(holding).gripping {
            return Err(Stop::Fail(format!(
                "the plan starts with the {holding} gripper holding the garment, but it holds nothing"
            )));
        }
        trace.write(Record::Observed { step: 0, state, max_joint_error: 0.0 })?;
        if !backend.verifies_grasps() {
            trace.write(Record::Note {
                step: None,
                message: format!(
                    "the {} backend cannot tell whether a grasp caught anything: grasps are not verified",
                    backend.name()
                ),
            })?;
        }
        for (s, step) in self.plan.steps.iter().enumerate() {
            *at_step = Some(s);
            trace.write(Record::Step { index: s, label: step.label.clone(), line: step.span.line })?;
            let mut skip = 0;
            for (a, action) in step.actions.iter().enumerate() {
                if skip > 0 {
                    skip -= 1;
                    continue;
                }
                match action {
                    Action::Move(t) => {
                        let approved = match t.fine_tune_slot {
                            None => Approved { trajectory: t.clone(), origin: Origin::Plan },
                            Some(slot) => self.corrected.get(&(s, a)).cloned().ok_or_else(|| {
                                Stop::Fail(format!(
                                    "step {s} moves to a fine-tune grasp of slot {slot} before the slot was measured; the plan is inconsistent, recompile it"
                                ))
                            })?,
                        };
                        self.send(backend, trace, s, &approved)?;
                    }
                    Action::Gripper { arm, command } => {
                        // `release both`: the same command to the other gripper right after is one
                        // command to both, in the same control step (opening one first would let
                        // the stretched cloth snap towards the other).
                        let together = matches!(step.actions.get(a + 1),
                            Some(Action::Gripper { arm: other, command: c }) if other != arm && c == command);
                        if together {
                            skip = 1;
                            self.grippers(backend, trace, s, &[*arm, arm.other()], *command)?;
                        } else {
                            self.grippers(backend, trace, s, &[*arm], *command)?;
                        }
                    }
                    Action::Wait { duration } => {
                        let hold = self.hold_for(*duration);
                        self.send(backend, trace, s, &hold)?;
                    }
                    Action::FineTune { slot } => self.fine_tune(backend, trace, s, *slot)?,
                }
            }
            self.report.steps_completed += 1;
            backend.step_finished(s, &step.label);
        }
        *at_step = None;
        Ok(())
    }

    /// Whether the other arm than `arm` holds the garment when step `step` begins (by the plan).
    fn plan_holds_other(&self, step: usize, arm: Arm) -> bool {
        let other = arm.other();
        let mut holds = self.plan.start.holding == other;
        for st in &self.plan.steps[..step.min(self.plan.steps.len())] {
            for a in &st.actions {
                if let Action::Gripper { arm: g, command } = a
                    && *g == other
                {
                    holds = *command == GripperCommand::Close;
                }
            }
        }
        holds
    }

    fn collision(&mut self) -> &CollisionModel {
        let (robot, workcell) = (self.robot, self.workcell);
        self.collision.get_or_insert_with(|| CollisionModel::with_workcell(robot, workcell))
    }

    /// Standing still at the last targets sent, for `duration`.
    fn hold_for(&self, duration: f64) -> Approved {
        let point = |time| Waypoint {
            time,
            left: Some(drape_compiler::plan::ArmPoint {
                joints: self.last_target.left,
                pose: self.fk(Arm::Left, &self.last_target.left),
            }),
            right: Some(drape_compiler::plan::ArmPoint {
                joints: self.last_target.right,
                pose: self.fk(Arm::Right, &self.last_target.right),
            }),
        };
        Approved {
            trajectory: Trajectory {
                motion: Motion::Joint,
                fine_tune_slot: None,
                points: vec![point(0.0), point(duration.max(0.0))],
            },
            origin: Origin::Hold,
        }
    }

    fn fk(&self, arm: Arm, q: &Joints) -> drape_core::Pose {
        drape_core::Pose::from_isometry(&self.robot.arm(arm).fk(q))
    }

    fn send(
        &mut self,
        backend: &mut dyn RobotBackend,
        trace: &mut TraceWriter,
        step: usize,
        approved: &Approved,
    ) -> Result<(), Stop> {
        let mut entered = approved.trajectory.clone();
        let arms = entered.arms();
        for &arm in &arms {
            if let (Some(q), Some(first)) = (*self.entry.get(arm), entered.points.first_mut()) {
                let pose = self.fk(arm, &q);
                let point = match arm {
                    Arm::Left => first.left.as_mut(),
                    Arm::Right => first.right.as_mut(),
                };
                if let Some(p) = point {
                    *p = drape_compiler::plan::ArmPoint { joints: q, pose };
                }
            }
        }
        let t = &entered;
        let (Some(first), Some(last)) = (t.points.first(), t.points.last()) else {
            return Err(Stop::Fail(format!("step {step} has an empty trajectory; recompile the plan")));
        };
        let now = backend.state()?;
        self.observe(&now);
        for &arm in &arms {
            let target = first.arm(arm).map(|p| p.joints).unwrap_or(*now.joints.get(arm));
            let e = max_error(now.joints.get(arm), &target);
            if e > self.opts.start_tolerance {
                return Err(Stop::Fail(format!(
                    "step {step}: the {arm} arm is {e:.3} rad from where the next trajectory starts (limit {:.3})",
                    self.opts.start_tolerance
                )));
            }
        }
        let targets: Vec<Joints> = arms.iter().filter_map(|a| last.arm(*a).map(|p| p.joints)).collect();
        let origin = match approved.origin {
            Origin::Plan => "plan",
            Origin::FineTune => "fine_tune",
            Origin::Hold => "hold",
        };
        trace.write(Record::SentTrajectory {
            step,
            arms: arms.clone(),
            points: t.points.len(),
            duration: t.duration(),
            origin: origin.into(),
            targets,
        })?;
        self.report.trajectories_sent += 1;
        let state = backend.follow(t, &self.opts.tolerances)?;
        self.observe(&state);
        let mut worst: f64 = 0.0;
        for &arm in &arms {
            let Some(target) = last.arm(arm) else { continue };
            let e = max_error(state.joints.get(arm), &target.joints);
            worst = worst.max(e);
            *self.last_target.get_mut(arm) = target.joints;
            match approved.origin {
                Origin::FineTune => *self.entry.get_mut(arm) = Some(target.joints),
                Origin::Plan => *self.entry.get_mut(arm) = None,
                Origin::Hold => {}
            }
        }
        trace.write(Record::Observed { step, state, max_joint_error: worst })?;
        if worst > self.opts.tolerances.joint {
            return Err(Stop::Fail(format!(
                "step {step}: the robot ended {worst:.4} rad from the trajectory's end (limit {:.4})",
                self.opts.tolerances.joint
            )));
        }
        Ok(())
    }

    fn grippers(
        &mut self,
        backend: &mut dyn RobotBackend,
        trace: &mut TraceWriter,
        step: usize,
        arms: &[Arm],
        command: GripperCommand,
    ) -> Result<(), Stop> {
        let name = match command {
            GripperCommand::Open => "open",
            GripperCommand::Close => "close",
        };
        for &arm in arms {
            trace.write(Record::SentGripper { step, arm, command: name.into() })?;
        }
        self.report.gripper_commands += arms.len();
        let states = backend.grippers(arms, command, &self.opts.tolerances)?;
        let state = backend.state()?;
        self.observe(&state);
        if command == GripperCommand::Close && arms.len() == 1 && self.plan_holds_other(step, arms[0]) {
            let p = |arm: Arm| self.robot.arm(arm).fk(state.joints.get(arm)).translation.vector;
            self.held_span = Some((p(Arm::Left) - p(Arm::Right)).norm());
        }
        trace.write(Record::Observed { step, state, max_joint_error: 0.0 })?;
        for (&arm, g) in arms.iter().zip(&states) {
            match command {
                GripperCommand::Close if backend.verifies_grasps() && !g.gripping => {
                    return Err(Stop::Fail(format!(
                        "step {step}: the {arm} gripper closed on nothing (opening {:.0}%); the garment is not where the plan grasps it",
                        100.0 * g.opening
                    )));
                }
                GripperCommand::Open if backend.verifies_grasps() && (g.gripping || g.opening < 0.5) => {
                    return Err(Stop::Fail(format!(
                        "step {step}: the {arm} gripper did not open (opening {:.0}%)",
                        100.0 * g.opening
                    )));
                }
                _ => {}
            }
        }
        Ok(())
    }

    fn fine_tune(
        &mut self,
        backend: &mut dyn RobotBackend,
        trace: &mut TraceWriter,
        step: usize,
        slot_id: usize,
    ) -> Result<(), Stop> {
        let slot = self.plan.fine_tune_slots.get(slot_id).ok_or_else(|| {
            Stop::Fail(format!("step {step} refers to fine-tune slot {slot_id}, which the plan does not have"))
        })?;
        let fail = |e: finetune::FineTuneError| Stop::Fail(e.to_string());
        let (correction, nearest, cloud_points, garment_points, other_corner) = match self.opts.fine_tune_mode {
            FineTuneMode::Designed => {
                trace.write(Record::Note {
                    step: Some(step),
                    message: format!(
                        "fine-tune slot {slot_id} not measured ({} backend): grasping at the designed point",
                        backend.name()
                    ),
                })?;
                ([0.0; 3], slot.designed, 0, 0, None)
            }
            FineTuneMode::Measure => {
                let camera = self.workcell.camera(self.opts.camera).ok_or_else(|| {
                    Stop::Fail(format!("the workcell has no {:?} camera to fine-tune with", self.opts.camera))
                })?;
                let frame = backend.depth_frame(self.opts.camera)?;
                let state = backend.state()?;
                self.observe(&state);
                let grippers: Vec<[f64; 3]> = Arm::BOTH
                    .iter()
                    .map(|a| self.robot.arm(*a).fk(state.joints.get(*a)).translation.vector.into())
                    .collect();
                let cloud = finetune::point_cloud(&frame, camera);
                let search = slot.search.half_extents();
                let roi = std::array::from_fn(|i| search[i].max(self.opts.fine_tune.roi_half_extent));
                // The other gripper often waits in the camera's view: its points are not the garment.
                let placed = self.collision().robot_at(&state.joints.left, &state.joints.right);
                let not = finetune::NotGarment {
                    grippers: &grippers,
                    robot: Some(&placed),
                    table_top: self.workcell.table.top_z(),
                };
                let garment =
                    finetune::garment_points_in(&cloud, camera, slot.designed, roi, not, &self.opts.fine_tune);
                let other = slot.arm.other();
                let at =
                    |arm: Arm| -> [f64; 3] { self.robot.arm(arm).fk(state.joints.get(arm)).translation.vector.into() };
                let (nearest, c, other_corner) = if let drape_compiler::plan::Feature::Span { axis, .. } = slot.feature
                {
                    let (a, b) = (at(slot.arm), at(other));
                    let now = (0..3).map(|i| (a[i] - b[i]) * axis[i]).sum::<f64>();
                    let span = self.held_span.ok_or_else(|| {
                        Stop::Fail(format!(
                            "step {step}: a span-relative stretch, but the grippers were never seen both closed on the garment; the plan is inconsistent, recompile it"
                        ))
                    })?;
                    let c = finetune::span_correction(slot, span, now).ok_or_else(|| {
                        Stop::Fail(format!(
                            "step {step}: the span slot {slot_id} cannot be measured (span {span:.3} m)"
                        ))
                    })?;
                    trace.write(Record::Note {
                        step: Some(step),
                        message: format!(
                            "span slot {slot_id}: the grippers closed {:.1} cm apart on the garment; {} of that apart along the stretch: correction {:+.1} cm",
                            span * 100.0,
                            slot.feature.describe(),
                            (0..3).map(|i| c[i] * axis[i]).sum::<f64>() * 100.0
                        ),
                    })?;
                    (a, c, None)
                } else {
                    let holder = self.plan_holds_other(step, slot.arm).then(|| at(other));
                    let (p, c, other_corner) = if slot.feature == drape_compiler::plan::Feature::LearnedCorner {
                        let net = self.corner_net.ok_or_else(|| {
                            Stop::Fail(format!(
                                "step {step}: fine-tune slot {slot_id} picks `learned_corner`, but the run has no corner network (`models/corner`, or `--models DIR` with DIR/corner); nothing moved"
                            ))
                        })?;
                        let l = finetune::pick_learned(slot, &garment, cloud.len(), net).map_err(fail)?;
                        (l.picked, l.correction, l.other)
                    } else {
                        let (p, c) = finetune::pick(slot, &garment, cloud.len(), holder).map_err(fail)?;
                        (p, c, finetune::other_corner(slot, &garment, holder, p))
                    };
                    if let Some(dir) = &self.clouds {
                        let record = finetune::FineTuneCloud {
                            step,
                            slot: slot_id,
                            arm: slot.arm,
                            feature: slot.feature.describe(),
                            designed: slot.designed,
                            search: slot.search.half_extents(),
                            holder,
                            picked: p,
                            other_corner: other_corner.map(|o| o.0),
                            garment: garment.clone(),
                            truth: backend.garment_truth(),
                        };
                        let message = match record.write_into(dir) {
                            Ok(path) => format!("fine-tune slot {slot_id}: its cloud is in {}", path.display()),
                            Err(e) => format!("fine-tune slot {slot_id}: its cloud was not written: {e}"),
                        };
                        trace.write(Record::Note { step: Some(step), message })?;
                    }
                    (p, c, other_corner)
                };
                (c, nearest, cloud.len(), garment.len(), other_corner)
            }
        };
        // Exactly the compiler's checks on this correction, from where the arms really are; a
        // correction that fails any of them is refused before anything moves.
        let arm = slot.arm;
        let (plan, robot, checks) = (self.plan, self.robot, self.opts.checks);
        let (current, other) = (*self.last_target.get(arm), *self.last_target.get(arm.other()));
        let model = self.collision();
        let verify = |c: [f64; 3]| {
            drape_compiler::correction::verify_correction(plan, slot_id, c, current, other, robot, model, &checks)
        };
        let (verified, correction, nearest) = match (verify(correction), other_corner) {
            (Ok(v), _) => (v, correction, nearest),
            (Err(e), None) => return Err(Stop::Fail(format!("{e}; refused, nothing moved"))),
            // A corner that cannot be grasped: the far end of the other lower edge serves as well.
            (Err(e), Some((p, c))) => match verify(c) {
                Ok(v) => {
                    trace.write(Record::Note {
                        step: Some(step),
                        message: format!(
                            "fine-tune slot {slot_id}: the corner at ({:.3}, {:.3}, {:.3}) cannot be grasped ({}); grasping the corner on the other side of the lowest point, at ({:.3}, {:.3}, {:.3})",
                            nearest[0], nearest[1], nearest[2], e.reason, p[0], p[1], p[2]
                        ),
                    })?;
                    (v, c, p)
                }
                Err(e2) => {
                    return Err(Stop::Fail(format!(
                        "{e}; the corner on the other side cannot be grasped either: {}; refused, nothing moved",
                        e2.reason
                    )));
                }
            },
        };
        let (seed_correction, max_seed) = (verified.seed_correction, verified.max_seed_distance);
        let (inside, checks) = (verified.inside_compiled_envelope, verified.collision_checks);
        for (place, trajectory) in verified.trajectories {
            self.corrected.insert(place, Approved { trajectory, origin: Origin::FineTune });
        }
        let record = Correction {
            slot: slot_id,
            arm: slot.arm,
            designed: slot.designed,
            nearest,
            feature: slot.feature.describe(),
            inside_compiled_envelope: inside,
            collision_checks: checks,
            corrected: std::array::from_fn(|i| slot.designed[i] + correction[i]),
            correction,
            seed_correction,
            max_seed_distance: max_seed,
            cloud_points,
            garment_points,
        };
        trace.write(Record::FineTuned(record.clone()))?;
        self.report.corrections.push(record);
        Ok(())
    }
}
