//! Forward kinematics and the Jacobian of one 7-DOF arm, compiled from its [`ArmDescription`].
//!
//! Consecutive fixed transforms are folded into the next joint, and every joint axis is pre-rotated onto the local
//! z axis, so FK is seven `(rotation, translation)` products with a cheap z rotation each: no allocation, no
//! quaternions in the inner loop.

use drape_core::Arm;
use nalgebra::{Isometry3, Matrix3, Rotation3, SMatrix, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::description::{ArmDescription, Collider, JointKind, Limits};

/// Joints per arm.
pub const DOF: usize = 7;

/// A joint vector, radians, in chain order (`s0 s1 e0 e1 w0 w1 w2` on Baxter).
pub type Joints = [f64; DOF];

/// The geometric Jacobian: rows are linear velocity (m/s) then angular velocity (rad/s) of the gripper frame in
/// `base`, columns the joints.
pub type Jacobian = SMatrix<f64, 6, DOF>;

/// A rigid transform as a rotation matrix and a translation (faster to compose than a quaternion isometry).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Rotation.
    pub r: Matrix3<f64>,
    /// Translation.
    pub p: Vector3<f64>,
}

impl Frame {
    /// The identity.
    pub fn identity() -> Frame {
        Frame { r: Matrix3::identity(), p: Vector3::zeros() }
    }

    /// From an isometry.
    pub fn from_isometry(iso: &Isometry3<f64>) -> Frame {
        Frame { r: *iso.rotation.to_rotation_matrix().matrix(), p: iso.translation.vector }
    }

    /// To an isometry (the rotation is re-orthonormalised through a quaternion).
    pub fn to_isometry(&self) -> Isometry3<f64> {
        let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(self.r));
        Isometry3::from_parts(Translation3::from(self.p), rot)
    }

    /// `self * other`.
    #[inline]
    pub fn mul(&self, other: &Frame) -> Frame {
        Frame { r: self.r * other.r, p: self.r * other.p + self.p }
    }

    /// `self * Rz(angle)` from the angle's cosine and sine.
    #[inline]
    fn rot_z(&self, c: f64, s: f64) -> Frame {
        let c0 = self.r.column(0).into_owned();
        let c1 = self.r.column(1).into_owned();
        let mut r = self.r;
        r.set_column(0, &(c0 * c + c1 * s));
        r.set_column(1, &(c1 * c - c0 * s));
        Frame { r, p: self.p }
    }

    /// Applies the transform to a point.
    #[inline]
    pub fn transform_point(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.r * v + self.p
    }
}

/// Where a chain link or collider is carried: by the base, or by the frame after joint `i`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Carrier {
    Base,
    Joint(usize),
}

/// A chain link located relative to its carrier.
#[derive(Debug, Clone)]
pub(crate) struct PlacedLink {
    pub name: String,
    pub carrier: Carrier,
    pub local: Frame,
    pub collision: Vec<Collider>,
}

/// A joint within a margin of one of its limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NearLimit {
    /// Index in the joint vector.
    pub index: usize,
    /// URDF joint name.
    pub name: String,
    /// The joint's value, radians.
    pub value: f64,
    /// The limit it is near, radians.
    pub limit: f64,
    /// `true` for the upper limit.
    pub upper: bool,
}

/// A joint vector that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum JointsError {
    /// Not seven numbers.
    #[error("the {arm} arm takes {DOF} joint values (s0 s1 e0 e1 w0 w1 w2), got {got}")]
    Count {
        /// The arm.
        arm: Arm,
        /// How many were given.
        got: usize,
    },
    /// NaN or infinite.
    #[error("{arm} joint `{name}` is {value}: joint values must be finite numbers (radians)")]
    NotFinite {
        /// The arm.
        arm: Arm,
        /// The joint.
        name: String,
        /// The value.
        value: f64,
    },
    /// Outside the joint's range.
    #[error("{arm} joint `{name}` = {value:.4} rad is outside its limits [{lower:.4}, {upper:.4}]")]
    OutOfLimits {
        /// The arm.
        arm: Arm,
        /// The joint.
        name: String,
        /// The value.
        value: f64,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
}

