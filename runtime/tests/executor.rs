//! The executor on an in-memory robot: fine-tuning inside and outside the envelope, the
//! thesis's rule, failures that hold and stop, the trace it leaves, and the binding gates.

mod support;

use drape_compiler::plan::{GripperCommand, PerArm, Plan, Trajectory};
use drape_core::{Arm, Configuration, Shape, StrategyId};
use drape_robot::Joints;
use drape_robot::nalgebra::Point3;
use drape_robot::{CameraRole, Robot, Workcell};
use drape_runtime::perception::{ConfigurationEvidence, ShapeEvidence, Source};
use drape_runtime::trace::{Record, read_trace};
use drape_runtime::{
    BackendError, CameraFrame, Execution, Executor, ExecutorOptions, Gates, GripperState, Library, Outcome, Refusal,
    RobotBackend, RobotState, Tolerances, TraceWriter, bind,
};
use support::Envelope;

/// A robot that does exactly what it is told, sees a garment at given points, and can be told
/// to fail.
struct Mock {
    workcell: Workcell,
    joints: PerArm<Joints>,
    grippers: PerArm<GripperState>,
    time: f64,
    garment: Vec<[f64; 3]>,
    catches: bool,
    tracking_error: f64,
    held: bool,
    sent: Vec<Trajectory>,
}

impl Mock {
    fn new(plan: &Plan, garment: Vec<[f64; 3]>) -> Mock {
        let open = GripperState { opening: 1.0, gripping: false, moving: false };
        let holding = GripperState { opening: 0.1, gripping: true, moving: false };
        Mock {
            workcell: Workcell::default_lab(),
            joints: plan.start.joints,
            grippers: PerArm { left: open, right: holding },
            time: 0.0,
            garment,
            catches: true,
            tracking_error: 0.0,
            held: false,
            sent: Vec::new(),
        }
    }
}

impl RobotBackend for Mock {
    fn name(&self) -> &'static str {
        "mock"
    }
    fn state(&mut self) -> Result<RobotState, BackendError> {
        Ok(RobotState { time: self.time, joints: self.joints, grippers: self.grippers })
    }
    fn follow(&mut self, t: &Trajectory, _: &Tolerances) -> Result<RobotState, BackendError> {
        assert!(!self.held, "nothing may be sent after hold()");
        self.sent.push(t.clone());
        let last = t.points.last().unwrap();
        for arm in t.arms() {
            let mut q = last.arm(arm).unwrap().joints;
            q[0] += self.tracking_error;
            *self.joints.get_mut(arm) = q;
        }
        self.time += t.duration();
        self.state()
    }
    fn gripper(&mut self, arm: Arm, c: GripperCommand, _: &Tolerances) -> Result<GripperState, BackendError> {
        let g = match c {
            GripperCommand::Close if self.catches => GripperState { opening: 0.1, gripping: true, moving: false },
            GripperCommand::Close => GripperState { opening: 0.0, gripping: false, moving: false },
            GripperCommand::Open => GripperState { opening: 1.0, gripping: false, moving: false },
        };
        *self.grippers.get_mut(arm) = g;
        self.time += 0.5;
        Ok(g)
    }
    fn depth_frame(&mut self, camera: CameraRole) -> Result<CameraFrame, BackendError> {
        let cam = self.workcell.camera(camera).unwrap();
        let (w, h) = (cam.intrinsics.width, cam.intrinsics.height);
        let mut depth = vec![0u16; (w * h) as usize];
        for p in &self.garment {
            if let Some((u, v, z)) = cam.project(&Point3::from(*p)) {
                let (u, v) = (u.round() as i64, v.round() as i64);
                if (0..w as i64).contains(&u) && (0..h as i64).contains(&v) {
                    depth[(u + v * w as i64) as usize] = (z * 1000.0).round() as u16;
                }
            }
        }
        Ok(CameraFrame { camera, time: self.time, width: w, height: h, depth_mm: depth })
    }
    fn hold(&mut self) -> Result<(), BackendError> {
        self.held = true;
        Ok(())
    }
}

