//! The syntax tree of a `.drape` file.
//!
//! The tree says what was written, not what it means: numbers keep their text, units and names are
//! unresolved strings, and shape names are as spelled (`t-shirt`). Resolution, units and types are
//! the compiler's job (`drape-compiler`). Every node carries its [`Span`](crate::Span); equality
//! ignores spans (see [`Node`]). Plain `//` comments are not in the tree: the formatter reads them
//! from the text ([`crate::comments`]).

// Syntax trees are built once per file and walked a few times: unboxed variants keep them simple.
#![allow(clippy::large_enum_variant)]

use serde::{Deserialize, Serialize};

use crate::span::Node;

/// An identifier as written.
pub type Ident = Node<String>;

/// A whole file: `//!` docs, then `use` lines and declarations in source order.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct File {
    /// `//!` lines (the text after `//!`, right-trimmed).
    pub docs: Vec<Node<String>>,
    /// `use` lines and declarations.
    pub items: Vec<Node<Item>>,
}

/// A top-level item.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum Item {
    /// `use path::{a, b}` or `use path`.
    Use(Use),
    /// A declaration.
    Decl(Decl),
}

/// `use common::{lift, lay_down}`: `path` = `["common"]`; `use lib::common` has no names and only
/// brings the module's `home` and `garment` declarations in.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Use {
    /// Module path segments; all but the last are directories.
    pub path: Vec<Ident>,
    /// Imported names (empty for a bare `use path`).
    pub names: Vec<Ident>,
}

/// A declaration with its `///` docs.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Decl {
    /// `///` lines (the text after `///`, right-trimmed).
    pub docs: Vec<Node<String>>,
    /// What is declared (its span starts after the docs).
    pub kind: Node<DeclKind>,
}

/// The declarations.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum DeclKind {
    /// `pose NAME = POSE`.
    Pose {
        /// Its name.
        name: Ident,
        /// Its value (evaluated where it is used).
        value: Node<PoseExpr>,
    },
    /// `const NAME = VALUE`.
    Const {
        /// Its name.
        name: Ident,
        /// Its value.
        value: Node<ConstExpr>,
    },
    /// `tune NAME = [BASE] [search R] [max M] [offset V]`.
    Tune {
        /// Its name.
        name: Ident,
        /// Its parameters.
        body: Node<TuneBody>,
    },
    /// `garment SHAPE { FIELD VALUE ... }`.
    Garment {
        /// Shape name as written.
        shape: Ident,
        /// `max_stretch 95 cm`, ...
        fields: Vec<Node<Field>>,
    },
    /// `home ARM = POSE`: the arm's default start pose, and what `home` means for it.
    Home {
        /// The arm.
        arm: Node<ArmName>,
        /// Its home pose.
        value: Node<PoseExpr>,
    },
    /// `routine NAME { ... }`.
    Routine {
        /// Its name.
        name: Ident,
        /// Its statements.
        body: Node<Block>,
    },
    /// `strategy SHAPE/N { ... }`.
    Strategy {
        /// `towel/3`.
        id: Node<StrategyIdAst>,
        /// Its statements.
        body: Node<Block>,
    },
}

/// `SHAPE/N` as written.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct StrategyIdAst {
    /// Shape name (`towel`, `t-shirt`, ...).
    pub shape: Ident,
    /// Configuration digits.
    pub configuration: Node<String>,
}

/// A `garment` block field.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Field {
    /// Field name.
    pub name: Ident,
    /// Field value.
    pub value: Node<Scalar>,
}

/// `{ statements }`. The closing brace is the last byte of the block's span.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Block {
    /// The statements.
    pub stmts: Vec<Node<Stmt>>,
}

/// An arm name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ArmName {
    /// `left`.
    Left,
    /// `right`.
    Right,
}

impl ArmName {
    /// As `drape_core::Arm`.
    pub fn arm(self) -> drape_core::Arm {
        match self {
            ArmName::Left => drape_core::Arm::Left,
            ArmName::Right => drape_core::Arm::Right,
        }
    }

    /// `left` or `right`.
    pub fn as_str(self) -> &'static str {
        match self {
            ArmName::Left => "left",
            ArmName::Right => "right",
        }
    }
}

