//! Trained GarNet and KCNet as the [`Perceiver`] of a simulated run: GarNet sees the shape camera
//! at 10 Hz while the garment is lifted and hangs, and the GSM early-stop rule decides; KCNet
//! classifies the configuration camera's image of the settled garment. Both run on tract (pure
//! Rust, [`drape_perception::onnx`]), so every build perceives, with or without libtorch.
//!
//! On the robot ([`ModelPerceiver::recognise_live`], `drape run --backend ros --perception
//! models`) the same networks read the robot's camera topics: each shape-camera frame as it
//! arrives, segmented around the gripper that holds the garment, less the robot itself
//! ([`hanging_mask`], [`HangingRegion`]).
//!
//! `--models DIR` holds `DIR/garnet/` and `DIR/kcnet/`, each a model folder as
//! `drape perception train --out` writes (a card and its weights).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use drape_core::Arm;

use drape_perception::card::ModelError;
use drape_perception::gsm::{ContinuousPerception, Decision};
use drape_perception::onnx::{InferError, OnnxGarNet, OnnxKcNet};
use drape_perception::preprocess::{DepthEncoding, DepthFrame, Mask};
use drape_robot::{Camera, CameraRole, CollisionModel, PlacedRobot, Robot, Workcell};
use drape_sim::camera::{DepthImage, Noise, RenderScene, render};

use crate::backend::{self, BackendError, RobotBackend};
use crate::binding::Gates;
use crate::finetune::FineTuneOptions;
use crate::perception::{ConfigurationEvidence, ShapeEvidence, Source};
use crate::run::Perceiver;
use crate::sim::SimScene;

/// Why the networks could not recognise the garment; whenever one is returned, nothing has moved.
#[derive(Debug, thiserror::Error)]
pub enum PerceptionError {
    /// A model folder could not be loaded.
    #[error("cannot load {network} from {}: {source}", dir.display())]
    Load {
        /// `GarNet` or `KCNet`.
        network: &'static str,
        /// The model folder.
        dir: PathBuf,
        /// Why.
        source: ModelError,
    },
    /// The GarNet card has no GSM regions to decide with.
    #[error("the GarNet card in {} has no GSM regions; train it with `drape perception train`", .0.display())]
    NoGsmRegions(PathBuf),
    /// GarNet or the GSM rule refused a frame.
    #[error("GarNet failed on a frame: {0}")]
    GarNet(InferError),
    /// KCNet refused the configuration frame.
    #[error("KCNet failed: {0}")]
    KcNet(InferError),
    /// The workcell lacks a camera perception needs.
    #[error("the workcell has no {0:?} camera")]
    NoCamera(CameraRole),
    /// A camera gave no usable frame.
    #[error("{} camera: {source}", camera_name(*.camera))]
    Camera {
        /// Which.
        camera: CameraRole,
        /// Why.
        source: BackendError,
    },
    /// A frame whose size and depth values disagree.
    #[error("the {camera:?} camera sent a {width}x{height} image with {values} depth values")]
    BadFrame {
        /// Which.
        camera: CameraRole,
        /// Its width, pixels.
        width: u32,
        /// Its height, pixels.
        height: u32,
        /// How many depth values it held.
        values: usize,
    },
    /// The robot's state could not be read.
    #[error("cannot read the robot's state: {0}")]
    State(BackendError),
    /// No gripper holds the garment.
    #[error("no gripper reports holding the garment: lift it first")]
    NotHeld,
    /// Both grippers hold it.
    #[error("both grippers report holding: perception needs the garment hanging from one")]
    HeldByBoth,
}

fn camera_name(camera: CameraRole) -> &'static str {
    match camera {
        CameraRole::Shape => "shape",
        CameraRole::Configuration => "configuration",
    }
}

/// GarNet + KCNet on the CPU.
pub struct ModelPerceiver {
    garnet: OnnxGarNet,
    kcnet: OnnxKcNet,
    rule: ContinuousPerception,
    labels: Vec<String>,
    rng: rand_chacha::ChaCha8Rng,
    error: Option<PerceptionError>,
}

