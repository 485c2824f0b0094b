//! Fine-tuning a grasp at a plan's [`FineTuneSlot`]: depth frame -> point cloud in `base` through
//! the workcell's camera calibration -> the garment's points -> the point nearest the designed
//! grasp point -> plus the slot's offset -> accepted only inside the slot's envelope, then the
//! slot's trajectories are shifted and re-solved by IK seeded from the nearest verified sample.
//!
//! The thesis's behaviour (nearest cloud point, a +/-0.05 m offset, abort beyond 0.3 m on any
//! axis) is a slot with `offset: [0, 0, 0.05]` (or any sign) and `Envelope::Box { half_extents:
//! [0.3; 3] }`: see the tests.

use drape_compiler::plan::{Action, ArmPoint, Envelope, FineTuneSlot, Plan, Trajectory};
use drape_core::Arm;
use drape_robot::ik::joint_distance;
use drape_robot::nalgebra::{Point3, Vector3};
use drape_robot::{Camera, IkOptions, IkTarget, Robot};
use serde::{Deserialize, Serialize};

use crate::backend::DepthFrame;

/// How the garment's points are told apart from everything else in a depth frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FineTuneOptions {
    /// Points whose depth along the optical axis differs from the designed point's by more than
    /// this are background or foreground (the thesis's depth band), metres.
    pub depth_band: f64,
    /// Region of interest: only points within this distance of the designed point on every base
    /// axis, metres (0.3 m as the authors' per-axis abort).
    pub roi_half_extent: f64,
    /// Points within this distance of a gripper's point are the gripper, not the garment, metres.
    pub gripper_exclusion: f64,
    /// Points lower than this above the table top are the table, metres.
    pub table_clearance: f64,
    /// Largest joint-space distance between a re-solved waypoint and its verified seed, radians.
    pub max_seed_distance: f64,
}

impl Default for FineTuneOptions {
    fn default() -> FineTuneOptions {
        FineTuneOptions {
            depth_band: 0.35,
            roi_half_extent: 0.3,
            gripper_exclusion: 0.05,
            table_clearance: 0.01,
            max_seed_distance: 0.35,
        }
    }
}

/// An accepted correction, as traced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Correction {
    /// The slot.
    pub slot: usize,
    /// The grasping arm.
    pub arm: Arm,
    /// The designed grasp point.
    pub designed: [f64; 3],
    /// The garment point nearest to it.
    pub nearest: [f64; 3],
    /// The corrected grasp point (nearest + offset).
    pub corrected: [f64; 3],
    /// corrected - designed, metres.
    pub correction: [f64; 3],
    /// The verified sample the IK was seeded from.
    pub seed_correction: [f64; 3],
    /// Largest joint distance of a re-solved waypoint from its seed, radians.
    pub max_seed_distance: f64,
    /// Points in the frame, and those kept as the garment's.
    pub cloud_points: usize,
    /// Points kept as the garment's.
    pub garment_points: usize,
}

/// Why a slot cannot be fine-tuned (the run stops).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FineTuneError {
    /// No garment point within the slot's search radius.
    #[error(
        "fine-tune slot {slot} ({arm} grasp at ({:.3}, {:.3}, {:.3})): no garment point within {radius:.3} m of the designed point (the nearest is {}; {garment} of {cloud} cloud points kept as garment); the garment is not where the strategy expects it",
        designed[0], designed[1], designed[2], nearest.map_or("none".to_string(), |d| format!("{d:.3} m away"))
    )]
    NoGarment {
        /// The slot.
        slot: usize,
        /// The arm.
        arm: Arm,
        /// The designed point.
        designed: [f64; 3],
        /// The search radius.
        radius: f64,
        /// Points in the frame.
        cloud: usize,
        /// Points kept.
        garment: usize,
        /// Distance of the nearest kept point, if any.
        nearest: Option<f64>,
    },
    /// The correction is outside the verified envelope.
    #[error(
        "fine-tune slot {slot}: correction ({:+.3}, {:+.3}, {:+.3}) m is outside the verified envelope ({envelope}); refused (widen the strategy's `fine_tune` max and recompile, or re-grasp)",
        correction[0], correction[1], correction[2]
    )]
    OutsideEnvelope {
        /// The slot.
        slot: usize,
        /// The refused correction.
        correction: [f64; 3],
        /// The envelope.
        envelope: Envelope,
    },
    /// The plan's verified samples do not match its tagged trajectories (a plan bug).
    #[error("fine-tune slot {slot}: {message}; recompile the plan")]
    Inconsistent {
        /// The slot.
        slot: usize,
        /// What does not match.
        message: String,
    },
    /// IK did not find a solution near the verified seed.
    #[error("fine-tune slot {slot}: waypoint {waypoint} of the shifted grasp {message}; refused")]
    Ik {
        /// The slot.
        slot: usize,
        /// Waypoint index over the slot's trajectories.
        waypoint: usize,
        /// What failed.
        message: String,
    },
}

