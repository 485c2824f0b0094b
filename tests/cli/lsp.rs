//! `drape lsp` over the real binary's stdin and stdout, as an editor runs it: malformed frames are
//! answered and survived, a library strategy is checked (front end, then kinematics), hover and
//! shutdown work, and the exit status says whether the client shut the server down. The protocol
//! in depth is tested in `lsp/tests/lsp.rs`.

use std::io::{BufRead, BufReader, Read, Write};
use std::path::Path;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use serde_json::{Value, json};

struct Server {
    child: Child,
    stdin: ChildStdin,
    messages: mpsc::Receiver<Value>,
}

impl Server {
    fn start() -> Server {
        let mut child = Command::new(env!("CARGO_BIN_EXE_drape"))
            .args(["lsp", "--debounce", "50"])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("drape lsp starts");
        let stdin = child.stdin.take().expect("stdin");
        let stdout = child.stdout.take().expect("stdout");
        let (tx, messages) = mpsc::channel();
        std::thread::spawn(move || {
            let mut r = BufReader::new(stdout);
            loop {
                let mut length = None;
                loop {
                    let mut line = String::new();
                    if r.read_line(&mut line).unwrap_or(0) == 0 {
                        return;
                    }
                    let line = line.trim_end();
                    if line.is_empty() {
                        break;
                    }
                    if let Some(v) = line.strip_prefix("Content-Length: ") {
                        length = v.parse::<usize>().ok();
                    }
                }
                let mut body = vec![0; length.expect("Content-Length from the server")];
                if r.read_exact(&mut body).is_err() {
                    return;
                }
                let v: Value = serde_json::from_slice(&body).expect("the server writes JSON");
                if tx.send(v).is_err() {
                    return;
                }
            }
        });
        Server { child, stdin, messages }
    }

    fn raw(&mut self, bytes: &[u8]) {
        self.stdin.write_all(bytes).expect("write");
        self.stdin.flush().expect("flush");
    }

    fn send(&mut self, v: Value) {
        let text = v.to_string();
        self.raw(format!("Content-Length: {}\r\n\r\n{text}", text.len()).as_bytes());
    }

    fn next_where(&self, want: impl Fn(&Value) -> bool) -> Value {
        let deadline = Instant::now() + Duration::from_secs(120);
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let v = self.messages.recv_timeout(left).expect("a message from the server in time");
            if want(&v) {
                return v;
            }
        }
    }

    fn response(&self, id: i64) -> Value {
        self.next_where(|v| v["id"] == id && v.get("method").is_none())
    }
}

#[test]
fn serves_over_stdio_and_survives_malformed_input() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("strategies/towel/3.drape").canonicalize().unwrap();
    let uri = format!("file://{}", path.display());
    let text = std::fs::read_to_string(&path).unwrap();
    let mut s = Server::start();

    // Garbage before anything: answered with parse errors, not fatal.
    s.raw(b"Content-Length: 9\r\n\r\n{not json");
    let e = s.next_where(|v| v.get("error").is_some());
    assert_eq!((e["id"].clone(), e["error"]["code"].clone()), (Value::Null, json!(-32700)), "{e}");
    s.raw(b"Hello: there\r\nno colon here\r\n\r\n");
    let e = s.next_where(|v| v.get("error").is_some());
    assert_eq!(e["error"]["code"], -32700, "{e}");
    s.send(json!({"jsonrpc": "2.0", "id": 1.5, "method": "initialize"}));
    let e = s.next_where(|v| v.get("error").is_some());
    assert_eq!(e["error"]["code"], -32600, "{e}");

    s.send(json!({"jsonrpc": "2.0", "id": 1, "method": "initialize", "params": {"capabilities": {}}}));
    let init = s.response(1);
    assert_eq!(init["result"]["serverInfo"]["name"], "drape", "{init}");
    assert_eq!(init["result"]["capabilities"]["definitionProvider"], true);
    s.send(json!({"jsonrpc": "2.0", "method": "initialized", "params": {}}));
    s.send(json!({"jsonrpc": "2.0", "method": "textDocument/didOpen", "params": {"textDocument": {"uri": uri, "languageId": "drape", "version": 1, "text": text}}}));
    let publish = |v: &Value| v["method"] == "textDocument/publishDiagnostics";
    let p = s.next_where(publish);
    assert_eq!((p["params"]["uri"].clone(), p["params"]["diagnostics"].clone()), (json!(uri), json!([])));
    // A kinematic error: the start pose out of reach.
    let far = text.replace("start right holds at present", "start right holds at (3 m, 0, 70 cm) pointing left");
    s.send(json!({"jsonrpc": "2.0", "method": "textDocument/didChange", "params": {"textDocument": {"uri": uri, "version": 2}, "contentChanges": [{"text": far}]}}));
    let p = s.next_where(|v| {
        publish(v) && v["params"]["diagnostics"].as_array().is_some_and(|d| d.iter().any(|d| d["code"] == "E0401"))
    });
    assert_eq!(p["params"]["version"], 2);
    // Hover on a name across `use`, and an unknown method.
    let line = far.lines().position(|l| l.contains("do flatten")).unwrap();
    s.send(json!({"jsonrpc": "2.0", "id": 2, "method": "textDocument/hover", "params": {"textDocument": {"uri": uri}, "position": {"line": line, "character": 8}}}));
    let h = s.response(2);
    assert!(h["result"]["contents"]["value"].as_str().unwrap().contains("routine flatten"), "{h}");
    s.send(json!({"jsonrpc": "2.0", "id": 3, "method": "drape/nothing", "params": {}}));
    assert_eq!(s.response(3)["error"]["code"], -32601);
    s.send(json!({"jsonrpc": "2.0", "id": 4, "method": "shutdown"}));
    assert_eq!(s.response(4)["result"], Value::Null);
    s.send(json!({"jsonrpc": "2.0", "method": "exit"}));
    let status = s.child.wait().expect("exits");
    assert_eq!(status.code(), Some(0), "shutdown then exit");
}

#[test]
fn a_client_that_goes_away_without_shutdown_is_exit_status_1() {
    let mut s = Server::start();
    s.send(json!({"jsonrpc": "2.0", "id": 1, "method": "initialize", "params": {"capabilities": {}}}));
    s.response(1);
    drop(s.stdin);
    let status = s.child.wait().expect("exits");
    assert_eq!(status.code(), Some(1));
}
