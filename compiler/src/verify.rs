//! Verifying a plan read from disk before the robot moves: a plan file is untrusted input.
//!
//! The compiler proves a plan safe for one robot description and workcell; the file it writes
//! can then be edited, truncated, swapped or relabelled. [`verify`] checks the whole plan again,
//! with the compiler's own robot model, limits and collision model ([`Target`]) and the back
//! end's settings ([`BackendOptions`]), before the first command is sent:
//!
//! - **digest** ([`Header::digest`](crate::plan::Header::digest)): any edit of the file shows, even
//!   when the hashes of its inputs are unchanged (`E0504`);
//! - **freshness**: the robot description and workcell hashes match the target (`E0505`);
//! - **header**: the tool offset is the workcell's, `velocity_scale` is in (0, 1], accelerations,
//!   speeds and durations are positive, finite and within [`crate::bounds`]; the plan has steps;
//!   its strategy id agrees with its source path and with the spans of its steps;
//! - **every waypoint**: joints finite and within the description's limits, forward kinematics
//!   within 0.1 mm and 0.1 degree of the stored pose, collision-free, the grippers apart by the
//!   back end's clearance; slides above the table top;
//! - **between waypoints**: joint velocities within `velocity_scale` of the URDF limits,
//!   accelerations plausible against `timing.acceleration` (from and to rest, stops at the knots
//!   of joint-space motions), the joint-space interpolation collision-free (sampled as the back
//!   end samples it);
//! - **between trajectories**: each starts where the arm is (the plan's start or the end of the
//!   previous motion of that arm), step times and durations add up;
//! - **grippers**: the plan ends with the garment released;
//! - **fine-tune slots**: search radius, offset and envelope finite and within bounds, the
//!   verified samples inside the envelope and covering its grid at the stated resolution, the
//!   first (the zero correction) the designed path joint for joint, each sample's joints within
//!   limits, at the shifted waypoints (position and orientation, the target the runtime solves)
//!   and collision-free, including the motions into and out of the shifted grasp; every shifted
//!   trajectory is measured first.
//!
//! A plan that passes becomes a [`VerifiedPlan`], which only this module can make and which the
//! runtime's executor requires. Every [`PlanFault`] names the step, action, waypoint, arm and
//! joint and the numbers found and allowed; the fix is always to recompile.

// `!(x <= limit)` on purpose throughout: a NaN must fail every check.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::collections::HashSet;
use std::fmt;
use std::ops::Deref;
use std::path::{Path, PathBuf};

use drape_core::{Arm, StrategyId};
use drape_grammar::diagnostics::Code;
use drape_robot::nalgebra::{Quaternion, UnitQuaternion, Vector3};
use drape_robot::{DOF, Joints};
use rayon::prelude::*;
use serde::Serialize;

use crate::BackendOptions;
use crate::bounds::*;
use crate::plan::{
    Action, Envelope, Feature, FineTuneSlot, GripperCommand, Motion, PerArm, Plan, StepKind, Trajectory,
};
use crate::target::Target;

/// Largest distance of forward kinematics from a stored position, metres (the IK tolerance).
const POSITION_TOLERANCE: f64 = 1e-4 + 1e-9;
/// Largest angle between forward kinematics and a stored orientation, radians.
const ROTATION_TOLERANCE: f64 = 0.1 * std::f64::consts::PI / 180.0 + 1e-9;
/// Largest gap between where an arm is and where its next trajectory starts, radians. The
/// compiler starts every trajectory exactly where the previous one ended.
pub const CONTINUITY_TOLERANCE: f64 = 1e-6;
/// Relative slack of the velocity and acceleration checks (rounding of the time parameterisation).
const RATE_SLACK: f64 = 1e-3;
/// Absolute slack of the same checks, radians.
const RATE_EPS: f64 = 1e-9;
/// Slack of sums of durations, seconds.
const TIME_EPS: f64 = 1e-6;
/// Faults kept in detail; the rest are counted.
const MAX_FAULTS: usize = 50;

/// What kind of problem a fault is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// The digest does not match the content: the file was edited.
    Digest,
    /// Compiled for another robot description or workcell.
    Stale,
    /// A header value out of range.
    Header,
    /// The plan's steps, actions or slots do not fit together.
    Structure,
    /// The strategy id disagrees with its source path or its steps.
    Label,
    /// A joint beyond its limit, or not a finite number.
    JointLimit,
    /// Forward kinematics of the joints is not the stored pose.
    Kinematics,
    /// A joint faster than the velocity limit.
    Velocity,
    /// A joint accelerating faster than the acceleration limit.
    Acceleration,
    /// A trajectory that does not start where the arm is.
    Continuity,
    /// Step times and durations that do not add up.
    Timing,
    /// A collision at or between waypoints.
    Collision,
    /// The grippers closer than the clearance.
    Clearance,
    /// A slide below the table top or ending off the table.
    Table,
    /// The garment still held when the plan ends.
    Grippers,
    /// A fine-tune slot out of bounds or its verified envelope inconsistent.
    FineTune,
}

/// One reason a plan is refused.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanFault {
    /// What kind of problem.
    pub kind: FaultKind,
    /// The step (index into the plan's steps).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub step: Option<usize>,
    /// The action within the step.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub action: Option<usize>,
    /// The waypoint within the trajectory (or the sample of a fine-tune slot).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub waypoint: Option<usize>,
    /// The arm.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub arm: Option<Arm>,
    /// The joint's name.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub joint: Option<String>,
    /// The value found.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub found: Option<f64>,
    /// The limit it breaks.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub limit: Option<f64>,
    /// What is wrong, with the numbers.
    pub message: String,
}

impl PlanFault {
    fn new(kind: FaultKind, message: impl Into<String>) -> PlanFault {
        PlanFault {
            kind,
            step: None,
            action: None,
            waypoint: None,
            arm: None,
            joint: None,
            found: None,
            limit: None,
            message: message.into(),
        }
    }

    fn at(mut self, step: usize, action: Option<usize>, waypoint: Option<usize>) -> PlanFault {
        self.step = Some(step);
        self.action = action;
        self.waypoint = waypoint;
        self
    }

    fn arm(mut self, arm: Arm) -> PlanFault {
        self.arm = Some(arm);
        self
    }

    fn joint(mut self, name: &str) -> PlanFault {
        self.joint = Some(name.to_string());
        self
    }

    fn numbers(mut self, found: f64, limit: f64) -> PlanFault {
        self.found = Some(found);
        self.limit = Some(limit);
        self
    }

    /// The diagnostic code: `E0504` for a digest mismatch, `E0505` for a stale plan, `E0503`
    /// for everything else.
    pub fn code(&self) -> Code {
        match self.kind {
            FaultKind::Digest => Code::PlanTampered,
            FaultKind::Stale => Code::StalePlan,
            _ => Code::PlanUnverified,
        }
    }

