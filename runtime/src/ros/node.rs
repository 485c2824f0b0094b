//! Baxter's side of its topics, shared by the fake Baxter ([`super::fake`]) and the simulated one
//! ([`super::sim_baxter`]): the arms and grippers as Baxter's own controllers move them, and the
//! node that serves them on Baxter's topics at a fixed rate.
//!
//! What differs between the two is a [`Body`]: what a closing gripper meets (a switch, or the
//! simulated cloth), what moves with the arms (nothing, or the cloth), and what the depth cameras
//! see (a fixed pattern, or the simulator's rendering).

use drape_robot::Joints;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, SyncSender, TrySendError};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use drape_compiler::plan::PerArm;
use drape_core::Arm;
use rosrust::api::Ros;
use serde::{Deserialize, Serialize};

use super::RosConfig;
use super::convert::{ELECTRIC_GRIPPER_ID, JOINT_SUFFIXES, joint_names};
use super::msg::baxter_core_msgs::{AssemblyState, EndEffectorCommand, EndEffectorState, JointCommand};
use super::msg::sensor_msgs::{CameraInfo, Image, JointState};
use super::msg::std_msgs;
use crate::backend::BackendError;

/// Baxter's joint speed limits from its URDF (`baxter_description`), rad/s, drape's joint order.
pub const BAXTER_VELOCITY_LIMITS: Joints = [1.5, 1.5, 1.5, 1.5, 4.0, 4.0, 4.0];

/// A failure-injection switch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Switch {
    /// Stop publishing all state (the node stays connected).
    Freeze,
    /// Publish state again.
    Resume,
    /// Stop (`false`) or restart (`true`) the cameras' depth images only: a camera stream that
    /// stops while the robot state goes on.
    Cameras(bool),
    /// Whether a closing gripper meets an object (on the simulator: `absent` makes the next
    /// closes catch nothing, `present` lets them catch the cloth that is there).
    Object(bool),
    /// Disable the motors (`/robot/state` enabled false; commands are ignored).
    Disable,
    /// The e-stop button: disabled and stopped.
    Estop,
    /// Enabled again (and the e-stop reset).
    Enable,
    /// Leave the master and stop.
    Exit,
}

/// Why a Baxter node (the fake or the simulated one) could not start, or stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// A setting is out of range; the message names it and its range.
    #[error("{message}")]
    Setting {
        /// The setting.
        field: &'static str,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// The ROS master could not be reached.
    #[error("cannot reach the ROS master: {0}")]
    Master(String),
    /// A topic could not be subscribed to or advertised.
    #[error("topic {topic}: {message}")]
    Topic {
        /// The topic.
        topic: String,
        /// What ROS said.
        message: String,
    },
    /// A thread of the node could not be started.
    #[error("cannot start the {thread}: {source}")]
    Thread {
        /// Which thread.
        thread: &'static str,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The simulated robot or its cloth failed.
    #[error("the simulated robot failed: {0}")]
    Body(#[from] crate::backend::BackendError),
}

impl NodeError {
    fn topic(topic: &str) -> impl FnOnce(rosrust::error::Error) -> NodeError + '_ {
        move |e| NodeError::Topic { topic: topic.to_string(), message: e.to_string() }
    }
}

/// A line that names no [`Switch`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "unknown switch {0:?}; use `freeze`, `resume`, `cameras off`, `cameras on`, `object present`, `object absent`, \
     `disable`, `estop`, `enable` or `exit`"
)]
pub struct UnknownSwitch(pub String);

impl Switch {
    /// Parses `freeze`, `resume`, `cameras off`, `cameras on`, `object present`, `object absent`,
    /// `disable`, `estop`, `enable`, `exit`.
    pub fn parse(line: &str) -> Result<Switch, UnknownSwitch> {
        match line.split_whitespace().collect::<Vec<_>>().as_slice() {
            ["freeze"] => Ok(Switch::Freeze),
            ["resume"] => Ok(Switch::Resume),
            ["cameras", "off"] => Ok(Switch::Cameras(false)),
            ["cameras", "on"] => Ok(Switch::Cameras(true)),
            ["object", "present"] => Ok(Switch::Object(true)),
            ["object", "absent"] => Ok(Switch::Object(false)),
            ["disable"] => Ok(Switch::Disable),
            ["estop"] => Ok(Switch::Estop),
            ["enable"] => Ok(Switch::Enable),
            ["exit"] => Ok(Switch::Exit),
            _ => Err(UnknownSwitch(line.to_string())),
        }
    }
}

/// Reads switches from standard input, one per line, on a thread of its own, and sends them to
/// the node; a line that is not a switch goes to `warn`. The end of the input sends
/// [`Switch::Exit`]; the thread ends there, or when the node has gone.
pub fn switches_from_stdin(tx: Sender<Switch>, warn: impl Fn(&str) + Send + 'static) {
    use std::io::BufRead;
    std::thread::spawn(move || {
        for line in std::io::stdin().lock().lines() {
            let Ok(line) = line else { break };
            if line.trim().is_empty() {
                continue;
            }
            match Switch::parse(&line) {
                Ok(s) => {
                    if tx.send(s).is_err() {
                        return;
                    }
                }
                Err(e) => warn(&e.to_string()),
            }
        }
        let _ = tx.send(Switch::Exit);
    });
}

