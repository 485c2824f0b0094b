//! Plain `//` comments, read from the text (the syntax tree holds only doc comments).

use crate::span::Span;

/// A plain `//` comment: its text (right-trimmed, `//` included) and where it is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Comment {
    /// From `//` to the end of the line, right-trimmed.
    pub text: String,
    /// Its bytes.
    pub span: Span,
}

/// Every plain comment of `text`, in order. The language has no string literals, so the first `//`
/// of a line always starts a comment; `///` (not `////`) and `//!` start doc comments, which are
/// not plain comments.
pub fn comments(text: &str) -> Vec<Comment> {
    let mut out = Vec::new();
    let mut line_start = 0;
    for line in text.split_inclusive('\n') {
        if let Some(i) = line.find("//") {
            let rest = &line[i..];
            let is_doc = (rest.starts_with("///") && !rest.starts_with("////")) || rest.starts_with("//!");
            if !is_doc {
                let body = rest.trim_end();
                let start = line_start + i;
                out.push(Comment { text: body.to_string(), span: Span::new(start, start + body.len()) });
            }
        }
        line_start += line.len();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_plain_comments_only() {
        let text = "//! file\n/// doc\npose p = (0, 0, 0) // trailing  \n//// four\n// own\r\n";
        let c = comments(text);
        let texts: Vec<_> = c.iter().map(|c| c.text.as_str()).collect();
        assert_eq!(texts, ["// trailing", "//// four", "// own"]);
        assert_eq!(&text[c[0].span.start..c[0].span.end], "// trailing");
    }
}
