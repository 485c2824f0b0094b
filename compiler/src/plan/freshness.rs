//! Whether a plan still matches what it was compiled from: the hash of its strategy's source
//! (with the modules it imports), of the robot description and of the workcell, recorded in
//! [`Header::hashes`](super::Header::hashes) at compile time and compared before a plan runs.

use drape_core::StrategyId;

use super::Plan;
use crate::ir::CheckedStrategy;
use crate::target::Target;
use crate::{Options, Report, check};

/// Why a plan no longer matches what it would run with.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "plan for {strategy} is stale: {what} changed since it was compiled (plan {planned}, now {current}); recompile it with `drape compile`"
)]
pub struct Stale {
    /// The plan's strategy.
    pub strategy: StrategyId,
    /// `"the strategy source"`, `"the robot description"` or `"the workcell"`.
    pub what: &'static str,
    /// Short hash recorded in the plan.
    pub planned: String,
    /// Short hash of what is in use now.
    pub current: String,
}

impl Plan {
    /// Checks the plan's hashes against the inputs in use now (`source` may be `None` when the
    /// strategy text is not at hand, e.g. on the robot PC).
    pub fn check_fresh(&self, source: Option<&str>, robot: &str, workcell: &str) -> Result<(), Stale> {
        let h = &self.header.hashes;
        let short = |s: &str| s.chars().take(12).collect::<String>();
        let checks = [
            ("the strategy source", Some(h.source.as_str()), source),
            ("the robot description", Some(h.robot.as_str()), Some(robot)),
            ("the workcell", Some(h.workcell.as_str()), Some(workcell)),
        ];
        for (what, planned, current) in checks {
            if let (Some(p), Some(c)) = (planned, current)
                && p != c
            {
                return Err(Stale { strategy: self.header.strategy, what, planned: short(p), current: short(c) });
            }
        }
        Ok(())
    }
}

/// SHA-256 over the text of a strategy's file and every module it imports, in import order
/// (each text followed by a NUL byte): the plan's `hashes.source`.
pub fn source_hash(report: &Report, strategy: &CheckedStrategy) -> String {
    let mut bytes = Vec::new();
    let files =
        report.imports.get(strategy.source.file.0 as usize).cloned().unwrap_or_else(|| vec![strategy.source.file]);
    for f in files {
        if let Some(src) = report.sources.get(f) {
            bytes.extend_from_slice(src.text().as_bytes());
            bytes.push(0);
        }
    }
    drape_core::sha256_hex(&bytes)
}

/// Whether a plan still matches its strategy source (re-read from `plan.header.source` with the
/// modules it imports), the robot description and the workcell of `target`.
///
/// The source is read from the file system: checked with [`check`](crate::check) and hashed
/// as [`source_hash`] does; a file that is gone or no longer checks is hashed as its raw bytes
/// instead (nothing when unreadable).
pub fn check_plan_fresh(plan: &Plan, target: &Target) -> Result<(), Stale> {
    let options = Options { workcell: Some(target.workcell.clone()), ..Options::default() };
    let report = check(std::slice::from_ref(&plan.header.source), &options);
    let current = report
        .strategies
        .iter()
        .find(|s| s.id == plan.header.strategy)
        .map(|s| source_hash(&report, s))
        // The file is gone or no longer checks: its text is not what was compiled.
        .unwrap_or_else(|| {
            let text = std::fs::read(&plan.header.source).unwrap_or_default();
            drape_core::sha256_hex(&text)
        });
    plan.check_fresh(Some(&current), &target.robot_hash, &target.workcell_hash)
}
