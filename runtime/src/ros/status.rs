//! [`status`]: whether drape could run on the robot now, as an operator checks before a run (the
//! master, `/robot/state`, the joint and gripper states, the command topics' listeners, the depth
//! cameras), without moving anything.

use std::net::{TcpStream, ToSocketAddrs};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use drape_core::Arm;
use rosrust::Subscriber;
use rosrust::api::Ros;
use serde::Serialize;

use super::config::{ConfigError, RosConfig};
use super::convert::{self, GripperReport, RobotEnable};
use super::msg::baxter_core_msgs::{AssemblyState, EndEffectorState};
use super::msg::sensor_msgs::{Image, JointState};

/// What [`status`] found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobotStatus {
    /// `ROS_MASTER_URI` as resolved.
    pub master: String,
    /// Whether the master answered.
    pub master_reachable: bool,
    /// How long the topics were listened to, seconds.
    pub listened_s: f64,
    /// The last `/robot/state`, if one arrived.
    pub robot: Option<RobotEnable>,
    /// The state and camera topics, with their rates.
    pub topics: Vec<TopicStatus>,
    /// The command topics and whether the robot listens to them.
    pub commands: Vec<CommandTopic>,
    /// Everything that stops a run, with what to do; empty when drape can run.
    pub problems: Vec<String>,
    /// What does not stop a run but is worth knowing (a non-fatal robot error, a camera missing
    /// from the ros config).
    pub warnings: Vec<String>,
}

impl RobotStatus {
    /// Whether drape could run now.
    pub fn ready(&self) -> bool {
        self.problems.is_empty()
    }
}

/// A topic drape reads.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TopicStatus {
    /// What it carries, e.g. `robot state`, `left gripper`, `shape camera`.
    pub what: String,
    /// The topic.
    pub topic: String,
    /// Messages received while listening.
    pub messages: usize,
    /// Their rate, Hz (`None` with fewer than two).
    pub rate_hz: Option<f64>,
    /// Seconds since the last one, at the end of the listening.
    pub age_s: Option<f64>,
    /// What the last message said, in a few words (joints of both arms, a gripper's position,
    /// an image's size and encoding) or why it cannot be used.
    pub last: Option<String>,
}

/// A topic drape commands on.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct CommandTopic {
    /// The topic.
    pub topic: String,
    /// The nodes subscribed to it (the robot's, when it listens).
    pub subscribers: Vec<String>,
}

/// How long [`status`] waits for the master's TCP port before it calls the master unreachable.
const MASTER_PROBE: Duration = Duration::from_secs(2);

#[derive(Default)]
struct Counter {
    messages: usize,
    first: Option<Instant>,
    last: Option<Instant>,
    summary: Option<String>,
    robot: Option<RobotEnable>,
}

impl Counter {
    fn hit(&mut self, summary: String) {
        let now = Instant::now();
        self.messages += 1;
        self.first.get_or_insert(now);
        self.last = Some(now);
        self.summary = Some(summary);
    }
}

type Shared = Arc<Mutex<Counter>>;

fn counter(c: &Shared) -> std::sync::MutexGuard<'_, Counter> {
    c.lock().unwrap_or_else(|p| p.into_inner())
}

