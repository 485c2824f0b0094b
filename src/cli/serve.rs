//! `drape sim serve`: the simulated Baxter and its two Xtions as a ROS 1 node, for
//! `drape run --backend ros` without the robot (`drape_runtime::ros::sim_baxter`).

use std::path::{Path, PathBuf};

use super::scene::SimGarmentArgs;
use clap::Args;
use drape_core::{Configuration, Shape};

use super::{Exit, Format};

/// The simulated scene, prepared as `drape run --backend sim` prepares it, behind Baxter's ROS
/// topics: joint commands, grippers, joint and gripper states, robot state, the two depth cameras
/// and their camera_info. Prints a JSON summary on stdout when it stops (the `exit` switch on
/// stdin with --stdin or on `<prefix>/<name>/control`, Ctrl-C, or the master gone).
#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Garment shape.
    #[arg(long, default_value_t = Shape::Towel)]
    shape: Shape,
    /// Known configuration 1..=10 the garment hangs in.
    #[arg(long, default_value = "3")]
    configuration: Configuration,
    #[command(flatten)]
    scene: SimGarmentArgs,
    /// Compiled plans (a `*.plan.ron` file, or a folder of them): the robot starts at the start of
    /// the plan for the shape and configuration.
    #[arg(long)]
    plans: Option<PathBuf>,
    /// The strategy library to compile for that plan (default: `strategies/` of this repository).
    #[arg(long)]
    strategies: Option<PathBuf>,
    /// ROS node name.
    #[arg(long, default_value = "sim_baxter")]
    name: String,
    /// Prefix for every topic, e.g. /sim1.
    #[arg(long, default_value = "")]
    prefix: String,
    /// Control loop ticks (joint and gripper states) per second.
    #[arg(long, default_value_t = 100.0)]
    rate: f64,
    /// Depth images (and camera_info) per second, each camera.
    #[arg(long, default_value_t = 10.0)]
    depth_rate: f64,
    /// Speed ratio (of Baxter's joint speeds) until one arrives on set_speed_ratio (Baxter's default).
    #[arg(long, default_value_t = 0.3)]
    speed_ratio: f64,
    /// Simulate the cloth from the start instead of waiting for the first command.
    #[arg(long)]
    no_wait: bool,
    /// Seconds the garment settles when the node stops, before coverage is measured.
    #[arg(long, default_value_t = drape_runtime::run::RunOptions::default().end_settle)]
    end_settle: f64,
    /// Stop when the ROS master has not answered for this long, seconds.
    #[arg(long, default_value_t = 3.0)]
    master_timeout: f64,
    /// Read switches (`exit`, `disable`, `estop`, `enable`, `freeze`, `resume`, `cameras off|on`,
    /// `object absent|present`) from stdin, one per line; end of input exits (so a test's node
    /// dies with it).
    #[arg(long)]
    stdin: bool,
}

