//! `drape run`: the full pipeline on a backend (the simulator by default).

use std::path::{Path, PathBuf};

use super::scene::SimGarmentArgs;
use clap::{Args, ValueEnum};
use drape_compiler::Target;
use drape_core::{Configuration, Shape};
use drape_runtime::perception::Source;
use drape_runtime::run::{Oracle, Perceiver, RunOptions, RunResult, run_sim};
use drape_runtime::sim::SimScene;
use drape_runtime::{Gates, Library, LoadReport, TraceWriter};

use super::{Exit, Format};

/// Which robot runs the plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Backend {
    /// The simulated Baxter and garment (the default: works from a fresh clone).
    Sim,
    /// The real Baxter over ROS 1 (build with `--features ros`).
    Ros,
    /// The thesis's 16-parameter CSV of commands for its MoveIt scripts.
    Csv,
}

/// Where shape and configuration come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Perception {
    /// The simulator's ground truth (labelled as such in every output; `sim` only).
    Oracle,
    /// Trained GarNet and KCNet models from `--models DIR` (run in pure Rust; training needs
    /// `--features torch`); on `ros`, on the robot's camera topics.
    Models,
    /// What the operator says hangs in the gripper: `--shape` and `--configuration` (`ros` only;
    /// labelled as a declaration in every output).
    Operator,
}

/// How fine-tune slots are taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FineTune {
    /// From the point cloud, inside the verified envelope.
    Measure,
    /// At the designed points (zero correction), traced as notes.
    Designed,
}

/// Perceive, bind, fine-tune, execute, report.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The robot.
    #[arg(long, value_enum, default_value_t = Backend::Sim)]
    backend: Backend,
    /// Perception: the simulator's ground truth, trained models (`--models DIR`; on `ros` they
    /// read the camera topics), or the operator's declaration (`ros`).
    #[arg(long, value_enum)]
    perception: Option<Perception>,
    /// Folder of trained models (`garnet/` and `kcnet/`, as `drape perception train` writes);
    /// `models/` (the repository's shipped models) by default.
    #[arg(long)]
    models: Option<PathBuf>,
    /// Simulated garment shape.
    #[arg(long, default_value_t = Shape::Towel)]
    shape: Shape,
    #[command(flatten)]
    scene: SimGarmentArgs,
    /// Simulated known configuration 1..=10 (where the garment is grasped).
    #[arg(long, default_value = "3")]
    configuration: Configuration,
    /// Compiled plans (a `*.plan.ron` file, or a folder of them) to use instead of compiling the
    /// strategy library.
    #[arg(long)]
    plans: Option<PathBuf>,
    /// The strategy library to compile on start (default: `strategies/` of this repository).
    #[arg(long)]
    strategies: Option<PathBuf>,
    /// Workcell file (default: the strategy library's `workcell.ron`).
    #[arg(long)]
    workcell: Option<PathBuf>,
    /// Where the run trace goes: a file, or a folder for a fresh `run-*.jsonl`
    /// (default: `drape-runs/` in the system's temporary folder).
    #[arg(long)]
    trace: Option<PathBuf>,
    /// Smallest GarNet vote share acted on.
    #[arg(long, default_value_t = Gates::default().min_vote_share)]
    min_vote_share: f64,
    /// Smallest KCNet configuration probability acted on.
    #[arg(long, default_value_t = Gates::default().min_configuration_probability)]
    min_configuration_probability: f64,
    /// Let KCNet's answer range over all 50 classes instead of the predicted shape's ten.
    #[arg(long)]
    no_shape_restriction: bool,
    /// Refuse whenever a gate fails, even when every pair it leaves open has a plan that moves the
    /// robot exactly as the best one (by default such a run goes ahead, and says so).
    #[arg(long)]
    no_equivalent_plans: bool,
    /// Fine-tune slots: measure the garment (default), or grasp at the designed points (the
    /// slot's verified centre; for diagnosing strategies).
    #[arg(long, value_enum, default_value_t = FineTune::Measure)]
    fine_tune: FineTune,
    /// `--backend ros`: bind the plan, read the robot's state, print the plan and whether the robot
    /// is ready for it (at the plan's start, holding the garment), and send nothing.
    #[arg(long)]
    dry_run: bool,
    /// `--backend ros`: the ROS backend's settings (RON, every field optional: topics, rates,
    /// timeouts); Baxter's topic names by default.
    #[arg(long, value_name = "FILE")]
    ros_config: Option<PathBuf>,
    /// `--backend csv`: where the CSV goes (default: beside the trace, `.csv`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Write top-view pictures of the run into this folder (simulator): the crumpled garment, the
    /// lifted one, the plan's start, every step, the end; numbered PNGs, `contact-sheet.png` and
    /// `run.gif`.
    #[arg(long)]
    frames: Option<PathBuf>,
    /// Simulator: write each measured fine-tune's segmented cloud, the point its feature picked
    /// and where the simulated garment really was, as JSON beside the trace:
    /// `<trace>.clouds/step-NNN.json` (for measuring a feature offline).
    #[arg(long)]
    clouds: bool,
}

