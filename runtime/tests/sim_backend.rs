//! The `sim` backend: the camera calibration round trip, and a fine-tuned grasp that really
//! catches the simulated cloth (and one that misses it and stops).

mod support;

use drape_core::{Arm, Configuration, Shape};
use drape_robot::CameraRole;
use drape_robot::Joints;
use drape_runtime::finetune::{FineTuneOptions, NotGarment, garment_points, garment_points_in, point_cloud};
use drape_runtime::sim::{SimBackend, SimScene, prepare};
use drape_runtime::{Executor, ExecutorOptions, Outcome, RobotBackend, TraceWriter};
use drape_sim::scene::SceneOptions;
use support::Envelope;

fn towel(seed: u64) -> SimScene {
    SimScene {
        shape: Shape::Towel,
        garment: drape_sim::GarmentRef::Catalogue(1),
        configuration: Configuration::new(3).unwrap(),
        seed,
        lift_arm: Arm::Right,
    }
}

fn backend(seed: u64) -> (SimBackend, drape_robot::Robot, drape_robot::Workcell, drape_compiler::plan::PerArm<Joints>) {
    let (robot, cell) = support::robot_cell();
    let prepared = prepare(&towel(seed), &cell, &SceneOptions::default()).unwrap();
    assert!(prepared.caught > 0);
    // Held to the right of the middle, so that the left arm can come down onto the lowest point
    // without its forearm meeting the right gripper.
    let start = support::start_joints_holding(&robot, [0.55, -0.20, 0.45]);
    let plan_start = drape_compiler::plan::StartState {
        holding: Arm::Right,
        joints: start,
        poses: drape_compiler::plan::PerArm { left: drape_core::Pose::IDENTITY, right: drape_core::Pose::IDENTITY },
    };
    let b = SimBackend::new(prepared.world, robot.clone(), cell.clone(), &plan_start, seed, 1.0).unwrap();
    (b, robot, cell, start)
}

#[test]
fn the_depth_frame_back_projects_onto_the_simulated_cloth() {
    let (mut b, robot, cell, start) = backend(1);
    // The holding gripper is where forward kinematics puts the start joints.
    let fk = robot.arm(Arm::Right).fk(&start.right).translation.vector;
    let held = b.world().gripper_pose(Arm::Right).translation.vector;
    assert!((fk - held).norm() < 1e-9);
    let state = b.state().unwrap();
    assert!(state.grippers.right.gripping && !state.grippers.left.gripping);
    let lowest = b.world().lowest_vertex().1;
    let frame = b.depth_frame(CameraRole::Configuration).unwrap();
    let camera = cell.camera(CameraRole::Configuration).unwrap();
    let cloud = point_cloud(&frame, camera);
    let grippers = [fk.into()];
    let not = NotGarment { grippers: &grippers, robot: None, table_top: cell.table.top_z() };
    let garment = garment_points(&cloud, camera, lowest, not, &FineTuneOptions::default());
    assert!(garment.len() > 500, "{} of {} points", garment.len(), cloud.len());
    let d =
        garment.iter().map(|p| (0..3).map(|i| (p[i] - lowest[i]).powi(2)).sum::<f64>().sqrt()).fold(f64::MAX, f64::min);
    // The camera sees the front of the cloth; its lowest vertex is within the noise and a
    // cloth thickness of a seen point.
    assert!(d < 0.03, "the cloud's nearest point to the lowest vertex {lowest:?} is {d:.3} m away");
}

