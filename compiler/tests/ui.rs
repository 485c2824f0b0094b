//! Golden UI tests: every `tests/ui/<code>-<name>.drape` file (or `tests/ui/<code>-<name>/` folder,
//! for cases with several files) is checked, and its rendered diagnostics (no colours, 100
//! columns) must equal `<same name>.stderr` beside it. `DRAPE_BLESS=1` rewrites the `.stderr`
//! files. Every code of the registry needs at least one case, and each case must produce the
//! code its name starts with.
//!
//! A line `// ui: require-complete` in a case (in any file of a folder case) checks it with
//! `--require-complete`. Cases of the kinematics codes (`E04xx`, `W04xx`) are compiled against
//! the built-in Baxter and thesis lab (the back end's diagnostics included); cases of the thesis
//! CSV codes (`E05xx`, `W05xx`) are folders of `designing_stage_N.csv` files, imported as
//! `towel/1`. Cases of the plan-file codes are folders with a strategy and a `plan-edits` file: the
//! strategy is compiled against the built-in Baxter, its plan edited as the file says (one
//! `JSON-POINTER = JSON-VALUE` a line; `reseal` recomputes the digest afterwards, as a forger
//! would), written and read back, and verified; the faults are rendered at the steps' source.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use drape_compiler::{Options, Target, check, compile};
use drape_grammar::diagnostics::{Code, HumanRenderer};

fn ui_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/ui")
}

fn cases() -> Vec<PathBuf> {
    let dir = ui_dir();
    let mut out: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.is_dir() || p.extension().is_some_and(|e| e == "drape"))
        .collect();
    out.sort();
    out
}

fn wants_complete(case: &Path) -> bool {
    let files: Vec<PathBuf> = if case.is_dir() { walk(case) } else { vec![case.to_path_buf()] };
    files
        .iter()
        .any(|f| std::fs::read(f).is_ok_and(|b| String::from_utf8_lossy(&b).contains("// ui: require-complete")))
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

/// The rendered output for one case and the codes it produced.
fn render(case: &Path) -> (String, Vec<Code>) {
    let root = ui_dir().canonicalize().expect("tests/ui exists");
    let case = root.join(case.file_name().expect("a name"));
    let options =
        Options { require_complete: wants_complete(&case), display_root: Some(root.clone()), ..Options::default() };
    let name = case.file_name().expect("a name").to_string_lossy().into_owned();
    let range = name.get(1..3).unwrap_or("");
    let renderer = HumanRenderer::plain();
    if case.join("plan-edits").is_file() {
        return render_plan_case(&case, &options, &renderer);
    }
    if range == "05" {
        let shape = drape_core::Shape::Towel;
        let configuration = drape_core::Configuration::new(1).expect("1 is a configuration");
        let imported = drape_compiler::thesis_csv::import_dir(&case, shape, configuration).expect("an import case");
        let mut out = String::new();
        for d in &imported.diagnostics {
            out.push_str(&renderer.render(d, &imported.sources));
        }
        let rows: usize = imported.stages.iter().map(Vec::len).sum();
        let _ = writeln!(out, "-- {} diagnostic(s), {rows} row(s) imported", imported.diagnostics.len());
        return (out, imported.diagnostics.iter().map(|d| d.code).collect());
    }
    let report =
        if range == "04" { compile(&[case], &options, &Target::builtin()).report } else { check(&[case], &options) };
    let mut out = String::new();
    for d in &report.diagnostics {
        out.push_str(&renderer.render(d, &report.sources));
    }
    for p in &report.io_problems {
        let _ = writeln!(out, "I/O problem: {}", p.message.replace(&format!("{}/", root.display()), ""));
    }
    let _ = writeln!(
        out,
        "-- {} error(s), {} warning(s), {} strategies passed",
        report.errors(),
        report.warnings(),
        report.strategies.len()
    );
    (out, report.diagnostics.iter().map(|d| d.code).collect())
}

/// A plan-file case: compile, edit, write, read, verify, render.
fn render_plan_case(case: &Path, options: &Options, renderer: &HumanRenderer) -> (String, Vec<Code>) {
    use drape_compiler::plan::Plan;
    use drape_grammar::Span;
    use drape_grammar::diagnostics::Diagnostic;
    let target = Target::builtin();
    let c = compile(&[case.to_path_buf()], options, &target);
    assert!(!c.report.has_errors(), "{}: the strategy of a plan case must compile", case.display());
    let plan = c.plans.first().expect("a plan").clone();
    let edits = std::fs::read_to_string(case.join("plan-edits")).expect("plan-edits");
    let mut json = serde_json::to_value(&plan).expect("plans are JSON");
    let mut reseal = false;
    for line in edits.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with('#')) {
        if line == "reseal" {
            reseal = true;
            continue;
        }
        let (pointer, value) = line.split_once(" = ").expect("POINTER = VALUE");
        let slot = json.pointer_mut(pointer).unwrap_or_else(|| panic!("{}: no {pointer} in the plan", case.display()));
        *slot = serde_json::from_str(value).expect("a JSON value");
    }
    let mut edited: Plan = serde_json::from_value(json).expect("still a plan");
    if reseal {
        edited.seal();
    }
    let read = Plan::from_ron(&edited.to_ron(), Path::new("edited.plan.ron")).expect("the edited plan parses");
    let faults = match drape_compiler::verify::check(&read, &target, &Default::default()) {
        Ok(()) => return ("-- the edited plan verifies\n".to_string(), Vec::new()),
        Err(f) => f,
    };
    let sources = &c.report.sources;
    let mut out = String::new();
    let mut codes = Vec::new();
    for f in &faults.faults {
        let mut d = Diagnostic::new(f.code(), f.to_string())
            .with_help("recompile it with `drape compile`; never edit plan files by hand");
        let span = f.step.and_then(|s| read.steps.get(s)).map(|s| &s.span);
        if let Some(span) = span
            && let Some(file) = sources.find(&span.file)
            && let Some(src) = sources.get(file)
            && let (Some(a), Some(b)) = (src.line_start(span.line as usize), src.line_start(span.end_line as usize))
        {
            let start = a + span.column.saturating_sub(1) as usize;
            let end = (b + span.end_column.saturating_sub(1) as usize).max(start);
            d = d.with_primary(file, Span::new(start, end.min(src.text().len())), "this step");
        }
        codes.push(d.code);
        out.push_str(&renderer.render(&d, sources));
    }
    let _ = writeln!(out, "-- {} fault(s), {} more", faults.faults.len(), faults.more);
    // Digests and hashes change with every compiler change: not part of the expected text.
    (scrub_hashes(&out), codes)
}

