#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

mod backend;
pub mod bounds;
mod candidates;
pub mod correction;
mod front;
pub mod geometry;
pub mod ir;
mod loader;
pub mod plan;
pub mod render;
pub mod target;
pub mod thesis_csv;
pub mod units;
pub mod verify;

pub use backend::{BackendOptions, Compiled, Lowered, Stats, compile, compile_report, lower_strategy};
pub use candidates::{CandidateError, Trial, first_passing};
pub use front::{IoProblem, Options, RELEASE_HEIGHT, Report, check, check_with};
pub use loader::{FsLoader, Loader, MAX_FOLDER_DEPTH, MemoryLoader, Overlay, PathKind, strategy_files};
pub use plan::{check_plan_fresh, source_hash};
pub use target::{Target, TargetError};
pub use thesis_csv::export_csv;
pub use verify::{FaultKind, PlanFault, PlanFaults, VerifiedPlan, verify};
