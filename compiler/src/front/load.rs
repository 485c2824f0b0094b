//! Pass 1, loading and imports: find the files, read, decode and parse each once, collect what
//! each declares, resolve every `use` (loading the modules it names), report import cycles, and
//! give each file the `home` poses and `garment` blocks it sees through its imports.

use std::cell::Cell;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::rc::Rc;

use drape_core::{Arm, Shape};
use drape_grammar::Span;
use drape_grammar::ast::{self, DeclKind, Item};
use drape_grammar::diagnostics::{Code, Diagnostic, FileId, decode_text};
use drape_robot::Workcell;

use super::db::{Binding, Category, Db, DeclId, DeclInfo, FileData};
use super::suggest::{did_you_mean, shape_help};
pub use crate::loader::IoProblem;
use crate::loader::{Loader, PathKind, broken_link, strategy_files};

/// Loads `paths` (files, and every `*.drape` below folders) and the modules they import.
/// `workcell`: the one to check against, instead of each library root's `workcell.ron`.
pub(crate) fn load(
    loader: &dyn Loader,
    paths: &[PathBuf],
    workcell: Option<&Workcell>,
    display_root: Option<&Path>,
) -> (Db, Vec<IoProblem>) {
    let mut l = Load {
        loader,
        db: Db::new(),
        io_problems: Vec::new(),
        by_canonical: HashMap::new(),
        workcells: HashMap::new(),
        fixed_workcell: workcell.cloned().map(Rc::new),
        display_root: display_root.map(Path::to_path_buf),
        checked: Vec::new(),
    };
    for path in paths {
        l.add_argument(path);
    }
    l.resolve_all_imports();
    l.find_cycles();
    l.compute_closures();
    (l.db, l.io_problems)
}

/// The loader's state beside the [`Db`] it fills (what only loading needs).
struct Load<'l> {
    loader: &'l dyn Loader,
    db: Db,
    io_problems: Vec<IoProblem>,
    by_canonical: HashMap<PathBuf, FileId>,
    workcells: HashMap<PathBuf, Rc<Workcell>>,
    fixed_workcell: Option<Rc<Workcell>>,
    display_root: Option<PathBuf>,
    /// Files given on the command line (or found in given folders), in order.
    checked: Vec<FileId>,
}

const MAX_IMPORT_SEARCH: usize = 64;

