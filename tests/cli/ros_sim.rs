//! `drape run --backend ros` end to end over a real roscore, against the simulated Baxter and its
//! cameras (`drape sim serve`): the garment is flattened over ROS as on the simulator, and the
//! result is the simulator's for the same scene and seed, within the run's timing noise.

#[path = "../../runtime/tests/ros_support/roscore.rs"]
mod roscore;

use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Child, Command, Output, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use roscore::{Roscore, ros_env, roscore_installed};
use serde_json::Value;

use crate::support::{code, drape, repo, text};

/// The scene: towel #1 hanging in configuration 3, seed 3.
const SEED: &str = "3";

/// Largest accepted difference between the final coverage over ROS and on the simulator. The
/// plan's result is chaotic in its timing: delaying its start on the simulator by 10 to 300 ms
/// moves seed 3's final coverage anywhere between 0.39 and 0.99 (0.67 undelayed; seeds 1, 2, 4, 5
/// spread alike, seed 1 once to an aborted run), and a run over ROS is delayed at every step by a
/// few ms to a few hundred (command streams, gripper handshakes, camera frames, computation while
/// the cloth moves on). Measured over ROS against the simulator: seed 3 +0.04, +0.22, +0.01, -0.15,
/// +0.21, -0.09, -0.13, -0.25 (eight runs), seeds 2, 4, 5 -0.09, -0.06, -0.07, seed 1 +0.58 and
/// -0.25 (once dropped). What is less chaotic is checked more tightly below: the scene exactly,
/// the first fine-tune measurement and the first grasp within their own spread.
const COVERAGE_TOLERANCE: f64 = 0.35;

/// Largest accepted distance between the first fine-tune's measurement over ROS and on the
/// simulator. This hang's lowest point sits at one of two places 3.1 cm apart, by when it is
/// measured: on the simulator, measuring it 2.5-4 s after the garment was presented instead of
/// 3 s found (0.618, -0.035, 0.209) m +-0.5 cm, or at 2.6-2.9 s (0.641, -0.026, 0.227) m +-0.4 cm;
/// over ROS on a loaded machine the simulated cloth lags the commands by a few hundred ms (in CI
/// once the second place: 3.0 cm from the simulator's first). A camera calibration, frame or
/// unit wrong by anything that matters moves it by far more.
const FIRST_FINE_TUNE_TOLERANCE: f64 = 0.04;

/// Largest accepted distance between where the first grasp caught the cloth over ROS and on the
/// simulator, in the flat garment's coordinates: from the two places of the lowest point (see
/// [`FIRST_FINE_TUNE_TOLERANCE`]) the simulator's left gripper caught it at flat (0.35-0.37,
/// 0.01) m and at (0.32-0.33, 0.01) m.
const FIRST_GRASP_TOLERANCE: f64 = 0.06;

/// How far past the simulator's drop threshold (20% of the garment off the table with no gripper
/// holding it) a run may have gone while the other run of the same scene stayed under it: a towel
/// laid at the near edge ends just over or just under the threshold as chaotically as its
/// coverage varies (seed 3 once over ROS: 20.4% off the table, dropped; on the simulator, not).
const DROP_MARGIN: f64 = 0.1;

