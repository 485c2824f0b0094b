//! The compiled plan: what the compiler proves and the runtime executes.
//!
//! A plan is one strategy lowered for one robot description and one workcell. Every motion in it
//! is a time-parameterised trajectory whose joint waypoints were solved, limit-checked and
//! collision-checked at compile time, so the runtime never sends a target that is not written
//! here, except a fine-tune correction inside a slot's verified envelope.
//!
//! Plans are RON files (`<shape>-<n>.plan.ron`) with a schema version and the hashes of what they
//! were compiled from, so a plan compiled against another strategy text, robot or workcell is
//! refused as stale rather than executed.
//!
//! ## Frames and timing
//!
//! Every [`ArmPoint::pose`] is the **gripper frame** in `base`: Baxter's `<side>_hand` frame moved
//! [`Header::tool_offset`] along its z axis, axes unchanged. So tool z points out between the
//! fingers (the approach direction) and the fingers close along tool y (the description's
//! `*_gripper_l_finger` / `*_r_finger` sit at +-2.6 cm on the hand's y axis): the simulator's
//! convention. Positions are the designed targets (the Cartesian line's point for straight
//! segments); orientations are the designed quaternion, or the one IK chose about a free approach
//! axis; forward kinematics of `joints` gives both within 0.1 mm and 0.1 degree.
//!
//! [`Step::duration`] is the sum of its trajectories' durations, [`Timing::gripper_time`] per
//! gripper command and its waits; fine-tune measurements take no planned time.
//!
//! ## Fine-tune slots
//!
//! A grasp with `fine_tune` owns a [`FineTuneSlot`]. The trajectories of that grasp (pre-grasp,
//! approach, retreat) carry `fine_tune_slot: Some(id)`: their Cartesian waypoints are the
//! *designed* ones, and at run time every waypoint position is shifted by the measured
//! correction `c` and re-solved by IK seeded from the nearest [`EnvelopeSample`] — except the very
//! first waypoint of the first tagged trajectory, which is where the arm already is when the grasp
//! begins and is not shifted (the free-space motion goes from there to the shifted pre-grasp). The
//! compiler
//! verified a grid of corrections covering the whole envelope (at `resolution`), including the
//! joint-space transition from each shifted final waypoint into the next untagged trajectory, so
//! any `c` inside the envelope is safe without re-planning and any `c` outside it is refused.

use std::path::{Path, PathBuf};

use drape_core::{Arm, Pose, StrategyId};
use drape_robot::Joints;
use serde::{Deserialize, Serialize};

mod freshness;

pub use freshness::{Stale, check_plan_fresh, source_hash};

/// The plan schema version this build writes and reads (2: [`Header::digest`]; 3: the zero
/// correction's verified sample is the designed path, and every sample keeps the waypoint's orientation).
pub const PLAN_SCHEMA: u32 = 3;

/// How deep a plan file's RON may nest (a compiled plan nests about 10 levels plus two per
/// routine call; the front end allows [`crate::bounds::MAX_NESTING`] of those).
pub const PLAN_RECURSION_LIMIT: usize = 256;

/// File-name suffix of plan files.
pub const PLAN_EXTENSION: &str = "plan.ron";

/// A compiled, checked strategy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Schema version ([`PLAN_SCHEMA`]).
    pub schema: u32,
    /// Provenance and summary.
    pub header: Header,
    /// The robot's state when the plan starts: one arm holds the lifted garment.
    pub start: StartState,
    /// The steps, in execution order.
    pub steps: Vec<Step>,
    /// The fine-tune slots, indexed by [`FineTuneSlot::id`].
    pub fine_tune_slots: Vec<FineTuneSlot>,
}

