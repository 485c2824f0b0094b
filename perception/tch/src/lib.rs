#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

#[cfg(feature = "torch")]
pub mod corner;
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
