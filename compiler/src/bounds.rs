//! The sane bounds drape holds every quantity to, in one place: the front end refuses a strategy
//! that exceeds them (`E0212`, `E0213`), and the plan verifier ([`crate::verify`]) refuses a plan
//! file that does, so that what the compiler accepts and what the runtime accepts are the same.

/// The longest duration anything may take, seconds (a `wait`, a trajectory, a step): one hour.
pub const MAX_DURATION: f64 = 3600.0;

/// The largest length a strategy may write, metres (Baxter reaches about 1.2 m; the table is a
/// metre or two away): 10 m.
pub const MAX_LENGTH: f64 = 10.0;

/// The largest angle a strategy may write, radians (ten turns).
pub const MAX_ANGLE: f64 = 20.0 * std::f64::consts::PI;

/// The fastest straight-line speed a strategy or plan may ask for, m/s (Baxter's grippers move
/// well under 1 m/s).
pub const MAX_SPEED: f64 = 1.0;

/// The largest fine-tune envelope, metres: a sphere's radius or a box's half extent on any
/// axis (the thesis authors' per-axis abort, 0.3 m).
pub const MAX_ENVELOPE: f64 = 0.3;

/// The largest fine-tune search radius, metres (the region of interest is 0.3 m on each axis
/// around the designed point: its corner is 0.52 m away).
pub const MAX_SEARCH_RADIUS: f64 = 0.5;

/// The largest fine-tune offset on any axis, metres.
pub const MAX_OFFSET: f64 = 0.3;

/// The finest fine-tune verification grid, metres (the compiler's smallest spacing).
pub const MIN_ENVELOPE_RESOLUTION: f64 = 0.01;

/// The most verified samples one fine-tune slot may carry.
pub const MAX_ENVELOPE_SAMPLES: usize = 20_000;

/// The largest joint acceleration limit a plan may be timed with, rad/s^2 (Baxter's joint
/// trajectory action allows about 3).
pub const MAX_ACCELERATION: f64 = 5.0;

/// The longest budget for one gripper command, seconds.
pub const MAX_GRIPPER_TIME: f64 = 60.0;

/// The most steps a plan may have.
pub const MAX_STEPS: usize = 10_000;

/// The most waypoints all trajectories of a plan may have together.
pub const MAX_WAYPOINTS: usize = 500_000;

/// How deep definitions may refer to definitions (`pose b = a + ...`), routines call routines
/// and modules import modules before drape calls it a mistake (`E0213`).
pub const MAX_NESTING: usize = 64;

/// The longest text a plan may carry in a label or description, bytes.
pub const MAX_TEXT: usize = 64 * 1024;
