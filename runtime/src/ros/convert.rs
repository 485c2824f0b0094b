//! Pure conversions between Baxter's messages and drape's types (no ROS connection needed).

use drape_compiler::plan::Trajectory;
use drape_core::Arm;
use drape_robot::CameraRole;
use drape_robot::{DOF, Joints};

use super::msg::baxter_core_msgs::{AssemblyState, EndEffectorState, JointCommand};
use super::msg::sensor_msgs::{Image, JointState};
use crate::backend::{CameraFrame, GripperState};

/// Baxter's joint name suffixes in drape's joint order (the description's: s0 s1 e0 e1 w0 w1 w2).
pub const JOINT_SUFFIXES: [&str; DOF] = ["s0", "s1", "e0", "e1", "w0", "w1", "w2"];

/// Baxter's hardware id of its electric parallel gripper, as reported in `EndEffectorState::id`.
pub const ELECTRIC_GRIPPER_ID: u32 = 65538;

/// Baxter's joint names of `arm` in drape's joint order, e.g. `left_s0 .. left_w2`.
pub fn joint_names(arm: Arm) -> [String; DOF] {
    JOINT_SUFFIXES.map(|s| format!("{}_{s}", arm.name()))
}

/// Seconds of a ROS time stamp.
pub fn seconds(t: rosrust::Time) -> f64 {
    f64::from(t.sec) + f64::from(t.nsec) * 1e-9
}

/// The 7 joint positions of `arm` in drape's order from a joint state that names them (in any
/// order, among other joints, as Baxter publishes both arms, the head and the grippers in one
/// message). `Ok(None)`: the message does not name this arm's joints.
pub fn arm_positions(state: &JointState, arm: Arm) -> Result<Option<Joints>, String> {
    if state.name.len() != state.position.len() {
        return Err(format!(
            "a joint state names {} joints but has {} positions",
            state.name.len(),
            state.position.len()
        ));
    }
    let mut out = [0.0; DOF];
    for (i, name) in joint_names(arm).iter().enumerate() {
        let Some(k) = state.name.iter().position(|n| n == name) else {
            return Ok(None);
        };
        let p = state.position[k];
        if !p.is_finite() {
            return Err(format!("joint {name} reports a non-finite position {p}"));
        }
        out[i] = p;
    }
    Ok(Some(out))
}

/// A position-mode command for `arm`.
pub fn joint_command(arm: Arm, joints: &Joints) -> JointCommand {
    JointCommand { mode: JointCommand::POSITION_MODE, command: joints.to_vec(), names: joint_names(arm).to_vec() }
}

/// What drape reads from Baxter's `/robot/state` (`baxter_core_msgs/AssemblyState`): whether
/// the motors are enabled and whether an e-stop holds them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct RobotEnable {
    /// Enabled and ready to operate (not homing, say).
    pub ready: bool,
    /// The motors are enabled.
    pub enabled: bool,
    /// An e-stop is asserted.
    pub stopped: bool,
    /// A component reports an error (not always fatal: Baxter can be enabled with one).
    pub error: bool,
    /// `AssemblyState::ESTOP_BUTTON_*`.
    pub estop_button: u8,
    /// `AssemblyState::ESTOP_SOURCE_*`.
    pub estop_source: u8,
}

impl RobotEnable {
    /// Reads the message.
    pub fn from_msg(m: &AssemblyState) -> RobotEnable {
        RobotEnable {
            ready: m.ready,
            enabled: m.enabled,
            stopped: m.stopped,
            error: m.error,
            estop_button: m.estop_button,
            estop_source: m.estop_source,
        }
    }

    /// Why the robot cannot be commanded now, with what to do; `None` when it can (enabled, no
    /// e-stop). An error flag alone does not stop it: Baxter reports non-fatal errors while
    /// enabled.
    pub fn refusal(&self) -> Option<String> {
        if self.stopped {
            let source = match self.estop_source {
                AssemblyState::ESTOP_SOURCE_USER => "the e-stop button",
                AssemblyState::ESTOP_SOURCE_FAULT => "a joint fault (the motor controller)",
                AssemblyState::ESTOP_SOURCE_BRAIN => "a lapse of the robot's heartbeat",
                _ => "an unknown source",
            };
            let button = match self.estop_button {
                AssemblyState::ESTOP_BUTTON_PRESSED => "; release the button, then",
                _ => ";",
            };
            return Some(format!(
                "it is e-stopped by {source}{button} reset and enable it (`rosrun baxter_tools enable_robot.py -r -e`)"
            ));
        }
        if !self.enabled {
            return Some("it is disabled; enable it (`rosrun baxter_tools enable_robot.py -e`)".into());
        }
        None
    }
}

