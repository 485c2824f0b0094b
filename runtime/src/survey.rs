//! The survey: every strategy of a library run on simulated garments (catalogue instances or
//! garments drawn at random from seeds the strategies were not designed on) x run seeds, with the
//! simulator's ground truth as perception, in parallel. What `drape sim survey` prints, and the
//! figure a strategy author tunes against: how many runs complete, how many end flat, where the
//! others stop, and the coverage before and after.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use drape_core::{Shape, StrategyId};
use drape_robot::{Robot, Workcell};
use drape_sim::GarmentRef;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::library::Library;
use crate::models::ModelPerceiver;
use crate::run::{Oracle, Perceiver, RunOptions, run_sim};
use crate::sim::SimScene;
use crate::trace::TraceWriter;

/// Coverage after a run at or above this counts as flat (the goal's 90%).
pub const FLAT: f64 = 0.90;

/// Which garments each strategy runs on.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Garments {
    /// These catalogue instances (1..=4), the same for every strategy.
    Catalogue(Vec<u8>),
    /// `count` garments drawn at random per strategy: configuration `c` of a shape gets the seeds
    /// `first_seed + (c - 1) * count ..` (`count` of them), so every pair meets garments of its own
    /// and a pair's garments do not change when others are left out.
    Random {
        /// Garments per strategy.
        count: u32,
        /// The first garment seed.
        first_seed: u64,
    },
}

impl Garments {
    /// The garments of strategy `id`.
    pub fn for_strategy(&self, id: StrategyId) -> Vec<GarmentRef> {
        match self {
            Garments::Catalogue(v) => v.iter().map(|&i| GarmentRef::Catalogue(i)).collect(),
            Garments::Random { count, first_seed } => {
                let first = first_seed + (id.configuration.get() as u64 - 1) * *count as u64;
                (first..first + *count as u64).map(GarmentRef::Random).collect()
            }
        }
    }

    /// How many per strategy.
    pub fn len(&self) -> usize {
        match self {
            Garments::Catalogue(v) => v.len(),
            Garments::Random { count, .. } => *count as usize,
        }
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl std::fmt::Display for Garments {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Garments::Catalogue(v) => {
                let v: Vec<String> = v.iter().map(|i| format!("#{i}")).collect();
                write!(f, "catalogue {}", v.join(", "))
            }
            Garments::Random { count, first_seed } => {
                write!(f, "{count} random garments per strategy (garment seeds from {first_seed})")
            }
        }
    }
}

/// What to survey.
#[derive(Debug, Clone, PartialEq)]
pub struct SurveyOptions {
    /// The strategies to run (each must be in the library).
    pub strategies: Vec<StrategyId>,
    /// The garments of each strategy.
    pub garments: Garments,
    /// Run seeds per garment (the drop, the grasp jitter, the camera noise), from `seed`.
    pub seeds: u32,
    /// The first run seed.
    pub seed: u64,
    /// Where the runs' traces go: a fresh `survey-<time>-<pid>/` folder is made inside.
    pub traces: PathBuf,
    /// How each run is simulated.
    pub run: RunOptions,
    /// Worker threads (0: one per core).
    pub threads: usize,
    /// Perceive with the trained models in this folder (`garnet/`, `kcnet/`) instead of the
    /// simulator's ground truth: the runtime then binds whatever they recognise.
    pub models: Option<PathBuf>,
}

/// One run of the survey.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SurveyRun {
    /// The strategy, e.g. `towel/3`.
    pub strategy: String,
    /// Its shape.
    pub shape: Shape,
    /// The garment (`#1`, `random:1000`).
    pub garment: GarmentRef,
    /// What the garment is (size, fabric).
    pub garment_name: String,
    /// The run seed.
    pub seed: u64,
    /// The scene in words.
    pub scene: String,
    /// `completed`, `aborted`, `refused`, or `error` (the simulator failed).
    pub outcome: String,
    /// Why it did not complete, in a few words (`None` when it completed).
    pub stopped_at: Option<String>,
    /// The full reason.
    pub reason: Option<String>,
    /// Steps completed.
    pub steps_completed: usize,
    /// Steps of the plan.
    pub steps: usize,
    /// Coverage of the crumpled garment before the lift, 0..=1.
    pub coverage_before: Option<f64>,
    /// Coverage after the run (of a run that stopped: with the garment where it was left).
    pub coverage_after: Option<f64>,
    /// The garment was dropped (off the table, no gripper holding it).
    pub dropped: bool,
    /// Completed, not dropped, and coverage after >= [`FLAT`].
    pub flat: bool,
    /// Robot time of the execution, seconds (simulated).
    pub robot_s: f64,
    /// Wall-clock seconds of the run (the simulation of the drop, lift and plan).
    pub wall_s: f64,
    /// The run's trace.
    pub trace: PathBuf,
    /// `oracle` or `models`.
    #[serde(default)]
    pub perception: String,
    /// The plan the runtime bound to what it perceived (`None`: refused before binding).
    #[serde(default)]
    pub bound: Option<String>,
    /// The bound plan moves the robot exactly as the garment's own pair's plan does
    /// ([`drape_compiler::plan::Plan::moves_as`]), whichever pair it was bound for.
    #[serde(default)]
    pub same_motion: bool,
}

