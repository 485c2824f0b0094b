//! Training GarNet (triplet loss) and KCNet (negative log-likelihood), feature `torch`.
//!
//! Both use the authors' schedule: Adam, learning rate 1e-3, multiplied by 0.1 every 8 epochs
//! (StepLR), batch size 32. GarNet's loss is the triplet loss on **squared** Euclidean distances
//! with margin 1, `mean(max(0, |a - p|² - |a - n|² + 1))` as the authors wrote it (libtorch's
//! `triplet_margin_loss` uses plain distances, so it is not used). Each epoch takes every training
//! image once as an anchor, with a random positive of its class and a random negative of another.

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Tensor, nn, nn::OptimizerConfig};

use crate::nets::{GarNet, KcNet, one_hot};

/// Training settings. `Default` is the authors' schedule with 30 epochs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Passes over the training set.
    pub epochs: usize,
    /// Triplets (GarNet) or images (KCNet) per step.
    pub batch_size: usize,
    /// Adam's initial learning rate.
    pub learning_rate: f64,
    /// StepLR step, in epochs.
    pub lr_step: usize,
    /// StepLR factor.
    pub lr_gamma: f64,
    /// Triplet margin.
    pub margin: f64,
    /// Seed of the weight initialisation and the sampling.
    pub seed: u64,
    /// After training, re-estimate batch-norm running statistics with the final weights ("precise
    /// BN": forward passes over the training set without gradients). The authors' code did not;
    /// without it the running averages lag the last weights and eval-mode outputs drift, which on
    /// small data visibly blurs the GSM clusters.
    #[serde(default = "yes")]
    pub recalibrate_batch_norm: bool,
}

fn yes() -> bool {
    true
}

impl Default for TrainConfig {
    fn default() -> TrainConfig {
        TrainConfig {
            epochs: 30,
            batch_size: 32,
            learning_rate: 1e-3,
            lr_step: 8,
            lr_gamma: 0.1,
            margin: 1.0,
            seed: 0,
            recalibrate_batch_norm: true,
        }
    }
}

impl TrainConfig {
    /// The learning rate during `epoch` (0-based).
    pub fn learning_rate_at(&self, epoch: usize) -> f64 {
        self.learning_rate * self.lr_gamma.powi((epoch / self.lr_step.max(1)) as i32)
    }

    /// Checks the settings.
    pub fn validate(&self) -> Result<(), TrainError> {
        let bad = |m: String| Err(TrainError::Config(m));
        if self.epochs == 0 {
            return bad("epochs must be at least 1".into());
        }
        if self.batch_size < 2 {
            return bad(format!("batch size {} must be at least 2 (batch norm needs two samples)", self.batch_size));
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return bad(format!("learning rate {} must be positive", self.learning_rate));
        }
        if self.lr_step == 0 || !(self.lr_gamma.is_finite() && self.lr_gamma > 0.0) {
            return bad("lr step must be at least 1 and lr gamma positive".into());
        }
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            return bad(format!("margin {} must be a non-negative number", self.margin));
        }
        Ok(())
    }
}

/// Where training is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// 1-based epoch.
    pub epoch: usize,
    /// Total epochs.
    pub epochs: usize,
    /// 1-based step within the epoch.
    pub step: usize,
    /// Steps per epoch.
    pub steps: usize,
    /// Loss of this step.
    pub loss: f64,
    /// Learning rate of this epoch.
    pub learning_rate: f64,
}

/// What training did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainReport {
    /// Mean loss of each epoch.
    pub epoch_losses: Vec<f64>,
}

/// Why training failed.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// Bad settings.
    #[error("training settings: {0}")]
    Config(String),
    /// Data that cannot train this network.
    #[error("training data: {0}")]
    Data(String),
    /// The loss diverged.
    #[error("the loss became {loss} at epoch {epoch}: lower the learning rate or check the inputs for NaN")]
    Diverged {
        /// 1-based epoch.
        epoch: usize,
        /// The loss.
        loss: f64,
    },
    /// libtorch failed.
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
}

/// Training images in memory: `[N, 1, S, S]` normalised inputs (stored as f16 to halve memory),
/// a class label per image, and the shape index per image (KCNet's one-hot input).
#[derive(Debug)]
pub struct ImageSet {
    /// `[N, 1, S, S]`, `Kind::Half`, on the CPU.
    pub images: Tensor,
    /// Class index per image.
    pub labels: Vec<usize>,
    /// Shape index per image (0..5).
    pub shapes: Vec<usize>,
}

