//! The workcell: where the table and the cameras are, in Baxter's `base` frame (metres).
//!
//! Cameras are placed by `eye`, `target` and `up` rather than by a quaternion, so that a person can
//! read and edit a hand-eye calibration; [`Camera::pose`] turns them into the optical frame
//! (z forward, x right, y down, as ROS's `*_optical_frame`).

use std::path::{Path, PathBuf};

use drape_core::Pose;
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// The default workcell, matching the thesis's lab (see `strategies/workcell.ron`).
pub const DEFAULT_WORKCELL_RON: &str = include_str!("../../strategies/workcell.ron");

/// The table, an axis-aligned box in `base` under its top surface.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table {
    /// Centre of the top surface, in `base`.
    pub top_center: [f64; 3],
    /// Extent of the top along base x (depth, away from the robot) and y (width).
    pub size: [f64; 2],
    /// Thickness of the top (its collision box goes this far below the surface).
    pub thickness: f64,
    /// Friction coefficient of the top (used by the simulator).
    pub friction: f64,
}

impl Table {
    /// Height of the top surface in `base`.
    pub fn top_z(&self) -> f64 {
        self.top_center[2]
    }

    /// The edge nearest the robot (smallest x): its x coordinate.
    pub fn near_edge_x(&self) -> f64 {
        self.top_center[0] - self.size[0] / 2.0
    }

    /// The edge farthest from the robot (largest x): its x coordinate.
    pub fn far_edge_x(&self) -> f64 {
        self.top_center[0] + self.size[0] / 2.0
    }

    /// Whether the point (x, y) in `base` lies over the table top.
    pub fn contains_xy(&self, x: f64, y: f64) -> bool {
        (x - self.top_center[0]).abs() <= self.size[0] / 2.0 && (y - self.top_center[1]).abs() <= self.size[1] / 2.0
    }
}

/// What a camera is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraRole {
    /// The wide camera that watches the lift for GarNet (shape).
    Shape,
    /// The close camera that sees the hanging garment for KCNet and fine-tuning.
    Configuration,
}

/// Pinhole intrinsics in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Focal length along x.
    pub fx: f64,
    /// Focal length along y.
    pub fy: f64,
    /// Principal point x.
    pub cx: f64,
    /// Principal point y.
    pub cy: f64,
}

/// A depth camera and its hand-eye calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// A name for messages and file names.
    pub name: String,
    /// What the camera is used for.
    pub role: CameraRole,
    /// Pinhole intrinsics.
    pub intrinsics: Intrinsics,
    /// Optical centre in `base`.
    pub eye: [f64; 3],
    /// A point the optical axis passes through, in `base`.
    pub target: [f64; 3],
    /// World direction that appears up in the image.
    pub up: [f64; 3],
    /// Depth readings outside `[min, max]` metres are missing (0 in the image).
    pub depth_range: [f64; 2],
}

impl Camera {
    /// The optical frame in `base`: z along the view direction, x to the image's right, y down.
    pub fn pose(&self) -> Isometry3<f64> {
        let eye = Vector3::from(self.eye);
        let z = (Vector3::from(self.target) - eye).normalize();
        let x = z.cross(&Vector3::from(self.up)).normalize();
        let y = z.cross(&x);
        let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
        Isometry3::from_parts(Translation3::from(eye), UnitQuaternion::from_rotation_matrix(&rot))
    }

    /// The optical frame as a [`Pose`].
    pub fn pose_in_base(&self) -> Pose {
        Pose::from_isometry(&self.pose())
    }

    /// Projects a point in `base` to pixel coordinates and depth (metres along the optical axis),
    /// or `None` behind the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<(f64, f64, f64)> {
        let c = self.pose().inverse_transform_point(p);
        (c.z > 1e-9).then(|| {
            let k = &self.intrinsics;
            (k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy, c.z)
        })
    }

    /// Back-projects pixel (u, v) with depth `z` (metres along the optical axis) to `base`.
    pub fn unproject(&self, u: f64, v: f64, z: f64) -> Point3<f64> {
        let k = &self.intrinsics;
        let c = Point3::new((u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z);
        self.pose().transform_point(&c)
    }
}

