#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

mod files;
mod garment;
mod pose;

pub use files::{sha256_hex, write_atomic};
pub use garment::{Configuration, ParseError, Shape, StrategyId};
pub use pose::{Arm, Pose};