impl ImageSet {
    /// Builds a set from normalised images of `size²` values each.
    pub fn new(images: &[Vec<f32>], size: u32, labels: Vec<usize>, shapes: Vec<usize>) -> Result<ImageSet, TrainError> {
        let n = images.len();
        if labels.len() != n || shapes.len() != n {
            return Err(TrainError::Data(format!("{n} images, {} labels, {} shapes", labels.len(), shapes.len())));
        }
        let s = size as usize;
        let mut flat = Vec::with_capacity(n * s * s);
        for (i, img) in images.iter().enumerate() {
            if img.len() != s * s {
                return Err(TrainError::Data(format!("image {i} has {} values, not {size}x{size}", img.len())));
            }
            if let Some(v) = img.iter().find(|v| !v.is_finite()) {
                return Err(TrainError::Data(format!("image {i} holds {v}")));
            }
            flat.extend_from_slice(img);
        }
        if shapes.iter().any(|&s| s >= 5) {
            return Err(TrainError::Data("shape index out of 0..5".into()));
        }
        let images = Tensor::from_slice(&flat).view([n as i64, 1, size as i64, size as i64]).to_kind(Kind::Half);
        Ok(ImageSet { images, labels, shapes })
    }

    /// Number of images.
    pub fn len(&self) -> usize {
        self.labels.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }

    /// Float images at `idx`, on `device`.
    pub fn batch(&self, idx: &[usize], device: Device) -> Tensor {
        let i = Tensor::from_slice(&idx.iter().map(|&i| i as i64).collect::<Vec<_>>());
        self.images.index_select(0, &i).to_kind(Kind::Float).to_device(device)
    }
}

/// The triplet loss on squared distances: `mean(max(0, |a-p|² - |a-n|² + margin))`.
pub fn triplet_loss(anchor: &Tensor, positive: &Tensor, negative: &Tensor, margin: f64) -> Tensor {
    let dp = (anchor - positive).pow_tensor_scalar(2).sum_dim_intlist([1i64].as_slice(), false, Kind::Float);
    let dn = (anchor - negative).pow_tensor_scalar(2).sum_dim_intlist([1i64].as_slice(), false, Kind::Float);
    (dp - dn + margin).clamp_min(0.0).mean(Kind::Float)
}

/// Seeds libtorch's generator (call before creating a network, for reproducible weights).
pub fn seed(seed: u64) {
    tch::manual_seed(seed as i64);
}

/// Trains a GarNet with the triplet loss. Every class needs at least two images, and there must
/// be at least two classes.
pub fn train_garnet(
    net: &GarNet,
    vs: &nn::VarStore,
    data: &ImageSet,
    cfg: &TrainConfig,
    progress: &mut dyn FnMut(&Progress),
) -> Result<TrainReport, TrainError> {
    cfg.validate()?;
    let classes = data.labels.iter().max().map(|m| m + 1).unwrap_or(0);
    let mut by_class: Vec<Vec<usize>> = vec![Vec::new(); classes];
    for (i, &l) in data.labels.iter().enumerate() {
        by_class[l].push(i);
    }
    let present: Vec<usize> = (0..classes).filter(|&c| !by_class[c].is_empty()).collect();
    if present.len() < 2 {
        return Err(TrainError::Data(format!("a triplet loss needs two classes or more; got {}", present.len())));
    }
    if let Some(c) = present.iter().find(|&&c| by_class[c].len() < 2) {
        return Err(TrainError::Data(format!("class {c} has one image: a positive pair needs two")));
    }
    let device = vs.device();
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut opt = nn::Adam::default().build(vs, cfg.learning_rate)?;
    let mut order: Vec<usize> = (0..data.len()).collect();
    let steps = data.len().div_ceil(cfg.batch_size);
    let mut epoch_losses = Vec::with_capacity(cfg.epochs);
    for epoch in 0..cfg.epochs {
        let lr = cfg.learning_rate_at(epoch);
        opt.set_lr(lr);
        order.shuffle(&mut rng);
        let (mut total, mut count) = (0.0, 0usize);
        for (step, anchors) in order.chunks(cfg.batch_size).enumerate() {
            let mut pos = Vec::with_capacity(anchors.len());
            let mut neg = Vec::with_capacity(anchors.len());
            for &a in anchors {
                let same = &by_class[data.labels[a]];
                let p = loop {
                    let p = same[rng.random_range(0..same.len())];
                    if p != a {
                        break p;
                    }
                };
                let other = loop {
                    let c = present[rng.random_range(0..present.len())];
                    if c != data.labels[a] {
                        break c;
                    }
                };
                pos.push(p);
                neg.push(by_class[other][rng.random_range(0..by_class[other].len())]);
            }
            // One forward pass over anchors, positives and negatives (batch norm sees all three).
            let all: Vec<usize> = anchors.iter().chain(&pos).chain(&neg).copied().collect();
            let out = net.forward_t(&data.batch(&all, device), true);
            let b = anchors.len() as i64;
            let loss = triplet_loss(&out.narrow(0, 0, b), &out.narrow(0, b, b), &out.narrow(0, 2 * b, b), cfg.margin);
            opt.backward_step(&loss);
            let l = loss.double_value(&[]);
            if !l.is_finite() {
                return Err(TrainError::Diverged { epoch: epoch + 1, loss: l });
            }
            total += l * anchors.len() as f64;
            count += anchors.len();
            progress(&Progress {
                epoch: epoch + 1,
                epochs: cfg.epochs,
                step: step + 1,
                steps,
                loss: l,
                learning_rate: lr,
            });
        }
        epoch_losses.push(total / count.max(1) as f64);
    }
    if cfg.recalibrate_batch_norm {
        recalibrate(data, cfg.batch_size * 3, device, &mut rng, &mut |x, _| {
            let _ = net.forward_t(x, true);
        });
    }
    Ok(TrainReport { epoch_losses })
}

