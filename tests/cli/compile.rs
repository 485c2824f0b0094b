//! `drape compile`, `drape export csv`, `drape render`, `drape import thesis-csv` and the
//! kinematic part of `drape check`, end to end.

use super::support::{code, drape_in as drape, repo, text};

#[test]
fn compile_export_render_the_library() {
    let out = tempfile::tempdir().unwrap();
    let dir = out.path().to_str().unwrap();
    let o = drape(&["compile", "strategies", "-o", dir], &repo());
    assert_eq!(code(&o), 0, "{}", text(&o));
    let t = text(&o);
    assert!(t.contains("towel-3.plan.ron") && t.contains("% of the thesis's 192.6 s"), "{t}");
    let plan = out.path().join("towel-3.plan.ron");
    assert!(plan.is_file());
    let csv = out.path().join("towel-3.csv");
    let o = drape(&["export", "csv", plan.to_str().unwrap(), "-o", csv.to_str().unwrap()], &repo());
    assert_eq!(code(&o), 0, "{}", text(&o));
    let body = std::fs::read_to_string(&csv).unwrap();
    assert!(body.starts_with("step,r_position_x"));
    assert!(body.contains(",w_l_c") && body.contains(",w_r_o_l_o"), "{body}");
    let svg = out.path().join("towel-3.svg");
    let o = drape(&["render", plan.to_str().unwrap(), "-o", svg.to_str().unwrap()], &repo());
    assert_eq!(code(&o), 0, "{}", text(&o));
    let pic = std::fs::read_to_string(&svg).unwrap();
    assert!(pic.starts_with("<svg") && pic.contains("polyline") && pic.contains("towel/3"));
    // A corrupt plan is refused with a clear message, not a panic.
    std::fs::write(&plan, "(schema: 1, header: (").unwrap();
    let o = drape(&["render", plan.to_str().unwrap(), "-o", svg.to_str().unwrap()], &repo());
    assert_eq!(code(&o), 2);
    assert!(text(&o).contains("corrupt") && text(&o).contains("recompile"), "{}", text(&o));
}

#[test]
fn check_runs_the_kinematic_checks_unless_told_not_to() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("far.drape");
    std::fs::write(
        &f,
        "home left = (75 cm, 60 cm, 5 cm) pointing down
strategy towel/3 {
    start right holds at (55 cm, 1 cm, 40 cm) pointing down
    grasp left at (1.6 m, 20 cm, 0) pointing down
    release right
    move left to (60 cm, 20 cm, -21 cm)
    release left
}
",
    )
    .unwrap();
    let o = drape(&["check", f.to_str().unwrap()], dir.path());
    assert_eq!(code(&o), 1, "{}", text(&o));
    assert!(text(&o).contains("E0401") && text(&o).contains("439.4 mm"), "{}", text(&o));
    // The JSON carries what IK measured, typed, beside the message.
    let o = drape(&["check", "--format", "json", f.to_str().unwrap()], dir.path());
    assert_eq!(code(&o), 1, "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    let unreachable = v["diagnostics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|d| d["code"] == "E0401")
        .unwrap_or_else(|| panic!("an E0401 in {v}"));
    let data = &unreachable["data"];
    assert_eq!(data["kind"], "unreachable", "{unreachable}");
    assert_eq!(data["arm"], "left", "{unreachable}");
    let mm = data["position_error_mm"].as_f64().unwrap();
    assert!((mm - 439.4).abs() < 0.05, "{unreachable}");
    assert!(data["rotation_error_deg"].as_f64().is_some_and(|d| d >= 0.0), "{unreachable}");
    assert!(data["joints_at_limits"].is_array(), "{unreachable}");
    let o = drape(&["check", "--no-kinematics", f.to_str().unwrap()], dir.path());
    assert_eq!(code(&o), 0, "{}", text(&o));
    let o = drape(&["compile", f.to_str().unwrap(), "-o", dir.path().join("plans").to_str().unwrap()], dir.path());
    assert_eq!(code(&o), 1);
    assert!(!dir.path().join("plans/towel-3.plan.ron").exists(), "no plan for a strategy with errors");
}

#[test]
fn import_the_authors_towel() {
    let Some(shared) = super::support::shared() else { return };
    let towel = shared.join("thesis-data/strategies/towel");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("towel-1.drape");
    let args = ["import", "thesis-csv", towel.to_str().unwrap(), "--shape", "towel", "--configuration", "1", "-o"];
    let o = drape(&[&args[..], &[out.to_str().unwrap()]].concat(), &repo());
    assert_eq!(code(&o), 0, "{}", text(&o));
    assert!(text(&o).contains("W0501"), "the authors' quaternions are normalised with a warning");
    let strategy = std::fs::read_to_string(&out).unwrap();
    assert!(strategy.contains("strategy towel/1") && strategy.contains("grasp left at"), "{strategy}");
    let o = drape(&["check", "--no-kinematics", out.to_str().unwrap()], &repo());
    assert_eq!(code(&o), 0, "{}", text(&o));
    let o = drape(
        &["import", "thesis-csv", dir.path().to_str().unwrap(), "--shape", "towel", "--configuration", "1", "-o", "x"],
        &repo(),
    );
    assert_eq!(code(&o), 2, "a folder without stage files");
    let o = drape(
        &[&args[..2], &[towel.to_str().unwrap(), "--shape", "scarf", "--configuration", "1", "-o", "x"]].concat(),
        &repo(),
    );
    assert_eq!(code(&o), 2);
}
