#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod backend;

pub use backend::{BackendError, DepthFrame, GripperState, RobotBackend, RobotState, Tolerances};
