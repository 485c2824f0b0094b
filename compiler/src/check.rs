//! The `check` driver: find files, parse them, resolve imports, run the front-end checks, collect
//! every diagnostic, and produce the checked IR.

use std::cell::Cell;
use std::collections::{BTreeSet, HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::rc::Rc;

use drape_core::{Arm, Configuration, Shape, StrategyId};
use drape_grammar::Span;
use drape_grammar::ast::{self, DeclKind, Item};
use drape_grammar::diagnostics::{Code, Diagnostic, FileId, SourceMap, decode_text, sort_diagnostics};
use drape_robot::Workcell;

use crate::eval::Memo;
use crate::ir::CheckedStrategy;
use crate::loader::{FsLoader, Loader, PathKind};

/// What `check` should do beyond the default checks.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// Report every (shape, configuration) pair without a strategy (`E0309`).
    pub require_complete: bool,
    /// The workcell (table geometry) to check against. `None`: each library root's
    /// `workcell.ron`, or the built-in thesis lab where there is none.
    pub workcell: Option<Workcell>,
    /// Show file names relative to this folder (when they are under it).
    pub display_root: Option<PathBuf>,
    /// The back end's settings (kinematic checks, timing); used by [`crate::compile`].
    pub backend: crate::BackendOptions,
}

/// A path that could not be read at all (exit status 2 in the CLI, not a diagnostic).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IoProblem {
    /// The path.
    pub path: PathBuf,
    /// What went wrong and what to do.
    pub message: String,
}

/// Everything a check found.
#[derive(Debug, Clone)]
pub struct Report {
    /// Every file read (strategies, modules); diagnostics and the IR point into it.
    pub sources: SourceMap,
    /// All diagnostics, sorted by file, position and code.
    pub diagnostics: Vec<Diagnostic>,
    /// The strategies that passed every check, in file order.
    pub strategies: Vec<CheckedStrategy>,
    /// The strategies the front end found errors in (in their statements, their imports or their
    /// id) but could still lower whole: never planned, but the back end runs its kinematic checks
    /// on them too, so that one run reports every problem.
    pub with_errors: Vec<CheckedStrategy>,
    /// Paths that could not be read (missing paths given on the command line, unreadable files).
    pub io_problems: Vec<IoProblem>,
    /// For each file of `sources` (by [`FileId`] index): the file and every module it imports,
    /// directly or not, in import order (the inputs a plan's source hash covers).
    pub imports: Vec<Vec<FileId>>,
}

impl Report {
    /// Number of files read.
    pub fn files(&self) -> usize {
        self.sources.len()
    }

    /// Number of errors.
    pub fn errors(&self) -> usize {
        self.diagnostics.iter().filter(|d| d.is_error()).count()
    }

    /// Number of warnings.
    pub fn warnings(&self) -> usize {
        self.diagnostics.len() - self.errors()
    }

    /// Whether any error (not warning) was found.
    pub fn has_errors(&self) -> bool {
        self.diagnostics.iter().any(|d| d.is_error())
    }

    /// Adds diagnostics found by a later stage (the back end's kinematic checks) and keeps the
    /// list sorted.
    pub fn extend_diagnostics(&mut self, more: impl IntoIterator<Item = Diagnostic>) {
        self.diagnostics.extend(more);
        sort_diagnostics(&mut self.diagnostics, &self.sources);
    }
}

/// Checks the files and folders in `paths` (folders: every `*.drape` below them) on the real file
/// system. See [`check_with`].
pub fn check(paths: &[PathBuf], options: &Options) -> Report {
    check_with(&FsLoader, paths, options)
}

/// Checks the files and folders in `paths`, reading through `loader`. Never panics on bad input:
/// every problem becomes a diagnostic (or an [`IoProblem`] for paths that cannot be read).
pub fn check_with(loader: &dyn Loader, paths: &[PathBuf], options: &Options) -> Report {
    let mut db = Db::new(loader, options);
    for path in paths {
        db.add_argument(path);
    }
    db.resolve_all_imports();
    db.find_cycles();
    db.compute_closures();
    let mut memo = Memo::default();
    for f in 0..db.files.len() {
        crate::eval::check_file_decls(&mut db, &mut memo, FileId(f as u32));
    }
    let mut strategies = Vec::new();
    let definition_errors = db.files_with_errors();
    let mut lowered = Vec::new();
    for f in 0..db.files.len() {
        let file = FileId(f as u32);
        for (item, id) in db.strategy_items(file) {
            let before = db.error_count();
            let result = crate::lower::lower_strategy(&mut db, &mut memo, file, item, id);
            let clean = db.error_count() == before;
            lowered.push((file, id, result, clean));
        }
    }
    db.library_rules(options);
    db.unused_imports();
    let duplicates = db.duplicate_ids.clone();
    let mut with_errors = Vec::new();
    for (file, id, result, clean) in lowered {
        let Some(strategy) = result else { continue };
        let closure_clean = db.closure(file).iter().all(|f| !definition_errors.contains(f));
        let duplicated = id.is_some_and(|id| duplicates.contains(&id));
        if clean && closure_clean && !duplicated {
            strategies.push(strategy);
        } else {
            with_errors.push(strategy);
        }
    }
    let imports = (0..db.files.len()).map(|f| db.closure(FileId(f as u32))).collect();
    let Db { sources, mut diagnostics, io_problems, .. } = db;
    sort_diagnostics(&mut diagnostics, &sources);
    Report { sources, diagnostics, strategies, with_errors, io_problems, imports }
}