/// Replaces runs of 12 or more hex digits by `<hash>`.
fn scrub_hashes(text: &str) -> String {
    let mut out = String::new();
    let mut run = String::new();
    for ch in text.chars().chain(std::iter::once(' ')) {
        if ch.is_ascii_hexdigit() {
            run.push(ch);
            continue;
        }
        if run.len() >= 12 {
            out.push_str("<hash>");
        } else {
            out.push_str(&run);
        }
        run.clear();
        out.push(ch);
    }
    out.pop();
    out
}

fn expected_path(case: &Path) -> PathBuf {
    let name = case.file_name().expect("a name").to_string_lossy().into_owned();
    let stem = name.strip_suffix(".drape").unwrap_or(&name).to_string();
    case.with_file_name(format!("{stem}.stderr"))
}

#[test]
fn golden_ui_tests() {
    let bless = std::env::var_os("DRAPE_BLESS").is_some_and(|v| v != "0");
    let mut failures = Vec::new();
    for case in cases() {
        let (actual, codes) = render(&case);
        let name = case.file_name().expect("a name").to_string_lossy().into_owned();
        let id = &name[..name.len().min(5)];
        if let Some(code) = Code::lookup(id)
            && !codes.contains(&code)
        {
            failures.push(format!("{name}: does not produce {id} (it produced {codes:?})"));
        }
        let expected_file = expected_path(&case);
        if bless {
            std::fs::write(&expected_file, &actual).expect("write .stderr");
            continue;
        }
        match std::fs::read_to_string(&expected_file) {
            Ok(expected) if expected == actual => {}
            Ok(expected) => failures.push(format!(
                "{name}: output differs from {}\n--- expected\n{expected}\n--- actual\n{actual}",
                expected_file.display()
            )),
            Err(_) => {
                failures.push(format!("{name}: no {} (run with DRAPE_BLESS=1)\n{actual}", expected_file.display()))
            }
        }
    }
    assert!(failures.is_empty(), "{} UI test(s) failed:\n\n{}", failures.len(), failures.join("\n\n"));
}

#[test]
fn every_code_has_a_ui_test() {
    let names: Vec<String> =
        cases().iter().map(|c| c.file_name().expect("a name").to_string_lossy().into_owned()).collect();
    let missing: Vec<String> = Code::ALL
        .iter()
        .filter(|c| !names.iter().any(|n| n.starts_with(&format!("{}-", c.id()))))
        .map(|c| format!("{} ({}): add tests/ui/{}-{}.drape", c.id(), c.name(), c.id(), c.name()))
        .collect();
    assert!(missing.is_empty(), "codes without a UI test:\n{}", missing.join("\n"));
    for n in &names {
        let id = &n[..n.len().min(5)];
        assert!(Code::lookup(id).is_some(), "{n}: a UI test must start with a registry code");
    }
}
