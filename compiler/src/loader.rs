//! Where `check` reads files from: the file system, or memory (tests, fuzzing, benchmarks).

use std::collections::BTreeMap;
use std::io;
use std::path::{Component, Path, PathBuf};

/// What a path is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PathKind {
    /// A regular file (or a link to one).
    File,
    /// A directory.
    Dir,
    /// Nothing (or something unreadable).
    Missing,
    /// A symbolic link whose target does not exist.
    Broken,
}

/// A path that could not be read at all (exit status 2 in the CLI, not a diagnostic).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IoProblem {
    /// The path.
    pub path: PathBuf,
    /// What went wrong and what to do.
    pub message: String,
}

/// How deep [`strategy_files`] descends below the folder it is given.
pub const MAX_FOLDER_DEPTH: usize = 32;

/// Every `*.drape` file below `dir`, sorted: what `drape check`, `drape fmt` and the language
/// server take a folder to mean. Hidden entries and `target/` folders (build output) are skipped,
/// links to folders are not followed (see [`Loader::list`]) and at most [`MAX_FOLDER_DEPTH`]
/// levels are read, so that neither a link loop nor a deep tree can hang a command. A folder that
/// cannot be listed and a `*.drape` link to nothing are problems returned beside the files found:
/// a strategy that silently drops out of the library is worse than an error.
pub fn strategy_files(loader: &dyn Loader, dir: &Path) -> (Vec<PathBuf>, Vec<IoProblem>) {
    fn walk(loader: &dyn Loader, dir: &Path, depth: usize, files: &mut Vec<PathBuf>, problems: &mut Vec<IoProblem>) {
        if depth > MAX_FOLDER_DEPTH {
            return;
        }
        let entries = match loader.list(dir) {
            Ok(e) => e,
            Err(e) => {
                let message = format!("cannot list {}: {e}", dir.display());
                problems.push(IoProblem { path: dir.to_path_buf(), message });
                return;
            }
        };
        for entry in entries {
            let name = entry.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            if name.starts_with('.') {
                continue;
            }
            let drape = entry.extension().is_some_and(|e| e == "drape");
            match loader.kind(&entry) {
                PathKind::Dir if name != "target" => walk(loader, &entry, depth + 1, files, problems),
                PathKind::File if drape => files.push(entry),
                PathKind::Broken if drape => {
                    problems.push(IoProblem { message: broken_link(&entry), path: entry });
                }
                _ => {}
            }
        }
    }
    let (mut files, mut problems) = (Vec::new(), Vec::new());
    walk(loader, dir, 0, &mut files, &mut problems);
    files.sort();
    (files, problems)
}

/// What is wrong with a `*.drape` link whose target does not exist.
pub(crate) fn broken_link(path: &Path) -> String {
    let target = std::fs::read_link(path).map(|t| t.display().to_string()).unwrap_or_else(|_| "?".into());
    format!("{} is a symbolic link to {target}, which does not exist: fix or remove the link", path.display())
}

/// File access for [`check_with`](crate::check_with).
pub trait Loader {
    /// The bytes of a file.
    fn read(&self, path: &Path) -> io::Result<Vec<u8>>;
    /// What `path` is.
    fn kind(&self, path: &Path) -> PathKind;
    /// The entries of a directory (files and subdirectories; links to directories are not
    /// followed, so that a link loop cannot hang a check), in any order.
    fn list(&self, dir: &Path) -> io::Result<Vec<PathBuf>>;
    /// A path that is the same for every spelling of the same file (for identity only).
    fn canonical(&self, path: &Path) -> PathBuf;
}

/// The real file system.
#[derive(Debug, Clone, Copy, Default)]
pub struct FsLoader;

impl Loader for FsLoader {
    /// Regular files only, at most [`drape_core::TEXT_INPUT_LIMIT`] bytes: a FIFO or
    /// `/dev/zero` named `*.drape` is refused, not read forever.
    fn read(&self, path: &Path) -> io::Result<Vec<u8>> {
        drape_core::read_input(path, drape_core::TEXT_INPUT_LIMIT)
    }

