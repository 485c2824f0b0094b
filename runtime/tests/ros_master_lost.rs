//! A ROS master that dies mid-run is a lost connection, although the robot's state keeps
//! flowing over the nodes' direct links (ROS 1 needs the master only to set links up).
//! Its own binary: it kills its own roscore.
#![cfg(feature = "ros")]

mod ros_support;

use std::time::{Duration, Instant};

use drape_core::Arm;
use drape_runtime::ros::{RosBackend, RosConfig};
use drape_runtime::{BackendError, RobotBackend, Tolerances};
use ros_support::*;

#[test]
fn a_master_that_dies_is_a_lost_connection() {
    if !roscore_installed() {
        return;
    }
    let mut master = Roscore::start();
    use_master(&master);
    let start = start_args();
    let args: Vec<&str> = start.iter().map(String::as_str).collect();
    let fake = Fake::spawn(&master, &args);
    let config = RosConfig { node_name: "drape_master_lost".into(), connect_timeout: 10.0, ..RosConfig::default() };
    let (period, timeout) = (config.master_check_period, config.master_timeout);
    let mut baxter = RosBackend::connect(config).expect("connects");
    baxter.state().expect("fresh state");

    master.kill_hard();
    let killed = Instant::now();
    assert!(!master_answers(master.port), "the master is gone");
    let err = loop {
        match baxter.state() {
            Ok(_) => {
                assert!(killed.elapsed().as_secs_f64() < timeout + period + 1.0, "still fine after the master died")
            }
            Err(e) => break e,
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let noticed = killed.elapsed().as_secs_f64();
    match &err {
        BackendError::Disconnected(why) => assert!(why.contains("ROS master"), "{why}"),
        other => panic!("expected Disconnected, got {other}"),
    }
    println!("master loss noticed {noticed:.3} s after it died");
    assert!(noticed < timeout + period + 1.0, "noticed {noticed:.2} s after the master died");
    // The robot itself still answers: it is the master's loss that stops the run.
    let before = joint_commands(&fake.received(), Arm::Left).len();
    let plan = three_step_plan();
    let first = plan.trajectories().next().unwrap().1;
    assert!(matches!(baxter.follow(first, &Tolerances::default()), Err(BackendError::Disconnected(_))));
    assert_eq!(joint_commands(&fake.received(), Arm::Left).len(), before, "no command sent without a master");
    drop(baxter);
}
