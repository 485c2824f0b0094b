//! The ROS backend against a real `roscore` from Debian and the fake Baxter node: a plan end to
//! end, and the failure paths (a robot that stops answering, a gripper that closes on nothing,
//! a robot node that dies). All tests of this binary share one master; each runs its fake under
//! its own topic prefix (the end-to-end test on Baxter's real topic names).
#![cfg(feature = "ros")]

mod ros_support;

use drape_robot::{DOF, Joints};
use std::process::Command;
use std::time::{Duration, Instant};

use drape_compiler::plan::{GripperCommand, Trajectory};
use drape_core::Arm;
use drape_robot::CameraRole;
use drape_runtime::ros::fake::{Received, depth_pattern};
use drape_runtime::ros::{ConnectError, RosBackend, RosConfig, joint_names};
use drape_runtime::{BackendError, RobotBackend, Tolerances};
use ros_support::*;

fn fake_args<'a>(extra: &'a [&'a str], start: &'a [String]) -> Vec<&'a str> {
    extra.iter().copied().chain(start.iter().map(String::as_str)).collect()
}

/// Splits a stream of timed commands at gaps longer than `gap` seconds.
fn bursts(commands: &[(f64, Vec<f64>)], gap: f64) -> Vec<Vec<(f64, Vec<f64>)>> {
    let mut out: Vec<Vec<(f64, Vec<f64>)>> = Vec::new();
    for c in commands {
        match out.last_mut() {
            Some(b) if c.0 - b.last().unwrap().0 <= gap => b.push(c.clone()),
            _ => out.push(vec![c.clone()]),
        }
    }
    out
}

