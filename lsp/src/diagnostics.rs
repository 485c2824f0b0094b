//! Checking a document (front end, or the whole compile with the kinematic checks) and turning
//! drape's diagnostics into LSP ones, with the mechanical fixes their help texts name.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use drape_compiler::{Compiled, Options, Report, Target, check_with, compile_report};
use drape_grammar::Span;
use drape_grammar::diagnostics::{Code, FileId, Severity};
use lsp_types::{
    DiagnosticRelatedInformation, DiagnosticSeverity, Location, NumberOrString, Position, Range, TextEdit, Url,
};

use crate::index::FileIndex;
use crate::text::{LineIndex, canon, path_to_uri};
use crate::workspace::{Overlay, OverlayLoader};

/// A diagnostic as published, and the fix it offers.
#[derive(Debug, Clone)]
pub struct Published {
    /// What the client shows.
    pub diagnostic: lsp_types::Diagnostic,
    /// A code action, when the change is mechanical.
    pub fix: Option<Fix>,
}

/// A mechanical fix: edits of the document.
#[derive(Debug, Clone, PartialEq)]
pub struct Fix {
    /// "Replace `lfit` with `lift`".
    pub title: String,
    /// The edits.
    pub edits: Vec<TextEdit>,
}

/// The front-end checks of one file (with the modules it imports), as `drape check --no-kinematics
/// FILE` runs them, on the documents' texts. `target`: the library's (its table points).
pub fn check_file(overlay: &Overlay, path: &Path, target: Option<&Target>) -> Report {
    check_paths(overlay, &[path.to_path_buf()], target)
}

/// The front-end checks of files and folders, on the documents' texts.
pub fn check_paths(overlay: &Overlay, paths: &[PathBuf], target: Option<&Target>) -> Report {
    let options = Options { workcell: target.map(|t| t.workcell.clone()), ..Options::default() };
    check_with(&OverlayLoader { overlay }, paths, &options)
}

/// The front end and the kinematic checks of one file against `target`, as `drape check FILE`.
pub fn compile_file(overlay: &Overlay, path: &Path, target: &Target) -> Compiled {
    compile_paths(overlay, &[path.to_path_buf()], target)
}

/// The front end and the kinematic checks of files and folders against `target`.
pub fn compile_paths(overlay: &Overlay, paths: &[PathBuf], target: &Target) -> Compiled {
    let t0 = std::time::Instant::now();
    let report = check_paths(overlay, paths, Some(target));
    let front = t0.elapsed().as_secs_f64();
    compile_report(report, &Options::default(), target, front)
}

/// What checking the document at `path` means: a strategy file is checked with the modules it
/// imports; a module (no `strategy`) with the whole library it belongs to, since its routines are
/// checked where strategies call them.
pub fn check_scope(path: &Path, index: &FileIndex) -> Vec<PathBuf> {
    let module = index.ast.is_some() && !index.defs.iter().any(|d| d.kind == crate::index::DefKind::Strategy);
    if module { vec![crate::workspace::library_root(path)] } else { vec![path.to_path_buf()] }
}

