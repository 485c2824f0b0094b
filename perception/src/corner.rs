//! The learned corner pick: which point of a garment hanging from one corner is a corner next to
//! the held one (the thesis's third grasping point), scored by a small network.
//!
//! The library's rule (`pick corner`: the far end of the lowest edge) takes a corner next to the
//! held one in about half the simulated towel hangs; the others land on the lowest edge 6-23 cm
//! short of it (docs/flattening.md). The network reads the search region as the camera sees it,
//! a [`PIXELS`] x [`PIXELS`] image at [`RESOLUTION`] centred on the designed point (looking along
//! the base's -x: each pixel holds its point nearest the camera), and scores every pixel; the pick
//! is the best-scored pixel's point ([`CornerImage::best`]). The network is fully convolutional:
//! [`LAYERS`] 3x3 convolutions (each with batch norm and ReLU) whose dilations grow so that each
//! pixel sees the whole region, then a 1x1 convolution to one logit. About 36,000 weights: it
//! trains in minutes on one CPU thread (`drape perception train-corner`, on tch) and runs here on
//! tract, in every build.
//!
//! The image's four channels: the point's depth relative to the designed point (a quarter metre
//! to one), a mask of the pixels that hold a point, and the row and column coordinates from -1 to
//! 1 (so the network knows where the region's edges and the designed point are).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use tract_onnx::prelude::{IntoTValue, Tensor, tvec};

use crate::card::{CARD_FILE, ModelError, SAFETENSORS_FILE, WeightsFile, WeightsFormat};
use crate::onnx::{GraphBuilder, InferError, Runner, Weights, value_info};

/// Pixels per side of the image.
pub const PIXELS: usize = 32;
/// Metres per pixel: 32 pixels span 64 cm, a 30 cm search radius and a margin.
pub const RESOLUTION: f64 = 0.02;
/// Input channels: depth, mask, row, column.
pub const CHANNELS: usize = 4;
/// Depth (metres, relative to the designed point) that maps to 1 in the depth channel.
pub const DEPTH_SCALE: f64 = 0.25;
/// A pick within this distance of a corner counts as the corner (as `runtime/examples/feature_reach.rs`).
pub const NEAR: f64 = 0.05;
/// `(dilation, channels)` of each 3x3 convolution, in order.
pub const LAYERS: [(usize, usize); 6] = [(1, 16), (1, 16), (2, 32), (4, 32), (8, 32), (1, 32)];
/// Networks in the shipped ensemble ([`CornerCard::members`]).
pub const MEMBERS: usize = 3;
/// The card format this build reads and writes.
pub const CORNER_CARD_FORMAT: u32 = 1;

/// The search region as the network sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct CornerImage {
    /// `[CHANNELS, PIXELS, PIXELS]`, row-major; row 0 is the top (highest z), column 0 the
    /// smallest y.
    pub input: Vec<f32>,
    /// Each pixel's point nearest the camera, robot base frame, row-major.
    pub points: Vec<Option<[f64; 3]>>,
}

impl CornerImage {
    /// The points of `garment` inside the box of half extents `half` around `designed`.
    pub fn new(garment: &[[f64; 3]], designed: [f64; 3], half: [f64; 3]) -> CornerImage {
        let n = PIXELS;
        let origin = |axis: usize| designed[axis] - n as f64 * RESOLUTION / 2.0;
        let (y0, z0) = (origin(1), origin(2));
        let mut points: Vec<Option<[f64; 3]>> = vec![None; n * n];
        for p in garment {
            if !(0..3).all(|i| (p[i] - designed[i]).abs() <= half[i]) {
                continue;
            }
            let (iy, iz) = (((p[1] - y0) / RESOLUTION).floor(), ((p[2] - z0) / RESOLUTION).floor());
            if !(0.0..n as f64).contains(&iy) || !(0.0..n as f64).contains(&iz) {
                continue;
            }
            let pixel = (n - 1 - iz as usize) * n + iy as usize;
            // The camera looks along -x: the point with the largest x faces it.
            if points[pixel].is_none_or(|q| p[0] > q[0]) {
                points[pixel] = Some(*p);
            }
        }
        let mut input = vec![0f32; CHANNELS * n * n];
        let coord = |i: usize| -1.0 + 2.0 * i as f32 / (n - 1) as f32;
        for row in 0..n {
            for col in 0..n {
                let k = row * n + col;
                if let Some(p) = points[k] {
                    input[k] = ((p[0] - designed[0]) / DEPTH_SCALE) as f32;
                    input[n * n + k] = 1.0;
                }
                input[2 * n * n + k] = coord(row);
                input[3 * n * n + k] = coord(col);
            }
        }
        CornerImage { input, points }
    }