#[test]
fn a_plan_runs_end_to_end_on_baxters_topics() {
    let Some(master) = shared_master() else { return };
    let start = start_args();
    // Baxter's real topic names (no prefix); one camera in millimetres, one in metres.
    let depth = RosConfig::default().depth_topics;
    let shape_depth = format!("{}=16UC1", depth[0].topic);
    let config_depth = format!("{}=32FC1", depth[1].topic);
    let extra = ["--name", "fake_baxter_e2e", "--velocity-limited", "--depth", &shape_depth, "--depth", &config_depth];
    let fake = Fake::spawn(master, &fake_args(&extra, &start));
    let config = RosConfig {
        node_name: "drape_e2e".into(),
        speed_ratio: Some(0.9),
        connect_timeout: 10.0,
        master_timeout: MASTER_TIMEOUT,
        ..RosConfig::default()
    };
    let mut baxter = RosBackend::connect(config).expect("connects");
    let plan = three_step_plan();
    let tol = Tolerances::default();

    let before = baxter.state().expect("fresh state after connect");
    assert_eq!(before.joints.left, LEFT_START);
    assert!(before.time > 0.0, "ROS time stamps the state");
    assert_eq!(before.grippers.left.opening, 1.0);

    let outcomes = execute(&mut baxter, &plan, &tol).expect("the plan runs");

    // What drape saw: every motion ended within tolerance of its last waypoint, the close
    // caught the garment, the open let it go.
    let trajectories: Vec<&Trajectory> = plan.trajectories().map(|(_, t)| t).collect();
    let mut moved = 0;
    for o in &outcomes {
        match o {
            Outcome::Moved(state) => {
                let last = trajectories[moved].points.last().unwrap();
                for arm in trajectories[moved].arms() {
                    let end = last.arm(arm).unwrap().joints;
                    let got = state.joints.get(arm);
                    assert!((0..DOF).all(|i| (got[i] - end[i]).abs() <= tol.joint), "{arm}: {got:?} vs {end:?}");
                }
                moved += 1;
            }
            Outcome::Gripper(Arm::Left, GripperCommand::Close, g) => {
                assert!(g.gripping && !g.moving, "{g:?}");
                assert!((g.opening - 0.10).abs() < 1e-6, "stopped on the garment: {g:?}");
            }
            Outcome::Gripper(Arm::Left, GripperCommand::Open, g) => {
                assert!(!g.gripping && (g.opening - 1.0).abs() < 0.05, "{g:?}");
            }
            Outcome::Gripper(..) => panic!("unexpected gripper outcome {o:?}"),
            Outcome::Waited | Outcome::Frame(_) => {}
        }
    }
    assert_eq!(moved, 3);

    // Depth from both cameras, in both encodings, decodes to the fake's scene in millimetres.
    for camera in [CameraRole::Shape, CameraRole::Configuration] {
        let frame = baxter.depth_frame(camera).expect("a depth frame");
        assert_eq!((frame.camera, frame.width, frame.height), (camera, 64, 48));
        assert_eq!(frame.depth_mm, depth_pattern(64, 48), "{camera:?}");
        assert!(frame.time > 0.0);
    }

    // hold() commands where the arms are (after a pause, to tell its command from the last
    // motion's).
    std::thread::sleep(Duration::from_millis(400));
    let now = baxter.state().unwrap();
    baxter.hold().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let received = fake.received();

    // What the robot received: only position-mode commands with Baxter's joint names, every
    // one inside the range the plan spans, streamed without a gap Baxter's 0.2 s command
    // timeout would notice, each motion ending exactly on its last waypoint.
    let mut gripper_commands = Vec::new();
    let mut ratios = 0;
    for r in &received {
        match r {
            Received::Joint { arm, mode, names, accepted, .. } => {
                assert_eq!(*mode, 1, "POSITION_MODE");
                assert_eq!(names, &joint_names(*arm).to_vec());
                assert!(accepted);
            }
            Received::SpeedRatio { ratio, accepted, .. } => {
                assert!(*ratio == 0.9 && *accepted);
                ratios += 1;
            }
            Received::Gripper { arm, id, command, args, sender, sequence, accepted, .. } => {
                assert_eq!(*arm, Arm::Left);
                assert_eq!((*id, command.as_str(), sender.as_str()), (65538, "go", baxter.node_name()));
                assert!(accepted);
                gripper_commands.push((*sequence, args.clone()));
            }
        }
    }
    assert_eq!(ratios, 2, "the speed ratio reaches both arms");
    gripper_commands.dedup();
    assert_eq!(gripper_commands, [(1, "{\"position\": 0.0}".to_string()), (2, "{\"position\": 100.0}".to_string())]);

    for arm in Arm::BOTH {
        let hull = plan_hull(&plan, arm);
        let commands = joint_commands(&received, arm);
        for (t, c) in &commands {
            for i in 0..DOF {
                assert!(c[i] >= hull[i].0 - 1e-9 && c[i] <= hull[i].1 + 1e-9, "{arm} joint {i} at {t}: {}", c[i]);
            }
        }
        // The last burst is hold()'s single command: the measured position.
        let bursts = bursts(&commands, 0.3);
        let (hold, motions) = bursts.split_last().unwrap();
        assert_eq!(hold.len(), 1);
        assert_eq!(hold[0].1, now.joints.get(arm).to_vec());
        let planned: Vec<&&Trajectory> = trajectories.iter().filter(|t| t.arms().contains(&arm)).collect();
        assert_eq!(motions.len(), planned.len(), "{arm}: one command stream per trajectory");
        for (burst, t) in motions.iter().zip(planned) {
            let last = t.points.last().unwrap().arm(arm).unwrap().joints.to_vec();
            assert_eq!(burst.last().unwrap().1, last, "{arm} ends on the last waypoint");
            let first = t.points[0].arm(arm).unwrap().joints;
            let d = (0..DOF).map(|i| (burst[0].1[i] - first[i]).abs()).fold(0.0, f64::max);
            assert!(d < 0.05, "{arm} starts at the first waypoint ({d} rad off)");
            let max_gap = burst.windows(2).map(|w| w[1].0 - w[0].0).fold(0.0, f64::max);
            assert!(max_gap < 0.2, "{arm}: a {max_gap:.3} s gap in the command stream");
            let span = burst.last().unwrap().0 - burst[0].0;
            println!(
                "{arm}: {} commands over {span:.3} s for a {:.2} s trajectory, largest gap {max_gap:.3} s",
                burst.len(),
                t.duration()
            );
            assert!(
                burst.len() as f64 >= 0.5 * 100.0 * t.duration() && span >= t.duration() * 0.9,
                "{arm}: {} commands over {span:.2} s for a {:.2} s trajectory at 100 Hz",
                burst.len(),
                t.duration()
            );
        }
    }

    // The messages interoperate with ROS's own Python implementation: rostopic subscribes with
    // the MD5 sums of Debian's sensor_msgs and reads the state the fake publishes.
    let python_msgs = Command::new("/usr/bin/python3").args(["-c", "import sensor_msgs.msg"]).output();
    if !python_msgs.is_ok_and(|o| o.status.success()) {
        println!("skipped: the rostopic cross-check (python3-sensor-msgs not installed)");
        return;
    }
    let echo = Command::new("timeout")
        .args(["20", "rostopic", "echo", "-n", "1", "/robot/joint_states"])
        .envs([("ROS_MASTER_URI", master.uri.as_str()), ("ROS_HOSTNAME", "localhost")])
        .env("ROS_HOME", master.home.path())
        .output()
        .expect("rostopic runs");
    let text = String::from_utf8_lossy(&echo.stdout);
    assert!(echo.status.success() && text.contains("left_s0") && text.contains("right_w2"), "{text}{:?}", echo);
    let kind = Command::new("timeout")
        .args(["20", "rostopic", "type", "/robot/limb/left/joint_command"])
        .envs([("ROS_MASTER_URI", master.uri.as_str()), ("ROS_HOSTNAME", "localhost")])
        .env("ROS_HOME", master.home.path())
        .output()
        .expect("rostopic runs");
    assert_eq!(String::from_utf8_lossy(&kind.stdout).trim(), "baxter_core_msgs/JointCommand");
}