impl SurveyRun {
    /// The runtime bound a plan other than the garment's own pair's that moves differently from
    /// it, and ran it.
    pub fn wrong_plan(&self) -> bool {
        self.bound.as_ref().is_some_and(|b| *b != self.strategy) && !self.same_motion
    }

    /// The runtime bound another pair's plan that moves exactly as the garment's own pair's.
    pub fn equivalent_plan(&self) -> bool {
        self.bound.as_ref().is_some_and(|b| *b != self.strategy) && self.same_motion
    }
}

/// A group of runs summarised (a strategy, a shape, or all).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// `towel/3`, `towel` or `all`.
    pub name: String,
    /// Runs.
    pub runs: usize,
    /// Runs that completed.
    pub completed: usize,
    /// Runs that ended flat ([`SurveyRun::flat`]).
    pub flat: usize,
    /// Runs whose garment was dropped.
    pub dropped: usize,
    /// Median coverage after, over all runs (a refused or failed run counts as 0).
    pub median_coverage_after: Option<f64>,
    /// Median coverage after over the completed runs.
    pub median_coverage_after_completed: Option<f64>,
    /// Mean coverage of the crumpled garments before the lift.
    pub mean_coverage_before: Option<f64>,
    /// Median robot time of the completed runs, seconds.
    pub median_robot_s: Option<f64>,
    /// Runs whose perception bound the garment's own pair (always all with the oracle).
    #[serde(default)]
    pub recognised: usize,
    /// Runs that bound and ran another pair's plan, one that moves differently from their own's.
    #[serde(default)]
    pub wrong_plan: usize,
    /// Runs that bound another pair's plan that moves exactly as their own pair's (the same
    /// commands: nothing was lost by not telling the pairs apart).
    #[serde(default)]
    pub equivalent_plan: usize,
    /// Runs refused before anything moved (a gate, an unknown shape, a missing plan).
    #[serde(default)]
    pub refused: usize,
}

/// The survey's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SurveyReport {
    /// Which garments.
    pub garments: String,
    /// Run seeds per garment.
    pub seeds: u32,
    /// Every run, in strategy, garment, seed order.
    pub runs: Vec<SurveyRun>,
    /// Per strategy.
    pub strategies: Vec<Summary>,
    /// Per shape.
    pub shapes: Vec<Summary>,
    /// All runs.
    pub total: Summary,
    /// How the runs that did not complete stopped, with their counts.
    pub stopped_at: BTreeMap<String, usize>,
    /// Worker threads used.
    pub threads: usize,
    /// Wall-clock seconds of the whole survey.
    pub wall_s: f64,
    /// Mean wall-clock seconds of one run (each on one thread).
    pub mean_run_wall_s: f64,
    /// Where the traces are.
    pub traces: PathBuf,
}