/// Held by the tests that run a simulated Baxter through a plan or through perception, one at a
/// time: the flattening run is chaotic in its timing (see [`COVERAGE_TOLERANCE`]), and a second
/// simulated Baxter with its cameras beside it on 2 cores delays it enough to move its first
/// fine-tune.
static ONE_SIMULATED_BAXTER: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// A child process killed when the test ends, however it ends.
struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Waits for `child` to exit (killing it after `limit`) and collects its output.
fn output_within(mut child: Child, limit: Duration) -> Output {
    let pipe = |r: Option<Box<dyn Read + Send>>| {
        std::thread::spawn(move || {
            let mut buf = Vec::new();
            if let Some(mut r) = r {
                let _ = r.read_to_end(&mut buf);
            }
            buf
        })
    };
    let out = pipe(child.stdout.take().map(|s| Box::new(s) as Box<dyn Read + Send>));
    let err = pipe(child.stderr.take().map(|s| Box::new(s) as Box<dyn Read + Send>));
    let until = Instant::now() + limit;
    let status = loop {
        if let Ok(Some(status)) = child.try_wait() {
            break status;
        }
        if Instant::now() > until {
            let _ = child.kill();
            break child.wait().expect("the killed child is reaped");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    Output { status, stdout: out.join().unwrap_or_default(), stderr: err.join().unwrap_or_default() }
}

/// The records of a run trace.
fn trace_records(path: &std::path::Path) -> Vec<Value> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

/// The point the fine-tune of `slot` measured, from a trace.
fn fine_tuned(records: &[Value], slot: u64) -> [f64; 3] {
    let r = records
        .iter()
        .find(|r| r["record"] == "fine_tuned" && r["slot"] == slot)
        .unwrap_or_else(|| panic!("no fine-tune of slot {slot}"));
    std::array::from_fn(|i| r["nearest"][i].as_f64().unwrap())
}

/// The first grasp's ground truth from the simulator's trace note: (arm, flat x, flat y).
fn first_grasp_note(records: &[Value]) -> (String, f64, f64) {
    let message = records
        .iter()
        .filter_map(|r| r["message"].as_str())
        .find(|m| m.starts_with("simulator ground truth: the "))
        .expect("a ground-truth note");
    // "simulator ground truth: the left gripper caught 4 vertices at flat (0.38, 0.01) m, ..."
    let arm = message["simulator ground truth: the ".len()..].split(' ').next().unwrap().to_string();
    let (_, flat) = message.split_once("flat (").unwrap();
    let (flat, _) = flat.split_once(')').unwrap();
    let (x, y) = flat.split_once(", ").unwrap();
    (arm, x.parse().unwrap(), y.parse().unwrap())
}

/// How much of the garment was off the table when the simulator's run found it dropped, from the
/// trace's note ("the garment was dropped: at t = 41.20 s no gripper held it and 23% of it was off
/// the table ..."); `None` when it was not.
fn dropped_share(records: &[Value]) -> Option<f64> {
    let message =
        records.iter().filter_map(|r| r["message"].as_str()).find(|m| m.starts_with("the garment was dropped"))?;
    let (head, _) = message.split_once("% of it was off the table")?;
    let percent = head.rsplit(' ').next()?;
    Some(percent.parse::<f64>().ok()? / 100.0)
}

fn number(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("no number `{key}` in {v}"))
}

/// `drape run --backend ros` of the towel hanging in configuration 3 against `master` (Baxter's
/// speed ratio at 1: the plan's timing is the robot's to follow), tracing to `dir/trace`; stdout
/// and stderr piped. `Operator`: towel/3 declared; `Models`: what GarNet and KCNet recognise on
/// the simulated Xtions' topics.
fn run_towel_3_over_ros(
    master: &Roscore,
    dir: &std::path::Path,
    trace: &str,
    perception: Perception,
) -> (Child, std::path::PathBuf) {
    let ros_config = dir.join("ros.ron");
    std::fs::write(&ros_config, "(speed_ratio: Some(1.0), master_timeout: 5.0, connect_timeout: 30.0)").unwrap();
    let trace = dir.join(trace);
    let declared: &[&str] = match perception {
        Perception::Operator => &["--perception", "operator", "--shape", "towel", "--configuration", "3"],
        Perception::Models => &["--perception", "models"],
    };
    let child = Command::new(env!("CARGO_BIN_EXE_drape"))
        .args(["--format", "json", "run", "--backend", "ros"])
        .args(declared)
        .args(["--ros-config", ros_config.to_str().unwrap(), "--trace", trace.to_str().unwrap()])
        .current_dir(repo())
        .envs(ros_env(&master.uri, master.home.path()))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("drape run starts");
    (child, trace)
}

/// What says what hangs in a run over ROS.
#[derive(Clone, Copy)]
enum Perception {
    Operator,
    Models,
}

/// The whole pipeline over ROS: GarNet and KCNet on the simulated cameras' topics, the binding,
/// the fine-tunes on the live depth frames, the plan on the simulated Baxter; the garment ends as
/// the simulator's own run of the same scene leaves it.
#[test]
fn a_run_over_ros_on_the_simulated_baxter_flattens_as_the_simulator_does() {
    if !roscore_installed() {
        return;
    }
    let _alone = ONE_SIMULATED_BAXTER.lock().unwrap_or_else(|p| p.into_inner());
    let started = Instant::now();
    let scene = ["--shape", "towel", "--configuration", "3", "--instance", "1", "--seed", SEED];
    let dir = tempfile::tempdir().unwrap();

    // The simulator's own run of the scene first, while nothing else runs (it uses a core).
    let sim_trace = dir.path().join("sim.jsonl");
    let sim = drape(
        &[
            &["--format", "json", "run", "--backend", "sim", "--perception", "oracle"][..],
            &scene,
            &["--trace", sim_trace.to_str().unwrap()],
        ]
        .concat(),
    );
    assert_eq!(code(&sim), 0, "{}", text(&sim));
    let sim: Value = serde_json::from_slice(&sim.stdout).unwrap();
    assert_eq!(sim["outcome"], "completed", "{sim}");

    let master = Roscore::start();
    let mut node = serve(&master, &[&["--stdin"][..], &scene].concat());
    // On a loaded machine the Python master can take seconds to answer (the timeouts in the
    // run's ROS settings allow for it).
    let (run, ros_trace) = run_towel_3_over_ros(&master, dir.path(), "ros.jsonl", Perception::Models);
    let run = output_within(run, Duration::from_secs(180));
    assert_eq!(run.status.code(), Some(0), "{}", text(&run));
    let ros: Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!((ros["backend"].as_str(), ros["outcome"].as_str()), (Some("ros"), Some("completed")), "{ros}");
    assert_eq!(ros["perception"], "models", "{ros}");
    // The plan the models bound: towel/3's, or, past a gate they did not pass, one that moves as
    // every pair the gate left open (the trace says so), so as towel/3's.
    if ros["plan"] != sim["plan"] {
        assert!(text(&run).contains("move the robot the same"), "{}", text(&run));
    }

    // Stop the node: it lets the garment settle and says what happened.
    let stdin = node.0.stdin.as_mut().unwrap();
    writeln!(stdin, "exit").and_then(|_| stdin.flush()).unwrap();
    let node = summary_within(&mut node, Duration::from_secs(60));

    let (before, after) = (number(&node, "coverage_before"), number(&node, "coverage_after"));
    let (sim_before, sim_after) = (number(&sim, "coverage_before"), number(&sim, "coverage_after"));
    let c = &node["control"];
    println!(
        "towel/3, towel #1, seed {SEED}: over ROS {before:.3} -> {after:.3}, on the simulator {sim_before:.3} -> \
         {sim_after:.3} (difference {:+.3}); ROS run {:.1} s robot time, {:.1} s total wall",
        after - sim_after,
        number(&ros, "duration_s"),
        started.elapsed().as_secs_f64()
    );
    println!(
        "sim serve: {:.2} Hz control loop ({} Hz asked), real-time factor {:.4}, busy {:.0}%, {} late ticks, slowest \
         {:.1} ms; {} depth pictures ({} skipped, {:.0} ms each); {} joint and {} gripper commands",
        number(c, "achieved_hz"),
        c["rate_hz"],
        number(c, "real_time_factor"),
        100.0 * number(c, "busy_fraction"),
        c["late_ticks"],
        number(c, "max_tick_ms"),
        c["depth_frames"],
        c["depth_skipped"],
        number(c, "mean_depth_ms"),
        node["commands"]["joint"],
        node["commands"]["gripper"]
    );
    // The same scene: prepared as the simulator prepares it.
    assert!((before - sim_before).abs() < 1e-9, "{before} vs {sim_before}");
    // The cameras over ROS see what the simulator's camera sees: the first fine-tune (the lowest
    // point of the garment hanging still) measures the same point, within the hang's own spread.
    let (sim_records, ros_records) = (trace_records(&sim_trace), trace_records(&ros_trace));
    let (a, b) = (fine_tuned(&ros_records, 0), fine_tuned(&sim_records, 0));
    let gap = (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt();
    println!("first fine-tune: over ROS {a:.3?}, on the simulator {b:.3?}: {:.1} cm apart", 100.0 * gap);
    assert!(gap < FIRST_FINE_TUNE_TOLERANCE, "over ROS {a:?}, on the simulator {b:?}");
    // And the grippers catch the cloth as the simulator's do: the first grasp takes the same place.
    let (arm, x, y) = first_grasp_note(&sim_records);
    let g = &node["grasps"][0];
    let (gx, gy) = (g["flat"][0].as_f64().unwrap(), g["flat"][1].as_f64().unwrap());
    assert_eq!(g["arm"].as_str(), Some(arm.as_str()), "{g}");
    let grasp_gap = ((gx - x).powi(2) + (gy - y).powi(2)).sqrt();
    println!(
        "first grasp: over ROS flat ({gx:.3}, {gy:.3}), on the simulator ({x:.3}, {y:.3}): {:.1} cm apart",
        100.0 * grasp_gap
    );
    assert!(grasp_gap < FIRST_GRASP_TOLERANCE, "over ROS {g}, on the simulator ({x}, {y})");
    // Flattened over ROS, and as on the simulator.
    assert!(after > before, "coverage {before} -> {after} over ROS");
    if node["dropped"] != sim["dropped"] {
        // Then whichever run was dropped was only just over the threshold.
        let share = match node["dropped_at"]["below_table"].as_f64() {
            Some(share) => share,
            None => dropped_share(&sim_records).expect("the simulator's trace says how much was off the table"),
        };
        assert!(
            share <= drape_sim::physics::DROPPED_FRACTION + DROP_MARGIN,
            "over ROS dropped {}, on the simulator {}: {node}",
            node["dropped"],
            sim["dropped"]
        );
        println!(
            "dropped over ROS {}, on the simulator {}, with {:.0}% off the table",
            node["dropped"],
            sim["dropped"],
            100.0 * share
        );
    }
    assert!((after - sim_after).abs() <= COVERAGE_TOLERANCE, "over ROS {after:.3}, on the simulator {sim_after:.3}");
    assert_eq!(node["grasps"].as_array().map(Vec::len), Some(2), "{node}");
    assert!(node["commands"]["joint"].as_u64().unwrap_or(0) > 1000, "{node}");
    // Real time, loosely (the figures above are the measurement; a loaded machine slows the loop).
    assert!(number(c, "real_time_factor") > 0.8 && number(c, "achieved_hz") > 80.0, "{c}");
}

/// `drape sim serve` says what is wrong before it prepares anything: bad settings, a pair without
/// a plan to start from.
#[test]
fn serve_refuses_bad_settings_and_pairs_without_a_plan() {
    let o = drape(&["sim", "serve", "--rate", "0"]);
    assert_eq!(code(&o), 2, "{}", text(&o));
    assert!(text(&o).contains("rate = 0 must be between"), "{}", text(&o));
    let empty = tempfile::tempdir().unwrap();
    let workcell = repo().join("strategies/workcell.ron");
    let o = drape(&[
        "sim",
        "--workcell",
        workcell.to_str().unwrap(),
        "serve",
        "--strategies",
        empty.path().to_str().unwrap(),
        "--shape",
        "jeans",
        "--configuration",
        "9",
    ]);
    assert_eq!(code(&o), 2, "{}", text(&o));
    assert!(
        text(&o).contains("the start of the plan for jeans/9") && text(&o).contains("there is none"),
        "{}",
        text(&o)
    );
}

/// `drape sim serve` started on `master` with `args` (stdin and stdout piped), once it says it is
/// ready.
fn serve(master: &Roscore, args: &[&str]) -> Killed {
    let mut node = Killed(
        Command::new(env!("CARGO_BIN_EXE_drape"))
            .args(["--format", "json", "sim", "serve"])
            .args(args)
            .current_dir(repo())
            .envs(ros_env(&master.uri, master.home.path()))
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("drape sim serve starts"),
    );
    // Its stderr: read (so that it never blocks on a full pipe) until it ends, the `ready` line
    // signalled.
    let stderr = node.0.stderr.take().unwrap();
    let (ready_tx, ready_rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut said = Vec::new();
        for line in BufReader::new(stderr).lines() {
            let Ok(line) = line else { break };
            if line.starts_with("ready:") {
                let _ = ready_tx.send(Ok(()));
            }
            said.push(line);
        }
        let _ = ready_tx.send(Err(said.join("\n")));
    });
    match ready_rx.recv_timeout(Duration::from_secs(120)) {
        Ok(Ok(())) => node,
        Ok(Err(said)) => panic!("drape sim serve ended before it was ready:\n{said}"),
        Err(_) => panic!("drape sim serve was not ready within 120 s"),
    }
}

/// Its summary once it exits by itself (within `limit`).
fn summary_within(node: &mut Killed, limit: Duration) -> Value {
    let until = Instant::now() + limit;
    let status = loop {
        if let Ok(Some(status)) = node.0.try_wait() {
            break status;
        }
        assert!(Instant::now() < until, "drape sim serve did not stop within {limit:?}");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "{status}");
    let mut out = String::new();
    node.0.stdout.take().unwrap().read_to_string(&mut out).unwrap();
    serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("{out:?}: {e}"))
}