    fn kind(&self, path: &Path) -> PathKind {
        let path = if path.as_os_str().is_empty() { Path::new(".") } else { path };
        match std::fs::metadata(path) {
            Ok(m) if m.is_dir() => PathKind::Dir,
            Ok(_) => PathKind::File,
            Err(_) if std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_symlink()) => PathKind::Broken,
            Err(_) => PathKind::Missing,
        }
    }

    fn list(&self, dir: &Path) -> io::Result<Vec<PathBuf>> {
        let read = if dir.as_os_str().is_empty() { Path::new(".") } else { dir };
        let mut out = Vec::new();
        for entry in std::fs::read_dir(read)? {
            let entry = entry?;
            let ty = entry.file_type()?;
            if ty.is_symlink() && std::fs::metadata(entry.path()).is_ok_and(|m| m.is_dir()) {
                continue;
            }
            out.push(dir.join(entry.file_name()));
        }
        Ok(out)
    }

    fn canonical(&self, path: &Path) -> PathBuf {
        let p = if path.as_os_str().is_empty() { Path::new(".") } else { path };
        std::fs::canonicalize(p).unwrap_or_else(|_| normalize(p))
    }
}

/// Files held in memory, keyed by path (directories are implied by the files under them).
#[derive(Debug, Clone, Default)]
pub struct MemoryLoader {
    files: BTreeMap<PathBuf, Vec<u8>>,
}

impl MemoryLoader {
    /// No files.
    pub fn new() -> MemoryLoader {
        MemoryLoader::default()
    }

    /// Adds (or replaces) a file.
    pub fn insert(&mut self, path: impl AsRef<Path>, bytes: impl Into<Vec<u8>>) -> &mut MemoryLoader {
        self.files.insert(normalize(path.as_ref()), bytes.into());
        self
    }
}

impl Loader for MemoryLoader {
    fn read(&self, path: &Path) -> io::Result<Vec<u8>> {
        self.files
            .get(&normalize(path))
            .cloned()
            .ok_or_else(|| io::Error::new(io::ErrorKind::NotFound, format!("{} not found", path.display())))
    }

    fn kind(&self, path: &Path) -> PathKind {
        let p = normalize(path);
        if self.files.contains_key(&p) {
            PathKind::File
        } else if p.as_os_str().is_empty() || self.files.keys().any(|k| k.starts_with(&p) && k != &p) {
            PathKind::Dir
        } else {
            PathKind::Missing
        }
    }

    fn list(&self, dir: &Path) -> io::Result<Vec<PathBuf>> {
        let d = normalize(dir);
        let mut out: Vec<PathBuf> = Vec::new();
        for k in self.files.keys() {
            if let Ok(rest) = k.strip_prefix(&d)
                && let Some(first) = rest.components().next()
            {
                let entry = dir.join(first.as_os_str());
                if !out.contains(&entry) {
                    out.push(entry);
                }
            }
        }
        Ok(out)
    }

    fn canonical(&self, path: &Path) -> PathBuf {
        normalize(path)
    }
}

/// Another loader with one file's text replaced (or added, where the file does not exist): a
/// candidate text is checked in its library without being written ([`first_passing`](crate::first_passing)).
#[derive(Debug, Clone)]
pub struct Overlay<L = FsLoader> {
    base: L,
    /// The replaced file, as `base` spells it canonically.
    path: PathBuf,
    text: String,
}

impl<L: Loader> Overlay<L> {
    /// `base` with the file at `path` reading as `text`.
    pub fn new(base: L, path: &Path, text: impl Into<String>) -> Overlay<L> {
        let path = base.canonical(path);
        Overlay { base, path, text: text.into() }
    }

    /// The replacing text.
    pub fn text(&self) -> &str {
        &self.text
    }

    fn is(&self, path: &Path) -> bool {
        self.base.canonical(path) == self.path
    }
}

impl<L: Loader> Loader for Overlay<L> {
    fn read(&self, path: &Path) -> io::Result<Vec<u8>> {
        if self.is(path) { Ok(self.text.clone().into_bytes()) } else { self.base.read(path) }
    }

    fn kind(&self, path: &Path) -> PathKind {
        if self.is(path) { PathKind::File } else { self.base.kind(path) }
    }

    fn list(&self, dir: &Path) -> io::Result<Vec<PathBuf>> {
        self.base.list(dir)
    }

    fn canonical(&self, path: &Path) -> PathBuf {
        self.base.canonical(path)
    }
}