/// A command the node received, as reported to the caller (the fake's bin prints them as JSON
/// lines).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Received {
    /// A `JointCommand`.
    Joint {
        /// Seconds since the node started.
        t: f64,
        /// The topic's arm.
        arm: Arm,
        /// The command's mode.
        mode: i32,
        /// Joint names.
        names: Vec<String>,
        /// Positions.
        command: Vec<f64>,
        /// Whether the node obeyed it (position mode, this arm's joints, finite).
        accepted: bool,
    },
    /// A `std_msgs/Float64` on `set_speed_ratio`.
    SpeedRatio {
        /// Seconds since the node started.
        t: f64,
        /// The topic's arm.
        arm: Arm,
        /// The ratio.
        ratio: f64,
        /// Whether the node obeyed it (in (0, 1]).
        accepted: bool,
    },
    /// An `EndEffectorCommand`.
    Gripper {
        /// Seconds since the node started.
        t: f64,
        /// The topic's arm.
        arm: Arm,
        /// Hardware id it was addressed to.
        id: u32,
        /// `go`, `grip`, `release`, `stop`, `calibrate`, ...
        command: String,
        /// JSON arguments.
        args: String,
        /// Sender.
        sender: String,
        /// Sequence number.
        sequence: u32,
        /// Whether the node obeyed it.
        accepted: bool,
    },
}

/// How Baxter's controllers move the arms and grippers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Motion {
    /// Move at Baxter's joint speed limits (times the speed ratio) instead of jumping to each
    /// command.
    pub velocity_limited: bool,
    /// Where the fingers stop on an object, percent of travel.
    pub object_position: f64,
    /// Finger speed, percent of travel per second.
    pub gripper_speed: f64,
    /// Like Baxter's joint command timeout: an arm without commands for this long holds.
    pub command_timeout: f64,
    /// Spread each position command over the commands' period instead of moving at full speed
    /// and waiting for the next: Baxter's joint controllers move smoothly along a command stream,
    /// and cloth pinned to a gripper that moves in 100 Hz bursts is shaken by them.
    pub smooth: bool,
}

/// Gaps between joint commands shorter than this are a stream (their period is tracked), seconds.
const STREAM_GAP: f64 = 0.2;

#[derive(Debug, Clone)]
pub(crate) struct ArmSim {
    pub speed_ratio: f64,
    pub position: Joints,
    pub target: Joints,
    pub last_command: Option<Instant>,
    /// [`Model::clock`] when the latest command arrived.
    pub commanded_at: f64,
    /// Mean period of the command stream, seconds.
    pub period: f64,
}

/// Which way a gripper started to move, for the [`Body`] to act on before the next step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Start {
    Close,
    Open,
}

#[derive(Debug, Clone)]
pub(crate) struct GripperSim {
    pub position: f64,
    pub target: f64,
    pub moving: bool,
    pub gripping: bool,
    pub missed: bool,
    pub calibrated: bool,
    /// Whether the fingers of the current close meet something (decided when it starts).
    pub object: bool,
    /// A motion that started since the last step.
    pub started: Option<Start>,
    pub command: String,
    pub sender: String,
    pub sequence: u32,
}

impl GripperSim {
    /// Open, calibrated, idle.
    pub fn open() -> GripperSim {
        GripperSim {
            position: 100.0,
            target: 100.0,
            moving: false,
            gripping: false,
            missed: false,
            calibrated: true,
            object: false,
            started: None,
            command: String::new(),
            sender: String::new(),
            sequence: 0,
        }
    }

    /// Closed on an object at `position` percent.
    pub fn holding(position: f64) -> GripperSim {
        GripperSim { position, target: position, gripping: true, object: true, ..GripperSim::open() }
    }
}

/// The robot as its controllers see it: arms, grippers, and what `/robot/state` says.
#[derive(Debug)]
pub(crate) struct Model {
    pub arms: PerArm<ArmSim>,
    pub grippers: PerArm<GripperSim>,
    pub frozen: bool,
    /// Whether the cameras publish (the `cameras` switch).
    pub cameras: bool,
    /// Whether a closing gripper may meet an object (the `object` switch).
    pub object: bool,
    /// What `/robot/state` says; a robot that is not enabled obeys no command.
    pub robot: AssemblyState,
    /// Whether any command was obeyed yet.
    pub commanded: bool,
    /// Seconds the model has been stepped.
    pub clock: f64,
}

impl Model {
    /// Arms at `start` holding still, grippers as given, enabled.
    pub fn new(start: PerArm<Joints>, speed_ratio: f64, grippers: PerArm<GripperSim>, object: bool) -> Model {
        let arm = |j: Joints| ArmSim {
            speed_ratio,
            position: j,
            target: j,
            last_command: None,
            commanded_at: 0.0,
            period: 0.01,
        };
        Model {
            arms: PerArm { left: arm(start.left), right: arm(start.right) },
            grippers,
            frozen: false,
            cameras: true,
            object,
            robot: enabled_state(),
            commanded: false,
            clock: 0.0,
        }
    }

    /// Both arms' joint positions.
    pub fn joints(&self) -> PerArm<Joints> {
        PerArm { left: self.arms.left.position, right: self.arms.right.position }
    }