/// `left`, `right` or `both`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Arms {
    /// One arm.
    One(ArmName),
    /// `both`.
    Both,
}

impl Arms {
    /// `left`, `right` or `both`.
    pub fn as_str(self) -> &'static str {
        match self {
            Arms::One(a) => a.as_str(),
            Arms::Both => "both",
        }
    }
}

/// The statements of a strategy or routine.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum Stmt {
    /// `start ARM holds at POSE [, OTHER at POSE]`.
    Start {
        /// The arm holding the garment.
        holder: Node<ArmName>,
        /// Where it holds it.
        at: Node<PoseExpr>,
        /// The other arm's start pose, if given (else its `home`).
        other: Option<Node<StartOther>>,
    },
    /// `grasp ARM at POSE [approach ...] [retreat ...] [fine_tune ...]`.
    Grasp {
        /// The grasping arm.
        arm: Node<ArmName>,
        /// The grasp pose.
        at: Node<PoseExpr>,
        /// Clauses in source order (each kind at most once).
        clauses: Vec<Node<GraspClause>>,
    },
    /// `release ARM|both`.
    Release {
        /// Which gripper(s) open.
        arms: Node<Arms>,
    },
    /// `stretch to SEP|by DIST along AXIS [at SPEED]`.
    Stretch {
        /// Target separation or increase.
        amount: Node<StretchAmount>,
        /// The axis the arms move apart along.
        along: Node<Direction>,
        /// Speed.
        speed: Option<Node<Scalar>>,
    },
    /// `slide [over EDGE] onto POINT [advance LEN] [at SPEED]`.
    Slide {
        /// The table edge (`table.near_edge` when omitted).
        over: Option<Node<TableRef>>,
        /// Where the grippers' midpoint ends.
        onto: Node<Position>,
        /// Clauses in source order (each kind at most once).
        clauses: Vec<Node<SlideClause>>,
    },
    /// `move ARM to POSE [via P, ...], ... [at SPEED]` or `move ARM by VECTOR`.
    Move {
        /// One target per arm (or `both`).
        targets: Vec<Node<MoveTarget>>,
        /// Speed for all of them.
        speed: Option<Node<Scalar>>,
    },
    /// `wait DURATION`.
    Wait {
        /// How long.
        duration: Node<Scalar>,
    },
    /// `do ROUTINE`.
    Do {
        /// The routine.
        routine: Ident,
    },
}

impl Stmt {
    /// The statement's keyword.
    pub fn keyword(&self) -> &'static str {
        match self {
            Stmt::Start { .. } => "start",
            Stmt::Grasp { .. } => "grasp",
            Stmt::Release { .. } => "release",
            Stmt::Stretch { .. } => "stretch",
            Stmt::Slide { .. } => "slide",
            Stmt::Move { .. } => "move",
            Stmt::Wait { .. } => "wait",
            Stmt::Do { .. } => "do",
        }
    }
}

/// `, ARM at POSE` in a `start` statement.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct StartOther {
    /// The free arm.
    pub arm: Node<ArmName>,
    /// Its start pose.
    pub at: Node<PoseExpr>,
}

/// A grasp clause.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum GraspClause {
    /// `approach from DIR by LEN`: the pre-grasp point is LEN from the target towards DIR.
    Approach {
        /// Side the gripper comes from.
        from: Node<Direction>,
        /// Distance of the pre-grasp point.
        distance: Node<Scalar>,
    },
    /// `retreat DIR by LEN`: after closing, move LEN along DIR.
    Retreat {
        /// Direction of the retreat.
        direction: Node<Direction>,
        /// Distance.
        distance: Node<Scalar>,
    },
    /// `fine_tune ...`.
    FineTune(Node<TuneBody>),
}

impl GraspClause {
    /// The clause keyword.
    pub fn keyword(&self) -> &'static str {
        match self {
            GraspClause::Approach { .. } => "approach",
            GraspClause::Retreat { .. } => "retreat",
            GraspClause::FineTune(_) => "fine_tune",
        }
    }
}

/// `[NAME] [search R] [max M] [offset V]`: a named tune with overrides, or a tune written out.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TuneBody {
    /// A `tune` to start from.
    pub base: Option<Ident>,
    /// Clauses in source order (each kind at most once).
    pub clauses: Vec<Node<TuneClause>>,
}

