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
use std::sync::Arc;

use crate::garment::{GarmentMesh, GarmentSpec};
use crate::physics::World;
use crate::scene::{SceneOptions, drop_crumpled, grasp_and_hang, hang, job_rng};
use crate::segments::Segments;

/// A corner of the flat garment's bounding box, and the garment's vertex nearest it: the towel's
/// corners, a top's hem corners and sleeve ends, the jeans' hem and waistband corners. Corners are
/// what a flattening stretch holds (thesis Fig. 6.2: the second and third grasping points).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Corner {
    /// Lower left (u = 0, v = 0).
    BottomLeft,
    /// Lower right.
    BottomRight,
    /// Upper left.
    TopLeft,
    /// Upper right.
    TopRight,
}

impl Corner {
    /// The four corners.
    pub const ALL: [Corner; 4] = [Corner::BottomLeft, Corner::BottomRight, Corner::TopLeft, Corner::TopRight];

    /// `bottom-left` and so on.
    pub fn name(self) -> &'static str {
        match self {
            Corner::BottomLeft => "bottom-left",
            Corner::BottomRight => "bottom-right",
            Corner::TopLeft => "top-left",
            Corner::TopRight => "top-right",
        }
    }

    /// The corner at the other end of the same horizontal edge.
    pub fn lateral_partner(self) -> Corner {
        match self {
            Corner::BottomLeft => Corner::BottomRight,
            Corner::BottomRight => Corner::BottomLeft,
            Corner::TopLeft => Corner::TopRight,
            Corner::TopRight => Corner::TopLeft,
        }
    }

    /// The corner's point on the flat garment, metres from the lower-left corner.
    pub fn flat(self, size: [f64; 2]) -> [f64; 2] {
        match self {
            Corner::BottomLeft => [0.0, 0.0],
            Corner::BottomRight => [size[0], 0.0],
            Corner::TopLeft => [0.0, size[1]],
            Corner::TopRight => [size[0], size[1]],
        }
    }

    /// The garment's front vertex nearest the corner.
    pub fn vertex(self, garment: &GarmentMesh) -> u32 {
        garment.nearest_front_vertex(self.flat(garment.flat_size()))
    }
}

/// What the holding gripper grasps for an atlas.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Hold {
    /// A known configuration: its segment, at a jittered point (as the lift grasps).
    Configuration(Configuration),
    /// A corner's vertex exactly (as a regrasp of the lowest point ends up holding).
    Corner(Corner),
}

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

/// The hanging atlas of one (shape, configuration), or of a shape hanging by a corner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Atlas {
    /// Shape.
    pub shape: Shape,
    /// What the garment hangs by.
    pub hold: Hold,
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
    /// The four corners, in [`Corner::ALL`] order.
    pub corners: Vec<AtlasPoint>,
    /// Which corner is nearest the lowest point on the flat garment, with the number of runs, most
    /// frequent first.
    pub lowest_corner: Vec<(Corner, usize)>,
    /// Which segment the lowest point belongs to (the segment whose grasp point is nearest it on
    /// the flat garment), with the number of runs, most frequent first: the feature a regrasp of
    /// the lowest point ends up holding.
    pub lowest_near: Vec<SegmentCount>,
}

/// How many runs of an atlas had their lowest point in one segment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentCount {
    /// The segment.
    pub segment: Configuration,
    /// Its name.
    pub name: String,
    /// Runs.
    pub runs: usize,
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

/// One run.
struct Run {
    /// Every segment's grasp point, from the gripper.
    points: Vec<[f64; 3]>,
    /// The corners, from the gripper.
    corners: Vec<[f64; 3]>,
    /// The lowest point, from the gripper.
    lowest: [f64; 3],
    hold_z: f64,
    settled: bool,
    /// Segment (index) and corner nearest the lowest point on the flat garment.
    lowest_segment: usize,
    lowest_corner: Corner,
}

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
/// summarises where each segment's grasp point, each corner and the lowest point end up.
pub fn hanging_atlas(
    shape: Shape,
    configuration: Configuration,
    workcell: &Workcell,
    opts: &AtlasOptions,
) -> Result<Atlas, SimError> {
    atlas_of(shape, Hold::Configuration(configuration), workcell, opts)
}

