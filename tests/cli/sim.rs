//! `drape sim ...` end to end.

use std::process::Command;

fn drape(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_drape")).args(args).output().expect("drape runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn segments_are_exported_as_json_and_as_a_table() {
    let (code, stdout, stderr) = drape(&["sim", "segments", "--shape", "tshirt", "--format", "json"]);
    assert_eq!(code, 0, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let segs = v["segments"].as_array().unwrap();
    assert_eq!(segs.len(), 10);
    assert_eq!(segs[0]["configuration"], 1);
    assert_eq!(segs[0]["name"], "left-sleeve");
    let [w, h] = [v["flat_size"][0].as_f64().unwrap(), v["flat_size"][1].as_f64().unwrap()];
    for s in segs {
        let (u, vv) = (s["centre"][0].as_f64().unwrap(), s["centre"][1].as_f64().unwrap());
        assert!((0.0..=w).contains(&u) && (0.0..=h).contains(&vv));
    }
    let (code, stdout, _) = drape(&["sim", "segments", "--shape", "towel"]);
    assert_eq!(code, 0);
    assert!(stdout.contains("bottom-right"), "{stdout}");
}

#[test]
fn hang_prints_the_issue_object_and_writes_the_depth_image() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("depth.png");
    let png_arg = png.to_str().unwrap();
    let (code, stdout, stderr) = drape(&[
        "sim",
        "hang",
        "--shape",
        "towel",
        "--configuration",
        "2",
        "--instance",
        "4",
        "--seed",
        "3",
        "--depth-png",
        png_arg,
        "--format",
        "json",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["shape"], "towel");
    assert_eq!(v["configuration"], 2);
    assert_eq!(v["instance"], 4);
    for key in ["flat_size", "grasp_flat"] {
        assert_eq!(v[key].as_array().unwrap().len(), 2, "{key}");
    }
    for key in ["grasp", "lowest_point"] {
        assert_eq!(v[key].as_array().unwrap().len(), 3, "{key}");
    }
    let (flat_w, flat_h) = (v["flat_size"][0].as_f64().unwrap(), v["flat_size"][1].as_f64().unwrap());
    assert!((flat_w - 0.3).abs() < 1e-9 && (flat_h - 0.5).abs() < 1e-9);
    assert!(v["max_stretch"].as_f64().unwrap() >= 1.0);
    assert!(v["settled"].is_boolean());
    assert!(v["vertices"].as_u64().unwrap() > 100);
    let grasp_z = v["grasp"][2].as_f64().unwrap();
    let low_z = v["lowest_point"][2].as_f64().unwrap();
    assert!(grasp_z - low_z > 0.3, "the towel hangs below the gripper");
    // A 640x480 16-bit grayscale PNG (IHDR: width, height, bit depth 16, colour type 0).
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), 640);
    assert_eq!(u32::from_be_bytes(bytes[20..24].try_into().unwrap()), 480);
    assert_eq!((bytes[24], bytes[25]), (16, 0));
    // Same seed, same answer.
    let (_, again, _) = drape(&[
        "sim",
        "hang",
        "--shape",
        "towel",
        "--configuration",
        "2",
        "--instance",
        "4",
        "--seed",
        "3",
        "--format",
        "json",
    ]);
    assert_eq!(again, stdout);
}

