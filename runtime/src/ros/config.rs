//! Topics, rates and timeouts of the ROS backend.

use drape_core::Arm;
use drape_robot::CameraRole;
use serde::{Deserialize, Serialize};

/// The placeholder replaced by `left` or `right` in per-arm topic names.
pub const SIDE: &str = "{side}";

/// Baxter drops out of position control when commands stop for longer than its joint command
/// timeout (0.2 s by default), so drape never streams slower than this.
pub const MIN_COMMAND_RATE: f64 = 5.0;

/// How the ROS backend talks to Baxter. Every field has a default (Baxter's own topic names,
/// 100 Hz streaming), so a RON or JSON file only needs the fields it changes.
///
/// The ROS master is found the usual ROS way: `ROS_MASTER_URI`, and `ROS_HOSTNAME` or `ROS_IP`
/// for the address other nodes reach drape at.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RosConfig {
    /// drape's ROS node name (must be unique on the master).
    pub node_name: String,
    /// `sensor_msgs/JointState` with both arms, by joint name.
    pub joint_states_topic: String,
    /// `baxter_core_msgs/AssemblyState`: enabled, e-stopped. Nothing is commanded unless it says
    /// enabled and not stopped.
    pub robot_state_topic: String,
    /// The robot state older than this stops any command, seconds (Baxter publishes it
    /// continuously; `drape robot status` shows at what rate).
    pub robot_state_max_age: f64,
    /// `baxter_core_msgs/JointCommand` per arm; `{side}` is `left` or `right`.
    pub joint_command_topic: String,
    /// `baxter_core_msgs/EndEffectorCommand` per gripper; `{side}` is `left` or `right`.
    pub gripper_command_topic: String,
    /// `baxter_core_msgs/EndEffectorState` per gripper; `{side}` is `left` or `right`.
    pub gripper_state_topic: String,
    /// `std_msgs/Float64` per arm for [`RosConfig::speed_ratio`]; `{side}` is `left` or `right`.
    pub speed_ratio_topic: String,
    /// If set, published (latched) once on connect: Baxter's position-mode speed limit as a
    /// fraction of its maximum joint speeds (Baxter's default is 0.3, slower than most plans).
    pub speed_ratio: Option<f64>,
    /// `sensor_msgs/Image` depth topics (`16UC1` millimetres or `32FC1` metres), per camera.
    pub depth_topics: Vec<DepthTopic>,
    /// Joint commands per second while following a trajectory (at least 5 Hz for Baxter).
    pub command_rate: f64,
    /// Robot state older than this makes [`crate::RobotBackend::state`] fail, seconds (the
    /// other calls use their `Tolerances::max_state_age`).
    pub max_state_age: f64,
    /// Largest distance between the measured joints and a trajectory's first waypoint before it
    /// is started, radians; further away, nothing is sent (the robot would jump).
    pub start_tolerance: f64,
    /// Largest distance between the measured and the commanded joints while following, radians
    /// (a blocked or stalled arm); `None` checks only the end of each motion.
    pub path_tolerance: Option<f64>,
    /// Time allowed on connect for the master, the robot's state and its command subscribers.
    pub connect_timeout: f64,
    /// How often the master is contacted to check it is alive, seconds.
    pub master_check_period: f64,
    /// No answer from the master for this long means the connection is lost, seconds.
    pub master_timeout: f64,
    /// Position error (percent of the gripper's travel) within which a gripper has reached its
    /// commanded position; Baxter's `dead_zone` parameter (5 by default).
    pub gripper_dead_zone: f64,
    /// A gripper command is published again at this period until the gripper echoes it, seconds
    /// (as `baxter_interface` does).
    pub gripper_resend_period: f64,
    /// Whether a gripper command counts as handled only once the gripper echoes its sender and
    /// sequence number in its state (Baxter does); without, the position test alone decides
    /// after [`RosConfig::gripper_resend_period`].
    pub gripper_requires_echo: bool,
    /// Time allowed for a fresh depth image, seconds.
    pub depth_timeout: f64,
}

/// A depth camera's image topic.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DepthTopic {
    /// Which of the workcell's cameras.
    pub camera: CameraRole,
    /// The `sensor_msgs/Image` topic.
    pub topic: String,
}

