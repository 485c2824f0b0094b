//! The strategy library: the compiled plans a run may choose from, indexed by [`StrategyId`].
//!
//! Plans are checked against the robot description and workcell in use ([`Fingerprint`]) when
//! they enter the library: a stale plan is refused and reported, never kept. Which of the 50
//! (shape, configuration) pairs have no plan is part of the load report.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use drape_compiler::plan::{PLAN_EXTENSION, Plan};
use drape_core::StrategyId;
use serde::{Deserialize, Serialize};

/// Hashes of what plans must have been compiled against (SHA-256 hex, as in
/// [`drape_compiler::plan::Hashes`]).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Fingerprint {
    /// The robot description in use.
    pub robot: String,
    /// The workcell in use.
    pub workcell: String,
}

impl Fingerprint {
    /// What `target` stamps on the plans it compiles.
    pub fn of(target: &drape_compiler::Target) -> Fingerprint {
        Fingerprint { robot: target.robot_hash.clone(), workcell: target.workcell_hash.clone() }
    }
}

/// A plan that was not taken into the library, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rejected {
    /// The file (or `<in-process>`).
    pub path: PathBuf,
    /// Why, with what to do.
    pub reason: String,
}

/// What loading found.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LoadReport {
    /// Strategies taken in.
    pub loaded: Vec<StrategyId>,
    /// Plans refused (stale, corrupt, duplicate).
    pub rejected: Vec<Rejected>,
    /// Pairs with no plan.
    pub missing: Vec<StrategyId>,
}

impl std::fmt::Display for LoadReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} plans loaded, {} refused, {} of 50 pairs have no plan",
            self.loaded.len(),
            self.rejected.len(),
            self.missing.len()
        )?;
        for r in &self.rejected {
            write!(f, "\n  refused {}: {}", r.path.display(), r.reason)?;
        }
        Ok(())
    }
}

/// A library that cannot be read at all.
#[derive(Debug, thiserror::Error)]
pub enum LibraryError {
    /// The folder cannot be listed.
    #[error("cannot read the plan folder {path}: {source}")]
    Io {
        /// The folder.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
}

/// The plans of a run, by strategy.
#[derive(Debug, Clone, Default)]
pub struct Library {
    plans: BTreeMap<StrategyId, Plan>,
    fingerprint: Option<Fingerprint>,
}

impl Library {
    /// Takes `plans` (e.g. compiled in-process), refusing stale ones and duplicates.
    pub fn from_plans(
        plans: impl IntoIterator<Item = (PathBuf, Plan)>,
        fingerprint: &Fingerprint,
    ) -> (Library, LoadReport) {
        let mut lib = Library { plans: BTreeMap::new(), fingerprint: Some(fingerprint.clone()) };
        let mut report = LoadReport::default();
        for (path, plan) in plans {
            if let Err(stale) = plan.check_fresh(None, &fingerprint.robot, &fingerprint.workcell) {
                report.rejected.push(Rejected { path, reason: stale.to_string() });
                continue;
            }
            let id = plan.header.strategy;
            if lib.plans.contains_key(&id) {
                report
                    .rejected
                    .push(Rejected { path, reason: format!("a second plan for {id}; keep one file per strategy") });
                continue;
            }
            report.loaded.push(id);
            lib.plans.insert(id, plan);
        }
        report.missing = lib.missing();
        (lib, report)
    }

    /// Compiles the strategies under `paths` in-process against `target` (the front end and the
    /// kinematic back end); strategies with errors have no plan and are reported as rejected
    /// with their first error.
    pub fn compile(paths: &[PathBuf], target: &drape_compiler::Target) -> (Library, LoadReport) {
        let compiled = drape_compiler::compile(paths, &drape_compiler::Options::default(), target);
        let plans: Vec<(PathBuf, Plan)> = compiled.plans.into_iter().map(|p| (p.header.source.clone(), p)).collect();
        let (lib, mut report) = Library::from_plans(plans, &Fingerprint::of(target));
        for s in &compiled.report.strategies {
            if lib.get(s.id).is_none() {
                report.rejected.push(Rejected {
                    path: compiled
                        .report
                        .sources
                        .get(s.source.file)
                        .map(|f| f.path().to_path_buf())
                        .unwrap_or_default(),
                    reason: format!("{} does not compile (run `drape check` on it)", s.id),
                });
            }
        }
        (lib, report)
    }

    /// Loads every `*.plan.ron` in `dir` (not recursive).
    pub fn load_dir(dir: &Path, fingerprint: &Fingerprint) -> Result<(Library, LoadReport), LibraryError> {
        let io = |source| LibraryError::Io { path: dir.to_path_buf(), source };
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(io)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.ends_with(&format!(".{PLAN_EXTENSION}")))
            })
            .collect();
        files.sort();
        let mut good = Vec::new();
        let mut bad = Vec::new();
        for path in files {
            match Plan::load(&path) {
                Ok(plan) => good.push((path, plan)),
                Err(e) => bad.push(Rejected { path, reason: e.to_string() }),
            }
        }
        let (lib, mut report) = Library::from_plans(good, fingerprint);
        bad.extend(report.rejected);
        report.rejected = bad;
        Ok((lib, report))
    }

    /// The plan for `id`.
    pub fn get(&self, id: StrategyId) -> Option<&Plan> {
        self.plans.get(&id)
    }

    /// The strategies present.
    pub fn ids(&self) -> impl Iterator<Item = StrategyId> + '_ {
        self.plans.keys().copied()
    }

    /// Number of plans.
    pub fn len(&self) -> usize {
        self.plans.len()
    }

    /// Whether there is no plan at all.
    pub fn is_empty(&self) -> bool {
        self.plans.is_empty()
    }

    /// The (shape, configuration) pairs without a plan.
    pub fn missing(&self) -> Vec<StrategyId> {
        StrategyId::all().filter(|id| !self.plans.contains_key(id)).collect()
    }

    /// What the plans were checked against.
    pub fn fingerprint(&self) -> Option<&Fingerprint> {
        self.fingerprint.as_ref()
    }
}
