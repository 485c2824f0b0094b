# shellcheck shell=bash
# ROS 1 from Debian for the `ros` feature (the real Baxter over rosrust): its tests start a real
# `roscore` and talk to it, and check drape's message definitions against Debian's with genmsg.
# Sourced by scripts/test; idempotent. The build itself needs no ROS (the message definitions
# are in runtime/msg/, found through .cargo/config.toml), so the feature is always enabled and
# the tests that need roscore say `skipped: roscore not installed` where it is missing.
ros_packages=(ros-core ros-std-msgs ros-sensor-msgs python3-genmsg python3-sensor-msgs)
if ! command -v roscore >/dev/null 2>&1 || ! dpkg -s "${ros_packages[@]}" >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        echo "== installing ROS 1 from Debian: ${ros_packages[*]}"
        # An old or missing package list is refreshed; a failed install stops the run here.
        DEBIAN_FRONTEND=noninteractive apt-get update -qq || echo "== apt-get update failed, trying the cached lists"
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${ros_packages[@]}" >/dev/null
    else
        echo "== ROS 1 is not installed and cannot be (needs root and apt-get): the ros tests will skip"
    fi
fi
if command -v roscore >/dev/null 2>&1; then
    for tool in roscore rostopic; do
        command -v "$tool" >/dev/null 2>&1 || { echo "== ROS 1 is incomplete: $tool is missing" >&2; return 1; }
    done
    echo "== ROS 1: $(command -v roscore), $(command -v rostopic)"
fi
# .cargo/config.toml sets this for cargo run inside the repository; exported as well for builds
# that start elsewhere (e.g. --manifest-path), which do not read that file.
export ROSRUST_MSG_PATH="$PWD/runtime/msg"
FEATURES+=(ros)
