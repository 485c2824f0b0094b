//! Synthetic datasets in `drape_perception::dataset` format.
//!
//! * **KCNet** ([`kcnet`]): still depth images of garments hanging in their known configurations,
//!   per shape, instance and configuration (100 per configuration by default, as in the thesis).
//!   Each (instance, configuration, settle) drops the garment afresh, grasps it in the segment
//!   (jittered) and lets it settle once; several images are derived from one settled garment by a
//!   simulated sway (the gripper moves a few centimetres and the garment swings), a small rigid
//!   gripper rotation (yaw about the vertical, a slight tilt) and fresh sensor noise.
//! * **GarNet** ([`garnet`]): 60-frame videos at 10 Hz from the wide camera of a garment grasped on
//!   the table, lifted 0.9 m over 3 s, held for 2 s and let go, 10 per garment instance, with the
//!   instance's weight class.
//!
//! Jobs run in parallel with rayon; every job draws from its own seeded stream, so the output is
//! the same for a seed whatever the thread count. Files are written with `write_atomic`, images
//! as `<dir>/<name>.png` (16-bit depth, mm) with `<name>_mask.png` beside them.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use drape_core::{Arm, Configuration, Shape};
use drape_perception::dataset::{Manifest, Record};
use drape_robot::{CameraRole, Workcell};
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::SimError;
use crate::camera::{self, DepthImage, Label, Noise, RenderScene};
use crate::garment::GarmentSpec;
use crate::physics::{World, hold_orientation};
use crate::scene::{SceneOptions, drop_crumpled, ease, hang, job_rng};
use crate::segments::Segments;

/// Options of [`kcnet`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KcnetOptions {
    /// Shapes to render.
    pub shapes: Vec<Shape>,
    /// Instances (1..=4).
    pub instances: Vec<u8>,
    /// Configurations.
    pub configurations: Vec<Configuration>,
    /// Images per (shape, instance, configuration).
    pub images_per_configuration: u32,
    /// Independent settles per (shape, instance, configuration); the images are shared out.
    pub settles_per_configuration: u32,
    /// Seed of the whole dataset.
    pub seed: u64,
    /// Sensor noise.
    pub noise: Noise,
    /// Whether to zero everything but the garment in the depth images (as the thesis's images).
    pub segmented: bool,
    /// Seconds of simulated sway between two images of one settle (0: rigid variations only).
    pub sway: f64,
    /// Largest gripper yaw between images, degrees.
    pub max_yaw_deg: f64,
    /// Standard deviation of the gripper tilt, degrees.
    pub tilt_deg: f64,
    /// Scene options.
    pub scene: SceneOptions,
    /// Worker threads (0 = all cores).
    pub threads: usize,
    /// Whether to draw a progress bar on stderr.
    pub progress: bool,
}

impl Default for KcnetOptions {
    fn default() -> Self {
        KcnetOptions {
            shapes: Shape::ALL.to_vec(),
            instances: vec![1, 2, 3, 4],
            configurations: Configuration::all().collect(),
            images_per_configuration: 100,
            settles_per_configuration: 10,
            seed: 1,
            noise: Noise::XTION,
            segmented: false,
            sway: 0.3,
            max_yaw_deg: 15.0,
            tilt_deg: 2.0,
            scene: SceneOptions::default(),
            threads: 0,
            progress: false,
        }
    }
}

/// Options of [`garnet`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GarnetOptions {
    /// Shapes.
    pub shapes: Vec<Shape>,
    /// Instances (1..=4).
    pub instances: Vec<u8>,
    /// Videos per instance.
    pub videos_per_instance: u32,
    /// Frames per video (at 10 Hz).
    pub frames: u32,
    /// Seed of the whole dataset.
    pub seed: u64,
    /// Sensor noise.
    pub noise: Noise,
    /// Height of the lift above the table top, metres.
    pub lift_height: f64,
    /// Scene options.
    pub scene: SceneOptions,
    /// Worker threads (0 = all cores).
    pub threads: usize,
    /// Whether to draw a progress bar on stderr.
    pub progress: bool,
}

impl Default for GarnetOptions {
    fn default() -> Self {
        GarnetOptions {
            shapes: Shape::ALL.to_vec(),
            instances: vec![1, 2, 3, 4],
            videos_per_instance: 10,
            frames: 60,
            seed: 1,
            noise: Noise::XTION,
            lift_height: 0.9,
            scene: SceneOptions::default(),
            threads: 0,
            progress: false,
        }
    }
}

