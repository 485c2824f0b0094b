//! Training the corner network ([`drape_perception::corner`]) on tch: per-pixel binary cross
//! entropy against "within 5 cm of a target corner" (`CornerPick::next`), over the pixels that hold a
//! garment point, the positives weighted up by how rare they are; Adam with weight decay; the
//! training images mirrored left-right at random (a towel hung from its left corner looks like one
//! hung from its right, mirrored). Dropout (10%) before the last layer. The weights are saved as
//! safetensors beside a [`CornerCard`]; inference runs on tract from the same file.

use std::path::Path;

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::nn::{self, OptimizerConfig};
use tch::{Device, Kind, Tensor};

use drape_perception::card::ModelError;
use drape_perception::corner::{CHANNELS, CornerCard, CornerPick, CornerTraining, OnnxCornerNet, PIXELS, held_out};

use crate::model::save_safetensors;
use crate::train::{Progress, TrainError};

/// The corner network on tch; variable names as the ONNX graph reads them
/// (`layers.{i}.conv.weight`, `layers.{i}.bn.running_var`, `head.bias`).
#[derive(Debug)]
pub struct CornerNet {
    layers: Vec<(nn::Conv2D, nn::BatchNorm)>,
    head: nn::Conv2D,
}

impl CornerNet {
    /// The network of `layers` (`(dilation, channels)`, as [`CornerCard::layers`]) under `p`.
    pub fn new(p: &nn::Path, layers: &[(usize, usize)]) -> CornerNet {
        let mut cin = CHANNELS as i64;
        let layers = layers
            .iter()
            .enumerate()
            .map(|(i, &(dilation, cout))| {
                let (d, cout) = (dilation as i64, cout as i64);
                let q = p / "layers" / i;
                let cfg = nn::ConvConfig { padding: d, dilation: d, bias: false, ..Default::default() };
                let conv = nn::conv2d(&q / "conv", cin, cout, 3, cfg);
                let bn = nn::batch_norm2d(&q / "bn", cout, Default::default());
                cin = cout;
                (conv, bn)
            })
            .collect();
        let head = nn::conv2d(p / "head", cin, 1, 1, Default::default());
        CornerNet { layers, head }
    }

    /// `[B, 4, 32, 32]` images to `[B, 32, 32]` logits.
    pub fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let mut y = x.shallow_clone();
        for (conv, bn) in &self.layers {
            y = y.apply(conv).apply_t(bn, train).relu();
        }
        y.feature_dropout(0.1, train).apply(&self.head).squeeze_dim(1)
    }
}

/// Training settings; `Default` is what trained the shipped model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CornerTrainConfig {
    /// Passes over the training picks.
    pub epochs: usize,
    /// Picks per step.
    pub batch_size: usize,
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// Adam's weight decay.
    pub weight_decay: f64,
    /// Mirror each batch left-right with probability 1/2.
    pub mirror: bool,
    /// Seed of the initialisation, the order and the mirroring.
    pub seed: u64,
}

impl Default for CornerTrainConfig {
    fn default() -> CornerTrainConfig {
        CornerTrainConfig { epochs: 30, batch_size: 16, learning_rate: 2e-3, weight_decay: 1e-4, mirror: true, seed: 0 }
    }
}

/// One training pick: the image ([`drape_perception::corner::CornerImage::input`]) and its label
/// (one value per pixel).
#[derive(Debug, Clone, Copy)]
pub struct CornerExample<'a> {
    /// `[4, 32, 32]`.
    pub input: &'a [f32],
    /// `[32, 32]`, 0 or 1.
    pub label: &'a [f32],
}

/// An ensemble of corner networks trained on tch, ready to save.
#[derive(Debug)]
pub struct TrainedCorner {
    members: Vec<(nn::VarStore, CornerNet)>,
    /// Mean loss of each epoch, member after member.
    pub epoch_losses: Vec<f64>,
}

impl TrainedCorner {
    /// Writes the members' weights (member `k` under `members.{k}.`) and `card` (its members and
    /// weights entry filled in) into `dir` (made if missing).
    pub fn save(&self, dir: &Path, mut card: CornerCard) -> Result<CornerCard, ModelError> {
        std::fs::create_dir_all(dir).map_err(|source| ModelError::Io { path: dir.into(), source })?;
        let mut tensors: Vec<(String, Tensor)> = self
            .members
            .iter()
            .enumerate()
            .flat_map(|(k, (vs, _))| vs.variables().into_iter().map(move |(n, t)| (format!("members.{k}.{n}"), t)))
            .collect();
        tensors.sort_by(|a, b| a.0.cmp(&b.0));
        card.members = self.members.len();
        card.weights = save_safetensors(dir, |tmp| Tensor::write_safetensors(&tensors, tmp))?;
        card.save(dir)?;
        Ok(card)
    }