/// What drape reads from an `EndEffectorState`.
#[derive(Debug, Clone, PartialEq)]
pub struct GripperReport {
    /// The hardware id (to address commands to).
    pub id: u32,
    /// Position, percent of travel (0 closed, 100 open).
    pub position: f64,
    /// Tristate flags: `Some(true|false)`, `None` when the gripper says unknown (2).
    pub calibrated: Option<bool>,
    /// Whether the gripper reports an object.
    pub gripping: bool,
    /// Whether it is moving.
    pub moving: bool,
    /// Whether a grip ran to the end of travel without meeting anything.
    pub missed: bool,
    /// Whether the gripper is in an error state.
    pub error: bool,
    /// Sender and sequence number of the last command it handled.
    pub command_sender: String,
    /// See `command_sender`.
    pub command_sequence: u32,
}

fn tristate(v: u8) -> Option<bool> {
    match v {
        EndEffectorState::STATE_FALSE => Some(false),
        EndEffectorState::STATE_TRUE => Some(true),
        _ => None,
    }
}

impl GripperReport {
    /// Reads a state message; `Err` for a position that is not a number.
    pub fn from_msg(m: &EndEffectorState) -> Result<GripperReport, String> {
        let position = f64::from(m.position);
        if !position.is_finite() {
            return Err(format!("gripper {} reports a non-finite position {position}", m.id));
        }
        Ok(GripperReport {
            id: m.id,
            position: position
                .clamp(f64::from(EndEffectorState::POSITION_CLOSED), f64::from(EndEffectorState::POSITION_OPEN)),
            calibrated: tristate(m.calibrated),
            gripping: tristate(m.gripping) == Some(true),
            moving: tristate(m.moving) == Some(true),
            missed: tristate(m.missed) == Some(true),
            error: tristate(m.error) == Some(true),
            command_sender: m.command_sender.clone(),
            command_sequence: m.command_sequence,
        })
    }

    /// drape's view of it.
    pub fn state(&self) -> GripperState {
        GripperState { opening: self.position / 100.0, gripping: self.gripping, moving: self.moving }
    }
}

/// Decodes a depth image: `16UC1` (millimetres; `mono16`, as some drivers label it, alike) or `32FC1` (metres; NaN, infinite, negative or
/// beyond 65.535 m read as 0 = no reading), either byte order, any row padding.
pub fn depth_frame(image: &Image, camera: CameraRole) -> Result<CameraFrame, String> {
    let (w, h) = (image.width as usize, image.height as usize);
    let bytes_per_pixel = match image.encoding.as_str() {
        "16UC1" | "mono16" => 2,
        "32FC1" => 4,
        other => {
            return Err(format!("encoding {other:?} is not a depth encoding (use 16UC1 millimetres or 32FC1 metres)"));
        }
    };
    let step = image.step as usize;
    if w == 0 || h == 0 {
        return Err(format!("the image is empty ({w} x {h})"));
    }
    if step < w * bytes_per_pixel {
        return Err(format!("row step {step} bytes is shorter than {w} pixels of {bytes_per_pixel} bytes"));
    }
    let needed = step * (h - 1) + w * bytes_per_pixel;
    if image.data.len() < needed {
        return Err(format!(
            "{} bytes of data for a {w} x {h} image with step {step} (needs {needed})",
            image.data.len()
        ));
    }
    let big = image.is_bigendian != 0;
    let mut depth_mm = Vec::with_capacity(w * h);
    for row in 0..h {
        let line = &image.data[row * step..row * step + w * bytes_per_pixel];
        if bytes_per_pixel == 2 {
            depth_mm.extend(line.chunks_exact(2).map(|b| {
                let b = [b[0], b[1]];
                if big { u16::from_be_bytes(b) } else { u16::from_le_bytes(b) }
            }));
        } else {
            depth_mm.extend(line.chunks_exact(4).map(|b| {
                let b = [b[0], b[1], b[2], b[3]];
                let metres = if big { f32::from_be_bytes(b) } else { f32::from_le_bytes(b) };
                let mm = f64::from(metres) * 1000.0;
                if mm.is_finite() && mm > 0.0 && mm.round() <= f64::from(u16::MAX) { mm.round() as u16 } else { 0 }
            }));
        }
    }
    Ok(CameraFrame { camera, time: seconds(image.header.stamp), width: image.width, height: image.height, depth_mm })
}