/// What a dataset run produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetSummary {
    /// The dataset folder.
    pub out: PathBuf,
    /// Images written.
    pub images: usize,
    /// Garment simulations run (settles or videos).
    pub simulations: usize,
    /// How many of the KCNet settles did not come to rest in time (their images are still used).
    pub unsettled: usize,
}

fn write(out: &Path, rel: &Path, bytes: &[u8]) -> Result<(), SimError> {
    let path = out.join(rel);
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|source| SimError::Io { path: dir.to_path_buf(), source })?;
    }
    drape_core::write_atomic(&path, bytes).map_err(|source| SimError::Io { path, source })
}

fn save_image(out: &Path, stem: &str, img: &DepthImage) -> Result<(PathBuf, PathBuf), SimError> {
    let image = PathBuf::from(format!("{stem}.png"));
    let mask = PathBuf::from(format!("{stem}_mask.png"));
    write(out, &image, &img.depth_png()?)?;
    write(out, &mask, &img.mask_png()?)?;
    Ok((image, mask))
}

fn progress_bar(show: bool, len: u64, what: &str) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len);
    if let Ok(style) =
        ProgressStyle::with_template(&format!("{what} {{bar:40}} {{pos}}/{{len}} {{elapsed}} (eta {{eta}})"))
    {
        bar.set_style(style);
    }
    bar
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> Result<T, SimError> {
    if threads == 0 {
        return Ok(f());
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| SimError::param("threads", e.to_string()))?;
    Ok(pool.install(f))
}

/// The scene of `world` with the garment and the grippers moved rigidly by `iso` (the table stays).
pub fn transformed_scene(world: &World, iso: &Isometry3<f64>) -> RenderScene {
    let mut scene = RenderScene::new();
    let pts: Vec<[f64; 3]> =
        world.positions().iter().map(|p| iso.transform_point(&Point3::new(p.x, p.y, p.z)).coords.into()).collect();
    scene.add_mesh(&pts, world.triangles(), Label::Garment);
    if let Some(t) = world.table() {
        scene.add_table(t);
    }
    for arm in Arm::BOTH {
        if world.is_closed(arm) {
            scene.add_gripper(&(iso * world.gripper_pose(arm)));
        }
    }
    scene
}

fn check_common(shapes: &[Shape], instances: &[u8], threads: usize) -> Result<(), SimError> {
    if shapes.is_empty() {
        return Err(SimError::param("shapes", "choose at least one shape"));
    }
    if let Some(i) = instances.iter().find(|i| !(1..=4).contains(*i)) {
        return Err(SimError::param("instances", format!("instance {i} is not in 1..=4")));
    }
    if instances.is_empty() {
        return Err(SimError::param("instances", "choose at least one instance"));
    }
    if threads > 1024 {
        return Err(SimError::param("threads", format!("{threads} is too many")));
    }
    Ok(())
}

