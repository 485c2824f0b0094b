//! Byte offsets (drape's spans) to LSP positions (lines and UTF-16 columns) and back, and file
//! URIs to paths.

use std::path::{Component, Path, PathBuf};

use drape_grammar::Span;
use lsp_types::{Position, Range, Url};

/// The line starts of a text, to turn byte offsets into LSP positions.
#[derive(Debug, Clone)]
pub struct LineIndex {
    starts: Vec<usize>,
    len: usize,
}

impl LineIndex {
    /// Indexes `text` (lines end at `\n`; a `\r` before it belongs to the line's end).
    pub fn new(text: &str) -> LineIndex {
        let mut starts = vec![0];
        starts.extend(text.bytes().enumerate().filter(|(_, b)| *b == b'\n').map(|(i, _)| i + 1));
        LineIndex { starts, len: text.len() }
    }

    /// The position of byte `offset` (clamped to the text, rounded down to a character boundary);
    /// `character` counts UTF-16 code units, as LSP requires.
    pub fn position(&self, text: &str, offset: usize) -> Position {
        let mut offset = offset.min(self.len).min(text.len());
        while offset > 0 && !text.is_char_boundary(offset) {
            offset -= 1;
        }
        let line = self.starts.partition_point(|&s| s <= offset).saturating_sub(1);
        let start = self.starts.get(line).copied().unwrap_or(0).min(offset);
        let character = text.get(start..offset).map_or(0, |s| s.encode_utf16().count());
        Position { line: line as u32, character: character as u32 }
    }

    /// The range of a span.
    pub fn range(&self, text: &str, span: Span) -> Range {
        Range { start: self.position(text, span.start), end: self.position(text, span.end) }
    }

    /// The byte offset of a position: a column past the end of its line is the line's end (before
    /// `\r\n`), a line past the end of the text is the text's end, a column inside a surrogate pair
    /// is the start of that character.
    pub fn offset(&self, text: &str, position: Position) -> usize {
        let Some(&start) = self.starts.get(position.line as usize) else { return text.len() };
        let end = self.starts.get(position.line as usize + 1).copied().unwrap_or(text.len()).min(text.len());
        let line = text.get(start..end).unwrap_or("");
        let line = line.strip_suffix('\n').unwrap_or(line);
        let line = line.strip_suffix('\r').unwrap_or(line);
        let mut units = 0u32;
        for (i, c) in line.char_indices() {
            let next = units + c.len_utf16() as u32;
            if next > position.character {
                return start + i;
            }
            units = next;
        }
        start + line.len()
    }

    /// The span of a range.
    pub fn span(&self, text: &str, range: Range) -> Span {
        Span::new(self.offset(text, range.start), self.offset(text, range.end))
    }
}

/// The local path of a `file:` URI (`None` for other schemes and malformed ones).
pub fn uri_to_path(uri: &Url) -> Option<PathBuf> {
    if uri.scheme() != "file" {
        return None;
    }
    uri.to_file_path().ok()
}

/// The `file:` URI of a path (made absolute against the current directory first).
pub fn path_to_uri(path: &Path) -> Option<Url> {
    let absolute = if path.is_absolute() { path.to_path_buf() } else { std::env::current_dir().ok()?.join(path) };
    Url::from_file_path(absolute).ok()
}

/// A path that is the same for every spelling of the same file, also for files that no longer
/// exist (an open document whose file was deleted): the canonical path where the file exists,
/// else its canonical folder and name, else the path with `.` and `..` removed.
pub fn canon(path: &Path) -> PathBuf {
    if let Ok(c) = std::fs::canonicalize(path) {
        return c;
    }
    let lexical = normalize(path);
    if let (Some(parent), Some(name)) = (lexical.parent(), lexical.file_name())
        && let Ok(p) = std::fs::canonicalize(if parent.as_os_str().is_empty() { Path::new(".") } else { parent })
    {
        return p.join(name);
    }
    lexical
}

/// Removes `.` and resolves `..` lexically.
pub fn normalize(path: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                if !out.pop() {
                    out.push("..");
                }
            }
            other => out.push(other.as_os_str()),
        }
    }
    out
}

/// The word (identifier characters, and the digits of a code like `E0406`) around byte `offset`.
pub fn word_at(text: &str, offset: usize) -> Option<(Span, &str)> {
    let offset = offset.min(text.len());
    let is_word = |c: char| c.is_ascii_alphanumeric() || c == '_';
    let before = text.get(..offset)?;
    let start = before.char_indices().rev().take_while(|(_, c)| is_word(*c)).last().map_or(offset, |(i, _)| i);
    let after = text.get(offset..)?;
    let end = offset + after.char_indices().find(|(_, c)| !is_word(*c)).map_or(after.len(), |(i, _)| i);
    (start < end).then(|| (Span::new(start, end), &text[start..end]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utf16_columns() {
        // `é` is 2 bytes and 1 UTF-16 unit; `𝄞` is 4 bytes and 2 units.
        let text = "ab\n// é𝄞 x\r\nlast";
        let ix = LineIndex::new(text);
        let x = text.find('x').unwrap();
        assert_eq!(ix.position(text, x), Position { line: 1, character: 7 });
        assert_eq!(ix.offset(text, Position { line: 1, character: 7 }), x);
        // Inside the surrogate pair: the start of the character.
        let clef = text.find('𝄞').unwrap();
        assert_eq!(ix.offset(text, Position { line: 1, character: 5 }), clef);
        // Past the end of a line: before its `\r\n`.
        assert_eq!(ix.offset(text, Position { line: 1, character: 99 }), text.find('\r').unwrap());
        // Past the last line: the end.
        assert_eq!(ix.offset(text, Position { line: 9, character: 0 }), text.len());
        assert_eq!(ix.position(text, text.len() + 10), Position { line: 2, character: 4 });
        // A byte inside a character rounds down.
        assert_eq!(ix.position(text, clef + 1), ix.position(text, clef));
    }

    #[test]
    fn words() {
        let text = "do lay_down // E0406";
        assert_eq!(word_at(text, 5).map(|w| w.1), Some("lay_down"));
        assert_eq!(word_at(text, 11).map(|w| w.1), Some("lay_down"));
        assert_eq!(word_at(text, 17).map(|w| w.1), Some("E0406"));
        assert_eq!(word_at(text, 12), None);
    }

    #[test]
    fn uris() {
        let uri = Url::parse("file:///tmp/a%20b/towel/3.drape").unwrap();
        assert_eq!(uri_to_path(&uri), Some(PathBuf::from("/tmp/a b/towel/3.drape")));
        assert_eq!(path_to_uri(Path::new("/tmp/a b/x.drape")).unwrap().as_str(), "file:///tmp/a%20b/x.drape");
        assert_eq!(uri_to_path(&Url::parse("untitled:Untitled-1").unwrap()), None);
        assert_eq!(normalize(Path::new("/a/./b/../c")), PathBuf::from("/a/c"));
        assert_eq!(canon(Path::new("/nonexistent-dir-x/y.drape")), PathBuf::from("/nonexistent-dir-x/y.drape"));
    }
}
