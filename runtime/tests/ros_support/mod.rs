//! What the ROS tests share: a real `roscore` from Debian on a free port ([`roscore`]), the fake
//! Baxter node, and a hand-built plan.
#![allow(dead_code)]

mod roscore;

use drape_robot::{DOF, Joints};
use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use drape_compiler::plan::{
    Action, ArmPoint, GripperCommand, Hashes, Header, Motion, PLAN_SCHEMA, PerArm, Plan, SourceSpan, StartState, Step,
    StepKind, Timing, Trajectory, Waypoint,
};
use drape_core::{Arm, Configuration, Pose, Shape, StrategyId};
use drape_robot::CameraRole;
use drape_runtime::ros::fake::Received;
use drape_runtime::ros::{RosBackend, RosConfig};
use drape_runtime::{BackendError, RobotBackend, RobotState, Tolerances};
pub use roscore::*;

/// Points this process's ROS nodes at `master`. rosrust reads these variables when a node is
/// created; they are set once, before any node exists, while the other tests of the binary
/// wait in [`shared_master`].
#[allow(unsafe_code)]
pub fn use_master(master: &Roscore) {
    for (k, v) in ros_env(&master.uri, master.home.path()) {
        // SAFETY: called once per process before any other thread reads the environment (the
        // other tests are blocked on the OnceLock in `shared_master`, or there are none).
        unsafe { std::env::set_var(k, v) };
    }
}

/// One roscore for all the tests of a binary (None, after printing the skip line, without ROS).
pub fn shared_master() -> Option<&'static Roscore> {
    static MASTER: OnceLock<Option<Roscore>> = OnceLock::new();
    let master = MASTER.get_or_init(|| {
        if !roscore_installed() {
            return None;
        }
        let m = Roscore::start();
        use_master(&m);
        Some(m)
    });
    if master.is_none() {
        println!("skipped: roscore not installed");
    }
    master.as_ref()
}

/// The fake Baxter node as a child process, with what it received.
pub struct Fake {
    child: Child,
    stdin: Option<ChildStdin>,
    received: Arc<Mutex<Vec<Received>>>,
}

