//! Inverse kinematics for a 7-DOF [`Chain`]: damped least squares (Levenberg-Marquardt with error-scaled damping)
//! with joint limits as an active set, seeded random restarts, and free or bounded rotation about a tool axis.
//!
//! Every iteration is one FK + Jacobian pass, one 6x6 Cholesky solve and a clamp, on fixed-size `nalgebra` types:
//! nothing is allocated until a failure is reported.

use drape_core::Arm;
use nalgebra::{Isometry3, Matrix3, Rotation3, SMatrix, UnitQuaternion, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use crate::kinematics::{Chain, DOF, Frame, Jacobian, Joints};
use crate::rng::SplitMix64;

/// What the solver must match of the target's orientation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Orientation {
    /// The whole rotation.
    Full,
    /// Only where `axis` (a unit vector in the gripper frame, e.g. `[0, 0, 1]`, the approach direction) points;
    /// rotation about it is free (a gripper pointing down whose yaw does not matter).
    FreeAxis {
        /// Axis in the gripper frame.
        axis: [f64; 3],
    },
    /// The axis must point as in the target and the rotation about it may differ by at most `max_angle` radians.
    Bounded {
        /// Axis in the gripper frame.
        axis: [f64; 3],
        /// Largest allowed rotation about the axis, radians.
        max_angle: f64,
    },
}

/// A pose the gripper frame must reach, in `base`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkTarget {
    /// Target gripper pose.
    pub pose: Isometry3<f64>,
    /// Which part of its rotation counts.
    pub orientation: Orientation,
}

impl IkTarget {
    /// Match the full pose.
    pub fn full(pose: Isometry3<f64>) -> IkTarget {
        IkTarget { pose, orientation: Orientation::Full }
    }

    /// Match the position and where the gripper's z axis points; yaw about it is free.
    pub fn free_yaw(pose: Isometry3<f64>) -> IkTarget {
        IkTarget { pose, orientation: Orientation::FreeAxis { axis: [0.0, 0.0, 1.0] } }
    }
}

/// Solver settings; the defaults are drape's reachability tolerances (0.1 mm, 0.1 degree).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IkOptions {
    /// Largest position residual accepted, metres.
    pub position_tolerance: f64,
    /// Largest rotation residual accepted, radians.
    pub rotation_tolerance: f64,
    /// Random restarts after the attempt from the seed.
    pub max_restarts: u32,
    /// Iterations per attempt.
    pub max_iterations: u32,
    /// Seed of the restart generator: the same request and seed give the same answer.
    pub rng_seed: u64,
    /// Return the solution closest to the seed among those found (for smooth paths), rather than the first.
    pub closest_to_seed: bool,
}

impl Default for IkOptions {
    fn default() -> IkOptions {
        IkOptions {
            position_tolerance: 1e-4,
            rotation_tolerance: 0.1f64.to_radians(),
            max_restarts: 200,
            max_iterations: 40,
            rng_seed: 0,
            closest_to_seed: false,
        }
    }
}

/// A solution within tolerance and within joint limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IkSolution {
    /// The joints.
    pub joints: Joints,
    /// Position residual, metres.
    pub position_error: f64,
    /// Rotation residual, radians.
    pub rotation_error: f64,
    /// Solver iterations over all attempts.
    pub iterations: u32,
    /// Random restarts used.
    pub restarts: u32,
}

/// No solution within tolerance: the best configuration found and why it was not good enough.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, thiserror::Error)]
#[error(
    "no IK solution for the {arm} arm within tolerance: best residual {position_error:.3e} m, {rotation_error:.3e} \
     rad after {attempts} attempts{}",
    if at_limits.is_empty() { String::new() } else { format!("; joints at their limits: {}", at_limits.join(", ")) }
)]
pub struct IkFailure {
    /// The arm.
    pub arm: Arm,
    /// The best configuration found (within limits).
    pub best: Joints,
    /// Its position residual, metres.
    pub position_error: f64,
    /// Its rotation residual, radians.
    pub rotation_error: f64,
    /// Joints of `best` that sit at a limit.
    pub at_limits: Vec<String>,
    /// Attempts made (the seed plus restarts).
    pub attempts: u32,
}

