//! The run trace: one append-only JSON-lines file per run.
//!
//! Every record is one line, written with a single `write` and flushed (and `fsync`ed) before the
//! runtime goes on, so a crash or a kill loses at most the record being written. A reader
//! ([`read_trace`]) accepts a truncated last line and says so; anything broken before the last
//! line is corruption and is reported with its line number.

use drape_robot::Joints;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use drape_core::{Arm, StrategyId};
use serde::{Deserialize, Serialize};

use crate::backend::RobotState;
use crate::binding::{Binding, Refusal};
use crate::finetune::Correction;
use crate::perception::{ConfigurationEvidence, ShapeEvidence};

/// What one trace line says.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "record", rename_all = "snake_case")]
pub enum Record {
    /// The first line: what runs, where.
    Start {
        /// drape's version.
        drape_version: String,
        /// The backend's name.
        backend: String,
        /// `oracle` or `models`.
        perception: String,
        /// Free-form description of the scene or robot (e.g. the simulated garment).
        scene: String,
    },
    /// GarNet's (or the oracle's) shape result.
    Shape(ShapeEvidence),
    /// KCNet's (or the oracle's) configuration result.
    Configuration(ConfigurationEvidence),
    /// The plan chosen, with the evidence it was chosen on.
    Bound(Binding),
    /// No plan was chosen: nothing moves.
    Refused(Refusal),
    /// A plan step begins.
    Step {
        /// Index in the plan.
        index: usize,
        /// The statement as written.
        label: String,
        /// Its source line.
        line: u32,
    },
    /// A trajectory sent to the robot.
    SentTrajectory {
        /// Plan step.
        step: usize,
        /// The arms it moves.
        arms: Vec<Arm>,
        /// Waypoints.
        points: usize,
        /// Seconds.
        duration: f64,
        /// `plan` or `fine_tune` (shifted inside a verified envelope).
        origin: String,
        /// Final joint targets of the moving arms (left first).
        targets: Vec<Joints>,
    },
    /// A gripper command sent.
    SentGripper {
        /// Plan step.
        step: usize,
        /// Which gripper.
        arm: Arm,
        /// `open` or `close`.
        command: String,
    },
    /// The robot's state read back after a command.
    Observed {
        /// Plan step.
        step: usize,
        /// The state.
        state: RobotState,
        /// Largest joint error against the commanded target, radians (0 when nothing moved).
        max_joint_error: f64,
    },
    /// A fine-tune slot was measured and its correction accepted.
    FineTuned(Correction),
    /// Something the operator should know that does not stop the run.
    Note {
        /// Plan step, if any.
        step: Option<usize>,
        /// The note.
        message: String,
    },
    /// The last line of a finished run.
    Outcome {
        /// `completed`, `refused` or `aborted`.
        outcome: String,
        /// Why it stopped, for `refused` and `aborted`.
        reason: Option<String>,
        /// The step it stopped in, if any.
        step: Option<usize>,
        /// The strategy run, if any.
        strategy: Option<StrategyId>,
        /// Coverage before (simulator only).
        coverage_before: Option<f64>,
        /// Coverage after (simulator only).
        coverage_after: Option<f64>,
    },
}

/// One line: a record with its time since the run started.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Line {
    /// Wall-clock seconds since the trace was opened.
    pub t: f64,
    /// The record.
    #[serde(flatten)]
    pub record: Record,
}

/// A trace file that cannot be written or read.
#[derive(Debug, thiserror::Error)]
pub enum TraceError {
    /// I/O.
    #[error("cannot write or read trace {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A line before the last one is not a trace record.
    #[error("trace {path} line {line} is not a trace record: {message}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// serde_json's message.
        message: String,
    },
    /// No complete record at all: an empty file, NUL bytes, or not a trace.
    #[error("{path} is not a run trace: {what} (a trace is one JSON record a line, as `drape run` writes it)")]
    NotATrace {
        /// The file.
        path: PathBuf,
        /// What was found instead.
        what: String,
    },
}

/// Writes a trace, one flushed record at a time.
#[derive(Debug)]
pub struct TraceWriter {
    file: File,
    path: PathBuf,
    started: Instant,
    records: usize,
}