impl Default for RosConfig {
    fn default() -> RosConfig {
        RosConfig {
            node_name: "drape".into(),
            joint_states_topic: "/robot/joint_states".into(),
            robot_state_topic: "/robot/state".into(),
            robot_state_max_age: 1.0,
            joint_command_topic: "/robot/limb/{side}/joint_command".into(),
            gripper_command_topic: "/robot/end_effector/{side}_gripper/command".into(),
            gripper_state_topic: "/robot/end_effector/{side}_gripper/state".into(),
            speed_ratio_topic: "/robot/limb/{side}/set_speed_ratio".into(),
            speed_ratio: None,
            depth_topics: vec![
                DepthTopic { camera: CameraRole::Shape, topic: "/drape/shape_camera/depth/image_raw".into() },
                DepthTopic {
                    camera: CameraRole::Configuration,
                    topic: "/drape/configuration_camera/depth/image_raw".into(),
                },
            ],
            command_rate: 100.0,
            max_state_age: 0.5,
            start_tolerance: 0.05,
            path_tolerance: Some(0.3),
            connect_timeout: 5.0,
            master_check_period: 0.25,
            master_timeout: 1.0,
            gripper_dead_zone: 5.0,
            gripper_resend_period: 0.25,
            gripper_requires_echo: true,
            depth_timeout: 1.0,
        }
    }
}

/// A [`RosConfig`] that cannot work, with the field at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("ros config field `{field}`: {message}")]
pub struct ConfigError {
    /// The field.
    pub field: &'static str,
    /// What is wrong and what to change.
    pub message: String,
}

impl RosConfig {
    /// A per-arm topic with `{side}` replaced.
    pub fn arm_topic(pattern: &str, arm: Arm) -> String {
        pattern.replace(SIDE, arm.name())
    }

    /// The same configuration with every topic moved under `prefix` (e.g. `/sim2`), for a
    /// robot whose topics are namespaced.
    pub fn with_topic_prefix(mut self, prefix: &str) -> RosConfig {
        let prefix = prefix.trim_end_matches('/');
        for topic in [
            &mut self.joint_states_topic,
            &mut self.robot_state_topic,
            &mut self.joint_command_topic,
            &mut self.gripper_command_topic,
            &mut self.gripper_state_topic,
            &mut self.speed_ratio_topic,
        ] {
            *topic = format!("{prefix}{topic}");
        }
        for d in &mut self.depth_topics {
            d.topic = format!("{prefix}{}", d.topic);
        }
        self
    }

    /// Reads a RON file of the fields to change (the others keep their defaults) and checks it.
    pub fn load(path: &std::path::Path) -> Result<RosConfig, ConfigError> {
        let field = "file";
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError { field, message: format!("cannot read {}: {e}", path.display()) })?;
        let config: RosConfig =
            ron::from_str(&text).map_err(|e| ConfigError { field, message: format!("{}:{e}", path.display()) })?;
        config.validate()?;
        Ok(config)
    }

    /// The depth topic of `camera`, if configured.
    pub fn depth_topic(&self, camera: CameraRole) -> Option<&str> {
        self.depth_topics.iter().find(|d| d.camera == camera).map(|d| d.topic.as_str())
    }

    /// Checks every field; the error names the field and what to change.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let err = |field: &'static str, message: String| Err(ConfigError { field, message });
        if self.node_name.is_empty() || !self.node_name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return err(
                "node_name",
                format!("{:?} must be a non-empty ROS name of letters, digits and `_`", self.node_name),
            );
        }
        let topics = [
            ("joint_states_topic", &self.joint_states_topic, false),
            ("robot_state_topic", &self.robot_state_topic, false),
            ("joint_command_topic", &self.joint_command_topic, true),
            ("gripper_command_topic", &self.gripper_command_topic, true),
            ("gripper_state_topic", &self.gripper_state_topic, true),
            ("speed_ratio_topic", &self.speed_ratio_topic, true),
        ];
        for (field, topic, per_arm) in topics {
            check_topic(field, topic)?;
            if per_arm && !topic.contains(SIDE) {
                return err(field, format!("{topic:?} must contain `{SIDE}` (one topic per arm)"));
            }
        }
        for (i, d) in self.depth_topics.iter().enumerate() {
            check_topic("depth_topics", &d.topic)?;
            if self.depth_topics[..i].iter().any(|e| e.camera == d.camera) {
                return err("depth_topics", format!("the {:?} camera is listed twice", d.camera));
            }
        }
        if let Some(r) = self.speed_ratio
            && !(r.is_finite() && r > 0.0 && r <= 1.0)
        {
            return err("speed_ratio", format!("{r} must be in (0, 1]"));
        }
        if !(self.command_rate.is_finite() && (MIN_COMMAND_RATE..=1000.0).contains(&self.command_rate)) {
            return err(
                "command_rate",
                format!(
                    "{} Hz must be between {MIN_COMMAND_RATE} Hz (Baxter's joint command timeout is 0.2 s) and 1000 Hz",
                    self.command_rate
                ),
            );
        }
        let positive = [
            ("max_state_age", self.max_state_age),
            ("robot_state_max_age", self.robot_state_max_age),
            ("start_tolerance", self.start_tolerance),
            ("connect_timeout", self.connect_timeout),
            ("master_check_period", self.master_check_period),
            ("master_timeout", self.master_timeout),
            ("gripper_resend_period", self.gripper_resend_period),
            ("depth_timeout", self.depth_timeout),
            ("path_tolerance", self.path_tolerance.unwrap_or(1.0)),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0 && v < 1e6) {
                return err(field, format!("{v} must be a positive number of seconds or radians (under 1e6)"));
            }
        }
        if self.master_timeout < self.master_check_period {
            return err(
                "master_timeout",
                format!(
                    "{} s is shorter than master_check_period ({} s): every check would time out",
                    self.master_timeout, self.master_check_period
                ),
            );
        }
        if !(self.gripper_dead_zone.is_finite() && self.gripper_dead_zone > 0.0 && self.gripper_dead_zone < 50.0) {
            return err("gripper_dead_zone", format!("{} must be in (0, 50) percent", self.gripper_dead_zone));
        }
        Ok(())
    }
}

