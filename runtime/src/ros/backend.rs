//! [`RosBackend`]: the [`RobotBackend`] of the real Baxter.

use drape_robot::Joints;
use std::net::{TcpStream, ToSocketAddrs};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use drape_compiler::plan::{GripperCommand, PerArm, Trajectory};
use drape_core::Arm;
use drape_robot::CameraRole;
use rosrust::api::Ros;
use rosrust::{Publisher, Subscriber};

use super::config::{ConfigError, RosConfig};
use super::convert::{self, GripperReport, RobotEnable};
use super::msg::baxter_core_msgs::{AssemblyState, EndEffectorCommand, JointCommand};
use super::msg::sensor_msgs::{Image, JointState};
use super::msg::std_msgs::Float64;
use crate::backend::{BackendError, CameraFrame, GripperState, RobotBackend, RobotState, Tolerances};

/// Why [`RosBackend::connect`] failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConnectError {
    /// The configuration cannot work.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The ROS master could not be reached or refused a registration.
    #[error(
        "cannot reach the ROS master at {uri}: {message}; start `roscore` or set ROS_MASTER_URI (and ROS_IP or ROS_HOSTNAME)"
    )]
    Master {
        /// `ROS_MASTER_URI` as resolved.
        uri: String,
        /// rosrust's message.
        message: String,
    },
    /// The robot did not show up in time.
    #[error("no robot after {seconds:.1} s: {missing}; is Baxter (or the fake Baxter) running and enabled?")]
    NoRobot {
        /// What is missing: the topics with no state, the command topics nobody listens to.
        missing: String,
        /// The connect timeout.
        seconds: f64,
    },
}

/// A value with the local time it arrived and the robot's time stamp.
#[derive(Debug, Clone)]
struct Stamped<T> {
    value: T,
    received: Instant,
    stamp: f64,
}

/// What the subscriptions and the master watchdog write, and the backend reads.
#[derive(Debug)]
struct Shared {
    joints: PerArm<Option<Stamped<Joints>>>,
    grippers: PerArm<Option<Stamped<GripperReport>>>,
    robot: Option<Stamped<RobotEnable>>,
    depth: Vec<(CameraRole, Stamped<Result<CameraFrame, String>>)>,
    /// The last malformed state message, reported once as a disconnection.
    bad_state: Option<String>,
    /// When the master last answered, and its last error.
    master_ok: Option<Instant>,
    master_error: Option<String>,
}

impl Default for Shared {
    fn default() -> Shared {
        Shared {
            joints: PerArm { left: None, right: None },
            grippers: PerArm { left: None, right: None },
            robot: None,
            depth: Vec::new(),
            bad_state: None,
            master_ok: None,
            master_error: None,
        }
    }
}

type State = Arc<(Mutex<Shared>, Condvar)>;

fn lock(state: &State) -> MutexGuard<'_, Shared> {
    // A callback that panicked while holding the lock leaves plain data behind; keep reading it.
    state.0.lock().unwrap_or_else(|p| p.into_inner())
}

/// The real Baxter over ROS 1, with rosrust.
///
/// * joints: `baxter_core_msgs/JointCommand` in `POSITION_MODE` with Baxter's joint names,
///   streamed at [`RosConfig::command_rate`] (100 Hz by default; Baxter needs at least 5 Hz)
///   along the trajectory's timing, interpolated linearly in joint space between waypoints,
///   then holding the last point until the measured joints are within `Tolerances::joint`;
/// * grippers: `baxter_core_msgs/EndEffectorCommand` `go` with `{"position": 0}` (close) or
///   `{"position": 100}` (open), addressed to the id the gripper reports, as `baxter_interface`
///   commands Baxter's electric gripper;
/// * state: `/robot/joint_states` by joint name and each gripper's `EndEffectorState`;
/// * depth: a `sensor_msgs/Image` topic per camera (`16UC1` millimetres or `32FC1` metres);
/// * safety: nothing is sent unless `/robot/state` (`AssemblyState`, no older than
///   [`RosConfig::robot_state_max_age`]) says enabled and not e-stopped
///   ([`BackendError::NotEnabled`]: a motion or gripper command stops, and nothing more is sent);
///   state older than the allowed age is [`BackendError::Stale`] (or
///   [`BackendError::Disconnected`] when the publishing node is gone), a master that stops
///   answering for [`RosConfig::master_timeout`] is [`BackendError::Disconnected`], and every
///   failure while moving commands the measured position before returning.
pub struct RosBackend {
    config: RosConfig,
    ros: Arc<Ros>,
    state: State,
    joint_pubs: PerArm<Publisher<JointCommand>>,
    gripper_pubs: PerArm<Publisher<EndEffectorCommand>>,
    // Kept for their registrations (and the latched speed ratio).
    _speed_pubs: Vec<Publisher<Float64>>,
    joint_sub: Subscriber,
    _subs: Vec<Subscriber>,
    sequence: u32,
    stop: Arc<AtomicBool>,
    watchdog: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for RosBackend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RosBackend").field("config", &self.config).field("node", &self.ros.name()).finish()
    }
}

