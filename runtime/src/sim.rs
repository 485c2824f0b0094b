//! The `sim` backend: the simulator's Baxter and garment behind [`RobotBackend`].
//!
//! Joint trajectories are interpolated linearly between waypoints at the simulator's rate, turned
//! into gripper poses by Baxter's forward kinematics and handed to the simulator's kinematic
//! grippers, which carry the cloth they hold. The arms track perfectly (the simulator has no arm
//! dynamics), so tracking checks pass by construction here; grasps, releases and the camera are
//! simulated for real: a gripper that closes where there is no cloth catches nothing and reports
//! it, and depth frames are rendered with the Xtion noise model.

use drape_robot::Joints;
use std::sync::Arc;

use drape_compiler::plan::{GripperCommand, PerArm, StartState, Trajectory};
use drape_core::{Arm, Configuration, Shape};
use drape_robot::nalgebra::{Isometry3, Translation3};
use drape_robot::{CameraRole, Robot, Workcell};
use drape_sim::camera::{Noise, RenderScene, render_seeded};
use drape_sim::coverage::Coverage;
use drape_sim::frames::Frame;
use drape_sim::physics::Placement;
use drape_sim::scene::{SceneOptions, drop_crumpled, grasp_and_hang, job_rng};
use drape_sim::{GarmentRef, GarmentSpec, Segments, SimError, World};
use serde::{Deserialize, Serialize};

use crate::backend::{BackendError, CameraFrame, GarmentTruth, GripperState, RobotBackend, RobotState, Tolerances};

/// A simulated garment hanging in its known configuration, and how it got there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimScene {
    /// Shape.
    pub shape: Shape,
    /// The garment: a catalogue instance (`#1`..`#4`) or one drawn at random (`random:SEED`).
    pub garment: GarmentRef,
    /// Known configuration (the grasped segment).
    pub configuration: Configuration,
    /// Seed of the drop, the grasp jitter and the camera noise.
    pub seed: u64,
    /// The arm that picks the garment up and holds it while it is recognised.
    pub lift_arm: Arm,
}

impl SimScene {
    /// The garment's specification (its size and fabric).
    pub fn spec(&self) -> Result<GarmentSpec, SimError> {
        self.garment.spec(self.shape)
    }
}

impl std::fmt::Display for SimScene {
    /// `simulated towel #1 in configuration 3, seed 1, lifted by the right arm`; a random garment
    /// also says what was drawn (`simulated towel random:1000 (random towel 43 x 61 cm, ...) in ...`).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "simulated {} {}", self.shape, self.garment)?;
        if self.garment.is_random()
            && let Ok(spec) = self.spec()
        {
            write!(f, " ({})", spec.name)?;
        }
        write!(f, " in configuration {}, seed {}, lifted by the {} arm", self.configuration, self.seed, self.lift_arm)
    }
}

/// A prepared scene: the world with the garment hanging from the lift arm's gripper.
pub struct Prepared {
    /// The world.
    pub world: World,
    /// Coverage of the crumpled garment on the table before it was picked up (Eq. 7.1).
    pub coverage_before: Coverage,
    /// Vertices the first grasp caught.
    pub caught: usize,
    /// Whether it settled.
    pub settled: bool,
    /// Where the crumpled garment lay before it was picked up (base frame, one per vertex), for
    /// pictures.
    pub crumpled: Vec<[f64; 3]>,
}

/// The scene up to the grasp: the garment dropped crumpled, its coverage, and the vertex of its
/// configuration's segment the lift arm will grasp (seeded as `drape_sim::hang`).
fn drop_scene(scene: &SimScene, workcell: &Workcell, opts: &SceneOptions) -> Result<(World, u32, Coverage), SimError> {
    opts.validate()?;
    let spec = scene.spec()?;
    let garment = Arc::new(spec.build()?);
    let segments = Segments::of(&garment);
    let mut rng =
        job_rng(scene.seed, &[spec.shape.index() as u64, scene.garment.key(), scene.configuration.get() as u64]);
    let vertex = segments.grasp_vertex(&garment, scene.configuration, opts.jitter, &mut rng)?;
    let world = drop_crumpled(garment, workcell, opts, &mut rng)?;
    let coverage_before = world.coverage().ok_or_else(|| SimError::InvalidParameter {
        name: "workcell".into(),
        message: "the workcell has no table".into(),
    })?;
    Ok((world, vertex, coverage_before))
}

