//! Fine-tune slots: the bounds of their regions, the verified samples covering the envelope's grid,
//! each sample's shifted waypoints and the motions into and out of a shifted grasp.

use super::*;

impl<'a> Verifier<'a> {
    pub(super) fn slot(&mut self, slot: &FineTuneSlot, placed: &[Placed<'_>]) {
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
            Feature::Nearest | Feature::Lowest | Feature::Corner | Feature::LearnedCorner => !slot.ramp,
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
