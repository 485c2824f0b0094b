//! Scenes: a garment dropped crumpled on the table, grasped at a segment's point, lifted to the
//! holding pose and left to settle into its hanging known configuration.
//!
//! **Holding pose.** The lab's holding point is (0.55, 0.01, 0.40) in `base` (the authors' CSVs),
//! gripper pointing down with the fingers closing along base x ([`hold_orientation`]). A garment
//! that could reach the table from there is held higher: the gripper rises until the grasped
//! vertex's longest path along the cloth (times 0.95: a hanging garment never drops its full edge
//! path) plus [`SceneOptions::clearance`] fits above the table top, but no higher than
//! [`SceneOptions::hold_max_z`] = 0.55 m, where the grasp point still shows near the top of the
//! configuration camera's image. The longest garments (jeans by a hem, the largest towels by a
//! corner) then still rest their lowest part on the table, as they would in the lab.

use std::sync::Arc;

use drape_core::{Arm, Configuration, Shape};
use drape_robot::{Table, Workcell};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier_cloth_core::Vec3;
use serde::{Deserialize, Serialize};

use crate::SimError;
use crate::garment::{GarmentMesh, GarmentSpec, Layer};
use crate::physics::{SimSettings, World, hold_orientation};
use crate::segments::Segments;

/// How scenes are run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SceneOptions {
    /// Solver settings for the final settling (and everything else unless `fast` is set).
    pub settings: SimSettings,
    /// Cheaper solver settings for the drop and the lift, whose stretch does not show in the end.
    pub fast: Option<SimSettings>,
    /// The holding point in `base`, metres.
    pub hold: [f64; 3],
    /// The highest the holding point is raised to keep a long garment off the table, metres.
    pub hold_max_z: f64,
    /// Gap kept between the lowest reachable point and the table, metres.
    pub clearance: f64,
    /// Gripper speed while lifting, m/s.
    pub lift_speed: f64,
    /// Longest time the dropped garment gets to come to rest on the table, seconds.
    pub drop_time: f64,
    /// Longest time the hanging garment gets to settle, seconds.
    pub settle_time: f64,
    /// The garment counts as settled once no vertex moved faster than this on average over a
    /// quarter of a second, m/s.
    pub settle_speed: f64,
    /// How far from the segment's centre a grasp may land (0 = at the centre, 1 = up to the
    /// border with the nearest segment).
    pub jitter: f64,
    /// Extra velocity damping while settling, 1/s (does not change the equilibrium).
    pub settle_damping: f64,
    /// How the garment is crumpled before it is dropped on the table ([`drop_crumpled`]); `None`:
    /// the shape's calibrated preset ([`Crumple::for_shape`]).
    #[serde(default)]
    pub crumple: Option<Crumple>,
}

/// How [`drop_crumpled`] crumples a garment: accordion passes over the flat garment, then the
/// folded sheet is hung up from a random vertex, tilted, dropped from a little above the table and
/// tossed sideways.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Crumple {
    /// Accordion passes (length-keeping sine waves), each crossing the one before at about a right
    /// angle.
    pub accordions: u32,
    /// Range of the fraction of its length along its direction an accordion keeps.
    pub squeeze: [f64; 2],
    /// Range of the accordions' wavelength, metres.
    pub wavelength: [f64; 2],
    /// Largest tilt of the hung-up sheet away from vertical, radians (pi/2 lays it flat).
    pub tilt: f64,
    /// Height of the sheet's lowest point above the table when it is let go, metres.
    pub height: f64,
    /// Largest horizontal toss, m/s.
    pub toss: f64,
}

impl Crumple {
    /// The preset of `shape`, calibrated so that the mean starting coverage of each shape lies
    /// within the thesis's real range (27.8% on average, 22-41%; measured in the crate README over
    /// garments drawn at random). Stiff single-layer towels and denim spring open as they fall and
    /// get three accordions; the soft two-layer tops collapse into themselves (the simulator has no
    /// self-collision, so layers do not hold each other apart) and get two gentle ones; sweaters,
    /// the heaviest and softest, are also tilted and tossed more.
    pub fn for_shape(shape: Shape) -> Crumple {
        let gentle = Crumple {
            accordions: 2,
            squeeze: [0.72, 0.92],
            wavelength: [0.1, 0.25],
            tilt: 0.25,
            height: 0.01,
            toss: 0.3,
        };
        match shape {
            Shape::Towel => Crumple { accordions: 3, squeeze: [0.45, 0.75], ..gentle },
            Shape::Jeans => Crumple { accordions: 3, squeeze: [0.45, 0.8], ..gentle },
            Shape::Sweater => Crumple { tilt: 0.45, toss: 0.45, ..gentle },
            Shape::Tshirt | Shape::Shirt => gentle,
        }
    }

