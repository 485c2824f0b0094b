//! `cargo bench -p drape-compiler --bench kinematics`: `drape check` with the kinematic checks
//! (front end, lowering, IK, collisions, envelopes) on the repository's strategies and on a
//! library of 50 (the repository's, with copies of a strategy of the same shape for the pairs it
//! does not have yet).
//! Prints the median wall time and where the time goes; asserts nothing about time.

use std::path::{Path, PathBuf};
use std::time::Instant;

use drape_compiler::{MemoryLoader, Options, Stats, Target, check_with, compile_report};

/// The repository's library; with `fill`, every pair it has no strategy for gets a copy of one of
/// the same shape, renamed, so that all 50 pairs are checked.
fn library(fill: bool) -> (MemoryLoader, usize) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../strategies");
    let mut files = MemoryLoader::new();
    files.insert("lib/common.drape", std::fs::read_to_string(root.join("common.drape")).expect("common.drape"));
    let mut count = 0;
    for shape in ["jeans", "shirt", "sweater", "towel", "tshirt"] {
        let have: Vec<(u8, String)> = (1..=10u8)
            .filter_map(|n| std::fs::read_to_string(root.join(format!("{shape}/{n}.drape"))).ok().map(|t| (n, t)))
            .collect();
        let (first, text) = have.first().cloned().expect("every shape has a strategy");
        for c in 1..=10u8 {
            match have.iter().find(|(n, _)| *n == c) {
                Some((_, t)) => files.insert(format!("lib/{shape}/{c}.drape"), t.clone()),
                None if fill => files.insert(
                    format!("lib/{shape}/{c}.drape"),
                    text.replace(&format!("strategy {shape}/{first} "), &format!("strategy {shape}/{c} ")),
                ),
                None => continue,
            };
            count += 1;
        }
    }
    (files, count)
}

fn run(files: &MemoryLoader, target: &Target) -> (f64, Stats, usize) {
    let options = Options { workcell: Some(target.workcell.clone()), ..Options::default() };
    let t0 = Instant::now();
    let report = check_with(files, &[PathBuf::from("lib")], &options);
    let front = t0.elapsed().as_secs_f64();
    let c = compile_report(report, &options, target, front);
    assert!(!c.report.has_errors(), "the benchmark library must compile");
    (t0.elapsed().as_secs_f64(), c.stats, c.plans.len())
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let target = Target::builtin();
    println!("rayon threads: {}", rayon::current_num_threads());
    for fill in [false, true] {
        let (files, count) = library(fill);
        let name =
            if fill { "50 strategies (the library, filled up)".to_string() } else { format!("strategies/ ({count})") };
        run(&files, &target);
        let mut walls = Vec::new();
        let mut last = None;
        for _ in 0..9 {
            let (w, s, n) = run(&files, &target);
            walls.push(w);
            last = Some((s, n));
        }
        let (s, n) = last.expect("ran");
        println!(
            "{name}: {n} plans, median {:.1} ms wall (min {:.1}, max {:.1})",
            median(walls.clone()) * 1e3,
            walls.iter().copied().fold(f64::INFINITY, f64::min) * 1e3,
            walls.iter().copied().fold(0.0, f64::max) * 1e3
        );
        println!(
            "  front end (parse, names, units, gripper rules) {:.1} ms wall; back end {:.1} ms wall",
            s.front_end * 1e3,
            s.back_end * 1e3
        );
        println!(
            "  back-end CPU summed over threads: IK {:.1} ms ({} solves), collisions {:.1} ms ({} checks), \
             envelopes {:.1} ms (their IK and collisions); {} waypoints",
            s.ik * 1e3,
            s.ik_solves,
            s.collision * 1e3,
            s.collision_checks,
            s.envelopes * 1e3,
            s.waypoints
        );
    }
}
