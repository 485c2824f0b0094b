//! Garment models: dimensions, fabrics, the four instances of each shape, and their cloth meshes.
//!
//! Every garment is meshed in its *pattern frame*: the flat garment lies in the x-z plane centred on
//! the origin, x across the garment (the wearer's right is -x), z from the hem (-z) to the shoulders
//! or the waist (+z); sewn garments have a front panel and a back panel that coincide at rest and
//! share the vertices of their seams. *Flat coordinates* `[u, v]` are metres from the lower-left
//! corner of the flat garment's bounding box (`u = x - x_min`, `v = z - z_min`).
//!
//! Towels are one layer ([`GridBuilder`]); t-shirts, shirts and sweaters use rapier-cloth-core's
//! parametric [`TShirtPattern`] (sewn, round neck, open hem and cuffs); jeans are meshed here in
//! the same way (two straight legs, open waist and leg hems, sewn side seams, inseams and crotch).

use std::collections::BTreeMap;

use drape_core::Shape;
pub use drape_perception::dataset::WeightClass;
use rapier_cloth_core::garment::{GarmentLayers, Layer as PatternLayer, NeckShape, SeamJoin, TShirtPattern};
use rapier_cloth_core::{ClothMaterial, ClothMesh, GridBuilder, Vec3};
use serde::{Deserialize, Serialize};

use crate::SimError;

/// Which panel a vertex belongs to. Seam vertices belong to both panels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Layer {
    /// The front panel (the top one when the garment lies face up); a towel's only layer.
    Front,
    /// The back panel.
    Back,
    /// A seam vertex shared by both panels.
    Seam,
}

/// The material of a garment: what the cloth solver needs, in SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Fabric {
    /// Mass per area of one layer, kg/m².
    pub surface_density: f64,
    /// XPBD stretch compliance of the mesh edges; 0 keeps edges inextensible (the solver then adds
    /// long-range tethers to the grasped vertices, which keeps a hanging garment from sagging).
    pub stretch_compliance: f64,
    /// Bending rigidity per unit width, N·m (KES-style: about 3e-6 for jersey knit, 1e-5 for
    /// shirting, 3e-5 for terry, 1e-4 for denim). Converted to the hinges' XPBD compliance with the
    /// discrete-shell factor `3 |e|² / (A1 + A2)`, so it does not depend on the mesh spacing.
    pub bending_rigidity: f64,
    /// Air damping of the cloth's velocity, 1/s.
    pub damping: f64,
    /// Coulomb friction coefficient of the fabric (combined with the table's).
    pub friction: f64,
}

impl Fabric {
    fn validate(&self) -> Result<(), String> {
        let ok = |v: f64| v.is_finite() && v >= 0.0;
        if !(self.surface_density.is_finite() && self.surface_density > 0.0) {
            return Err(format!("surface_density {} kg/m² must be positive", self.surface_density));
        }
        if !(self.bending_rigidity.is_finite() && self.bending_rigidity > 1e-9) {
            return Err(format!("bending_rigidity {} N·m must be above 1e-9", self.bending_rigidity));
        }
        for (v, name) in [
            (self.stretch_compliance, "stretch_compliance"),
            (self.bending_rigidity, "bending_rigidity"),
            (self.damping, "damping"),
            (self.friction, "friction"),
        ] {
            if !ok(v) {
                return Err(format!("{name} {v} must be finite and >= 0"));
            }
        }
        Ok(())
    }
}

/// The flat dimensions of a garment, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Dimensions {
    /// A rectangle: `width` across (x), `length` along (z).
    Towel {
        /// Width, along x.
        width: f64,
        /// Length, along z.
        length: f64,
    },
    /// A t-shirt, shirt or sweater: a body with two straight sleeves at the top.
    Top {
        /// Body width (side seam to side seam).
        body_width: f64,
        /// Body length (hem to shoulder line).
        body_length: f64,
        /// Sleeve length beyond the body's side.
        sleeve_length: f64,
        /// Sleeve width (depth below the shoulder line).
        sleeve_width: f64,
        /// Neck opening width.
        neck_width: f64,
        /// Neckline depth on the front panel.
        neck_depth_front: f64,
        /// Neckline depth on the back panel.
        neck_depth_back: f64,
    },
    /// Jeans: a seat `waist_width` wide and `rise` deep over two straight legs.
    Jeans {
        /// Flat width at the waist (half the waist circumference).
        waist_width: f64,
        /// Outseam length, waist to hem.
        length: f64,
        /// Rise: waist to crotch.
        rise: f64,
        /// Flat width of one leg.
        leg_width: f64,
    },
}

/// One garment of the catalogue: what it is, its size and its fabric.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GarmentSpec {
    /// The shape class.
    pub shape: Shape,
    /// Instance 1..=4 (the cross-validation fold key of the datasets); 0 for a garment drawn at
    /// random ([`GarmentSpec::random`]).
    pub instance: u8,
    /// A human description.
    pub name: String,
    /// Flat dimensions.
    pub dimensions: Dimensions,
    /// Material.
    pub fabric: Fabric,
    /// Mesh cell size, metres: smaller is finer and slower.
    pub spacing: f64,
    /// The seed a garment drawn at random was drawn from ([`GarmentSpec::random`]); `None` for
    /// the catalogue's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub random_seed: Option<u64>,
}