/// The diagnostics of `report` that belong in the document at `path` (canonical): those placed in
/// it; those placed in another file with a label in it (a routine's problem at its `do`); one on
/// the `use` line of an imported module that has errors; problems reading the file itself.
pub fn to_lsp(report: &Report, path: &Path, text: &str, lines: &LineIndex, index: &FileIndex) -> Vec<Published> {
    let mut paths: HashMap<FileId, PathBuf> = HashMap::new();
    for (id, f) in report.sources.iter() {
        paths.insert(id, canon(f.path()));
    }
    let mut other_lines: HashMap<FileId, LineIndex> = HashMap::new();
    let mut location = |file: FileId, span: Span| -> Option<Location> {
        let src = report.sources.get(file)?;
        let ix = other_lines.entry(file).or_insert_with(|| LineIndex::new(src.text()));
        let uri = path_to_uri(paths.get(&file)?)?;
        Some(Location { uri, range: ix.range(src.text(), span) })
    };
    let here = |file: FileId| paths.get(&file).is_some_and(|p| p == path);
    let mut out = Vec::new();
    let mut module_errors: HashMap<PathBuf, (usize, String)> = HashMap::new();
    for d in &report.diagnostics {
        let mut message = d.message.clone();
        let mut related = Vec::new();
        let range;
        let mut fix = None;
        match &d.primary {
            Some(p) if here(p.file) => {
                range = lines.range(text, p.span);
                if !p.message.is_empty() {
                    message = format!("{message} ({})", p.message);
                }
                for s in &d.secondary {
                    if let Some(loc) = location(s.file, s.span) {
                        related.push(DiagnosticRelatedInformation { location: loc, message: s.message.clone() });
                    }
                }
                fix = fix_for(d, p.span, text, index, lines);
            }
            Some(p) => {
                // Placed elsewhere: shown here at its label in this file, if it has one.
                match d.secondary.iter().find(|s| here(s.file)) {
                    Some(s) => {
                        range = lines.range(text, s.span);
                        let name = paths
                            .get(&p.file)
                            .and_then(|f| f.file_name())
                            .map(|n| n.to_string_lossy().into_owned())
                            .unwrap_or_default();
                        message = format!("{message} (in {name}; {})", s.message);
                        if let Some(loc) = location(p.file, p.span) {
                            related.push(DiagnosticRelatedInformation { location: loc, message: p.message.clone() });
                        }
                    }
                    None => {
                        if d.is_error()
                            && let Some(m) = paths.get(&p.file)
                        {
                            let e = module_errors.entry(m.clone()).or_insert((0, d.message.clone()));
                            e.0 += 1;
                        }
                        continue;
                    }
                }
            }
            None => range = Range::default(),
        }
        if let Some(h) = &d.help {
            message.push_str(&format!("\nhelp: {h}"));
        }
        for n in &d.notes {
            message.push_str(&format!("\nnote: {n}"));
        }
        let diagnostic = lsp_types::Diagnostic {
            range,
            severity: Some(severity(d.severity())),
            code: Some(NumberOrString::String(d.code.id().to_string())),
            source: Some("drape".to_string()),
            message,
            related_information: (!related.is_empty()).then_some(related),
            // What a kinematic check measured, as `drape check --format json` writes it.
            data: d.data.as_ref().and_then(|data| serde_json::to_value(data).ok()),
            ..Default::default()
        };
        out.push(Published { diagnostic, fix });
    }
    // Errors in imported modules: on the `use` that brings each in.
    let mut modules: Vec<_> = module_errors.into_iter().collect();
    modules.sort_by(|a, b| a.0.cmp(&b.0));
    for (module, (count, first)) in modules {
        let import = index.imports.iter().find(|i| {
            path.parent().is_some_and(|dir| dir.ancestors().any(|d| canon(&d.join(i.relative_path())) == module))
        });
        // Only for modules this file imports (checking a module checks the library's strategies).
        let Some(import) = import else { continue };
        let range = lines.range(text, import.path_span);
        let name = module.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let uri = path_to_uri(&module);
        let related = uri.map(|uri| {
            vec![DiagnosticRelatedInformation {
                location: Location { uri, range: Range::default() },
                message: "open it to see its diagnostics".to_string(),
            }]
        });
        out.push(Published {
            diagnostic: lsp_types::Diagnostic {
                range,
                severity: Some(DiagnosticSeverity::ERROR),
                source: Some("drape".to_string()),
                message: format!(
                    "imported module {name} has {count} error{}: {first}",
                    if count == 1 { "" } else { "s" }
                ),
                related_information: related,
                ..Default::default()
            },
            fix: None,
        });
    }
    for p in &report.io_problems {
        if canon(&p.path) == path || report.sources.is_empty() {
            out.push(Published { diagnostic: plain_error(Range::default(), &p.message), fix: None });
        }
    }
    merge_duplicates(out)
}

/// One diagnostic per place, code and message: a routine's problem found through many strategies
/// (each with its own call site) is shown once, with the call sites as related information.
fn merge_duplicates(all: Vec<Published>) -> Vec<Published> {
    const MAX_RELATED: usize = 8;
    let mut out: Vec<Published> = Vec::new();
    let mut more: Vec<usize> = Vec::new();
    for p in all {
        let d = &p.diagnostic;
        let same = out.iter().position(|o| {
            let e = &o.diagnostic;
            e.range == d.range && e.code == d.code && e.message == d.message
        });
        match same {
            Some(i) => {
                let related = out[i].diagnostic.related_information.get_or_insert_with(Vec::new);
                for r in d.related_information.iter().flatten() {
                    if related.contains(r) {
                        continue;
                    }
                    if related.len() < MAX_RELATED {
                        related.push(r.clone());
                    } else {
                        more[i] += 1;
                    }
                }
            }
            None => {
                out.push(p);
                more.push(0);
            }
        }
    }
    for (p, n) in out.iter_mut().zip(more) {
        if n > 0 {
            p.diagnostic.message.push_str(&format!("\nnote: found through {n} more call sites than listed"));
        }
    }
    out
}

/// An error without a code (the workcell cannot be used, the file cannot be read).
pub fn plain_error(range: Range, message: &str) -> lsp_types::Diagnostic {
    lsp_types::Diagnostic {
        range,
        severity: Some(DiagnosticSeverity::ERROR),
        source: Some("drape".to_string()),
        message: message.to_string(),
        ..Default::default()
    }
}

fn severity(s: Severity) -> DiagnosticSeverity {
    match s {
        Severity::Error => DiagnosticSeverity::ERROR,
        Severity::Warning => DiagnosticSeverity::WARNING,
    }
}

/// The text between the first pair of backticks after `marker` in `help`.
fn quoted_after<'a>(help: &'a str, marker: &str) -> Option<&'a str> {
    let rest = &help[help.find(marker)? + marker.len()..];
    let rest = rest.trim_start().strip_prefix('`')?;
    let end = rest.find('`')?;
    Some(&rest[..end])
}

