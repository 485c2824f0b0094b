//! A scripted towel flattening on the simulated Baxter, as in thesis Fig. 6.2: drop the towel
//! crumpled, grasp it (configuration 1) and let it hang, grasp its lowest corner with the other
//! gripper, let go of the first grasp, grasp the adjacent corner along the long edge, stretch the
//! edge between the grippers, lay the towel onto the table by moving towards the robot and down,
//! and release. The second and third grasps are placed by fine-tune rules on the configuration
//! camera's point cloud, not by knowing where the cloth is.

use std::sync::Arc;

use drape_core::{Arm, Configuration, Shape};
use drape_robot::Workcell;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::SimError;
use crate::baxter::{
    FineTuneSlot, GripperAction, GripperEvent, GripperScript, NearestPoint, PoseSample, down_pose, execute,
};
use crate::camera::Noise;
use crate::coverage::Coverage;
use crate::garment::{Dimensions, GarmentSpec};
use crate::physics::World;
use crate::scene::{SceneOptions, drop_crumpled, grasp_and_hang, job_rng};
use crate::segments::Segments;

/// The outcome of [`flatten_towel`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Flattening {
    /// Towel instance.
    pub instance: u8,
    /// Seed.
    pub seed: u64,
    /// Coverage of the crumpled towel on the table before the first grasp (Eq. 7.1).
    pub coverage_before: Coverage,
    /// Coverage after the release (Eq. 7.2).
    pub coverage_after: Coverage,
    /// The execution of the script (grasps, fine-tunes, releases).
    pub execution: crate::baxter::Execution,
    /// Simulated seconds in all.
    pub simulated_s: f64,
}

/// The lowest point of the cloud.
fn lowest(cloud: &[[f64; 3]]) -> Option<[f64; 3]> {
    cloud.iter().min_by(|a, b| a[2].total_cmp(&b[2])).copied()
}

/// Of the cloud's two sideways extremes (smallest and largest base y), the lower one: hanging from
/// a corner, that is the corner at the far end of the long edge.
fn lower_side_corner(cloud: &[[f64; 3]]) -> Option<[f64; 3]> {
    let left = cloud.iter().max_by(|a, b| a[1].total_cmp(&b[1]))?;
    let right = cloud.iter().min_by(|a, b| a[1].total_cmp(&b[1]))?;
    Some(if left[2] < right[2] { *left } else { *right })
}

