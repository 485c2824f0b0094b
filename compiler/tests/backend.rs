//! The back end on the repository's strategy library: every example compiles to a plan, and the
//! plans' joint waypoints reproduce the designed Cartesian targets through forward kinematics.

use std::path::{Path, PathBuf};

use drape_compiler::ir::{Action, Orientation};
use drape_compiler::plan::{self, Plan};
use drape_compiler::{Options, Target, compile};
use drape_core::Arm;
use drape_grammar::diagnostics::HumanRenderer;
use drape_robot::nalgebra::{UnitQuaternion, Vector3};

fn library() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../strategies")
}

fn compiled() -> drape_compiler::Compiled {
    let target = Target::load(&library().join("workcell.ron")).expect("the repository's workcell");
    compile(&[library()], &Options::default(), &target)
}

#[test]
fn every_example_strategy_compiles() {
    let c = compiled();
    let r = HumanRenderer::plain();
    let text: String = c.report.diagnostics.iter().map(|d| r.render(d, &c.report.sources)).collect();
    for d in &c.report.diagnostics {
        let loc = d.primary.as_ref().and_then(|p| c.report.sources.location(p.file, p.span));
        println!(
            "{} {}:{} {}",
            d.code.id(),
            loc.as_ref().map_or("", |l| l.file.as_str()),
            loc.as_ref().map_or(0, |l| l.line),
            d.message
        );
    }
    assert!(!c.report.has_errors(), "{text}");
    assert_eq!(c.plans.len(), c.report.strategies.len());
    assert!(c.plans.len() >= 5, "{} plans", c.plans.len());
    for p in &c.plans {
        println!(
            "{} {:.1} s, {} steps, {} slots",
            p.header.strategy,
            p.header.duration,
            p.steps.len(),
            p.fine_tune_slots.len()
        );
        assert!(p.header.duration > 0.0);
        let again = Plan::from_ron(&p.to_ron(), Path::new("x")).expect("round trip");
        assert_eq!(&again, p);
    }
    println!("{text}");
}

/// Every joint waypoint of every plan, through forward kinematics, lands on the pose the plan
/// says it was solved for, and the key targets are the strategy's designed points.
#[test]
fn plans_replay_through_fk_onto_their_targets() {
    let c = compiled();
    let target = Target::builtin();
    let mut checked = 0;
    for (plan, strategy) in c.plans.iter().zip(&c.report.strategies) {
        assert_eq!(plan.header.strategy, strategy.id);
        for (step, t) in plan.trajectories() {
            for p in &t.points {
                for arm in Arm::BOTH {
                    let Some(a) = p.arm(arm) else { continue };
                    let fk = target.robot.arm(arm).fk(&a.joints);
                    let goal = a.pose.to_isometry();
                    let dp = (fk.translation.vector - goal.translation.vector).norm();
                    assert!(dp <= 1e-4, "{} step {}: {arm} is {:.3} mm off", strategy.id, step.index, dp * 1e3);
                    let dr = fk.rotation.angle_to(&goal.rotation);
                    // Free-yaw targets store the solved rotation; fixed ones the designed quaternion.
                    assert!(
                        dr <= 0.1f64.to_radians() + 1e-9,
                        "{} step {}: {arm} {dr} rad off",
                        strategy.id,
                        step.index
                    );
                    checked += 1;
                }
            }
        }
        // The designed targets of the IR: each step's end poses are where its last waypoint goes.
        for (ir_step, step) in strategy.steps.iter().zip(&plan.steps) {
            let Some(last) = step.actions.iter().rev().find_map(|a| match a {
                plan::Action::Move(t) => t.points.last(),
                _ => None,
            }) else {
                continue;
            };
            for arm in Arm::BOTH {
                let Some(a) = last.arm(arm) else { continue };
                let designed = ir_step.after.get(arm).pose;
                let fk = target.robot.arm(arm).fk(&a.joints);
                let d = (fk.translation.vector - Vector3::from(designed.position)).norm();
                assert!(d <= 1e-4, "{} `{}`: {arm} ends {:.3} mm from its design", strategy.id, step.label, d * 1e3);
                match designed.orientation {
                    Orientation::Fixed { quaternion: [x, y, z, w] } => {
                        let q = UnitQuaternion::from_quaternion(drape_robot::nalgebra::Quaternion::new(w, x, y, z));
                        assert!(fk.rotation.angle_to(&q) <= 0.1f64.to_radians() + 1e-9);
                    }
                    Orientation::Axis { axis } => {
                        let z = fk.rotation * Vector3::z();
                        assert!(z.angle(&Vector3::from(axis)) <= 0.1f64.to_radians() + 1e-9);
                    }
                    Orientation::Free => {}
                }
            }
        }
        let _ = Action::Wait { seconds: 0.0 };
    }
    assert!(checked > 200, "only {checked} waypoints");
}