/// `--backend csv`: the plan for `--shape`/`--configuration` executed into the thesis CSV (no
/// perception, no camera, grasps not verified; all said in the trace).
/// `drape run --backend csv`: the chosen pair's plan through the same run loop as the robot
/// ([`drape_runtime::run::run_live`]), its commands written as the thesis's CSV.
#[allow(clippy::too_many_arguments)]
fn run_csv(
    args: &RunArgs,
    lib: &Library,
    load: &LoadReport,
    origin: &str,
    target: &Target,
    trace: TraceWriter,
    path: &Path,
    format: Format,
) -> Exit {
    use drape_runtime::csv::CsvBackend;
    use drape_runtime::perception::{ConfigurationEvidence, ShapeEvidence};
    use drape_runtime::run::LiveEvidence;
    let id = drape_core::StrategyId { shape: args.shape, configuration: args.configuration };
    let Some(plan) = lib.get(id) else {
        if let Some(reason) = lib.refusal(id) {
            return super::fail(
                format,
                Exit::Abort,
                None,
                None,
                format!("the plan for {id} was refused, nothing moved: {reason}"),
            );
        }
        return usage(
            format,
            format!("no compiled plan for {id}; write strategies/{}/{}.drape", id.shape, id.configuration),
        );
    };
    let out = args.out.clone().unwrap_or_else(|| path.with_extension("csv"));
    let mut backend = CsvBackend::new(plan);
    // No camera: every fine-tune slot takes its designed point (traced as such).
    let mut opts = RunOptions::default();
    opts.executor.fine_tune_mode = drape_runtime::FineTuneMode::Designed;
    let evidence = LiveEvidence::Declared(ShapeEvidence::declared(id.shape), ConfigurationEvidence::declared(id));
    let result = match drape_runtime::run::run_live(
        &mut backend,
        lib,
        &target.robot,
        &target.workcell,
        evidence,
        &opts,
        trace,
    ) {
        Ok(r) => r,
        Err(e) => return usage(format, e),
    };
    if let Err(e) = backend.finish(&out) {
        return usage(format, format!("cannot write {}: {e}", out.display()));
    }
    let exit = print_result(&result, lib, load, origin, path, format);
    if format != Format::Json {
        println!("  csv            {} (the commands only: no camera, grasps not verified)", out.display());
    }
    exit
}

fn usage(format: Format, message: impl std::fmt::Display) -> Exit {
    super::fail(format, Exit::Usage, None, None, message)
}

/// `drape sim run PLAN`: executes one compiled plan on a simulated garment of the plan's shape,
/// hanging in the plan's configuration, with the simulator's ground truth as perception.
pub(crate) fn sim_run(
    plan: PathBuf,
    scene: SimGarmentArgs,
    workcell: Option<PathBuf>,
    trace: Option<PathBuf>,
    (frames, clouds): (Option<PathBuf>, bool),
    format: Format,
) -> Exit {
    let id = match drape_compiler::plan::Plan::load(&plan) {
        Ok(p) => p.header.strategy,
        Err(e) => return super::fail(format, Exit::Usage, super::plan_error_code(&e), Some(&plan), e),
    };
    let gates = Gates::default();
    let args = RunArgs {
        backend: Backend::Sim,
        perception: Some(Perception::Oracle),
        models: None,
        shape: id.shape,
        scene,
        configuration: id.configuration,
        plans: Some(plan),
        strategies: None,
        workcell,
        trace,
        min_vote_share: gates.min_vote_share,
        min_configuration_probability: gates.min_configuration_probability,
        no_shape_restriction: false,
        no_equivalent_plans: !gates.equivalent_plans,
        fine_tune: FineTune::Measure,
        ros_config: None,
        dry_run: false,
        out: None,
        frames,
        clouds,
    };
    run(args, format)
}