    fn validate(&self) -> Result<(), SimError> {
        let ok = |r: [f64; 2], lo: f64, hi: f64| {
            r[0].is_finite() && r[1].is_finite() && lo <= r[0] && r[0] <= r[1] && r[1] <= hi
        };
        if self.accordions > 6 {
            return Err(SimError::param("crumple.accordions", format!("{} must be at most 6", self.accordions)));
        }
        if !ok(self.squeeze, 0.1, 1.0) {
            return Err(SimError::param("crumple.squeeze", "a range [lo, hi] within 0.1..=1"));
        }
        if !ok(self.wavelength, 0.02, 2.0) {
            return Err(SimError::param("crumple.wavelength", "a range [lo, hi] within 0.02..=2 m"));
        }
        for (v, name, hi) in
            [(self.tilt, "crumple.tilt", 1.6), (self.height, "crumple.height", 1.0), (self.toss, "crumple.toss", 3.0)]
        {
            if !(v.is_finite() && (0.0..=hi).contains(&v)) {
                return Err(SimError::param(name, format!("{v} must be between 0 and {hi}")));
            }
        }
        Ok(())
    }
}

impl Default for SceneOptions {
    fn default() -> Self {
        SceneOptions {
            settings: SimSettings::default(),
            fast: Some(SimSettings { rate_hz: 240.0, iterations: 2, ..SimSettings::default() }),
            hold: [0.55, 0.01, 0.40],
            hold_max_z: 0.55,
            clearance: 0.03,
            lift_speed: 0.5,
            drop_time: 1.6,
            settle_time: 6.0,
            settle_speed: 0.02,
            jitter: 0.6,
            settle_damping: 2.0,
            crumple: None,
        }
    }
}

impl SceneOptions {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), SimError> {
        self.settings.validate()?;
        if let Some(c) = &self.crumple {
            c.validate()?;
        }
        if let Some(f) = &self.fast {
            f.validate()?;
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !finite(&self.hold) || !finite(&[self.hold_max_z, self.clearance]) {
            return Err(SimError::param("hold", "the holding point must be finite"));
        }
        for (v, name, lo, hi) in [
            (self.lift_speed, "lift_speed", 0.01, 5.0),
            (self.drop_time, "drop_time", 0.0, 30.0),
            (self.settle_time, "settle_time", 0.0, 60.0),
            (self.settle_speed, "settle_speed", 1e-4, 1.0),
            (self.jitter, "jitter", 0.0, 1.0),
            (self.settle_damping, "settle_damping", 0.0, 50.0),
        ] {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err(SimError::param(name, format!("{v} must be between {lo} and {hi}")));
            }
        }
        Ok(())
    }
}

