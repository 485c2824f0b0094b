//! The main loop: requests and notifications from the client, outcomes from the kinematics worker.

use std::collections::HashMap;
use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use crossbeam_channel::{Receiver, Sender, select};
use drape_compiler::Target;
use lsp_server::{Connection, ErrorCode, Message, Notification, Request, RequestId, Response};
use lsp_types::notification::Notification as _;
use lsp_types::request::Request as _;
use lsp_types::{
    CodeActionKind, CodeActionOrCommand, CodeActionProviderCapability, CompletionOptions, CompletionResponse,
    DiagnosticSeverity, Hover, HoverContents, HoverProviderCapability, InitializeResult, MarkupContent, MarkupKind,
    OneOf, Position, PublishDiagnosticsParams, Range, SaveOptions, ServerCapabilities, ServerInfo,
    TextDocumentSyncCapability, TextDocumentSyncKind, TextDocumentSyncOptions, TextDocumentSyncSaveOptions, Url,
    WorkspaceEdit, notification as n, request as r,
};

use crate::diagnostics::{Published, check_paths, check_scope, plain_error, to_lsp};
use crate::features::{self, Analysis};
use crate::kinematics::{self, Job, Outcome, Versions};
use crate::text::{canon, uri_to_path};
use crate::workspace::{Document, Workspace};

/// How the server runs.
#[derive(Debug, Clone)]
pub struct Config {
    /// Quiet time after the last change before the kinematic checks run.
    pub debounce: Duration,
    /// Whether to run the kinematic checks at all.
    pub kinematics: bool,
}

impl Default for Config {
    fn default() -> Config {
        Config { debounce: Duration::from_millis(300), kinematics: true }
    }
}

/// What is known about an open document beyond its text.
#[derive(Default)]
struct DocState {
    /// The front end's diagnostics of the current version.
    front: Vec<Published>,
    /// What the last kinematic check added to the front end's, kept until the next one is done
    /// while the front end is clean (so that they do not flicker away at every keystroke).
    kinematic: Vec<Published>,
    /// Strategies and plans, for hover.
    analysis: Analysis,
    /// The library's target.
    target: Option<Arc<Target>>,
    /// The modules it imports, directly or not (a change to one of them rechecks it).
    imports: Vec<PathBuf>,
}

struct Server {
    sender: Sender<Message>,
    ws: Workspace,
    state: HashMap<PathBuf, DocState>,
    versions: Versions,
    generation: i32,
    jobs: Option<Sender<Job>>,
    initialized: bool,
    shutdown: bool,
}

/// Serves one client on `connection` until `exit` (or the client is gone). Returns whether the
/// client shut the server down properly (`shutdown`, then `exit`).
pub fn serve(connection: Connection, config: Config) -> bool {
    let versions: Versions = Arc::new(Mutex::new(HashMap::new()));
    let (jobs, outcomes): (Option<Sender<Job>>, Receiver<Outcome>) = if config.kinematics {
        let (j, o) = kinematics::spawn(config.debounce, versions.clone());
        (Some(j), o)
    } else {
        (None, crossbeam_channel::never())
    };
    let mut server = Server {
        sender: connection.sender.clone(),
        ws: Workspace::default(),
        state: HashMap::new(),
        versions,
        generation: 0,
        jobs,
        initialized: false,
        shutdown: false,
    };
    loop {
        select! {
            recv(connection.receiver) -> msg => match msg {
                Ok(Message::Notification(not)) if not.method == n::Exit::METHOD => return server.shutdown,
                Ok(msg) => server.handle(msg),
                Err(_) => return false,
            },
            recv(outcomes) -> outcome => if let Ok(o) = outcome {
                server.on_outcome(o);
            },
        }
    }
}

/// A request handler's failure.
struct Failure(i32, String);

type Answer = Result<serde_json::Value, Failure>;

fn params<P: serde::de::DeserializeOwned>(req: &Request) -> Result<P, Failure> {
    serde_json::from_value(req.params.clone())
        .map_err(|e| Failure(ErrorCode::InvalidParams as i32, format!("invalid params for {}: {e}", req.method)))
}

fn json<T: serde::Serialize>(v: T) -> Answer {
    serde_json::to_value(v).map_err(|e| Failure(ErrorCode::InternalError as i32, e.to_string()))
}

impl Server {
    fn send(&self, msg: impl Into<Message>) {
        let _ = self.sender.send(msg.into());
    }

