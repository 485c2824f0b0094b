//! The thesis authors' CSV strategies (`../shared`): import, check, and the import/export round
//! trip; and export/import/export of a compiled example (no `../shared` needed).

use std::path::{Path, PathBuf};

use drape_compiler::thesis_csv::{self, Direction, JITTER_M, JITTER_RAD, Row};
use drape_compiler::{MemoryLoader, Options, Target, check_with, lower_strategy};
use drape_core::{Arm, Configuration, Pose, Shape};
use drape_grammar::diagnostics::{Code, Data, Diagnostic, FileId};

fn shared() -> Option<PathBuf> {
    let dir = std::env::var_os("DRAPE_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared"));
    dir.join("thesis-data/strategies").is_dir().then_some(dir)
}

/// Front end + lowering of one strategy text; the draft plan (whatever the errors) and codes.
fn lower(text: &str, id: &str) -> (drape_compiler::plan::Plan, Vec<Diagnostic>) {
    let mut files = MemoryLoader::new();
    files.insert(format!("lib/{id}.drape"), text);
    let target = Target::builtin();
    let options = Options { workcell: Some(target.workcell.clone()), ..Options::default() };
    let report = check_with(&files, &[PathBuf::from("lib")], &options);
    let mut found = report.diagnostics.clone();
    let strategy = report.strategies.first().unwrap_or_else(|| panic!("{id} passes the front end: {found:?}"));
    let l = lower_strategy(strategy, &report, &target, &options.backend);
    found.extend(l.diagnostics.iter().cloned());
    (l.draft, found)
}

/// A collision (`E0403`) whose measured contacts include the table, read from its typed payload.
fn hits_the_table(d: &Diagnostic) -> bool {
    d.code == Code::Collision
        && matches!(&d.data, Some(Data::Collision { contacts, .. })
            if contacts.iter().any(|c| (c.a.contains("table") || c.b.contains("table")) && c.depth_mm > 0.0))
}

fn same_pose(a: &Pose, b: &Pose) -> (f64, f64) {
    let dp = a.position.iter().zip(b.position).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    // Quaternions q and -q are one rotation.
    let diff =
        |sign: f64| a.orientation.iter().zip(b.orientation).map(|(x, y)| (x - sign * y).abs()).fold(0.0, f64::max);
    (dp, diff(1.0).min(diff(-1.0)))
}

fn parse_rows(text: &str) -> Vec<Row> {
    let (rows, d) = thesis_csv::parse(text, FileId(0));
    assert!(d.iter().all(|d| !d.is_error()), "{d:?}");
    rows
}