/// A hanging "sheet" of points whose lowest point is `bottom`.
fn sheet(bottom: [f64; 3]) -> Vec<[f64; 3]> {
    let mut out = Vec::new();
    for i in 0..=30 {
        for j in 0..=40 {
            out.push([bottom[0], bottom[1] - 0.15 + 0.01 * i as f64, bottom[2] + 0.01 * j as f64]);
        }
    }
    out
}

const DESIGNED: [f64; 3] = [0.60, 0.30, -0.05];

fn setup(envelope: Envelope, offset: [f64; 3]) -> (Robot, Workcell, Plan) {
    let (robot, cell) = support::robot_cell();
    let start = support::start_joints(&robot);
    let plan = support::grasp_plan(&robot, start, DESIGNED, envelope, offset, 0.02);
    (robot, cell, plan)
}

fn run(plan: &Plan, robot: &Robot, cell: &Workcell, mock: &mut Mock) -> (Execution, Vec<Record>) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.jsonl");
    let mut trace = TraceWriter::create(&path).unwrap();
    let opts = ExecutorOptions::default();
    let verified = support::verified(plan.clone());
    let exec = Executor::new(&verified, robot, cell, opts).run(mock, &mut trace);
    // A run refused before its first record leaves an empty file, which is not a trace.
    let records = read_trace(&path).map(|t| t.lines.into_iter().map(|l| l.record).collect()).unwrap_or_default();
    (exec, records)
}

#[test]
fn a_correction_inside_the_envelope_is_applied_and_re_solved() {
    let (robot, cell, plan) = setup(Envelope::Sphere { radius: 0.06 }, [0.0; 3]);
    // The garment hangs 3 cm further from the robot than designed, its lower edge 2 cm above the
    // designed point: the nearest point is (+3 cm, 0, +2 cm) away.
    let bottom = [DESIGNED[0] + 0.03, DESIGNED[1], DESIGNED[2] + 0.02];
    let mut mock = Mock::new(&plan, sheet(bottom));
    let (exec, records) = run(&plan, &robot, &cell, &mut mock);
    assert_eq!(exec.outcome, Outcome::Completed, "{records:#?}");
    let c = &exec.corrections[0];
    let expected = [0.03, 0.0, 0.02];
    assert!((0..3).all(|i| (c.correction[i] - expected[i]).abs() < 0.006), "{c:?}");
    assert!(c.max_seed_distance < 0.35);
    assert!(c.inside_compiled_envelope);
    // The approach ends where the correction says: FK of the last joints sent.
    let approach = &mock.sent[1];
    let q = approach.points.last().unwrap().left.as_ref().unwrap().joints;
    let p = robot.arm(Arm::Left).fk(&q).translation.vector;
    for i in 0..3 {
        assert!((p[i] - c.corrected[i]).abs() < 1e-3, "axis {i}: {p:?} vs {:?}", c.corrected);
    }
    // The pre-grasp starts where the arm was (not shifted).
    assert_eq!(mock.sent[0].points[0].left.as_ref().unwrap().joints, plan.start.joints.left);
    let origins: Vec<String> = records
        .iter()
        .filter_map(|r| match r {
            Record::SentTrajectory { origin, .. } => Some(origin.clone()),
            _ => None,
        })
        .collect();
    assert_eq!(origins, ["fine_tune", "fine_tune", "hold", "plan"]);
    assert!(records.iter().any(|r| matches!(r, Record::FineTuned(_))));
}

