//! `drape lsp` driven as an editor drives it, over an in-memory connection (the stdio transport
//! and the real binary: `tests/cli_lsp.rs` of the `drape` package), on the real library.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use lsp_server::{Connection, Message, Notification, Request, RequestId};
use serde_json::{Value, json};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").canonicalize().expect("repository")
}

fn uri(path: &Path) -> String {
    lsp_types::Url::from_file_path(path).expect("absolute path").to_string()
}

struct Client {
    conn: Connection,
    server: Option<std::thread::JoinHandle<bool>>,
    next: i32,
    /// Notifications received and not yet looked at.
    inbox: Vec<Notification>,
}

impl Client {
    fn start() -> Client {
        Client::with(drape_lsp::Config { debounce: Duration::from_millis(50), kinematics: true })
    }

    fn with(config: drape_lsp::Config) -> Client {
        let (server, client) = Connection::memory();
        let handle = std::thread::spawn(move || drape_lsp::serve(server, config));
        let mut c = Client { conn: client, server: Some(handle), next: 1, inbox: Vec::new() };
        let init = c.request("initialize", json!({"capabilities": {}, "processId": null, "rootUri": null}));
        assert!(init["capabilities"]["hoverProvider"].as_bool().unwrap_or(false), "{init}");
        c.notify("initialized", json!({}));
        c
    }

    fn notify(&self, method: &str, params: Value) {
        self.conn.sender.send(Message::Notification(Notification::new(method.into(), params))).expect("server alive");
    }

    /// The response to a request (its `result`, or `{"error": ...}`).
    fn call(&mut self, method: &str, params: Value) -> Result<Value, Value> {
        let id = RequestId::from(self.next);
        self.next += 1;
        self.conn.sender.send(Message::Request(Request::new(id.clone(), method.into(), params))).expect("server alive");
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.conn.receiver.recv_timeout(left).expect("an answer in time") {
                Message::Response(r) if r.id == id => {
                    let v = serde_json::to_value(&r).expect("json");
                    return match v.get("error") {
                        Some(e) => Err(e.clone()),
                        None => Ok(v.get("result").cloned().unwrap_or(Value::Null)),
                    };
                }
                Message::Notification(n) => self.inbox.push(n),
                other => panic!("unexpected {other:?}"),
            }
        }
    }

    fn request(&mut self, method: &str, params: Value) -> Value {
        self.call(method, params).unwrap_or_else(|e| panic!("{method} failed: {e}"))
    }

    /// The next publishDiagnostics for `uri` satisfying `want`.
    fn diagnostics_where(&mut self, uri: &str, want: impl Fn(&Value) -> bool) -> Value {
        let deadline = Instant::now() + Duration::from_secs(120);
        loop {
            if let Some(i) = self.inbox.iter().position(|n| {
                n.method == "textDocument/publishDiagnostics" && n.params["uri"] == uri && want(&n.params)
            }) {
                return self.inbox.remove(i).params;
            }
            let left = deadline.saturating_duration_since(Instant::now());
            match self.conn.receiver.recv_timeout(left) {
                Ok(Message::Notification(n)) => self.inbox.push(n),
                Ok(other) => panic!("unexpected {other:?}"),
                Err(_) => panic!("no diagnostics for {uri} in time; got {:#?}", self.inbox),
            }
        }
    }

    /// The next publishDiagnostics for `uri`.
    fn diagnostics(&mut self, uri: &str) -> Value {
        self.diagnostics_where(uri, |_| true)
    }

    fn open(&self, path: &Path, text: &str) {
        self.notify(
            "textDocument/didOpen",
            json!({"textDocument": {"uri": uri(path), "languageId": "drape", "version": 1, "text": text}}),
        );
    }

    fn change(&self, path: &Path, version: i64, text: &str) {
        self.notify(
            "textDocument/didChange",
            json!({"textDocument": {"uri": uri(path), "version": version}, "contentChanges": [{"text": text}]}),
        );
    }

    fn shutdown(mut self) -> bool {
        assert_eq!(self.request("shutdown", Value::Null), Value::Null);
        self.notify("exit", Value::Null);
        self.server.take().expect("running").join().expect("server thread")
    }
}

fn codes(p: &Value) -> Vec<String> {
    p["diagnostics"].as_array().into_iter().flatten().filter_map(|d| d["code"].as_str().map(String::from)).collect()
}

fn pos(text: &str, needle: &str, skip: usize) -> (u32, u32) {
    let at = text.match_indices(needle).nth(skip).map(|(i, _)| i).unwrap_or_else(|| panic!("{needle} in text"));
    let line = text[..at].matches('\n').count() as u32;
    let col = text[..at].rfind('\n').map_or(at, |n| at - n - 1) as u32;
    (line, col)
}

fn at(path: &Path, (line, character): (u32, u32)) -> Value {
    json!({"textDocument": {"uri": uri(path)}, "position": {"line": line, "character": character}})
}