/// A validated, compiled 7-DOF arm: FK, Jacobian, limits, manipulability; IK lives in [`crate::ik`].
#[derive(Debug, Clone)]
pub struct Chain {
    pub(crate) side: Arm,
    pub(crate) joint_names: Vec<String>,
    pub(crate) lower: Joints,
    pub(crate) upper: Joints,
    pub(crate) velocity: Joints,
    pub(crate) effort: Joints,
    /// Frame after joint `i` = frame after joint `i - 1` (base for `i = 0`) `* pre[i] * Rz(q[i])`.
    pub(crate) pre: [Frame; DOF],
    /// Frame after the last joint to the tip link.
    pub(crate) tip: Frame,
    /// Frame after the last joint to the gripper frame.
    pub(crate) tool: Frame,
    pub(crate) tool_offset: f64,
    pub(crate) tip_name: String,
    pub(crate) links: Vec<PlacedLink>,
}

/// Tolerance for "within limits" (numerical noise from a solver or a text round trip).
pub const LIMIT_EPS: f64 = 1e-9;

impl Chain {
    /// Compiles and validates an arm: exactly [`DOF`] revolute joints, unit axes, ordered limits.
    pub fn try_new(arm: &ArmDescription, tool_offset: f64) -> Result<Chain, String> {
        if !(tool_offset.is_finite() && (0.0..=0.5).contains(&tool_offset)) {
            return Err(format!("tool offset {tool_offset} m must be within 0..0.5 m"));
        }
        let mut pre = [Frame::identity(); DOF];
        let mut lower = [0.0; DOF];
        let mut upper = [0.0; DOF];
        let mut velocity = [0.0; DOF];
        let mut effort = [0.0; DOF];
        let mut joint_names = Vec::with_capacity(DOF);
        let mut links = Vec::with_capacity(arm.links.len());
        // Fixed transform accumulated since the last joint frame (or the base).
        let mut acc = Frame::identity();
        let mut carrier = Carrier::Base;
        for link in &arm.links {
            let origin = Frame::from_isometry(&link.joint.origin.isometry());
            match link.joint.kind {
                JointKind::Fixed => acc = acc.mul(&origin),
                JointKind::Revolute { axis, limits } => {
                    let i = joint_names.len();
                    if i == DOF {
                        return Err(format!("{} arm: more than {DOF} revolute joints", arm.side));
                    }
                    let a = Vector3::from(axis);
                    if !a.norm().is_finite() || (a.norm() - 1.0).abs() >= 1e-6 {
                        return Err(format!("joint `{}`: axis must be a unit vector", link.joint.name));
                    }
                    let Limits { lower: lo, upper: hi, velocity: v, effort: e } = limits;
                    if !(lo.is_finite() && hi.is_finite() && lo < hi && v.is_finite() && v > 0.0) {
                        return Err(format!("joint `{}`: limits must be finite, lower < upper", link.joint.name));
                    }
                    // Rotation taking z onto the axis: Rot(a, q) = Ra Rz(q) Ra^T; Ra folds into `pre`, Ra^T into
                    // what follows. Exactly the identity for Baxter's z axes, so no rounding is introduced.
                    let ra = axis_frame(&a);
                    pre[i] = acc.mul(&origin).mul(&Frame { r: ra, p: Vector3::zeros() });
                    acc = Frame { r: ra.transpose(), p: Vector3::zeros() };
                    (lower[i], upper[i], velocity[i], effort[i]) = (lo, hi, v, e);
                    joint_names.push(link.joint.name.clone());
                    carrier = Carrier::Joint(i);
                }
            }
            links.push(PlacedLink { name: link.name.clone(), carrier, local: acc, collision: link.collision.clone() });
        }
        if joint_names.len() != DOF {
            return Err(format!("{} arm has {} revolute joints; drape needs {DOF}", arm.side, joint_names.len()));
        }
        let offset = Frame { r: Matrix3::identity(), p: Vector3::new(0.0, 0.0, tool_offset) };
        Ok(Chain {
            side: arm.side,
            joint_names,
            lower,
            upper,
            velocity,
            effort,
            pre,
            tip: acc,
            tool: acc.mul(&offset),
            tool_offset,
            tip_name: arm.tip.clone(),
            links,
        })
    }