/// A fine-tune parameter.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum TuneClause {
    /// `pick FEATURE [DIRECTION]`: which garment point is grasped (`nearest`, `lowest`,
    /// `extreme DIRECTION`).
    Pick(Node<Pick>),
    /// `search R` (sphere) or `search (rx, ry, rz)` (per-axis box): only cloud points that close to
    /// the designed point are candidates.
    Search(Node<MaxValue>),
    /// `max M` (sphere) or `max (mx, my, mz)` (per-axis box): the largest correction accepted.
    Max(Node<MaxValue>),
    /// `offset V`: added after snapping to the cloud.
    Offset(Node<VectorExpr>),
}

impl TuneClause {
    /// The clause keyword.
    pub fn keyword(&self) -> &'static str {
        match self {
            TuneClause::Pick(_) => "pick",
            TuneClause::Search(_) => "search",
            TuneClause::Max(_) => "max",
            TuneClause::Offset(_) => "offset",
        }
    }
}

/// `pick FEATURE [DIRECTION]`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Pick {
    /// The feature's name, resolved by the compiler (`nearest`, `lowest`, `extreme`).
    pub feature: Ident,
    /// The direction of `extreme`.
    pub direction: Option<Node<Direction>>,
}

/// The value of `max` or `search`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum MaxValue {
    /// A radius.
    Scalar(Scalar),
    /// Per-axis limits.
    Tuple(Tuple),
}

/// `to SEP` or `by DIST`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum StretchAmount {
    /// Final separation along the axis.
    To(Node<Scalar>),
    /// `to P% of span`: a fraction of the cloth's length between the grippers, measured at run
    /// time (the percent as written, e.g. `80`).
    ToSpan(Node<String>),
    /// Increase of the separation.
    By(Node<Scalar>),
}

/// A slide clause.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum SlideClause {
    /// `advance LEN`: how far past the end point the grippers go before lowering.
    Advance(Node<Scalar>),
    /// `at SPEED`.
    Speed(Node<Scalar>),
    /// `pointing D` (or any orientation): what the grippers turn to while they go down onto the
    /// table, evenly along the way.
    Orientation(Node<Orientation>),
}

impl SlideClause {
    /// The clause keyword.
    pub fn keyword(&self) -> &'static str {
        match self {
            SlideClause::Advance(_) => "advance",
            SlideClause::Speed(_) => "at",
            SlideClause::Orientation(_) => "orientation",
        }
    }
}

/// One arm's part of a `move`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct MoveTarget {
    /// `left`, `right` or `both`.
    pub arms: Node<Arms>,
    /// Where to.
    pub motion: Motion,
}

/// `to POSE [via ...]` or `by VECTOR`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum Motion {
    /// To a pose through waypoints.
    To {
        /// Target.
        target: Node<PoseExpr>,
        /// Waypoints, in order.
        via: Vec<Node<PoseExpr>>,
    },
    /// By a relative offset.
    By(Node<VectorExpr>),
}

/// A pose: a position and, optionally, an orientation.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PoseExpr {
    /// Where.
    pub position: Node<Position>,
    /// How the gripper is turned (kept from the referenced pose, or from the arm, when absent).
    pub orientation: Option<Node<Orientation>>,
}

/// `BASE (+|- VECTOR)*`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Position {
    /// Starting point.
    pub base: Node<PosBase>,
    /// Offsets in base axes.
    pub offsets: Vec<Node<Offset>>,
}

/// `+ VECTOR` or `- VECTOR`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Offset {
    /// Whether it is subtracted.
    pub negative: bool,
    /// The vector.
    pub vector: Node<VectorExpr>,
}

/// The point a position starts from.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum PosBase {
    /// `(x, y, z) [in base|table]`.
    Literal {
        /// The coordinates.
        tuple: Node<Tuple>,
        /// The frame, if written.
        frame: Option<Node<FrameName>>,
    },
    /// `left` / `right`: the gripper's current designed position.
    Gripper(ArmName),
    /// `table` or `table.MEMBER`.
    Table(TableRef),
    /// `home`: the moving arm's home pose.
    Home,
    /// A named pose.
    Named(Ident),
}