// ------------------------------------------------------------------------------------------ the db

/// Index of a named or keyed declaration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub(crate) struct DeclId(pub(crate) u32);

/// What a declaration is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Category {
    Pose,
    Const,
    Tune,
    Routine,
    Home(Arm),
    Garment(Shape),
}

impl Category {
    pub(crate) fn noun(self) -> &'static str {
        match self {
            Category::Pose => "pose",
            Category::Const => "const",
            Category::Tune => "tune",
            Category::Routine => "routine",
            Category::Home(_) => "home pose",
            Category::Garment(_) => "garment block",
        }
    }
}

#[derive(Debug, Clone)]
pub(crate) struct DeclInfo {
    pub(crate) file: FileId,
    /// Index into the file's items.
    pub(crate) item: usize,
    pub(crate) category: Category,
    pub(crate) name: String,
    pub(crate) name_span: Span,
}

/// A name visible in a file.
#[derive(Debug, Clone)]
pub(crate) enum Binding {
    Local(DeclId),
    /// `decl` is `None` when the import failed (already reported): uses stay silent.
    Imported {
        decl: Option<DeclId>,
        span: Span,
        used: Cell<bool>,
    },
}

#[derive(Debug)]
pub(crate) struct FileData {
    pub(crate) path: PathBuf,
    /// Canonical library root: imports are searched up to here.
    pub(crate) root: PathBuf,
    pub(crate) ast: Option<Rc<ast::File>>,
    pub(crate) scope: HashMap<String, Binding>,
    pub(crate) own_homes: [Option<DeclId>; 2],
    pub(crate) own_garments: HashMap<Shape, DeclId>,
    /// Visible after imports: own first, then the import closure's.
    pub(crate) homes: [Option<DeclId>; 2],
    pub(crate) garments: HashMap<Shape, DeclId>,
    /// Direct imports: the module and the `use` item's span.
    pub(crate) imports: Vec<(FileId, Span)>,
    pub(crate) imports_resolved: bool,
    /// A `use` of this file found no module, or a module that does not parse.
    pub(crate) imports_broken: bool,
    /// Some file of the import closure has broken imports: a missing `home` may be defined in
    /// what could not be read, so it is not reported.
    pub(crate) homes_uncertain: bool,
    pub(crate) workcell: Rc<Workcell>,
}

pub(crate) struct Db<'l> {
    loader: &'l dyn Loader,
    pub(crate) sources: SourceMap,
    pub(crate) files: Vec<FileData>,
    pub(crate) decls: Vec<DeclInfo>,
    pub(crate) diagnostics: Vec<Diagnostic>,
    pub(crate) io_problems: Vec<IoProblem>,
    by_canonical: HashMap<PathBuf, FileId>,
    workcells: HashMap<PathBuf, Rc<Workcell>>,
    fixed_workcell: Option<Rc<Workcell>>,
    display_root: Option<PathBuf>,
    pub(crate) duplicate_ids: HashSet<StrategyId>,
    /// Files given on the command line (or found in given folders), in order.
    checked: Vec<FileId>,
}

const MAX_IMPORT_SEARCH: usize = 64;