/// A deterministic random generator for one job of a seeded run: the same `(seed, key)` always gives
/// the same stream, different keys independent streams (SplitMix64 over the key).
pub fn job_rng(seed: u64, key: &[u64]) -> ChaCha8Rng {
    let mut h = seed ^ 0x9E37_79B9_7F4A_7C15;
    for &k in key {
        h = splitmix(h ^ splitmix(k.wrapping_add(0x632B_E59B_D9B4_E019)));
    }
    ChaCha8Rng::seed_from_u64(h)
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Positions of the flat garment lying face up with its pattern centre at `centre` (base), turned
/// by `yaw` about base z; the layers `gap` apart (front on top).
pub fn flat_positions(garment: &GarmentMesh, centre: [f64; 3], yaw: f64, gap: f64) -> Vec<Vec3> {
    let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
    garment
        .rest()
        .iter()
        .zip(garment.layers())
        .map(|(p, layer)| {
            let lift = match layer {
                Layer::Front => gap / 2.0,
                Layer::Back => -gap / 2.0,
                Layer::Seam => 0.0,
            };
            // Pattern x -> base x, pattern z (hem to top) -> base +y, layer normal -> base +z.
            let q = rot * Vector3::new(p.x, p.z, lift);
            Vec3::new(centre[0] + q.x, centre[1] + q.y, centre[2] + q.z)
        })
        .collect()
}

/// Drops the garment crumpled onto the table, as a robot letting go of it would: the flat garment
/// is pushed together into a random accordion (a length-keeping sine wave), hung up edge-on above
/// the table from a random vertex, tilted by up to 35 degrees, and released with a random horizontal
/// toss of up to 0.8 m/s, its lowest point 1 cm above the table near the table's centre. It falls
/// over and piles up in folds; the simulation runs until it rests (at most `opts.drop_time`).
pub fn drop_crumpled(
    garment: Arc<GarmentMesh>,
    workcell: &Workcell,
    opts: &SceneOptions,
    rng: &mut impl Rng,
) -> Result<World, SimError> {
    opts.validate()?;
    let table = &workcell.table;
    let gap = 0.004;
    // Work in the pattern plane: (x, z) in-plane, then the height above it.
    let mut pts: Vec<[f64; 3]> = garment
        .rest()
        .iter()
        .zip(garment.layers())
        .map(|(p, l)| {
            let h = match l {
                Layer::Front => gap / 2.0,
                Layer::Back => -gap / 2.0,
                Layer::Seam => 0.0,
            };
            [p.x, p.z, h]
        })
        .collect();
    // Crossing accordion folds, so the garment lands crumpled like a dropped one (the thesis's
    // runs start at 27.8% coverage), not merely wrinkled.
    let c = &opts.crumple.unwrap_or_else(|| Crumple::for_shape(garment.spec().shape));
    let mut dir: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    for _ in 0..c.accordions {
        let lambda = rng.random_range(c.wavelength[0]..=c.wavelength[1]);
        let squeeze = rng.random_range(c.squeeze[0]..=c.squeeze[1]);
        accordion(&mut pts, [dir.cos(), dir.sin()], lambda, squeeze);
        dir += std::f64::consts::FRAC_PI_2 + rng.random_range(-0.5..0.5);
    }
    // Hang the sheet from a random vertex: in-plane "down" points from it to the centroid.
    let n = pts.len();
    let top = pts[rng.random_range(0..n)];
    let centroid = pts.iter().fold([0.0; 2], |c, p| [c[0] + p[0] / n as f64, c[1] + p[1] / n as f64]);
    let mut down = [centroid[0] - top[0], centroid[1] - top[1]];
    let len = (down[0] * down[0] + down[1] * down[1]).sqrt();
    down = if len > 1e-6 { [down[0] / len, down[1] / len] } else { [0.0, -1.0] };
    let side = [-down[1], down[0]];
    let yaw: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let tilt: f64 = rng.random_range(-c.tilt..=c.tilt);
    // Base-frame axes of the sheet: `side` horizontal, `down` mostly -z, the normal horizontal.
    let horizontal = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
    let normal0 = Vector3::new(-yaw.sin(), yaw.cos(), 0.0);
    let tilt_rot = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(horizontal), tilt);
    let down_b = tilt_rot * -Vector3::z();
    let normal_b = tilt_rot * normal0;
    let mut placed: Vec<Vector3<f64>> = pts
        .iter()
        .map(|p| {
            let (dx, dz) = (p[0] - top[0], p[1] - top[1]);
            let along = dx * down[0] + dz * down[1];
            let across = dx * side[0] + dz * side[1];
            down_b * along + horizontal * across + normal_b * p[2]
        })
        .collect();
    let low = placed.iter().map(|p| p.z).fold(f64::MAX, f64::min);
    let mid = placed.iter().fold(Vector3::zeros(), |a, p| a + p) / n as f64;
    let target = Vector3::new(
        table.top_center[0] + rng.random_range(-0.1..0.1),
        table.top_center[1] + rng.random_range(-0.15..0.15),
        table.top_z() + c.height - low,
    );
    let shift = Vector3::new(target.x - mid.x, target.y - mid.y, target.z);
    for p in &mut placed {
        *p += shift;
    }
    let positions: Vec<Vec3> = placed.iter().map(|p| Vec3::new(p.x, p.y, p.z)).collect();
    let mut world = World::new(garment, &positions, Some(table.clone()), opts.fast.unwrap_or(opts.settings))?;
    world.set_floor(Some(workcell.floor_z))?;
    let toss_dir: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let toss = rng.random_range(0.0..=c.toss);
    world.set_velocity_all(Vec3::new(toss * toss_dir.cos(), toss * toss_dir.sin(), 0.0))?;
    // Let it fall, then until it lies still.
    let fall = opts.drop_time.min(0.6);
    world.advance(fall)?;
    world.set_extra_damping(opts.settle_damping);
    world.settle((opts.drop_time - fall).max(0.0), opts.settle_speed * 2.0, 0.2)?;
    world.set_extra_damping(0.0);
    Ok(world)
}