    fn notify<N: lsp_types::notification::Notification>(&self, params: N::Params) {
        self.send(Notification::new(N::METHOD.to_string(), params));
    }

    fn log(&self, message: impl Into<String>) {
        self.notify::<n::LogMessage>(lsp_types::LogMessageParams {
            typ: lsp_types::MessageType::LOG,
            message: message.into(),
        });
    }

    fn handle(&mut self, msg: Message) {
        match msg {
            Message::Request(req) => {
                let id = req.id.clone();
                let method = req.method.clone();
                let answer = std::panic::catch_unwind(AssertUnwindSafe(|| self.request(req))).unwrap_or_else(|_| {
                    Err(Failure(ErrorCode::InternalError as i32, format!("{method} failed inside the server")))
                });
                self.respond(id, answer);
            }
            Message::Notification(not) => {
                let method = not.method.clone();
                if std::panic::catch_unwind(AssertUnwindSafe(|| self.notification(not))).is_err() {
                    self.log(format!("drape lsp: {method} failed inside the server; still serving"));
                }
            }
            // Responses to requests the server never sends.
            Message::Response(_) => {}
        }
    }

    fn respond(&self, id: RequestId, answer: Answer) {
        let resp = match answer {
            Ok(v) => Response::new_ok(id, v),
            Err(Failure(code, message)) => Response::new_err(id, code, message),
        };
        self.send(resp);
    }

    fn request(&mut self, req: Request) -> Answer {
        if req.method == r::Initialize::METHOD {
            if self.initialized {
                return Err(Failure(ErrorCode::InvalidRequest as i32, "initialize was already called".into()));
            }
            self.initialized = true;
            return json(InitializeResult {
                capabilities: capabilities(),
                server_info: Some(ServerInfo { name: "drape".into(), version: Some(env!("CARGO_PKG_VERSION").into()) }),
            });
        }
        if !self.initialized {
            return Err(Failure(ErrorCode::ServerNotInitialized as i32, "initialize first".into()));
        }
        if req.method == r::Shutdown::METHOD {
            self.shutdown = true;
            return Ok(serde_json::Value::Null);
        }
        if self.shutdown {
            return Err(Failure(ErrorCode::InvalidRequest as i32, "the server is shutting down".into()));
        }
        match req.method.as_str() {
            r::HoverRequest::METHOD => {
                let p: lsp_types::HoverParams = params(&req)?;
                let tp = p.text_document_position_params;
                let (path, doc) = self.current_document(&tp.text_document.uri)?;
                let offset = doc.lines.offset(&doc.text, tp.position);
                let st = self.state.get(&path);
                let analysis = st.map(|s| s.analysis.clone()).unwrap_or_default();
                let target = st.and_then(|s| s.target.clone()).or_else(|| self.ws.target(&path).ok());
                let mut text = features::hover(&self.ws, &path, &doc, &analysis, target.as_deref(), offset);
                // The diagnostics here: what their codes mean.
                if let Some(st) = st {
                    let mut seen = Vec::new();
                    for p in st.front.iter().chain(&st.kinematic) {
                        let d = &p.diagnostic;
                        if contains(d.range, tp.position)
                            && let Some(lsp_types::NumberOrString::String(c)) = &d.code
                            && !seen.contains(c)
                            && let Some(code) = drape_grammar::diagnostics::Code::lookup(c)
                        {
                            seen.push(c.clone());
                            let i = code.info();
                            let s = text.get_or_insert_with(String::new);
                            if !s.is_empty() {
                                s.push_str("\n\n---\n\n");
                            }
                            s.push_str(&format!("**{}** `{}`: {}\n\n**Fix** {}", i.id, i.name, i.summary, i.fix));
                        }
                    }
                }
                json(text.map(|t| Hover {
                    contents: HoverContents::Markup(MarkupContent { kind: MarkupKind::Markdown, value: t }),
                    range: None,
                }))
            }
            r::GotoDefinition::METHOD => {
                let p: lsp_types::GotoDefinitionParams = params(&req)?;
                let tp = p.text_document_position_params;
                let (path, doc) = self.current_document(&tp.text_document.uri)?;
                let offset = doc.lines.offset(&doc.text, tp.position);
                json(features::definition(&self.ws, &path, &doc, offset).map(lsp_types::GotoDefinitionResponse::Scalar))
            }
            r::References::METHOD => {
                let p: lsp_types::ReferenceParams = params(&req)?;
                let tp = p.text_document_position;
                let (path, doc) = self.current_document(&tp.text_document.uri)?;
                let offset = doc.lines.offset(&doc.text, tp.position);
                json(features::references(&self.ws, &path, &doc, offset, p.context.include_declaration))
            }
            r::DocumentSymbolRequest::METHOD => {
                let p: lsp_types::DocumentSymbolParams = params(&req)?;
                let (_, doc) = self.document(&p.text_document.uri)?;
                json(lsp_types::DocumentSymbolResponse::Nested(features::symbols(&doc)))
            }
            r::Completion::METHOD => {
                let p: lsp_types::CompletionParams = params(&req)?;
                let tp = p.text_document_position;
                let (path, doc) = self.document(&tp.text_document.uri)?;
                let offset = doc.lines.offset(&doc.text, tp.position);
                json(CompletionResponse::Array(features::complete(&self.ws, &path, &doc, offset)))
            }
            r::Formatting::METHOD => {
                let p: lsp_types::DocumentFormattingParams = params(&req)?;
                let (_, doc) = self.document(&p.text_document.uri)?;
                match features::format(&doc) {
                    Ok(edits) => json(edits),
                    Err(why) => Err(Failure(ErrorCode::RequestFailed as i32, why)),
                }
            }
            r::CodeActionRequest::METHOD => {
                let p: lsp_types::CodeActionParams = params(&req)?;
                let (path, _) = self.document(&p.text_document.uri)?;
                let mut actions = Vec::new();
                if let Some(st) = self.state.get(&path) {
                    for pd in st.front.iter().chain(&st.kinematic) {
                        let Some(fix) = &pd.fix else { continue };
                        if !overlaps(pd.diagnostic.range, p.range) {
                            continue;
                        }
                        let changes = HashMap::from([(p.text_document.uri.clone(), fix.edits.clone())]);
                        actions.push(CodeActionOrCommand::CodeAction(lsp_types::CodeAction {
                            title: fix.title.clone(),
                            kind: Some(CodeActionKind::QUICKFIX),
                            diagnostics: Some(vec![pd.diagnostic.clone()]),
                            edit: Some(WorkspaceEdit { changes: Some(changes), ..Default::default() }),
                            is_preferred: Some(true),
                            ..Default::default()
                        }));
                    }
                }
                json(actions)
            }
            other => Err(Failure(ErrorCode::MethodNotFound as i32, format!("drape lsp does not handle `{other}`"))),
        }
    }