    /// 1 for each pixel whose point lies within [`NEAR`] of one of `corners`, else 0 (the
    /// training target).
    pub fn label(&self, corners: &[[f64; 3]]) -> Vec<f32> {
        self.points.iter().map(|p| f32::from(p.is_some_and(|p| is_near(&p, corners)))).collect()
    }

    /// The best-scored pixel's point among those `allowed` accepts (`scores` one per pixel).
    pub fn best(&self, scores: &[f32], allowed: impl Fn(&[f64; 3]) -> bool) -> Option<[f64; 3]> {
        self.points
            .iter()
            .zip(scores)
            .filter_map(|(p, s)| p.filter(|p| allowed(p)).map(|p| (p, *s)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(p, _)| p)
    }
}

/// Whether `p` lies within [`NEAR`] of one of `corners`.
pub fn is_near(p: &[f64; 3], corners: &[[f64; 3]]) -> bool {
    corners.iter().any(|c| (0..3).map(|i| (p[i] - c[i]).powi(2)).sum::<f64>().sqrt() < NEAR)
}

/// One corner pick as training or test data: the image the network sees, where the corners next to
/// the held one really were, and what the library's rule took.
#[derive(Debug, Clone, PartialEq)]
pub struct CornerPick {
    /// The search region.
    pub image: CornerImage,
    /// The corners the grasp should take (the garment's mesh, in the simulator): for the
    /// library's lay-down, the one at the other end of the long edge from the held corner.
    pub next: Vec<[f64; 3]>,
    /// The point the run's feature took.
    pub taken: [f64; 3],
    /// Which garment (picks of one garment are all trained on or all held out).
    pub garment: String,
}

impl CornerPick {
    /// The training target ([`CornerImage::label`]).
    pub fn label(&self) -> Vec<f32> {
        self.image.label(&self.next)
    }

    /// Whether `p` is one of the target corners.
    pub fn hit(&self, p: &[f64; 3]) -> bool {
        is_near(p, &self.next)
    }

    /// Whether such a corner is among the pixels at all (no pick can do better).
    pub fn reachable(&self) -> bool {
        self.image.points.iter().flatten().any(|p| self.hit(p))
    }
}

/// Which picks are held out: every fifth garment, in the order of their names (so a test never
/// sees a garment it was trained on).
pub fn held_out(picks: &[CornerPick]) -> Vec<bool> {
    let mut names: Vec<&str> = picks.iter().map(|p| p.garment.as_str()).collect();
    names.sort_unstable();
    names.dedup();
    picks.iter().map(|p| names.binary_search(&p.garment.as_str()).is_ok_and(|i| i % 5 == 0)).collect()
}

/// How a corner network was trained, and how it did on garments it never saw.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CornerTraining {
    /// The clouds folders, as given.
    pub clouds: Vec<String>,
    /// SHA-256 over the records used, in order.
    pub data_digest: String,
    /// Corner picks trained on.
    pub train_samples: usize,
    /// Corner picks held out (whole garments).
    pub test_samples: usize,
    /// How the held-out garments were chosen.
    pub split: String,
    /// Passes over the training picks.
    pub epochs: usize,
    /// Picks per step.
    pub batch_size: usize,
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// Adam's weight decay.
    pub weight_decay: f64,
    /// Whether training images were mirrored left-right at random.
    pub mirror: bool,
    /// Random seed.
    pub seed: u64,
    /// Mean loss of each epoch.
    pub epoch_losses: Vec<f64>,
    /// Held-out picks whose best pixel is a target corner ([`CornerPick::next`]; this network, run on
    /// tract).
    pub test_hits: usize,
    /// Held-out picks where the run's own feature (the `corner` rule) took one.
    pub rule_test_hits: usize,
    /// Held-out picks with such a corner among the pixels at all (no pick can do better).
    pub test_ceiling: usize,
}

