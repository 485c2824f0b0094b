//! The thesis authors' 16-parameter CSV format: import into a strategy, export from a plan.
//!
//! A row is `step, r_position_{x,y,z}, r_orientation_{x,y,z,w}, l_position_{x,y,z},
//! l_orientation_{x,y,z,w}, direction, gripper`: both grippers' poses in `base` (metres,
//! quaternions `x y z w`), which arm moves to its pose (`left`, `right`, `both`), and the gripper
//! command sent once the arms are there. The authors keep one strategy in five files,
//! `designing_stage_1.csv` to `designing_stage_5.csv`; the first row of stage 1 is where the
//! strategy starts (one arm holding the lifted garment, the other at its waiting pose).
//!
//! ## Gripper codes
//!
//! | code | meaning |
//! |---|---|
//! | `open` | no gripper command (the column's default; the grippers keep their state) |
//! | `w_r_c` / `w_l_c` | close the right / left gripper |
//! | `w_r_o` / `w_l_o` | open the right / left gripper |
//! | `w_r_o_l_c` | close the left gripper and open the right one (a regrasp: the left takes over) |
//! | `w_r_o_l_o` | open both (the garment is laid down) |
//! | `w_r_c_l_c`, `w_r_c_l_o`, ... | any combination, right first, as the authors write them |
//!
//! A code with a close and an open is executed close first: the other way round the garment
//! would drop between the two (the language's gripper-state rules require it too).
//!
//! ## Import
//!
//! Rows become statements: the arm(s) of `direction` go to their pose (`move`, or `grasp` when
//! the row's code closes that gripper), followed by `release` for the grippers it opens. The idle
//! arm's recorded pose is a measurement of an arm standing still and jitters by a few millimetres
//! between rows (the garment swings on it): such jitter is dropped (and counted in the header
//! comment); an idle arm that really moved (more than 5 mm or 5 degrees) moves too, with a
//! comment. So import then export gives back every moving arm's pose within 1e-6 and every idle
//! arm's within that jitter. Quaternions are
//! normalised (`W0501` when their length is off by more than 0.001).
//!
//! ## Export
//!
//! One row per trajectory end (per goal for joint-space motions through waypoints), the gripper
//! commands that follow merged into the row's code. Fine-tune slots and waits have no column in
//! the format and are not exported; the designed (uncorrected) grasp points are.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use drape_core::{Arm, Configuration, Pose, Shape};
use drape_grammar::Span;
use drape_grammar::diagnostics::{Code, Diagnostic, FileId, SourceMap};

use crate::plan::{self, Plan};

/// The CSV header the authors' files carry.
pub const HEADER: &str = "step,r_position_x,r_position_y,r_position_z,r_orientation_x,r_orientation_y,r_orientation_z,\
r_orientation_w,l_position_x,l_position_y,l_position_z,l_orientation_x,l_orientation_y,l_orientation_z,l_orientation_w,\
direction,gripper";

/// Which arms a row moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Only the left arm.
    Left,
    /// Only the right arm.
    Right,
    /// Both.
    Both,
}

impl Direction {
    /// The arms.
    pub fn arms(self) -> Vec<Arm> {
        match self {
            Direction::Left => vec![Arm::Left],
            Direction::Right => vec![Arm::Right],
            Direction::Both => vec![Arm::Left, Arm::Right],
        }
    }

    fn of(arms: &[Arm]) -> Direction {
        match (arms.contains(&Arm::Left), arms.contains(&Arm::Right)) {
            (true, true) => Direction::Both,
            (true, false) => Direction::Left,
            _ => Direction::Right,
        }
    }

    fn as_str(self) -> &'static str {
        match self {
            Direction::Left => "left",
            Direction::Right => "right",
            Direction::Both => "both",
        }
    }
}

/// A decoded gripper code.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct GripperCode {
    /// Grippers to close.
    pub close: Vec<Arm>,
    /// Grippers to open.
    pub open: Vec<Arm>,
}

