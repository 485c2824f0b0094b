//! Fine-tuning a grasp at a plan's [`FineTuneSlot`]: depth frame -> point cloud in `base` through
//! the workcell's camera calibration -> the garment's points inside the slot's search region ->
//! the slot's feature among them (the nearest point, the lowest, the extreme along a direction) ->
//! plus the slot's offset = the correction; then the slot's trajectories are shifted, re-solved and
//! verified with the compiler's checks ([`drape_compiler::correction`]) before anything moves:
//! inside the envelope the compiler verified, or outside it (verified here, at run time), or refused.
//!
//! The thesis's behaviour (nearest cloud point, a +/-0.05 m offset, abort beyond 0.3 m on any
//! axis) is a slot with `offset: [0, 0, 0.05]` (or any sign) and `Envelope::Box { half_extents:
//! [0.3; 3] }`: see the tests.

use drape_compiler::plan::{CORNER_BAND, CORNER_RISE_PENALTY, Envelope, Feature, FineTuneSlot};
use drape_core::Arm;
use drape_perception::corner::{CornerImage, OnnxCornerNet};
use drape_robot::nalgebra::Point3;
use drape_robot::{Camera, PlacedRobot};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

use crate::backend::{CameraFrame, GarmentTruth};

/// How the garment's points are told apart from everything else in a depth frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FineTuneOptions {
    /// Points whose depth along the optical axis differs from the designed point's by more than
    /// this are background or foreground (the thesis's depth band), metres.
    pub depth_band: f64,
    /// Region of interest: only points within this distance of the designed point on every base
    /// axis, metres (0.3 m as the authors' per-axis abort), or within the slot's search region when
    /// that is larger.
    pub roi_half_extent: f64,
    /// Points within this distance of a gripper's point are the gripper, not the garment, metres.
    pub gripper_exclusion: f64,
    /// Points within this distance of the robot's own surface (its collision model at the joints
    /// the frame was taken at: the other gripper, a wrist in view) are the robot, metres; negative:
    /// the robot is left in the cloud.
    #[serde(default = "FineTuneOptions::default_robot_margin")]
    pub robot_margin: f64,
    /// Points lower than this above the table top are the table, metres.
    pub table_clearance: f64,
    /// Largest joint-space distance between a re-solved waypoint and its verified seed, radians.
    pub max_seed_distance: f64,
}

impl FineTuneOptions {
    fn default_robot_margin() -> f64 {
        FineTuneOptions::default().robot_margin
    }
}