#[test]
fn a_fine_tuned_grasp_catches_the_cloth_and_releases_the_other_gripper() {
    let (mut b, robot, cell, start) = backend(1);
    let lowest = b.world().lowest_vertex().1;
    // Designed a few cm off the cloth near its lowest point, as a strategy's estimate would be
    // (8 cm above the lowest vertex, where the arm reaches it from the side).
    let designed = [lowest[0] - 0.04, lowest[1] + 0.03, lowest[2] + 0.08];
    // From the side, as the library's strategies grasp a hanging garment (from above, the left
    // forearm would hit the right gripper: the load-time verification refuses that plan).
    let plan = support::grasp_plan_from(
        &robot,
        start,
        designed,
        Envelope::Sphere { radius: 0.06 },
        [0.0, 0.0, 0.01],
        0.02,
        &support::Approach::from_the_left(),
    );
    let dir = tempfile::tempdir().unwrap();
    let mut trace = TraceWriter::create(&dir.path().join("t.jsonl")).unwrap();
    let verified = support::verified(plan.clone());
    let exec = Executor::new(&verified, &robot, &cell, ExecutorOptions::default()).run(&mut b, &mut trace);
    assert_eq!(exec.outcome, Outcome::Completed, "{exec:?}");
    let c = &exec.corrections[0];
    let moved = (0..3).map(|i| c.correction[i].powi(2)).sum::<f64>().sqrt();
    assert!(moved > 0.01, "{c:?}");
    // The left gripper caught cloth (the sim backend verifies every grasp: a close on nothing
    // aborts), the right let go; the plan ends by releasing the left too.
    assert!(b.world().held(Arm::Right).is_empty());
    assert!(b.world().held(Arm::Left).is_empty());
    assert!(exec.robot_time > 4.0, "{exec:?}");
}

#[test]
fn a_grasp_beside_the_cloth_catches_nothing_and_the_run_stops_holding() {
    let (mut b, robot, cell, start) = backend(2);
    let lowest = b.world().lowest_vertex().1;
    // 25 cm to the side, with no fine-tune correction allowed that far: the search finds
    // nothing and the run stops before the arm moves.
    let designed = [lowest[0], lowest[1] + 0.25, lowest[2]];
    let plan = support::grasp_plan(&robot, start, designed, Envelope::Sphere { radius: 0.02 }, [0.0; 3], 0.02);
    let dir = tempfile::tempdir().unwrap();
    let mut trace = TraceWriter::create(&dir.path().join("t.jsonl")).unwrap();
    let verified = support::verified(plan.clone());
    let exec = Executor::new(&verified, &robot, &cell, ExecutorOptions::default()).run(&mut b, &mut trace);
    let Outcome::Aborted { step: Some(0), reason } = &exec.outcome else { panic!("{exec:?}") };
    assert!(reason.contains("no garment point within") || reason.contains("outside the verified envelope"), "{reason}");
    assert_eq!(exec.trajectories_sent, 0);
    // The simulated robot refuses to move after hold().
    assert!(b.follow(&plan.steps[2].actions[1].clone().into_move(), &Default::default()).is_err());
}

trait IntoMove {
    fn into_move(self) -> drape_compiler::plan::Trajectory;
}

impl IntoMove for drape_compiler::plan::Action {
    fn into_move(self) -> drape_compiler::plan::Trajectory {
        match self {
            drape_compiler::plan::Action::Move(t) => t,
            other => panic!("not a move: {other:?}"),
        }
    }
}

/// A garment pushed off the table is reported as dropped (it lands on the floor, it does not fall
/// forever), and the run's pictures show every step.
#[test]
fn a_garment_pushed_off_the_table_is_reported_as_dropped() {
    use drape_runtime::Library;
    use drape_runtime::run::{Oracle, RunOptions, run_sim};
    let (robot, cell) = support::robot_cell();
    let plan = support::push_off_plan(&robot, support::start_joints(&robot));
    let (lib, _) = Library::from_plans([("p".into(), plan)], &support::target());
    let dir = tempfile::tempdir().unwrap();
    let opts = RunOptions { frames: true, ..RunOptions::default() };
    let trace = TraceWriter::create(&dir.path().join("t.jsonl")).unwrap();
    let r = run_sim(&towel(1), &lib, &robot, &cell, &mut Oracle, &opts, trace).unwrap();
    assert_eq!(r.report.outcome, "completed", "{r:?}");
    assert!(r.report.dropped, "{:?}", r.worst_placement);
    let d = r.dropped.unwrap();
    assert!(!d.held && d.below_table >= 0.2, "{d:?}");
    let worst = r.worst_placement.unwrap();
    assert!(worst.on_floor > 0.05, "the towel lies on the floor: {worst:?}");
    assert_eq!(r.report.garment.as_deref(), Some("#1"));
    let labels: Vec<&str> = r.frames.iter().map(|f| f.label.as_str()).collect();
    assert_eq!(
        labels,
        [
            "crumpled",
            "lifted",
            "start",
            "0 move right to beside the table",
            "1 release right",
            "2 wait 1.5 s",
            "settled"
        ]
    );
    // The trace says so too.
    let text = std::fs::read_to_string(dir.path().join("t.jsonl")).unwrap();
    assert!(text.contains("the garment was dropped"), "{text}");
}