/// Back-projects a depth frame to `base` through `camera`'s calibration (pixels without a reading
/// are skipped).
pub fn point_cloud(frame: &DepthFrame, camera: &Camera) -> Vec<[f64; 3]> {
    let mut out = Vec::new();
    if frame.depth_mm.len() != (frame.width as usize) * (frame.height as usize) {
        return out;
    }
    for v in 0..frame.height {
        for u in 0..frame.width {
            let d = frame.depth_mm[(u + v * frame.width) as usize];
            if d > 0 {
                let p = camera.unproject(u as f64, v as f64, d as f64 / 1000.0);
                out.push([p.x, p.y, p.z]);
            }
        }
    }
    out
}

/// The cloud points that can be the garment near `designed` (see [`FineTuneOptions`]).
pub fn garment_points(
    cloud: &[[f64; 3]],
    camera: &Camera,
    designed: [f64; 3],
    grippers: &[[f64; 3]],
    table_top: f64,
    opts: &FineTuneOptions,
) -> Vec<[f64; 3]> {
    let designed_depth = camera.pose().inverse_transform_point(&Point3::from(designed)).z;
    let pose = camera.pose();
    cloud
        .iter()
        .filter(|p| {
            let depth = pose.inverse_transform_point(&Point3::from(**p)).z;
            (depth - designed_depth).abs() <= opts.depth_band
                && (0..3).all(|i| (p[i] - designed[i]).abs() <= opts.roi_half_extent)
                && p[2] >= table_top + opts.table_clearance
                && grippers.iter().all(|g| dist(g, p) > opts.gripper_exclusion)
        })
        .copied()
        .collect()
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

/// The nearest garment point to the slot's designed point within its search radius, plus the
/// slot's offset, as a correction checked against the envelope.
pub fn propose(
    slot: &FineTuneSlot,
    garment: &[[f64; 3]],
    cloud_points: usize,
) -> Result<([f64; 3], [f64; 3]), FineTuneError> {
    let nearest = garment
        .iter()
        .filter(|p| dist(p, &slot.designed) <= slot.search_radius)
        .min_by(|a, b| dist(a, &slot.designed).total_cmp(&dist(b, &slot.designed)))
        .copied()
        .ok_or(FineTuneError::NoGarment {
            slot: slot.id,
            arm: slot.arm,
            designed: slot.designed,
            radius: slot.search_radius,
            cloud: cloud_points,
            garment: garment.len(),
            nearest: garment.iter().map(|p| dist(p, &slot.designed)).min_by(f64::total_cmp),
        })?;
    let correction: [f64; 3] = std::array::from_fn(|i| nearest[i] + slot.offset[i] - slot.designed[i]);
    if !correction.iter().all(|c| c.is_finite()) || !slot.envelope.contains(correction) {
        return Err(FineTuneError::OutsideEnvelope { slot: slot.id, correction, envelope: slot.envelope });
    }
    Ok((nearest, correction))
}

/// Where the slot's tagged trajectories are: (step, action) of each, in plan order.
pub fn tagged(plan: &Plan, slot: usize) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for (s, step) in plan.steps.iter().enumerate() {
        for (a, action) in step.actions.iter().enumerate() {
            if let Action::Move(t) = action
                && t.fine_tune_slot == Some(slot)
            {
                out.push((s, a));
            }
        }
    }
    out
}