/// A camera's millimetre depth as the networks' preprocessing reads it.
fn millimetres(width: u32, height: u32, depth_mm: &[u16]) -> DepthFrame {
    DepthFrame {
        width,
        height,
        encoding: DepthEncoding::Millimetres16,
        data: depth_mm.iter().map(|&d| d as f32).collect(),
    }
}

fn frame_of(image: &DepthImage) -> (DepthFrame, Mask) {
    let frame = millimetres(image.width, image.height, &image.depth_mm);
    let mask = Mask { width: image.width, height: image.height, data: image.mask.iter().map(|&m| m > 0).collect() };
    (frame, mask)
}

impl ModelPerceiver {
    /// Loads `dir/garnet` and `dir/kcnet`; `seed` drives the camera noise.
    pub fn load(dir: &Path, seed: u64) -> Result<ModelPerceiver, PerceptionError> {
        let load = |network, sub: PathBuf| move |source| PerceptionError::Load { network, dir: sub, source };
        let (garnet_dir, kcnet_dir) = (dir.join("garnet"), dir.join("kcnet"));
        let garnet = OnnxGarNet::load(&garnet_dir).map_err(load("GarNet", garnet_dir.clone()))?;
        let kcnet = OnnxKcNet::load(&kcnet_dir).map_err(load("KCNet", kcnet_dir.clone()))?;
        let regions = garnet.card().gsm.clone().ok_or_else(|| PerceptionError::NoGsmRegions(dir.to_path_buf()))?;
        let labels = regions.labels().into_iter().map(String::from).collect();
        Ok(ModelPerceiver {
            garnet,
            kcnet,
            rule: ContinuousPerception::new(Arc::new(regions)),
            labels,
            rng: drape_sim::seeded_rng(seed ^ 0x6A7E),
            error: None,
        })
    }

    /// Feeds one shape-camera frame to GarNet and the GSM early-stop rule; `true` once the rule
    /// decided (or GarNet failed: [`Perceiver::shape`] then says why).
    pub fn shape_frame(&mut self, frame: &DepthFrame, mask: Option<&Mask>) -> bool {
        match self.garnet.embed_frame(frame, mask).and_then(|p| self.rule.feed_point(p).map_err(InferError::from)) {
            Ok(d) => matches!(d, Decision::Decided { .. }),
            Err(e) => {
                self.error = Some(PerceptionError::GarNet(e));
                true
            }
        }
    }

