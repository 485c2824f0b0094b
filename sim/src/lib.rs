#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod atlas;
pub mod baxter;
pub mod camera;
pub mod coverage;
pub mod dataset;
pub mod design;
mod error;
pub mod flatten;
pub mod frames;
pub mod garment;
pub mod physics;
pub mod scene;
pub mod segments;

pub use atlas::{Atlas, AtlasOptions, Corner, Hold, SegmentCount, atlas_of, hanging_atlas};
pub use error::SimError;
pub use garment::{Dimensions, Fabric, GarmentMesh, GarmentRef, GarmentSpec, Layer};
pub use physics::{SimSettings, World};
pub use scene::{Crumple, Hang, SceneOptions, hang};
pub use segments::{Segment, Segments};

/// A seeded random generator of the kind the simulator uses (ChaCha8), for callers that need one
/// for [`camera::render`] or [`baxter::execute`] without depending on `rand` themselves.
pub fn seeded_rng(seed: u64) -> rand_chacha::ChaCha8Rng {
    use rand::SeedableRng;
    rand_chacha::ChaCha8Rng::seed_from_u64(seed)
}