/// Smoothstep: 0 at 0, 1 at 1, zero slope at both ends.
pub(crate) fn ease(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * (3.0 - 2.0 * s)
}

/// Moves a gripper along a straight line to `to` (keeping its orientation) at `speed`, easing in
/// and out.
pub fn move_gripper(world: &mut World, arm: Arm, to: [f64; 3], speed: f64) -> Result<(), SimError> {
    let from = world.gripper_pose(arm);
    let start = from.translation.vector;
    let end = Vector3::from(to);
    let duration = ((end - start).norm() / speed).max(world.settings().dt());
    world.advance_with(duration, |w, s| {
        let p = start + (end - start) * ease(s);
        w.set_gripper_pose(arm, Isometry3::from_parts(Translation3::from(p), from.rotation))
    })
}

/// How high to hold a garment grasped at `vertex` so that it hangs clear of the table (see the
/// module docs).
pub fn hold_height(garment: &GarmentMesh, vertex: u32, table: &Table, opts: &SceneOptions) -> f64 {
    let reach = garment.geodesic_from(vertex).into_iter().filter(|d| d.is_finite()).fold(0.0, f64::max);
    (table.top_z() + 0.95 * reach + opts.clearance).clamp(opts.hold[2], opts.hold_max_z.max(opts.hold[2]))
}

/// Grasps the cloth at `vertex` with `arm` (gripper pointing down onto the vertex, pinching the
/// layer there: [`World::close_gripper_on`]), lifts it
/// straight up to the holding height, carries it to the holding point and lets it settle. Returns
/// how many vertices the gripper caught and whether the garment settled.
pub fn grasp_and_hang(
    world: &mut World,
    arm: Arm,
    vertex: u32,
    opts: &SceneOptions,
) -> Result<(usize, bool), SimError> {
    let p = world.positions()[vertex as usize];
    let table = world.table().cloned();
    let z = match &table {
        Some(t) => hold_height(world.garment(), vertex, t, opts),
        None => opts.hold[2],
    };
    world.set_gripper_pose(arm, Isometry3::from_parts(Translation3::new(p.x, p.y, p.z), hold_orientation()))?;
    let caught = world.close_gripper_on(arm, vertex)?;
    world.advance(world.settings().close_time)?;
    move_gripper(world, arm, [p.x, p.y, z], opts.lift_speed)?;
    move_gripper(world, arm, [opts.hold[0], opts.hold[1], z], opts.lift_speed)?;
    world.set_settings(opts.settings)?;
    world.set_extra_damping(opts.settle_damping);
    let settled = world.settle(opts.settle_time, opts.settle_speed, 0.25)?;
    world.set_extra_damping(0.0);
    Ok((caught, settled))
}

/// The result of hanging a garment (what `drape sim hang --format json` prints).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hang {
    /// Shape.
    pub shape: Shape,
    /// Known configuration (the grasped segment).
    pub configuration: Configuration,
    /// Garment instance (0 for a garment drawn at random, `GarmentSpec::random`).
    pub instance: u8,
    /// The seed of the run.
    pub seed: u64,
    /// Flat garment's bounding box `[w, h]`, metres.
    pub flat_size: [f64; 2],
    /// Grasp point on the flat garment, metres from the box's lower-left corner.
    pub grasp_flat: [f64; 2],
    /// The holding gripper's point in `base`, metres.
    pub grasp: [f64; 3],
    /// The lowest point of the hanging garment in `base`, metres.
    pub lowest_point: [f64; 3],
    /// The largest edge length over its rest length.
    pub max_stretch: f64,
    /// Whether the garment came to rest within the settling time.
    pub settled: bool,
    /// Mesh vertices.
    pub vertices: usize,
    /// Vertices the gripper caught.
    pub caught: usize,
    /// Simulated seconds (drop, grasp, lift, settle).
    pub simulated_s: f64,
}

