#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod workcell;

pub use workcell::{Camera, CameraRole, Intrinsics, Table, Workcell, WorkcellError};