fn wait_log(c: &mut Client, needle: &str) {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        if let Some(i) = c.inbox.iter().position(|n| {
            n.method == "window/logMessage" && n.params["message"].as_str().is_some_and(|m| m.contains(needle))
        }) {
            c.inbox.remove(i);
            return;
        }
        match c.conn.receiver.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
            Ok(Message::Notification(n)) => c.inbox.push(n),
            Ok(other) => panic!("unexpected {other:?}"),
            Err(_) => panic!("no log `{needle}`; got {:#?}", c.inbox),
        }
    }
}

#[test]
fn diagnostics_follow_the_text_with_codes_ranges_and_fixes() {
    let path = repo().join("strategies/towel/3.drape");
    let text = std::fs::read_to_string(&path).unwrap();
    let u = uri(&path);
    let mut c = Client::start();
    c.open(&path, &text);
    // The library strategy is clean: front end at once, then the kinematic check.
    let front = c.diagnostics(&u);
    assert_eq!(front["diagnostics"], json!([]), "{front}");
    wait_log(&mut c, "checked the kinematics of");
    let kin = c.diagnostics(&u);
    assert_eq!(kin["diagnostics"], json!([]), "{kin}");

    // A typo: E0201 on exactly the misspelt name (and `present` is now imported for nothing).
    let typo = text.replace("start right holds at present", "start right holds at presnt // é𝄞");
    c.change(&path, 2, &typo);
    let p = c.diagnostics(&u);
    assert_eq!(p["version"], 2);
    assert_eq!(codes(&p), ["W0201", "E0201"], "{p}");
    let d = &p["diagnostics"][1];
    assert_eq!(d["severity"], 1);
    let (line, col) = pos(&typo, "presnt", 0);
    assert_eq!(
        d["range"],
        json!({"start": {"line": line, "character": col}, "end": {"line": line, "character": col + 6}})
    );
    assert!(d["message"].as_str().unwrap().contains("did you mean `present`"), "{d}");
    // Its fix.
    let actions = c.request(
        "textDocument/codeAction",
        json!({"textDocument": {"uri": u}, "range": d["range"], "context": {"diagnostics": [d]}}),
    );
    assert_eq!(actions[0]["title"], "Replace `presnt` with `present`", "{actions}");
    assert_eq!(actions[0]["kind"], "quickfix");
    assert_eq!(actions[0]["edit"]["changes"][&u][0], json!({"range": d["range"], "newText": "present"}));

    // Fixed again: empty, and the kinematic check of that version comes back clean.
    c.change(&path, 3, &text);
    let p = c.diagnostics(&u);
    assert_eq!((p["version"].clone(), p["diagnostics"].clone()), (json!(3), json!([])));
    wait_log(&mut c, "checked the kinematics of");
    assert_eq!(c.diagnostics(&u)["diagnostics"], json!([]));
    assert!(c.shutdown(), "shutdown then exit is a clean exit");
}

#[test]
fn kinematic_errors_come_after_the_front_end_and_only_for_the_latest_version() {
    let path = repo().join("strategies/towel/3.drape");
    let text = std::fs::read_to_string(&path).unwrap();
    let u = uri(&path);
    let mut c = Client::with(drape_lsp::Config { debounce: Duration::from_millis(300), kinematics: true });
    c.open(&path, &text);
    c.diagnostics(&u);
    // Out of Baxter's reach: the front end is happy, the kinematic check is not (E0401).
    let far = text
        .replace("use common::{present, flatten}", "use common::{flatten}")
        .replace("start right holds at present", "start right holds at (2 m, 0, 70 cm) pointing left");
    // A burst of keystrokes: versions 2..=6, each a different far pose; only the last is compiled.
    for v in 2..=6 {
        c.change(&path, v, &far.replace("(2 m,", &format!("(2.{v} m,")));
        let p = c.diagnostics(&u);
        assert_eq!(p["version"], v);
        assert!(codes(&p).is_empty(), "the front end finds nothing: {p}");
    }
    wait_log(&mut c, "checked the kinematics of");
    let p = c.diagnostics(&u);
    assert_eq!(p["version"], 6, "the compiled version is the latest: {p}");
    assert!(codes(&p).contains(&"E0401".to_string()), "{p}");
    // The grasp of `flatten` (in common.drape) cannot reach under the far start pose: shown at
    // the `do` that calls it, with the routine's statement as related information.
    let d = p["diagnostics"].as_array().unwrap().iter().find(|d| d["code"] == "E0401").unwrap().clone();
    let (line, col) = pos(&far, "do flatten", 0);
    assert_eq!(d["range"]["start"], json!({"line": line, "character": col}), "{d}");
    assert!(d["message"].as_str().unwrap().contains("in common.drape; in the routine called here"), "{d}");
    // What IK measured travels with it, as `drape check --format json` writes it.
    assert_eq!(d["data"]["kind"], "unreachable", "{d}");
    assert_eq!(d["data"]["arm"], "left", "{d}");
    assert!(d["data"]["position_error_mm"].as_f64().is_some_and(|mm| mm > 0.0), "{d}");
    let common = repo().join("strategies/common.drape");
    let related = &d["relatedInformation"][0]["location"];
    assert_eq!(related["uri"], uri(&common), "{d}");
    let ctext = std::fs::read_to_string(&common).unwrap();
    assert_eq!(related["range"]["start"]["line"], pos(&ctext, "grasp left at right", 0).0, "{d}");
    // No other kinematic check ran for the burst (within the debounce, each replaced the last).
    std::thread::sleep(Duration::from_millis(800));
    while let Ok(m) = c.conn.receiver.try_recv() {
        if let Message::Notification(n) = m {
            c.inbox.push(n);
        }
    }
    let more = c
        .inbox
        .iter()
        .filter(|n| {
            n.method == "window/logMessage"
                && n.params["message"].as_str().unwrap_or("").contains("checked the kinematics of")
        })
        .count();
    assert_eq!(more, 0, "one kinematic check for the burst: {:#?}", c.inbox);
    // Hover where the kinematic diagnostic is: what E0401 means and how to fix it.
    let start = &d["range"]["start"];
    let h = c.request(
        "textDocument/hover",
        at(&path, (start["line"].as_u64().unwrap() as u32, start["character"].as_u64().unwrap() as u32 + 1)),
    );
    assert!(h["contents"]["value"].as_str().unwrap().contains("E0401"), "{h}");
    assert!(c.shutdown());
}

