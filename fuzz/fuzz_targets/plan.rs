//! The plan loader and verifier on hostile input. The first byte picks the mode:
//!
//! - even: the rest is a plan file (RON); reading it and verifying it never panics, and its
//!   refusal renders;
//! - odd: the rest is a list of edits of a real compiled plan (a small strategy with a fine-tuned
//!   grasp, so that one verification is quick; a number index and a value, 10 bytes each; the
//!   last byte's low bit says whether the digest is recomputed). An edited plan with its old
//!   digest is always refused.
#![no_main]

use std::path::Path;
use std::sync::OnceLock;

use drape_compiler::plan::Plan;
use drape_compiler::{BackendOptions, Options, Target};
use libfuzzer_sys::fuzz_target;

/// One fine-tuned grasp (a 2 cm envelope: 33 verified samples), a release, a move, a release.
const STRATEGY: &str = "home left = (75 cm, 60 cm, 5 cm) pointing down
strategy towel/3 {
    start right holds at (55 cm, 1 cm, 40 cm) pointing down
    grasp left at (60 cm, 20 cm, -10 cm) pointing down fine_tune search 2 cm
    release right
    move left to (60 cm, 20 cm, -21 cm)
    release left
}
";

fn target() -> &'static Target {
    static T: OnceLock<Target> = OnceLock::new();
    T.get_or_init(Target::builtin)
}

/// [`STRATEGY`] compiled against the built-in target, and the JSON pointers of its numbers.
fn compiled() -> &'static (Plan, Vec<String>) {
    static P: OnceLock<(Plan, Vec<String>)> = OnceLock::new();
    P.get_or_init(|| {
        let mut files = drape_compiler::MemoryLoader::new();
        files.insert("lib/towel/3.drape", STRATEGY);
        let options = Options { workcell: Some(target().workcell.clone()), ..Options::default() };
        let report = drape_compiler::check_with(&files, &["lib".into()], &options);
        let c = drape_compiler::compile_report(report, &options, target(), 0.0);
        let plan = c.plans.into_iter().next().expect("the strategy compiles");
        let mut pointers = Vec::new();
        fn walk(v: &serde_json::Value, at: String, out: &mut Vec<String>) {
            match v {
                serde_json::Value::Number(_) => out.push(at),
                serde_json::Value::Array(a) => a.iter().enumerate().for_each(|(i, x)| walk(x, format!("{at}/{i}"), out)),
                serde_json::Value::Object(o) => o.iter().for_each(|(k, x)| walk(x, format!("{at}/{k}"), out)),
                _ => {}
            }
        }
        walk(&serde_json::to_value(&plan).unwrap(), String::new(), &mut pointers);
        (plan, pointers)
    })
}

fn verify(plan: &Plan) -> bool {
    match drape_compiler::verify::check(plan, target(), &BackendOptions::default()) {
        Ok(()) => true,
        Err(f) => {
            let _ = f.to_string();
            let _ = f.details();
            false
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else { return };
    if mode % 2 == 0 {
        let Ok(text) = std::str::from_utf8(rest) else { return };
        let Ok(plan) = Plan::from_ron(text, Path::new("fuzz.plan.ron")) else { return };
        let _ = plan.to_ron();
        let _ = drape_compiler::export_csv(&plan);
        let _ = drape_compiler::render::plan_svg(&plan, &target().workcell);
        let _ = verify(&plan);
        return;
    }
    let (plan, pointers) = compiled();
    let mut json = serde_json::to_value(plan).unwrap();
    for edit in rest.chunks_exact(10) {
        let which = u16::from_le_bytes([edit[0], edit[1]]) as usize % pointers.len();
        let value = f64::from_le_bytes(edit[2..10].try_into().unwrap());
        if let Some(v) = json.pointer_mut(&pointers[which]) {
            *v = serde_json::json!(value);
        }
    }
    let Ok(mut edited) = serde_json::from_value::<Plan>(json) else { return };
    let reseal = rest.last().is_some_and(|b| b & 1 == 1);
    if reseal {
        edited.seal();
    }
    let Ok(read) = Plan::from_ron(&edited.to_ron(), Path::new("edited.plan.ron")) else { return };
    if verify(&read) && !reseal {
        assert!(read == *plan, "an edited plan was accepted with its old digest");
    }
});
