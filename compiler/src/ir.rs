//! The checked IR: what a strategy that passed the front-end checks means, in numbers.
//!
//! This is the contract between the front end (names, units, types, gripper-state rules) and the
//! back end (kinematics, collision checks, lowering to a time-parameterised plan). A
//! [`CheckedStrategy`] exists only for strategies without errors, so the back end may rely on:
//!
//! - **Units and frames.** Every number is SI (metres, radians, seconds, m/s) and every position,
//!   vector and direction is in Baxter's `base` frame (x forward, away from the robot; y to the
//!   robot's left; z up). Table references and `in table` literals are already resolved with the
//!   workcell's table.
//! - **Designed poses.** Each arm has a *designed* pose at every point of the strategy: its start
//!   pose, then the target of every step that moves it. Relative positions (`left + (..)`) are
//!   resolved against these designed poses, not against where the robot will really be after
//!   fine-tuning; the runtime applies fine-tune corrections and the back end must verify that the
//!   whole correction envelope ([`FineTune`]) stays reachable.
//! - **State.** `holding` is tracked exactly as the front end checked it: an arm grasps only when
//!   open, releases only when holding, stretch and slide happen with both arms holding, the
//!   garment is released on the table, and nothing is held at the end.
//! - **Routines** are expanded where they are called: each step says where it is written
//!   ([`Step::source`]) and through which `do` statements it was reached ([`Step::called_from`]).
//! - **Orientation** is a constraint ([`Orientation`]): a fixed quaternion, only the approach axis
//!   (rotation about it left to IK), or free. A target written without an orientation keeps the
//!   arm's current constraint.
//! - **Speeds** are `None` where the strategy gave none: the back end picks its default.
//!
//! Spans ([`SourceRef`]) index into the [`SourceMap`](drape_grammar::diagnostics::SourceMap) of the
//! [`Report`](crate::Report) that produced the IR.

use std::path::PathBuf;

use drape_core::{Arm, StrategyId};
use drape_grammar::Span;
use drape_grammar::diagnostics::FileId;
use serde::{Deserialize, Serialize};

/// A vector or point in `base`, metres (directions: unit length).
pub type Vec3 = [f64; 3];

/// A place in the sources of the report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct SourceRef {
    /// The file (index into the report's source map).
    pub file: FileId,
    /// The bytes.
    pub span: Span,
}

pub use crate::plan::PerArm;

/// A strategy that passed every front-end check.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckedStrategy {
    /// Which (shape, configuration) it is for.
    pub id: StrategyId,
    /// Its `///` doc comment, one line per line, leading space removed.
    pub docs: String,
    /// The file it is written in (as shown in diagnostics).
    pub path: PathBuf,
    /// The `strategy SHAPE/N` header.
    pub source: SourceRef,
    /// The garment's limits for this shape, if a `garment` block gives them.
    pub garment: Option<GarmentLimits>,
    /// The state the strategy starts in.
    pub start: StartState,
    /// The steps, routines expanded.
    pub steps: Vec<Step>,
}

impl CheckedStrategy {
    /// The first paragraph of the docs on one line, or empty.
    pub fn summary(&self) -> String {
        self.docs.lines().take_while(|l| !l.trim().is_empty()).map(str::trim).collect::<Vec<_>>().join(" ")
    }
}

/// Per-shape limits from a `garment` block.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GarmentLimits {
    /// Largest distance between the grippers while both hold the garment, metres.
    pub max_stretch: Option<f64>,
    /// The `garment` block.
    pub source: SourceRef,
}

/// Where a gripper is meant to be and how it may be turned.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ArmPose {
    /// Position of the gripper frame (the `tool_offset` point between the fingers), `base`, metres.
    pub position: Vec3,
    /// The orientation constraint.
    pub orientation: Orientation,
}

/// An orientation constraint for the gripper frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Orientation {
    /// Any orientation (no `pointing`, `rpy`, `quat` anywhere so far for this arm).
    Free,
    /// The gripper's approach axis (tool z) points along `axis` (unit, `base`); the rotation
    /// about it is free (`pointing DIR` without `yaw`).
    Axis {
        /// Unit vector in `base`.
        axis: Vec3,
    },
    /// Fully fixed (`pointing DIR yaw A`, `rpy`, `quat`): unit quaternion `[x, y, z, w]`, `w >= 0`,
    /// rotating the tool frame into `base`.
    Fixed {
        /// `[x, y, z, w]`.
        quaternion: [f64; 4],
    },
}

