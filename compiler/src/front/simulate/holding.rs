//! The statements that change what the grippers hold: `grasp` and `release`.

use drape_grammar::ast::{self, Arms, GraspClause};
use drape_grammar::diagnostics::{Code, Data, Diagnostic};
use drape_grammar::{Node, Span};

use super::state::{Lowerer, Origin, arms_of, fmt_point};
use crate::front::eval::{
    Cx, eval_direction, eval_pose, eval_positive, eval_tune_body, finish_tune, round3, warn_useless_max,
};
use crate::geometry::add_scaled;
use crate::ir::{Action, Approach, ArmPose, Grasp, Retreat, Vec3};
use crate::units::Kind;

/// The last gripper may open at most this far above the table top (and over it), unless the
/// shape's `garment` block gives its own `release_height`.
pub const RELEASE_HEIGHT: f64 = 0.05;

impl Lowerer<'_> {
    /// `grasp ARM at POSE [approach ...] [retreat ...] [fine_tune ...]`.
    pub(super) fn grasp(
        &mut self,
        cx: Cx,
        span: Span,
        before: Option<f64>,
        arm: &Node<ast::ArmName>,
        at: &Node<ast::PoseExpr>,
        clauses: &[Node<GraspClause>],
    ) {
        let (file, report) = (cx.file, cx.report);
        let a = arm.node.arm();
        let target = eval_pose(self.db, self.memo, cx.for_arm(a), at);
        let target = self.handle(target, file, at.span, report);
        let mut approach = None;
        let mut retreat = None;
        let mut fine_tune = None;
        let mut ok = true;
        for c in clauses {
            match &c.node {
                GraspClause::Approach { from, distance } => {
                    let d = eval_direction(self.db, self.memo, cx, from);
                    let l =
                        eval_positive(self.db, self.memo, cx, distance, Kind::Length, "the approach distance", false);
                    match (d, l) {
                        (Ok(d), Ok(l)) => approach = Some((d, l)),
                        _ => ok = false,
                    }
                }
                GraspClause::Retreat { direction, distance } => {
                    let d = eval_direction(self.db, self.memo, cx, direction);
                    let l =
                        eval_positive(self.db, self.memo, cx, distance, Kind::Length, "the retreat distance", false);
                    match (d, l) {
                        (Ok(d), Ok(l)) => retreat = Some((d, l)),
                        _ => ok = false,
                    }
                }
                GraspClause::FineTune(body) => {
                    let t = eval_tune_body(self.db, self.memo, cx, body);
                    match t.and_then(|t| {
                        if !body.clauses.is_empty() {
                            warn_useless_max(self.db, cx, &t, body.span);
                        }
                        finish_tune(self.db, cx, &t, body.span)
                    }) {
                        Ok(f) => fine_tune = Some(f),
                        Err(_) => ok = false,
                    }
                }
            }
        }
        if !ok {
            self.complete = false;
        }
        let Some(sim) = &mut self.sim else { return };
        let was_holding = *sim.holding.get(a);
        let orientation = target.and_then(|t| t.orientation).unwrap_or(*sim.orient.get(a));
        let target_pose = target.map(|t| ArmPose { position: t.position, orientation });
        if was_holding {
            let (at_ref, what) = self.origin_label(a).unwrap_or((Self::source(file, span), String::new()));
            self.rule(
                Diagnostic::new(Code::GraspWhileHolding, format!("{a} grasps while it already holds the garment"))
                    .with_primary(file, arm.span, format!("{a} is still closed on the garment"))
                    .with_secondary(at_ref.file, at_ref.span, what)
                    .with_help(format!("`release {a}` first, or grasp with {}", a.other())),
            );
        }
        let Some(sim) = &mut self.sim else { return };
        let action = target_pose.map(|t| {
            let approach = approach.map(|(from, distance)| Approach {
                from,
                distance,
                pre_grasp: add_scaled(t.position, from, distance),
            });
            let retreat = retreat.map(|(direction, distance)| Retreat {
                direction,
                distance,
                end: add_scaled(t.position, direction, distance),
            });
            Grasp { arm: a, target: t, approach, retreat, fine_tune }
        });
        *sim.pos.get_mut(a) = action.as_ref().map(|g| g.retreat.as_ref().map_or(g.target.position, |r| r.end));
        *sim.orient.get_mut(a) = orientation;
        *sim.holding.get_mut(a) = true;
        if !was_holding {
            *sim.origin.get_mut(a) = Origin { at: Self::source(file, span), what: format!("{a} grasped here") };
        }
        self.push_step(action.map(Action::Grasp), file, span);
        self.check_stretch(file, span, before);
    }

    /// `release ARM|both`: `E0306` when the last gripper opens off the table or too high.
    pub(super) fn release(&mut self, cx: Cx, span: Span, arms: &Node<Arms>) {
        let file = cx.file;
        let which = arms_of(arms.node);
        let Some(sim) = &self.sim else { return };
        let held_before = sim.holding.left || sim.holding.right;
        let mut released = Vec::new();
        for a in &which {
            let sim = self.sim.as_ref().map(|s| *s.holding.get(*a));
            if sim == Some(false) {
                let (at_ref, what) = self.origin_label(*a).unwrap_or((Self::source(file, span), String::new()));
                self.rule_kept_whole(
                    Diagnostic::new(Code::ReleaseWhileOpen, format!("{a} releases, but it holds nothing"))
                        .with_primary(file, arms.span, format!("{a} is already open"))
                        .with_secondary(at_ref.file, at_ref.span, what)
                        .with_help("release the arm that holds the garment, or remove this statement"),
                );
            } else {
                released.push(*a);
            }
        }
        let Some(sim) = &mut self.sim else { return };
        for a in &released {
            *sim.holding.get_mut(*a) = false;
            *sim.origin.get_mut(*a) = Origin { at: Self::source(file, span), what: format!("{a} released here") };
        }
        let held_after = sim.holding.left || sim.holding.right;
        if held_before && !held_after {
            for a in &released {
                let Some(p) = self.sim.as_ref().and_then(|s| *s.pos.get(*a)) else { continue };
                if let Some(problem) = self.off_table(p) {
                    let h = self.release_height();
                    let mut d = Diagnostic::new(
                        Code::GarmentDropped,
                        format!("the garment is dropped: {a}, the last gripper holding it, opens {problem}"),
                    )
                    .with_primary(file, span, format!("the garment falls from {}", fmt_point(p)))
                    .with_help(format!(
                        "lay the garment on the table first: `slide onto table.near_edge + (5 cm, 0, 2 cm)`, or move \
                         the gripper over the table to at most {} cm above its top (z <= {} m)",
                        round3(h * 100.0),
                        round3(self.table.top_z() + h)
                    ));
                    // Too high, not beside the table: say where the height comes from.
                    let over = self.table.contains_xy(p[0], p[1]);
                    d = d.with_data(Data::GarmentDropped {
                        arm: *a,
                        at_mm: p.map(|x| x * 1e3),
                        over_table: over,
                        height_mm: (p[2] - self.table.top_z()) * 1e3,
                        release_height_mm: h * 1e3,
                    });
                    d = match (self.release_height, self.shape) {
                        _ if !over => d,
                        (Some((_, gfile, gspan)), _) => {
                            d.with_secondary(gfile, gspan, "the release height is set here")
                        }
                        (None, Some(shape)) => d.with_note(format!(
                            "if the {shape} already lies on the table from higher up (it hangs lower than the \
                             gripper is high), say how high: `garment {shape} {{ release_height 10 cm }}`"
                        )),
                        (None, None) => d,
                    };
                    self.rule_kept_whole(d);
                }
            }
        }
        let action = (!released.is_empty()).then_some(Action::Release { arms: released });
        self.push_step(action, file, span);
    }

    fn off_table(&self, p: Vec3) -> Option<String> {
        let t = &self.table;
        if !t.contains_xy(p[0], p[1]) {
            return Some(format!("at {}, which is not over the table", fmt_point(p)));
        }
        let height = p[2] - t.top_z();
        (height > self.release_height() + 1e-9).then(|| format!("{} m above the table top", round3(height)))
    }

    /// How high above the table top the last gripper may open.
    fn release_height(&self) -> f64 {
        self.release_height.map_or(RELEASE_HEIGHT, |r| r.0)
    }
}