/// Where a plan came from, and what it needs to stay valid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// The drape version that compiled it.
    pub drape_version: String,
    /// Which (shape, configuration) it flattens.
    pub strategy: StrategyId,
    /// The strategy's doc comment.
    pub description: String,
    /// The strategy file, as given to the compiler.
    pub source: PathBuf,
    /// Hashes of the inputs (see [`Hashes`]).
    pub hashes: Hashes,
    /// Tool offset of the gripper frame from `<side>_hand`, metres.
    pub tool_offset: f64,
    /// Timing limits used for time parameterisation.
    pub timing: Timing,
    /// Total duration of all steps, seconds.
    pub duration: f64,
    /// SHA-256 of the plan's canonical RON with this field empty ([`Plan::compute_digest`]),
    /// written by the compiler ([`Plan::seal`]): any edit of the file shows. Not a signature:
    /// whoever can recompute it can forge it, which is why the runtime also re-verifies the whole
    /// plan ([`crate::verify`]).
    #[serde(default)]
    pub digest: String,
}

/// SHA-256 hex digests of a plan's inputs.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Hashes {
    /// The strategy source and every module it imports (in import order).
    pub source: String,
    /// The robot description in use (its canonical RON).
    pub robot: String,
    /// The workcell in use (its canonical RON).
    pub workcell: String,
}

/// Limits under which trajectories were time-parameterised.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Fraction of each joint's URDF velocity limit used (0..=1).
    pub velocity_scale: f64,
    /// Joint acceleration limit, rad/s^2.
    pub acceleration: f64,
    /// Default Cartesian speed for straight-line segments, m/s.
    pub cartesian_speed: f64,
    /// Seconds budgeted for each gripper command in step durations (added after schema 1's
    /// first release; plans without it read as 0).
    #[serde(default)]
    pub gripper_time: f64,
}

/// A value per arm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PerArm<T> {
    /// The left arm's.
    pub left: T,
    /// The right arm's.
    pub right: T,
}

impl<T> PerArm<T> {
    /// The value of `arm`.
    pub fn get(&self, arm: Arm) -> &T {
        match arm {
            Arm::Left => &self.left,
            Arm::Right => &self.right,
        }
    }

    /// The value of `arm`, mutably.
    pub fn get_mut(&mut self, arm: Arm) -> &mut T {
        match arm {
            Arm::Left => &mut self.left,
            Arm::Right => &mut self.right,
        }
    }
}

/// The state a plan starts from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StartState {
    /// The arm holding the garment (the garment hangs from it in its known configuration).
    pub holding: Arm,
    /// Joint positions, radians.
    pub joints: PerArm<Joints>,
    /// Gripper poses in `base`.
    pub poses: PerArm<Pose>,
}

/// Where in the strategy source a step comes from.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SourceSpan {
    /// The file.
    pub file: PathBuf,
    /// 1-based line of the first character.
    pub line: u32,
    /// 1-based column of the first character.
    pub column: u32,
    /// 1-based line of the last character.
    pub end_line: u32,
    /// 1-based column just after the last character.
    pub end_column: u32,
    /// For a step expanded from a routine: the `do` statement that called it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub called_from: Option<Box<SourceSpan>>,
}

/// What a step does, as written in the strategy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StepKind {
    /// `grasp`: pre-grasp, approach, close, optional retreat.
    Grasp,
    /// `release`: open one or both grippers.
    Release,
    /// `move`: free-space motion of one or both arms, possibly through waypoints.
    Move,
    /// `stretch`: both arms pull apart.
    Stretch,
    /// `slide`: both arms lay the garment onto the table.
    Slide,
    /// `wait`.
    Wait,
}

/// One statement of the strategy, lowered.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Step {
    /// Position in [`Plan::steps`].
    pub index: usize,
    /// What kind of statement it was.
    pub kind: StepKind,
    /// The statement as a person reads it, e.g. `grasp left at right + (10 cm, 0, -45 cm)`.
    pub label: String,
    /// Where it is in the source.
    pub span: SourceSpan,
    /// Seconds from the plan's start.
    pub start_time: f64,
    /// Seconds.
    pub duration: f64,
    /// What the robot does, in order.
    pub actions: Vec<Action>,
}