/// The robot description in use and its tool.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotRef {
    /// Path of the robot description RON, relative to the workcell file.
    pub description: PathBuf,
    /// Distance from `<side>_hand` to the gripper frame along the hand's z axis, metres
    /// (electric gripper, extended fingers: 0.1577; standard fingers: 0.12).
    pub tool_offset: f64,
}

/// Everything around the robot that plans and simulations depend on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Workcell {
    /// A name for messages.
    pub name: String,
    /// Robot description and tool.
    pub robot: RobotRef,
    /// The table.
    pub table: Table,
    /// The depth cameras.
    pub cameras: Vec<Camera>,
    /// Height of the lab floor in `base`, metres (Baxter's `base` stands about 0.93 m above the floor
    /// on its pedestal). The simulator's cloth collides with it; a garment that falls off the
    /// table lands there. Defaults to [`DEFAULT_FLOOR_Z`] when a workcell file does not say.
    #[serde(default = "default_floor_z")]
    pub floor_z: f64,
}

/// Baxter's `base` frame on the standard pedestal is about 0.93 m above the floor (the height at
/// which Rethink's simulator spawns it, and the pedestal's height with its base plate).
pub const DEFAULT_FLOOR_Z: f64 = -0.93;

fn default_floor_z() -> f64 {
    DEFAULT_FLOOR_Z
}

/// A workcell file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum WorkcellError {
    /// Unreadable file.
    #[error("cannot read workcell {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Not valid RON for a workcell.
    #[error("workcell {path} is not valid: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// RON's message, with line and column.
        message: String,
    },
    /// Valid RON, impossible geometry.
    #[error("workcell {path}: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong and what to change.
        message: String,
    },
}

impl Workcell {
    /// The built-in default (the thesis's lab).
    pub fn default_lab() -> Workcell {
        Workcell::from_ron(DEFAULT_WORKCELL_RON, Path::new("strategies/workcell.ron"))
            .expect("the built-in workcell is valid")
    }

    /// Parses and validates workcell RON; `path` is only used in messages.
    pub fn from_ron(text: &str, path: &Path) -> Result<Workcell, WorkcellError> {
        let cell: Workcell = ron::from_str(text)
            .map_err(|e| WorkcellError::Parse { path: path.to_path_buf(), message: e.to_string() })?;
        cell.validate().map_err(|message| WorkcellError::Invalid { path: path.to_path_buf(), message })?;
        Ok(cell)
    }

    /// Reads a workcell file (a regular file of at most [`drape_core::TEXT_INPUT_LIMIT`] bytes).
    pub fn load(path: &Path) -> Result<Workcell, WorkcellError> {
        let text = drape_core::read_input_text(path, drape_core::TEXT_INPUT_LIMIT)
            .map_err(|source| WorkcellError::Io { path: path.to_path_buf(), source })?;
        Workcell::from_ron(&text, path)
    }

    /// The first camera with `role`.
    pub fn camera(&self, role: CameraRole) -> Option<&Camera> {
        self.cameras.iter().find(|c| c.role == role)
    }

