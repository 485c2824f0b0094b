//! One fine-tune correction, shifted and verified: the checks the back end runs on every sample
//! of a slot's envelope, callable by the runtime on the correction it measured.
//!
//! The compiler proves a grid of corrections (a slot's [`VerifiedEnvelope`]); a feature grasp's
//! point may land anywhere in its search region, often outside that grid. Before such a grasp
//! moves, the runtime calls [`verify_correction`] with the arm's real joints: every waypoint of the
//! slot's tagged trajectories but the first is shifted by the correction and solved by IK (seeded
//! from the nearest verified sample, then from the previous waypoint); then, as at compile time,
//!
//! - every shifted configuration is within the joint limits (the solver only returns such) and
//!   collision-free against the body, the table and the other arm at its real joints;
//! - the grippers stay [`BackendOptions::gripper_clearance`] apart;
//! - consecutive waypoints of a straight line do not jump in joint space
//!   ([`BackendOptions::flip_threshold`]) and their joint interpolation stays near the line;
//! - the free-space motion from where the arm is into the shifted pre-grasp, every segment between
//!   shifted waypoints, and the motion from the shifted final waypoint into the next trajectory of
//!   that arm are collision-free, sampled every [`BackendOptions::collision_step`];
//! - segments whose joint speed would exceed the plan's velocity limits are slowed down.
//!
//! Only corrections the plan allows are tried at all ([`within_proof`]): inside the compiled
//! envelope, or for a grasp inside its search region (which the plan verifier holds to
//! [`crate::bounds::MAX_SEARCH_RADIUS`]).
//!
//! Only a correction that passes every check yields trajectories; anything else is a
//! [`CorrectionRefused`] that names the waypoint and the reason.

use drape_core::{Arm, Pose};
use drape_robot::nalgebra::{Point3, Vector3};
use drape_robot::{CollisionModel, IkOptions, IkTarget, Joints, Robot};

use crate::backend::BackendOptions;
use crate::plan::{Action, ArmPoint, FineTuneSlot, Plan, Trajectory};

/// A correction that passed every check: the slot's trajectories to send instead of the designed
/// ones.
#[derive(Debug, Clone, PartialEq)]
pub struct VerifiedCorrection {
    /// Each tagged trajectory, by (step, action) in the plan, shifted, re-solved and re-timed.
    pub trajectories: Vec<((usize, usize), Trajectory)>,
    /// The verified sample the IK was seeded from.
    pub seed_correction: [f64; 3],
    /// Largest joint distance of a re-solved waypoint from its seed, radians.
    pub max_seed_distance: f64,
    /// Configurations collision-checked.
    pub collision_checks: usize,
    /// Whether the correction lies inside the envelope the compiler verified.
    pub inside_compiled_envelope: bool,
}

/// Why a correction was refused (nothing moved).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("fine-tune slot {slot}: the correction ({:+.3}, {:+.3}, {:+.3}) m fails verification at {at}: {reason}", correction[0], correction[1], correction[2])]
pub struct CorrectionRefused {
    /// The slot.
    pub slot: usize,
    /// The correction.
    pub correction: [f64; 3],
    /// Where: `waypoint 3 (approach)`, `the motion into the next trajectory`, ...
    pub at: String,
    /// What failed, with numbers.
    pub reason: String,
}

/// Where (step, action) each of a slot's tagged trajectories is, in plan order.
pub fn tagged(plan: &Plan, slot: usize) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for (s, step) in plan.steps.iter().enumerate() {
        for (a, action) in step.actions.iter().enumerate() {
            if let Action::Move(t) = action
                && t.fine_tune_slot == Some(slot)
            {
                out.push((s, a));
            }
        }
    }
    out
}

