//! How often the fine-tune features find the corner they look for, against how often the camera
//! saw one: reads the clouds that `drape sim run --clouds` / `drape sim survey --clouds` write
//! (`<trace>.clouds/step-NNN.json`, [`drape_runtime::finetune::FineTuneCloud`]) and, with the
//! simulator's truth in each, counts
//!
//! - `lowest`: picks within 5 cm of a corner of the flat garment;
//! - `corner` (the held gripper on a corner): picks within 5 cm of a corner next to the held one
//!   (the two ends of one edge), and the ceiling: clouds with a point within 5 cm of such a corner
//!   inside the search region, which a perfect rule on that cloud could pick;
//! - the runs (their traces beside the clouds) by whether their corner pick hit: how many ended
//!   flat (completed, coverage >= 90%) and their median final coverage.
//!
//! `cargo run --release -p drape-runtime --example feature_reach -- FOLDER...` (a survey's traces
//! folder, or any folder holding `.clouds` folders).

use std::path::{Path, PathBuf};

use drape_runtime::finetune::FineTuneCloud;
use drape_runtime::survey::FLAT;

/// A grasp this close to a corner's vertex holds the corner.
const NEAR: f64 = 0.05;

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

fn clouds_in(dir: &Path, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)?.map(|e| e.map(|e| e.path())).collect::<Result<_, _>>()?;
    entries.sort();
    for p in entries {
        if p.is_dir() {
            clouds_in(&p, out)?;
        } else if p.extension().is_some_and(|e| e == "json")
            && p.parent().and_then(|d| d.extension()).is_some_and(|e| e == "clouds")
        {
            out.push(p);
        }
    }
    Ok(())
}

#[derive(Default)]
struct Tally {
    records: usize,
    held_on_corner: usize,
    hits: usize,
    ceiling: usize,
}

/// How the runs ended (completed or not, final coverage), those whose corner pick hit and those
/// whose pick missed.
#[derive(Default)]
struct Outcomes {
    hit: Vec<(bool, f64)>,
    missed: Vec<(bool, f64)>,
}

/// How a run ended, from its trace beside `clouds` (`run.clouds` -> `run.jsonl`).
fn ending(clouds: &Path) -> Result<(bool, f64), Box<dyn std::error::Error>> {
    let path = clouds.with_extension("jsonl");
    let s = drape_runtime::read_trace(&path)?.summary(&path);
    Ok((s.outcome == "completed", s.coverage.map_or(0.0, |c| c[1])))
}

fn describe(runs: &[(bool, f64)]) -> String {
    let mut v: Vec<f64> = runs.iter().map(|r| r.1).collect();
    v.sort_by(f64::total_cmp);
    let median = match v.len() {
        0 => return "no runs".into(),
        n if n % 2 == 1 => v[n / 2],
        n => (v[n / 2 - 1] + v[n / 2]) / 2.0,
    };
    let flat = runs.iter().filter(|(completed, c)| *completed && *c >= FLAT).count();
    format!("{} runs, {flat} flat, median final coverage {:.0}%", v.len(), 100.0 * median)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dirs: Vec<PathBuf> = std::env::args().skip(1).map(PathBuf::from).collect();
    if dirs.is_empty() {
        return Err("give one or more folders holding `drape sim survey --clouds` output".into());
    }
    let mut files = Vec::new();
    for d in &dirs {
        clouds_in(d, &mut files).map_err(|e| format!("{}: {e}", d.display()))?;
    }
    let (mut lowest, mut corner, mut runs) = (Tally::default(), Tally::default(), Outcomes::default());
    for f in &files {
        let text = std::fs::read(f)?;
        let c: FineTuneCloud = serde_json::from_slice(&text).map_err(|e| format!("{}: {e}", f.display()))?;
        let Some(truth) = &c.truth else { continue };
        let [w, h] = truth.flat_size;
        // The vertex at each corner of the flat garment, in the order (0,0), (w,0), (w,h), (0,h):
        // neighbours in that cycle share an edge.
        let corners: Vec<[f64; 3]> = [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]]
            .iter()
            .map(|k| {
                let (i, _) = truth
                    .flat
                    .iter()
                    .enumerate()
                    .map(|(i, p)| (i, (p[0] - k[0]).powi(2) + (p[1] - k[1]).powi(2)))
                    .min_by(|a, b| a.1.total_cmp(&b.1))
                    .expect("a garment has vertices");
                truth.vertices[i]
            })
            .collect();
        match c.feature.as_str() {
            "lowest" => {
                lowest.records += 1;
                lowest.hits += usize::from(corners.iter().any(|k| dist(k, &c.picked) < NEAR));
            }
            "corner" => {
                corner.records += 1;
                let Some(holder) = c.holder else { continue };
                let Some(held) = (0..4).find(|&k| dist(&corners[k], &holder) < NEAR) else { continue };
                corner.held_on_corner += 1;
                let next = [corners[(held + 1) % 4], corners[(held + 3) % 4]];
                let hit = next.iter().any(|k| dist(k, &c.picked) < NEAR);
                corner.hits += usize::from(hit);
                let after = ending(f.parent().expect("a cloud lies in a .clouds folder"))?;
                if hit {
                    runs.hit.push(after)
                } else {
                    runs.missed.push(after)
                }
                let in_search = |p: &[f64; 3]| (0..3).all(|i| (p[i] - c.designed[i]).abs() <= c.search[i]);
                corner.ceiling += usize::from(
                    c.garment.iter().filter(|p| in_search(p)).any(|p| next.iter().any(|k| dist(k, p) < NEAR)),
                );
            }
            _ => {}
        }
    }
    let pct = |n: usize, d: usize| if d == 0 { 0.0 } else { 100.0 * n as f64 / d as f64 };
    println!("{} clouds in {} folder(s)", files.len(), dirs.len());
    println!(
        "pick lowest: {} picks, {} within {:.0} cm of a corner ({:.0}%)",
        lowest.records,
        lowest.hits,
        NEAR * 100.0,
        pct(lowest.hits, lowest.records)
    );
    println!(
        "pick corner: {} picks, {} with the other gripper on a corner; of those, {} picked a corner next to it ({:.0}%), \
         {} clouds showed one inside the search region ({:.0}%)",
        corner.records,
        corner.held_on_corner,
        corner.hits,
        pct(corner.hits, corner.held_on_corner),
        corner.ceiling,
        pct(corner.ceiling, corner.held_on_corner)
    );
    println!("runs whose corner pick hit: {}", describe(&runs.hit));
    println!("runs whose corner pick missed: {}", describe(&runs.missed));
    Ok(())
}