fn master_error(e: impl std::fmt::Display) -> ConnectError {
    ConnectError::Master { uri: rosrust::api::resolve::master(), message: e.to_string() }
}

impl RosBackend {
    /// Connects to the ROS master, subscribes to the robot's state, advertises the command
    /// topics, and waits (up to [`RosConfig::connect_timeout`]) until both arms and both
    /// grippers have reported and the robot listens to every command topic.
    pub fn connect(config: RosConfig) -> Result<RosBackend, ConnectError> {
        config.validate()?;
        let ros = Arc::new(Ros::new(&config.node_name).map_err(master_error)?);
        let state: State =
            Arc::new((Mutex::new(Shared { master_ok: Some(Instant::now()), ..Shared::default() }), Condvar::new()));

        let joint_sub = {
            let state = Arc::clone(&state);
            ros.subscribe::<JointState, _>(&config.joint_states_topic, 4, move |m| on_joint_state(&state, &m))
                .map_err(master_error)?
        };
        let mut subs = Vec::new();
        for arm in Arm::BOTH {
            let s = Arc::clone(&state);
            let topic = RosConfig::arm_topic(&config.gripper_state_topic, arm);
            subs.push(
                ros.subscribe::<super::msg::baxter_core_msgs::EndEffectorState, _>(&topic, 4, move |m| {
                    let mut g = lock(&s);
                    match GripperReport::from_msg(&m) {
                        Ok(value) => {
                            *g.grippers.get_mut(arm) =
                                Some(Stamped { value, received: Instant::now(), stamp: convert::seconds(m.timestamp) })
                        }
                        Err(e) => g.bad_state = Some(e),
                    }
                    s.1.notify_all();
                })
                .map_err(master_error)?,
            );
        }
        {
            let s = Arc::clone(&state);
            subs.push(
                ros.subscribe::<AssemblyState, _>(&config.robot_state_topic, 4, move |m| {
                    let value = RobotEnable::from_msg(&m);
                    lock(&s).robot = Some(Stamped { value, received: Instant::now(), stamp: 0.0 });
                    s.1.notify_all();
                })
                .map_err(master_error)?,
            );
        }
        for d in &config.depth_topics {
            let s = Arc::clone(&state);
            let camera = d.camera;
            subs.push(
                ros.subscribe::<Image, _>(&d.topic, 1, move |m| {
                    let frame = convert::depth_frame(&m, camera);
                    let stamped =
                        Stamped { value: frame, received: Instant::now(), stamp: convert::seconds(m.header.stamp) };
                    let mut g = lock(&s);
                    match g.depth.iter_mut().find(|(c, _)| *c == camera) {
                        Some(slot) => slot.1 = stamped,
                        None => g.depth.push((camera, stamped)),
                    }
                    s.1.notify_all();
                })
                .map_err(master_error)?,
            );
        }
        let advertise = |pattern: &str, arm| {
            ros.publish::<JointCommand>(&RosConfig::arm_topic(pattern, arm), 4).map_err(master_error)
        };
        let joint_pubs = PerArm {
            left: advertise(&config.joint_command_topic, Arm::Left)?,
            right: advertise(&config.joint_command_topic, Arm::Right)?,
        };
        let advertise = |arm| {
            ros.publish::<EndEffectorCommand>(&RosConfig::arm_topic(&config.gripper_command_topic, arm), 8)
                .map_err(master_error)
        };
        let gripper_pubs = PerArm { left: advertise(Arm::Left)?, right: advertise(Arm::Right)? };

        let deadline = Instant::now() + Duration::from_secs_f64(config.connect_timeout);
        loop {
            let missing = Self::missing(&config, &state, &joint_pubs, &gripper_pubs);
            if missing.is_empty() {
                break;
            }
            if Instant::now() >= deadline {
                return Err(ConnectError::NoRobot { missing: missing.join(", "), seconds: config.connect_timeout });
            }
            std::thread::sleep(Duration::from_millis(20));
        }

        // Continue the grippers' sequence numbers: a number a previous run used would look
        // echoed, i.e. handled, before the gripper has seen the new command.
        let sequence = {
            let g = lock(&state);
            Arm::BOTH
                .iter()
                .filter_map(|a| g.grippers.get(*a).as_ref())
                .map(|r| r.value.command_sequence)
                .max()
                .unwrap_or(0)
        };

        let mut speed_pubs = Vec::new();
        if let Some(ratio) = config.speed_ratio {
            for arm in Arm::BOTH {
                let mut p = ros
                    .publish::<Float64>(&RosConfig::arm_topic(&config.speed_ratio_topic, arm), 1)
                    .map_err(master_error)?;
                p.set_latching(true);
                p.send(Float64 { data: ratio }).map_err(master_error)?;
                speed_pubs.push(p);
            }
        }

        let stop = Arc::new(AtomicBool::new(false));
        let watchdog = {
            let (ros, state, stop) = (Arc::clone(&ros), Arc::clone(&state), Arc::clone(&stop));
            let period = Duration::from_secs_f64(config.master_check_period);
            std::thread::Builder::new()
                .name("drape-ros-master-watchdog".into())
                .spawn(move || {
                    while !stop.load(Ordering::Relaxed) {
                        // A cheap master call; a dead master refuses it at once, a hung one never
                        // answers, and then `master_ok` ages past the timeout.
                        let result = ros.topics();
                        let mut g = lock(&state);
                        match result {
                            Ok(_) => {
                                g.master_ok = Some(Instant::now());
                                g.master_error = None;
                            }
                            Err(e) => g.master_error = Some(e.to_string()),
                        }
                        drop(g);
                        std::thread::sleep(period);
                    }
                })
                .map_err(|e| master_error(format!("cannot start the master watchdog: {e}")))?
        };

        Ok(RosBackend {
            config,
            ros,
            state,
            joint_pubs,
            gripper_pubs,
            _speed_pubs: speed_pubs,
            joint_sub,
            _subs: subs,
            sequence,
            stop,
            watchdog: Some(watchdog),
        })
    }