    fn switch(&mut self, s: Switch) {
        match s {
            Switch::Freeze => self.frozen = true,
            Switch::Resume => self.frozen = false,
            Switch::Cameras(on) => self.cameras = on,
            Switch::Object(present) => self.object = present,
            Switch::Disable => self.robot = AssemblyState { ready: false, enabled: false, ..self.robot.clone() },
            Switch::Estop => {
                self.robot = AssemblyState {
                    ready: false,
                    enabled: false,
                    stopped: true,
                    error: false,
                    estop_button: AssemblyState::ESTOP_BUTTON_PRESSED,
                    estop_source: AssemblyState::ESTOP_SOURCE_USER,
                }
            }
            Switch::Enable => self.robot = enabled_state(),
            Switch::Exit => {}
        }
    }
}

/// Baxter's `/robot/state` when enabled and no e-stop is asserted.
pub(crate) fn enabled_state() -> AssemblyState {
    AssemblyState {
        ready: true,
        enabled: true,
        stopped: false,
        error: false,
        estop_button: AssemblyState::ESTOP_BUTTON_UNPRESSED,
        estop_source: AssemblyState::ESTOP_SOURCE_NONE,
    }
}

pub(crate) fn lock_model(m: &Mutex<Model>) -> MutexGuard<'_, Model> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

pub(crate) fn on_joint_command(model: &mut Model, arm: Arm, m: &JointCommand) -> bool {
    let names = joint_names(arm);
    let valid = model.robot.enabled
        && m.mode == JointCommand::POSITION_MODE
        && m.names.len() == m.command.len()
        && m.command.iter().all(|x| x.is_finite())
        && m.names.iter().all(|n| names.contains(n));
    if valid {
        let clock = model.clock;
        let a = model.arms.get_mut(arm);
        for (n, x) in m.names.iter().zip(&m.command) {
            if let Some(i) = names.iter().position(|k| k == n) {
                a.target[i] = *x;
            }
        }
        let gap = clock - a.commanded_at;
        if a.last_command.is_some() && (0.0..STREAM_GAP).contains(&gap) {
            a.period = 0.9 * a.period + 0.1 * gap;
        }
        a.commanded_at = clock;
        a.last_command = Some(Instant::now());
        model.commanded = true;
    }
    valid
}

pub(crate) fn on_gripper_command(model: &mut Model, arm: Arm, m: &EndEffectorCommand) -> bool {
    // Baxter only obeys commands addressed to the mounted gripper's id.
    if m.id != ELECTRIC_GRIPPER_ID || !model.robot.enabled {
        return false;
    }
    let object = model.object;
    let g = model.grippers.get_mut(arm);
    let target = match m.command.as_str() {
        EndEffectorCommand::CMD_GO => {
            let position = serde_json::from_str::<serde_json::Value>(&m.args)
                .ok()
                .and_then(|v| v.get("position").and_then(serde_json::Value::as_f64));
            match position {
                Some(p) if p.is_finite() => Some(p.clamp(0.0, 100.0)),
                _ => return false,
            }
        }
        EndEffectorCommand::CMD_GRIP => Some(0.0),
        EndEffectorCommand::CMD_RELEASE => Some(100.0),
        EndEffectorCommand::CMD_STOP => Some(g.position),
        EndEffectorCommand::CMD_CALIBRATE => {
            g.calibrated = true;
            None
        }
        EndEffectorCommand::CMD_NO_OP | EndEffectorCommand::CMD_CONFIGURE => None,
        _ => return false,
    };
    if let Some(t) = target {
        if !g.calibrated {
            return false;
        }
        if t > g.position {
            g.gripping = false;
            g.object = false;
            g.started = Some(Start::Open);
        } else if t < g.position && !g.gripping {
            // The body decides before the next step whether the fingers meet something.
            g.object = object;
            g.started = Some(Start::Close);
        }
        g.missed = false;
        g.target = t;
        g.moving = (t - g.position).abs() > 1e-9;
    }
    g.command = m.command.clone();
    g.sender = m.sender.clone();
    g.sequence = m.sequence;
    model.commanded = true;
    true
}

/// Moves the arms and fingers for `dt` seconds as Baxter's controllers do.
pub(crate) fn step(model: &mut Model, dt: f64, motion: &Motion) {
    model.clock += dt;
    let enabled = model.robot.enabled;
    for arm in Arm::BOTH {
        let a = model.arms.get_mut(arm);
        // Disabled, the motors stop where they are (Baxter's arms would sag a little).
        if !enabled || a.last_command.is_some_and(|t| t.elapsed().as_secs_f64() > motion.command_timeout) {
            a.target = a.position;
            a.last_command = None;
        }
        // Smooth: the part of the way left that this step's share of the time until the next
        // command is due covers.
        let share = if motion.smooth && a.last_command.is_some() {
            let left = (a.commanded_at + a.period.max(dt) - (model.clock - dt)).max(dt);
            (dt / left).min(1.0)
        } else {
            1.0
        };
        for ((p, t), v) in a.position.iter_mut().zip(a.target).zip(BAXTER_VELOCITY_LIMITS) {
            let max = if motion.velocity_limited { v * a.speed_ratio * dt } else { f64::INFINITY };
            *p += ((t - *p) * share).clamp(-max, max);
        }
        let g = model.grippers.get_mut(arm);
        if !enabled {
            g.target = g.position;
        }
        if g.moving {
            let d = g.target - g.position;
            let max = motion.gripper_speed * dt;
            g.position += d.clamp(-max, max);
            if d < 0.0 && g.object && g.position <= motion.object_position && g.target < motion.object_position {
                g.position = motion.object_position;
                g.target = g.position;
                g.gripping = true;
            }
            if (g.target - g.position).abs() < 1e-9 {
                g.moving = false;
                g.missed = g.target <= 0.0 && !g.gripping;
            }
        }
    }
}

