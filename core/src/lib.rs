#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

mod files;
mod garment;
mod pose;

pub use files::{DATA_INPUT_LIMIT, TEXT_INPUT_LIMIT, read_input, read_input_text, sha256_hex, write_atomic};
pub use garment::{Configuration, ParseError, Shape, StrategyId};
pub use pose::{Arm, Pose};