    /// Eval-mode scores of `inputs` (each `[4, 32, 32]`): the members' mean probability per pixel,
    /// one `Vec` per image.
    pub fn scores(&self, inputs: &[&[f32]]) -> Vec<Vec<f32>> {
        tch::no_grad(|| {
            inputs
                .chunks(64)
                .flat_map(|chunk| {
                    let x = stack(chunk, &[CHANNELS as i64, PIXELS as i64, PIXELS as i64]);
                    let sum = self
                        .members
                        .iter()
                        .map(|(_, net)| net.forward_t(&x, false).sigmoid())
                        .reduce(|a, b| a + b)
                        .expect("an ensemble has a member");
                    let out = (sum / self.members.len() as f64).reshape([chunk.len() as i64, -1]);
                    (0..chunk.len() as i64).map(move |i| Vec::<f32>::try_from(out.get(i)).unwrap_or_default())
                })
                .collect()
        })
    }
}

fn stack(rows: &[&[f32]], shape: &[i64]) -> Tensor {
    let flat: Vec<f32> = rows.iter().flat_map(|r| r.iter().copied()).collect();
    let mut dims = vec![rows.len() as i64];
    dims.extend_from_slice(shape);
    Tensor::from_slice(&flat).reshape(dims)
}

/// Trains `members` corner networks of `layers` on `examples` (on the CPU), member `k` from seed
/// `cfg.seed + k`; the progress counts epochs over all members.
pub fn train_corner(
    examples: &[CornerExample],
    layers: &[(usize, usize)],
    members: usize,
    cfg: &CornerTrainConfig,
    progress: &mut dyn FnMut(&Progress),
) -> Result<TrainedCorner, TrainError> {
    if members == 0 {
        return Err(TrainError::Config("an ensemble needs one member or more".into()));
    }
    let mut trained = TrainedCorner { members: Vec::new(), epoch_losses: Vec::new() };
    for k in 0..members {
        let cfg_k = CornerTrainConfig { seed: cfg.seed + k as u64, ..*cfg };
        let (vs, net, losses) = train_member(examples, layers, &cfg_k, &mut |p| {
            progress(&Progress { epoch: k * cfg.epochs + p.epoch, epochs: members * cfg.epochs, ..*p })
        })?;
        trained.members.push((vs, net));
        trained.epoch_losses.extend(losses);
    }
    Ok(trained)
}

type Member = (nn::VarStore, CornerNet, Vec<f64>);

