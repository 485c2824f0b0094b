//! A fake Baxter: a ROS node that stands in for the robot in tests and dry runs.
//!
//! It subscribes to both arms' joint command topics and mirrors the commanded positions into
//! `/robot/joint_states` at [`FakeConfig::rate`] (instantly, or at Baxter's URDF joint speeds
//! with [`FakeConfig::velocity_limited`]); it answers gripper commands with `EndEffectorState`
//! like Baxter's electric gripper (closing stops on an object when one is present, else runs to
//! the end of travel and reports `missed`); and it publishes synthetic depth images. Like Baxter,
//! an arm whose commands stop for [`FakeConfig::command_timeout`] holds where it is, and a
//! velocity-limited arm moves at its speed ratio (`/robot/limb/<side>/set_speed_ratio`).
//!
//! Failure injection ([`Switch`]), from the bin's stdin or the `<prefix>/fake_baxter/control`
//! topic (`std_msgs/String`): `freeze` (stop publishing state: a hung robot), `resume`,
//! `object absent|present` (a gripper that closes on nothing), `disable`, `estop` (the red
//! button: `/robot/state` says so, and like Baxter the fake then obeys no command until
//! `enable`), `exit` (leave the master).
//! The `drape-fake-baxter` bin runs it; see its `--help`.

use drape_robot::{DOF, Joints};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use drape_compiler::plan::PerArm;
use drape_core::Arm;
use rosrust::api::Ros;
use serde::{Deserialize, Serialize};

use super::RosConfig;
use super::convert::{ELECTRIC_GRIPPER_ID, JOINT_SUFFIXES, joint_names};
use super::msg::baxter_core_msgs::{AssemblyState, EndEffectorCommand, EndEffectorState, JointCommand};
use super::msg::sensor_msgs::{Image, JointState};
use super::msg::std_msgs;

/// Baxter's joint speed limits from its URDF (`baxter_description`), rad/s, drape's joint order.
pub const BAXTER_VELOCITY_LIMITS: Joints = [1.5, 1.5, 1.5, 1.5, 4.0, 4.0, 4.0];

/// How the fake behaves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FakeConfig {
    /// Its node name.
    pub node_name: String,
    /// Put before every topic (e.g. `/t1`), to run several fakes on one master.
    pub topic_prefix: String,
    /// State messages per second.
    pub rate: f64,
    /// Move at Baxter's joint speed limits (times the speed ratio) instead of jumping to each
    /// command.
    pub velocity_limited: bool,
    /// Baxter's position-mode speed ratio until one arrives on `set_speed_ratio` (Baxter's
    /// default is 0.3).
    pub speed_ratio: f64,
    /// Joint positions at start, radians.
    pub start: PerArm<Joints>,
    /// Whether a closing gripper meets an object (a garment).
    pub object: bool,
    /// Where the fingers stop on the object, percent of travel.
    pub object_position: f64,
    /// Finger speed, percent of travel per second.
    pub gripper_speed: f64,
    /// Like Baxter's joint command timeout: an arm without commands for this long holds.
    pub command_timeout: f64,
    /// Depth images to publish.
    pub depth: Vec<FakeDepth>,
    /// Depth images per second (each topic).
    pub depth_rate: f64,
}

/// A synthetic depth camera of the fake: the [`depth_pattern`] scene.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FakeDepth {
    /// Topic (the prefix is added).
    pub topic: String,
    /// `16UC1` (millimetres) or `32FC1` (metres).
    pub encoding: String,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
}

impl Default for FakeConfig {
    fn default() -> FakeConfig {
        let depth = RosConfig::default()
            .depth_topics
            .into_iter()
            .map(|d| FakeDepth { topic: d.topic, encoding: "16UC1".into(), width: 64, height: 48 })
            .collect();
        FakeConfig {
            node_name: "fake_baxter".into(),
            topic_prefix: String::new(),
            rate: 100.0,
            velocity_limited: false,
            speed_ratio: 0.3,
            start: PerArm { left: [0.0; DOF], right: [0.0; DOF] },
            object: true,
            object_position: 10.0,
            gripper_speed: 200.0,
            command_timeout: 0.2,
            depth,
            depth_rate: 10.0,
        }
    }
}

