//! Hand-built plans for the runtime's tests: real Baxter IK and FK, one fine-tuned grasp. They are
//! built to pass the runtime's load-time verification as a compiled plan would (timed within the
//! limits, the compiler's envelope grid, ending released, sealed), and are returned verified.
#![allow(dead_code)]

pub use drape_compiler::plan::Envelope;
use drape_compiler::plan::{
    Action, ArmPoint, EnvelopeSample, FineTuneSlot, GripperCommand, Hashes, Header, Motion, PLAN_SCHEMA, PerArm, Plan,
    SourceSpan, StartState, Step, StepKind, Trajectory, VerifiedEnvelope, Waypoint,
};
use drape_compiler::{BackendOptions, Target, VerifiedPlan};
use drape_core::{Arm, Configuration, Pose, Shape, StrategyId};
use drape_robot::Joints;
use drape_robot::nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use drape_robot::{DOF, IkOptions, IkTarget, Robot, Workcell};
use drape_runtime::Fingerprint;

/// What the hand-built plans are compiled for: the built-in Baxter in the built-in lab (the same
/// robot and workcell as [`robot_cell`]).
pub fn target() -> Target {
    Target::builtin()
}

pub fn fingerprint() -> Fingerprint {
    Fingerprint::of(&target())
}

/// Verifies a hand-built plan as the library would.
pub fn verified(plan: Plan) -> VerifiedPlan {
    drape_compiler::verify(plan, &target(), &BackendOptions::default()).unwrap_or_else(|f| panic!("{}", f.details()))
}

pub fn robot_cell() -> (Robot, Workcell) {
    let cell = Workcell::default_lab();
    (Robot::for_workcell(&cell, None).unwrap(), cell)
}

/// Pointing down, fingers along base x (the simulator's holding orientation).
pub fn down(p: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(Vector3::from(p)), drape_sim::physics::hold_orientation())
}

pub fn ik(robot: &Robot, arm: Arm, pose: &Isometry3<f64>, seed: &Joints) -> Joints {
    let opts = IkOptions { closest_to_seed: true, ..IkOptions::default() };
    robot.arm(arm).solve_ik(&IkTarget::full(*pose), seed, &opts).unwrap_or_else(|e| panic!("{e}")).joints
}

fn point(robot: &Robot, arm: Arm, q: Joints) -> ArmPoint {
    ArmPoint { joints: q, pose: Pose::from_isometry(&robot.arm(arm).fk(&q)) }
}

/// A solved waypoint that records its designed position (as the compiler does), forward
/// kinematics within the IK tolerance of it.
fn at_designed(robot: &Robot, arm: Arm, q: Joints, at: [f64; 3]) -> ArmPoint {
    let mut p = point(robot, arm, q);
    p.pose.position = at;
    p
}

/// How the left gripper comes to a grasp: its orientation and the pre-grasp's offset from the
/// grasp point.
#[derive(Debug, Clone, Copy)]
pub struct Approach {
    pub orientation: UnitQuaternion<f64>,
    pub from: [f64; 3],
}

impl Approach {
    /// Pointing down, from 10 cm above.
    pub fn above() -> Approach {
        Approach { orientation: drape_sim::physics::hold_orientation(), from: [0.0, 0.0, 0.10] }
    }

    /// Pointing right (tool z along base -y), from 10 cm to the left: the forearm stays low, clear
    /// of the holding gripper above (how the library's strategies grasp a hanging garment).
    pub fn from_the_left() -> Approach {
        let o = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
        Approach { orientation: o, from: [0.0, 0.10, 0.0] }
    }

    /// From above the left side, pointing down and right at 45 degrees, from 7 cm up and to the
    /// left (as the library's strategies grasp): under a garment held by the right gripper, an
    /// approach from straight above would bring the forearm into the right gripper.
    pub fn side() -> Approach {
        let o = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.75 * std::f64::consts::PI);
        Approach { orientation: o, from: [0.0, 0.07, 0.07] }
    }

    fn pose(&self, p: [f64; 3]) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(Vector3::from(p)), self.orientation)
    }
}

