//! The strategy library: the compiled plans a run may choose from, indexed by [`StrategyId`].
//!
//! A plan file is untrusted input. Every plan that enters the library is verified against the
//! robot description and workcell in use ([`drape_compiler::verify`]: digest, hashes, limits,
//! rates, continuity, collisions, envelopes, label) before it is kept, so the library only ever
//! holds [`VerifiedPlan`]s, the only kind the executor runs. A refused plan is reported with
//! why, never kept; which of the 50 (shape, configuration) pairs have no plan, and which had one
//! that was refused, is part of the load report.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use drape_compiler::plan::{Feature, PLAN_EXTENSION, Plan};
use drape_compiler::{BackendOptions, Target, VerifiedPlan};
use drape_core::StrategyId;
use drape_perception::corner::OnnxCornerNet;
use serde::{Deserialize, Serialize};

/// File-name suffix `drape compile` gives a plan it could not replace because its strategy no
/// longer compiles (`towel-3.plan.ron.stale`).
pub const STALE_SUFFIX: &str = "stale";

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
    pub fn of(target: &Target) -> Fingerprint {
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
    /// The strategy it was for, when known (from the plan or its file name).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub strategy: Option<StrategyId>,
    /// The diagnostic code of the refusal (`E0503`..`E0505`), when it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub code: Option<String>,
}

/// What loading found.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LoadReport {
    /// Strategies taken in.
    pub loaded: Vec<StrategyId>,
    /// Plans refused (stale, corrupt, tampered, unverified, duplicate).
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
    plans: BTreeMap<StrategyId, VerifiedPlan>,
    refused: BTreeMap<StrategyId, String>,
    fingerprint: Option<Fingerprint>,
    /// The corner network the plans' `learned_corner` slots pick with ([`Library::with_corner_net`]).
    corner_net: Option<Arc<OnnxCornerNet>>,
}

/// `towel/3` from `towel-3.plan.ron` (or `towel-3.plan.ron.stale`).
pub fn id_from_file_name(path: &Path) -> Option<StrategyId> {
    let name = path.file_name()?.to_str()?;
    let stem = name.strip_suffix(&format!(".{STALE_SUFFIX}")).unwrap_or(name);
    let stem = stem.strip_suffix(&format!(".{PLAN_EXTENSION}"))?;
    let (shape, n) = stem.rsplit_once('-')?;
    Some(StrategyId { shape: shape.parse().ok()?, configuration: n.parse().ok()? })
}

impl Library {
    /// Takes `plans` (e.g. compiled in-process), verifying each against `target` with the back
    /// end's default settings; refuses stale, tampered or unverifiable plans and duplicates.
    pub fn from_plans(plans: impl IntoIterator<Item = (PathBuf, Plan)>, target: &Target) -> (Library, LoadReport) {
        Library::from_plans_with(plans, target, &BackendOptions::default())
    }

    /// [`Library::from_plans`] with other back-end settings (the tolerances a plan is verified with).
    pub fn from_plans_with(
        plans: impl IntoIterator<Item = (PathBuf, Plan)>,
        target: &Target,
        opts: &BackendOptions,
    ) -> (Library, LoadReport) {
        let mut lib = Library { fingerprint: Some(Fingerprint::of(target)), ..Library::default() };
        let mut report = LoadReport::default();
        for (path, plan) in plans {
            let id = plan.header.strategy;
            let verified = match drape_compiler::verify(plan, target, opts) {
                Ok(v) => v,
                Err(faults) => {
                    lib.refuse(&mut report, path, Some(id), Some(faults.code().id()), faults.to_string());
                    continue;
                }
            };
            if lib.plans.contains_key(&id) {
                report.rejected.push(Rejected {
                    path,
                    reason: format!("a second plan for {id}; keep one file per strategy"),
                    strategy: Some(id),
                    code: None,
                });
                continue;
            }
            report.loaded.push(id);
            lib.refused.remove(&id);
            lib.plans.insert(id, verified);
        }
        report.missing = lib.missing();
        (lib, report)
    }

    fn refuse(
        &mut self,
        report: &mut LoadReport,
        path: PathBuf,
        id: Option<StrategyId>,
        code: Option<&str>,
        reason: String,
    ) {
        if let Some(id) = id
            && !self.plans.contains_key(&id)
        {
            self.refused.entry(id).or_insert_with(|| reason.clone());
        }
        report.rejected.push(Rejected { path, reason, strategy: id, code: code.map(str::to_string) });
    }

    /// Compiles the strategies under `paths` in-process against `target` (the front end and the
    /// kinematic back end), then verifies the plans as any others; strategies with errors have no
    /// plan and are reported as rejected with their first error.
    pub fn compile(paths: &[PathBuf], target: &Target) -> (Library, LoadReport) {
        let compiled = drape_compiler::compile(paths, &drape_compiler::Options::default(), target);
        let plans: Vec<(PathBuf, Plan)> = compiled.plans.into_iter().map(|p| (p.header.source.clone(), p)).collect();
        let (mut lib, mut report) = Library::from_plans(plans, target);
        for s in &compiled.report.strategies {
            if lib.get(s.id).is_none() && !report.rejected.iter().any(|r| r.strategy == Some(s.id)) {
                let path =
                    compiled.report.sources.get(s.source.file).map(|f| f.path().to_path_buf()).unwrap_or_default();
                let reason = format!("{} does not compile (run `drape check` on it)", s.id);
                lib.refuse(&mut report, path, Some(s.id), None, reason);
            }
        }
        (lib, report)
    }