#[test]
fn hover_definition_references_symbols_completion() {
    let root = repo();
    let strategy = root.join("strategies/towel/3.drape");
    let common = root.join("strategies/common.drape");
    let text = std::fs::read_to_string(&strategy).unwrap();
    let ctext = std::fs::read_to_string(&common).unwrap();
    let mut c = Client::with(drape_lsp::Config { debounce: Duration::from_millis(50), kinematics: false });
    c.open(&strategy, &text);
    c.open(&common, &ctext);

    // Hover: a pose with its numbers in base and docs, across `use`.
    let h = c.request("textDocument/hover", at(&strategy, pos(&text, "present", 1)));
    let v = h["contents"]["value"].as_str().unwrap();
    assert!(v.contains("pose present = (60 cm, 0, 70 cm) pointing left"), "{v}");
    assert!(v.contains("in `base`: (0.600, 0.000, 0.700) m, pointing left"), "{v}");
    assert!(v.contains("Where the holding arm presents the garment"), "{v}");
    assert!(v.contains("common.drape:"), "{v}");
    // A routine: its docs.
    let h = c.request("textDocument/hover", at(&strategy, pos(&text, "flatten", 2)));
    assert!(h["contents"]["value"].as_str().unwrap().contains("The flattening every strategy"), "{h}");
    // A tune where it is used: its fine-tune region.
    let (l, col) = pos(&ctext, "fine_tune bottom", 0);
    let h = c.request("textDocument/hover", at(&common, (l, col + 11)));
    let v = h["contents"]["value"].as_str().unwrap();
    // The region as the library writes it.
    let region = ctext.split("tune bottom = pick lowest search ").nth(1).and_then(|r| r.split_inclusive(')').next());
    let region = region.expect("common.drape declares `tune bottom` with a search box");
    assert!(v.contains("takes the lowest point") && v.contains(region), "{v}");
    // A const.
    let (l, col) = pos(&ctext, "by reach", 0);
    let v = c.request("textDocument/hover", at(&common, (l, col + 4)));
    assert!(v["contents"]["value"].as_str().unwrap().contains("const reach = 8 cm"), "{v}");
    // A statement of a strategy: the designed poses after it.
    let h = c.request("textDocument/hover", at(&strategy, pos(&text, "start right", 0)));
    let v = h["contents"]["value"].as_str().unwrap();
    assert!(v.contains("towel/3") && v.contains("right: (0.600, 0.000, 0.700) m"), "{v}");

    // Definition across `use`: `flatten` is in common.drape.
    let d = c.request("textDocument/definition", at(&strategy, pos(&text, "flatten", 2)));
    assert_eq!(d["uri"], uri(&common));
    let (l, col) = pos(&ctext, "routine flatten", 0);
    assert_eq!(d["range"]["start"], json!({"line": l, "character": col + 8}));
    // ... and from the `use` list; and the module path itself.
    let d = c.request("textDocument/definition", at(&strategy, pos(&text, "present", 0)));
    assert_eq!(
        (d["uri"].clone(), d["range"]["start"]["line"].clone()),
        (json!(uri(&common)), json!(pos(&ctext, "pose present", 0).0))
    );
    let d = c.request("textDocument/definition", at(&strategy, pos(&text, "common", 0)));
    assert_eq!(d["uri"], uri(&common));

    // References: `lay_down` is used once in common.drape; `present` by all 50 strategies.
    let (l, col) = pos(&ctext, "routine lay_down", 0);
    let refs = c.request(
        "textDocument/references",
        json!({"textDocument": {"uri": uri(&common)}, "position": {"line": l, "character": col + 9}, "context": {"includeDeclaration": false}}),
    );
    let refs = refs.as_array().unwrap();
    assert_eq!(refs.len(), 1, "{refs:?}");
    assert_eq!(refs[0]["range"]["start"]["line"], pos(&ctext, "do lay_down", 0).0);
    let refs = c.request(
        "textDocument/references",
        json!({"textDocument": at(&strategy, pos(&text, "present", 1))["textDocument"], "position": at(&strategy, pos(&text, "present", 1))["position"], "context": {"includeDeclaration": true}}),
    );
    let refs = refs.as_array().unwrap();
    let files: std::collections::BTreeSet<&str> = refs.iter().map(|r| r["uri"].as_str().unwrap()).collect();
    assert_eq!(files.len(), 51, "50 strategies and common.drape");
    // Each strategy: the `use` and the `start` (100), and the declaration.
    assert_eq!(refs.len(), 101, "{}", refs.len());

    // Symbols.
    let s = c.request("textDocument/documentSymbol", json!({"textDocument": {"uri": uri(&common)}}));
    let names: Vec<&str> = s.as_array().unwrap().iter().map(|s| s["name"].as_str().unwrap()).collect();
    for want in ["lift", "home left", "reach", "nearest", "garment towel", "present", "bottom", "flatten", "lay_down"] {
        assert!(names.contains(&want), "{want} in {names:?}");
    }
    let flatten = s.as_array().unwrap().iter().find(|s| s["name"] == "flatten").unwrap();
    assert_eq!(flatten["kind"], 12, "a function");
    assert_eq!(flatten["children"].as_array().unwrap().len(), 8, "its statements");
    let s = c.request("textDocument/documentSymbol", json!({"textDocument": {"uri": uri(&strategy)}}));
    assert_eq!(s[0]["name"], "strategy towel/3");

    // Completion: routines after `do`, units after a number, directions after `pointing`.
    let edit = text.replace("    do flatten\n", "    do \n    wait 3\n    move left to lift pointing \n");
    c.change(&strategy, 2, &edit);
    let labels = |v: &Value| -> Vec<String> {
        v.as_array().unwrap().iter().map(|i| i["label"].as_str().unwrap().to_string()).collect()
    };
    let (l, col) = pos(&edit, "do \n", 0);
    let got = labels(&c.request("textDocument/completion", at(&strategy, (l, col + 3))));
    assert_eq!(got, ["flatten"], "the routines in scope");
    let (l, col) = pos(&edit, "wait 3", 0);
    let got = labels(&c.request("textDocument/completion", at(&strategy, (l, col + 6))));
    for u in ["cm", "mm", "m", "deg", "s", "ms", "cm/s"] {
        assert!(got.contains(&u.to_string()), "{u} in {got:?}");
    }
    let (l, col) = pos(&edit, "pointing \n", 0);
    let got = labels(&c.request("textDocument/completion", at(&strategy, (l, col + 9))));
    for d in ["down", "left", "up", "-z"] {
        assert!(got.contains(&d.to_string()), "{d} in {got:?}");
    }
    // At the start of a statement: statement keywords and the names in scope.
    let (l, _) = pos(&edit, "wait 3", 0);
    let got = labels(&c.request("textDocument/completion", at(&strategy, (l, 4))));
    for k in ["grasp", "release", "move", "present", "flatten"] {
        assert!(got.contains(&k.to_string()), "{k} in {got:?}");
    }
    // In a `use` list: what the module defines.
    let edit2 = text.replace("use common::{present, flatten}", "use common::{present, flatten, }");
    c.change(&strategy, 3, &edit2);
    let (l, col) = pos(&edit2, "flatten, }", 0);
    let got = labels(&c.request("textDocument/completion", at(&strategy, (l, col + 9))));
    for k in ["lift", "reach", "lay_down", "bottom"] {
        assert!(got.contains(&k.to_string()), "{k} in {got:?}");
    }
    assert!(c.shutdown());
}

