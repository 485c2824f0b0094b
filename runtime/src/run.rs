//! The whole pipeline of `drape run` on the simulator: hang the garment (the lift), perceive its
//! shape and configuration, bind a plan under the gates, execute it with fine-tuning, let the
//! garment settle and measure coverage, tracing every step.

use std::path::PathBuf;
use std::time::Instant;

use drape_core::{Arm, StrategyId};
use drape_robot::{Robot, Workcell};
use drape_sim::scene::SceneOptions;
use serde::{Deserialize, Serialize};

use crate::backend::RobotBackend;
use crate::binding::{Gates, bind};
use crate::executor::{Executor, ExecutorOptions, Outcome};
use crate::library::Library;
use crate::models::{ModelPerceiver, PerceptionError};
use crate::perception::{ConfigurationEvidence, ShapeEvidence, Source};
use crate::sim::{SimBackend, SimScene, prepare, prepare_observed};
use crate::trace::{Record, TraceError, TraceWriter};

/// Settings of a simulated run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RunOptions {
    /// Binding gates.
    pub gates: Gates,
    /// Executor settings.
    pub executor: ExecutorOptions,
    /// How the scene is simulated.
    pub scene: SceneOptions,
    /// Seconds the garment settles at the plan's start pose before the plan runs.
    pub start_settle: f64,
    /// Seconds the garment settles after the plan, before coverage is measured.
    pub end_settle: f64,
    /// Take top-view pictures of the run ([`RunResult::frames`]): the crumpled garment, the
    /// plan's start, every step, the end.
    #[serde(default)]
    pub frames: bool,
    /// [`run_live`]: perceive and bind, read the robot's state, say what would run and whether the
    /// robot is ready for it, and send nothing (outcome `dry-run`).
    #[serde(default)]
    pub dry_run: bool,
    /// Simulator: write each measured fine-tune's cloud with the garment's true position beside
    /// the trace, in `<trace>.clouds/` ([`crate::finetune::FineTuneCloud`]).
    #[serde(default)]
    pub clouds: bool,
}

impl Default for RunOptions {
    fn default() -> RunOptions {
        RunOptions {
            gates: Gates::default(),
            executor: ExecutorOptions::default(),
            scene: SceneOptions::default(),
            start_settle: 1.0,
            end_settle: 2.0,
            frames: false,
            dry_run: false,
            clouds: false,
        }
    }
}

/// What `drape run --format json` prints: exactly the object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunReport {
    /// `sim`, `ros` or `csv`.
    pub backend: String,
    /// `oracle`, `models` or `operator` (the pair declared: `--perception operator` on the robot,
    /// the chosen plan on `csv`).
    pub perception: String,
    /// The shape acted on (`null` when unknown).
    pub shape: Option<String>,
    /// The configuration acted on.
    pub configuration: Option<u8>,
    /// The simulated garment (`#1`..`#4` from the catalogue, `random:SEED`; simulator only).
    #[serde(default)]
    pub garment: Option<String>,
    /// The plan run, e.g. `towel/3`.
    pub plan: Option<String>,
    /// `completed`, `refused` (nothing moved), `aborted` (stopped, robot holding) or `dry-run`
    /// (bound, nothing sent).
    pub outcome: String,
    /// Coverage of the crumpled garment before the run (simulator only), 0..=1.
    pub coverage_before: Option<f64>,
    /// Coverage after the run (simulator only), 0..=1; of a dropped garment, what is left on the
    /// table.
    pub coverage_after: Option<f64>,
    /// The garment was dropped after the plan started: no gripper held it while a substantial part
    /// of it (>= 20%) was off the table, over an edge or on the floor (simulator only). A dropped
    /// run is a failure whatever its coverage.
    #[serde(default)]
    pub dropped: bool,
    /// Robot time of the execution, seconds (simulated seconds on `sim`).
    pub duration_s: f64,
    /// The run trace.
    pub trace: PathBuf,
}