fn is_word(s: &str) -> bool {
    !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '/')
}

/// The mechanical fix of a diagnostic placed at `span` of this document, if it has one: the name
/// a "did you mean" help proposes, the unit a missing-unit help writes, an unused import removed.
pub fn fix_for(
    d: &drape_grammar::diagnostics::Diagnostic,
    span: Span,
    text: &str,
    index: &FileIndex,
    lines: &LineIndex,
) -> Option<Fix> {
    let written = text.get(span.start..span.end)?;
    let help = d.help.as_deref().unwrap_or("");
    let replace = |new: &str, title: String| Fix {
        title,
        edits: vec![TextEdit { range: lines.range(text, span), new_text: new.to_string() }],
    };
    match d.code {
        Code::UnusedImport => {
            let (import, _) = index.import_of(written)?;
            let at = import.names.iter().position(|(n, s)| n == written && *s == span)?;
            let span = if import.names.len() == 1 {
                // The whole line, with its line break.
                let rest = text.get(import.span.end..)?;
                let end = rest.find('\n').map_or(text.len(), |i| import.span.end + i + 1);
                Span::new(import.span.start, end)
            } else if at + 1 < import.names.len() {
                Span::new(span.start, import.names[at + 1].1.start)
            } else {
                Span::new(import.names[at - 1].1.end, span.end)
            };
            Some(Fix {
                title: format!("Remove the unused import `{written}`"),
                edits: vec![TextEdit { range: lines.range(text, span), new_text: String::new() }],
            })
        }
        Code::MissingUnit => {
            // Only where the help names the unit of the kind the place expects (`write `3 s``),
            // not where it guesses one (a `const`, whose kind is what the unit says).
            let number = written.trim();
            let with_unit = quoted_after(help, "write").filter(|q| q.starts_with(number) && q.len() > number.len())?;
            Some(replace(with_unit, format!("Write `{with_unit}`")))
        }
        _ => {
            let mut new = quoted_after(help, "did you mean")?;
            if !is_word(written) {
                return None;
            }
            if let Some(member) = new.strip_prefix("table.")
                && !written.contains('.')
            {
                new = member;
            }
            if !is_word(new) || new == written {
                return None;
            }
            Some(replace(new, format!("Replace `{written}` with `{new}`")))
        }
    }
}

/// The range of a whole text (for a full replacement).
pub fn whole(text: &str, lines: &LineIndex) -> Range {
    Range { start: Position { line: 0, character: 0 }, end: lines.position(text, text.len()) }
}

/// The URI of a path for messages, or a placeholder.
pub fn uri_or(path: &Path, fallback: &Url) -> Url {
    path_to_uri(path).unwrap_or_else(|| fallback.clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fixes the compiler's own help texts give, on a file only the editor has.
    #[test]
    fn fixes_from_the_compilers_help() {
        let path = PathBuf::from("/nonexistent-drape-lib/x.drape");
        let text =
            "const reach = 8 cms\nconst r = 8\npose p = table.near_edj + (0, 0, 1 cm)\n\nroutine go {\n    wait 2\n}\n";
        let overlay: Overlay = [(path.clone(), std::sync::Arc::from(text))].into_iter().collect();
        let report = check_file(&overlay, &path, None);
        let lines = LineIndex::new(text);
        let index = FileIndex::new(text);
        let published = to_lsp(&report, &path, text, &lines, &index);
        let fixes: Vec<(String, String)> = published
            .iter()
            .filter_map(|p| {
                let code = match &p.diagnostic.code {
                    Some(NumberOrString::String(c)) => c.clone(),
                    _ => String::new(),
                };
                p.fix.as_ref().map(|f| (code, f.edits[0].new_text.clone()))
            })
            .collect();
        let codes: Vec<String> = published
            .iter()
            .filter_map(|p| match &p.diagnostic.code {
                Some(NumberOrString::String(c)) => Some(c.clone()),
                _ => None,
            })
            .collect();
        assert!(codes.contains(&"E0202".to_string()), "{codes:?}");
        // `8 cms` -> the compiler's suggestion (`cm/s`: a const expects no kind); `table.near_edj`
        // -> `near_edge` (the member only); `wait 2` -> `2 s`; `const r = 8` has no fix: its kind
        // is what its unit would say.
        assert_eq!(
            fixes,
            [("E0204".into(), "cm/s".into()), ("E0201".into(), "near_edge".into()), ("E0202".into(), "2 s".into())],
            "{published:#?}"
        );
    }

    #[test]
    fn quoting() {
        assert_eq!(quoted_after("did you mean `lift`?", "did you mean"), Some("lift"));
        assert_eq!(quoted_after("did you mean `table.near_edge`? The ...", "did you mean"), Some("table.near_edge"));
        assert_eq!(quoted_after("define it here", "did you mean"), None);
        assert_eq!(quoted_after("write `8 s` (or another duration unit: s ms)", "write"), Some("8 s"));
    }
}
