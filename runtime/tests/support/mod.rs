//! Hand-built plans for the runtime's tests: real Baxter IK and FK, one fine-tuned grasp.
#![allow(dead_code)]

pub use drape_compiler::plan::Envelope;
use drape_compiler::plan::{
    Action, ArmPoint, EnvelopeSample, FineTuneSlot, GripperCommand, Hashes, Header, Motion, PLAN_SCHEMA, PerArm, Plan,
    SourceSpan, StartState, Step, StepKind, Trajectory, VerifiedEnvelope, Waypoint,
};
use drape_core::{Arm, Configuration, Pose, Shape, StrategyId};
use drape_robot::nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use drape_robot::{IkOptions, IkTarget, Robot, Workcell};
use drape_runtime::Fingerprint;

pub const ROBOT_HASH: &str = "robot-hash-of-the-tests";
pub const WORKCELL_HASH: &str = "workcell-hash-of-the-tests";

pub fn fingerprint() -> Fingerprint {
    Fingerprint { robot: ROBOT_HASH.into(), workcell: WORKCELL_HASH.into() }
}

pub fn robot_cell() -> (Robot, Workcell) {
    let cell = Workcell::default_lab();
    (Robot::for_workcell(&cell, None).unwrap(), cell)
}

/// Pointing down, fingers along base x (the simulator's holding orientation).
pub fn down(p: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(Vector3::from(p)), drape_sim::physics::hold_orientation())
}

/// The left grasps' orientation: from above the left side, pointing down and right at 45 degrees
/// (as the library's strategies grasp): under a garment held by the right gripper, an approach
/// from straight above would bring the forearm into the right gripper.
pub fn side(p: [f64; 3]) -> Isometry3<f64> {
    let q = drape_robot::nalgebra::UnitQuaternion::from_axis_angle(
        &drape_robot::nalgebra::Vector3::x_axis(),
        0.75 * std::f64::consts::PI,
    );
    Isometry3::from_parts(Translation3::from(Vector3::from(p)), q)
}

pub fn ik(robot: &Robot, arm: Arm, pose: &Isometry3<f64>, seed: &[f64; 7]) -> [f64; 7] {
    let opts = IkOptions { closest_to_seed: true, ..IkOptions::default() };
    robot.arm(arm).solve_ik(&IkTarget::full(*pose), seed, &opts).unwrap_or_else(|e| panic!("{e}")).joints
}

fn point(robot: &Robot, arm: Arm, q: [f64; 7]) -> ArmPoint {
    ArmPoint { joints: q, pose: Pose::from_isometry(&robot.arm(arm).fk(&q)) }
}

fn wp(time: f64, arm: Arm, p: ArmPoint) -> Waypoint {
    match arm {
        Arm::Left => Waypoint { time, left: Some(p), right: None },
        Arm::Right => Waypoint { time, left: None, right: Some(p) },
    }
}

fn step(index: usize, kind: StepKind, label: &str, actions: Vec<Action>) -> Step {
    let span = SourceSpan {
        file: "tests/hand-built.drape".into(),
        line: index as u32 + 1,
        column: 1,
        end_line: index as u32 + 1,
        end_column: 20,
        called_from: None,
    };
    Step { index, kind, label: label.into(), span, start_time: 0.0, duration: 0.0, actions }
}

/// Where each arm starts: the right holds the garment at the lift pose, the left waits beside
/// the table.
pub fn start_joints(robot: &Robot) -> PerArm<[f64; 7]> {
    start_joints_holding(robot, [0.55, 0.01, 0.40])
}

/// [`start_joints`] with the right arm holding at `hold` (pointing down).
pub fn start_joints_holding(robot: &Robot, hold: [f64; 3]) -> PerArm<[f64; 7]> {
    let left = ik(robot, Arm::Left, &down([0.60, 0.45, 0.10]), &robot.arm(Arm::Left).mid_range());
    // Collision-free, as a compiled plan's start is (the run-time checks of corrections see it).
    let (_, cell) = robot_cell();
    let model = drape_robot::CollisionModel::with_workcell(robot, &cell);
    let opts = IkOptions { closest_to_seed: true, ..IkOptions::default() };
    let right = model
        .solve_ik_collision_free(
            Arm::Right,
            &IkTarget::full(down(hold)),
            &robot.arm(Arm::Right).mid_range(),
            &left,
            &opts,
            50,
        )
        .unwrap_or_else(|e| panic!("{e}"))
        .joints;
    PerArm { left, right }
}