/// The first trajectory after `after` (step, action) that moves `arm`, if any.
fn next_motion(plan: &Plan, after: (usize, usize), arm: Arm) -> Option<&Trajectory> {
    plan.steps.iter().enumerate().skip(after.0).find_map(|(s, step)| {
        step.actions.iter().enumerate().find_map(|(a, action)| match action {
            Action::Move(t) if (s, a) > after && t.arms().contains(&arm) => Some(t),
            _ => None,
        })
    })
}

/// How much of the correction each waypoint of `t` takes: all of it, or with `ramp` in proportion
/// to the distance the arm has travelled along `t` (0 at its start, 1 at its end).
pub(crate) fn ramp_fractions(t: &Trajectory, arm: Arm, ramp: bool) -> Vec<f64> {
    if !ramp {
        return vec![1.0; t.points.len()];
    }
    let pos: Vec<[f64; 3]> = t.points.iter().map(|p| p.arm(arm).map_or([0.0; 3], |a| a.pose.position)).collect();
    let mut acc = vec![0.0];
    for w in pos.windows(2) {
        let d = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2) + (w[1][2] - w[0][2]).powi(2)).sqrt();
        acc.push(acc.last().copied().unwrap_or(0.0) + d);
    }
    let total = acc.last().copied().unwrap_or(0.0);
    if total <= 1e-9 {
        return vec![1.0; t.points.len()];
    }
    acc.into_iter().map(|d| d / total).collect()
}

/// The other arm's joints when the trajectory at `to` starts, walking the plan from `from` with the
/// other arm at `other` there.
fn other_arm_at(plan: &Plan, from: (usize, usize), to: (usize, usize), arm: Arm, mut other: Joints) -> Joints {
    for (s, step) in plan.steps.iter().enumerate().skip(from.0) {
        for (a, action) in step.actions.iter().enumerate() {
            if (s, a) < from {
                continue;
            }
            if (s, a) >= to {
                return other;
            }
            if let Action::Move(t) = action
                && let Some(p) = t.points.last().and_then(|p| p.arm(arm.other()))
            {
                other = p.joints;
            }
        }
    }
    other
}

/// The joints `arm` was last sent to before step `step` (the plan's start when none).
pub fn joints_before(plan: &Plan, step: usize, arm: Arm) -> Joints {
    let mut q = *plan.start.joints.get(arm);
    for st in plan.steps.iter().take(step) {
        for action in &st.actions {
            if let Action::Move(t) = action
                && let Some(p) = t.points.last().and_then(|p| p.arm(arm))
            {
                q = p.joints;
            }
        }
    }
    q
}

fn lerp(a: &Joints, b: &Joints, u: f64) -> Joints {
    std::array::from_fn(|i| a[i] + (b[i] - a[i]) * u)
}

fn max_delta(a: &Joints, b: &Joints) -> f64 {
    (0..a.len()).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max)
}

struct Checker<'a> {
    slot: &'a FineTuneSlot,
    c: [f64; 3],
    robot: &'a Robot,
    collision: &'a CollisionModel,
    opts: &'a BackendOptions,
    other: Joints,
    checks: usize,
}

