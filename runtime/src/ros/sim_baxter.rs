//! The simulated Baxter over ROS: the cloth simulator behind Baxter's topics, so that
//! `drape run --backend ros` can be run end to end without the robot (`drape sim serve`).
//!
//! The world is prepared as `drape run --backend sim` prepares it ([`prepare_at_start`]): the
//! garment dropped crumpled, grasped in its configuration's segment, lifted, and carried to the
//! plan's start by the holding gripper. Then a control loop at [`SimBaxterConfig::rate`] (100 Hz,
//! Baxter's `joint_states` rate), in real time:
//!
//! * each arm moves toward its latest position-mode `JointCommand` at Baxter's joint speed limits
//!   times the speed ratio (`set_speed_ratio`), as the fake does, and holds once commands stop for
//!   Baxter's command timeout;
//! * the grippers are placed by forward kinematics at every simulator substep (480 Hz), and the
//!   cloth is stepped for the tick's simulated time (the substeps are the simulator's, the arms'
//!   motion is integrated over each);
//! * a closing gripper catches the cloth within its finger radius, as the sim backend's
//!   `close_gripper` does; its `EndEffectorState` then says `gripping`, or `missed` when it caught
//!   nothing; the fingers take the simulator's close time;
//! * `/robot/joint_states`, both grippers' states and `/robot/state` (enabled) are published every
//!   tick; the two Xtions' depth images (`16UC1`, millimetres, rendered with the sim backend's
//!   renderer and noise) and their `camera_info` at [`SimBaxterConfig::depth_rate`] (10 Hz), on the
//!   topics [`RosConfig`]'s defaults subscribe to, rendered on a thread of their own.
//!
//! The cloth waits for the first command ([`SimBaxterConfig::wait_for_command`]): the plan then
//! starts on the garment as `drape run --backend sim` starts it, however long the client took to
//! connect. When the node stops (an `exit` switch, the master gone, a ROS shutdown) the garment
//! settles for [`SimBaxterConfig::end_settle`] seconds, as after a simulated run, and
//! [`SimSummary`] says what happened: coverage before and after, dropped or not, what each grasp
//! caught, and how the loop kept time.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::Receiver;
use std::sync::{Arc, Mutex};

use drape_compiler::plan::{GripperCommand, PerArm, StartState};
use drape_core::Arm;
use drape_robot::{Camera, Robot, Workcell};
use drape_sim::camera::{Noise, RenderScene, render_seeded};
use drape_sim::physics::Placement;
use drape_sim::scene::SceneOptions;
use serde::{Deserialize, Serialize};

use super::RosConfig;
use super::msg::sensor_msgs::{CameraInfo, RegionOfInterest};
use super::node::{
    self, Body, DepthJob, DepthOut, GripperSim, LoopStats, Model, Motion, NodeConfig, NodeError, Received, Switch,
};
use crate::backend::BackendError;
use crate::run::RunError;
use crate::sim::{GraspTruth, SimBackend, SimScene, prepare};

/// How the simulated Baxter behaves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimBaxterConfig {
    /// Its node name.
    pub node_name: String,
    /// Put before every topic (e.g. `/sim1`), to run several on one master.
    pub topic_prefix: String,
    /// Control loop ticks (and state messages) per second.
    pub rate: f64,
    /// Depth images per second (each camera).
    pub depth_rate: f64,
    /// Baxter's position-mode speed ratio until one arrives on `set_speed_ratio` (Baxter's
    /// default is 0.3).
    pub speed_ratio: f64,
    /// Like Baxter's joint command timeout: an arm without commands for this long holds.
    pub command_timeout: f64,
    /// Stop when the master has not answered for this long, seconds.
    pub master_timeout: f64,
    /// Hold the cloth still until the first command arrives (see the module docs).
    pub wait_for_command: bool,
    /// Seconds the garment settles when the node stops, before coverage is measured (as
    /// `drape run --backend sim` settles after the plan).
    pub end_settle: f64,
}

impl Default for SimBaxterConfig {
    fn default() -> SimBaxterConfig {
        SimBaxterConfig {
            node_name: "sim_baxter".into(),
            topic_prefix: String::new(),
            rate: 100.0,
            depth_rate: 10.0,
            speed_ratio: 0.3,
            command_timeout: 0.2,
            master_timeout: 3.0,
            wait_for_command: true,
            end_settle: crate::run::RunOptions::default().end_settle,
        }
    }
}