impl Fake {
    /// Starts `drape-fake-baxter --stdin --report ARGS` on `master`.
    pub fn spawn(master: &Roscore, args: &[&str]) -> Fake {
        let mut child = Command::new(env!("CARGO_BIN_EXE_drape-fake-baxter"))
            .args(["--stdin", "--report"])
            .args(args)
            .envs(ros_env(&master.uri, master.home.path()))
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .expect("the fake Baxter starts");
        let stdin = child.stdin.take();
        let stdout = child.stdout.take().expect("piped stdout");
        let received = Arc::new(Mutex::new(Vec::new()));
        let sink = Arc::clone(&received);
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                match serde_json::from_str::<Received>(&line) {
                    Ok(r) => sink.lock().unwrap().push(r),
                    Err(e) => panic!("the fake printed {line:?}: {e}"),
                }
            }
        });
        Fake { child, stdin, received }
    }

    /// Sends a failure-injection switch (`freeze`, `resume`, `object absent`, `exit`, ...).
    pub fn switch(&mut self, s: &str) {
        let stdin = self.stdin.as_mut().expect("the fake's stdin is open");
        writeln!(stdin, "{s}").and_then(|_| stdin.flush()).expect("the fake reads its stdin");
    }

    /// Everything received so far.
    pub fn received(&self) -> Vec<Received> {
        self.received.lock().unwrap().clone()
    }

    /// Kills it (SIGKILL: its connections drop without goodbye).
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Waits for it to exit by itself.
    pub fn wait_exit(&mut self, timeout: Duration) -> bool {
        let until = Instant::now() + timeout;
        while Instant::now() < until {
            if let Ok(Some(_)) = self.child.try_wait() {
                return true;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        false
    }
}

impl Drop for Fake {
    fn drop(&mut self) {
        self.kill();
    }
}

/// The arm's joint commands received, as (fake's time, positions).
pub fn joint_commands(received: &[Received], arm: Arm) -> Vec<(f64, Vec<f64>)> {
    received
        .iter()
        .filter_map(|r| match r {
            Received::Joint { t, arm: a, command, .. } if *a == arm => Some((*t, command.clone())),
            _ => None,
        })
        .collect()
}

/// Connects a backend to a fake running under `prefix`, retrying while the fake starts.
/// How long the tests that are not about losing the master let it go unanswered, seconds: on a
/// loaded machine the Python roscore can take seconds to answer (the default, 1 s, is for a robot's
/// LAN).
pub const MASTER_TIMEOUT: f64 = 5.0;

pub fn connect(node: &str, prefix: &str) -> RosBackend {
    let config = RosConfig {
        node_name: node.into(),
        connect_timeout: 10.0,
        master_timeout: MASTER_TIMEOUT,
        ..RosConfig::default()
    };
    let config = if prefix.is_empty() { config } else { config.with_topic_prefix(prefix) };
    RosBackend::connect(config).unwrap_or_else(|e| panic!("connect {node}: {e}"))
}

/// Baxter-like start joints (s0 s1 e0 e1 w0 w1 w2).
pub const LEFT_START: Joints = [0.0, -0.55, 0.0, 0.75, 0.0, 1.26, 0.0];
/// The right arm's.
pub const RIGHT_START: Joints = [0.0, -0.55, 0.0, 0.75, 0.0, 1.26, 0.0];

/// `--left .. --right ..` for the fake.
pub fn start_args() -> Vec<String> {
    let j = |v: Joints| v.map(|x| x.to_string()).join(",");
    vec!["--left".into(), j(LEFT_START), "--right".into(), j(RIGHT_START)]
}

fn point(time: f64, left: Option<Joints>, right: Option<Joints>) -> Waypoint {
    let p = |j: Joints| ArmPoint { joints: j, pose: Pose::IDENTITY };
    Waypoint { time, left: left.map(p), right: right.map(p) }
}

fn offset(base: Joints, deltas: &[(usize, f64)]) -> Joints {
    let mut j = base;
    for &(i, d) in deltas {
        j[i] += d;
    }
    j
}

fn step(index: usize, kind: StepKind, label: &str, actions: Vec<Action>) -> Step {
    let span = SourceSpan {
        file: "tests/hand-built.drape".into(),
        line: index as u32 + 1,
        column: 1,
        end_line: index as u32 + 1,
        end_column: 40,
        called_from: None,
    };
    Step { index, kind, label: label.into(), span, start_time: 0.0, duration: 0.0, actions }
}

/// A hand-built three-step plan from [`LEFT_START`]/[`RIGHT_START`]: both arms move through
/// three waypoints and the left gripper closes; the left arm moves along a finely sampled
/// line and waits; the left gripper opens and the right arm returns to its start.
pub fn three_step_plan() -> Plan {
    let l1 = offset(LEFT_START, &[(0, 0.15), (1, 0.1)]);
    let l2 = offset(LEFT_START, &[(0, 0.3), (1, 0.2), (5, -0.1)]);
    let r1 = offset(RIGHT_START, &[(0, -0.15), (3, 0.1)]);
    let r2 = offset(RIGHT_START, &[(0, -0.3), (3, 0.2)]);
    let both = Trajectory {
        motion: Motion::Joint,
        fine_tune_slot: None,
        points: vec![
            point(0.0, Some(LEFT_START), Some(RIGHT_START)),
            point(0.6, Some(l1), Some(r1)),
            point(1.2, Some(l2), Some(r2)),
        ],
    };
    let line = Trajectory {
        motion: Motion::Cartesian,
        fine_tune_slot: None,
        points: (0..=6)
            .map(|k| {
                let s = k as f64 / 6.0;
                point(0.1 * k as f64, Some(offset(l2, &[(3, 0.12 * s), (5, 0.06 * s)])), None)
            })
            .collect(),
    };
    let back = Trajectory {
        motion: Motion::Joint,
        fine_tune_slot: None,
        points: vec![point(0.0, None, Some(r2)), point(0.8, None, Some(RIGHT_START))],
    };
    let steps = vec![
        step(
            0,
            StepKind::Grasp,
            "grasp left at table + (30 cm, 10 cm, 0)",
            vec![Action::Move(both), Action::Gripper { arm: Arm::Left, command: GripperCommand::Close }],
        ),
        step(1, StepKind::Slide, "slide left by 6 cm", vec![Action::Move(line), Action::Wait { duration: 0.2 }]),
        step(
            2,
            StepKind::Release,
            "release left; move right home",
            vec![Action::Gripper { arm: Arm::Left, command: GripperCommand::Open }, Action::Move(back)],
        ),
    ];
    let mut plan = Plan {
        schema: PLAN_SCHEMA,
        header: Header {
            drape_version: env!("CARGO_PKG_VERSION").into(),
            strategy: StrategyId { shape: Shape::Towel, configuration: Configuration::new(3).unwrap() },
            description: "hand-built for the ROS tests".into(),
            source: "tests/hand-built.drape".into(),
            hashes: Hashes { source: "0".repeat(64), robot: "0".repeat(64), workcell: "0".repeat(64) },
            tool_offset: 0.1577,
            timing: Timing { velocity_scale: 0.5, acceleration: 1.0, cartesian_speed: 0.1, gripper_time: 1.0 },
            duration: 0.0,
            digest: String::new(),
        },
        start: StartState {
            holding: Arm::Right,
            joints: PerArm { left: LEFT_START, right: RIGHT_START },
            poses: PerArm { left: Pose::IDENTITY, right: Pose::IDENTITY },
        },
        steps,
        fine_tune_slots: vec![],
    };
    // Round-trip through the plan format so the test drives a plan as a file would give it.
    plan.header.duration = plan.trajectories().map(|(_, t)| t.duration()).sum();
    plan.seal();
    Plan::from_ron(&plan.to_ron(), std::path::Path::new("hand-built.plan.ron")).expect("a valid plan")
}

/// What the mini executor saw at each action.
#[derive(Debug)]
pub enum Outcome {
    /// After a trajectory.
    Moved(RobotState),
    /// After a gripper command.
    Gripper(Arm, GripperCommand, drape_runtime::GripperState),
    /// After a wait.
    Waited,
    /// A depth frame at a fine-tune slot.
    Frame(CameraRole),
}

/// Steps through a plan the way the executor will: every action, holding on the first failure.
pub fn execute(backend: &mut RosBackend, plan: &Plan, tol: &Tolerances) -> Result<Vec<Outcome>, BackendError> {
    let mut out = Vec::new();
    for step in &plan.steps {
        for action in &step.actions {
            let r = match action {
                Action::Move(t) => backend.follow(t, tol).map(Outcome::Moved),
                Action::Gripper { arm, command } => {
                    backend.gripper(*arm, *command, tol).map(|g| Outcome::Gripper(*arm, *command, g))
                }
                Action::Wait { duration } => {
                    std::thread::sleep(Duration::from_secs_f64(*duration));
                    Ok(Outcome::Waited)
                }
                Action::FineTune { .. } => {
                    backend.depth_frame(CameraRole::Configuration).map(|_| Outcome::Frame(CameraRole::Configuration))
                }
            };
            match r {
                Ok(o) => out.push(o),
                Err(e) => {
                    let _ = backend.hold();
                    return Err(e);
                }
            }
        }
    }
    Ok(out)
}

/// The per-joint range the plan's waypoints of `arm` span (every command must lie inside).
pub fn plan_hull(plan: &Plan, arm: Arm) -> [(f64, f64); DOF] {
    let mut hull = plan.start.joints.get(arm).map(|j| (j, j));
    for (_, t) in plan.trajectories() {
        for p in &t.points {
            if let Some(a) = p.arm(arm) {
                for (h, j) in hull.iter_mut().zip(a.joints) {
                    *h = (h.0.min(j), h.1.max(j));
                }
            }
        }
    }
    hull
}