/// A run's report and the details a person reads beside it.
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    /// The report.
    pub report: RunReport,
    /// Why it was refused or aborted.
    pub reason: Option<String>,
    /// The scene, in words.
    pub scene: String,
    /// Steps completed of the plan's steps.
    pub steps: (usize, usize),
    /// Fine-tune corrections applied, metres.
    pub corrections: Vec<[f64; 3]>,
    /// Wall-clock seconds of the whole run (simulation included).
    pub wall_s: f64,
    /// When the garment was first found dropped and how much of it was off the table then.
    pub dropped: Option<drape_sim::physics::Placement>,
    /// The check with the most of the garment off the table (held or not), simulator only.
    pub worst_placement: Option<drape_sim::physics::Placement>,
    /// Top-view pictures, when [`RunOptions::frames`] asked for them.
    pub frames: Vec<drape_sim::frames::Frame>,
    /// A live run's perception: frames read, latency, what was recognised.
    pub perceived: Option<String>,
    /// Why the plan was bound although a gate failed (every pair left open moves the same).
    pub bound_past_gate: Option<String>,
}

impl RunResult {
    /// A run that has not been bound yet: nothing moved, no steps, no corrections.
    fn before_binding(report: RunReport, scene: String) -> RunResult {
        RunResult {
            report,
            reason: None,
            scene,
            steps: (0, 0),
            corrections: Vec::new(),
            wall_s: 0.0,
            dropped: None,
            worst_placement: None,
            frames: Vec::new(),
            perceived: None,
            bound_past_gate: None,
        }
    }
}