/// Where the trajectory puts `arm` at `t` seconds: linear in joint space between waypoints
/// (the plan's contract for both joint and finely sampled Cartesian motions), the first
/// point before the start, the last after the end. `None` if the arm does not move.
pub fn sample(trajectory: &Trajectory, arm: Arm, t: f64) -> Option<Joints> {
    let points = &trajectory.points;
    let first = points.first()?.arm(arm)?;
    if t <= points[0].time {
        return Some(first.joints);
    }
    for pair in points.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        if t <= b.time {
            let (ja, jb) = (a.arm(arm)?.joints, b.arm(arm)?.joints);
            let span = b.time - a.time;
            if span <= 0.0 {
                return Some(jb);
            }
            let s = (t - a.time) / span;
            return Some(std::array::from_fn(|i| ja[i] + s * (jb[i] - ja[i])));
        }
    }
    points.last()?.arm(arm).map(|p| p.joints)
}

/// The largest absolute difference and its joint index.
pub fn max_error(a: &Joints, b: &Joints) -> (usize, f64) {
    (0..DOF).map(|i| (i, (a[i] - b[i]).abs())).fold((0, 0.0), |m, x| if x.1 > m.1 { x } else { m })
}

#[cfg(test)]
mod tests {
    use super::*;
    use drape_compiler::plan::{ArmPoint, Motion, Waypoint};
    use drape_core::Pose;

    fn state(names: &[&str], positions: &[f64]) -> JointState {
        JointState {
            name: names.iter().map(|s| s.to_string()).collect(),
            position: positions.to_vec(),
            ..JointState::default()
        }
    }

    #[test]
    fn joint_states_are_read_by_name_in_baxters_alphabetical_order() {
        // Baxter publishes its joints sorted by name, head and torso included.
        let names = [
            "head_nod", "head_pan", "left_e0", "left_e1", "left_s0", "left_s1", "left_w0", "left_w1", "left_w2",
            "right_e0", "right_e1", "right_s0", "right_s1", "right_w0", "right_w1", "right_w2", "torso_t0",
        ];
        let positions: Vec<f64> = (0..names.len()).map(|i| i as f64).collect();
        let s = state(&names, &positions);
        assert_eq!(arm_positions(&s, Arm::Left).unwrap(), Some([4.0, 5.0, 2.0, 3.0, 6.0, 7.0, 8.0]));
        assert_eq!(arm_positions(&s, Arm::Right).unwrap(), Some([11.0, 12.0, 9.0, 10.0, 13.0, 14.0, 15.0]));
        let head_only = state(&["head_pan"], &[0.1]);
        assert_eq!(arm_positions(&head_only, Arm::Left).unwrap(), None);
        let short = state(&names, &positions[..3]);
        assert!(arm_positions(&short, Arm::Left).unwrap_err().contains("17 joints but has 3"));
        let mut nan = positions.clone();
        nan[6] = f64::NAN;
        assert!(arm_positions(&state(&names, &nan), Arm::Left).unwrap_err().contains("left_w0"));
    }

    #[test]
    fn commands_use_position_mode_and_baxters_names() {
        let c = joint_command(Arm::Right, &[0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]);
        assert_eq!(c.mode, 1);
        assert_eq!(c.names, ["right_s0", "right_s1", "right_e0", "right_e1", "right_w0", "right_w1", "right_w2"]);
        assert_eq!(c.command, [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]);
    }

    fn image(encoding: &str, big: bool, width: u32, step: u32, pixels: &[f64]) -> Image {
        let mut data = Vec::new();
        let rows = pixels.len() / width as usize;
        for r in 0..rows {
            let start = data.len();
            for &p in &pixels[r * width as usize..(r + 1) * width as usize] {
                match (encoding, big) {
                    ("16UC1", false) => data.extend((p as u16).to_le_bytes()),
                    ("16UC1", true) => data.extend((p as u16).to_be_bytes()),
                    ("32FC1", false) => data.extend((p as f32).to_le_bytes()),
                    (_, _) => data.extend((p as f32).to_be_bytes()),
                }
            }
            data.resize(start + step as usize, 0xAB);
        }
        Image {
            height: rows as u32,
            width,
            encoding: encoding.into(),
            is_bigendian: u8::from(big),
            step,
            data,
            ..Image::default()
        }
    }