/// The RON file beside a corner network's weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CornerCard {
    /// Card format ([`CORNER_CARD_FORMAT`]).
    pub format: u32,
    /// The drape version that wrote it.
    pub drape_version: String,
    /// Pixels per side ([`PIXELS`]).
    pub pixels: usize,
    /// Metres per pixel ([`RESOLUTION`]).
    pub resolution: f64,
    /// `(dilation, channels)` of each 3x3 convolution.
    pub layers: Vec<(usize, usize)>,
    /// Networks of these layers trained from different seeds; the score of a pixel is their mean
    /// probability (an ensemble: one network's pick varies with its seed by several points in a
    /// hundred, the mean's less).
    pub members: usize,
    /// The weights file.
    pub weights: WeightsFile,
    /// How it was trained.
    pub training: Option<CornerTraining>,
}

impl CornerCard {
    /// A card for a network about to be trained with this build's image and [`LAYERS`].
    pub fn new() -> CornerCard {
        CornerCard {
            format: CORNER_CARD_FORMAT,
            drape_version: env!("CARGO_PKG_VERSION").into(),
            pixels: PIXELS,
            resolution: RESOLUTION,
            layers: LAYERS.to_vec(),
            members: MEMBERS,
            weights: WeightsFile {
                format: WeightsFormat::Safetensors,
                file: SAFETENSORS_FILE.into(),
                bytes: 0,
                sha256: String::new(),
            },
            training: None,
        }
    }

    /// Reads `DIR/card.ron` and checks it against this build.
    pub fn load(dir: &Path) -> Result<CornerCard, ModelError> {
        let path = dir.join(CARD_FILE);
        let text = std::fs::read_to_string(&path).map_err(|source| ModelError::Io { path: path.clone(), source })?;
        let card: CornerCard = ron::from_str(&text).map_err(|e| ModelError::Card {
            path: path.clone(),
            message: format!("{e} (a corner network's card: `drape perception train-corner` writes one)"),
        })?;
        card.validate().map_err(|message| ModelError::Invalid { path, message })?;
        Ok(card)
    }

    /// Writes `DIR/card.ron` atomically.
    pub fn save(&self, dir: &Path) -> Result<(), ModelError> {
        let path = dir.join(CARD_FILE);
        let text = ron::ser::to_string_pretty(self, ron::ser::PrettyConfig::default().depth_limit(3))
            .map_err(|e| ModelError::Card { path: path.clone(), message: e.to_string() })?;
        drape_core::write_atomic(&path, text.as_bytes()).map_err(|source| ModelError::Io { path, source })
    }

    /// Checks the card against this build's image and its own sizes.
    pub fn validate(&self) -> Result<(), String> {
        if self.format != CORNER_CARD_FORMAT {
            return Err(format!(
                "corner card format {} is not the format {CORNER_CARD_FORMAT} this drape reads; retrain with this drape",
                self.format
            ));
        }
        if self.pixels != PIXELS || (self.resolution - RESOLUTION).abs() > 1e-12 {
            return Err(format!(
                "the network reads {} pixels at {} m, this drape builds {PIXELS} at {RESOLUTION} m; retrain with this drape",
                self.pixels, self.resolution
            ));
        }
        if !(1..=16).contains(&self.members) {
            return Err(format!("{} members; an ensemble has 1 to 16 networks", self.members));
        }
        if self.layers.is_empty() || self.layers.len() > 32 {
            return Err(format!("{} layers; a corner network has 1 to 32", self.layers.len()));
        }
        if let Some((d, c)) = self.layers.iter().find(|(d, c)| !(1..=16).contains(d) || !(1..=256).contains(c)) {
            return Err(format!("layer (dilation {d}, {c} channels): dilations are 1 to 16, channels 1 to 256"));
        }
        if self.weights.format != WeightsFormat::Safetensors || self.weights.file != SAFETENSORS_FILE {
            return Err(format!(
                "weights `{}`: a corner network's weights are `{SAFETENSORS_FILE}`",
                self.weights.file
            ));
        }
        Ok(())
    }
}

impl Default for CornerCard {
    fn default() -> CornerCard {
        CornerCard::new()
    }
}

