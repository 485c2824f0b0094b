//! Strategy drafts from the hanging atlas: for a (shape, configuration), the numbers a strategy
//! author needs for the thesis's manipulation (Fig. 6.2): where the lowest point (the second
//! grasping point) hangs under the holding gripper, which corner of the garment that regrasp ends
//! up holding, and where the *third* grasping point, the corner at the other end of the same edge,
//! hangs once the garment hangs from the second.
//!
//! Atlases hang garments from the right gripper; the regrasp is by the left. Hanging from the left
//! gripper by a corner is the mirror image (in `base` y) of hanging from the right gripper by its
//! lateral partner, so the third corner's offset is the mirrored offset of the second in the
//! third's own corner atlas.

use std::collections::BTreeMap;

use drape_core::{Configuration, Shape};
use drape_robot::Workcell;
use serde::{Deserialize, Serialize};

use crate::SimError;
use crate::atlas::{Atlas, AtlasOptions, AtlasPoint, Corner, Hold, atlas_of};
use crate::garment::GarmentSpec;
use crate::segments::Segments;

/// The measured numbers behind one strategy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Draft {
    /// Shape.
    pub shape: Shape,
    /// The configuration: the segment the right gripper holds at the start.
    pub configuration: Configuration,
    /// That segment's name.
    pub held: String,
    /// Atlas runs behind each figure (instances x seeds).
    pub runs: usize,
    /// Height of the holding gripper while the garment hangs clear of the table, metres.
    pub hold_z: f64,
    /// The lowest point, from the right gripper (base axes, metres).
    pub lowest: AtlasPoint,
    /// The segment the lowest point lies in most often, and in how many runs.
    pub lowest_segment: (String, usize),
    /// The corner nearest the lowest point most often (the second grasping point), and in how
    /// many runs.
    pub second: (Corner, usize),
    /// The third grasping point: the corner at the other end of `second`'s edge.
    pub third: Corner,
    /// Height of the left gripper while the garment hangs from `second` clear of the table, metres.
    pub second_hold_z: f64,
    /// Where `third` hangs from the left gripper holding `second` (base axes, metres).
    pub third_offset: AtlasPoint,
    /// Distance between the second and third corners on the flat garment, metres: how far the
    /// grippers can stretch the garment between them.
    pub span: f64,
}

/// The segment opposite `k` across the garment's vertical mid-line: the one nearest `(1 - u, v)`
/// in relative flat coordinates, or `None` when that is `k` itself (a segment on the mid-line).
pub fn lateral_partner(segments: &Segments, k: Configuration) -> Option<Configuration> {
    let c = segments.get(k).centre_relative;
    let target = [1.0 - c[0], c[1]];
    let d2 = |s: &crate::segments::Segment| {
        (s.centre_relative[0] - target[0]).powi(2) + (s.centre_relative[1] - target[1]).powi(2)
    };
    let best = segments.segments.iter().min_by(|a, b| d2(a).total_cmp(&d2(b)))?;
    (best.configuration != k).then_some(best.configuration)
}

