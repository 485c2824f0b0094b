//! `cargo bench -p drape-compiler --bench kinematics`: `drape check` with the kinematic checks
//! (front end, lowering, IK, collisions, envelopes) on the repository's strategies and on a
//! library of 50 strategies (the five examples, each under all ten configuration numbers).
//! Prints the median wall time and where the time goes; asserts nothing about time.

use std::path::{Path, PathBuf};
use std::time::Instant;

use drape_compiler::{MemoryLoader, Options, Stats, Target, check_with, compile_report};

fn library(copies: u8) -> MemoryLoader {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../strategies");
    let mut files = MemoryLoader::new();
    files.insert("lib/common.drape", std::fs::read_to_string(root.join("common.drape")).expect("common.drape"));
    for (shape, n) in [("jeans", 2), ("shirt", 5), ("sweater", 8), ("towel", 3), ("tshirt", 1)] {
        let text = std::fs::read_to_string(root.join(format!("{shape}/{n}.drape"))).expect("an example");
        for c in 1..=copies {
            let c = if copies == 1 { n } else { c };
            let variant = text.replace(&format!("strategy {shape}/{n} "), &format!("strategy {shape}/{c} "));
            files.insert(format!("lib/{shape}/{c}.drape"), variant);
        }
    }
    files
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
    for (name, copies) in [("strategies/ (5 examples)", 1u8), ("50 strategies (5 examples x 10)", 10)] {
        let files = library(copies);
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
