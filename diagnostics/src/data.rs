//! What a diagnostic measured, typed: the figures behind its message, in the units an engineer
//! reads them in (millimetres, degrees), carried by `--format json` beside the message so that CI
//! scripts and tests read numbers instead of parsing prose.

use drape_core::Arm;
use serde::{Deserialize, Serialize};

/// Two links of the robot (or a link and the table) that touch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Contact {
    /// One link (`left_lower_forearm`, `table`).
    pub a: String,
    /// The other link.
    pub b: String,
    /// How far they overlap, millimetres.
    pub depth_mm: f64,
}

/// The measured facts of a kinematic diagnostic, by kind (`"kind": "unreachable"` in JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Data {
    /// `E0401`: how close inverse kinematics came to the pose.
    Unreachable {
        /// The arm.
        arm: Arm,
        /// Distance of the closest solution's gripper from the target, millimetres.
        position_error_mm: f64,
        /// Its rotation away from the target orientation, degrees.
        rotation_error_deg: f64,
        /// Joints at their limits in that solution.
        joints_at_limits: Vec<String>,
    },
    /// `E0402`: a joint that must jump along a straight line.
    ConfigurationFlip {
        /// The arm.
        arm: Arm,
        /// The joint (`right_w0`).
        joint: String,
        /// How far it jumps between two samples, degrees.
        jump_deg: f64,
        /// Where along the line, millimetres from its start.
        along_mm: f64,
    },
    /// `E0403`: the touching link pairs (at most three, deepest first as the checker found them).
    Collision {
        /// The moving arm, when only one moves.
        arm: Option<Arm>,
        /// The pairs.
        contacts: Vec<Contact>,
    },
    /// `E0310` (too far apart for the garment) and `E0404` (too close): the grippers' distance
    /// against the limit it broke.
    GripperSeparation {
        /// Distance between the gripper frames, millimetres.
        separation_mm: f64,
        /// The garment's `max_stretch` (E0310) or the clearance (E0404), millimetres.
        limit_mm: f64,
    },
    /// `W0401`: a joint near its limit.
    NearJointLimit {
        /// The arm.
        arm: Arm,
        /// The joint.
        joint: String,
        /// Its value, degrees.
        value_deg: f64,
        /// The limit it is near, degrees.
        limit_deg: f64,
        /// Whether that is the upper limit.
        upper: bool,
    },
    /// `W0402`: the arm's manipulability (Yoshikawa's measure) below the minimum.
    Manipulability {
        /// The arm.
        arm: Arm,
        /// Its manipulability.
        value: f64,
        /// The minimum the checker accepts.
        minimum: f64,
    },
    /// `E0405`: a gripper too low over the table, or ending the slide off it.
    TableClearance {
        /// The arm.
        arm: Arm,
        /// Where the gripper is, millimetres, `base`.
        at_mm: [f64; 3],
        /// Its height above the table top, millimetres; `None` when it ends off the table.
        height_mm: Option<f64>,
        /// The least height accepted, millimetres.
        minimum_mm: f64,
    },
    /// `E0306`: where the last gripper holding the garment opens, against the table.
    GarmentDropped {
        /// The arm that opens.
        arm: Arm,
        /// Where its gripper is, millimetres, `base`.
        at_mm: [f64; 3],
        /// Whether that is over the table top.
        over_table: bool,
        /// Its height above the table top, millimetres.
        height_mm: f64,
        /// The highest release the rule accepts over the table (the garment's `release_height`, or
        /// the default), millimetres.
        release_height_mm: f64,
    },
    /// `E0406`: corrections of a fine-tune envelope that fail their checks.
    Envelope {
        /// The grasping arm.
        arm: Arm,
        /// Corrections that fail.
        failing: usize,
        /// Corrections sampled.
        sampled: usize,
        /// The worst failing correction, millimetres.
        worst_mm: [f64; 3],
    },
}

impl Data {
    /// The arm the facts are about, if one.
    pub fn arm(&self) -> Option<Arm> {
        match self {
            Data::Unreachable { arm, .. }
            | Data::ConfigurationFlip { arm, .. }
            | Data::NearJointLimit { arm, .. }
            | Data::Manipulability { arm, .. }
            | Data::TableClearance { arm, .. }
            | Data::GarmentDropped { arm, .. }
            | Data::Envelope { arm, .. } => Some(*arm),
            Data::Collision { arm, .. } => *arm,
            Data::GripperSeparation { .. } => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_names_the_kind_and_keeps_the_units_in_the_field_names() {
        let d = Data::Unreachable {
            arm: Arm::Left,
            position_error_mm: 4.5,
            rotation_error_deg: 1.6,
            joints_at_limits: vec!["left_e1".into()],
        };
        let v = serde_json::to_value(&d).unwrap();
        assert_eq!(v["kind"], "unreachable");
        assert_eq!(v["arm"], "left");
        assert_eq!(v["position_error_mm"], 4.5);
        assert_eq!(serde_json::from_value::<Data>(v).unwrap(), d);
        assert_eq!(d.arm(), Some(Arm::Left));
    }
}