#[test]
fn a_correction_outside_the_compiled_envelope_is_verified_at_run_time() {
    // Verified at compile time: 3 cm; the garment is 5 cm away (inside the 10 cm search).
    let (robot, cell, plan) = setup(Envelope::Sphere { radius: 0.03 }, [0.0; 3]);
    let bottom = [DESIGNED[0] + 0.05, DESIGNED[1], DESIGNED[2]];
    let mut mock = Mock::new(&plan, sheet(bottom));
    let (exec, records) = run(&plan, &robot, &cell, &mut mock);
    assert_eq!(exec.outcome, Outcome::Completed, "{records:#?}");
    let c = &exec.corrections[0];
    assert!(!c.inside_compiled_envelope && c.collision_checks > 0, "{c:?}");
    assert!((c.correction[0] - 0.05).abs() < 0.006, "{c:?}");
    // What was sent is where the correction says, within the IK tolerance.
    let q = mock.sent[1].points.last().unwrap().left.as_ref().unwrap().joints;
    let p = robot.arm(Arm::Left).fk(&q).translation.vector;
    assert!((0..3).all(|i| (p[i] - c.corrected[i]).abs() < 1e-3), "{p:?} vs {:?}", c.corrected);
}

#[test]
fn a_correction_that_fails_the_run_time_checks_is_refused_and_nothing_moves() {
    // A search region so large that the "garment" found is a patch 6 cm beside the right
    // gripper, 45 cm above the designed point: the shifted grasp would drive the left arm into
    // the robot's head and the grippers within their clearance; the run-time verification
    // refuses it before the arm moves.
    let (robot, cell, mut plan) = setup(Envelope::Sphere { radius: 0.03 }, [0.0; 3]);
    plan.fine_tune_slots[0].search = Envelope::Box { half_extents: [0.3, 0.3, 0.5] };
    plan.seal();
    let right = robot.arm(Arm::Right).fk(&plan.start.joints.right).translation.vector;
    let patch: Vec<[f64; 3]> = (0..5)
        .flat_map(|i| (0..5).map(move |j| [right.x + 0.002 * i as f64, right.y + 0.06, right.z - 0.002 * j as f64]))
        .collect();
    let mut mock = Mock::new(&plan, patch);
    let (exec, _) = run(&plan, &robot, &cell, &mut mock);
    let Outcome::Aborted { step, reason } = &exec.outcome else { panic!("{exec:?}") };
    assert_eq!(*step, Some(0));
    assert!(reason.contains("fails verification"), "{reason}");
    assert!(reason.contains("refused, nothing moved"), "{reason}");
    assert!(mock.held && mock.sent.is_empty());
}

#[test]
fn the_thesis_rule_is_a_box_envelope_with_an_offset() {
    // Nearest point, +5 cm offset in z, abort beyond 0.3 m on any axis.
    let slot = drape_compiler::plan::FineTuneSlot {
        id: 0,
        step: 0,
        arm: Arm::Left,
        designed: DESIGNED,
        feature: drape_compiler::plan::Feature::Nearest,
        search: Envelope::Sphere { radius: 0.5 },
        offset: [0.0, 0.0, 0.05],
        envelope: Envelope::Box { half_extents: [0.3, 0.3, 0.3] },
        verified: drape_compiler::plan::VerifiedEnvelope {
            resolution: 0.3,
            samples: vec![drape_compiler::plan::EnvelopeSample { correction: [0.0; 3], joints: vec![] }],
        },
        ramp: false,
    };
    let near = [[DESIGNED[0] + 0.25, DESIGNED[1], DESIGNED[2]], [DESIGNED[0] + 0.28, DESIGNED[1], DESIGNED[2]]];
    let (nearest, c) = drape_runtime::finetune::propose(&slot, &near, 2).unwrap();
    assert_eq!(nearest, near[0]);
    assert!((c[0] - 0.25).abs() < 1e-9 && (c[2] - 0.05).abs() < 1e-9);
    let far = [[DESIGNED[0], DESIGNED[1] - 0.31, DESIGNED[2]]];
    let e = drape_runtime::finetune::propose(&slot, &far, 1).unwrap_err();
    assert!(e.to_string().contains("outside the verified envelope"), "{e}");
    // The offset counts: 0.27 m down plus 0.05 m up is inside, 0.27 m up plus 0.05 m is not.
    assert!(drape_runtime::finetune::propose(&slot, &[[DESIGNED[0], DESIGNED[1], DESIGNED[2] - 0.27]], 1).is_ok());
    assert!(drape_runtime::finetune::propose(&slot, &[[DESIGNED[0], DESIGNED[1], DESIGNED[2] + 0.27]], 1).is_err());
    // Nothing within the search radius: stop, say so.
    let tight = drape_compiler::plan::FineTuneSlot { search: Envelope::Sphere { radius: 0.1 }, ..slot };
    let e = drape_runtime::finetune::propose(&tight, &near, 2).unwrap_err();
    assert!(e.to_string().contains("no garment point within"), "{e}");
}