/// Masses above which a garment is medium and heavy, kg (the thesis's three visually perceived
/// weight levels; the thesis does not publish its thresholds).
pub const WEIGHT_THRESHOLDS: [f64; 2] = [0.2, 0.4];

/// The catalogue's data file, compiled in.
pub const CATALOGUE_RON: &str = include_str!("../garments.ron");

/// The parsed catalogue (parsed once; the file is part of the build, and its tests parse it).
fn catalogue_data() -> &'static [GarmentSpec] {
    static DATA: std::sync::OnceLock<Vec<GarmentSpec>> = std::sync::OnceLock::new();
    DATA.get_or_init(|| ron::from_str(CATALOGUE_RON).expect("sim/garments.ron parses (tested)"))
}

impl GarmentSpec {
    /// The four instances of `shape`, as the thesis's 20 garments (ch. 4.3.2, 7.3.6): different sizes
    /// and materials of one shape, from the data file `sim/garments.ron`.
    pub fn catalogue(shape: Shape) -> Vec<GarmentSpec> {
        catalogue_data().iter().filter(|g| g.shape == shape).cloned().collect()
    }

    /// Instance `instance` (1..=4) of `shape`.
    pub fn get(shape: Shape, instance: u8) -> Result<GarmentSpec, SimError> {
        GarmentSpec::catalogue(shape)
            .into_iter()
            .find(|g| g.instance == instance)
            .ok_or(SimError::UnknownInstance { shape, instance })
    }

    /// `shape/instance` (`shape/random:SEED` for a garment drawn at random), for messages and file
    /// names.
    pub fn id(&self) -> String {
        format!("{}/{}", self.shape, self.garment_ref())
    }

    /// Which garment this is: a catalogue instance or a random draw.
    pub fn garment_ref(&self) -> GarmentRef {
        match self.random_seed {
            Some(seed) => GarmentRef::Random(seed),
            None => GarmentRef::Catalogue(self.instance),
        }
    }

    fn invalid(&self, message: impl Into<String>) -> SimError {
        SimError::InvalidGarment { garment: self.id(), message: message.into() }
    }

    /// Checks the dimensions, the fabric and the spacing.
    pub fn validate(&self) -> Result<(), SimError> {
        self.fabric.validate().map_err(|m| self.invalid(m))?;
        if !(self.spacing.is_finite() && (0.005..=0.2).contains(&self.spacing)) {
            return Err(self.invalid(format!("spacing {} m must be between 0.005 and 0.2 m", self.spacing)));
        }
        let dims: Vec<f64> = match self.dimensions {
            Dimensions::Towel { width, length } => vec![width, length],
            Dimensions::Top {
                body_width,
                body_length,
                sleeve_length,
                sleeve_width,
                neck_width,
                neck_depth_front,
                neck_depth_back,
            } => vec![
                body_width,
                body_length,
                sleeve_length,
                sleeve_width,
                neck_width,
                neck_depth_front,
                neck_depth_back,
            ],
            Dimensions::Jeans { waist_width, length, rise, leg_width } => vec![waist_width, length, rise, leg_width],
        };
        if let Some(d) = dims.iter().find(|d| !(d.is_finite() && **d > 0.0 && **d <= 3.0)) {
            return Err(self.invalid(format!("dimension {d} m must be positive and at most 3 m")));
        }
        let matches = matches!(
            (self.shape, self.dimensions),
            (Shape::Towel, Dimensions::Towel { .. })
                | (Shape::Tshirt | Shape::Shirt | Shape::Sweater, Dimensions::Top { .. })
                | (Shape::Jeans, Dimensions::Jeans { .. })
        );
        if !matches {
            return Err(self.invalid(format!("a {} needs {} dimensions", self.shape, expected_kind(self.shape))));
        }
        Ok(())
    }

