//! The steps in order: each trajectory starts where its arms are; waypoint by waypoint the joints,
//! poses, collisions and slides above the table; velocities and accelerations between waypoints;
//! the grippers' states.

use super::*;

impl<'a> Verifier<'a> {
    pub(super) fn steps(&mut self) -> Vec<Placed<'a>> {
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
}
