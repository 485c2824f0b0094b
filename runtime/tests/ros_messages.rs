//! drape's ROS 1 message definitions are the robot's: their MD5 sums (what a subscriber and a
//! publisher compare when they connect) equal the published ones, the sums ROS's own genmsg
//! computes from `../shared/baxter/baxter_core_msgs` and Debian's `.msg` files, and the files
//! are the same text.
#![cfg(feature = "ros")]

use std::path::{Path, PathBuf};
use std::process::Command;

use drape_runtime::ros::msg::{SOURCES, baxter_core_msgs, sensor_msgs, std_msgs};
use rosrust::Message;

/// (type, rosrust's md5sum, the sum published in ROS's and Baxter's generated code).
fn generated() -> Vec<(&'static str, String, &'static str)> {
    vec![
        (
            "baxter_core_msgs/AssemblyState",
            baxter_core_msgs::AssemblyState::md5sum(),
            "356d9dd237ce73b2667da9235f541933",
        ),
        ("baxter_core_msgs/JointCommand", baxter_core_msgs::JointCommand::md5sum(), "19bfec8434dd568ab3c633d187c36f2e"),
        (
            "baxter_core_msgs/EndEffectorCommand",
            baxter_core_msgs::EndEffectorCommand::md5sum(),
            "c003234e90416f2ca02ac7837c42cbb7",
        ),
        (
            "baxter_core_msgs/EndEffectorState",
            baxter_core_msgs::EndEffectorState::md5sum(),
            "ade777f069d738595bc19e246b8ec7a0",
        ),
        ("sensor_msgs/JointState", sensor_msgs::JointState::md5sum(), "3066dcd76a6cfaef579bd0f34173e9fd"),
        ("sensor_msgs/Image", sensor_msgs::Image::md5sum(), "060021388200f6f0f447d0fcd9c64743"),
        ("sensor_msgs/CameraInfo", sensor_msgs::CameraInfo::md5sum(), "c9a58c1b0b154e0e6da7578cb991d214"),
        ("sensor_msgs/RegionOfInterest", sensor_msgs::RegionOfInterest::md5sum(), "bdb633039d588fcccb441a4d43ccfe09"),
        ("std_msgs/Header", std_msgs::Header::md5sum(), "2176decaecbce78abc3b96ef049fabed"),
        ("std_msgs/Float64", std_msgs::Float64::md5sum(), "fdb28210bfa9d7c91146260178d9a584"),
        ("std_msgs/String", std_msgs::String::md5sum(), "992ce8a1687cec8c8bd883ec73ca41d1"),
    ]
}

#[test]
fn md5_sums_equal_the_published_ones() {
    for (name, ours, published) in generated() {
        assert_eq!(ours, published, "{name}");
    }
    assert_eq!(baxter_core_msgs::JointCommand::msg_type(), "baxter_core_msgs/JointCommand");
    assert_eq!(baxter_core_msgs::JointCommand::POSITION_MODE, 1);
    assert_eq!(baxter_core_msgs::EndEffectorCommand::CMD_GO, "go");
}

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn shared() -> Option<PathBuf> {
    let dir = std::env::var_os("DRAPE_SHARED").map(PathBuf::from).unwrap_or_else(|| workspace().join("../shared"));
    dir.join("baxter/baxter_core_msgs/msg").is_dir().then_some(dir)
}