/// A garment that stays on the table is not dropped.
#[test]
fn a_garment_held_over_the_table_is_not_dropped() {
    let (mut b, _, _, _) = backend(1);
    b.settle(0.5).unwrap();
    assert!(b.dropped().is_none(), "{:?}", b.worst_placement());
    assert!(b.world().floor().is_some());
}

/// The backend's scene as `camera` sees it without noise, with the renderer's own garment mask.
fn noise_free(b: &SimBackend, camera: &drape_robot::Camera) -> drape_sim::camera::DepthImage {
    let scene = drape_sim::camera::RenderScene::of_world(b.world());
    drape_sim::camera::render_seeded(&scene, camera, &drape_sim::camera::Noise::NONE, &mut drape_sim::seeded_rng(1))
}

#[test]
fn the_live_segmentation_finds_the_garment_the_renderer_sees() {
    // The mask drape computes on the robot, from depth and the holding gripper alone, against the
    // simulator's own garment mask of the same scene (noise-free, so that both see one image).
    let (b, robot, cell, start) = backend(2);
    let holder = robot.arm(Arm::Right).fk(&start.right).translation.vector;
    let placed = drape_robot::CollisionModel::with_workcell(&robot, &cell).robot_at(&start.left, &start.right);
    for role in [CameraRole::Shape, CameraRole::Configuration] {
        let camera = cell.camera(role).unwrap();
        let image = noise_free(&b, camera);
        let frame = drape_runtime::backend::CameraFrame {
            camera: role,
            time: 0.0,
            width: image.width,
            height: image.height,
            depth_mm: image.depth_mm.clone(),
        };
        let region = drape_runtime::models::HangingRegion {
            holder: [holder.x, holder.y, holder.z],
            table_top: cell.table.top_z(),
            robot: Some(&placed),
        };
        let mask = drape_runtime::models::hanging_mask(&frame, camera, &region);
        let truth: Vec<bool> = image.mask.iter().map(|&m| m > 0).collect();
        let both = mask.data.iter().zip(&truth).filter(|(a, b)| **a && **b).count();
        let either = mask.data.iter().zip(&truth).filter(|(a, b)| **a || **b).count();
        let iou = both as f64 / either.max(1) as f64;
        println!("{role:?}: {} garment pixels, intersection over union {iou:.3}", truth.iter().filter(|t| **t).count());
        assert!(truth.iter().filter(|t| **t).count() > 1000);
        assert!(iou > 0.9, "{role:?}: the live mask overlaps the garment's by {iou:.3}");
    }
}

