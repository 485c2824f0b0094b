//! `cargo bench -p drape-lsp --bench latency`: how long after a keystroke the diagnostics of a
//! library strategy are ready, front end and kinematics apart, over a scripted editing session on
//! `strategies/towel/3.drape` (typing a comment, then typing a start pose out in full, one character
//! at a time; half-typed versions do not parse or do not check, and get the front end only).
//!
//! Two measures, medians printed (goals: front end < 20 ms, kinematics < 300 ms):
//! - **server**: through `drape_lsp::serve` on an in-memory connection, from sending `didChange`
//!   to receiving its `publishDiagnostics` (front end) and to the one after the kinematic check
//!   (the debounce set to 0 here, so the time is the check's; in the editor add the 300 ms quiet
//!   time after the last keystroke);
//! - **functions**: the same checks called directly (no protocol, no threads).
//!
//! Then the same for a module, `strategies/common.drape`, which is checked with the whole library
//! (its routines are checked where the strategies call them).
//!
//! Asserts nothing about time.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use drape_lsp::diagnostics::{check_file, check_paths, check_scope, compile_file, compile_paths, to_lsp};
use drape_lsp::workspace::{Document, Overlay, Workspace};
use lsp_server::{Connection, Message, Notification, Request};
use serde_json::json;

fn session(text: &str) -> Vec<String> {
    let mut versions = Vec::new();
    // 1. A comment typed at the end of a statement: every version but ` /` parses and checks.
    let at = text.find("    do flatten").expect("towel/3 calls flatten") + "    do flatten".len();
    let comment = " // regrasp the lowest corner, then the far end of its edge";
    for n in 1..=comment.len() {
        let mut t = text.to_string();
        t.insert_str(at, &comment[..n]);
        versions.push(t);
    }
    // 2. The start pose typed out: `present` replaced by a literal, character by character (most
    //    versions do not parse or name nothing yet).
    let base = versions.last().cloned().unwrap_or_else(|| text.to_string());
    let (from, to) = ("start right holds at present", "start right holds at (60 cm, 0, 70 cm) pointing left");
    let at = base.find(from).expect("start statement");
    let prefix = "start right holds at ";
    for n in 0..=(to.len() - prefix.len()) {
        let mut t = base.clone();
        t.replace_range(at..at + from.len(), &to[..prefix.len() + n]);
        versions.push(t);
    }
    // 3. Its height retyped: `70 cm` to `7 cm` (still a pose), `72 cm`, `7 cm`, `74 cm`, ...
    let done = versions.last().cloned().unwrap_or_default();
    let z = done.find("70 cm) pointing left").expect("the literal");
    for digit in ["2", "4", "6", "8", "0"] {
        let mut t = done.clone();
        t.replace_range(z + 1..z + 2, "");
        versions.push(t.clone());
        t.insert_str(z + 1, digit);
        versions.push(t);
    }
    versions
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn p90(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[(v.len() * 9 / 10).min(v.len() - 1)]
}

fn summary(name: &str, v: &[f64], goal: f64) {
    let max = v.iter().copied().fold(0.0, f64::max);
    println!(
        "{name:<28} median {:7.1} ms   p90 {:7.1} ms   max {:7.1} ms   ({} keystrokes; goal < {goal} ms)",
        median(v.to_vec()),
        p90(v.to_vec()),
        max,
        v.len()
    );
}

fn uri(p: &Path) -> String {
    lsp_types::Url::from_file_path(p).expect("absolute").to_string()
}

fn main() {
    let path: PathBuf =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../strategies/towel/3.drape").canonicalize().expect("towel/3");
    let text = std::fs::read_to_string(&path).expect("towel/3");
    let versions = session(&text);

    // ---- functions
    let mut ws = Workspace::default();
    let target = ws.target(&path).expect("the library's workcell");
    let (mut front, mut kin) = (Vec::new(), Vec::new());
    let url = lsp_types::Url::from_file_path(&path).expect("absolute");
    for (i, t) in versions.iter().enumerate() {
        let t0 = Instant::now();
        let doc = Document::new(url.clone(), i as i32, t.clone(), None);
        let overlay: Overlay = [(path.clone(), doc.text.clone())].into_iter().collect();
        let report = check_file(&overlay, &path, Some(&target));
        let _ = to_lsp(&report, &path, &doc.text, &doc.lines, &doc.index);
        front.push(t0.elapsed().as_secs_f64() * 1e3);
        if !report.has_errors() && !report.strategies.is_empty() {
            let t1 = Instant::now();
            let c = compile_file(&overlay, &path, &target);
            let _ = to_lsp(&c.report, &path, &doc.text, &doc.lines, &doc.index);
            kin.push(t1.elapsed().as_secs_f64() * 1e3);
        }
    }
    println!(
        "drape lsp latency on strategies/towel/3.drape, {} versions of a scripted editing session",
        versions.len()
    );
    summary("functions: front end", &front, 20.0);
    summary("functions: kinematics", &kin, 300.0);

    // ---- a module: `common.drape` is checked with the whole library (its routines are checked
    // where the 50 strategies call them); a comment typed into `lay_down`.
    let common = path.parent().and_then(Path::parent).expect("the library").join("common.drape");
    let ctext = std::fs::read_to_string(&common).expect("common.drape");
    let at = ctext.find("    release both").expect("lay_down releases both") + "    release both".len();
    let (mut mfront, mut mkin) = (Vec::new(), Vec::new());
    let curl = lsp_types::Url::from_file_path(&common).expect("absolute");
    for n in [4, 8, 12, 16, 20] {
        let mut t = ctext.clone();
        t.insert_str(at, &" // both grippers at once"[..n]);
        let t0 = Instant::now();
        let doc = Document::new(curl.clone(), n as i32, t, None);
        let overlay: Overlay = [(common.clone(), doc.text.clone())].into_iter().collect();
        let scope = check_scope(&common, &doc.index);
        let report = check_paths(&overlay, &scope, Some(&target));
        let _ = to_lsp(&report, &common, &doc.text, &doc.lines, &doc.index);
        mfront.push(t0.elapsed().as_secs_f64() * 1e3);
        let t1 = Instant::now();
        let c = compile_paths(&overlay, &scope, &target);
        let _ = to_lsp(&c.report, &common, &doc.text, &doc.lines, &doc.index);
        mkin.push(t1.elapsed().as_secs_f64() * 1e3);
    }
    println!("a module, strategies/common.drape (checked with the library's 50 strategies):");
    summary("functions: front end", &mfront, 20.0);
    summary("functions: kinematics", &mkin, 300.0);

    // ---- server
    let (server, client) = Connection::memory();
    let config = drape_lsp::Config { debounce: Duration::ZERO, kinematics: true };
    let handle = std::thread::spawn(move || drape_lsp::serve(server, config));
    let send = |m: Message| client.sender.send(m).expect("server alive");
    send(Message::Request(Request::new(1.into(), "initialize".into(), json!({"capabilities": {}}))));
    let _ = client.receiver.recv();
    send(Message::Notification(Notification::new("initialized".into(), json!({}))));
    let u = uri(&path);
    send(Message::Notification(Notification::new(
        "textDocument/didOpen".into(),
        json!({"textDocument": {"uri": u, "languageId": "drape", "version": 0, "text": text}}),
    )));
    // Wait for the first kinematic check (the target is loaded then, and cached).
    let wait = |version: i32, kinematic: bool, t0: Instant| -> Option<f64> {
        let mut logged = false;
        loop {
            let m = client.receiver.recv_timeout(Duration::from_secs(60)).ok()?;
            let Message::Notification(n) = m else { continue };
            if n.method == "window/logMessage"
                && n.params["message"].as_str().is_some_and(|s| s.contains("checked the kinematics of"))
            {
                logged = true;
            }
            if n.method == "textDocument/publishDiagnostics" && n.params["version"] == version && (!kinematic || logged)
            {
                return Some(t0.elapsed().as_secs_f64() * 1e3);
            }
        }
    };
    let _ = wait(0, true, Instant::now());
    let (mut sfront, mut skin) = (Vec::new(), Vec::new());
    for (i, t) in versions.iter().enumerate() {
        let v = i as i32 + 1;
        let t0 = Instant::now();
        send(Message::Notification(Notification::new(
            "textDocument/didChange".into(),
            json!({"textDocument": {"uri": u, "version": v}, "contentChanges": [{"text": t}]}),
        )));
        let Some(f) = wait(v, false, t0) else { break };
        sfront.push(f);
        let doc = Document::new(url.clone(), v, t.clone(), None);
        let overlay: Overlay = [(path.clone(), doc.text.clone())].into_iter().collect();
        let report = check_file(&overlay, &path, Some(&target));
        if !report.has_errors() && !report.strategies.is_empty() {
            if wait(v, true, t0).is_none() {
                break;
            }
            skin.push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }
    println!("strategies/towel/3.drape through the server (didChange to publishDiagnostics; no debounce):");
    summary("server: front end", &sfront, 20.0);
    summary("server: kinematics", &skin, 300.0);
    send(Message::Request(Request::new(2.into(), "shutdown".into(), json!(null))));
    send(Message::Notification(Notification::new("exit".into(), json!(null))));
    let _ = handle.join();
}
