//! Fine-tune envelopes verified on a grid (the [`VerifiedEnvelope`] contract of `plan.rs`).
//!
//! For every correction `c` of the grid, every waypoint of the grasp's tagged trajectories
//! except the first (where the arm already is) is shifted by `c` and solved by IK for the
//! waypoint's stored pose moved by `c` (the target the runtime solves, orientation included),
//! seeded as the runtime seeds it; each shifted configuration is collision-checked, and so is the
//! free-space motion from the arm's start to the shifted pre-grasp. The zero correction is the
//! designed path itself, joint for joint. The transition from each shifted final waypoint into the
//! next trajectory is checked when that trajectory is built.

use std::time::Instant;

use drape_core::Arm;
use drape_grammar::diagnostics::{Code, Data};
use drape_robot::nalgebra::Vector3;
use drape_robot::{DOF, IkOptions, IkTarget, Joints};

use super::sampling::lerp_q;
use super::{Lowerer, fmt_cm};
use crate::ir::{self, SourceRef};
use crate::plan::{Action, Envelope, EnvelopeSample, PerArm, Plan, Trajectory, VerifiedEnvelope};

/// The grid of corrections for an envelope, the centre first, and its spacing.
pub(crate) fn grid(c: &ir::Correction, resolution: Option<f64>) -> (f64, Vec<[f64; 3]>) {
    let (half, sphere) = match *c {
        ir::Correction::Sphere { radius } => ([radius; 3], Some(radius)),
        ir::Correction::Box { half_extents } => (half_extents, None),
    };
    let largest = half.iter().fold(0.0f64, |m, h| m.max(*h));
    let r = resolution.unwrap_or(largest / 2.0).max(0.01);
    let axis = |h: f64| -> Vec<f64> {
        let n = (h / r - 1e-9).ceil().max(0.0) as i64;
        if n == 0 { vec![0.0] } else { (-n..=n).map(|i| h * i as f64 / n as f64).collect() }
    };
    let mut out = vec![[0.0; 3]];
    for x in axis(half[0]) {
        for y in axis(half[1]) {
            for z in axis(half[2]) {
                let p = [x, y, z];
                if p == [0.0; 3] {
                    continue;
                }
                if let Some(radius) = sphere
                    && (x * x + y * y + z * z).sqrt() > radius + 1e-9
                {
                    continue;
                }
                out.push(p);
            }
        }
    }
    (r, out)
}

/// A grasp's fine-tune slot waiting for the trajectory after it (the transition check).
pub(super) struct Pending {
    slot: usize,
    arm: Arm,
    source: (SourceRef, Vec<SourceRef>),
    /// The shifted final joints of each sample.
    finals: Vec<([f64; 3], Joints)>,
}

/// Why one correction fails, and how badly (for picking the worst).
struct Failure {
    c: [f64; 3],
    score: f64,
    why: String,
}

