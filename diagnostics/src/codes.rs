//! The registry: every diagnostic code of every drape crate, in one table.
//!
//! To add a code, add one entry to the `codes!` table below (keep it sorted by id): the variant
//! name, id, kebab-case name, severity, one-line summary and the What / Why / Example / Fix text
//! that `drape explain` prints. Then add a golden UI test `tests/ui/<id>-<name>.drape` (the UI test
//! runner fails for a code without one).
//!
//! Ranges: `E01xx` syntax, `E02xx` names, units and types, `E03xx` gripper state and library rules,
//! `E04xx` kinematics and geometry, `E05xx` imports (thesis CSV) and plan files; `Wxxxx` warnings in
//! the same ranges.

use std::fmt;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// How bad a diagnostic is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    /// The file cannot be trusted on the robot: `drape check` exits 1.
    Error,
    /// Probably a mistake, but the strategy is usable.
    Warning,
}

impl Severity {
    /// `error` or `warning`.
    pub fn as_str(self) -> &'static str {
        match self {
            Severity::Error => "error",
            Severity::Warning => "warning",
        }
    }
}

/// Everything the registry knows about one code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CodeInfo {
    /// Stable id, e.g. `E0101`.
    pub id: &'static str,
    /// Stable kebab-case name, e.g. `syntax-error`.
    pub name: &'static str,
    /// Severity.
    pub severity: Severity,
    /// One line.
    pub summary: &'static str,
    /// What the code means.
    pub what: &'static str,
    /// Why it matters.
    pub why: &'static str,
    /// A small example that triggers it.
    pub example: &'static str,
    /// What to change.
    pub fix: &'static str,
}

macro_rules! codes {
    ($(
        $(#[$doc:meta])*
        $variant:ident = ($id:literal, $name:literal, $severity:ident) {
            summary: $summary:literal,
            what: $what:literal,
            why: $why:literal,
            example: $example:literal,
            fix: $fix:literal $(,)?
        }
    ),* $(,)?) => {
        /// A diagnostic code. [`Code::info`] has its id, name, severity and explanation.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum Code {
            $( $(#[$doc])* $variant, )*
        }

        impl Code {
            /// Every code, in id order.
            pub const ALL: &'static [Code] = &[$(Code::$variant),*];

            /// The registry entry.
            pub fn info(self) -> &'static CodeInfo {
                match self {
                    $( Code::$variant => &CodeInfo {
                        id: $id,
                        name: $name,
                        severity: Severity::$severity,
                        summary: $summary,
                        what: $what,
                        why: $why,
                        example: $example,
                        fix: $fix,
                    }, )*
                }
            }
        }
    };
}

impl Code {
    /// The stable id (`E0101`).
    pub fn id(self) -> &'static str {
        self.info().id
    }

    /// The stable kebab-case name (`syntax-error`).
    pub fn name(self) -> &'static str {
        self.info().name
    }

    /// The severity.
    pub fn severity(self) -> Severity {
        self.info().severity
    }

    /// Looks a code up by id (`E0101`, any case) or name (`syntax-error`).
    pub fn lookup(key: &str) -> Option<Code> {
        let key = key.trim();
        Code::ALL.iter().copied().find(|c| c.id().eq_ignore_ascii_case(key) || c.name() == key)
    }

    /// The id or name closest to `key`, for "did you mean" hints.
    pub fn suggest(key: &str) -> Option<Code> {
        let key = key.trim();
        Code::ALL
            .iter()
            .copied()
            .map(|c| {
                let by_id = strsim::jaro_winkler(&key.to_ascii_uppercase(), c.id());
                let by_name = strsim::jaro_winkler(key, c.name());
                (by_id.max(by_name), c)
            })
            .filter(|(score, _)| *score > 0.8)
            .max_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, c)| c)
    }
}

impl fmt::Display for Code {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.id())
    }
}

impl Serialize for Code {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.id())
    }
}

impl<'de> Deserialize<'de> for Code {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Code, D::Error> {
        let s = String::deserialize(d)?;
        Code::lookup(&s).ok_or_else(|| serde::de::Error::custom(format!("unknown diagnostic code `{s}`")))
    }
}