impl GripperCode {
    /// Decodes `open`, `w_r_c`, `w_r_o_l_c`, ... (see the module docs); `None` for anything else.
    pub fn decode(code: &str) -> Option<GripperCode> {
        let code = code.trim();
        if code == "open" {
            return Some(GripperCode::default());
        }
        let parts: Vec<&str> = code.split('_').collect();
        if parts.len() < 3 || parts[0] != "w" || parts.len() % 2 != 1 {
            return None;
        }
        let mut out = GripperCode::default();
        for pair in parts[1..].chunks(2) {
            let arm = match pair[0] {
                "r" => Arm::Right,
                "l" => Arm::Left,
                _ => return None,
            };
            if out.close.contains(&arm) || out.open.contains(&arm) {
                return None;
            }
            match pair[1] {
                "c" => out.close.push(arm),
                "o" => out.open.push(arm),
                _ => return None,
            }
        }
        Some(out)
    }

    /// The authors' spelling (right first): `open` when empty.
    pub fn encode(&self) -> String {
        if self.close.is_empty() && self.open.is_empty() {
            return "open".to_string();
        }
        let mut s = "w".to_string();
        for (arm, letter) in [(Arm::Right, "r"), (Arm::Left, "l")] {
            if self.close.contains(&arm) {
                let _ = write!(s, "_{letter}_c");
            } else if self.open.contains(&arm) {
                let _ = write!(s, "_{letter}_o");
            }
        }
        s
    }

    fn describe(&self) -> String {
        let mut parts = Vec::new();
        for a in &self.close {
            parts.push(format!("close {a}"));
        }
        for a in &self.open {
            parts.push(format!("open {a}"));
        }
        if parts.is_empty() { "no gripper command".to_string() } else { parts.join(", then ") }
    }
}

/// One row of a designing-stage file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Row {
    /// The `step` column.
    pub step: u32,
    /// The right gripper's pose (quaternion as written, possibly not unit).
    pub right: Pose,
    /// The left gripper's pose.
    pub left: Pose,
    /// Which arm moves.
    pub direction: Direction,
    /// The gripper command.
    pub gripper: GripperCode,
    /// The code as written.
    pub gripper_raw: String,
}

impl Row {
    /// The pose of `arm`.
    pub fn pose(&self, arm: Arm) -> &Pose {
        match arm {
            Arm::Left => &self.left,
            Arm::Right => &self.right,
        }
    }
}