    /// `step 3, action 1, waypoint 4, left arm, left_s1`: where the fault is.
    pub fn place(&self) -> String {
        let mut parts = Vec::new();
        if let Some(s) = self.step {
            parts.push(format!("step {s}"));
        }
        if let Some(a) = self.action {
            parts.push(format!("action {a}"));
        }
        if let Some(w) = self.waypoint {
            parts.push(format!("waypoint {w}"));
        }
        if let Some(a) = self.arm {
            parts.push(format!("{a} arm"));
        }
        if let Some(j) = &self.joint {
            parts.push(j.clone());
        }
        parts.join(", ")
    }
}

impl fmt::Display for PlanFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let place = self.place();
        if place.is_empty() { write!(f, "{}", self.message) } else { write!(f, "{place}: {}", self.message) }
    }
}

/// Why a plan was refused: every fault found (the first [`MAX_FAULTS`] in detail).
#[derive(Debug, Clone, PartialEq, Serialize, thiserror::Error)]
pub struct PlanFaults {
    /// The plan's strategy (as its header says).
    pub strategy: StrategyId,
    /// The faults, in plan order (the digest first).
    pub faults: Vec<PlanFault>,
    /// Faults found beyond those listed.
    pub more: usize,
}

impl PlanFaults {
    /// The code of the most important fault (digest, then staleness, then the rest).
    pub fn code(&self) -> Code {
        let has = |k: FaultKind| self.faults.iter().any(|f| f.kind == k);
        if has(FaultKind::Digest) {
            Code::PlanTampered
        } else if has(FaultKind::Stale) {
            Code::StalePlan
        } else {
            Code::PlanUnverified
        }
    }

    /// Whether some fault is of `kind`.
    pub fn has(&self, kind: FaultKind) -> bool {
        self.faults.iter().any(|f| f.kind == kind)
    }

    /// Every fault on its own line, then what to do.
    pub fn details(&self) -> String {
        let mut out = format!("{}: the plan for {} is refused before anything moves:\n", self.code(), self.strategy);
        for f in &self.faults {
            out.push_str(&format!("  - {f}\n"));
        }
        if self.more > 0 {
            out.push_str(&format!("  - and {} more\n", self.more));
        }
        out.push_str("  recompile it with `drape compile` (a plan is only valid as the compiler wrote it)");
        out
    }

    fn total(&self) -> usize {
        self.faults.len() + self.more
    }
}

impl fmt::Display for PlanFaults {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let n = self.total();
        let shown: Vec<String> = self.faults.iter().take(3).map(|f| f.to_string()).collect();
        let rest = if n > shown.len() { format!("; and {} more", n - shown.len()) } else { String::new() };
        write!(
            f,
            "{}: the plan for {} failed verification ({n} problem{}): {}{rest}; recompile it with `drape compile`",
            self.code(),
            self.strategy,
            if n == 1 { "" } else { "s" },
            shown.join("; ")
        )
    }
}

/// A plan that passed [`verify`] against a target. Only this module makes them; the runtime's
/// executor runs nothing else. It reads as the plan it holds (`Deref<Target = Plan>`).
#[derive(Debug, Clone, PartialEq)]
pub struct VerifiedPlan {
    plan: Plan,
    robot_hash: String,
    workcell_hash: String,
}

impl VerifiedPlan {
    /// The plan.
    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// The plan, no longer marked verified.
    pub fn into_plan(self) -> Plan {
        self.plan
    }

    /// The robot description and workcell hashes it was verified against.
    pub fn verified_for(&self) -> (&str, &str) {
        (&self.robot_hash, &self.workcell_hash)
    }
}

impl Deref for VerifiedPlan {
    type Target = Plan;
    fn deref(&self) -> &Plan {
        &self.plan
    }
}

impl AsRef<Plan> for VerifiedPlan {
    fn as_ref(&self) -> &Plan {
        &self.plan
    }
}

/// Verifies `plan` against `target` with the back end's settings `opts` (see the module docs).
pub fn verify(plan: Plan, target: &Target, opts: &BackendOptions) -> Result<VerifiedPlan, PlanFaults> {
    check(&plan, target, opts)?;
    Ok(VerifiedPlan { plan, robot_hash: target.robot_hash.clone(), workcell_hash: target.workcell_hash.clone() })
}

/// The checks of [`verify`] without taking the plan (for tools that show an unverified plan).
pub fn check(plan: &Plan, target: &Target, opts: &BackendOptions) -> Result<(), PlanFaults> {
    let mut v = Verifier { plan, target, opts, faults: Vec::new(), more: 0 };
    v.run();
    if v.faults.is_empty() {
        Ok(())
    } else {
        Err(PlanFaults { strategy: plan.header.strategy, faults: v.faults, more: v.more })
    }
}

/// The fine-tune grid the compiler verifies for `envelope` at `resolution` (the centre first).
pub fn envelope_grid(envelope: &Envelope, resolution: f64) -> Vec<[f64; 3]> {
    crate::backend::envelope::grid(&correction(envelope), Some(resolution)).1
}

/// The grid spacing the compiler uses for `envelope` with `opts`.
pub fn envelope_resolution(envelope: &Envelope, opts: &BackendOptions) -> f64 {
    crate::backend::envelope::grid(&correction(envelope), opts.envelope_resolution).0
}

fn correction(envelope: &Envelope) -> crate::ir::Correction {
    match *envelope {
        Envelope::Sphere { radius } => crate::ir::Correction::Sphere { radius },
        Envelope::Box { half_extents } => crate::ir::Correction::Box { half_extents },
    }
}

/// A number for a message: `-3`, `0.0018`, `1.000e308`.
pub fn num(x: f64) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    let a = x.abs();
    if a != 0.0 && !(1e-4..1e6).contains(&a) {
        return format!("{x:.3e}");
    }
    let s = format!("{x:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".to_string() } else { s.to_string() }
}

/// `towel/3` from `.../towel/3.drape` (the library layout), if the path follows it.
fn id_from_path(path: &Path) -> Option<StrategyId> {
    let configuration = path.file_stem()?.to_str()?.parse().ok()?;
    let shape = path.parent()?.file_name()?.to_str()?.parse().ok()?;
    if path.extension()? != "drape" {
        return None;
    }
    Some(StrategyId { shape, configuration })
}

/// The first joint of `q` that is not finite or beyond its limit.
fn joint_fault(chain: &drape_robot::Chain, q: &Joints) -> Option<PlanFault> {
    (0..DOF).find_map(|i| {
        let name = &chain.joint_names()[i];
        let (lo, hi, v) = (chain.lower()[i], chain.upper()[i], q[i]);
        let f = if !v.is_finite() {
            PlanFault::new(FaultKind::JointLimit, format!("{name} is {}, not a number", num(v)))
        } else if v < lo - drape_robot::kinematics::LIMIT_EPS {
            PlanFault::new(
                FaultKind::JointLimit,
                format!("{name} = {} rad is beyond its lower limit {} rad", num(v), num(lo)),
            )
            .numbers(v, lo)
        } else if v > hi + drape_robot::kinematics::LIMIT_EPS {
            PlanFault::new(
                FaultKind::JointLimit,
                format!("{name} = {} rad is beyond its upper limit {} rad", num(v), num(hi)),
            )
            .numbers(v, hi)
        } else {
            return None;
        };
        Some(f.arm(chain.side()).joint(name))
    })
}