fn long_motion(from: Joints, seconds: f64) -> Trajectory {
    let mut to = from;
    to[0] += 0.4;
    let p = |time, j| drape_compiler::plan::Waypoint {
        time,
        left: Some(drape_compiler::plan::ArmPoint { joints: j, pose: drape_core::Pose::IDENTITY }),
        right: None,
    };
    Trajectory {
        motion: drape_compiler::plan::Motion::Joint,
        fine_tune_slot: None,
        points: vec![p(0.0, from), p(seconds, to)],
    }
}

#[test]
fn a_robot_that_stops_answering_is_stale_within_the_limit() {
    let Some(master) = shared_master() else { return };
    let start = start_args();
    let mut fake = Fake::spawn(master, &fake_args(&["--name", "fake_baxter_stale", "--prefix", "/stale"], &start));
    let mut baxter = connect("drape_stale", "/stale");
    let tol = Tolerances::default();
    let motion = long_motion(LEFT_START, 3.0);

    let freezer = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(600));
        fake.switch("freeze");
        (fake, Instant::now())
    });
    let err = baxter.follow(&motion, &tol).unwrap_err();
    let failed = Instant::now();
    let (mut fake, frozen) = freezer.join().unwrap();
    let waited = failed.duration_since(frozen).as_secs_f64();
    match err {
        BackendError::Stale { age, limit } => {
            assert_eq!(limit, tol.max_state_age);
            assert!(age > limit && age < limit + 0.2, "age {age}");
        }
        other => panic!("expected Stale, got {other}"),
    }
    println!("stale noticed {waited:.3} s after the robot froze");
    assert!(waited < tol.max_state_age + 0.3, "noticed {waited:.2} s after the robot froze");
    assert!(matches!(baxter.state(), Err(BackendError::Stale { .. })));

    // With stale state hold() sends nothing (an old position could be a jump); the command
    // stream stops, so Baxter's own command timeout stops the arm.
    assert!(matches!(baxter.hold(), Err(BackendError::Stale { .. })));
    let count = || joint_commands(&fake.received(), Arm::Left).len();
    std::thread::sleep(Duration::from_millis(100));
    let settled = count();
    std::thread::sleep(Duration::from_millis(400));
    assert_eq!(count(), settled, "commands sent after the failure");

    // The robot answers again: so does the backend.
    fake.switch("resume");
    std::thread::sleep(Duration::from_millis(300));
    baxter.state().expect("fresh again");
}

