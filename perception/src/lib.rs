#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod card;
pub mod dataset;
pub mod embeddings;
pub mod gsm;
pub mod kde;
pub mod onnx;
pub mod plot;
pub mod preprocess;

#[cfg(feature = "torch")]
pub mod eval;
#[cfg(feature = "torch")]
pub mod model;
#[cfg(feature = "torch")]
pub mod nets;
#[cfg(feature = "torch")]
pub mod train;

#[cfg(feature = "torch")]
pub use tch;