#[test]
fn a_grasp_that_closes_on_nothing_holds_and_stops() {
    let (robot, cell, plan) = setup(Envelope::Sphere { radius: 0.06 }, [0.0; 3]);
    let mut mock = Mock::new(&plan, sheet([DESIGNED[0], DESIGNED[1], DESIGNED[2] - 0.01]));
    mock.catches = false;
    let (exec, records) = run(&plan, &robot, &cell, &mut mock);
    let Outcome::Aborted { step: Some(0), reason } = &exec.outcome else { panic!("{exec:?}") };
    assert!(reason.contains("closed on nothing"), "{reason}");
    assert!(mock.held);
    assert_eq!(mock.sent.len(), 2, "pre-grasp and approach only");
    assert!(!records.iter().any(|r| matches!(r, Record::SentGripper { arm: Arm::Right, .. })));
}

#[test]
fn a_robot_that_ends_off_target_holds_and_stops() {
    let (robot, cell, plan) = setup(Envelope::Sphere { radius: 0.06 }, [0.0; 3]);
    let mut mock = Mock::new(&plan, sheet([DESIGNED[0], DESIGNED[1], DESIGNED[2] - 0.01]));
    mock.tracking_error = 0.05;
    let (exec, _) = run(&plan, &robot, &cell, &mut mock);
    let Outcome::Aborted { reason, .. } = &exec.outcome else { panic!("{exec:?}") };
    assert!(reason.contains("from the trajectory's end"), "{reason}");
    assert!(mock.held && mock.sent.len() == 1);
}

#[test]
fn a_robot_away_from_the_start_is_refused() {
    let (robot, cell, plan) = setup(Envelope::Sphere { radius: 0.06 }, [0.0; 3]);
    let mut mock = Mock::new(&plan, vec![]);
    mock.joints.left[2] += 0.2;
    let (exec, _) = run(&plan, &robot, &cell, &mut mock);
    let Outcome::Aborted { step: None, reason } = &exec.outcome else { panic!("{exec:?}") };
    assert!(reason.contains("not at the plan's start"), "{reason}");
    assert!(mock.sent.is_empty());
}

fn towel3() -> StrategyId {
    StrategyId { shape: Shape::Towel, configuration: Configuration::new(3).unwrap() }
}

fn models_shape(shape: Option<Shape>, vote_share: f64) -> ShapeEvidence {
    ShapeEvidence { source: Source::Models, shape, vote_share, frames: 24 }
}

fn models_configuration(spread: &[(StrategyId, f64)]) -> ConfigurationEvidence {
    let mut probabilities = vec![0.0; 50];
    for (id, p) in spread {
        probabilities[id.class_index()] = *p;
    }
    ConfigurationEvidence { source: Source::Models, probabilities, restricted_to: None }
}

