//! Orientation conventions of the language (see `grammar/README.md`, "Orientations").

use nalgebra::{Matrix3, Rotation3, Unit, UnitQuaternion, Vector3};

use crate::ir::Vec3;

/// `a + b * k`.
pub fn add_scaled(a: Vec3, b: Vec3, k: f64) -> Vec3 {
    [a[0] + b[0] * k, a[1] + b[1] * k, a[2] + b[2] * k]
}

/// `a - b`.
pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Dot product.
pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Euclidean length.
pub fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}

/// `a / |a|`, or `None` for a (near-)zero or non-finite vector.
pub fn unit(a: Vec3) -> Option<Vec3> {
    let n = norm(a);
    (n.is_finite() && n > 1e-12).then(|| [a[0] / n, a[1] / n, a[2] / n])
}

/// The quaternion `[x, y, z, w]` with `w >= 0`.
pub fn quat_array(q: &UnitQuaternion<f64>) -> [f64; 4] {
    let mut q = *q.quaternion();
    if q.w < 0.0 {
        q = -q;
    }
    [q.i, q.j, q.k, q.w]
}

/// The tool frame for `pointing D yaw A`: tool z along `d` (unit). At yaw 0 the tool x axis is
/// base +x projected on the plane normal to `d` when `d` is within about 8 degrees of vertical,
/// and base +z projected on that plane otherwise; `yaw` turns the frame about `d`, right-handed.
/// So `pointing down` is the 180-degree turn about base x (quaternion (1, 0, 0, 0)), as in the
/// thesis authors' strategies.
pub fn pointing(d: Vec3, yaw: f64) -> UnitQuaternion<f64> {
    let z = Vector3::from(d);
    let reference = if z.z.abs() >= 0.99 { Vector3::x() } else { Vector3::z() };
    let x0 = (reference - z * reference.dot(&z)).normalize();
    let y0 = z.cross(&x0);
    let r0 = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x0, y0, z]));
    let turn = UnitQuaternion::from_axis_angle(&Unit::new_unchecked(z), yaw);
    turn * UnitQuaternion::from_rotation_matrix(&r0)
}

/// `rpy (roll, pitch, yaw)`: rotations about the fixed base x, then y, then z axes.
pub fn rpy(roll: f64, pitch: f64, yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(roll, pitch, yaw)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f64; 4], b: [f64; 4]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9)
    }

    #[test]
    fn pointing_conventions() {
        // The thesis's "pointing down" quaternion.
        assert!(close(quat_array(&pointing([0.0, 0.0, -1.0], 0.0)), [1.0, 0.0, 0.0, 0.0]));
        // The thesis's left gripper pointing towards -y with tool x up: (0.5, -0.5, 0.5, 0.5).
        assert!(close(quat_array(&pointing([0.0, -1.0, 0.0], 0.0)), [0.5, -0.5, 0.5, 0.5]));
        // Tool z always ends up along the direction, whatever the yaw.
        for d in [[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, 0.6, -0.8], [0.05, 0.0, 0.998_749]] {
            for yaw in [0.0, 0.7, -2.0] {
                let q = pointing(unit(d).unwrap(), yaw);
                let z = q * Vector3::z();
                assert!((z - Vector3::from(unit(d).unwrap())).norm() < 1e-9, "{d:?} {yaw}");
            }
        }
        // yaw turns the fingers about the approach axis, right-handed: about "down" that is
        // clockwise seen from above, so tool x goes from +x to -y.
        let q = pointing([0.0, 0.0, -1.0], std::f64::consts::FRAC_PI_2);
        assert!((q * Vector3::x() + Vector3::y()).norm() < 1e-9);
    }

    #[test]
    fn rpy_is_fixed_axes() {
        let q = rpy(std::f64::consts::PI, 0.0, 0.0);
        assert!(close(quat_array(&q), [1.0, 0.0, 0.0, 0.0]));
        let q = rpy(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        assert!((q * Vector3::x() - Vector3::y()).norm() < 1e-9);
    }
}