/// The left arm's waypoints for a grasp at `target`: from `from` to 10 cm above, then straight
/// down in `n` pieces (joints solved along the line, each seeded from the previous).
fn grasp_waypoints(robot: &Robot, from: [f64; 7], right: [f64; 7], target: [f64; 3], n: usize) -> Vec<[f64; 7]> {
    let at = side;
    let beside = [target[0], target[1] + 0.07, target[2] + 0.07];
    // Collision-free, as the compiler would solve it.
    let (_, cell) = robot_cell();
    let model = drape_robot::CollisionModel::with_workcell(robot, &cell);
    let opts = IkOptions { closest_to_seed: true, ..IkOptions::default() };
    let mut q = model
        .solve_ik_collision_free(Arm::Left, &IkTarget::full(at(beside)), &from, &right, &opts, 50)
        .unwrap_or_else(|e| panic!("{e}"))
        .joints;
    let mut out = vec![from, q];
    for k in 1..=n {
        let s = k as f64 / n as f64;
        let p = [target[0], beside[1] - 0.07 * s, beside[2] - 0.07 * s];
        q = ik(robot, Arm::Left, &at(p), &q);
        out.push(q);
    }
    out
}

/// A towel/3 plan: fine-tune slot 0 on a left grasp at `designed`, release the right gripper,
/// lift the left arm 10 cm. `envelope` and `offset` make the slot; the verified grid has spacing
/// `resolution`.
pub fn grasp_plan(
    robot: &Robot,
    start: PerArm<[f64; 7]>,
    designed: [f64; 3],
    envelope: Envelope,
    offset: [f64; 3],
    resolution: f64,
) -> Plan {
    let n = 4;
    let qs = grasp_waypoints(robot, start.left, start.right, designed, n);
    let pre = Trajectory {
        motion: Motion::Joint,
        fine_tune_slot: Some(0),
        points: vec![
            wp(0.0, Arm::Left, point(robot, Arm::Left, qs[0])),
            wp(2.0, Arm::Left, point(robot, Arm::Left, qs[1])),
        ],
    };
    let approach = Trajectory {
        motion: Motion::Cartesian,
        fine_tune_slot: Some(0),
        points: (1..qs.len()).map(|k| wp(0.25 * (k - 1) as f64, Arm::Left, point(robot, Arm::Left, qs[k]))).collect(),
    };
    let last = *qs.last().unwrap();
    let lifted = ik(robot, Arm::Left, &side([designed[0], designed[1] + 0.07, designed[2] + 0.10]), &last);
    let lift = Trajectory {
        motion: Motion::Cartesian,
        fine_tune_slot: None,
        points: vec![
            wp(0.0, Arm::Left, point(robot, Arm::Left, last)),
            wp(1.0, Arm::Left, point(robot, Arm::Left, lifted)),
        ],
    };
    // The verified grid: every waypoint but the first shifted and solved.
    let half = match envelope {
        Envelope::Sphere { radius } => [radius; 3],
        Envelope::Box { half_extents } => half_extents,
    };
    let axis = |h: f64| -> Vec<f64> {
        let m = (h / resolution).floor() as i64;
        (-m..=m).map(|i| i as f64 * resolution).collect()
    };
    // One entry per waypoint of the tagged trajectories: the pre-grasp's end is the approach's start.
    let per_waypoint = |q: &[[f64; 7]]| -> Vec<[f64; 7]> { [&q[..2], &q[1..]].concat() };
    let mut samples = vec![EnvelopeSample { correction: [0.0; 3], joints: per_waypoint(&qs) }];
    for x in axis(half[0]) {
        for y in axis(half[1]) {
            for z in axis(half[2]) {
                let c = [x, y, z];
                if c == [0.0; 3] || !envelope.contains(c) {
                    continue;
                }
                let shifted = grasp_waypoints(
                    robot,
                    start.left,
                    start.right,
                    [designed[0] + x, designed[1] + y, designed[2] + z],
                    n,
                );
                samples.push(EnvelopeSample { correction: c, joints: per_waypoint(&shifted) });
            }
        }
    }
    let steps = vec![
        step(
            0,
            StepKind::Grasp,
            "grasp left at right + (0, 0, -45 cm) fine_tune nearest",
            vec![
                Action::FineTune { slot: 0 },
                Action::Move(pre),
                Action::Move(approach),
                Action::Gripper { arm: Arm::Left, command: GripperCommand::Close },
            ],
        ),
        step(
            1,
            StepKind::Release,
            "release right",
            vec![Action::Gripper { arm: Arm::Right, command: GripperCommand::Open }],
        ),
        step(2, StepKind::Move, "move left by (0, 0, 10 cm)", vec![Action::Wait { duration: 0.2 }, Action::Move(lift)]),
    ];
    let slot = FineTuneSlot {
        id: 0,
        step: 0,
        arm: Arm::Left,
        designed,
        feature: drape_compiler::plan::Feature::Nearest,
        search: Envelope::Sphere { radius: 0.10 },
        offset,
        envelope,
        verified: VerifiedEnvelope { resolution, samples },
        ramp: false,
    };
    let plan = Plan {
        schema: PLAN_SCHEMA,
        header: Header {
            drape_version: "0.1.0".into(),
            strategy: StrategyId { shape: Shape::Towel, configuration: Configuration::new(3).unwrap() },
            description: "hand-built test plan".into(),
            source: "tests/hand-built.drape".into(),
            hashes: Hashes { source: "s".into(), robot: ROBOT_HASH.into(), workcell: WORKCELL_HASH.into() },
            tool_offset: robot.tool_offset(),
            timing: ron::from_str("(velocity_scale: 0.5, acceleration: 1.0, cartesian_speed: 0.1)").unwrap(),
            duration: 6.0,
        },
        start: StartState {
            holding: Arm::Right,
            joints: start,
            poses: PerArm {
                left: point(robot, Arm::Left, start.left).pose,
                right: point(robot, Arm::Right, start.right).pose,
            },
        },
        steps,
        fine_tune_slots: vec![slot],
    };
    // The same checks as a plan file read from disk.
    Plan::from_ron(&plan.to_ron(), std::path::Path::new("hand-built")).unwrap()
}