fn finite(xs: &[f64]) -> bool {
    xs.iter().all(|x| x.is_finite())
}

/// A finite vector of length 1 (within 1e-6).
fn unit(v: &[f64; 3]) -> bool {
    finite(v) && ((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt() - 1.0).abs() <= 1e-6
}

/// How many pieces a joint-space interpolation from `a` to `b` (both arms) is sampled in, at most
/// `step` radians apart; `None` when an end lies beyond its arm's joint limits (or is not finite):
/// such a motion is refused, and its sampling would never end (a joint edited to 1e300).
fn pieces(target: &Target, a: &PerArm<Joints>, b: &PerArm<Joints>, step: f64) -> Option<usize> {
    let within = |q: &PerArm<Joints>| Arm::BOTH.iter().all(|&arm| target.robot.arm(arm).within_limits(q.get(arm)));
    if !(within(a) && within(b)) {
        return None;
    }
    let d = max_delta(&a.left, &b.left).max(max_delta(&a.right, &b.right));
    Some((d / step).ceil() as usize)
}

/// The fault of a motion whose end lies beyond the joint limits.
fn beyond_limits(what: &str) -> PlanFault {
    PlanFault::new(FaultKind::JointLimit, format!("{what} starts or ends beyond the joint limits"))
}

fn max_delta(a: &Joints, b: &Joints) -> f64 {
    (0..DOF).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max)
}

fn lerp(a: &Joints, b: &Joints, u: f64) -> Joints {
    std::array::from_fn(|i| a[i] + (b[i] - a[i]) * u)
}

fn pair(arm: Arm, q: Joints, other: Joints) -> PerArm<Joints> {
    match arm {
        Arm::Left => PerArm { left: q, right: other },
        Arm::Right => PerArm { left: other, right: q },
    }
}

fn unit_quaternion(o: &[f64; 4]) -> Option<UnitQuaternion<f64>> {
    let q = Quaternion::new(o[3], o[0], o[1], o[2]);
    let n = q.norm();
    (finite(o) && (n - 1.0).abs() <= 1e-6).then(|| UnitQuaternion::new_unchecked(q / n))
}

/// One trajectory in plan order, with the state of both arms before it.
struct Placed<'p> {
    step: usize,
    action: usize,
    before: PerArm<Joints>,
    trajectory: &'p Trajectory,
}

struct Verifier<'a> {
    plan: &'a Plan,
    target: &'a Target,
    opts: &'a BackendOptions,
    faults: Vec<PlanFault>,
    more: usize,
}

impl<'a> Verifier<'a> {
    fn push(&mut self, f: PlanFault) {
        if self.faults.len() < MAX_FAULTS {
            self.faults.push(f);
        } else {
            self.more += 1;
        }
    }

    /// Expensive checks stop once the plan is clearly broken.
    fn hopeless(&self) -> bool {
        self.more > 0
    }

    fn run(&mut self) {
        let plan = self.plan;
        if plan.header.digest.is_empty() {
            self.push(PlanFault::new(
                FaultKind::Digest,
                "the plan has no digest: it was not written by this drape's compiler",
            ));
        } else if !plan.digest_matches() {
            let short = |s: &str| s.chars().take(12).collect::<String>();
            self.push(PlanFault::new(
                FaultKind::Digest,
                format!(
                    "the digest does not match the content (recorded {}, computed {}): the file was edited after it was compiled",
                    short(&plan.header.digest),
                    short(&plan.compute_digest())
                ),
            ));
        }
        if let Err(stale) = plan.check_fresh(None, &self.target.robot_hash, &self.target.workcell_hash) {
            self.push(PlanFault::new(
                FaultKind::Stale,
                format!(
                    "compiled for another {} (plan {}, now {})",
                    stale.what.trim_start_matches("the "),
                    stale.planned,
                    stale.current
                ),
            ));
        }
        self.header();
        self.label();
        if plan.steps.len() > MAX_STEPS {
            self.push(PlanFault::new(
                FaultKind::Structure,
                format!("the plan has {} steps, more than the {MAX_STEPS} drape accepts", plan.steps.len()),
            ));
            return;
        }
        let waypoints: usize = plan.trajectories().map(|(_, t)| t.points.len()).sum();
        if waypoints > MAX_WAYPOINTS {
            self.push(PlanFault::new(
                FaultKind::Structure,
                format!("the plan has {waypoints} waypoints, more than the {MAX_WAYPOINTS} drape accepts"),
            ));
            return;
        }
        if plan.steps.is_empty() {
            self.push(PlanFault::new(
                FaultKind::Structure,
                "the plan has no steps: it would \"complete\" with the garment still held",
            ));
        }
        if !self.start() {
            return;
        }
        let placed = self.steps();
        if !self.hopeless() {
            for slot in &plan.fine_tune_slots {
                self.slot(slot, &placed);
            }
        }
    }

    // -------------------------------------------------------------------------------- header

    fn header(&mut self) {
        let h = &self.plan.header;
        let offset = self.target.robot.tool_offset();
        if !(h.tool_offset.is_finite() && (h.tool_offset - offset).abs() <= 1e-9) {
            self.push(
                PlanFault::new(
                    FaultKind::Header,
                    format!("tool_offset is {} m, the workcell's is {} m", num(h.tool_offset), num(offset)),
                )
                .numbers(h.tool_offset, offset),
            );
        }
        let t = &h.timing;
        let mut range = |name: &str, v: f64, lo_open: f64, hi: f64, unit: &str| {
            if !(v.is_finite() && v > lo_open && v <= hi) {
                self.push(
                    PlanFault::new(
                        FaultKind::Header,
                        format!(
                            "timing.{name} is {}{unit}, it must be more than {} and at most {}{unit}",
                            num(v),
                            num(lo_open),
                            num(hi)
                        ),
                    )
                    .numbers(v, hi),
                );
            }
        };
        range("velocity_scale", t.velocity_scale, 0.0, 1.0, "");
        range("acceleration", t.acceleration, 0.0, MAX_ACCELERATION, " rad/s^2");
        range("cartesian_speed", t.cartesian_speed, 0.0, MAX_SPEED, " m/s");
        if !(t.gripper_time.is_finite() && (0.0..=MAX_GRIPPER_TIME).contains(&t.gripper_time)) {
            self.push(
                PlanFault::new(
                    FaultKind::Header,
                    format!(
                        "timing.gripper_time is {} s, it must be 0 to {} s",
                        num(t.gripper_time),
                        num(MAX_GRIPPER_TIME)
                    ),
                )
                .numbers(t.gripper_time, MAX_GRIPPER_TIME),
            );
        }
        let max_total = MAX_DURATION * self.plan.steps.len().max(1) as f64;
        if !(h.duration.is_finite() && h.duration >= 0.0 && h.duration <= max_total) {
            self.push(
                PlanFault::new(
                    FaultKind::Header,
                    format!("the duration is {} s, it must be 0 to {} s", num(h.duration), num(max_total)),
                )
                .numbers(h.duration, max_total),
            );
        }
        let texts = [("drape_version", h.drape_version.len(), 64), ("description", h.description.len(), MAX_TEXT)];
        for (name, len, max) in texts {
            if len > max {
                self.push(PlanFault::new(
                    FaultKind::Header,
                    format!("the {name} is {len} bytes long, more than the {max} a plan may carry"),
                ));
            }
        }
    }

