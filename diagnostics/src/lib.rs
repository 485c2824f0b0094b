//! Diagnostics for the whole project: the code registry ([`Code`]), the [`Diagnostic`] type with
//! its typed payload ([`Data`]: millimetres, degrees, joints, link pairs, limits), the
//! [`SourceMap`] of files they point into, and the renderers (human, JSON, GitHub annotations).
//! Its own crate so that a new check (a kinematic one in the compiler, a run-time one) adds a
//! code and a payload here without touching the language's syntax crate, which re-exports it as
//! `drape_grammar::diagnostics`.
//!
//! A diagnostic keeps its *kind* (the [`Code`]) apart from its *place* (labels with a [`FileId`] and
//! a [`Span`]); only renderers turn places into lines and columns.
//!
//! ```
//! use drape_diagnostics::{Code, Diagnostic, HumanRenderer, SourceMap, Span};
//!
//! let mut sources = SourceMap::new();
//! let file = sources.add("towel/3.drape", "towel/3.drape", "const reach = 8\n");
//! let d = Diagnostic::new(Code::MissingUnit, "the number `8` has no unit")
//!     .with_primary(file, Span::new(14, 15), "expected a length such as `8 cm`")
//!     .with_help("write `8 cm` (or `8 mm`, `8 m`)");
//! let text = HumanRenderer::plain().render(&d, &sources);
//! assert!(text.contains("E0202") && text.contains("towel/3.drape:1:15"));
//! ```

#![warn(missing_docs)]

mod codes;
mod data;
mod render;
mod source;
mod span;

pub use codes::{Code, CodeInfo, Severity};
pub use data::{Contact, Data};
pub use render::{HumanRenderer, JsonDiagnostic, JsonReport, github_annotation, json_report};
pub use source::{FileId, Location, NotText, SourceFile, SourceMap, decode_text};
pub use span::Span;

use serde::{Deserialize, Serialize};

/// A place in a file with a short text shown beside it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Label {
    /// The file.
    pub file: FileId,
    /// The bytes it covers.
    pub span: Span,
    /// What is there ("defined here", "expected a length").
    pub message: String,
}

/// One problem found in a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Diagnostic {
    /// Which kind of problem (and so its severity).
    pub code: Code,
    /// One sentence saying what is wrong here.
    pub message: String,
    /// Where it is; `None` for problems of the whole library (missing strategies).
    pub primary: Option<Label>,
    /// Related places (a previous definition, a routine's call site), possibly in other files.
    pub secondary: Vec<Label>,
    /// What to change.
    pub help: Option<String>,
    /// Further facts ("routines are expanded where they are called").
    pub notes: Vec<String>,
    /// What the check measured, typed (kinematic checks); `None` for problems a message says all
    /// of.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub data: Option<Data>,
}

impl Diagnostic {
    /// A diagnostic with no place yet.
    pub fn new(code: Code, message: impl Into<String>) -> Diagnostic {
        Diagnostic {
            code,
            message: message.into(),
            primary: None,
            secondary: Vec::new(),
            help: None,
            notes: Vec::new(),
            data: None,
        }
    }

    /// Sets the primary label.
    pub fn with_primary(mut self, file: FileId, span: Span, label: impl Into<String>) -> Diagnostic {
        self.primary = Some(Label { file, span, message: label.into() });
        self
    }

    /// Adds a secondary label.
    pub fn with_secondary(mut self, file: FileId, span: Span, label: impl Into<String>) -> Diagnostic {
        self.secondary.push(Label { file, span, message: label.into() });
        self
    }

    /// Sets the help text.
    pub fn with_help(mut self, help: impl Into<String>) -> Diagnostic {
        self.help = Some(help.into());
        self
    }

    /// Adds a note.
    pub fn with_note(mut self, note: impl Into<String>) -> Diagnostic {
        self.notes.push(note.into());
        self
    }

    /// Attaches the measured facts.
    pub fn with_data(mut self, data: Data) -> Diagnostic {
        self.data = Some(data);
        self
    }

    /// The code's severity.
    pub fn severity(&self) -> Severity {
        self.code.severity()
    }

    /// Whether this is an error (not a warning).
    pub fn is_error(&self) -> bool {
        self.severity() == Severity::Error
    }
}

/// Sorts diagnostics by file name, position and code, and drops exact duplicates (a routine
/// called twice with the same problem and the same call site). Diagnostics without a place go last.
pub fn sort_diagnostics(diagnostics: &mut Vec<Diagnostic>, sources: &SourceMap) {
    diagnostics.sort_by(|a, b| {
        let key = |d: &Diagnostic| {
            let place = d.primary.as_ref().map(|l| {
                let name = sources.get(l.file).map(|f| f.name().to_string()).unwrap_or_default();
                (name, l.span.start, l.span.end)
            });
            (place.is_none(), place, d.code, d.message.clone())
        };
        key(a).cmp(&key(b))
    });
    diagnostics.dedup();
}

/// Counts of errors and warnings.
pub fn count(diagnostics: &[Diagnostic]) -> (usize, usize) {
    let errors = diagnostics.iter().filter(|d| d.is_error()).count();
    (errors, diagnostics.len() - errors)
}