/// The strategy folder of the repository the current directory is in.
pub(super) fn default_strategies() -> Option<PathBuf> {
    let cwd = std::env::current_dir().ok()?;
    cwd.ancestors().map(|d| d.join("strategies")).find(|d| d.join("workcell.ron").is_file())
}

fn library(args: &RunArgs, target: &Target, format: Format) -> Result<(Library, LoadReport, String), Exit> {
    let (lib, report, origin) = load_library(args.plans.as_deref(), args.strategies.as_deref(), target, format)?;
    let models = args.models.clone().unwrap_or_else(|| PathBuf::from(DEFAULT_MODELS));
    Ok((with_corner_net(lib, &models, format)?, report, origin))
}

/// The library with the corner network (`MODELS/corner`) when one of its plans picks
/// `learned_corner`: a usage error naming them when the network is missing or refused.
pub(super) fn with_corner_net(lib: Library, models: &Path, format: Format) -> Result<Library, Exit> {
    let needs = lib.needs_corner_net();
    let Some(first) = needs.first() else { return Ok(lib) };
    let dir = models.join("corner");
    match drape_perception::corner::OnnxCornerNet::load(&dir) {
        Ok(net) => Ok(lib.with_corner_net(std::sync::Arc::new(net))),
        Err(e) => Err(super::fail(
            format,
            Exit::Usage,
            None,
            Some(e.path()),
            format!(
                "{} plan(s) pick `learned_corner` ({first}{}), which needs the corner network {}: {e} (the repository ships `{DEFAULT_MODELS}/corner`; `drape perception train-corner --out` writes one)",
                needs.len(),
                if needs.len() > 1 { ", ..." } else { "" },
                dir.display()
            ),
        )),
    }
}

/// The plans to run: `plans` (one `*.plan.ron` file or a folder of them), else the strategy library
/// `strategies` (default: the repository's) compiled in-process; with where they came from.
pub(super) fn load_library(
    plans: Option<&Path>,
    strategies: Option<&Path>,
    target: &Target,
    format: Format,
) -> Result<(Library, LoadReport, String), Exit> {
    if let Some(dir) = plans {
        if !dir.is_dir() {
            // One plan file: unreadable or corrupt is a usage error; one that fails verification
            // (or is stale) is refused before anything is simulated or moved.
            drape_compiler::plan::Plan::load(dir)
                .map_err(|e| super::fail(format, Exit::Usage, super::plan_error_code(&e), Some(dir), e))?;
            let (lib, report) = Library::load_files(vec![dir.to_path_buf()], target);
            if let Some(r) = report.rejected.first() {
                return Err(super::fail(format, Exit::Diagnostics, r.code.as_deref(), Some(dir), &r.reason));
            }
            return Ok((lib, report, format!("plan {}", dir.display())));
        }
        let (lib, report) = Library::load_dir(dir, target).map_err(|e| usage(format, e))?;
        return Ok((lib, report, format!("plans from {}", dir.display())));
    }
    let dir = strategies.map(Path::to_path_buf).or_else(default_strategies).ok_or_else(|| {
        usage(format, "no strategy library: run from the drape repository, or give --strategies DIR or --plans DIR")
    })?;
    let (lib, report) = Library::compile(std::slice::from_ref(&dir), target);
    Ok((lib, report, format!("compiled {} in-process", dir.display())))
}

/// The robot and workcell: `workcell` if given, else the strategy library's `workcell.ron`, else
/// the repository's; or a usage error already printed, naming the file.
pub(super) fn load_target(workcell: Option<&Path>, strategies: Option<&Path>, format: Format) -> Result<Target, Exit> {
    let file = workcell.map(Path::to_path_buf).or_else(|| strategies.map(|s| s.join("workcell.ron")));
    let target = match &file {
        Some(w) => Target::load(w),
        None => Target::default_for_repo(),
    };
    target.map_err(|e| super::fail(format, Exit::Usage, None, e.path().or(file.as_deref()), &e))
}

fn trace_path(args: &RunArgs) -> PathBuf {
    match &args.trace {
        Some(p) if p.extension().is_some_and(|e| e == "jsonl") || p.is_file() => p.clone(),
        Some(dir) => TraceWriter::fresh_path(dir),
        None => TraceWriter::fresh_path(&std::env::temp_dir().join("drape-runs")),
    }
}

