#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod camera;
pub mod coverage;
mod error;
pub mod garment;
pub mod physics;
pub mod scene;
pub mod segments;

pub use error::SimError;
pub use garment::{Dimensions, Fabric, GarmentMesh, GarmentSpec, Layer};
pub use physics::{SimSettings, World};
pub use scene::{Hang, SceneOptions, hang};
pub use segments::{Segment, Segments};