#[test]
fn formatting_is_drape_fmt_and_fixes_cover_units_and_imports() {
    let root = repo();
    let path = root.join("strategies/towel/3.drape");
    let mut c = Client::with(drape_lsp::Config { debounce: Duration::from_millis(50), kinematics: false });
    let ugly = "use common::{present,flatten, lift}\nstrategy towel/3 {\n  start right holds at present\n      wait 3\n  do flatten\n}\n";
    c.open(&path, ugly);
    let p = c.diagnostics(&uri(&path));
    let mut found = codes(&p);
    found.sort();
    assert_eq!(found, ["E0202", "W0201"], "{p}");
    let edits = c.request(
        "textDocument/formatting",
        json!({"textDocument": {"uri": uri(&path)}, "options": {"tabSize": 4, "insertSpaces": true}}),
    );
    assert_eq!(edits.as_array().unwrap().len(), 1);
    assert_eq!(edits[0]["newText"].as_str().unwrap(), drape_grammar::format(ugly).unwrap());
    assert_eq!(edits[0]["range"]["start"], json!({"line": 0, "character": 0}));
    assert_eq!(edits[0]["range"]["end"], json!({"line": 6, "character": 0}));
    // Code actions over the whole file: the missing unit and the unused import.
    let all = json!({"start": {"line": 0, "character": 0}, "end": {"line": 6, "character": 0}});
    let actions = c.request(
        "textDocument/codeAction",
        json!({"textDocument": {"uri": uri(&path)}, "range": all, "context": {"diagnostics": []}}),
    );
    let titles: Vec<&str> = actions.as_array().unwrap().iter().map(|a| a["title"].as_str().unwrap()).collect();
    assert!(titles.contains(&"Remove the unused import `lift`"), "{titles:?}");
    let unit =
        actions.as_array().unwrap().iter().find(|a| a["title"].as_str().unwrap().starts_with("Write `3 ")).unwrap();
    assert_eq!(unit["edit"]["changes"][uri(&path)][0]["newText"], "3 s");
    let remove = actions.as_array().unwrap().iter().find(|a| a["title"] == "Remove the unused import `lift`").unwrap();
    // Removing `, lift`: from the end of `flatten` to the end of `lift`.
    assert_eq!(
        remove["edit"]["changes"][uri(&path)][0]["range"],
        json!({"start": {"line": 0, "character": 28}, "end": {"line": 0, "character": 34}})
    );
    // A file that does not parse: formatting fails with the reason, the server goes on.
    c.change(&path, 2, "strategy towel/3 {\n  start right holds at\n");
    let err = c
        .call(
            "textDocument/formatting",
            json!({"textDocument": {"uri": uri(&path)}, "options": {"tabSize": 4, "insertSpaces": true}}),
        )
        .unwrap_err();
    assert!(err["message"].as_str().unwrap().contains("cannot format: line"), "{err}");
    let p = c.diagnostics_where(&uri(&path), |p| p["version"] == 2);
    assert_eq!(codes(&p), ["E0101"]);
    assert!(c.shutdown());
}

