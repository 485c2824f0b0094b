//! A real `roscore` from Debian on a free port, for the ROS tests of the runtime and of the `drape`
//! binary (`tests/cli/ros_sim.rs` includes this file by path): std and `tempfile` only.
#![allow(dead_code)]

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::os::unix::process::CommandExt;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::time::{Duration, Instant};

/// Whether Debian's ROS 1 is installed; prints the skip line when not.
pub fn roscore_installed() -> bool {
    let found = ["roscore", "rostopic"].iter().all(|tool| {
        Command::new("sh")
            .args(["-c", &format!("command -v {tool}")])
            .stdout(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    });
    if !found {
        println!("skipped: roscore not installed (scripts/setup.d/ros.sh installs it)");
    }
    found
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).expect("a free local port")
}

/// Whether an XML-RPC server on `port` answers the master's `getPid`.
pub fn master_answers(port: u16) -> bool {
    let body = "<?xml version=\"1.0\"?><methodCall><methodName>getPid</methodName><params><param><value>\
                <string>/drape_test_probe</string></value></param></params></methodCall>";
    let request = format!(
        "POST / HTTP/1.0\r\nHost: localhost\r\nContent-Type: text/xml\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    );
    let Ok(mut s) = TcpStream::connect_timeout(&([127, 0, 0, 1], port).into(), Duration::from_millis(300)) else {
        return false;
    };
    let _ = s.set_read_timeout(Some(Duration::from_secs(2)));
    let mut reply = String::new();
    s.write_all(request.as_bytes()).is_ok() && s.read_to_string(&mut reply).is_ok() && reply.contains("<int>")
}

/// A `roscore` of its own, on a free port, in its own process group, logging to a temporary
/// folder. It stops when dropped, and also when the test process dies (its stdin closes).
pub struct Roscore {
    wrapper: Child,
    stdin: Option<ChildStdin>,
    /// `http://localhost:<port>/`.
    pub uri: String,
    /// The port.
    pub port: u16,
    /// `ROS_HOME` of the master and the fakes.
    pub home: tempfile::TempDir,
}

impl Roscore {
    /// Starts it and waits until the master answers (panics with roscore's log after 40 s).
    pub fn start() -> Roscore {
        let home = tempfile::tempdir().expect("a temporary folder");
        let port = free_port();
        let uri = format!("http://localhost:{port}/");
        let log = home.path().join("roscore.log");
        // The wrapper stops roscore (SIGINT: it takes rosmaster and rosout down) once its stdin
        // closes, which happens when the test process ends however it ends.
        let script =
            r#"roscore -p "$1" </dev/null >"$2" 2>&1 & r=$!; cat >/dev/null; kill -INT $r 2>/dev/null; wait $r"#;
        let mut wrapper = Command::new("bash")
            .args(["-c", script, "roscore-wrapper"])
            .arg(port.to_string())
            .arg(&log)
            .envs(ros_env(&uri, home.path()))
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .process_group(0)
            .spawn()
            .expect("bash starts");
        let stdin = wrapper.stdin.take();
        let started = Instant::now();
        while !master_answers(port) {
            if started.elapsed() > Duration::from_secs(40) {
                let text = std::fs::read_to_string(&log).unwrap_or_default();
                panic!("roscore did not answer on port {port} within 40 s; its log:\n{text}");
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        println!("roscore up on {uri} after {:.1} s", started.elapsed().as_secs_f64());
        Roscore { wrapper, stdin, uri, port, home }
    }

    /// Kills the master and everything roscore started at once (SIGKILL). roslaunch puts its
    /// children in sessions of their own, so they are found by parent id, not process group.
    pub fn kill_hard(&mut self) {
        let mut pids = vec![self.wrapper.id()];
        let mut i = 0;
        while i < pids.len() {
            pids.extend(children(pids[i]));
            i += 1;
        }
        let args: Vec<String> = pids.iter().map(u32::to_string).collect();
        let _ = Command::new("kill").arg("-KILL").args(&args).stderr(Stdio::null()).status();
        let _ = self.wrapper.wait();
    }
}

/// The ids of the processes whose parent is `pid` (from /proc).
fn children(pid: u32) -> Vec<u32> {
    let Ok(entries) = std::fs::read_dir("/proc") else { return Vec::new() };
    entries
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok())
        .filter(|child| {
            // /proc/<pid>/stat: "pid (comm) state ppid ..."; comm may hold spaces or parentheses.
            std::fs::read_to_string(format!("/proc/{child}/stat")).ok().is_some_and(|stat| {
                stat.rsplit_once(')').and_then(|(_, rest)| rest.split_whitespace().nth(1)?.parse::<u32>().ok())
                    == Some(pid)
            })
        })
        .collect()
}

impl Drop for Roscore {
    fn drop(&mut self) {
        drop(self.stdin.take());
        let until = Instant::now() + Duration::from_secs(10);
        while Instant::now() < until {
            if let Ok(Some(_)) = self.wrapper.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        self.kill_hard();
    }
}

/// The environment of a node on the master at `uri`, with its ROS home `home`.
pub fn ros_env(uri: &str, home: &std::path::Path) -> Vec<(&'static str, String)> {
    vec![
        ("ROS_MASTER_URI", uri.to_string()),
        // Every node binds and advertises the loopback address only.
        ("ROS_HOSTNAME", "localhost".into()),
        ("ROS_HOME", home.display().to_string()),
        ("ROS_LOG_DIR", home.join("log").display().to_string()),
    ]
}