/// The ONNX graph of a corner ensemble: input `image` `[1, 4, 32, 32]`, output `scores`
/// `[1, 1, 32, 32]`, the members' mean probability (member `k`'s variables under `members.{k}.`).
fn graph(card: &CornerCard, weights: &Weights) -> Result<tract_onnx::pb::ModelProto, String> {
    let mut g = GraphBuilder::new(weights);
    let mut probabilities = Vec::new();
    for k in 0..card.members {
        let mut y = "image".to_string();
        let mut cin = CHANNELS;
        for (i, &(dilation, cout)) in card.layers.iter().enumerate() {
            let (d, p) = (dilation as i64, format!("members.{k}.layers.{i}"));
            y = g.conv_bn_dilated(&y, &format!("{p}.conv"), &format!("{p}.bn"), (cin, cout, 3), 1, d, d)?;
            y = g.node("Relu", &[&y], vec![]);
            cin = cout;
        }
        let logits = g.conv_biased(&y, &format!("members.{k}.head"), (cin, 1, 1))?;
        probabilities.push(g.node("Sigmoid", &[&logits], vec![]));
    }
    let inputs: Vec<&str> = probabilities.iter().map(String::as_str).collect();
    g.node("Mean", &inputs, vec![]);
    let n = PIXELS as i64;
    let doc = format!("drape corner network {:?}, written by drape {}", card.layers, env!("CARGO_PKG_VERSION"));
    g.finish(vec![value_info("image", &[1, CHANNELS as i64, n, n])], ("scores", &[1, 1, n, n]), doc)
}

/// A trained corner network, run by tract.
#[derive(Debug)]
pub struct OnnxCornerNet {
    card: CornerCard,
    runner: Runner,
    dir: PathBuf,
}

impl OnnxCornerNet {
    /// Loads `DIR/card.ron` and its safetensors weights (size and SHA-256 checked).
    pub fn load(dir: &Path) -> Result<OnnxCornerNet, ModelError> {
        let card = CornerCard::load(dir)?;
        let (path, bytes) = card.weights.check(dir)?;
        let weights =
            Weights::from_safetensors(&bytes).map_err(|message| ModelError::Weights { path: path.clone(), message })?;
        let proto = graph(&card, &weights).map_err(|message| ModelError::Weights { path: path.clone(), message })?;
        let runner = Runner::new(&proto, PIXELS as u32, &path)?;
        Ok(OnnxCornerNet { card, runner, dir: dir.to_path_buf() })
    }

    /// The card.
    pub fn card(&self) -> &CornerCard {
        &self.card
    }

