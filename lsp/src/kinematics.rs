//! The kinematic checks off the main loop: one worker thread compiles a document (IK, limits,
//! collisions, clearances, envelopes) some time after its last change, and drops the work a newer
//! version of the document makes stale: a job waiting for its quiet time is replaced by the newer
//! one, a job that became stale before it starts is skipped, and a result that is stale when it
//! is done is discarded.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender};
use drape_compiler::Target;
use drape_compiler::plan::Plan;
use lsp_types::Url;

use crate::diagnostics::{Published, compile_paths, plain_error, to_lsp};
use crate::index::FileIndex;
use crate::text::LineIndex;
use crate::workspace::Overlay;

/// One document to compile.
pub struct Job {
    /// The document (canonical path).
    pub path: PathBuf,
    /// What to compile for it ([`crate::diagnostics::check_scope`]).
    pub paths: Vec<PathBuf>,
    /// Its URI.
    pub uri: Url,
    /// The version this job checks.
    pub version: i32,
    /// Every open document's text (this one's included) at that version.
    pub overlay: Overlay,
    /// The document's syntax.
    pub index: Arc<FileIndex>,
    /// The library's robot and workcell.
    pub target: Arc<Target>,
}

/// What a job found.
pub struct Outcome {
    /// The document.
    pub path: PathBuf,
    /// Its URI.
    pub uri: Url,
    /// The version checked.
    pub version: i32,
    /// Every diagnostic of the document (front end and kinematics).
    pub diagnostics: Vec<Published>,
    /// The plans compiled (for hover).
    pub plans: Vec<Plan>,
    /// Seconds the compile took.
    pub seconds: f64,
}

/// The latest version of each document, shared with the worker so that it can tell stale work.
pub type Versions = Arc<Mutex<HashMap<PathBuf, i32>>>;

/// Whether `version` is still the latest of `path`.
fn current(versions: &Versions, path: &PathBuf, version: i32) -> bool {
    versions.lock().map(|v| v.get(path) == Some(&version)).unwrap_or(false)
}

/// Starts the worker: jobs in, outcomes out; `delay` is the quiet time after the last change.
pub fn spawn(delay: Duration, versions: Versions) -> (Sender<Job>, Receiver<Outcome>) {
    let (job_tx, job_rx) = crossbeam_channel::unbounded::<Job>();
    let (out_tx, out_rx) = crossbeam_channel::unbounded::<Outcome>();
    let spawned = std::thread::Builder::new().name("drape-kinematics".into()).spawn(move || {
        let mut pending: HashMap<PathBuf, (Job, Instant)> = HashMap::new();
        loop {
            let next = pending.values().map(|(_, at)| *at).min();
            let received = match next {
                None => job_rx.recv().map_err(|_| RecvTimeoutError::Disconnected),
                Some(at) => job_rx.recv_timeout(at.saturating_duration_since(Instant::now())),
            };
            match received {
                Ok(job) => {
                    // A newer version replaces the waiting one; the quiet time starts again.
                    pending.insert(job.path.clone(), (job, Instant::now() + delay));
                    continue;
                }
                Err(RecvTimeoutError::Disconnected) => return,
                Err(RecvTimeoutError::Timeout) => {}
            }
            let now = Instant::now();
            let due: Vec<PathBuf> = pending.iter().filter(|(_, (_, at))| *at <= now).map(|(p, _)| p.clone()).collect();
            for path in due {
                let Some((job, _)) = pending.remove(&path) else { continue };
                if !current(&versions, &job.path, job.version) {
                    continue;
                }
                let (path, uri, version) = (job.path.clone(), job.uri.clone(), job.version);
                // A panic in the compiler is a bug to report, not a reason to stop checking.
                let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run(job))).unwrap_or_else(|_| {
                    let message = "the kinematic checks failed inside the compiler (a bug: please report it with this file); front-end diagnostics only";
                    Outcome {
                        path,
                        uri,
                        version,
                        diagnostics: vec![Published { diagnostic: plain_error(Default::default(), message), fix: None }],
                        plans: Vec::new(),
                        seconds: 0.0,
                    }
                });
                if current(&versions, &outcome.path, outcome.version) && out_tx.send(outcome).is_err() {
                    return;
                }
            }
        }
    });
    if let Err(e) = spawned {
        // Without the worker the server still answers; kinematic checks are off.
        eprintln!("drape lsp: cannot start the kinematics worker ({e}); kinematic checks are off");
    }
    (job_tx, out_rx)
}

/// Compiles one job's document.
pub fn run(job: Job) -> Outcome {
    let t0 = Instant::now();
    let compiled = compile_paths(&job.overlay, &job.paths, &job.target);
    let text = job.overlay.get(&job.path).cloned().unwrap_or_else(|| "".into());
    let lines = LineIndex::new(&text);
    let diagnostics = to_lsp(&compiled.report, &job.path, &text, &lines, &job.index);
    Outcome {
        path: job.path,
        uri: job.uri,
        version: job.version,
        diagnostics,
        plans: compiled.plans,
        seconds: t0.elapsed().as_secs_f64(),
    }
}