    /// Which arm.
    pub fn side(&self) -> Arm {
        self.side
    }

    /// URDF joint names in chain order.
    pub fn joint_names(&self) -> &[String] {
        &self.joint_names
    }

    /// Lower position limits.
    pub fn lower(&self) -> &Joints {
        &self.lower
    }

    /// Upper position limits.
    pub fn upper(&self) -> &Joints {
        &self.upper
    }

    /// Velocity limits, rad/s.
    pub fn velocity_limits(&self) -> &Joints {
        &self.velocity
    }

    /// Effort limits, N m.
    pub fn effort_limits(&self) -> &Joints {
        &self.effort
    }

    /// The tool offset in use (tip to gripper frame along the tip's z), metres.
    pub fn tool_offset(&self) -> f64 {
        self.tool_offset
    }

    /// The same arm with another tool offset.
    pub fn with_tool_offset(&self, offset: f64) -> Result<Chain, String> {
        if !(offset.is_finite() && (0.0..=0.5).contains(&offset)) {
            return Err(format!("tool offset {offset} m must be within 0..0.5 m"));
        }
        let mut c = self.clone();
        c.tool = c.tip.mul(&Frame { r: Matrix3::identity(), p: Vector3::new(0.0, 0.0, offset) });
        c.tool_offset = offset;
        Ok(c)
    }

    /// The middle of each joint's range.
    pub fn mid_range(&self) -> Joints {
        std::array::from_fn(|i| 0.5 * (self.lower[i] + self.upper[i]))
    }

    /// Clamps a joint vector into the limits.
    pub fn clamp(&self, q: &Joints) -> Joints {
        std::array::from_fn(|i| q[i].clamp(self.lower[i], self.upper[i]))
    }

    /// Whether every joint is within its limits (to [`LIMIT_EPS`]).
    pub fn within_limits(&self, q: &Joints) -> bool {
        (0..DOF).all(|i| q[i] >= self.lower[i] - LIMIT_EPS && q[i] <= self.upper[i] + LIMIT_EPS)
    }

    /// Checks a joint vector from outside (a file, the command line): 7 finite numbers within limits.
    pub fn check_joints(&self, q: &[f64]) -> Result<Joints, JointsError> {
        let q: Joints = q.try_into().map_err(|_| JointsError::Count { arm: self.side, got: q.len() })?;
        for (i, v) in q.iter().enumerate() {
            let name = self.joint_names[i].clone();
            if !v.is_finite() {
                return Err(JointsError::NotFinite { arm: self.side, name, value: *v });
            }
            if *v < self.lower[i] - LIMIT_EPS || *v > self.upper[i] + LIMIT_EPS {
                let (lower, upper) = (self.lower[i], self.upper[i]);
                return Err(JointsError::OutOfLimits { arm: self.side, name, value: *v, lower, upper });
            }
        }
        Ok(q)
    }

    /// The joints within `margin` radians of a limit.
    #[allow(clippy::needless_range_loop)] // four arrays share the index
    pub fn near_limits(&self, q: &Joints, margin: f64) -> Vec<NearLimit> {
        let mut out = Vec::new();
        for i in 0..DOF {
            let name = || self.joint_names[i].clone();
            if q[i] - self.lower[i] <= margin {
                out.push(NearLimit { index: i, name: name(), value: q[i], limit: self.lower[i], upper: false });
            } else if self.upper[i] - q[i] <= margin {
                out.push(NearLimit { index: i, name: name(), value: q[i], limit: self.upper[i], upper: true });
            }
        }
        out
    }

