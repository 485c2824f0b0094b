//! Joint states: the plan's start, joints within limits, forward kinematics against the stored poses,
//! collision-free configurations and the joint-space motions between them.

use super::*;

impl<'a> Verifier<'a> {
    /// Limits, kinematics, collisions and clearance of the start; `false` when nothing later can
    /// be checked against it.
    pub(super) fn start(&mut self) -> bool {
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
    pub(super) fn joints_ok(&mut self, q: &Joints, arm: Arm, place: impl Fn(PlanFault) -> PlanFault) -> bool {
        match joint_fault(self.target.robot.arm(arm), q) {
            Some(f) => {
                self.push(place(f));
                false
            }
            None => true,
        }
    }

    /// Forward kinematics of `q` against a stored pose.
    pub(super) fn pose_fault(
        &self,
        arm: Arm,
        q: &Joints,
        position: &[f64; 3],
        orientation: &[f64; 4],
    ) -> Option<PlanFault> {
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
    pub(super) fn configuration(&mut self, q: &PerArm<Joints>, place: impl Fn(PlanFault) -> PlanFault) -> bool {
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
    pub(super) fn between(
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
}