/// The shipped GarNet and KCNet, relative to the working directory (like `strategies/`).
const DEFAULT_MODELS: &str = "models";

/// Runs `drape run`.
pub fn run(args: RunArgs, format: Format) -> Exit {
    let perception = match (args.perception, &args.models) {
        (Some(Perception::Oracle), Some(_)) => return usage(format, "--models is for --perception models, not oracle"),
        (Some(p), _) => p,
        (None, Some(_)) => Perception::Models,
        (None, None) => Perception::Oracle,
    };
    match (args.backend, perception) {
        (Backend::Ros, Perception::Oracle) => {
            return usage(
                format,
                "the oracle is the simulator's ground truth; on the robot say what hangs in the gripper: \
                 `--perception operator --shape S --configuration C`",
            );
        }
        (Backend::Csv, Perception::Models) => {
            return usage(
                format,
                "the csv backend has no camera to perceive with: it writes the plan of `--shape S --configuration C`",
            );
        }
        (Backend::Sim | Backend::Csv, Perception::Operator) => {
            return usage(format, "--perception operator is for `--backend ros`; the simulator knows what it hangs");
        }
        (Backend::Sim | Backend::Csv, _) if args.dry_run => {
            return usage(format, "--dry-run is for `--backend ros`: on the simulator nothing real moves anyway");
        }
        (Backend::Ros | Backend::Csv, _) if args.clouds => {
            return usage(
                format,
                "--clouds is for `--backend sim`: only the simulator knows where the garment really is",
            );
        }
        _ => {}
    }
    let models = args.models.clone().unwrap_or_else(|| PathBuf::from(DEFAULT_MODELS));
    if perception == Perception::Models && !models.is_dir() {
        return usage(
            format,
            format!(
                "--perception models: no model folder {} (give --models DIR with DIR/garnet and DIR/kcnet, as \
                 `drape perception train --out` writes; the repository ships `{DEFAULT_MODELS}/`)",
                models.display()
            ),
        );
    }
    let gates = Gates {
        min_vote_share: args.min_vote_share,
        min_configuration_probability: args.min_configuration_probability,
        restrict_to_shape: !args.no_shape_restriction,
        equivalent_plans: !args.no_equivalent_plans,
    };
    if let Err(e) = gates.validate() {
        return usage(format, e);
    }
    let target = match load_target(args.workcell.as_deref(), args.strategies.as_deref(), format) {
        Ok(t) => t,
        Err(exit) => return exit,
    };
    let (lib, load, origin) = match library(&args, &target, format) {
        Ok(x) => x,
        Err(exit) => return exit,
    };
    if args.backend == Backend::Csv
        && let Some(out) = &args.out
    {
        // Checked before anything runs, not after the whole run.
        let dir = out.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        if !dir.is_dir() {
            return usage(format, format!("--out {}: the folder {} does not exist", out.display(), dir.display()));
        }
        if out.is_dir() {
            return usage(format, format!("--out {} is a folder; give a file name", out.display()));
        }
    }
    let path = trace_path(&args);
    let trace = match TraceWriter::create(&path) {
        Ok(t) => t,
        Err(e) => return usage(format, e),
    };
    if args.backend == Backend::Csv {
        for r in &load.rejected {
            eprintln!("warning: refused {}: {}", r.path.display(), super::clip(&r.reason, 2000));
        }
        return run_csv(&args, &lib, &load, &origin, &target, trace, &path, format);
    }
    if args.backend == Backend::Ros {
        let models = (perception == Perception::Models).then_some(models.as_path());
        return run_ros(&args, &lib, &load, &origin, &target, gates, models, trace, &path, format);
    }
    // The simulated lift uses the arm the library's strategy for the true pair starts with (the
    // right arm when there is none): on a real robot the lift arm is fixed, and a plan that starts
    // with the other arm holding is refused by the executor before anything moves.
    let truth = drape_core::StrategyId { shape: args.shape, configuration: args.configuration };
    let lift_arm = lib.get(truth).map_or(drape_core::Arm::Right, |p| p.start.holding);
    let garment = args.scene.garment();
    if let Err(e) = garment.spec(args.shape) {
        return usage(format, e);
    }
    let scene =
        SimScene { shape: args.shape, garment, configuration: args.configuration, seed: args.scene.seed, lift_arm };
    let mut opts = RunOptions { gates, frames: args.frames.is_some(), clouds: args.clouds, ..RunOptions::default() };
    if args.fine_tune == FineTune::Designed {
        opts.executor.fine_tune_mode = drape_runtime::FineTuneMode::Designed;
    }
    let mut perceiver: Box<dyn Perceiver> = match perception {
        Perception::Models => match drape_runtime::models::ModelPerceiver::load(&models, args.scene.seed) {
            Ok(m) => Box::new(m),
            Err(e) => return usage(format, e),
        },
        _ => Box::new(Oracle),
    };
    let result = match run_sim(&scene, &lib, &target.robot, &target.workcell, perceiver.as_mut(), &opts, trace) {
        Ok(r) => r,
        Err(e) => return usage(format, e),
    };
    let written = match &args.frames {
        Some(dir) => match drape_sim::frames::write_frames(dir, &result.frames) {
            Ok(w) => Some(w),
            Err(e) => return usage(format, format!("cannot write the frames: {e}")),
        },
        None => None,
    };
    let exit = print_result(&result, &lib, &load, &origin, &path, format);
    if let (Some(w), Some(dir)) = (&written, &args.frames) {
        let sheet = w.sheet.as_ref().map_or(String::new(), |p| format!(", {}", p.display()));
        eprintln!("frames: {} pictures in {}{sheet}", w.frames.len(), dir.display());
    }
    let clouds = path.with_extension("clouds");
    if args.clouds && clouds.is_dir() {
        eprintln!("clouds: {}", clouds.display());
    }
    exit
}