/// Baxter's joint states: every joint by name, sorted by name as the robot sends them.
pub(crate) fn joint_state(model: &Model, stamp: rosrust::Time) -> JointState {
    let mut joints: Vec<(String, f64)> =
        vec![("head_nod".into(), 0.0), ("head_pan".into(), 0.0), ("torso_t0".into(), 0.0)];
    for arm in Arm::BOTH {
        for (i, s) in JOINT_SUFFIXES.iter().enumerate() {
            joints.push((format!("{}_{s}", arm.name()), model.arms.get(arm).position[i]));
        }
    }
    joints.sort_by(|a, b| a.0.cmp(&b.0));
    let mut js = JointState {
        velocity: vec![0.0; joints.len()],
        effort: vec![0.0; joints.len()],
        name: joints.iter().map(|j| j.0.clone()).collect(),
        position: joints.iter().map(|j| j.1).collect(),
        ..JointState::default()
    };
    js.header.stamp = stamp;
    js
}

pub(crate) fn gripper_state(g: &GripperSim, now: rosrust::Time) -> EndEffectorState {
    let flag = |b: bool| if b { EndEffectorState::STATE_TRUE } else { EndEffectorState::STATE_FALSE };
    EndEffectorState {
        timestamp: now,
        id: ELECTRIC_GRIPPER_ID,
        enabled: flag(true),
        calibrated: flag(g.calibrated),
        ready: flag(!g.moving),
        moving: flag(g.moving),
        gripping: flag(g.gripping),
        missed: flag(g.missed),
        error: flag(false),
        reverse: flag(false),
        position: g.position as f32,
        force: if g.gripping { 30.0 } else { 0.0 },
        state: "{}".into(),
        command: g.command.clone(),
        command_sender: g.sender.clone(),
        command_sequence: g.sequence,
    }
}

/// One camera's picture: the image and, for a camera that has intrinsics, its `camera_info`.
pub(crate) struct DepthOut {
    pub image: Image,
    pub info: Option<CameraInfo>,
}

/// The cameras' pictures of one moment, rendered on the camera thread (so that rendering does not
/// hold up the control loop): one [`DepthOut`] per depth topic, in the order of
/// [`NodeConfig::depth_topics`].
pub(crate) type DepthJob = Box<dyn FnOnce() -> Vec<DepthOut> + Send>;

/// What the robot touches and sees.
pub(crate) trait Body {
    /// The gripper of `arm` starts closing (`model.grippers.get(arm).object` says whether the
    /// `object` switch lets it meet anything): whether its fingers will meet something.
    fn close(&mut self, model: &Model, arm: Arm) -> Result<bool, BackendError>;
    /// The gripper of `arm` starts opening.
    fn open(&mut self, arm: Arm) -> Result<(), BackendError>;
    /// Moves the robot (with [`step`]) and the world by `dt` seconds.
    fn advance(&mut self, model: &mut Model, dt: f64, motion: &Motion) -> Result<(), BackendError>;
    /// What the cameras see now, to render off the control loop.
    fn depth_job(&mut self) -> DepthJob;
}

/// Where and how often the node publishes.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct NodeConfig {
    /// Its node name.
    pub node_name: String,
    /// Put before every topic (e.g. `/t1`).
    pub topic_prefix: String,
    /// Control loop ticks (and state messages) per second.
    pub rate: f64,
    /// Depth images per second (each topic).
    pub depth_rate: f64,
    /// Depth image topics (the prefix is added); a `camera_info` topic beside each image topic
    /// when the body gives one.
    pub depth_topics: Vec<String>,
    /// The `std_msgs/String` topic of [`Switch`]es (the prefix is added).
    pub control_topic: String,
    /// Stop when the master has not answered for this long, seconds (`None`: keep going).
    pub master_timeout: Option<f64>,
    /// Say on stderr when the loop cannot keep up with real time.
    pub warn_late: bool,
}

/// Why the node stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stopped {
    /// An `exit` switch (stdin, the control topic) or its sender went away.
    Exit,
    /// The master stopped answering.
    MasterLost,
    /// The node was shut down through ROS (e.g. `rosnode kill`).
    Shutdown,
}

/// How the control loop kept time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoopStats {
    /// The rate asked for, Hz.
    pub rate_hz: f64,
    /// Ticks run.
    pub ticks: u64,
    /// Wall-clock seconds from the first tick to the last.
    pub wall_s: f64,
    /// Ticks per wall-clock second.
    pub achieved_hz: f64,
    /// Seconds simulated: the ticks' periods (the node runs `1 / rate` per tick).
    pub sim_s: f64,
    /// Simulated seconds per wall-clock second (1 when the loop keeps up).
    pub real_time_factor: f64,
    /// Fraction of the wall time the loop was busy (stepping and building messages): how far from
    /// falling behind it is.
    pub busy_fraction: f64,
    /// The slowest tick's work, milliseconds.
    pub max_tick_ms: f64,
    /// Ticks that started more than one period late.
    pub late_ticks: u64,
    /// Depth pictures published (each a set of all topics).
    pub depth_frames: u64,
    /// Depth pictures skipped because the camera thread was still busy with the previous one.
    pub depth_skipped: u64,
    /// The mean time to render a depth picture (all topics), milliseconds.
    pub mean_depth_ms: f64,
    /// The slowest depth picture, milliseconds.
    pub max_depth_ms: f64,
    /// Why the node stopped.
    pub stopped: Stopped,
}