/// The slot's tagged trajectories shifted by `correction` (which must be inside the envelope) and
/// re-solved by IK, each waypoint seeded from the nearest verified sample and refused if the
/// solution is further than `max_seed_distance` from it. The first waypoint of the first
/// trajectory is where the arm already is and stays as planned (as the compiler verified it).
pub fn shift(
    plan: &Plan,
    slot: &FineTuneSlot,
    correction: [f64; 3],
    robot: &Robot,
    opts: &FineTuneOptions,
) -> Result<Shifted, FineTuneError> {
    if !slot.envelope.contains(correction) {
        return Err(FineTuneError::OutsideEnvelope { slot: slot.id, correction, envelope: slot.envelope });
    }
    let inconsistent = |message: String| FineTuneError::Inconsistent { slot: slot.id, message };
    let sample = slot.nearest_sample(correction).ok_or_else(|| inconsistent("no verified samples".into()))?;
    let places = tagged(plan, slot.id);
    let total: usize = places
        .iter()
        .map(|&(s, a)| match &plan.steps[s].actions[a] {
            Action::Move(t) => t.points.len(),
            _ => 0,
        })
        .sum();
    if sample.joints.len() != total {
        return Err(inconsistent(format!(
            "the verified sample has {} waypoints, the tagged trajectories {total}",
            sample.joints.len()
        )));
    }
    let chain = robot.arm(slot.arm);
    let ik = IkOptions { max_restarts: 0, closest_to_seed: true, ..IkOptions::default() };
    let shift = Vector3::from(correction);
    let mut out = Vec::new();
    let mut k = 0;
    let mut worst: f64 = 0.0;
    for &(s, a) in &places {
        let Action::Move(t) = &plan.steps[s].actions[a] else { continue };
        let mut shifted = t.clone();
        for p in shifted.points.iter_mut() {
            let index = k;
            k += 1;
            if index == 0 {
                continue;
            }
            let Some(point) = (match slot.arm {
                Arm::Left => p.left.as_mut(),
                Arm::Right => p.right.as_mut(),
            }) else {
                return Err(inconsistent(format!(
                    "a tagged trajectory of step {s} does not move the {} arm",
                    slot.arm
                )));
            };
            let mut pose = point.pose.to_isometry();
            pose.translation.vector += shift;
            let seed = sample.joints[index];
            let solution = chain.solve_ik(&IkTarget::full(pose), &seed, &ik).map_err(|e| FineTuneError::Ik {
                slot: slot.id,
                waypoint: index,
                message: e.to_string(),
            })?;
            let d = joint_distance(&solution.joints, &seed);
            if d > opts.max_seed_distance {
                return Err(FineTuneError::Ik {
                    slot: slot.id,
                    waypoint: index,
                    message: format!(
                        "solves {d:.3} rad away from its verified seed (limit {:.3} rad)",
                        opts.max_seed_distance
                    ),
                });
            }
            worst = worst.max(d);
            // The designed orientation exactly, the position shifted (no round trip through a
            // rotation matrix).
            let mut shifted_pose = point.pose;
            for (p, c) in shifted_pose.position.iter_mut().zip(correction) {
                *p += c;
            }
            *point = ArmPoint { joints: solution.joints, pose: shifted_pose };
        }
        out.push(((s, a), shifted));
    }
    Ok(Shifted { trajectories: out, seed_correction: sample.correction, max_seed_distance: worst })
}

/// A slot's trajectories after [`shift`].
#[derive(Debug, Clone, PartialEq)]
pub struct Shifted {
    /// Each tagged trajectory, by (step, action) in the plan, shifted and re-solved.
    pub trajectories: Vec<((usize, usize), Trajectory)>,
    /// The verified sample the IK was seeded from.
    pub seed_correction: [f64; 3],
    /// Largest joint distance of a re-solved waypoint from its seed, radians.
    pub max_seed_distance: f64,
}
