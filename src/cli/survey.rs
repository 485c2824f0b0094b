//! `drape sim survey`: every strategy of a library on simulated garments x run seeds, in parallel
//! (the work is `drape_runtime::survey`; this parses, shows progress and prints).

use std::io::Write;
use std::path::PathBuf;

use drape_compiler::Target;
use drape_core::{Configuration, Shape, StrategyId};
use drape_runtime::Library;
use drape_runtime::run::RunOptions;
use drape_runtime::survey::{self, FLAT, Garments, Summary, SurveyOptions, SurveyReport, SurveyRun};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use super::{Exit, Format};

/// Arguments of `drape sim survey`.
#[derive(Debug, clap::Args)]
pub struct SurveyArgs {
    /// The strategy library (default: `strategies/` of this repository).
    #[arg(long)]
    strategies: Option<PathBuf>,
    /// Only these shapes.
    #[arg(long, value_delimiter = ',')]
    shape: Vec<Shape>,
    /// Only these configurations.
    #[arg(long, value_delimiter = ',')]
    configuration: Vec<Configuration>,
    /// The garments of each strategy: `random:N` (N garments drawn at random per strategy, from
    /// `--garment-seeds`) or catalogue instances (`1,2,3,4`).
    #[arg(long, default_value = "random:3")]
    garments: String,
    /// First seed of the random garments (configuration c of a shape gets the seeds
    /// FIRST + (c - 1) * N ..); the library was designed on the catalogue and seeds below 1000.
    #[arg(long, default_value_t = 1000)]
    garment_seeds: u64,
    /// Catalogue instances (the same as `--garments 1,2`).
    #[arg(long, value_delimiter = ',', conflicts_with = "garments")]
    instances: Vec<u8>,
    /// Run seeds per garment.
    #[arg(long, default_value_t = 2)]
    seeds: u32,
    /// First run seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Where the runs' traces go, in a fresh `survey-*` folder (default: `drape-survey/` in the
    /// temporary folder).
    #[arg(long)]
    traces: Option<PathBuf>,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// No progress bar: one line per run on stderr (also when stderr is not a terminal).
    #[arg(long)]
    quiet: bool,
    /// Write each measured fine-tune's segmented cloud, the point its feature picked and where
    /// the simulated garment really was, as JSON beside each run's trace: `<trace>.clouds/step-NNN.json`
    /// (for measuring a feature offline).
    #[arg(long)]
    clouds: bool,
    /// Perception: the simulator's ground truth, or the trained models (GarNet on the
    /// simulated lift, KCNet on the hang; the runtime binds what they recognise).
    #[arg(long, value_enum, default_value_t = SurveyPerception::Oracle)]
    perception: SurveyPerception,
    /// Folder of trained models for `--perception models` (`models/` by default).
    #[arg(long)]
    models: Option<PathBuf>,
}

/// What a survey's runs perceive with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SurveyPerception {
    /// The simulator's ground truth.
    Oracle,
    /// Trained GarNet and KCNet.
    Models,
}

/// A usage or I/O error, reported as every command reports one.
fn usage(format: Format, message: impl std::fmt::Display) -> Exit {
    super::fail(format, Exit::Usage, None, None, message)
}

/// `random:N` or a list of catalogue instances.
fn parse_garments(text: &str, first_seed: u64) -> Result<Garments, String> {
    let text = text.trim();
    if let Some(n) = text.strip_prefix("random:") {
        let count: u32 = n.parse().map_err(|_| format!("--garments {text}: random:N needs a whole number N"))?;
        if count == 0 {
            return Err("--garments random:0 runs nothing; give random:1 or more".into());
        }
        return Ok(Garments::Random { count, first_seed });
    }
    let instances: Result<Vec<u8>, String> = text
        .split(',')
        .map(|s| match s.trim().trim_start_matches('#').parse::<u8>() {
            Ok(n) if (1..=4).contains(&n) => Ok(n),
            _ => Err(format!("--garments: `{s}` is not a catalogue instance 1 to 4 (or give random:N)")),
        })
        .collect();
    instances.map(Garments::Catalogue)
}

