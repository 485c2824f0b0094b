//! `drape sim survey`: every strategy of a library on simulated garments (instances x seeds),
//! with the simulator's ground truth as perception: how many runs complete, where the others
//! stop, and the coverage before and after. The figure a strategy author tunes against.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;

use drape_compiler::Target;
use drape_core::{Configuration, Shape, StrategyId};
use drape_runtime::run::{Oracle, RunOptions, run_sim};
use drape_runtime::sim::SimScene;
use drape_runtime::{Library, TraceWriter};
use serde::Serialize;

use super::{Exit, Format};

/// Coverage after a run at or above this counts as flattened (the goal's 90%).
const FLATTENED: f64 = 0.90;

/// What to survey.
pub struct SurveyOptions {
    /// The strategy library (default: `strategies/` of this repository).
    pub strategies: Option<PathBuf>,
    /// Only these shapes (all when empty).
    pub shapes: Vec<Shape>,
    /// Only these configurations (all when empty).
    pub configurations: Vec<Configuration>,
    /// Garment instances.
    pub instances: Vec<u8>,
    /// Seeds per instance, from `seed`.
    pub seeds: u32,
    /// First seed.
    pub seed: u64,
    /// Where the runs' traces go (default: `drape-survey/` in the temporary folder).
    pub traces: Option<PathBuf>,
}

/// One run.
#[derive(Debug, Serialize)]
struct Run {
    strategy: String,
    instance: u8,
    seed: u64,
    outcome: String,
    coverage_before: Option<f64>,
    coverage_after: Option<f64>,
    duration_s: f64,
    /// Why it stopped, in a few words (`None` when it completed).
    stopped_at: Option<String>,
    trace: PathBuf,
}

/// One strategy's runs summarised.
#[derive(Debug, Serialize)]
struct Summary {
    strategy: String,
    runs: usize,
    completed: usize,
    /// Completed with coverage after at or above 90%.
    flattened: usize,
    /// Medians over the completed runs.
    coverage_before: Option<f64>,
    coverage_after: Option<f64>,
}

#[derive(Debug, Serialize)]
struct Report {
    runs: Vec<Run>,
    strategies: Vec<Summary>,
    total: Summary,
    /// How the runs that did not complete stopped, with their counts.
    stopped_at: BTreeMap<String, usize>,
}

/// A reason in a few words: what kind of check stopped the run.
fn kind_of(reason: &str) -> String {
    for (needle, kind) in [
        ("outside the verified envelope", "fine-tune correction outside the verified envelope"),
        ("no garment point", "fine-tune: no garment point near the designed point"),
        ("closed on nothing", "a gripper closed on nothing"),
        ("no compiled plan", "no strategy"),
    ] {
        if reason.contains(needle) {
            return kind.into();
        }
    }
    reason.chars().take(60).collect()
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    (!v.is_empty()).then(|| v[v.len() / 2])
}

fn summarise(strategy: String, runs: &[&Run]) -> Summary {
    let done: Vec<&&Run> = runs.iter().filter(|r| r.outcome == "completed").collect();
    Summary {
        strategy,
        runs: runs.len(),
        completed: done.len(),
        flattened: done.iter().filter(|r| r.coverage_after.is_some_and(|c| c >= FLATTENED)).count(),
        coverage_before: median(done.iter().filter_map(|r| r.coverage_before).collect()),
        coverage_after: median(done.iter().filter_map(|r| r.coverage_after).collect()),
    }
}

fn usage(message: impl std::fmt::Display) -> Exit {
    eprintln!("error: {message}");
    Exit::Usage
}