    /// The frames after each joint (z along the joint's axis), in `base`.
    #[inline]
    #[allow(clippy::needless_range_loop)] // q, pre and frames share the index
    pub fn joint_frames(&self, q: &Joints) -> [Frame; DOF] {
        let mut frames = [Frame::identity(); DOF];
        let mut f = Frame::identity();
        for i in 0..DOF {
            let (s, c) = q[i].sin_cos();
            f = f.mul(&self.pre[i]).rot_z(c, s);
            frames[i] = f;
        }
        frames
    }

    /// Gripper frame (tip plus tool offset) in `base`, as a [`Frame`].
    #[inline]
    #[allow(clippy::needless_range_loop)] // q and pre share the index
    pub fn fk_frame(&self, q: &Joints) -> Frame {
        let mut f = Frame::identity();
        for i in 0..DOF {
            let (s, c) = q[i].sin_cos();
            f = f.mul(&self.pre[i]).rot_z(c, s);
        }
        f.mul(&self.tool)
    }

    /// Gripper frame in `base`.
    pub fn fk(&self, q: &Joints) -> Isometry3<f64> {
        self.fk_frame(q).to_isometry()
    }

    /// The tip link (`<side>_hand`) in `base`, without the tool offset.
    pub fn fk_tip(&self, q: &Joints) -> Isometry3<f64> {
        self.joint_frames(q)[DOF - 1].mul(&self.tip).to_isometry()
    }

    /// Every chain link's frame in `base` (URDF link frames, for collision and display), plus the gripper frame
    /// last under the name `<tip>+tool`.
    pub fn link_poses(&self, q: &Joints) -> Vec<(String, Isometry3<f64>)> {
        let frames = self.joint_frames(q);
        let mut out: Vec<(String, Isometry3<f64>)> = self
            .links
            .iter()
            .map(|l| {
                let carrier = match l.carrier {
                    Carrier::Base => Frame::identity(),
                    Carrier::Joint(i) => frames[i],
                };
                (l.name.clone(), carrier.mul(&l.local).to_isometry())
            })
            .collect();
        out.push((format!("{}+tool", self.tip_name), frames[DOF - 1].mul(&self.tool).to_isometry()));
        out
    }

    /// Gripper frame and geometric Jacobian together (one pass), as used by the solver.
    #[inline]
    pub fn fk_jacobian(&self, q: &Joints) -> (Frame, Jacobian) {
        let frames = self.joint_frames(q);
        let end = frames[DOF - 1].mul(&self.tool);
        let mut j = Jacobian::zeros();
        for (i, f) in frames.iter().enumerate() {
            let z = f.r.column(2).into_owned();
            let lin = z.cross(&(end.p - f.p));
            j.fixed_view_mut::<3, 1>(0, i).copy_from(&lin);
            j.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
        }
        (end, j)
    }

    /// The geometric Jacobian of the gripper frame in `base`.
    pub fn jacobian(&self, q: &Joints) -> Jacobian {
        self.fk_jacobian(q).1
    }

    /// Yoshikawa's manipulability `sqrt(det(J J^T))`: zero at a singularity; about 0.1 for Baxter mid-workspace.
    pub fn manipulability(&self, q: &Joints) -> f64 {
        let j = self.jacobian(q);
        (j * j.transpose()).determinant().max(0.0).sqrt()
    }

    /// Inverse condition number `sigma_min / sigma_max` of the Jacobian (0 singular, 1 isotropic). Linear rows are
    /// in metres and angular rows in radians, so compare values of one arm, not across robots.
    pub fn inverse_condition(&self, q: &Joints) -> f64 {
        let j = self.jacobian(q);
        let sv = (j * j.transpose()).symmetric_eigenvalues();
        let (lo, hi) = sv.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &v| (lo.min(v), hi.max(v)));
        if hi <= 0.0 { 0.0 } else { (lo.max(0.0) / hi).sqrt() }
    }
}