/// The `camera_info` topic beside an image topic (`.../depth/image_raw` -> `.../depth/camera_info`).
pub fn camera_info_topic(image_topic: &str) -> String {
    match image_topic.rsplit_once('/') {
        Some((dir, _)) => format!("{dir}/camera_info"),
        None => "camera_info".into(),
    }
}

/// Runs the node until an [`Switch::Exit`] arrives on `switches` (or its sender is dropped), the
/// master is lost (if [`NodeConfig::master_timeout`] says so) or ROS shuts it down; calls `report`
/// for every command received, and `ready` once it subscribes and advertises everything. The ROS master comes from `ROS_MASTER_URI`, as for any node.
pub(crate) fn serve(
    config: &NodeConfig,
    motion: &Motion,
    model: Model,
    body: &mut dyn Body,
    switches: Receiver<Switch>,
    report: impl Fn(&Received) + Send + Sync + 'static,
    ready: impl FnOnce(),
) -> Result<LoopStats, NodeError> {
    if !(config.rate.is_finite() && config.rate >= 1.0 && config.depth_rate.is_finite() && config.depth_rate >= 0.0) {
        return Err(NodeError::Setting {
            field: "rate",
            message: format!("rate {} Hz must be >= 1 and depth rate {} Hz >= 0", config.rate, config.depth_rate),
        });
    }
    let ros = Arc::new(Ros::new(&config.node_name).map_err(|e| NodeError::Master(e.to_string()))?);
    let p = config.topic_prefix.trim_end_matches('/').to_string();
    let ros_config = RosConfig::default().with_topic_prefix(&p);
    let model = Arc::new(Mutex::new(model));
    let report = Arc::new(report);
    let started = Instant::now();

    let mut subs = Vec::new();
    for a in Arm::BOTH {
        let (w, r) = (Arc::clone(&model), Arc::clone(&report));
        let topic = RosConfig::arm_topic(&ros_config.joint_command_topic, a);
        subs.push(
            ros.subscribe::<JointCommand, _>(&topic, 16, move |m| {
                let accepted = on_joint_command(&mut lock_model(&w), a, &m);
                r(&Received::Joint {
                    t: started.elapsed().as_secs_f64(),
                    arm: a,
                    mode: m.mode,
                    names: m.names,
                    command: m.command,
                    accepted,
                });
            })
            .map_err(NodeError::topic(&topic))?,
        );
        let (w, r) = (Arc::clone(&model), Arc::clone(&report));
        let topic = RosConfig::arm_topic(&ros_config.speed_ratio_topic, a);
        subs.push(
            ros.subscribe::<std_msgs::Float64, _>(&topic, 4, move |m| {
                let accepted = m.data.is_finite() && m.data > 0.0 && m.data <= 1.0;
                if accepted {
                    lock_model(&w).arms.get_mut(a).speed_ratio = m.data;
                }
                r(&Received::SpeedRatio { t: started.elapsed().as_secs_f64(), arm: a, ratio: m.data, accepted });
            })
            .map_err(NodeError::topic(&topic))?,
        );
        let (w, r) = (Arc::clone(&model), Arc::clone(&report));
        let topic = RosConfig::arm_topic(&ros_config.gripper_command_topic, a);
        subs.push(
            ros.subscribe::<EndEffectorCommand, _>(&topic, 16, move |m| {
                let accepted = on_gripper_command(&mut lock_model(&w), a, &m);
                r(&Received::Gripper {
                    t: started.elapsed().as_secs_f64(),
                    arm: a,
                    id: m.id,
                    command: m.command,
                    args: m.args,
                    sender: m.sender,
                    sequence: m.sequence,
                    accepted,
                });
            })
            .map_err(NodeError::topic(&topic))?,
        );
    }
    let (control_tx, control_rx): (Sender<Switch>, Receiver<Switch>) = std::sync::mpsc::channel();
    let control = {
        let tx = Mutex::new(control_tx);
        let topic = format!("{p}{}", config.control_topic);
        ros.subscribe::<std_msgs::String, _>(&topic, 4, move |m| match Switch::parse(&m.data) {
            Ok(s) => {
                let _ = tx.lock().unwrap_or_else(|p| p.into_inner()).send(s);
            }
            Err(e) => eprintln!("{e}"),
        })
        .map_err(NodeError::topic(&topic))?
    };
    subs.push(control);

    let joint_pub = ros
        .publish::<JointState>(&ros_config.joint_states_topic, 4)
        .map_err(NodeError::topic(&ros_config.joint_states_topic))?;
    let robot_pub = ros
        .publish::<AssemblyState>(&ros_config.robot_state_topic, 4)
        .map_err(NodeError::topic(&ros_config.robot_state_topic))?;
    let gripper_pub = |arm| {
        let topic = RosConfig::arm_topic(&ros_config.gripper_state_topic, arm);
        ros.publish::<EndEffectorState>(&topic, 4).map_err(NodeError::topic(&topic))
    };
    let gripper_pubs = PerArm { left: gripper_pub(Arm::Left)?, right: gripper_pub(Arm::Right)? };
    let mut depth_pubs = Vec::new();
    for topic in &config.depth_topics {
        let topic = format!("{p}{topic}");
        let image = ros.publish::<Image>(&topic, 1).map_err(NodeError::topic(&topic))?;
        let info_topic = camera_info_topic(&topic);
        let info = ros.publish::<CameraInfo>(&info_topic, 1).map_err(NodeError::topic(&info_topic))?;
        depth_pubs.push((image, info));
    }
    let mut cameras = Cameras::start(depth_pubs)?;

    // The master watchdog: a cheap call to the master, in a thread of its own (a hung master never
    // answers).
    let master_ok = Arc::new(Mutex::new(Instant::now()));
    let stop_watchdog = Arc::new(AtomicBool::new(false));
    if config.master_timeout.is_some() {
        let (ros, ok, stop) = (Arc::clone(&ros), Arc::clone(&master_ok), Arc::clone(&stop_watchdog));
        std::thread::Builder::new()
            .name("drape-node-master-watchdog".into())
            .spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    if ros.topics().is_ok() {
                        *ok.lock().unwrap_or_else(|p| p.into_inner()) = Instant::now();
                    }
                    std::thread::sleep(Duration::from_millis(250));
                }
            })
            .map_err(|source| NodeError::Thread { thread: "master watchdog", source })?;
    }

    ready();
    let period = Duration::from_secs_f64(1.0 / config.rate);
    let depth_every =
        if config.depth_rate > 0.0 { (config.rate / config.depth_rate).round().max(1.0) as u64 } else { 0 };
    let first = Instant::now();
    let mut next = first;
    let mut tick: u64 = 0;
    let mut busy = Duration::ZERO;
    let mut max_tick = Duration::ZERO;
    let mut late_ticks = 0u64;
    let mut late = Lateness::default();
    let stopped = loop {
        // Switches from the caller or the control topic, waiting out the rest of the period.
        let wait = next.saturating_duration_since(Instant::now());
        let switch = match switches.recv_timeout(wait) {
            Ok(s) => Some(s),
            Err(RecvTimeoutError::Timeout) => control_rx.try_recv().ok(),
            Err(RecvTimeoutError::Disconnected) => Some(Switch::Exit),
        };
        if let Some(s) = switch {
            if s == Switch::Exit {
                break Stopped::Exit;
            }
            lock_model(&model).switch(s);
            continue;
        }
        if !ros.is_ok() {
            break Stopped::Shutdown;
        }
        if let Some(limit) = config.master_timeout
            && master_ok.lock().unwrap_or_else(|p| p.into_inner()).elapsed().as_secs_f64() > limit
        {
            break Stopped::MasterLost;
        }
        let begun = Instant::now();
        let behind = begun.saturating_duration_since(next);
        if behind > period {
            late_ticks += 1;
            if config.warn_late {
                late.note(behind);
            }
        }
        // Far behind, the schedule restarts from now: simulated time then falls behind wall time
        // (the real-time factor drops below 1) rather than the loop racing to catch up.
        next = if behind > 5 * period { begun + period } else { next + period };
        tick += 1;
        let (js, gs, rs, frozen, job) = {
            let mut w = lock_model(&model);
            for arm in Arm::BOTH {
                match w.grippers.get_mut(arm).started.take() {
                    Some(Start::Close) => {
                        let meets = body.close(&w, arm)?;
                        w.grippers.get_mut(arm).object = meets;
                    }
                    Some(Start::Open) => body.open(arm)?,
                    None => {}
                }
            }
            body.advance(&mut w, period.as_secs_f64(), motion)?;
            let now = ros.now();
            let job = (depth_every > 0 && tick.is_multiple_of(depth_every) && !w.frozen && w.cameras)
                .then(|| (body.depth_job(), now));
            (
                joint_state(&w, now),
                PerArm { left: gripper_state(&w.grippers.left, now), right: gripper_state(&w.grippers.right, now) },
                w.robot.clone(),
                w.frozen,
                job,
            )
        };
        let work = begun.elapsed();
        busy += work;
        max_tick = max_tick.max(work);
        if let Some((job, stamp)) = job {
            cameras.offer(job, stamp);
        }
        if frozen {
            continue;
        }
        // A subscriber that went away is not the node's failure: keep publishing to the others.
        let _ = joint_pub.send(js);
        let _ = robot_pub.send(rs);
        let _ = gripper_pubs.left.send(gs.left);
        let _ = gripper_pubs.right.send(gs.right);
    };
    stop_watchdog.store(true, Ordering::Relaxed);
    let wall = first.elapsed().as_secs_f64();
    let sim = tick as f64 * period.as_secs_f64();
    let (depth_frames, depth_skipped, max_depth, all_depth) = cameras.finish();
    drop(subs);
    Ok(LoopStats {
        rate_hz: config.rate,
        ticks: tick,
        wall_s: wall,
        achieved_hz: if wall > 0.0 { tick as f64 / wall } else { 0.0 },
        sim_s: sim,
        real_time_factor: if wall > 0.0 { sim / wall } else { 0.0 },
        busy_fraction: if wall > 0.0 { busy.as_secs_f64() / wall } else { 0.0 },
        max_tick_ms: max_tick.as_secs_f64() * 1e3,
        late_ticks,
        depth_frames,
        depth_skipped,
        mean_depth_ms: if depth_frames > 0 { all_depth.as_secs_f64() * 1e3 / depth_frames as f64 } else { 0.0 },
        max_depth_ms: max_depth.as_secs_f64() * 1e3,
        stopped,
    })
}

