//! Atomic writes, bounded reads of untrusted input files, and content hashes.
//!
//! Everything drape reads from disk (strategies, workcells, robot descriptions, plans, CSV
//! files, traces) is read through [`read_input`]: regular files only (a FIFO, `/dev/zero` or a
//! folder is refused before it is opened), and at most a stated number of bytes (a huge file is
//! refused by its size, not read into memory). Everything drape writes goes through
//! [`write_atomic`], which writes through symbolic links, keeps the file's permissions and
//! refuses to replace anything that is not a regular file.

use std::fs;
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

/// The most bytes drape reads from a text input it did not write: a strategy, a workcell, a
/// robot description, a thesis CSV file (16 MiB; the real ones are a few kilobytes).
pub const TEXT_INPUT_LIMIT: u64 = 16 << 20;

/// The most bytes drape reads from a data file it wrote itself and may read back: a plan or a
/// run trace (128 MiB; a compiled plan is well under 1 MiB).
pub const DATA_INPUT_LIMIT: u64 = 128 << 20;

/// `n` bytes for a message: `5.0 MB`, `812 bytes`.
fn bytes(n: u64) -> String {
    if n >= 1 << 20 { format!("{:.1} MB", n as f64 / (1u64 << 20) as f64) } else { format!("{n} bytes") }
}

/// Reads at most `limit` bytes of the regular file `path` (symbolic links followed). A path that
/// is not a regular file (a FIFO, a device such as `/dev/zero`, a socket, a folder) is refused
/// before it is opened, so it can neither block nor stream forever; a file larger than `limit` is
/// refused by its size. The errors say which and what to do.
pub fn read_input(path: &Path, limit: u64) -> io::Result<Vec<u8>> {
    let meta = fs::metadata(path)?;
    let refuse_kind = |m: &fs::Metadata| -> io::Result<()> {
        if m.is_file() {
            return Ok(());
        }
        let what = if m.is_dir() { "a folder" } else { "a device, FIFO or socket" };
        Err(io::Error::new(io::ErrorKind::InvalidInput, format!("not a regular file ({what}); give a file")))
    };
    refuse_kind(&meta)?;
    let too_big = |n: u64| {
        io::Error::new(
            io::ErrorKind::InvalidData,
            format!("the file is {}, more than the {} drape reads; is it the right file?", bytes(n), bytes(limit)),
        )
    };
    if meta.len() > limit {
        return Err(too_big(meta.len()));
    }
    let file = fs::File::open(path)?;
    // The path may have been swapped between the check and the open: check what was opened.
    let opened = file.metadata()?;
    refuse_kind(&opened)?;
    let mut out = Vec::with_capacity(opened.len().min(limit) as usize);
    file.take(limit + 1).read_to_end(&mut out)?;
    if out.len() as u64 > limit {
        return Err(too_big(out.len() as u64));
    }
    Ok(out)
}

/// [`read_input`] as UTF-8 text.
pub fn read_input_text(path: &Path, limit: u64) -> io::Result<String> {
    let bytes = read_input(path, limit)?;
    String::from_utf8(bytes).map_err(|e| {
        io::Error::new(
            io::ErrorKind::InvalidData,
            format!("not UTF-8 text (invalid byte at offset {})", e.utf8_error().valid_up_to()),
        )
    })
}

/// The file a write to `path` lands in: symbolic links followed (also dangling ones, whose
/// target is created), at most 40 of them.
fn write_target(path: &Path) -> io::Result<PathBuf> {
    let mut p = path.to_path_buf();
    for _ in 0..40 {
        match fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => {
                let link = fs::read_link(&p)?;
                p = if link.is_absolute() { link } else { p.parent().map(|d| d.join(&link)).unwrap_or(link) };
            }
            _ => return Ok(p),
        }
    }
    Err(io::Error::other(format!("{} is a loop of symbolic links", path.display())))
}