/// One thing the robot does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Action {
    /// Follow a trajectory.
    Move(Trajectory),
    /// Open or close a gripper and wait until it has.
    Gripper {
        /// Which gripper.
        arm: Arm,
        /// Open or close.
        command: GripperCommand,
    },
    /// Stand still.
    Wait {
        /// Seconds.
        duration: f64,
    },
    /// Measure the garment and fix the correction of a fine-tune slot; the following trajectories
    /// tagged with this slot are shifted by it.
    FineTune {
        /// Index into [`Plan::fine_tune_slots`].
        slot: usize,
    },
}

/// A gripper command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GripperCommand {
    /// Open the fingers (release).
    Open,
    /// Close the fingers (grasp); the runtime checks that something was caught.
    Close,
}

/// How the robot moves between waypoints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Motion {
    /// Free-space motion, linear in joint space between waypoints.
    Joint,
    /// A straight Cartesian line, sampled finely enough that joint interpolation between
    /// consecutive waypoints stays within the checked tolerance of the line.
    Cartesian,
}

/// A time-parameterised motion of one or both arms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// Joint-space or Cartesian.
    pub motion: Motion,
    /// The slot whose correction shifts these waypoints, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fine_tune_slot: Option<usize>,
    /// Waypoints; the first is where the motion starts, times are non-decreasing from 0.
    pub points: Vec<Waypoint>,
}

impl Trajectory {
    /// Duration, seconds.
    pub fn duration(&self) -> f64 {
        self.points.last().map_or(0.0, |p| p.time)
    }

    /// The arms this trajectory moves.
    pub fn arms(&self) -> Vec<Arm> {
        let first = self.points.first();
        Arm::BOTH.into_iter().filter(|a| first.is_some_and(|p| p.arm(*a).is_some())).collect()
    }
}

/// One point of a trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Waypoint {
    /// Seconds from the trajectory's start.
    pub time: f64,
    /// The left arm's target, if it moves.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub left: Option<ArmPoint>,
    /// The right arm's target, if it moves.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub right: Option<ArmPoint>,
}

impl Waypoint {
    /// The target of `arm`, if it moves.
    pub fn arm(&self, arm: Arm) -> Option<&ArmPoint> {
        match arm {
            Arm::Left => self.left.as_ref(),
            Arm::Right => self.right.as_ref(),
        }
    }
}

/// An arm's target at a waypoint: joints (what is sent) and the gripper pose they give (what
/// was checked and what a person reads).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmPoint {
    /// Joint positions, radians, in the description's joint order (s0 s1 e0 e1 w0 w1 w2).
    pub joints: Joints,
    /// Gripper frame in `base`.
    pub pose: Pose,
}

/// The region of corrections a fine-tune slot accepts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Envelope {
    /// `|c| <= radius`.
    Sphere {
        /// Metres.
        radius: f64,
    },
    /// `|c_i| <= half_extents[i]` on each base axis (the thesis authors' per-axis abort).
    Box {
        /// Metres.
        half_extents: [f64; 3],
    },
}

impl std::fmt::Display for Envelope {
    /// `a sphere of radius 5 cm`, `a box of +-(4, 4, 7) cm`: for people, not Debug.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let cm = |m: f64| {
            let v = (m * 1000.0).round() / 10.0;
            if v.is_finite() && v.abs() < 1e6 { format!("{v}") } else { format!("{:.3e}", m * 100.0) }
        };
        match *self {
            Envelope::Sphere { radius } => write!(f, "a sphere of radius {} cm", cm(radius)),
            Envelope::Box { half_extents: [x, y, z] } => {
                write!(f, "a box of +-({}, {}, {}) cm", cm(x), cm(y), cm(z))
            }
        }
    }
}