impl Load<'_> {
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
                let (found, problems) = strategy_files(self.loader, path);
                self.io_problems.extend(problems);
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
                    Some((file, span)) => self.db.report(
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
                let id = self.db.sources.add(name, path, bad.printable.clone());
                let at = bad.offset.min(bad.printable.len());
                let end = bad.printable[at..].chars().next().map_or(at, |c| at + c.len_utf8());
                self.db.report(
                    Diagnostic::new(Code::NotText, format!("this file is not UTF-8 text: {}", bad.reason))
                        .with_primary(id, Span::new(at, end), "here")
                        .with_help("save strategies as UTF-8 text; remove binary files from the strategy folder"),
                );
                (id, None)
            }
            Ok(text) => {
                let id = self.db.sources.add(name, path, text.clone());
                match drape_grammar::parse(&text) {
                    Ok(file) => (id, Some(Rc::new(file))),
                    Err(e) => {
                        self.db.report(e.to_diagnostic(id));
                        (id, None)
                    }
                }
            }
        };
        self.by_canonical.insert(canonical, id);
        self.db.files.push(FileData {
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
                        self.db.report(d);
                        continue;
                    }
                },
                DeclKind::Strategy { .. } => continue,
            };
            let id = DeclId(self.db.decls.len() as u32);
            self.db.decls.push(DeclInfo { file, item: i, category, name: name.clone(), name_span });
            let data = &mut self.db.files[file.0 as usize];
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
                    Category::Home(arm) => self.db.files[file.0 as usize].own_homes[arm as usize] = Some(first),
                    Category::Garment(shape) => {
                        self.db.files[file.0 as usize].own_garments.insert(shape, first);
                    }
                    _ => {}
                }
                let f = self.db.decl(first).clone();
                let a = self.db.decl(again).clone();
                self.db.report(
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
        while i < self.db.files.len() {
            if !self.db.files[i].imports_resolved {
                self.db.files[i].imports_resolved = true;
                self.resolve_imports(FileId(i as u32));
            }
            i += 1;
        }
    }

    fn resolve_imports(&mut self, file: FileId) {
        let Some(ast) = self.db.file(file).ast.clone() else { return };
        for item in &ast.items {
            let Item::Use(u) = &item.node else { continue };
            let module = self.find_module(file, u, item.span);
            if let Some(m) = module {
                self.db.files[file.0 as usize].imports.push((m, item.span));
            }
            if module.is_none_or(|m| self.db.file(m).ast.is_none()) {
                self.db.files[file.0 as usize].imports_broken = true;
            }
            for name in &u.names {
                let decl = module.and_then(|m| self.import_name(file, m, u, name));
                let existing = self.db.file(file).scope.get(&name.node).cloned();
                match existing {
                    Some(b) => {
                        let (other_file, other_span) = match &b {
                            Binding::Local(d) => (self.db.decl(*d).file, self.db.decl(*d).name_span),
                            Binding::Imported { span, .. } => (file, *span),
                        };
                        let other_file = if matches!(b, Binding::Local(_)) { other_file } else { file };
                        self.db.report(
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
                        self.db.files[file.0 as usize].scope.insert(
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
        let data = self.db.file(file);
        let root = data.root.clone();
        let importer = data.path.clone();
        let mut dir: PathBuf = importer.parent().map(Path::to_path_buf).unwrap_or_default();
        let mut searched = Vec::new();
        for _ in 0..MAX_IMPORT_SEARCH {
            let candidate = dir.join(&rel);
            searched.push(candidate.clone());
            if self.loader.kind(&candidate) == PathKind::File {
                let root = self.db.file(file).root.clone();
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
        self.db.report(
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
        self.db.file(m).ast.as_ref()?;
        let module = u.path.iter().map(|s| s.node.as_str()).collect::<Vec<_>>().join("::");
        match self.db.file(m).scope.get(&name.node) {
            Some(Binding::Local(d)) => return Some(*d),
            Some(Binding::Imported { .. }) => {
                self.db.report(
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
            .db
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
        self.db.report(d);
        None
    }

    fn find_cycles(&mut self) {
        // Iterative DFS over the import graph; a back edge closes a cycle.
        let n = self.db.files.len();
        let mut state = vec![0u8; n]; // 0 new, 1 on stack, 2 done
        let mut found: Vec<(FileId, FileId, Span, Vec<FileId>)> = Vec::new();
        for start in 0..n {
            if state[start] != 0 {
                continue;
            }
            let mut stack: Vec<(usize, usize)> = vec![(start, 0)];
            state[start] = 1;
            while let Some(&mut (f, ref mut next)) = stack.last_mut() {
                let edges = &self.db.files[f].imports;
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
                .map(|f| self.db.sources.get(*f).map(|s| s.name().to_string()).unwrap_or_default())
                .collect();
            self.db.report(
                Diagnostic::new(Code::ImportCycle, format!("this import closes a cycle: {}", names.join(" -> ")))
                    .with_primary(from, span, "imports a module that imports this file")
                    .with_help("move the shared definitions into a module that neither imports"),
            );
        }
    }

    fn compute_closures(&mut self) {
        for f in 0..self.db.files.len() {
            let file = FileId(f as u32);
            let closure = self.db.closure(file);
            let mut homes = self.db.files[f].own_homes;
            let mut garments = self.db.files[f].own_garments.clone();
            let mut conflicts = Vec::new();
            for m in closure.iter().skip(1) {
                let data = self.db.file(*m);
                for arm in [Arm::Left, Arm::Right] {
                    if self.db.files[f].own_homes[arm as usize].is_some() {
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
                    if self.db.files[f].own_garments.contains_key(shape) {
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
            self.db.files[f].homes = homes;
            self.db.files[f].garments = garments;
            self.db.files[f].homes_uncertain = closure.iter().any(|c| self.db.file(*c).imports_broken);
            for (first, again) in conflicts {
                let a = self.db.decl(again).clone();
                let b = self.db.decl(first).clone();
                let importer = self.db.sources.get(file).map(|s| s.name().to_string()).unwrap_or_default();
                self.db.report(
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
}