/// Late ticks, said on stderr at most every two seconds.
#[derive(Debug, Default)]
struct Lateness {
    since: Option<Instant>,
    count: u64,
    worst: Duration,
}

impl Lateness {
    fn note(&mut self, behind: Duration) {
        let since = *self.since.get_or_insert_with(Instant::now);
        self.count += 1;
        self.worst = self.worst.max(behind);
        if since.elapsed() >= Duration::from_secs(2) {
            eprintln!(
                "warning: the control loop is behind real time: {} ticks late in the last {:.1} s (worst {:.0} ms)",
                self.count,
                since.elapsed().as_secs_f64(),
                self.worst.as_secs_f64() * 1e3
            );
            *self = Lateness::default();
        }
    }
}

type DepthPublishers = Vec<(rosrust::Publisher<Image>, rosrust::Publisher<CameraInfo>)>;

/// The camera thread: renders the pictures it is offered, one at a time, and publishes them.
struct Cameras {
    jobs: Option<SyncSender<(DepthJob, rosrust::Time)>>,
    thread: Option<std::thread::JoinHandle<(u64, Duration, Duration)>>,
    skipped: u64,
}

impl Cameras {
    fn start(publishers: DepthPublishers) -> Result<Cameras, NodeError> {
        let (tx, rx) = std::sync::mpsc::sync_channel::<(DepthJob, rosrust::Time)>(1);
        let thread = std::thread::Builder::new()
            .name("drape-node-cameras".into())
            .spawn(move || {
                let (mut frames, mut slowest, mut total) = (0u64, Duration::ZERO, Duration::ZERO);
                for (job, stamp) in rx {
                    let t = Instant::now();
                    let outs = job();
                    slowest = slowest.max(t.elapsed());
                    total += t.elapsed();
                    frames += 1;
                    for ((image_pub, info_pub), mut out) in publishers.iter().zip(outs) {
                        out.image.header.stamp = stamp;
                        let _ = image_pub.send(out.image);
                        if let Some(mut info) = out.info {
                            info.header.stamp = stamp;
                            let _ = info_pub.send(info);
                        }
                    }
                }
                (frames, slowest, total)
            })
            .map_err(|source| NodeError::Thread { thread: "camera thread", source })?;
        Ok(Cameras { jobs: Some(tx), thread: Some(thread), skipped: 0 })
    }