    fn validate(&self) -> Result<(), String> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let list = |v: &[f64]| v.iter().map(|x| num(*x)).collect::<Vec<_>>().join(", ");
        if self.name.len() > MAX_NAME {
            return Err(format!("the name is {} bytes long, at most {MAX_NAME}", self.name.len()));
        }
        let t = &self.table;
        if !finite(&t.top_center) || t.top_center.iter().any(|x| x.abs() > MAX_EXTENT) {
            return Err(format!(
                "table top_center ({}) must be finite and within {MAX_EXTENT} m of the robot",
                list(&t.top_center)
            ));
        }
        if !t.size.iter().all(|s| s.is_finite() && *s > 0.0 && *s <= MAX_EXTENT) {
            return Err(format!("table size ({}) must be positive, finite and at most {MAX_EXTENT} m", list(&t.size)));
        }
        if !(t.thickness.is_finite() && t.thickness > 0.0 && t.thickness <= MAX_EXTENT) {
            return Err(format!(
                "table thickness {} m must be positive, finite and at most {MAX_EXTENT} m",
                num(t.thickness)
            ));
        }
        if !(self.floor_z.is_finite() && self.floor_z < t.top_z() - t.thickness) {
            return Err(format!(
                "floor_z {} m must be finite and below the table's underside ({} m)",
                num(self.floor_z),
                num(t.top_z() - t.thickness)
            ));
        }
        if !(t.friction.is_finite() && (0.0..=10.0).contains(&t.friction)) {
            return Err(format!("table friction {} must be a finite coefficient from 0 to 10", num(t.friction)));
        }
        if !(self.robot.tool_offset.is_finite() && (0.0..=0.3).contains(&self.robot.tool_offset)) {
            return Err(format!("tool_offset {} m is outside 0..0.3 m", num(self.robot.tool_offset)));
        }
        if self.cameras.len() > MAX_CAMERAS {
            return Err(format!("{} cameras, at most {MAX_CAMERAS}", self.cameras.len()));
        }
        for c in &self.cameras {
            let name = short(&c.name);
            let k = &c.intrinsics;
            if k.width == 0 || k.height == 0 || k.width > MAX_IMAGE_SIDE || k.height > MAX_IMAGE_SIDE {
                return Err(format!(
                    "camera `{name}`: the image is {} x {} pixels; each side must be 1 to {MAX_IMAGE_SIDE}",
                    k.width, k.height
                ));
            }
            if !(k.fx.is_finite() && k.fy.is_finite() && k.fx > 0.0 && k.fy > 0.0) {
                return Err(format!(
                    "camera `{name}`: focal lengths fx {} and fy {} must be positive and finite",
                    num(k.fx),
                    num(k.fy)
                ));
            }
            if !(k.cx.is_finite() && k.cy.is_finite()) {
                return Err(format!(
                    "camera `{name}`: the principal point ({}, {}) must be finite",
                    num(k.cx),
                    num(k.cy)
                ));
            }
            for (what, v) in [("eye", &c.eye), ("target", &c.target), ("up", &c.up)] {
                if !finite(v) || v.iter().any(|x| x.abs() > MAX_EXTENT) {
                    return Err(format!(
                        "camera `{name}`: {what} ({}) must be finite and within {MAX_EXTENT} m",
                        list(v)
                    ));
                }
            }
            let view = Vector3::from(c.target) - Vector3::from(c.eye);
            if view.norm() < 1e-6 || view.normalize().cross(&Vector3::from(c.up)).norm() < 1e-6 {
                return Err(format!(
                    "camera `{name}`: target must differ from eye and the view must not be parallel to up"
                ));
            }
            let [lo, hi] = c.depth_range;
            if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && hi > lo && hi <= MAX_EXTENT) {
                return Err(format!(
                    "camera `{name}`: depth_range must be [min, max] with max > min >= 0, finite, at most {MAX_EXTENT} m (found [{}, {}])",
                    num(lo),
                    num(hi)
                ));
            }
        }
        Ok(())
    }
}

/// Largest coordinate, size or depth in a workcell, metres (Baxter's cell is a few metres across).
const MAX_EXTENT: f64 = 100.0;
/// Largest camera image side, pixels (the Xtion's is 640; a 20000 x 20000 image is 3 GB of depth).
pub const MAX_IMAGE_SIDE: u32 = 4096;
/// Most cameras in a workcell.
const MAX_CAMERAS: usize = 16;
/// Longest workcell or camera name, bytes.
const MAX_NAME: usize = 256;

/// A number for a message: scientific notation when large.
fn num(x: f64) -> String {
    if x.is_finite() && x.abs() >= 1e6 { format!("{x:.3e}") } else { format!("{x}") }
}