impl Checker<'_> {
    fn refuse(&self, at: impl Into<String>, reason: impl Into<String>) -> CorrectionRefused {
        CorrectionRefused { slot: self.slot.id, correction: self.c, at: at.into(), reason: reason.into() }
    }

    fn pair(&self, q: &Joints) -> (Joints, Joints) {
        match self.slot.arm {
            Arm::Left => (*q, self.other),
            Arm::Right => (self.other, *q),
        }
    }

    /// Collision and gripper clearance of the slot arm at `q`.
    fn configuration(&mut self, q: &Joints, at: &str) -> Result<(), CorrectionRefused> {
        let (l, r) = self.pair(q);
        self.checks += 1;
        if self.collision.in_collision(&l, &r) {
            let contacts = self.collision.colliding_pairs(&l, &r);
            let why = match contacts.first() {
                Some(d) => format!("{} and {} collide ({:.1} mm deep)", d.a, d.b, d.depth * 1e3),
                None => "the arm collides".to_string(),
            };
            return Err(self.refuse(at, why));
        }
        let tip = |arm: Arm, q: &Joints| self.robot.arm(arm).fk(q).translation.vector;
        let d = (tip(Arm::Left, &l) - tip(Arm::Right, &r)).norm();
        if d < self.opts.gripper_clearance {
            return Err(self.refuse(
                at,
                format!(
                    "the grippers come {:.1} cm apart, closer than the {:.0} cm clearance",
                    d * 100.0,
                    self.opts.gripper_clearance * 100.0
                ),
            ));
        }
        Ok(())
    }

    /// Collision checks of the joint interpolation from `a` to `b` (ends excluded).
    fn motion(&mut self, a: &Joints, b: &Joints, at: &str) -> Result<(), CorrectionRefused> {
        let chain = self.robot.arm(self.slot.arm);
        if !(chain.within_limits(a) && chain.within_limits(b)) {
            return Err(self.refuse(at, "the motion starts or ends beyond the joint limits"));
        }
        let n = (max_delta(a, b) / self.opts.collision_step).ceil() as usize;
        for k in 1..n {
            let q = lerp(a, b, k as f64 / n as f64);
            let (l, r) = self.pair(&q);
            self.checks += 1;
            if self.collision.in_collision(&l, &r) {
                return Err(self.refuse(at, "the arm collides on the way"));
            }
        }
        Ok(())
    }
}

/// Whether `correction` is one the plan allows at all: inside the envelope the compiler verified,
/// or, for a grasp, a point of the search region (plus the offset); a span's separation is held
/// to its envelope, its whole range verified at compile time. Nothing else is even tried.
pub fn within_proof(slot: &FineTuneSlot, correction: [f64; 3]) -> bool {
    if slot.envelope.contains(correction) {
        return true;
    }
    !slot.ramp && slot.search.contains(std::array::from_fn(|i| correction[i] - slot.offset[i]))
}