/// Drops the garment crumpled, measures its coverage, grasps it in its configuration's segment
/// with the lift arm's gripper, lifts it and lets it settle (the same scene as `drape_sim::hang` for
/// the same seed).
pub fn prepare(scene: &SimScene, workcell: &Workcell, opts: &SceneOptions) -> Result<Prepared, SimError> {
    let (mut world, vertex, coverage_before) = drop_scene(scene, workcell, opts)?;
    let crumpled = world.positions_f64();
    let (caught, settled) = grasp_and_hang(&mut world, scene.lift_arm, vertex, opts)?;
    Ok(Prepared { world, coverage_before, caught, settled, crumpled })
}

/// Frames per second of the shape camera while lifting (the thesis's 10 Hz).
pub const LIFT_FRAME_RATE: f64 = 10.0;

/// [`prepare`], with `observe(world)` called at [`LIFT_FRAME_RATE`] while the garment is lifted
/// and then while it hangs (for GarNet's continuous perception), until it returns `true` (a
/// decision) or `max_hang` seconds of hanging have passed; then the garment settles as in
/// [`prepare`].
pub fn prepare_observed(
    scene: &SimScene,
    workcell: &Workcell,
    opts: &SceneOptions,
    max_hang: f64,
    observe: &mut dyn FnMut(&World) -> bool,
) -> Result<Prepared, SimError> {
    use drape_sim::physics::hold_orientation;
    use drape_sim::scene::hold_height;
    let (mut world, vertex, coverage_before) = drop_scene(scene, workcell, opts)?;
    let crumpled = world.positions_f64();
    let arm = scene.lift_arm;
    let p = world.positions()[vertex as usize];
    let z = hold_height(world.garment(), vertex, &workcell.table, opts);
    world.set_gripper_pose(arm, Isometry3::from_parts(Translation3::new(p.x, p.y, p.z), hold_orientation()))?;
    let caught = world.close_gripper_on(arm, vertex)?;
    world.advance(world.settings().close_time)?;
    // The same path as `grasp_and_hang` (up, then across), in pieces of one camera frame.
    let step = opts.lift_speed / LIFT_FRAME_RATE;
    let mut decided = false;
    for to in [[p.x, p.y, z], [opts.hold[0], opts.hold[1], z]] {
        loop {
            let at = world.gripper_pose(arm).translation.vector;
            let d = drape_robot::nalgebra::Vector3::from(to) - at;
            let next = if d.norm() <= step { to } else { (at + d * (step / d.norm())).into() };
            drape_sim::scene::move_gripper(&mut world, arm, next, opts.lift_speed)?;
            if !decided {
                decided = observe(&world);
            }
            if next == to {
                break;
            }
        }
    }
    world.set_settings(opts.settings)?;
    world.set_extra_damping(opts.settle_damping);
    let mut hung = 0.0;
    while !decided && hung < max_hang {
        world.advance(1.0 / LIFT_FRAME_RATE)?;
        hung += 1.0 / LIFT_FRAME_RATE;
        decided = observe(&world);
    }
    let settled = world.settle(opts.settle_time, opts.settle_speed, 0.25)?;
    world.set_extra_damping(0.0);
    Ok(Prepared { world, coverage_before, caught, settled, crumpled })
}

/// What a simulated grasp really caught (simulator ground truth, for authors reading a run).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspTruth {
    /// The gripper.
    pub arm: Arm,
    /// Mean flat coordinates of the caught vertices, metres from the flat garment's lower-left
    /// corner (as `drape sim segments` draws them).
    pub flat: [f64; 2],
    /// Distance from there to the nearest corner of the flat garment's bounding box, metres.
    pub corner_distance: f64,
    /// Vertices caught.
    pub vertices: usize,
}

impl std::fmt::Display for GraspTruth {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "the {} gripper caught {} vertices at flat ({:.2}, {:.2}) m, {:.0} cm from a corner",
            self.arm,
            self.vertices,
            self.flat[0],
            self.flat[1],
            self.corner_distance * 100.0
        )
    }
}

