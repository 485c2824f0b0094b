//! `drape import thesis-csv DIR --shape S --configuration N -o FILE`: the thesis authors'
//! designing-stage CSV files as one strategy in the language.

use std::path::PathBuf;

use drape_compiler::thesis_csv::import_dir;
use drape_core::{Configuration, Shape};
use drape_grammar::diagnostics::HumanRenderer;

use super::{Exit, Format};

/// Arguments of `drape import`.
#[derive(Debug, clap::Args)]
pub struct ImportArgs {
    /// What to import.
    #[command(subcommand)]
    pub what: ImportWhat,
}

/// The formats `drape import` reads.
#[derive(Debug, clap::Subcommand)]
pub enum ImportWhat {
    /// A folder of the authors' `designing_stage_1..5.csv` files.
    ThesisCsv {
        /// The folder.
        dir: PathBuf,
        /// The garment shape (as in the authors' folders: `jean`, `shirt`, `sweater`, `towel`, `tshirt`).
        #[arg(long)]
        shape: String,
        /// The known configuration, 1 to 10.
        #[arg(long)]
        configuration: String,
        /// The strategy file to write.
        #[arg(short, long, value_name = "FILE")]
        output: PathBuf,
    },
}

/// Runs `drape import`.
pub fn run(args: ImportArgs, format: Format) -> Exit {
    let ImportWhat::ThesisCsv { dir, shape, configuration, output } = args.what;
    let shape: Shape = match shape.parse() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return Exit::Usage;
        }
    };
    let configuration: Configuration = match configuration.parse() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return Exit::Usage;
        }
    };
    let imported = match import_dir(&dir, shape, configuration) {
        Ok(i) => i,
        Err(e) => {
            eprintln!("error: {e}");
            return Exit::Usage;
        }
    };
    let renderer = HumanRenderer::for_stderr();
    for d in &imported.diagnostics {
        eprint!("{}", renderer.render(d, &imported.sources));
    }
    let errors = imported.diagnostics.iter().filter(|d| d.is_error()).count();
    if errors > 0 {
        eprintln!("error: {errors} row(s) could not be read; nothing written");
        return Exit::Diagnostics;
    }
    if let Err(e) = drape_core::write_atomic(&output, imported.text.as_bytes()) {
        eprintln!("error: cannot write {}: {e}", output.display());
        return Exit::Usage;
    }
    let rows: usize = imported.stages.iter().map(Vec::len).sum();
    if format == Format::Human {
        println!(
            "wrote {}: {}/{} from {} rows in {} stage files ({} warning(s)); check it with `drape check {}`",
            output.display(),
            shape,
            configuration,
            rows,
            imported.stages.len(),
            imported.diagnostics.len(),
            output.display()
        );
    }
    Exit::Ok
}