/// Parses one designing-stage file (registered in `sources` as `file`). Problems are
/// diagnostics pointing into it; rows with errors are skipped.
pub fn parse(text: &str, file: FileId) -> (Vec<Row>, Vec<Diagnostic>) {
    let mut rows = Vec::new();
    let mut diags = Vec::new();
    let mut offset = 0;
    // The authors number the rows of each file 1, 2, 3, ...: a gap is a lost motion.
    let mut last_step: u32 = 0;
    for (n, line) in text.split_inclusive('\n').enumerate() {
        let start = offset;
        offset += line.len();
        let content = line.trim_end_matches(['\n', '\r']);
        let span = Span::new(start, start + content.len());
        if content.trim().is_empty() {
            continue;
        }
        if n == 0 {
            let normal: String = content.split(',').map(str::trim).collect::<Vec<_>>().join(",");
            if normal != HEADER {
                diags.push(
                    Diagnostic::new(Code::MalformedThesisCsv, "this is not the authors' 17-column header")
                        .with_primary(file, span, "unexpected header")
                        .with_help(format!("the first line must be `{HEADER}`")),
                );
                return (rows, diags);
            }
            continue;
        }
        let fields: Vec<&str> = content.split(',').collect();
        if fields.len() != 17 {
            diags.push(
                Diagnostic::new(Code::MalformedThesisCsv, format!("a row has 17 fields, this one {}", fields.len()))
                    .with_primary(file, span, "wrong number of fields")
                    .with_help("give step, 7 numbers for the right gripper, 7 for the left, direction and gripper"),
            );
            continue;
        }
        let field_span = |i: usize| {
            let before: usize = fields[..i].iter().map(|f| f.len() + 1).sum();
            Span::new(start + before, start + before + fields[i].len())
        };
        let mut nums = [0.0f64; 14];
        let mut bad = false;
        for (k, num) in nums.iter_mut().enumerate() {
            // Positions are metres within reach; quaternion components at most 1 in size (a
            // little more for the authors' unnormalised ones).
            let position = matches!(k, 0..=2 | 7..=9);
            let bound = if position { crate::bounds::MAX_LENGTH } else { 2.0 };
            match fields[k + 1].trim().parse::<f64>() {
                Ok(v) if v.is_finite() && v.abs() > bound => {
                    let what = if position { "a position in metres" } else { "a quaternion component" };
                    diags.push(
                        Diagnostic::new(
                            Code::MalformedThesisCsv,
                            format!(
                                "`{}` is out of range for {what} (at most {bound} in size)",
                                clip(fields[k + 1].trim())
                            ),
                        )
                        .with_primary(file, field_span(k + 1), "out of range")
                        .with_help("positions are metres and quaternions unitless, e.g. `0.5524063666`"),
                    );
                    bad = true;
                }
                Ok(v) if v.is_finite() => *num = v,
                _ => {
                    diags.push(
                        Diagnostic::new(
                            Code::MalformedThesisCsv,
                            format!("`{}` is not a finite number", clip(fields[k + 1].trim())),
                        )
                        .with_primary(file, field_span(k + 1), "expected a number")
                        .with_help("positions are metres and quaternions unitless, e.g. `0.5524063666`"),
                    );
                    bad = true;
                }
            }
        }
        let step = match fields[0].trim().parse::<u32>() {
            Ok(step) if step == last_step + 1 => step,
            Ok(step) => {
                diags.push(
                    Diagnostic::new(
                        Code::MalformedThesisCsv,
                        format!("row step {step} follows step {last_step}: a row is missing, repeated or out of order"),
                    )
                    .with_primary(file, field_span(0), format!("expected step {}", last_step + 1))
                    .with_help("the rows of each stage file are numbered 1, 2, 3, ...; restore the missing row"),
                );
                bad = true;
                step
            }
            Err(_) => {
                diags.push(
                    Diagnostic::new(
                        Code::MalformedThesisCsv,
                        format!("`{}` is not a step number", clip(fields[0].trim())),
                    )
                    .with_primary(file, field_span(0), "expected 1, 2, 3, ...")
                    .with_help("the first column numbers the rows of the stage file from 1"),
                );
                bad = true;
                last_step + 1
            }
        };
        last_step = step;
        let direction = match fields[15].trim() {
            "left" => Some(Direction::Left),
            "right" => Some(Direction::Right),
            "both" => Some(Direction::Both),
            other => {
                diags.push(
                    Diagnostic::new(Code::MalformedThesisCsv, format!("unknown direction `{}`", clip(other)))
                        .with_primary(file, field_span(15), "expected `left`, `right` or `both`")
                        .with_help("the direction column names the arm that moves: `left`, `right` or `both`"),
                );
                None
            }
        };
        let raw = fields[16].trim().to_string();
        let gripper = GripperCode::decode(&raw);
        if gripper.is_none() {
            diags.push(
                Diagnostic::new(Code::UnknownGripperCode, format!("unknown gripper code `{}`", clip(&raw)))
                    .with_primary(file, field_span(16), "not a gripper code")
                    .with_help(
                        "use `open` (no command) or `w_` followed by `r_` / `l_` and `c` (close) / `o` (open), \
                         e.g. `w_r_o_l_c`",
                    ),
            );
        }
        let (Some(direction), Some(gripper), false) = (direction, gripper, bad) else { continue };
        let mut pose = |p: usize, q: usize, arm: &str| -> Option<Pose> {
            let quat = [nums[q], nums[q + 1], nums[q + 2], nums[q + 3]];
            let len = quat.iter().map(|x| x * x).sum::<f64>().sqrt();
            if len.is_nan() || len < 1e-9 {
                diags.push(
                    Diagnostic::new(Code::MalformedThesisCsv, format!("the {arm} quaternion is zero"))
                        .with_primary(file, span, "no orientation")
                        .with_help("give a unit quaternion x, y, z, w"),
                );
                return None;
            }
            if (len - 1.0).abs() > 1e-3 {
                diags.push(
                    Diagnostic::new(
                        Code::NonUnitQuaternion,
                        format!("the {arm} quaternion has length {len:.4}; it is normalised"),
                    )
                    .with_primary(file, Span::new(field_span(q + 1).start, field_span(q + 4).end), "not unit length")
                    .with_help("check the orientation: the imported strategy uses the normalised quaternion"),
                );
            }
            Some(Pose { position: [nums[p], nums[p + 1], nums[p + 2]], orientation: quat.map(|x| x / len) })
        };
        let (Some(right), Some(left)) = (pose(0, 3, "right"), pose(7, 10, "left")) else { continue };
        rows.push(Row { step, right, left, direction, gripper, gripper_raw: raw });
    }
    (rows, diags)
}