/// Residual of one configuration against the target.
#[derive(Debug, Clone, Copy)]
struct Residual {
    /// Weighted 6-vector (position; rotation scaled by `ROT_WEIGHT`).
    e: Vector6<f64>,
    pos: f64,
    rot: f64,
    /// World axis whose rotation is free (zero when the full rotation counts).
    free: Vector3<f64>,
}

/// Rotation residuals are weighted as if one radian were this many metres; it balances the two tolerances
/// (0.1 mm against 1.7 mrad) closely enough for both to converge in the same few Newton steps.
const ROT_WEIGHT: f64 = 0.35;
/// Largest joint change per iteration, radians: keeps the linearisation honest far from the solution.
const MAX_STEP: f64 = 0.6;
/// Base damping added to the error-scaled one.
const DAMPING: f64 = 1e-6;

/// Log map of a rotation matrix as a rotation vector (robust near 0 and near pi).
#[inline]
fn log_rotation(m: &Matrix3<f64>) -> Vector3<f64> {
    let w = Vector3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)]);
    let c = 0.5 * (m.trace() - 1.0);
    let s = 0.5 * w.norm();
    if c > -0.99 {
        let theta = s.atan2(c);
        if s < 1e-12 { 0.5 * w } else { w * (theta / (2.0 * s)) }
    } else {
        Rotation3::from_matrix_unchecked(*m).scaled_axis()
    }
}