impl Envelope {
    /// Whether correction `c` (metres, base axes) is inside.
    pub fn contains(&self, c: [f64; 3]) -> bool {
        const EPS: f64 = 1e-9;
        match *self {
            Envelope::Sphere { radius } => (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt() <= radius + EPS,
            Envelope::Box { half_extents } => c.iter().zip(half_extents).all(|(x, h)| x.abs() <= h + EPS),
        }
    }
}

/// Which garment point a fine-tuned grasp takes from the point cloud (among the points inside
/// the slot's search region).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Feature {
    /// The point nearest the designed point (the thesis's rule, 7.3.5).
    #[default]
    Nearest,
    /// The lowest point (smallest base z): the thesis's second grasping point.
    Lowest,
    /// The point furthest along `direction` (unit, base axes).
    Extreme {
        /// Unit vector in `base`.
        direction: [f64; 3],
    },
    /// The far end of the lowest edge: of the search region's points at most [`CORNER_BAND`] of
    /// the hanging depth above the garment's lowest point (in the region of interest, inside the
    /// search region or not; depth measured from the other gripper), the one furthest from it
    /// horizontally, less [`CORNER_RISE_PENALTY`] times its height above it. Hanging from one
    /// corner, a rectangle's lowest edge runs from the opposite corner up to a corner adjacent to
    /// the held one: following the outline from the lowest point, that is the third grasping
    /// point (thesis Fig. 6.2). A region cut above the table still measures from the garment's
    /// real bottom.
    Corner,
    /// The corner at the other end of the held corner's long edge, as the corner network sees
    /// it: of the search region's points (in a box of the region's half extents, as the network
    /// was trained), the one whose pixel the network scores highest (`drape_perception::corner`;
    /// the runtime loads the network from `models/corner`, or `--models DIR`'s `corner/`). On 97
    /// held-out simulated towel hangs the shipped network took it in 62%, the [`Feature::Corner`]
    /// rule in 55% (models/README.md).
    LearnedCorner,
    /// Not a point but a separation: how far apart the two grippers holding the garment should be,
    /// `fraction` of the cloth's length between them (estimated at run time from how much the
    /// garment sags between them). The correction moves the slot's arm along `axis` (unit, from the
    /// other gripper towards it).
    Span {
        /// The fraction of the cloth's length (0 < fraction <= 1).
        fraction: f64,
        /// Unit vector in `base`.
        axis: [f64; 3],
        /// The separation the plan was designed to (along `axis`, metres): the correction is the
        /// chosen separation minus this.
        designed_separation: f64,
    },
}

/// Height band of [`Feature::Corner`], as a fraction of the hanging depth. A rigid W x L sheet
/// hung from a corner would put the lowest edge's far end 1/(1 + (L/W)²) of the depth above the
/// lowest point (24-35% for towels), but a band of half the depth, which takes it for any
/// proportions, did worse on 60 towel runs (garment seeds 950, run seeds 960-961): the right
/// gripper on a corner in 23 against 26, flat 9 against 11; of the 7 runs it changed, 6 took a
/// point 13-24 cm from a corner where this band took one within 2-9 cm. A draped towel does not
/// hang as a rigid sheet.
pub const CORNER_BAND: f64 = 0.3;

/// How much each metre of height above the lowest point counts against a [`Feature::Corner`]
/// candidate (the hem's far end, not a point up the side). Both constants were chosen on 80
/// simulated towel hangs (4 towels x 10 configurations x 2 seeds): 40% of the picks land within
/// 2 cm of the true corner, 50% within 8 cm.
pub const CORNER_RISE_PENALTY: f64 = 0.5;

impl Feature {
    /// How the feature is written in a strategy, e.g. `extreme (0, -1, 0)`.
    pub fn describe(&self) -> String {
        match self {
            Feature::Nearest => "nearest".into(),
            Feature::Lowest => "lowest".into(),
            Feature::Extreme { direction: d } => format!("extreme ({:.2}, {:.2}, {:.2})", d[0], d[1], d[2]),
            Feature::Corner => "corner".into(),
            Feature::LearnedCorner => "learned_corner".into(),
            Feature::Span { fraction, .. } => format!("{:.0}% of span", fraction * 100.0),
        }
    }
}

impl Envelope {
    /// Half extents of the envelope's bounding box, metres.
    pub fn half_extents(&self) -> [f64; 3] {
        match *self {
            Envelope::Sphere { radius } => [radius; 3],
            Envelope::Box { half_extents } => half_extents,
        }
    }
}