impl Lowerer<'_> {
    /// Verifies the slots whose corrections are carried through later steps (span-relative
    /// stretches) on the assembled plan, with exactly the checks the runtime runs
    /// ([`crate::correction::verify_correction`]), and fills in their verified samples; `E0406`
    /// where part of the range fails.
    pub(super) fn verify_carried_slots(&mut self, plan: &mut Plan) {
        let t0 = Instant::now();
        for id in 0..plan.fine_tune_slots.len() {
            if !plan.fine_tune_slots[id].ramp {
                continue;
            }
            let slot = plan.fine_tune_slots[id].clone();
            let places = crate::correction::tagged(plan, id);
            let designed: Vec<Joints> = places
                .iter()
                .filter_map(|&(s, a)| match &plan.steps[s].actions[a] {
                    Action::Move(t) => Some(t),
                    _ => None,
                })
                .flat_map(|t| t.points.iter().filter_map(|p| p.arm(slot.arm).map(|a| a.joints)))
                .collect();
            let current = crate::correction::joints_before(plan, slot.step, slot.arm);
            let other = crate::correction::joints_before(plan, slot.step, slot.arm.other());
            // The designed path is the first sample: every run-time solve is seeded from the
            // nearest verified one.
            plan.fine_tune_slots[id].verified = VerifiedEnvelope {
                resolution: 0.0,
                samples: vec![EnvelopeSample { correction: [0.0; 3], joints: designed }],
            };
            let c = match slot.envelope {
                Envelope::Sphere { radius } => ir::Correction::Sphere { radius },
                Envelope::Box { half_extents } => ir::Correction::Box { half_extents },
            };
            let (resolution, grid) = grid(&c, self.opts.envelope_resolution);
            let mut samples = plan.fine_tune_slots[id].verified.samples.clone();
            let mut failures = Vec::new();
            // The zero correction stays the designed path (verified as the plan's trajectories).
            for c in grid.into_iter().skip(1) {
                match crate::correction::verify_correction(
                    plan,
                    id,
                    c,
                    current,
                    other,
                    &self.target.robot,
                    &self.target.collision,
                    self.opts,
                ) {
                    Ok(v) => samples.push(EnvelopeSample {
                        correction: c,
                        joints: v
                            .trajectories
                            .iter()
                            .flat_map(|(_, t)| t.points.iter().filter_map(|p| p.arm(slot.arm).map(|a| a.joints)))
                            .collect(),
                    }),
                    Err(e) => failures.push(e),
                }
            }
            let n = samples.len() + failures.len();
            if let Some(worst) = failures.iter().max_by(|a, b| {
                let norm = |v: &[f64; 3]| v.iter().map(|x| x * x).sum::<f64>();
                norm(&a.correction).total_cmp(&norm(&b.correction))
            }) {
                let src = self.slot_sources.get(&id).cloned().unwrap_or_else(|| self.src.clone());
                self.report_at(
                    &src,
                    Code::EnvelopeUnreachable,
                    Some(slot.arm),
                    format!(
                        "{} of {n} separations this stretch may choose fail; the worst, {} further: {} ({})",
                        failures.len(),
                        fmt_cm(worst.correction),
                        worst.reason,
                        worst.at
                    ),
                    "part of this stretch's range is unsafe",
                    "lower the garment's max_stretch, or move the stretch where the arms have room to part",
                    Data::Envelope {
                        arm: slot.arm,
                        failing: failures.len(),
                        sampled: n,
                        worst_mm: worst.correction.map(|x| x * 1e3),
                    },
                );
            }
            plan.fine_tune_slots[id].verified = VerifiedEnvelope { resolution, samples };
        }
        self.stats.envelopes += t0.elapsed().as_secs_f64();
    }

    /// Verifies the envelope of a grasp whose tagged trajectories are `trajs`; reports `E0406`
    /// and records the transition check for the next trajectory.
    pub(super) fn verify_envelope(
        &mut self,
        slot: usize,
        arm: Arm,
        ft: &ir::FineTune,
        trajs: &[Trajectory],
        names: &[&'static str],
    ) -> VerifiedEnvelope {
        let t0 = Instant::now();
        let (resolution, corrections) = grid(&ft.max_correction, self.opts.envelope_resolution);
        let waypoints: Vec<(drape_core::Pose, Joints, &'static str)> = trajs
            .iter()
            .enumerate()
            .flat_map(|(i, t)| {
                let what = names.get(i).copied().unwrap_or("grasp");
                t.points.iter().filter_map(move |p| p.arm(arm).map(|a| (a.pose, a.joints, what)))
            })
            .collect();
        let other = *self.q.get(arm.other());
        let target = self.target;
        let chain = target.robot.arm(arm);
        let model = &target.collision;
        let pair = |q: Joints| match arm {
            Arm::Left => PerArm { left: q, right: other },
            Arm::Right => PerArm { left: other, right: q },
        };
        let local = IkOptions { max_restarts: 0, closest_to_seed: true, ..IkOptions::default() };
        let global = IkOptions { max_restarts: 30, closest_to_seed: true, ..IkOptions::default() };
        let mut samples = Vec::new();
        let mut failures: Vec<Failure> = Vec::new();
        let mut finals = Vec::new();
        'grid: for c in &corrections {
            let Some(first) = waypoints.first() else { break };
            if *c == [0.0; 3] {
                // The designed path, verified as the plan's own trajectories.
                let joints: Vec<Joints> = waypoints.iter().map(|w| w.1).collect();
                finals.push((*c, *joints.last().expect("non-empty")));
                samples.push(EnvelopeSample { correction: *c, joints });
                continue;
            }
            let mut joints = Vec::with_capacity(waypoints.len());
            joints.push(first.1);
            let mut prev = first.1;
            let mut prev_p = first.0.position;
            for (k, (p, designed, what)) in waypoints.iter().enumerate().skip(1) {
                // One trajectory ends where the next begins: the same point, solved and checked once.
                if p.position == prev_p && k > 1 {
                    joints.push(prev);
                    continue;
                }
                prev_p = p.position;
                let mut pose = p.to_isometry();
                pose.translation.vector += Vector3::from(*c);
                let target = IkTarget::full(pose);
                // Seeded as the runtime will seed it: from the designed path, then from the
                // previous shifted waypoint.
                let solved = chain
                    .solve_ik(&target, designed, &local)
                    .or_else(|_| chain.solve_ik(&target, &prev, &local))
                    .or_else(|_| chain.solve_ik(&target, designed, &global));
                let q = match solved {
                    Ok(s) => s.joints,
                    Err(f) => {
                        failures.push(Failure {
                            c: *c,
                            score: 1e3 + f.position_error * 1e3 + f.rotation_error.to_degrees(),
                            why: format!(
                                "the {what} waypoint is {:.1} mm and {:.1} deg out of reach",
                                f.position_error * 1e3,
                                f.rotation_error.to_degrees()
                            ),
                        });
                        continue 'grid;
                    }
                };
                let config = pair(q);
                if model.in_collision(&config.left, &config.right) {
                    let contacts = model.colliding_pairs(&config.left, &config.right);
                    let deepest = contacts.first();
                    failures.push(Failure {
                        c: *c,
                        score: deepest.map_or(0.0, |d| d.depth * 1e3),
                        why: match deepest {
                            Some(d) => {
                                format!("{} <-> {} collide ({:.1} mm deep) at the {what}", d.a, d.b, d.depth * 1e3)
                            }
                            None => format!("the arm collides at the {what}"),
                        },
                    });
                    continue 'grid;
                }
                // The free-space motion into the shifted pre-grasp.
                if k == 1 {
                    let d = (0..DOF).map(|i| (q[i] - first.1[i]).abs()).fold(0.0, f64::max);
                    let n = (d / self.opts.envelope_motion_step).ceil() as usize;
                    for s in 1..n {
                        let mid = pair(lerp_q(&first.1, &q, s as f64 / n as f64));
                        if model.in_collision(&mid.left, &mid.right) {
                            failures.push(Failure {
                                c: *c,
                                score: 0.0,
                                why: "the arm collides on its way to the shifted pre-grasp".to_string(),
                            });
                            continue 'grid;
                        }
                    }
                }
                joints.push(q);
                prev = q;
            }
            finals.push((*c, prev));
            samples.push(EnvelopeSample { correction: *c, joints });
        }
        let n = corrections.len();
        if let Some(worst) = failures.iter().max_by(|a, b| a.score.total_cmp(&b.score)) {
            let message = format!(
                "{} of {} corrections ({:.0}%) of the fine-tune envelope fail; the worst, {}: {}",
                failures.len(),
                n,
                100.0 * failures.len() as f64 / n as f64,
                fmt_cm(worst.c),
                worst.why
            );
            self.report(
                Code::EnvelopeUnreachable,
                Some(arm),
                message,
                "part of this fine-tune envelope is unsafe",
                "lower the `max` correction, or move the designed point so that the whole envelope is reachable",
                Data::Envelope { arm, failing: failures.len(), sampled: n, worst_mm: worst.c.map(|x| x * 1e3) },
            );
        }
        self.pending = Some(Pending { slot, arm, source: self.src.clone(), finals });
        self.stats.envelopes += t0.elapsed().as_secs_f64();
        if samples.is_empty() {
            // Nothing verified: keep the designed path as the one sample so the slot stays
            // well-formed; the error above keeps the plan from being written.
            let joints = waypoints.iter().map(|w| w.1).collect();
            samples.push(EnvelopeSample { correction: [0.0; 3], joints });
        }
        VerifiedEnvelope { resolution, samples }
    }

    /// Checks the motion from each shifted final waypoint of the pending slot into the next
    /// trajectory (`base`: the state before it; `next`: its second waypoint).
    pub(super) fn finish_pending(&mut self, base: &PerArm<Joints>, next: &PerArm<Joints>) {
        let Some(p) = self.pending.take() else { return };
        let t0 = Instant::now();
        let target = self.target;
        let model = &target.collision;
        let mut bad = 0;
        let mut worst: Option<[f64; 3]> = None;
        for (c, qf) in &p.finals {
            let mut a = *base;
            *a.get_mut(p.arm) = *qf;
            let d = (0..DOF)
                .map(|i| (a.left[i] - next.left[i]).abs().max((a.right[i] - next.right[i]).abs()))
                .fold(0.0, f64::max);
            let n = ((d / self.opts.envelope_motion_step).ceil() as usize).max(1);
            // The end, the next trajectory's designed waypoint, is checked with it.
            let hit = (1..n).any(|s| {
                let u = s as f64 / n as f64;
                let q = PerArm { left: lerp_q(&a.left, &next.left, u), right: lerp_q(&a.right, &next.right, u) };
                model.in_collision(&q.left, &q.right)
            });
            if hit {
                bad += 1;
                let norm = |v: &[f64; 3]| v.iter().map(|x| x * x).sum::<f64>();
                if worst.is_none_or(|w| norm(c) > norm(&w)) {
                    worst = Some(*c);
                }
            }
        }
        self.stats.envelopes += t0.elapsed().as_secs_f64();
        if let Some(w) = worst {
            let message = format!(
                "after fine-tune slot {}, {} of {} corrected grasps collide on the way into the next motion (e.g. the correction {})",
                p.slot,
                bad,
                p.finals.len(),
                fmt_cm(w)
            );
            self.report_at(
                &p.source,
                Code::EnvelopeUnreachable,
                Some(p.arm),
                message,
                "part of this fine-tune envelope is unsafe",
                "lower the `max` correction, or add a retreat that clears the garment before the next motion",
                Data::Envelope { arm: p.arm, failing: bad, sampled: p.finals.len(), worst_mm: w.map(|x| x * 1e3) },
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grids_cover_centre_and_extremes() {
        let (r, g) = grid(&ir::Correction::Sphere { radius: 0.08 }, None);
        assert_eq!(r, 0.04);
        assert_eq!(g[0], [0.0; 3]);
        assert_eq!(g.len(), 33);
        assert!(g.contains(&[0.08, 0.0, 0.0]) && g.contains(&[0.0, 0.0, -0.08]));
        assert!(g.iter().all(|c| (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt() <= 0.08 + 1e-9));
        let (_, b) = grid(&ir::Correction::Box { half_extents: [0.3, 0.3, 0.0] }, Some(0.1));
        assert_eq!(b.len(), 49);
        assert!(b.contains(&[0.3, -0.3, 0.0]));
        let (_, zero) = grid(&ir::Correction::Sphere { radius: 0.0 }, None);
        assert_eq!(zero, vec![[0.0; 3]]);
    }
}