/// Prints a run's result (JSON: the report) and returns its exit status.
fn print_result(
    result: &RunResult,
    lib: &Library,
    load: &LoadReport,
    origin: &str,
    path: &Path,
    format: Format,
) -> Exit {
    if let Some(b) = &result.bound_past_gate {
        eprintln!("note: {b}");
    }
    match format {
        Format::Json => match serde_json::to_string(&result.report) {
            Ok(s) => {
                println!("{s}");
                if let Some(r) = &result.reason {
                    eprintln!("{}: {r}", result.report.outcome);
                }
                if let Some(d) = &result.dropped {
                    eprintln!("{}", dropped_line(d));
                }
            }
            Err(e) => return usage(format, format!("cannot print JSON: {e}")),
        },
        _ => print_human(result, lib, load, origin, path),
    }
    if matches!(result.report.outcome.as_str(), "completed" | "dry-run") { Exit::Ok } else { Exit::Abort }
}

/// `drape run --backend ros`: on the robot at `ROS_MASTER_URI`, the declared garment's plan, or
/// (with `models`) the plan of what GarNet and KCNet recognise on the camera topics.
#[cfg(feature = "ros")]
#[allow(clippy::too_many_arguments)]
fn run_ros(
    args: &RunArgs,
    lib: &Library,
    load: &LoadReport,
    origin: &str,
    target: &Target,
    gates: Gates,
    models: Option<&Path>,
    trace: TraceWriter,
    path: &Path,
    format: Format,
) -> Exit {
    use drape_runtime::perception::{ConfigurationEvidence, ShapeEvidence};
    use drape_runtime::ros::{RosBackend, RosConfig};
    use drape_runtime::run::LiveEvidence;
    let config = match &args.ros_config {
        Some(p) => match RosConfig::load(p) {
            Ok(c) => c,
            Err(e) => return usage(format, e),
        },
        None => RosConfig::default(),
    };
    // A bad model folder is the operator's to fix before anything connects.
    let mut perceiver =
        match models.map(|m| drape_runtime::models::ModelPerceiver::load(m, args.scene.seed)).transpose() {
            Ok(p) => p,
            Err(e) => return usage(format, e),
        };
    // Nothing has moved yet: a robot that is not there is an aborted run, not a usage error.
    let mut robot = match RosBackend::connect(config) {
        Ok(r) => r,
        Err(e) => return super::fail(format, Exit::Abort, None, None, format!("{e}; nothing moved")),
    };
    let id = drape_core::StrategyId { shape: args.shape, configuration: args.configuration };
    let mut opts = RunOptions { gates, dry_run: args.dry_run, ..RunOptions::default() };
    if args.fine_tune == FineTune::Designed {
        opts.executor.fine_tune_mode = drape_runtime::FineTuneMode::Designed;
    }
    let evidence = match perceiver.as_mut() {
        Some(p) => LiveEvidence::Models(p),
        None => LiveEvidence::Declared(ShapeEvidence::declared(args.shape), ConfigurationEvidence::declared(id)),
    };
    let result =
        match drape_runtime::run::run_live(&mut robot, lib, &target.robot, &target.workcell, evidence, &opts, trace) {
            Ok(r) => r,
            Err(e) => return usage(format, e),
        };
    if let Some(p) = &result.perceived {
        eprintln!("{p}");
    }
    print_result(&result, lib, load, origin, path, format)
}