fn train_member(
    examples: &[CornerExample],
    layers: &[(usize, usize)],
    cfg: &CornerTrainConfig,
    progress: &mut dyn FnMut(&Progress),
) -> Result<Member, TrainError> {
    let n = (PIXELS * PIXELS) as i64;
    if cfg.epochs == 0
        || cfg.batch_size < 2
        || !(cfg.learning_rate.is_finite() && cfg.learning_rate > 0.0)
        || !(cfg.weight_decay.is_finite() && cfg.weight_decay >= 0.0)
    {
        return Err(TrainError::Config(format!(
            "epochs {}, batch size {}, learning rate {}, weight decay {}: need epochs >= 1, a batch of 2 or more (batch norm), a positive rate and a decay >= 0",
            cfg.epochs, cfg.batch_size, cfg.learning_rate, cfg.weight_decay
        )));
    }
    if let Some((i, _)) =
        examples.iter().enumerate().find(|(_, e)| e.input.len() != CHANNELS * n as usize || e.label.len() != n as usize)
    {
        return Err(TrainError::Data(format!(
            "pick {i} is not a {CHANNELS}x{PIXELS}x{PIXELS} image with a label per pixel"
        )));
    }
    let x =
        stack(&examples.iter().map(|e| e.input).collect::<Vec<_>>(), &[CHANNELS as i64, PIXELS as i64, PIXELS as i64]);
    let y = stack(&examples.iter().map(|e| e.label).collect::<Vec<_>>(), &[PIXELS as i64, PIXELS as i64]);
    let mask = x.narrow(1, 1, 1).squeeze_dim(1);
    let positives = y.sum(Kind::Float).double_value(&[]);
    if positives < 1.0 {
        return Err(TrainError::Data(format!(
            "none of the {} picks has a corner pixel to learn from (the holder on a corner, a corner next to it in view)",
            examples.len()
        )));
    }
    let pos_weight = Tensor::from((mask.sum(Kind::Float).double_value(&[]) - positives) / positives);
    tch::manual_seed(cfg.seed as i64);
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let vs = nn::VarStore::new(Device::Cpu);
    let net = CornerNet::new(&vs.root(), layers);
    let mut opt = nn::Adam { wd: cfg.weight_decay, ..Default::default() }.build(&vs, cfg.learning_rate)?;
    let mut order: Vec<i64> = (0..examples.len() as i64).collect();
    let steps = examples.len().div_ceil(cfg.batch_size);
    let mut epoch_losses = Vec::with_capacity(cfg.epochs);
    for epoch in 0..cfg.epochs {
        order.shuffle(&mut rng);
        let (mut total, mut count) = (0.0, 0usize);
        // A last batch of one would break batch norm: drop it.
        for (step, idx) in order.chunks(cfg.batch_size).filter(|b| b.len() >= 2).enumerate() {
            let i = Tensor::from_slice(idx);
            let (mut xb, mut yb) = (x.index_select(0, &i), y.index_select(0, &i));
            if cfg.mirror && rng.random_bool(0.5) {
                // Mirror depth and mask, keep the coordinate channels.
                xb = Tensor::cat(&[xb.narrow(1, 0, 2).flip([3]), xb.narrow(1, 2, 2)], 1);
                yb = yb.flip([2]);
            }
            let m = xb.narrow(1, 1, 1).squeeze_dim(1);
            let per_pixel = net.forward_t(&xb, true).binary_cross_entropy_with_logits(
                &yb,
                None::<&Tensor>,
                Some(&pos_weight),
                tch::Reduction::None,
            );
            let loss = (per_pixel * &m).sum(Kind::Float) / m.sum(Kind::Float).clamp_min(1.0);
            opt.backward_step(&loss);
            let l = loss.double_value(&[]);
            if !l.is_finite() {
                return Err(TrainError::Diverged { epoch: epoch + 1, loss: l });
            }
            total += l * idx.len() as f64;
            count += idx.len();
            progress(&Progress {
                epoch: epoch + 1,
                epochs: cfg.epochs,
                step: step + 1,
                steps,
                loss: l,
                learning_rate: cfg.learning_rate,
            });
        }
        epoch_losses.push(total / count.max(1) as f64);
    }
    Ok((vs, net, epoch_losses))
}

/// What [`train_and_test`] did.
#[derive(Debug, Clone)]
pub struct CornerOutcome {
    /// The card written beside the weights.
    pub card: CornerCard,
    /// For each held-out pick: whether the network's pick (on tract), and the rule's, hit.
    pub test: Vec<(bool, bool)>,
}

/// Trains a corner network of this build's layers on the picks of four garments in five
/// ([`held_out`]), writes it to `dir` with its card, loads it back on tract (as the runtime will)
/// and counts on the held-out garments how often its best pixel is a target corner,
/// against the library's rule and the ceiling. `sources` and `digest` name the data on the card.
pub fn train_and_test(
    picks: &[CornerPick],
    cfg: &CornerTrainConfig,
    dir: &Path,
    (sources, digest): (Vec<String>, String),
    progress: &mut dyn FnMut(&Progress),
) -> Result<CornerOutcome, CornerTrainError> {
    let test = held_out(picks);
    let labels: Vec<Vec<f32>> = picks.iter().map(CornerPick::label).collect();
    let examples: Vec<CornerExample> = picks
        .iter()
        .zip(&labels)
        .zip(&test)
        .filter(|(_, t)| !**t)
        .map(|((p, l), _)| CornerExample { input: &p.image.input, label: l })
        .collect();
    let mut card = CornerCard::new();
    let trained = train_corner(&examples, &card.layers.clone(), card.members, cfg, progress)?;
    card = trained.save(dir, card)?;
    let net = OnnxCornerNet::load(dir)?;
    let mut outcome = Vec::new();
    for (p, _) in picks.iter().zip(&test).filter(|(_, t)| **t) {
        let scores = net.scores(&p.image).map_err(|e| CornerTrainError::Infer(e.to_string()))?;
        let hit = p.image.best(&scores, |_| true).is_some_and(|q| p.hit(&q));
        outcome.push((hit, p.hit(&p.taken)));
    }
    let count = |f: &dyn Fn(&(bool, bool)) -> bool| outcome.iter().filter(|o| f(o)).count();
    card.training = Some(CornerTraining {
        clouds: sources,
        data_digest: digest,
        train_samples: examples.len(),
        test_samples: outcome.len(),
        split: "garments (by size) in name order, every fifth held out".into(),
        epochs: cfg.epochs,
        batch_size: cfg.batch_size,
        learning_rate: cfg.learning_rate,
        weight_decay: cfg.weight_decay,
        mirror: cfg.mirror,
        seed: cfg.seed,
        epoch_losses: trained.epoch_losses.clone(),
        test_hits: count(&|o| o.0),
        rule_test_hits: count(&|o| o.1),
        test_ceiling: picks.iter().zip(&test).filter(|(p, t)| **t && p.reachable()).count(),
    });
    card.save(dir)?;
    Ok(CornerOutcome { card, test: outcome })
}

