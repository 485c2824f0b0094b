//! Renderers: human (miette's graphical report), JSON, GitHub workflow annotations.

use std::fmt;
use std::io::IsTerminal;

use miette::{GraphicalReportHandler, GraphicalTheme, LabeledSpan, NamedSource};
use serde::{Deserialize, Serialize};

use super::{Diagnostic, FileId, Label, Severity, SourceMap};

/// Renders diagnostics for people with miette's graphical handler.
#[derive(Debug, Clone)]
pub struct HumanRenderer {
    /// ANSI colours.
    pub color: bool,
    /// Width to wrap messages at.
    pub width: usize,
}

impl HumanRenderer {
    /// No colours, unicode drawing, 100 columns: the golden UI tests' format.
    pub fn plain() -> HumanRenderer {
        HumanRenderer { color: false, width: 100 }
    }

    /// For stderr: colours only when it is a terminal and `NO_COLOR` is unset or empty.
    pub fn for_stderr() -> HumanRenderer {
        let no_color = std::env::var_os("NO_COLOR").is_some_and(|v| !v.is_empty());
        HumanRenderer { color: std::io::stderr().is_terminal() && !no_color, width: 100 }
    }

    /// The report for one diagnostic, ending in a newline.
    pub fn render(&self, diagnostic: &Diagnostic, sources: &SourceMap) -> String {
        let theme = if self.color { GraphicalTheme::unicode() } else { GraphicalTheme::unicode_nocolor() };
        let handler = GraphicalReportHandler::new_themed(theme)
            .with_width(self.width)
            // File names such as `E0201-no-home.drape` must not be split at their hyphens.
            .with_break_words(false)
            .with_word_separator(textwrap::WordSeparator::AsciiSpace)
            .with_word_splitter(textwrap::WordSplitter::NoHyphenation)
            .with_links(false)
            .with_urls(false)
            .without_syntax_highlighting();
        let view = View::new(diagnostic, sources);
        let mut out = String::new();
        if handler.render_report(&mut out, &view).is_err() {
            // miette only fails on a formatter error; fall back to a plain line.
            out = format!("{}: {}\n", diagnostic.code, diagnostic.message);
        }
        out
    }
}

/// The longest message, label or help text a renderer prints, characters (a 5 MB name in a
/// message is cut, not echoed).
pub const MAX_TEXT: usize = 2000;

/// The longest source line a snippet shows, bytes; a longer one is named by its place instead.
pub const MAX_SNIPPET_LINE: usize = 1000;

/// `text` cut to [`MAX_TEXT`] characters (with how much was cut).
pub fn clip_text(text: &str) -> String {
    let n = text.chars().count();
    if n <= MAX_TEXT {
        return text.to_string();
    }
    let head: String = text.chars().take(MAX_TEXT).collect();
    format!("{head}... ({} more characters)", n - MAX_TEXT)
}

/// Whether the line holding `l` is too long to draw.
fn too_long(l: &Label, sources: &SourceMap) -> Option<usize> {
    let text = sources.get(l.file)?.text().as_bytes();
    let at = l.span.start.min(text.len());
    let start = text[..at].iter().rposition(|b| *b == b'\n').map_or(0, |i| i + 1);
    let end = text[at..].iter().position(|b| *b == b'\n').map_or(text.len(), |i| at + i);
    let len = (end - start).max(l.span.end.saturating_sub(l.span.start));
    (len > MAX_SNIPPET_LINE).then_some(len)
}

/// A [`Diagnostic`] as miette sees it: labels in the primary file are drawn together, labels in
/// other files become related notes with their own snippet.
struct View {
    code: String,
    message: String,
    severity: miette::Severity,
    help: Option<String>,
    source: Option<NamedSource<std::sync::Arc<str>>>,
    labels: Vec<LabeledSpan>,
    related: Vec<View>,
}

impl View {
    fn new(d: &Diagnostic, sources: &SourceMap) -> View {
        let severity = match d.severity() {
            Severity::Error => miette::Severity::Error,
            Severity::Warning => miette::Severity::Warning,
        };
        let mut help = clip_text(&d.help.clone().unwrap_or_default());
        for note in &d.notes {
            if !help.is_empty() {
                help.push('\n');
            }
            help.push_str("note: ");
            help.push_str(&clip_text(note));
        }
        let mut primary_file = d.primary.as_ref().map(|l| l.file);
        let mut labels = Vec::new();
        let mut related = Vec::new();
        // A snippet of a line megabytes long would echo it whole: name the place instead.
        if let Some(p) = &d.primary
            && let Some(len) = too_long(p, sources)
        {
            let place = sources
                .location(p.file, p.span)
                .map_or_else(String::new, |l| format!(" at {}:{}:{}", l.file, l.line, l.column));
            if !help.is_empty() {
                help.push('\n');
            }
            help.push_str(&format!("note: {place} (the line is {len} characters long and is not shown)"));
            primary_file = None;
        }
        if let (Some(p), Some(_)) = (&d.primary, primary_file) {
            labels.push(LabeledSpan::new_primary_with_span(label_text(p), clamp(p, sources)));
        }
        for s in d.secondary.iter().filter(|s| too_long(s, sources).is_none()) {
            if Some(s.file) == primary_file {
                labels.push(LabeledSpan::new_with_span(label_text(s), clamp(s, sources)));
            } else {
                related.push(View {
                    code: String::new(),
                    message: clip_text(&s.message),
                    severity: miette::Severity::Advice,
                    help: None,
                    source: source(sources, s.file),
                    labels: vec![LabeledSpan::new_primary_with_span(None, clamp(s, sources))],
                    related: Vec::new(),
                });
            }
        }
        View {
            code: format!("{} ({})", d.code.id(), d.code.name()),
            message: clip_text(&d.message),
            severity,
            help: (!help.is_empty()).then_some(help),
            source: primary_file.and_then(|f| source(sources, f)),
            labels,
            related,
        }
    }
}

