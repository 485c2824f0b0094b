//! The plan's header and label: the tool offset, the timing bounds, the strategy id against its
//! source path and the spans of its steps.

use super::*;

impl<'a> Verifier<'a> {
    pub(super) fn header(&mut self) {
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

    pub(super) fn label(&mut self) {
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
}