    /// Meshes the garment.
    pub fn build(&self) -> Result<GarmentMesh, SimError> {
        self.validate()?;
        let cloth_err = |e: rapier_cloth_core::ClothError| self.invalid(format!("cannot mesh: {e}"));
        let (mesh, layers) = match self.dimensions {
            Dimensions::Towel { width, length } => {
                let nx = ((width / self.spacing).round() as usize).max(2) + 1;
                let ny = ((length / self.spacing).round() as usize).max(2) + 1;
                let mesh = GridBuilder::new(nx, ny)
                    .size(width, length)
                    .origin(Vec3::new(-width / 2.0, 0.0, -length / 2.0))
                    .axes(Vec3::X, Vec3::Z)
                    .build()
                    .map_err(cloth_err)?;
                let n = mesh.rest_positions().len();
                (mesh, vec![Layer::Front; n])
            }
            Dimensions::Top {
                body_width,
                body_length,
                sleeve_length,
                sleeve_width,
                neck_width,
                neck_depth_front,
                neck_depth_back,
            } => {
                let pattern = TShirtPattern {
                    body_width,
                    body_length,
                    sleeve_length,
                    sleeve_width,
                    neck_width,
                    neck_depth_front,
                    neck_depth_back,
                    spacing: self.spacing,
                    layers: GarmentLayers::Sewn,
                    seams: SeamJoin::Shared,
                    neck: NeckShape::Round,
                    // A sewn seam with its allowance bends less than the fabric.
                    seam_stiffness: 2.0,
                    ..TShirtPattern::default()
                };
                let garment = pattern.build().map_err(cloth_err)?;
                let layers = garment
                    .vertices()
                    .iter()
                    .map(|v| match v.layer {
                        PatternLayer::Front => Layer::Front,
                        PatternLayer::Back => Layer::Back,
                        PatternLayer::Seam => Layer::Seam,
                    })
                    .collect();
                (garment.into_mesh(), layers)
            }
            Dimensions::Jeans { waist_width, length, rise, leg_width } => {
                jeans_mesh(waist_width, length, rise, leg_width, self.spacing).map_err(|m| self.invalid(m))?
            }
        };
        GarmentMesh::new(self.clone(), mesh, layers)
    }
}

/// Which garment of a shape a scene uses: one of the catalogue's four instances, or one drawn at
/// random from a seed ([`GarmentSpec::random`]). Written `#2` (or `2`) and `random:SEED`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(into = "String", try_from = "String")]
pub enum GarmentRef {
    /// Catalogue instance 1..=4.
    Catalogue(u8),
    /// A garment drawn from this seed.
    Random(u64),
}

impl GarmentRef {
    /// The garment of `shape` this names.
    pub fn spec(self, shape: Shape) -> Result<GarmentSpec, SimError> {
        match self {
            GarmentRef::Catalogue(instance) => GarmentSpec::get(shape, instance),
            GarmentRef::Random(seed) => Ok(GarmentSpec::random(shape, seed)),
        }
    }

    /// The key of this garment in seeded job streams (`crate::scene::job_rng`): the instance
    /// number for the catalogue (as before random garments existed), a disjoint range for random
    /// draws.
    pub fn key(self) -> u64 {
        match self {
            GarmentRef::Catalogue(instance) => instance as u64,
            GarmentRef::Random(seed) => seed ^ 0x5241_4E44_0000_0000,
        }
    }

    /// Whether this is a random draw.
    pub fn is_random(self) -> bool {
        matches!(self, GarmentRef::Random(_))
    }
}

impl std::fmt::Display for GarmentRef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            GarmentRef::Catalogue(instance) => write!(f, "#{instance}"),
            GarmentRef::Random(seed) => write!(f, "random:{seed}"),
        }
    }
}

impl std::str::FromStr for GarmentRef {
    type Err = String;

    fn from_str(s: &str) -> Result<GarmentRef, String> {
        let s = s.trim();
        if let Some(seed) = s.strip_prefix("random:") {
            return seed
                .parse()
                .map(GarmentRef::Random)
                .map_err(|_| format!("`{s}`: the seed of a random garment is a whole number, e.g. random:1000"));
        }
        match s.strip_prefix('#').unwrap_or(s).parse::<u8>() {
            Ok(n) if (1..=4).contains(&n) => Ok(GarmentRef::Catalogue(n)),
            _ => Err(format!("`{s}` is not a garment: give a catalogue instance 1 to 4 (or #1 to #4), or random:SEED")),
        }
    }
}

impl From<GarmentRef> for String {
    fn from(g: GarmentRef) -> String {
        g.to_string()
    }
}

impl TryFrom<String> for GarmentRef {
    type Error = String;

    fn try_from(s: String) -> Result<GarmentRef, String> {
        s.parse()
    }
}

/// The sizes garments drawn at random span, as the catalogue's size steps: a size parameter `s`
/// runs from `-0.5` (half a size below the catalogue's smallest, S or W28) to `3.5` (half a size
/// above its largest, XL or W34); 0, 1, 2, 3 are the catalogue's instances 1 to 4.
pub const RANDOM_SIZE_RANGE: [f64; 2] = [-0.5, 3.5];

/// Each dimension of a random garment varies by up to this fraction around its size's value (brands
/// cut one size differently).
pub const RANDOM_CUT_SPREAD: f64 = 0.03;

/// Random towels: width and length-to-width ratio ranges (guest towels 30 x 50 cm to hand towels
/// 50 x 80-90 cm; bath towels do not fit Baxter's lift).
pub const RANDOM_TOWEL_WIDTH: [f64; 2] = [0.28, 0.54];
/// See [`RANDOM_TOWEL_WIDTH`].
pub const RANDOM_TOWEL_ASPECT: [f64; 2] = [1.35, 1.8];
/// See [`RANDOM_TOWEL_WIDTH`].
pub const RANDOM_TOWEL_LENGTH: [f64; 2] = [0.45, 0.86];

