//! What the simulation carries from statement to statement (each gripper's designed pose and
//! holding state, the routine calls it is inside, the steps so far) and the rules every statement
//! kind shares.

use drape_core::Arm;
use drape_grammar::Span;
use drape_grammar::ast::Arms;
use drape_grammar::diagnostics::{Code, Data, Diagnostic, FileId};
use drape_robot::Table;

use crate::front::db::{Db, DeclId};
use crate::front::eval::{Ev, Fail, Memo, no_home, round3};
use crate::geometry::{norm, sub};
use crate::ir::{Action, ArmPose, ArmState, Orientation, PerArm, SourceRef, Step, Vec3};

/// Where an arm's holding state began, for secondary labels.
#[derive(Debug, Clone)]
pub(super) struct Origin {
    pub(super) at: SourceRef,
    pub(super) what: String,
}

#[derive(Debug, Clone)]
pub(super) struct Sim {
    pub(super) pos: PerArm<Option<Vec3>>,
    pub(super) orient: PerArm<Orientation>,
    pub(super) holding: PerArm<bool>,
    pub(super) origin: PerArm<Origin>,
}

pub(super) struct Lowerer<'a> {
    pub(super) db: &'a mut Db,
    pub(super) memo: &'a mut Memo,
    pub(super) table: Table,
    /// `None` while checking a routine on its own (types only).
    pub(super) sim: Option<Sim>,
    /// max_stretch, the garment block's file and the field's span.
    pub(super) max_stretch: Option<(f64, FileId, Span)>,
    /// The garment block's release_height, its file and the field's span.
    pub(super) release_height: Option<(f64, FileId, Span)>,
    pub(super) shape: Option<drape_core::Shape>,
    pub(super) steps: Vec<Step>,
    pub(super) calls: Vec<SourceRef>,
    pub(super) routines: Vec<DeclId>,
    /// Every value of every step is known, so the IR can be built.
    pub(super) complete: bool,
    pub(super) stretch_warned: bool,
}

pub(super) fn arms_of(a: Arms) -> Vec<Arm> {
    match a {
        Arms::One(a) => vec![a.arm()],
        Arms::Both => vec![Arm::Left, Arm::Right],
    }
}

pub(super) fn both<T: Copy>(v: T) -> PerArm<T> {
    PerArm { left: v, right: v }
}

pub(super) fn fmt_point(p: Vec3) -> String {
    format!("({}, {}, {}) m", round3(p[0]), round3(p[1]), round3(p[2]))
}

impl<'a> Lowerer<'a> {
    pub(super) fn new(db: &'a mut Db, memo: &'a mut Memo, table: Table) -> Lowerer<'a> {
        Lowerer {
            db,
            memo,
            table,
            sim: None,
            max_stretch: None,
            release_height: None,
            shape: None,
            steps: Vec::new(),
            calls: Vec::new(),
            routines: Vec::new(),
            complete: true,
            stretch_warned: false,
        }
    }

    /// Adds the routine call sites (innermost last) as secondary labels.
    pub(super) fn in_context(&self, mut d: Diagnostic) -> Diagnostic {
        for (i, call) in self.calls.iter().enumerate().rev() {
            let label = if i + 1 == self.calls.len() { "in the routine called here" } else { "called from here" };
            d = d.with_secondary(call.file, call.span, label);
        }
        d
    }

    pub(super) fn rule(&mut self, d: Diagnostic) {
        let d = self.in_context(d);
        self.db.report(d);
        self.complete = false;
    }

    /// Reports a broken rule after which the lowered strategy is still whole (a release too high,
    /// a stretch too far): it is never planned, but its kinematic checks still run, so that one
    /// `drape check` shows every problem.
    pub(super) fn rule_kept_whole(&mut self, d: Diagnostic) {
        let d = self.in_context(d);
        self.db.report(d);
    }

    /// Reports a missing `home` found while evaluating silently.
    pub(super) fn handle<T>(&mut self, r: Ev<T>, file: FileId, span: Span, report: bool) -> Option<T> {
        match r {
            Ok(v) => Some(v),
            Err(Fail::NoHome(arm)) => {
                if report {
                    let d = no_home(self.db, file, arm, span);
                    self.db.report(d);
                }
                self.complete = false;
                None
            }
            Err(Fail::Bad) => {
                self.complete = false;
                None
            }
        }
    }

    pub(super) fn source(file: FileId, span: Span) -> SourceRef {
        SourceRef { file, span }
    }

    pub(super) fn push_step(&mut self, action: Option<Action>, file: FileId, span: Span) {
        let (Some(action), Some(sim)) = (action, &self.sim) else {
            self.complete = false;
            return;
        };
        let mut after =
            both(ArmState { pose: ArmPose { position: [0.0; 3], orientation: Orientation::Free }, holding: false });
        for arm in Arm::BOTH {
            let Some(p) = *sim.pos.get(arm) else {
                self.complete = false;
                return;
            };
            *after.get_mut(arm) = ArmState {
                pose: ArmPose { position: p, orientation: *sim.orient.get(arm) },
                holding: *sim.holding.get(arm),
            };
        }
        self.steps.push(Step { action, source: Self::source(file, span), called_from: self.calls.clone(), after });
    }

    /// The distance between the grippers, when both are known.
    pub(super) fn separation(&self) -> Option<f64> {
        let sim = self.sim.as_ref()?;
        Some(norm(sub(sim.pos.left?, sim.pos.right?)))
    }

    /// The over-stretch rule, after a step that moves arms while both hold: reported where the
    /// distance grows past the garment's limit (not again at later steps that keep it).
    pub(super) fn check_stretch(&mut self, file: FileId, span: Span, before: Option<f64>) {
        let Some(sim) = &self.sim else { return };
        if !(sim.holding.left && sim.holding.right) {
            return;
        }
        let (Some(d), Some((max, gfile, gspan))) = (self.separation(), self.max_stretch) else {
            return;
        };
        let grew = before.is_none_or(|b| d > b + 1e-9);
        if d > max + 1e-9 && grew {
            let shape = self.shape.map(|s| s.to_string()).unwrap_or_default();
            self.rule_kept_whole(
                Diagnostic::new(
                    Code::OverStretch,
                    format!(
                        "the grippers end {} m apart, more than the {shape}'s max_stretch of {} m",
                        round3(d),
                        round3(max)
                    ),
                )
                .with_primary(file, span, "pulls the garment too far apart")
                .with_secondary(gfile, gspan, "the limit is set here")
                .with_help("stretch less (the distance between the grippers counts, in every direction)")
                .with_data(Data::GripperSeparation { separation_mm: d * 1e3, limit_mm: max * 1e3 }),
            );
        }
    }

    /// After a statement that could not be evaluated, the arms it moves are somewhere unknown:
    /// later position checks on them are skipped rather than reported from a stale position.
    pub(super) fn poison(&mut self, arms: &[Arm]) {
        self.complete = false;
        if let Some(sim) = &mut self.sim {
            for a in arms {
                *sim.pos.get_mut(*a) = None;
            }
        }
    }

    pub(super) fn origin_label(&self, arm: Arm) -> Option<(SourceRef, String)> {
        self.sim.as_ref().map(|s| {
            let o = s.origin.get(arm);
            (o.at, o.what.clone())
        })
    }
}
