//! The kinematic checks of the motions and their diagnostics: at every waypoint collisions
//! (`E0403`), garment stretch (`E0310`), gripper clearance (`E0404`), joint limits (`W0401`) and
//! manipulability (`W0402`), collisions between waypoints, joint flips along lines (`E0402`) and
//! slides above the table (`E0405`).

use std::time::Instant;

use drape_core::Arm;
use drape_grammar::diagnostics::{Code, Contact, Data};
use drape_robot::Joints;

use super::sampling::{lerp_q, max_delta};
use super::trajectory::Knot;
use super::{Lowerer, fmt_cm};
use crate::ir::Vec3;
use crate::plan::{PerArm, Trajectory};

/// How a collision between two waypoints of a motion is placed in its message.
#[derive(Clone, Copy)]
pub(super) enum Between {
    /// "on the way to waypoint i": the waypoints of free-space motions are far apart.
    OnTheWay,
    /// "at waypoint i", like the waypoint's own problems: a straight line's are close together.
    AtWaypoint,
}

impl Lowerer<'_> {
    /// Whether a configuration collides (timed and counted).
    pub(super) fn collides(&mut self, q: &PerArm<Joints>) -> bool {
        let t = Instant::now();
        let c = self.target.collision.in_collision(&q.left, &q.right);
        self.stats.collision += t.elapsed().as_secs_f64();
        self.stats.collision_checks += 1;
        c
    }

    /// Distance between the two gripper frames.
    fn clearance(&self, q: &PerArm<Joints>) -> f64 {
        (self.tool_point(Arm::Left, &q.left) - self.tool_point(Arm::Right, &q.right)).norm()
    }

    /// Collision and clearance of one configuration; reports the first problem of the step.
    pub(super) fn check_collision(&mut self, q: &PerArm<Joints>, moving: &[Arm], at: &str) -> bool {
        let mut ok = true;
        if self.collides(q) {
            let t = Instant::now();
            let contacts = self.target.collision.colliding_pairs(&q.left, &q.right);
            self.stats.collision += t.elapsed().as_secs_f64();
            let list: Vec<String> = contacts
                .iter()
                .take(3)
                .map(|c| format!("{} <-> {} ({:.1} mm deep)", c.a, c.b, c.depth * 1e3))
                .collect();
            let arm = if moving.len() == 1 { Some(moving[0]) } else { None };
            self.report(
                Code::Collision,
                arm,
                format!("collision {at}: {}", list.join(", ")),
                "collides",
                "move the target away from the obstacle, approach from another side, or add a `move` around it",
                Data::Collision {
                    arm,
                    contacts: contacts
                        .iter()
                        .take(3)
                        .map(|c| Contact { a: c.a.to_string(), b: c.b.to_string(), depth_mm: c.depth * 1e3 })
                        .collect(),
                },
            );
            ok = false;
        }
        let d = self.clearance(q);
        // The garment's limit holds along the whole motion, not only at the designed poses the
        // front end checks (E0310): joint-space motions bow out between them.
        if let Some(limit) = self.stretch_limit
            && d > limit + 1e-3
        {
            self.report(
                Code::OverStretch,
                None,
                format!(
                    "the grippers come {:.1} cm apart {at}, more than the garment's max_stretch of {:.0} cm",
                    d * 100.0,
                    limit * 100.0
                ),
                "pulls the garment too far apart on the way",
                "keep the grippers closer, or add a waypoint (`via`) that keeps them together",
                Data::GripperSeparation { separation_mm: d * 1e3, limit_mm: limit * 1e3 },
            );
            ok = false;
        }
        if d < self.opts.gripper_clearance {
            self.report(
                Code::GrippersTooClose,
                None,
                format!(
                    "the grippers come {:.1} cm apart {at}, closer than the {:.0} cm clearance",
                    d * 100.0,
                    self.opts.gripper_clearance * 100.0
                ),
                "grippers too close",
                "keep the grippers further apart",
                Data::GripperSeparation { separation_mm: d * 1e3, limit_mm: self.opts.gripper_clearance * 1e3 },
            );
            ok = false;
        }
        ok
    }

    /// Limits and manipulability of the moving arms at a waypoint (warnings).
    pub(super) fn check_joints(&mut self, q: &PerArm<Joints>, moving: &[Arm], at: &str) {
        for &arm in moving {
            let chain = self.chain(arm);
            let joints = q.get(arm);
            let near = chain.near_limits(joints, self.opts.limit_margin);
            if let Some(n) = near.iter().min_by(|a, b| (a.value - a.limit).abs().total_cmp(&(b.value - b.limit).abs()))
            {
                self.report(
                    Code::NearJointLimit,
                    Some(arm),
                    format!(
                        "{} = {:.1} deg is {:.1} deg from its {} limit {:.1} deg {at}",
                        n.name,
                        n.value.to_degrees(),
                        (n.value - n.limit).abs().to_degrees(),
                        if n.upper { "upper" } else { "lower" },
                        n.limit.to_degrees()
                    ),
                    "a joint near its limit",
                    "move the target towards the middle of the arm's workspace, or change its orientation",
                    Data::NearJointLimit {
                        arm,
                        joint: n.name.to_string(),
                        value_deg: n.value.to_degrees(),
                        limit_deg: n.limit.to_degrees(),
                        upper: n.upper,
                    },
                );
            }
            let m = chain.manipulability(joints);
            if m < self.opts.min_manipulability {
                self.report(
                    Code::NearSingularity,
                    Some(arm),
                    format!(
                        "the {arm} arm's manipulability is {m:.4} {at} (below {}): close to a singularity",
                        self.opts.min_manipulability
                    ),
                    "near a singularity",
                    "keep the target a little closer to the shoulder",
                    Data::Manipulability { arm, value: m, minimum: self.opts.min_manipulability },
                );
            }
        }
    }

    /// Collision checks of the joint-space interpolation between two configurations.
    fn check_between(&mut self, a: &PerArm<Joints>, b: &PerArm<Joints>, moving: &[Arm], at: &str) -> bool {
        // Leaving a configuration that already collides (reported there) is its consequence.
        if self.collides(a) {
            return true;
        }
        let d = max_delta(&a.left, &b.left).0.max(max_delta(&a.right, &b.right).0);
        let n = (d / self.opts.collision_step).ceil() as usize;
        for k in 1..n {
            let u = k as f64 / n as f64;
            let q = PerArm { left: lerp_q(&a.left, &b.left, u), right: lerp_q(&a.right, &b.right, u) };
            if !self.check_collision(&q, moving, at) {
                return false;
            }
        }
        true
    }

    /// `E0402` when a joint of `arm` jumps more than `flip_threshold` between two samples of a
    /// straight line, `along` metres from its start; whether it did.
    pub(super) fn check_flip(&mut self, arm: Arm, from: &Joints, to: &Joints, what: &str, along: f64) -> bool {
        let (jump, j) = max_delta(from, to);
        if jump > self.opts.flip_threshold {
            let name = self.chain(arm).joint_names()[j].clone();
            self.report(
                Code::ConfigurationFlip,
                Some(arm),
                format!(
                    "the {arm} arm must flip during the {what}: {name} jumps {:.0} deg {:.0} mm along the line",
                    jump.to_degrees(),
                    along * 1e3
                ),
                "no continuous joint path along this line",
                "shorten the line, change the orientation so the wrist stays mid-range, or `move` the arm into a better configuration first",
                Data::ConfigurationFlip { arm, joint: name, jump_deg: jump.to_degrees(), along_mm: along * 1e3 },
            );
            true
        } else {
            false
        }
    }

    /// The checks of a motion at every waypoint after the first (where the arms already are):
    /// collisions and clearance there and on the joint-space way into it, then joint limits and
    /// manipulability.
    pub(super) fn check_waypoints(&mut self, knots: &[Knot], moving: &[Arm], what: &str, between: Between) {
        let n = knots.len() - 1;
        for i in 1..knots.len() {
            let at = format!("at waypoint {i} of {n} of the {what}");
            let (a, b) = (knots[i - 1].q, knots[i].q);
            if self.check_collision(&b, moving, &at) {
                let on_the_way = match between {
                    Between::OnTheWay => format!("on the way to waypoint {i} of {n} of the {what}"),
                    Between::AtWaypoint => at.clone(),
                };
                self.check_between(&a, &b, moving, &on_the_way);
            }
            self.check_joints(&b, moving, &at);
        }
    }

    /// Grippers over the table stay above its top; the slide ends over the table.
    pub(super) fn check_slide(&mut self, trajs: &[&Trajectory]) {
        let table = self.target.workcell.table.clone();
        let floor = table.top_z() + self.opts.table_clearance;
        let mut lowest: Option<(f64, Arm, Vec3)> = None;
        for t in trajs {
            for p in &t.points {
                for arm in Arm::BOTH {
                    if let Some(a) = p.arm(arm) {
                        let [x, y, z] = a.pose.position;
                        if table.contains_xy(x, y) && z < floor && lowest.is_none_or(|l| z < l.0) {
                            lowest = Some((z, arm, a.pose.position));
                        }
                    }
                }
            }
        }
        if let Some((z, arm, at)) = lowest {
            self.report(
                Code::SlideBelowTable,
                Some(arm),
                format!(
                    "the {arm} gripper slides {:.1} cm above the table top at {} (at least {:.0} cm needed)",
                    (z - table.top_z()) * 100.0,
                    fmt_cm(at),
                    self.opts.table_clearance * 100.0
                ),
                "too low over the table",
                "end the slide 1-2 cm above the top, e.g. `onto table.near_edge + (6 cm, 0, 2 cm)`",
                Data::TableClearance {
                    arm,
                    at_mm: at.map(|x| x * 1e3),
                    height_mm: Some((z - table.top_z()) * 1e3),
                    minimum_mm: self.opts.table_clearance * 1e3,
                },
            );
        }
        if let Some(last) = trajs.last().and_then(|t| t.points.last()) {
            for arm in Arm::BOTH {
                if let Some(a) = last.arm(arm) {
                    let [x, y, _] = a.pose.position;
                    if !table.contains_xy(x, y) {
                        self.report(
                            Code::SlideBelowTable,
                            Some(arm),
                            format!("the {arm} gripper ends the slide off the table, at {}", fmt_cm(a.pose.position)),
                            "the garment is not laid on the table",
                            "end the slide over the table top",
                            Data::TableClearance {
                                arm,
                                at_mm: a.pose.position.map(|x| x * 1e3),
                                height_mm: None,
                                minimum_mm: self.opts.table_clearance * 1e3,
                            },
                        );
                    }
                }
            }
        }
    }
}