    fn missing(
        config: &RosConfig,
        state: &State,
        joint_pubs: &PerArm<Publisher<JointCommand>>,
        gripper_pubs: &PerArm<Publisher<EndEffectorCommand>>,
    ) -> Vec<String> {
        let g = lock(state);
        let mut missing = Vec::new();
        if g.robot.is_none() {
            missing.push(format!("no state on {}", config.robot_state_topic));
        }
        for arm in Arm::BOTH {
            if g.joints.get(arm).is_none() {
                missing.push(format!("no {arm} arm joints on {}", config.joint_states_topic));
            }
            if g.grippers.get(arm).is_none() {
                missing.push(format!("no state on {}", RosConfig::arm_topic(&config.gripper_state_topic, arm)));
            }
        }
        for arm in Arm::BOTH {
            if joint_pubs.get(arm).subscriber_count() == 0 {
                missing.push(format!("nobody subscribes {}", RosConfig::arm_topic(&config.joint_command_topic, arm)));
            }
            if gripper_pubs.get(arm).subscriber_count() == 0 {
                missing.push(format!("nobody subscribes {}", RosConfig::arm_topic(&config.gripper_command_topic, arm)));
            }
        }
        missing
    }

    /// The configuration in use.
    pub fn config(&self) -> &RosConfig {
        &self.config
    }

    /// drape's node name on the master (e.g. `/drape`).
    pub fn node_name(&self) -> &str {
        self.ros.name()
    }