/// A grasp point the runtime corrects from the point cloud.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FineTuneSlot {
    /// Index in [`Plan::fine_tune_slots`].
    pub id: usize,
    /// The step (index into [`Plan::steps`]) of the grasp.
    pub step: usize,
    /// The arm that grasps.
    pub arm: Arm,
    /// The designed grasp point in `base`.
    pub designed: [f64; 3],
    /// Which candidate is grasped.
    #[serde(default)]
    pub feature: Feature,
    /// Only cloud points whose offset from `designed` lies in this region are candidates.
    pub search: Envelope,
    /// Offset added to the nearest garment point (base axes), metres.
    pub offset: [f64; 3],
    /// The corrections verified at compile time (corrected grasp point minus designed point, offset
    /// included); a correction outside it is verified by the runtime with the same checks before
    /// anything moves, or refused.
    pub envelope: Envelope,
    /// The grid of corrections the compiler verified.
    pub verified: VerifiedEnvelope,
    /// Whether the first tagged trajectory is shifted in proportion to how far along it each
    /// waypoint is (a stretch that ends the correction further on), the later ones by the whole
    /// correction; otherwise every tagged waypoint but the very first is shifted by the whole
    /// correction (a grasp).
    #[serde(default)]
    pub ramp: bool,
}

/// Evidence that a slot's whole envelope is reachable and collision-free.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VerifiedEnvelope {
    /// Grid spacing of the samples, metres.
    pub resolution: f64,
    /// One sample per grid point inside the envelope (the centre, zero correction, first: its
    /// joints are the designed path's, exactly).
    pub samples: Vec<EnvelopeSample>,
}

/// One verified correction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnvelopeSample {
    /// The correction, metres, base axes.
    pub correction: [f64; 3],
    /// For each waypoint of the slot's tagged trajectories, in plan order, the solved joints of
    /// the slot's arm with the correction applied: the waypoint's stored pose moved by it, its
    /// orientation kept (the target the runtime solves for).
    pub joints: Vec<Joints>,
}

impl FineTuneSlot {
    /// The verified sample nearest to correction `c` (the seed for run-time IK).
    pub fn nearest_sample(&self, c: [f64; 3]) -> Option<&EnvelopeSample> {
        let d2 = |s: &EnvelopeSample| (0..3).map(|i| (s.correction[i] - c[i]).powi(2)).sum::<f64>();
        self.verified.samples.iter().min_by(|a, b| d2(a).total_cmp(&d2(b)))
    }
}

/// A plan file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// Unreadable or unwritable.
    #[error("cannot access plan {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Not a plan: truncated, edited by hand, or another file.
    #[error("plan {path} is corrupt: {message}; recompile it with `drape compile`")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// RON's message with line and column, or the broken invariant.
        message: String,
    },
    /// Written by a drape with another plan schema.
    #[error("plan {path} has schema {found}, this drape reads schema {expected}; recompile it with `drape compile`")]
    Schema {
        /// The file.
        path: PathBuf,
        /// Its schema.
        found: u32,
        /// Ours.
        expected: u32,
    },
}

impl Plan {
    /// Serialises to pretty RON.
    pub fn to_ron(&self) -> String {
        let config = ron::ser::PrettyConfig::new().depth_limit(6).indentor("  ".to_string());
        ron::ser::to_string_pretty(self, config).expect("plans contain only serialisable data")
    }

    /// Parses and validates a plan; `path` is only used in messages.
    pub fn from_ron(text: &str, path: &Path) -> Result<Plan, PlanError> {
        #[derive(Deserialize)]
        struct SchemaOnly {
            schema: u32,
        }
        let corrupt = |message: String| PlanError::Corrupt { path: path.to_path_buf(), message };
        // Read the version first so that an older or newer schema is reported as such, not as
        // a parse error in some field that changed.
        let options = ron::Options::default().with_recursion_limit(PLAN_RECURSION_LIMIT);
        let version: SchemaOnly = options
            .from_str::<ron::Value>(text)
            .map_err(|e| corrupt(e.to_string()))
            .and_then(|v| v.into_rust().map_err(|e: ron::Error| corrupt(e.to_string())))?;
        if version.schema != PLAN_SCHEMA {
            return Err(PlanError::Schema { path: path.to_path_buf(), found: version.schema, expected: PLAN_SCHEMA });
        }
        let plan: Plan = options.from_str(text).map_err(|e| corrupt(e.to_string()))?;
        plan.validate().map_err(corrupt)?;
        Ok(plan)
    }