/// A name for a message, cut to 60 characters.
fn short(s: &str) -> String {
    if s.chars().count() <= 60 { s.to_string() } else { format!("{}...", s.chars().take(57).collect::<String>()) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_lab_matches_the_thesis_numbers() {
        let cell = Workcell::default_lab();
        // The authors' lowest gripper targets are near z = -0.22 m, on the table.
        assert!((cell.table.top_z() + 0.22).abs() < 0.03, "table top at {}", cell.table.top_z());
        // The lifted garment hangs at about (0.55, 0.01, 0.40) in front of the robot, over the table.
        assert!(cell.table.contains_xy(0.55, 0.01));
        assert_eq!(cell.robot.tool_offset, 0.1577);
        // A workcell file without `floor_z` gets the pedestal's floor.
        assert_eq!(cell.floor_z, DEFAULT_FLOOR_Z);
    }

    #[test]
    fn camera_frame_and_projection_agree() {
        let cell = Workcell::default_lab();
        let cam = cell.camera(CameraRole::Configuration).unwrap();
        let target = Point3::from(cam.target);
        let (u, v, z) = cam.project(&target).unwrap();
        assert!((u - cam.intrinsics.cx).abs() < 1e-9 && (v - cam.intrinsics.cy).abs() < 1e-9);
        let back = cam.unproject(u, v, z);
        assert!((back - target).norm() < 1e-9);
        // A point above the target appears higher in the image (smaller v).
        let (_, v_up, _) = cam.project(&(target + Vector3::new(0.0, 0.0, 0.1))).unwrap();
        assert!(v_up < v);
    }

    #[test]
    fn bad_workcells_are_errors() {
        let bad = DEFAULT_WORKCELL_RON.replace("thickness: 0.04", "thickness: -1.0");
        assert!(matches!(Workcell::from_ron(&bad, Path::new("w.ron")), Err(WorkcellError::Invalid { .. })));
        // NaN and infinity anywhere, and cameras too large to allocate.
        for (from, to) in [
            ("thickness: 0.04", "thickness: NaN"),
            ("thickness: 0.04", "thickness: inf"),
            ("friction: 0.5", "friction: NaN"),
            ("width: 640", "width: 20000"),
        ] {
            assert!(DEFAULT_WORKCELL_RON.contains(from), "{from}");
            let bad = DEFAULT_WORKCELL_RON.replacen(from, to, 1);
            let e = Workcell::from_ron(&bad, Path::new("w.ron")).unwrap_err();
            assert!(matches!(e, WorkcellError::Invalid { .. }), "{to}: {e}");
        }
        let cell = Workcell::default_lab();
        let mut nan_eye = cell.clone();
        nan_eye.cameras[0].eye[0] = f64::NAN;
        assert!(nan_eye.validate().unwrap_err().contains("eye"));
        let mut nan_cx = cell.clone();
        nan_cx.cameras[0].intrinsics.cx = f64::INFINITY;
        assert!(nan_cx.validate().unwrap_err().contains("principal point"));
        let mut nan_f = cell;
        nan_f.cameras[0].intrinsics.fx = f64::NAN;
        assert!(nan_f.validate().unwrap_err().contains("focal"));
        // A file nested 20,000 levels deep is a parse error, not a stack overflow.
        let deep = format!("{}{}", "(".repeat(20_000), ")".repeat(20_000));
        assert!(matches!(Workcell::from_ron(&deep, Path::new("w.ron")), Err(WorkcellError::Parse { .. })));
        assert!(matches!(Workcell::from_ron("(name: 1)", Path::new("w.ron")), Err(WorkcellError::Parse { .. })));
        let above = DEFAULT_WORKCELL_RON.replace("cameras: [", "floor_z: 0.5, cameras: [");
        assert!(matches!(Workcell::from_ron(&above, Path::new("w.ron")), Err(WorkcellError::Invalid { .. })));
        let lower = DEFAULT_WORKCELL_RON.replace("cameras: [", "floor_z: -1.0, cameras: [");
        assert_eq!(Workcell::from_ron(&lower, Path::new("w.ron")).unwrap().floor_z, -1.0);
    }
}
