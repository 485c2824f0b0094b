#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod backend;
#[cfg(feature = "ros")]
pub mod ros;

pub use backend::{BackendError, DepthFrame, GripperState, RobotBackend, RobotState, Tolerances};
