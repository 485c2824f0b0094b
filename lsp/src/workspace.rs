//! The files the server sees: open documents (their text as the editor has it, also when the file
//! on disk is gone or different), over the file system; module resolution as the compiler does it;
//! the library's workcell and robot.

use std::collections::HashMap;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use drape_compiler::{FsLoader, Loader, PathKind, Target, strategy_files};
use lsp_types::Url;

use crate::index::{Def, FileIndex};
use crate::text::{LineIndex, canon};

/// An open document.
#[derive(Debug, Clone)]
pub struct Document {
    /// As the client named it.
    pub uri: Url,
    /// The client's version.
    pub version: i32,
    /// The text as the editor has it.
    pub text: Arc<str>,
    /// Its lines.
    pub lines: LineIndex,
    /// Its syntax (the last text that parsed, when the current one does not: completion and
    /// navigation keep working while a line is half typed).
    pub index: Arc<FileIndex>,
    /// Whether `index` is of the current text.
    pub index_current: bool,
}

impl Document {
    /// A document of `text`; `previous` is its last parsed index, if any.
    pub fn new(uri: Url, version: i32, text: String, previous: Option<Arc<FileIndex>>) -> Document {
        let lines = LineIndex::new(&text);
        let fresh = FileIndex::new(&text);
        let parsed = fresh.ast.is_some();
        let (index, index_current) = match previous {
            Some(p) if !parsed => (p, false),
            _ => (Arc::new(fresh), parsed),
        };
        Document { uri, version, text: text.into(), lines, index, index_current }
    }
}

/// The texts of open documents, by [`canon`] path.
pub type Overlay = HashMap<PathBuf, Arc<str>>;

/// File access for the compiler: open documents first, then the file system.
pub struct OverlayLoader<'a> {
    /// Open documents.
    pub overlay: &'a Overlay,
}

impl Loader for OverlayLoader<'_> {
    fn read(&self, path: &Path) -> io::Result<Vec<u8>> {
        match self.overlay.get(&canon(path)) {
            Some(text) => Ok(text.as_bytes().to_vec()),
            None => FsLoader.read(path),
        }
    }

    fn kind(&self, path: &Path) -> PathKind {
        let c = canon(path);
        if self.overlay.contains_key(&c) {
            return PathKind::File;
        }
        match FsLoader.kind(path) {
            PathKind::Missing if self.overlay.keys().any(|k| k.starts_with(&c)) => PathKind::Dir,
            k => k,
        }
    }

    fn list(&self, dir: &Path) -> io::Result<Vec<PathBuf>> {
        let mut out = FsLoader.list(dir).or_else(|e| {
            if self.overlay.keys().any(|k| k.starts_with(canon(dir))) { Ok(Vec::new()) } else { Err(e) }
        })?;
        let c = canon(dir);
        for k in self.overlay.keys() {
            if k.parent() == Some(c.as_path())
                && let Some(name) = k.file_name()
            {
                let entry = dir.join(name);
                if !out.iter().any(|e| e.file_name() == Some(name)) {
                    out.push(entry);
                }
            }
        }
        Ok(out)
    }

    fn canonical(&self, path: &Path) -> PathBuf {
        canon(path)
    }
}

/// The library root of a file, as `drape check FILE` finds it: the nearest folder above it
/// holding a `workcell.ron`, else its own folder.
pub fn library_root(file: &Path) -> PathBuf {
    let own = file.parent().map(Path::to_path_buf).unwrap_or_default();
    own.ancestors().find(|d| d.join("workcell.ron").is_file()).map(Path::to_path_buf).unwrap_or(own)
}

/// The open documents and what is derived from them.
#[derive(Default)]
pub struct Workspace {
    /// Open documents by [`canon`] path.
    pub docs: HashMap<PathBuf, Document>,
    targets: HashMap<Option<PathBuf>, Result<Arc<Target>, String>>,
}