    fn label(&mut self) {
        let h = &self.plan.header;
        if let Some(id) = id_from_path(&h.source)
            && id != h.strategy
        {
            self.push(PlanFault::new(
                FaultKind::Label,
                format!(
                    "the plan says it is {} but was compiled from {}, the library's file for {id}",
                    h.strategy,
                    h.source.display()
                ),
            ));
        }
        for (i, step) in self.plan.steps.iter().enumerate() {
            let mut outer = &step.span;
            let mut depth = 0;
            while let Some(parent) = &outer.called_from {
                outer = parent;
                depth += 1;
                if depth > MAX_NESTING + 1 {
                    break;
                }
            }
            if depth > MAX_NESTING + 1 {
                self.push(
                    PlanFault::new(FaultKind::Label, format!("its routine calls nest more than {MAX_NESTING} deep"))
                        .at(i, None, None),
                );
            } else if !same_file(&outer.file, &h.source) {
                self.push(
                    PlanFault::new(
                        FaultKind::Label,
                        format!(
                            "the step comes from {}, not from the plan's source {}",
                            outer.file.display(),
                            h.source.display()
                        ),
                    )
                    .at(i, None, None),
                );
            }
            if step.label.len() > MAX_TEXT {
                self.push(
                    PlanFault::new(FaultKind::Structure, format!("its label is {} bytes long", step.label.len()))
                        .at(i, None, None),
                );
            }
        }
    }

    // -------------------------------------------------------------------------------- states

    /// Limits, kinematics, collisions and clearance of the start; `false` when nothing later can
    /// be checked against it.
    fn start(&mut self) -> bool {
        let s = &self.plan.start;
        let mut ok = true;
        for arm in Arm::BOTH {
            let q = s.joints.get(arm);
            if !self.joints_ok(q, arm, |f| f) {
                ok = false;
                continue;
            }
            let pose = s.poses.get(arm);
            if let Some(f) = self.pose_fault(arm, q, &pose.position, &pose.orientation) {
                self.push(f.arm(arm).prefix("the start pose: "));
            }
        }
        if ok {
            self.configuration(&s.joints, |f| f.prefix("at the start: "));
        }
        ok
    }

    /// Finite and within limits; reports the first bad joint through `place`.
    fn joints_ok(&mut self, q: &Joints, arm: Arm, place: impl Fn(PlanFault) -> PlanFault) -> bool {
        match joint_fault(self.target.robot.arm(arm), q) {
            Some(f) => {
                self.push(place(f));
                false
            }
            None => true,
        }
    }

    /// Forward kinematics of `q` against a stored pose.
    fn pose_fault(&self, arm: Arm, q: &Joints, position: &[f64; 3], orientation: &[f64; 4]) -> Option<PlanFault> {
        let fk = self.target.robot.arm(arm).fk(q);
        if !finite(position) {
            return Some(PlanFault::new(FaultKind::Kinematics, "the stored position is not finite"));
        }
        let d = (fk.translation.vector - Vector3::from(*position)).norm();
        if !(d <= POSITION_TOLERANCE) {
            return Some(
                PlanFault::new(
                    FaultKind::Kinematics,
                    format!(
                        "the joints put the gripper {} mm from the stored position (at most {} mm)",
                        num(d * 1e3),
                        num(POSITION_TOLERANCE * 1e3)
                    ),
                )
                .numbers(d, POSITION_TOLERANCE),
            );
        }
        let Some(stored) = unit_quaternion(orientation) else {
            return Some(PlanFault::new(FaultKind::Kinematics, "the stored orientation is not a unit quaternion"));
        };
        let angle = fk.rotation.angle_to(&stored);
        if !(angle <= ROTATION_TOLERANCE) {
            return Some(
                PlanFault::new(
                    FaultKind::Kinematics,
                    format!(
                        "the joints turn the gripper {} deg from the stored orientation (at most 0.1 deg)",
                        num(angle.to_degrees())
                    ),
                )
                .numbers(angle, ROTATION_TOLERANCE),
            );
        }
        None
    }

    /// Collisions and clearance of one configuration of both arms; `false` on a fault.
    fn configuration(&mut self, q: &PerArm<Joints>, place: impl Fn(PlanFault) -> PlanFault) -> bool {
        let model = &self.target.collision;
        if model.in_collision(&q.left, &q.right) {
            let contacts = model.colliding_pairs(&q.left, &q.right);
            let list: Vec<String> = contacts
                .iter()
                .take(3)
                .map(|c| format!("{} <-> {} ({} mm deep)", c.a, c.b, num(c.depth * 1e3)))
                .collect();
            let what = if list.is_empty() {
                "the arms collide".to_string()
            } else {
                format!("collision: {}", list.join(", "))
            };
            self.push(place(PlanFault::new(FaultKind::Collision, what)));
            return false;
        }
        let tool = |arm: Arm, j: &Joints| self.target.robot.arm(arm).fk_frame(j).p;
        let d = (tool(Arm::Left, &q.left) - tool(Arm::Right, &q.right)).norm();
        if d < self.opts.gripper_clearance {
            self.push(place(
                PlanFault::new(
                    FaultKind::Clearance,
                    format!(
                        "the grippers are {} cm apart, closer than the {} cm clearance",
                        num(d * 100.0),
                        num(self.opts.gripper_clearance * 100.0)
                    ),
                )
                .numbers(d, self.opts.gripper_clearance),
            ));
            return false;
        }
        true
    }

    /// The joint-space interpolation from `a` to `b`, sampled every `step` radians (ends excluded).
    fn between(
        &mut self,
        a: &PerArm<Joints>,
        b: &PerArm<Joints>,
        step: f64,
        place: impl Fn(PlanFault) -> PlanFault,
    ) -> bool {
        let Some(n) = pieces(self.target, a, b, step) else {
            self.push(place(beyond_limits("the motion")));
            return false;
        };
        for k in 1..n {
            let u = k as f64 / n as f64;
            let q = PerArm { left: lerp(&a.left, &b.left, u), right: lerp(&a.right, &b.right, u) };
            if !self.configuration(&q, |f| place(f.prefix(&format!("{:.0}% of the way to it: ", 100.0 * u)))) {
                return false;
            }
        }
        true
    }

    // -------------------------------------------------------------------------------- steps