#[test]
fn gates_refuse_unknown_shapes_low_confidence_and_missing_strategies() {
    let (_, _, plan) = setup(Envelope::Sphere { radius: 0.02 }, [0.0; 3]);
    let (lib, report) = Library::from_plans([("p".into(), plan.clone())], &support::target());
    assert_eq!(report.loaded, [towel3()]);
    assert_eq!(report.missing.len(), 49);
    let gates = Gates::default();
    let sure = models_configuration(&[(towel3(), 0.9)]);
    let b = bind(&lib, &models_shape(Some(Shape::Towel), 0.9), &sure, &gates).unwrap();
    assert_eq!(b.strategy, towel3());
    assert_eq!(b.source, Source::Models);
    let e = bind(&lib, &models_shape(None, 0.0), &sure, &gates).unwrap_err();
    assert!(matches!(e, Refusal::UnknownShape { frames: 24 }), "{e}");
    let e = bind(&lib, &models_shape(Some(Shape::Towel), 0.6), &sure, &gates).unwrap_err();
    assert!(matches!(e, Refusal::LowVoteShare { .. }), "{e}");
    let towel5 = StrategyId { configuration: Configuration::new(5).unwrap(), ..towel3() };
    let unsure = models_configuration(&[
        (towel3(), 0.45),
        (towel5, 0.55 * 0.7),
        (StrategyId { shape: Shape::Jeans, ..towel3() }, 0.2),
    ]);
    let e = bind(&lib, &models_shape(Some(Shape::Towel), 0.9), &unsure, &Gates { restrict_to_shape: false, ..gates })
        .unwrap_err();
    assert!(matches!(e, Refusal::LowConfidence { .. }), "{e}");
    assert!(e.to_string().contains("nothing moved"));
    // Restricting to the shape renormalises over towel classes: 0.45 / (0.45 + 0.385) > 0.5.
    let e = bind(
        &lib,
        &models_shape(Some(Shape::Towel), 0.9),
        &unsure,
        &Gates { min_configuration_probability: 0.6, ..gates },
    );
    assert!(matches!(e, Err(Refusal::LowConfidence { .. })));
    let ok = bind(
        &lib,
        &models_shape(Some(Shape::Towel), 0.9),
        &unsure,
        &Gates { min_configuration_probability: 0.5, ..gates },
    );
    assert_eq!(ok.unwrap().strategy, towel3());
    // Unrestricted, KCNet's best may be another shape: refused, not guessed.
    let jeans = models_configuration(&[(StrategyId { shape: Shape::Jeans, ..towel3() }, 0.9), (towel3(), 0.1)]);
    let e = bind(&lib, &models_shape(Some(Shape::Towel), 0.9), &jeans, &Gates { restrict_to_shape: false, ..gates })
        .unwrap_err();
    assert!(matches!(e, Refusal::ShapeMismatch { .. }), "{e}");
    let e = bind(&lib, &models_shape(Some(Shape::Towel), 0.9), &models_configuration(&[(towel5, 1.0)]), &gates)
        .unwrap_err();
    assert!(matches!(e, Refusal::MissingStrategy { .. }), "{e}");
    // Malformed evidence.
    let mut nan = sure.clone();
    nan.probabilities[3] = f64::NAN;
    assert!(matches!(
        bind(&lib, &models_shape(Some(Shape::Towel), 0.9), &nan, &gates),
        Err(Refusal::BadConfiguration { .. })
    ));
    assert!(Gates { min_vote_share: 1.5, ..gates }.validate().is_err());
}

/// The same plan filed as every configuration of `shape` (the library's strategies are one
/// routine: their plans differ only in provenance).
fn one_plan_for_every_configuration(plan: &Plan, shape: Shape) -> Vec<(std::path::PathBuf, Plan)> {
    Configuration::all()
        .map(|configuration| {
            let mut p = plan.clone();
            p.header.strategy = StrategyId { shape, configuration };
            p.seal();
            (Plan::file_name(p.header.strategy).into(), p)
        })
        .collect()
}