    #[test]
    fn depth_in_millimetres_and_metres_decodes_alike() {
        let mm = image("16UC1", false, 3, 8, &[0.0, 800.0, 1000.0, 65535.0, 1.0, 2.0]);
        let f = depth_frame(&mm, CameraRole::Shape).unwrap();
        assert_eq!((f.width, f.height), (3, 2));
        assert_eq!(f.depth_mm, [0, 800, 1000, 65535, 1, 2]);
        let be = image("16UC1", true, 3, 6, &[0.0, 800.0, 1000.0, 65535.0, 1.0, 2.0]);
        assert_eq!(depth_frame(&be, CameraRole::Shape).unwrap().depth_mm, f.depth_mm);
        let m = image("32FC1", false, 3, 12, &[f64::NAN, 0.8, 1.0, 70.0, -1.0, 0.0021]);
        assert_eq!(depth_frame(&m, CameraRole::Configuration).unwrap().depth_mm, [0, 800, 1000, 0, 0, 2]);
        let mbe = image("32FC1", true, 3, 16, &[f64::INFINITY, 0.8, 1.0, 70.0, -1.0, 0.0021]);
        assert_eq!(depth_frame(&mbe, CameraRole::Configuration).unwrap().depth_mm, [0, 800, 1000, 0, 0, 2]);
    }

    #[test]
    fn bad_images_say_what_is_wrong() {
        let rgb = Image { encoding: "rgb8".into(), width: 1, height: 1, step: 3, data: vec![0; 3], ..Image::default() };
        assert!(depth_frame(&rgb, CameraRole::Shape).unwrap_err().contains("16UC1"));
        let mut short = image("16UC1", false, 3, 6, &[1.0; 6]);
        short.data.truncate(7);
        assert!(depth_frame(&short, CameraRole::Shape).unwrap_err().contains("needs 12"));
        let mut narrow = image("16UC1", false, 3, 6, &[1.0; 6]);
        narrow.step = 4;
        assert!(depth_frame(&narrow, CameraRole::Shape).unwrap_err().contains("step"));
        let empty = Image { encoding: "16UC1".into(), ..Image::default() };
        assert!(depth_frame(&empty, CameraRole::Shape).unwrap_err().contains("empty"));
    }

    #[test]
    fn gripper_states_are_read_with_tristates() {
        let m = EndEffectorState {
            id: ELECTRIC_GRIPPER_ID,
            calibrated: 2,
            gripping: 1,
            moving: 0,
            missed: 0,
            error: 0,
            position: 12.5,
            command_sender: "drape".into(),
            command_sequence: 4,
            ..EndEffectorState::default()
        };
        let r = GripperReport::from_msg(&m).unwrap();
        assert_eq!(r.calibrated, None);
        assert!(r.gripping && !r.moving && !r.missed);
        assert_eq!(r.state(), GripperState { opening: 0.125, gripping: true, moving: false });
        let nan = EndEffectorState { position: f32::NAN, ..m };
        assert!(GripperReport::from_msg(&nan).is_err());
    }

    fn point(time: f64, j: f64) -> Waypoint {
        Waypoint { time, left: Some(ArmPoint { joints: [j; DOF], pose: Pose::IDENTITY }), right: None }
    }

    #[test]
    fn trajectories_are_sampled_linearly_between_waypoints() {
        let t = Trajectory {
            motion: Motion::Joint,
            fine_tune_slot: None,
            points: vec![point(0.0, 0.0), point(1.0, 1.0), point(1.0, 1.5), point(3.0, 0.5)],
        };
        assert_eq!(sample(&t, Arm::Left, -1.0), Some([0.0; DOF]));
        assert_eq!(sample(&t, Arm::Left, 0.25), Some([0.25; DOF]));
        assert_eq!(sample(&t, Arm::Left, 2.0), Some([1.0; DOF]));
        assert_eq!(sample(&t, Arm::Left, 9.0), Some([0.5; DOF]));
        assert_eq!(sample(&t, Arm::Right, 0.5), None);
        assert_eq!(max_error(&[0.0, 0.1, -0.3, 0.0, 0.0, 0.0, 0.0], &[0.0; DOF]), (2, 0.3));
    }
}