impl Default for FineTuneOptions {
    fn default() -> FineTuneOptions {
        FineTuneOptions {
            depth_band: 0.35,
            roi_half_extent: 0.3,
            gripper_exclusion: 0.05,
            robot_margin: 0.02,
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
    /// The garment point the slot's feature picked (the nearest one for `pick nearest`).
    pub nearest: [f64; 3],
    /// The feature, as written (`nearest`, `lowest`, `extreme (0, -1, 0)`).
    #[serde(default)]
    pub feature: String,
    /// Whether the correction lies inside the envelope the compiler verified (otherwise it was
    /// verified here, before anything moved, with the compiler's checks).
    #[serde(default)]
    pub inside_compiled_envelope: bool,
    /// Configurations collision-checked by the run-time verification.
    #[serde(default)]
    pub collision_checks: usize,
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
    /// No garment point within the slot's search region.
    #[error(
        "fine-tune slot {slot} ({arm} grasp at ({:.3}, {:.3}, {:.3})): no garment point within {} around the designed point (the nearest is {}; {garment} of {cloud} cloud points kept as garment); the garment is not where the strategy expects it",
        designed[0], designed[1], designed[2], region, nearest.map_or("none".to_string(), |d| format!("{d:.3} m away"))
    )]
    NoGarment {
        /// The slot.
        slot: usize,
        /// The arm.
        arm: Arm,
        /// The designed point.
        designed: [f64; 3],
        /// The search region.
        region: Envelope,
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
    /// The corner network failed on the slot's image.
    #[error("fine-tune slot {slot}: the corner network ({}) failed: {message}", model.display())]
    Network {
        /// The slot.
        slot: usize,
        /// The network's model folder.
        model: PathBuf,
        /// Why.
        message: String,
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
pub fn point_cloud(frame: &CameraFrame, camera: &Camera) -> Vec<[f64; 3]> {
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

/// What a fine-tune's cloud must leave out besides the background: points near the grippers,
/// the robot's own body where its collision model is known, the table.
#[derive(Clone, Copy)]
pub struct NotGarment<'a> {
    /// Each gripper's point, metres, `base`.
    pub grippers: &'a [[f64; 3]],
    /// The robot placed at the joints the frame was taken at.
    pub robot: Option<&'a PlacedRobot>,
    /// The table top's height, metres.
    pub table_top: f64,
}

impl NotGarment<'_> {
    fn excludes(&self, p: &[f64; 3], opts: &FineTuneOptions) -> bool {
        p[2] < self.table_top + opts.table_clearance
            || self.grippers.iter().any(|g| dist(g, p) <= opts.gripper_exclusion)
            || self.robot.is_some_and(|r| r.contains(p, opts.robot_margin))
    }
}

/// The cloud points that can be the garment near `designed` (see [`FineTuneOptions`]).
pub fn garment_points(
    cloud: &[[f64; 3]],
    camera: &Camera,
    designed: [f64; 3],
    not: NotGarment<'_>,
    opts: &FineTuneOptions,
) -> Vec<[f64; 3]> {
    garment_points_in(cloud, camera, designed, [opts.roi_half_extent; 3], not, opts)
}

/// [`garment_points`] with a region of interest of `roi` half extents (base axes) around
/// `designed`.
pub fn garment_points_in(
    cloud: &[[f64; 3]],
    camera: &Camera,
    designed: [f64; 3],
    roi: [f64; 3],
    not: NotGarment<'_>,
    opts: &FineTuneOptions,
) -> Vec<[f64; 3]> {
    let designed_depth = camera.pose().inverse_transform_point(&Point3::from(designed)).z;
    let pose = camera.pose();
    cloud
        .iter()
        .filter(|p| {
            let depth = pose.inverse_transform_point(&Point3::from(**p)).z;
            (depth - designed_depth).abs() <= opts.depth_band
                && (0..3).all(|i| (p[i] - designed[i]).abs() <= roi[i])
                && !not.excludes(p, opts)
        })
        .copied()
        .collect()
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

/// One measured fine-tune as the camera saw it, for authors measuring a feature offline
/// (`drape sim run --clouds`, `drape sim survey --clouds`): the garment points the feature chose
/// from, what it chose, and, in the simulator, where the garment really was.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FineTuneCloud {
    /// The plan step.
    pub step: usize,
    /// The fine-tune slot.
    pub slot: usize,
    /// The arm that grasps.
    pub arm: Arm,
    /// The feature as a strategy writes it (`lowest`, `corner`, ...).
    pub feature: String,
    /// The designed point, metres, robot base frame.
    pub designed: [f64; 3],
    /// Half extents of the search region around the designed point, metres.
    pub search: [f64; 3],
    /// The other gripper, where it holds the garment (the corner feature measures from it).
    pub holder: Option<[f64; 3]>,
    /// The point the feature picked (before the slot's offset).
    pub picked: [f64; 3],
    /// For a corner: the far end of the other lower edge, taken if the first cannot be grasped.
    pub other_corner: Option<[f64; 3]>,
    /// The garment's points in the region of interest, segmented from the depth frame.
    pub garment: Vec<[f64; 3]>,
    /// Where the garment's mesh really was (simulator only).
    pub truth: Option<GarmentTruth>,
}

impl FineTuneCloud {
    /// Writes the record atomically as `dir/step-NNN.json` (making `dir`) and returns the path.
    pub fn write_into(&self, dir: &std::path::Path) -> std::io::Result<std::path::PathBuf> {
        let path = dir.join(format!("step-{:03}.json", self.step));
        let at = |e: std::io::Error| std::io::Error::new(e.kind(), format!("{}: {e}", path.display()));
        std::fs::create_dir_all(dir).map_err(at)?;
        let json = serde_json::to_vec(self).map_err(std::io::Error::other)?;
        drape_core::write_atomic(&path, &json).map_err(at)?;
        Ok(path)
    }
}

/// Whether `p` lies in the slot's search region around its designed point.
pub fn in_search(slot: &FineTuneSlot, p: &[f64; 3]) -> bool {
    let d = [p[0] - slot.designed[0], p[1] - slot.designed[1], p[2] - slot.designed[2]];
    slot.search.contains(d)
}

/// The slot's feature among the garment points in its search region (the nearest point to the
/// designed point, the lowest, or the furthest along a direction), plus the slot's offset, as a
/// correction (corrected point minus designed point). Whether the correction is inside the
/// compiled envelope is for [`drape_compiler::correction::verify_correction`] to say.
pub fn pick(
    slot: &FineTuneSlot,
    garment: &[[f64; 3]],
    cloud_points: usize,
    holder: Option<[f64; 3]>,
) -> Result<([f64; 3], [f64; 3]), FineTuneError> {
    if slot.feature == Feature::LearnedCorner {
        return Err(FineTuneError::Network {
            slot: slot.id,
            model: PathBuf::new(),
            message: "a learned corner is picked by the corner network (`pick_learned`), not by a rule".into(),
        });
    }
    let candidates: Vec<&[f64; 3]> = garment.iter().filter(|p| in_search(slot, p)).collect();
    let corner = CornerBand::of(garment, &candidates, holder);
    let score = |p: &[f64; 3]| -> f64 {
        match slot.feature {
            Feature::Nearest => -dist(p, &slot.designed),
            Feature::Lowest => -p[2],
            Feature::Extreme { direction: d } => p[0] * d[0] + p[1] * d[1] + p[2] * d[2],
            // Not a point feature (see `span_correction`): the designed point stands.
            Feature::Span { .. } => -dist(p, &slot.designed),
            Feature::Corner => corner.score(p),
            Feature::LearnedCorner => f64::MIN,
        }
    };
    let picked = candidates
        .iter()
        .max_by(|a, b| score(a).total_cmp(&score(b)))
        .copied()
        .copied()
        .ok_or_else(|| no_garment(slot, garment, cloud_points))?;
    let correction: [f64; 3] = std::array::from_fn(|i| picked[i] + slot.offset[i] - slot.designed[i]);
    if !correction.iter().all(|c| c.is_finite()) {
        return Err(FineTuneError::OutsideEnvelope { slot: slot.id, correction, envelope: slot.envelope });
    }
    Ok((picked, correction))
}

/// No garment point in the slot's search region: what was seen instead.
fn no_garment(slot: &FineTuneSlot, garment: &[[f64; 3]], cloud_points: usize) -> FineTuneError {
    FineTuneError::NoGarment {
        slot: slot.id,
        arm: slot.arm,
        designed: slot.designed,
        region: slot.search,
        cloud: cloud_points,
        garment: garment.len(),
        nearest: garment.iter().map(|p| dist(p, &slot.designed)).min_by(f64::total_cmp),
    }
}

/// A [`Feature::LearnedCorner`] slot's pick: of the garment points in the search region, the one
/// whose pixel `net` scores highest, plus the slot's offset as a correction; and, for when that
/// one cannot be grasped, the best-scored point on the other side of the garment's lowest point
/// (horizontally): hanging from a corner, the two corners next to the held one lie on either side
/// of it.
pub fn pick_learned(
    slot: &FineTuneSlot,
    garment: &[[f64; 3]],
    cloud_points: usize,
    net: &OnnxCornerNet,
) -> Result<LearnedPick, FineTuneError> {
    let image = CornerImage::new(garment, slot.designed, slot.search.half_extents());
    let scores = net.scores(&image).map_err(|e| FineTuneError::Network {
        slot: slot.id,
        model: net.dir().to_path_buf(),
        message: e.to_string(),
    })?;
    let correction = |p: [f64; 3]| -> [f64; 3] { std::array::from_fn(|i| p[i] + slot.offset[i] - slot.designed[i]) };
    let picked = image.best(&scores, |p| in_search(slot, p)).ok_or_else(|| no_garment(slot, garment, cloud_points))?;
    let other = garment.iter().min_by(|a, b| a[2].total_cmp(&b[2])).and_then(|l| {
        let away = [picked[0] - l[0], picked[1] - l[1]];
        image
            .best(&scores, |p| in_search(slot, p) && (p[0] - l[0]) * away[0] + (p[1] - l[1]) * away[1] < 0.0)
            .map(|p| (p, correction(p)))
    });
    let c = correction(picked);
    if !c.iter().all(|v| v.is_finite()) {
        return Err(FineTuneError::OutsideEnvelope { slot: slot.id, correction: c, envelope: slot.envelope });
    }
    Ok(LearnedPick { picked, correction: c, other: other.filter(|(_, c)| c.iter().all(|v| v.is_finite())) })
}

/// What [`pick_learned`] took.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearnedPick {
    /// The garment point.
    pub picked: [f64; 3],
    /// Its correction (with the slot's offset).
    pub correction: [f64; 3],
    /// The best point on the other side of the lowest point, and its correction.
    pub other: Option<([f64; 3], [f64; 3])>,
}

/// Where [`Feature::Corner`] measures from: the garment's lowest point, and the height band above it
/// that candidates must lie in.
struct CornerBand {
    lowest: Option<[f64; 3]>,
    band: f64,
}

impl CornerBand {
    fn of(garment: &[[f64; 3]], candidates: &[&[f64; 3]], holder: Option<[f64; 3]>) -> CornerBand {
        // The corner's edge starts at the garment's lowest point, wherever it is: a search region
        // cut above the table (where the fingers clear it) must not make its floor the bottom.
        let lowest = garment.iter().min_by(|a, b| a[2].total_cmp(&b[2])).copied();
        // The band: a fraction of the hanging depth below the gripper that holds the garment (or
        // below the highest candidate without one).
        let top = holder.map(|h| h[2]).unwrap_or_else(|| candidates.iter().map(|p| p[2]).fold(f64::MIN, f64::max));
        let band = lowest.map_or(0.0, |l| CORNER_BAND * (top - l[2]).max(0.0));
        CornerBand { lowest, band }
    }

