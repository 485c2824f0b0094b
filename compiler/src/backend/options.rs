//! The back end's settings and the statistics of a compilation.

use serde::{Deserialize, Serialize};

/// Settings of the back end; the defaults are what `drape compile` and `drape check` use.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BackendOptions {
    /// Run the kinematic checks at all (`drape check --no-kinematics` turns them off).
    pub kinematics: bool,
    /// Fraction of each joint's URDF velocity limit used.
    pub velocity_scale: f64,
    /// Joint acceleration limit, rad/s^2 (Baxter's URDF gives none; 1.0 is a gentle,
    /// garment-safe value, about a third of what Baxter's own joint trajectory action allows).
    pub acceleration: f64,
    /// Speed of straight-line segments without an `at SPEED` clause, m/s.
    pub cartesian_speed: f64,
    /// Seconds budgeted for each gripper command (Baxter's electric gripper closes in about 1 s).
    pub gripper_time: f64,
    /// A joint closer than this to a limit is warned about, radians.
    pub limit_margin: f64,
    /// Manipulability below this is warned about.
    pub min_manipulability: f64,
    /// Smallest distance between the two gripper frames, metres.
    pub gripper_clearance: f64,
    /// Largest distance of a gripper from its straight line between waypoints, metres.
    pub path_tolerance: f64,
    /// Largest distance between consecutive waypoints of a straight line, metres.
    pub max_cartesian_step: f64,
    /// Joint-space step of the collision checks between waypoints, radians.
    pub collision_step: f64,
    /// Joint-space step of the collision checks of the free-space motions into and out of each
    /// shifted fine-tune sample, radians (coarse-to-fine: the designed motion, which these stay
    /// within a few centimetres of, is checked every `collision_step`).
    pub envelope_motion_step: f64,
    /// A joint change larger than this between close waypoints of a line is a flip, radians.
    pub flip_threshold: f64,
    /// How high above the table top a sliding gripper must stay, metres.
    pub table_clearance: f64,
    /// Grid spacing of fine-tune envelope verification, metres (`None`: half the largest
    /// extent of each envelope, at least 1 cm, so the centre, the extremes of each axis and the
    /// points between are verified).
    pub envelope_resolution: Option<f64>,
}

impl Default for BackendOptions {
    fn default() -> BackendOptions {
        BackendOptions {
            kinematics: true,
            velocity_scale: 0.5,
            acceleration: 1.0,
            cartesian_speed: 0.1,
            gripper_time: 1.0,
            limit_margin: 3f64.to_radians(),
            min_manipulability: 0.015,
            gripper_clearance: 0.08,
            path_tolerance: 0.001,
            max_cartesian_step: 0.05,
            collision_step: 0.05,
            envelope_motion_step: 0.2,
            flip_threshold: 0.5,
            table_clearance: 0.01,
            envelope_resolution: None,
        }
    }
}

/// Where the time of a compilation went (seconds; the per-stage figures are summed over the
/// threads that lowered strategies in parallel).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    /// Wall time of the front end (reading, parsing, name/unit/type and gripper-state checks).
    pub front_end: f64,
    /// Wall time of the back end (all strategies, in parallel).
    pub back_end: f64,
    /// Inverse kinematics of path waypoints and goals.
    pub ik: f64,
    /// Collision and clearance checks of the paths.
    pub collision: f64,
    /// Fine-tune envelope verification (its IK and collision checks included).
    pub envelopes: f64,
    /// IK problems solved.
    pub ik_solves: usize,
    /// Configurations collision-checked.
    pub collision_checks: usize,
    /// Waypoints in the plans.
    pub waypoints: usize,
}

impl Stats {
    pub(super) fn add(&mut self, o: &Stats) {
        self.ik += o.ik;
        self.collision += o.collision;
        self.envelopes += o.envelopes;
        self.ik_solves += o.ik_solves;
        self.collision_checks += o.collision_checks;
        self.waypoints += o.waypoints;
    }
}