#[test]
fn an_uncertain_configuration_binds_only_when_every_plan_it_leaves_open_moves_the_same() {
    let (_, _, plan) = setup(Envelope::Sphere { radius: 0.02 }, [0.0; 3]);
    let towel5 = StrategyId { configuration: Configuration::new(5).unwrap(), ..towel3() };
    // KCNet hesitates between two towel configurations: the gate fails at 0.55.
    let unsure = models_configuration(&[(towel3(), 0.45), (towel5, 0.55)]);
    let towel = models_shape(Some(Shape::Towel), 0.9);
    let (lib, report) = Library::from_plans(one_plan_for_every_configuration(&plan, Shape::Towel), &support::target());
    assert_eq!(report.loaded.len(), 10, "{report:?}");
    let gates = Gates { min_configuration_probability: 0.6, ..Gates::default() };
    let b = bind(&lib, &towel, &unsure, &gates).unwrap();
    assert_eq!(b.strategy, towel5);
    let e = b.equivalent.as_ref().expect("bound past the gate, and says so");
    assert_eq!(e.candidates, 10);
    assert!(e.gate.contains("probability 0.55 (gate 0.60)"), "{e}");
    assert!(e.to_string().ends_with("move the robot the same"), "{e}");
    // The operator can ask for the gate as it is.
    let exact = Gates { equivalent_plans: false, ..gates };
    assert!(matches!(bind(&lib, &towel, &unsure, &exact), Err(Refusal::LowConfidence { .. })));
    // A shape GarNet did not decide leaves all fifty pairs open: forty have no plan here.
    assert!(matches!(bind(&lib, &models_shape(None, 0.0), &unsure, &gates), Err(Refusal::UnknownShape { .. })));

    // One configuration's plan moves differently (another fine-tune offset): refused as before.
    let (_, _, other) = setup(Envelope::Sphere { radius: 0.02 }, [0.0, 0.0, 0.01]);
    let mut plans = one_plan_for_every_configuration(&plan, Shape::Towel);
    let mut different = other.clone();
    different.header.strategy = StrategyId { configuration: Configuration::new(8).unwrap(), ..towel3() };
    different.seal();
    plans[7] = (Plan::file_name(different.header.strategy).into(), different);
    let (lib, report) = Library::from_plans(plans, &support::target());
    assert_eq!(report.loaded.len(), 10, "{report:?}");
    assert!(matches!(bind(&lib, &towel, &unsure, &gates), Err(Refusal::LowConfidence { .. })));

    // Every pair of every shape moving the same: an undecided shape binds too.
    let all: Vec<_> = Shape::ALL.iter().flat_map(|s| one_plan_for_every_configuration(&plan, *s)).collect();
    let (lib, _) = Library::from_plans(all, &support::target());
    let b = bind(&lib, &models_shape(None, 0.0), &unsure, &gates).unwrap();
    assert_eq!(b.equivalent.as_ref().map(|e| e.candidates), Some(50));
    assert!(b.equivalent.unwrap().gate.starts_with("unknown shape"));
    // Nor does it need KCNet's evidence, which it has none of without a shape.
    let none = models_configuration(&[]);
    let b = bind(&lib, &models_shape(None, 0.0), &none, &gates).unwrap();
    assert_eq!((b.configuration_probability, b.equivalent.map(|e| e.candidates)), (0.0, Some(50)));
    // Malformed evidence binds nothing, however alike the plans.
    let mut nan = none;
    nan.probabilities[7] = f64::NAN;
    assert!(bind(&lib, &models_shape(None, 0.0), &nan, &gates).is_err());
}

#[test]
fn stale_and_corrupt_plans_are_refused_by_the_library() {
    let (_, _, plan) = setup(Envelope::Sphere { radius: 0.02 }, [0.0; 3]);
    let dir = tempfile::tempdir().unwrap();
    plan.save(&dir.path().join("towel-3.plan.ron")).unwrap();
    std::fs::write(dir.path().join("towel-4.plan.ron"), "(schema: 1, header: (").unwrap();
    let (lib, report) = Library::load_dir(dir.path(), &support::target()).unwrap();
    assert_eq!(lib.len(), 1);
    assert_eq!(report.rejected.len(), 1);
    assert!(report.rejected[0].reason.contains("corrupt"), "{report}");
    let mut other = support::target();
    other.robot_hash = "another robot".into();
    let (lib, report) = Library::load_dir(dir.path(), &other).unwrap();
    assert!(lib.is_empty());
    assert!(report.to_string().contains("E0505") && report.to_string().contains("robot description"), "{report}");
}