/// Why [`train_and_test`] stopped.
#[derive(Debug, thiserror::Error)]
pub enum CornerTrainError {
    /// Training refused the settings or the data, or diverged.
    #[error(transparent)]
    Train(#[from] TrainError),
    /// The model folder could not be written or read back.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// tract could not run the saved network.
    #[error("the saved network does not run on tract: {0}")]
    Infer(String),
}

#[cfg(test)]
mod tests {
    use super::*;
    use drape_perception::corner::{CornerImage, OnnxCornerNet};

    /// Sheets hanging in front of the camera whose "corner" is their lowest right point.
    fn examples(k: usize) -> Vec<(CornerImage, Vec<f32>)> {
        (0..k)
            .map(|s| {
                let (w, h) = (0.2 + 0.01 * (s % 7) as f64, 0.3 + 0.01 * (s % 5) as f64);
                let pts: Vec<[f64; 3]> = (0..=20)
                    .flat_map(|i| {
                        (0..=20).map(move |j| {
                            [
                                0.6 + 0.01 * (j as f64 * 0.3).sin(),
                                -w / 2.0 + w * i as f64 / 20.0,
                                0.5 + h * j as f64 / 20.0,
                            ]
                        })
                    })
                    .collect();
                let img = CornerImage::new(&pts, [0.6, 0.0, 0.65], [0.3, 0.3, 0.3]);
                let label = img.label(&[[0.6, w / 2.0, 0.5]]);
                (img, label)
            })
            .collect()
    }

    #[test]
    fn learns_a_corner_and_tract_runs_the_saved_weights_as_tch_does() {
        let data = examples(24);
        let ex: Vec<CornerExample> = data.iter().map(|(i, l)| CornerExample { input: &i.input, label: l }).collect();
        let cfg = CornerTrainConfig { epochs: 8, mirror: false, ..Default::default() };
        let layers = [(1, 4), (2, 4)];
        let trained = train_corner(&ex, &layers, 2, &cfg, &mut |_| {}).unwrap();
        let first = &trained.epoch_losses[..8];
        assert!(first.last() < first.first(), "{:?}", trained.epoch_losses);
        let dir = tempfile::tempdir().unwrap();
        let mut card = CornerCard::new();
        card.layers = layers.to_vec();
        assert_eq!(trained.save(dir.path(), card).unwrap().members, 2);
        let net = OnnxCornerNet::load(dir.path()).unwrap();
        let tch_scores = trained.scores(&[&data[3].0.input]);
        let tract = net.scores(&data[3].0).unwrap();
        let worst = tch_scores[0].iter().zip(&tract).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
        assert!(worst < 1e-4, "tch and tract differ by {worst}");
    }

    #[test]
    fn refuses_settings_and_data_it_cannot_train_on() {
        let data = examples(4);
        let ex: Vec<CornerExample> = data.iter().map(|(i, l)| CornerExample { input: &i.input, label: l }).collect();
        let bad = CornerTrainConfig { batch_size: 1, ..Default::default() };
        assert!(matches!(train_corner(&ex, &[(1, 4)], 1, &bad, &mut |_| {}), Err(TrainError::Config(_))));
        assert!(matches!(
            train_corner(&ex, &[(1, 4)], 0, &Default::default(), &mut |_| {}),
            Err(TrainError::Config(_))
        ));
        let zero = vec![0.0; PIXELS * PIXELS];
        let none: Vec<CornerExample> =
            data.iter().map(|(i, _)| CornerExample { input: &i.input, label: &zero }).collect();
        assert!(matches!(
            train_corner(&none, &[(1, 4)], 1, &Default::default(), &mut |_| {}),
            Err(TrainError::Data(_))
        ));
    }
}