#[test]
fn bad_input_is_a_usage_error_not_a_panic() {
    let (code, _, stderr) = drape(&["sim", "hang", "--shape", "towel", "--configuration", "11"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("1 to 10"), "{stderr}");
    let (code, _, stderr) = drape(&["sim", "segments", "--shape", "towel", "--instance", "9"]);
    assert_eq!(code, 2);
    assert!(stderr.contains("instances 1 to 4"), "{stderr}");
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("bad.json");
    std::fs::write(&script, "{\"right\": [{\"t\": 0, \"pose\": 3}]}").unwrap();
    let (code, _, stderr) =
        drape(&["sim", "script", script.to_str().unwrap(), "--shape", "towel", "--configuration", "1"]);
    assert_eq!(code, 2);
    assert!(stderr.contains("GripperScript"), "{stderr}");
}

#[test]
fn sim_run_executes_a_compiled_plan_and_reports_coverage() {
    let dir = tempfile::tempdir().unwrap();
    let strategies = concat!(env!("CARGO_MANIFEST_DIR"), "/strategies");
    let plans = dir.path().join("plans");
    let (code, _, stderr) = drape(&["compile", strategies, "-o", plans.to_str().unwrap()]);
    assert_eq!(code, 0, "{stderr}");
    let plan = plans.join("towel-3.plan.ron");
    let trace = dir.path().join("run.jsonl");
    let frames = dir.path().join("frames");
    let (code, stdout, stderr) = drape(&[
        "sim",
        "run",
        plan.to_str().unwrap(),
        "--garment",
        "random:1000",
        "--trace",
        trace.to_str().unwrap(),
        "--frames",
        frames.to_str().unwrap(),
        "--clouds",
        "--format",
        "json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("{e}: {stdout}\n{stderr}"));
    assert_eq!((v["backend"].as_str(), v["perception"].as_str()), (Some("sim"), Some("oracle")));
    assert_eq!((v["shape"].as_str(), v["configuration"].as_u64()), (Some("towel"), Some(3)));
    assert_eq!(v["garment"], "random:1000");
    assert!(v["dropped"].is_boolean());
    // Whether the library's towel/3 flattens this garment is the survey's business; the run either
    // completes (exit 0) or stops safely (exit 3).
    let outcome = v["outcome"].as_str().unwrap();
    assert_eq!(code, if outcome == "completed" { 0 } else { 3 }, "{stdout}\n{stderr}");
    let after = v["coverage_after"].as_f64().unwrap();
    assert!((0.0..=1.05).contains(&after), "{stdout}");
    assert!(trace.is_file());
    // The pictures: the crumpled garment first, one per step done, the end; a sheet and a GIF.
    let names: Vec<String> =
        std::fs::read_dir(&frames).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    for name in ["000-crumpled.png", "001-lifted.png", "002-start.png", "contact-sheet.png", "run.gif"] {
        assert!(names.iter().any(|n| n == name), "{name} missing from {names:?}");
    }
    assert!(names.iter().any(|n| n.ends_with("-settled.png")), "{names:?}");
    assert!(stderr.contains("frames: "), "{stderr}");
    // The clouds beside the trace: one per measured fine-tune, each with the point its feature
    // picked among the garment points and the simulator's truth; the trace says where each went.
    let clouds = dir.path().join("run.clouds");
    let mut names: Vec<String> =
        std::fs::read_dir(&clouds).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    assert!(!names.is_empty() && names.iter().all(|n| n.starts_with("step-") && n.ends_with(".json")), "{names:?}");
    let text = std::fs::read_to_string(&trace).unwrap();
    for name in &names {
        let c: serde_json::Value = serde_json::from_slice(&std::fs::read(clouds.join(name)).unwrap()).unwrap();
        let garment = c["garment"].as_array().unwrap();
        assert!(garment.len() > 100, "{name}: {} garment points", garment.len());
        assert!(garment.contains(&c["picked"]), "{name}: the pick is one of the garment points");
        assert!(["lowest", "corner"].contains(&c["feature"].as_str().unwrap()), "{name}: {}", c["feature"]);
        let truth = &c["truth"];
        assert_eq!(truth["vertices"].as_array().unwrap().len(), truth["flat"].as_array().unwrap().len());
        assert!(text.contains(&format!("its cloud is in {}", clouds.join(name).display())), "{name}");
    }
    assert!(stderr.contains("clouds: "), "{stderr}");
    // Only the simulator knows where the garment is.
    let (code, _, stderr) = drape(&["run", "--backend", "csv", "--shape", "towel", "--configuration", "3", "--clouds"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("--clouds is for `--backend sim`"), "{stderr}");
    // A plan that is not there is a usage error, not a panic.
    let (code, _, stderr) = drape(&["sim", "run", dir.path().join("none.plan.ron").to_str().unwrap()]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("none.plan.ron"), "{stderr}");
}

/// `drape sim design` measures the atlas, writes a strategy per configuration that `drape check`
/// proves reachable, keeps what exists, and re-renders saved drafts without simulating.
#[test]
fn design_drafts_strategies_that_check() {
    let dir = tempfile::tempdir().unwrap();
    let lib = dir.path();
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("strategies");
    for f in ["common.drape", "workcell.ron"] {
        std::fs::copy(repo.join(f), lib.join(f)).unwrap();
    }
    // The robot description the workcell names, wherever the copy is.
    let robot = repo.join("../robot/baxter.ron").canonicalize().unwrap();
    let cell = std::fs::read_to_string(lib.join("workcell.ron")).unwrap();
    std::fs::write(lib.join("workcell.ron"), cell.replace("../robot/baxter.ron", &robot.display().to_string()))
        .unwrap();
    let json = lib.join("drafts.json");
    // The library's own draft of towel/9 (the four instances, seed 1): deterministic.
    let (code, stdout, stderr) =
        drape(&["sim", "design", "--shape", "towel", "--configuration", "9", "--format", "json"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stderr.contains("atlas towel/9 (bottom-left)"), "progress is reported: {stderr}");
    std::fs::write(&json, &stdout).unwrap();
    let drafts: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let d = &drafts[0];
    assert_eq!(d["configuration"], 9);
    assert_eq!(d["runs"], 4);
    // Hanging by the bottom-left segment, the lowest point is a far corner, well below the gripper.
    let second = d["second"][0].as_str().unwrap();
    assert!(second.starts_with("top-"), "{d}");
    assert!(d["lowest"]["mean"][2].as_f64().unwrap() < -0.3, "{d}");
    // The third grasp is the other end of the same edge: the towel's width apart.
    assert_eq!(d["third"].as_str().unwrap(), if second == "top-left" { "top-right" } else { "top-left" });
    assert!((d["span"].as_f64().unwrap() - 0.40).abs() < 0.05, "{d}");

    let lib_arg = lib.to_str().unwrap();
    let json_arg = json.to_str().unwrap();
    let (code, stdout, stderr) =
        drape(&["sim", "design", "--shape", "towel", "--configuration", "9", "--drafts", json_arg, "--out", lib_arg]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("towel/9.drape"), "{stdout}");
    let text = std::fs::read_to_string(lib.join("towel/9.drape")).unwrap();
    assert!(text.contains("strategy towel/9 {") && text.contains("do lay_down"), "{text}");
    assert!(text.lines().all(|l| l.len() <= 100), "{text}");
    let (code, _, stderr) = drape(&["check", lib_arg]);
    assert_eq!(code, 0, "the draft passes the kinematic check:\n{stderr}\n{text}");

    // An existing strategy is kept unless --force.
    std::fs::write(lib.join("towel/9.drape"), "// mine\n").unwrap();
    let (code, _, stderr) =
        drape(&["sim", "design", "--shape", "towel", "--configuration", "9", "--drafts", json_arg, "--out", lib_arg]);
    assert_eq!(code, 0);
    assert!(stderr.contains("kept"), "{stderr}");
    assert_eq!(std::fs::read_to_string(lib.join("towel/9.drape")).unwrap(), "// mine\n");
    let (code, _, _) = drape(&[
        "sim",
        "design",
        "--shape",
        "towel",
        "--configuration",
        "9",
        "--drafts",
        json_arg,
        "--out",
        lib_arg,
        "--force",
    ]);
    assert_eq!(code, 0);
    assert!(std::fs::read_to_string(lib.join("towel/9.drape")).unwrap().contains("strategy towel/9"));

    // A draft that no variant makes reachable (its lowest point 2 m in front of the gripper) is not
    // written over a strategy that exists, even with --force; --keep-failing writes it to edit.
    let mut far = drafts.clone();
    far[0]["lowest"]["mean"][0] = serde_json::json!(2.0);
    let far_json = lib.join("far.json");
    std::fs::write(&far_json, far.to_string()).unwrap();
    let far_arg = far_json.to_str().unwrap();
    std::fs::write(lib.join("towel/9.drape"), "// mine\n").unwrap();
    let (code, stdout, _) = drape(&[
        "sim",
        "design",
        "--shape",
        "towel",
        "--configuration",
        "9",
        "--drafts",
        far_arg,
        "--out",
        lib_arg,
        "--force",
    ]);
    assert_eq!(code, 1, "{stdout}");
    assert!(stdout.contains("not written") && stdout.contains("max_stretch"), "{stdout}");
    assert_eq!(std::fs::read_to_string(lib.join("towel/9.drape")).unwrap(), "// mine\n");
    let (code, stdout, _) = drape(&[
        "sim",
        "design",
        "--shape",
        "towel",
        "--configuration",
        "9",
        "--drafts",
        far_arg,
        "--out",
        lib_arg,
        "--force",
        "--keep-failing",
    ]);
    assert_eq!(code, 1);
    assert!(stdout.contains("FAILS the check"), "{stdout}");
    assert!(std::fs::read_to_string(lib.join("towel/9.drape")).unwrap().contains("right + (200 cm"));

    // A file that is not a drafts file is a clear error.
    let (code, _, stderr) =
        drape(&["sim", "design", "--shape", "towel", "--drafts", lib.join("common.drape").to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(stderr.contains("not a `drape sim design --format json` file"), "{stderr}");
}

/// `drape sim survey --perception models`: the runtime binds what the shipped models recognise,
/// and the survey counts the runs that bound their own pair, ran another pair's plan (one that
/// moves the same, or differently), or were refused. The library's fifty plans are one routine, so
/// a gate that fails still binds (and the trace says why) and no plan moves differently.
#[test]
fn a_survey_with_the_models_counts_what_they_recognised() {
    let dir = tempfile::tempdir().unwrap();
    let traces = dir.path().join("traces");
    let (code, stdout, stderr) = drape(&[
        "sim",
        "survey",
        "--shape",
        "towel",
        "--configuration",
        "3",
        "--garments",
        "random:1",
        "--seeds",
        "2",
        "--perception",
        "models",
        "--traces",
        traces.to_str().unwrap(),
        "--format",
        "json",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let runs = v["runs"].as_array().unwrap();
    let (mut own, mut other, mut refused) = (0, 0, 0);
    for run in runs {
        assert_eq!(run["perception"], "models", "{run}");
        match run["bound"].as_str() {
            Some("towel/3") => own += 1,
            Some(_) => {
                assert_eq!(run["same_motion"], true, "{run}");
                other += 1;
            }
            None => {
                assert_eq!(run["outcome"], "refused", "{run}");
                refused += 1;
            }
        }
        // What was bound is in the trace, as the models recognised it.
        let trace = std::fs::read_to_string(run["trace"].as_str().unwrap()).unwrap();
        assert!(trace.contains("\"source\":\"models\""), "{trace}");
        // A gate that failed is in the trace, with why the run went ahead anyway.
        if trace.contains("\"equivalent\":") {
            assert!(trace.contains("move the robot the same"), "{trace}");
        }
    }
    let total = &v["total"];
    let count = |k: &str| total[k].as_u64().unwrap_or_else(|| panic!("no count {k} in {total}"));
    assert_eq!(
        (count("recognised"), count("equivalent_plan"), count("wrong_plan"), count("refused")),
        (own, other, 0, refused)
    );
    assert_eq!(refused, 0, "every pair's plan moves the same: nothing to refuse on");
    let (code, _, stderr) = drape(&["sim", "survey", "--shape", "towel", "--models", "models"]);
    assert_eq!(code, 2, "--models without --perception models: {stderr}");
    let (code, _, stderr) = drape(&[
        "sim",
        "survey",
        "--shape",
        "towel",
        "--perception",
        "models",
        "--models",
        dir.path().to_str().unwrap(),
    ]);
    assert_eq!(code, 2);
    assert!(stderr.contains("no garnet/ and kcnet/"), "{stderr}");
}

/// `drape sim survey` runs each strategy on the chosen garments and seeds, in parallel, and
/// summarises them per strategy, per shape and overall.
#[test]
fn survey_summarises_runs_of_the_library() {
    let dir = tempfile::tempdir().unwrap();
    let traces = dir.path().join("traces");
    let (code, stdout, stderr) = drape(&[
        "sim",
        "survey",
        "--shape",
        "towel",
        "--configuration",
        "3",
        "--garments",
        "random:1",
        "--garment-seeds",
        "1000",
        "--seeds",
        "2",
        "--traces",
        traces.to_str().unwrap(),
        "--format",
        "json",
    ]);
    assert_eq!(code, 0, "{stderr}");
    // Configuration 3 gets the garment seeds 1000 + (3 - 1) * 1.
    assert!(stderr.contains("towel/3 random:1002 seed 1: "), "progress per run: {stderr}");
    assert!(stderr.contains("towel/3 random:1002 seed 2: "), "progress per run: {stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["total"]["runs"], 2);
    assert_eq!(v["strategies"][0]["name"], "towel/3");
    assert_eq!(v["shapes"][0]["name"], "towel");
    assert!(v["wall_s"].as_f64().unwrap() > 0.0 && v["threads"].as_u64().unwrap() >= 1);
    let runs = v["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2);
    for (k, run) in runs.iter().enumerate() {
        assert_eq!(run["strategy"], "towel/3");
        assert_eq!(run["garment"], "random:1002");
        assert_eq!(run["seed"], k as u64 + 1, "in seed order");
        assert!(run["garment_name"].as_str().unwrap().contains("towel"), "{run}");
        assert!(["completed", "aborted", "refused"].contains(&run["outcome"].as_str().unwrap()), "{run}");
        assert_eq!(run["stopped_at"].is_null(), run["outcome"] == "completed", "{run}");
        let (before, after) = (run["coverage_before"].as_f64().unwrap(), run["coverage_after"].as_f64().unwrap());
        assert!((0.0..=1.0).contains(&before) && (0.0..=1.05).contains(&after), "{run}");
        assert!(run["dropped"].is_boolean() && run["flat"].is_boolean() && run["wall_s"].as_f64().unwrap() > 0.0);
        assert!(std::path::Path::new(run["trace"].as_str().unwrap()).starts_with(&traces));
        assert!(std::path::Path::new(run["trace"].as_str().unwrap()).is_file());
    }
    // The human table: per strategy, per shape, overall, and the timing.
    let (code, stdout, stderr) = drape(&[
        "sim",
        "survey",
        "--shape",
        "towel",
        "--configuration",
        "3",
        "--garments",
        "4",
        "--seeds",
        "1",
        "--traces",
        traces.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stderr.contains("[1/1] towel/3 #4 seed 1: "), "{stderr}");
    for needle in ["towel/3", "per shape", "median after", "mean start", "robot time", "wall time", "per run"] {
        assert!(stdout.contains(needle), "missing {needle:?} in\n{stdout}");
    }

    let (code, _, stderr) = drape(&["sim", "survey", "--shape", "towel", "--instances", ""]);
    assert_eq!(code, 2, "{stderr}");
    let (code, _, stderr) = drape(&["sim", "survey", "--shape", "towel", "--garments", "random:x"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("random:N"), "{stderr}");
    let (code, _, stderr) = drape(&["sim", "survey", "--strategies", dir.path().to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(stderr.contains("workcell.ron"), "{stderr}");
}

#[cfg(not(feature = "ros"))]
#[test]
fn serve_needs_the_ros_build() {
    let (code, _, err) = drape(&["sim", "serve"]);
    assert_eq!(code, 2);
    assert!(err.contains("--features ros"), "{err}");
}

/// The library with its corner grasp picking `learned_corner`, in a temporary folder beside a
/// link to the robot description (the workcell names it relative to the library).
fn learned_library(dir: &std::path::Path) -> std::path::PathBuf {
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let lib = dir.join("strategies");
    let (code, _, stderr) = {
        let out = Command::new("cp").arg("-r").arg(repo.join("strategies")).arg(&lib).output().unwrap();
        (out.status.code().unwrap_or(-1), (), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    assert_eq!(code, 0, "{stderr}");
    std::os::unix::fs::symlink(repo.join("robot"), dir.join("robot")).unwrap();
    let common = lib.join("common.drape");
    let text = std::fs::read_to_string(&common).unwrap();
    let line = text.lines().find(|l| l.starts_with("tune edge_end = pick ")).expect("the library's corner tune");
    let learned = line.replacen("pick corner", "pick learned_corner", 1);
    std::fs::write(&common, text.replace(line, &learned)).unwrap();
    lib
}

#[test]
fn a_learned_corner_grasp_runs_with_the_shipped_network_and_refuses_to_start_without_one() {
    let dir = tempfile::tempdir().unwrap();
    let lib = learned_library(dir.path());
    let plans = dir.path().join("plans");
    let (code, _, stderr) = drape(&["compile", lib.to_str().unwrap(), "-o", plans.to_str().unwrap()]);
    assert_eq!(code, 0, "{stderr}");
    let plan = plans.join("towel-3.plan.ron");
    let trace = dir.path().join("run.jsonl");
    let (code, stdout, stderr) = drape(&[
        "sim",
        "run",
        plan.to_str().unwrap(),
        "--garment",
        "random:1000",
        "--trace",
        trace.to_str().unwrap(),
        "--clouds",
        "--format",
        "json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("{e}: {stdout}\n{stderr}"));
    let outcome = v["outcome"].as_str().unwrap();
    assert_eq!(code, if outcome == "completed" { 0 } else { 3 }, "{stdout}\n{stderr}");
    // The corner grasp was measured with the network: its correction is traced as `learned_corner`
    // and verified like every other.
    let text = std::fs::read_to_string(&trace).unwrap();
    let learned: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|r| r["feature"] == "learned_corner")
        .collect();
    assert_eq!(learned.len(), 1, "{text}");
    assert!(learned[0]["collision_checks"].as_u64().unwrap() > 0, "{}", learned[0]);
    // Without the network (a working directory with no models/), nothing runs.
    let elsewhere = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_drape"))
        .current_dir(elsewhere.path())
        .args(["sim", "run", plan.to_str().unwrap(), "--garment", "random:1000", "--format", "json"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(2), "{stdout}");
    assert!(stdout.contains("pick `learned_corner`") && stdout.contains("corner network"), "{stdout}");
}