    fn steps(&mut self) -> Vec<Placed<'a>> {
        let plan = self.plan;
        let mut q = plan.start.joints;
        let mut holding = PerArm { left: plan.start.holding == Arm::Left, right: plan.start.holding == Arm::Right };
        let mut measured: HashSet<usize> = HashSet::new();
        let mut placed = Vec::new();
        let mut time = 0.0;
        let gripper_time = plan.header.timing.gripper_time;
        for (i, step) in plan.steps.iter().enumerate() {
            if !(step.start_time.is_finite() && (step.start_time - time).abs() <= TIME_EPS * (1.0 + time.abs())) {
                self.push(
                    PlanFault::new(
                        FaultKind::Timing,
                        format!(
                            "it starts at {} s, but the steps before it end at {} s",
                            num(step.start_time),
                            num(time)
                        ),
                    )
                    .at(i, None, None)
                    .numbers(step.start_time, time),
                );
            }
            let mut sum = 0.0;
            for (a, action) in step.actions.iter().enumerate() {
                match action {
                    Action::Move(t) => {
                        if let Some(slot) = t.fine_tune_slot {
                            self.tagged(i, a, slot, t, &measured);
                        }
                        placed.push(Placed { step: i, action: a, before: q, trajectory: t });
                        if !self.hopeless() {
                            self.trajectory(i, a, step.kind, t, &mut q);
                        }
                        sum += t.duration();
                    }
                    Action::Gripper { arm, command } => {
                        *holding.get_mut(*arm) = *command == GripperCommand::Close;
                        sum += gripper_time;
                    }
                    Action::Wait { duration } => {
                        if !(duration.is_finite() && (0.0..=MAX_DURATION).contains(duration)) {
                            self.push(
                                PlanFault::new(
                                    FaultKind::Timing,
                                    format!("it waits {} s, it may wait 0 to {} s", num(*duration), num(MAX_DURATION)),
                                )
                                .at(i, Some(a), None)
                                .numbers(*duration, MAX_DURATION),
                            );
                        }
                        sum += duration;
                    }
                    Action::FineTune { slot } => {
                        if !measured.insert(*slot) {
                            self.push(
                                PlanFault::new(
                                    FaultKind::Structure,
                                    format!("fine-tune slot {slot} is measured twice"),
                                )
                                .at(i, Some(a), None),
                            );
                        }
                        if plan.fine_tune_slots.get(*slot).is_some_and(|s| s.step != i) {
                            self.push(
                                PlanFault::new(
                                    FaultKind::Structure,
                                    format!(
                                        "fine-tune slot {slot} belongs to step {}",
                                        plan.fine_tune_slots[*slot].step
                                    ),
                                )
                                .at(i, Some(a), None),
                            );
                        }
                    }
                }
            }
            if !(step.duration.is_finite() && (step.duration - sum).abs() <= TIME_EPS * (1.0 + sum.abs())) {
                self.push(
                    PlanFault::new(
                        FaultKind::Timing,
                        format!("its duration is {} s, its actions take {} s", num(step.duration), num(sum)),
                    )
                    .at(i, None, None)
                    .numbers(step.duration, sum),
                );
            }
            // Chained through the stated durations, so that one wrong duration is one fault.
            time += if step.duration.is_finite() { step.duration } else { sum };
        }
        let total = plan.header.duration;
        if !(total.is_finite() && (total - time).abs() <= TIME_EPS * (1.0 + time.abs())) {
            self.push(
                PlanFault::new(
                    FaultKind::Timing,
                    format!("the plan says it takes {} s, its steps take {} s", num(total), num(time)),
                )
                .numbers(total, time),
            );
        }
        for arm in Arm::BOTH {
            if *holding.get(arm) && !plan.steps.is_empty() {
                self.push(
                    PlanFault::new(
                        FaultKind::Grippers,
                        format!("the {arm} gripper still holds the garment when the plan ends (strategies end with `release`)"),
                    )
                    .arm(arm),
                );
            }
        }
        placed
    }

    /// A trajectory shifted by a fine-tune slot: measured first, in the slot's step, moving only
    /// the slot's arm.
    fn tagged(&mut self, i: usize, a: usize, slot: usize, t: &Trajectory, measured: &HashSet<usize>) {
        let Some(s) = self.plan.fine_tune_slots.get(slot) else { return };
        let mut problems = Vec::new();
        if !measured.contains(&slot) {
            problems.push(format!("it is shifted by fine-tune slot {slot} before the slot is measured"));
        }
        // A span slot (`ramp`) is carried through the arm's later motions, alone or with the other
        // arm; a grasp's slot shifts only its own step's motions of its arm.
        if s.ramp {
            if i < s.step {
                problems.push(format!(
                    "it is shifted by fine-tune slot {slot}, which is measured later, in step {}",
                    s.step
                ));
            }
            if !t.arms().contains(&s.arm) {
                problems
                    .push(format!("it is shifted by fine-tune slot {slot} of the {} arm but does not move it", s.arm));
            }
        } else if s.step != i {
            problems.push(format!("it is shifted by fine-tune slot {slot}, which belongs to step {}", s.step));
        }
        if !s.ramp && t.arms() != [s.arm] {
            problems.push(format!(
                "it is shifted by fine-tune slot {slot} of the {} arm but moves {}",
                s.arm,
                t.arms().iter().map(|a| a.to_string()).collect::<Vec<_>>().join(" and ")
            ));
        }
        for p in problems {
            self.push(PlanFault::new(FaultKind::Structure, p).at(i, Some(a), None));
        }
    }

    fn trajectory(&mut self, i: usize, a: usize, kind: StepKind, t: &Trajectory, q: &mut PerArm<Joints>) {
        let arms = t.arms();
        let at = |w: Option<usize>| move |f: PlanFault| f.at(i, Some(a), w);
        if arms.is_empty() {
            self.push(at(None)(PlanFault::new(FaultKind::Structure, "the trajectory moves no arm")));
            return;
        }
        let Some(first) = t.points.first() else { return };
        if first.time.abs() > 1e-12 {
            self.push(at(Some(0))(PlanFault::new(
                FaultKind::Timing,
                format!("the trajectory starts at {} s, not at 0", num(first.time)),
            )));
        }
        if !(t.duration() <= MAX_DURATION) {
            self.push(at(None)(PlanFault::new(
                FaultKind::Timing,
                format!("the trajectory takes {} s, more than {} s", num(t.duration()), num(MAX_DURATION)),
            )));
        }
        // Continuity: it starts where the arm is.
        for &arm in &arms {
            let Some(p) = first.arm(arm) else { continue };
            let d = max_delta(q.get(arm), &p.joints);
            if !(d <= CONTINUITY_TOLERANCE) {
                let (j, _) = (0..DOF)
                    .map(|k| (k, (q.get(arm)[k] - p.joints[k]).abs()))
                    .fold((0, -1.0), |m, x| if x.1 > m.1 { x } else { m });
                let name = self.target.robot.arm(arm).joint_names()[j].clone();
                self.push(at(Some(0))(
                    PlanFault::new(
                        FaultKind::Continuity,
                        format!(
                            "the trajectory starts {} rad from where the arm is after the previous motion (at most {} rad)",
                            num(d),
                            num(CONTINUITY_TOLERANCE)
                        ),
                    )
                    .arm(arm)
                    .joint(&name)
                    .numbers(d, CONTINUITY_TOLERANCE),
                ));
            }
        }
        // Every waypoint: limits and kinematics.
        let mut sound = true;
        for (k, p) in t.points.iter().enumerate() {
            for &arm in &arms {
                let Some(ap) = p.arm(arm) else { continue };
                if !self.joints_ok(&ap.joints, arm, at(Some(k))) {
                    sound = false;
                    continue;
                }
                if let Some(f) = self.pose_fault(arm, &ap.joints, &ap.pose.position, &ap.pose.orientation) {
                    self.push(at(Some(k))(f.arm(arm)));
                }
            }
        }
        // Rates between waypoints.
        self.rates(i, a, t, &arms);
        if !sound || self.hopeless() {
            // Not a configuration the collision model can place; already refused.
            for &arm in &arms {
                if let Some(p) = t.points.last().and_then(|p| p.arm(arm)) {
                    *q.get_mut(arm) = p.joints;
                }
            }
            return;
        }
        // Collisions and clearance at and between waypoints (as the back end checks them).
        let config = |p: &crate::plan::Waypoint, q: &PerArm<Joints>| {
            let mut c = *q;
            for &arm in &arms {
                if let Some(ap) = p.arm(arm) {
                    *c.get_mut(arm) = ap.joints;
                }
            }
            c
        };
        let mut prev = config(first, q);
        for (k, p) in t.points.iter().enumerate().skip(1) {
            let here = config(p, q);
            if self.configuration(&here, at(Some(k))) {
                self.between(&prev, &here, self.opts.collision_step, |f| at(Some(k))(f.prefix("on the way to it: ")));
            }
            prev = here;
        }
        if kind == StepKind::Slide {
            self.slide(i, a, t, &arms);
        }
        *q = prev;
    }

    /// Joint velocities and accelerations between the waypoints of one trajectory.
    fn rates(&mut self, i: usize, a: usize, t: &Trajectory, arms: &[Arm]) {
        let scale = self.plan.header.timing.velocity_scale;
        let accel = self.plan.header.timing.acceleration;
        if !(scale.is_finite() && scale > 0.0 && accel.is_finite() && accel > 0.0) {
            return; // refused in the header
        }
        let slack = |x: f64| x * (1.0 + RATE_SLACK) + RATE_EPS;
        let stops = t.motion == Motion::Joint;
        for &arm in arms {
            let chain = self.target.robot.arm(arm);
            let names = chain.joint_names().to_vec();
            let vel = *chain.velocity_limits();
            // (waypoint index of the segment's end, joint deltas, duration) of segments that move.
            let mut segs: Vec<(usize, Joints, f64)> = Vec::new();
            for (k, w) in t.points.windows(2).enumerate() {
                let (Some(p0), Some(p1)) = (w[0].arm(arm), w[1].arm(arm)) else { continue };
                let dt = w[1].time - w[0].time;
                let dq: Joints = std::array::from_fn(|j| p1.joints[j] - p0.joints[j]);
                for j in 0..DOF {
                    let limit = vel[j] * scale;
                    if !(dq[j].abs() <= slack(limit * dt)) {
                        let found = if dt > 0.0 { dq[j].abs() / dt } else { f64::INFINITY };
                        self.push(
                            PlanFault::new(
                                FaultKind::Velocity,
                                format!(
                                    "{} moves {} rad in {} s: {} rad/s, faster than its limit {} rad/s ({} of {} rad/s)",
                                    names[j],
                                    num(dq[j]),
                                    num(dt),
                                    num(found),
                                    num(limit),
                                    num(scale),
                                    num(vel[j])
                                ),
                            )
                            .at(i, Some(a), Some(k + 1))
                            .arm(arm)
                            .joint(&names[j])
                            .numbers(found, limit),
                        );
                        return;
                    }
                }
                if dt > 0.0 && dq.iter().any(|d| d.abs() > RATE_EPS) {
                    segs.push((k + 1, dq, dt));
                }
            }
            let n = segs.len();
            for (s, &(k, dq, dt)) in segs.iter().enumerate() {
                for j in 0..DOF {
                    let d = dq[j].abs();
                    // From rest (the first segment), to rest (the last), or rest to rest (every
                    // segment of a joint-space motion): |dq| <= a dt^2 / 2, resp. / 4.
                    let bound = if stops {
                        accel * dt * dt / 4.0
                    } else if s == 0 || s + 1 == n {
                        accel * dt * dt / 2.0
                    } else {
                        f64::INFINITY
                    };
                    // (The knots of a straight line are passed through at the line's speed: a
                    // joint's velocity may change direction there, which the compiler's time
                    // parameterisation does not bound, so neither does this check.)
                    if !(d <= slack(bound)) {
                        // The smallest acceleration that covers d in dt under that rule.
                        let found = d / (bound / accel);
                        self.push(
                            PlanFault::new(
                                FaultKind::Acceleration,
                                format!(
                                    "{} needs at least {} rad/s^2 to move {} rad in {} s, more than the plan's {} rad/s^2",
                                    names[j],
                                    num(found),
                                    num(dq[j]),
                                    num(dt),
                                    num(accel)
                                ),
                            )
                            .at(i, Some(a), Some(k))
                            .arm(arm)
                            .joint(&names[j])
                            .numbers(found, accel),
                        );
                        return;
                    }
                }
            }
        }
    }

    /// Grippers over the table stay above its top during a slide; the slide ends over the table.
    fn slide(&mut self, i: usize, a: usize, t: &Trajectory, arms: &[Arm]) {
        let table = &self.target.workcell.table;
        let floor = table.top_z() + self.opts.table_clearance;
        for (k, p) in t.points.iter().enumerate() {
            for &arm in arms {
                let Some(ap) = p.arm(arm) else { continue };
                let [x, y, z] = ap.pose.position;
                if table.contains_xy(x, y) && z < floor - 1e-9 {
                    self.push(
                        PlanFault::new(
                            FaultKind::Table,
                            format!(
                                "the gripper slides {} cm above the table top (at least {} cm)",
                                num((z - table.top_z()) * 100.0),
                                num(self.opts.table_clearance * 100.0)
                            ),
                        )
                        .at(i, Some(a), Some(k))
                        .arm(arm)
                        .numbers(z, floor),
                    );
                    return;
                }
            }
        }
    }

    // -------------------------------------------------------------------------------- slots

    fn slot(&mut self, slot: &FineTuneSlot, placed: &[Placed<'_>]) {
        let id = slot.id;
        let fault = |m: String| {
            PlanFault::new(FaultKind::FineTune, format!("fine-tune slot {id}: {m}")).at(slot.step, None, None)
        };
        let mut bounded = true;
        let mut check = |ok: bool, f: PlanFault, me: &mut Self| {
            if !ok {
                bounded = false;
                me.push(f);
            }
        };
        // A span's region is a segment: zero across the stretch.
        let r = slot
            .search
            .half_extents()
            .iter()
            .fold(0.0f64, |m, h| if h.is_finite() && *h >= 0.0 { m.max(*h) } else { f64::INFINITY });
        check(
            r > 0.0 && r <= MAX_SEARCH_RADIUS,
            fault(format!(
                "the search {} is {} m, it must be more than 0 and at most {} m",
                if matches!(slot.search, Envelope::Sphere { .. }) { "radius" } else { "box's largest half extent" },
                num(r),
                num(MAX_SEARCH_RADIUS)
            ))
            .numbers(r, MAX_SEARCH_RADIUS),
            self,
        );
        let feature_ok = match slot.feature {
            Feature::Nearest | Feature::Lowest | Feature::Corner => !slot.ramp,
            Feature::Extreme { direction } => !slot.ramp && unit(&direction),
            Feature::Span { fraction, axis, designed_separation } => {
                slot.ramp
                    && fraction.is_finite()
                    && fraction > 0.0
                    && fraction <= 1.0
                    && unit(&axis)
                    && designed_separation.is_finite()
                    && designed_separation.abs() <= MAX_LENGTH
            }
        };
        check(
            feature_ok,
            fault(format!(
                "its feature `{}` is malformed (a direction that is not unit length, a span fraction outside (0, 1], or a span without its ramp)",
                slot.feature.describe()
            )),
            self,
        );
        let worst_offset =
            slot.offset.iter().fold(0.0f64, |m, x| if x.is_finite() { m.max(x.abs()) } else { f64::INFINITY });
        check(
            worst_offset <= MAX_OFFSET,
            fault(format!("the offset is {} m on an axis, at most {} m", num(worst_offset), num(MAX_OFFSET)))
                .numbers(worst_offset, MAX_OFFSET),
            self,
        );
        check(finite(&slot.designed), fault("the designed grasp point is not finite".into()), self);
        let half = match slot.envelope {
            Envelope::Sphere { radius } => [radius; 3],
            Envelope::Box { half_extents } => half_extents,
        };
        let largest =
            half.iter().fold(0.0f64, |m, h| if h.is_finite() && *h >= 0.0 { m.max(*h) } else { f64::INFINITY });
        check(
            largest <= MAX_ENVELOPE,
            fault(format!(
                "the envelope reaches {} m, more than the {} m drape verifies (or is negative or not a number)",
                num(largest),
                num(MAX_ENVELOPE)
            ))
            .numbers(largest, MAX_ENVELOPE),
            self,
        );
        let res = slot.verified.resolution;
        let expected = if largest.is_finite() { envelope_resolution(&slot.envelope, self.opts) } else { f64::NAN };
        check(
            res.is_finite() && res >= MIN_ENVELOPE_RESOLUTION - 1e-12 && res <= expected + 1e-12,
            fault(format!(
                "the verified grid's spacing is {} m; the compiler verifies this envelope every {} m (at least every {} m)",
                num(res),
                num(expected),
                num(MIN_ENVELOPE_RESOLUTION)
            ))
            .numbers(res, expected),
            self,
        );
        let samples = &slot.verified.samples;
        check(
            samples.len() <= MAX_ENVELOPE_SAMPLES,
            fault(format!("it carries {} verified samples, more than {MAX_ENVELOPE_SAMPLES}", samples.len())),
            self,
        );
        let tagged: Vec<&Placed<'_>> = placed.iter().filter(|p| p.trajectory.fine_tune_slot == Some(id)).collect();
        check(!tagged.is_empty(), fault("no trajectory is shifted by it".into()), self);
        if !bounded {
            return;
        }
        // The designed point is where the gripper closes: the end of the last tagged trajectory
        // before the grasp's close.
        let grasp_end = self.grasp_point(slot, &tagged);
        if let Some(p) = grasp_end
            && (0..3).map(|k| (p[k] - slot.designed[k]).powi(2)).sum::<f64>().sqrt() > 1e-6
        {
            self.push(fault(format!(
                "the designed grasp point ({}, {}, {}) is not where the grasp closes ({}, {}, {})",
                num(slot.designed[0]),
                num(slot.designed[1]),
                num(slot.designed[2]),
                num(p[0]),
                num(p[1]),
                num(p[2])
            )));
        }
        // The grid is covered, every sample inside the envelope.
        let grid = envelope_grid(&slot.envelope, res);
        if grid.len() > MAX_ENVELOPE_SAMPLES {
            self.push(fault(format!("its grid has {} points, more than {MAX_ENVELOPE_SAMPLES}", grid.len())));
            return;
        }
        let near = |c: &[f64; 3], g: &[f64; 3]| (0..3).all(|k| (c[k] - g[k]).abs() <= 1e-7);
        if let Some(g) = grid.iter().find(|g| !samples.iter().any(|s| near(&s.correction, g))) {
            self.push(fault(format!(
                "the correction ({}, {}, {}) m of its grid has no verified sample: the envelope is not covered at {} m",
                num(g[0]),
                num(g[1]),
                num(g[2]),
                num(res)
            )));
            return;
        }
        if samples.first().is_none_or(|s| s.correction != [0.0; 3]) {
            self.push(fault("the first verified sample is not the zero correction".into()));
        }
        // The zero correction is the designed path: it seeds every run-time solve near it, so it
        // must be exactly what was verified as the plan's trajectories.
        let designed = tagged.iter().flat_map(|p| p.trajectory.points.iter().filter_map(|w| w.arm(slot.arm)));
        if let Some(first) = samples.first()
            && (first.joints.len() != designed.clone().count()
                || first.joints.iter().zip(designed).any(|(q, w)| max_delta(q, &w.joints) > 1e-9))
        {
            self.push(fault("its zero-correction sample is not the designed path".into()).at(slot.step, None, Some(0)));
            return;
        }
        if let Some((k, s)) =
            samples.iter().enumerate().find(|(_, s)| !finite(&s.correction) || !slot.envelope.contains(s.correction))
        {
            self.push(
                fault(format!(
                    "verified sample {k}'s correction ({}, {}, {}) m is outside the envelope",
                    num(s.correction[0]),
                    num(s.correction[1]),
                    num(s.correction[2])
                ))
                .at(slot.step, None, Some(k)),
            );
            return;
        }
        // Each sample: the shifted waypoints, solved and collision-free. Each waypoint with the
        // share of the correction it takes (a span slot ramps it in along its first trajectory)
        // and the other arm's joints there.
        let other_arm = slot.arm.other();
        let points: Vec<Shifted<'_>> = tagged
            .iter()
            .enumerate()
            .flat_map(|(t_index, p)| {
                let share = crate::correction::ramp_fractions(p.trajectory, slot.arm, slot.ramp && t_index == 0);
                let rest = *p.before.get(other_arm);
                p.trajectory.points.iter().zip(share).filter_map(move |(w, share)| {
                    w.arm(slot.arm).map(|point| Shifted {
                        point,
                        share,
                        other: w.arm(other_arm).map_or(rest, |o| o.joints),
                    })
                })
            })
            .collect();
        let Some(first) = tagged.first() else { return };
        let other = *first.before.get(other_arm);
        let next = placed
            .iter()
            .position(|p| std::ptr::eq(p, *tagged.last().expect("non-empty")))
            .and_then(|k| placed.get(k + 1));
        // Samples are independent: checked in parallel, the first failure (in sample order) kept.
        let this: &Verifier<'a> = self;
        let failure = samples.par_iter().enumerate().find_map_first(|(n, sample)| {
            this.sample_fault(slot, sample, &points, other, next).map(|f| {
                let m = f.message.clone();
                let mut f = f.at(slot.step, None, Some(n)).arm(slot.arm);
                f.kind = if f.kind == FaultKind::Collision { FaultKind::Collision } else { FaultKind::FineTune };
                f.message = format!(
                    "fine-tune slot {id}, verified sample {n} (correction ({}, {}, {}) m): {m}",
                    num(sample.correction[0]),
                    num(sample.correction[1]),
                    num(sample.correction[2])
                );
                f
            })
        });
        if let Some(f) = failure {
            self.push(f);
        }
    }

    /// The first problem of one verified sample of `slot`: its waypoints within limits, at the
    /// shifted waypoints, collision-free, and so are the motions into the shifted pre-grasp and
    /// from the shifted grasp into the next trajectory.
    fn sample_fault(
        &self,
        slot: &FineTuneSlot,
        sample: &crate::plan::EnvelopeSample,
        points: &[Shifted<'_>],
        other: Joints,
        next: Option<&Placed<'_>>,
    ) -> Option<PlanFault> {
        if sample.joints.len() != points.len() {
            return Some(PlanFault::new(
                FaultKind::FineTune,
                format!("it has {} waypoints, the shifted trajectories {}", sample.joints.len(), points.len()),
            ));
        }
        let chain = self.target.robot.arm(slot.arm);
        for (k, q) in sample.joints.iter().enumerate() {
            if let Some(f) = joint_fault(chain, q) {
                return Some(f.prefix(&format!("waypoint {k}: ")));
            }
            let ap = points[k].point;
            if k == 0 {
                if max_delta(q, &ap.joints) > 1e-9 {
                    return Some(PlanFault::new(
                        FaultKind::FineTune,
                        "its first waypoint is not where the arm is when the grasp begins",
                    ));
                }
                continue;
            }
            let fk = chain.fk(q);
            let want = Vector3::from(ap.pose.position) + Vector3::from(sample.correction) * points[k].share;
            let d = (fk.translation.vector - want).norm();
            // The whole orientation, yaw about the fingers included: the runtime solves for the
            // stored one, so a sample turned about the gripper's axis is not evidence of that.
            let turn = unit_quaternion(&ap.pose.orientation).map_or(f64::INFINITY, |r| fk.rotation.angle_to(&r));
            if !(d <= POSITION_TOLERANCE && turn <= 2.0 * ROTATION_TOLERANCE) {
                return Some(
                    PlanFault::new(
                        FaultKind::FineTune,
                        format!(
                            "waypoint {k}'s joints put the gripper {} mm from the shifted waypoint and turn it {} deg from its orientation",
                            num(d * 1e3),
                            num(turn.to_degrees())
                        ),
                    )
                    .numbers(d, POSITION_TOLERANCE),
                );
            }
        }
        let model = &self.target.collision;
        let collides = |c: &PerArm<Joints>| model.in_collision(&c.left, &c.right);
        let describe = |c: &PerArm<Joints>| {
            model.colliding_pairs(&c.left, &c.right).first().map_or("the arm collides".to_string(), |d| {
                format!("{} <-> {} collide ({} mm deep)", d.a, d.b, num(d.depth * 1e3))
            })
        };
        for (k, q) in sample.joints.iter().enumerate().skip(1) {
            // The same configuration as the waypoint before (one trajectory ends where the next
            // begins) was checked there.
            if k > 1 && sample.joints[k - 1] == *q && points[k - 1].other == points[k].other {
                continue;
            }
            let c = pair(slot.arm, *q, points[k].other);
            if collides(&c) {
                return Some(PlanFault::new(FaultKind::Collision, format!("at waypoint {k}: {}", describe(&c))));
            }
        }
        // Into the shifted pre-grasp.
        if sample.joints.len() > 1 {
            let a = sample.joints[0];
            let b = sample.joints[1];
            let (from, to) = (pair(slot.arm, a, other), pair(slot.arm, b, other));
            let Some(steps) = pieces(self.target, &from, &to, self.opts.envelope_motion_step) else {
                return Some(beyond_limits("the motion to the shifted pre-grasp"));
            };
            for s in 1..steps {
                let c = pair(slot.arm, lerp(&a, &b, s as f64 / steps as f64), other);
                if collides(&c) {
                    return Some(PlanFault::new(
                        FaultKind::Collision,
                        format!("on the way to the shifted pre-grasp: {}", describe(&c)),
                    ));
                }
            }
        }
        // Out of the shifted grasp into the next motion (as the compiler checks it).
        if let (Some(next), Some(last)) = (next, sample.joints.last())
            && let Some(second) = next.trajectory.points.get(1)
        {
            let base = next.before;
            let mut to = base;
            for arm in next.trajectory.arms() {
                if let Some(p) = second.arm(arm) {
                    *to.get_mut(arm) = p.joints;
                }
            }
            let mut from = base;
            *from.get_mut(slot.arm) = *last;
            let Some(steps) = pieces(self.target, &from, &to, self.opts.envelope_motion_step) else {
                return Some(beyond_limits("the motion out of the shifted grasp"));
            };
            for s in 1..steps {
                let u = s as f64 / steps as f64;
                let c = PerArm { left: lerp(&from.left, &to.left, u), right: lerp(&from.right, &to.right, u) };
                if collides(&c) {
                    return Some(PlanFault::new(
                        FaultKind::Collision,
                        format!(
                            "the corrected grasp collides on its way into the next motion (step {}, action {}): {}",
                            next.step,
                            next.action,
                            describe(&c)
                        ),
                    ));
                }
            }
        }
        None
    }

    /// Where the slot's grasp closes: the end of the last tagged trajectory before the step's
    /// close of the slot's gripper.
    fn grasp_point(&self, slot: &FineTuneSlot, tagged: &[&Placed<'_>]) -> Option<[f64; 3]> {
        let step = self.plan.steps.get(slot.step)?;
        let close = step
            .actions
            .iter()
            .position(|a| matches!(a, Action::Gripper { arm, command: GripperCommand::Close } if *arm == slot.arm))?;
        let before = tagged.iter().rev().find(|p| p.step == slot.step && p.action < close)?;
        before.trajectory.points.last()?.arm(slot.arm).map(|p| p.pose.position)
    }
}

/// A waypoint of a slot's tagged trajectories, as its samples shift it.
struct Shifted<'p> {
    point: &'p crate::plan::ArmPoint,
    /// The share of the correction this waypoint takes (1 but along a span slot's first motion).
    share: f64,
    /// The other arm's joints at this waypoint.
    other: Joints,
}

trait Prefix {
    fn prefix(self, p: &str) -> Self;
}

impl Prefix for PlanFault {
    fn prefix(mut self, p: &str) -> PlanFault {
        self.message = format!("{p}{}", self.message);
        self
    }
}

/// Whether two paths name the same file as written (`./a/b` is `a/b`).
fn same_file(a: &Path, b: &Path) -> bool {
    let norm =
        |p: &Path| -> PathBuf { p.components().filter(|c| !matches!(c, std::path::Component::CurDir)).collect() };
    norm(a) == norm(b)
}
