#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod collision;
pub mod description;
pub mod ik;
pub mod kinematics;
pub mod rng;
pub mod urdf;
pub mod workcell;

use std::path::{Path, PathBuf};

pub use collision::{CollisionModel, Contact, FreeIkError, Proximity};
pub use description::{
    ArmDescription, BAXTER_RON, Body, ChainLink, Collider, DisabledPair, DisabledReason, EXTENDED_FINGERS_OFFSET,
    Geometry, JointDescription, JointKind, Limits, Origin, RobotDescription, STANDARD_FINGERS_OFFSET,
};
pub use drape_core::Arm;
pub use ik::{IkFailure, IkOptions, IkSolution, IkTarget, Orientation};
pub use kinematics::{Chain, DOF, Frame, Jacobian, Joints, JointsError, NearLimit};
/// The `nalgebra` this crate's API uses.
pub use nalgebra;
pub use urdf::{CollisionExtras, ImportOptions, Imported, UrdfError};
pub use workcell::{Camera, CameraRole, Intrinsics, Table, Workcell, WorkcellError};

/// A robot description file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    /// Unreadable file.
    #[error("cannot read robot description {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Not valid RON for a description (the message carries RON's line and column).
    #[error("robot description {path} is not valid: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// RON's message, with line and column.
        message: String,
    },
    /// Valid RON, unusable robot.
    #[error("robot description {path}: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong and what to change.
        message: String,
    },
}

/// A robot ready to compute with: its description and both compiled arms.
#[derive(Debug, Clone)]
pub struct Robot {
    description: RobotDescription,
    left: Chain,
    right: Chain,
}

impl Robot {
    /// The built-in Baxter (`robot/baxter.ron`, compiled into the crate).
    pub fn baxter() -> Robot {
        Robot::from_ron(BAXTER_RON, Path::new("robot/baxter.ron")).expect("the built-in robot description is valid")
    }

    /// Reads a user's description file.
    pub fn load(path: &Path) -> Result<Robot, RobotError> {
        let text =
            std::fs::read_to_string(path).map_err(|source| RobotError::Io { path: path.to_path_buf(), source })?;
        Robot::from_ron(&text, path)
    }

    /// Parses, validates and compiles description RON; `path` is only used in messages.
    pub fn from_ron(text: &str, path: &Path) -> Result<Robot, RobotError> {
        let d = RobotDescription::from_ron(text, path)?;
        Robot::from_description(d).map_err(|message| RobotError::Invalid { path: path.to_path_buf(), message })
    }

    /// Compiles a description (validating it first).
    pub fn from_description(description: RobotDescription) -> Result<Robot, String> {
        description.validate()?;
        let chain = |side: Arm| -> Result<Chain, String> {
            let arm = description.arm(side).ok_or_else(|| format!("the description has no {side} arm"))?;
            Chain::try_new(arm, description.tool_offset)
        };
        let (left, right) = (chain(Arm::Left)?, chain(Arm::Right)?);
        Ok(Robot { description, left, right })
    }

    /// The same robot with another tool offset (e.g. [`STANDARD_FINGERS_OFFSET`]). The collision model keeps the
    /// description's finger geometry, which for the built-in Baxter is the longer, extended fingers.
    pub fn with_tool_offset(&self, offset: f64) -> Result<Robot, String> {
        let mut description = self.description.clone();
        description.tool_offset = offset;
        Ok(Robot {
            description,
            left: self.left.with_tool_offset(offset)?,
            right: self.right.with_tool_offset(offset)?,
        })
    }

    /// The description it was built from.
    pub fn description(&self) -> &RobotDescription {
        &self.description
    }

    /// One arm's kinematics.
    pub fn arm(&self, side: Arm) -> &Chain {
        match side {
            Arm::Left => &self.left,
            Arm::Right => &self.right,
        }
    }

    /// The tool offset in use, metres.
    pub fn tool_offset(&self) -> f64 {
        self.description.tool_offset
    }
}