    /// An open document, or the file on disk as a document; an error for a file that is neither.
    /// While the text does not parse, its index is the last one that did: names for completion
    /// are still there, but its spans no longer match the text, so navigation waits.
    fn current_document(&self, uri: &Url) -> Result<(PathBuf, Document), Failure> {
        let (path, mut doc) = self.document(uri)?;
        if !doc.index_current {
            doc.index = Arc::new(crate::index::FileIndex::default());
        }
        Ok((path, doc))
    }

    /// An open document, or the file on disk as a document; an error for a file that is neither.
    fn document(&self, uri: &Url) -> Result<(PathBuf, Document), Failure> {
        let fail = |why: String| Failure(ErrorCode::RequestFailed as i32, why);
        let path = uri_to_path(uri).ok_or_else(|| fail(format!("{uri} is not a file URI")))?;
        let path = canon(&path);
        if let Some(d) = self.ws.docs.get(&path) {
            return Ok((path, d.clone()));
        }
        let text =
            self.ws.text(&path).ok_or_else(|| fail(format!("{} is not open and cannot be read", path.display())))?;
        Ok((path, Document::new(uri.clone(), 0, text.to_string(), None)))
    }

    fn notification(&mut self, not: Notification) {
        if !self.initialized {
            return;
        }
        match not.method.as_str() {
            n::DidOpenTextDocument::METHOD => {
                let Ok(p) = serde_json::from_value::<lsp_types::DidOpenTextDocumentParams>(not.params) else {
                    return self.log("drape lsp: invalid didOpen params");
                };
                let td = p.text_document;
                self.open(td.uri, td.version, td.text);
            }
            n::DidChangeTextDocument::METHOD => {
                let Ok(p) = serde_json::from_value::<lsp_types::DidChangeTextDocumentParams>(not.params) else {
                    return self.log("drape lsp: invalid didChange params");
                };
                let Some(path) = uri_to_path(&p.text_document.uri).map(|p| canon(&p)) else { return };
                let Some(doc) = self.ws.docs.get(&path) else {
                    return self.log(format!("drape lsp: didChange for {} which is not open", path.display()));
                };
                let mut text = doc.text.to_string();
                for change in p.content_changes {
                    match change.range {
                        Some(range) => {
                            let lines = crate::text::LineIndex::new(&text);
                            let span = lines.span(&text, range);
                            text.replace_range(span.start..span.end, &change.text);
                        }
                        None => text = change.text,
                    }
                }
                self.open(p.text_document.uri, p.text_document.version, text);
            }
            n::DidSaveTextDocument::METHOD => {
                let Ok(p) = serde_json::from_value::<lsp_types::DidSaveTextDocumentParams>(not.params) else { return };
                let Some(path) = uri_to_path(&p.text_document.uri).map(|p| canon(&p)) else { return };
                match (p.text, self.ws.docs.get(&path)) {
                    (Some(text), Some(doc)) => {
                        let (uri, version) = (doc.uri.clone(), doc.version);
                        self.open(uri, version, text);
                    }
                    _ => self.recheck_all(),
                }
            }
            n::DidCloseTextDocument::METHOD => {
                let Ok(p) = serde_json::from_value::<lsp_types::DidCloseTextDocumentParams>(not.params) else { return };
                let Some(path) = uri_to_path(&p.text_document.uri).map(|p| canon(&p)) else { return };
                self.ws.docs.remove(&path);
                self.state.remove(&path);
                if let Ok(mut v) = self.versions.lock() {
                    v.remove(&path);
                }
                self.notify::<n::PublishDiagnostics>(PublishDiagnosticsParams {
                    uri: p.text_document.uri,
                    diagnostics: Vec::new(),
                    version: None,
                });
                self.recheck_all();
            }
            n::DidChangeWatchedFiles::METHOD => {
                // A workcell, a robot description or a module changed on disk.
                self.ws.forget_targets();
                self.recheck_all();
            }
            n::Initialized::METHOD | n::Cancel::METHOD | n::SetTrace::METHOD => {}
            other if other.starts_with("$/") => {}
            other => self.log(format!("drape lsp: ignoring notification `{other}`")),
        }
    }