impl TraceWriter {
    /// Creates `path` (and its folder); an existing file is refused, a trace is never overwritten.
    pub fn create(path: &Path) -> Result<TraceWriter, TraceError> {
        let io = |source| TraceError::Io { path: path.to_path_buf(), source };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let file = OpenOptions::new().append(true).create_new(true).open(path).map_err(io)?;
        Ok(TraceWriter { file, path: path.to_path_buf(), started: Instant::now(), records: 0 })
    }

    /// A fresh file name under `dir`: `run-<unix seconds>-<pid>[-n].jsonl`.
    pub fn fresh_path(dir: &Path) -> PathBuf {
        let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
        let base = format!("run-{secs}-{}", std::process::id());
        let mut path = dir.join(format!("{base}.jsonl"));
        let mut n = 1;
        while path.exists() {
            path = dir.join(format!("{base}-{n}.jsonl"));
            n += 1;
        }
        path
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Records written so far.
    pub fn records(&self) -> usize {
        self.records
    }

    /// Seconds since the trace was opened.
    pub fn elapsed(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    /// Appends one record and makes it durable before returning.
    pub fn write(&mut self, record: Record) -> Result<(), TraceError> {
        let line = Line { t: self.elapsed(), record };
        let mut text = serde_json::to_string(&line).map_err(|e| TraceError::Io {
            path: self.path.clone(),
            source: std::io::Error::new(std::io::ErrorKind::InvalidData, e),
        })?;
        text.push('\n');
        // One write per record: a kill leaves either the whole line or a prefix of it.
        let io = |source| TraceError::Io { path: self.path.clone(), source };
        self.file.write_all(text.as_bytes()).map_err(io)?;
        self.file.flush().map_err(io)?;
        self.file.sync_data().map_err(io)?;
        self.records += 1;
        Ok(())
    }
}

/// A trace read back.
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    /// The complete records.
    pub lines: Vec<Line>,
    /// The last line was cut short (the run crashed or was killed while writing it): its bytes.
    pub truncated: Option<usize>,
}

/// Reads a trace (a regular file of at most [`drape_core::DATA_INPUT_LIMIT`] bytes), tolerating a
/// truncated last line; a file without a single complete record is not a trace.
pub fn read_trace(path: &Path) -> Result<Trace, TraceError> {
    let bytes = drape_core::read_input(path, drape_core::DATA_INPUT_LIMIT)
        .map_err(|source| TraceError::Io { path: path.to_path_buf(), source })?;
    parse_trace(&bytes, path)
}

/// [`read_trace`] of bytes already read; `path` is only used in messages.
pub fn parse_trace(bytes: &[u8], path: &Path) -> Result<Trace, TraceError> {
    let mut lines = Vec::new();
    let mut truncated = None;
    let parts: Vec<&[u8]> = bytes.split(|b| *b == b'\n').collect();
    for (i, part) in parts.iter().enumerate() {
        if part.iter().all(|b| b.is_ascii_whitespace()) {
            continue;
        }
        // Only the last line may lack its newline, and only it may be cut short.
        let last = i + 1 == parts.len();
        let parsed = std::str::from_utf8(part)
            .map_err(|e| format!("not UTF-8 text (invalid byte at column {})", e.valid_up_to() + 1))
            .and_then(|text| serde_json::from_str::<Line>(text).map_err(|e| e.to_string()));
        match parsed {
            Ok(line) => lines.push(line),
            Err(_) if last => truncated = Some(part.len()),
            Err(message) => return Err(TraceError::Corrupt { path: path.to_path_buf(), line: i + 1, message }),
        }
    }
    if lines.is_empty() {
        let what = if bytes.is_empty() {
            "the file is empty".to_string()
        } else if bytes.iter().all(|b| *b == 0) {
            format!("{} NUL bytes", bytes.len())
        } else {
            format!("{} bytes without one complete record", bytes.len())
        };
        return Err(TraceError::NotATrace { path: path.to_path_buf(), what });
    }
    Ok(Trace { lines, truncated })
}

/// What `drape trace show` prints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The file.
    pub path: PathBuf,
    /// Complete records.
    pub records: usize,
    /// Bytes of a truncated last line, if any.
    pub truncated_bytes: Option<usize>,
    /// The backend.
    pub backend: Option<String>,
    /// `oracle` or `models`.
    pub perception: Option<String>,
    /// The scene.
    pub scene: Option<String>,
    /// Shape decided (or `unknown`).
    pub shape: Option<String>,
    /// Configuration decided.
    pub configuration: Option<String>,
    /// Plan bound.
    pub plan: Option<String>,
    /// Steps begun.
    pub steps: usize,
    /// Trajectories sent.
    pub trajectories: usize,
    /// Gripper commands sent.
    pub gripper_commands: usize,
    /// States observed.
    pub observations: usize,
    /// Largest joint error observed, radians.
    pub max_joint_error: f64,
    /// Fine-tune corrections applied (metres, base axes).
    pub corrections: Vec<[f64; 3]>,
    /// Notes.
    pub notes: Vec<String>,
    /// `completed`, `refused`, `aborted`, or `unfinished` (no outcome line: the run crashed).
    pub outcome: String,
    /// Why it stopped.
    pub reason: Option<String>,
    /// Coverage before and after (simulator).
    pub coverage: Option<[f64; 2]>,
    /// Seconds from the first to the last record.
    pub duration_s: f64,
}

