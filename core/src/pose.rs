//! Arms and poses.

use std::fmt;
use std::str::FromStr;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// One of Baxter's two arms.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Arm {
    /// The robot's left arm (+y in `base`).
    Left,
    /// The robot's right arm (-y in `base`).
    Right,
}

impl Arm {
    /// Both arms, left first.
    pub const BOTH: [Arm; 2] = [Arm::Left, Arm::Right];

    /// The other arm.
    pub fn other(self) -> Arm {
        match self {
            Arm::Left => Arm::Right,
            Arm::Right => Arm::Left,
        }
    }

    /// `"left"` or `"right"`.
    pub fn name(self) -> &'static str {
        match self {
            Arm::Left => "left",
            Arm::Right => "right",
        }
    }
}

impl fmt::Display for Arm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Arm {
    type Err = String;
    fn from_str(s: &str) -> Result<Arm, String> {
        match s.to_ascii_lowercase().as_str() {
            "left" | "l" => Ok(Arm::Left),
            "right" | "r" => Ok(Arm::Right),
            _ => Err(format!("unknown arm `{s}` (expected left or right)")),
        }
    }
}

/// A rigid pose: position in metres and a unit quaternion `[x, y, z, w]`, in some frame
/// (`base` unless a field says otherwise). Plain arrays so that plan and trace files stay readable.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position, metres.
    pub position: [f64; 3],
    /// Orientation as a unit quaternion `[x, y, z, w]`.
    pub orientation: [f64; 4],
}

impl Pose {
    /// The identity pose.
    pub const IDENTITY: Pose = Pose { position: [0.0; 3], orientation: [0.0, 0.0, 0.0, 1.0] };

    /// Converts to a nalgebra isometry (normalising the quaternion).
    pub fn to_isometry(&self) -> Isometry3<f64> {
        let [x, y, z, w] = self.orientation;
        let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        Isometry3::from_parts(Translation3::from(Vector3::from(self.position)), q)
    }

    /// From a nalgebra isometry, with the quaternion's `w >= 0`.
    pub fn from_isometry(iso: &Isometry3<f64>) -> Pose {
        let mut q = *iso.rotation.quaternion();
        if q.w < 0.0 {
            q = -q;
        }
        Pose { position: iso.translation.vector.into(), orientation: [q.i, q.j, q.k, q.w] }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn isometry_round_trip_keeps_w_positive() {
        let p = Pose { position: [0.1, -0.2, 0.3], orientation: [0.0, 0.0, 0.0, -1.0] };
        let back = Pose::from_isometry(&p.to_isometry());
        assert_eq!(back.position, p.position);
        assert_eq!(back.orientation, [0.0, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn arms() {
        assert_eq!("R".parse::<Arm>().unwrap(), Arm::Right);
        assert_eq!(Arm::Right.other(), Arm::Left);
        assert!("middle".parse::<Arm>().is_err());
    }
}
