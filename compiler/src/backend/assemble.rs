//! The plan of one strategy: its start poses solved, its steps lowered in order with their start
//! times and durations, the header (hashes, timing), and each step's label and source span.

use drape_core::Arm;

use super::ik::UNTUCKED;
use super::{Lowerer, fmt_cm, ik_target};
use crate::ir::SourceRef;
use crate::plan::{self, PerArm, Plan};

impl Lowerer<'_> {
    /// Lowers the whole strategy: start poses, then every step in order; the sealed plan (its
    /// carried slots still to be verified, see `verify_carried_slots`).
    pub(super) fn assemble(&mut self) -> Plan {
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

    /// The text of a statement on one line, at most 120 bytes: the step's label.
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

    /// The source span of a statement, with the routine calls that led to it (innermost first).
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