/// Ctrl-C and a master that goes away stop the node the way `exit` does: with its summary.
#[test]
fn serve_stops_with_its_summary_on_ctrl_c_and_when_the_master_goes() {
    if !roscore_installed() {
        return;
    }
    let mut master = Roscore::start();
    let mut a = serve(&master, &["--name", "sim_a", "--prefix", "/a", "--master-timeout", "2"]);
    let mut b = serve(&master, &["--name", "sim_b", "--prefix", "/b", "--master-timeout", "2"]);
    let sigint = Command::new("kill").args(["-INT", &a.0.id().to_string()]).status().unwrap();
    assert!(sigint.success());
    let s = summary_within(&mut a, Duration::from_secs(20));
    assert_eq!(s["control"]["stopped"], "exit", "{s}");
    // Nothing commanded it: the garment still hangs (no coverage), as prepared.
    assert!(number(&s, "coverage_before") > 0.0 && s["physics_s"] == 0.0, "{s}");
    master.kill_hard();
    let s = summary_within(&mut b, Duration::from_secs(20));
    assert_eq!(s["control"]["stopped"], "master_lost", "{s}");
}

/// `drape run --backend ros --perception models` on the simulated Baxter: GarNet and KCNet read the
/// simulated Xtions' topics frame by frame (a dry run: perceived, bound or refused by a gate,
/// nothing sent); with the camera stream stopped, the run stops before anything moves.
#[test]
fn a_run_over_ros_recognises_from_the_camera_topics_and_stops_when_they_stop() {
    if !roscore_installed() {
        return;
    }
    let _alone = ONE_SIMULATED_BAXTER.lock().unwrap_or_else(|p| p.into_inner());
    let master = Roscore::start();
    let scene = ["--shape", "towel", "--configuration", "3", "--instance", "1", "--seed", SEED];
    let mut node = serve(&master, &[&["--stdin"][..], &scene].concat());
    let dir = tempfile::tempdir().unwrap();
    let ros_config = dir.path().join("ros.ron");
    std::fs::write(&ros_config, "(master_timeout: 5.0, connect_timeout: 30.0, depth_timeout: 2.0)").unwrap();
    let run = |name: &str| {
        let trace = dir.path().join(name);
        let child = Command::new(env!("CARGO_BIN_EXE_drape"))
            .args(["--format", "json", "run", "--backend", "ros", "--perception", "models", "--dry-run"])
            .args(["--ros-config", ros_config.to_str().unwrap(), "--trace", trace.to_str().unwrap()])
            .current_dir(repo())
            .envs(ros_env(&master.uri, master.home.path()))
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("drape run starts");
        let out = output_within(child, Duration::from_secs(120));
        let report: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(&out)));
        (out, report, trace_records(&trace))
    };

    let (out, report, records) = run("seen.jsonl");
    println!("{}", text(&out));
    assert_eq!(report["perception"], "models", "{report}");
    let note = records
        .iter()
        .filter_map(|r| r["message"].as_str())
        .find(|m| m.starts_with("perceived from the camera topics"))
        .unwrap_or_else(|| panic!("no perception note in {records:?}"));
    assert!(note.contains("frame to GSM vote") && note.contains("the right gripper holding"), "{note}");
    let shape = records.iter().find(|r| r["record"] == "shape").expect("a shape record");
    assert_eq!(shape["source"], "models", "{shape}");
    assert!(shape["frames"].as_u64().unwrap_or(0) >= 1, "{shape}");
    // Bound and not sent (a dry run), or refused by a gate on the recognition: never moved.
    match report["outcome"].as_str() {
        Some("dry-run") => assert_eq!(code(&out), 0, "{}", text(&out)),
        Some("refused") => assert_eq!(code(&out), 3, "{}", text(&out)),
        other => panic!("outcome {other:?}: {}", text(&out)),
    }

    // The cameras stop; the robot's state goes on.
    let stdin = node.0.stdin.as_mut().unwrap();
    writeln!(stdin, "cameras off").and_then(|_| stdin.flush()).unwrap();
    let (out, report, records) = run("blind.jsonl");
    assert_eq!(code(&out), 3, "{}", text(&out));
    assert_eq!(report["outcome"], "aborted", "{report}");
    assert!(
        text(&out).contains("perception failed, nothing moved") && text(&out).contains("no image on"),
        "{}",
        text(&out)
    );
    assert!(records.iter().any(|r| r["record"] == "outcome" && r["outcome"] == "aborted"), "{records:?}");

    let stdin = node.0.stdin.as_mut().unwrap();
    writeln!(stdin, "exit").and_then(|_| stdin.flush()).unwrap();
    let summary = summary_within(&mut node, Duration::from_secs(60));
    assert_eq!(summary["commands"]["joint"], 0, "{summary}");
    assert_eq!(summary["commands"]["gripper"], 0, "{summary}");
}