/// A survey that cannot start.
#[derive(Debug, thiserror::Error)]
pub enum SurveyError {
    /// Nothing to run.
    #[error("{0}")]
    Empty(String),
    /// A strategy is not in the library.
    #[error("the library has no compiled plan for {0}")]
    Missing(StrategyId),
    /// The traces' folder.
    #[error("cannot make the traces' folder {path}: {source}")]
    Io {
        /// The folder.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The thread pool.
    #[error("cannot start {0} worker threads")]
    Threads(usize),
}

/// A reason in a few words: what kind of check stopped the run.
pub fn kind_of(reason: &str) -> String {
    for (needle, kind) in [
        ("outside the verified envelope", "fine-tune correction outside the verified envelope"),
        ("no garment point", "fine-tune: no garment point near the designed point"),
        ("closed on nothing", "a gripper closed on nothing"),
        ("no compiled plan", "no strategy"),
        ("cannot simulate", "the simulator failed"),
        ("unknown shape", "refused: the shape was not recognised"),
        ("has probability", "refused: the configuration's probability is below the gate"),
        ("of the votes (gate", "refused: the shape's vote share is below the gate"),
    ] {
        if reason.contains(needle) {
            return kind.into();
        }
    }
    // `fine-tune slot 0: the correction (...) m fails verification at waypoint 4 of step 1: WHY
    // (22.5 mm deep); refused, nothing moved`: the slot and WHY, without the numbers.
    if let Some(at) = reason.find(" fails verification at ") {
        let slot = reason[..at].split(':').next().unwrap_or("");
        let rest = &reason[at..];
        let why = rest.split_once(": ").map_or("", |(_, w)| w);
        let why = why.split(';').next().unwrap_or("");
        let why = why.split(" (").next().unwrap_or(why).trim();
        return format!("{slot}: correction refused at run time: {why}");
    }
    reason.chars().take(60).collect()
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    (n > 0).then(|| if n % 2 == 1 { v[n / 2] } else { (v[n / 2 - 1] + v[n / 2]) / 2.0 })
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Summarises `runs` under `name`.
pub fn summarise(name: impl Into<String>, runs: &[&SurveyRun]) -> Summary {
    let done: Vec<&&SurveyRun> = runs.iter().filter(|r| r.outcome == "completed").collect();
    Summary {
        name: name.into(),
        runs: runs.len(),
        completed: done.len(),
        flat: runs.iter().filter(|r| r.flat).count(),
        dropped: runs.iter().filter(|r| r.dropped).count(),
        median_coverage_after: median(runs.iter().map(|r| r.coverage_after.unwrap_or(0.0)).collect()),
        median_coverage_after_completed: median(done.iter().filter_map(|r| r.coverage_after).collect()),
        mean_coverage_before: mean(&runs.iter().filter_map(|r| r.coverage_before).collect::<Vec<_>>()),
        median_robot_s: median(done.iter().map(|r| r.robot_s).collect()),
        recognised: runs.iter().filter(|r| r.bound.as_deref() == Some(r.strategy.as_str())).count(),
        wrong_plan: runs.iter().filter(|r| r.wrong_plan()).count(),
        equivalent_plan: runs.iter().filter(|r| r.equivalent_plan()).count(),
        refused: runs.iter().filter(|r| r.outcome == "refused").count(),
    }
}

fn fresh_dir(parent: &Path) -> Result<PathBuf, SurveyError> {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let base = format!("survey-{secs}-{}", std::process::id());
    let mut n = 0;
    loop {
        let dir = if n == 0 { parent.join(&base) } else { parent.join(format!("{base}-{n}")) };
        match std::fs::create_dir_all(parent).and_then(|()| std::fs::create_dir(&dir)) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && n < 1000 => n += 1,
            Err(source) => return Err(SurveyError::Io { path: dir, source }),
        }
    }
}

/// One job of the survey.
struct Job {
    id: StrategyId,
    garment: GarmentRef,
    seed: u64,
}

/// Runs the survey: every strategy x its garments x `seeds` run seeds, in parallel on
/// `opts.threads` worker threads, calling `progress(run, done, total)` as each run ends (from the
/// worker threads, in the order they finish). The report lists the runs in strategy, garment, seed
/// order whatever the threads did; each run is deterministic.
pub fn survey(
    library: &Library,
    robot: &Robot,
    workcell: &Workcell,
    opts: &SurveyOptions,
    progress: &(dyn Fn(&SurveyRun, usize, usize) + Sync),
) -> Result<SurveyReport, SurveyError> {
    if opts.strategies.is_empty() || opts.garments.is_empty() || opts.seeds == 0 {
        return Err(SurveyError::Empty("a survey needs at least one strategy, one garment and one seed".into()));
    }
    if let Some(id) = opts.strategies.iter().find(|id| library.get(**id).is_none()) {
        return Err(SurveyError::Missing(*id));
    }
    let started = Instant::now();
    let traces = fresh_dir(&opts.traces)?;
    let jobs: Vec<Job> = opts
        .strategies
        .iter()
        .flat_map(|&id| {
            opts.garments.for_strategy(id).into_iter().flat_map(move |garment| {
                (opts.seed..opts.seed + opts.seeds as u64).map(move |seed| Job { id, garment, seed })
            })
        })
        .collect();
    let total = jobs.len();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads)
        .build()
        .map_err(|_| SurveyError::Threads(opts.threads))?;
    let threads = pool.current_num_threads();
    let runs: Vec<SurveyRun> = pool.install(|| {
        jobs.par_iter()
            .with_max_len(1)
            .map(|job| {
                let run = run_one(library, robot, workcell, opts, &traces, job);
                let n = done.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
                progress(&run, n, total);
                run
            })
            .collect()
    });
    let strategies = opts
        .strategies
        .iter()
        .map(|id| summarise(id.to_string(), &runs.iter().filter(|r| r.strategy == id.to_string()).collect::<Vec<_>>()))
        .collect();
    let mut shapes: Vec<Shape> = opts.strategies.iter().map(|id| id.shape).collect();
    shapes.sort_by_key(|s| s.index());
    shapes.dedup();
    let shapes = shapes
        .into_iter()
        .map(|s| summarise(s.to_string(), &runs.iter().filter(|r| r.shape == s).collect::<Vec<_>>()))
        .collect();
    let mut stopped_at = BTreeMap::new();
    for r in &runs {
        if let Some(s) = &r.stopped_at {
            *stopped_at.entry(s.clone()).or_insert(0) += 1;
        }
    }
    let mean_run_wall_s = mean(&runs.iter().map(|r| r.wall_s).collect::<Vec<_>>()).unwrap_or(0.0);
    Ok(SurveyReport {
        garments: opts.garments.to_string(),
        seeds: opts.seeds,
        total: summarise("all", &runs.iter().collect::<Vec<_>>()),
        runs,
        strategies,
        shapes,
        stopped_at,
        threads,
        wall_s: started.elapsed().as_secs_f64(),
        mean_run_wall_s,
        traces,
    })
}