/// Writes `bytes` to `path` atomically: a temporary file in the same directory, flushed to disk,
/// then renamed over `path`. A crash leaves either the old file or the new one, never half of one.
///
/// A symbolic link is written through (its target is replaced, the link stays); an existing
/// file keeps its permissions; a path that exists and is not a regular file (a device, a FIFO, a
/// folder) is refused rather than replaced by a plain file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let path = write_target(path)?;
    let path = path.as_path();
    let existing = match fs::metadata(path) {
        Ok(m) if m.is_file() => Some(m.permissions()),
        Ok(m) => {
            let what = if m.is_dir() { "a folder" } else { "a device, FIFO or socket" };
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("{} is {what}, not a regular file: refusing to replace it", path.display()),
            ));
        }
        Err(e) if e.kind() == io::ErrorKind::NotFound => None,
        Err(e) => return Err(e),
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, format!("{} has no file name", path.display())))?;
    let tmp = dir.join(format!(".{}.{}.tmp", name.to_string_lossy(), std::process::id()));
    let result = (|| {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        if let Some(perm) = &existing {
            f.set_permissions(perm.clone())?;
        }
        f.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// Lowercase hex SHA-256 of `bytes`: the hashes that stamp plans and model files.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex::encode(Sha256::digest(bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_and_leaves_no_temp() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("plan.ron");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"two");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn atomic_write_into_missing_dir_fails_cleanly() {
        let dir = tempfile::tempdir().unwrap();
        assert!(write_atomic(&dir.path().join("nope/plan.ron"), b"x").is_err());
    }

    #[cfg(unix)]
    #[test]
    fn atomic_write_follows_links_keeps_modes_and_refuses_devices() {
        use std::os::unix::fs::{PermissionsExt, symlink};
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("real.drape");
        fs::write(&target, "old").unwrap();
        fs::set_permissions(&target, fs::Permissions::from_mode(0o640)).unwrap();
        let link = dir.path().join("link.drape");
        symlink("real.drape", &link).unwrap();
        write_atomic(&link, b"new").unwrap();
        assert!(fs::symlink_metadata(&link).unwrap().file_type().is_symlink(), "the link stays a link");
        assert_eq!(fs::read(&target).unwrap(), b"new");
        assert_eq!(fs::metadata(&target).unwrap().permissions().mode() & 0o777, 0o640);
        let fifo = dir.path().join("fifo.drape");
        if std::process::Command::new("mkfifo").arg(&fifo).status().is_ok_and(|s| s.success()) {
            let e = write_atomic(&fifo, b"x").unwrap_err();
            assert!(e.to_string().contains("not a regular file"), "{e}");
            assert!(!fs::metadata(&fifo).unwrap().is_file(), "the FIFO is still a FIFO");
        }
        assert!(write_atomic(dir.path(), b"x").is_err());
    }

    #[cfg(unix)]
    #[test]
    fn bounded_reads_refuse_devices_folders_and_huge_files() {
        let e = read_input(Path::new("/dev/zero"), 1 << 20).unwrap_err();
        assert!(e.to_string().contains("not a regular file"), "{e}");
        let dir = tempfile::tempdir().unwrap();
        assert!(read_input(dir.path(), 10).unwrap_err().to_string().contains("folder"));
        let p = dir.path().join("big");
        fs::write(&p, vec![b'x'; 2000]).unwrap();
        let e = read_input(&p, 1000).unwrap_err();
        assert!(e.to_string().contains("2000 bytes, more than the 1000 bytes"), "{e}");
        assert_eq!(read_input(&p, 2000).unwrap().len(), 2000);
        fs::write(&p, [0xff, 0xfe]).unwrap();
        assert!(read_input_text(&p, 10).unwrap_err().to_string().contains("not UTF-8"));
    }

    #[test]
    fn sha256_known_value() {
        assert_eq!(sha256_hex(b"abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
    }
}