/// Piecewise-linear interpolation of the four catalogue values at size `s` (0..=3 the instances),
/// extrapolated along the end segments beyond them.
fn size_lerp(v: [f64; 4], s: f64) -> f64 {
    let k = (s.floor() as i64).clamp(0, 2) as usize;
    v[k] + (v[k + 1] - v[k]) * (s - k as f64)
}

impl GarmentSpec {
    /// A garment of `shape` drawn from `seed`: realistic adult dimensions and fabric, deterministic
    /// per `(shape, seed)`, sizes spanning the catalogue's and half a size beyond each end
    /// ([`RANDOM_SIZE_RANGE`], each dimension varied by [`RANDOM_CUT_SPREAD`]; jeans draw leg length
    /// apart from the waist, as W/L sizes do; towels draw width and proportions,
    /// [`RANDOM_TOWEL_WIDTH`]), and the fabric of a random catalogue garment of the shape with its
    /// surface density varied by ±10% and its bending rigidity by a factor of 0.75 to 1.33. Its
    /// `instance` is 0 and `random_seed` is `Some(seed)`.
    pub fn random(shape: Shape, seed: u64) -> GarmentSpec {
        use rand::Rng;
        let mut rng = crate::scene::job_rng(seed, &[shape.index() as u64, 0x0067_6172_6D65_6E74]);
        let catalogue = GarmentSpec::catalogue(shape);
        let cut = |rng: &mut rand_chacha::ChaCha8Rng, v: f64| {
            v * (1.0 + rng.random_range(-RANDOM_CUT_SPREAD..=RANDOM_CUT_SPREAD))
        };
        let size: f64 = rng.random_range(RANDOM_SIZE_RANGE[0]..=RANDOM_SIZE_RANGE[1]);
        let pick = |f: &dyn Fn(&GarmentSpec) -> f64| -> [f64; 4] { std::array::from_fn(|k| f(&catalogue[k])) };
        let size_name = ["S", "M", "L", "XL"][size.round().clamp(0.0, 3.0) as usize];
        let (dimensions, what) = match shape {
            Shape::Towel => {
                let width = rng.random_range(RANDOM_TOWEL_WIDTH[0]..=RANDOM_TOWEL_WIDTH[1]);
                let aspect = rng.random_range(RANDOM_TOWEL_ASPECT[0]..=RANDOM_TOWEL_ASPECT[1]);
                let length = (width * aspect).clamp(RANDOM_TOWEL_LENGTH[0], RANDOM_TOWEL_LENGTH[1]);
                (Dimensions::Towel { width, length }, format!("towel {:.0} x {:.0} cm", width * 100.0, length * 100.0))
            }
            Shape::Jeans => {
                let leg_size: f64 = rng.random_range(RANDOM_SIZE_RANGE[0]..=RANDOM_SIZE_RANGE[1]);
                let dim = |g: &GarmentSpec| match g.dimensions {
                    Dimensions::Jeans { waist_width, length, rise, leg_width } => {
                        [waist_width, length, rise, leg_width]
                    }
                    _ => [0.0; 4],
                };
                let d = |i: usize, s: f64| size_lerp(pick(&|g| dim(g)[i]), s);
                let waist_width = cut(&mut rng, d(0, size));
                let length = cut(&mut rng, d(1, leg_size));
                let rise = cut(&mut rng, d(2, size));
                let leg_width = cut(&mut rng, d(3, size));
                let w = (2.0 * waist_width / 0.0254).round();
                (
                    Dimensions::Jeans { waist_width, length, rise, leg_width },
                    format!("jeans about W{w:.0}, outseam {:.0} cm", length * 100.0),
                )
            }
            _ => {
                let dim = |g: &GarmentSpec| match g.dimensions {
                    Dimensions::Top {
                        body_width,
                        body_length,
                        sleeve_length,
                        sleeve_width,
                        neck_width,
                        neck_depth_front,
                        neck_depth_back,
                    } => [
                        body_width,
                        body_length,
                        sleeve_length,
                        sleeve_width,
                        neck_width,
                        neck_depth_front,
                        neck_depth_back,
                    ],
                    _ => [0.0; 7],
                };
                let mut v = [0.0; 7];
                for (i, x) in v.iter_mut().enumerate() {
                    *x = cut(&mut rng, size_lerp(pick(&|g| dim(g)[i]), size));
                }
                let [
                    body_width,
                    body_length,
                    sleeve_length,
                    sleeve_width,
                    neck_width,
                    neck_depth_front,
                    neck_depth_back,
                ] = v;
                (
                    Dimensions::Top {
                        body_width,
                        body_length,
                        sleeve_length,
                        sleeve_width,
                        neck_width,
                        neck_depth_front,
                        neck_depth_back,
                    },
                    format!(
                        "{shape} about size {size_name}, body {:.0} x {:.0} cm",
                        body_width * 100.0,
                        body_length * 100.0
                    ),
                )
            }
        };
        let base = &catalogue[rng.random_range(0..catalogue.len())];
        let mut fabric = base.fabric;
        fabric.surface_density *= rng.random_range(0.9..=1.1);
        fabric.bending_rigidity *= rng.random_range(0.75f64.ln()..=(4.0f64 / 3.0).ln()).exp();
        let material = base.name.split(',').next().unwrap_or(&base.name).to_string();
        GarmentSpec {
            shape,
            instance: 0,
            name: format!("random {what}, fabric like the {material} (seed {seed})"),
            dimensions,
            fabric,
            spacing: base.spacing,
            random_seed: Some(seed),
        }
    }
}

