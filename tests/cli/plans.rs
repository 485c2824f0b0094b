//! Plan files on disk between `drape compile` and `drape run --plans`: a recompile that fails
//! sets the old plan aside and the run says it is stale; an edited strategy makes its plan stale;
//! `drape compile` writes all plans or none; symlinked and read-only files are written through
//! with their mode kept.

use std::path::{Path, PathBuf};
use std::process::Output;

use super::support::{code, drape_in as drape, repo, text};

/// A private library (towel/3 and towel/5) with the robot description its workcell names.
fn library(dir: &Path) -> PathBuf {
    let lib = dir.join("lib");
    std::fs::create_dir_all(lib.join("towel")).unwrap();
    for f in ["common.drape", "workcell.ron", "towel/3.drape", "towel/5.drape"] {
        std::fs::copy(repo().join("strategies").join(f), lib.join(f)).unwrap();
    }
    std::fs::create_dir_all(dir.join("robot")).unwrap();
    std::fs::copy(repo().join("robot/baxter.ron"), dir.join("robot/baxter.ron")).unwrap();
    lib
}

fn run_csv(dir: &Path, configuration: &str) -> Output {
    drape(
        &[
            "run",
            "--backend",
            "csv",
            "--plans",
            "plans",
            "--workcell",
            "lib/workcell.ron",
            "--shape",
            "towel",
            "--configuration",
            configuration,
            "--out",
            "out.csv",
            "--trace",
            "traces",
        ],
        dir,
    )
}

#[test]
fn a_failed_recompile_leaves_no_plan_to_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    library(d);
    let o = drape(&["compile", "lib", "-o", "plans"], d);
    assert_eq!(code(&o), 0, "{}", text(&o));
    assert!(d.join("plans/towel-3.plan.ron").is_file());
    let o = run_csv(d, "3");
    assert_eq!(code(&o), 0, "{}", text(&o));
    std::fs::remove_file(d.join("out.csv")).unwrap();
    // Break towel/3 and recompile: its old plan is set aside, towel/5's is rewritten.
    let good = std::fs::read_to_string(d.join("lib/towel/3.drape")).unwrap();
    assert!(good.contains("do flatten"));
    std::fs::write(d.join("lib/towel/3.drape"), good.replacen("do flatten", "do flaten", 1)).unwrap();
    let o = drape(&["compile", "lib", "-o", "plans"], d);
    assert_eq!(code(&o), 1, "{}", text(&o));
    assert!(text(&o).contains("set aside"), "{}", text(&o));
    assert!(!d.join("plans/towel-3.plan.ron").exists());
    assert!(d.join("plans/towel-3.plan.ron.stale").is_file());
    assert!(d.join("plans/towel-5.plan.ron").is_file());
    // The run says stale, not "no compiled plan", and moves nothing.
    let o = run_csv(d, "3");
    assert_eq!(code(&o), 3, "{}", text(&o));
    assert!(text(&o).contains("stale") && !text(&o).contains("no compiled plan"), "{}", text(&o));
    assert!(!d.join("out.csv").exists());
    // Fixed and recompiled: the mark goes, the plan is back.
    std::fs::write(d.join("lib/towel/3.drape"), &good).unwrap();
    let o = drape(&["compile", "lib", "-o", "plans"], d);
    assert_eq!(code(&o), 0, "{}", text(&o));
    assert!(d.join("plans/towel-3.plan.ron").is_file() && !d.join("plans/towel-3.plan.ron.stale").exists());
    // Edited but not recompiled: the plan's source hash no longer matches, the run refuses it.
    std::fs::write(d.join("lib/towel/3.drape"), good.replacen("    do flatten", "    wait 1 s\n    do flatten", 1))
        .unwrap();
    let o = run_csv(d, "3");
    assert_eq!(code(&o), 3, "{}", text(&o));
    assert!(text(&o).contains("E0505") && text(&o).contains("strategy source"), "{}", text(&o));
}

#[test]
fn compile_writes_all_plans_or_none() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    library(d);
    // Something that is not a plan file where towel/5's plan goes: nothing is written, not even
    // towel/3's, and nothing is left behind.
    std::fs::create_dir_all(d.join("plans/towel-5.plan.ron")).unwrap();
    let o = drape(&["compile", "lib", "-o", "plans"], d);
    assert_eq!(code(&o), 2, "{}", text(&o));
    assert!(text(&o).contains("no plan was written"), "{}", text(&o));
    assert!(!d.join("plans/towel-3.plan.ron").exists());
    let left: Vec<_> = std::fs::read_dir(d.join("plans")).unwrap().flatten().map(|e| e.file_name()).collect();
    assert_eq!(left.len(), 1, "{left:?}");
}

#[cfg(unix)]
#[test]
fn fmt_writes_through_links_and_keeps_modes() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let real = d.join("real.drape");
    std::fs::write(&real, "const   reach   =   8 cm\n").unwrap();
    std::fs::set_permissions(&real, std::fs::Permissions::from_mode(0o600)).unwrap();
    std::os::unix::fs::symlink("real.drape", d.join("link.drape")).unwrap();
    let o = drape(&["fmt", "link.drape"], d);
    assert_eq!(code(&o), 0, "{}", text(&o));
    assert!(std::fs::symlink_metadata(d.join("link.drape")).unwrap().file_type().is_symlink());
    assert_eq!(std::fs::read_to_string(&real).unwrap(), "const reach = 8 cm\n");
    assert_eq!(std::fs::metadata(&real).unwrap().permissions().mode() & 0o777, 0o600);
}
