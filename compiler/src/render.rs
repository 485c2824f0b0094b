//! A plan as an SVG picture: a top view (looking down, the robot at the bottom) and a side view
//! (looking from the robot's right) of both grippers' paths, the table, the fine-tune envelopes
//! and numbered steps, for a person to look at before the robot moves.

use std::fmt::Write as _;

use drape_core::Arm;
use drape_robot::Workcell;

use crate::plan::{self, Envelope, Plan};

const W: f64 = 1320.0;
const H: f64 = 640.0;
const PANEL: f64 = 440.0;
/// Pixels per metre.
const SCALE: f64 = 300.0;

fn colour(arm: Arm) -> &'static str {
    match arm {
        Arm::Left => "#1f6fd1",
        Arm::Right => "#d1401f",
    }
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// Top view: base x points up the page, y to the left; the origin sits near the panel's bottom.
fn top(p: [f64; 3]) -> (f64, f64) {
    (20.0 + PANEL / 2.0 - p[1] * SCALE, 80.0 + PANEL - 40.0 - p[0] * SCALE)
}

/// Side view: x to the right, z up.
fn side(p: [f64; 3]) -> (f64, f64) {
    (20.0 + PANEL + 40.0 + 60.0 + p[0] * SCALE, 80.0 + PANEL * 0.55 - p[2] * SCALE)
}

