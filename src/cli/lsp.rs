//! `drape lsp`: the language server over stdio (the editor starts it; `editors/vscode`).

use std::time::Duration;

use super::{Exit, Format};

/// Arguments of `drape lsp`.
#[derive(Debug, clap::Args)]
pub struct LspArgs {
    /// Talk JSON-RPC over stdin and stdout (the only transport; accepted for editors that pass it).
    #[arg(long)]
    pub stdio: bool,
    /// Quiet time after the last change before the kinematic checks run, in milliseconds.
    #[arg(long, value_name = "MS", default_value_t = 300)]
    pub debounce: u64,
    /// Front-end diagnostics only (no IK, collisions, envelopes).
    #[arg(long)]
    pub no_kinematics: bool,
}

/// Runs the server until the client exits: status 0 after `shutdown` and `exit`, 1 when the
/// client went away without them, 2 when stdio cannot be used.
pub fn run(args: LspArgs, format: Format) -> Exit {
    let config = drape_lsp::Config { debounce: Duration::from_millis(args.debounce), kinematics: !args.no_kinematics };
    match drape_lsp::run_stdio(config) {
        Ok(true) => Exit::Ok,
        Ok(false) => Exit::Diagnostics,
        Err(e) => super::fail(format, Exit::Usage, None, None, format!("cannot serve on stdio: {e}")),
    }
}
