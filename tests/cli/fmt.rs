//! `drape fmt`: in place, `--check`, stdin, and files that do not parse.

use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

use super::support::drape_in as drape;

const UGLY: &str = "pose  lift=(55cm,1 cm,40 cm)pointing down // lift\nconst reach=8cm\n";
const PRETTY: &str = "pose lift = (55 cm, 1 cm, 40 cm) pointing down // lift\nconst reach = 8 cm\n";

#[test]
fn check_reports_and_fmt_rewrites() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("towel")).unwrap();
    std::fs::write(dir.path().join("towel/common.drape"), UGLY).unwrap();
    std::fs::write(dir.path().join("ok.drape"), PRETTY).unwrap();
    let o = drape(&["fmt", "--check", "."], dir.path());
    assert_eq!(o.status.code(), Some(1));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("not formatted: ./towel/common.drape") && !out.contains("ok.drape"), "{out}");
    assert_eq!(
        std::fs::read_to_string(dir.path().join("towel/common.drape")).unwrap(),
        UGLY,
        "--check changes nothing"
    );
    let o = drape(&["fmt"], dir.path());
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_to_string(dir.path().join("towel/common.drape")).unwrap(), PRETTY);
    assert_eq!(drape(&["fmt", "--check", "."], dir.path()).status.code(), Some(0));
}

#[test]
fn stdin_to_stdout() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_drape"))
        .args(["fmt", "-"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(UGLY.as_bytes()).unwrap();
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(0));
    assert_eq!(String::from_utf8_lossy(&o.stdout), PRETTY);
}

#[test]
fn files_that_do_not_parse_are_left_alone() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("bad.drape"), "const reach 8 cm\n").unwrap();
    std::fs::write(dir.path().join("bin.drape"), b"\xff\x00\x01").unwrap();
    let o = drape(&["fmt", "."], dir.path());
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("E0101") && err.contains("expected `=`") && err.contains("E0102"), "{err}");
    assert_eq!(std::fs::read_to_string(dir.path().join("bad.drape")).unwrap(), "const reach 8 cm\n");
    assert_eq!(drape(&["fmt", "missing.drape"], dir.path()).status.code(), Some(2));
}

#[test]
fn the_repository_is_formatted() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let o = drape(&["fmt", "--check", "strategies"], root);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stdout));
}