    /// The shape the frames fed so far decide.
    pub fn decided_shape(&mut self) -> Result<ShapeEvidence, PerceptionError> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        Ok(ShapeEvidence::from_decision(&self.rule.finish(), &self.labels))
    }

    /// KCNet on one configuration-camera frame of the garment hanging as `shape`.
    pub fn configuration_of(
        &self,
        frame: &DepthFrame,
        mask: Option<&Mask>,
        shape: drape_core::Shape,
        gates: &Gates,
    ) -> Result<ConfigurationEvidence, PerceptionError> {
        let p =
            self.kcnet.classify_frame(frame, mask, shape, gates.restrict_to_shape).map_err(PerceptionError::KcNet)?;
        Ok(ConfigurationEvidence::from_log_probs(&p.log_probs, gates.restrict_to_shape.then_some(shape)))
    }

    /// Recognises the garment the robot holds from its cameras: shape-camera frames, each as it
    /// arrives, into GarNet and the GSM rule until it decides (at most `max_frames`), then KCNet
    /// on one fresh configuration-camera frame. Each frame is segmented around the gripper that
    /// reports holding the garment ([`hanging_mask`]). Reading frames and the robot's state sends
    /// nothing. A camera that stops publishing, a robot state that cannot be read, or no gripper
    /// holding is an error: nothing has moved.
    pub fn recognise_live(
        &mut self,
        backend: &mut dyn RobotBackend,
        robot: &Robot,
        workcell: &Workcell,
        gates: &Gates,
        max_frames: usize,
    ) -> Result<LiveRecognition, PerceptionError> {
        let state = backend.state().map_err(PerceptionError::State)?;
        let holding: Vec<Arm> = Arm::BOTH.into_iter().filter(|&a| state.grippers.get(a).gripping).collect();
        let arm = match holding.as_slice() {
            [arm] => *arm,
            [] => return Err(PerceptionError::NotHeld),
            _ => return Err(PerceptionError::HeldByBoth),
        };
        let holder = robot.arm(arm).fk(state.joints.get(arm)).translation.vector;
        let holder = [holder.x, holder.y, holder.z];
        let table_top = workcell.table.top_z();
        // The robot does not move while it is perceived: its own body is placed once.
        let placed = CollisionModel::with_workcell(robot, workcell).robot_at(&state.joints.left, &state.joints.right);
        let region = HangingRegion { holder, table_top, robot: Some(&placed) };
        let camera = |role: CameraRole| workcell.camera(role).ok_or(PerceptionError::NoCamera(role));
        let frame = |backend: &mut dyn RobotBackend, camera: CameraRole| {
            backend.depth_frame(camera).map_err(|source| PerceptionError::Camera { camera, source })
        };
        let mut latency_ms = Vec::new();
        for _ in 0..max_frames.max(1) {
            let live = frame(backend, CameraRole::Shape)?;
            // The frame is here: from now on to its vote is drape's latency.
            let arrived = Instant::now();
            let (frame, mask) = live_frame(&live, camera(CameraRole::Shape)?, &region)?;
            let decided = self.shape_frame(&frame, Some(&mask));
            latency_ms.push(arrived.elapsed().as_secs_f64() * 1000.0);
            if decided {
                break;
            }
        }
        let shape = self.decided_shape()?;
        let configuration = match shape.shape {
            Some(s) => {
                let live = frame(backend, CameraRole::Configuration)?;
                let (frame, mask) = live_frame(&live, camera(CameraRole::Configuration)?, &region)?;
                self.configuration_of(&frame, Some(&mask), s, gates)?
            }
            None => ConfigurationEvidence { source: Source::Models, probabilities: vec![0.0; 50], restricted_to: None },
        };
        Ok(LiveRecognition { arm, shape, configuration, latency_ms })
    }

    fn image(
        &mut self,
        world: &drape_sim::World,
        workcell: &Workcell,
        role: CameraRole,
    ) -> Result<DepthImage, PerceptionError> {
        let camera = workcell.camera(role).ok_or(PerceptionError::NoCamera(role))?;
        Ok(render(&RenderScene::of_world(world), camera, &Noise::XTION, &mut self.rng))
    }
}

/// What [`ModelPerceiver::recognise_live`] recognised.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveRecognition {
    /// The gripper that holds the garment.
    pub arm: Arm,
    /// GarNet and the GSM rule.
    pub shape: ShapeEvidence,
    /// KCNet.
    pub configuration: ConfigurationEvidence,
    /// Per shape-camera frame, milliseconds from its arrival to its GSM vote (segmentation,
    /// preprocessing, GarNet, the rule).
    pub latency_ms: Vec<f64>,
}

impl LiveRecognition {
    /// One line for the trace and the operator: frames, latency, what was recognised.
    pub fn summary(&self) -> String {
        let mut l = self.latency_ms.clone();
        l.sort_by(f64::total_cmp);
        let median = l.get(l.len() / 2).copied().unwrap_or(f64::NAN);
        let max = l.last().copied().unwrap_or(f64::NAN);
        format!(
            "perceived from the camera topics: {} shape-camera frames (the {} gripper holding), frame to GSM vote {median:.1} ms median, {max:.1} ms max; shape {}",
            self.latency_ms.len(),
            self.arm,
            self.shape
                .shape
                .map_or("unknown".to_string(), |s| format!("{s} ({:.0}% of the votes)", 100.0 * self.shape.vote_share)),
        )
    }
}