/// Sums computed by ROS's genmsg (Debian's python3-genmsg) from the given package folders.
fn genmsg_md5(packages: &[(&str, PathBuf)], types: &[&str]) -> Option<Vec<String>> {
    let python = Path::new("/usr/bin/python3");
    let probe = python.exists().then(|| Command::new(python).args(["-c", "import genmsg"]).output().ok()).flatten();
    if !probe.is_some_and(|o| o.status.success()) {
        println!("skipped: Debian's python3-genmsg not installed (scripts/setup.d/ros.sh installs it)");
        return None;
    }
    let search: Vec<String> =
        packages.iter().map(|(p, dir)| format!("{p:?}: [{:?}]", dir.display().to_string())).collect();
    let script = format!(
        "import sys, genmsg, genmsg.msg_loader as ml\n\
         ctx = genmsg.MsgContext.create_default()\n\
         search = {{{}}}\n\
         for t in sys.argv[1:]:\n\
         \x20   spec = ml.load_msg_by_type(ctx, t, search)\n\
         \x20   ml.load_depends(ctx, spec, search)\n\
         \x20   print(genmsg.compute_md5(ctx, spec))\n",
        search.join(", ")
    );
    let out = Command::new(python).arg("-c").arg(&script).args(types).output().expect("python3 runs");
    assert!(out.status.success(), "genmsg failed: {}", String::from_utf8_lossy(&out.stderr));
    Some(String::from_utf8_lossy(&out.stdout).lines().map(str::to_string).collect())
}

/// A message definition without comments and with normalised spacing: what its MD5 sum is made of.
/// (A string constant's value runs to the end of its line, `#` included.)
fn canonical(text: &str) -> Vec<String> {
    text.lines()
        .filter_map(|line| {
            let words: Vec<&str> = line.split_whitespace().collect();
            let is_string_constant = words.first() == Some(&"string") && line.contains('=');
            let code = if is_string_constant { line } else { line.split('#').next().unwrap_or("") };
            let code = code
                .split_whitespace()
                .collect::<Vec<_>>()
                .join(" ")
                .replace(" = ", "=")
                .replace(" =", "=")
                .replace("= ", "=");
            (!code.is_empty()).then_some(code)
        })
        .collect()
}

fn ours(name: &str) -> String {
    generated().into_iter().find(|g| g.0 == name).map(|g| g.1).unwrap()
}

#[test]
fn baxter_messages_match_baxter_core_msgs() {
    let Some(shared) = shared() else {
        println!("skipped: ../shared not found");
        return;
    };
    let baxter = shared.join("baxter/baxter_core_msgs/msg");
    // The same fields and constants, in the same order, as Baxter's package (ours drop the comments).
    for (name, text) in SOURCES.iter().filter(|s| s.0.starts_with("baxter_core_msgs/")) {
        let file = baxter.join(format!("{}.msg", name.trim_start_matches("baxter_core_msgs/")));
        assert_eq!(canonical(&std::fs::read_to_string(&file).unwrap()), canonical(text), "{}", file.display());
    }
    let types = [
        "baxter_core_msgs/AssemblyState",
        "baxter_core_msgs/JointCommand",
        "baxter_core_msgs/EndEffectorCommand",
        "baxter_core_msgs/EndEffectorState",
    ];
    if let Some(sums) = genmsg_md5(&[("baxter_core_msgs", baxter)], &types) {
        for (t, sum) in types.iter().zip(sums) {
            assert_eq!(ours(t), sum, "{t}");
        }
    }
}

#[test]
fn ros_messages_match_debians() {
    let share = Path::new("/usr/share");
    if !share.join("sensor_msgs/msg/JointState.msg").exists() {
        println!("skipped: Debian's ros-sensor-msgs not installed (scripts/setup.d/ros.sh installs it)");
        return;
    }
    for (name, text) in SOURCES.iter().filter(|s| !s.0.starts_with("baxter_core_msgs/")) {
        let (package, message) = name.split_once('/').unwrap();
        let file = share.join(format!("{package}/msg/{message}.msg"));
        assert_eq!(&std::fs::read_to_string(&file).unwrap(), text, "{}", file.display());
    }
    let packages = [("std_msgs", share.join("std_msgs/msg")), ("sensor_msgs", share.join("sensor_msgs/msg"))];
    let types = [
        "sensor_msgs/JointState",
        "sensor_msgs/Image",
        "sensor_msgs/CameraInfo",
        "sensor_msgs/RegionOfInterest",
        "std_msgs/Header",
        "std_msgs/Float64",
        "std_msgs/String",
    ];
    if let Some(sums) = genmsg_md5(&packages, &types) {
        for (t, sum) in types.iter().zip(sums) {
            assert_eq!(ours(t), sum, "{t}");
        }
    }
}