/// Runs `drape sim survey`.
pub fn survey(args: SurveyArgs, format: Format) -> Exit {
    let garments = if args.instances.is_empty() {
        args.garments.clone()
    } else {
        args.instances.iter().map(u8::to_string).collect::<Vec<_>>().join(",")
    };
    let garments = match parse_garments(&garments, args.garment_seeds) {
        Ok(g) => g,
        Err(e) => return usage(format, e),
    };
    if args.seeds == 0 {
        return usage(format, "a survey needs at least one seed (--seeds 1 or more)");
    }
    let Some(dir) = args.strategies.clone().or_else(super::run::default_strategies) else {
        return usage(format, "no strategy library: run from the drape repository, or give --strategies DIR");
    };
    let target = match Target::load(&dir.join("workcell.ron")) {
        Ok(t) => t,
        Err(e) => return usage(format, e),
    };
    let (library, load) = Library::compile(std::slice::from_ref(&dir), &target);
    let models_dir = args.models.clone().unwrap_or_else(|| PathBuf::from("models"));
    let library = match super::run::with_corner_net(library, &models_dir, format) {
        Ok(l) => l,
        Err(exit) => return exit,
    };
    let ids: Vec<StrategyId> = library
        .ids()
        .filter(|id| args.shape.is_empty() || args.shape.contains(&id.shape))
        .filter(|id| args.configuration.is_empty() || args.configuration.contains(&id.configuration))
        .collect();
    if ids.is_empty() {
        return usage(
            format,
            format!(
                "no strategy of {} passes its checks and matches the filters ({} compiled)",
                dir.display(),
                load.loaded.len()
            ),
        );
    }
    let models = match args.perception {
        SurveyPerception::Oracle if args.models.is_some() => {
            return usage(format, "--models is for --perception models");
        }
        SurveyPerception::Oracle => None,
        SurveyPerception::Models => {
            let dir = args.models.clone().unwrap_or_else(|| PathBuf::from("models"));
            if !dir.join("garnet").is_dir() || !dir.join("kcnet").is_dir() {
                return usage(
                    format,
                    format!("--perception models: {} has no garnet/ and kcnet/ model folders", dir.display()),
                );
            }
            Some(dir)
        }
    };
    let opts = SurveyOptions {
        strategies: ids,
        garments,
        seeds: args.seeds,
        seed: args.seed,
        traces: args.traces.clone().unwrap_or_else(|| std::env::temp_dir().join("drape-survey")),
        run: RunOptions { clouds: args.clouds, ..RunOptions::default() },
        threads: args.threads,
        models,
    };
    let total = opts.strategies.len() * opts.garments.len() * opts.seeds as usize;
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::with_draw_target(Some(total as u64), ProgressDrawTarget::stderr())
    };
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} runs, eta {eta}  {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let pct = |c: Option<f64>| c.map_or("-".into(), |c| format!("{:.1}%", c * 100.0));
    let progress = |run: &SurveyRun, done: usize, total: usize| {
        let drop = if run.dropped { ", DROPPED" } else { "" };
        let line = format!(
            "[{done}/{total}] {} {} seed {}: {} ({} -> {}{drop}){}",
            run.strategy,
            run.garment,
            run.seed,
            run.outcome,
            pct(run.coverage_before),
            pct(run.coverage_after),
            run.stopped_at.as_ref().map_or(String::new(), |s| format!(": {s}"))
        );
        // A bar that is not drawn (stderr is not a terminal, or --quiet) prints nothing: say it plainly.
        if bar.is_hidden() {
            eprintln!("{line}");
        } else {
            bar.println(line);
        }
        bar.inc(1);
    };
    let report = match survey::survey(&library, &target.robot, &target.workcell, &opts, &progress) {
        Ok(r) => r,
        Err(e) => return usage(format, e),
    };
    bar.finish_and_clear();
    let mut out = std::io::stdout().lock();
    let _ = match format {
        Format::Json => match serde_json::to_string_pretty(&report) {
            Ok(s) => writeln!(out, "{s}"),
            Err(e) => return usage(format, format!("cannot print JSON: {e}")),
        },
        _ => print_table(&mut out, &report),
    };
    Exit::Ok
}

fn print_table(out: &mut impl Write, r: &SurveyReport) -> std::io::Result<()> {
    let pct = |c: Option<f64>| c.map_or("-".into(), |c| format!("{:.1}%", c * 100.0));
    let secs = |c: Option<f64>| c.map_or("-".into(), |c| format!("{c:.1} s"));
    let models = r.runs.first().is_some_and(|run| run.perception == "models");
    let perception = if models { "the trained models' perception" } else { "oracle perception" };
    writeln!(out, "drape sim survey: {}, {} run seeds each; {perception}", r.garments, r.seeds)?;
    writeln!(
        out,
        "{:<12} {:>5} {:>9} {:>6} {:>7}  {:>12} {:>14} {:>11}",
        "", "runs", "completed", "flat", "dropped", "median after", "mean start", "robot time"
    )?;
    let row = |out: &mut dyn Write, s: &Summary| {
        writeln!(
            out,
            "{:<12} {:>5} {:>9} {:>6} {:>7}  {:>12} {:>14} {:>11}",
            s.name,
            s.runs,
            s.completed,
            s.flat,
            s.dropped,
            pct(s.median_coverage_after),
            pct(s.mean_coverage_before),
            secs(s.median_robot_s)
        )
    };
    for s in &r.strategies {
        row(out, s)?;
    }
    writeln!(out, "per shape")?;
    for s in &r.shapes {
        row(out, s)?;
    }
    row(out, &r.total)?;
    if models {
        for sh in &r.shapes {
            writeln!(
                out,
                "{:<12} recognised {} of {} (bound their own pair), ran another pair's plan that moves the same {}, \
                 one that moves differently {}, refused {}",
                sh.name, sh.recognised, sh.runs, sh.equivalent_plan, sh.wrong_plan, sh.refused
            )?;
        }
        let t = &r.total;
        writeln!(
            out,
            "{:<12} recognised {} of {}, ran another pair's plan that moves the same {}, one that moves differently {}, \
             refused {}",
            t.name, t.recognised, t.runs, t.equivalent_plan, t.wrong_plan, t.refused
        )?;
    }
    writeln!(
        out,
        "flat: completed, not dropped, coverage after >= {:.0}%; median after over all runs (refused = 0); robot time: median of the completed runs",
        FLAT * 100.0
    )?;
    for (kind, n) in &r.stopped_at {
        writeln!(out, "stopped {n:>4} x  {kind}")?;
    }
    writeln!(
        out,
        "wall time {:.1} s for {} runs on {} threads ({:.1} s per run on one thread, {:.2} s per run overall); traces in {}",
        r.wall_s,
        r.runs.len(),
        r.threads,
        r.mean_run_wall_s,
        r.wall_s / r.runs.len().max(1) as f64,
        r.traces.display()
    )?;
    Ok(())
}