/// The synthetic scene, millimetres, row-major: a table at 1000 mm, a garment at 800 mm over
/// the middle half of the image, and no reading (0) in the first column.
pub fn depth_pattern(width: u32, height: u32) -> Vec<u16> {
    let (w, h) = (width as usize, height as usize);
    let mut out = Vec::with_capacity(w * h);
    for v in 0..h {
        for u in 0..w {
            let inside = (w / 4..3 * w / 4).contains(&u) && (h / 4..3 * h / 4).contains(&v);
            out.push(if u == 0 {
                0
            } else if inside {
                800
            } else {
                1000
            });
        }
    }
    out
}

/// A failure-injection switch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Switch {
    /// Stop publishing all state (the node stays connected).
    Freeze,
    /// Publish state again.
    Resume,
    /// Whether a closing gripper meets an object.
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

impl Switch {
    /// Parses `freeze`, `resume`, `object present`, `object absent`, `disable`, `estop`, `enable`,
    /// `exit`.
    pub fn parse(line: &str) -> Result<Switch, String> {
        match line.split_whitespace().collect::<Vec<_>>().as_slice() {
            ["freeze"] => Ok(Switch::Freeze),
            ["resume"] => Ok(Switch::Resume),
            ["object", "present"] => Ok(Switch::Object(true)),
            ["object", "absent"] => Ok(Switch::Object(false)),
            ["disable"] => Ok(Switch::Disable),
            ["estop"] => Ok(Switch::Estop),
            ["enable"] => Ok(Switch::Enable),
            ["exit"] => Ok(Switch::Exit),
            _ => Err(format!(
                "unknown switch {line:?}; use `freeze`, `resume`, `object present`, `object absent`, `disable`, \
                 `estop`, `enable` or `exit`"
            )),
        }
    }
}

/// A command the fake received, as reported to the caller (the bin prints them as JSON lines).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Received {
    /// A `JointCommand`.
    Joint {
        /// Seconds since the fake started.
        t: f64,
        /// The topic's arm.
        arm: Arm,
        /// The command's mode.
        mode: i32,
        /// Joint names.
        names: Vec<String>,
        /// Positions.
        command: Vec<f64>,
        /// Whether the fake obeyed it (position mode, this arm's joints, finite).
        accepted: bool,
    },
    /// A `std_msgs/Float64` on `set_speed_ratio`.
    SpeedRatio {
        /// Seconds since the fake started.
        t: f64,
        /// The topic's arm.
        arm: Arm,
        /// The ratio.
        ratio: f64,
        /// Whether the fake obeyed it (in (0, 1]).
        accepted: bool,
    },
    /// An `EndEffectorCommand`.
    Gripper {
        /// Seconds since the fake started.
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
        /// Whether the fake obeyed it.
        accepted: bool,
    },
}

#[derive(Debug, Clone)]
struct ArmSim {
    speed_ratio: f64,
    position: Joints,
    target: Joints,
    last_command: Option<Instant>,
}

#[derive(Debug, Clone)]
struct GripperSim {
    position: f64,
    target: f64,
    moving: bool,
    gripping: bool,
    missed: bool,
    calibrated: bool,
    command: String,
    sender: String,
    sequence: u32,
}

#[derive(Debug)]
struct World {
    arms: PerArm<ArmSim>,
    grippers: PerArm<GripperSim>,
    frozen: bool,
    object: bool,
    /// What `/robot/state` says; a robot that is not enabled obeys no command.
    robot: AssemblyState,
}

/// Baxter's `/robot/state` when enabled and no e-stop is asserted.
fn enabled_state() -> AssemblyState {
    AssemblyState {
        ready: true,
        enabled: true,
        stopped: false,
        error: false,
        estop_button: AssemblyState::ESTOP_BUTTON_UNPRESSED,
        estop_source: AssemblyState::ESTOP_SOURCE_NONE,
    }
}