/// A rotation taking z onto `a`, exactly the identity when `a` is +z.
fn axis_frame(a: &Vector3<f64>) -> Matrix3<f64> {
    let a = a.normalize();
    if a == Vector3::z() {
        return Matrix3::identity();
    }
    match Rotation3::rotation_between(&Vector3::z(), &a) {
        Some(r) => *r.matrix(),
        // Opposite to z: half a turn about x.
        None => *Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI).matrix(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Robot;

    #[test]
    fn left_arm_at_zero_matches_the_reference() {
        let robot = Robot::baxter();
        let t = robot.arm(Arm::Left).fk(&[0.0; DOF]);
        let p = t.translation.vector;
        let expect = [0.908972, 1.103976, 0.320976];
        for k in 0..3 {
            assert!((p[k] - expect[k]).abs() < 1e-6, "position {p:?}");
        }
        let q = drape_core::Pose::from_isometry(&t).orientation;
        let expect = [-0.270599, 0.653281, 0.270599, 0.653281];
        for k in 0..4 {
            assert!((q[k] - expect[k]).abs() < 1e-6, "quaternion {q:?}");
        }
    }

    #[test]
    fn right_arm_at_zero_is_the_mirror_image() {
        let robot = Robot::baxter();
        let l = robot.arm(Arm::Left).fk(&[0.0; DOF]);
        let r = robot.arm(Arm::Right).fk(&[0.0; DOF]);
        let (pl, pr) = (l.translation.vector, r.translation.vector);
        assert!((pl.x - pr.x).abs() < 1e-9 && (pl.y + pr.y).abs() < 1e-9 && (pl.z - pr.z).abs() < 1e-9);
        // Mirroring in the x-z plane maps a quaternion (x, y, z, w) to (-x, y, -z, w).
        let (ql, qr) = (l.rotation.quaternion(), r.rotation.quaternion());
        let d = (ql.i + qr.i).abs() + (ql.j - qr.j).abs() + (ql.k + qr.k).abs() + (ql.w - qr.w).abs();
        let d2 = (ql.i - qr.i).abs() + (ql.j + qr.j).abs() + (ql.k - qr.k).abs() + (ql.w + qr.w).abs();
        assert!(d.min(d2) < 1e-5, "{ql:?} vs {qr:?}");
    }

    #[test]
    fn joint_checks_say_what_is_wrong() {
        let robot = Robot::baxter();
        let arm = robot.arm(Arm::Left);
        let e = arm.check_joints(&[0.0; 6]).unwrap_err().to_string();
        assert!(e.contains("got 6"), "{e}");
        let e = arm.check_joints(&[0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap_err().to_string();
        assert!(e.contains("left_s1") && e.contains("NaN"), "{e}");
        let e = arm.check_joints(&[0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0]).unwrap_err().to_string();
        assert!(e.contains("left_e1") && e.contains("outside"), "{e}");
        let near = arm.near_limits(&[0.0, 0.0, 0.0, -0.04, 0.0, 2.09, 0.0], 0.05);
        assert_eq!(near.iter().map(|n| (n.index, n.upper)).collect::<Vec<_>>(), [(3, false), (5, true)]);
    }

    #[test]
    fn manipulability_drops_at_the_stretched_elbow() {
        let robot = Robot::baxter();
        let arm = robot.arm(Arm::Left);
        let bent = [0.0, -0.5, 0.0, 1.5, 0.0, 0.8, 0.0];
        let straight = [0.0, -0.5, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert!(arm.manipulability(&bent) > 3.0 * arm.manipulability(&straight));
        assert!(arm.inverse_condition(&bent) > arm.inverse_condition(&straight));
    }
}