/// Re-estimates batch-norm running statistics: train-mode forward passes without gradients over
/// shuffled batches, at least 40 batches (batch norm's momentum is 0.1, so the old statistics
/// weigh 0.9^40 < 2% at the end) and at least one pass over the data.
fn recalibrate(
    data: &ImageSet,
    batch: usize,
    device: Device,
    rng: &mut ChaCha8Rng,
    forward: &mut dyn FnMut(&Tensor, &[usize]),
) {
    let mut order: Vec<usize> = (0..data.len()).collect();
    let per_pass = data.len().div_ceil(batch.max(2)).max(1);
    let passes = 40usize.div_ceil(per_pass).max(1);
    tch::no_grad(|| {
        for _ in 0..passes {
            order.shuffle(rng);
            for idx in order.chunks(batch.max(2)).filter(|b| b.len() >= 2) {
                forward(&data.batch(idx, device), idx);
            }
        }
    });
}

/// Trains a KCNet with the NLL loss; labels are 50-way class indices, shapes the one-hot input.
pub fn train_kcnet(
    net: &KcNet,
    vs: &nn::VarStore,
    data: &ImageSet,
    cfg: &TrainConfig,
    progress: &mut dyn FnMut(&Progress),
) -> Result<TrainReport, TrainError> {
    cfg.validate()?;
    if data.len() < 2 {
        return Err(TrainError::Data(format!("{} images: KCNet needs at least two", data.len())));
    }
    if let Some(l) = data.labels.iter().find(|&&l| l >= 50) {
        return Err(TrainError::Data(format!("class {l} is not one of the 50 KCNet classes")));
    }
    let device = vs.device();
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut opt = nn::Adam::default().build(vs, cfg.learning_rate)?;
    let mut order: Vec<usize> = (0..data.len()).collect();
    let mut epoch_losses = Vec::with_capacity(cfg.epochs);
    for epoch in 0..cfg.epochs {
        let lr = cfg.learning_rate_at(epoch);
        opt.set_lr(lr);
        order.shuffle(&mut rng);
        // A last batch of one image is dropped: batch norm cannot train on a single sample.
        let batches: Vec<&[usize]> = order.chunks(cfg.batch_size).filter(|b| b.len() >= 2).collect();
        let steps = batches.len();
        let (mut total, mut count) = (0.0, 0usize);
        for (step, idx) in batches.into_iter().enumerate() {
            let x = data.batch(idx, device);
            let shapes: Vec<usize> = idx.iter().map(|&i| data.shapes[i]).collect();
            let y =
                Tensor::from_slice(&idx.iter().map(|&i| data.labels[i] as i64).collect::<Vec<_>>()).to_device(device);
            let out = net.forward_t(&x, &one_hot(&shapes, device), true);
            let loss = out.nll_loss(&y);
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
                learning_rate: lr,
            });
        }
        epoch_losses.push(total / count.max(1) as f64);
    }
    if cfg.recalibrate_batch_norm {
        recalibrate(data, cfg.batch_size, device, &mut rng, &mut |x, idx| {
            let shapes: Vec<usize> = idx.iter().map(|&i| data.shapes[i]).collect();
            let _ = net.forward_t(x, &one_hot(&shapes, device), true);
        });
    }
    Ok(TrainReport { epoch_losses })
}