fn run_one(
    library: &Library,
    robot: &Robot,
    workcell: &Workcell,
    opts: &SurveyOptions,
    traces: &Path,
    job: &Job,
) -> SurveyRun {
    let started = Instant::now();
    let plan = library.get(job.id).expect("checked before the survey started");
    let scene = SimScene {
        shape: job.id.shape,
        garment: job.garment,
        configuration: job.id.configuration,
        seed: job.seed,
        lift_arm: plan.start.holding,
    };
    let garment_name = scene.spec().map_or_else(|e| e.to_string(), |s| s.name);
    let slug = job.garment.to_string().replace(['#', ':'], "");
    let path = traces.join(format!("{}-{}-{slug}-s{}.jsonl", job.id.shape, job.id.configuration, job.seed));
    let mut out = SurveyRun {
        strategy: job.id.to_string(),
        shape: job.id.shape,
        garment: job.garment,
        garment_name,
        seed: job.seed,
        scene: scene.to_string(),
        outcome: "error".into(),
        stopped_at: None,
        reason: None,
        steps_completed: 0,
        steps: plan.steps.len(),
        coverage_before: None,
        coverage_after: None,
        dropped: false,
        flat: false,
        robot_s: 0.0,
        wall_s: 0.0,
        trace: path.clone(),
        perception: if opts.models.is_some() { "models" } else { "oracle" }.into(),
        bound: None,
        same_motion: false,
    };
    // Each run its own perceiver: the GSM rule keeps state, and the camera noise is the run's.
    let perceiver: Result<Box<dyn Perceiver>, String> = match &opts.models {
        Some(dir) => {
            ModelPerceiver::load(dir, job.seed).map(|m| Box::new(m) as Box<dyn Perceiver>).map_err(|e| e.to_string())
        }
        None => Ok(Box::new(Oracle)),
    };
    let result = perceiver.and_then(|mut perceiver| {
        TraceWriter::create(&path).map_err(|e| e.to_string()).and_then(|trace| {
            run_sim(&scene, library, robot, workcell, perceiver.as_mut(), &opts.run, trace).map_err(|e| e.to_string())
        })
    });
    match result {
        Ok(r) => {
            let rep = r.report;
            out.stopped_at = (rep.outcome != "completed").then(|| kind_of(r.reason.as_deref().unwrap_or("")));
            out.flat = rep.outcome == "completed" && !rep.dropped && rep.coverage_after.is_some_and(|c| c >= FLAT);
            out.outcome = rep.outcome;
            out.reason = r.reason;
            out.steps_completed = r.steps.0;
            out.coverage_before = rep.coverage_before;
            out.coverage_after = rep.coverage_after;
            out.dropped = rep.dropped;
            out.robot_s = rep.duration_s;
            let bound = rep.plan.as_deref().and_then(|b| b.parse::<StrategyId>().ok()).and_then(|b| library.get(b));
            out.same_motion = bound.is_some_and(|b| b.plan().moves_as(plan.plan()));
            out.bound = rep.plan;
        }
        Err(e) => {
            out.stopped_at = Some(kind_of(&e));
            out.reason = Some(e);
        }
    }
    out.wall_s = started.elapsed().as_secs_f64();
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use drape_core::Configuration;

    fn run(strategy: &str, outcome: &str, after: Option<f64>, dropped: bool) -> SurveyRun {
        let id: StrategyId = strategy.parse().unwrap();
        SurveyRun {
            strategy: strategy.into(),
            shape: id.shape,
            garment: GarmentRef::Random(1),
            garment_name: String::new(),
            seed: 1,
            scene: String::new(),
            outcome: outcome.into(),
            stopped_at: None,
            reason: None,
            steps_completed: 0,
            steps: 5,
            coverage_before: Some(0.3),
            coverage_after: after,
            dropped,
            flat: outcome == "completed" && !dropped && after.is_some_and(|c| c >= FLAT),
            robot_s: 20.0,
            wall_s: 1.0,
            trace: PathBuf::new(),
            perception: "models".into(),
            bound: (outcome != "refused").then(|| strategy.into()),
            same_motion: outcome != "refused",
        }
    }

    #[test]
    fn summaries_count_flat_dropped_and_take_medians() {
        let runs = [
            run("towel/3", "completed", Some(0.95), false),
            run("towel/3", "completed", Some(0.92), true),
            run("towel/3", "aborted", Some(0.2), false),
            run("towel/3", "refused", None, false),
        ];
        let s = summarise("towel/3", &runs.iter().collect::<Vec<_>>());
        assert_eq!((s.runs, s.completed, s.flat, s.dropped), (4, 2, 1, 1));
        assert_eq!(s.median_coverage_after, Some((0.2 + 0.92) / 2.0));
        assert_eq!(s.median_coverage_after_completed, Some((0.95 + 0.92) / 2.0));
        assert!((s.mean_coverage_before.unwrap() - 0.3).abs() < 1e-12);
        assert_eq!(s.median_robot_s, Some(20.0));
        assert_eq!((s.recognised, s.wrong_plan, s.refused), (3, 0, 1));
        // A run that bound another pair's plan and ran it.
        let wrong = SurveyRun {
            bound: Some("towel/5".into()),
            same_motion: false,
            ..run("towel/3", "completed", Some(0.5), false)
        };
        assert!(wrong.wrong_plan() && !wrong.equivalent_plan());
        // Another pair's plan that moves as the garment's own: not a wrong plan.
        let alike = SurveyRun { same_motion: true, ..wrong.clone() };
        assert!(alike.equivalent_plan() && !alike.wrong_plan());
        let s = summarise("towel/3", &[&runs[0], &wrong, &alike]);
        assert_eq!((s.recognised, s.wrong_plan, s.equivalent_plan, s.refused), (1, 1, 1, 0));
    }

    #[test]
    fn random_garments_differ_per_configuration_and_do_not_depend_on_the_others() {
        let g = Garments::Random { count: 3, first_seed: 1000 };
        let id = |c| StrategyId { shape: Shape::Towel, configuration: Configuration::new(c).unwrap() };
        assert_eq!(g.for_strategy(id(1)), [1000, 1001, 1002].map(GarmentRef::Random));
        assert_eq!(g.for_strategy(id(3)), [1006, 1007, 1008].map(GarmentRef::Random));
        assert_eq!(Garments::Catalogue(vec![1, 2]).for_strategy(id(3)), [1, 2].map(GarmentRef::Catalogue));
        assert_eq!(kind_of("step 3: the left gripper closed on nothing (opening 0%)"), "a gripper closed on nothing");
        assert_eq!(
            kind_of(
                "fine-tune slot 0: the correction (+0.099, +0.069, -0.275) m fails verification at waypoint 4 of step 1: \
                 l_gripper_l_finger and table collide (22.5 mm deep); refused, nothing moved"
            ),
            "fine-tune slot 0: correction refused at run time: l_gripper_l_finger and table collide"
        );
        // Refusals of the binding, without their numbers (one kind each in the survey's table).
        for (reason, kind) in [
            (
                "configuration towel/5 has probability 0.36 (gate 0.50); nothing moved",
                "refused: the configuration's probability is below the gate",
            ),
            (
                "shape towel has only 0.41 of the votes (gate 0.60); nothing moved",
                "refused: the shape's vote share is below the gate",
            ),
        ] {
            assert_eq!(kind_of(reason), kind);
        }
    }
}