    fn score(&self, p: &[f64; 3]) -> f64 {
        match self.lowest {
            Some(l) if p[2] <= l[2] + self.band => {
                ((p[0] - l[0]).powi(2) + (p[1] - l[1]).powi(2)).sqrt() - CORNER_RISE_PENALTY * (p[2] - l[2])
            }
            _ => f64::MIN,
        }
    }
}

/// The far end of the *other* lowest edge, for a [`Feature::Corner`] slot whose first pick
/// `first` cannot be grasped: the best corner candidate on the other side of the garment's lowest
/// point (horizontally). Hanging from a corner, a rectangle's two lower edges run from its lowest
/// corner to the two corners adjacent to the held one, in opposite directions: either end makes
/// the held corner and the grasped one the two ends of an edge. `None` for other features, or
/// when no candidate lies on the other side.
pub fn other_corner(
    slot: &FineTuneSlot,
    garment: &[[f64; 3]],
    holder: Option<[f64; 3]>,
    first: [f64; 3],
) -> Option<([f64; 3], [f64; 3])> {
    if slot.feature != Feature::Corner {
        return None;
    }
    let candidates: Vec<&[f64; 3]> = garment.iter().filter(|p| in_search(slot, p)).collect();
    let corner = CornerBand::of(garment, &candidates, holder);
    let l = corner.lowest?;
    let away = [first[0] - l[0], first[1] - l[1]];
    let picked = candidates
        .into_iter()
        .filter(|p| (p[0] - l[0]) * away[0] + (p[1] - l[1]) * away[1] < 0.0 && corner.score(p) > f64::MIN)
        .max_by(|a, b| corner.score(a).total_cmp(&corner.score(b)))
        .copied()?;
    let correction: [f64; 3] = std::array::from_fn(|i| picked[i] + slot.offset[i] - slot.designed[i]);
    correction.iter().all(|c| c.is_finite()).then_some((picked, correction))
}

/// The correction of a span slot ([`Feature::Span`]): how far the slot's arm moves along the slot's
/// axis from its designed end so that the grippers end `fraction` of `span` apart, where `span` is
/// the distance between the two grippers when the second one closed on the garment (the cloth
/// between them hung free then, so it is at least that long: a towel's edge hangs straight from
/// its corner, 86-91% of its length in the simulator). Never closer than `now` (their separation
/// along the axis now), never beyond the verified envelope. Returns the correction.
pub fn span_correction(slot: &FineTuneSlot, span: f64, now: f64) -> Option<[f64; 3]> {
    let Feature::Span { fraction, axis, designed_separation } = slot.feature else { return None };
    if !(span.is_finite() && now.is_finite()) {
        return None;
    }
    let reach = (0..3).map(|i| slot.envelope.half_extents()[i] * axis[i].abs()).fold(0.0, f64::max);
    let (lo, hi) = (designed_separation - reach, designed_separation + reach);
    let want = (fraction * span).max(now).clamp(lo, hi);
    Some(axis.map(|a| a * (want - designed_separation)))
}

/// The thesis's rule: [`pick`], refused outside the envelope the compiler verified (for callers
/// without the run-time verification).
pub fn propose(
    slot: &FineTuneSlot,
    garment: &[[f64; 3]],
    cloud_points: usize,
) -> Result<([f64; 3], [f64; 3]), FineTuneError> {
    let (picked, correction) = pick(slot, garment, cloud_points, None)?;
    if !slot.envelope.contains(correction) {
        return Err(FineTuneError::OutsideEnvelope { slot: slot.id, correction, envelope: slot.envelope });
    }
    Ok((picked, correction))
}

pub use drape_compiler::correction::tagged;

#[cfg(test)]
mod tests {
    use super::*;
    use drape_compiler::plan::{Envelope, VerifiedEnvelope};