/// `/robot/state` rules every command: an e-stop mid-motion stops the stream at once (nothing
/// more is sent: a hold is nothing to send), a disabled robot gets no motion and no gripper command, and
/// once enabled again the robot moves.
#[test]
fn a_robot_that_is_e_stopped_or_disabled_is_sent_nothing() {
    let Some(master) = shared_master() else { return };
    let start = start_args();
    let mut fake = Fake::spawn(master, &fake_args(&["--name", "fake_baxter_estop", "--prefix", "/estop"], &start));
    let mut baxter = connect("drape_estop", "/estop");
    let tol = Tolerances::default();

    let stopper = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(600));
        fake.switch("estop");
        (fake, Instant::now())
    });
    let err = baxter.follow(&long_motion(LEFT_START, 3.0), &tol).unwrap_err();
    let (mut fake, stopped) = stopper.join().unwrap();
    let waited = Instant::now().duration_since(stopped).as_secs_f64();
    match &err {
        BackendError::NotEnabled(why) => {
            assert!(why.contains("e-stopped by the e-stop button") && why.contains("release the button"), "{why}")
        }
        other => panic!("expected NotEnabled, got {other}"),
    }
    println!("e-stop noticed {waited:.3} s after it was pressed");
    assert!(waited < 0.5, "noticed {waited:.2} s after the e-stop");
    let count = |fake: &Fake| joint_commands(&fake.received(), Arm::Left).len();
    let after_stop = count(&fake);
    assert!(after_stop > 10, "the motion was under way: {after_stop} commands");
    baxter.hold().expect("holding an e-stopped robot is sending it nothing");
    let gripper = baxter.gripper(Arm::Right, GripperCommand::Close, &tol);
    assert!(matches!(gripper, Err(BackendError::NotEnabled(_))), "{gripper:?}");
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(count(&fake), after_stop, "joint commands sent after the e-stop");
    let grippers = fake.received().iter().filter(|r| matches!(r, Received::Gripper { .. })).count();
    assert_eq!(grippers, 0, "a gripper command reached an e-stopped robot");
    // The state stays readable: an operator sees where the arms are.
    baxter.state().expect("the state of an e-stopped robot");

    fake.switch("disable");
    fake.switch("enable");
    fake.switch("disable");
    std::thread::sleep(Duration::from_millis(200));
    let here = baxter.state().unwrap().joints.left;
    match baxter.follow(&long_motion(here, 0.5), &tol) {
        Err(BackendError::NotEnabled(why)) => {
            assert!(why.contains("disabled") && why.contains("enable_robot"), "{why}")
        }
        other => panic!("expected NotEnabled, got {other:?}"),
    }
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(count(&fake), after_stop, "a disabled robot was sent a motion");

    fake.switch("enable");
    std::thread::sleep(Duration::from_millis(200));
    let here = baxter.state().unwrap().joints.left;
    baxter.follow(&long_motion(here, 0.5), &tol).expect("moves once enabled");
    assert!(count(&fake) > after_stop);
}

#[test]
fn a_gripper_that_closes_on_nothing_is_an_error() {
    let Some(master) = shared_master() else { return };
    let start = start_args();
    let mut fake = Fake::spawn(
        master,
        &fake_args(&["--name", "fake_baxter_nothing", "--prefix", "/nothing", "--no-object"], &start),
    );
    let mut baxter = connect("drape_nothing", "/nothing");
    let tol = Tolerances::default();
    match baxter.gripper(Arm::Right, GripperCommand::Close, &tol) {
        Err(BackendError::Gripper { arm: Arm::Right, reason }) => {
            assert!(reason.contains("closed fully on nothing"), "{reason}");
        }
        other => panic!("expected a gripper error, got {other:?}"),
    }
    let opened = baxter.gripper(Arm::Right, GripperCommand::Open, &tol).expect("opens again");
    assert!(opened.opening > 0.94 && !opened.gripping);
    fake.switch("object present");
    std::thread::sleep(Duration::from_millis(50));
    let closed = baxter.gripper(Arm::Right, GripperCommand::Close, &tol).expect("closes on the object");
    assert!(closed.gripping && (closed.opening - 0.1).abs() < 1e-6);
}

#[test]
fn a_robot_node_that_dies_is_a_lost_connection() {
    let Some(master) = shared_master() else { return };
    let start = start_args();
    let tol = Tolerances::default();
    // Killed (its sockets close without goodbye), then one that exits (it unregisters).
    for (how, prefix) in [("kill", "/killed"), ("exit", "/exited")] {
        let name = format!("fake_baxter_{how}");
        let mut fake = Fake::spawn(master, &fake_args(&["--name", &name, "--prefix", prefix], &start));
        let mut baxter = connect(&format!("drape_{how}"), prefix);
        let killer = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(600));
            if how == "kill" {
                fake.kill();
            } else {
                fake.switch("exit");
                assert!(fake.wait_exit(Duration::from_secs(5)), "the fake exits on `exit`");
            }
            Instant::now()
        });
        let err = baxter.follow(&long_motion(LEFT_START, 3.0), &tol).unwrap_err();
        let gone = killer.join().unwrap();
        let waited = Instant::now().duration_since(gone).as_secs_f64();
        match &err {
            BackendError::Disconnected(why) => {
                assert!(why.contains(&format!("{prefix}/robot/joint_states")), "{how}: {why}")
            }
            other => panic!("{how}: expected Disconnected, got {other}"),
        }
        println!("{how}: noticed {waited:.3} s after the node went");
        assert!(waited < tol.max_state_age + 0.5, "{how}: noticed after {waited:.2} s");
        assert!(matches!(baxter.state(), Err(BackendError::Disconnected(_))));
    }
}