/// The designed positions of [`grasp_waypoints`] (the first is where the arm starts: `None`).
fn grasp_positions(target: [f64; 3], n: usize, approach: &Approach) -> Vec<Option<[f64; 3]>> {
    let pre = std::array::from_fn(|i| target[i] + approach.from[i]);
    let mut out = vec![None, Some(pre)];
    for k in 1..=n {
        let s = k as f64 / n as f64;
        out.push(Some(std::array::from_fn(|i| pre[i] - approach.from[i] * s)));
    }
    out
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
pub fn start_joints(robot: &Robot) -> PerArm<Joints> {
    start_joints_holding(robot, [0.55, 0.01, 0.40])
}

/// [`start_joints`] with the right arm holding at `hold` (pointing down).
pub fn start_joints_holding(robot: &Robot, hold: [f64; 3]) -> PerArm<Joints> {
    // Seeded from Baxter's untucked pose (as the compiler seeds start poses): elbows out, clear
    // of the head.
    let untucked_right = [0.08, -1.0, 1.19, 1.94, -0.67, 1.03, 0.5];
    let untucked_left = [-0.08, -1.0, -1.19, 1.94, 0.67, 1.03, -0.5];
    let left = ik(robot, Arm::Left, &down([0.60, 0.45, 0.10]), &untucked_left);
    // Collision-free, as a compiled plan's start is (the run-time checks of corrections see it).
    let right = collision_free_ik(robot, Arm::Right, &down(hold), &untucked_right, &left);
    PerArm { left, right }
}

/// IK clear of the workcell and of the other arm at `other`.
fn collision_free_ik(robot: &Robot, arm: Arm, pose: &Isometry3<f64>, seed: &Joints, other: &Joints) -> Joints {
    let (_, cell) = robot_cell();
    let model = drape_robot::CollisionModel::with_workcell(robot, &cell);
    let opts = IkOptions { closest_to_seed: true, ..IkOptions::default() };
    model
        .solve_ik_collision_free(arm, &IkTarget::full(*pose), seed, other, &opts, 50)
        .unwrap_or_else(|e| panic!("{e}"))
        .joints
}

/// The left arm's waypoints for a grasp at `target`: from `from` to 10 cm above, then straight
/// down in `n` pieces (joints solved along the line, each seeded from the previous).
fn grasp_waypoints(
    robot: &Robot,
    from: Joints,
    right: Joints,
    target: [f64; 3],
    n: usize,
    approach: &Approach,
) -> Vec<Joints> {
    let mut q = from;
    let mut out = vec![from];
    for (k, p) in grasp_positions(target, n, approach).into_iter().flatten().enumerate() {
        // The pre-grasp collision-free, as the compiler would solve it; the line seeded along.
        q = if k == 0 {
            collision_free_ik(robot, Arm::Left, &approach.pose(p), &q, &right)
        } else {
            ik(robot, Arm::Left, &approach.pose(p), &q)
        };
        out.push(q);
    }
    out
}

/// Times a trajectory's waypoints within Baxter's limits at half speed and 1 rad/s^2, stopping at
/// every waypoint (the plan's header says `velocity_scale: 0.5, acceleration: 1.0`).
fn retime(robot: &Robot, t: &mut Trajectory) {
    let arms = t.arms();
    let mut time = 0.0;
    let mut prev: Option<Waypoint> = None;
    for w in t.points.iter_mut() {
        if let Some(p) = &prev {
            let mut dt: f64 = 0.0;
            for &arm in &arms {
                let (a, b) = (p.arm(arm).unwrap().joints, w.arm(arm).unwrap().joints);
                let vel = robot.arm(arm).velocity_limits();
                for j in 0..DOF {
                    let d = (b[j] - a[j]).abs();
                    dt = dt.max(d / (0.5 * vel[j])).max(2.0 * d.sqrt());
                }
            }
            time += dt * 1.02 + 1e-3;
        }
        w.time = time;
        prev = Some(w.clone());
    }
}

/// Step times: the sum of their actions (gripper commands take no planned time here).
fn timed(mut steps: Vec<Step>) -> Vec<Step> {
    let mut time = 0.0;
    for s in steps.iter_mut() {
        s.start_time = time;
        s.duration = s
            .actions
            .iter()
            .map(|a| match a {
                Action::Move(t) => t.duration(),
                Action::Wait { duration } => *duration,
                _ => 0.0,
            })
            .sum();
        time += s.duration;
    }
    steps
}

/// A towel/3 plan of `steps` from `start`, timed as [`timed`] left them, sealed, read back as a
/// plan file is, and checked to pass the runtime's verification.
fn sealed(
    robot: &Robot,
    description: &str,
    start: PerArm<Joints>,
    steps: Vec<Step>,
    fine_tune_slots: Vec<FineTuneSlot>,
) -> Plan {
    let duration = steps.iter().map(|s| s.duration).sum();
    let mut plan = Plan {
        schema: PLAN_SCHEMA,
        header: Header {
            drape_version: "0.1.0".into(),
            strategy: StrategyId { shape: Shape::Towel, configuration: Configuration::new(3).unwrap() },
            description: description.into(),
            source: "tests/hand-built.drape".into(),
            hashes: Hashes { source: "s".into(), robot: target().robot_hash, workcell: target().workcell_hash },
            tool_offset: robot.tool_offset(),
            timing: ron::from_str("(velocity_scale: 0.5, acceleration: 1.0, cartesian_speed: 0.1)").unwrap(),
            duration,
            digest: String::new(),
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
        fine_tune_slots,
    };
    plan.seal();
    // The same checks as a plan file read from disk, and the runtime's verification.
    let plan = Plan::from_ron(&plan.to_ron(), std::path::Path::new("hand-built")).unwrap();
    verified(plan.clone());
    plan
}

/// A towel/3 plan: fine-tune slot 0 on a left grasp at `designed`, release the right gripper,
/// lift the left arm 10 cm, release it. `envelope` and `offset` make the slot; the verified grid
/// is the compiler's, with spacing `resolution` (or the compiler's own, if that is finer).
pub fn grasp_plan(
    robot: &Robot,
    start: PerArm<Joints>,
    designed: [f64; 3],
    envelope: Envelope,
    offset: [f64; 3],
    resolution: f64,
) -> Plan {
    grasp_plan_from(robot, start, designed, envelope, offset, resolution, &Approach::side())
}

/// [`grasp_plan`] with another [`Approach`].
pub fn grasp_plan_from(
    robot: &Robot,
    start: PerArm<Joints>,
    designed: [f64; 3],
    envelope: Envelope,
    offset: [f64; 3],
    resolution: f64,
    way: &Approach,
) -> Plan {
    let n = 4;
    let qs = grasp_waypoints(robot, start.left, start.right, designed, n, way);
    let at = grasp_positions(designed, n, way);
    let pre = Trajectory {
        motion: Motion::Joint,
        fine_tune_slot: Some(0),
        points: vec![
            wp(0.0, Arm::Left, point(robot, Arm::Left, qs[0])),
            wp(2.0, Arm::Left, at_designed(robot, Arm::Left, qs[1], at[1].unwrap())),
        ],
    };
    let approach = Trajectory {
        motion: Motion::Cartesian,
        fine_tune_slot: Some(0),
        points: (1..qs.len())
            .map(|k| wp(0.25 * (k - 1) as f64, Arm::Left, at_designed(robot, Arm::Left, qs[k], at[k].unwrap())))
            .collect(),
    };
    let last = *qs.last().unwrap();
    let lifted = ik(robot, Arm::Left, &way.pose([designed[0], designed[1], designed[2] + 0.10]), &last);
    let lift = Trajectory {
        motion: Motion::Cartesian,
        fine_tune_slot: None,
        points: vec![
            wp(0.0, Arm::Left, at_designed(robot, Arm::Left, last, *at.last().unwrap().as_ref().unwrap())),
            wp(1.0, Arm::Left, at_designed(robot, Arm::Left, lifted, [designed[0], designed[1], designed[2] + 0.10])),
        ],
    };
    let (mut pre, mut approach, mut lift) = (pre, approach, lift);
    for t in [&mut pre, &mut approach, &mut lift] {
        retime(robot, t);
    }
    // The verified grid (the compiler's): every waypoint but the first shifted and solved.
    let resolution = resolution.min(drape_compiler::verify::envelope_resolution(&envelope, &BackendOptions::default()));
    // One entry per waypoint of the tagged trajectories: the pre-grasp's end is the approach's start.
    let per_waypoint = |q: &[Joints]| -> Vec<Joints> { [&q[..2], &q[1..]].concat() };
    let mut samples = vec![EnvelopeSample { correction: [0.0; 3], joints: per_waypoint(&qs) }];
    for c in drape_compiler::verify::envelope_grid(&envelope, resolution).into_iter().skip(1) {
        let shifted = grasp_waypoints(
            robot,
            start.left,
            start.right,
            [designed[0] + c[0], designed[1] + c[1], designed[2] + c[2]],
            n,
            way,
        );
        samples.push(EnvelopeSample { correction: c, joints: per_waypoint(&shifted) });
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
        step(
            3,
            StepKind::Release,
            "release left",
            vec![Action::Gripper { arm: Arm::Left, command: GripperCommand::Open }],
        ),
    ];
    let steps = timed(steps);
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
    sealed(robot, "hand-built test plan", start, steps, vec![slot])
}

/// Rotation helper for tests that need another orientation.
pub fn yaw(q: UnitQuaternion<f64>, a: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a) * q
}

/// A plan that pushes the garment off the table: the right arm carries it from the lift pose past
/// the table's right-hand edge (y = -0.70 m) and lets go, then waits for it to fall.
pub fn push_off_plan(robot: &Robot, start: PerArm<Joints>) -> Plan {
    let beside = ik(robot, Arm::Right, &down([0.45, -0.82, 0.10]), &start.right);
    let mut carry = Trajectory {
        motion: Motion::Joint,
        fine_tune_slot: None,
        points: vec![
            wp(0.0, Arm::Right, point(robot, Arm::Right, start.right)),
            wp(3.0, Arm::Right, point(robot, Arm::Right, beside)),
        ],
    };
    retime(robot, &mut carry);
    let steps = timed(vec![
        step(0, StepKind::Move, "move right to beside the table", vec![Action::Move(carry)]),
        step(
            1,
            StepKind::Release,
            "release right",
            vec![Action::Gripper { arm: Arm::Right, command: GripperCommand::Open }],
        ),
        step(2, StepKind::Wait, "wait 1.5 s", vec![Action::Wait { duration: 1.5 }]),
    ]);
    sealed(robot, "hand-built test plan that drops the garment", start, steps, vec![])
}