fn expected_kind(shape: Shape) -> &'static str {
    match shape {
        Shape::Towel => "towel",
        Shape::Jeans => "jeans",
        _ => "top",
    }
}

/// Jeans in the pattern frame: `W` columns by `L` rows of square cells; the legs occupy the rows
/// below the crotch, the seat the `rise` rows above it. Front and back panels share the vertices of
/// the side seams, inseams and crotch; the waist and the leg hems are open.
fn jeans_mesh(waist: f64, length: f64, rise: f64, leg: f64, s: f64) -> Result<(ClothMesh, Vec<Layer>), String> {
    let w = (waist / s).round() as i32;
    let l = (length / s).round() as i32;
    let r = (rise / s).round() as i32;
    let mut g = (leg / s).round() as i32;
    // The legs must not touch below the crotch: at least one empty column between them.
    if 2 * g > w - 1 {
        g = (w - 1) / 2;
    }
    if g < 2 || r < 2 || l - r < 2 || w > 4096 || l > 4096 {
        return Err(format!(
            "jeans need legs and a seat at least two cells wide: {w} x {l} cells, legs {g} cells, rise {r} rows at spacing {s} m"
        ));
    }
    let crotch = l - r;
    let cell = |i: i32, j: i32| -> bool {
        if !(0..w).contains(&i) || !(0..l).contains(&j) {
            return false;
        }
        j >= crotch || i < g || i >= w - g
    };
    let corner = |i: i32, j: i32| cell(i - 1, j - 1) || cell(i, j - 1) || cell(i - 1, j) || cell(i, j);
    let boundary =
        |i: i32, j: i32| corner(i, j) && !(cell(i - 1, j - 1) && cell(i, j - 1) && cell(i - 1, j) && cell(i, j));
    // Openings: the waist and the two hems, without the corners where seams end.
    let open = |i: i32, j: i32| {
        let waist = j == l && i > 0 && i < w;
        let hem = j == 0 && ((i > 0 && i < g) || (i > w - g && i < w));
        waist || hem
    };
    let seam = |i: i32, j: i32| boundary(i, j) && !open(i, j);

    let rest = |i: i32, j: i32| Vec3::new(i as f64 * s - w as f64 * s / 2.0, 0.0, j as f64 * s - l as f64 * s / 2.0);
    let mut positions = Vec::new();
    let mut layers = Vec::new();
    let mut front = BTreeMap::new();
    let mut back = BTreeMap::new();
    for j in 0..=l {
        for i in 0..=w {
            if corner(i, j) {
                front.insert([i, j], positions.len() as u32);
                positions.push(rest(i, j));
                layers.push(if seam(i, j) { Layer::Seam } else { Layer::Front });
            }
        }
    }
    for j in 0..=l {
        for i in 0..=w {
            if corner(i, j) {
                if seam(i, j) {
                    back.insert([i, j], front[&[i, j]]);
                } else {
                    back.insert([i, j], positions.len() as u32);
                    positions.push(rest(i, j));
                    layers.push(Layer::Back);
                }
            }
        }
    }
    let mut triangles = Vec::new();
    for (panel, flip) in [(&front, false), (&back, true)] {
        for j in 0..l {
            for i in 0..w {
                if !cell(i, j) {
                    continue;
                }
                let (a, b, c, d) = (panel[&[i, j]], panel[&[i + 1, j]], panel[&[i, j + 1]], panel[&[i + 1, j + 1]]);
                // A diagonal between two seam vertices would be shared by four triangles.
                let other_diagonal = seam(i + 1, j) && seam(i, j + 1);
                let tris = match (other_diagonal, flip) {
                    (false, false) => [[a, c, b], [b, c, d]],
                    (false, true) => [[a, b, c], [b, d, c]],
                    (true, false) => [[a, c, d], [a, d, b]],
                    (true, true) => [[a, d, c], [a, b, d]],
                };
                triangles.extend(tris);
            }
        }
    }
    let mesh = ClothMesh::new(positions, triangles).map_err(|e| format!("cannot mesh the jeans: {e}"))?;
    Ok((mesh, layers))
}

/// A meshed garment: the cloth mesh plus where each vertex lies on the flat garment.
#[derive(Debug, Clone)]
pub struct GarmentMesh {
    spec: GarmentSpec,
    mesh: ClothMesh,
    layers: Vec<Layer>,
    flat: Vec<[f64; 2]>,
    flat_size: [f64; 2],
}

