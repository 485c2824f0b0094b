//! `drape-fake-baxter`: a stand-in Baxter ROS node (see `drape_runtime::ros::fake`).
//!
//! ```text
//! ROS_MASTER_URI=http://localhost:11311/ drape-fake-baxter --report --velocity-limited
//! ```

use drape_robot::Joints;
use std::io::Write;
use std::process::ExitCode;

use clap::Parser;
use drape_compiler::plan::PerArm;
use drape_runtime::ros::fake::{self, FakeConfig, FakeDepth};

/// A fake Baxter: mirrors joint commands into /robot/joint_states, answers gripper commands,
/// publishes depth images. Switches (`freeze`, `resume`, `object present|absent`, `disable`, `estop`, `enable`, `exit`) come
/// from the `<prefix>/fake_baxter/control` topic (std_msgs/String) or, with --stdin, from stdin.
#[derive(Debug, Parser)]
#[command(name = "drape-fake-baxter", version)]
struct Args {
    /// ROS node name.
    #[arg(long, default_value = "fake_baxter")]
    name: String,
    /// Prefix for every topic, e.g. /t1.
    #[arg(long, default_value = "")]
    prefix: String,
    /// State messages per second.
    #[arg(long, default_value_t = 100.0)]
    rate: f64,
    /// Move at Baxter's URDF joint speed limits instead of jumping to each command.
    #[arg(long)]
    velocity_limited: bool,
    /// Speed ratio (of Baxter's joint speeds) until one arrives on set_speed_ratio.
    #[arg(long, default_value_t = 0.3)]
    speed_ratio: f64,
    /// A closing gripper meets nothing (it runs to the end of travel and reports `missed`).
    #[arg(long)]
    no_object: bool,
    /// Where the fingers stop on an object, percent of travel.
    #[arg(long, default_value_t = 10.0)]
    object_position: f64,
    /// Left arm start joints, seven comma-separated radians (s0 s1 e0 e1 w0 w1 w2).
    #[arg(long, value_parser = parse_joints)]
    left: Option<Joints>,
    /// Right arm start joints, seven comma-separated radians.
    #[arg(long, value_parser = parse_joints)]
    right: Option<Joints>,
    /// A depth topic as TOPIC=ENCODING (16UC1 or 32FC1), repeatable; replaces the defaults.
    #[arg(long = "depth", value_name = "TOPIC=ENCODING")]
    depth: Vec<String>,
    /// Depth images per second.
    #[arg(long, default_value_t = 10.0)]
    depth_rate: f64,
    /// Print every command received as a JSON line on stdout.
    #[arg(long)]
    report: bool,
    /// Read switches from stdin, one per line; end of input exits (so a test's fake dies with it).
    #[arg(long)]
    stdin: bool,
}

fn parse_joints(s: &str) -> Result<Joints, String> {
    let v: Vec<f64> =
        s.split(',').map(|x| x.trim().parse::<f64>().map_err(|e| format!("{x:?}: {e}"))).collect::<Result<_, _>>()?;
    let joints: Joints = v.as_slice().try_into().map_err(|_| format!("{} values given, 7 needed", v.len()))?;
    if joints.iter().all(|j| j.is_finite()) { Ok(joints) } else { Err("joints must be finite".into()) }
}

fn main() -> ExitCode {
    // rosrust reads `name:=value` remappings from the command line: give clap only the rest.
    let args = Args::parse_from(std::env::args().filter(|a| !a.contains(":=")));
    let mut config = FakeConfig {
        node_name: args.name,
        topic_prefix: args.prefix,
        rate: args.rate,
        velocity_limited: args.velocity_limited,
        speed_ratio: args.speed_ratio,
        object: !args.no_object,
        object_position: args.object_position,
        depth_rate: args.depth_rate,
        ..FakeConfig::default()
    };
    config.start =
        PerArm { left: args.left.unwrap_or(config.start.left), right: args.right.unwrap_or(config.start.right) };
    if !args.depth.is_empty() {
        config.depth.clear();
        for d in &args.depth {
            let Some((topic, encoding)) = d.split_once('=') else {
                eprintln!("drape-fake-baxter: --depth {d:?} must be TOPIC=ENCODING, e.g. /camera/depth=16UC1");
                return ExitCode::from(2);
            };
            config.depth.push(FakeDepth { topic: topic.into(), encoding: encoding.into(), width: 64, height: 48 });
        }
    }
    let (tx, rx) = std::sync::mpsc::channel();
    if args.stdin {
        fake::switches_from_stdin(tx, |e| eprintln!("drape-fake-baxter: {e}"));
    } else {
        // Keep the channel open for the life of the process: switches then come from ROS only.
        std::mem::forget(tx);
    }
    let report = args.report;
    let result = fake::run(config, rx, move |r| {
        if report && let Ok(line) = serde_json::to_string(r) {
            let mut out = std::io::stdout().lock();
            let _ = writeln!(out, "{line}");
            let _ = out.flush();
        }
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("drape-fake-baxter: {e}");
            ExitCode::FAILURE
        }
    }
}
