//! The robot behind the executor: a simulated Baxter, the real one over ROS 1, or a CSV file.
//!
//! The executor owns the plan and every safety decision; a backend only moves, reports and
//! captures. It sends exactly the trajectories it is given and reports what the robot did, so
//! the executor can compare state with plan after every motion and stop on any mismatch.

use drape_compiler::plan::{GripperCommand, PerArm, Trajectory};
use drape_core::Arm;
use drape_robot::CameraRole;
use drape_robot::Joints;
use serde::{Deserialize, Serialize};

/// What the robot reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotState {
    /// Backend clock, seconds (ROS time on the real robot, simulated time in the simulator).
    pub time: f64,
    /// Measured joint positions, radians, in the description's joint order.
    pub joints: PerArm<Joints>,
    /// Gripper states.
    pub grippers: PerArm<GripperState>,
}

/// What a gripper reports.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GripperState {
    /// Finger opening, 0 (closed) to 1 (fully open).
    pub opening: f64,
    /// The gripper reports an object between its fingers (Baxter's `gripping`).
    pub gripping: bool,
    /// A command is still in progress.
    pub moving: bool,
}

/// A depth image from one of the workcell's cameras, as a backend delivers it: which camera and
/// when, in millimetres (the networks' input, `drape_perception::preprocess::DepthFrame`, is made
/// from it).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraFrame {
    /// Which camera.
    pub camera: CameraRole,
    /// Backend clock when captured, seconds.
    pub time: f64,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Row-major depth in millimetres, 0 = no reading.
    pub depth_mm: Vec<u16>,
}

/// How closely and how quickly the robot must do what it is told.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Tolerances {
    /// Largest joint error accepted at the end of a motion, radians.
    pub joint: f64,
    /// Time allowed beyond a trajectory's duration to reach its last point, seconds.
    pub settle_timeout: f64,
    /// Time allowed for a gripper command, seconds.
    pub gripper_timeout: f64,
    /// Robot state older than this is stale and stops the run, seconds.
    pub max_state_age: f64,
}

impl Default for Tolerances {
    fn default() -> Tolerances {
        Tolerances { joint: 0.02, settle_timeout: 2.0, gripper_timeout: 3.0, max_state_age: 0.5 }
    }
}

/// A backend failure; every one stops the run with the robot holding position.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BackendError {
    /// The connection to the robot is gone.
    #[error("lost connection to the robot: {0}")]
    Disconnected(String),
    /// The robot did not report within the allowed time.
    #[error("robot state is stale: last update {age:.2} s ago (limit {limit:.2} s)")]
    Stale {
        /// Seconds since the last state message.
        age: f64,
        /// The limit.
        limit: f64,
    },
    /// A motion or gripper command did not complete in time.
    #[error("{what} did not complete within {seconds:.1} s")]
    Timeout {
        /// What was waited for.
        what: String,
        /// The allowed time.
        seconds: f64,
    },
    /// The robot ended a motion away from its target.
    #[error("{arm} arm ended {error:.4} rad from its target at joint {joint}")]
    Tracking {
        /// Which arm.
        arm: Arm,
        /// Joint index, 0..DOF.
        joint: usize,
        /// The error, radians.
        error: f64,
    },
    /// A gripper failed: it closed fully on nothing, reports an error, or is not calibrated.
    #[error("the {arm} gripper {reason}")]
    Gripper {
        /// Which gripper.
        arm: Arm,
        /// What happened and what to do, e.g. `closed fully on nothing (position 0.0%)`.
        reason: String,
    },
    /// The robot cannot be commanded: its motors are disabled or an e-stop holds it.
    #[error("the robot cannot move: {0}")]
    NotEnabled(String),
    /// No usable camera frame.
    #[error("no depth frame from the {camera:?} camera: {reason}")]
    Camera {
        /// Which camera.
        camera: CameraRole,
        /// Why.
        reason: String,
    },
    /// The backend cannot do this (e.g. the CSV backend has no camera).
    #[error("the {backend} backend cannot {what}")]
    Unsupported {
        /// Backend name.
        backend: &'static str,
        /// What was asked.
        what: String,
    },
}

/// Where a simulated garment really is (simulator ground truth, never a robot's): for authors who
/// measure how well a fine-tune feature finds what it looks for (`drape sim run --clouds`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GarmentTruth {
    /// Every vertex of the garment mesh, metres, robot base frame.
    pub vertices: Vec<[f64; 3]>,
    /// The same vertices on the flat garment, metres from its bounding box's lower-left corner.
    pub flat: Vec<[f64; 2]>,
    /// The flat garment's bounding box (width, height), metres.
    pub flat_size: [f64; 2],
}

/// A robot the executor can drive.
pub trait RobotBackend {
    /// `"sim"`, `"ros"`, `"csv"`, ...
    fn name(&self) -> &'static str;

    /// The latest robot state; [`BackendError::Stale`] when it is older than allowed.
    fn state(&mut self) -> Result<RobotState, BackendError>;

    /// Follows `trajectory`'s joint waypoints at their times and returns once the last waypoint
    /// is reached within `tolerances.joint`, or fails after its duration plus
    /// `tolerances.settle_timeout`.
    fn follow(&mut self, trajectory: &Trajectory, tolerances: &Tolerances) -> Result<RobotState, BackendError>;

    /// Opens or closes a gripper and returns once it has stopped moving (or times out).
    fn gripper(
        &mut self,
        arm: Arm,
        command: GripperCommand,
        tolerances: &Tolerances,
    ) -> Result<GripperState, BackendError>;

    /// Sends the same command to several grippers at once (`release both`) and returns their
    /// states, in the order of `arms`, once all have stopped. The default sends them one after
    /// the other; a backend that can should start them in the same control step.
    fn grippers(
        &mut self,
        arms: &[Arm],
        command: GripperCommand,
        tolerances: &Tolerances,
    ) -> Result<Vec<GripperState>, BackendError> {
        arms.iter().map(|&arm| self.gripper(arm, command, tolerances)).collect()
    }

    /// The current depth frame of a camera.
    fn depth_frame(&mut self, camera: CameraRole) -> Result<CameraFrame, BackendError>;

    /// Stops all motion and holds the current position (called on every failure).
    fn hold(&mut self) -> Result<(), BackendError>;

    /// Whether [`RobotBackend::gripper`] reports what the fingers really caught (a robot or a
    /// simulator); `false` for a backend that only records commands (CSV), whose grasps the
    /// executor then cannot check.
    fn verifies_grasps(&self) -> bool {
        true
    }

    /// Called by the executor once plan step `step` (its source text `label`) has completed: a
    /// backend may record what the step did (the simulator takes a top-view picture). Nothing by
    /// default.
    fn step_finished(&mut self, _step: usize, _label: &str) {}

    /// Where the garment really is now: only a simulator knows; `None` by default.
    fn garment_truth(&self) -> Option<GarmentTruth> {
        None
    }
}
