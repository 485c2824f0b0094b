//! `drape check`: formats, exit statuses, and bad input that must never panic.

use super::support::{code, drape_in as drape, repo};

const GOOD: &str = "pose lift = (55 cm, 1 cm, 40 cm) pointing down
home left = (75 cm, 60 cm, 5 cm) pointing down

/// Grasp, level, lay down.
strategy towel/3 {
    start right holds at lift
    grasp left at right + (0, 10 cm, -40 cm) pointing right
    move left to (55 cm, 30 cm, 30 cm), right to (55 cm, -30 cm, 30 cm)
    slide onto table.near_edge + (6 cm, 0, 2 cm)
    release both
}
";

#[test]
fn the_example_library_passes() {
    let o = drape(&["check", "strategies", "--list"], &repo());
    assert_eq!(code(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("towel/3") && out.contains("tshirt/1"), "{out}");
    assert!(String::from_utf8_lossy(&o.stderr).contains("0 errors"));
}

#[test]
fn json_report_has_the_documented_shape() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("towel")).unwrap();
    std::fs::write(
        dir.path().join("towel/3.drape"),
        GOOD.replace("start right holds at lift", "start right holds at lfit"),
    )
    .unwrap();
    let o = drape(&["check", "--format", "json", "."], dir.path());
    assert_eq!(code(&o), 1);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    let keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
    assert_eq!(keys, ["diagnostics", "errors", "files", "warnings"]);
    assert_eq!((v["files"].as_u64(), v["errors"].as_u64(), v["warnings"].as_u64()), (Some(1), Some(1), Some(0)));
    let d = &v["diagnostics"][0];
    let mut keys: Vec<&str> = d.as_object().unwrap().keys().map(String::as_str).collect();
    keys.sort();
    assert_eq!(keys, ["code", "column", "end_column", "end_line", "file", "help", "line", "message", "severity"]);
    assert_eq!(d["code"], "E0201");
    assert_eq!(d["severity"], "error");
    assert_eq!(d["file"], "./towel/3.drape");
    assert_eq!((d["line"].as_u64(), d["column"].as_u64()), (Some(6), Some(26)));
    assert_eq!((d["end_line"].as_u64(), d["end_column"].as_u64()), (Some(6), Some(30)));
    assert_eq!(d["help"], "did you mean `lift`?");
}

#[test]
fn github_annotations() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("a.drape"), GOOD.replace("    release both\n", "")).unwrap();
    let o = drape(&["check", "--format", "github", "a.drape"], dir.path());
    assert_eq!(code(&o), 1);
    let out = String::from_utf8_lossy(&o.stdout);
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), 2, "{out}");
    assert!(
        lines[0].starts_with("::error file=a.drape,line=10,col=1,endLine=10,endColumn=2,title=E0307 ends-holding::"),
        "{out}"
    );
}

#[test]
fn warnings_alone_exit_zero_and_human_output_has_no_colour() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("a.drape"), "pose p = (0, 0, 0) quat (0.5, 0, 0, 0.5)\n").unwrap();
    let o = drape(&["check", "a.drape"], dir.path());
    assert_eq!(code(&o), 0);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("W0202 (quaternion-not-normalised)") && err.contains("1 warning"), "{err}");
    assert!(!err.contains('\u{1b}'), "no ANSI escapes when not a terminal");
}

#[test]
fn usage_and_io_errors_exit_two() {
    let dir = tempfile::tempdir().unwrap();
    let o = drape(&["check", "does-not-exist"], dir.path());
    assert_eq!(code(&o), 2);
    assert!(String::from_utf8_lossy(&o.stderr).contains("does-not-exist does not exist"));
    assert_eq!(code(&drape(&["check"], dir.path())), 2, "a path is required");
    let o = drape(&["check", "."], dir.path());
    assert_eq!(code(&o), 2, "an empty folder is a mistake, not a pass");
    assert!(String::from_utf8_lossy(&o.stderr).contains("found no .drape files"));
    assert_eq!(code(&drape(&["check", "--frobnicate", "."], dir.path())), 2);
    assert_eq!(code(&drape(&["check", "--workcell", "nope.ron", "."], dir.path())), 2);
}

#[test]
fn require_complete_lists_the_missing_pairs() {
    // The repository's library is complete: it passes. A copy without jeans/1 and jeans/3 fails
    // and names them.
    let o = drape(&["check", "--no-kinematics", "--require-complete", "strategies"], &repo());
    assert_eq!(code(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let dir = tempfile::tempdir().unwrap();
    let lib = dir.path().join("lib");
    copy_dir(&repo().join("strategies"), &lib);
    for n in [1, 3] {
        std::fs::remove_file(lib.join(format!("jeans/{n}.drape"))).unwrap();
    }
    let cell = std::fs::read_to_string(lib.join("workcell.ron")).unwrap();
    let robot = repo().join("robot/baxter.ron");
    std::fs::write(lib.join("workcell.ron"), cell.replace("../robot/baxter.ron", &robot.display().to_string()))
        .unwrap();
    let o = drape(&["check", "--no-kinematics", "--require-complete", "--format", "json", "lib"], dir.path());
    assert_eq!(code(&o), 1);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let d = &v["diagnostics"][0];
    assert_eq!(d["code"], "E0309");
    assert!(d["file"].is_null());
    let message = d["message"].as_str().unwrap();
    assert!(message.contains("2 of the 50 pairs: "), "{message}");
    assert!(message.contains("jeans/1, jeans/3"), "{message}");
}

fn copy_dir(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).unwrap();
        }
    }
}

/// Binary, truncated and otherwise hostile files give diagnostics and exit 1, never a panic (101).
#[test]
fn hostile_files_never_panic() {
    let dir = tempfile::tempdir().unwrap();
    let mut cases: Vec<(&str, Vec<u8>)> = vec![
        ("binary.drape", (0u8..=255).cycle().take(4096).collect()),
        ("nul.drape", b"strategy towel/3 {\0}".to_vec()),
        ("latin1.drape", b"const caf\xe9 = 1 cm\n".to_vec()),
        ("empty.drape", Vec::new()),
        ("deep.drape", "pose p = ".bytes().chain(std::iter::repeat_n(b'(', 5000)).collect()),
        ("long.drape", format!("const a = {} cm\n", "9".repeat(5000)).into_bytes()),
        ("huge-number.drape", b"const a = 1e400 m\n".to_vec()),
        ("bom.drape", "\u{FEFF}const a = 1 cm\n".as_bytes().to_vec()),
    ];
    for cut in [1, 17, 50, 100, GOOD.len() / 2, GOOD.len() - 2] {
        cases.push(("truncated.drape", GOOD.as_bytes()[..cut].to_vec()));
    }
    let mut utf8_cut = "const é = 1 cm".as_bytes().to_vec();
    utf8_cut.truncate(7);
    cases.push(("utf8-cut.drape", utf8_cut));
    for (name, bytes) in cases {
        std::fs::write(dir.path().join(name), &bytes).unwrap();
        for format in ["human", "json", "github"] {
            let o = drape(&["check", "--format", format, name], dir.path());
            let c = code(&o);
            assert!(c == 0 || c == 1, "{name} ({format}): exit {c}\n{}", String::from_utf8_lossy(&o.stderr));
        }
    }
    // The whole folder at once, too.
    let o = drape(&["check", "."], dir.path());
    assert_eq!(code(&o), 1);
}
