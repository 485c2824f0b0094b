//! Inverse kinematics: the IK problem of a pose constraint, solves from a seed (timed and counted),
//! goals of free-space motions re-solved away from collisions (`E0401` when out of reach), and the
//! designed pose of solved joints.

use std::time::Instant;

use drape_core::{Arm, Pose};
use drape_grammar::diagnostics::{Code, Data};
use drape_robot::nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use drape_robot::{IkFailure, IkOptions, IkSolution, IkTarget, Joints};

use super::Lowerer;
use crate::geometry::pointing;
use crate::ir::{self, Vec3};
use crate::plan::PerArm;

/// Baxter's untucked configuration: the seed of start poses.
pub(super) const UNTUCKED: PerArm<Joints> =
    PerArm { left: [-0.08, -1.0, -1.19, 1.94, 0.67, 1.03, -0.5], right: [0.08, -1.0, 1.19, 1.94, -0.67, 1.03, 0.5] };

/// The IK problem for a gripper at `position` under an orientation constraint.
pub(crate) fn ik_target(position: Vec3, o: &ir::Orientation) -> IkTarget {
    let t = Translation3::new(position[0], position[1], position[2]);
    match *o {
        ir::Orientation::Fixed { quaternion: [x, y, z, w] } => {
            IkTarget::full(Isometry3::from_parts(t, UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))))
        }
        ir::Orientation::Axis { axis } => IkTarget::free_yaw(Isometry3::from_parts(t, pointing(axis, 0.0))),
        ir::Orientation::Free => IkTarget::free_yaw(Isometry3::from_parts(t, pointing([0.0, 0.0, -1.0], 0.0))),
    }
}

impl<'a> Lowerer<'a> {
    /// The kinematic chain of an arm.
    pub(super) fn chain(&self, arm: Arm) -> &'a drape_robot::Chain {
        self.target.robot.arm(arm)
    }

    /// The gripper pose of an arm at `q`.
    pub(super) fn fk_pose(&self, arm: Arm, q: &Joints) -> Pose {
        Pose::from_isometry(&self.chain(arm).fk(q))
    }

    /// The gripper frame's origin of an arm at `q`.
    pub(super) fn tool_point(&self, arm: Arm, q: &Joints) -> Vector3<f64> {
        self.chain(arm).fk_frame(q).p
    }

    /// `E0401`: `what` is out of reach for `arm`, with how close IK came.
    pub(super) fn unreachable(&mut self, arm: Arm, f: &IkFailure, what: &str) {
        let limits = if f.at_limits.is_empty() {
            String::new()
        } else {
            format!("; joints at their limits there: {}", f.at_limits.join(", "))
        };
        self.report(
            Code::UnreachablePose,
            Some(arm),
            format!(
                "the {arm} arm cannot reach {what}: the closest it gets is {:.1} mm and {:.1} deg off{limits}",
                f.position_error * 1e3,
                f.rotation_error.to_degrees()
            ),
            "unreachable for Baxter",
            "move the target towards that arm's shoulder, or relax its orientation (`pointing D` without `yaw`)",
            Data::Unreachable {
                arm,
                position_error_mm: f.position_error * 1e3,
                rotation_error_deg: f.rotation_error.to_degrees(),
                joints_at_limits: f.at_limits.iter().map(|j| j.to_string()).collect(),
            },
        );
    }

    /// One IK solve from `seed` (closest to it, `restarts` random restarts), timed and counted.
    pub(super) fn ik(
        &mut self,
        arm: Arm,
        target: &IkTarget,
        seed: &Joints,
        restarts: u32,
    ) -> Result<IkSolution, IkFailure> {
        let t = Instant::now();
        let opts = IkOptions { max_restarts: restarts, closest_to_seed: true, ..IkOptions::default() };
        let r = self.chain(arm).solve_ik(target, seed, &opts);
        self.stats.ik += t.elapsed().as_secs_f64();
        self.stats.ik_solves += 1;
        r
    }

    /// A goal of a free-space motion: near the seed, collision-free against `other` if possible.
    pub(super) fn solve_goal(
        &mut self,
        arm: Arm,
        target: &IkTarget,
        seed: &Joints,
        other: &Joints,
        what: &str,
    ) -> Joints {
        let sol = match self.ik(arm, target, seed, 0).or_else(|_| self.ik(arm, target, seed, 100)) {
            Ok(s) => s.joints,
            Err(f) => {
                self.unreachable(arm, &f, what);
                return f.best;
            }
        };
        let pair = |q: Joints| match arm {
            Arm::Left => PerArm { left: q, right: *other },
            Arm::Right => PerArm { left: *other, right: q },
        };
        if !self.collides(&pair(sol)) {
            return sol;
        }
        let t = Instant::now();
        let opts = IkOptions { max_restarts: 20, closest_to_seed: true, ..IkOptions::default() };
        let free = self.target.collision.solve_ik_collision_free(arm, target, seed, other, &opts, 12);
        self.stats.ik += t.elapsed().as_secs_f64();
        self.stats.ik_solves += 12;
        free.map(|s| s.joints).unwrap_or(sol)
    }

    /// Designed pose of a solved waypoint: the target position, the fixed orientation or the one
    /// the solver chose about a free axis.
    pub(super) fn designed_pose(&self, arm: Arm, position: Vec3, o: &ir::Orientation, q: &Joints) -> Pose {
        let fk = self.fk_pose(arm, q);
        let orientation = match *o {
            ir::Orientation::Fixed { quaternion } => quaternion,
            _ => fk.orientation,
        };
        Pose { position, orientation }
    }
}