fn lock_world(w: &Mutex<World>) -> MutexGuard<'_, World> {
    w.lock().unwrap_or_else(|p| p.into_inner())
}

fn on_joint_command(world: &mut World, arm: Arm, m: &JointCommand) -> bool {
    let names = joint_names(arm);
    let valid = world.robot.enabled
        && m.mode == JointCommand::POSITION_MODE
        && m.names.len() == m.command.len()
        && m.command.iter().all(|x| x.is_finite())
        && m.names.iter().all(|n| names.contains(n));
    if valid {
        let a = world.arms.get_mut(arm);
        for (n, x) in m.names.iter().zip(&m.command) {
            if let Some(i) = names.iter().position(|k| k == n) {
                a.target[i] = *x;
            }
        }
        a.last_command = Some(Instant::now());
    }
    valid
}

fn on_gripper_command(world: &mut World, arm: Arm, m: &EndEffectorCommand) -> bool {
    // Baxter only obeys commands addressed to the mounted gripper's id.
    if m.id != ELECTRIC_GRIPPER_ID || !world.robot.enabled {
        return false;
    }
    let g = world.grippers.get_mut(arm);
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
        }
        g.missed = false;
        g.target = t;
        g.moving = (t - g.position).abs() > 1e-9;
    }
    g.command = m.command.clone();
    g.sender = m.sender.clone();
    g.sequence = m.sequence;
    true
}