fn label_text(l: &Label) -> Option<String> {
    (!l.message.is_empty()).then(|| clip_text(&l.message))
}

/// The label's span, kept inside its file so that miette never reads out of bounds.
fn clamp(l: &Label, sources: &SourceMap) -> miette::SourceSpan {
    let len = sources.get(l.file).map_or(0, |f| f.text().len());
    let start = l.span.start.min(len);
    let end = l.span.end.clamp(start, len);
    miette::SourceSpan::new(start.into(), end - start)
}

fn source(sources: &SourceMap, file: FileId) -> Option<NamedSource<std::sync::Arc<str>>> {
    sources.get(file).map(|f| NamedSource::new(f.name(), f.shared_text()))
}

impl fmt::Debug for View {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("View").field("code", &self.code).field("message", &self.message).finish()
    }
}

impl fmt::Display for View {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for View {}

impl miette::Diagnostic for View {
    fn code<'a>(&'a self) -> Option<Box<dyn fmt::Display + 'a>> {
        (!self.code.is_empty()).then(|| Box::new(&self.code) as Box<dyn fmt::Display>)
    }
    fn severity(&self) -> Option<miette::Severity> {
        Some(self.severity)
    }
    fn help<'a>(&'a self) -> Option<Box<dyn fmt::Display + 'a>> {
        self.help.as_ref().map(|h| Box::new(h) as Box<dyn fmt::Display>)
    }
    fn source_code(&self) -> Option<&dyn miette::SourceCode> {
        self.source.as_ref().map(|s| s as &dyn miette::SourceCode)
    }
    fn labels(&self) -> Option<Box<dyn Iterator<Item = LabeledSpan> + '_>> {
        (!self.labels.is_empty()).then(|| Box::new(self.labels.iter().cloned()) as Box<dyn Iterator<Item = _>>)
    }
    fn related<'a>(&'a self) -> Option<Box<dyn Iterator<Item = &'a dyn miette::Diagnostic> + 'a>> {
        (!self.related.is_empty())
            .then(|| Box::new(self.related.iter().map(|r| r as &dyn miette::Diagnostic)) as Box<dyn Iterator<Item = _>>)
    }
}

/// One diagnostic in `drape check --format json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JsonDiagnostic {
    /// `E0101`.
    pub code: String,
    /// `error` or `warning`.
    pub severity: String,
    /// The message.
    pub message: String,
    /// The primary label's file (its display name); `null` for library-wide problems.
    pub file: Option<String>,
    /// 1-based line of the primary label.
    pub line: Option<usize>,
    /// 1-based column (characters).
    pub column: Option<usize>,
    /// Line just past the primary label.
    pub end_line: Option<usize>,
    /// Column just past the primary label.
    pub end_column: Option<usize>,
    /// Help text, notes appended.
    pub help: Option<String>,
    /// What the check measured ([`crate::Data`]); absent when the message says all.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub data: Option<crate::Data>,
}

/// The whole `drape check --format json` object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JsonReport {
    /// Files read.
    pub files: usize,
    /// Number of errors.
    pub errors: usize,
    /// Number of warnings.
    pub warnings: usize,
    /// Every diagnostic, in order.
    pub diagnostics: Vec<JsonDiagnostic>,
}

fn full_help(d: &Diagnostic) -> Option<String> {
    let mut parts: Vec<String> = d.help.iter().cloned().collect();
    parts.extend(d.notes.iter().map(|n| format!("note: {n}")));
    (!parts.is_empty()).then(|| parts.join("\n"))
}

/// The JSON report for `files` files and these diagnostics.
pub fn json_report(diagnostics: &[Diagnostic], sources: &SourceMap, files: usize) -> JsonReport {
    let (errors, warnings) = super::count(diagnostics);
    let diagnostics = diagnostics
        .iter()
        .map(|d| {
            let loc = d.primary.as_ref().and_then(|p| sources.location(p.file, p.span));
            JsonDiagnostic {
                code: d.code.id().to_string(),
                severity: d.severity().as_str().to_string(),
                message: clip_text(&d.message),
                file: loc.as_ref().map(|l| l.file.clone()),
                line: loc.as_ref().map(|l| l.line),
                column: loc.as_ref().map(|l| l.column),
                end_line: loc.as_ref().map(|l| l.end_line),
                end_column: loc.as_ref().map(|l| l.end_column),
                help: full_help(d).map(|h| clip_text(&h)),
                data: d.data.clone(),
            }
        })
        .collect();
    JsonReport { files, errors, warnings, diagnostics }
}