impl GarmentMesh {
    fn new(spec: GarmentSpec, mut mesh: ClothMesh, layers: Vec<Layer>) -> Result<GarmentMesh, SimError> {
        // Discrete-shell bending: a hinge's stiffness is B * 3 |e|² / (A1 + A2); the material's
        // compliance carries 1 / (3 B), each hinge its geometric factor.
        let rest = mesh.rest_positions().to_vec();
        mesh.scale_hinge_stiffness(|h| {
            let p = h.vertices.map(|i| rest[i as usize]);
            let e = p[1] - p[0];
            let areas = e.cross(p[2] - p[0]).length() / 2.0 + e.cross(p[3] - p[0]).length() / 2.0;
            if areas > 0.0 { e.length_squared() / areas } else { 1.0 }
        })
        .map_err(|e| SimError::InvalidGarment { garment: spec.id(), message: format!("bending: {e}") })?;
        let rest = mesh.rest_positions();
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        for p in rest {
            lo = [lo[0].min(p.x), lo[1].min(p.z)];
            hi = [hi[0].max(p.x), hi[1].max(p.z)];
        }
        let flat = rest.iter().map(|p| [p.x - lo[0], p.z - lo[1]]).collect();
        let flat_size = [hi[0] - lo[0], hi[1] - lo[1]];
        if layers.len() != rest.len() {
            return Err(SimError::InvalidGarment { garment: spec.id(), message: "vertex layers mismatch".into() });
        }
        Ok(GarmentMesh { spec, mesh, layers, flat, flat_size })
    }

    /// The garment this mesh models.
    pub fn spec(&self) -> &GarmentSpec {
        &self.spec
    }

    /// The cloth mesh (rest geometry in the pattern frame).
    pub fn mesh(&self) -> &ClothMesh {
        &self.mesh
    }

    /// The panel of each vertex.
    pub fn layers(&self) -> &[Layer] {
        &self.layers
    }

    /// Flat coordinates `[u, v]` of each vertex, metres from the flat bounding box's lower-left corner.
    pub fn flat(&self) -> &[[f64; 2]] {
        &self.flat
    }

    /// The flat garment's bounding box `[width, height]`, metres.
    pub fn flat_size(&self) -> [f64; 2] {
        self.flat_size
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.flat.len()
    }

    /// Total mass, kg (all layers).
    pub fn mass(&self) -> f64 {
        self.mesh.area() * self.spec.fabric.surface_density
    }

    /// The visually perceived weight class of this garment (see [`WEIGHT_THRESHOLDS`]).
    pub fn weight_class(&self) -> WeightClass {
        let m = self.mass();
        if m < WEIGHT_THRESHOLDS[0] {
            WeightClass::Light
        } else if m < WEIGHT_THRESHOLDS[1] {
            WeightClass::Medium
        } else {
            WeightClass::Heavy
        }
    }

    /// The solver material for this garment.
    pub fn material(&self) -> ClothMaterial {
        let f = &self.spec.fabric;
        ClothMaterial {
            surface_density: f.surface_density,
            stretch_compliance: f.stretch_compliance,
            bend_compliance: 1.0 / (3.0 * f.bending_rigidity),
            damping: f.damping,
            friction: f.friction,
            contact_radius: 0.004,
            stitch_compliance: 0.0,
        }
    }

    /// The rest position (pattern frame) of each vertex.
    pub fn rest(&self) -> &[Vec3] {
        self.mesh.rest_positions()
    }

    /// The vertices of the front panel and the seams (the visible side of the flat garment, where
    /// grasp segments are defined).
    pub fn front_vertices(&self) -> impl Iterator<Item = u32> + '_ {
        self.layers.iter().enumerate().filter(|(_, l)| **l != Layer::Back).map(|(i, _)| i as u32)
    }

    /// The front or seam vertex nearest the flat point `uv`.
    pub fn nearest_front_vertex(&self, uv: [f64; 2]) -> u32 {
        let d2 = |i: u32| {
            let f = self.flat[i as usize];
            (f[0] - uv[0]).powi(2) + (f[1] - uv[1]).powi(2)
        };
        self.front_vertices().min_by(|a, b| d2(*a).total_cmp(&d2(*b)).then(a.cmp(b))).unwrap_or(0)
    }

    /// Shortest distance along the mesh edges (rest lengths) from `vertex` to every vertex: an upper
    /// bound on how far below a grasp each point can hang.
    pub fn geodesic_from(&self, vertex: u32) -> Vec<f64> {
        let n = self.vertex_count();
        let mut adjacency: Vec<Vec<(u32, f64)>> = vec![Vec::new(); n];
        for e in self.mesh.edges() {
            let [a, b] = e.vertices;
            adjacency[a as usize].push((b, e.rest_length));
            adjacency[b as usize].push((a, e.rest_length));
        }
        let mut dist = vec![f64::INFINITY; n];
        let mut heap = std::collections::BinaryHeap::new();
        if (vertex as usize) < n {
            dist[vertex as usize] = 0.0;
            heap.push(Visit(0.0, vertex));
        }
        while let Some(Visit(d, v)) = heap.pop() {
            if d > dist[v as usize] {
                continue;
            }
            for &(w, len) in &adjacency[v as usize] {
                let nd = d + len;
                if nd < dist[w as usize] {
                    dist[w as usize] = nd;
                    heap.push(Visit(nd, w));
                }
            }
        }
        dist
    }

    /// Flat area seen from above when the garment is fully flattened (thesis Eq. 7.1/7.2's
    /// `S_goal`), m², rasterised at `pixel` metres like [`crate::coverage`] does.
    pub fn flat_area(&self, pixel: f64) -> f64 {
        let pts: Vec<[f64; 2]> = self.flat.clone();
        crate::coverage::raster_area(&pts, self.mesh.triangles(), pixel)
    }
}

