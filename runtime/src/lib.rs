#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod backend;
pub mod binding;
pub mod corner_picks;
pub mod csv;
pub mod executor;
pub mod finetune;
pub mod library;
pub mod models;
pub mod perception;
#[cfg(feature = "ros")]
pub mod ros;
pub mod run;
pub mod sim;
pub mod survey;
pub mod trace;

pub use backend::{BackendError, CameraFrame, GarmentTruth, GripperState, RobotBackend, RobotState, Tolerances};
pub use binding::{Binding, Gates, Refusal, bind};
pub use executor::{Execution, Executor, ExecutorOptions, FineTuneMode, Outcome};
pub use library::{Fingerprint, Library, LoadReport};
pub use trace::{Record, TraceWriter, parse_trace, read_trace};