#[test]
fn stale_and_corrupt_plans_are_reported() {
    let dir = tempfile::tempdir().unwrap();
    // A private copy of the library, so that editing it does not race other tests.
    let lib = dir.path().join("lib");
    std::fs::create_dir_all(lib.join("towel")).unwrap();
    for f in ["common.drape", "workcell.ron", "towel/3.drape"] {
        std::fs::copy(library().join(f), lib.join(f)).unwrap();
    }
    let text = std::fs::read_to_string(library().join("workcell.ron"))
        .unwrap()
        .replace("../robot/baxter.ron", &library().join("../robot/baxter.ron").display().to_string());
    std::fs::write(lib.join("workcell.ron"), text).unwrap();
    let target = Target::load(&lib.join("workcell.ron")).unwrap();
    let c = compile(&[lib.join("towel/3.drape")], &Options::default(), &target);
    let plan = c.plans.first().expect("towel/3 compiles").clone();
    assert!(drape_compiler::check_plan_fresh(&plan, &target).is_ok());
    // The strategy (through an imported module) changes.
    let common = std::fs::read_to_string(lib.join("common.drape")).unwrap();
    std::fs::write(lib.join("common.drape"), common.replace("const clear = 5 cm", "const clear = 6 cm")).unwrap();
    let stale = drape_compiler::check_plan_fresh(&plan, &target).unwrap_err();
    assert_eq!(stale.what, "the strategy source");
    std::fs::write(lib.join("common.drape"), common).unwrap();
    assert!(drape_compiler::check_plan_fresh(&plan, &target).is_ok());
    // The workcell changes.
    let mut moved = target.workcell.clone();
    moved.table.top_center[2] -= 0.01;
    let other = Target::new(target.robot.clone(), moved, None);
    assert_eq!(drape_compiler::check_plan_fresh(&plan, &other).unwrap_err().what, "the workcell");
    // The robot changes.
    let robot = target.robot.with_tool_offset(0.12).unwrap();
    let other = Target::new(robot, target.workcell.clone(), None);
    assert_eq!(drape_compiler::check_plan_fresh(&plan, &other).unwrap_err().what, "the robot description");
    // A truncated plan file is corrupt, not stale.
    let path = dir.path().join(Plan::file_name(plan.header.strategy));
    plan.save(&path).unwrap();
    let ron = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, &ron[..ron.len() / 3]).unwrap();
    let err = Plan::load(&path).unwrap_err();
    assert!(matches!(err, plan::PlanError::Corrupt { .. }), "{err}");
    assert!(err.to_string().contains("recompile"));
}

/// The time parameterisation keeps every joint under its scaled velocity limit, and straight
/// lines under their Cartesian speed, between every pair of waypoints.
#[test]
fn plans_respect_the_velocity_limits() {
    let c = compiled();
    let target = Target::builtin();
    for plan in &c.plans {
        let scale = plan.header.timing.velocity_scale;
        let mut total = 0.0;
        for step in &plan.steps {
            assert!((step.start_time - total).abs() < 1e-9, "steps follow each other");
            total += step.duration;
        }
        assert!((plan.header.duration - total).abs() < 1e-9);
        for (step, t) in plan.trajectories() {
            for w in t.points.windows(2) {
                let dt = w[1].time - w[0].time;
                for arm in Arm::BOTH {
                    let (Some(a), Some(b)) = (w[0].arm(arm), w[1].arm(arm)) else { continue };
                    let limits = target.robot.arm(arm).velocity_limits();
                    for (j, limit) in limits.iter().enumerate() {
                        let dq = (b.joints[j] - a.joints[j]).abs();
                        // An average over the segment never exceeds the peak, which is bounded.
                        assert!(
                            dq <= limit * scale * dt + 1e-9,
                            "{} `{}`: {arm} joint {j} moves {dq} rad in {dt} s",
                            plan.header.strategy,
                            step.label
                        );
                    }
                    if t.motion == plan::Motion::Cartesian {
                        let d = (Vector3::from(b.pose.position) - Vector3::from(a.pose.position)).norm();
                        // The examples' lines run at 10 cm/s (the default) or slower.
                        assert!(d <= 0.1 * dt + 1e-9, "{} `{}`: {d} m in {dt} s", plan.header.strategy, step.label);
                    }
                }
            }
        }
    }
}