    /// A document opened or changed: store it, check it and the other open documents (one may
    /// import it) at once, queue their kinematic checks.
    fn open(&mut self, uri: Url, version: i32, text: String) {
        let Some(path) = uri_to_path(&uri).map(|p| canon(&p)) else {
            return self.log(format!("drape lsp: {uri} is not a file; not checked"));
        };
        let previous = self.ws.docs.get(&path).map(|d| d.index.clone());
        self.ws.docs.insert(path.clone(), Document::new(uri, version, text, previous));
        // The other open documents that import this one (directly or not) change with it.
        let mut others: Vec<PathBuf> = self
            .ws
            .docs
            .keys()
            .filter(|p| **p != path && self.state.get(*p).is_some_and(|st| st.imports.contains(&path)))
            .cloned()
            .collect();
        others.sort();
        self.check(&path);
        for p in others {
            self.check(&p);
        }
    }

    fn recheck_all(&mut self) {
        let mut all: Vec<PathBuf> = self.ws.docs.keys().cloned().collect();
        all.sort();
        for p in all {
            self.check(&p);
        }
    }

    /// The front end on a document now; its kinematic checks queued when it is clean.
    fn check(&mut self, path: &Path) {
        let Some(doc) = self.ws.docs.get(path).cloned() else { return };
        self.generation += 1;
        let generation = self.generation;
        if let Ok(mut v) = self.versions.lock() {
            v.insert(path.to_path_buf(), generation);
        }
        let target = self.ws.target(path);
        let overlay = self.ws.overlay();
        let paths = check_scope(path, &doc.index);
        let report = check_paths(&overlay, &paths, target.as_ref().ok().map(|t| &**t));
        let mut front = to_lsp(&report, path, &doc.text, &doc.lines, &doc.index);
        if let Err(why) = &target {
            front.push(Published {
                diagnostic: plain_error(Range::default(), &format!("{why}; kinematic checks are off")),
                fix: None,
            });
        }
        // Clean: nothing this document shows is an error (a module's library may have errors
        // elsewhere; its strategies that pass are still lowered).
        let clean = target.is_ok() && !front.iter().any(|p| p.diagnostic.severity == Some(DiagnosticSeverity::ERROR));
        let file = report.sources.iter().find(|(_, f)| canon(f.path()) == path).map(|(id, _)| id);
        let imports: Vec<PathBuf> = file
            .and_then(|f| report.imports.get(f.0 as usize))
            .into_iter()
            .flatten()
            .skip(1)
            .filter_map(|m| report.sources.get(*m).map(|s| canon(s.path())))
            .collect();
        let st = self.state.entry(path.to_path_buf()).or_default();
        st.front = front;
        st.target = target.as_ref().ok().cloned();
        st.analysis.strategies = report.strategies.clone();
        st.analysis.file = file;
        st.imports = imports;
        if !clean {
            st.kinematic.clear();
            st.analysis.plans.clear();
        } else {
            // Kept until the new check is done, where they still point into the text.
            let end = doc.lines.position(&doc.text, doc.text.len());
            st.kinematic.retain(|p| !after(p.diagnostic.range.end, end));
        }
        self.publish(path);
        if clean
            && !report.strategies.is_empty()
            && let (Some(jobs), Ok(target)) = (&self.jobs, target)
        {
            let _ = jobs.send(Job {
                path: path.to_path_buf(),
                paths,
                uri: doc.uri.clone(),
                version: generation,
                overlay,
                index: doc.index.clone(),
                target,
            });
        }
    }