/// A folder that cannot be imported at all.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// No `designing_stage_1.csv`, or an unreadable file.
    #[error("cannot import {path}: {message}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What went wrong and what to do.
        message: String,
    },
}

/// The result of importing a folder of designing-stage files.
#[derive(Debug, Clone)]
pub struct Imported {
    /// The strategy in the language, formatted.
    pub text: String,
    /// The CSV files read; the diagnostics point into them.
    pub sources: SourceMap,
    /// Warnings (`W0501`) and errors (`E0501`, `E0502`); with an error `text` is still the best
    /// reading of the rows that parsed.
    pub diagnostics: Vec<Diagnostic>,
    /// The rows, stage by stage.
    pub stages: Vec<Vec<Row>>,
}

/// Reads `designing_stage_1.csv`, `_2`, ... of `dir`: every stage file from 1 to the highest
/// present (a gap is an error, not a shorter strategy); a stage file without rows is `E0501`.
pub fn import_dir(dir: &Path, shape: Shape, configuration: Configuration) -> Result<Imported, ImportError> {
    let mut sources = SourceMap::new();
    let mut stages = Vec::new();
    let mut diagnostics = Vec::new();
    let io = |path: &Path, message: String| ImportError::Io { path: path.to_path_buf(), message };
    let entries = std::fs::read_dir(dir).map_err(|e| io(dir, e.to_string()))?;
    let mut present: Vec<u32> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            name.strip_prefix("designing_stage_")?.strip_suffix(".csv")?.parse::<u32>().ok()
        })
        .filter(|n| (1..=1000).contains(n))
        .collect();
    present.sort_unstable();
    let Some(&highest) = present.last() else {
        return Err(io(dir, "no designing_stage_1.csv in it; give the folder of the authors' stage files".into()));
    };
    if let Some(missing) = (1..=highest).find(|n| present.binary_search(n).is_err()) {
        let found: Vec<String> = present.iter().map(u32::to_string).collect();
        return Err(io(
            dir,
            format!(
                "designing_stage_{missing}.csv is missing (stage files {} are there): the strategy would be imported without that stage's motions",
                found.join(", ")
            ),
        ));
    }
    for n in 1..=highest {
        let path = dir.join(format!("designing_stage_{n}.csv"));
        let text =
            drape_core::read_input_text(&path, drape_core::TEXT_INPUT_LIMIT).map_err(|e| io(&path, e.to_string()))?;
        let name = path.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
        let file = sources.add(name, path.clone(), text.clone());
        let (rows, d) = parse(&text, file);
        if rows.is_empty() && d.is_empty() {
            let end = text.find('\n').unwrap_or(text.len());
            diagnostics.push(
                Diagnostic::new(Code::MalformedThesisCsv, format!("designing_stage_{n}.csv has no rows"))
                    .with_primary(file, Span::new(0, end), "no rows after this")
                    .with_help(
                        "a stage file has the header and at least one row; restore the file or remove the later stages",
                    ),
            );
        }
        diagnostics.extend(d);
        stages.push(rows);
    }
    let text = to_strategy(&stages, shape, configuration, dir);
    Ok(Imported { text, sources, diagnostics, stages })
}

/// A field for a message, cut to 40 characters.
fn clip(s: &str) -> String {
    if s.chars().count() <= 40 { s.to_string() } else { format!("{}...", s.chars().take(37).collect::<String>()) }
}

/// Largest idle-arm change still taken as recorded jitter: metres, and radians (the authors'
/// holding arm drifts by up to 3 mm between rows as the garment swings).
pub const JITTER_M: f64 = 5e-3;
/// See [`JITTER_M`].
pub const JITTER_RAD: f64 = 5f64.to_radians();

fn number(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    let s = if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s };
    if s == "-0" { "0".to_string() } else { s }
}

fn pose_text(p: &Pose) -> String {
    let c = |v: f64| {
        let n = number(v * 100.0, 8);
        if n == "0" { n } else { format!("{n} cm") }
    };
    let q = |v: f64| number(v, 10);
    let [x, y, z] = p.position;
    let [qx, qy, qz, qw] = p.orientation;
    format!("({}, {}, {}) quat ({}, {}, {}, {})", c(x), c(y), c(z), q(qx), q(qy), q(qz), q(qw))
}

fn moved(a: &Pose, b: &Pose) -> (f64, f64) {
    let d = a.position.iter().zip(b.position).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt();
    let angle = a.to_isometry().rotation.angle_to(&b.to_isometry().rotation);
    (d, angle)
}

