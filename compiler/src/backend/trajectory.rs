//! Trajectories: free-space motions through their goals (stopping at each), and every motion's
//! knots turned into a timed [`Trajectory`] (its fine-tune slot, the transition check of a pending
//! envelope, the time parameterisation of `timing`).

use drape_core::{Arm, Pose};
use drape_robot::Joints;

use super::checks::Between;
use super::sampling::lerp_q;
use super::{Lowerer, fmt_cm, ik_target, timing};
use crate::geometry::{norm, sub};
use crate::ir;
use crate::plan::{self, PerArm, Trajectory, Waypoint};

/// A state of both arms at a waypoint, with the designed pose of each moving arm.
#[derive(Clone)]
pub(super) struct Knot {
    pub(super) q: PerArm<Joints>,
    pub(super) pose: PerArm<Option<Pose>>,
}

impl Lowerer<'_> {
    /// The timed trajectory through `knots` (the first: where the arms are), tagged with its
    /// fine-tune slot or the carried one; runs the transition check of a pending envelope.
    pub(super) fn finish_trajectory(
        &mut self,
        motion: plan::Motion,
        slot: Option<usize>,
        moving: &[Arm],
        knots: Vec<Knot>,
        speed: Option<f64>,
    ) -> Trajectory {
        let slot = slot.or(self.carry.filter(|(_, arm)| moving.contains(arm)).map(|(id, _)| id));
        if let Some(next) = knots.get(1) {
            let (base, next) = (knots[0].q, next.q);
            self.finish_pending(&base, &next);
        }
        let mut velocity = Vec::new();
        for &arm in moving {
            velocity.extend(self.chain(arm).velocity_limits().iter().map(|v| v * self.opts.velocity_scale));
        }
        let flat: Vec<Vec<f64>> =
            knots.iter().map(|k| moving.iter().flat_map(|a| k.q.get(*a).iter().copied()).collect()).collect();
        let chords: Vec<f64> = knots
            .windows(2)
            .map(|w| {
                moving
                    .iter()
                    .map(|a| {
                        let p = |k: &Knot| k.pose.get(*a).map(|p| p.position).unwrap_or([0.0; 3]);
                        norm(sub(p(&w[1]), p(&w[0])))
                    })
                    .fold(0.0, f64::max)
            })
            .collect();
        let cartesian = motion == plan::Motion::Cartesian;
        let limits = timing::Limits {
            velocity: &velocity,
            acceleration: self.opts.acceleration,
            cartesian_speed: if cartesian { Some(speed.unwrap_or(self.opts.cartesian_speed)) } else { speed },
            stop_at_knots: !cartesian,
        };
        let times = timing::parameterise(&flat, &chords, &limits);
        self.stats.waypoints += knots.len();
        let points = knots
            .into_iter()
            .zip(times)
            .map(|(k, time)| {
                let point = |arm: Arm| {
                    moving.contains(&arm).then(|| plan::ArmPoint {
                        joints: *k.q.get(arm),
                        pose: k.pose.get(arm).unwrap_or_else(|| Pose::IDENTITY),
                    })
                };
                Waypoint { time, left: point(Arm::Left), right: point(Arm::Right) }
            })
            .collect();
        Trajectory { motion, fine_tune_slot: slot, points }
    }

    /// The current state as a knot (designed poses of the moving arms by FK).
    pub(super) fn knot_here(&self, moving: &[Arm]) -> Knot {
        let pose = |arm: Arm| moving.contains(&arm).then(|| self.fk_pose(arm, self.q.get(arm)));
        Knot { q: self.q, pose: PerArm { left: pose(Arm::Left), right: pose(Arm::Right) } }
    }

    /// A free-space motion of one or both arms through their goals (stopping at each).
    pub(super) fn joint_move(
        &mut self,
        goals: &[(Arm, Vec<ir::ArmPose>)],
        speed: Option<f64>,
        slot: Option<usize>,
        what: &str,
    ) -> Trajectory {
        let moving: Vec<Arm> = goals.iter().map(|g| g.0).collect();
        let start = self.knot_here(&moving);
        // Each arm's sequence of (joints, designed pose), its current state first.
        let mut seqs: Vec<(Arm, Vec<(Joints, Pose)>)> = Vec::new();
        for (arm, poses) in goals {
            let arm = *arm;
            let mut seq = vec![(*self.q.get(arm), start.pose.get(arm).unwrap_or(Pose::IDENTITY))];
            let other = *self.q.get(arm.other());
            for (i, p) in poses.iter().enumerate() {
                let seed = seq.last().expect("non-empty").0;
                let label = if poses.len() > 1 && i + 1 < poses.len() {
                    format!("waypoint {} of the {what} ({})", i + 1, fmt_cm(p.position))
                } else {
                    format!("the {what} {}", fmt_cm(p.position))
                };
                let q = self.solve_goal(arm, &ik_target(p.position, &p.orientation), &seed, &other, &label);
                seq.push((q, self.designed_pose(arm, p.position, &p.orientation, &q)));
            }
            seqs.push((arm, seq));
        }
        let n = seqs.iter().map(|s| s.1.len() - 1).max().unwrap_or(0).max(1);
        let mut knots = vec![start];
        for m in 1..=n {
            let mut k = Knot { q: self.q, pose: PerArm { left: None, right: None } };
            for (arm, seq) in &seqs {
                let count = seq.len() - 1;
                let u = m as f64 * count as f64 / n as f64;
                let i = (u.floor() as usize).min(count);
                let frac = u - i as f64;
                let (q, pose) = if i >= count || frac < 1e-9 {
                    seq[i]
                } else {
                    let q = lerp_q(&seq[i].0, &seq[i + 1].0, frac);
                    (q, self.fk_pose(*arm, &q))
                };
                *k.q.get_mut(*arm) = q;
                *k.pose.get_mut(*arm) = Some(pose);
            }
            knots.push(k);
        }
        self.check_waypoints(&knots, &moving, what, Between::OnTheWay);
        self.q = knots.last().expect("knots").q;
        self.finish_trajectory(plan::Motion::Joint, slot, &moving, knots, speed)
    }
}