/// The scene at the plan's start: what the node serves.
pub struct SimStart {
    /// The scene.
    pub scene: SimScene,
    /// The simulated robot, holding the garment at the plan's start.
    pub backend: SimBackend,
    /// The plan's start (joints, holding arm).
    pub start: StartState,
    /// Coverage of the crumpled garment before it was picked up, 0..=1.
    pub coverage_before: f64,
    /// Vertices the lift's grasp caught.
    pub caught: usize,
    /// Whether the hanging garment settled before it was carried to the start.
    pub settled: bool,
}

/// Brings `scene` to a plan's start exactly as `drape run --backend sim` does with the oracle
/// ([`crate::run::run_sim`]): [`prepare`] with `scene_options`, then [`SimBackend::new`] with the
/// plan's start state and `start_settle` seconds of settling (`RunOptions`' fields of the same
/// names). The same scene and seed give the same garment at the same start.
pub fn prepare_at_start(
    scene: &SimScene,
    start: &StartState,
    robot: &Robot,
    workcell: &Workcell,
    scene_options: &SceneOptions,
    start_settle: f64,
) -> Result<SimStart, RunError> {
    let prepared = prepare(scene, workcell, scene_options)?;
    let backend = SimBackend::new(prepared.world, robot.clone(), workcell.clone(), start, scene.seed, start_settle)
        .map_err(|e| RunError::Options(format!("cannot bring the simulated robot to the plan's start: {e}")))?;
    Ok(SimStart {
        scene: scene.clone(),
        backend,
        start: start.clone(),
        coverage_before: prepared.coverage_before.ratio,
        caught: prepared.caught,
        settled: prepared.settled,
    })
}

/// Commands the node obeyed or refused.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Commands {
    /// Joint commands obeyed.
    pub joint: u64,
    /// Gripper commands obeyed.
    pub gripper: u64,
    /// Speed ratios obeyed.
    pub speed_ratio: u64,
    /// Commands of any kind refused (wrong mode, names, id, a disabled robot).
    pub refused: u64,
}

/// What the node prints when it stops.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimSummary {
    /// The scene, in words.
    pub scene: String,
    /// Shape.
    pub shape: String,
    /// Configuration.
    pub configuration: u8,
    /// Garment (`#1`.., `random:SEED`).
    pub garment: String,
    /// Seed.
    pub seed: u64,
    /// Coverage of the crumpled garment before it was picked up (Eq. 7.1), 0..=1.
    pub coverage_before: f64,
    /// Coverage after the node stopped and the garment settled (Eq. 7.2), 0..=1.
    pub coverage_after: Option<f64>,
    /// The garment was dropped: no gripper held it while a substantial part of it was off the table.
    pub dropped: bool,
    /// When it was first found dropped and how much of it was off the table then.
    pub dropped_at: Option<Placement>,
    /// What each grasp caught (simulator ground truth), in order.
    pub grasps: Vec<GraspTruth>,
    /// What the garment's holder holds now, vertices per gripper (left, right).
    pub held: [usize; 2],
    /// Seconds the cloth was simulated while serving (it waits for the first command).
    pub physics_s: f64,
    /// Seconds it settled after the node stopped.
    pub end_settle_s: f64,
    /// Commands received.
    pub commands: Commands,
    /// How the control loop kept time.
    pub control: LoopStats,
}

/// The simulator's world behind the node.
struct SimBody {
    backend: SimBackend,
    cameras: Vec<(Camera, String)>,
    noise: Noise,
    rng: Arc<Mutex<rand_chacha::ChaCha8Rng>>,
    wait_for_command: bool,
    running: bool,
    /// Simulated time owed to the cloth (whole substeps are run; the remainder carries over).
    carry: f64,
    physics_s: f64,
}

impl Body for SimBody {
    fn close(&mut self, model: &Model, arm: Arm) -> Result<bool, BackendError> {
        // `object absent` (failure injection): the fingers close on nothing, the cloth stays put.
        if !model.grippers.get(arm).object {
            return Ok(false);
        }
        self.backend.actuate(arm, GripperCommand::Close).map(|g| g.gripping)
    }

    fn open(&mut self, arm: Arm) -> Result<(), BackendError> {
        self.backend.actuate(arm, GripperCommand::Open).map(|_| ())
    }

