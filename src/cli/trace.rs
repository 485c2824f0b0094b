//! `drape trace show FILE`: summarise a run trace (a truncated last line is tolerated and said).

use std::path::PathBuf;

use clap::{Args, Subcommand};
use drape_runtime::read_trace;

use super::{Exit, Format};

/// Run traces.
#[derive(Debug, Args)]
pub struct TraceArgs {
    #[command(subcommand)]
    command: TraceCommand,
}

#[derive(Debug, Subcommand)]
enum TraceCommand {
    /// Summarise one run: backend, perception, binding, commands, corrections, outcome.
    Show {
        /// The `run-*.jsonl` file `drape run` printed.
        file: PathBuf,
    },
}

/// Runs `drape trace`.
pub fn run(args: TraceArgs, format: Format) -> Exit {
    let TraceCommand::Show { file } = args.command;
    let trace = match read_trace(&file) {
        Ok(t) => t,
        Err(e) => return super::fail(format, Exit::Usage, None, Some(&file), e),
    };
    let summary = trace.summary(&file);
    match format {
        Format::Json => match serde_json::to_string(&summary) {
            Ok(s) => println!("{s}"),
            Err(e) => {
                eprintln!("error: cannot print JSON: {e}");
                return Exit::Usage;
            }
        },
        _ => println!("{summary}"),
    }
    Exit::Ok
}
