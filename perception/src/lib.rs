#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod card;
pub mod corner;
pub mod dataset;
pub mod embeddings;
pub mod gsm;
pub mod kde;
pub mod onnx;
pub mod plot;
pub mod preprocess;