/// Generates a KCNet dataset into `out` (created if missing) and writes its manifest.
pub fn kcnet(out: &Path, workcell: &Workcell, opts: &KcnetOptions) -> Result<DatasetSummary, SimError> {
    check_common(&opts.shapes, &opts.instances, opts.threads)?;
    opts.scene.validate()?;
    if opts.configurations.is_empty() || opts.images_per_configuration == 0 || opts.settles_per_configuration == 0 {
        return Err(SimError::param("counts", "configurations, images and settles must be at least 1"));
    }
    if opts.settles_per_configuration > opts.images_per_configuration {
        return Err(SimError::param(
            "settles_per_configuration",
            format!("{} settles cannot share {} images", opts.settles_per_configuration, opts.images_per_configuration),
        ));
    }
    for (v, name) in [(opts.sway, "sway"), (opts.max_yaw_deg, "max_yaw_deg"), (opts.tilt_deg, "tilt_deg")] {
        if !(v.is_finite() && (0.0..=90.0).contains(&v)) {
            return Err(SimError::param(name, format!("{v} must be between 0 and 90")));
        }
    }
    let camera = workcell
        .camera(CameraRole::Configuration)
        .ok_or_else(|| SimError::param("workcell", "the workcell has no configuration camera"))?
        .clone();
    std::fs::create_dir_all(out).map_err(|source| SimError::Io { path: out.to_path_buf(), source })?;
    let mut jobs = Vec::new();
    for &shape in &opts.shapes {
        for &instance in &opts.instances {
            let spec = GarmentSpec::get(shape, instance)?;
            for &c in &opts.configurations {
                let (n, s) = (opts.images_per_configuration, opts.settles_per_configuration);
                for k in 0..s {
                    let images = n / s + u32::from(k < n % s);
                    let first = k * (n / s) + k.min(n % s);
                    jobs.push((spec.clone(), c, k, first, images));
                }
            }
        }
    }
    let bar = progress_bar(opts.progress, jobs.len() as u64, "kcnet");
    let results = in_pool(opts.threads, || {
        jobs.par_iter()
            .map(|(spec, c, k, first, images)| {
                let r = kcnet_job(out, workcell, &camera, opts, spec, *c, *k, *first, *images);
                bar.inc(1);
                r
            })
            .collect::<Result<Vec<_>, SimError>>()
    })??;
    bar.finish_and_clear();
    let unsettled = results.iter().filter(|r| !r.1).count();
    let records: Vec<Record> = results.into_iter().flat_map(|r| r.0).collect();
    let images = records.len();
    Manifest { records }.save(out)?;
    Ok(DatasetSummary { out: out.to_path_buf(), images, simulations: jobs.len(), unsettled })
}

#[allow(clippy::too_many_arguments)]
fn kcnet_job(
    out: &Path,
    workcell: &Workcell,
    camera: &drape_robot::Camera,
    opts: &KcnetOptions,
    spec: &GarmentSpec,
    configuration: Configuration,
    settle: u32,
    first: u32,
    images: u32,
) -> Result<(Vec<Record>, bool), SimError> {
    let key = [spec.shape.index() as u64, spec.instance as u64, configuration.get() as u64, settle as u64];
    let seed = job_rng(opts.seed, &key).random::<u64>();
    let (mut world, report) = hang(spec, configuration, seed, workcell, &opts.scene)?;
    let weight = world.garment().weight_class();
    let mut rng = job_rng(opts.seed ^ 0x5eed, &key);
    let hold = world.gripper_pose(Arm::Right);
    let mut records = Vec::new();
    for j in 0..images {
        if j > 0 && opts.sway > 0.0 {
            let r = rng.random_range(0.0..0.03);
            let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let to = hold.translation.vector + Vector3::new(r * a.cos(), r * a.sin(), 0.0);
            let from = world.gripper_pose(Arm::Right).translation.vector;
            world.advance_with(opts.sway, |w, s| {
                let p = from + (to - from) * ease(s);
                w.set_gripper_pose(Arm::Right, Isometry3::from_parts(Translation3::from(p), hold.rotation))
            })?;
        }
        let g = world.gripper_pose(Arm::Right).translation.vector;
        let yaw = rng.random_range(-1.0..=1.0) * opts.max_yaw_deg.to_radians();
        let axis: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let tilt = crate::camera::standard_normal(&mut rng) * opts.tilt_deg.to_radians();
        let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
            * UnitQuaternion::from_axis_angle(
                &nalgebra::Unit::new_normalize(Vector3::new(axis.cos(), axis.sin(), 0.0)),
                tilt,
            );
        // Rotate about the gripper point.
        let iso = Translation3::from(g) * rot * Translation3::from(-g);
        let mut img = camera::render(&transformed_scene(&world, &iso), camera, &opts.noise, &mut rng);
        if opts.segmented {
            img = img.segmented();
        }
        let stem = format!("kcnet/{}/{}/{:02}/{:03}", spec.shape, spec.instance, configuration.get(), first + j);
        let (image, mask) = save_image(out, &stem, &img)?;
        records.push(Record {
            image,
            mask: Some(mask),
            shape: spec.shape,
            instance: spec.instance,
            video: None,
            frame: None,
            configuration: Some(configuration),
            weight: Some(weight),
        });
    }
    Ok((records, report.settled))
}

