//! `drape check PATH...`: the front-end and kinematic checks, with human, JSON or GitHub output.

use std::io::Write;
use std::path::PathBuf;

use drape_compiler::{Options, check};
use drape_grammar::diagnostics::{HumanRenderer, github_annotation, json_report};

use super::{Exit, Format};

/// Arguments of `drape check`.
#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// Strategy files or folders (every `*.drape` below a folder is checked).
    #[arg(required = true)]
    pub paths: Vec<PathBuf>,
    /// Also require a strategy for every one of the 50 (shape, configuration) pairs.
    #[arg(long)]
    pub require_complete: bool,
    /// The workcell (table geometry) to check against [default: the library's `workcell.ron`,
    /// else the built-in thesis lab].
    #[arg(long, value_name = "FILE")]
    pub workcell: Option<PathBuf>,
    /// Also list the strategies that passed, with the first line of their docs (human format).
    #[arg(long)]
    pub list: bool,
    /// Skip the kinematic checks (reachability, collisions, envelopes, timing): front end only.
    #[arg(long)]
    pub no_kinematics: bool,
}

/// Runs `drape check`.
pub fn run(args: CheckArgs, format: Format) -> Exit {
    let mut options = Options { require_complete: args.require_complete, ..Options::default() };
    // The workcell (and the robot it names) first, with or without the kinematic checks: a broken
    // one is the same usage error either way, before anything is checked against it.
    let target = match super::compile::target_for(args.workcell.as_deref(), &args.paths, format) {
        Ok(t) => t,
        Err(e) => return e,
    };
    options.workcell = Some(target.workcell.clone());
    let report = if args.no_kinematics {
        check(&args.paths, &options)
    } else {
        let mut c = drape_compiler::compile(&args.paths, &options, &target);
        // A strategy passes when it also passes the kinematic checks (it has a plan).
        let planned: Vec<_> = c.plans.iter().map(|p| p.header.strategy).collect();
        c.report.strategies.retain(|s| planned.contains(&s.id));
        c.report
    };
    let mut stdout = std::io::stdout().lock();
    // A closed stdout (`drape check | head`) is not an error worth a panic.
    let _ = match format {
        Format::Human => {
            let renderer = HumanRenderer::for_stderr();
            let mut stderr = std::io::stderr().lock();
            for d in &report.diagnostics {
                let _ = write!(stderr, "{}", renderer.render(d, &report.sources));
            }
            if args.list {
                for s in &report.strategies {
                    let _ = writeln!(stdout, "{:<10} {}  {}", s.id.to_string(), s.path.display(), s.summary());
                }
            }
            let (errors, warnings) = (report.errors(), report.warnings());
            writeln!(
                stderr,
                "checked {} file{}, {} strateg{} passed: {} error{}, {} warning{}",
                report.files(),
                plural(report.files()),
                report.strategies.len(),
                if report.strategies.len() == 1 { "y" } else { "ies" },
                errors,
                plural(errors),
                warnings,
                plural(warnings)
            )
        }
        Format::Json => {
            let json = json_report(&report.diagnostics, &report.sources, report.files());
            match serde_json::to_string_pretty(&json) {
                Ok(text) => writeln!(stdout, "{text}"),
                Err(e) => writeln!(std::io::stderr(), "error: {e}"),
            }
        }
        Format::Github => {
            for d in &report.diagnostics {
                let _ = writeln!(stdout, "{}", github_annotation(d, &report.sources));
            }
            Ok(())
        }
    };
    for p in &report.io_problems {
        eprintln!("error: {}", p.message);
    }
    if !report.io_problems.is_empty() {
        Exit::Usage
    } else if report.has_errors() {
        Exit::Diagnostics
    } else {
        Exit::Ok
    }
}

fn plural(n: usize) -> &'static str {
    if n == 1 { "" } else { "s" }
}
