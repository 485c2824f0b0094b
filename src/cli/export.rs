//! `drape export csv PLAN -o FILE`: a compiled plan in the thesis authors' 16-parameter CSV.

use std::path::PathBuf;

use drape_compiler::export_csv;
use drape_compiler::plan::Plan;

use super::{Exit, Format};

/// Arguments of `drape export`.
#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// What to write.
    #[command(subcommand)]
    pub what: ExportWhat,
}

/// The formats `drape export` writes.
#[derive(Debug, clap::Subcommand)]
pub enum ExportWhat {
    /// The 16-parameter CSV of the thesis's MoveIt scripts.
    Csv {
        /// A plan file (`drape compile`).
        plan: PathBuf,
        /// The CSV file to write.
        #[arg(short, long, value_name = "FILE")]
        output: PathBuf,
    },
}

/// Runs `drape export`. A plan that fails the runtime's verification is still exported (to
/// compare with the authors' files), with a warning and exit status 1.
pub fn run(args: ExportArgs, format: Format) -> Exit {
    let ExportWhat::Csv { plan: plan_path, output } = args.what;
    let plan = match Plan::load(&plan_path) {
        Ok(p) => p,
        Err(e) => return super::fail(format, Exit::Usage, super::plan_error_code(&e), Some(&plan_path), e),
    };
    let target = match super::compile::target_for(None, std::slice::from_ref(&plan.header.source), format) {
        Ok(t) => t,
        Err(e) => return e,
    };
    let unverified = drape_compiler::verify::check(&plan, &target, &drape_compiler::BackendOptions::default()).err();
    if let Some(f) = &unverified {
        eprintln!(
            "warning: UNVERIFIED PLAN, exported only to inspect it; do not send these commands to a robot:\n{}",
            f.details()
        );
    }
    let text = export_csv(&plan);
    if let Err(e) = drape_core::write_atomic(&output, text.as_bytes()) {
        return super::fail(
            format,
            Exit::Usage,
            None,
            Some(&output),
            format!("cannot write {}: {e}", output.display()),
        );
    }
    if format == Format::Human {
        println!(
            "wrote {}: {} rows for {}",
            output.display(),
            text.lines().count().saturating_sub(1),
            plan.header.strategy
        );
    }
    match unverified {
        Some(f) => {
            if format == Format::Json {
                let object = serde_json::json!({"error": {"code": f.code().id(), "message": f.to_string(), "file": plan_path.display().to_string(), "exit": 1}, "faults": f.faults, "wrote": output.display().to_string()});
                println!("{object}");
            }
            Exit::Diagnostics
        }
        None => Exit::Ok,
    }
}