/// Shifts slot `slot_id`'s tagged trajectories of `plan` by `correction`, re-solves them by IK and
/// runs the back end's checks on them, with the slot's arm starting at `current` and the other arm
/// at `other` (their real joints). See the module docs.
// Both arms' real joints and the robot, collision model and checks it is verified against: each
// is separate input that the executor and the compiler's tests pass in differently.
#[allow(clippy::too_many_arguments)]
pub fn verify_correction(
    plan: &Plan,
    slot_id: usize,
    correction: [f64; 3],
    current: Joints,
    other: Joints,
    robot: &Robot,
    collision: &CollisionModel,
    opts: &BackendOptions,
) -> Result<VerifiedCorrection, CorrectionRefused> {
    let bad = |at: &str, reason: String| CorrectionRefused { slot: slot_id, correction, at: at.into(), reason };
    let slot = plan.fine_tune_slots.get(slot_id).ok_or_else(|| bad("the plan", "no such slot".into()))?;
    if !correction.iter().all(|c| c.is_finite()) {
        return Err(bad("the correction", "it is not finite".into()));
    }
    if !within_proof(slot, correction) {
        return Err(bad(
            "the correction",
            format!(
                "it is outside both the compiled envelope ({}) and the search region ({}, offset included) the plan allows",
                slot.envelope, slot.search
            ),
        ));
    }
    let places = tagged(plan, slot_id);
    let trajectories: Vec<&Trajectory> = places
        .iter()
        .filter_map(|&(s, a)| match &plan.steps[s].actions[a] {
            Action::Move(t) => Some(t),
            _ => None,
        })
        .collect();
    let total: usize = trajectories.iter().map(|t| t.points.len()).sum();
    let sample =
        slot.nearest_sample(correction).ok_or_else(|| bad("the plan", "the slot has no verified samples".into()))?;
    if sample.joints.len() != total || places.is_empty() {
        return Err(bad(
            "the plan",
            format!("the verified sample has {} waypoints, the tagged trajectories {total}", sample.joints.len()),
        ));
    }
    let chain = robot.arm(slot.arm);
    let mut ck = Checker { slot, c: correction, robot, collision, opts, other, checks: 0 };
    let local = IkOptions { max_restarts: 0, closest_to_seed: true, ..IkOptions::default() };
    let global = IkOptions { max_restarts: 30, closest_to_seed: true, ..IkOptions::default() };
    let mut out = Vec::new();
    let mut k = 0;
    let mut prev = current;
    let mut worst: f64 = 0.0;
    let mut walked = (slot.step, 0);
    for (t_index, (&(s, a), t)) in places.iter().zip(&trajectories).enumerate() {
        // The other arm where it is when this trajectory starts (it may have moved in between).
        ck.other = other_arm_at(plan, walked, (s, a), slot.arm, ck.other);
        walked = (s, a);
        let mut shifted = (*t).clone();
        let cartesian = t.motion == crate::plan::Motion::Cartesian;
        let n = shifted.points.len();
        let ramp = ramp_fractions(t, slot.arm, slot.ramp && t_index == 0);
        // Index-based: each waypoint is shifted in place by its own share of the correction.
        #[allow(clippy::needless_range_loop)]
        for i in 0..n {
            let index = k;
            k += 1;
            let what = format!("waypoint {index} of step {s}");
            if let Some(o) = shifted.points[i].arm(slot.arm.other()) {
                ck.other = o.joints;
            }
            let Some(point) = (match slot.arm {
                Arm::Left => shifted.points[i].left.as_mut(),
                Arm::Right => shifted.points[i].right.as_mut(),
            }) else {
                return Err(ck.refuse(what, format!("a tagged trajectory does not move the {} arm", slot.arm)));
            };
            if index == 0 {
                // Where the arm is: the motion from here is checked at the next waypoint.
                *point = ArmPoint { joints: current, pose: Pose::from_isometry(&chain.fk(&current)) };
                continue;
            }
            let c: [f64; 3] = std::array::from_fn(|j| correction[j] * ramp[i]);
            let mut pose = point.pose.to_isometry();
            pose.translation.vector += Vector3::from(c);
            let target = IkTarget::full(pose);
            let seed = sample.joints[index];
            // Along a straight line, continuity first: seeded from the previous waypoint; else
            // from the nearest verified sample.
            let (first, second) = if i > 0 && cartesian { (prev, seed) } else { (seed, prev) };
            let q = chain
                .solve_ik(&target, &first, &local)
                .or_else(|_| chain.solve_ik(&target, &second, &local))
                .or_else(|_| chain.solve_ik(&target, &seed, &global))
                .map_err(|f| {
                    ck.refuse(
                        what.clone(),
                        format!(
                            "the shifted waypoint is {:.1} mm and {:.1} deg out of reach",
                            f.position_error * 1e3,
                            f.rotation_error.to_degrees()
                        ),
                    )
                })?
                .joints;
            worst = worst.max(drape_robot::ik::joint_distance(&q, &seed));
            ck.configuration(&q, &what)?;
            if i > 0 && cartesian {
                let jump = max_delta(&prev, &q);
                if jump > opts.flip_threshold {
                    return Err(ck.refuse(
                        what,
                        format!(
                            "the arm would jump {jump:.2} rad between two close waypoints of a straight line (limit {:.2})",
                            opts.flip_threshold
                        ),
                    ));
                }
                // The joint interpolation stays near the line (the compiler samples it to 1 mm; a
                // shifted line is accepted within five times that at its midpoint).
                let mid = chain.fk(&lerp(&prev, &q, 0.5)).translation.vector;
                let a0 = Point3::from(chain.fk(&prev).translation.vector);
                let b0 = Point3::from(pose.translation.vector);
                let want = a0 + (b0 - a0) * 0.5;
                let off = (mid - want.coords).norm();
                if off > 5.0 * opts.path_tolerance {
                    return Err(ck.refuse(what, format!("the arm leaves the straight line by {:.1} mm", off * 1e3)));
                }
            }
            ck.motion(&prev, &q, &what)?;
            let mut shifted_pose = point.pose;
            for (p, c) in shifted_pose.position.iter_mut().zip(c) {
                *p += c;
            }
            *point = ArmPoint { joints: q, pose: shifted_pose };
            prev = q;
        }
        retime(&mut shifted, robot, plan.header.timing.velocity_scale);
        out.push(((s, a), shifted));
    }
    // The motion out of the shifted grasp into the next trajectory that moves this arm.
    if let Some(next) = places.last().and_then(|&last| next_motion(plan, last, slot.arm))
        && let Some(second) = next.points.get(1).and_then(|p| p.arm(slot.arm))
    {
        ck.motion(&prev, &second.joints, "the motion into the next trajectory")?;
    }
    Ok(VerifiedCorrection {
        trajectories: out,
        seed_correction: sample.correction,
        max_seed_distance: worst,
        collision_checks: ck.checks,
        inside_compiled_envelope: slot.envelope.contains(correction),
    })
}