/// The SVG of a plan in its workcell.
pub fn plan_svg(plan: &Plan, cell: &Workcell) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(s, r#"<rect width="{W}" height="{H}" fill="white"/>"#);
    let h = &plan.header;
    let _ = writeln!(
        s,
        r#"<text x="20" y="28" font-size="18" font-weight="bold">{} — {:.1} s, {} steps, {} fine-tune slots</text>"#,
        esc(&h.strategy.to_string()),
        h.duration,
        plan.steps.len(),
        plan.fine_tune_slots.len()
    );
    let summary = h.description.lines().next().unwrap_or("");
    let _ = writeln!(s, r##"<text x="20" y="48" fill="#555">{}</text>"##, esc(summary));
    let _ = writeln!(
        s,
        r##"<text x="20" y="70">top view (x up, y left)</text><text x="{}" y="70">side view (x right, z up)</text>"##,
        20.0 + PANEL + 100.0
    );
    // Panels.
    for x0 in [20.0, 20.0 + PANEL + 100.0] {
        let _ = writeln!(s, r##"<rect x="{x0}" y="80" width="{PANEL}" height="{PANEL}" fill="none" stroke="#ccc"/>"##);
    }
    // Table.
    let t = &cell.table;
    let (x0, x1) = (t.near_edge_x(), t.far_edge_x());
    let (y0, y1) = (t.top_center[1] - t.size[1] / 2.0, t.top_center[1] + t.size[1] / 2.0);
    let (a, b) = (top([x1, y1, 0.0]), top([x0, y0, 0.0]));
    let _ = writeln!(
        s,
        r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="#efe6d6" stroke="#b59f7a"/>"##,
        a.0,
        a.1,
        b.0 - a.0,
        b.1 - a.1
    );
    let (a, b) = (side([x0, 0.0, t.top_z()]), side([x1, 0.0, t.top_z() - t.thickness]));
    let _ = writeln!(
        s,
        r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="#efe6d6" stroke="#b59f7a"/>"##,
        a.0,
        a.1,
        b.0 - a.0,
        b.1 - a.1
    );
    let near = top([x0, 0.0, 0.0]);
    let _ = writeln!(
        s,
        r##"<text x="{:.1}" y="{:.1}" fill="#8a7550">table (near edge)</text>"##,
        near.0 + 6.0,
        near.1 - 4.0
    );
    // The robot's base.
    for (view, p) in [(0, top([0.0; 3])), (1, side([0.0; 3]))] {
        let _ = writeln!(
            s,
            r##"<circle cx="{:.1}" cy="{:.1}" r="6" fill="#444"/><text x="{:.1}" y="{:.1}" fill="#444">{}</text>"##,
            p.0,
            p.1,
            p.0 + 8.0,
            p.1 + 14.0,
            if view == 0 { "base" } else { "base (z = 0)" }
        );
    }
    // Envelopes.
    for slot in &plan.fine_tune_slots {
        let c = slot.designed;
        match slot.envelope {
            Envelope::Sphere { radius } => {
                for p in [top(c), side(c)] {
                    let _ = writeln!(
                        s,
                        r##"<circle cx="{:.1}" cy="{:.1}" r="{:.1}" fill="#f5d90a33" stroke="#b89c00" stroke-dasharray="4 3"/>"##,
                        p.0,
                        p.1,
                        radius * SCALE
                    );
                }
            }
            Envelope::Box { half_extents: e } => {
                let rects = [
                    (top([c[0] + e[0], c[1] + e[1], 0.0]), 2.0 * e[1] * SCALE, 2.0 * e[0] * SCALE),
                    (side([c[0] - e[0], 0.0, c[2] + e[2]]), 2.0 * e[0] * SCALE, 2.0 * e[2] * SCALE),
                ];
                for (p, w, hh) in rects {
                    let _ = writeln!(
                        s,
                        r##"<rect x="{:.1}" y="{:.1}" width="{w:.1}" height="{hh:.1}" fill="#f5d90a33" stroke="#b89c00" stroke-dasharray="4 3"/>"##,
                        p.0, p.1
                    );
                }
            }
        }
    }
    // Paths, per arm, in plan order.
    for arm in Arm::BOTH {
        let mut pts = vec![plan.start.poses.get(arm).position];
        for (_, t) in plan.trajectories() {
            for p in &t.points {
                if let Some(a) = p.arm(arm) {
                    pts.push(a.pose.position);
                }
            }
        }
        for view in [top as fn([f64; 3]) -> (f64, f64), side] {
            let d: Vec<String> = pts.iter().map(|p| view(*p)).map(|(x, y)| format!("{x:.1},{y:.1}")).collect();
            let _ = writeln!(
                s,
                r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="1.6" stroke-opacity="0.85"/>"#,
                d.join(" "),
                colour(arm)
            );
            let (x, y) = view(pts[0]);
            let _ = writeln!(
                s,
                r#"<rect x="{:.1}" y="{:.1}" width="8" height="8" fill="{}"/>"#,
                x - 4.0,
                y - 4.0,
                colour(arm)
            );
        }
    }
    // Gripper commands and step numbers at the end of each step's motion.
    let mut pos = [plan.start.poses.left.position, plan.start.poses.right.position];
    let idx = |a: Arm| if a == Arm::Left { 0 } else { 1 };
    for step in &plan.steps {
        let mut moved: Vec<Arm> = Vec::new();
        for action in &step.actions {
            match action {
                plan::Action::Move(t) => {
                    if let Some(last) = t.points.last() {
                        for arm in Arm::BOTH {
                            if let Some(a) = last.arm(arm) {
                                pos[idx(arm)] = a.pose.position;
                                if !moved.contains(&arm) {
                                    moved.push(arm);
                                }
                            }
                        }
                    }
                }
                plan::Action::Gripper { arm, command } => {
                    let fill = if *command == plan::GripperCommand::Close { colour(*arm) } else { "white" };
                    for view in [top as fn([f64; 3]) -> (f64, f64), side] {
                        let (x, y) = view(pos[idx(*arm)]);
                        let _ = writeln!(
                            s,
                            r#"<circle cx="{x:.1}" cy="{y:.1}" r="5" fill="{fill}" stroke="{}" stroke-width="1.5"/>"#,
                            colour(*arm)
                        );
                    }
                }
                _ => {}
            }
        }
        for arm in moved {
            for view in [top as fn([f64; 3]) -> (f64, f64), side] {
                let (x, y) = view(pos[idx(arm)]);
                let _ = writeln!(
                    s,
                    r#"<text x="{:.1}" y="{:.1}" font-size="11" fill="{}">{}</text>"#,
                    x + 6.0,
                    y - 6.0,
                    colour(arm),
                    step.index + 1
                );
            }
        }
    }
    // Legend: the steps.
    let lx = 20.0 + 2.0 * PANEL + 120.0;
    let _ = writeln!(s, r#"<text x="{lx}" y="92" font-weight="bold">steps</text>"#);
    for (i, step) in plan.steps.iter().enumerate() {
        let mut label = step.label.clone();
        if label.chars().count() > 34 {
            label = label.chars().take(33).collect::<String>() + "…";
        }
        let _ = writeln!(
            s,
            r#"<text x="{lx}" y="{:.1}" font-size="11">{:>2}. {} ({:.1} s)</text>"#,
            110.0 + 15.0 * i as f64,
            i + 1,
            esc(&label),
            step.duration
        );
    }
    let ly = H - 30.0;
    let _ = writeln!(
        s,
        r##"<text x="20" y="{ly}"><tspan fill="{}">■ left gripper</tspan>   <tspan fill="{}">■ right gripper</tspan>   ● close   ○ open   dashed: fine-tune envelope   squares: start</text>"##,
        colour(Arm::Left),
        colour(Arm::Right)
    );
    s.push_str("</svg>\n");
    s
}