#[derive(PartialEq)]
struct Visit(f64, u32);
impl Eq for Visit {}
impl PartialOrd for Visit {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Visit {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        other.0.total_cmp(&self.0).then_with(|| other.1.cmp(&self.1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_catalogue_garment_meshes() {
        assert_eq!(catalogue_data().len(), 20, "sim/garments.ron: four garments of each shape");
        for shape in Shape::ALL {
            let cat = GarmentSpec::catalogue(shape);
            assert_eq!(cat.len(), 4);
            for (k, spec) in cat.iter().enumerate() {
                assert_eq!(spec.instance as usize, k + 1);
                assert_eq!(spec.random_seed, None, "{}", spec.id());
                let g = spec.build().unwrap_or_else(|e| panic!("{}: {e}", spec.id()));
                assert!(g.vertex_count() > 100 && g.vertex_count() < 2500, "{} has {}", spec.id(), g.vertex_count());
                let [w, h] = g.flat_size();
                assert!(w > 0.25 && h > 0.45 && w < 2.0 && h < 1.2, "{}: {w} x {h}", spec.id());
                let area = g.flat_area(0.005);
                assert!(area > 0.3 * w * h && area <= w * h * 1.02, "{}: area {area}", spec.id());
                assert!(g.mass() > 0.04 && g.mass() < 1.0, "{}: {} kg", spec.id(), g.mass());
                let two_layers = shape != Shape::Towel;
                assert_eq!(g.layers().contains(&Layer::Back), two_layers);
            }
        }
    }

    #[test]
    fn random_garments_are_deterministic_realistic_and_differ_by_seed() {
        for shape in Shape::ALL {
            let cat = GarmentSpec::catalogue(shape);
            let dims = |g: &GarmentSpec| -> Vec<f64> {
                match g.dimensions {
                    Dimensions::Towel { width, length } => vec![width, length],
                    Dimensions::Top { body_width, body_length, sleeve_length, sleeve_width, .. } => {
                        vec![body_width, body_length, sleeve_length, sleeve_width]
                    }
                    Dimensions::Jeans { waist_width, length, rise, leg_width } => {
                        vec![waist_width, length, rise, leg_width]
                    }
                }
            };
            // Each dimension within the catalogue's span extended by half a size step at each end
            // and the cut spread (towels: the documented ranges).
            let n = dims(&cat[0]).len();
            let lo: Vec<f64> = (0..n).map(|i| cat.iter().map(|g| dims(g)[i]).fold(f64::MAX, f64::min)).collect();
            let hi: Vec<f64> = (0..n).map(|i| cat.iter().map(|g| dims(g)[i]).fold(f64::MIN, f64::max)).collect();
            let bounds: Vec<[f64; 2]> = match shape {
                Shape::Towel => vec![RANDOM_TOWEL_WIDTH, RANDOM_TOWEL_LENGTH],
                _ => (0..n)
                    .map(|i| {
                        let v: [f64; 4] = std::array::from_fn(|k| dims(&cat[k])[i]);
                        let ends = [size_lerp(v, RANDOM_SIZE_RANGE[0]), size_lerp(v, RANDOM_SIZE_RANGE[1])];
                        let (a, b) = (ends[0].min(ends[1]).min(lo[i]), ends[0].max(ends[1]).max(hi[i]));
                        [a * (1.0 - RANDOM_CUT_SPREAD) - 1e-12, b * (1.0 + RANDOM_CUT_SPREAD) + 1e-12]
                    })
                    .collect(),
            };
            let (mut below, mut above) = (false, false);
            let mut seen = Vec::new();
            for seed in 0..40u64 {
                let g = GarmentSpec::random(shape, seed);
                assert_eq!(g, GarmentSpec::random(shape, seed), "deterministic");
                assert_eq!(g.garment_ref(), GarmentRef::Random(seed));
                assert_eq!(g.instance, 0);
                for (i, d) in dims(&g).into_iter().enumerate() {
                    assert!(d >= bounds[i][0] && d <= bounds[i][1], "{}: dimension {i} = {d}, {:?}", g.id(), bounds[i]);
                    below |= d < lo[i];
                    above |= d > hi[i];
                }
                let density = cat.iter().map(|c| c.fabric.surface_density);
                let (dmin, dmax) = density.fold((f64::MAX, f64::MIN), |(a, b), d| (a.min(d), b.max(d)));
                assert!(
                    g.fabric.surface_density >= 0.9 * dmin - 1e-12 && g.fabric.surface_density <= 1.1 * dmax + 1e-12
                );
                seen.push(dims(&g));
            }
            assert!(below && above, "{shape}: random sizes extend the catalogue on both sides");
            seen.sort_by(|a, b| a.partial_cmp(b).unwrap());
            seen.dedup();
            assert_eq!(seen.len(), 40, "{shape}: different seeds, different garments");
            for seed in [0u64, 7, 1000, u64::MAX] {
                let g = GarmentSpec::random(shape, seed).build().unwrap_or_else(|e| panic!("{shape} {seed}: {e}"));
                assert!(g.mass() > 0.03 && g.mass() < 1.0, "{}: {} kg", g.spec().id(), g.mass());
            }
        }
        assert_ne!(GarmentSpec::random(Shape::Towel, 5).dimensions, GarmentSpec::random(Shape::Towel, 6).dimensions);
    }

    #[test]
    fn garment_refs_parse_and_print() {
        assert_eq!("2".parse::<GarmentRef>().unwrap(), GarmentRef::Catalogue(2));
        assert_eq!("#3".parse::<GarmentRef>().unwrap(), GarmentRef::Catalogue(3));
        assert_eq!("random:1000".parse::<GarmentRef>().unwrap(), GarmentRef::Random(1000));
        assert!("5".parse::<GarmentRef>().is_err());
        assert!("random:x".parse::<GarmentRef>().unwrap_err().contains("whole number"));
        for g in [GarmentRef::Catalogue(1), GarmentRef::Random(42)] {
            assert_eq!(g.to_string().parse::<GarmentRef>().unwrap(), g);
            let json = serde_json::to_string(&g).unwrap();
            assert_eq!(serde_json::from_str::<GarmentRef>(&json).unwrap(), g);
        }
        assert_eq!(GarmentRef::Random(42).to_string(), "random:42");
        assert_ne!(GarmentRef::Random(1).key(), GarmentRef::Catalogue(1).key());
        assert_eq!(GarmentRef::Random(9).spec(Shape::Shirt).unwrap().id(), "shirt/random:9");
    }

    #[test]
    fn weights_follow_the_materials() {
        let mass = |s, i| GarmentSpec::get(s, i).unwrap().build().unwrap();
        assert_eq!(mass(Shape::Towel, 4).weight_class(), WeightClass::Light);
        assert_eq!(mass(Shape::Jeans, 3).weight_class(), WeightClass::Heavy);
        assert!(mass(Shape::Sweater, 2).mass() > mass(Shape::Shirt, 2).mass());
        assert!(GarmentSpec::get(Shape::Towel, 5).is_err());
    }

    #[test]
    fn jeans_have_two_legs_and_open_ends() {
        let g = GarmentSpec::get(Shape::Jeans, 2).unwrap().build().unwrap();
        let [w, h] = g.flat_size();
        // Between the legs at the hem there is no cloth.
        let gap = [w / 2.0, 0.02];
        let near = g.front_vertices().map(|i| g.flat()[i as usize]).any(|f| (f[0] - gap[0]).abs() < 0.01 && f[1] < 0.1);
        assert!(!near, "no cloth between the legs");
        // Geodesic from one hem to the other goes up through the crotch.
        let a = g.nearest_front_vertex([0.05, 0.0]);
        let b = g.nearest_front_vertex([w - 0.05, 0.0]);
        let d = g.geodesic_from(a)[b as usize];
        assert!(d > 1.2 * (h - 0.3), "hem to hem {d}");
    }

    #[test]
    fn bad_specs_are_errors_not_panics() {
        let mut s = GarmentSpec::get(Shape::Towel, 1).unwrap();
        s.spacing = f64::NAN;
        assert!(s.build().is_err());
        let mut s = GarmentSpec::get(Shape::Jeans, 1).unwrap();
        s.dimensions = Dimensions::Jeans { waist_width: 0.1, length: 1.0, rise: 0.2, leg_width: 0.05 };
        assert!(s.build().unwrap_err().to_string().contains("two cells"));
        let mut s = GarmentSpec::get(Shape::Shirt, 1).unwrap();
        s.dimensions = Dimensions::Towel { width: 1.0, length: 1.0 };
        assert!(s.build().is_err());
        let mut s = GarmentSpec::get(Shape::Sweater, 1).unwrap();
        s.fabric.surface_density = -1.0;
        assert!(s.build().is_err());
        let mut s = GarmentSpec::get(Shape::Sweater, 1).unwrap();
        s.fabric.bending_rigidity = 0.0;
        assert!(s.build().is_err());
    }
}