    /// Reads a plan file (a regular file of at most [`drape_core::DATA_INPUT_LIMIT`] bytes).
    pub fn load(path: &Path) -> Result<Plan, PlanError> {
        let text = drape_core::read_input_text(path, drape_core::DATA_INPUT_LIMIT)
            .map_err(|source| PlanError::Io { path: path.to_path_buf(), source })?;
        Plan::from_ron(&text, path)
    }

    /// SHA-256 hex of the plan's canonical (compact) RON with [`Header::digest`] empty.
    pub fn compute_digest(&self) -> String {
        let mut body = self.clone();
        body.header.digest = String::new();
        let text = ron::to_string(&body).expect("plans contain only serialisable data");
        drape_core::sha256_hex(text.as_bytes())
    }

    /// Writes [`Header::digest`] (the compiler does this for every plan it lowers).
    pub fn seal(&mut self) {
        self.header.digest = self.compute_digest();
    }

    /// Whether [`Header::digest`] matches the plan's content.
    pub fn digest_matches(&self) -> bool {
        !self.header.digest.is_empty() && self.header.digest == self.compute_digest()
    }

    /// Writes the plan atomically.
    pub fn save(&self, path: &Path) -> Result<(), PlanError> {
        drape_core::write_atomic(path, self.to_ron().as_bytes())
            .map_err(|source| PlanError::Io { path: path.to_path_buf(), source })
    }

    /// Whether `other` makes the robot do exactly what this plan does: the same start, steps
    /// (motions, gripper commands, timing, fine-tune slots and their verified envelopes), robot,
    /// workcell, tool and timing model, whichever strategy, source file and description each came
    /// from. Binding either to a garment sends the same verified commands, so perception that
    /// cannot tell their pairs apart loses nothing by choosing one (`drape_runtime::binding`).
    pub fn moves_as(&self, other: &Plan) -> bool {
        let (a, b) = (&self.header, &other.header);
        self.schema == other.schema
            && a.hashes.robot == b.hashes.robot
            && a.hashes.workcell == b.hashes.workcell
            && a.tool_offset == b.tool_offset
            && a.timing == b.timing
            && a.duration == b.duration
            && self.start == other.start
            && self.fine_tune_slots == other.fine_tune_slots
            && self.steps.len() == other.steps.len()
            && self.steps.iter().zip(&other.steps).all(|(s, t)| {
                // The span is provenance: where the statement is written, not what it does.
                s.index == t.index
                    && s.kind == t.kind
                    && s.label == t.label
                    && s.start_time == t.start_time
                    && s.duration == t.duration
                    && s.actions == t.actions
            })
    }

    /// The conventional file name, e.g. `towel-3.plan.ron`.
    pub fn file_name(id: StrategyId) -> String {
        format!("{}-{}.{PLAN_EXTENSION}", id.shape, id.configuration)
    }

    /// Every trajectory of the plan, in order.
    pub fn trajectories(&self) -> impl Iterator<Item = (&Step, &Trajectory)> {
        self.steps.iter().flat_map(|s| {
            s.actions.iter().filter_map(move |a| match a {
                Action::Move(t) => Some((s, t)),
                _ => None,
            })
        })
    }