/// `drape run --backend ros` in a build without ROS.
#[cfg(not(feature = "ros"))]
#[allow(clippy::too_many_arguments)]
fn run_ros(
    _: &RunArgs,
    _: &Library,
    _: &LoadReport,
    _: &str,
    _: &Target,
    _: Gates,
    _: Option<&Path>,
    _: TraceWriter,
    _: &Path,
    format: Format,
) -> Exit {
    usage(
        format,
        "`drape run --backend ros` needs a drape built with `--features ros` (scripts/setup.d/ros.sh installs ROS)",
    )
}

fn dropped_line(d: &drape_sim::physics::Placement) -> String {
    format!(
        "DROPPED: at t = {:.1} s no gripper held the garment and {:.0}% of it was off the table ({:.0}% on the floor)",
        d.time,
        100.0 * d.below_table,
        100.0 * d.on_floor
    )
}

fn print_human(r: &RunResult, lib: &Library, load: &LoadReport, origin: &str, path: &Path) {
    let rep = &r.report;
    let or = |o: &Option<String>| o.clone().unwrap_or_else(|| "-".into());
    println!("drape run on the {} backend", rep.backend);
    let source = match rep.perception.as_str() {
        "oracle" => Source::Oracle,
        "operator" => Source::Operator,
        _ => Source::Models,
    };
    let tag = format!("[{}]", source.name());
    println!("  perception     {}", source.label());
    println!("  scene          {}", r.scene);
    println!("  plans          {} plans ({origin}); {} of 50 pairs have none", load.loaded.len(), load.missing.len());
    for rej in &load.rejected {
        println!("                 refused {}: {}", rej.path.display(), rej.reason);
    }
    println!("  shape          {} {tag}", or(&rep.shape));
    println!("  configuration  {} {tag}", rep.configuration.map_or("-".into(), |c| c.to_string()));
    let plan = rep.plan.as_ref().and_then(|p| p.parse().ok()).and_then(|id| lib.get(id));
    match plan {
        Some(p) => println!(
            "  plan           {}: {} steps, {} fine-tune slots, {:.1} s planned",
            p.header.strategy,
            p.steps.len(),
            p.fine_tune_slots.len(),
            p.header.duration
        ),
        None => println!("  plan           -"),
    }
    if rep.outcome == "dry-run"
        && let Some(p) = plan
    {
        for step in &p.steps {
            println!("    {:>2}  {:5.1} s  line {:<4} {}", step.index, step.duration, step.span.line, step.label);
        }
    }
    for c in &r.corrections {
        println!("  fine-tune      correction ({:+.3}, {:+.3}, {:+.3}) m", c[0], c[1], c[2]);
    }
    let mut outcome = format!("{} ({} of {} steps)", rep.outcome, r.steps.0, r.steps.1);
    if let Some(reason) = &r.reason {
        outcome.push_str(&format!(": {reason}"));
    }
    println!("  outcome        {outcome}");
    if let Some(d) = &r.dropped {
        println!("  garment        {}", dropped_line(d));
    }
    let pct = |c: Option<f64>| c.map_or("-".into(), |c| format!("{:.1}%", 100.0 * c));
    let held = if r.dropped.is_some() {
        " (of what is left on the table: the garment was dropped)"
    } else if rep.outcome == "completed" {
        ""
    } else {
        " (the run stopped: the garment is still held)"
    };
    if rep.backend == "sim" {
        println!("  coverage       {} before, {} after{held}", pct(rep.coverage_before), pct(rep.coverage_after));
        println!("  duration       {:.1} s robot time ({:.1} s wall, simulation included)", rep.duration_s, r.wall_s);
    } else {
        println!("  duration       {:.1} s robot time ({:.1} s wall)", rep.duration_s, r.wall_s);
    }
    println!("  trace          {}", path.display());
    if source == Source::Oracle {
        println!(
            "note: shape and configuration are the simulator's ground truth (--perception oracle), not a perception \
             result; with the trained networks: `drape run --perception models` (the shipped models/, or \
             --models DIR from `drape perception train --out`)"
        );
    }
}