/// Stretches the segments of `t` whose joint speeds would exceed `velocity_scale` of the URDF
/// limits (waypoint times stay non-decreasing; nothing gets faster).
pub fn retime(t: &mut Trajectory, robot: &Robot, velocity_scale: f64) {
    let arms = t.arms();
    let original: Vec<f64> = t.points.iter().map(|p| p.time).collect();
    for i in 1..t.points.len() {
        let mut need: f64 = original[i] - original[i - 1];
        for &arm in &arms {
            let (Some(a), Some(b)) = (t.points[i - 1].arm(arm), t.points[i].arm(arm)) else { continue };
            let limits = robot.arm(arm).velocity_limits();
            for ((qa, qb), limit) in a.joints.iter().zip(&b.joints).zip(limits.iter()) {
                need = need.max((qb - qa).abs() / (limit * velocity_scale));
            }
        }
        t.points[i].time = t.points[i - 1].time + need;
    }
}

#[cfg(test)]
mod tests {
    use super::within_proof;
    use crate::plan::{Envelope, Feature, FineTuneSlot, VerifiedEnvelope};
    use drape_core::Arm;

    fn slot(feature: Feature, ramp: bool) -> FineTuneSlot {
        FineTuneSlot {
            id: 0,
            step: 0,
            arm: Arm::Left,
            designed: [0.6, 0.2, 0.0],
            feature,
            search: Envelope::Box { half_extents: [0.20, 0.25, 0.35] },
            offset: [0.0, 0.0, -0.01],
            envelope: Envelope::Box { half_extents: [0.04; 3] },
            verified: VerifiedEnvelope { resolution: 0.02, samples: Vec::new() },
            ramp,
        }
    }

    #[test]
    fn only_corrections_in_the_envelope_or_the_search_region_are_tried() {
        let grasp = slot(Feature::Lowest, false);
        assert!(within_proof(&grasp, [0.03, -0.03, 0.0]), "inside the compiled envelope");
        assert!(within_proof(&grasp, [0.15, -0.2, -0.35]), "inside the search region, offset included");
        assert!(!within_proof(&grasp, [0.15, -0.2, -0.37]), "past the search region");
        assert!(!within_proof(&grasp, [0.21, 0.0, 0.0]));
        assert!(!within_proof(&grasp, [f64::NAN, 0.0, 0.0]));
        // A span's separation is held to its verified range, whatever the search region says.
        let span = slot(Feature::Span { fraction: 0.9, axis: [0.0, 1.0, 0.0], designed_separation: 0.45 }, true);
        assert!(within_proof(&span, [0.0, 0.04, 0.0]));
        assert!(!within_proof(&span, [0.0, 0.1, 0.0]));
    }
}