/// The simulated Baxter.
pub struct SimBackend {
    world: World,
    robot: Robot,
    workcell: Workcell,
    joints: PerArm<Joints>,
    grippers: PerArm<GripperState>,
    noise: Noise,
    rng: rand_chacha::ChaCha8Rng,
    held: bool,
    /// The first moment the garment was found dropped (off the table, no gripper holding it).
    dropped: Option<Placement>,
    /// The most of the garment found off the table at any check.
    worst: Option<Placement>,
    /// Pictures taken so far, when recording.
    frames: Option<Vec<Frame>>,
    grasps: Vec<GraspTruth>,
    /// Substeps run by [`SimBackend::step_at`], for its drop checks.
    substeps: u64,
}

/// How often the sim backend checks whether the garment was dropped while it moves, seconds.
const DROP_CHECK_S: f64 = 0.1;

fn sim_err(e: SimError) -> BackendError {
    BackendError::Disconnected(format!("the simulator failed: {e}"))
}

/// Linear interpolation of an arm's joints along a trajectory at time `t` (held at the ends).
pub fn sample(trajectory: &Trajectory, arm: Arm, t: f64) -> Option<Joints> {
    let pts = &trajectory.points;
    let j = pts.partition_point(|p| p.time <= t);
    if j == 0 {
        return pts.first()?.arm(arm).map(|p| p.joints);
    }
    if j >= pts.len() {
        return pts.last()?.arm(arm).map(|p| p.joints);
    }
    let (a, b) = (pts[j - 1].arm(arm)?, pts[j].arm(arm)?);
    let span = pts[j].time - pts[j - 1].time;
    let s = if span > 0.0 { ((t - pts[j - 1].time) / span).clamp(0.0, 1.0) } else { 1.0 };
    Some(std::array::from_fn(|i| a.joints[i] + s * (b.joints[i] - a.joints[i])))
}

impl SimBackend {
    /// Takes the world of a [`prepare`]d scene and brings the robot to the plan's start: the
    /// holding gripper carries the garment from where the scene left it to the start pose (at
    /// 0.2 m/s), the free gripper is placed at its start pose, and the garment settles for
    /// `settle` seconds. This is the simulator's stand-in for the lift that precedes a plan.
    pub fn new(
        mut world: World,
        robot: Robot,
        workcell: Workcell,
        start: &StartState,
        seed: u64,
        settle: f64,
    ) -> Result<SimBackend, BackendError> {
        let pose = |arm: Arm| robot.arm(arm).fk(start.joints.get(arm));
        let holding = start.holding;
        let free = holding.other();
        world.set_gripper_pose(free, pose(free)).map_err(sim_err)?;
        let from = world.gripper_pose(holding);
        let to = pose(holding);
        let distance = (to.translation.vector - from.translation.vector).norm();
        let duration = (distance / 0.2).max(0.5);
        world
            .advance_with(duration, |w, s| {
                let p = from.translation.vector.lerp(&to.translation.vector, s);
                let q = from.rotation.try_slerp(&to.rotation, s, 1e-9).unwrap_or(to.rotation);
                w.set_gripper_pose(holding, Isometry3::from_parts(Translation3::from(p), q))
            })
            .map_err(sim_err)?;
        world.set_gripper_pose(holding, to).map_err(sim_err)?;
        world.advance(settle.max(0.0)).map_err(sim_err)?;
        let gripper = |arm: Arm| {
            let gripping = !world.held(arm).is_empty();
            GripperState {
                opening: if world.is_closed(arm) { if gripping { 0.1 } else { 0.0 } } else { 1.0 },
                gripping,
                moving: false,
            }
        };
        let grippers = PerArm { left: gripper(Arm::Left), right: gripper(Arm::Right) };
        Ok(SimBackend {
            world,
            robot,
            workcell,
            joints: start.joints,
            grippers,
            noise: Noise::XTION,
            rng: drape_sim::seeded_rng(seed ^ 0x5EED_CA3E),
            held: false,
            dropped: None,
            worst: None,
            frames: None,
            grasps: Vec::new(),
            substeps: 0,
        })
    }

    /// Starts taking a picture ([`drape_sim::frames`]) now (labelled `start`), after every plan
    /// step ([`RobotBackend::step_finished`]) and whenever [`SimBackend::frame`] is called.
    pub fn record_frames(&mut self) {
        self.frames = Some(Vec::new());
        self.frame("start");
    }

    /// Takes a picture labelled `label` if recording.
    pub fn frame(&mut self, label: &str) {
        if let Some(frames) = &mut self.frames
            && let Some(f) = drape_sim::frames::snapshot(&self.world, label)
        {
            frames.push(f);
        }
    }