    /// The latest state, failing if the master is lost, a state message was malformed, or any
    /// part of the state is older than `max_age` seconds.
    fn fresh(&self, max_age: f64) -> Result<(RobotState, PerArm<GripperReport>), BackendError> {
        let g = lock(&self.state);
        let master_age = g.master_ok.map_or(f64::INFINITY, |t| t.elapsed().as_secs_f64());
        if master_age > self.config.master_timeout {
            let why = g.master_error.clone().unwrap_or_else(|| "it does not answer".into());
            return Err(BackendError::Disconnected(format!(
                "the ROS master has not answered for {master_age:.2} s ({why})"
            )));
        }
        if let Some(bad) = &g.bad_state {
            return Err(BackendError::Disconnected(format!("the robot sent a malformed state: {bad}")));
        }
        let (Some(jl), Some(jr), Some(gl), Some(gr)) =
            (&g.joints.left, &g.joints.right, &g.grippers.left, &g.grippers.right)
        else {
            return Err(BackendError::Disconnected("the robot's state has not arrived".into()));
        };
        let age = [jl.received, jr.received, gl.received, gr.received]
            .iter()
            .map(|t| t.elapsed().as_secs_f64())
            .fold(0.0, f64::max);
        if age > max_age {
            drop(g);
            if let Some(gone) = self.publisher_gone() {
                return Err(BackendError::Disconnected(gone));
            }
            return Err(BackendError::Stale { age, limit: max_age });
        }
        let state = RobotState {
            time: jl.stamp.max(jr.stamp),
            joints: PerArm { left: jl.value, right: jr.value },
            grippers: PerArm { left: gl.value.state(), right: gr.value.state() },
        };
        Ok((state, PerArm { left: gl.value.clone(), right: gr.value.clone() }))
    }

    /// Whether the robot may be commanded now: its last `/robot/state` is fresh and says enabled,
    /// not e-stopped ([`BackendError::NotEnabled`] otherwise, or [`BackendError::Stale`]).
    fn enabled(&self) -> Result<(), BackendError> {
        let g = lock(&self.state);
        let Some(robot) = &g.robot else {
            return Err(BackendError::NotEnabled(format!("no state on {} yet", self.config.robot_state_topic)));
        };
        let age = robot.received.elapsed().as_secs_f64();
        if age > self.config.robot_state_max_age {
            return Err(BackendError::Stale { age, limit: self.config.robot_state_max_age });
        }
        match robot.value.refusal() {
            Some(why) => Err(BackendError::NotEnabled(why)),
            None => Ok(()),
        }
    }

    /// When the joint states stopped: is the node that published them gone? A killed node
    /// stays registered with the master, so its address is probed directly.
    fn publisher_gone(&self) -> Option<String> {
        let topic = &self.config.joint_states_topic;
        let uris = self.joint_sub.publisher_uris();
        if uris.is_empty() {
            return Some(format!("no node publishes {topic} any more"));
        }
        let alive = uris.iter().any(|uri| {
            let hostport = uri.trim_start_matches("http://").trim_end_matches('/');
            hostport
                .to_socket_addrs()
                .ok()
                .and_then(|mut a| a.next())
                .is_some_and(|addr| TcpStream::connect_timeout(&addr, Duration::from_millis(200)).is_ok())
        });
        (!alive).then(|| format!("the node publishing {topic} is gone (nothing listens at {})", uris.join(", ")))
    }

    fn send_joints(&self, arm: Arm, joints: &Joints) -> Result<(), BackendError> {
        self.joint_pubs.get(arm).send(convert::joint_command(arm, joints)).map_err(|e| {
            BackendError::Disconnected(format!(
                "cannot publish on {}: {e}",
                RosConfig::arm_topic(&self.config.joint_command_topic, arm)
            ))
        })
    }

    /// Commands the measured position of both arms, best effort, and returns `err`.
    fn hold_and<T>(&mut self, err: BackendError) -> Result<T, BackendError> {
        let _ = self.hold();
        Err(err)
    }