/// [`hanging_atlas`] for any [`Hold`]: a configuration, or a corner.
pub fn atlas_of(shape: Shape, hold: Hold, workcell: &Workcell, opts: &AtlasOptions) -> Result<Atlas, SimError> {
    if opts.instances.is_empty() || opts.seeds == 0 {
        return Err(SimError::param("atlas", "needs at least one instance and one seed"));
    }
    opts.scene.validate()?;
    let specs: Vec<GarmentSpec> =
        opts.instances.iter().map(|&i| GarmentSpec::get(shape, i)).collect::<Result<_, _>>()?;
    let jobs: Vec<(usize, u64)> =
        (0..specs.len()).flat_map(|k| (0..opts.seeds as u64).map(move |s| (k, opts.seed + s))).collect();
    let run = || {
        jobs.par_iter()
            .map(|&(k, seed)| -> Result<Run, SimError> {
                let (world, settled) = match hold {
                    Hold::Configuration(c) => {
                        let (world, report) = hang(&specs[k], c, seed, workcell, &opts.scene)?;
                        (world, report.settled)
                    }
                    Hold::Corner(corner) => {
                        let garment = Arc::new(specs[k].build()?);
                        let key = [shape.index() as u64, specs[k].instance as u64, 100 + corner as u64];
                        let mut rng = job_rng(seed, &key);
                        let vertex = corner.vertex(&garment);
                        let mut world = drop_crumpled(garment, workcell, &opts.scene, &mut rng)?;
                        let (_, settled) = grasp_and_hang(&mut world, Arm::Right, vertex, &opts.scene)?;
                        (world, settled)
                    }
                };
                Ok(measure(&world, settled))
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
    let summary = |segment: Option<Configuration>, name: &str, samples: Vec<[f64; 3]>| {
        let (mean, spread, distance) = stats(&samples);
        AtlasPoint { segment, name: name.into(), mean, spread, distance }
    };
    let points = names
        .segments
        .iter()
        .enumerate()
        .map(|(j, s)| summary(Some(s.configuration), &s.name, results.iter().map(|r| r.points[j]).collect()))
        .collect();
    let corners = Corner::ALL
        .iter()
        .enumerate()
        .map(|(j, c)| summary(None, &format!("{} corner", c.name()), results.iter().map(|r| r.corners[j]).collect()))
        .collect();
    let mut lowest_near: Vec<SegmentCount> = names
        .segments
        .iter()
        .enumerate()
        .map(|(j, s)| SegmentCount {
            segment: s.configuration,
            name: s.name.clone(),
            runs: results.iter().filter(|r| r.lowest_segment == j).count(),
        })
        .filter(|c| c.runs > 0)
        .collect();
    lowest_near.sort_by(|a, b| b.runs.cmp(&a.runs).then(a.segment.cmp(&b.segment)));
    let mut lowest_corner: Vec<(Corner, usize)> = Corner::ALL
        .iter()
        .map(|&c| (c, results.iter().filter(|r| r.lowest_corner == c).count()))
        .filter(|c| c.1 > 0)
        .collect();
    lowest_corner.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    Ok(Atlas {
        shape,
        hold,
        instances: opts.instances.clone(),
        seeds: opts.seeds,
        settled: results.iter().filter(|r| r.settled).count(),
        hold_z: results.iter().map(|r| r.hold_z).sum::<f64>() / results.len() as f64,
        lowest: summary(None, "lowest", results.iter().map(|r| r.lowest).collect()),
        points,
        corners,
        lowest_near,
        lowest_corner,
    })
}

/// One settled world's figures, relative to the right gripper.
fn measure(world: &World, settled: bool) -> Run {
    let g = world.gripper_pose(Arm::Right).translation.vector;
    let garment = world.garment();
    let segments = Segments::of(garment);
    let at = |v: u32| {
        let p = world.positions()[v as usize];
        [p.x - g.x, p.y - g.y, p.z - g.z]
    };
    let (low_vertex, low) = world.lowest_vertex();
    let flat = garment.flat()[low_vertex as usize];
    let d2 = |c: [f64; 2]| (c[0] - flat[0]).powi(2) + (c[1] - flat[1]).powi(2);
    let size = garment.flat_size();
    Run {
        points: segments.segments.iter().map(|s| at(garment.nearest_front_vertex(s.centre))).collect(),
        corners: Corner::ALL.iter().map(|c| at(c.vertex(garment))).collect(),
        lowest: [low[0] - g.x, low[1] - g.y, low[2] - g.z],
        hold_z: g.z,
        settled,
        lowest_segment: (0..segments.segments.len())
            .min_by(|&a, &b| d2(segments.segments[a].centre).total_cmp(&d2(segments.segments[b].centre)))
            .unwrap_or(0),
        lowest_corner: *Corner::ALL
            .iter()
            .min_by(|a, b| d2(a.flat(size)).total_cmp(&d2(b.flat(size))))
            .unwrap_or(&Corner::BottomLeft),
    }
}