/// One GitHub Actions workflow command (`::error file=...,line=...::message`), no newline.
pub fn github_annotation(d: &Diagnostic, sources: &SourceMap) -> String {
    let kind = match d.severity() {
        Severity::Error => "error",
        Severity::Warning => "warning",
    };
    let mut props = Vec::new();
    if let Some(loc) = d.primary.as_ref().and_then(|p| sources.location(p.file, p.span)) {
        props.push(format!("file={}", escape_property(&loc.file)));
        props.push(format!("line={}", loc.line));
        props.push(format!("col={}", loc.column));
        props.push(format!("endLine={}", loc.end_line));
        props.push(format!("endColumn={}", loc.end_column));
    }
    props.push(format!("title={}", escape_property(&format!("{} {}", d.code.id(), d.code.name()))));
    let mut text = clip_text(&d.message);
    if let Some(help) = full_help(d) {
        text.push_str("\nhelp: ");
        text.push_str(&clip_text(&help));
    }
    format!("::{kind} {}::{}", props.join(","), escape_data(&text))
}

// GitHub's escaping rules for workflow commands.
fn escape_data(s: &str) -> String {
    s.replace('%', "%25").replace('\r', "%0D").replace('\n', "%0A")
}

fn escape_property(s: &str) -> String {
    escape_data(s).replace(':', "%3A").replace(',', "%2C")
}

#[cfg(test)]
mod tests {
    use super::super::Code;
    use super::*;
    use crate::Span;

    fn sample() -> (SourceMap, Diagnostic) {
        let mut sources = SourceMap::new();
        let a = sources.add("a.drape", "a.drape", "strategy towel/3 {\n    release left\n}\n");
        let b = sources.add("b, c.drape", "b.drape", "strategy towel/3 {\n}\n");
        let d = Diagnostic::new(Code::DuplicateStrategy, "towel/3: 100% defined twice")
            .with_primary(a, Span::new(9, 16), "second definition")
            .with_secondary(b, Span::new(9, 16), "first defined here")
            .with_secondary(a, Span::new(23, 35), "same file")
            .with_help("remove one")
            .with_note("each pair has one strategy");
        (sources, d)
    }

    #[test]
    fn human_has_code_snippet_and_related_file() {
        let (sources, d) = sample();
        let text = HumanRenderer::plain().render(&d, &sources);
        assert!(text.contains("E0308 (duplicate-strategy)"), "{text}");
        assert!(text.contains("[a.drape:1:10]") && text.contains("[b, c.drape:1:10]"), "{text}");
        assert!(text.contains("first defined here") && text.contains("same file"), "{text}");
        assert!(text.contains("help: remove one") && text.contains("note: each pair"), "{text}");
        assert!(!text.contains('\u{1b}'), "no colours in plain output");
    }

    #[test]
    fn json_and_github() {
        let (sources, d) = sample();
        let r = json_report(std::slice::from_ref(&d), &sources, 2);
        assert_eq!((r.files, r.errors, r.warnings), (2, 1, 0));
        let j = &r.diagnostics[0];
        assert_eq!((j.line, j.column, j.end_line, j.end_column), (Some(1), Some(10), Some(1), Some(17)));
        assert_eq!(j.file.as_deref(), Some("a.drape"));
        let g = github_annotation(&d, &sources);
        assert!(
            g.starts_with("::error file=a.drape,line=1,col=10,endLine=1,endColumn=17,title=E0308 duplicate-strategy::")
        );
        assert!(g.contains("100%25 defined") && g.contains("%0Ahelp: remove one"), "{g}");
        let no_place = Diagnostic::new(Code::MissingStrategies, "missing: towel/1");
        assert_eq!(github_annotation(&no_place, &sources), "::error title=E0309 missing-strategies::missing: towel/1");
        let r = json_report(&[no_place], &sources, 0);
        assert_eq!(r.diagnostics[0].file, None);
    }

    #[test]
    fn out_of_range_labels_do_not_panic() {
        let mut sources = SourceMap::new();
        let a = sources.add("a.drape", "a.drape", "x");
        let d = Diagnostic::new(Code::SyntaxError, "m").with_primary(a, Span::new(5, 90), "here");
        let text = HumanRenderer::plain().render(&d, &sources);
        assert!(text.contains("E0101"));
        let d = Diagnostic::new(Code::SyntaxError, "m").with_primary(FileId(9), Span::new(0, 1), "here");
        let _ = HumanRenderer::plain().render(&d, &sources);
        let _ = github_annotation(&d, &sources);
    }
}