impl Workspace {
    /// The texts of the open documents.
    pub fn overlay(&self) -> Overlay {
        self.docs.iter().map(|(p, d)| (p.clone(), d.text.clone())).collect()
    }

    /// The text of a file: the open document's, else the file's on disk.
    pub fn text(&self, path: &Path) -> Option<Arc<str>> {
        let c = canon(path);
        if let Some(d) = self.docs.get(&c) {
            return Some(d.text.clone());
        }
        let bytes = drape_core::read_input(&c, drape_core::TEXT_INPUT_LIMIT).ok()?;
        String::from_utf8(bytes).ok().map(Into::into)
    }

    /// The index of a file (open or on disk).
    pub fn index(&self, path: &Path) -> Option<Arc<FileIndex>> {
        let c = canon(path);
        if let Some(d) = self.docs.get(&c) {
            return Some(d.index.clone());
        }
        self.text(&c).map(|t| Arc::new(FileIndex::new(&t)))
    }

    /// Whether a file exists for the server (open, or on disk).
    pub fn exists(&self, path: &Path) -> bool {
        let c = canon(path);
        self.docs.contains_key(&c) || c.is_file()
    }

    /// The module a `use` of `importer` names: `a/b.drape` in the importer's folder, then in each
    /// parent folder up to its library root.
    pub fn resolve_module(&self, importer: &Path, relative: &Path) -> Option<PathBuf> {
        let root = library_root(importer);
        let mut dir = importer.parent()?.to_path_buf();
        for _ in 0..64 {
            let candidate = canon(&dir.join(relative));
            if self.exists(&candidate) {
                return Some(candidate);
            }
            if dir == root || !dir.starts_with(&root) {
                break;
            }
            dir = dir.parent()?.to_path_buf();
        }
        None
    }

    /// What `name`, written in `file`, refers to: the file's own declaration, else the one its
    /// imports bring in (the file it is in, and the declaration).
    pub fn resolve(&self, file: &Path, index: &FileIndex, name: &str) -> Option<(PathBuf, Def)> {
        if let Some(d) = index.def(name) {
            return Some((canon(file), d.clone()));
        }
        let (import, _) = index.import_of(name)?;
        let module = self.resolve_module(file, &import.relative_path())?;
        let def = self.index(&module)?.def(name)?.clone();
        Some((module, def))
    }

    /// Every `.drape` file of the library `file` belongs to (open documents included).
    pub fn library_files(&self, file: &Path) -> Vec<PathBuf> {
        let root = library_root(file);
        // The files `drape check` would read there (unreadable folders and broken links are its
        // to report: the editor shows what can be read).
        let mut out: Vec<PathBuf> = strategy_files(&FsLoader, &root).0.iter().map(|p| canon(p)).collect();
        for p in self.docs.keys() {
            if p.starts_with(&root) && !out.contains(p) {
                out.push(p.clone());
            }
        }
        out.sort();
        out
    }

    /// The target (robot and workcell) of the library `file` belongs to, found as `drape check`
    /// finds it; loaded once per workcell file. An error says why the workcell cannot be used.
    pub fn target(&mut self, file: &Path) -> Result<Arc<Target>, String> {
        let workcell = file
            .parent()
            .and_then(|p| p.ancestors().map(|d| d.join("workcell.ron")).find(|w| w.is_file()).map(|w| canon(&w)));
        if let Some(t) = self.targets.get(&workcell) {
            return t.clone();
        }
        let t = match &workcell {
            Some(w) => Target::load(w).map(Arc::new).map_err(|e| e.to_string()),
            None => Target::default_for_repo().map(Arc::new).map_err(|e| e.to_string()),
        };
        self.targets.insert(workcell, t.clone());
        t
    }

    /// Forgets loaded targets (a `workcell.ron` was saved).
    pub fn forget_targets(&mut self) {
        self.targets.clear();
    }
}
