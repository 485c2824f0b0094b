//! Corner picks from simulated runs, as data for the corner network
//! ([`drape_perception::corner`]): the `--clouds` records of `pick corner` and `pick
//! learned_corner` slots (`drape sim survey --clouds`), each with the simulator's truth of where
//! the garment's corners were. A pick is kept when the other gripper holds the garment within
//! [`NEAR`] of a corner; its target is the corner at the other end of the *long* edge from that
//! one (both, for a square). The short edge's corner is next to the held one too, but the
//! lay-down drags the garment out along the held edge: held by its short edge, a towel hangs too
//! far below the grippers to lie flat (on 120 towel runs, a first network taught both corners
//! took the short edge's in 24, of which 5 ended flat, against 32 of its 56 long-edge grasps).

use std::path::{Path, PathBuf};

use drape_perception::corner::{CornerImage, CornerPick, NEAR};

use crate::backend::GarmentTruth;
use crate::finetune::FineTuneCloud;

/// Why the picks could not be read.
#[derive(Debug, thiserror::Error)]
pub enum CornerPicksError {
    /// A folder or file could not be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The folder or file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A `step-NNN.json` is not a fine-tune cloud record.
    #[error("{}: not a fine-tune cloud record (`drape sim run --clouds` writes them): {message}", path.display())]
    Record {
        /// The file.
        path: PathBuf,
        /// serde's message, with its position.
        message: String,
    },
    /// No record could be used.
    #[error(
        "no corner pick with the holding gripper on a corner in {}: {considered} records read, {corner} of a corner feature, {with_truth} with the simulator's truth; run `drape sim survey --clouds` with strategies that `pick corner`",
        folders
    )]
    Empty {
        /// The folders, comma-separated.
        folders: String,
        /// `step-NNN.json` files read.
        considered: usize,
        /// Of them, corner features.
        corner: usize,
        /// Of them, with the truth.
        with_truth: usize,
    },
}

/// The usable picks of some folders.
#[derive(Debug, Clone)]
pub struct CornerPicks {
    /// The picks, in the order of their files' paths.
    pub picks: Vec<CornerPick>,
    /// Records read (`step-NNN.json` files).
    pub records: usize,
    /// Corner records left out because the holder was not on a corner.
    pub holder_off_corner: usize,
    /// SHA-256 over the used files' bytes, in order.
    pub digest: String,
}

/// Whether a record's feature is a corner pick.
fn is_corner(feature: &str) -> bool {
    feature == "corner" || feature == "learned_corner"
}

/// The mesh vertex at each corner of the flat garment, in the order (0, 0), (w, 0), (w, h),
/// (0, h): neighbours in that cycle share an edge.
fn corners(truth: &GarmentTruth) -> Option<[[f64; 3]; 4]> {
    let [w, h] = truth.flat_size;
    let at = |k: [f64; 2]| {
        truth
            .flat
            .iter()
            .zip(&truth.vertices)
            .min_by(|a, b| {
                let d = |f: &[f64; 2]| (f[0] - k[0]).powi(2) + (f[1] - k[1]).powi(2);
                d(a.0).total_cmp(&d(b.0))
            })
            .map(|(_, v)| *v)
    };
    Some([at([0.0, 0.0])?, at([w, 0.0])?, at([w, h])?, at([0.0, h])?])
}

fn records_under(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), CornerPicksError> {
    let io = |source| CornerPicksError::Io { path: dir.to_path_buf(), source };
    let mut entries: Vec<PathBuf> =
        std::fs::read_dir(dir).map_err(io)?.map(|e| e.map(|e| e.path())).collect::<Result<_, _>>().map_err(io)?;
    entries.sort();
    for path in entries {
        if path.is_dir() {
            records_under(&path, out)?;
        } else if path
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.starts_with("step-") && n.ends_with(".json"))
        {
            out.push(path);
        }
    }
    Ok(())
}

