//! The real Baxter over ROS 1 (feature `ros`), with [rosrust](https://docs.rs/rosrust).
//!
//! [`RosBackend`] implements [`crate::RobotBackend`] on Baxter's own topics:
//!
//! | what | topic | message |
//! |---|---|---|
//! | joint commands | `/robot/limb/<side>/joint_command` | `baxter_core_msgs/JointCommand`, `POSITION_MODE`, `left_s0 .. left_w2` |
//! | gripper commands | `/robot/end_effector/<side>_gripper/command` | `baxter_core_msgs/EndEffectorCommand`, `go` with `{"position": 0 or 100}` |
//! | robot state | `/robot/state` | `baxter_core_msgs/AssemblyState`: nothing is sent unless enabled and not e-stopped |
//! | joint state | `/robot/joint_states` | `sensor_msgs/JointState` (both arms, by joint name) |
//! | gripper state | `/robot/end_effector/<side>_gripper/state` | `baxter_core_msgs/EndEffectorState` |
//! | depth | one per camera, configurable | `sensor_msgs/Image`, `16UC1` mm or `32FC1` m |
//! | camera info | beside each depth topic (`.../camera_info`) | `sensor_msgs/CameraInfo` (published by the simulated Baxter) |
//!
//! Trajectories are streamed at [`RosConfig::command_rate`] (100 Hz by default, like Baxter's
//! own trajectory action server; Baxter drops out of position control below 5 Hz). The message
//! definitions are drape's copies in `runtime/msg/` of Baxter's `baxter_core_msgs` and ROS's
//! `sensor_msgs`/`std_msgs`; their MD5 sums are tested against the robot's.
//!
//! [`status`] listens without moving anything and says whether drape could run now (`drape robot
//! status`). [`fake`] is a stand-in Baxter node (the `drape-fake-baxter` bin) for tests and dry runs.
//! [`sim_baxter`] is the simulated Baxter behind the same topics: the cloth simulator, Baxter's
//! controllers and the two Xtions, for `drape run --backend ros` without the robot (`drape sim serve`).
//!
//! ```no_run
//! use drape_runtime::ros::{RosBackend, RosConfig};
//! use drape_runtime::RobotBackend;
//!
//! // ROS_MASTER_URI and ROS_IP (or ROS_HOSTNAME) come from the environment, as for any node.
//! let mut baxter = RosBackend::connect(RosConfig { speed_ratio: Some(0.8), ..RosConfig::default() })?;
//! let state = baxter.state()?;
//! println!("left arm at {:?}", state.joints.left);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod backend;
mod config;
pub mod convert;
pub mod fake;
pub mod msg;
mod node;
pub mod sim_baxter;
mod status;

pub use backend::{ConnectError, RosBackend};
pub use config::{ConfigError, DepthTopic, MIN_COMMAND_RATE, RosConfig, SIDE};
pub use convert::{RobotEnable, joint_names};
pub use node::{LoopStats, NodeError, Stopped, UnknownSwitch, camera_info_topic};
pub use status::{CommandTopic, RobotStatus, TopicStatus, status};