codes! {
    // ------------------------------------------------------------------ E01xx syntax
    /// The parser could not read the file.
    SyntaxError = ("E0101", "syntax-error", Error) {
        summary: "the text is not valid drape syntax",
        what: "The parser expected something else at this point of the file: a keyword, a number with \
               its unit, a name, a bracket. The message says what it expected and what it found. Only \
               the first syntax error of a file is reported, because everything after it is uncertain.",
        why: "A file that does not parse cannot be checked at all, so none of its strategies can run.",
        example: "strategy towel/3 {\n    start right holds lift\n}",
        fix: "Write what the message expects at the marked place (here: `start right holds at lift`). \
              `drape fmt` shows the canonical layout of a file once it parses.",
    },
    /// The file is binary or not UTF-8.
    NotText = ("E0102", "not-text", Error) {
        summary: "the file is not UTF-8 text",
        what: "The file contains bytes that are not UTF-8 text, or control characters (such as NUL) \
               that no strategy contains: it is probably binary, truncated in the middle of a \
               character, or saved in another encoding.",
        why: "drape reads strategies as UTF-8 text; guessing another encoding could silently change \
              numbers or names.",
        example: "strategy towel/3 { start right holds at lift <0xFF byte> }",
        fix: "Save the file as UTF-8 text, or remove it from the strategy folder if it is not a strategy.",
    },
    /// A number literal that is out of range.
    InvalidNumber = ("E0103", "invalid-number", Error) {
        summary: "the number cannot be represented",
        what: "The number is too large (or too small) for a 64-bit float, e.g. `1e999 m`.",
        why: "An infinite or rounded-away value would reach the robot as nonsense.",
        example: "const reach = 1e999 m",
        fix: "Write the number in a unit that keeps it in a sensible range (`8 cm`, `0.08 m`).",
    },

    // ------------------------------------------------------------------ E02xx names, units, types
    /// A name that is not defined.
    UnknownName = ("E0201", "unknown-name", Error) {
        summary: "the name is not defined here",
        what: "A name (pose, const, tune, routine, table member, garment field or home pose) is used \
               but not defined in this file or imported into it.",
        why: "drape cannot tell which value you meant; a wrong guess would move the robot somewhere else.",
        example: "use common::{lift}\nstrategy towel/3 {\n    start right holds at lfit\n}",
        fix: "Fix the spelling (the help shows the closest defined name), define the name, or import it \
              with `use module::{name}`.",
    },
    /// A bare non-zero number where a quantity is expected.
    MissingUnit = ("E0202", "missing-unit", Error) {
        summary: "a non-zero number has no unit",
        what: "Every quantity needs a unit: lengths `m cm mm`, angles `deg rad`, durations `s ms`, \
               speeds `m/s cm/s mm/s`. Only `0` may be written bare.",
        why: "`8` could be 8 m or 8 mm: a factor of 1000 in where the gripper goes.",
        example: "const reach = 8",
        fix: "Add the unit you mean: `const reach = 8 cm`.",
    },
    /// A quantity of the wrong kind.
    UnitMismatch = ("E0203", "unit-mismatch", Error) {
        summary: "a quantity has the wrong kind of unit",
        what: "The place expects one kind of quantity (length, angle, duration, speed) and the value \
               has another, e.g. a speed where a distance is expected.",
        why: "Mixing kinds is always a mistake: there is no conversion between a speed and a length.",
        example: "grasp left at lift approach from above by 10 cm/s",
        fix: "Use a unit of the expected kind (`by 10 cm`), or the const that holds the right kind.",
    },
    /// A unit drape does not know.
    UnknownUnit = ("E0204", "unknown-unit", Error) {
        summary: "the unit is not one drape knows",
        what: "drape knows the units m, cm, mm (length), deg, rad (angle), s, ms (duration) and m/s, \
               cm/s, mm/s (speed).",
        why: "An unknown unit has no conversion to SI, so the value is meaningless.",
        example: "const reach = 8 km",
        fix: "Use one of the units above (the help suggests the closest one).",
    },
    /// A value of the wrong type.
    TypeMismatch = ("E0205", "type-mismatch", Error) {
        summary: "a value has the wrong type",
        what: "The place expects one type (length, vector, direction, pose, orientation, tune, routine) \
               and the name or expression gives another, e.g. a length const where a pose is expected, \
               or a tuple with the wrong number of components.",
        why: "drape does not convert between types: a vector is not a direction, a length is not a pose.",
        example: "const reach = 8 cm\nstrategy towel/3 {\n    start right holds at reach\n}",
        fix: "Use a value of the expected type: a `pose` for positions, a `const` with units for \
              quantities, a unitless tuple or an axis for directions.",
    },
    /// Two definitions of one name (or one home pose, one garment).
    DuplicateDefinition = ("E0206", "duplicate-definition", Error) {
        summary: "the same name is defined twice",
        what: "Two declarations (or a declaration and an import) give the same name, or the same arm's \
               `home` or the same shape's `garment` block, in one scope.",
        why: "Only one of them could be used, and a reader cannot tell which.",
        example: "const reach = 8 cm\nconst reach = 10 cm",
        fix: "Rename or remove one of them.",
    },
    /// An imported module that cannot be found.
    ModuleNotFound = ("E0207", "module-not-found", Error) {
        summary: "the imported module file does not exist",
        what: "`use a::b::{...}` looks for `a/b.drape` in the importing file's folder, then in each \
               parent folder up to the library root (the folder given to `drape check`, or for a file \
               the nearest folder above it holding `workcell.ron`).",
        why: "Without the module, none of the names it should define can be checked.",
        example: "use comon::{lift}",
        fix: "Fix the module name or move the module into the importing file's folder or a folder above it.",
    },
    /// Modules that import each other.
    ImportCycle = ("E0208", "import-cycle", Error) {
        summary: "modules import each other in a cycle",
        what: "Module `a` imports `b` which (directly or through others) imports `a` again.",
        why: "Definitions in a cycle could depend on themselves; drape keeps imports a tree.",
        example: "// a.drape\nuse b::{x}\nconst y = 1 cm\n// b.drape\nuse a::{y}\nconst x = 1 cm",
        fix: "Move the shared definitions into a third module that both import.",
    },
    /// A module that does not define an imported name.
    UnknownImport = ("E0209", "unknown-import", Error) {
        summary: "the module does not define the imported name",
        what: "`use common::{name}` names something that `common.drape` does not declare. Modules do \
               not re-export what they import.",
        why: "The import cannot be resolved, so every use of the name is unchecked.",
        example: "use common::{lfit}",
        fix: "Fix the spelling (the help shows the closest name), or import it from the module that \
              declares it.",
    },
    /// A definition that depends on itself.
    RecursiveDefinition = ("E0210", "recursive-definition", Error) {
        summary: "a definition refers to itself",
        what: "A pose, const or tune is defined in terms of itself, or a routine calls itself \
               (directly or through other routines).",
        why: "Its value would be infinite: there is no pose at the end of the chain.",
        example: "routine lay { do lay }",
        fix: "Break the cycle: define the value directly, or split the routine.",
    },
    /// A strategy header with an unknown shape or configuration.
    InvalidStrategyId = ("E0211", "invalid-strategy-id", Error) {
        summary: "the strategy is for an unknown shape or configuration",
        what: "A strategy header is `strategy SHAPE/N` with SHAPE one of jeans, shirt, sweater, towel, \
               tshirt (also t-shirt, jean, pant(s)) and N a known configuration from 1 to 10 \
               (thesis Fig. 6.4).",
        why: "The runtime picks strategies by the (shape, configuration) that the perception networks \
              report; any other id can never be chosen.",
        example: "strategy towl/3 { }\nstrategy towel/11 { }",
        fix: "Use one of the five shapes and a configuration from 1 to 10.",
    },
    /// A value outside its allowed range.
    InvalidValue = ("E0212", "invalid-value", Error) {
        summary: "a value is outside its allowed range",
        what: "A quantity that must be positive is zero or negative (a search radius, a speed, a \
               distance, a separation), a duration is negative, a direction or quaternion is zero, \
               or a value is larger than drape accepts: a duration over 1 h, a length over 10 m, a \
               speed over 1 m/s, a fine-tune search radius over 50 cm, an envelope over 30 cm.",
        why: "Such a value has no physical meaning (a zero direction points nowhere), or is a typo \
              that would make the robot wait forever or aim beyond its reach.",
        example: "tune snap = search 0 cm",
        fix: "Give a value in the range the message states.",
    },
    /// Definitions, routine calls or module imports chained too deep.
    NestingTooDeep = ("E0213", "nesting-too-deep", Error) {
        summary: "definitions, routines or imports are chained too deep",
        what: "A pose is defined from a pose defined from a pose ... more than 64 deep, a routine calls \
               routines more than 64 deep, or a module imports modules more than 64 deep.",
        why: "No strategy needs such chains; drape stops following them rather than use unbounded \
              time and memory (a generated file is the usual cause).",
        example: "pose p1 = (50 cm, 0, 0)\npose p2 = p1 + (1 mm, 0, 0)\n...\npose p70 = p69 + (1 mm, 0, 0)",
        fix: "Define the value directly, or flatten the chain of routines or modules.",
    },
    /// `pick` names no feature drape knows.
    UnknownFeature = ("E0215", "unknown-feature", Error) {
        summary: "`pick` names an unknown grasp feature, or `extreme` without a direction",
        what: "A fine-tune's `pick` says which point of the garment's point cloud the grasp takes: \
               `pick nearest` (the thesis's rule: the cloud point nearest the designed point), \
               `pick lowest` (the lowest point, the thesis's second grasping point), \
               `pick corner` (the far end of the lowest edge) or `pick extreme DIRECTION` (the point furthest along DIRECTION, e.g. a hanging \
               garment's side); only points inside the `search` region count.",
        why: "The runtime must know which rule to apply to the cloud; an unknown name has none.",
        example: "grasp left at right + (0, 0, -40 cm) pointing right fine_tune pick lowest_point search 20 cm",
        fix: "Use `nearest`, `lowest`, `corner` or `extreme DIRECTION`.",
    },
    /// An import that is never used.
    UnusedImport = ("W0201", "unused-import", Warning) {
        summary: "an imported name is never used",
        what: "A name listed in `use module::{...}` is not used anywhere in the file.",
        why: "Unused imports make a strategy look as if it depended on something it does not.",
        example: "use common::{lift, home_left}\nstrategy towel/3 {\n    start right holds at lift\n    ...\n}",
        fix: "Remove the name from the `use` list.",
    },
    /// A quaternion that is not unit length.
    QuaternionNotNormalised = ("W0202", "quaternion-not-normalised", Warning) {
        summary: "a quaternion is not unit length and was normalised",
        what: "`quat (x, y, z, w)` should have length 1; drape divides it by its length. The thesis \
               authors' CSVs have such quaternions, e.g. (0.5, 0, 0, 0.5).",
        why: "A non-unit quaternion usually means a typo or a truncated number; normalising it may not \
              give the orientation you meant.",
        example: "pose p = (50 cm, 0, 20 cm) quat (0.5, 0, 0, 0.5)",
        fix: "Write the unit quaternion (here (0.7071, 0, 0, 0.7071)), or use `pointing` / `rpy`.",
    },
    /// A strategy file whose path names another strategy.
    StrategyPathMismatch = ("W0203", "strategy-path-mismatch", Warning) {
        summary: "the file's path names a different strategy",
        what: "Library files are laid out as `<shape>/<n>.drape`; this file's path says one strategy and \
               its header another.",
        why: "A reviewer (or a script) that opens `towel/4.drape` expects towel/4.",
        example: "// towel/4.drape\nstrategy towel/3 { ... }",
        fix: "Rename the file or fix the header.",
    },

    // ------------------------------------------------------------------ E03xx gripper state, library
    /// A strategy that does not begin with `start`.
    MissingStart = ("E0301", "missing-start", Error) {
        summary: "the strategy does not begin with `start`",
        what: "The first statement of a strategy must say which arm holds the garment and where: \
               `start right holds at lift`.",
        why: "Every later check (who holds the garment, where the grippers are) starts from there.",
        example: "strategy towel/3 {\n    grasp left at lift\n}",
        fix: "Add `start ARM holds at POSE` as the first statement.",
    },
    /// `start` somewhere other than the first statement of a strategy.
    MisplacedStart = ("E0302", "misplaced-start", Error) {
        summary: "`start` is not the first statement of a strategy",
        what: "`start` describes the state a strategy begins in; it can only be the first statement of \
               a strategy, once, and never in a routine.",
        why: "A second `start` would teleport the garment.",
        example: "routine r {\n    start right holds at lift\n}",
        fix: "Keep one `start` at the top of each strategy; use `move` to change poses.",
    },
    /// Grasp with an arm that already holds.
    GraspWhileHolding = ("E0303", "grasp-while-holding", Error) {
        summary: "an arm grasps while it already holds the garment",
        what: "`grasp ARM` needs an open gripper, but this arm closed on the garment earlier (or holds \
               it from the start) and has not released it.",
        why: "The gripper would drag the garment to the new point instead of taking a new grasp.",
        example: "start right holds at lift\ngrasp right at (50 cm, 0, 0)",
        fix: "`release` the arm first, or grasp with the other arm.",
    },
    /// Release with an arm that does not hold.
    ReleaseWhileOpen = ("E0304", "release-while-open", Error) {
        summary: "an arm releases although it holds nothing",
        what: "`release ARM` opens a gripper that is already open.",
        why: "It usually means the strategy lost track of which arm holds the garment, so later steps \
              are probably wrong too.",
        example: "start right holds at lift\nrelease left",
        fix: "Release the arm that holds the garment, or remove the statement.",
    },
    /// Stretch or slide without both arms holding.
    NeedsBothHolding = ("E0305", "needs-both-holding", Error) {
        summary: "stretch or slide needs both arms holding the garment",
        what: "`stretch` pulls the garment apart between the two grippers and `slide` lays the \
               stretched garment on the table: both need both arms holding.",
        why: "With one gripper the arms would just move apart in the air.",
        example: "start right holds at lift\nstretch to 60 cm along y",
        fix: "Grasp with the other arm first.",
    },
    /// The last holder releases away from the table.
    GarmentDropped = ("E0306", "garment-dropped", Error) {
        summary: "the garment is dropped in mid-air",
        what: "This release opens the last gripper holding the garment while it is not just above the \
               table top (over the table and at most 5 cm above it, or the shape's `release_height`).",
        why: "The garment would fall in a heap, undoing the flattening.",
        example: "start right holds at (55 cm, 1 cm, 40 cm)\nrelease right",
        fix: "`slide` the garment onto the table (or move the grippers down to it) before the last release; \
              when the garment already lies on the table from higher up, say so: \
              `garment towel { release_height 10 cm }`.",
    },
    /// A strategy that ends with the garment still held.
    EndsHolding = ("E0307", "ends-holding", Error) {
        summary: "the strategy ends with the garment still held",
        what: "At the end of a strategy no gripper may hold the garment: it must be released on the table.",
        why: "A flattening that never lets go leaves the garment hanging from the robot.",
        example: "strategy towel/3 {\n    start right holds at lift\n}",
        fix: "End with `slide ...` and `release both`, or a `release` over the table.",
    },
    /// Two strategies for one (shape, configuration).
    DuplicateStrategy = ("E0308", "duplicate-strategy", Error) {
        summary: "two strategies claim the same shape and configuration",
        what: "Each (shape, configuration) pair may have one strategy in the library; this one was \
               already defined (the note points at the other definition, possibly in another file).",
        why: "The runtime could not tell which strategy to run for that configuration.",
        example: "// towel/3.drape\nstrategy towel/3 { ... }\n// towel/3b.drape\nstrategy towel/3 { ... }",
        fix: "Remove one of them, or fix the header of the one meant for another configuration.",
    },
    /// The library misses (shape, configuration) pairs.
    MissingStrategies = ("E0309", "missing-strategies", Error) {
        summary: "the library has no strategy for some shape/configuration pairs",
        what: "With `--require-complete`, every one of the 50 pairs (5 shapes x 10 known \
               configurations) needs a strategy; the message lists the missing ones.",
        why: "When perception recognises a missing pair at run time, the robot has nothing to do.",
        example: "drape check --require-complete strategies/   # with only towel/3 written",
        fix: "Write the missing strategies (`strategies/<shape>/<n>.drape`), or drop \
              `--require-complete` while the library is incomplete.",
    },
    /// A separation larger than the garment allows.
    OverStretch = ("E0310", "over-stretch", Error) {
        summary: "the grippers pull the garment further apart than it allows",
        what: "While both arms hold the garment, their distance exceeds the `max_stretch` of the \
               garment block for this shape.",
        why: "The garment would tear or be pulled out of a gripper.",
        example: "garment towel { max_stretch 80 cm }\n...\nstretch to 90 cm along y",
        fix: "Stretch less, or raise `max_stretch` if the garment really is that large.",
    },
    /// A stretch whose direction is undefined.
    StretchAmbiguous = ("E0311", "stretch-ambiguous", Error) {
        summary: "the grippers are level along the stretch axis",
        what: "`stretch ... along AXIS` moves the gripper that is further along AXIS in +AXIS and the \
               other in -AXIS. Here both grippers are at the same coordinate along the axis, so \
               \"apart\" is undefined.",
        why: "Guessing could cross the arms.",
        example: "start right holds at (50 cm, 0, 30 cm), left at (50 cm, 0, 20 cm)\n...\nstretch to 60 cm along y",
        fix: "Stretch along the axis the grippers are separated on, or move them apart first.",
    },
    /// A stretch that would bring the grippers together.
    StretchInward = ("E0312", "stretch-inward", Error) {
        summary: "the stretch would bring the grippers closer together",
        what: "`stretch to SEP` with SEP smaller than the grippers' current separation along the axis \
               (or `stretch by` a negative distance).",
        why: "That slackens the garment instead of stretching it: a sign or unit mistake, most often.",
        example: "stretch to 20 cm along y   // the grippers are 40 cm apart",
        fix: "Give a larger separation, or use `move` if the arms should come together.",
    },
    /// An arm given twice, or both arms sent to one point.
    ArmConflict = ("E0313", "arm-conflict", Error) {
        summary: "one statement gives an arm two targets, or both arms one point",
        what: "A `move` names an arm twice (also through `both`), `start` gives the holder a second \
               pose, or `move both to POSE` sends both grippers to the same point.",
        why: "An arm can go to one place at a time, and two grippers cannot occupy one point.",
        example: "move left to home, left to lift\nmove both to lift",
        fix: "Give each arm one target: `move left to p, right to q`; `move both` works with `home` and `by`.",
    },
    /// A fine-tune whose max correction exceeds its search radius.
    MaxExceedsSearch = ("W0301", "max-exceeds-search", Warning) {
        summary: "the fine-tune's max correction is larger than its search radius",
        what: "Only cloud points within the search radius are candidates, so the correction can never \
               exceed it; a larger `max` has no effect.",
        why: "It usually means the two values were swapped.",
        example: "tune t = search 3 cm max 10 cm",
        fix: "Make `max` at most the search radius (`search 10 cm max 3 cm`).",
    },
    /// A stretch that cannot be checked against the garment size.
    UncheckedStretch = ("W0302", "unchecked-stretch", Warning) {
        summary: "no `garment` block gives this shape's max_stretch",
        what: "The strategy stretches the garment, but no `garment SHAPE { max_stretch ... }` is in the \
               strategy's file or the modules it imports, so the separation is not checked.",
        why: "An over-stretch tears the garment or pulls it out of a gripper.",
        example: "strategy towel/3 { ... stretch to 60 cm along y ... }   // no garment towel {..}",
        fix: "Add `garment towel { max_stretch 95 cm }` to the shared module.",
    },
    // ------------------------------------------------------------------ E04xx kinematics, geometry
    /// No joint configuration of the arm reaches a pose.
    UnreachablePose = ("E0401", "unreachable-pose", Error) {
        summary: "an arm cannot reach a pose of the strategy",
        what: "Inverse kinematics found no joint configuration within Baxter's joint limits that puts \
               the gripper at this pose (position within 0.1 mm, orientation within 0.1 degree). The \
               message says how far the best configuration found stays off, in mm and degrees, and \
               which joints sit at a limit there.",
        why: "The robot cannot execute the step; on the real Baxter MoveIt would fail mid-strategy, with \
              the garment held.",
        example: "grasp left at (1.3 m, 0, 0) pointing down   // 1.3 m in front of the robot",
        fix: "Move the target closer to the shoulder of that arm, or relax the orientation (`pointing D` \
              without `yaw` leaves the rotation about the approach axis free).",
    },
    /// A straight segment needs an elbow or wrist flip.
    ConfigurationFlip = ("E0402", "configuration-flip", Error) {
        summary: "a straight-line motion needs an elbow or wrist flip",
        what: "Along a straight Cartesian segment (approach, retreat, stretch, slide) the joint path \
               must be continuous; here the nearest solution to the previous waypoint jumps by the given \
               angle: the arm would have to swing through another configuration mid-line.",
        why: "A flip in the middle of a straight motion drags the garment along an arbitrary arc.",
        example: "stretch to 90 cm along y   // the left wrist passes its limit half way",
        fix: "Shorten the segment, change the orientation so the wrist stays mid-range, or add a `move` \
              that brings the arm into a better configuration first.",
    },
    /// Links collide.
    Collision = ("E0403", "collision", Error) {
        summary: "the robot collides with itself, the other arm or the table",
        what: "At a waypoint of the step (or between two, along the joint-space motion), two colliders \
               of the model overlap: the message names the links, the waypoint and the depth.",
        why: "A collision damages the robot or the table, or knocks the garment out of a gripper.",
        example: "grasp left at table + (0, 0, -2 cm) pointing down   // into the table top",
        fix: "Move the target away from the obstacle, approach from another side, or insert a `move` \
              around it.",
    },
    /// The grippers come too close.
    GrippersTooClose = ("E0404", "grippers-too-close", Error) {
        summary: "the two grippers come closer than the clearance",
        what: "At some waypoint the two gripper frames are nearer each other than the clearance \
               (8 cm by default), even where their links do not touch yet.",
        why: "Fingers and the garment between them need room; closer, the fingers catch each other or \
              the wrong layer.",
        example: "grasp right at left + (0, -3 cm, 0) pointing left",
        fix: "Keep the grippers further apart (grasp a point further along the garment).",
    },
    /// A slide path that is not above the table.
    SlideBelowTable = ("E0405", "slide-below-table", Error) {
        summary: "a slide path dips under the table top",
        what: "While sliding, a gripper over the table must stay at least 1 cm above its top, and the \
               slide must end over the table; the message gives the lowest height and where.",
        why: "The garment is dragged across the edge and laid down: a gripper at or under the top \
              drives the fingers into the table.",
        example: "slide onto table.near_edge + (6 cm, 0, -1 cm)",
        fix: "End the slide 1-2 cm above the top: `onto table.near_edge + (6 cm, 0, 2 cm)`.",
    },
    /// Part of a fine-tune envelope cannot be reached.
    EnvelopeUnreachable = ("E0406", "envelope-unreachable", Error) {
        summary: "part of a fine-tune envelope is unreachable or collides",
        what: "The runtime may move a fine-tuned grasp anywhere within its max correction. The compiler \
               checks a grid of corrections over that envelope (the pre-grasp, the approach, the grasp \
               and the retreat shifted by each); the message gives the fraction of the grid that fails \
               and its worst point.",
        why: "A correction inside the envelope would otherwise stop the robot mid-grasp at run time.",
        example: "grasp left at (85 cm, 30 cm, -15 cm) pointing down fine_tune nearest max 30 cm",
        fix: "Lower the `max` correction, or move the designed point so the whole envelope is reachable.",
    },
    /// A joint close to its limit.
    NearJointLimit = ("W0401", "near-joint-limit", Warning) {
        summary: "a joint comes within the margin of its limit",
        what: "A waypoint of the step puts a joint within 3 degrees of its limit (value and limit given).",
        why: "Near a limit, a fine-tune correction or a small calibration error makes the pose \
              unreachable, and the arm cannot comply with the garment's pull.",
        example: "grasp right at (30 cm, -80 cm, 0) pointing left",
        fix: "Move the target towards the middle of the arm's workspace, or change its orientation.",
    },
    /// A pose near a singularity.
    NearSingularity = ("W0402", "near-singularity", Warning) {
        summary: "the arm passes close to a singularity",
        what: "At a waypoint the arm's manipulability (sqrt(det(J J^T))) is below 0.015 (about 0.1 in \
               the middle of Baxter's workspace): the arm is almost stretched out or a wrist is aligned.",
        why: "Near a singularity small Cartesian motions need large joint speeds, and the timing \
              stretches or the tracking error grows.",
        example: "move left to (1.1 m, 30 cm, 30 cm)",
        fix: "Keep targets a little closer to the shoulder.",
    },
    // ------------------------------------------------------------------ E05xx thesis CSV, plan files
    /// A designing-stage CSV that cannot be read as the authors' format.
    MalformedThesisCsv = ("E0501", "malformed-thesis-csv", Error) {
        summary: "a thesis CSV file is not in the authors' 16-parameter format",
        what: "`drape import thesis-csv` reads `designing_stage_N.csv` files with the header `step, \
               r_position_x..z, r_orientation_x..w, l_position_x..z, l_orientation_x..w, direction, \
               gripper`: 17 fields a row, finite numbers, direction `left`, `right` or `both`.",
        why: "A row that cannot be read would silently drop a motion of the strategy.",
        example: "1,0.55,0.01,0.40,1,0,0,0,0.75,0.60,0.05,1,0,0,0,right    # 16 fields, no gripper",
        fix: "Repair the row named in the message (the authors' files have exactly this layout).",
    },
    /// A gripper code the importer does not know.
    UnknownGripperCode = ("E0502", "unknown-gripper-code", Error) {
        summary: "an unknown gripper code in a thesis CSV",
        what: "The gripper column holds `open` (no command) or `w_` followed by arm/command pairs: `r` or \
               `l`, then `c` (close) or `o` (open), e.g. `w_r_c`, `w_r_o_l_c`, `w_r_o_l_o`.",
        why: "Guessing a gripper command could drop the garment or miss a grasp.",
        example: "...,left,w_r_open",
        fix: "Write the command in the authors' code: `w_r_o` opens the right gripper.",
    },
    /// A plan file that fails verification on load.
    PlanUnverified = ("E0503", "plan-unverified", Error) {
        summary: "a plan file breaks what the compiler guarantees; it is refused before anything moves",
        what: "Before the first command, the runtime re-verifies the whole plan against the robot \
               description and workcell in use: joint limits, forward kinematics of every waypoint, \
               joint velocities and accelerations, continuity between motions, collisions and gripper \
               clearance at and between waypoints, header values, the fine-tune envelopes and their \
               verified samples, and the label against its source. This plan breaks one of them.",
        why: "A plan is data on disk: edited, truncated, relabelled or made by another tool, it could \
              drive Baxter outside what was checked.",
        example: "// towel-3.plan.ron, edited:\njoints: (-0.31, -3.0, 1.2, 1.9, -0.6, 1.0, 0.5),   // left_s1 beyond -2.147",
        fix: "Recompile the strategy with `drape compile`; never edit plan files by hand.",
    },
    /// A plan file whose content digest does not match.
    PlanTampered = ("E0504", "plan-tampered", Error) {
        summary: "a plan file was changed after it was compiled (its digest does not match)",
        what: "The compiler writes a SHA-256 digest of the plan's content into its header; the file's \
               content no longer gives that digest, or there is none.",
        why: "Any edit, even one that keeps the input hashes, makes the plan something the compiler \
              did not write.",
        example: "// towel-3.plan.ron: one joint value changed, `digest` left as it was",
        fix: "Recompile the strategy with `drape compile`.",
    },
    /// A plan compiled against other inputs.
    StalePlan = ("E0505", "stale-plan", Error) {
        summary: "a plan was compiled from another strategy text, robot description or workcell",
        what: "The plan's hashes of its strategy source, robot description or workcell differ from \
               those in use now, or the last `drape compile` of its strategy failed and left it marked \
               stale (`*.plan.ron.stale`).",
        why: "A plan is only valid for exactly what it was compiled from.",
        example: "drape run --plans plans/   # after editing strategies/towel/3.drape",
        fix: "Recompile with `drape compile`, and fix the errors that stopped the last compile.",
    },
    /// A quaternion that is not unit length in a thesis CSV.
    NonUnitQuaternion = ("W0501", "non-unit-quaternion", Warning) {
        summary: "a thesis CSV quaternion is not unit length; it is normalised",
        what: "A row's orientation x, y, z, w has a length off 1 by more than 0.001 (the authors' files \
               have some, such as `0.5, 0, 0, 0.5`); the imported strategy uses it normalised.",
        why: "A non-unit quaternion is not a rotation: MoveIt normalised it silently, so the gripper may \
              not have been turned as the numbers suggest.",
        example: "1,...,0.5,0,0,0.5,left,open",
        fix: "Check the orientation the row means, and write it as a unit quaternion.",
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn registry_is_well_formed() {
        // Sorted by range (E01xx, then W01xx, E02xx, W02xx, ...) and by number within it.
        let key = |c: &Code| (c.id()[1..3].to_string(), c.id().starts_with('W'), c.id()[3..].to_string());
        let mut sorted = Code::ALL.to_vec();
        sorted.sort_by_key(key);
        assert_eq!(sorted, Code::ALL, "keep the table sorted by id");
        for c in Code::ALL {
            let i = c.info();
            assert_eq!(i.id.len(), 5, "{}", i.id);
            let letter = if i.severity == Severity::Error { "E" } else { "W" };
            assert!(i.id.starts_with(letter), "{} severity and letter disagree", i.id);
            assert!(i.id[1..].chars().all(|ch| ch.is_ascii_digit()), "{}", i.id);
            assert!(i.name.chars().all(|ch| ch.is_ascii_lowercase() || ch == '-'), "{}", i.name);
            for text in [i.summary, i.what, i.why, i.example, i.fix] {
                assert!(!text.trim().is_empty(), "{} has an empty explanation", i.id);
            }
            assert_eq!(Code::lookup(i.id), Some(*c));
            assert_eq!(Code::lookup(&i.id.to_lowercase()), Some(*c));
            assert_eq!(Code::lookup(i.name), Some(*c));
        }
        let mut ids: Vec<_> = Code::ALL.iter().map(|c| c.id()).collect();
        ids.dedup();
        assert_eq!(ids.len(), Code::ALL.len(), "duplicate ids");
        let mut names: Vec<_> = Code::ALL.iter().map(|c| c.name()).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), Code::ALL.len(), "duplicate names");
    }

    #[test]
    fn suggestions_and_serde() {
        assert_eq!(Code::suggest("E0310x"), Some(Code::OverStretch));
        assert_eq!(Code::suggest("garment-droped"), Some(Code::GarmentDropped));
        assert_eq!(Code::lookup("E9999"), None);
        let json = serde_json::to_string(&Code::GarmentDropped).unwrap();
        assert_eq!(json, "\"E0306\"");
        assert_eq!(serde_json::from_str::<Code>(&json).unwrap(), Code::GarmentDropped);
        assert!(serde_json::from_str::<Code>("\"E9999\"").is_err());
    }
}
