//! Diagnostics of the back end: at most one per code and arm in each step, at the statement and
//! the routine calls that led to it; an error keeps the strategy from being planned.

use drape_core::Arm;
use drape_grammar::diagnostics::{Code, Data, Diagnostic};

use super::Lowerer;
use crate::ir::{SourceRef, Vec3};

/// A position in centimetres for messages, e.g. `(55 cm, 0, 40 cm)`.
pub(crate) fn fmt_cm(v: Vec3) -> String {
    let c = |x: f64| {
        let r = (x * 1000.0).round() / 10.0;
        if r == 0.0 { "0".to_string() } else { format!("{r} cm") }
    };
    format!("({}, {}, {})", c(v[0]), c(v[1]), c(v[2]))
}

impl Lowerer<'_> {
    /// Reports a diagnostic at `src` (a statement and the routine calls that led to it) with what
    /// the check measured, once per code and arm in a step; an error marks the strategy failed.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn report_at(
        &mut self,
        src: &(SourceRef, Vec<SourceRef>),
        code: Code,
        arm: Option<Arm>,
        message: String,
        label: &str,
        help: &str,
        data: Data,
    ) {
        if !self.reported.insert((code, arm)) {
            return;
        }
        let mut d =
            Diagnostic::new(code, message).with_primary(src.0.file, src.0.span, label).with_help(help).with_data(data);
        for call in src.1.iter().rev() {
            d = d.with_secondary(call.file, call.span, "in the routine called here");
        }
        if d.is_error() {
            self.failed = true;
        }
        self.diags.push(d);
    }

    /// Reports a diagnostic at the current statement (see `report_at`).
    pub(super) fn report(
        &mut self,
        code: Code,
        arm: Option<Arm>,
        message: String,
        label: &str,
        help: &str,
        data: Data,
    ) {
        let src = self.src.clone();
        self.report_at(&src, code, arm, message, label, help, data);
    }
}