/// `table` or `table.near_edge` etc.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TableRef {
    /// The member after the dot.
    pub member: Option<Ident>,
}

/// A frame a literal can be written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum FrameName {
    /// Baxter's `base` (the default).
    Base,
    /// The table top frame: origin at the centre of the top, axes as `base`.
    Table,
}

/// A vector: a tuple of lengths or a named `const`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum VectorExpr {
    /// `(dx, dy, dz)`.
    Tuple(Tuple),
    /// `NAME` or `-NAME`.
    Name {
        /// Whether it is negated.
        negated: bool,
        /// The const.
        name: Ident,
    },
}

/// How the gripper is turned.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum Orientation {
    /// `pointing DIR [yaw ANGLE]`: tool z along DIR.
    Pointing {
        /// Approach axis direction in base.
        direction: Node<Direction>,
        /// Rotation about it, if fixed.
        yaw: Option<Node<Scalar>>,
    },
    /// `rpy (roll, pitch, yaw)`, fixed axes.
    Rpy(Node<Tuple>),
    /// `quat (x, y, z, w)`.
    Quat(Node<Tuple>),
    /// `oriented NAME` (a `const` orientation).
    Named(Ident),
}

/// A direction in base axes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum Direction {
    /// `x`, `+y`, `-z`, ...
    Axis {
        /// Whether it is `-`.
        negative: bool,
        /// Whether `+` was written.
        explicit_plus: bool,
        /// Which axis.
        axis: AxisName,
    },
    /// `up`, `down`, `forward`, `back`, `left`, `right`, `above`, `below`.
    Word(DirWord),
    /// `(1, 0, -1)` (unitless; normalised).
    Tuple(Tuple),
    /// A named `const` direction.
    Named(Ident),
}

/// A base axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum AxisName {
    /// x, forward.
    X,
    /// y, left.
    Y,
    /// z, up.
    Z,
}

/// A direction word.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum DirWord {
    /// +z.
    Up,
    /// -z.
    Down,
    /// +x, away from the robot.
    Forward,
    /// -x, towards the robot.
    Back,
    /// +y.
    Left,
    /// -y.
    Right,
    /// +z (as in `approach from above`).
    Above,
    /// -z.
    Below,
}

impl DirWord {
    /// The word as written.
    pub fn as_str(self) -> &'static str {
        match self {
            DirWord::Up => "up",
            DirWord::Down => "down",
            DirWord::Forward => "forward",
            DirWord::Back => "back",
            DirWord::Left => "left",
            DirWord::Right => "right",
            DirWord::Above => "above",
            DirWord::Below => "below",
        }
    }

    /// The unit vector in base.
    pub fn vector(self) -> [f64; 3] {
        match self {
            DirWord::Up | DirWord::Above => [0.0, 0.0, 1.0],
            DirWord::Down | DirWord::Below => [0.0, 0.0, -1.0],
            DirWord::Forward => [1.0, 0.0, 0.0],
            DirWord::Back => [-1.0, 0.0, 0.0],
            DirWord::Left => [0.0, 1.0, 0.0],
            DirWord::Right => [0.0, -1.0, 0.0],
        }
    }
}

/// The right-hand side of a `const`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum ConstExpr {
    /// A scalar (quantity or another const).
    Scalar(Scalar),
    /// A vector or a unitless direction.
    Tuple(Tuple),
    /// An axis or direction word.
    Direction(Direction),
    /// An orientation.
    Orientation(Orientation),
}

/// `(a, b, c, ...)`: arity is checked where the tuple is used.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Tuple {
    /// Components.
    pub items: Vec<Node<Scalar>>,
}

/// A number with an optional unit, or a (possibly negated) const name.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum Scalar {
    /// `8 cm`, `0`, `-45 cm`, `10 cm/s`.
    Quantity(Quantity),
    /// `reach` or `-reach`.
    Name {
        /// Whether it is negated.
        negated: bool,
        /// The const.
        name: Ident,
    },
}

/// A literal number and its unit.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Quantity {
    /// The number as written (`-45`, `0.05`, `1e-3`).
    pub number: Node<String>,
    /// The unit as written (`cm`, `m/s`), if any.
    pub unit: Option<Node<String>>,
}