    fn advance(&mut self, model: &mut Model, dt: f64, motion: &Motion) -> Result<(), BackendError> {
        if !self.running {
            if self.wait_for_command && !model.commanded {
                node::step(model, dt, motion);
                return Ok(());
            }
            self.running = true;
        }
        let h = self.backend.world().settings().dt();
        self.carry += dt;
        // Whole substeps, the arms moved over each one before the grippers are placed.
        while self.carry >= 0.5 * h {
            node::step(model, h, motion);
            self.backend.step_at(&model.joints())?;
            self.carry -= h;
            self.physics_s += h;
        }
        Ok(())
    }

    fn depth_job(&mut self) -> DepthJob {
        let scene = RenderScene::of_world(self.backend.world());
        let cameras = self.cameras.clone();
        let (noise, rng) = (self.noise, Arc::clone(&self.rng));
        Box::new(move || {
            let mut rng = rng.lock().unwrap_or_else(|p| p.into_inner());
            cameras
                .iter()
                .map(|(camera, frame)| {
                    let img = render_seeded(&scene, camera, &noise, &mut rng);
                    DepthOut {
                        image: node::depth_image(img.width, img.height, &img.depth_mm, "16UC1", frame),
                        info: Some(camera_info(camera, frame)),
                    }
                })
                .collect()
        })
    }
}

