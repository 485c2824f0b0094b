#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod diagnostics;
pub mod features;
pub mod index;
pub mod kinematics;
mod server;
pub mod text;
pub mod transport;
pub mod workspace;

pub use server::{Config, serve};

/// Serves one client over stdin and stdout (`drape lsp`) until it exits. Returns whether it shut
/// the server down properly (`shutdown`, then `exit`), for the exit status.
pub fn run_stdio(config: Config) -> std::io::Result<bool> {
    let (connection, threads) = transport::stdio()?;
    let clean = serve(connection, config);
    threads.join();
    Ok(clean)
}

/// `text` cut to at most `max` characters.
pub(crate) fn clip(text: &str, max: usize) -> String {
    if text.chars().count() <= max {
        text.to_string()
    } else {
        format!("{}...", text.chars().take(max).collect::<String>())
    }
}