/// The robot disabled in the middle of the plan (`/robot/state` says so, as when the enable
/// button is released): the run stops at once, holds, traces why and exits 3, and the simulated
/// Baxter is sent no command after it, beyond those already on the wire.
#[test]
fn a_run_over_ros_stops_when_the_simulated_robot_is_disabled_mid_plan() {
    if !roscore_installed() {
        return;
    }
    let _alone = ONE_SIMULATED_BAXTER.lock().unwrap_or_else(|p| p.into_inner());
    let master = Roscore::start();
    let scene = ["--shape", "towel", "--configuration", "3", "--instance", "1", "--seed", SEED];
    let mut node = serve(&master, &[&["--stdin"][..], &scene].concat());
    let dir = tempfile::tempdir().unwrap();
    let (run, trace) = run_towel_3_over_ros(&master, dir.path(), "disabled.jsonl", Perception::Operator);
    // Disable once the plan is under way: its third trajectory has been sent.
    let started = Instant::now();
    loop {
        let sent =
            std::fs::read_to_string(&trace).unwrap_or_default().matches("\"record\":\"sent_trajectory\"").count();
        if sent >= 3 {
            break;
        }
        assert!(started.elapsed() < Duration::from_secs(120), "the plan never got under way");
        std::thread::sleep(Duration::from_millis(50));
    }
    let stdin = node.0.stdin.as_mut().unwrap();
    writeln!(stdin, "disable").and_then(|_| stdin.flush()).unwrap();
    let disabled_at = Instant::now();
    let out = output_within(run, Duration::from_secs(120));
    let stopped_after = disabled_at.elapsed();
    assert_eq!(code(&out), 3, "{}", text(&out));
    let report: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(&out)));
    assert_eq!(report["outcome"], "aborted", "{report}");
    let records = trace_records(&trace);
    let outcome = records.iter().find(|r| r["record"] == "outcome").expect("an outcome record");
    let reason = outcome["reason"].as_str().unwrap_or_default();
    assert!(reason.contains("the robot cannot move") && reason.contains("disabled"), "{outcome}");
    let step = outcome["step"].as_u64().expect("stopped in a step");
    assert!(step > 0, "{outcome}");

    let stdin = node.0.stdin.as_mut().unwrap();
    writeln!(stdin, "exit").and_then(|_| stdin.flush()).unwrap();
    let summary = summary_within(&mut node, Duration::from_secs(60));
    let refused = summary["commands"]["refused"].as_u64().unwrap();
    println!(
        "disabled after 3 trajectories: stopped in step {step}, {:.2} s after the switch, {refused} commands refused \
         by the disabled robot: {reason}",
        stopped_after.as_secs_f64()
    );
    // What was on the wire when the state changed, within one state message (100 Hz) and the
    // executor's next check: a handful, never the rest of the plan.
    assert!(refused <= 5, "{summary}");
    assert!(summary["commands"]["joint"].as_u64().unwrap_or(0) > 0, "{summary}");
}