    /// The pictures taken so far (recording goes on).
    pub fn take_frames(&mut self) -> Vec<Frame> {
        self.frames.as_mut().map(std::mem::take).unwrap_or_default()
    }

    /// Whether (and when first) the garment was dropped since the plan started: no gripper held it
    /// while at least [`drape_sim::physics::DROPPED_FRACTION`] of it was off the table (over an
    /// edge or on the floor). Checked every 0.1 s of motion, after every command and while settling.
    pub fn dropped(&self) -> Option<Placement> {
        self.dropped
    }

    /// The check with the most of the garment off the table, held or not (of equals, the one with
    /// the most of it on the floor).
    pub fn worst_placement(&self) -> Option<Placement> {
        self.worst
    }

    fn check_drop(&mut self) {
        let p = self.world.placement();
        if self.worst.is_none_or(|w| (p.below_table, p.on_floor) > (w.below_table, w.on_floor)) {
            self.worst = Some(p);
        }
        if self.dropped.is_none() && p.dropped() {
            self.dropped = Some(p);
        }
    }

    /// What each grasp of the run caught (ground truth).
    pub fn grasp_truth(&self) -> &[GraspTruth] {
        &self.grasps
    }

    fn record_grasp(&mut self, arm: Arm) {
        let held = self.world.held(arm);
        if held.is_empty() {
            return;
        }
        let g = self.world.garment();
        let flat = g.flat();
        let n = held.len() as f64;
        let m = held.iter().fold([0.0, 0.0], |a, v| [a[0] + flat[*v as usize][0] / n, a[1] + flat[*v as usize][1] / n]);
        let [w, h] = g.flat_size();
        let corner_distance = [[0.0, 0.0], [w, 0.0], [0.0, h], [w, h]]
            .iter()
            .map(|c: &[f64; 2]| ((c[0] - m[0]).powi(2) + (c[1] - m[1]).powi(2)).sqrt())
            .fold(f64::INFINITY, f64::min);
        self.grasps.push(GraspTruth { arm, flat: m, corner_distance, vertices: held.len() });
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Coverage of the table now (Eq. 7.2).
    pub fn coverage(&self) -> Option<Coverage> {
        self.world.coverage()
    }

    /// Lets the garment come to rest for `seconds` (after the last release).
    pub fn settle(&mut self, seconds: f64) -> Result<(), BackendError> {
        let mut left = seconds.max(0.0);
        while left > 0.0 {
            let dt = left.min(DROP_CHECK_S);
            self.world.advance(dt).map_err(sim_err)?;
            self.check_drop();
            left -= dt;
        }
        Ok(())
    }

    /// The workcell (its cameras and table).
    pub fn workcell(&self) -> &Workcell {
        &self.workcell
    }

    /// The depth cameras' noise model.
    pub fn noise(&self) -> Noise {
        self.noise
    }

    /// One simulator substep with the arms at `joints` (the grippers placed by forward
    /// kinematics): for a caller that moves the arms itself, like the ROS node of the simulated
    /// Baxter, instead of handing over whole trajectories. Checks for a drop every 0.1 s, as
    /// [`RobotBackend::follow`] does.
    pub fn step_at(&mut self, joints: &PerArm<Joints>) -> Result<(), BackendError> {
        if self.held {
            return Err(BackendError::Disconnected("the simulated robot was told to hold; start a new run".into()));
        }
        self.place(joints)?;
        self.world.step().map_err(sim_err)?;
        self.joints = *joints;
        self.substeps += 1;
        let check_every = ((DROP_CHECK_S / self.world.settings().dt()).round() as u64).max(1);
        if self.substeps.is_multiple_of(check_every) {
            self.check_drop();
        }
        Ok(())
    }

    /// Closes or opens a gripper now and says what it holds, without letting the world run on:
    /// the caller's clock runs the fingers' close time ([`RobotBackend::grippers`] does both).
    pub fn actuate(&mut self, arm: Arm, command: GripperCommand) -> Result<GripperState, BackendError> {
        let state = match command {
            GripperCommand::Close => {
                self.world.close_gripper(arm).map_err(sim_err)?;
                self.record_grasp(arm);
                let holds = !self.world.held(arm).is_empty();
                GripperState { opening: if holds { 0.1 } else { 0.0 }, gripping: holds, moving: false }
            }
            GripperCommand::Open => {
                self.world.open_gripper(arm).map_err(sim_err)?;
                GripperState { opening: 1.0, gripping: false, moving: false }
            }
        };
        *self.grippers.get_mut(arm) = state;
        Ok(state)
    }

    /// Renders without noise (for tests and pictures).
    pub fn set_noise(&mut self, noise: Noise) {
        self.noise = noise;
    }

    fn place(&mut self, joints: &PerArm<Joints>) -> Result<(), BackendError> {
        for arm in Arm::BOTH {
            let pose = self.robot.arm(arm).fk(joints.get(arm));
            self.world.set_gripper_pose(arm, pose).map_err(sim_err)?;
        }
        Ok(())
    }
}

impl RobotBackend for SimBackend {
    fn name(&self) -> &'static str {
        "sim"
    }