impl<'l> Db<'l> {
    fn new(loader: &'l dyn Loader, options: &Options) -> Db<'l> {
        Db {
            loader,
            sources: SourceMap::new(),
            files: Vec::new(),
            decls: Vec::new(),
            diagnostics: Vec::new(),
            io_problems: Vec::new(),
            by_canonical: HashMap::new(),
            workcells: HashMap::new(),
            fixed_workcell: options.workcell.clone().map(Rc::new),
            display_root: options.display_root.clone(),
            duplicate_ids: HashSet::new(),
            checked: Vec::new(),
        }
    }

    pub(crate) fn report(&mut self, d: Diagnostic) {
        self.diagnostics.push(d);
    }

    pub(crate) fn error_count(&self) -> usize {
        self.diagnostics.iter().filter(|d| d.is_error()).count()
    }

    pub(crate) fn file(&self, f: FileId) -> &FileData {
        &self.files[f.0 as usize]
    }

    pub(crate) fn decl(&self, d: DeclId) -> &DeclInfo {
        &self.decls[d.0 as usize]
    }

    /// The declaration's syntax.
    pub(crate) fn decl_ast(&self, d: DeclId) -> Option<(Rc<ast::File>, usize)> {
        let info = self.decl(d);
        self.file(info.file).ast.clone().map(|a| (a, info.item))
    }

    fn display_name(&self, path: &Path) -> String {
        let shown = match &self.display_root {
            Some(root) => path.strip_prefix(root).unwrap_or(path),
            None => path,
        };
        shown.to_string_lossy().into_owned()
    }

    // -------------------------------------------------------------------- finding files

    fn add_argument(&mut self, path: &Path) {
        match self.loader.kind(path) {
            PathKind::Missing => self.io_problems.push(IoProblem {
                path: path.to_path_buf(),
                message: format!("{} does not exist: give a .drape file or a folder of them", path.display()),
            }),
            PathKind::Broken => {
                self.io_problems.push(IoProblem { path: path.to_path_buf(), message: broken_link(path) })
            }
            PathKind::File => {
                let root = self.root_for_file(path);
                if let Some(f) = self.load(path, root, None) {
                    self.mark_checked(f);
                }
            }
            PathKind::Dir => {
                let root = self.loader.canonical(path);
                let mut found = Vec::new();
                self.walk(path, &mut found, 0);
                found.sort();
                if found.is_empty() {
                    // A CI job pointed at the wrong folder must not pass silently.
                    self.io_problems.push(IoProblem {
                        path: path.to_path_buf(),
                        message: format!("found no .drape files under {}", path.display()),
                    });
                }
                for file in found {
                    if let Some(f) = self.load(&file, root.clone(), None) {
                        self.mark_checked(f);
                    }
                }
            }
        }
    }

    fn mark_checked(&mut self, f: FileId) {
        if !self.checked.contains(&f) {
            self.checked.push(f);
        }
    }

    fn walk(&mut self, dir: &Path, out: &mut Vec<PathBuf>, depth: usize) {
        if depth > 32 {
            return;
        }
        let entries = match self.loader.list(dir) {
            Ok(e) => e,
            Err(e) => {
                self.io_problems.push(IoProblem {
                    path: dir.to_path_buf(),
                    message: format!("cannot list {}: {e}", dir.display()),
                });
                return;
            }
        };
        for entry in entries {
            let hidden = entry.file_name().is_some_and(|n| n.to_string_lossy().starts_with('.'));
            if hidden {
                continue;
            }
            match self.loader.kind(&entry) {
                PathKind::Dir => self.walk(&entry, out, depth + 1),
                PathKind::File if entry.extension().is_some_and(|e| e == "drape") => out.push(entry),
                // A strategy that silently drops out of the library is worse than an error.
                PathKind::Broken if entry.extension().is_some_and(|e| e == "drape") => {
                    self.io_problems.push(IoProblem { path: entry.clone(), message: broken_link(&entry) })
                }
                _ => {}
            }
        }
    }

    /// The nearest folder above `file` holding a `workcell.ron`, or the file's own folder.
    fn root_for_file(&self, file: &Path) -> PathBuf {
        let canonical = self.loader.canonical(file);
        let own = canonical.parent().map(Path::to_path_buf).unwrap_or_default();
        let mut dir = Some(own.as_path());
        for _ in 0..MAX_IMPORT_SEARCH {
            let Some(d) = dir else { break };
            if self.loader.kind(&d.join("workcell.ron")) == PathKind::File {
                return d.to_path_buf();
            }
            dir = d.parent();
        }
        own
    }

    fn workcell_for(&mut self, root: &Path) -> Rc<Workcell> {
        if let Some(w) = &self.fixed_workcell {
            return w.clone();
        }
        if let Some(w) = self.workcells.get(root) {
            return w.clone();
        }
        let path = root.join("workcell.ron");
        let cell = if self.loader.kind(&path) == PathKind::File {
            let parsed = self
                .loader
                .read(&path)
                .map_err(|e| e.to_string())
                .and_then(|b| String::from_utf8(b).map_err(|_| "not UTF-8 text".to_string()))
                .and_then(|t| Workcell::from_ron(&t, &path).map_err(|e| e.to_string()));
            match parsed {
                Ok(w) => w,
                Err(message) => {
                    self.io_problems.push(IoProblem {
                        path: path.clone(),
                        message: format!(
                            "cannot use {}: {message}; checking against the built-in thesis lab",
                            path.display()
                        ),
                    });
                    Workcell::default_lab()
                }
            }
        } else {
            Workcell::default_lab()
        };
        let cell = Rc::new(cell);
        self.workcells.insert(root.to_path_buf(), cell.clone());
        cell
    }

    /// Reads, decodes and parses a file once. `importer`: the `use` that asked for it (for
    /// diagnostics when it cannot be read). Returns `None` only when the file cannot be read.
    fn load(&mut self, path: &Path, root: PathBuf, importer: Option<(FileId, Span)>) -> Option<FileId> {
        let canonical = self.loader.canonical(path);
        if let Some(&f) = self.by_canonical.get(&canonical) {
            return Some(f);
        }
        let bytes = match self.loader.read(path) {
            Ok(b) => b,
            Err(e) => {
                match importer {
                    None => self.io_problems.push(IoProblem {
                        path: path.to_path_buf(),
                        message: format!("cannot read {}: {e}", path.display()),
                    }),
                    Some((file, span)) => self.report(
                        Diagnostic::new(Code::ModuleNotFound, format!("cannot read module {}: {e}", path.display()))
                            .with_primary(file, span, "imported here"),
                    ),
                }
                return None;
            }
        };
        let name = self.display_name(path);
        let workcell = self.workcell_for(&root);
        let (id, ast) = match decode_text(&bytes) {
            Err(bad) => {
                let id = self.sources.add(name, path, bad.printable.clone());
                let at = bad.offset.min(bad.printable.len());
                let end = bad.printable[at..].chars().next().map_or(at, |c| at + c.len_utf8());
                self.report(
                    Diagnostic::new(Code::NotText, format!("this file is not UTF-8 text: {}", bad.reason))
                        .with_primary(id, Span::new(at, end), "here")
                        .with_help("save strategies as UTF-8 text; remove binary files from the strategy folder"),
                );
                (id, None)
            }
            Ok(text) => {
                let id = self.sources.add(name, path, text.clone());
                match drape_grammar::parse(&text) {
                    Ok(file) => (id, Some(Rc::new(file))),
                    Err(e) => {
                        self.report(e.to_diagnostic(id));
                        (id, None)
                    }
                }
            }
        };
        self.by_canonical.insert(canonical, id);
        self.files.push(FileData {
            path: path.to_path_buf(),
            root,
            ast: ast.clone(),
            scope: HashMap::new(),
            own_homes: [None, None],
            own_garments: HashMap::new(),
            homes: [None, None],
            garments: HashMap::new(),
            imports: Vec::new(),
            imports_resolved: false,
            imports_broken: false,
            homes_uncertain: false,
            workcell,
        });
        if let Some(ast) = ast {
            self.collect_decls(id, &ast);
        }
        Some(id)
    }

    fn collect_decls(&mut self, file: FileId, ast: &ast::File) {
        for (i, item) in ast.items.iter().enumerate() {
            let Item::Decl(d) = &item.node else { continue };
            let (category, name, name_span) = match &d.kind.node {
                DeclKind::Pose { name, .. } => (Category::Pose, name.node.clone(), name.span),
                DeclKind::Const { name, .. } => (Category::Const, name.node.clone(), name.span),
                DeclKind::Tune { name, .. } => (Category::Tune, name.node.clone(), name.span),
                DeclKind::Routine { name, .. } => (Category::Routine, name.node.clone(), name.span),
                DeclKind::Home { arm, .. } => {
                    (Category::Home(arm.node.arm()), format!("home {}", arm.node.as_str()), arm.span)
                }
                DeclKind::Garment { shape, .. } => match shape.node.parse::<Shape>() {
                    Ok(s) => (Category::Garment(s), format!("garment {s}"), shape.span),
                    Err(_) => {
                        let mut d =
                            Diagnostic::new(Code::InvalidStrategyId, format!("unknown garment shape `{}`", shape.node))
                                .with_primary(file, shape.span, "not a shape");
                        d = d.with_help(shape_help(&shape.node));
                        self.report(d);
                        continue;
                    }
                },
                DeclKind::Strategy { .. } => continue,
            };
            let id = DeclId(self.decls.len() as u32);
            self.decls.push(DeclInfo { file, item: i, category, name: name.clone(), name_span });
            let data = &mut self.files[file.0 as usize];
            let previous = match category {
                Category::Home(arm) => data.own_homes[arm as usize].replace(id).map(|p| (p, id)),
                Category::Garment(shape) => data.own_garments.insert(shape, id).map(|p| (p, id)),
                _ => match data.scope.get(&name) {
                    Some(Binding::Local(p)) => Some((*p, id)),
                    _ => {
                        data.scope.insert(name.clone(), Binding::Local(id));
                        None
                    }
                },
            };
            if let Some((first, again)) = previous {
                // Keep the first definition; the second is the error.
                match category {
                    Category::Home(arm) => self.files[file.0 as usize].own_homes[arm as usize] = Some(first),
                    Category::Garment(shape) => {
                        self.files[file.0 as usize].own_garments.insert(shape, first);
                    }
                    _ => {}
                }
                let f = self.decl(first).clone();
                let a = self.decl(again).clone();
                self.report(
                    Diagnostic::new(Code::DuplicateDefinition, format!("`{}` is defined twice", a.name))
                        .with_primary(file, a.name_span, "defined again here")
                        .with_secondary(f.file, f.name_span, "first defined here")
                        .with_help("rename or remove one of them"),
                );
            }
        }
    }

    // -------------------------------------------------------------------- imports

    fn resolve_all_imports(&mut self) {
        // Loading a module appends it to `files`, so iterate until no file is left unresolved.
        let mut i = 0;
        while i < self.files.len() {
            if !self.files[i].imports_resolved {
                self.files[i].imports_resolved = true;
                self.resolve_imports(FileId(i as u32));
            }
            i += 1;
        }
    }

    fn resolve_imports(&mut self, file: FileId) {
        let Some(ast) = self.file(file).ast.clone() else { return };
        for item in &ast.items {
            let Item::Use(u) = &item.node else { continue };
            let module = self.find_module(file, u, item.span);
            if let Some(m) = module {
                self.files[file.0 as usize].imports.push((m, item.span));
            }
            if module.is_none_or(|m| self.file(m).ast.is_none()) {
                self.files[file.0 as usize].imports_broken = true;
            }
            for name in &u.names {
                let decl = module.and_then(|m| self.import_name(file, m, u, name));
                let existing = self.file(file).scope.get(&name.node).cloned();
                match existing {
                    Some(b) => {
                        let (other_file, other_span) = match &b {
                            Binding::Local(d) => (self.decl(*d).file, self.decl(*d).name_span),
                            Binding::Imported { span, .. } => (file, *span),
                        };
                        let other_file = if matches!(b, Binding::Local(_)) { other_file } else { file };
                        self.report(
                            Diagnostic::new(
                                Code::DuplicateDefinition,
                                format!("`{}` is already defined in this file", name.node),
                            )
                            .with_primary(file, name.span, "imported again here")
                            .with_secondary(other_file, other_span, "first defined here")
                            .with_help("remove the import, or rename the local definition"),
                        );
                    }
                    None => {
                        self.files[file.0 as usize].scope.insert(
                            name.node.clone(),
                            Binding::Imported { decl, span: name.span, used: Cell::new(false) },
                        );
                    }
                }
            }
        }
    }

    /// Searches `a/b.drape` from the importing file's folder up to its library root.
    fn find_module(&mut self, file: FileId, u: &ast::Use, use_span: Span) -> Option<FileId> {
        let rel: PathBuf = {
            let mut p = PathBuf::new();
            for (i, seg) in u.path.iter().enumerate() {
                if i + 1 == u.path.len() {
                    p.push(format!("{}.drape", seg.node));
                } else {
                    p.push(&seg.node);
                }
            }
            p
        };
        let path_span = match (u.path.first(), u.path.last()) {
            (Some(a), Some(b)) => a.span.join(b.span),
            _ => use_span,
        };
        let data = self.file(file);
        let root = data.root.clone();
        let importer = data.path.clone();
        let mut dir: PathBuf = importer.parent().map(Path::to_path_buf).unwrap_or_default();
        let mut searched = Vec::new();
        for _ in 0..MAX_IMPORT_SEARCH {
            let candidate = dir.join(&rel);
            searched.push(candidate.clone());
            if self.loader.kind(&candidate) == PathKind::File {
                let root = self.file(file).root.clone();
                return self.load(&candidate, root, Some((file, path_span)));
            }
            let canonical_dir = self.loader.canonical(&dir);
            if canonical_dir == root || canonical_dir.parent().is_none() || !canonical_dir.starts_with(&root) {
                break;
            }
            dir = if dir.as_os_str().is_empty() || dir.ends_with("..") {
                dir.join("..")
            } else {
                match dir.parent() {
                    Some(p) => p.to_path_buf(),
                    None => dir.join(".."),
                }
            };
        }
        let module = u.path.iter().map(|s| s.node.as_str()).collect::<Vec<_>>().join("::");
        let shown: Vec<String> = searched.iter().map(|p| self.display_name(p)).collect();
        self.report(
            Diagnostic::new(Code::ModuleNotFound, format!("module `{module}` not found"))
                .with_primary(file, path_span, "no such module")
                .with_help(format!(
                    "looked for {}; move the module there or fix the name",
                    shown.iter().map(|s| format!("`{s}`")).collect::<Vec<_>>().join(", ")
                )),
        );
        None
    }

    /// The declaration `name` of module `m`, reporting `E0209` when it has none.
    fn import_name(&mut self, file: FileId, m: FileId, u: &ast::Use, name: &ast::Ident) -> Option<DeclId> {
        self.file(m).ast.as_ref()?;
        let module = u.path.iter().map(|s| s.node.as_str()).collect::<Vec<_>>().join("::");
        match self.file(m).scope.get(&name.node) {
            Some(Binding::Local(d)) => return Some(*d),
            Some(Binding::Imported { .. }) => {
                self.report(
                    Diagnostic::new(
                        Code::UnknownImport,
                        format!("module `{module}` imports `{}` but does not define it", name.node),
                    )
                    .with_primary(file, name.span, "not defined in that module")
                    .with_help("modules do not re-export their imports: import it from the module that defines it"),
                );
                return None;
            }
            None => {}
        }
        let candidates: Vec<&str> = self
            .file(m)
            .scope
            .iter()
            .filter(|(_, b)| matches!(b, Binding::Local(_)))
            .map(|(n, _)| n.as_str())
            .collect();
        let mut d = Diagnostic::new(Code::UnknownImport, format!("module `{module}` has no `{}`", name.node))
            .with_primary(file, name.span, "not defined there");
        if let Some(s) = did_you_mean(&name.node, candidates.iter().copied()) {
            d = d.with_help(format!("did you mean `{s}`?"));
        }
        self.report(d);
        None
    }

    fn find_cycles(&mut self) {
        // Iterative DFS over the import graph; a back edge closes a cycle.
        let n = self.files.len();
        let mut state = vec![0u8; n]; // 0 new, 1 on stack, 2 done
        let mut found: Vec<(FileId, FileId, Span, Vec<FileId>)> = Vec::new();
        for start in 0..n {
            if state[start] != 0 {
                continue;
            }
            let mut stack: Vec<(usize, usize)> = vec![(start, 0)];
            state[start] = 1;
            while let Some(&mut (f, ref mut next)) = stack.last_mut() {
                let edges = &self.files[f].imports;
                if *next < edges.len() {
                    let (m, span) = edges[*next];
                    *next += 1;
                    let m = m.0 as usize;
                    if state[m] == 1 {
                        let pos = stack.iter().position(|(g, _)| *g == m).unwrap_or(0);
                        let chain = stack[pos..].iter().map(|(g, _)| FileId(*g as u32)).collect();
                        found.push((FileId(f as u32), FileId(m as u32), span, chain));
                    } else if state[m] == 0 {
                        state[m] = 1;
                        stack.push((m, 0));
                    }
                } else {
                    state[f] = 2;
                    stack.pop();
                }
            }
        }
        for (from, to, span, chain) in found {
            let names: Vec<String> = chain
                .iter()
                .chain(std::iter::once(&to))
                .map(|f| self.sources.get(*f).map(|s| s.name().to_string()).unwrap_or_default())
                .collect();
            self.report(
                Diagnostic::new(Code::ImportCycle, format!("this import closes a cycle: {}", names.join(" -> ")))
                    .with_primary(from, span, "imports a module that imports this file")
                    .with_help("move the shared definitions into a module that neither imports"),
            );
        }
    }

    /// Every file reachable from `file` through imports, `file` first.
    pub(crate) fn closure(&self, file: FileId) -> Vec<FileId> {
        // A set beside the list: a chain of n modules costs O(n) here, not O(n^2).
        let mut seen = vec![file];
        let mut known: HashSet<FileId> = HashSet::from([file]);
        let mut i = 0;
        while i < seen.len() {
            for (m, _) in &self.file(seen[i]).imports {
                if known.insert(*m) {
                    seen.push(*m);
                }
            }
            i += 1;
        }
        seen
    }

    fn compute_closures(&mut self) {
        for f in 0..self.files.len() {
            let file = FileId(f as u32);
            let closure = self.closure(file);
            let mut homes = self.files[f].own_homes;
            let mut garments = self.files[f].own_garments.clone();
            let mut conflicts = Vec::new();
            for m in closure.iter().skip(1) {
                let data = self.file(*m);
                for arm in [Arm::Left, Arm::Right] {
                    if self.files[f].own_homes[arm as usize].is_some() {
                        continue;
                    }
                    if let Some(h) = data.own_homes[arm as usize] {
                        match homes[arm as usize] {
                            None => homes[arm as usize] = Some(h),
                            Some(prev) if prev != h => conflicts.push((prev, h)),
                            _ => {}
                        }
                    }
                }
                for (shape, g) in &data.own_garments {
                    if self.files[f].own_garments.contains_key(shape) {
                        continue;
                    }
                    match garments.get(shape) {
                        None => {
                            garments.insert(*shape, *g);
                        }
                        Some(prev) if prev != g => conflicts.push((*prev, *g)),
                        _ => {}
                    }
                }
            }
            self.files[f].homes = homes;
            self.files[f].garments = garments;
            self.files[f].homes_uncertain = closure.iter().any(|c| self.file(*c).imports_broken);
            for (first, again) in conflicts {
                let a = self.decl(again).clone();
                let b = self.decl(first).clone();
                let importer = self.sources.get(file).map(|s| s.name().to_string()).unwrap_or_default();
                self.report(
                    Diagnostic::new(
                        Code::DuplicateDefinition,
                        format!("`{}` is defined in two modules that `{importer}` imports", a.name),
                    )
                    .with_primary(a.file, a.name_span, "defined here")
                    .with_secondary(b.file, b.name_span, "and here")
                    .with_help("keep one definition, in the module both import"),
                );
            }
        }
    }

    // -------------------------------------------------------------------- strategies

    /// The strategy items of a file and their ids (`None` when the header is invalid, reported).
    pub(crate) fn strategy_items(&mut self, file: FileId) -> Vec<(usize, Option<StrategyId>)> {
        let Some(ast) = self.file(file).ast.clone() else { return Vec::new() };
        let mut out = Vec::new();
        for (i, item) in ast.items.iter().enumerate() {
            let Item::Decl(d) = &item.node else { continue };
            let DeclKind::Strategy { id, .. } = &d.kind.node else { continue };
            out.push((i, self.strategy_id(file, id)));
        }
        out
    }

    fn strategy_id(&mut self, file: FileId, id: &drape_grammar::Node<ast::StrategyIdAst>) -> Option<StrategyId> {
        let shape = match id.shape.node.parse::<Shape>() {
            Ok(s) => Some(s),
            Err(_) => {
                self.report(
                    Diagnostic::new(Code::InvalidStrategyId, format!("unknown garment shape `{}`", id.shape.node))
                        .with_primary(file, id.shape.span, "not a shape")
                        .with_help(shape_help(&id.shape.node)),
                );
                None
            }
        };
        let configuration = match id.configuration.node.parse::<Configuration>() {
            Ok(c) => Some(c),
            Err(_) => {
                self.report(
                    Diagnostic::new(
                        Code::InvalidStrategyId,
                        format!("known configuration `{}` is not from 1 to 10", id.configuration.node),
                    )
                    .with_primary(file, id.configuration.span, "no such configuration")
                    .with_help("each shape has ten known configurations, 1 to 10 (thesis Fig. 6.4)"),
                );
                None
            }
        };
        Some(StrategyId { shape: shape?, configuration: configuration? })
    }

    /// Duplicate ids, path conventions, completeness.
    fn library_rules(&mut self, options: &Options) {
        let mut seen: HashMap<StrategyId, (FileId, Span)> = HashMap::new();
        let mut present = BTreeSet::new();
        for f in 0..self.files.len() {
            let file = FileId(f as u32);
            let Some(ast) = self.file(file).ast.clone() else { continue };
            let strategies: Vec<_> = ast
                .items
                .iter()
                .filter_map(|item| match &item.node {
                    Item::Decl(d) => match &d.kind.node {
                        DeclKind::Strategy { id, .. } => Some(id),
                        _ => None,
                    },
                    _ => None,
                })
                .collect();
            let single = strategies.len() == 1;
            for id_node in strategies {
                let (Ok(shape), Ok(configuration)) =
                    (id_node.shape.node.parse::<Shape>(), id_node.configuration.node.parse::<Configuration>())
                else {
                    continue;
                };
                let id = StrategyId { shape, configuration };
                present.insert(id);
                if let Some(&(other_file, other_span)) = seen.get(&id) {
                    self.duplicate_ids.insert(id);
                    self.report(
                        Diagnostic::new(Code::DuplicateStrategy, format!("a second strategy for {id}"))
                            .with_primary(file, id_node.span, "defined again here")
                            .with_secondary(other_file, other_span, "first defined here")
                            .with_help("each (shape, configuration) has one strategy: remove one or fix its header"),
                    );
                } else {
                    seen.insert(id, (file, id_node.span));
                }
                if single
                    && let Some(path_id) = id_from_path(&self.file(file).path)
                    && path_id != id
                {
                    self.report(
                        Diagnostic::new(
                            Code::StrategyPathMismatch,
                            format!("file is named for {path_id} but defines {id}"),
                        )
                        .with_primary(file, id_node.span, format!("the path says {path_id}"))
                        .with_help(format!(
                            "rename the file to `{}/{}.drape` or fix the header",
                            id.shape, id.configuration
                        )),
                    );
                }
            }
        }
        if options.require_complete {
            let missing: Vec<String> =
                StrategyId::all().filter(|id| !present.contains(id)).map(|id| id.to_string()).collect();
            if !missing.is_empty() {
                self.report(
                    Diagnostic::new(
                        Code::MissingStrategies,
                        format!(
                            "the library has no strategy for {} of the 50 pairs: {}",
                            missing.len(),
                            missing.join(", ")
                        ),
                    )
                    .with_help("write `strategies/<shape>/<n>.drape` for each, or check without `--require-complete`"),
                );
            }
        }
    }

    fn unused_imports(&mut self) {
        let mut found = Vec::new();
        for (f, data) in self.files.iter().enumerate() {
            for (name, b) in &data.scope {
                if let Binding::Imported { decl: Some(_), span, used } = b
                    && !used.get()
                {
                    found.push((FileId(f as u32), *span, name.clone()));
                }
            }
        }
        for (file, span, name) in found {
            self.report(
                Diagnostic::new(Code::UnusedImport, format!("`{name}` is imported but never used"))
                    .with_primary(file, span, "unused")
                    .with_help("remove it from the `use` list"),
            );
        }
    }

    pub(crate) fn files_with_errors(&self) -> HashSet<FileId> {
        self.diagnostics.iter().filter(|d| d.is_error()).filter_map(|d| d.primary.as_ref().map(|l| l.file)).collect()
    }
}

/// The message for a symbolic link to nothing.
fn broken_link(path: &Path) -> String {
    let target = std::fs::read_link(path).map(|t| t.display().to_string()).unwrap_or_else(|_| "?".into());
    format!("{} is a symbolic link to {target}, which does not exist: fix or remove the link", path.display())
}

/// `towel/3` from `.../towel/3.drape`.
fn id_from_path(path: &Path) -> Option<StrategyId> {
    let configuration = path.file_stem()?.to_str()?.parse::<Configuration>().ok()?;
    let shape = path.parent()?.file_name()?.to_str()?.parse::<Shape>().ok()?;
    Some(StrategyId { shape, configuration })
}

pub(crate) fn shape_help(written: &str) -> String {
    match did_you_mean(written, Shape::names().into_iter()) {
        Some(s) => format!("did you mean `{s}`? The shapes are jeans, shirt, sweater, towel and tshirt"),
        None => "the shapes are jeans, shirt, sweater, towel and tshirt (also t-shirt, jean, pants)".to_string(),
    }
}

/// The candidate closest to `name`, if it is close enough to be a plausible typo.
pub(crate) fn did_you_mean<'a>(name: &str, candidates: impl Iterator<Item = &'a str>) -> Option<&'a str> {
    let mut best: Option<(f64, &str)> = None;
    for c in candidates {
        let score = strsim::jaro_winkler(name, c);
        let close = score > 0.8 || strsim::levenshtein(name, c) <= (name.len().max(c.len()) / 3).max(1);
        if close && best.is_none_or(|(s, b)| score > s || (score == s && c < b)) {
            best = Some((score, c));
        }
    }
    best.map(|(_, c)| c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_name_strategies() {
        assert_eq!(id_from_path(Path::new("lib/towel/3.drape")), Some("towel/3".parse().unwrap()));
        assert_eq!(id_from_path(Path::new("lib/t-shirt/10.drape")), Some("tshirt/10".parse().unwrap()));
        assert_eq!(id_from_path(Path::new("lib/common.drape")), None);
        assert_eq!(id_from_path(Path::new("towel/11.drape")), None);
    }

    #[test]
    fn suggestions() {
        assert_eq!(did_you_mean("lfit", ["lift", "home_left", "reach"].into_iter()), Some("lift"));
        assert_eq!(did_you_mean("zzz", ["lift", "reach"].into_iter()), None);
        assert_eq!(did_you_mean("towl", Shape::names().into_iter()), Some("towel"));
    }
}
