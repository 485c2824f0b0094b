//! Helpers shared by the integration tests.

use std::path::PathBuf;

/// `../shared` beside the workspace, or `$DRAPE_SHARED`; `None` (and a note) when absent.
pub fn shared_dir() -> Option<PathBuf> {
    let dir = match std::env::var_os("DRAPE_SHARED") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared"),
    };
    if dir.is_dir() {
        Some(dir)
    } else {
        println!("skipped: ../shared not found");
        None
    }
}