/// Reads every `step-NNN.json` under `folders` (recursively) and keeps the corner picks whose
/// holder is on a corner.
pub fn load_corner_picks(folders: &[PathBuf]) -> Result<CornerPicks, CornerPicksError> {
    let mut files = Vec::new();
    for f in folders {
        records_under(f, &mut files)?;
    }
    let (mut corner, mut with_truth, mut off) = (0, 0, 0);
    let mut picks = Vec::new();
    let mut digest_input = Vec::new();
    for path in &files {
        let bytes = drape_core::read_input(path, drape_core::DATA_INPUT_LIMIT)
            .map_err(|source| CornerPicksError::Io { path: path.clone(), source })?;
        let record: FineTuneCloud = serde_json::from_slice(&bytes)
            .map_err(|e| CornerPicksError::Record { path: path.clone(), message: e.to_string() })?;
        if !is_corner(&record.feature) {
            continue;
        }
        corner += 1;
        let (Some(truth), Some(holder)) = (&record.truth, record.holder) else { continue };
        with_truth += 1;
        let Some(c) = corners(truth) else { continue };
        let d = |p: &[f64; 3]| (0..3).map(|i| (p[i] - holder[i]).powi(2)).sum::<f64>().sqrt();
        let held = (0..4).min_by(|&a, &b| d(&c[a]).total_cmp(&d(&c[b]))).unwrap_or(0);
        if d(&c[held]) >= NEAR {
            off += 1;
            continue;
        }
        digest_input.extend_from_slice(drape_core::sha256_hex(&bytes).as_bytes());
        // Corners 0-1 and 2-3 share an edge of the flat width, 1-2 and 3-0 one of its height.
        let [w, h] = truth.flat_size;
        let length = |k: usize| if held / 2 == k / 2 { w } else { h };
        let (a, b) = ((held + 1) % 4, (held + 3) % 4);
        let next = match length(a).total_cmp(&length(b)) {
            std::cmp::Ordering::Greater => vec![c[a]],
            std::cmp::Ordering::Less => vec![c[b]],
            std::cmp::Ordering::Equal => vec![c[a], c[b]],
        };
        picks.push(CornerPick {
            image: CornerImage::new(&record.garment, record.designed, record.search),
            next,
            taken: record.picked,
            // Each simulated garment has its own size: it names the garment across runs.
            garment: format!("{:.4} x {:.4} m", truth.flat_size[0], truth.flat_size[1]),
        });
    }
    if picks.is_empty() {
        return Err(CornerPicksError::Empty {
            folders: folders.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", "),
            considered: files.len(),
            corner,
            with_truth,
        });
    }
    Ok(CornerPicks {
        picks,
        records: files.len(),
        holder_off_corner: off,
        digest: drape_core::sha256_hex(&digest_input),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use drape_core::Arm;

    /// A `w` x `h` sheet hanging flat from its corner (0, 0), held at the top left.
    fn record(w: f64, h: f64, holder_offset: f64) -> FineTuneCloud {
        let (mut vertices, mut flat) = (Vec::new(), Vec::new());
        for i in 0..=20 {
            for j in 0..=20 {
                let (u, v) = (w * i as f64 / 20.0, h * j as f64 / 20.0);
                flat.push([u, v]);
                vertices.push([0.6, u - w / 2.0, 1.0 - v]);
            }
        }
        FineTuneCloud {
            step: 3,
            slot: 1,
            arm: Arm::Right,
            feature: "corner".into(),
            designed: [0.6, 0.0, 1.0 - h / 2.0],
            search: [0.3, 0.3, 0.3],
            holder: Some([0.6, -w / 2.0 + holder_offset, 1.0]),
            picked: [0.6, w / 2.0, 1.0],
            other_corner: None,
            garment: vertices.clone(),
            truth: Some(GarmentTruth { vertices, flat, flat_size: [w, h] }),
        }
    }

    #[test]
    fn the_target_is_the_far_end_of_the_held_corners_long_edge() {
        let dir = tempfile::tempdir().unwrap();
        // Tall: the long edge runs down from the held corner; wide: across the top.
        record(0.3, 0.5, 0.0).write_into(&dir.path().join("tall.clouds")).unwrap();
        record(0.5, 0.3, 0.0).write_into(&dir.path().join("wide.clouds")).unwrap();
        // Held 10 cm from its corner: left out.
        record(0.5, 0.3, 0.1).write_into(&dir.path().join("off.clouds")).unwrap();
        let picks = load_corner_picks(&[dir.path().to_path_buf()]).unwrap();
        assert_eq!((picks.records, picks.holder_off_corner, picks.picks.len()), (3, 1, 2));
        let (tall, wide) = (&picks.picks[0], &picks.picks[1]);
        assert_eq!(tall.next, vec![[0.6, -0.15, 0.5]]);
        assert_eq!(wide.next, vec![[0.6, 0.25, 1.0]]);
        // The record's pick (the top-right corner) is the target of the wide sheet only.
        assert!(!tall.hit(&tall.taken) && wide.hit(&wide.taken));
        assert_ne!(tall.garment, wide.garment);
    }

    #[test]
    fn a_broken_record_is_named_and_an_empty_folder_says_what_it_found() {
        let dir = tempfile::tempdir().unwrap();
        let e = load_corner_picks(&[dir.path().to_path_buf()]).unwrap_err();
        assert!(matches!(e, CornerPicksError::Empty { considered: 0, .. }), "{e}");
        std::fs::write(dir.path().join("step-001.json"), "[1, 2").unwrap();
        let e = load_corner_picks(&[dir.path().to_path_buf()]).unwrap_err();
        assert!(matches!(&e, CornerPicksError::Record { path, .. } if path.ends_with("step-001.json")), "{e}");
        let e = load_corner_picks(&[dir.path().join("missing")]).unwrap_err();
        assert!(matches!(e, CornerPicksError::Io { .. }), "{e}");
    }
}