#[test]
fn bad_requests_deleted_files_and_broken_libraries_do_not_stop_the_server() {
    // A copy of the library (with the robot description its workcell names).
    let tmp = tempfile::tempdir().unwrap();
    let lib = tmp.path().join("strategies");
    std::fs::create_dir_all(lib.join("towel")).unwrap();
    std::fs::create_dir_all(tmp.path().join("robot")).unwrap();
    let root = repo();
    for f in ["workcell.ron", "common.drape", "towel/3.drape", "towel/1.drape"] {
        std::fs::copy(root.join("strategies").join(f), lib.join(f)).unwrap();
    }
    std::fs::copy(root.join("robot/baxter.ron"), tmp.path().join("robot/baxter.ron")).unwrap();
    let lib = lib.canonicalize().unwrap();
    let strategy = lib.join("towel/3.drape");
    let text = std::fs::read_to_string(&strategy).unwrap();
    let mut c = Client::start();

    // Before anything is open: unknown methods, bad params, unopened and missing files.
    let e = c.call("drape/unknown", json!({})).unwrap_err();
    assert_eq!(e["code"], -32601);
    let e = c.call("textDocument/hover", json!({"nonsense": true})).unwrap_err();
    assert_eq!(e["code"], -32602);
    let e = c.call("textDocument/hover", at(&lib.join("nope.drape"), (0, 0))).unwrap_err();
    assert!(e["message"].as_str().unwrap().contains("not open"), "{e}");
    let e = c
        .call(
            "textDocument/definition",
            json!({"textDocument": {"uri": "untitled:1"}, "position": {"line": 0, "character": 0}}),
        )
        .unwrap_err();
    assert!(e["message"].as_str().unwrap().contains("not a file URI"), "{e}");
    c.notify(
        "textDocument/didChange",
        json!({"textDocument": {"uri": uri(&strategy), "version": 9}, "contentChanges": [{"text": "x"}]}),
    );
    c.notify("textDocument/didOpen", json!({"garbage": 1}));
    c.notify("drape/whatever", json!(null));
    // An unopened file on disk is served from disk.
    let s = c.request("textDocument/documentSymbol", json!({"textDocument": {"uri": uri(&strategy)}}));
    assert_eq!(s[0]["name"], "strategy towel/3");
    // Positions far outside the text are clamped.
    c.open(&strategy, &text);
    c.diagnostics(&uri(&strategy));
    let h = c.request("textDocument/hover", at(&strategy, (9999, 9999)));
    assert!(h.is_null() || h["contents"].is_object());

    // The file is deleted while open: the editor's text is still checked.
    std::fs::remove_file(&strategy).unwrap();
    let typo = text.replace("do flatten", "do flaten");
    c.change(&strategy, 2, &typo);
    let p = c.diagnostics_where(&uri(&strategy), |p| p["version"] == 2);
    assert!(codes(&p).contains(&"E0201".to_string()), "{p}");
    let d = c.request("textDocument/definition", at(&strategy, pos(&typo, "present", 1)));
    assert_eq!(d["uri"], uri(&lib.join("common.drape")));

    // The library's module breaks: the strategy says so on its `use` line.
    let common = lib.join("common.drape");
    let ctext = std::fs::read_to_string(&common).unwrap();
    c.open(&common, &ctext.replace("pose lift = (55 cm, 1 cm, 40 cm)", "pose lift = (55 cm, 1 cm"));
    let p = c.diagnostics(&uri(&common));
    assert_eq!(codes(&p), ["E0101"], "{p}");
    let p = c.diagnostics_where(&uri(&strategy), |p| {
        p["diagnostics"]
            .as_array()
            .is_some_and(|d| d.iter().any(|d| d["message"].as_str().unwrap_or("").contains("imported module")))
    });
    let d = p["diagnostics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|d| d["message"].as_str().unwrap().contains("imported module"))
        .unwrap();
    assert_eq!(d["range"]["start"]["line"], pos(&typo, "use common", 0).0, "{d}");
    assert!(d["message"].as_str().unwrap().contains("common.drape has 1 error"), "{d}");
    // A broken workcell: a diagnostic, no kinematics, still serving.
    std::fs::write(lib.join("workcell.ron"), "(name: ").unwrap();
    c.notify(
        "workspace/didChangeWatchedFiles",
        json!({"changes": [{"uri": uri(&lib.join("workcell.ron")), "type": 2}]}),
    );
    let p = c.diagnostics_where(&uri(&strategy), |p| {
        p["diagnostics"]
            .as_array()
            .is_some_and(|d| d.iter().any(|d| d["message"].as_str().unwrap_or("").contains("kinematic checks are off")))
    });
    assert!(!p["diagnostics"].as_array().unwrap().is_empty());
    // A second initialize is refused; the server still answers.
    let e = c.call("initialize", json!({"capabilities": {}})).unwrap_err();
    assert_eq!(e["code"], -32600);
    let s = c.request("textDocument/documentSymbol", json!({"textDocument": {"uri": uri(&strategy)}}));
    assert_eq!(s[0]["name"], "strategy towel/3");
    // Closing clears the diagnostics.
    c.notify("textDocument/didClose", json!({"textDocument": {"uri": uri(&strategy)}}));
    let p = c.diagnostics_where(&uri(&strategy), |p| p.get("version").is_none_or(Value::is_null));
    assert_eq!(p["diagnostics"], json!([]));
    // After shutdown, requests are refused.
    assert_eq!(c.request("shutdown", Value::Null), Value::Null);
    let e = c.call("textDocument/documentSymbol", json!({"textDocument": {"uri": uri(&common)}})).unwrap_err();
    assert_eq!(e["code"], -32600);
    c.notify("exit", Value::Null);
    assert!(c.server.take().unwrap().join().unwrap());
}

#[test]
fn requests_before_initialize_are_refused_and_exit_without_shutdown_is_not_clean() {
    let (server, client) = Connection::memory();
    let handle = std::thread::spawn(move || drape_lsp::serve(server, drape_lsp::Config::default()));
    client.sender.send(Message::Request(Request::new(1.into(), "textDocument/hover".into(), json!({})))).unwrap();
    match client.receiver.recv_timeout(Duration::from_secs(10)).unwrap() {
        Message::Response(r) => assert_eq!(serde_json::to_value(&r).unwrap()["error"]["code"], -32002),
        other => panic!("{other:?}"),
    }
    client.sender.send(Message::Notification(Notification::new("exit".into(), Value::Null))).unwrap();
    assert!(!handle.join().unwrap());
}

#[test]
fn incremental_changes_count_utf16_columns() {
    let path = repo().join("strategies/towel/3.drape");
    let text = std::fs::read_to_string(&path).unwrap();
    let u = uri(&path);
    let mut c = Client::with(drape_lsp::Config { debounce: Duration::from_millis(50), kinematics: false });
    c.open(&path, &text);
    c.diagnostics(&u);
    let edit = |c: &Client, version: i64, range: Value, new: &str| {
        c.notify(
            "textDocument/didChange",
            json!({"textDocument": {"uri": u, "version": version}, "contentChanges": [{"range": range, "text": new}]}),
        );
    };
    let range =
        |l: u32, a: u32, b: u32| json!({"start": {"line": l, "character": a}, "end": {"line": l, "character": b}});
    let (l, col) = pos(&text, "do flatten", 0);
    // A comment with a character outside the BMP (2 UTF-16 units) and one inside (1 unit).
    edit(&c, 2, range(l, col + 10, col + 10), " // 𝄞é x");
    // `x` is at UTF-16 column col + 10 + 4 + 2 + 1 + 1 (its byte column is 3 further on).
    edit(&c, 3, range(l, col + 18, col + 19), "y z");
    // Two spaces where the formatter wants one, and a typo.
    edit(&c, 4, range(l, col + 2, col + 3), "  ");
    let (ls, cs) = pos(&text, "present", 1);
    edit(&c, 5, range(ls, cs, cs + 7), "presnt");
    let expected = text
        .replace("do flatten", "do  flatten // 𝄞é y z")
        .replace("start right holds at present", "start right holds at presnt");
    let p = c.diagnostics_where(&u, |p| p["version"] == 5);
    let d = p["diagnostics"].as_array().unwrap().iter().find(|d| d["code"] == "E0201").expect("E0201").clone();
    assert_eq!(d["range"], range(ls, cs, cs + 6));
    // The server's text is the expected one: its formatting is `drape fmt` of it.
    let edits = c.request(
        "textDocument/formatting",
        json!({"textDocument": {"uri": u}, "options": {"tabSize": 4, "insertSpaces": true}}),
    );
    assert_eq!(edits[0]["newText"].as_str().unwrap(), drape_grammar::format(&expected).unwrap());
    assert!(c.shutdown());
}

#[test]
fn hover_shows_joints_and_limits_after_the_kinematic_check() {
    let path = repo().join("strategies/towel/3.drape");
    let text = std::fs::read_to_string(&path).unwrap();
    let u = uri(&path);
    let mut c = Client::start();
    c.open(&path, &text);
    c.diagnostics(&u);
    wait_log(&mut c, "checked the kinematics of");
    c.diagnostics(&u);
    let h = c.request("textDocument/hover", at(&path, pos(&text, "do flatten", 0)));
    let v = h["contents"]["value"].as_str().unwrap();
    // The designed poses after the routine's last step, and the plan's joints at its end.
    assert!(v.contains("**towel/3**: ") && v.contains("steps; after it:"), "{v}");
    assert!(v.contains("- left: (") && v.contains("- right: ("), "{v}");
    assert!(v.contains("**plan** towel/3"), "{v}");
    assert!(v.contains("- left joints (") && v.contains("- right joints ("), "{v}");
    assert!(v.contains("nearest limit: left_") && v.contains("deg away"), "{v}");
    // A code in a comment: `drape explain`.
    let commented = text.replace("    do flatten", "    // the envelopes: E0406\n    do flatten");
    c.change(&path, 2, &commented);
    c.diagnostics(&u);
    let (l, col) = pos(&commented, "E0406", 0);
    let h = c.request("textDocument/hover", at(&path, (l, col + 2)));
    let v = h["contents"]["value"].as_str().unwrap();
    assert!(v.starts_with("**E0406** `envelope-unreachable` (error)"), "{v}");
    assert!(v.contains("**Fix**") && v.contains("**Example**"), "{v}");
    assert!(c.shutdown());
}

#[test]
fn a_module_is_checked_through_the_strategies_that_run_its_routines() {
    let common = repo().join("strategies/common.drape");
    let text = std::fs::read_to_string(&common).unwrap();
    let u = uri(&common);
    let mut c = Client::start();
    c.open(&common, &text);
    assert_eq!(c.diagnostics(&u)["diagnostics"], json!([]));
    wait_log(&mut c, "checked the kinematics of");
    assert_eq!(c.diagnostics(&u)["diagnostics"], json!([]), "the library compiles");
    // Hover on a routine's statement: the designed poses in the first strategies that run it.
    let h = c.request("textDocument/hover", at(&common, pos(&text, "release right", 0)));
    let v = h["contents"]["value"].as_str().unwrap();
    assert!(v.contains("**jeans/1**: 1 step; after it:") && v.contains("and 47 more strategies that run it"), "{v}");

    // Without `release right`, `grasp right` finds the right gripper closed: a front-end error
    // only the strategies' expansion of `flatten` finds, shown once in the routine.
    let held = text.replacen("    release right\n", "", 1);
    c.change(&common, 2, &held);
    let p = c.diagnostics(&u);
    assert_eq!(p["version"], 2);
    // (Both grippers then hold through `lay_down`'s stretch: E0310, once per shape's limit.)
    let mut found = codes(&p);
    found.dedup();
    assert_eq!(found, ["E0310", "E0303"], "{p}");
    let d = p["diagnostics"].as_array().unwrap().iter().find(|d| d["code"] == "E0303").unwrap();
    let (l, col) = pos(&held, "grasp right at left", 0);
    assert_eq!(d["range"]["start"], json!({"line": l, "character": col + 6}), "{d}");
    let related = d["relatedInformation"].as_array().unwrap();
    assert_eq!(related.len(), 8, "call sites, at most 8: {d}");
    assert!(related.iter().all(|r| r["location"]["uri"].as_str().unwrap().contains("/strategies/jeans/")), "{d}");
    assert!(d["message"].as_str().unwrap().contains("note: found through 92 more call sites than listed"), "{d}");

    // A kinematic error in `lay_down`: once, after the library-wide kinematic check.
    let high = text.replace("move both by (10 cm, 0, 10 cm)", "move both by (10 cm, 0, 150 cm)");
    c.change(&common, 3, &high);
    assert_eq!(c.diagnostics(&u)["diagnostics"], json!([]), "the front end is happy");
    wait_log(&mut c, "checked the kinematics of");
    let p = c.diagnostics(&u);
    assert_eq!(p["version"], 3);
    let kin: Vec<&Value> = p["diagnostics"].as_array().unwrap().iter().collect();
    assert!(!kin.is_empty(), "{p}");
    // E0401 on the edited statement (the stretch's range check, which verifies the motions after
    // it, may fail too: E0406), all in `lay_down`.
    let line = pos(&high, "move both by (10 cm, 0, 150 cm)", 0).0;
    assert!(kin.iter().any(|d| d["code"] == "E0401" && d["range"]["start"]["line"] == line), "{p}");
    let routine = pos(&high, "routine lay_down", 0).0;
    assert!(kin.iter().all(|d| d["range"]["start"]["line"].as_u64().unwrap() > routine as u64), "{p}");
    let mut keys: Vec<String> = kin.iter().map(|d| format!("{} {}", d["code"], d["message"])).collect();
    keys.dedup();
    assert_eq!(keys.len(), kin.len(), "no duplicates: {p}");
    assert!(c.shutdown());
}

#[test]
fn a_running_kinematic_check_stops_when_the_text_changes() {
    // A module's check lowers the library's 50 strategies, a batch at a time: a change while it
    // runs stops it at the next batch, and only the new version's result is published.
    let common = repo().join("strategies/common.drape");
    let text = std::fs::read_to_string(&common).unwrap();
    let u = uri(&common);
    let mut c = Client::with(drape_lsp::Config { debounce: Duration::ZERO, kinematics: true });
    c.open(&common, &text);
    assert_eq!(c.diagnostics(&u)["version"], 1);
    // The check of version 1 starts at once; change the text while it runs.
    std::thread::sleep(Duration::from_millis(150));
    c.change(&common, 2, &text.replace("const clear = 5 cm", "const clear = 4 cm"));
    assert_eq!(c.diagnostics(&u)["version"], 2);
    wait_log(&mut c, "cancelled the kinematic check of");
    wait_log(&mut c, "checked the kinematics of");
    let p = c.diagnostics(&u);
    assert_eq!(p["version"], 2, "{p}");
    // Version 1 never got a kinematic result.
    assert!(
        !c.inbox.iter().any(|n| n.method == "textDocument/publishDiagnostics" && n.params["version"] == 1),
        "{:#?}",
        c.inbox
    );
    assert!(c.shutdown());
}

#[test]
fn a_change_rechecks_the_open_documents_that_import_it() {
    let root = repo().join("strategies");
    let (t3, t1, common) = (root.join("towel/3.drape"), root.join("towel/1.drape"), root.join("common.drape"));
    let mut c = Client::with(drape_lsp::Config { debounce: Duration::from_millis(50), kinematics: false });
    for p in [&t3, &t1, &common] {
        c.open(p, &std::fs::read_to_string(p).unwrap());
        c.diagnostics(&uri(p));
    }
    let published = |c: &mut Client| -> Vec<String> {
        // A request answered means every notification before it was handled.
        c.request("textDocument/documentSymbol", json!({"textDocument": {"uri": uri(&t3)}}));
        let got = c
            .inbox
            .iter()
            .filter(|n| n.method == "textDocument/publishDiagnostics")
            .map(|n| n.params["uri"].as_str().unwrap().rsplit("strategies/").next().unwrap().to_string())
            .collect();
        c.inbox.clear();
        got
    };
    published(&mut c);
    // A strategy: only itself (nothing imports it).
    let text = std::fs::read_to_string(&t3).unwrap();
    c.change(&t3, 2, &format!("{text}// more\n"));
    assert_eq!(published(&mut c), ["towel/3.drape"]);
    // The module: itself, then the two open strategies that import it.
    let ctext = std::fs::read_to_string(&common).unwrap();
    c.change(&common, 2, &ctext.replace("const clear = 5 cm", "const clear = 5.5 cm"));
    assert_eq!(published(&mut c), ["common.drape", "towel/1.drape", "towel/3.drape"]);
    assert!(c.shutdown());
}