fn step(world: &mut World, dt: f64, config: &FakeConfig) {
    let object = world.object;
    let enabled = world.robot.enabled;
    for arm in Arm::BOTH {
        let a = world.arms.get_mut(arm);
        // Disabled, the motors stop where they are (Baxter's arms would sag a little).
        if !enabled || a.last_command.is_some_and(|t| t.elapsed().as_secs_f64() > config.command_timeout) {
            a.target = a.position;
            a.last_command = None;
        }
        for ((p, t), v) in a.position.iter_mut().zip(a.target).zip(BAXTER_VELOCITY_LIMITS) {
            let max = if config.velocity_limited { v * a.speed_ratio * dt } else { f64::INFINITY };
            *p += (t - *p).clamp(-max, max);
        }
        let g = world.grippers.get_mut(arm);
        if !enabled {
            g.target = g.position;
        }
        if g.moving {
            let d = g.target - g.position;
            let max = config.gripper_speed * dt;
            g.position += d.clamp(-max, max);
            if d < 0.0 && object && g.position <= config.object_position && g.target < config.object_position {
                g.position = config.object_position;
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
fn joint_state(world: &World) -> JointState {
    let mut joints: Vec<(String, f64)> =
        vec![("head_nod".into(), 0.0), ("head_pan".into(), 0.0), ("torso_t0".into(), 0.0)];
    for arm in Arm::BOTH {
        for (i, s) in JOINT_SUFFIXES.iter().enumerate() {
            joints.push((format!("{}_{s}", arm.name()), world.arms.get(arm).position[i]));
        }
    }
    joints.sort_by(|a, b| a.0.cmp(&b.0));
    JointState {
        velocity: vec![0.0; joints.len()],
        effort: vec![0.0; joints.len()],
        name: joints.iter().map(|j| j.0.clone()).collect(),
        position: joints.iter().map(|j| j.1).collect(),
        ..JointState::default()
    }
}

fn gripper_state(g: &GripperSim, now: rosrust::Time) -> EndEffectorState {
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

fn depth_image(d: &FakeDepth) -> Image {
    let pattern = depth_pattern(d.width, d.height);
    let (data, bytes) = if d.encoding == "32FC1" {
        let data = pattern
            .iter()
            .flat_map(|&mm| (if mm == 0 { f32::NAN } else { f32::from(mm) / 1000.0 }).to_le_bytes())
            .collect();
        (data, 4)
    } else {
        (pattern.iter().flat_map(|mm| mm.to_le_bytes()).collect(), 2)
    };
    Image {
        height: d.height,
        width: d.width,
        encoding: d.encoding.clone(),
        is_bigendian: 0,
        step: d.width * bytes,
        data,
        ..Image::default()
    }
}

/// Runs the fake Baxter until an [`Switch::Exit`] arrives on `switches` (or its sender is
/// dropped), calling `report` for every command received. The ROS master comes from
/// `ROS_MASTER_URI`, as for any node.
pub fn run(
    config: FakeConfig,
    switches: Receiver<Switch>,
    report: impl Fn(&Received) + Send + Sync + 'static,
) -> Result<(), String> {
    if !(config.rate.is_finite() && config.rate >= 1.0 && config.depth_rate.is_finite() && config.depth_rate >= 0.0) {
        return Err(format!("rate {} Hz must be >= 1 and depth rate {} Hz >= 0", config.rate, config.depth_rate));
    }
    for d in &config.depth {
        if !matches!(d.encoding.as_str(), "16UC1" | "32FC1") || d.width == 0 || d.height == 0 {
            return Err(format!("depth topic {}: encoding must be 16UC1 or 32FC1 and the size non-zero", d.topic));
        }
    }
    let ros = Ros::new(&config.node_name).map_err(|e| format!("cannot reach the ROS master: {e}"))?;
    let p = config.topic_prefix.trim_end_matches('/').to_string();
    let ros_config = RosConfig::default().with_topic_prefix(&p);
    let gripper = GripperSim {
        position: 100.0,
        target: 100.0,
        moving: false,
        gripping: false,
        missed: false,
        calibrated: true,
        command: String::new(),
        sender: String::new(),
        sequence: 0,
    };
    let arm = |j: Joints| ArmSim { speed_ratio: config.speed_ratio, position: j, target: j, last_command: None };
    let world = Arc::new(Mutex::new(World {
        arms: PerArm { left: arm(config.start.left), right: arm(config.start.right) },
        grippers: PerArm { left: gripper.clone(), right: gripper },
        frozen: false,
        object: config.object,
        robot: enabled_state(),
    }));
    let report = Arc::new(report);
    let started = Instant::now();
    let fail = |e: rosrust::error::Error| e.to_string();

    let mut subs = Vec::new();
    for a in Arm::BOTH {
        let (w, r) = (Arc::clone(&world), Arc::clone(&report));
        let topic = RosConfig::arm_topic(&ros_config.joint_command_topic, a);
        subs.push(
            ros.subscribe::<JointCommand, _>(&topic, 16, move |m| {
                let accepted = on_joint_command(&mut lock_world(&w), a, &m);
                r(&Received::Joint {
                    t: started.elapsed().as_secs_f64(),
                    arm: a,
                    mode: m.mode,
                    names: m.names,
                    command: m.command,
                    accepted,
                });
            })
            .map_err(fail)?,
        );
        let (w, r) = (Arc::clone(&world), Arc::clone(&report));
        let topic = RosConfig::arm_topic(&ros_config.speed_ratio_topic, a);
        subs.push(
            ros.subscribe::<std_msgs::Float64, _>(&topic, 4, move |m| {
                let accepted = m.data.is_finite() && m.data > 0.0 && m.data <= 1.0;
                if accepted {
                    lock_world(&w).arms.get_mut(a).speed_ratio = m.data;
                }
                r(&Received::SpeedRatio { t: started.elapsed().as_secs_f64(), arm: a, ratio: m.data, accepted });
            })
            .map_err(fail)?,
        );
        let (w, r) = (Arc::clone(&world), Arc::clone(&report));
        let topic = RosConfig::arm_topic(&ros_config.gripper_command_topic, a);
        subs.push(
            ros.subscribe::<EndEffectorCommand, _>(&topic, 16, move |m| {
                let accepted = on_gripper_command(&mut lock_world(&w), a, &m);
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
            .map_err(fail)?,
        );
    }
    let (control_tx, control_rx): (Sender<Switch>, Receiver<Switch>) = std::sync::mpsc::channel();
    let control = {
        let tx = Mutex::new(control_tx);
        ros.subscribe::<std_msgs::String, _>(&format!("{p}/fake_baxter/control"), 4, move |m| {
            if let Ok(s) = Switch::parse(&m.data) {
                let _ = tx.lock().unwrap_or_else(|p| p.into_inner()).send(s);
            }
        })
        .map_err(fail)?
    };
    subs.push(control);

    let joint_pub = ros.publish::<JointState>(&ros_config.joint_states_topic, 4).map_err(fail)?;
    let robot_pub = ros.publish::<AssemblyState>(&ros_config.robot_state_topic, 4).map_err(fail)?;
    let gripper_pubs = PerArm {
        left: ros
            .publish::<EndEffectorState>(&RosConfig::arm_topic(&ros_config.gripper_state_topic, Arm::Left), 4)
            .map_err(fail)?,
        right: ros
            .publish::<EndEffectorState>(&RosConfig::arm_topic(&ros_config.gripper_state_topic, Arm::Right), 4)
            .map_err(fail)?,
    };
    let depth_pubs = config
        .depth
        .iter()
        .map(|d| Ok((ros.publish::<Image>(&format!("{p}{}", d.topic), 1).map_err(fail)?, depth_image(d))))
        .collect::<Result<Vec<_>, String>>()?;

    let period = Duration::from_secs_f64(1.0 / config.rate);
    let depth_every =
        if config.depth_rate > 0.0 { (config.rate / config.depth_rate).round().max(1.0) as u64 } else { 0 };
    let mut next = Instant::now();
    let mut tick: u64 = 0;
    loop {
        // Switches from the caller or the control topic, waiting out the rest of the period.
        let wait = next.saturating_duration_since(Instant::now());
        let switch = match switches.recv_timeout(wait) {
            Ok(s) => Some(s),
            Err(RecvTimeoutError::Timeout) => control_rx.try_recv().ok(),
            Err(RecvTimeoutError::Disconnected) => Some(Switch::Exit),
        };
        if let Some(s) = switch {
            let mut w = lock_world(&world);
            match s {
                Switch::Freeze => w.frozen = true,
                Switch::Resume => w.frozen = false,
                Switch::Object(present) => w.object = present,
                Switch::Disable => w.robot = AssemblyState { ready: false, enabled: false, ..w.robot.clone() },
                Switch::Estop => {
                    w.robot = AssemblyState {
                        ready: false,
                        enabled: false,
                        stopped: true,
                        error: false,
                        estop_button: AssemblyState::ESTOP_BUTTON_PRESSED,
                        estop_source: AssemblyState::ESTOP_SOURCE_USER,
                    }
                }
                Switch::Enable => w.robot = enabled_state(),
                Switch::Exit => return Ok(()),
            }
            continue;
        }
        next += period;
        tick += 1;
        let (js, gs, rs, frozen) = {
            let mut w = lock_world(&world);
            step(&mut w, period.as_secs_f64(), &config);
            let now = ros.now();
            (
                joint_state(&w),
                PerArm { left: gripper_state(&w.grippers.left, now), right: gripper_state(&w.grippers.right, now) },
                w.robot.clone(),
                w.frozen,
            )
        };
        if frozen {
            continue;
        }
        // A subscriber that went away is not the fake's failure: keep publishing to the others.
        let _ = joint_pub.send(js);
        let _ = robot_pub.send(rs);
        let _ = gripper_pubs.left.send(gs.left);
        let _ = gripper_pubs.right.send(gs.right);
        if depth_every > 0 && tick.is_multiple_of(depth_every) {
            for (publisher, image) in &depth_pubs {
                let _ = publisher.send(image.clone());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn world_at(j: f64) -> World {
        let g = GripperSim {
            position: 100.0,
            target: 100.0,
            moving: false,
            gripping: false,
            missed: false,
            calibrated: true,
            command: String::new(),
            sender: String::new(),
            sequence: 0,
        };
        let a = ArmSim { speed_ratio: 1.0, position: [j; DOF], target: [j; DOF], last_command: None };
        World {
            arms: PerArm { left: a.clone(), right: a },
            grippers: PerArm { left: g.clone(), right: g },
            frozen: false,
            object: true,
            robot: enabled_state(),
        }
    }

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
        let mut w = world_at(0.0);
        let config = FakeConfig { velocity_limited: true, ..FakeConfig::default() };
        let mut cmd = super::super::convert::joint_command(Arm::Left, &[1.0; DOF]);
        assert!(on_joint_command(&mut w, Arm::Left, &cmd));
        step(&mut w, 0.1, &config);
        let expected = [0.15, 0.15, 0.15, 0.15, 0.4, 0.4, 0.4];
        w.arms.left.speed_ratio = 0.5;
        step(&mut w, 0.1, &config);
        let expected = expected.map(|x| 1.5 * x);
        assert!((0..DOF).all(|i| (w.arms.left.position[i] - expected[i]).abs() < 1e-12), "{:?}", w.arms.left.position);
        assert_eq!(w.arms.right.position, [0.0; DOF]);
        cmd.mode = JointCommand::VELOCITY_MODE;
        assert!(!on_joint_command(&mut w, Arm::Left, &cmd));
        let wrong_arm = super::super::convert::joint_command(Arm::Right, &[1.0; DOF]);
        assert!(!on_joint_command(&mut w, Arm::Left, &wrong_arm));
    }

    #[test]
    fn commands_stop_after_the_timeout() {
        let mut w = world_at(0.0);
        let config = FakeConfig { velocity_limited: true, command_timeout: 0.0, ..FakeConfig::default() };
        assert!(on_joint_command(&mut w, Arm::Left, &super::super::convert::joint_command(Arm::Left, &[1.0; DOF])));
        std::thread::sleep(Duration::from_millis(2));
        step(&mut w, 0.1, &config);
        assert_eq!(w.arms.left.position, [0.0; DOF]);
    }

    #[test]
    fn grippers_close_on_an_object_or_miss() {
        let config = FakeConfig::default();
        let mut w = world_at(0.0);
        assert!(on_gripper_command(&mut w, Arm::Left, &go(0.0, 1)));
        for _ in 0..100 {
            step(&mut w, 0.01, &config);
        }
        let g = &w.grippers.left;
        assert!(g.gripping && !g.moving && !g.missed && g.position == 10.0 && g.sequence == 1);
        w.object = false;
        assert!(on_gripper_command(&mut w, Arm::Right, &go(0.0, 2)));
        for _ in 0..100 {
            step(&mut w, 0.01, &config);
        }
        let g = &w.grippers.right;
        assert!(!g.gripping && !g.moving && g.missed && g.position == 0.0);
        assert!(on_gripper_command(&mut w, Arm::Right, &go(100.0, 3)));
        assert!(!w.grippers.right.missed && w.grippers.right.moving);
        let wrong_id = EndEffectorCommand { id: 7, ..go(0.0, 4) };
        assert!(!on_gripper_command(&mut w, Arm::Right, &wrong_id));
        assert_eq!(w.grippers.right.sequence, 3);
    }

    #[test]
    fn joint_states_are_sorted_by_name_like_baxters() {
        let js = joint_state(&world_at(0.5));
        let mut sorted = js.name.clone();
        sorted.sort();
        assert_eq!(js.name, sorted);
        assert_eq!(js.name.len(), 17);
        assert_eq!(super::super::convert::arm_positions(&js, Arm::Right).unwrap(), Some([0.5; DOF]));
    }

    #[test]
    fn switches_parse() {
        assert_eq!(Switch::parse(" object  absent "), Ok(Switch::Object(false)));
        assert_eq!(Switch::parse("freeze"), Ok(Switch::Freeze));
        assert!(Switch::parse("explode").unwrap_err().contains("freeze"));
        let p = depth_pattern(8, 4);
        assert_eq!(&p[..8], &[0, 1000, 1000, 1000, 1000, 1000, 1000, 1000]);
        assert_eq!(&p[8..16], &[0, 1000, 800, 800, 800, 800, 1000, 1000]);
    }
}