    fn follow_inner(&mut self, trajectory: &Trajectory, tol: &Tolerances) -> Result<RobotState, BackendError> {
        let arms = trajectory.arms();
        let (first, last) = match (trajectory.points.first(), trajectory.points.last()) {
            (Some(f), Some(l)) if !arms.is_empty() => (f, l),
            _ => return self.fresh(tol.max_state_age).map(|s| s.0),
        };
        for (i, p) in trajectory.points.iter().enumerate() {
            let finite = arms.iter().all(|a| p.arm(*a).is_some_and(|q| q.joints.iter().all(|x| x.is_finite())));
            if !(finite && p.time.is_finite()) {
                return Err(BackendError::Unsupported {
                    backend: "ros",
                    what: format!("follow a trajectory whose waypoint {i} is not finite or misses an arm"),
                });
            }
        }
        let (start_state, _) = self.fresh(tol.max_state_age)?;
        self.enabled()?;
        let start_limit = self.config.start_tolerance.max(tol.joint);
        for &arm in &arms {
            let target = first.arm(arm).map(|p| p.joints).unwrap_or_default();
            let (joint, error) = convert::max_error(start_state.joints.get(arm), &target);
            if error > start_limit {
                // Nothing sent: position mode would jump to the first waypoint.
                return Err(BackendError::Tracking { arm, joint, error });
            }
        }

        let duration = trajectory.duration();
        let limit = duration + tol.settle_timeout;
        let period = Duration::from_secs_f64(1.0 / self.config.command_rate);
        let start = Instant::now();
        let mut tick = 0u32;
        loop {
            let t = start.elapsed().as_secs_f64();
            let (now, _) = match self.fresh(tol.max_state_age) {
                Ok(s) => s,
                Err(e) => return self.hold_and(e),
            };
            // Disabled or e-stopped mid-motion: the motors are off, so nothing more is sent (a
            // hold command would wait in the robot for a re-enable). A robot state gone stale
            // while the joints still report: hold where the arms are.
            match self.enabled() {
                Ok(()) => {}
                Err(e @ BackendError::NotEnabled(_)) => return Err(e),
                Err(e) => return self.hold_and(e),
            }
            let mut reached = t >= duration;
            for &arm in &arms {
                let Some(target) = convert::sample(trajectory, arm, t) else { continue };
                if let Err(e) = self.send_joints(arm, &target) {
                    return self.hold_and(e);
                }
                let measured = now.joints.get(arm);
                if let Some(path) = self.config.path_tolerance {
                    let (joint, error) = convert::max_error(measured, &target);
                    if error > path && t < duration {
                        return self.hold_and(BackendError::Tracking { arm, joint, error });
                    }
                }
                let end = last.arm(arm).map(|p| p.joints).unwrap_or(target);
                reached &= convert::max_error(measured, &end).1 <= tol.joint;
            }
            if reached {
                return Ok(now);
            }
            if t > limit {
                let (arm, joint, error) = arms
                    .iter()
                    .map(|&a| {
                        let end = last.arm(a).map(|p| p.joints).unwrap_or_default();
                        let (j, e) = convert::max_error(now.joints.get(a), &end);
                        (a, j, e)
                    })
                    .fold((arms[0], 0, 0.0), |m, x| if x.2 > m.2 { x } else { m });
                let what = format!(
                    "the {arm} arm reaching the trajectory's last waypoint (joint {joint} still {error:.3} rad off)"
                );
                return self.hold_and(BackendError::Timeout { what, seconds: limit });
            }
            tick += 1;
            // Absolute schedule, so a late tick does not slow the stream down.
            let next = start + period * tick;
            if let Some(wait) = next.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
    }

    fn gripper_inner(
        &mut self,
        arm: Arm,
        command: GripperCommand,
        tol: &Tolerances,
    ) -> Result<GripperState, BackendError> {
        let (_, reports) = self.fresh(tol.max_state_age)?;
        self.enabled()?;
        let report = reports.get(arm);
        let fail = |reason: String| BackendError::Gripper { arm, reason };
        if report.error {
            return Err(fail("reports an error state; reset it (baxter_interface `Gripper.reset()`)".into()));
        }
        if report.calibrated == Some(false) {
            return Err(fail("is not calibrated; calibrate it first (baxter_interface `Gripper.calibrate()`)".into()));
        }
        let target = match command {
            GripperCommand::Open => f64::from(super::msg::baxter_core_msgs::EndEffectorState::POSITION_OPEN),
            GripperCommand::Close => f64::from(super::msg::baxter_core_msgs::EndEffectorState::POSITION_CLOSED),
        };
        self.sequence = self.sequence.wrapping_add(1);
        let msg = EndEffectorCommand {
            id: report.id,
            command: EndEffectorCommand::CMD_GO.into(),
            args: format!("{{\"position\": {target:.1}}}"),
            sender: self.ros.name().to_string(),
            sequence: self.sequence,
        };
        let topic = RosConfig::arm_topic(&self.config.gripper_command_topic, arm);
        let what = match command {
            GripperCommand::Open => "open",
            GripperCommand::Close => "close",
        };
        let start = Instant::now();
        let resend = Duration::from_secs_f64(self.config.gripper_resend_period);
        let mut sent_at: Option<Instant> = None;
        loop {
            let (_, reports) = self.fresh(tol.max_state_age)?;
            self.enabled()?;
            let r = reports.get(arm);
            let echoed = r.command_sender == msg.sender && r.command_sequence == msg.sequence;
            let handled = echoed || (!self.config.gripper_requires_echo && start.elapsed() >= resend);
            if handled && !r.moving {
                let at_target = (r.position - target).abs() <= self.config.gripper_dead_zone;
                let stopped_on_object = command == GripperCommand::Close && r.gripping;
                if r.error {
                    return Err(fail(format!("went into an error state while trying to {what}")));
                }
                if command == GripperCommand::Close && (r.missed || (at_target && !r.gripping)) {
                    return Err(fail(format!(
                        "closed fully on nothing (position {:.1}%, missed {}, gripping {})",
                        r.position, r.missed, r.gripping
                    )));
                }
                if at_target || stopped_on_object {
                    return Ok(r.state());
                }
            }
            if start.elapsed().as_secs_f64() > tol.gripper_timeout {
                let why = if echoed { "stopped short of its target" } else { "never acknowledged the command" };
                return Err(BackendError::Timeout {
                    what: format!("the {arm} gripper's {what} ({why}, at {:.1}%)", r.position),
                    seconds: tol.gripper_timeout,
                });
            }
            if !echoed && sent_at.is_none_or(|t| t.elapsed() >= resend) {
                self.gripper_pubs
                    .get(arm)
                    .send(msg.clone())
                    .map_err(|e| BackendError::Disconnected(format!("cannot publish on {topic}: {e}")))?;
                sent_at = Some(Instant::now());
            }
            let g = lock(&self.state);
            // Woken by the next gripper state, at the latest after a few milliseconds.
            let _ = self.state.1.wait_timeout(g, Duration::from_millis(10));
        }
    }
}

/// Tolerances that cannot be compared against (NaN would never time out or go stale).
fn check(tol: &Tolerances) -> Result<(), BackendError> {
    let fields = [
        ("joint", tol.joint),
        ("settle_timeout", tol.settle_timeout),
        ("gripper_timeout", tol.gripper_timeout),
        ("max_state_age", tol.max_state_age),
    ];
    match fields.iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
        Some((name, v)) => Err(BackendError::Unsupported {
            backend: "ros",
            what: format!("work with tolerance `{name}` = {v} (tolerances must be finite and non-negative)"),
        }),
        None => Ok(()),
    }
}