impl Chain {
    fn residual(&self, f: &Frame, target: &Frame, orientation: &Orientation) -> Residual {
        let dp = target.p - f.p;
        let (er, rot, free) = match *orientation {
            Orientation::Full => {
                let er = log_rotation(&(target.r * f.r.transpose()));
                (er, er.norm(), Vector3::zeros())
            }
            Orientation::FreeAxis { axis } => {
                let (er, ang, u) = swing(f, target, &Vector3::from(axis));
                (er, ang, u)
            }
            Orientation::Bounded { axis, max_angle } => {
                let a = Vector3::from(axis);
                let twist = twist_angle(&(target.r.transpose() * f.r), &a);
                if twist.abs() <= max_angle {
                    swing(f, target, &a)
                } else {
                    // Aim at the nearest allowed yaw: the target turned by +-max_angle about the axis.
                    let lim = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(a), max_angle.copysign(twist));
                    let er = log_rotation(&(target.r * lim.matrix() * f.r.transpose()));
                    (er, er.norm(), Vector3::zeros())
                }
            }
        };
        let mut e = Vector6::zeros();
        e.fixed_rows_mut::<3>(0).copy_from(&dp);
        e.fixed_rows_mut::<3>(3).copy_from(&(er * ROT_WEIGHT));
        Residual { e, pos: dp.norm(), rot, free }
    }

    /// Solves for the gripper frame reaching `target`, starting from `seed` (clamped into the limits).
    ///
    /// The first attempt starts at the seed, so a seed near a solution (the previous waypoint of a path) is refined
    /// in a few iterations to the nearby solution; further attempts start at random in-limit configurations drawn
    /// from `opts.rng_seed`. With `closest_to_seed` the attempt from the seed is kept when it succeeds, otherwise up
    /// to four solutions are compared and the nearest one to the seed returned.
    pub fn solve_ik(&self, target: &IkTarget, seed: &Joints, opts: &IkOptions) -> Result<IkSolution, IkFailure> {
        let tf = Frame::from_isometry(&target.pose);
        let orientation = match target.orientation {
            Orientation::Full => Orientation::Full,
            Orientation::FreeAxis { axis } => Orientation::FreeAxis { axis: unit(axis) },
            Orientation::Bounded { axis, max_angle } => {
                Orientation::Bounded { axis: unit(axis), max_angle: max_angle.abs() }
            }
        };
        let mut rng = SplitMix64::new(opts.rng_seed);
        let mut best: (f64, Joints, f64, f64) = (f64::INFINITY, self.clamp(seed), f64::INFINITY, f64::INFINITY);
        let mut found: Option<(f64, IkSolution)> = None;
        let mut found_count = 0;
        let mut iterations = 0u32;
        let seed_c = self.clamp(seed);
        let attempts = opts.max_restarts.saturating_add(1);
        for attempt in 0..attempts {
            let start =
                if attempt == 0 { seed_c } else { std::array::from_fn(|i| rng.uniform(self.lower[i], self.upper[i])) };
            let (q, r, its) = self.descend(&tf, &orientation, start, opts);
            iterations += its;
            let ok = r.pos <= opts.position_tolerance && r.rot <= opts.rotation_tolerance;
            if ok {
                let sol = IkSolution {
                    joints: q,
                    position_error: r.pos,
                    rotation_error: r.rot,
                    iterations,
                    restarts: attempt,
                };
                if !opts.closest_to_seed || attempt == 0 {
                    return Ok(sol);
                }
                let d = joint_distance(&q, &seed_c);
                if found.as_ref().is_none_or(|(bd, _)| d < *bd) {
                    found = Some((d, sol));
                }
                found_count += 1;
                if found_count >= 4 {
                    break;
                }
            } else {
                let cost = r.pos / opts.position_tolerance + r.rot / opts.rotation_tolerance;
                if cost < best.0 {
                    best = (cost, q, r.pos, r.rot);
                }
            }
        }
        if let Some((_, mut sol)) = found {
            sol.iterations = iterations;
            return Ok(sol);
        }
        let (_, q, pos, rot) = best;
        let at_limits = (0..DOF)
            .filter(|&i| q[i] <= self.lower[i] + 1e-6 || q[i] >= self.upper[i] - 1e-6)
            .map(|i| self.joint_names[i].clone())
            .collect();
        Err(IkFailure { arm: self.side, best: q, position_error: pos, rotation_error: rot, at_limits, attempts })
    }

    /// One damped least-squares descent from `q`; returns where it stopped, its residual and the iterations used.
    fn descend(
        &self,
        tf: &Frame,
        orientation: &Orientation,
        mut q: Joints,
        opts: &IkOptions,
    ) -> (Joints, Residual, u32) {
        let mut best_cost = f64::INFINITY;
        let mut since_best = 0;
        let (mut f, mut j) = self.fk_jacobian(&q);
        let mut r = self.residual(&f, tf, orientation);
        for it in 0..opts.max_iterations {
            if r.pos <= opts.position_tolerance && r.rot <= opts.rotation_tolerance {
                return (q, r, it);
            }
            let cost = r.e.norm_squared();
            if cost < best_cost * 0.98 {
                best_cost = cost;
                since_best = 0;
            } else {
                since_best += 1;
                if since_best > 6 {
                    return (q, r, it);
                }
            }
            // Rows scaled like the error; a free axis removes its angular direction from the task.
            let mut jw = j;
            if r.free != Vector3::zeros() {
                let u = r.free;
                let ang = jw.fixed_rows::<3>(3).into_owned();
                let proj = u * (u.transpose() * ang);
                jw.fixed_rows_mut::<3>(3).copy_from(&(ang - proj));
            }
            for c in 0..DOF {
                for k in 3..6 {
                    jw[(k, c)] *= ROT_WEIGHT;
                }
            }
            let lambda = 0.1 * cost + DAMPING;
            let mut dq = dls_step(&jw, &r.e, lambda);
            // Active set: a joint at a limit that the step pushes further out is frozen and the step re-solved.
            let mut frozen = false;
            for i in 0..DOF {
                let out_low = q[i] <= self.lower[i] && dq[i] < 0.0;
                let out_high = q[i] >= self.upper[i] && dq[i] > 0.0;
                if out_low || out_high {
                    jw.column_mut(i).fill(0.0);
                    frozen = true;
                }
            }
            if frozen {
                dq = dls_step(&jw, &r.e, lambda);
            }
            let m = dq.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let scale = if m > MAX_STEP { MAX_STEP / m } else { 1.0 };
            for i in 0..DOF {
                q[i] = (q[i] + dq[i] * scale).clamp(self.lower[i], self.upper[i]);
            }
            (f, j) = self.fk_jacobian(&q);
            r = self.residual(&f, tf, orientation);
        }
        let _ = f;
        (q, r, opts.max_iterations)
    }
}