    fn state(&mut self) -> Result<RobotState, BackendError> {
        Ok(RobotState { time: self.world.time(), joints: self.joints, grippers: self.grippers })
    }

    fn follow(&mut self, trajectory: &Trajectory, _tolerances: &Tolerances) -> Result<RobotState, BackendError> {
        if self.held {
            return Err(BackendError::Disconnected("the simulated robot was told to hold; start a new run".into()));
        }
        let arms = trajectory.arms();
        let duration = trajectory.duration();
        if !(duration.is_finite() && duration >= 0.0) {
            return Err(BackendError::Timeout { what: "a trajectory with a non-finite duration".into(), seconds: 0.0 });
        }
        let dt = self.world.settings().dt();
        let steps = (duration / dt).ceil() as usize;
        let check_every = ((DROP_CHECK_S / dt).round() as usize).max(1);
        for k in 1..=steps {
            let t = (k as f64 * dt).min(duration);
            let mut q = self.joints;
            for &arm in &arms {
                if let Some(j) = sample(trajectory, arm, t) {
                    *q.get_mut(arm) = j;
                }
            }
            self.place(&q)?;
            self.world.step().map_err(sim_err)?;
            self.joints = q;
            if k % check_every == 0 {
                self.check_drop();
            }
        }
        for &arm in &arms {
            if let Some(j) = sample(trajectory, arm, duration) {
                *self.joints.get_mut(arm) = j;
            }
        }
        let joints = self.joints;
        self.place(&joints)?;
        self.check_drop();
        self.state()
    }

    fn gripper(
        &mut self,
        arm: Arm,
        command: GripperCommand,
        tolerances: &Tolerances,
    ) -> Result<GripperState, BackendError> {
        let states = self.grippers(&[arm], command, tolerances)?;
        states.into_iter().next().ok_or_else(|| BackendError::Disconnected("the simulator lost a gripper".into()))
    }

    fn grippers(
        &mut self,
        arms: &[Arm],
        command: GripperCommand,
        _tolerances: &Tolerances,
    ) -> Result<Vec<GripperState>, BackendError> {
        // All fingers move in the same simulator step, then the world runs on once.
        let mut states = Vec::new();
        for &arm in arms {
            states.push(self.actuate(arm, command)?);
        }
        self.world.advance(self.world.settings().close_time).map_err(sim_err)?;
        self.check_drop();
        Ok(states)
    }

    fn step_finished(&mut self, step: usize, label: &str) {
        self.frame(&format!("{step} {label}"));
    }

    fn depth_frame(&mut self, camera: CameraRole) -> Result<CameraFrame, BackendError> {
        let cam = self
            .workcell
            .camera(camera)
            .ok_or_else(|| BackendError::Camera { camera, reason: "the workcell has no such camera".into() })?;
        let image = render_seeded(&RenderScene::of_world(&self.world), cam, &self.noise, &mut self.rng);
        Ok(CameraFrame {
            camera,
            time: self.world.time(),
            width: image.width,
            height: image.height,
            depth_mm: image.depth_mm,
        })
    }

    fn hold(&mut self) -> Result<(), BackendError> {
        // Kinematic grippers stay where they are; refuse any further motion.
        self.held = true;
        Ok(())
    }

    fn garment_truth(&self) -> Option<GarmentTruth> {
        let g = self.world.garment();
        Some(GarmentTruth { vertices: self.world.positions_f64(), flat: g.flat().to_vec(), flat_size: g.flat_size() })
    }
}
