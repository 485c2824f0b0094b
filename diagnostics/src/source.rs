//! The files diagnostics point into, and turning bytes into checkable text.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::Span;

/// Index of a file in a [`SourceMap`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct FileId(pub u32);

/// One source file: its display name, path and text.
#[derive(Debug, Clone)]
pub struct SourceFile {
    name: String,
    path: PathBuf,
    text: Arc<str>,
    line_starts: Vec<usize>,
}

impl SourceFile {
    /// The name diagnostics show (the path as the user gave it, or relative to a display root).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The path it was read from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The text (for a file that is not text, a printable stand-in with the same byte offsets).
    pub fn text(&self) -> &str {
        &self.text
    }

    /// The text, shared.
    pub fn shared_text(&self) -> Arc<str> {
        self.text.clone()
    }

    /// Number of lines.
    pub fn line_count(&self) -> usize {
        self.line_starts.len()
    }

    /// 1-based line and column (in characters) of byte `offset`, clamped to the text.
    pub fn line_col(&self, offset: usize) -> (usize, usize) {
        let offset = floor_char_boundary(&self.text, offset.min(self.text.len()));
        let line = self.line_starts.partition_point(|&s| s <= offset).saturating_sub(1);
        let start = self.line_starts.get(line).copied().unwrap_or(0);
        let column = self.text.get(start..offset).map_or(0, |s| s.chars().count());
        (line + 1, column + 1)
    }

    /// The byte offset where 1-based `line` starts, if it exists.
    pub fn line_start(&self, line: usize) -> Option<usize> {
        line.checked_sub(1).and_then(|l| self.line_starts.get(l).copied())
    }
}

fn floor_char_boundary(s: &str, mut i: usize) -> usize {
    while i > 0 && !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

/// Where a span is, for people and tools: 1-based lines and columns, end exclusive.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Location {
    /// The file's display name.
    pub file: String,
    /// Line of the first character.
    pub line: usize,
    /// Column (in characters) of the first character.
    pub column: usize,
    /// Line just past the span.
    pub end_line: usize,
    /// Column just past the span's last character.
    pub end_column: usize,
}

/// All files of a run; diagnostics refer to them by [`FileId`].
#[derive(Debug, Clone, Default)]
pub struct SourceMap {
    files: Vec<SourceFile>,
}

impl SourceMap {
    /// An empty map.
    pub fn new() -> SourceMap {
        SourceMap::default()
    }

    /// Adds a file and returns its id.
    pub fn add(&mut self, name: impl Into<String>, path: impl Into<PathBuf>, text: impl Into<Arc<str>>) -> FileId {
        let text: Arc<str> = text.into();
        let mut line_starts = vec![0];
        line_starts.extend(text.match_indices('\n').map(|(i, _)| i + 1));
        let id = FileId(self.files.len() as u32);
        self.files.push(SourceFile { name: name.into(), path: path.into(), text, line_starts });
        id
    }

    /// The file with this id.
    pub fn get(&self, id: FileId) -> Option<&SourceFile> {
        self.files.get(id.0 as usize)
    }

    /// The first file read from `path`.
    pub fn find(&self, path: &Path) -> Option<FileId> {
        self.files.iter().position(|f| f.path == path).map(|i| FileId(i as u32))
    }

    /// All files with their ids.
    pub fn iter(&self) -> impl Iterator<Item = (FileId, &SourceFile)> {
        self.files.iter().enumerate().map(|(i, f)| (FileId(i as u32), f))
    }

    /// Number of files.
    pub fn len(&self) -> usize {
        self.files.len()
    }

    /// Whether there are no files.
    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }

    /// Line and column of a span; `None` for an unknown file.
    pub fn location(&self, file: FileId, span: Span) -> Option<Location> {
        let f = self.get(file)?;
        let (line, column) = f.line_col(span.start);
        let (end_line, end_column) = f.line_col(span.end);
        Some(Location { file: f.name.clone(), line, column, end_line, end_column })
    }
}

/// Bytes that are not drape source text (see [`decode_text`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NotText {
    /// Byte offset of the first offending byte.
    pub offset: usize,
    /// What is wrong there, e.g. "byte 0xFF is not UTF-8".
    pub reason: String,
    /// A printable stand-in for the text: the same byte offsets, every offending byte as `?`,
    /// cut after the offending line so that a binary file does not flood the terminal.
    pub printable: String,
}

