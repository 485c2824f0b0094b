//! The strategy library's flattening on the simulated robot, end to end: a compiled library plan,
//! the real cloth solver, the feature grasps measured on the rendered point cloud. What the grippers
//! really caught is the simulator's ground truth.

use std::path::Path;

use drape_compiler::Target;
use drape_compiler::plan::{GripperCommand, Trajectory};
use drape_core::{Arm, Configuration, Shape, StrategyId};
use drape_robot::CameraRole;
use drape_runtime::sim::{GraspTruth, SimBackend, SimScene, prepare};
use drape_runtime::{
    BackendError, CameraFrame, Executor, ExecutorOptions, GripperState, Library, Outcome, RobotBackend, RobotState,
    Tolerances, TraceWriter,
};

/// The simulated robot, with every gripper command it was sent.
struct Recorded {
    sim: SimBackend,
    /// One entry per command: the arms it went to in one control step, and what it was.
    gripper_commands: Vec<(Vec<Arm>, GripperCommand)>,
}

impl RobotBackend for Recorded {
    fn name(&self) -> &'static str {
        self.sim.name()
    }
    fn state(&mut self) -> Result<RobotState, BackendError> {
        self.sim.state()
    }
    fn follow(&mut self, t: &Trajectory, tol: &Tolerances) -> Result<RobotState, BackendError> {
        self.sim.follow(t, tol)
    }
    fn gripper(&mut self, arm: Arm, c: GripperCommand, tol: &Tolerances) -> Result<GripperState, BackendError> {
        self.gripper_commands.push((vec![arm], c));
        self.sim.gripper(arm, c, tol)
    }
    fn grippers(
        &mut self,
        arms: &[Arm],
        c: GripperCommand,
        tol: &Tolerances,
    ) -> Result<Vec<GripperState>, BackendError> {
        self.gripper_commands.push((arms.to_vec(), c));
        self.sim.grippers(arms, c, tol)
    }
    fn depth_frame(&mut self, camera: CameraRole) -> Result<CameraFrame, BackendError> {
        self.sim.depth_frame(camera)
    }
    fn hold(&mut self) -> Result<(), BackendError> {
        self.sim.hold()
    }
    fn step_finished(&mut self, step: usize, label: &str) {
        self.sim.step_finished(step, label)
    }
}

/// The flat garment's corners that share an edge with the corner nearest `flat`.
fn adjacent_corners(flat: [f64; 2], size: [f64; 2]) -> Vec<[f64; 2]> {
    let corners = [[0.0, 0.0], [size[0], 0.0], [0.0, size[1]], [size[0], size[1]]];
    let d = |c: &[f64; 2]| (c[0] - flat[0]).hypot(c[1] - flat[1]);
    let held = corners.iter().min_by(|a, b| d(a).total_cmp(&d(b))).copied().unwrap_or_default();
    corners.into_iter().filter(|c| (c[0] == held[0]) != (c[1] == held[1])).collect()
}

/// Towel #4 (30 x 50 cm) lifted by configuration 6: the library's `flatten` regrasps the lowest
/// point and the far end of the lowest edge, both measured on the simulated depth camera's cloud,
/// and lays the garment down along that edge with both grippers opening together.
/// The repository's library compiled against its workcell, and the simulated robot at the start
/// of towel/`configuration` with `garment` lifted by that configuration's segment.
struct Setup {
    target: Target,
    library: Library,
    id: StrategyId,
    sim: SimBackend,
    /// Coverage of the crumpled garment before the lift.
    before: f64,
    /// The garment's flat size, metres.
    size: [f64; 2],
}

fn towel_run(configuration: u8, garment: drape_sim::GarmentRef, seed: u64) -> Setup {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../strategies");
    let target = Target::load(&dir.join("workcell.ron")).unwrap();
    let (library, _) = Library::compile(std::slice::from_ref(&dir), &target);
    let id = StrategyId { shape: Shape::Towel, configuration: Configuration::new(configuration).unwrap() };
    let plan = library.get(id).unwrap_or_else(|| panic!("{id} is in the library and passes its checks"));
    let scene = SimScene { shape: Shape::Towel, garment, configuration: id.configuration, seed, lift_arm: Arm::Right };
    let opts = drape_runtime::run::RunOptions::default();
    let prepared = prepare(&scene, &target.workcell, &opts.scene).unwrap();
    let before = prepared.coverage_before.ratio;
    let size = prepared.world.garment().flat_size();
    let sim = SimBackend::new(
        prepared.world,
        target.robot.clone(),
        target.workcell.clone(),
        &plan.start,
        scene.seed,
        opts.start_settle,
    )
    .unwrap();
    Setup { target, library, id, sim, before, size }
}