fn check_topic(field: &'static str, topic: &str) -> Result<(), ConfigError> {
    let ok = topic.starts_with('/')
        && topic.len() > 1
        && topic.chars().all(|c| c.is_ascii_alphanumeric() || "_/{}".contains(c))
        && !topic.contains("//");
    if ok {
        Ok(())
    } else {
        Err(ConfigError {
            field,
            message: format!("{topic:?} must be an absolute ROS topic name like `/robot/joint_states`"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_baxters_topics_and_valid() {
        let c = RosConfig::default();
        c.validate().unwrap();
        assert_eq!(RosConfig::arm_topic(&c.joint_command_topic, Arm::Left), "/robot/limb/left/joint_command");
        assert_eq!(RosConfig::arm_topic(&c.gripper_state_topic, Arm::Right), "/robot/end_effector/right_gripper/state");
        let p = c.with_topic_prefix("/t1/");
        assert_eq!(p.joint_states_topic, "/t1/robot/joint_states");
        assert_eq!(p.robot_state_topic, "/t1/robot/state");
        assert!(p.depth_topics.iter().all(|d| d.topic.starts_with("/t1/drape/")));
        p.validate().unwrap();
    }

    #[test]
    fn bad_fields_are_named() {
        let slow = RosConfig { command_rate: 2.0, ..RosConfig::default() };
        let e = slow.validate().unwrap_err();
        assert_eq!(e.field, "command_rate");
        assert!(e.to_string().contains("0.2 s"), "{e}");
        let shared = RosConfig { joint_command_topic: "/robot/joint_command".into(), ..RosConfig::default() };
        assert_eq!(shared.validate().unwrap_err().field, "joint_command_topic");
        let relative = RosConfig { joint_states_topic: "robot/joint_states".into(), ..RosConfig::default() };
        assert_eq!(relative.validate().unwrap_err().field, "joint_states_topic");
        let nan = RosConfig { max_state_age: f64::NAN, ..RosConfig::default() };
        assert_eq!(nan.validate().unwrap_err().field, "max_state_age");
        let ratio = RosConfig { speed_ratio: Some(1.5), ..RosConfig::default() };
        assert_eq!(ratio.validate().unwrap_err().field, "speed_ratio");
        let mut twice = RosConfig::default();
        twice.depth_topics[1].camera = CameraRole::Shape;
        assert_eq!(twice.validate().unwrap_err().field, "depth_topics");
    }

    #[test]
    fn partial_files_fill_in_defaults_and_unknown_fields_are_refused() {
        let c: RosConfig = ron::from_str("(command_rate: 50.0, speed_ratio: Some(0.8))").unwrap();
        assert_eq!(c.command_rate, 50.0);
        assert_eq!(c.joint_states_topic, "/robot/joint_states");
        assert!(ron::from_str::<RosConfig>("(comand_rate: 50.0)").is_err());
    }

    #[test]
    fn a_file_names_where_it_is_wrong() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ros.ron");
        std::fs::write(&path, "(\n  robot_state_max_age: 2.0,\n)").unwrap();
        assert_eq!(RosConfig::load(&path).unwrap().robot_state_max_age, 2.0);
        std::fs::write(&path, "(\n  comand_rate: 50.0,\n)").unwrap();
        let e = RosConfig::load(&path).unwrap_err().to_string();
        assert!(e.contains("ros.ron:2:") && e.contains("comand_rate"), "{e}");
        std::fs::write(&path, "(command_rate: 1.0)").unwrap();
        assert_eq!(RosConfig::load(&path).unwrap_err().field, "command_rate");
        assert!(RosConfig::load(&dir.path().join("none.ron")).unwrap_err().to_string().contains("cannot read"));
    }
}
