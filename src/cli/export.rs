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

/// Runs `drape export`.
pub fn run(args: ExportArgs, format: Format) -> Exit {
    let ExportWhat::Csv { plan, output } = args.what;
    let plan = match Plan::load(&plan) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return Exit::Usage;
        }
    };
    let text = export_csv(&plan);
    if let Err(e) = drape_core::write_atomic(&output, text.as_bytes()) {
        eprintln!("error: cannot write {}: {e}", output.display());
        return Exit::Usage;
    }
    if format == Format::Human {
        println!("wrote {}: {} rows for {}", output.display(), text.lines().count() - 1, plan.header.strategy);
    }
    Exit::Ok
}