impl Orientation {
    /// The constraint a fraction `t` (0-1) of the way from `self` to `to`, for a gripper that turns
    /// evenly along a line: fixed orientations by spherical interpolation, approach axes by
    /// turning the axis (the rotation about it stays free); between kinds, the axes turn and the
    /// rotation about them is free until `to` holds at the end. From or to `Free`, `to` holds
    /// from the first step on.
    pub fn towards(&self, to: &Orientation, t: f64) -> Orientation {
        use drape_robot::nalgebra::{Quaternion, UnitQuaternion, Vector3};
        let unit = |q: [f64; 4]| UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2]));
        let axis_of = |o: &Orientation| match *o {
            Orientation::Axis { axis } => Some(Vector3::from(axis)),
            Orientation::Fixed { quaternion } => Some(unit(quaternion) * Vector3::z()),
            Orientation::Free => None,
        };
        if t <= 0.0 {
            return *self;
        }
        if t >= 1.0 || self == to {
            return *to;
        }
        match (*self, *to) {
            (Orientation::Fixed { quaternion: a }, Orientation::Fixed { quaternion: b }) => {
                let q = unit(a).slerp(&unit(b), t);
                let sign = if q.w < 0.0 { -1.0 } else { 1.0 };
                Orientation::Fixed { quaternion: [q.i * sign, q.j * sign, q.k * sign, q.w * sign] }
            }
            _ => match (axis_of(self), axis_of(to)) {
                (Some(a), Some(b)) => {
                    let d = a * (1.0 - t) + b * t;
                    // Opposite axes have no way between them: keep the start until the end.
                    if d.norm() < 1e-6 { *self } else { Orientation::Axis { axis: d.normalize().into() } }
                }
                _ => *to,
            },
        }
    }
}

/// An arm's pose and whether its gripper holds the garment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ArmState {
    /// Designed pose.
    pub pose: ArmPose,
    /// Gripper closed on the garment.
    pub holding: bool,
}

/// The `start` statement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StartState {
    /// The arm the garment hangs from (the other arm starts open).
    pub holder: Arm,
    /// Both arms' start poses (the free arm's from `start ..., ARM at POSE` or its `home`).
    pub poses: PerArm<ArmPose>,
    /// The statement.
    pub source: SourceRef,
}

/// One step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Step {
    /// What happens.
    pub action: Action,
    /// The statement (in a routine's file when it came from a routine).
    pub source: SourceRef,
    /// The `do` statements that led here, outermost first (empty for a strategy's own statements).
    pub called_from: Vec<SourceRef>,
    /// Both arms after the step.
    pub after: PerArm<ArmState>,
}

/// The actions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Action {
    /// Go to the pre-grasp point (if any), move straight in to the target, close, retreat (if any).
    Grasp(Grasp),
    /// Open the grippers, in this order (both at once for `release both`).
    Release {
        /// The arms that open.
        arms: Vec<Arm>,
    },
    /// Move both holding arms apart along an axis.
    Stretch(Stretch),
    /// Lay the stretched garment on the table across an edge.
    Slide(Slide),
    /// Move one or both arms (at the same time) through waypoints.
    Move(Move),
    /// Do nothing for a while.
    Wait {
        /// Seconds.
        seconds: f64,
    },
}

/// A grasp.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Grasp {
    /// The arm that grasps (it was open).
    pub arm: Arm,
    /// The designed grasp pose (before fine-tuning).
    pub target: ArmPose,
    /// The pre-grasp point and the straight line in.
    pub approach: Option<Approach>,
    /// The move after closing.
    pub retreat: Option<Retreat>,
    /// How the target is corrected against the garment's point cloud at run time.
    pub fine_tune: Option<FineTune>,
}

/// `approach from DIR by LEN`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Approach {
    /// Unit vector from the target towards the pre-grasp point.
    pub from: Vec3,
    /// Distance of the pre-grasp point from the target, metres.
    pub distance: f64,
    /// `target + from * distance`.
    pub pre_grasp: Vec3,
}