    /// A rigid 40 x 70 cm sheet hanging from its corner A at `holder`: its diagonal vertical, in the
    /// plane x = holder x, sampled every centimetre. Returns the points and where corner D (the far
    /// end of the lower short edge, next to A) and corner C (the bottom) are.
    fn sheet_from_a_corner(holder: [f64; 3]) -> (Vec<[f64; 3]>, [f64; 3], [f64; 3]) {
        let (w, h) = (0.40, 0.70);
        let diag = f64::hypot(w, h);
        let at = |u: f64, v: f64| {
            let down = (u * w + v * h) / diag;
            let side = (-u * h + v * w) / diag;
            [holder[0], holder[1] + side, holder[2] - down]
        };
        let mut points = Vec::new();
        for i in 0..=40 {
            for j in 0..=70 {
                points.push(at(i as f64 / 100.0, j as f64 / 100.0));
            }
        }
        (points, at(0.0, h), at(w, h))
    }

    fn corner_slot(designed: [f64; 3], search: Envelope) -> FineTuneSlot {
        FineTuneSlot {
            id: 0,
            step: 0,
            arm: Arm::Right,
            designed,
            feature: Feature::Corner,
            search,
            offset: [0.0; 3],
            envelope: Envelope::Box { half_extents: [0.04; 3] },
            verified: VerifiedEnvelope { resolution: 0.02, samples: Vec::new() },
            ramp: false,
        }
    }