/// Removes `.` and resolves `..` lexically (`a/b/../c` is `a/c`).
pub(crate) fn normalize(path: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                if out.components().next_back() == Some(Component::RootDir) {
                    continue;
                }
                let ends_in_parent = out.components().next_back().is_some_and(|l| l == Component::ParentDir);
                if out.as_os_str().is_empty() || ends_in_parent || !out.pop() {
                    out.push("..");
                }
            }
            other => out.push(other.as_os_str()),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What a folder means to `drape check`, `drape fmt` and the language server alike.
    #[test]
    fn strategy_files_are_the_drape_files_below_a_folder_without_hidden_or_build_folders() {
        let mut files = MemoryLoader::new();
        for path in [
            "lib/towel/3.drape",
            "lib/common.drape",
            "lib/towel/notes.md",
            "lib/.git/x.drape",
            "lib/towel/.draft.drape",
            "lib/target/copy.drape",
            "lib/deep/er/jeans/1.drape",
            "other/tshirt/1.drape",
        ] {
            files.insert(path, "");
        }
        let (found, problems) = strategy_files(&files, Path::new("lib"));
        assert!(problems.is_empty(), "{problems:?}");
        let want: Vec<PathBuf> =
            ["lib/common.drape", "lib/deep/er/jeans/1.drape", "lib/towel/3.drape"].iter().map(PathBuf::from).collect();
        assert_eq!(found, want);
    }

    #[cfg(unix)]
    #[test]
    fn an_unlistable_folder_and_a_broken_link_are_problems_beside_the_files_found() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(dir.path().join("towel")).unwrap();
        std::fs::write(dir.path().join("towel/3.drape"), "").unwrap();
        std::os::unix::fs::symlink(dir.path().join("gone.drape"), dir.path().join("towel/4.drape")).unwrap();
        let (found, problems) = strategy_files(&FsLoader, dir.path());
        assert_eq!(found, [dir.path().join("towel/3.drape")]);
        assert_eq!(problems.len(), 1, "{problems:?}");
        assert_eq!(problems[0].path, dir.path().join("towel/4.drape"));
        assert!(problems[0].message.contains("does not exist"), "{problems:?}");
        let (_, problems) = strategy_files(&FsLoader, &dir.path().join("missing"));
        assert!(problems[0].message.starts_with("cannot list"), "{problems:?}");
    }

    #[test]
    fn normalize_paths() {
        assert_eq!(normalize(Path::new("a/./b/../c.drape")), PathBuf::from("a/c.drape"));
        assert_eq!(normalize(Path::new("../x")), PathBuf::from("../x"));
        assert_eq!(normalize(Path::new(".")), PathBuf::new());
        assert_eq!(normalize(Path::new("/a/../..")), PathBuf::from("/"));
    }

    #[test]
    fn memory_loader() {
        let mut m = MemoryLoader::new();
        m.insert("lib/common.drape", "x").insert("lib/towel/3.drape", "y");
        assert_eq!(m.kind(Path::new("lib")), PathKind::Dir);
        assert_eq!(m.kind(Path::new("lib/towel/3.drape")), PathKind::File);
        assert_eq!(m.kind(Path::new("lib/nope")), PathKind::Missing);
        let mut l = m.list(Path::new("lib")).unwrap();
        l.sort();
        assert_eq!(l, [PathBuf::from("lib/common.drape"), PathBuf::from("lib/towel")]);
        assert_eq!(m.read(Path::new("lib/towel/../common.drape")).unwrap(), b"x");
    }

    #[test]
    fn overlay_replaces_one_file() {
        let mut m = MemoryLoader::new();
        m.insert("lib/common.drape", "x").insert("lib/towel/3.drape", "y");
        let o = Overlay::new(m.clone(), Path::new("lib/./towel/3.drape"), "z");
        assert_eq!(o.read(Path::new("lib/towel/3.drape")).unwrap(), b"z");
        assert_eq!(o.read(Path::new("lib/common.drape")).unwrap(), b"x");
        let added = Overlay::new(m, Path::new("lib/towel/4.drape"), "w");
        assert_eq!(added.kind(Path::new("lib/towel/4.drape")), PathKind::File);
        assert_eq!(added.read(Path::new("lib/towel/4.drape")).unwrap(), b"w");
        assert_eq!(added.kind(Path::new("lib/towel/5.drape")), PathKind::Missing);
    }
}