    /// Loads every `*.plan.ron` in `dir` (not recursive), verifying each against `target`. A plan
    /// whose strategy source is at hand (its `header.source` exists) must also match it: one whose
    /// source changed since it was compiled is stale. `*.plan.ron.stale` files (left by a
    /// `drape compile` that failed) and entries that are not regular files are reported.
    pub fn load_dir(dir: &Path, target: &Target) -> Result<(Library, LoadReport), LibraryError> {
        let io = |source| LibraryError::Io { path: dir.to_path_buf(), source };
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(io)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                    n.ends_with(&format!(".{PLAN_EXTENSION}"))
                        || n.ends_with(&format!(".{PLAN_EXTENSION}.{STALE_SUFFIX}"))
                })
            })
            .collect();
        files.sort();
        Ok(Library::load_files(files, target))
    }

    /// Loads the given plan files as [`Library::load_dir`] does (`drape run --plans FILE`).
    pub fn load_files(files: Vec<PathBuf>, target: &Target) -> (Library, LoadReport) {
        let mut good = Vec::new();
        let mut bad = Vec::new();
        let mut stale_marks = Vec::new();
        for path in files {
            let by_name = id_from_file_name(&path);
            if path.extension().is_some_and(|e| e == STALE_SUFFIX) {
                stale_marks.push((path, by_name));
                continue;
            }
            match Plan::load(&path) {
                Ok(plan) => good.push((path, plan)),
                Err(e) => bad.push((path, by_name, None, e.to_string())),
            }
        }
        let sources: Vec<(PathBuf, StrategyId, PathBuf)> =
            good.iter().map(|(path, p)| (path.clone(), p.header.strategy, p.header.source.clone())).collect();
        let (mut lib, mut report) = Library::from_plans(good, target);
        // A verified plan whose strategy source is at hand must also match it.
        for (path, id, source) in sources {
            let Some(plan) = lib.plans.get(&id) else { continue };
            if !source.is_file() {
                continue;
            }
            if let Err(stale) = drape_compiler::check_plan_fresh(plan, target) {
                lib.plans.remove(&id);
                report.loaded.retain(|l| *l != id);
                bad.push((path, Some(id), Some("E0505"), format!("E0505: {stale}")));
            }
        }
        let verified = std::mem::take(&mut report.rejected);
        for (path, id, code, reason) in bad {
            lib.refuse(&mut report, path, id, code, reason);
        }
        report.rejected.extend(verified);
        for (path, id) in stale_marks {
            if id.is_some_and(|id| lib.get(id).is_some()) {
                continue;
            }
            let what = id.map_or("its strategy".to_string(), |id| id.to_string());
            let reason = format!(
                "E0505: the plan for {what} is stale: the last `drape compile` of its strategy failed, so its old plan was set aside as {}; fix the strategy's errors and recompile",
                path.file_name().unwrap_or_default().to_string_lossy()
            );
            lib.refuse(&mut report, path, id, Some("E0505"), reason);
        }
        report.missing = lib.missing();
        (lib, report)
    }

    /// The verified plan for `id`.
    pub fn get(&self, id: StrategyId) -> Option<&VerifiedPlan> {
        self.plans.get(&id)
    }

    /// The plans whose fine-tunes pick `learned_corner`: they run only with a corner network.
    pub fn needs_corner_net(&self) -> Vec<StrategyId> {
        self.plans
            .iter()
            .filter(|(_, p)| p.plan().fine_tune_slots.iter().any(|s| s.feature == Feature::LearnedCorner))
            .map(|(id, _)| *id)
            .collect()
    }

    /// The library with the corner network its `learned_corner` slots pick with.
    pub fn with_corner_net(mut self, net: Arc<OnnxCornerNet>) -> Library {
        self.corner_net = Some(net);
        self
    }

    /// The corner network, if the library has one.
    pub fn corner_net(&self) -> Option<&OnnxCornerNet> {
        self.corner_net.as_deref()
    }

    /// Why the library refused a plan for `id`, if it had one and refused it.
    pub fn refusal(&self, id: StrategyId) -> Option<&str> {
        if self.plans.contains_key(&id) { None } else { self.refused.get(&id).map(String::as_str) }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_from_file_names() {
        assert_eq!(id_from_file_name(Path::new("p/towel-3.plan.ron")).map(|i| i.to_string()), Some("towel/3".into()));
        assert_eq!(
            id_from_file_name(Path::new("tshirt-10.plan.ron.stale")).map(|i| i.to_string()),
            Some("tshirt/10".into())
        );
        assert_eq!(id_from_file_name(Path::new("towel-11.plan.ron")), None);
        assert_eq!(id_from_file_name(Path::new("notes.txt")), None);
    }
}
