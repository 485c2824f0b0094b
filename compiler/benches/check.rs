//! `cargo bench -p drape-compiler --bench check`: time of `check` per file and per 1,000 lines,
//! over the example strategies and over a generated library of 50 strategies, plus parsing and
//! formatting alone. Prints figures; asserts nothing about time.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use drape_compiler::{MemoryLoader, Options, check_with};

fn examples() -> (MemoryLoader, usize, usize) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../strategies");
    let mut files = MemoryLoader::new();
    let (mut n, mut lines) = (0, 0);
    let mut stack = vec![root.clone()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).expect("strategies/ exists").flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "drape" || x == "ron") {
                let text = std::fs::read_to_string(&p).expect("readable");
                if p.extension().is_some_and(|x| x == "drape") {
                    n += 1;
                    lines += text.lines().count();
                }
                files.insert(PathBuf::from("lib").join(p.strip_prefix(&root).expect("under root")), text);
            }
        }
    }
    (files, n, lines)
}

/// 50 strategies (every shape and configuration) in the style of the examples, over the common
/// module, so that the figure is for a complete library.
fn generated_library() -> (MemoryLoader, usize, usize) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../strategies");
    let common = std::fs::read_to_string(root.join("common.drape")).expect("common.drape");
    let mut files = MemoryLoader::new();
    let mut lines = common.lines().count();
    files.insert("lib/common.drape", common.clone());
    for (i, shape) in ["jeans", "shirt", "sweater", "towel", "tshirt"].iter().enumerate() {
        for n in 1..=10 {
            let dy = 5 + n;
            let dz = 30 + 2 * n + i;
            let text = format!(
                "//! {shape}, known configuration {n} (generated for the benchmark).\n\n\
                 use common::{{lift, reach, clear, nearest, lay_down}}\n\n\
                 /// Grasp the lowest point, regrasp, level, stretch and lay flat.\n\
                 strategy {shape}/{n} {{\n\
                 \x20   start right holds at lift\n\
                 \x20   grasp left at right + (5 cm, {dy} cm, -{dz} cm) pointing right\n\
                 \x20       approach from left by reach\n\
                 \x20       retreat up by clear\n\
                 \x20       fine_tune nearest\n\
                 \x20   release right\n\
                 \x20   move left to lift + (0, 15 cm, 0) pointing down\n\
                 \x20   grasp right at left + (0, -25 cm, -30 cm) pointing left approach from right by reach\n\
                 \x20   move right to left + (0, -25 cm, 0) pointing down\n\
                 \x20   wait 200 ms\n\
                 \x20   stretch to 50 cm along y at 5 cm/s\n\
                 \x20   do lay_down\n\
                 }}\n"
            );
            lines += text.lines().count();
            files.insert(format!("lib/{shape}/{n}.drape"), text);
        }
    }
    (files, 51, lines)
}

fn time<F: FnMut()>(mut f: F) -> Duration {
    // Warm up, then repeat for at least half a second.
    f();
    let start = Instant::now();
    let mut runs = 0u32;
    while start.elapsed() < Duration::from_millis(500) || runs < 5 {
        f();
        runs += 1;
    }
    start.elapsed() / runs
}

fn report(name: &str, files: &MemoryLoader, n: usize, lines: usize, complete: bool) {
    let options = Options { require_complete: complete, ..Options::default() };
    let r = check_with(files, &["lib".into()], &options);
    assert!(!r.has_errors(), "{name}: {:?}", r.diagnostics);
    let t = time(|| {
        let r = check_with(files, &["lib".into()], &options);
        std::hint::black_box(r);
    });
    let ms = t.as_secs_f64() * 1e3;
    println!(
        "{name}: {n} files, {lines} lines, {} strategies: {ms:.2} ms per check, {:.3} ms per file, {:.2} ms per 1,000 lines",
        r.strategies.len(),
        ms / n as f64,
        ms / lines as f64 * 1000.0
    );
}

fn main() {
    let (files, n, lines) = examples();
    report("examples (strategies/)", &files, n, lines, false);
    let (files, n, lines) = generated_library();
    report("generated library (50 strategies)", &files, n, lines, true);

    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../strategies/common.drape"))
        .expect("common");
    let lines = text.lines().count();
    let parse = time(|| {
        std::hint::black_box(drape_grammar::parse(&text).expect("parses"));
    });
    let fmt = time(|| {
        std::hint::black_box(drape_grammar::format(&text).expect("formats"));
    });
    let broken = text.replace("advance 50 cm", "advance 50 cm )");
    let error = time(|| {
        std::hint::black_box(drape_grammar::parse(&broken).expect_err("broken"));
    });
    println!(
        "common.drape ({lines} lines): parse {:.3} ms, format {:.3} ms, parse error {:.3} ms",
        parse.as_secs_f64() * 1e3,
        fmt.as_secs_f64() * 1e3,
        error.as_secs_f64() * 1e3
    );
}