/// The strategy text for parsed stages.
pub fn to_strategy(stages: &[Vec<Row>], shape: Shape, configuration: Configuration, dir: &Path) -> String {
    let all: Vec<(usize, &Row)> =
        stages.iter().enumerate().flat_map(|(s, rows)| rows.iter().map(move |r| (s, r))).collect();
    let mut out = String::new();
    let name = shape.name();
    let _ = writeln!(
        out,
        "//! {name}, known configuration {configuration}: the thesis authors' designed strategy, imported from\n\
         //! {} by `drape import thesis-csv`. Positions in `base`, orientations as their quaternions\n\
         //! (normalised); each statement is one row of their designing_stage_N.csv files.",
        dir.display()
    );
    let Some((_, first)) = all.first() else {
        let _ = writeln!(out, "\n// (no rows)");
        return out;
    };
    // The holder is the arm whose gripper is opened first without being closed before.
    let mut holder = Arm::Right;
    for (_, r) in &all {
        if let Some(a) = r.gripper.open.first() {
            holder = *a;
            break;
        }
        if let Some(a) = r.gripper.close.first() {
            holder = a.other();
            break;
        }
    }
    let mut jitter = 0usize;
    let mut body = String::new();
    let mut current = [first.left, first.right];
    let idx = |a: Arm| if a == Arm::Left { 0 } else { 1 };
    let _ = writeln!(
        body,
        "    // stage 1, row {}: the {holder} arm holds the lifted garment\n    start {holder} holds at {},\n        {} at {}",
        first.step,
        pose_text(first.pose(holder)),
        holder.other(),
        pose_text(first.pose(holder.other()))
    );
    let mut last_stage = 0;
    for (stage, r) in all.iter().skip(1) {
        if *stage != last_stage {
            let _ = writeln!(body, "\n    // stage {}", stage + 1);
            last_stage = *stage;
        }
        let mut arms = r.direction.arms();
        let mut notes = Vec::new();
        for a in Arm::BOTH {
            if arms.contains(&a) {
                continue;
            }
            let (d, ang) = moved(&current[idx(a)], r.pose(a));
            if d > JITTER_M || ang > JITTER_RAD {
                arms.push(a);
                notes.push(format!(
                    "the row says `{}` moves, but the {a} arm moves too ({:.1} cm, {:.1} deg)",
                    r.direction.as_str(),
                    d * 100.0,
                    ang.to_degrees()
                ));
            } else if d > 0.0 || ang > 0.0 {
                jitter += 1;
            }
        }
        let code = if r.gripper_raw == "open" {
            String::new()
        } else {
            format!(": {} ({})", r.gripper_raw, r.gripper.describe())
        };
        let _ = writeln!(body, "    // row {}{code}", r.step);
        for n in notes {
            let _ = writeln!(body, "    // {n}");
        }
        // A closing gripper that moves in this row grasps there; the other arm moves first.
        let grasping: Vec<Arm> = r.gripper.close.iter().copied().filter(|a| arms.contains(a)).collect();
        let plain: Vec<Arm> = arms.iter().copied().filter(|a| !grasping.contains(a)).collect();
        if !plain.is_empty() {
            let targets: Vec<String> = plain.iter().map(|a| format!("{a} to {}", pose_text(r.pose(*a)))).collect();
            let _ = writeln!(body, "    move {}", targets.join(",\n        "));
        }
        for a in &arms {
            current[idx(*a)] = *r.pose(*a);
        }
        for a in &r.gripper.close {
            let _ = writeln!(body, "    grasp {a} at {}", pose_text(&current[idx(*a)]));
        }
        match r.gripper.open.as_slice() {
            [] => {}
            [a] => {
                let _ = writeln!(body, "    release {a}");
            }
            _ => {
                let _ = writeln!(body, "    release both");
            }
        }
    }
    let _ = writeln!(
        out,
        "\n/// Imported: {} rows in {} stage files{}.\nstrategy {name}/{configuration} {{\n{body}}}",
        all.len(),
        stages.len(),
        if jitter > 0 {
            format!(
                "; {jitter} sub-millimetre changes of an idle arm between rows (recorded jitter of an arm standing still) are dropped"
            )
        } else {
            String::new()
        }
    );
    // Canonical layout when the text parses (it always should; keep it as is otherwise).
    drape_grammar::format(&out).unwrap_or(out)
}

