//! What every CLI test needs: the repository, the `drape` binary, its exit status and output, and
//! the reference data in `../shared` (tests that need it say when they skip).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf()
}

/// Runs `drape ARGS` in `dir`, without colours.
pub fn drape_in(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_drape"))
        .args(args)
        .current_dir(dir)
        .env("NO_COLOR", "1")
        .output()
        .expect("drape runs")
}

/// Runs `drape ARGS` in the repository, without colours.
pub fn drape(args: &[&str]) -> Output {
    drape_in(args, &repo())
}

/// The exit status (a test fails if a signal killed it).
pub fn code(o: &Output) -> i32 {
    o.status.code().expect("exited, not killed by a signal")
}

/// Standard output and standard error, one after the other.
pub fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// Standard output.
pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Standard error.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The reference data (`$DRAPE_SHARED`, else `../shared` beside the repository), if it is there;
/// prints `skipped: ../shared not found` when it is not.
pub fn shared() -> Option<PathBuf> {
    let p = std::env::var_os("DRAPE_SHARED").map(PathBuf::from).unwrap_or_else(|| repo().join("../shared"));
    if p.is_dir() {
        Some(p)
    } else {
        println!("skipped: ../shared not found");
        None
    }
}