impl Trace {
    /// Summarises the run.
    pub fn summary(&self, path: &Path) -> Summary {
        let mut s = Summary {
            path: path.to_path_buf(),
            records: self.lines.len(),
            truncated_bytes: self.truncated,
            backend: None,
            perception: None,
            scene: None,
            shape: None,
            configuration: None,
            plan: None,
            steps: 0,
            trajectories: 0,
            gripper_commands: 0,
            observations: 0,
            max_joint_error: 0.0,
            corrections: Vec::new(),
            notes: Vec::new(),
            outcome: "unfinished".into(),
            reason: None,
            coverage: None,
            duration_s: self.lines.last().map_or(0.0, |l| l.t) - self.lines.first().map_or(0.0, |l| l.t),
        };
        for line in &self.lines {
            match &line.record {
                Record::Start { backend, perception, scene, .. } => {
                    s.backend = Some(backend.clone());
                    s.perception = Some(perception.clone());
                    s.scene = Some(scene.clone());
                }
                Record::Shape(e) => s.shape = Some(e.shape.map_or("unknown".into(), |x| x.to_string())),
                Record::Configuration(e) => {
                    s.configuration = e.best().map(|(id, p)| format!("{} (p = {p:.2})", id.configuration));
                }
                Record::Bound(b) => s.plan = Some(b.strategy.to_string()),
                Record::Refused(r) => s.reason = Some(r.to_string()),
                Record::Step { .. } => s.steps += 1,
                Record::SentTrajectory { .. } => s.trajectories += 1,
                Record::SentGripper { .. } => s.gripper_commands += 1,
                Record::Observed { max_joint_error, .. } => {
                    s.observations += 1;
                    s.max_joint_error = s.max_joint_error.max(*max_joint_error);
                }
                Record::FineTuned(c) => s.corrections.push(c.correction),
                Record::Note { message, .. } => s.notes.push(message.clone()),
                Record::Outcome { outcome, reason, coverage_before, coverage_after, .. } => {
                    s.outcome = outcome.clone();
                    if reason.is_some() {
                        s.reason = reason.clone();
                    }
                    if let (Some(b), Some(a)) = (coverage_before, coverage_after) {
                        s.coverage = Some([*b, *a]);
                    }
                }
            }
        }
        s
    }
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let or = |o: &Option<String>| o.clone().unwrap_or_else(|| "-".into());
        writeln!(f, "trace {}: {} records", self.path.display(), self.records)?;
        if let Some(b) = self.truncated_bytes {
            writeln!(f, "  the last line is truncated ({b} bytes, the run stopped while writing it); ignored")?;
        }
        writeln!(f, "  backend      {}", or(&self.backend))?;
        writeln!(f, "  perception   {}", or(&self.perception))?;
        writeln!(f, "  scene        {}", or(&self.scene))?;
        writeln!(f, "  shape        {}", or(&self.shape))?;
        writeln!(f, "  config       {}", or(&self.configuration))?;
        writeln!(f, "  plan         {}", or(&self.plan))?;
        writeln!(
            f,
            "  sent         {} trajectories, {} gripper commands over {} steps; {} states read back, max joint error {:.4} rad",
            self.trajectories, self.gripper_commands, self.steps, self.observations, self.max_joint_error
        )?;
        for c in &self.corrections {
            writeln!(f, "  fine-tune    correction ({:+.3}, {:+.3}, {:+.3}) m", c[0], c[1], c[2])?;
        }
        for n in &self.notes {
            writeln!(f, "  note         {n}")?;
        }
        if let Some([b, a]) = self.coverage {
            writeln!(f, "  coverage     {:.1}% before, {:.1}% after", 100.0 * b, 100.0 * a)?;
        }
        write!(f, "  outcome      {}", self.outcome)?;
        if let Some(r) = &self.reason {
            write!(f, ": {r}")?;
        }
        write!(f, "\n  duration     {:.1} s", self.duration_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn note(i: usize) -> Record {
        Record::Note { step: Some(i), message: format!("note {i}") }
    }

    #[test]
    fn records_round_trip_and_a_truncated_last_line_is_tolerated() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub/run.jsonl");
        let mut w = TraceWriter::create(&path).unwrap();
        for i in 0..3 {
            w.write(note(i)).unwrap();
        }
        assert_eq!(w.records(), 3);
        // A trace is never overwritten.
        assert!(TraceWriter::create(&path).is_err());
        let t = read_trace(&path).unwrap();
        assert_eq!(t.lines.len(), 3);
        assert_eq!(t.truncated, None);
        assert_eq!(t.lines[2].record, note(2));
        // A crash in the middle of a write leaves a prefix of the last line.
        let mut bytes = std::fs::read(&path).unwrap();
        bytes.extend_from_slice(br#"{"t":0.5,"record":"note","st"#);
        std::fs::write(&path, &bytes).unwrap();
        let t = read_trace(&path).unwrap();
        assert_eq!((t.lines.len(), t.truncated), (3, Some(28)));
        let s = t.summary(&path);
        assert_eq!(s.outcome, "unfinished");
        assert!(s.to_string().contains("the last line is truncated"), "{s}");
        // Damage before the last line is corruption, with its line number.
        let text = String::from_utf8(bytes).unwrap().replacen("note 1", "note 1\"", 1);
        std::fs::write(&path, text).unwrap();
        let e = read_trace(&path).unwrap_err().to_string();
        assert!(e.contains("line 2"), "{e}");
    }

    #[test]
    fn empty_nul_and_garbage_files_are_not_traces() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.jsonl");
        for (bytes, what) in [
            (&b""[..], "empty"),
            (&[0u8; 64][..], "64 NUL bytes"),
            (&b"garbage without a final newline"[..], "31 bytes"),
            (&[0xff, 0xfe, b'x'][..], "3 bytes"),
        ] {
            std::fs::write(&path, bytes).unwrap();
            let e = read_trace(&path).unwrap_err();
            assert!(matches!(e, TraceError::NotATrace { .. }) && e.to_string().contains(what), "{e}");
        }
        // Invalid UTF-8 in a complete line is corruption, not a lossy read.
        let mut w = Vec::new();
        w.extend_from_slice(&[0xff, b'\n']);
        w.extend_from_slice(br#"{"t":0.5,"record":"note","step":1,"message":"x"}"#);
        w.push(b'\n');
        std::fs::write(&path, &w).unwrap();
        assert!(read_trace(&path).unwrap_err().to_string().contains("not UTF-8"));
        // The truncated last line's length is counted in bytes.
        let mut ok = br#"{"t":0.5,"record":"note","step":1,"message":"x"}"#.to_vec();
        ok.push(b'\n');
        ok.extend_from_slice("é{".as_bytes());
        std::fs::write(&path, &ok).unwrap();
        assert_eq!(read_trace(&path).unwrap().truncated, Some(3));
    }
}