/// Flattens towel `instance` (see the module docs); deterministic for `seed`.
pub fn flatten_towel(
    instance: u8,
    seed: u64,
    workcell: &Workcell,
    opts: &SceneOptions,
) -> Result<(World, Flattening), SimError> {
    let spec = GarmentSpec::get(Shape::Towel, instance)?;
    let Dimensions::Towel { width, length } = spec.dimensions else {
        return Err(SimError::param("instance", "not a towel"));
    };
    let (short, long) = (width.min(length), width.max(length));
    let garment = Arc::new(spec.build()?);
    let segments = Segments::of(&garment);
    let mut rng = job_rng(seed, &[Shape::Towel.index() as u64, instance as u64, 0xF1A7]);
    let first = Configuration::new(1).expect("1 is a configuration");
    let vertex = segments.grasp_vertex(&garment, first, opts.jitter, &mut rng)?;
    let mut world = drop_crumpled(garment, workcell, opts, &mut rng)?;
    let coverage_before = world.coverage().ok_or_else(|| SimError::param("workcell", "no table"))?;
    grasp_and_hang(&mut world, Arm::Right, vertex, opts)?;

    let table = &workcell.table;
    let top = table.top_z();
    let r0: [f64; 3] = world.gripper_pose(Arm::Right).translation.vector.into();
    let diagonal = (short * short + long * long).sqrt();
    let above = |z: f64| z.max(top + 0.02);
    // Second grasp: the lowest corner, about a diagonal below the first (corrected to the cloud's
    // lowest point).
    let c_guess = [r0[0], r0[1], above(r0[2] - 0.95 * diagonal)];
    let lift = opts.hold_max_z.max(r0[2]);
    let left_hold = [r0[0], r0[1] + 0.25, lift];
    // Third grasp: the far corner of the long edge, beside and below the second.
    let d_guess = [r0[0], r0[1] + 0.25 - 0.5 * long, above(lift - 0.7 * long)];
    // Stretch and lay: the long edge held across base y, the towel hanging a short side below it,
    // laid from x_end + short back to x_end just inside the near edge.
    let x_end = table.near_edge_x() + 0.10;
    let half = 0.45 * long;
    let z_hang = top + short + 0.03;
    let lay_z = top + 0.03;
    let s = |t: f64, p: [f64; 3]| PoseSample { t, pose: down_pose(p) };
    // Phase 1: the second and the third grasp.
    let grasps = GripperScript {
        left: vec![
            s(0.0, [c_guess[0] - 0.05, c_guess[1] + 0.3, c_guess[2] + 0.05]),
            s(2.0, c_guess),
            s(2.4, c_guess),
            s(4.4, left_hold),
        ],
        right: vec![
            s(0.0, r0),
            s(4.6, r0),
            s(6.5, [r0[0], r0[1] - 0.35, lift - 0.2]),
            s(8.0, [r0[0], r0[1] - 0.35, lift - 0.2]),
            s(10.0, d_guess),
            s(10.4, d_guess),
        ],
        events: vec![
            GripperEvent::at(2.05, Arm::Left, GripperAction::Close),
            GripperEvent::at(4.5, Arm::Right, GripperAction::Open),
            GripperEvent::at(10.05, Arm::Right, GripperAction::Close),
        ],
        fine_tunes: vec![
            FineTuneSlot { t: 0.0, until: 2.4, arm: Arm::Left, max_correction: 0.3 },
            // Which side the far corner hangs on is a mirror ambiguity: allow a wider correction.
            FineTuneSlot { t: 8.0, until: 10.4, arm: Arm::Right, max_correction: 0.6 },
        ],
        settle: 0.0,
    };
    let mut fine = |arm: Arm, _planned: [f64; 3], cloud: &[[f64; 3]]| match arm {
        Arm::Left => lowest(cloud),
        Arm::Right => lower_side_corner(cloud),
    };
    let mut noise_rng = job_rng(seed, &[0xC10D]);
    let _: u64 = noise_rng.random();
    let mut execution = execute(&mut world, &grasps, workcell, &Noise::XTION, &mut fine, &mut noise_rng)?;
    // Phase 2: stretch the edge across base y (each gripper keeps its side) and lay the towel down.
    let yl = world.gripper_pose(Arm::Left).translation.vector;
    let yr = world.gripper_pose(Arm::Right).translation.vector;
    let side = if yl.y >= yr.y { 1.0 } else { -1.0 };
    let lay = |from: nalgebra::Vector3<f64>, y: f64| {
        vec![
            s(0.0, from.into()),
            s(1.6, [x_end + short, y, lift]),
            s(3.1, [x_end + short, y, z_hang]),
            s(6.1, [x_end, y, lay_z]),
        ]
    };
    let stretch = GripperScript {
        left: lay(yl, side * half),
        right: lay(yr, -side * half),
        events: vec![
            GripperEvent::at(6.3, Arm::Left, GripperAction::Open),
            GripperEvent::at(6.3, Arm::Right, GripperAction::Open),
        ],
        fine_tunes: vec![],
        settle: 2.0,
    };
    let second = execute(&mut world, &stretch, workcell, &Noise::XTION, &mut NearestPoint, &mut noise_rng)?;
    let offset = execution.duration;
    execution.events.extend(second.events.into_iter().map(|e| e.shifted(offset)));
    execution.duration += second.duration;
    execution.coverage_after = second.coverage_after;
    execution.max_stretch = second.max_stretch;
    let coverage_after = execution.coverage_after.ok_or_else(|| SimError::param("workcell", "no table"))?;
    let report = Flattening { instance, seed, coverage_before, coverage_after, simulated_s: world.time(), execution };
    Ok((world, report))
}