fn on_joint_state(state: &State, m: &JointState) {
    let now = Instant::now();
    let stamp = convert::seconds(m.header.stamp);
    let mut g = lock(state);
    for arm in Arm::BOTH {
        match convert::arm_positions(m, arm) {
            Ok(Some(value)) => *g.joints.get_mut(arm) = Some(Stamped { value, received: now, stamp }),
            Ok(None) => {}
            Err(e) => g.bad_state = Some(e),
        }
    }
    state.1.notify_all();
}

impl RobotBackend for RosBackend {
    fn name(&self) -> &'static str {
        "ros"
    }

    fn state(&mut self) -> Result<RobotState, BackendError> {
        self.fresh(self.config.max_state_age).map(|s| s.0)
    }

    fn follow(&mut self, trajectory: &Trajectory, tolerances: &Tolerances) -> Result<RobotState, BackendError> {
        check(tolerances)?;
        self.follow_inner(trajectory, tolerances)
    }

    fn gripper(
        &mut self,
        arm: Arm,
        command: GripperCommand,
        tolerances: &Tolerances,
    ) -> Result<GripperState, BackendError> {
        check(tolerances)?;
        self.gripper_inner(arm, command, tolerances)
    }

    fn depth_frame(&mut self, camera: CameraRole) -> Result<CameraFrame, BackendError> {
        let Some(topic) = self.config.depth_topic(camera).map(str::to_string) else {
            return Err(BackendError::Camera {
                camera,
                reason: "no depth topic is configured for it (add it to `depth_topics` in the ros config)".into(),
            });
        };
        let asked = Instant::now();
        // ROS time: the wall clock, or the simulator's clock under `/use_sim_time` (Gazebo), as
        // the camera drivers stamp their images.
        let asked_stamp = convert::seconds(self.ros.now());
        let deadline = asked + Duration::from_secs_f64(self.config.depth_timeout);
        let mut g = lock(&self.state);
        // The stamp of the newest frame that came too early, to say why none was taken.
        let mut early = None;
        loop {
            // Only a frame taken after the call (by its stamp, where it has one) and received
            // after it: the scene must be the current one, not one from while the arms still
            // moved or the cloth still swung (a picture takes tens of ms to reach the topic).
            if let Some((_, frame)) = g.depth.iter().find(|(c, f)| *c == camera && f.received >= asked) {
                if frame.stamp <= 0.0 || frame.stamp >= asked_stamp {
                    return frame
                        .value
                        .clone()
                        .map_err(|reason| BackendError::Camera { camera, reason: format!("{topic}: {reason}") });
                }
                early = Some(frame.stamp);
            }
            let Some(left) = deadline.checked_duration_since(Instant::now()) else {
                let reason = match early {
                    Some(stamp) => format!(
                        "no image on {topic} taken within {:.1} s of asking: the newest is stamped {:.3} s before it was asked for (is the camera's clock synchronised with this computer's?)",
                        self.config.depth_timeout,
                        asked_stamp - stamp
                    ),
                    None => format!("no image on {topic} within {:.1} s", self.config.depth_timeout),
                };
                return Err(BackendError::Camera { camera, reason });
            };
            g = self.state.1.wait_timeout(g, left).unwrap_or_else(|p| p.into_inner()).0;
        }
    }

    /// Commands the measured position of both arms (and stops a moving gripper). With stale
    /// state nothing is sent, since an old position could be a jump: the arms then stop by
    /// Baxter's joint command timeout, and the error says so.
    /// A disabled or e-stopped robot does not move: it is sent nothing (a hold command would wait
    /// in it for a re-enable), and that is a hold.
    fn hold(&mut self) -> Result<(), BackendError> {
        let (now, reports) = self.fresh(self.config.max_state_age)?;
        if let Err(BackendError::NotEnabled(_)) = self.enabled() {
            return Ok(());
        }
        let mut result = Ok(());
        for arm in Arm::BOTH {
            if let Err(e) = self.send_joints(arm, now.joints.get(arm)) {
                result = Err(e);
            }
            let r = reports.get(arm);
            if r.moving {
                self.sequence = self.sequence.wrapping_add(1);
                let stop = EndEffectorCommand {
                    id: r.id,
                    command: EndEffectorCommand::CMD_STOP.into(),
                    args: String::new(),
                    sender: self.ros.name().to_string(),
                    sequence: self.sequence,
                };
                if let Err(e) = self.gripper_pubs.get(arm).send(stop) {
                    result = Err(BackendError::Disconnected(format!("cannot stop the {arm} gripper: {e}")));
                }
            }
        }
        result
    }
}

impl Drop for RosBackend {
    fn drop(&mut self) {
        // Not joined: a hung master would hang the drop. The thread ends after its next check.
        self.stop.store(true, Ordering::Relaxed);
        self.watchdog.take();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_backend_can_move_to_another_thread() {
        fn send<T: Send>() {}
        send::<RosBackend>();
    }

    #[test]
    fn tolerances_that_cannot_be_compared_are_refused() {
        assert!(check(&Tolerances::default()).is_ok());
        let nan = Tolerances { max_state_age: f64::NAN, ..Tolerances::default() };
        let e = check(&nan).unwrap_err().to_string();
        assert!(e.contains("max_state_age") && e.contains("NaN"), "{e}");
        assert!(check(&Tolerances { joint: -0.1, ..Tolerances::default() }).is_err());
    }
}