    #[test]
    fn the_corner_is_the_far_end_of_the_lowest_edge() {
        let holder = [0.6, 0.2, 0.7];
        let (sheet, d, _) = sheet_from_a_corner(holder);
        let slot = corner_slot([0.6, 0.15, 0.1], Envelope::Box { half_extents: [0.25, 0.45, 0.40] });
        let (picked, _) = pick(&slot, &sheet, sheet.len(), Some(holder)).unwrap();
        assert!(dist(&picked, &d) <= 0.02, "picked {picked:?}, corner {d:?}");
    }

    /// The far end of the lowest edge cannot be grasped: the best corner candidate on the other side
    /// of the lowest point, in the same band; none for a feature that is not a corner.
    #[test]
    fn the_other_corner_lies_across_the_lowest_point() {
        let holder = [0.6, 0.2, 0.7];
        let (sheet, d, c) = sheet_from_a_corner(holder);
        let slot = corner_slot([0.6, 0.15, 0.1], Envelope::Box { half_extents: [0.25, 0.45, 0.40] });
        let (picked, _) = pick(&slot, &sheet, sheet.len(), Some(holder)).unwrap();
        let (other, correction) = other_corner(&slot, &sheet, Some(holder), picked).expect("a candidate");
        assert!((other[1] - c[1]) * (d[1] - c[1]) < 0.0, "other {other:?}, lowest {c:?}, first {d:?}");
        assert!(other[2] <= c[2] + CORNER_BAND * (holder[2] - c[2]) + 1e-9);
        assert!(in_search(&slot, &other));
        assert_eq!(correction, std::array::from_fn(|i| other[i] - slot.designed[i]));
        let nearest = FineTuneSlot { feature: Feature::Nearest, ..slot };
        assert_eq!(other_corner(&nearest, &sheet, Some(holder), picked), None);
    }

