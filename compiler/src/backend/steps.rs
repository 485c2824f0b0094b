//! Each step of a strategy lowered to the plan's actions: grasps (with approach, retreat and
//! fine-tune slot), releases, stretches (with the slot of a span-relative one), slides, moves and
//! waits.

use drape_core::Arm;

use super::Lowerer;
use crate::geometry::sub;
use crate::ir::{self, Vec3};
use crate::plan;

impl Lowerer<'_> {
    /// The actions of one step and its kind.
    pub(super) fn step(&mut self, index: usize, step: &ir::Step) -> (plan::StepKind, Vec<plan::Action>) {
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

    /// The actions of a grasp: the free-space motion to the (pre-)grasp point, approach,
    /// gripper close, retreat; the fine-tune slot and its verified envelope.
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
}

/// The orientation constraint an arm keeps during a step (its state after the step).
fn step_orientation(step: &ir::Step, arm: Arm) -> ir::Orientation {
    step.after.get(arm).pose.orientation
}