/// The rows of a plan (see the module docs).
pub fn plan_rows(plan: &Plan) -> Vec<Row> {
    let mut current = [plan.start.poses.left, plan.start.poses.right];
    let idx = |a: Arm| if a == Arm::Left { 0 } else { 1 };
    let mut rows = vec![Row {
        step: 1,
        right: current[1],
        left: current[0],
        direction: Direction::of(&[plan.start.holding]),
        gripper: GripperCode::default(),
        gripper_raw: "open".into(),
    }];
    // Gripper commands since the last row, attached to it.
    for step in &plan.steps {
        for action in &step.actions {
            match action {
                plan::Action::Move(t) => {
                    let arms = t.arms();
                    let knots: Vec<&plan::Waypoint> = match t.motion {
                        plan::Motion::Joint => t.points.iter().skip(1).collect(),
                        plan::Motion::Cartesian => t.points.last().into_iter().collect(),
                    };
                    for k in knots {
                        for a in &arms {
                            if let Some(p) = k.arm(*a) {
                                current[idx(*a)] = p.pose;
                            }
                        }
                        rows.push(Row {
                            step: rows.len() as u32 + 1,
                            right: current[1],
                            left: current[0],
                            direction: Direction::of(&arms),
                            gripper: GripperCode::default(),
                            gripper_raw: "open".into(),
                        });
                    }
                }
                plan::Action::Gripper { arm, command } => {
                    let last = rows.last_mut().expect("the start row");
                    last.gripper.close.retain(|a| a != arm);
                    last.gripper.open.retain(|a| a != arm);
                    match command {
                        plan::GripperCommand::Close => last.gripper.close.push(*arm),
                        plan::GripperCommand::Open => last.gripper.open.push(*arm),
                    }
                    last.gripper_raw = last.gripper.encode();
                }
                plan::Action::Wait { .. } | plan::Action::FineTune { .. } => {}
            }
        }
    }
    rows
}

/// The 16-parameter CSV of a plan (what `drape export csv` writes): header, then one row per
/// trajectory end, numbers in the shortest form that reads back exactly.
pub fn export_csv(plan: &Plan) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "{HEADER}");
    for r in plan_rows(plan) {
        let n = |p: &Pose| {
            p.position.iter().chain(p.orientation.iter()).map(|v| format!("{v}")).collect::<Vec<_>>().join(",")
        };
        let _ = writeln!(out, "{},{},{},{},{}", r.step, n(&r.right), n(&r.left), r.direction.as_str(), r.gripper_raw);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gripper_codes_decode_and_encode() {
        let c = GripperCode::decode("w_r_o_l_c").unwrap();
        assert_eq!(c, GripperCode { close: vec![Arm::Left], open: vec![Arm::Right] });
        assert_eq!(c.encode(), "w_r_o_l_c");
        assert_eq!(GripperCode::decode("open").unwrap(), GripperCode::default());
        assert_eq!(GripperCode::decode("w_r_c").unwrap().close, vec![Arm::Right]);
        assert_eq!(GripperCode::decode("w_r_o_l_o").unwrap().open, vec![Arm::Right, Arm::Left]);
        assert_eq!(GripperCode::decode("w_l_c").unwrap().encode(), "w_l_c");
        for bad in ["close", "w_r", "w_x_c", "w_r_c_r_o", "w_r_z", ""] {
            assert!(GripperCode::decode(bad).is_none(), "{bad}");
        }
    }

    #[test]
    fn rows_parse_with_clear_errors() {
        let text = format!(
            "{HEADER}\n1,0.5,0,0.4,1,0,0,0,0.7,0.6,0.05,0.5,0,0,0.5,right,open\n2,0.5,x,0.4,1,0,0,0,0.7,0.6,0.05,1,0,0,0,left,w_q_c\n3,1,2\n"
        );
        let (rows, d) = parse(&text, FileId(0));
        assert_eq!(rows.len(), 1);
        let q = rows[0].left.orientation;
        assert!((q[0] - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12, "normalised: {q:?}");
        let codes: Vec<Code> = d.iter().map(|d| d.code).collect();
        assert_eq!(
            codes,
            vec![Code::NonUnitQuaternion, Code::MalformedThesisCsv, Code::UnknownGripperCode, Code::MalformedThesisCsv]
        );
        assert!(d[1].message.contains("`x`"));
    }
}
