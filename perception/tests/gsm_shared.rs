//! The GSM decision rule on the thesis authors' real embeddings (`../shared`), and against an
//! independent Python/scipy implementation (`tests/gsm_reference.py`) when `.venv-torch` exists.

use std::path::{Path, PathBuf};
use std::process::Command;

use drape_perception::embeddings::{EmbeddingSet, GsmEvalSummary};
use drape_perception::gsm::DecisionRule;

fn shared() -> Option<PathBuf> {
    let p = match std::env::var_os("DRAPE_SHARED") {
        Some(p) => PathBuf::from(p),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared"),
    };
    let alt = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared");
    [p, alt].into_iter().find(|p| p.join("thesis-data/garnet_embeddings").is_dir())
}

fn python() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("DRAPE_PYTHON") {
        return Some(p.into());
    }
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv-torch/bin/python");
    p.exists().then_some(p)
}

fn files(shared: &Path) -> Vec<PathBuf> {
    (1..=3).map(|k| shared.join(format!("thesis-data/garnet_embeddings/embeddings_no_0{k}.csv"))).collect()
}

#[test]
fn real_embeddings_parse_and_score() {
    let Some(shared) = shared() else {
        println!("skipped: ../shared not found");
        return;
    };
    for f in files(&shared) {
        let set = EmbeddingSet::load(&f).unwrap();
        // 5 shapes x 3 garments x 10 videos x 60 frames; the third file has 3000 extra unlabelled rows.
        assert_eq!(set.garments.len(), 15, "{}", f.display());
        assert_eq!(set.videos(), 150);
        assert!(set.garments.iter().all(|g| g.videos.len() == 10 && g.videos.iter().all(|v| v.points.len() == 60)));
        if f.ends_with("embeddings_no_03.csv") {
            assert_eq!(set.skipped.rows, 3000);
            assert_eq!(set.skipped.line_ranges, vec![(9002, 12001)]);
        } else {
            assert_eq!(set.skipped.rows, 0);
        }
    }
}

#[test]
fn agrees_with_the_scipy_reference_within_two_points() {
    let Some(shared) = shared() else {
        println!("skipped: ../shared not found");
        return;
    };
    let Some(py) = python() else {
        println!("skipped: .venv-torch not found (scripts/setup.d/torch.sh creates it with scipy)");
        return;
    };
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/gsm_reference.py");
    for f in files(&shared) {
        let ours = EmbeddingSet::load(&f).unwrap().evaluate(DecisionRule::default()).unwrap().summary();
        let out = Command::new(&py).arg(&script).arg(&f).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let theirs: GsmEvalSummary = serde_json::from_slice(&out.stdout).unwrap();
        println!("{}: drape {ours:?}\n  scipy {theirs:?}", f.display());
        assert_eq!(ours.videos, theirs.videos);
        assert!((ours.accuracy - theirs.accuracy).abs() <= 2.0, "accuracy {} vs {}", ours.accuracy, theirs.accuracy);
        for (shape, acc) in &theirs.per_shape {
            let mine = ours.per_shape[shape];
            assert!((mine - acc).abs() <= 100.0 / 30.0 + 1e-9, "{shape}: {mine} vs {acc} (more than one video apart)");
        }
        assert!(
            (ours.unknown as i64 - theirs.unknown as i64).abs() <= 3,
            "unknown {} vs {}",
            ours.unknown,
            theirs.unknown
        );
        let (a, b) = (ours.mean_frames_to_decision.unwrap(), theirs.mean_frames_to_decision.unwrap());
        assert!((a - b).abs() <= 1.0, "mean frames {a} vs {b}");
    }
}
