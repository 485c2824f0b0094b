//! `drape import thesis-csv DIR --shape S --configuration N -o FILE`: the thesis authors'
//! designing-stage CSV files as one strategy in the language.

use std::path::PathBuf;

use drape_compiler::thesis_csv::import_dir;
use drape_core::{Configuration, Shape};
use drape_grammar::diagnostics::{HumanRenderer, json_report};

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

/// Runs `drape import`. Writes nothing unless every row was read and the strategy it makes
/// parses.
pub fn run(args: ImportArgs, format: Format) -> Exit {
    let ImportWhat::ThesisCsv { dir, shape, configuration, output } = args.what;
    let shape: Shape = match shape.parse() {
        Ok(s) => s,
        Err(e) => return super::fail(format, Exit::Usage, None, None, e),
    };
    let configuration: Configuration = match configuration.parse() {
        Ok(c) => c,
        Err(e) => return super::fail(format, Exit::Usage, None, None, e),
    };
    let imported = match import_dir(&dir, shape, configuration) {
        Ok(i) => i,
        Err(e) => return super::fail(format, Exit::Usage, Some("E0501"), Some(&dir), e),
    };
    let errors = imported.diagnostics.iter().filter(|d| d.is_error()).count();
    if format == Format::Json {
        let json = json_report(&imported.diagnostics, &imported.sources, imported.sources.len());
        let written = (errors == 0).then(|| output.display().to_string());
        let object = serde_json::json!({ "diagnostics": json, "wrote": written });
        println!("{object}");
    } else {
        let renderer = HumanRenderer::for_stderr();
        for d in &imported.diagnostics {
            eprint!("{}", renderer.render(d, &imported.sources));
        }
    }
    if errors > 0 {
        eprintln!("error: {errors} row(s) could not be read; nothing written");
        return Exit::Diagnostics;
    }
    // The importer's own output must be a strategy drape can read: never write one that is not.
    if let Err(e) = drape_grammar::parse(&imported.text) {
        return super::fail(
            format,
            Exit::Diagnostics,
            Some("E0501"),
            Some(&dir),
            format!("the imported strategy does not parse ({}); nothing written", super::clip(&e.message, 300)),
        );
    }
    if let Err(e) = drape_core::write_atomic(&output, imported.text.as_bytes()) {
        return super::fail(
            format,
            Exit::Usage,
            None,
            Some(&output),
            format!("cannot write {}: {e}", output.display()),
        );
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