#[test]
fn the_models_recognise_from_the_backend_cameras_frame_by_frame() {
    // The shipped models through the robot's path (`drape run --backend ros --perception
    // models`), on the simulator's backend: frames as the cameras send them, one latency each.
    let models = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models");
    let mut perceiver = drape_runtime::models::ModelPerceiver::load(&models, 1).unwrap();
    let (mut b, robot, cell, _) = backend(3);
    let gates = drape_runtime::Gates::default();
    let r = perceiver.recognise_live(&mut b, &robot, &cell, &gates, 12).unwrap();
    assert_eq!(r.arm, Arm::Right);
    assert!(!r.latency_ms.is_empty() && r.latency_ms.len() <= 12, "{} frames", r.latency_ms.len());
    assert!(r.latency_ms.iter().all(|l| l.is_finite() && *l > 0.0));
    assert_eq!(r.shape.frames, r.latency_ms.len(), "every frame read was voted on");
    assert!(r.summary().contains("frame to GSM vote"), "{}", r.summary());
    if let Some(s) = r.shape.shape {
        assert_eq!(r.configuration.restricted_to, gates.restrict_to_shape.then_some(s));
    }
    // A backend whose grippers hold nothing is not perceived: nothing to segment around.
    let (mut empty, ..) = backend(3);
    empty
        .gripper(Arm::Right, drape_compiler::plan::GripperCommand::Open, &drape_runtime::Tolerances::default())
        .unwrap();
    let e = perceiver.recognise_live(&mut empty, &robot, &cell, &gates, 12).unwrap_err();
    assert!(matches!(e, drape_runtime::models::PerceptionError::NotHeld), "{e}");
    assert!(e.to_string().contains("no gripper reports holding"), "{e}");
}

#[test]
fn the_fine_tune_cloud_leaves_out_the_robot_in_view() {
    // The renderer draws the holding gripper and the end of its forearm; a fine-tune that took
    // them for the garment would grasp at the robot's own wrist. With the robot's collision model
    // placed at its joints, the cloud keeps the garment and drops the robot.
    let (b, robot, cell, start) = backend(2);
    let holder: [f64; 3] = robot.arm(Arm::Right).fk(&start.right).translation.vector.into();
    let camera = cell.camera(CameraRole::Configuration).unwrap();
    let image = noise_free(&b, camera);
    let (mut garment, mut robot_points) = (Vec::new(), Vec::new());
    for v in 0..image.height {
        for u in 0..image.width {
            let k = (u + v * image.width) as usize;
            let d = image.depth_mm[k];
            let p = camera.unproject(u as f64, v as f64, d as f64 / 1000.0);
            let p = [p.x, p.y, p.z];
            if d > 0 && image.mask[k] > 0 {
                garment.push(p);
            } else if d > 0 && p[2] > cell.table.top_z() + 0.01 {
                // Neither the garment nor the table: the gripper and forearm the renderer drew.
                robot_points.push(p);
            }
        }
    }
    assert!(robot_points.len() > 200, "the robot is in view: {} points", robot_points.len());
    let model = drape_robot::CollisionModel::with_workcell(&robot, &cell);
    let placed = model.robot_at(&start.left, &start.right);
    let grippers = [holder];
    let opts = FineTuneOptions::default();
    let kept = |points: &[[f64; 3]], with_robot: bool| -> usize {
        let not =
            NotGarment { grippers: &grippers, robot: with_robot.then_some(&placed), table_top: cell.table.top_z() };
        let roi = [10.0; 3];
        garment_points_in(points, camera, points[0], roi, not, &FineTuneOptions { depth_band: 10.0, ..opts }).len()
    };
    let (robot_kept, robot_kept_before) = (kept(&robot_points, true), kept(&robot_points, false));
    let (garment_kept, garment_kept_before) = (kept(&garment, true), kept(&garment, false));
    println!(
        "robot points kept: {robot_kept} of {} ({robot_kept_before} with the gripper sphere alone); \
         garment points kept: {garment_kept} of {} ({garment_kept_before})",
        robot_points.len(),
        garment.len()
    );
    assert!(robot_kept_before > robot_points.len() / 2, "the gripper sphere alone keeps most of the forearm");
    assert!(robot_kept * 50 < robot_points.len(), "{robot_kept} robot points taken for the garment");
    assert!(garment_kept * 100 > garment_kept_before * 98, "the robot mask cut into the garment");
}
