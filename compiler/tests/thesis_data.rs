//! The shared definitions agree with the thesis authors' real strategies (`../shared`): the `lift`
//! pose and the free arm's home are where their CSVs put the grippers at the start, and the
//! lowest targets of their lay-down sit just above our table. (The library itself presents
//! garments higher, at `present`: hanging from a corner, long garments reach the table from the
//! authors' lift.)

use std::path::{Path, PathBuf};

use drape_compiler::ir::Action;
use drape_compiler::{Options, check};

fn shared() -> Option<PathBuf> {
    let dir = std::env::var_os("DRAPE_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared"));
    dir.join("thesis-data/strategies").is_dir().then_some(dir)
}

/// Rows of a designing-stage CSV as (right xyz, left xyz).
fn rows(path: &Path) -> Vec<([f64; 3], [f64; 3])> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let c: Vec<f64> = l.split(',').skip(1).take(14).map(|v| v.trim().parse().unwrap_or(f64::NAN)).collect();
            ([c[0], c[1], c[2]], [c[7], c[8], c[9]])
        })
        .collect()
}

#[test]
fn lift_home_and_lay_down_match_the_authors_strategies() {
    let Some(shared) = shared() else {
        println!("skipped: ../shared not found");
        return;
    };
    let library = Path::new(env!("CARGO_MANIFEST_DIR")).join("../strategies");
    let report = check(std::slice::from_ref(&library), &Options::default());
    assert!(!report.has_errors(), "{:?}", report.diagnostics);
    let towel = report.strategies.iter().find(|s| s.id.to_string() == "towel/3").expect("towel/3");
    // A strategy that starts at the library's `lift` pose, beside the real `common.drape`.
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(library.join("common.drape"), dir.path().join("common.drape")).unwrap();
    std::fs::create_dir(dir.path().join("towel")).unwrap();
    std::fs::write(
        dir.path().join("towel/3.drape"),
        "use common::{lift}\nstrategy towel/3 {\n    start right holds at lift\n    move right to (55 cm, 1 cm, -19 cm) pointing down\n    release right\n}\n",
    )
    .unwrap();
    let lifted = check(&[dir.path().to_path_buf()], &Options::default());
    let at_lift = lifted.strategies.iter().find(|s| s.id.to_string() == "towel/3").expect("the lift strategy checks");
    for shape in ["towel", "tshirt"] {
        let start = rows(&shared.join(format!("thesis-data/strategies/{shape}/designing_stage_1.csv")));
        let (right, left) = start[0];
        let ours = at_lift.start.poses;
        let dist = |a: [f64; 3], b: [f64; 3]| a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt();
        assert!(dist(ours.right.position, right) < 0.01, "lift {:?} vs the authors' {right:?}", ours.right.position);
        assert!(dist(ours.left.position, left) < 0.01, "left home {:?} vs the authors' {left:?}", ours.left.position);
        // Their towel's last lay-down row: both grippers just above the table, where ours end too
        // (their t-shirt is let go 7 cm higher).
        if shape != "towel" {
            continue;
        }
        let lay = rows(&shared.join(format!("thesis-data/strategies/{shape}/designing_stage_5.csv")));
        let (r_end, l_end) = *lay.last().expect("rows");
        let Some(Action::Slide(slide)) = towel.steps.iter().map(|s| &s.action).find(|a| matches!(a, Action::Slide(_)))
        else {
            panic!("towel/3 slides")
        };
        for (theirs, ours) in [(r_end[2], slide.paths.right.end[2]), (l_end[2], slide.paths.left.end[2])] {
            assert!((theirs - ours).abs() < 0.03, "lowest z {ours} vs the authors' {theirs}");
        }
    }
}