    /// A search region cut above the table (where the fingers clear it) leaves the garment's
    /// bottom out; the edge still starts at the real bottom, not at the region's floor.
    #[test]
    fn a_region_cut_above_the_bottom_still_measures_from_the_real_lowest_point() {
        let holder = [0.6, 0.2, 0.6];
        let (sheet, d, c) = sheet_from_a_corner(holder);
        let slot = corner_slot([0.6, 0.15, 0.1], Envelope::Box { half_extents: [0.25, 0.45, 0.20] });
        assert!(!in_search(&slot, &c) && in_search(&slot, &d));
        let (picked, _) = pick(&slot, &sheet, sheet.len(), Some(holder)).unwrap();
        assert!(dist(&picked, &d) <= 0.02, "picked {picked:?}, corner {d:?}");
        assert!(in_search(&slot, &picked));
    }

    #[test]
    fn a_fine_tune_cloud_is_written_whole_or_not_at_all() {
        let cloud = FineTuneCloud {
            step: 7,
            slot: 1,
            arm: Arm::Right,
            feature: "corner".into(),
            designed: [0.6, 0.15, 0.1],
            search: [0.25, 0.3, 0.285],
            holder: Some([0.6, 0.2, 0.7]),
            picked: [0.6, 0.1, 0.05],
            other_corner: None,
            garment: vec![[0.6, 0.1, 0.05], [0.61, 0.12, 0.06]],
            truth: Some(GarmentTruth {
                vertices: vec![[0.6, 0.1, 0.05]],
                flat: vec![[0.0, 0.0]],
                flat_size: [0.4, 0.6],
            }),
        };
        let dir = tempfile::tempdir().unwrap();
        let path = cloud.write_into(&dir.path().join("run.clouds")).unwrap();
        assert_eq!(path.file_name().unwrap(), "step-007.json");
        let back: FineTuneCloud = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        assert_eq!(back, cloud);
        // A folder that cannot be made: an error that names the file, and nothing half written.
        let blocked = dir.path().join("file");
        std::fs::write(&blocked, b"x").unwrap();
        let e = cloud.write_into(&blocked).unwrap_err();
        assert!(e.to_string().contains("step-007.json"), "{e}");
        assert_eq!(std::fs::read(&blocked).unwrap(), b"x");
    }
}
