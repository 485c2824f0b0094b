//! Straight Cartesian lines sampled adaptively: a segment is split until the joint-space
//! interpolation between its ends stays within `path_tolerance` of the line and no step is longer
//! than `max_cartesian_step`, every sample solved from the one before it; and the linear
//! interpolations of joints and points the back end shares.

use drape_core::Arm;
use drape_robot::nalgebra::Vector3;
use drape_robot::{DOF, Joints};

use super::checks::Between;
use super::trajectory::Knot;
use super::{Lowerer, fmt_cm, ik_target};
use crate::geometry::{add_scaled, norm, sub};
use crate::ir::{self, Vec3};
use crate::plan::{self, PerArm, Trajectory};

/// The joints a fraction `u` of the way from `a` to `b`.
pub(super) fn lerp_q(a: &Joints, b: &Joints, u: f64) -> Joints {
    std::array::from_fn(|i| a[i] + (b[i] - a[i]) * u)
}

/// The point a fraction `u` of the way from `a` to `b`.
fn lerp3(a: Vec3, b: Vec3, u: f64) -> Vec3 {
    add_scaled(a, sub(b, a), u)
}

/// The largest joint change from `a` to `b`, and which joint.
pub(super) fn max_delta(a: &Joints, b: &Joints) -> (f64, usize) {
    (0..DOF).map(|i| ((b[i] - a[i]).abs(), i)).fold((0.0, 0), |m, x| if x.0 > m.0 { x } else { m })
}

impl Lowerer<'_> {
    /// A straight Cartesian line of one or both arms (orientation constraints kept), sampled
    /// adaptively; returns the trajectory.
    pub(super) fn line(
        &mut self,
        arms: &[(Arm, Vec3, Vec3, ir::Orientation, ir::Orientation)],
        speed: Option<f64>,
        slot: Option<usize>,
        what: &str,
    ) -> Trajectory {
        let moving: Vec<Arm> = arms.iter().map(|a| a.0).collect();
        let length = arms.iter().map(|a| norm(sub(a.2, a.1))).fold(0.0, f64::max);
        let start = self.knot_here(&moving);
        let mut accepted: Vec<(f64, PerArm<Joints>)> = vec![(0.0, self.q)];
        let solve_at = |me: &mut Self, t: f64, seed: &PerArm<Joints>| -> PerArm<Joints> {
            let mut q = *seed;
            for (arm, from, to, o0, o1) in arms {
                let p = lerp3(*from, *to, t);
                let target = ik_target(p, &o0.towards(o1, t));
                let s = *seed.get(*arm);
                let solved = match me.ik(*arm, &target, &s, 0) {
                    Ok(sol) => sol.joints,
                    // One error per line is enough: the rest of it follows the best effort.
                    Err(f) if me.line_broken => f.best,
                    Err(_) => match me.ik(*arm, &target, &s, 100) {
                        Ok(sol) => {
                            if me.check_flip(*arm, &s, &sol.joints, what, t * length) {
                                me.line_broken = true;
                            }
                            sol.joints
                        }
                        Err(f) => {
                            me.line_broken = true;
                            me.unreachable(
                                *arm,
                                &f,
                                &format!("the {what} {:.0} mm along the line at {}", t * length * 1e3, fmt_cm(p)),
                            );
                            f.best
                        }
                    },
                };
                *q.get_mut(*arm) = solved;
            }
            q
        };
        self.line_broken = false;
        let q1 = solve_at(self, 1.0, &self.q.clone());
        let mut stack = vec![(0.0, self.q, 1.0, q1, 0u32)];
        while let Some((t0, q0, t1, q1, depth)) = stack.pop() {
            let seg = length * (t1 - t0);
            let mut dev = 0.0f64;
            for (arm, from, to, _, _) in arms {
                let mid = lerp_q(q0.get(*arm), q1.get(*arm), 0.5);
                let p = self.tool_point(*arm, &mid);
                dev = dev.max((p - Vector3::from(lerp3(*from, *to, (t0 + t1) / 2.0))).norm());
            }
            let split = dev > self.opts.path_tolerance || seg > self.opts.max_cartesian_step;
            if split && depth < 12 && !self.line_broken {
                let tm = (t0 + t1) / 2.0;
                let qm = solve_at(self, tm, &q0);
                stack.push((tm, qm, t1, q1, depth + 1));
                stack.push((t0, q0, tm, qm, depth + 1));
                continue;
            }
            for (arm, _, _, _, _) in arms {
                if !self.line_broken {
                    self.check_flip(*arm, q0.get(*arm), q1.get(*arm), what, t1 * length);
                }
            }
            accepted.push((t1, q1));
        }
        let mut knots = vec![start];
        for (t, q) in accepted.iter().skip(1) {
            let mut k = Knot { q: *q, pose: PerArm { left: None, right: None } };
            for (arm, from, to, o0, o1) in arms {
                let o = o0.towards(o1, *t);
                *k.pose.get_mut(*arm) = Some(self.designed_pose(*arm, lerp3(*from, *to, *t), &o, q.get(*arm)));
            }
            knots.push(k);
        }
        self.check_waypoints(&knots, &moving, what, Between::AtWaypoint);
        self.q = knots.last().expect("knots").q;
        self.finish_trajectory(plan::Motion::Cartesian, slot, &moving, knots, speed)
    }
}