/// `dq = J^T (J J^T + lambda I)^-1 e`.
#[inline]
fn dls_step(j: &Jacobian, e: &Vector6<f64>, lambda: f64) -> SMatrix<f64, DOF, 1> {
    let mut a = j * j.transpose();
    for k in 0..6 {
        a[(k, k)] += lambda;
    }
    match a.cholesky() {
        Some(ch) => j.transpose() * ch.solve(e),
        None => SMatrix::zeros(),
    }
}

/// Swing residual: rotation vector taking the current tool axis onto the target's, its angle, and the current
/// axis in the world (the free direction).
#[inline]
fn swing(f: &Frame, target: &Frame, axis: &Vector3<f64>) -> (Vector3<f64>, f64, Vector3<f64>) {
    let u = f.r * axis;
    let d = target.r * axis;
    let cross = u.cross(&d);
    let s = cross.norm();
    let ang = s.atan2(u.dot(&d));
    let er = if s > 1e-12 {
        cross * (ang / s)
    } else if ang > 1.0 {
        // Opposite: any perpendicular axis will do.
        let p = if u.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
        u.cross(&p).normalize() * ang
    } else {
        Vector3::zeros()
    };
    (er, ang, u)
}

/// Angle of the twist of rotation `m` about unit `axis` (swing-twist decomposition).
#[inline]
fn twist_angle(m: &Matrix3<f64>, axis: &Vector3<f64>) -> f64 {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*m));
    let v = Vector3::new(q.i, q.j, q.k);
    let t = 2.0 * v.dot(axis).atan2(q.w);
    // Map to (-pi, pi].
    if t > std::f64::consts::PI {
        t - 2.0 * std::f64::consts::PI
    } else if t <= -std::f64::consts::PI {
        t + 2.0 * std::f64::consts::PI
    } else {
        t
    }
}

fn unit(a: [f64; 3]) -> [f64; 3] {
    let v = Vector3::from(a);
    let n = v.norm();
    if n.is_finite() && n > 1e-12 { (v / n).into() } else { [0.0, 0.0, 1.0] }
}

