//! The whole front end on a small library: a module and a strategy file made from the input
//! (split at the first NUL byte, if any), next to a fixed common module. Never panics.
#![no_main]

use libfuzzer_sys::fuzz_target;

const COMMON: &str = include_str!("../../strategies/common.drape");

fuzz_target!(|data: &[u8]| {
    let (strategy, module) = match data.iter().position(|&b| b == 0) {
        Some(i) => (&data[..i], &data[i + 1..]),
        None => (data, &b""[..]),
    };
    let mut files = drape_compiler::MemoryLoader::new();
    files.insert("lib/common.drape", COMMON).insert("lib/towel/3.drape", strategy).insert("lib/extra.drape", module);
    let report = drape_compiler::check_with(&files, &["lib".into()], &drape_compiler::Options::default());
    let renderer = drape_grammar::diagnostics::HumanRenderer::plain();
    for d in &report.diagnostics {
        let _ = renderer.render(d, &report.sources);
        let _ = drape_grammar::diagnostics::github_annotation(d, &report.sources);
    }
    let _ = drape_grammar::diagnostics::json_report(&report.diagnostics, &report.sources, report.files());
    // Only error-free strategies have an IR, and every IR number is finite.
    for s in &report.strategies {
        for step in &s.steps {
            for arm in [step.after.left, step.after.right] {
                assert!(arm.pose.position.iter().all(|x| x.is_finite()), "{:?}", s.id);
            }
        }
    }
});
