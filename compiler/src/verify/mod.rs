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

mod header;
mod slots;
mod states;
mod steps;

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