    fn publish(&self, path: &Path) {
        let (Some(doc), Some(st)) = (self.ws.docs.get(path), self.state.get(path)) else { return };
        let diagnostics = st.front.iter().chain(&st.kinematic).map(|p| p.diagnostic.clone()).collect();
        self.notify::<n::PublishDiagnostics>(PublishDiagnosticsParams {
            uri: doc.uri.clone(),
            diagnostics,
            version: Some(doc.version),
        });
    }

    fn on_outcome(&mut self, o: Outcome) {
        let current = self.versions.lock().map(|v| v.get(&o.path) == Some(&o.version)).unwrap_or(false);
        if let Some((done, total)) = o.cancelled {
            return self.log(format!(
                "drape lsp: cancelled the kinematic check of {} after {done} of {total} strategies: the text changed",
                o.path.display()
            ));
        }
        if !current {
            return self.log(format!(
                "drape lsp: discarded the kinematic check of {}: the text changed while it ran",
                o.path.display()
            ));
        }
        let Some(st) = self.state.get_mut(&o.path) else { return };
        let front: Vec<&lsp_types::Diagnostic> = st.front.iter().map(|p| &p.diagnostic).collect();
        st.kinematic = o.diagnostics.into_iter().filter(|p| !front.contains(&&p.diagnostic)).collect();
        st.analysis.plans = o.plans;
        let errors = st.kinematic.iter().filter(|p| p.diagnostic.severity == Some(DiagnosticSeverity::ERROR)).count();
        self.log(format!(
            "drape lsp: checked the kinematics of {} in {:.0} ms: {errors} error(s)",
            o.path.display(),
            o.seconds * 1000.0
        ));
        self.publish(&o.path);
    }
}

fn after(a: Position, b: Position) -> bool {
    (a.line, a.character) > (b.line, b.character)
}

fn contains(r: Range, p: Position) -> bool {
    !after(r.start, p) && !after(p, r.end)
}

fn overlaps(a: Range, b: Range) -> bool {
    !after(a.start, b.end) && !after(b.start, a.end)
}

fn capabilities() -> ServerCapabilities {
    ServerCapabilities {
        text_document_sync: Some(TextDocumentSyncCapability::Options(TextDocumentSyncOptions {
            open_close: Some(true),
            change: Some(TextDocumentSyncKind::INCREMENTAL),
            save: Some(TextDocumentSyncSaveOptions::SaveOptions(SaveOptions { include_text: Some(true) })),
            ..Default::default()
        })),
        hover_provider: Some(HoverProviderCapability::Simple(true)),
        definition_provider: Some(OneOf::Left(true)),
        references_provider: Some(OneOf::Left(true)),
        document_symbol_provider: Some(OneOf::Left(true)),
        completion_provider: Some(CompletionOptions {
            trigger_characters: Some(vec![".".into(), "{".into()]),
            ..Default::default()
        }),
        document_formatting_provider: Some(OneOf::Left(true)),
        code_action_provider: Some(CodeActionProviderCapability::Simple(true)),
        ..Default::default()
    }
}