/// Generates a GarNet dataset into `out` (created if missing) and writes its manifest.
pub fn garnet(out: &Path, workcell: &Workcell, opts: &GarnetOptions) -> Result<DatasetSummary, SimError> {
    check_common(&opts.shapes, &opts.instances, opts.threads)?;
    opts.scene.validate()?;
    if opts.videos_per_instance == 0 || !(1..=600).contains(&opts.frames) {
        return Err(SimError::param("counts", "at least one video, 1 to 600 frames"));
    }
    if !(opts.lift_height.is_finite() && (0.1..=1.5).contains(&opts.lift_height)) {
        return Err(SimError::param("lift_height", format!("{} m must be between 0.1 and 1.5", opts.lift_height)));
    }
    let camera = workcell
        .camera(CameraRole::Shape)
        .ok_or_else(|| SimError::param("workcell", "the workcell has no shape camera"))?
        .clone();
    std::fs::create_dir_all(out).map_err(|source| SimError::Io { path: out.to_path_buf(), source })?;
    let mut jobs = Vec::new();
    for &shape in &opts.shapes {
        for &instance in &opts.instances {
            let spec = GarmentSpec::get(shape, instance)?;
            for v in 0..opts.videos_per_instance {
                jobs.push((spec.clone(), v));
            }
        }
    }
    let bar = progress_bar(opts.progress, jobs.len() as u64, "garnet");
    let results = in_pool(opts.threads, || {
        jobs.par_iter()
            .map(|(spec, v)| {
                let r = garnet_job(out, workcell, &camera, opts, spec, *v);
                bar.inc(1);
                r
            })
            .collect::<Result<Vec<_>, SimError>>()
    })??;
    bar.finish_and_clear();
    let records: Vec<Record> = results.into_iter().flatten().collect();
    let images = records.len();
    Manifest { records }.save(out)?;
    Ok(DatasetSummary { out: out.to_path_buf(), images, simulations: jobs.len(), unsettled: 0 })
}

fn garnet_job(
    out: &Path,
    workcell: &Workcell,
    camera: &drape_robot::Camera,
    opts: &GarnetOptions,
    spec: &GarmentSpec,
    video: u32,
) -> Result<Vec<Record>, SimError> {
    let mut rng = job_rng(opts.seed, &[spec.shape.index() as u64, spec.instance as u64, 1000 + video as u64]);
    let garment = Arc::new(spec.build()?);
    let weight = garment.weight_class();
    let segments = Segments::of(&garment);
    let configuration = Configuration::new(rng.random_range(1..=10)).expect("1..=10");
    let vertex = segments.grasp_vertex(&garment, configuration, opts.scene.jitter, &mut rng)?;
    let mut world = drop_crumpled(garment, workcell, &opts.scene, &mut rng)?;
    world.set_settings(opts.scene.settings)?;
    let p = world.positions()[vertex as usize];
    let start = Vector3::new(p.x, p.y, p.z);
    let top = Vector3::new(opts.scene.hold[0], opts.scene.hold[1], workcell.table.top_z() + opts.lift_height);
    world.set_gripper_pose(Arm::Right, Isometry3::from_parts(Translation3::from(start), hold_orientation()))?;
    world.close_gripper_on(Arm::Right, vertex)?;
    // The thesis's 6 s: lift for half the video, hold for a third, let go for the rest.
    let frame_dt = 0.1;
    let total = opts.frames as f64 * frame_dt;
    let (lift_end, release) = (total * 0.5, total * 5.0 / 6.0);
    let mut records = Vec::new();
    let mut released = false;
    for f in 0..opts.frames {
        let t0 = f as f64 * frame_dt;
        let img = camera::render(&RenderScene::of_world(&world), camera, &opts.noise, &mut rng);
        let stem = format!("garnet/{}/{}/{:02}/{:02}", spec.shape, spec.instance, video, f);
        let (image, mask) = save_image(out, &stem, &img)?;
        records.push(Record {
            image,
            mask: Some(mask),
            shape: spec.shape,
            instance: spec.instance,
            video: Some(video),
            frame: Some(f),
            configuration: None,
            weight: Some(weight),
        });
        if !released && t0 >= release {
            world.open_gripper(Arm::Right)?;
            released = true;
        }
        world.advance_with(frame_dt, |w, s| {
            let t = t0 + s * frame_dt;
            let p = start + (top - start) * ease(t / lift_end);
            w.set_gripper_pose(Arm::Right, Isometry3::from_parts(Translation3::from(p), hold_orientation()))
        })?;
    }
    Ok(records)
}