/// GSM points of every image (eval mode, no gradients), in batches.
pub fn embed(net: &GarNet, data: &ImageSet, device: Device, batch: usize) -> Vec<[f64; 2]> {
    let idx: Vec<usize> = (0..data.len()).collect();
    let mut out = Vec::with_capacity(data.len());
    tch::no_grad(|| {
        for chunk in idx.chunks(batch.max(1)) {
            let y = net.forward_t(&data.batch(chunk, device), false).to_device(Device::Cpu).to_kind(Kind::Double);
            let v: Vec<f64> = Vec::try_from(y.flatten(0, -1)).unwrap_or_default();
            out.extend(v.chunks(2).map(|c| [c[0], c[1]]));
        }
    });
    out
}

/// KCNet log-probabilities `[N, 50]` of every image with its own shape as the one-hot input.
pub fn kcnet_log_probs(net: &KcNet, data: &ImageSet, device: Device, batch: usize) -> Vec<Vec<f32>> {
    let idx: Vec<usize> = (0..data.len()).collect();
    let mut out = Vec::with_capacity(data.len());
    tch::no_grad(|| {
        for chunk in idx.chunks(batch.max(1)) {
            let shapes: Vec<usize> = chunk.iter().map(|&i| data.shapes[i]).collect();
            let y = net.forward_t(&data.batch(chunk, device), &one_hot(&shapes, device), false).to_device(Device::Cpu);
            let v: Vec<f32> = Vec::try_from(y.flatten(0, -1)).unwrap_or_default();
            out.extend(v.chunks(50).map(|c| c.to_vec()));
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use drape_perception::card::Architecture;

    fn tiny() -> Architecture {
        Architecture { width: 4, input_size: 32, head: 32, shape_embedding: 8 }
    }

    /// Images of class k: a bright square whose position and size depend on k, with noise.
    fn toy(classes: usize, per: usize, size: usize, seed: u64) -> (Vec<Vec<f32>>, Vec<usize>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (mut imgs, mut labels) = (Vec::new(), Vec::new());
        for k in 0..classes {
            for _ in 0..per {
                let mut img = vec![0f32; size * size];
                let (ox, oy) = ((k * 7) % (size - 10), (k * 11) % (size - 10));
                let side = 6 + (k % 3) * 2;
                let (jx, jy) = (rng.random_range(0..3usize), rng.random_range(0..3usize));
                for y in 0..side {
                    for x in 0..side {
                        let (px, py) = ((ox + jx + x).min(size - 1), (oy + jy + y).min(size - 1));
                        img[py * size + px] = 1.0;
                    }
                }
                for v in img.iter_mut() {
                    *v += rng.random_range(-0.1..0.1);
                }
                imgs.push(img);
                labels.push(k);
            }
        }
        (imgs, labels)
    }

    #[test]
    fn triplet_loss_is_on_squared_distances() {
        let a = Tensor::from_slice(&[0.0f32, 0.0]).view([1, 2]);
        let p = Tensor::from_slice(&[1.0f32, 1.0]).view([1, 2]);
        let n = Tensor::from_slice(&[3.0f32, 0.0]).view([1, 2]);
        // |a-p|² = 2, |a-n|² = 9: max(0, 2 - 9 + 1) = 0; swapped: 9 - 2 + 1 = 8.
        assert_eq!(triplet_loss(&a, &p, &n, 1.0).double_value(&[]), 0.0);
        assert_eq!(triplet_loss(&a, &n, &p, 1.0).double_value(&[]), 8.0);
        // With plain distances it would be 3 - 1.414 + 1 = 2.586: not what the authors used.
        let libtorch =
            Tensor::triplet_margin_loss(&a, &n, &p, 1.0, 2.0, 1e-6, false, tch::Reduction::Mean).double_value(&[]);
        assert!((libtorch - 2.586).abs() < 1e-3, "{libtorch}");
    }

    #[test]
    fn step_decay() {
        let c = TrainConfig::default();
        assert_eq!(c.learning_rate_at(0), 1e-3);
        assert_eq!(c.learning_rate_at(7), 1e-3);
        assert!((c.learning_rate_at(8) - 1e-4).abs() < 1e-15);
        assert!((c.learning_rate_at(16) - 1e-5).abs() < 1e-16);
        assert!(TrainConfig { batch_size: 1, ..c }.validate().is_err());
        assert!(TrainConfig { epochs: 0, ..c }.validate().is_err());
    }

    #[test]
    fn tiny_garnet_learns_separate_clusters() {
        tch::set_num_threads(2);
        seed(1);
        let (imgs, labels) = toy(3, 24, 32, 5);
        let set = ImageSet::new(&imgs, 32, labels.clone(), vec![0; labels.len()]).unwrap();
        let vs = nn::VarStore::new(Device::Cpu);
        let net = GarNet::new(&vs.root(), &tiny());
        let cfg = TrainConfig { epochs: 6, batch_size: 16, seed: 2, ..Default::default() };
        let mut steps = 0;
        let report = train_garnet(&net, &vs, &set, &cfg, &mut |_| steps += 1).unwrap();
        assert_eq!(steps, 6 * 72usize.div_ceil(16));
        // The loss falls: the best of the last three epochs is under half the first. One epoch's
        // mean is noisy (triplets are mined per batch; once 0.68, 0.63, 0.88, 0.18, 0.31, 0.39 on a
        // loaded machine), so the last alone is not the measure.
        let first = report.epoch_losses[0];
        let late = report.epoch_losses[report.epoch_losses.len() - 3..].iter().copied().fold(f64::MAX, f64::min);
        assert!(late < 0.5 * first, "triplet loss should fall: {:?}", report.epoch_losses);
        // Clusters separate: nearly every point is nearer its own class mean than any other (once
        // 67 of 72 on a loaded machine: libtorch's thread pool, shared with the tests running
        // beside this one, does not sum in a fixed order; chance is a third).
        let pts = embed(&net, &set, Device::Cpu, 64);
        let mut means = [[0.0f64; 2]; 3];
        for (p, &l) in pts.iter().zip(&labels) {
            means[l][0] += p[0] / 24.0;
            means[l][1] += p[1] / 24.0;
        }
        let d2 = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
        let correct = pts
            .iter()
            .zip(&labels)
            .filter(|(p, l)| (0..3).all(|k| k == **l || d2(**p, means[**l]) < d2(**p, means[k])))
            .count();
        assert!(correct as f64 >= 0.9 * pts.len() as f64, "{correct} of {} nearest their own mean", pts.len());
    }

    #[test]
    fn tiny_kcnet_learns_a_separable_set() {
        tch::set_num_threads(2);
        seed(4);
        // Six classes across two shapes: configurations 1..=3 of jeans (0..3) and towel (30..33).
        let (imgs, k) = toy(6, 16, 32, 9);
        let labels: Vec<usize> = k.iter().map(|&k| if k < 3 { k } else { 30 + k - 3 }).collect();
        let shapes: Vec<usize> = labels.iter().map(|&l| l / 10).collect();
        let set = ImageSet::new(&imgs, 32, labels.clone(), shapes).unwrap();
        let vs = nn::VarStore::new(Device::Cpu);
        let net = KcNet::new(&vs.root(), &tiny());
        let cfg = TrainConfig { epochs: 8, batch_size: 16, seed: 3, ..Default::default() };
        let report = train_kcnet(&net, &vs, &set, &cfg, &mut |_| {}).unwrap();
        assert!(report.epoch_losses.last().unwrap() < &(0.3 * report.epoch_losses[0]), "{:?}", report.epoch_losses);
        let lp = kcnet_log_probs(&net, &set, Device::Cpu, 64);
        let correct = lp
            .iter()
            .zip(&labels)
            .filter(|(row, l)| row.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map(|(i, _)| i) == Some(**l))
            .count();
        assert!(correct as f64 >= 0.95 * labels.len() as f64, "accuracy {correct}/{}", labels.len());
    }

    #[test]
    fn bad_data_is_an_error() {
        let (imgs, labels) = toy(1, 4, 32, 1);
        let set = ImageSet::new(&imgs, 32, labels, vec![0; 4]).unwrap();
        let vs = nn::VarStore::new(Device::Cpu);
        let net = GarNet::new(&vs.root(), &tiny());
        let e = train_garnet(&net, &vs, &set, &TrainConfig::default(), &mut |_| {}).unwrap_err();
        assert!(e.to_string().contains("two classes"), "{e}");
        assert!(ImageSet::new(&[vec![0.0; 3]], 32, vec![0], vec![0]).is_err());
        assert!(ImageSet::new(&[vec![f32::NAN; 1024]], 32, vec![0], vec![0]).is_err());
    }
}