/// Runs `drape sim serve`.
#[cfg(feature = "ros")]
pub fn run(args: ServeArgs, workcell: Option<&Path>, format: Format) -> Exit {
    use drape_runtime::ros::fake::{Switch, switches_from_stdin};
    use drape_runtime::ros::sim_baxter::{self, SimBaxterConfig};
    use drape_runtime::run::RunOptions;
    use drape_runtime::sim::SimScene;

    let usage = |m: String| super::fail(format, Exit::Usage, None, None, m);
    let garment = args.scene.garment();
    if let Err(e) = garment.spec(args.shape) {
        return usage(e.to_string());
    }
    let target = match super::run::load_target(workcell, args.strategies.as_deref(), format) {
        Ok(t) => t,
        Err(exit) => return exit,
    };
    let (library, _, origin) =
        match super::run::load_library(args.plans.as_deref(), args.strategies.as_deref(), &target, format) {
            Ok(x) => x,
            Err(exit) => return exit,
        };
    let id = drape_core::StrategyId { shape: args.shape, configuration: args.configuration };
    let Some(plan) = library.get(id) else {
        let why = library.refusal(id).map_or("there is none".to_string(), |r| format!("it was refused: {r}"));
        return usage(format!("the simulated robot starts at the start of the plan for {id} ({origin}), but {why}"));
    };
    let scene = SimScene {
        shape: args.shape,
        garment,
        configuration: args.configuration,
        seed: args.scene.seed,
        lift_arm: plan.start.holding,
    };
    let config = SimBaxterConfig {
        node_name: args.name,
        topic_prefix: args.prefix,
        rate: args.rate,
        depth_rate: args.depth_rate,
        speed_ratio: args.speed_ratio,
        master_timeout: args.master_timeout,
        wait_for_command: !args.no_wait,
        end_settle: args.end_settle,
        ..SimBaxterConfig::default()
    };
    if let Err(e) = config.validate() {
        return usage(e.to_string());
    }
    eprintln!("preparing {scene} at the start of {id}");
    let opts = RunOptions::default();
    let start = match sim_baxter::prepare_at_start(
        &scene,
        &plan.start,
        &target.robot,
        &target.workcell,
        &opts.scene,
        opts.start_settle,
    ) {
        Ok(s) => s,
        Err(e) => return super::fail(format, Exit::Abort, None, None, e),
    };

    let (tx, rx) = std::sync::mpsc::channel();
    // Ctrl-C (SIGINT) stops the node the way `exit` does, so the summary is still printed.
    let interrupt = tx.clone();
    if let Err(e) = ctrlc::set_handler(move || {
        let _ = interrupt.send(Switch::Exit);
    }) {
        eprintln!("warning: Ctrl-C will kill the node without a summary: {e}");
    }
    if args.stdin {
        switches_from_stdin(tx, |e| eprintln!("warning: {e}"));
    }
    let master = std::env::var("ROS_MASTER_URI").unwrap_or_else(|_| "http://localhost:11311/".into());
    let ready = || eprintln!("ready: the simulated Baxter serves {id} on {master}");
    let summary = match sim_baxter::run(start, &config, rx, ready) {
        Ok(s) => s,
        Err(e) => return super::fail(format, Exit::Abort, None, None, e),
    };
    print_summary(&summary, format)
}

#[cfg(feature = "ros")]
fn print_summary(s: &drape_runtime::ros::sim_baxter::SimSummary, format: Format) -> Exit {
    if s.control.stopped == drape_runtime::ros::Stopped::MasterLost {
        eprintln!("the ROS master stopped answering: the simulated Baxter stopped");
    }
    if format == Format::Json {
        return match serde_json::to_string(s) {
            Ok(line) => {
                println!("{line}");
                Exit::Ok
            }
            Err(e) => super::fail(format, Exit::Usage, None, None, format!("cannot print JSON: {e}")),
        };
    }
    let pct = |c: Option<f64>| c.map_or("-".into(), |c| format!("{:.1}%", 100.0 * c));
    let c = &s.control;
    println!("drape sim serve: {}", s.scene);
    println!("  stopped        {:?}", c.stopped);
    println!(
        "  coverage       {} before, {} after {:.1} s of settling{}",
        pct(Some(s.coverage_before)),
        pct(s.coverage_after),
        s.end_settle_s,
        if s.dropped { " (DROPPED)" } else { "" }
    );
    for g in &s.grasps {
        println!("  grasp          {g}");
    }
    println!(
        "  commands       {} joint, {} gripper, {} speed ratio, {} refused",
        s.commands.joint, s.commands.gripper, s.commands.speed_ratio, s.commands.refused
    );
    println!(
        "  control loop   {:.1} Hz of {:.0} Hz over {:.1} s wall, real-time factor {:.3}, busy {:.0}%, slowest tick {:.1} ms, {} late",
        c.achieved_hz,
        c.rate_hz,
        c.wall_s,
        c.real_time_factor,
        100.0 * c.busy_fraction,
        c.max_tick_ms,
        c.late_ticks
    );
    println!(
        "  cameras        {} pictures, {} skipped, {:.0} ms each (slowest {:.0} ms); cloth simulated {:.1} s",
        c.depth_frames, c.depth_skipped, c.mean_depth_ms, c.max_depth_ms, s.physics_s
    );
    Exit::Ok
}

/// `drape sim serve` in a build without ROS.
#[cfg(not(feature = "ros"))]
pub fn run(_: ServeArgs, _: Option<&Path>, format: Format) -> Exit {
    super::fail(
        format,
        Exit::Usage,
        None,
        None,
        "`drape sim serve` needs a drape built with `--features ros` (scripts/setup.d/ros.sh installs ROS)",
    )
}
