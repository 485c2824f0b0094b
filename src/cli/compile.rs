//! `drape compile PATH... -o DIR`: check and lower strategies to plan files (one per strategy).

use std::io::Write;
use std::path::{Path, PathBuf};

use drape_compiler::plan::Plan;
use drape_compiler::{Compiled, Options, Target, compile};
use drape_grammar::diagnostics::{HumanRenderer, json_report};

use super::{Exit, Format};

/// The thesis's real manipulation time per garment (Table 7.3, shape recognition excluded).
pub const THESIS_MANIPULATION_S: f64 = 192.6;

/// Arguments of `drape compile`.
#[derive(Debug, clap::Args)]
pub struct CompileArgs {
    /// Strategy files or folders (every `*.drape` below a folder).
    #[arg(required = true)]
    pub paths: Vec<PathBuf>,
    /// Folder the plans are written to (`<shape>-<n>.plan.ron`; created if missing).
    #[arg(short, long, value_name = "DIR")]
    pub output: PathBuf,
    /// The workcell to compile against [default: the library's `workcell.ron`, else
    /// `strategies/workcell.ron` of this repository, else the built-in thesis lab].
    #[arg(long, value_name = "FILE")]
    pub workcell: Option<PathBuf>,
}

/// The target for `paths` (or the given workcell), or a usage error already printed.
pub(super) fn target_for(workcell: Option<&Path>, paths: &[PathBuf]) -> Result<Target, Exit> {
    let t = match workcell {
        Some(w) => Target::load(w),
        None => Target::for_paths(paths),
    };
    t.map_err(|e| {
        eprintln!("error: {e}");
        Exit::Usage
    })
}

/// Prints the diagnostics of a compilation (human: stderr; json: one object on stdout).
pub(super) fn print_diagnostics(c: &Compiled, format: Format) {
    match format {
        Format::Json => {
            let json = json_report(&c.report.diagnostics, &c.report.sources, c.report.files());
            if let Ok(text) = serde_json::to_string_pretty(&json) {
                let _ = writeln!(std::io::stdout(), "{text}");
            }
        }
        _ => {
            let renderer = HumanRenderer::for_stderr();
            let mut stderr = std::io::stderr().lock();
            for d in &c.report.diagnostics {
                let _ = write!(stderr, "{}", renderer.render(d, &c.report.sources));
            }
        }
    }
    for p in &c.report.io_problems {
        eprintln!("error: {}", p.message);
    }
}

/// Runs `drape compile`.
pub fn run(args: CompileArgs, format: Format) -> Exit {
    let target = match target_for(args.workcell.as_deref(), &args.paths) {
        Ok(t) => t,
        Err(e) => return e,
    };
    let c = compile(&args.paths, &Options::default(), &target);
    print_diagnostics(&c, format);
    if !c.report.io_problems.is_empty() {
        return Exit::Usage;
    }
    if let Err(e) = std::fs::create_dir_all(&args.output) {
        eprintln!("error: cannot create {}: {e}", args.output.display());
        return Exit::Usage;
    }
    for plan in &c.plans {
        let path = args.output.join(Plan::file_name(plan.header.strategy));
        if let Err(e) = plan.save(&path) {
            eprintln!("error: {e}");
            return Exit::Usage;
        }
        if format == Format::Human {
            println!(
                "wrote {}: {} steps, {} fine-tune slot{}, {:.1} s ({:.0}% of the thesis's {THESIS_MANIPULATION_S} s)",
                path.display(),
                plan.steps.len(),
                plan.fine_tune_slots.len(),
                if plan.fine_tune_slots.len() == 1 { "" } else { "s" },
                plan.header.duration,
                100.0 * plan.header.duration / THESIS_MANIPULATION_S
            );
        }
    }
    let (errors, warnings) = (c.report.errors(), c.report.warnings());
    if format == Format::Human {
        eprintln!(
            "compiled {} strateg{}: {} plan{} written, {errors} error{}, {warnings} warning{}",
            c.report.strategies.len(),
            if c.report.strategies.len() == 1 { "y" } else { "ies" },
            c.plans.len(),
            if c.plans.len() == 1 { "" } else { "s" },
            if errors == 1 { "" } else { "s" },
            if warnings == 1 { "" } else { "s" },
        );
    }
    if c.report.has_errors() { Exit::Diagnostics } else { Exit::Ok }
}