/// Errors that stop a run before anything moved or a trace can be written.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The simulator could not build the scene.
    #[error("cannot simulate the scene: {0}")]
    Sim(#[from] drape_sim::SimError),
    /// The trace.
    #[error(transparent)]
    Trace(#[from] TraceError),
    /// Bad settings.
    #[error("{0}")]
    Options(String),
}

/// Perception on the simulator: the ground truth of the scene (labelled as such everywhere).
pub fn oracle_evidence(scene: &SimScene) -> (ShapeEvidence, ConfigurationEvidence) {
    let id = StrategyId { shape: scene.shape, configuration: scene.configuration };
    (ShapeEvidence::oracle(scene.shape), ConfigurationEvidence::oracle(id))
}

/// What recognises the garment during a simulated run.
pub trait Perceiver {
    /// Oracle or models.
    fn source(&self) -> Source;

    /// Whether it watches the lift (then [`Perceiver::lift_frame`] is called at 10 Hz).
    fn watches_lift(&self) -> bool;

    /// One frame of the lift (and of the hanging garment after it); `true` once decided.
    fn lift_frame(&mut self, world: &drape_sim::World, workcell: &Workcell) -> bool;

    /// The shape, after the lift.
    fn shape(&mut self, scene: &SimScene) -> Result<ShapeEvidence, PerceptionError>;

    /// The configuration of the hanging, settled garment.
    fn configuration(
        &mut self,
        scene: &SimScene,
        world: &drape_sim::World,
        workcell: &Workcell,
        shape: &ShapeEvidence,
        gates: &Gates,
    ) -> Result<ConfigurationEvidence, PerceptionError>;
}

/// The simulator's ground truth.
#[derive(Debug, Clone, Copy, Default)]
pub struct Oracle;

impl Perceiver for Oracle {
    fn source(&self) -> Source {
        Source::Oracle
    }
    fn watches_lift(&self) -> bool {
        false
    }
    fn lift_frame(&mut self, _: &drape_sim::World, _: &Workcell) -> bool {
        true
    }
    fn shape(&mut self, scene: &SimScene) -> Result<ShapeEvidence, PerceptionError> {
        Ok(oracle_evidence(scene).0)
    }
    fn configuration(
        &mut self,
        scene: &SimScene,
        _: &drape_sim::World,
        _: &Workcell,
        _: &ShapeEvidence,
        _: &Gates,
    ) -> Result<ConfigurationEvidence, PerceptionError> {
        Ok(oracle_evidence(scene).1)
    }
}

/// Seconds the garment may hang in front of the shape camera for GarNet to decide.
pub const MAX_HANG_S: f64 = 6.0;

/// Runs the pipeline on the simulated scene with `perceiver` recognising the garment.
pub fn run_sim(
    scene: &SimScene,
    library: &Library,
    robot: &Robot,
    workcell: &Workcell,
    perceiver: &mut dyn Perceiver,
    opts: &RunOptions,
    mut trace: TraceWriter,
) -> Result<RunResult, RunError> {
    let started = Instant::now();
    let source = perceiver.source();
    opts.gates.validate().map_err(RunError::Options)?;
    trace.write(Record::Start {
        drape_version: env!("CARGO_PKG_VERSION").into(),
        backend: "sim".into(),
        perception: source.name().into(),
        scene: scene.to_string(),
    })?;
    let prepared = if perceiver.watches_lift() {
        prepare_observed(scene, workcell, &opts.scene, MAX_HANG_S, &mut |w| perceiver.lift_frame(w, workcell))?
    } else {
        prepare(scene, workcell, &opts.scene)?
    };
    let before = prepared.coverage_before.ratio;
    let mut frames = Vec::new();
    if opts.frames {
        if let Some(table) = prepared.world.table() {
            frames.push(drape_sim::frames::snapshot_of(
                &prepared.crumpled,
                prepared.world.triangles(),
                table,
                before,
                0.0,
                "crumpled",
            ));
        }
        frames.extend(drape_sim::frames::snapshot(&prepared.world, "lifted"));
    }
    let mut report = RunReport {
        backend: "sim".into(),
        perception: source.name().into(),
        shape: None,
        configuration: None,
        garment: Some(scene.garment.to_string()),
        plan: None,
        outcome: "refused".into(),
        coverage_before: Some(before),
        coverage_after: None,
        dropped: false,
        duration_s: 0.0,
        trace: trace.path().to_path_buf(),
    };
    let mut result = RunResult::before_binding(report.clone(), scene.to_string());
    let evidence = perceiver.shape(scene).and_then(|shape| {
        perceiver.configuration(scene, &prepared.world, workcell, &shape, &opts.gates).map(|c| (shape, c))
    });
    let (shape, configuration) = match evidence {
        Ok(e) => e,
        Err(reason) => {
            let reason = format!("perception failed: {reason}; nothing moved");
            trace.write(outcome("refused", Some(reason.clone()), None, None, Some(before), None))?;
            result.reason = Some(reason);
            result.wall_s = started.elapsed().as_secs_f64();
            result.frames = frames;
            return Ok(result);
        }
    };
    trace.write(Record::Shape(shape.clone()))?;
    trace.write(Record::Configuration(configuration.clone()))?;
    report.shape = shape.shape.map(|s| s.to_string());
    let binding = match bind(library, &shape, &configuration, &opts.gates) {
        Ok(b) => b,
        Err(refusal) => {
            trace.write(Record::Refused(refusal.clone()))?;
            // A coverage "after" equals before: nothing moved, but the garment still hangs.
            trace.write(outcome("refused", Some(refusal.to_string()), None, None, Some(before), None))?;
            result.report = report;
            result.reason = Some(refusal.to_string());
            result.wall_s = started.elapsed().as_secs_f64();
            result.frames = frames;
            return Ok(result);
        }
    };
    trace.write(Record::Bound(binding.clone()))?;
    note_equivalence(&mut trace, &binding)?;
    result.bound_past_gate = binding.equivalent.as_ref().map(|e| format!("bound {}: {e}", binding.strategy));
    report.configuration = Some(binding.strategy.configuration.get());
    report.plan = Some(binding.strategy.to_string());
    let plan = library.get(binding.strategy).expect("bind only returns strategies of the library");
    let mut backend = match SimBackend::new(
        prepared.world,
        robot.clone(),
        workcell.clone(),
        &plan.start,
        scene.seed,
        opts.start_settle,
    ) {
        Ok(b) => b,
        Err(e) => {
            let reason = format!("cannot bring the simulated robot to the plan's start: {e}");
            trace.write(outcome("aborted", Some(reason.clone()), None, Some(binding.strategy), Some(before), None))?;
            report.outcome = "aborted".into();
            result.report = report;
            result.reason = Some(reason);
            result.wall_s = started.elapsed().as_secs_f64();
            result.frames = frames;
            return Ok(result);
        }
    };
    if opts.frames {
        backend.record_frames();
    }
    let mut executor = Executor::new(plan, robot, workcell, opts.executor).with_corner_net(library.corner_net());
    if opts.clouds {
        executor = executor.with_clouds(trace.path().with_extension("clouds"));
    }
    let execution = executor.run(&mut backend, &mut trace);
    if let Outcome::Aborted { step, .. } = &execution.outcome {
        backend.frame(&match step {
            Some(s) => format!("stopped in step {s}"),
            None => "stopped".into(),
        });
    }
    for g in backend.grasp_truth() {
        trace.write(Record::Note { step: None, message: format!("simulator ground truth: {g}") })?;
    }
    let settled = backend.settle(opts.end_settle);
    backend.frame("settled");
    frames.extend(backend.take_frames());
    let after = backend.coverage().map(|c| c.ratio);
    if let Some(p) = backend.dropped() {
        trace.write(Record::Note {
            step: None,
            message: format!(
                "the garment was dropped: at t = {:.2} s no gripper held it and {:.0}% of it was off the table ({:.0}% on the floor)",
                p.time,
                100.0 * p.below_table,
                100.0 * p.on_floor
            ),
        })?;
    }
    let (name, reason, step) = match (&execution.outcome, settled) {
        (Outcome::Completed, Ok(())) => ("completed", None, None),
        (Outcome::Completed, Err(e)) => ("aborted", Some(format!("the garment could not settle: {e}")), None),
        (Outcome::Aborted { step, reason }, _) => ("aborted", Some(reason.clone()), *step),
    };
    trace.write(outcome(name, reason.clone(), step, Some(binding.strategy), Some(before), after))?;
    report.outcome = name.into();
    report.coverage_after = after;
    report.dropped = backend.dropped().is_some();
    report.duration_s = execution.robot_time;
    result.dropped = backend.dropped();
    result.worst_placement = backend.worst_placement();
    result.frames = frames;
    result.report = report;
    result.reason = reason;
    result.steps = (execution.steps_completed, plan.steps.len());
    result.corrections = execution.corrections.iter().map(|c| c.correction).collect();
    result.wall_s = started.elapsed().as_secs_f64();
    Ok(result)
}

/// What says what hangs in the gripper of a live run.
pub enum LiveEvidence<'a> {
    /// The operator's declaration (`--perception operator`).
    Declared(ShapeEvidence, ConfigurationEvidence),
    /// GarNet and KCNet on the robot's cameras ([`ModelPerceiver::recognise_live`]).
    Models(&'a mut ModelPerceiver),
}

/// Shape-camera frames a live run reads at most before the GSM rule must have decided: 6 s of
/// a 10 Hz camera (the thesis's lift videos are 60 frames).
pub const MAX_LIVE_FRAMES: usize = 60;

/// Runs the pipeline on a live robot (`drape run --backend ros`): the evidence says what hangs in
/// the gripper (the operator's declaration, or perception), the library binds the plan, and the
/// executor verifies, fine-tunes on the robot's depth frames and executes it. The robot must
/// already hold the garment at the plan's start: the executor checks both before it sends
/// anything. No coverage is measured (there is no top camera).
pub fn run_live(
    backend: &mut dyn RobotBackend,
    library: &Library,
    robot: &Robot,
    workcell: &Workcell,
    evidence: LiveEvidence<'_>,
    opts: &RunOptions,
    mut trace: TraceWriter,
) -> Result<RunResult, RunError> {
    let started = Instant::now();
    opts.gates.validate().map_err(RunError::Options)?;
    let source = match &evidence {
        LiveEvidence::Declared(shape, configuration) if shape.source == configuration.source => shape.source,
        LiveEvidence::Declared(..) => Source::Operator,
        LiveEvidence::Models(_) => Source::Models,
    };
    let scene = format!("the garment the robot holds ({} backend)", backend.name());
    trace.write(Record::Start {
        drape_version: env!("CARGO_PKG_VERSION").into(),
        backend: backend.name().into(),
        perception: source.name().into(),
        scene: scene.clone(),
    })?;
    let report = RunReport {
        backend: backend.name().into(),
        perception: source.name().into(),
        shape: match &evidence {
            LiveEvidence::Declared(shape, _) => shape.shape.map(|s| s.to_string()),
            LiveEvidence::Models(_) => None,
        },
        configuration: None,
        garment: None,
        plan: None,
        outcome: "refused".into(),
        coverage_before: None,
        coverage_after: None,
        dropped: false,
        duration_s: 0.0,
        trace: trace.path().to_path_buf(),
    };
    let mut result = RunResult::before_binding(report, scene);
    let (shape, configuration) = match evidence {
        LiveEvidence::Declared(shape, configuration) => (shape, configuration),
        LiveEvidence::Models(models) => {
            match models.recognise_live(backend, robot, workcell, &opts.gates, MAX_LIVE_FRAMES) {
                Ok(r) => {
                    trace.write(Record::Note { step: None, message: r.summary() })?;
                    result.report.shape = r.shape.shape.map(|s| s.to_string());
                    result.perceived = Some(r.summary());
                    (r.shape, r.configuration)
                }
                Err(e) => {
                    let message = format!("perception failed, nothing moved: {e}");
                    trace.write(outcome("aborted", Some(message.clone()), None, None, None, None))?;
                    result.report.outcome = "aborted".into();
                    result.reason = Some(message);
                    result.wall_s = started.elapsed().as_secs_f64();
                    return Ok(result);
                }
            }
        }
    };
    trace.write(Record::Shape(shape.clone()))?;
    trace.write(Record::Configuration(configuration.clone()))?;
    let binding = match bind(library, &shape, &configuration, &opts.gates) {
        Ok(b) => b,
        Err(refusal) => {
            trace.write(Record::Refused(refusal.clone()))?;
            trace.write(outcome("refused", Some(refusal.to_string()), None, None, None, None))?;
            result.reason = Some(refusal.to_string());
            result.wall_s = started.elapsed().as_secs_f64();
            return Ok(result);
        }
    };
    trace.write(Record::Bound(binding.clone()))?;
    note_equivalence(&mut trace, &binding)?;
    result.bound_past_gate = binding.equivalent.as_ref().map(|e| format!("bound {}: {e}", binding.strategy));
    result.report.configuration = Some(binding.strategy.configuration.get());
    result.report.plan = Some(binding.strategy.to_string());
    let plan = library.get(binding.strategy).expect("bind only returns strategies of the library");
    if opts.dry_run {
        // Reading the state sends nothing; what the executor would refuse at the start is said
        // now, so the operator can fix it before the real run.
        let readiness = match backend.state() {
            Ok(state) => {
                let mut problems = Vec::new();
                for arm in Arm::BOTH {
                    let e = (0..drape_robot::DOF)
                        .map(|i| (state.joints.get(arm)[i] - plan.start.joints.get(arm)[i]).abs())
                        .fold(0.0, f64::max);
                    if e > opts.executor.start_tolerance {
                        problems.push(format!(
                            "the {arm} arm is {e:.3} rad from the plan's start (limit {:.3}): move it there first",
                            opts.executor.start_tolerance
                        ));
                    }
                }
                let holding = plan.start.holding;
                if backend.verifies_grasps() && !state.grippers.get(holding).gripping {
                    problems.push(format!(
                        "the plan starts with the {holding} gripper holding the garment; it holds nothing"
                    ));
                }
                problems
            }
            Err(e) => vec![format!("cannot read the robot's state: {e}")],
        };
        let ready = if readiness.is_empty() { "the robot is ready for it".to_string() } else { readiness.join("; ") };
        let message = format!(
            "dry run: would execute {} ({} steps, {:.1} s planned); {ready}; nothing was sent",
            binding.strategy,
            plan.steps.len(),
            plan.header.duration
        );
        trace.write(Record::Note { step: None, message: message.clone() })?;
        trace.write(outcome("dry-run", Some(message.clone()), None, Some(binding.strategy), None, None))?;
        result.report.outcome = "dry-run".into();
        result.reason = Some(message);
        result.steps = (0, plan.steps.len());
        result.wall_s = started.elapsed().as_secs_f64();
        return Ok(result);
    }
    let execution = Executor::new(plan, robot, workcell, opts.executor)
        .with_corner_net(library.corner_net())
        .run(backend, &mut trace);
    let (name, reason, step) = match &execution.outcome {
        Outcome::Completed => ("completed", None, None),
        Outcome::Aborted { step, reason } => ("aborted", Some(reason.clone()), *step),
    };
    trace.write(outcome(name, reason.clone(), step, Some(binding.strategy), None, None))?;
    result.report.outcome = name.into();
    result.report.duration_s = execution.robot_time;
    result.reason = reason;
    result.steps = (execution.steps_completed, plan.steps.len());
    result.corrections = execution.corrections.iter().map(|c| c.correction).collect();
    result.wall_s = started.elapsed().as_secs_f64();
    Ok(result)
}

/// A binding that went ahead past a failed gate says so in the trace, in words.
fn note_equivalence(trace: &mut TraceWriter, binding: &crate::binding::Binding) -> Result<(), TraceError> {
    match &binding.equivalent {
        Some(e) => trace.write(Record::Note { step: None, message: format!("bound {}: {e}", binding.strategy) }),
        None => Ok(()),
    }
}

fn outcome(
    name: &str,
    reason: Option<String>,
    step: Option<usize>,
    strategy: Option<StrategyId>,
    before: Option<f64>,
    after: Option<f64>,
) -> Record {
    Record::Outcome { outcome: name.into(), reason, step, strategy, coverage_before: before, coverage_after: after }
}