/// Rotation helper for tests that need another orientation.
pub fn yaw(q: UnitQuaternion<f64>, a: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a) * q
}

/// A plan that pushes the garment off the table: the right arm carries it from the lift pose past
/// the table's right-hand edge (y = -0.70 m) and lets go, then waits for it to fall.
pub fn push_off_plan(robot: &Robot, start: PerArm<[f64; 7]>) -> Plan {
    let beside = ik(robot, Arm::Right, &down([0.45, -0.82, 0.10]), &start.right);
    let carry = Trajectory {
        motion: Motion::Joint,
        fine_tune_slot: None,
        points: vec![
            wp(0.0, Arm::Right, point(robot, Arm::Right, start.right)),
            wp(3.0, Arm::Right, point(robot, Arm::Right, beside)),
        ],
    };
    let steps = vec![
        step(0, StepKind::Move, "move right to beside the table", vec![Action::Move(carry)]),
        step(
            1,
            StepKind::Release,
            "release right",
            vec![Action::Gripper { arm: Arm::Right, command: GripperCommand::Open }],
        ),
        step(2, StepKind::Wait, "wait 1.5 s", vec![Action::Wait { duration: 1.5 }]),
    ];
    let plan = Plan {
        schema: PLAN_SCHEMA,
        header: Header {
            drape_version: "0.1.0".into(),
            strategy: StrategyId { shape: Shape::Towel, configuration: Configuration::new(3).unwrap() },
            description: "hand-built test plan that drops the garment".into(),
            source: "tests/hand-built.drape".into(),
            hashes: Hashes { source: "s".into(), robot: ROBOT_HASH.into(), workcell: WORKCELL_HASH.into() },
            tool_offset: robot.tool_offset(),
            timing: ron::from_str("(velocity_scale: 0.5, acceleration: 1.0, cartesian_speed: 0.1)").unwrap(),
            duration: 5.0,
        },
        start: StartState {
            holding: Arm::Right,
            joints: start,
            poses: PerArm {
                left: point(robot, Arm::Left, start.left).pose,
                right: point(robot, Arm::Right, start.right).pose,
            },
        },
        steps,
        fine_tune_slots: vec![],
    };
    Plan::from_ron(&plan.to_ron(), std::path::Path::new("hand-built")).unwrap()
}
