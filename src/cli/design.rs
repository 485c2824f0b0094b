//! `drape sim design`: a strategy draft as drape source, from the atlas figures of
//! [`drape_sim::design::Draft`].

use std::path::{Path, PathBuf};

use drape_compiler::{FsLoader, Loader, Options, PathKind, Target, check_with, compile_report};
use drape_sim::design::Draft;

/// How a draft written into a library fared in the full check.
pub struct Written {
    /// The strategy file.
    pub path: PathBuf,
    /// The variant it passed with, or `None` when every variant fails (then it is written, with the
    /// first variant, only when asked to).
    pub passed_with: Option<Variant>,
    /// The first error of the last (most cautious) variant, when every variant failed.
    pub error: Option<String>,
}

/// The file system with one strategy file's text replaced: a variant is checked in its library
/// without being written.
struct Overlay {
    /// The replaced file, canonical (absolute, whether it exists or not).
    path: PathBuf,
    text: String,
}

impl Overlay {
    fn is(&self, path: &Path) -> bool {
        FsLoader.canonical(path) == self.path
    }
}

impl Loader for Overlay {
    fn read(&self, path: &Path) -> std::io::Result<Vec<u8>> {
        if self.is(path) { Ok(self.text.clone().into_bytes()) } else { FsLoader.read(path) }
    }

    fn kind(&self, path: &Path) -> PathKind {
        if self.is(path) { PathKind::File } else { FsLoader.kind(path) }
    }

    fn list(&self, dir: &Path) -> std::io::Result<Vec<PathBuf>> {
        FsLoader.list(dir)
    }

    fn canonical(&self, path: &Path) -> PathBuf {
        FsLoader.canonical(path)
    }
}

/// Checks `d` in the library at `dir` (as `<dir>/<shape>/<n>.drape`, with the library's modules),
/// trying [`Variant`]s (narrower fine-tune envelopes, higher grasps, grasps from above) until one passes the full check, and writes that one. A draft that fails with every
/// variant is written (with the first) only when `keep_failing`: a library must pass
/// `drape check`, and a strategy already there stays as it was.
pub fn write_checked(d: &Draft, dir: &Path, target: &Target, keep_failing: bool) -> std::io::Result<Written> {
    let path = dir.join(d.shape.to_string()).join(format!("{}.drape", d.configuration));
    let absolute = std::path::absolute(&path)?;
    // The modules a strategy imports are found among the paths checked.
    let mut paths = vec![absolute.clone()];
    paths.extend(
        std::fs::read_dir(dir)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "drape")),
    );
    let options = Options::default();
    let mut error = None;
    for v in Variant::all() {
        let overlay = Overlay { path: FsLoader.canonical(&absolute), text: render(d, v) };
        let t0 = std::time::Instant::now();
        let report = check_with(&overlay, &paths, &options);
        let c = compile_report(report, &options, target, t0.elapsed().as_secs_f64());
        match c.report.diagnostics.iter().find(|x| x.is_error()) {
            None => {
                write(&path, &overlay.text)?;
                return Ok(Written { path, passed_with: Some(v), error: None });
            }
            Some(e) => error = Some(format!("{} {}", e.code.id(), e.message)),
        }
    }
    if keep_failing {
        write(&path, &render(d, Variant::FIRST))?;
    }
    Ok(Written { path, passed_with: None, error })
}

fn write(path: &Path, text: &str) -> std::io::Result<()> {
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent)?;
    }
    drape_core::write_atomic(path, text.as_bytes())
}

/// Height of the shared `lift` pose (strategies/common.drape), metres: the draft raises the hold
/// from there towards the atlas's height, where the garment hangs clear of the table.
const LIFT_Z: f64 = 0.40;
/// The highest hold Baxter reaches at the lift pose without its elbows meeting its head, metres.
const HOLD_MAX_Z: f64 = 0.50;
/// The lowest grasp targets tried, metres: from 6.5 cm above the thesis lab's table top
/// (z = -0.235 m), where a long garment that rests on the table still hangs free, up to where a
/// horizontal forearm clears the table.
const GRASP_MIN_Z: [f64; 3] = [-0.17, -0.14, -0.11];

/// Centimetres, rounded, as drape writes them (`0` for nothing).
fn cm(v: f64) -> String {
    let c = (v * 100.0).round() as i64;
    if c == 0 { "0".into() } else { format!("{c} cm") }
}

fn vector(v: [f64; 3]) -> String {
    format!("({}, {}, {})", cm(v[0]), cm(v[1]), cm(v[2]))
}

/// The largest fine-tune correction a draft tries first, per axis, metres (the thesis's 5 cm);
/// [`write_checked`] narrows it until the envelope is reachable.
const ENVELOPE_CAPS: [f64; 4] = [0.05, 0.04, 0.03, 0.02];

/// How a gripper comes to a hanging point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Approach {
    /// Level, from the arm's own side, fingers pointing across the robot.
    Side,
    /// From above, fingers down and turned a quarter (closing across a hanging sheet): for low
    /// points, where a level forearm meets the table.
    Above,
}

/// The choices [`write_checked`] varies, most ambitious first.
#[derive(Debug, Clone, Copy)]
pub struct Variant {
    /// How both grasps approach.
    pub approach: Approach,
    /// Largest fine-tune correction per axis, metres.
    pub cap: f64,
    /// Lowest grasp target, metres.
    pub min_z: f64,
}