#[test]
fn no_robot_means_no_connection() {
    let Some(_master) = shared_master() else { return };
    let config = RosConfig { node_name: "drape_nobody".into(), connect_timeout: 1.0, ..RosConfig::default() }
        .with_topic_prefix("/nobody");
    let started = Instant::now();
    match RosBackend::connect(config) {
        Err(ConnectError::NoRobot { missing, seconds }) => {
            assert_eq!(seconds, 1.0);
            assert!(missing.contains("no left arm joints on /nobody/robot/joint_states"), "{missing}");
            assert!(missing.contains("nobody subscribes /nobody/robot/limb/right/joint_command"), "{missing}");
            assert!(missing.contains("no state on /nobody/robot/state"), "{missing}");
        }
        other => panic!("expected NoRobot, got {other:?}"),
    }
    assert!(started.elapsed() < Duration::from_secs(5));
    let bad = RosConfig { command_rate: 1.0, ..RosConfig::default() };
    assert!(matches!(RosBackend::connect(bad), Err(ConnectError::Config(e)) if e.field == "command_rate"));
}

#[test]
fn a_start_far_from_the_first_waypoint_sends_nothing() {
    let Some(master) = shared_master() else { return };
    let start = start_args();
    let fake = Fake::spawn(master, &fake_args(&["--name", "fake_baxter_jump", "--prefix", "/jump"], &start));
    let mut baxter = connect("drape_jump", "/jump");
    let mut away = LEFT_START;
    away[2] += 0.5;
    match baxter.follow(&long_motion(away, 1.0), &Tolerances::default()) {
        Err(BackendError::Tracking { arm: Arm::Left, joint: 2, error }) => assert!((error - 0.5).abs() < 1e-6),
        other => panic!("expected a tracking error, got {other:?}"),
    }
    std::thread::sleep(Duration::from_millis(200));
    assert!(joint_commands(&fake.received(), Arm::Left).is_empty());
}

/// `drape robot status` underneath: a running fake is ready (state at its rate, both cameras,
/// every command topic heard); e-stopped, it is not, and says what to do; gone, its topics are
/// silent. Nothing is published while listening.
#[test]
fn the_status_check_sees_what_an_operator_must_know() {
    let Some(master) = shared_master() else { return };
    let start = start_args();
    let mut fake = Fake::spawn(master, &fake_args(&["--name", "fake_baxter_status", "--prefix", "/status"], &start));
    let config =
        RosConfig { node_name: "drape_status_check".into(), ..RosConfig::default() }.with_topic_prefix("/status");
    // The fake starts within the first listen; a second one sees it settled.
    let _ = drape_runtime::ros::status(&config, Duration::from_millis(1500)).unwrap();
    let ready = drape_runtime::ros::status(&config, Duration::from_millis(1000)).unwrap();
    assert!(ready.master_reachable && ready.ready(), "{:#?}", ready.problems);
    assert!(ready.robot.is_some_and(|r| r.enabled && !r.stopped));
    let topic = |s: &drape_runtime::ros::RobotStatus, what: &str| {
        s.topics.iter().find(|t| t.what == what).unwrap_or_else(|| panic!("no {what} in {s:#?}")).clone()
    };
    let joints = topic(&ready, "joint states");
    assert!(joints.rate_hz.is_some_and(|r| (50.0..150.0).contains(&r)), "{joints:?}");
    assert_eq!(joints.last.as_deref(), Some("left and right arm joints"));
    let camera = topic(&ready, "shape camera");
    assert!(camera.rate_hz.is_some_and(|r| (5.0..15.0).contains(&r)), "{camera:?}");
    assert!(camera.last.as_deref().is_some_and(|l| l.contains("16UC1")), "{camera:?}");
    assert_eq!(ready.commands.len(), 4);
    assert!(ready.commands.iter().all(|c| !c.subscribers.is_empty()), "{:?}", ready.commands);
    assert!(fake.received().is_empty(), "the status check sent {:?}", fake.received());

    fake.switch("estop");
    let stopped = drape_runtime::ros::status(&config, Duration::from_millis(500)).unwrap();
    assert!(!stopped.ready());
    assert!(stopped.problems.iter().any(|p| p.contains("e-stopped by the e-stop button")), "{:?}", stopped.problems);

    fake.kill();
    let gone = drape_runtime::ros::status(&config, Duration::from_millis(500)).unwrap();
    assert!(gone.master_reachable && !gone.ready());
    assert!(gone.problems.iter().any(|p| p.contains("nothing on /status/robot/joint_states")), "{:?}", gone.problems);
}