#[test]
fn the_authors_strategies_import_check_and_round_trip() {
    let Some(shared) = shared() else {
        println!("skipped: ../shared not found");
        return;
    };
    for (shape, rows_expected) in [(Shape::Towel, 25), (Shape::Tshirt, 11)] {
        let dir = shared.join(format!("thesis-data/strategies/{}", shape.name()));
        let c = Configuration::new(1).unwrap();
        let imported = thesis_csv::import_dir(&dir, shape, c).unwrap();
        let authors: Vec<Row> = imported.stages.concat();
        assert_eq!(authors.len(), rows_expected);
        assert!(imported.diagnostics.iter().all(|d| d.code == Code::NonUnitQuaternion));
        assert!(!imported.diagnostics.is_empty(), "their files have non-unit quaternions");
        println!("--- {}\n{}", shape.name(), imported.text);
        let id = format!("{}/1", shape.name());
        // The front end: the t-shirt is let go 8.5 cm above the table (E0306).
        let mut files = MemoryLoader::new();
        files.insert(format!("lib/{id}.drape"), imported.text.clone());
        let report = check_with(&files, &[PathBuf::from("lib")], &Options::default());
        for d in &report.diagnostics {
            println!("front end: {} {}", d.code.id(), d.message);
        }
        if report.strategies.is_empty() {
            assert_eq!(shape, Shape::Tshirt, "only the t-shirt fails the front end");
            assert!(report.diagnostics.iter().any(|d| d.code == Code::GarmentDropped));
            // One run shows every problem: the kinematic checks still run on it (without making a
            // plan) and find the wrist in the table that lowering the release reveals below.
            let all = drape_compiler::compile_report(report.clone(), &Options::default(), &Target::builtin(), 0.0);
            assert!(all.plans.is_empty(), "a strategy with a front-end error is never planned");
            assert!(all.report.diagnostics.iter().any(|d| d.code == Code::GarmentDropped));
            assert!(
                all.report.diagnostics.iter().any(hits_the_table),
                "{:?}",
                all.report.diagnostics.iter().map(|d| (d.code.id(), &d.message)).collect::<Vec<_>>()
            );
            // What the kinematic checks say about the rest of it: the same strategy with the
            // last row (the release, 8.6 and 9.3 cm above the top) lowered to 2 cm above it.
            let top = Target::builtin().workcell.table.top_z() + 0.02;
            let last = authors.last().unwrap();
            let mut lowered = imported.text.clone();
            for arm in Arm::BOTH {
                let z = last.pose(arm).position[2];
                let written = format!("{} cm)", format!("{:.8}", z * 100.0).trim_end_matches('0'));
                assert!(lowered.contains(&written), "{written}");
                lowered = lowered.replace(&written, &format!("{:.8} cm)", top * 100.0));
            }
            let (draft, found) = lower(&lowered, &id);
            for d in &found {
                println!("{} (t-shirt, release lowered): {}", d.code.id(), d.message);
            }
            println!("estimated duration {:.1} s", draft.header.duration);
            // The lead's finding: the rows that lay the gripper horizontal at z = -0.22 put the
            // wrist into the table.
            assert!(found.iter().any(hits_the_table), "{found:?}");
            continue;
        }
        if shape == Shape::Towel {
            let (_, found) = lower(&imported.text, &id);
            assert!(found.iter().any(hits_the_table), "{found:?}");
        }
        let (draft, found) = lower(&imported.text, &id);
        for d in &found {
            println!("{}: {}", d.code.id(), d.message);
        }
        println!("estimated duration {:.1} s", draft.header.duration);
        let exported = parse_rows(&drape_compiler::export_csv(&draft));
        assert_eq!(exported.len(), authors.len(), "one exported row per authors' row");
        let mut current = [authors[0].left, authors[0].right];
        for (i, (a, e)) in authors.iter().zip(&exported).enumerate() {
            assert_eq!(a.gripper, e.gripper, "row {i}");
            for arm in Arm::BOTH {
                let k = if arm == Arm::Left { 0 } else { 1 };
                let (dp, dq) = same_pose(a.pose(arm), e.pose(arm));
                if a.direction.arms().contains(&arm) || i == 0 {
                    assert!(dp < 1e-6 && dq < 1e-6, "row {i} {arm}: {dp:e} m, {dq:e} off");
                    current[k] = *a.pose(arm);
                } else {
                    // An idle arm: its recorded jitter, or a real motion the import kept.
                    let (jp, _) = same_pose(&current[k], a.pose(arm));
                    let angle = current[k].to_isometry().rotation.angle_to(&a.pose(arm).to_isometry().rotation);
                    if jp > JITTER_M || angle > JITTER_RAD {
                        assert!(dp < 1e-6 && dq < 1e-6, "row {i} idle {arm} moved: {dp:e}");
                        assert_eq!(e.direction, Direction::Both);
                        current[k] = *a.pose(arm);
                    } else {
                        assert!(dp <= JITTER_M + 1e-9, "row {i} idle {arm} {dp} m");
                    }
                }
            }
        }
    }
}

#[test]
fn export_import_export_of_a_compiled_example_is_exact() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../strategies");
    let target = Target::load(&root.join("workcell.ron")).unwrap();
    let c = drape_compiler::compile(&[root.join("towel/3.drape")], &Options::default(), &target);
    let plan = c.plans.first().expect("towel/3 compiles");
    let csv = drape_compiler::export_csv(plan);
    let first = parse_rows(&csv);
    assert!(first.len() > 8);
    assert_eq!(first.iter().filter(|r| !r.gripper.close.is_empty()).count(), 2, "two grasps");
    assert!(first.last().unwrap().gripper.open.len() == 2 || first.iter().any(|r| r.gripper.open.len() == 2));
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("designing_stage_1.csv"), &csv).unwrap();
    let imported = thesis_csv::import_dir(dir.path(), Shape::Towel, Configuration::new(3).unwrap()).unwrap();
    assert!(imported.diagnostics.is_empty(), "{:?}", imported.diagnostics);
    let (draft, _) = lower(&imported.text, "towel/3");
    let second = parse_rows(&drape_compiler::export_csv(&draft));
    assert_eq!(first.len(), second.len());
    for (i, (a, b)) in first.iter().zip(&second).enumerate() {
        assert_eq!(a.gripper, b.gripper, "row {i}");
        for arm in Arm::BOTH {
            let (dp, dq) = same_pose(a.pose(arm), b.pose(arm));
            assert!(dp < 1e-6 && dq < 1e-6, "row {i} {arm}: {dp:e} m, {dq:e}");
        }
    }
}
