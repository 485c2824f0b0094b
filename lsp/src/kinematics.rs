//! The kinematic checks off the main loop: one worker thread compiles a document (IK, limits,
//! collisions, clearances, envelopes) some time after its last change, and drops the work a newer
//! version of the document makes stale: a job waiting for its quiet time is replaced by the newer
//! one, a job that became stale before it starts is skipped, a running one stops between two
//! batches of strategies (a module's check lowers the whole library), and a result that is stale
//! when it is done is discarded.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender};
use drape_compiler::Target;
use drape_compiler::plan::Plan;
use lsp_types::Url;

use rayon::prelude::*;

use crate::diagnostics::{Published, check_paths, plain_error, to_lsp};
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
    /// Given up because the document changed: how many of how many strategies were lowered.
    pub cancelled: Option<(usize, usize)>,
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
            // Strategies before modules (a module's check lowers the whole library).
            let mut due: Vec<(usize, PathBuf)> = pending
                .iter()
                .filter(|(_, (_, at))| *at <= now)
                .map(|(p, (j, _))| (usize::from(j.paths.first() != Some(&j.path)), p.clone()))
                .collect();
            due.sort();
            let due: Vec<PathBuf> = due.into_iter().map(|(_, p)| p).collect();
            for path in due {
                let Some((job, _)) = pending.remove(&path) else { continue };
                if !current(&versions, &job.path, job.version) {
                    continue;
                }
                let (path, uri, version) = (job.path.clone(), job.uri.clone(), job.version);
                let still = || current(&versions, &path, version);
                // A panic in the compiler is a bug to report, not a reason to stop checking.
                let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run(job, &still))).unwrap_or_else(|_| {
                    let message = "the kinematic checks failed inside the compiler (a bug: please report it with this file); front-end diagnostics only";
                    Outcome {
                        path,
                        uri,
                        version,
                        diagnostics: vec![Published { diagnostic: plain_error(Default::default(), message), fix: None }],
                        plans: Vec::new(),
                        seconds: 0.0,
                        cancelled: None,
                    }
                });
                // Stale or cancelled ones too: the main loop logs them and publishes only current ones.
                if out_tx.send(outcome).is_err() {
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

/// Compiles one job's document: the front end, then the strategies lowered a few at a time (as
/// many as there are threads, in parallel), giving up between two batches once `current` says a
/// newer version exists.
pub fn run(job: Job, current: &dyn Fn() -> bool) -> Outcome {
    let t0 = Instant::now();
    let mut report = check_paths(&job.overlay, &job.paths, Some(&job.target));
    let options = drape_compiler::BackendOptions::default();
    let total = report.strategies.len();
    let batch = rayon::current_num_threads().max(1);
    let mut diagnostics = Vec::new();
    let mut plans = Vec::new();
    let mut done = 0;
    for chunk in report.strategies.chunks(batch) {
        if !current() {
            return Outcome {
                path: job.path,
                uri: job.uri,
                version: job.version,
                diagnostics: Vec::new(),
                plans: Vec::new(),
                seconds: t0.elapsed().as_secs_f64(),
                cancelled: Some((done, total)),
            };
        }
        let lowered: Vec<_> =
            chunk.par_iter().map(|s| drape_compiler::lower_strategy(s, &report, &job.target, &options)).collect();
        for l in lowered {
            diagnostics.extend(l.diagnostics);
            plans.extend(l.plan);
        }
        done += chunk.len();
    }
    report.extend_diagnostics(diagnostics);
    let text = job.overlay.get(&job.path).cloned().unwrap_or_else(|| "".into());
    let lines = LineIndex::new(&text);
    let diagnostics = to_lsp(&report, &job.path, &text, &lines, &job.index);
    Outcome {
        path: job.path,
        uri: job.uri,
        version: job.version,
        diagnostics,
        plans,
        seconds: t0.elapsed().as_secs_f64(),
        cancelled: None,
    }
}