/// Drafts every configuration of `configurations` for `shape`, sharing the corner atlases they
/// need. `progress` is called with a line per atlas computed.
pub fn draft_strategies(
    shape: Shape,
    configurations: &[Configuration],
    workcell: &Workcell,
    opts: &AtlasOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<Draft>, SimError> {
    let reference = GarmentSpec::get(shape, *opts.instances.first().unwrap_or(&1))?.build()?;
    let segments = Segments::of(&reference);
    let mut by_corner: BTreeMap<Corner, Atlas> = BTreeMap::new();
    let mut drafts = Vec::with_capacity(configurations.len());
    for &c in configurations {
        let first = atlas_of(shape, Hold::Configuration(c), workcell, opts)?;
        let runs = first.instances.len() * first.seeds as usize;
        progress(&format!("atlas {shape}/{c} ({}): {} of {runs} runs settled", segments.get(c).name, first.settled));
        let &(second, second_runs) =
            first.lowest_corner.first().ok_or_else(|| SimError::param("atlas", "no run reported a lowest point"))?;
        let third = second.lateral_partner();
        if let std::collections::btree_map::Entry::Vacant(slot) = by_corner.entry(third) {
            let a = atlas_of(shape, Hold::Corner(third), workcell, opts)?;
            progress(&format!("atlas {shape} by its {} corner: {} of {runs} runs settled", third.name(), a.settled));
            slot.insert(a);
        }
        let mirrored = &by_corner[&third];
        // Mirror in y: hanging by `second` from the left is hanging by `third` from the right.
        let p = &mirrored.corners[Corner::ALL.iter().position(|&k| k == second).unwrap_or(0)];
        let third_offset = AtlasPoint {
            segment: None,
            name: format!("{} corner", third.name()),
            mean: [p.mean[0], -p.mean[1], p.mean[2]],
            spread: p.spread,
            distance: p.distance,
        };
        let flat = reference.flat();
        let (a, b) = (flat[second.vertex(&reference) as usize], flat[third.vertex(&reference) as usize]);
        drafts.push(Draft {
            shape,
            configuration: c,
            held: segments.get(c).name.clone(),
            runs,
            hold_z: first.hold_z,
            lowest: first.lowest.clone(),
            lowest_segment: first.lowest_near.first().map_or((String::new(), 0), |s| (s.name.clone(), s.runs)),
            second: (second, second_runs),
            third,
            second_hold_z: mirrored.hold_z,
            third_offset,
            span: ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt(),
        });
    }
    Ok(drafts)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c(n: u8) -> Configuration {
        Configuration::new(n).unwrap()
    }

    #[test]
    fn lateral_partners_are_mirror_images() {
        for shape in Shape::ALL {
            let segments = Segments::of(&GarmentSpec::get(shape, 1).unwrap().build().unwrap());
            for s in &segments.segments {
                if let Some(p) = lateral_partner(&segments, s.configuration) {
                    assert_eq!(lateral_partner(&segments, p), Some(s.configuration), "{shape} {}", s.name);
                    let (a, b) = (s.centre_relative, segments.get(p).centre_relative);
                    assert!((a[0] + b[0] - 1.0).abs() < 0.1 && (a[1] - b[1]).abs() < 0.1, "{shape} {} {}", s.name, p);
                }
            }
        }
    }

    #[test]
    fn t_shirt_partners_by_name() {
        let segments = Segments::of(&GarmentSpec::get(Shape::Tshirt, 2).unwrap().build().unwrap());
        let name = |k: Configuration| segments.get(k).name.clone();
        assert_eq!(name(lateral_partner(&segments, c(9)).unwrap()), "right-hem");
        assert_eq!(name(lateral_partner(&segments, c(1)).unwrap()), "right-sleeve");
        // The collar is on the mid-line.
        assert_eq!(lateral_partner(&segments, c(4)), None);
    }
}

#[cfg(test)]
mod corner_tests {
    use crate::atlas::Corner;
    use crate::garment::GarmentSpec;

    #[test]
    fn corners_are_the_garment_extremities() {
        let towel = GarmentSpec::get(drape_core::Shape::Towel, 1).unwrap().build().unwrap();
        let [w, h] = towel.flat_size();
        for c in Corner::ALL {
            let f = towel.flat()[c.vertex(&towel) as usize];
            let want = c.flat([w, h]);
            assert!((f[0] - want[0]).abs() < 0.03 && (f[1] - want[1]).abs() < 0.03, "{c:?} at {f:?}");
            assert_eq!(c.lateral_partner().lateral_partner(), c);
        }
        // A t-shirt's lower corners are its hem corners, about a body width apart.
        let shirt = GarmentSpec::get(drape_core::Shape::Tshirt, 2).unwrap().build().unwrap();
        let (a, b) = (Corner::BottomLeft.vertex(&shirt), Corner::BottomRight.vertex(&shirt));
        let (fa, fb) = (shirt.flat()[a as usize], shirt.flat()[b as usize]);
        assert!(fa[1] < 0.03 && fb[1] < 0.03, "{fa:?} {fb:?}");
        assert!((fb[0] - fa[0]) > 0.3 && (fb[0] - fa[0]) < shirt.flat_size()[0] * 0.8, "{fa:?} {fb:?}");
    }
}