/// Listens to the robot's topics for `listen` and reports what it found. Nothing is published;
/// the only node drape registers is `<node_name>_status`. A configuration that cannot work is an
/// error; everything else (no master, a disabled robot, a silent camera) is in the report.
pub fn status(config: &RosConfig, listen: Duration) -> Result<RobotStatus, ConfigError> {
    config.validate()?;
    let master = rosrust::api::resolve::master();
    let mut report = RobotStatus {
        master: master.clone(),
        master_reachable: false,
        listened_s: 0.0,
        robot: None,
        topics: Vec::new(),
        commands: Vec::new(),
        problems: Vec::new(),
        warnings: Vec::new(),
    };
    let unreachable = |why: String| {
        format!(
            "cannot reach the ROS master at {master}: {why}; start `roscore` or set ROS_MASTER_URI (and ROS_IP or ROS_HOSTNAME)"
        )
    };
    // A host that is down would hold rosrust in the TCP timeout: probe the port first.
    if let Err(why) = probe(&master) {
        report.problems.push(unreachable(why));
        return Ok(report);
    }
    let ros = match Ros::new(&format!("{}_status", config.node_name)) {
        Ok(r) => r,
        Err(e) => {
            report.problems.push(unreachable(e.to_string()));
            return Ok(report);
        }
    };
    let system = match ros.state() {
        Ok(s) => s,
        Err(e) => {
            report.problems.push(unreachable(e.to_string()));
            return Ok(report);
        }
    };
    report.master_reachable = true;

    let mut listening: Vec<(String, String, Shared, Subscriber)> = Vec::new();
    let mut watch =
        |what: String, topic: String, subscribe: &dyn Fn(&Ros, &str, Shared) -> rosrust::error::Result<Subscriber>| {
            let shared = Shared::default();
            match subscribe(&ros, &topic, Arc::clone(&shared)) {
                Ok(sub) => listening.push((what, topic, shared, sub)),
                Err(e) => report.problems.push(format!("cannot subscribe to {topic}: {e}")),
            }
        };
    watch("robot state".into(), config.robot_state_topic.clone(), &|ros, topic, c| {
        ros.subscribe::<AssemblyState, _>(topic, 4, move |m| {
            let r = RobotEnable::from_msg(&m);
            let mut g = counter(&c);
            g.hit(match r.refusal() {
                None => "enabled".into(),
                Some(_) if r.stopped => "e-stopped".into(),
                Some(_) => "disabled".into(),
            });
            g.robot = Some(r);
        })
    });
    watch("joint states".into(), config.joint_states_topic.clone(), &|ros, topic, c| {
        ros.subscribe::<JointState, _>(topic, 4, move |m| {
            let arms: Vec<&str> = Arm::BOTH
                .iter()
                .filter(|a| matches!(convert::arm_positions(&m, **a), Ok(Some(_))))
                .map(|a| a.name())
                .collect();
            let summary = match Arm::BOTH.iter().find_map(|a| convert::arm_positions(&m, *a).err()) {
                Some(bad) => format!("malformed: {bad}"),
                None if arms.is_empty() => "neither arm's joints".into(),
                None => format!("{} arm joints", arms.join(" and ")),
            };
            counter(&c).hit(summary);
        })
    });
    for arm in Arm::BOTH {
        watch(format!("{arm} gripper"), RosConfig::arm_topic(&config.gripper_state_topic, arm), &|ros, topic, c| {
            ros.subscribe::<EndEffectorState, _>(topic, 4, move |m| {
                let summary = match GripperReport::from_msg(&m) {
                    Ok(g) if g.error => format!("error state at {:.0}%", g.position),
                    Ok(g) if g.calibrated == Some(false) => "not calibrated".into(),
                    Ok(g) => format!("at {:.0}%{}", g.position, if g.gripping { ", gripping" } else { "" }),
                    Err(e) => format!("malformed: {e}"),
                };
                counter(&c).hit(summary);
            })
        });
    }
    for d in &config.depth_topics {
        let camera = d.camera;
        watch(format!("{camera:?} camera").to_lowercase(), d.topic.clone(), &move |ros, topic, c| {
            ros.subscribe::<Image, _>(topic, 1, move |m| {
                let summary = match convert::depth_frame(&m, camera) {
                    Ok(f) => format!("{} x {} {}", f.width, f.height, m.encoding),
                    Err(e) => format!("unusable: {e}"),
                };
                counter(&c).hit(summary);
            })
        });
    }

    let started = Instant::now();
    std::thread::sleep(listen);
    report.listened_s = started.elapsed().as_secs_f64();
    let end = Instant::now();
    for (what, topic, shared, _sub) in &listening {
        let c = counter(shared);
        let rate_hz = match (c.first, c.last) {
            (Some(f), Some(l)) if c.messages >= 2 && l > f => {
                Some((c.messages - 1) as f64 / l.duration_since(f).as_secs_f64())
            }
            _ => None,
        };
        let age_s = c.last.map(|l| end.duration_since(l).as_secs_f64());
        if c.messages == 0 {
            report.problems.push(format!("nothing on {topic} ({what}) in {:.1} s", report.listened_s));
        } else if c.summary.as_deref().is_some_and(|s| s.starts_with("malformed") || s.starts_with("unusable")) {
            report.problems.push(format!("{topic} ({what}): {}", c.summary.as_deref().unwrap_or_default()));
        } else if what.ends_with("gripper")
            && c.summary.as_deref().is_some_and(|s| s.starts_with("error") || s == "not calibrated")
        {
            report.problems.push(format!(
                "the {what} is in an {}; reset and calibrate it (baxter_interface `Gripper.reset()`, `calibrate()`)",
                c.summary.as_deref().unwrap_or_default()
            ));
        } else if what == "joint states" && c.summary.as_deref() != Some("left and right arm joints") {
            report.problems.push(format!("{topic}: {}", c.summary.as_deref().unwrap_or_default()));
        }
        if what == "robot state" {
            report.robot = c.robot;
            if let Some(r) = c.robot {
                if let Some(why) = r.refusal() {
                    report.problems.push(format!("the robot cannot move: {why}"));
                } else if r.error {
                    report.warnings.push("the robot reports an error while enabled (non-fatal on Baxter)".into());
                }
            }
        }
        report.topics.push(TopicStatus {
            what: what.clone(),
            topic: topic.clone(),
            messages: c.messages,
            rate_hz,
            age_s,
            last: c.summary.clone(),
        });
    }

    let mut command_topics = Vec::new();
    for arm in Arm::BOTH {
        command_topics.push(RosConfig::arm_topic(&config.joint_command_topic, arm));
        command_topics.push(RosConfig::arm_topic(&config.gripper_command_topic, arm));
    }
    for topic in command_topics {
        let subscribers: Vec<String> =
            system.subscribers.iter().find(|t| t.name == topic).map(|t| t.connections.clone()).unwrap_or_default();
        if subscribers.is_empty() {
            report.problems.push(format!("nobody subscribes {topic}: the robot would not hear drape's commands"));
        }
        report.commands.push(CommandTopic { topic, subscribers });
    }
    for role in [drape_robot::CameraRole::Shape, drape_robot::CameraRole::Configuration] {
        if config.depth_topic(role).is_none() {
            report.warnings.push(format!("no depth topic for the {role:?} camera in the ros config"));
        }
    }
    Ok(report)
}

/// Whether something accepts TCP connections at the master URI's host and port.
fn probe(uri: &str) -> Result<(), String> {
    let hostport = uri.trim_start_matches("http://").trim_end_matches('/');
    let addr = hostport
        .to_socket_addrs()
        .map_err(|e| format!("cannot resolve {hostport}: {e}"))?
        .next()
        .ok_or_else(|| format!("{hostport} resolves to no address"))?;
    TcpStream::connect_timeout(&addr, MASTER_PROBE).map(|_| ()).map_err(|e| format!("nothing answers at {addr} ({e})"))
}