/// A gripper that closes on nothing (`object absent`: the simulated fingers miss the cloth): the
/// run stops at that grasp, exits 3 and traces why, and nothing moves the arms after it.
#[test]
fn a_run_over_ros_stops_when_a_simulated_gripper_closes_on_nothing() {
    if !roscore_installed() {
        return;
    }
    let _alone = ONE_SIMULATED_BAXTER.lock().unwrap_or_else(|p| p.into_inner());
    let master = Roscore::start();
    let scene = ["--shape", "towel", "--configuration", "3", "--instance", "1", "--seed", SEED];
    let mut node = serve(&master, &[&["--stdin"][..], &scene].concat());
    let stdin = node.0.stdin.as_mut().unwrap();
    writeln!(stdin, "object absent").and_then(|_| stdin.flush()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let (run, trace) = run_towel_3_over_ros(&master, dir.path(), "missed.jsonl", Perception::Operator);
    let out = output_within(run, Duration::from_secs(180));
    assert_eq!(code(&out), 3, "{}", text(&out));
    let report: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(&out)));
    assert_eq!(report["outcome"], "aborted", "{report}");
    let records = trace_records(&trace);
    let outcome = records.iter().find(|r| r["record"] == "outcome").expect("an outcome record");
    let reason = outcome["reason"].as_str().unwrap_or_default();
    assert!(reason.contains("the left gripper closed fully on nothing"), "{outcome}");
    assert_eq!(outcome["step"], 1, "the plan's first grasp: {outcome}");
    // The close that missed is the last command that moved anything: after it, at most the hold
    // at the arms' last targets (a trajectory that stands still), and no gripper command.
    let closed = records
        .iter()
        .rposition(|r| r["record"] == "sent_gripper")
        .unwrap_or_else(|| panic!("no gripper command in {records:?}"));
    let after: Vec<&Value> = records[closed + 1..].iter().filter(|r| r["record"] == "sent_trajectory").collect();
    assert!(after.len() <= 1, "{after:?}");

    let stdin = node.0.stdin.as_mut().unwrap();
    writeln!(stdin, "exit").and_then(|_| stdin.flush()).unwrap();
    let summary = summary_within(&mut node, Duration::from_secs(60));
    println!("object absent: {reason}; the node's grasps: {}", summary["grasps"]);
    assert_eq!(summary["grasps"].as_array().map(Vec::len), Some(0), "{summary}");
}