    fn offer(&mut self, job: DepthJob, stamp: rosrust::Time) {
        if let Some(tx) = &self.jobs
            && let Err(TrySendError::Full(_)) = tx.try_send((job, stamp))
        {
            self.skipped += 1;
        }
    }

    /// Stops the thread: (pictures published, skipped, the slowest, their total time).
    fn finish(mut self) -> (u64, u64, Duration, Duration) {
        drop(self.jobs.take());
        let (frames, slowest, total) = self.thread.take().and_then(|t| t.join().ok()).unwrap_or_default();
        (frames, self.skipped, slowest, total)
    }
}

/// A `sensor_msgs/Image` of depth in millimetres (`16UC1`) or metres (`32FC1`, NaN where there is
/// no reading), little-endian, row-major.
pub(crate) fn depth_image(width: u32, height: u32, depth_mm: &[u16], encoding: &str, frame_id: &str) -> Image {
    // Plain loops: this runs on every camera frame, and the runtime is not optimised in dev builds.
    let bytes = if encoding == "32FC1" { 4 } else { 2 };
    let mut data = Vec::with_capacity(depth_mm.len() * bytes);
    for &mm in depth_mm {
        if bytes == 4 {
            data.extend_from_slice(&(if mm == 0 { f32::NAN } else { f32::from(mm) / 1000.0 }).to_le_bytes());
        } else {
            data.extend_from_slice(&mm.to_le_bytes());
        }
    }
    let mut image = Image {
        height,
        width,
        encoding: encoding.into(),
        is_bigendian: 0,
        step: width * bytes as u32,
        data,
        ..Image::default()
    };
    image.header.frame_id = frame_id.into();
    image
}