#[test]
fn the_library_grasps_two_corners_of_one_edge_and_lays_the_towel_flat() {
    let Setup { target, library, id, sim, before, size } = towel_run(6, drape_sim::GarmentRef::Catalogue(4), 1);
    let plan = library.get(id).unwrap();
    let opts = drape_runtime::run::RunOptions::default();
    let mut robot = Recorded { sim, gripper_commands: Vec::new() };
    let tmp = tempfile::tempdir().unwrap();
    let mut trace = TraceWriter::create(&tmp.path().join("run.jsonl")).unwrap();
    let execution =
        Executor::new(plan, &target.robot, &target.workcell, ExecutorOptions::default()).run(&mut robot, &mut trace);
    assert!(matches!(execution.outcome, Outcome::Completed), "{:?}", execution.outcome);

    // The feature grasps: the lowest point is a corner, the far end of the lowest edge is a corner
    // next to it (they hold one edge), each within 2 cm.
    let caught: Vec<&GraspTruth> = robot.sim.grasp_truth().iter().collect();
    let by = |arm: Arm| caught.iter().rev().find(|g| g.arm == arm).copied().unwrap();
    let (lowest, edge_end) = (by(Arm::Left), by(Arm::Right));
    assert!(lowest.corner_distance <= 0.02, "{lowest}");
    assert!(edge_end.corner_distance <= 0.02, "{edge_end}");
    let next_to = adjacent_corners(lowest.flat, size)
        .iter()
        .map(|c| (c[0] - edge_end.flat[0]).hypot(c[1] - edge_end.flat[1]))
        .fold(f64::MAX, f64::min);
    assert!(next_to <= 0.02, "{edge_end} is not next to {lowest}");

    // `release both` is one command to both grippers, in one control step.
    let opened_together = robot
        .gripper_commands
        .iter()
        .filter(|(arms, c)| *c == GripperCommand::Open && arms.len() == 2 && arms.contains(&Arm::Left))
        .count();
    assert_eq!(opened_together, 1, "{:?}", robot.gripper_commands);

    robot.sim.settle(opts.end_settle).unwrap();
    let after = robot.sim.coverage().unwrap().ratio;
    assert!(robot.sim.dropped().is_none());
    assert!(after >= 0.90 && after > before + 0.4, "coverage {before:.3} -> {after:.3}");
}

/// A small towel (random garment 504, 30 x 45 cm; design data, seed below 1000) hanging from
/// towel/1's regrasped corner, with the robot left in the fine-tune's cloud (as before the robot
/// mask): the corner pick lands on the left gripper's forearm, so the run-time verification
/// refuses it (the right gripper would meet the left wrist); the far end of the other lower edge
/// is verified and grasped instead (traced), and the run completes. With the robot masked the
/// pick never lands there (0 such refusals in 200 towel runs, 8 in 60 before it); the fallback
/// stays for any corner the verification refuses.
#[test]
fn a_corner_that_cannot_be_grasped_gives_way_to_the_one_across_the_lowest_point() {
    let Setup { target, library, id, mut sim, .. } = towel_run(1, drape_sim::GarmentRef::Random(504), 100);
    let plan = library.get(id).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("run.jsonl");
    let mut trace = TraceWriter::create(&path).unwrap();
    let unmasked = ExecutorOptions {
        fine_tune: drape_runtime::finetune::FineTuneOptions { robot_margin: -1.0, ..Default::default() },
        ..ExecutorOptions::default()
    };
    let execution = Executor::new(plan, &target.robot, &target.workcell, unmasked).run(&mut sim, &mut trace);
    drop(trace);
    assert!(matches!(execution.outcome, Outcome::Completed), "{:?}", execution.outcome);
    let text = std::fs::read_to_string(&path).unwrap();
    let note = text.lines().find(|l| l.contains("cannot be grasped")).expect("the refused corner is traced");
    assert!(note.contains("collide") && note.contains("on the other side of the lowest point"), "{note}");
    // The grasp made is the one the note names, verified at run time.
    let edge_end = execution.corrections.iter().find(|c| c.slot == 1).expect("slot 1 was fine-tuned");
    let named = format!("({:.3}, {:.3}, {:.3})", edge_end.nearest[0], edge_end.nearest[1], edge_end.nearest[2]);
    assert!(note.contains(&format!("at {named}")), "{note} / {named}");
}