/// A pinhole camera's `sensor_msgs/CameraInfo`: no distortion, `K` from its intrinsics, `P` the
/// same with no baseline.
pub fn camera_info(camera: &Camera, frame_id: &str) -> CameraInfo {
    let k = &camera.intrinsics;
    let mut info = CameraInfo {
        height: k.height,
        width: k.width,
        distortion_model: "plumb_bob".into(),
        D: vec![0.0; 5],
        K: [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
        R: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        P: [k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        binning_x: 0,
        binning_y: 0,
        roi: RegionOfInterest::default(),
        ..CameraInfo::default()
    };
    info.header.frame_id = frame_id.into();
    info
}

impl SimBaxterConfig {
    /// Checks the settings; the error names the field.
    pub fn validate(&self) -> Result<(), NodeError> {
        validate(self)
    }
}

fn validate(config: &SimBaxterConfig) -> Result<(), NodeError> {
    let checks = [
        ("rate", config.rate, 1.0, 1000.0),
        ("depth_rate", config.depth_rate, 0.0, 100.0),
        ("speed_ratio", config.speed_ratio, 1e-6, 1.0),
        ("command_timeout", config.command_timeout, 1e-3, 60.0),
        ("master_timeout", config.master_timeout, 0.1, 3600.0),
        ("end_settle", config.end_settle, 0.0, 600.0),
    ];
    for (field, v, lo, hi) in checks {
        if !(v.is_finite() && (lo..=hi).contains(&v)) {
            return Err(NodeError::Setting { field, message: format!("{field} = {v} must be between {lo} and {hi}") });
        }
    }
    if config.node_name.is_empty() || !config.node_name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
        return Err(NodeError::Setting {
            field: "node_name",
            message: format!("node_name {:?} must be letters, digits and `_`", config.node_name),
        });
    }
    Ok(())
}

/// Serves `start` on ROS until an [`Switch::Exit`] arrives on `switches` (or its sender is
/// dropped), the master is gone for [`SimBaxterConfig::master_timeout`], or ROS shuts the node
/// down; `ready` is called once the node listens and publishes. Then lets the garment settle and
/// returns the summary. The ROS master comes from `ROS_MASTER_URI`, as for any node.
pub fn run(
    start: SimStart,
    config: &SimBaxterConfig,
    switches: Receiver<Switch>,
    ready: impl FnOnce(),
) -> Result<SimSummary, NodeError> {
    validate(config)?;
    let SimStart { scene, backend, start, coverage_before, .. } = start;
    let workcell = backend.workcell().clone();
    let mut depth_topics = Vec::new();
    let mut cameras = Vec::new();
    for d in RosConfig::default().depth_topics {
        if let Some(camera) = workcell.camera(d.camera) {
            depth_topics.push(d.topic);
            cameras.push((camera.clone(), format!("{}_depth_optical_frame", camera.name)));
        }
    }
    let close_time = backend.world().settings().close_time.max(0.01);
    let motion = Motion {
        velocity_limited: true,
        object_position: 10.0,
        // The fingers run their travel in the simulator's close time.
        gripper_speed: 100.0 / close_time,
        command_timeout: config.command_timeout,
        smooth: true,
    };
    let gripper = |arm: Arm| {
        if !backend.world().held(arm).is_empty() {
            GripperSim::holding(motion.object_position)
        } else {
            GripperSim::open()
        }
    };
    let grippers = PerArm { left: gripper(Arm::Left), right: gripper(Arm::Right) };
    let model = Model::new(start.joints, config.speed_ratio, grippers, true);
    let node_config = NodeConfig {
        node_name: config.node_name.clone(),
        topic_prefix: config.topic_prefix.clone(),
        rate: config.rate,
        depth_rate: config.depth_rate,
        depth_topics,
        control_topic: format!("/{}/control", config.node_name),
        master_timeout: Some(config.master_timeout),
        warn_late: true,
    };
    let noise = backend.noise();
    // Seeded as the sim backend seeds its camera noise.
    let rng = Arc::new(Mutex::new(drape_sim::seeded_rng(scene.seed ^ 0x5EED_CA3E)));
    let mut body = SimBody {
        backend,
        cameras,
        noise,
        rng,
        wait_for_command: config.wait_for_command,
        running: false,
        carry: 0.0,
        physics_s: 0.0,
    };
    let counts: Arc<[AtomicU64; 4]> = Arc::new(Default::default());
    let c = Arc::clone(&counts);
    let report = move |r: &Received| {
        let (slot, accepted) = match r {
            Received::Joint { accepted, .. } => (0, *accepted),
            Received::Gripper { accepted, .. } => (1, *accepted),
            Received::SpeedRatio { accepted, .. } => (2, *accepted),
        };
        c[if accepted { slot } else { 3 }].fetch_add(1, Ordering::Relaxed);
    };
    let control = node::serve(&node_config, &motion, model, &mut body, switches, report, ready)?;
    let mut backend = body.backend;
    backend.settle(config.end_settle)?;
    let n = |i: usize| counts[i].load(Ordering::Relaxed);
    Ok(SimSummary {
        scene: scene.to_string(),
        shape: scene.shape.to_string(),
        configuration: scene.configuration.get(),
        garment: scene.garment.to_string(),
        seed: scene.seed,
        coverage_before,
        coverage_after: backend.coverage().map(|c| c.ratio),
        dropped: backend.dropped().is_some(),
        dropped_at: backend.dropped(),
        grasps: backend.grasp_truth().to_vec(),
        held: [backend.world().held(Arm::Left).len(), backend.world().held(Arm::Right).len()],
        physics_s: body.physics_s,
        end_settle_s: config.end_settle,
        commands: Commands { joint: n(0), gripper: n(1), speed_ratio: n(2), refused: n(3) },
        control,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camera_info_is_the_pinhole_of_the_workcell() {
        let workcell = Workcell::default_lab();
        let camera = workcell.camera(drape_robot::CameraRole::Configuration).unwrap();
        let info = camera_info(camera, "xtion_close_depth_optical_frame");
        let k = &camera.intrinsics;
        assert_eq!((info.width, info.height), (k.width, k.height));
        assert_eq!((info.K[0], info.K[2], info.K[4], info.K[5], info.K[8]), (k.fx, k.cx, k.fy, k.cy, 1.0));
        assert_eq!(info.P[3], 0.0);
        assert_eq!(info.header.frame_id, "xtion_close_depth_optical_frame");
    }

    #[test]
    fn bad_settings_are_named() {
        assert!(validate(&SimBaxterConfig::default()).is_ok());
        let field = |c: SimBaxterConfig| match validate(&c) {
            Err(NodeError::Setting { field, message }) => {
                assert!(message.contains(field), "{message}");
                field
            }
            other => panic!("{other:?}"),
        };
        assert_eq!(field(SimBaxterConfig { rate: 0.0, ..SimBaxterConfig::default() }), "rate");
        assert_eq!(field(SimBaxterConfig { speed_ratio: f64::NAN, ..SimBaxterConfig::default() }), "speed_ratio");
        assert_eq!(field(SimBaxterConfig { node_name: "a b".into(), ..SimBaxterConfig::default() }), "node_name");
    }
}