    /// The model folder it was loaded from.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// One score per pixel (the members' mean probability), row-major.
    pub fn scores(&self, image: &CornerImage) -> Result<Vec<f32>, InferError> {
        let n = PIXELS;
        if image.input.len() != CHANNELS * n * n {
            return Err(InferError::Input(format!(
                "the corner image has {} values, the network takes {CHANNELS}x{n}x{n}",
                image.input.len()
            )));
        }
        let t =
            Tensor::from_shape(&[1, CHANNELS, n, n], &image.input).map_err(|e| InferError::Engine(e.to_string()))?;
        self.runner.run(tvec!(t.into_tvalue()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A vertical sheet in the y-z plane at x = 0.6, with one point in front of it.
    fn sheet() -> Vec<[f64; 3]> {
        let mut pts: Vec<[f64; 3]> =
            (0..30).flat_map(|i| (0..30).map(move |j| [0.6, -0.29 + 0.02 * i as f64, 0.4 + 0.02 * j as f64])).collect();
        pts.push([0.7, 0.011, 0.701]);
        pts
    }

    #[test]
    fn image_takes_the_point_facing_the_camera_and_places_rows_top_down() {
        let designed = [0.6, 0.0, 0.7];
        let img = CornerImage::new(&sheet(), designed, [0.3, 0.3, 0.3]);
        let n = PIXELS;
        // (y 0.011, z 0.701) falls in column 16, row n - 1 - 16 = 15; the nearer point wins.
        let k = 15 * n + 16;
        assert_eq!(img.points[k], Some([0.7, 0.011, 0.701]));
        assert!((img.input[k] - 0.4).abs() < 1e-6, "depth {}", img.input[k]);
        assert_eq!(img.input[n * n + k], 1.0);
        // The row channel falls from -1 at the top; the column channel rises to the right.
        assert_eq!(img.input[2 * n * n], -1.0);
        assert_eq!(img.input[3 * n * n + n - 1], 1.0);
        // A point outside the box is left out even where a pixel would hold it.
        let boxed = CornerImage::new(&sheet(), designed, [0.3, 0.05, 0.3]);
        assert!(boxed.points.iter().flatten().all(|p| (p[1] - designed[1]).abs() <= 0.05));
        // Every point of the sheet inside the box lands in a pixel (the sheet's 2 cm grid, one each).
        assert_eq!(img.points.iter().flatten().count(), 30 * 30);
    }

    #[test]
    fn label_and_best_pick() {
        let img = CornerImage::new(&sheet(), [0.6, 0.0, 0.7], [0.3, 0.3, 0.3]);
        let corner = [0.6, 0.27, 0.4];
        let label = img.label(&[corner]);
        assert!(label.iter().sum::<f32>() >= 1.0);
        let scores: Vec<f32> = label.iter().map(|l| l * 2.0 - 1.0).collect();
        let best = img.best(&scores, |_| true).unwrap();
        assert!(is_near(&best, &[corner]));
        // Nothing allowed, nothing picked.
        assert_eq!(img.best(&scores, |_| false), None);
    }

    #[test]
    fn card_round_trip_and_refusals() {
        let dir = tempfile::tempdir().unwrap();
        let mut card = CornerCard::new();
        card.save(dir.path()).unwrap();
        assert_eq!(CornerCard::load(dir.path()).unwrap(), card);
        card.pixels = 64;
        card.save(dir.path()).unwrap();
        let e = CornerCard::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("retrain"), "{e}");
        std::fs::write(dir.path().join(CARD_FILE), "(format: 1,").unwrap();
        assert!(matches!(CornerCard::load(dir.path()), Err(ModelError::Card { .. })));
    }

    #[test]
    fn a_network_of_random_weights_runs_and_scores_every_pixel() {
        let dir = tempfile::tempdir().unwrap();
        let mut card = CornerCard::new();
        let mut w = Weights::default();
        let mut value = 0.01f32;
        let mut next = |len: usize| {
            (0..len)
                .map(|_| {
                    value = (value * 1.7 + 0.13) % 1.0;
                    value - 0.5
                })
                .collect::<Vec<f32>>()
        };
        card.members = 2;
        for k in 0..card.members {
            let mut cin = CHANNELS;
            for (i, &(_, c)) in card.layers.iter().enumerate() {
                let p = format!("members.{k}.layers.{i}");
                w.insert(format!("{p}.conv.weight"), vec![c, cin, 3, 3], next(c * cin * 9));
                w.insert(format!("{p}.bn.weight"), vec![c], vec![1.0; c]);
                w.insert(format!("{p}.bn.bias"), vec![c], next(c));
                w.insert(format!("{p}.bn.running_mean"), vec![c], vec![0.0; c]);
                w.insert(format!("{p}.bn.running_var"), vec![c], vec![1.0; c]);
                cin = c;
            }
            w.insert(format!("members.{k}.head.weight"), vec![1, cin, 1, 1], next(cin));
            w.insert(format!("members.{k}.head.bias"), vec![1], vec![0.1]);
        }
        let bytes = w.to_safetensors();
        std::fs::write(dir.path().join(SAFETENSORS_FILE), &bytes).unwrap();
        card.weights.bytes = bytes.len() as u64;
        card.weights.sha256 = drape_core::sha256_hex(&bytes);
        card.save(dir.path()).unwrap();
        let net = OnnxCornerNet::load(dir.path()).unwrap();
        let img = CornerImage::new(&sheet(), [0.6, 0.0, 0.7], [0.3, 0.3, 0.3]);
        let s = net.scores(&img).unwrap();
        assert_eq!(s.len(), PIXELS * PIXELS);
        assert!(s.iter().all(|v| (0.0..=1.0).contains(v)), "probabilities");
        // One member missing: the weights are for another ensemble.
        card.members = 3;
        card.save(dir.path()).unwrap();
        let e = OnnxCornerNet::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("members.2"), "{e}");
        card.members = 2;
        card.save(dir.path()).unwrap();
        // A changed file is refused.
        std::fs::write(dir.path().join(SAFETENSORS_FILE), &bytes[..bytes.len() - 1]).unwrap();
        assert!(matches!(OnnxCornerNet::load(dir.path()), Err(ModelError::Weights { .. })));
    }
}