/// Runs `drape sim survey`.
pub fn survey(opts: SurveyOptions, format: Format) -> Exit {
    if opts.instances.is_empty() || opts.seeds == 0 {
        return usage("a survey needs at least one instance and one seed");
    }
    let Some(dir) = opts.strategies.clone().or_else(super::run::default_strategies) else {
        return usage("no strategy library: run from the drape repository, or give --strategies DIR");
    };
    let target = match Target::load(&dir.join("workcell.ron")) {
        Ok(t) => t,
        Err(e) => return usage(e),
    };
    let (library, load) = Library::compile(std::slice::from_ref(&dir), &target);
    let ids: Vec<StrategyId> = library
        .ids()
        .filter(|id| opts.shapes.is_empty() || opts.shapes.contains(&id.shape))
        .filter(|id| opts.configurations.is_empty() || opts.configurations.contains(&id.configuration))
        .collect();
    if ids.is_empty() {
        return usage(format!(
            "no strategy of {} passes its checks and matches the filters ({} compiled)",
            dir.display(),
            load.loaded.len()
        ));
    }
    let traces = opts.traces.clone().unwrap_or_else(|| std::env::temp_dir().join("drape-survey"));
    let total = ids.len() * opts.instances.len() * opts.seeds as usize;
    let mut runs = Vec::with_capacity(total);
    for id in &ids {
        let plan = library.get(*id).expect("listed by the library");
        for &instance in &opts.instances {
            for seed in opts.seed..opts.seed + opts.seeds as u64 {
                let scene = SimScene {
                    shape: id.shape,
                    instance,
                    configuration: id.configuration,
                    seed,
                    lift_arm: plan.start.holding,
                };
                let path = TraceWriter::fresh_path(&traces);
                let trace = match TraceWriter::create(&path) {
                    Ok(t) => t,
                    Err(e) => return usage(e),
                };
                let result = match run_sim(
                    &scene,
                    &library,
                    &target.robot,
                    &target.workcell,
                    &mut Oracle,
                    &RunOptions::default(),
                    trace,
                ) {
                    Ok(r) => r,
                    Err(e) => return usage(format!("{id} on instance {instance}, seed {seed}: {e}")),
                };
                let rep = result.report;
                let run = Run {
                    strategy: id.to_string(),
                    instance,
                    seed,
                    stopped_at: (rep.outcome != "completed").then(|| kind_of(result.reason.as_deref().unwrap_or(""))),
                    outcome: rep.outcome,
                    coverage_before: rep.coverage_before,
                    coverage_after: rep.coverage_after,
                    duration_s: rep.duration_s,
                    trace: rep.trace,
                };
                let pct = |c: Option<f64>| c.map_or("-".into(), |c| format!("{:.1}%", c * 100.0));
                eprintln!(
                    "[{}/{total}] {id} #{instance} seed {seed}: {} ({} -> {}){}",
                    runs.len() + 1,
                    run.outcome,
                    pct(run.coverage_before),
                    pct(run.coverage_after),
                    run.stopped_at.as_ref().map_or(String::new(), |s| format!(": {s}"))
                );
                runs.push(run);
            }
        }
    }
    let strategies = ids
        .iter()
        .map(|id| summarise(id.to_string(), &runs.iter().filter(|r| r.strategy == id.to_string()).collect::<Vec<_>>()))
        .collect();
    let mut stopped_at = BTreeMap::new();
    for r in &runs {
        if let Some(s) = &r.stopped_at {
            *stopped_at.entry(s.clone()).or_insert(0) += 1;
        }
    }
    let report =
        Report { total: summarise("all".into(), &runs.iter().collect::<Vec<_>>()), runs, strategies, stopped_at };
    let mut out = std::io::stdout().lock();
    let _ = match format {
        Format::Json => match serde_json::to_string_pretty(&report) {
            Ok(s) => writeln!(out, "{s}"),
            Err(e) => return usage(format!("cannot print JSON: {e}")),
        },
        _ => print_table(&mut out, &report),
    };
    Exit::Ok
}

fn print_table(out: &mut impl Write, r: &Report) -> std::io::Result<()> {
    let pct = |c: Option<f64>| c.map_or("-".into(), |c| format!("{:.1}%", c * 100.0));
    writeln!(
        out,
        "{:<12} {:>5} {:>10} {:>10}  {:>16}  (medians over completed runs; oracle perception)",
        "strategy", "runs", "completed", "flattened", "coverage"
    )?;
    for s in r.strategies.iter().chain(std::iter::once(&r.total)) {
        writeln!(
            out,
            "{:<12} {:>5} {:>10} {:>10}  {:>7} -> {:<7}",
            s.strategy,
            s.runs,
            s.completed,
            s.flattened,
            pct(s.coverage_before),
            pct(s.coverage_after)
        )?;
    }
    for (kind, n) in &r.stopped_at {
        writeln!(out, "stopped {n:>4} x  {kind}")?;
    }
    Ok(())
}