/// `retreat DIR by LEN`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Retreat {
    /// Unit vector of the motion.
    pub direction: Vec3,
    /// Metres.
    pub distance: f64,
    /// `target + direction * distance`: the arm's designed position after the grasp.
    pub end: Vec3,
}

pub use crate::plan::Feature;

/// Fine-tune parameters (thesis 7.3.5): snap the designed point to a feature of the garment's
/// point cloud (by default the nearest point).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FineTune {
    /// Which garment point is taken.
    pub feature: Feature,
    /// Only cloud points whose offset from the designed point is in this region count.
    pub search: Correction,
    /// The corrections the compiler verifies (the runtime verifies any other correction inside
    /// the search region before it moves, or refuses it).
    pub max_correction: Correction,
    /// Added to the snapped point, metres (`base`).
    pub offset: Vec3,
}

/// A correction limit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Correction {
    /// `|correction| <= radius`.
    Sphere {
        /// Metres.
        radius: f64,
    },
    /// `|correction_i| <= half_extents[i]` per base axis (the authors' 0.3 m per-axis abort).
    Box {
        /// Metres.
        half_extents: Vec3,
    },
}

impl From<Correction> for crate::plan::Envelope {
    fn from(c: Correction) -> crate::plan::Envelope {
        match c {
            Correction::Sphere { radius } => crate::plan::Envelope::Sphere { radius },
            Correction::Box { half_extents } => crate::plan::Envelope::Box { half_extents },
        }
    }
}

/// A stretch: each arm moves half the change of separation, in opposite directions along `axis`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stretch {
    /// Unit axis; the arm further along it moves in `+axis`.
    pub axis: Vec3,
    /// Separation along the axis before, metres.
    pub from_separation: f64,
    /// Separation along the axis after, metres (for a span-relative stretch, the middle of the
    /// range the runtime may choose from).
    pub to_separation: f64,
    /// `to P% of span`: the fraction of the cloth's length between the grippers, measured at run
    /// time, that the separation becomes (between `from_separation` and `max_separation`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub span_fraction: Option<f64>,
    /// The largest separation a span-relative stretch may reach (the garment's max_stretch).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_separation: Option<f64>,
    /// m/s.
    pub speed: Option<f64>,
    /// Straight-line motion of each gripper (orientations unchanged).
    pub motion: PerArm<Segment>,
}

/// A straight segment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    /// From.
    pub start: Vec3,
    /// To.
    pub end: Vec3,
}

/// Which table edge.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TableEdge {
    /// The edge nearest the robot (smallest x).
    Near,
    /// The far edge.
    Far,
    /// The +y edge.
    Left,
    /// The -y edge.
    Right,
}

/// A slide (thesis stage 5). Both grippers keep their offsets from their midpoint. Phase 1: the
/// midpoint moves at its current height to `advance` past the end point, along the edge's inward
/// normal (over the table); phase 2: it moves in a straight line down and back to the end point,
/// both grippers ending at the end point's height. The garment hanging below the grippers is laid
/// on the table in front of the final grip line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Slide {
    /// The edge the garment is drawn across.
    pub edge: TableEdge,
    /// Unit vector from that edge into the table.
    pub inward: Vec3,
    /// Metres past the end point (default: the height the midpoint descends).
    pub advance: f64,
    /// m/s.
    pub speed: Option<f64>,
    /// Each gripper's path.
    pub paths: PerArm<SlidePath>,
    /// Each gripper's orientation when the slide starts (kept over the table, phase 1).
    pub start_orientation: PerArm<Orientation>,
    /// What the grippers turn to while they go down onto the table (phase 2); `None` keeps them.
    pub turn: Option<Orientation>,
}

/// One gripper's slide path.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SlidePath {
    /// Where it starts.
    pub start: Vec3,
    /// End of phase 1: over the table, at the start height.
    pub over: Vec3,
    /// End of phase 2: just above the table near the edge.
    pub end: Vec3,
}

/// A move of one or both arms (simultaneous).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Move {
    /// m/s.
    pub speed: Option<f64>,
    /// One per moving arm.
    pub motions: Vec<ArmMotion>,
}

/// One arm's part of a move.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmMotion {
    /// The arm.
    pub arm: Arm,
    /// Waypoints in order (each keeps the arm's orientation constraint unless it gives one).
    pub via: Vec<ArmPose>,
    /// Final pose.
    pub target: ArmPose,
}
