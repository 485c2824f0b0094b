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
//! The `drape-fake-baxter` bin runs it; see its `--help`. The topic plumbing and Baxter's
//! controllers are shared with the simulated Baxter ([`super::sim_baxter`]) in `node.rs`.

use drape_robot::{DOF, Joints};
use std::sync::mpsc::Receiver;

use drape_compiler::plan::PerArm;
use drape_core::Arm;
use serde::{Deserialize, Serialize};

use super::RosConfig;
use super::msg::sensor_msgs::Image;
use super::node::{self, Body, DepthJob, DepthOut, GripperSim, Model, Motion, NodeConfig, NodeError};
pub use super::node::{BAXTER_VELOCITY_LIMITS, Received, Switch, switches_from_stdin};
use crate::backend::BackendError;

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

/// The fake's world: nothing to touch but the `object` switch, a fixed depth pattern to see.
struct FakeBody {
    images: Vec<Image>,
}

impl Body for FakeBody {
    fn close(&mut self, model: &Model, arm: Arm) -> Result<bool, BackendError> {
        Ok(model.grippers.get(arm).object)
    }

    fn open(&mut self, _: Arm) -> Result<(), BackendError> {
        Ok(())
    }

    fn advance(&mut self, model: &mut Model, dt: f64, motion: &Motion) -> Result<(), BackendError> {
        node::step(model, dt, motion);
        Ok(())
    }

    fn depth_job(&mut self) -> DepthJob {
        let images = self.images.clone();
        Box::new(move || images.into_iter().map(|image| DepthOut { image, info: None }).collect())
    }
}

fn depth_image(d: &FakeDepth) -> Image {
    node::depth_image(d.width, d.height, &depth_pattern(d.width, d.height), &d.encoding, "fake_depth")
}

/// Runs the fake Baxter until an [`Switch::Exit`] arrives on `switches` (or its sender is
/// dropped), calling `report` for every command received. The ROS master comes from
/// `ROS_MASTER_URI`, as for any node.
pub fn run(
    config: FakeConfig,
    switches: Receiver<Switch>,
    report: impl Fn(&Received) + Send + Sync + 'static,
) -> Result<(), NodeError> {
    for d in &config.depth {
        if !matches!(d.encoding.as_str(), "16UC1" | "32FC1") || d.width == 0 || d.height == 0 {
            return Err(NodeError::Setting {
                field: "depth",
                message: format!("depth topic {}: encoding must be 16UC1 or 32FC1 and the size non-zero", d.topic),
            });
        }
    }
    let node = NodeConfig {
        node_name: config.node_name.clone(),
        topic_prefix: config.topic_prefix.clone(),
        rate: config.rate,
        depth_rate: config.depth_rate,
        depth_topics: config.depth.iter().map(|d| d.topic.clone()).collect(),
        control_topic: "/fake_baxter/control".into(),
        master_timeout: None,
        warn_late: false,
    };
    let motion = Motion {
        velocity_limited: config.velocity_limited,
        object_position: config.object_position,
        gripper_speed: config.gripper_speed,
        command_timeout: config.command_timeout,
        smooth: false,
    };
    let model = Model::new(
        config.start,
        config.speed_ratio,
        PerArm { left: GripperSim::open(), right: GripperSim::open() },
        config.object,
    );
    let mut body = FakeBody { images: config.depth.iter().map(depth_image).collect() };
    node::serve(&node, &motion, model, &mut body, switches, report, || {}).map(|_| ())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_depth_pattern_has_a_garment_and_a_hole() {
        let p = depth_pattern(8, 4);
        assert_eq!(&p[..8], &[0, 1000, 1000, 1000, 1000, 1000, 1000, 1000]);
        assert_eq!(&p[8..16], &[0, 1000, 800, 800, 800, 800, 1000, 1000]);
        let image = depth_image(&FakeDepth { topic: "/d".into(), encoding: "16UC1".into(), width: 8, height: 4 });
        assert_eq!((image.step, image.data.len()), (16, 64));
        assert_eq!(u16::from_le_bytes([image.data[18], image.data[19]]), 1000);
    }

    #[test]
    fn the_fake_meets_what_the_object_switch_says() {
        let mut body = FakeBody { images: Vec::new() };
        let mut model = node::model_at(0.0);
        assert!(body.close(&model, Arm::Left).is_ok_and(|meets| !meets));
        model.grippers.left.object = true;
        assert!(body.close(&model, Arm::Left).is_ok_and(|meets| meets));
    }
}