/// Joint positions of both arms, for the tests.
#[cfg(test)]
pub(crate) fn model_at(j: f64) -> Model {
    use drape_robot::DOF;
    Model::new(
        PerArm { left: [j; DOF], right: [j; DOF] },
        1.0,
        PerArm { left: GripperSim::open(), right: GripperSim::open() },
        true,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use drape_robot::DOF;

    const MOTION: Motion = Motion {
        velocity_limited: true,
        object_position: 10.0,
        gripper_speed: 200.0,
        command_timeout: 0.2,
        smooth: false,
    };

    fn go(position: f64, sequence: u32) -> EndEffectorCommand {
        EndEffectorCommand {
            id: ELECTRIC_GRIPPER_ID,
            command: "go".into(),
            args: format!("{{\"position\": {position}}}"),
            sender: "test".into(),
            sequence,
        }
    }

    #[test]
    fn joints_follow_valid_commands_only() {
        let mut w = model_at(0.0);
        let mut cmd = super::super::convert::joint_command(Arm::Left, &[1.0; DOF]);
        assert!(on_joint_command(&mut w, Arm::Left, &cmd));
        assert!(w.commanded);
        step(&mut w, 0.1, &MOTION);
        let expected = [0.15, 0.15, 0.15, 0.15, 0.4, 0.4, 0.4];
        w.arms.left.speed_ratio = 0.5;
        step(&mut w, 0.1, &MOTION);
        let expected = expected.map(|x| 1.5 * x);
        assert!((0..DOF).all(|i| (w.arms.left.position[i] - expected[i]).abs() < 1e-12), "{:?}", w.arms.left.position);
        assert_eq!(w.arms.right.position, [0.0; DOF]);
        cmd.mode = JointCommand::VELOCITY_MODE;
        assert!(!on_joint_command(&mut w, Arm::Left, &cmd));
        let wrong_arm = super::super::convert::joint_command(Arm::Right, &[1.0; DOF]);
        assert!(!on_joint_command(&mut w, Arm::Left, &wrong_arm));
    }

    #[test]
    fn a_smooth_arm_spreads_each_command_over_the_stream_period() {
        let mut w = model_at(0.0);
        let motion = Motion { smooth: true, ..MOTION };
        let h = 0.01 / 4.0;
        let mut moves = Vec::new();
        // A 0.2 rad/s ramp commanded at 100 Hz, the model stepped in four substeps per command.
        for k in 1..=50 {
            let q = 0.002 * k as f64;
            assert!(on_joint_command(&mut w, Arm::Left, &super::super::convert::joint_command(Arm::Left, &[q; DOF])));
            for _ in 0..4 {
                let before = w.arms.left.position[0];
                step(&mut w, h, &motion);
                moves.push(w.arms.left.position[0] - before);
            }
        }
        // After the first commands, every substep moves the same distance: no bursts.
        for m in &moves[20..] {
            assert!((m - 0.0005).abs() < 2e-5, "{m}");
        }
        assert!((w.arms.left.position[0] - 0.1).abs() < 1e-3, "{}", w.arms.left.position[0]);
        assert!((w.arms.left.period - 0.01).abs() < 1e-3);
    }

    #[test]
    fn commands_stop_after_the_timeout() {
        let mut w = model_at(0.0);
        let motion = Motion { command_timeout: 0.0, ..MOTION };
        assert!(on_joint_command(&mut w, Arm::Left, &super::super::convert::joint_command(Arm::Left, &[1.0; DOF])));
        std::thread::sleep(Duration::from_millis(2));
        step(&mut w, 0.1, &motion);
        assert_eq!(w.arms.left.position, [0.0; DOF]);
    }

    #[test]
    fn grippers_close_on_an_object_or_miss() {
        let mut w = model_at(0.0);
        assert!(on_gripper_command(&mut w, Arm::Left, &go(0.0, 1)));
        assert_eq!(w.grippers.left.started, Some(Start::Close));
        for _ in 0..100 {
            step(&mut w, 0.01, &MOTION);
        }
        let g = &w.grippers.left;
        assert!(g.gripping && !g.moving && !g.missed && g.position == 10.0 && g.sequence == 1);
        w.object = false;
        assert!(on_gripper_command(&mut w, Arm::Right, &go(0.0, 2)));
        for _ in 0..100 {
            step(&mut w, 0.01, &MOTION);
        }
        let g = &w.grippers.right;
        assert!(!g.gripping && !g.moving && g.missed && g.position == 0.0);
        assert!(on_gripper_command(&mut w, Arm::Right, &go(100.0, 3)));
        assert!(!w.grippers.right.missed && w.grippers.right.moving);
        assert_eq!(w.grippers.right.started, Some(Start::Open));
        let wrong_id = EndEffectorCommand { id: 7, ..go(0.0, 4) };
        assert!(!on_gripper_command(&mut w, Arm::Right, &wrong_id));
        assert_eq!(w.grippers.right.sequence, 3);
    }

    #[test]
    fn joint_states_are_sorted_by_name_like_baxters() {
        let js = joint_state(&model_at(0.5), rosrust::Time::from_nanos(1_500_000_000));
        let mut sorted = js.name.clone();
        sorted.sort();
        assert_eq!(js.name, sorted);
        assert_eq!(js.name.len(), 17);
        assert_eq!(js.header.stamp.sec, 1);
        assert_eq!(super::super::convert::arm_positions(&js, Arm::Right).unwrap(), Some([0.5; DOF]));
    }

    #[test]
    fn switches_parse_and_camera_info_sits_beside_the_image() {
        assert_eq!(Switch::parse(" object  absent "), Ok(Switch::Object(false)));
        assert_eq!(Switch::parse("freeze"), Ok(Switch::Freeze));
        assert_eq!(Switch::parse("explode"), Err(UnknownSwitch("explode".into())));
        assert!(Switch::parse("explode").is_err_and(|e| e.to_string().contains("`freeze`")));
        assert_eq!(camera_info_topic("/drape/shape_camera/depth/image_raw"), "/drape/shape_camera/depth/camera_info");
        let img = depth_image(2, 1, &[0, 1500], "32FC1", "cam");
        assert_eq!((img.step, img.data.len(), img.header.frame_id.as_str()), (8, 8, "cam"));
        assert_eq!(f32::from_le_bytes([img.data[4], img.data[5], img.data[6], img.data[7]]), 1.5);
    }
}