/// Checks that `bytes` are UTF-8 text without control characters other than tab, CR and LF.
/// A leading byte-order mark is accepted (the parser skips it).
pub fn decode_text(bytes: &[u8]) -> Result<String, NotText> {
    let bad = match std::str::from_utf8(bytes) {
        Ok(text) => match text.char_indices().find(|(_, c)| is_bad_control(*c)) {
            None => return Ok(text.to_string()),
            Some((i, c)) => (i, format!("control character U+{:04X} does not belong in a strategy", c as u32)),
        },
        Err(e) => {
            let i = e.valid_up_to();
            let what = match e.error_len() {
                Some(_) => format!("byte 0x{:02X} is not UTF-8", bytes[i]),
                None => "the file ends in the middle of a UTF-8 character (truncated?)".to_string(),
            };
            // A control character before the invalid byte is the earlier problem.
            let text = std::str::from_utf8(&bytes[..i]).unwrap_or_default();
            match text.char_indices().find(|(_, c)| is_bad_control(*c)) {
                Some((j, c)) => (j, format!("control character U+{:04X} does not belong in a strategy", c as u32)),
                None => (i, what),
            }
        }
    };
    let (offset, reason) = bad;
    Err(NotText { offset, reason, printable: printable(bytes, offset) })
}

fn is_bad_control(c: char) -> bool {
    (c.is_control() && !matches!(c, '\t' | '\n' | '\r')) || c == '\u{FFFE}' || c == '\u{FFFF}'
}

/// Same byte offsets as `bytes`, offending bytes as `?`, cut at the end of the line holding
/// `offset` (and at most 200 bytes after it).
fn printable(bytes: &[u8], offset: usize) -> String {
    let line_end = bytes[offset..].iter().position(|&b| b == b'\n').map_or(bytes.len(), |p| offset + p);
    let end = line_end.min(offset + 200).min(bytes.len());
    let mut out = String::with_capacity(end);
    let mut i = 0;
    while i < end {
        match std::str::from_utf8(&bytes[i..end]) {
            Ok(rest) => {
                push_clean(&mut out, rest);
                break;
            }
            Err(e) => {
                let good = e.valid_up_to();
                push_clean(&mut out, std::str::from_utf8(&bytes[i..i + good]).unwrap_or_default());
                let bad = e.error_len().unwrap_or(end - i - good).max(1);
                for _ in 0..bad {
                    out.push('?');
                }
                i += good + bad;
            }
        }
    }
    out
}

fn push_clean(out: &mut String, s: &str) {
    for c in s.chars() {
        if is_bad_control(c) {
            // Same byte length as `c`, so later offsets stay valid.
            for _ in 0..c.len_utf8() {
                out.push('?');
            }
        } else {
            out.push(c);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_and_columns() {
        let mut map = SourceMap::new();
        let id = map.add("a.drape", "a.drape", "ab\ncdé\n");
        let f = map.get(id).unwrap();
        assert_eq!(f.line_col(0), (1, 1));
        assert_eq!(f.line_col(3), (2, 1));
        assert_eq!(f.line_col(5), (2, 3));
        assert_eq!(f.line_col(7), (2, 4), "columns count characters, not bytes");
        assert_eq!(f.line_col(99), (3, 1), "clamped to the end");
        let loc = map.location(id, Span::new(3, 7)).unwrap();
        assert_eq!((loc.line, loc.column, loc.end_line, loc.end_column), (2, 1, 2, 4));
        assert!(map.location(FileId(7), Span::point(0)).is_none());
    }

    #[test]
    fn text_checks() {
        assert_eq!(decode_text(b"pose p = (1 m, 0, 0)\n").unwrap(), "pose p = (1 m, 0, 0)\n");
        let e = decode_text(b"ab\n\xffcd\nmore").unwrap_err();
        assert_eq!(e.offset, 3);
        assert_eq!(e.printable, "ab\n?cd");
        let e = decode_text(b"a\0b").unwrap_err();
        assert_eq!((e.offset, e.printable.as_str()), (1, "a?b"));
        let e = decode_text("é".as_bytes().split_at(1).0).unwrap_err();
        assert!(e.reason.contains("truncated"), "{}", e.reason);
        let e = decode_text(b"ok\x01\xff").unwrap_err();
        assert_eq!(e.offset, 2, "the earlier problem wins");
    }
}