/// Where a garment hanging from a gripper can be seen: around the gripper at `holder` (up to 50 cm
/// to either side along x, 60 cm along y, from 3 cm below the fingers down to 1 cm above the
/// table top), less the robot's own body where it is known (the other arm waiting in view).
#[derive(Clone, Copy)]
pub struct HangingRegion<'a> {
    /// The holding gripper's point, metres, `base`.
    pub holder: [f64; 3],
    /// The table top's height, metres.
    pub table_top: f64,
    /// The robot placed at its joints.
    pub robot: Option<&'a PlacedRobot>,
}

impl HangingRegion<'_> {
    /// Whether `p` (metres, `base`) can be the hanging garment.
    pub fn contains(&self, p: &[f64; 3]) -> bool {
        let h = self.holder;
        (p[0] - h[0]).abs() <= 0.5
            && (p[1] - h[1]).abs() <= 0.6
            && p[2] <= h[2] - 0.03
            && p[2] >= self.table_top + 0.01
            && !self.robot.is_some_and(|r| r.contains(p, FineTuneOptions::default().robot_margin))
    }
}

/// The garment's pixels in a live depth frame, segmented as the fine-tune segments its cloud:
/// the pixels whose point lies in `region`. The arm above the fingers and the table below are
/// left out.
pub fn hanging_mask(frame: &backend::CameraFrame, camera: &Camera, region: &HangingRegion<'_>) -> Mask {
    let (w, h) = (frame.width as usize, frame.height as usize);
    let mut data = vec![false; w * h];
    if frame.depth_mm.len() == w * h {
        for v in 0..h {
            for u in 0..w {
                let d = frame.depth_mm[u + v * w];
                if d == 0 {
                    continue;
                }
                let p = camera.unproject(u as f64, v as f64, d as f64 / 1000.0);
                data[u + v * w] = region.contains(&[p.x, p.y, p.z]);
            }
        }
    }
    Mask { width: frame.width, height: frame.height, data }
}

/// A live frame as the networks read it, with its [`hanging_mask`].
fn live_frame(
    live: &backend::CameraFrame,
    camera: &Camera,
    region: &HangingRegion<'_>,
) -> Result<(DepthFrame, Mask), PerceptionError> {
    if live.depth_mm.len() != (live.width as usize) * (live.height as usize) || live.width == 0 {
        return Err(PerceptionError::BadFrame {
            camera: live.camera,
            width: live.width,
            height: live.height,
            values: live.depth_mm.len(),
        });
    }
    let frame = millimetres(live.width, live.height, &live.depth_mm);
    Ok((frame, hanging_mask(live, camera, region)))
}

impl Perceiver for ModelPerceiver {
    fn source(&self) -> Source {
        Source::Models
    }

    fn watches_lift(&self) -> bool {
        true
    }

    fn lift_frame(&mut self, world: &drape_sim::World, workcell: &Workcell) -> bool {
        match self.image(world, workcell, CameraRole::Shape) {
            Ok(image) => {
                let (frame, mask) = frame_of(&image);
                self.shape_frame(&frame, Some(&mask))
            }
            Err(e) => {
                self.error = Some(e);
                true
            }
        }
    }

    fn shape(&mut self, _: &SimScene) -> Result<ShapeEvidence, PerceptionError> {
        self.decided_shape()
    }

    fn configuration(
        &mut self,
        _: &SimScene,
        world: &drape_sim::World,
        workcell: &Workcell,
        shape: &ShapeEvidence,
        gates: &Gates,
    ) -> Result<ConfigurationEvidence, PerceptionError> {
        // Without a shape there is nothing to condition KCNet on; the binding refuses anyway.
        let Some(s) = shape.shape else {
            return Ok(ConfigurationEvidence {
                source: Source::Models,
                probabilities: vec![0.0; 50],
                restricted_to: None,
            });
        };
        let image = self.image(world, workcell, CameraRole::Configuration)?;
        let (frame, mask) = frame_of(&image);
        self.configuration_of(&frame, Some(&mask), s, gates)
    }
}