/// A slide with an orientation turns the grippers evenly on the way down: tilted forward where
/// it starts (where Baxter reaches further out that way), pointing down where it ends.
#[test]
fn a_turning_slide_turns_evenly_along_its_line() {
    let dir = tempfile::tempdir().unwrap();
    let lib = dir.path().join("lib");
    std::fs::create_dir_all(lib.join("towel")).unwrap();
    let workcell = std::fs::read_to_string(library().join("workcell.ron"))
        .unwrap()
        .replace("../robot/baxter.ron", &library().join("../robot/baxter.ron").display().to_string());
    std::fs::write(lib.join("workcell.ron"), workcell).unwrap();
    let strategy = "pose lift = (55 cm, 1 cm, 40 cm) pointing down
home left = (75 cm, 60 cm, 5 cm) pointing down
home right = (75 cm, -60 cm, 5 cm) pointing down

strategy towel/3 {
    start right holds at lift
    grasp left at right + (0, 10 cm, -40 cm) pointing right
    move left to (65 cm, 28 cm, 45 cm) pointing (3, 0, -4), right to (65 cm, -17 cm, 45 cm) pointing (3, 0, -4)
    move both by (28 cm, 5 cm, -5 cm)
    slide onto table.near_edge + (7 cm, 0, 3 cm) pointing down advance 61 cm
    release both
}
";
    std::fs::write(lib.join("towel/3.drape"), strategy).unwrap();
    let target = Target::load(&lib.join("workcell.ron")).unwrap();
    let c = compile(std::slice::from_ref(&lib), &Options::default(), &target);
    assert!(!c.report.has_errors(), "{:?}", c.report.diagnostics);
    let plan = c.plans.first().expect("a plan");
    let slide = plan.steps.iter().find(|s| s.kind == plan::StepKind::Slide).expect("a slide step");
    let down_line: Vec<&plan::Trajectory> = slide
        .actions
        .iter()
        .filter_map(|a| match a {
            plan::Action::Move(t) => Some(t),
            _ => None,
        })
        .collect();
    let t = down_line.last().expect("the slide's second phase");
    let tilt: f64 = Vector3::new(3.0, 0.0, -4.0).normalize().angle(&-Vector3::z());
    for arm in Arm::BOTH {
        let points: Vec<&plan::ArmPoint> = t.points.iter().filter_map(|p| p.arm(arm)).collect();
        let first: Vector3<f64> = Vector3::from(points[0].pose.position);
        let last: Vector3<f64> = Vector3::from(points.last().unwrap().pose.position);
        let length = (last - first).norm();
        assert!(length > 0.8, "{arm}: the line down is {length} m");
        let mut previous: f64 = f64::INFINITY;
        for p in &points {
            let fk = target.robot.arm(arm).fk(&p.joints);
            let angle: f64 = (fk.rotation * Vector3::z()).angle(&-Vector3::z());
            let along: f64 = (Vector3::from(p.pose.position) - first).norm() / length;
            assert!(
                (angle - (1.0 - along) * tilt).abs() < 1f64.to_radians(),
                "{arm} at {along:.2} of the line: {:.1} deg from down, not {:.1}",
                angle.to_degrees(),
                ((1.0 - along) * tilt).to_degrees()
            );
            assert!(angle <= previous + 1e-6, "{arm} turns back");
            previous = angle;
        }
        assert!(previous < 0.1f64.to_radians(), "{arm} ends pointing down");
    }
}