    /// Structural invariants a hand edit or a truncated write would break.
    fn validate(&self) -> Result<(), String> {
        let finite = |xs: &[f64]| xs.iter().all(|x| x.is_finite());
        for (i, step) in self.steps.iter().enumerate() {
            if step.index != i {
                return Err(format!("step {i} says it is step {}", step.index));
            }
            for action in &step.actions {
                match action {
                    Action::Move(t) => {
                        if t.points.is_empty() {
                            return Err(format!("step {i} has a trajectory with no waypoints"));
                        }
                        let arms = t.arms();
                        let mut last = 0.0;
                        for p in &t.points {
                            if !(p.time.is_finite() && p.time >= last) {
                                return Err(format!("step {i}: waypoint times must be finite and non-decreasing"));
                            }
                            last = p.time;
                            for arm in Arm::BOTH {
                                match (p.arm(arm), arms.contains(&arm)) {
                                    (Some(a), true) => {
                                        if !finite(&a.joints)
                                            || !finite(&a.pose.position)
                                            || !finite(&a.pose.orientation)
                                        {
                                            return Err(format!("step {i}: a {arm} waypoint is not finite"));
                                        }
                                    }
                                    (None, false) => {}
                                    _ => return Err(format!("step {i}: the {arm} arm is missing from some waypoints")),
                                }
                            }
                        }
                        if let Some(s) = t.fine_tune_slot
                            && s >= self.fine_tune_slots.len()
                        {
                            return Err(format!("step {i} refers to fine-tune slot {s}, which does not exist"));
                        }
                    }
                    Action::FineTune { slot } if *slot >= self.fine_tune_slots.len() => {
                        return Err(format!("step {i} refers to fine-tune slot {slot}, which does not exist"));
                    }
                    Action::Wait { duration } if !(duration.is_finite() && *duration >= 0.0) => {
                        return Err(format!("step {i} waits a negative or non-finite time"));
                    }
                    _ => {}
                }
            }
        }
        for (i, slot) in self.fine_tune_slots.iter().enumerate() {
            if slot.id != i || slot.step >= self.steps.len() {
                return Err(format!("fine-tune slot {i} is inconsistent (id {}, step {})", slot.id, slot.step));
            }
            if slot.verified.samples.is_empty() {
                return Err(format!("fine-tune slot {i} has no verified samples"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use drape_core::{Configuration, Shape};

    fn arm_point(x: f64) -> ArmPoint {
        ArmPoint { joints: [0.1; 7], pose: Pose { position: [x, 0.0, 0.0], orientation: [0.0, 1.0, 0.0, 0.0] } }
    }

    fn sample_plan() -> Plan {
        let span = SourceSpan {
            file: "strategies/towel/3.drape".into(),
            line: 5,
            column: 5,
            end_line: 5,
            end_column: 40,
            called_from: None,
        };
        let sample = EnvelopeSample { correction: [0.0; 3], joints: vec![[0.1; 7], [0.2; 7]] };
        Plan {
            schema: PLAN_SCHEMA,
            header: Header {
                drape_version: "0.1.0".into(),
                strategy: StrategyId { shape: Shape::Towel, configuration: Configuration::new(3).unwrap() },
                description: "towel hanging by a long-edge centre".into(),
                source: "strategies/towel/3.drape".into(),
                hashes: Hashes { source: "aa".repeat(32), robot: "bb".repeat(32), workcell: "cc".repeat(32) },
                tool_offset: 0.1577,
                timing: Timing { velocity_scale: 0.5, acceleration: 1.0, cartesian_speed: 0.1, gripper_time: 1.0 },
                duration: 2.0,
                digest: String::new(),
            },
            start: StartState {
                holding: Arm::Right,
                joints: PerArm { left: [0.0; 7], right: [0.0; 7] },
                poses: PerArm { left: Pose::IDENTITY, right: Pose::IDENTITY },
            },
            steps: vec![Step {
                index: 0,
                kind: StepKind::Grasp,
                label: "grasp left at right + (10 cm, 0, -45 cm)".into(),
                span,
                start_time: 0.0,
                duration: 2.0,
                actions: vec![
                    Action::FineTune { slot: 0 },
                    Action::Move(Trajectory {
                        motion: Motion::Cartesian,
                        fine_tune_slot: Some(0),
                        points: vec![
                            Waypoint { time: 0.0, left: Some(arm_point(0.5)), right: None },
                            Waypoint { time: 1.5, left: Some(arm_point(0.6)), right: None },
                        ],
                    }),
                    Action::Gripper { arm: Arm::Left, command: GripperCommand::Close },
                ],
            }],
            fine_tune_slots: vec![FineTuneSlot {
                id: 0,
                step: 0,
                arm: Arm::Left,
                designed: [0.6, 0.0, 0.0],
                feature: Feature::Nearest,
                search: Envelope::Sphere { radius: 0.1 },
                offset: [0.0, 0.0, 0.01],
                envelope: Envelope::Sphere { radius: 0.05 },
                verified: VerifiedEnvelope { resolution: 0.01, samples: vec![sample] },
                ramp: false,
            }],
        }
    }

    #[test]
    fn plans_of_two_pairs_move_alike_when_only_their_provenance_differs() {
        let plan = sample_plan();
        let mut other = plan.clone();
        other.header.strategy.configuration = Configuration::new(5).unwrap();
        other.header.source = "strategies/towel/5.drape".into();
        other.header.description = "another pair, the same routine".into();
        other.header.hashes.source = "dd".repeat(32);
        other.steps[0].span.file = "strategies/towel/5.drape".into();
        other.seal();
        assert!(plan.moves_as(&other) && other.moves_as(&plan));
        // Anything the robot does differently makes them two plans.
        let mut moved = other.clone();
        if let Action::Move(t) = &mut moved.steps[0].actions[1] {
            t.points[1].left.as_mut().unwrap().joints[3] += 1e-6;
        }
        assert!(!plan.moves_as(&moved));
        let mut slower = other.clone();
        slower.header.timing.velocity_scale = 0.4;
        assert!(!plan.moves_as(&slower));
        let mut wider = other.clone();
        wider.fine_tune_slots[0].search = Envelope::Sphere { radius: 0.2 };
        assert!(!plan.moves_as(&wider));
        let mut elsewhere = other;
        elsewhere.header.hashes.workcell = "ee".repeat(32);
        assert!(!plan.moves_as(&elsewhere));
    }

    #[test]
    fn ron_round_trip_and_atomic_save() {
        let plan = sample_plan();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(Plan::file_name(plan.header.strategy));
        assert!(path.ends_with("towel-3.plan.ron"));
        plan.save(&path).unwrap();
        assert_eq!(Plan::load(&path).unwrap(), plan);
    }

    #[test]
    fn corrupt_and_foreign_schema_plans_are_refused() {
        let text = sample_plan().to_ron();
        let truncated = &text[..text.len() / 2];
        assert!(matches!(Plan::from_ron(truncated, Path::new("p")), Err(PlanError::Corrupt { .. })));
        let newer = text.replacen(&format!("schema: {PLAN_SCHEMA}"), "schema: 99", 1);
        assert!(matches!(Plan::from_ron(&newer, Path::new("p")), Err(PlanError::Schema { found: 99, .. })));
        let bad_slot = text.replace("slot: 0", "slot: 7");
        let err = Plan::from_ron(&bad_slot, Path::new("p")).unwrap_err().to_string();
        assert!(err.contains("slot 7"), "{err}");
    }

    #[test]
    fn staleness_names_what_changed() {
        let plan = sample_plan();
        let (s, r, w) = ("aa".repeat(32), "bb".repeat(32), "cc".repeat(32));
        assert!(plan.check_fresh(Some(&s), &r, &w).is_ok());
        assert!(plan.check_fresh(None, &r, &w).is_ok());
        let stale = plan.check_fresh(Some(&s), &"dd".repeat(32), &w).unwrap_err();
        assert_eq!(stale.what, "the robot description");
        assert!(stale.to_string().contains("recompile"));
    }

    #[test]
    fn envelopes() {
        let sphere = Envelope::Sphere { radius: 0.05 };
        assert!(sphere.contains([0.03, 0.04, 0.0]));
        assert!(!sphere.contains([0.04, 0.04, 0.0]));
        let boxed = Envelope::Box { half_extents: [0.3, 0.3, 0.3] };
        assert!(boxed.contains([0.3, -0.3, 0.29]));
        assert!(!boxed.contains([0.31, 0.0, 0.0]));
        let slot = &sample_plan().fine_tune_slots[0];
        assert_eq!(slot.nearest_sample([0.01, 0.0, 0.0]).unwrap().correction, [0.0; 3]);
    }
}
