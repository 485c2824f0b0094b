#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

mod check;
mod eval;
pub mod geometry;
pub mod ir;
mod loader;
mod lower;
pub mod plan;
pub mod units;

pub use check::{IoProblem, Options, Report, check, check_with};
pub use loader::{FsLoader, Loader, MemoryLoader, PathKind};
pub use lower::RELEASE_HEIGHT;
