//! The hanging atlas: for a (shape, configuration), where the other segments' grasp points and the
//! lowest point end up relative to the holding gripper once the garment hangs, as a mean and a
//! spread over garment instances and seeds. This is what strategy authors use to place the second
//! and third grasps.
//!
//! Offsets are along the `base` axes (x away from the robot, towards the configuration camera; y
//! to the robot's left; z up), in metres from the holding gripper's point. Mirror-symmetric
//! configurations (see [`crate::segments::Segment::mirror_of`]) hang as mirror images of each
//! other, so a point's lateral offset can have a large spread: which side it hangs on depends on how
//! the garment lay on the table.

use drape_core::{Arm, Configuration, Shape};
use drape_robot::Workcell;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::SimError;
use crate::garment::GarmentSpec;
use crate::scene::{SceneOptions, hang};
use crate::segments::Segments;

/// Where one point hangs relative to the gripper.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AtlasPoint {
    /// The segment whose grasp point this is (`None` for the lowest point).
    pub segment: Option<Configuration>,
    /// The segment's name, or `lowest`.
    pub name: String,
    /// Mean offset from the gripper, base axes, metres.
    pub mean: [f64; 3],
    /// Standard deviation of the offset per axis, metres.
    pub spread: [f64; 3],
    /// Mean distance from the gripper, metres.
    pub distance: f64,
}

/// The hanging atlas of one (shape, configuration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Atlas {
    /// Shape.
    pub shape: Shape,
    /// The configuration the garment hangs in.
    pub configuration: Configuration,
    /// Instances simulated.
    pub instances: Vec<u8>,
    /// Seeds per instance.
    pub seeds: u32,
    /// How many runs settled within the settling time.
    pub settled: usize,
    /// Mean height of the holding gripper in `base`, metres.
    pub hold_z: f64,
    /// The lowest point of the hanging garment.
    pub lowest: AtlasPoint,
    /// The grasp point of every segment, configuration 1 first.
    pub points: Vec<AtlasPoint>,
}

/// Options of [`hanging_atlas`].
#[derive(Debug, Clone, PartialEq)]
pub struct AtlasOptions {
    /// Garment instances to average over.
    pub instances: Vec<u8>,
    /// Runs per instance (seeds `seed`, `seed + 1`, ...).
    pub seeds: u32,
    /// First seed.
    pub seed: u64,
    /// Scene options.
    pub scene: SceneOptions,
    /// Worker threads (0 = rayon's default).
    pub threads: usize,
}

impl Default for AtlasOptions {
    fn default() -> Self {
        AtlasOptions { instances: vec![1, 2, 3, 4], seeds: 2, seed: 1, scene: SceneOptions::default(), threads: 0 }
    }
}

/// One run: every segment's offset, the lowest point's, the gripper height, settled.
type Run = (Vec<[f64; 3]>, [f64; 3], f64, bool);

fn stats(samples: &[[f64; 3]]) -> ([f64; 3], [f64; 3], f64) {
    let n = samples.len().max(1) as f64;
    let mut mean = [0.0; 3];
    for s in samples {
        for k in 0..3 {
            mean[k] += s[k] / n;
        }
    }
    let mut var = [0.0; 3];
    for s in samples {
        for k in 0..3 {
            var[k] += (s[k] - mean[k]).powi(2) / n;
        }
    }
    let dist = samples.iter().map(|s| (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt()).sum::<f64>() / n;
    (mean, var.map(f64::sqrt), dist)
}

/// Hangs `shape` in `configuration` for every instance and seed of `opts` (in parallel) and
/// summarises where each segment's grasp point and the lowest point end up.
pub fn hanging_atlas(
    shape: Shape,
    configuration: Configuration,
    workcell: &Workcell,
    opts: &AtlasOptions,
) -> Result<Atlas, SimError> {
    if opts.instances.is_empty() || opts.seeds == 0 {
        return Err(SimError::param("atlas", "needs at least one instance and one seed"));
    }
    let specs: Vec<GarmentSpec> =
        opts.instances.iter().map(|&i| GarmentSpec::get(shape, i)).collect::<Result<_, _>>()?;
    let jobs: Vec<(usize, u64)> =
        (0..specs.len()).flat_map(|k| (0..opts.seeds as u64).map(move |s| (k, opts.seed + s))).collect();
    let run = || {
        jobs.par_iter()
            .map(|&(k, seed)| -> Result<Run, SimError> {
                let (world, report) = hang(&specs[k], configuration, seed, workcell, &opts.scene)?;
                let g = world.gripper_pose(Arm::Right).translation.vector;
                let segments = Segments::of(world.garment());
                let rel = |p: [f64; 3]| [p[0] - g.x, p[1] - g.y, p[2] - g.z];
                let points = segments
                    .segments
                    .iter()
                    .map(|s| {
                        let v = world.garment().nearest_front_vertex(s.centre);
                        let p = world.positions()[v as usize];
                        rel([p.x, p.y, p.z])
                    })
                    .collect();
                Ok((points, rel(report.lowest_point), g.z, report.settled))
            })
            .collect::<Result<Vec<_>, SimError>>()
    };
    let results = if opts.threads > 0 {
        rayon::ThreadPoolBuilder::new()
            .num_threads(opts.threads)
            .build()
            .map_err(|e| SimError::param("threads", e.to_string()))?
            .install(run)?
    } else {
        run()?
    };
    let names = Segments::of(&specs[0].build()?);
    let lowest: Vec<[f64; 3]> = results.iter().map(|r| r.1).collect();
    let (mean, spread, distance) = stats(&lowest);
    let points = names
        .segments
        .iter()
        .enumerate()
        .map(|(j, s)| {
            let samples: Vec<[f64; 3]> = results.iter().map(|r| r.0[j]).collect();
            let (mean, spread, distance) = stats(&samples);
            AtlasPoint { segment: Some(s.configuration), name: s.name.clone(), mean, spread, distance }
        })
        .collect();
    Ok(Atlas {
        shape,
        configuration,
        instances: opts.instances.clone(),
        seeds: opts.seeds,
        settled: results.iter().filter(|r| r.3).count(),
        hold_z: results.iter().map(|r| r.2).sum::<f64>() / results.len() as f64,
        lowest: AtlasPoint { segment: None, name: "lowest".into(), mean, spread, distance },
        points,
    })
}