/// Drops `spec` on the table of `workcell`, grasps it in `configuration`'s segment (jittered),
/// lifts it and lets it settle; deterministic for `seed`. Returns the settled world too, for
/// rendering and further manipulation.
pub fn hang(
    spec: &GarmentSpec,
    configuration: Configuration,
    seed: u64,
    workcell: &Workcell,
    opts: &SceneOptions,
) -> Result<(World, Hang), SimError> {
    opts.validate()?;
    let garment = Arc::new(spec.build()?);
    let segments = Segments::of(&garment);
    let mut rng = job_rng(seed, &[spec.shape.index() as u64, spec.garment_ref().key(), configuration.get() as u64]);
    let vertex = segments.grasp_vertex(&garment, configuration, opts.jitter, &mut rng)?;
    let mut world = drop_crumpled(garment.clone(), workcell, opts, &mut rng)?;
    let (caught, settled) = grasp_and_hang(&mut world, Arm::Right, vertex, opts)?;
    let report = hang_report(&world, configuration, seed, vertex, caught, settled);
    Ok((world, report))
}

/// The [`Hang`] report of a world holding its garment with the right gripper.
pub fn hang_report(
    world: &World,
    configuration: Configuration,
    seed: u64,
    vertex: u32,
    caught: usize,
    settled: bool,
) -> Hang {
    let g = world.garment();
    let grasp = world.gripper_pose(Arm::Right).translation.vector;
    Hang {
        shape: g.spec().shape,
        configuration,
        instance: g.spec().instance,
        seed,
        flat_size: g.flat_size(),
        grasp_flat: g.flat()[vertex as usize],
        grasp: [grasp.x, grasp.y, grasp.z],
        lowest_point: world.lowest_vertex().1,
        max_stretch: world.measured_stretch(),
        settled,
        vertices: g.vertex_count(),
        caught,
        simulated_s: world.time(),
    }
}

/// Maps the in-plane coordinate along `d` onto a sine wave `A sin(k t)` with wavelength `lambda`
/// and the amplitude that shortens lengths along `d` by `squeeze`, keeping arc length.
fn accordion(pts: &mut [[f64; 3]], d: [f64; 2], lambda: f64, squeeze: f64) {
    let k = std::f64::consts::TAU / lambda;
    // Arc length per unit of t for amplitude a, by quadrature over one period.
    let ratio = |a: f64| {
        let n = 64;
        (0..n)
            .map(|i| (1.0 + (a * k * (std::f64::consts::TAU * (i as f64 + 0.5) / n as f64).cos()).powi(2)).sqrt())
            .sum::<f64>()
            / n as f64
    };
    let (mut lo, mut hi) = (0.0, 10.0 / k);
    for _ in 0..60 {
        let mid = (lo + hi) / 2.0;
        if ratio(mid) < 1.0 / squeeze { lo = mid } else { hi = mid }
    }
    let a = (lo + hi) / 2.0;
    let proj: Vec<f64> = pts.iter().map(|p| p[0] * d[0] + p[1] * d[1]).collect();
    let start = proj.iter().copied().fold(f64::MAX, f64::min);
    let end = proj.iter().copied().fold(f64::MIN, f64::max);
    // Table of arc length against t, from `start`.
    let step = 0.0005;
    let mut table = vec![(0.0, 0.0)];
    let (mut t, mut arc) = (0.0, 0.0);
    while arc < end - start + step {
        let slope = a * k * (k * (t + step / 2.0)).cos();
        arc += step * (1.0 + slope * slope).sqrt();
        t += step;
        table.push((t, arc));
    }
    for (p, x) in pts.iter_mut().zip(proj) {
        let target = x - start;
        let j = table.partition_point(|e| e.1 < target).min(table.len() - 1);
        let t = if j == 0 {
            0.0
        } else {
            let (t0, a0) = table[j - 1];
            let (t1, a1) = table[j];
            t0 + (t1 - t0) * ((target - a0) / (a1 - a0).max(1e-12))
        };
        let shift = t - target;
        p[0] += shift * d[0];
        p[1] += shift * d[1];
        p[2] += a * (k * t).sin();
    }
}