impl Variant {
    /// The first variant tried.
    pub const FIRST: Variant = Variant { approach: Approach::Side, cap: ENVELOPE_CAPS[0], min_z: GRASP_MIN_Z[0] };

    fn all() -> impl Iterator<Item = Variant> {
        [Approach::Side, Approach::Above].into_iter().flat_map(|approach| {
            GRASP_MIN_Z
                .into_iter()
                .flat_map(move |min_z| ENVELOPE_CAPS.into_iter().map(move |cap| Variant { approach, cap, min_z }))
        })
    }
}

/// A fine-tune envelope from an atlas spread: two standard deviations and 2 cm, between 2 cm and
/// `cap` per axis.
fn envelope(spread: [f64; 3], cap: f64) -> [f64; 3] {
    spread.map(|s| (2.0 * s + 0.02).clamp(0.02, cap))
}

/// `text` as `prefix` comment lines of at most 100 characters.
fn wrap(prefix: &str, text: &str) -> String {
    let mut lines = vec![String::from(prefix)];
    for word in text.split_whitespace() {
        let last = lines.last_mut().expect("one line");
        if last.len() > prefix.len() && last.len() + 1 + word.len() > 100 {
            lines.push(format!("{prefix} {word}"));
        } else {
            last.push(' ');
            last.push_str(word);
        }
    }
    lines.join("\n")
}

fn figure(v: [f64; 3]) -> String {
    // `+ 0.0` turns a rounded -0 into 0.
    let c = v.map(|x| (x * 100.0).round() + 0.0);
    format!("({}, {}, {})", c[0], c[1], c[2])
}

/// The draft as a strategy file, with the choices of `v`.
pub fn render(d: &Draft, v: Variant) -> String {
    let cap = v.cap;
    let shape = d.shape;
    let n = d.configuration;
    let raise = (d.hold_z.min(HOLD_MAX_Z) - LIFT_Z).max(0.0);
    let raise_left = (d.second_hold_z.min(HOLD_MAX_Z) - LIFT_Z).max(0.0);
    let (second, third) = (format!("{} corner", d.second.0.name()), format!("{} corner", d.third.name()));
    let noun = noun(&shape.to_string());
    // Grasp a little above the lowest point, so the fingers stay clear of the table.
    let mut low = d.lowest.mean;
    low[2] = (low[2] + 0.02).max(v.min_z - (LIFT_Z + raise));
    let mut third_at = d.third_offset.mean;
    third_at[2] = third_at[2].max(v.min_z - (LIFT_Z + raise_left));
    let lift = |z: f64| if z > 0.0 { format!("lift + (0, 0, {})", cm(z)) } else { "lift".into() };
    let lift_left = format!("lift + (0, 15 cm, {})", cm(raise_left));
    format!(
        "//! {title}, known configuration {n}: hanging from the right gripper by the {held}.
//! Drafted by `drape sim design` from the simulator's hanging atlas ({runs} hangs): review it, then
//! check it on the simulator with `drape run --shape {shape} --configuration {n}`.

use common::{{lift, reach, clear, nearest, lay_down}}

{doc}
strategy {shape}/{n} {{
    start right holds at {start} pointing down
{low_comment}
    grasp left at right + {low} {left_way}
        retreat up by clear
        fine_tune nearest max {low_env}
    release right
    move left to {lift_left} pointing down
{third_comment}
    grasp right at left + {third_at} {right_way}
        fine_tune nearest search 20 cm max {third_env}
    do lay_down
}}
",
        doc = wrap(
            "///",
            &format!(
                "Regrasp the lowest point (nearest the {second} in {} of {} hangs, in the {} segment in {}) with the \
             left arm, hang the {noun} from it, grasp the {third} with the right arm and lay the \
             {noun} flat along that edge (`lay_down`).",
                d.second.1, d.runs, d.lowest_segment.0, d.lowest_segment.1
            )
        ),
        low_comment = wrap(
            "    //",
            &format!(
                "The lowest point hangs {} cm from the right gripper (sd {} cm).",
                figure(d.lowest.mean),
                figure(d.lowest.spread)
            )
        ),
        third_comment = wrap(
            "    //",
            &format!(
                "Hanging from the {second}, the {third} hangs {} cm from the left gripper (sd {} cm); they are {:.0} cm \
             apart on the flat {noun}.",
                figure(d.third_offset.mean),
                figure(d.third_offset.spread),
                d.span * 100.0
            )
        ),
        title = title(&shape.to_string()),
        left_way = match v.approach {
            Approach::Side => "pointing right\n        approach from left by reach",
            Approach::Above => "rpy (180 deg, 0, 90 deg)\n        approach from above by reach",
        },
        right_way = match v.approach {
            Approach::Side => "pointing left\n        approach from right by reach",
            Approach::Above => "rpy (180 deg, 0, 90 deg)\n        approach from above by reach",
        },
        held = d.held,
        runs = d.runs,
        start = lift(raise),
        low = vector(low),
        low_env = vector(envelope(d.lowest.spread, cap)),
        third_at = vector(third_at),
        third_env = vector(envelope(d.third_offset.spread, cap)),
    )
}

fn noun(shape: &str) -> String {
    if shape == "tshirt" { "t-shirt".into() } else { shape.into() }
}

fn title(shape: &str) -> String {
    match shape {
        "tshirt" => "T-shirt".into(),
        s => {
            let mut c = s.chars();
            c.next().map_or(String::new(), |f| f.to_uppercase().collect::<String>() + c.as_str())
        }
    }
}