/// Joint-space distance used to compare solutions (plain Euclidean, radians).
pub fn joint_distance(a: &Joints, b: &Joints) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Robot;

    fn random_q(chain: &Chain, rng: &mut SplitMix64) -> Joints {
        std::array::from_fn(|i| rng.uniform(chain.lower()[i], chain.upper()[i]))
    }

    #[test]
    fn solves_random_reachable_poses_within_limits() {
        let robot = Robot::baxter();
        let mut rng = SplitMix64::new(42);
        for arm in Arm::BOTH {
            let chain = robot.arm(arm);
            let mut solved = 0;
            for k in 0..60 {
                let goal = random_q(chain, &mut rng);
                let pose = chain.fk(&goal);
                let seed = random_q(chain, &mut rng);
                let opts = IkOptions { rng_seed: k, ..IkOptions::default() };
                if let Ok(sol) = chain.solve_ik(&IkTarget::full(pose), &seed, &opts) {
                    assert!(chain.within_limits(&sol.joints));
                    let got = chain.fk(&sol.joints);
                    assert!((got.translation.vector - pose.translation.vector).norm() <= 1e-4);
                    assert!(got.rotation.angle_to(&pose.rotation) <= 0.1f64.to_radians());
                    solved += 1;
                }
            }
            assert!(solved >= 59, "{arm}: {solved}/60");
        }
    }

    #[test]
    fn deterministic_for_a_seed() {
        let robot = Robot::baxter();
        let chain = robot.arm(Arm::Right);
        let pose = chain.fk(&[0.3, -0.4, 0.2, 1.2, -0.3, 0.9, 0.5]);
        let seed = [-1.0, 0.5, 2.0, 0.1, 2.0, -1.0, 2.0];
        let opts = IkOptions { rng_seed: 9, ..IkOptions::default() };
        let a = chain.solve_ik(&IkTarget::full(pose), &seed, &opts).unwrap();
        let b = chain.solve_ik(&IkTarget::full(pose), &seed, &opts).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn unreachable_pose_reports_the_residual() {
        let robot = Robot::baxter();
        let chain = robot.arm(Arm::Left);
        let pose = Isometry3::translation(3.0, 0.0, 0.0);
        let opts = IkOptions { max_restarts: 5, ..IkOptions::default() };
        let err = chain.solve_ik(&IkTarget::full(pose), &[0.0; DOF], &opts).unwrap_err();
        assert!(err.position_error > 1.0, "{err}");
        assert!(chain.within_limits(&err.best));
        assert_eq!(err.attempts, 6);
        assert!(err.to_string().contains("left arm"), "{err}");
    }

    #[test]
    fn free_yaw_reaches_a_pose_whose_full_rotation_is_out_of_reach() {
        let robot = Robot::baxter();
        let chain = robot.arm(Arm::Left);
        // Pointing straight down over the table, with an arbitrary yaw.
        let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
        for yaw in [0.0, 1.0, 2.5, -2.0] {
            let rot = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw) * down;
            let pose = Isometry3::from_parts(nalgebra::Translation3::new(0.65, 0.25, -0.1), rot);
            let sol = chain.solve_ik(&IkTarget::free_yaw(pose), &chain.mid_range(), &IkOptions::default()).unwrap();
            let z = chain.fk(&sol.joints).rotation * Vector3::z();
            assert!((z + Vector3::z()).norm() < 2e-3, "yaw {yaw}: z axis {z:?}");
        }
    }

    #[test]
    fn bounded_yaw_stays_within_its_bound() {
        let robot = Robot::baxter();
        let chain = robot.arm(Arm::Right);
        let goal = [0.2, -0.6, 0.3, 1.4, -0.2, 0.9, 0.1];
        let pose = chain.fk(&goal);
        let max_angle = 0.2;
        let target = IkTarget { pose, orientation: Orientation::Bounded { axis: [0.0, 0.0, 1.0], max_angle } };
        let sol = chain.solve_ik(&target, &[0.0; DOF], &IkOptions::default()).unwrap();
        let got = chain.fk(&sol.joints);
        let rel = pose.rotation.inverse() * got.rotation;
        let tw = twist_angle(rel.to_rotation_matrix().matrix(), &Vector3::z());
        assert!(tw.abs() <= max_angle + 1e-3, "twist {tw}");
    }

    #[test]
    fn closest_to_seed_follows_a_path_smoothly() {
        let robot = Robot::baxter();
        let chain = robot.arm(Arm::Left);
        let mut q = [0.1, -0.5, -0.2, 1.3, 0.2, 0.8, -0.1];
        let start = chain.fk(&q);
        let opts = IkOptions { closest_to_seed: true, ..IkOptions::default() };
        for k in 1..=200 {
            let t = nalgebra::Translation3::new(0.0, -0.001 * k as f64, 0.0005 * k as f64);
            let pose = Isometry3::from_parts(t * start.translation, start.rotation);
            let sol = chain.solve_ik(&IkTarget::full(pose), &q, &opts).unwrap();
            assert!(joint_distance(&sol.joints, &q) < 0.05, "jump at waypoint {k}");
            assert_eq!(sol.restarts, 0);
            q = sol.joints;
        }
    }
}
