//! Trained models on disk and in memory: VarStore weights or TorchScript modules
//! with a [`ModelCard`], inference, and continuous perception over depth frames.
//!
//! ```no_run
//! use drape_perception_tch::model::GarNetModel;
//! use drape_perception::preprocess::DepthFrame;
//! use drape_perception::gsm::Decision;
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let model = GarNetModel::load("models/garnet".as_ref(), tch::Device::Cpu)?;
//! let mut seen = model.perception()?;
//! for frame in ["f000.png", "f001.png"] {
//!     if let Decision::Decided { class, frames, vote_share } = seen.feed_frame(&DepthFrame::load(frame.as_ref())?, None)? {
//!         println!("{} after {frames} frames ({:.0}% of votes)", model.card().classes[class], vote_share * 100.0);
//!         break;
//!     }
//! }
//! # Ok(()) }
//! ```

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use drape_core::Shape;
use tch::{CModule, Device, Kind, Tensor, nn};

use crate::nets::{FoldedBackbone, GarNet, KcNet, one_hot};
use drape_perception::card::{
    Architecture, CARD_FORMAT, ModelCard, ModelError, Network, SAFETENSORS_FILE, TORCHSCRIPT_FILE, WeightsFile,
    WeightsFormat,
};
use drape_perception::gsm::{ContinuousPerception, Decision, GsmRegions};
use drape_perception::preprocess::{DepthFrame, Mask};

pub use drape_perception::onnx::{KcPrediction, pick_configuration};

/// Why inference on libtorch failed: as in the plain-Rust inference, or in libtorch itself.
#[derive(Debug, thiserror::Error)]
pub enum InferError {
    /// What the plain-Rust inference refuses too: a frame, a decision-rule point, an input or a
    /// model that does not fit.
    #[error(transparent)]
    Infer(#[from] drape_perception::onnx::InferError),
    /// libtorch failed.
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
}

impl InferError {
    fn input(message: String) -> InferError {
        InferError::Infer(drape_perception::onnx::InferError::Input(message))
    }
    fn model(message: String) -> InferError {
        InferError::Infer(drape_perception::onnx::InferError::Model(message))
    }
}

impl From<drape_perception::gsm::GsmError> for InferError {
    fn from(e: drape_perception::gsm::GsmError) -> InferError {
        InferError::Infer(e.into())
    }
}

impl From<drape_perception::preprocess::PreprocessError> for InferError {
    fn from(e: drape_perception::preprocess::PreprocessError) -> InferError {
        InferError::Infer(e.into())
    }
}

enum Imp<N> {
    Native { vs: nn::VarStore, net: N, folded: FoldedBackbone },
    Script(CModule),
}

impl<N> std::fmt::Debug for Imp<N> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Imp::Native { .. } => f.write_str("Native"),
            Imp::Script(_) => f.write_str("TorchScript"),
        }
    }
}

fn refold(b: &crate::nets::Backbone, kind: Kind, channels_last: bool) -> FoldedBackbone {
    let f = FoldedBackbone::new(b);
    let f = if channels_last { f.channels_last() } else { f };
    if kind == Kind::Float { f } else { f.to_kind(kind) }
}

/// Writes a VarStore's weights as safetensors into `dir` atomically (through a temporary file,
/// because libtorch writes to paths) and returns their [`WeightsFile`] entry.
pub fn save_varstore(vs: &nn::VarStore, dir: &Path) -> Result<WeightsFile, ModelError> {
    save_safetensors(dir, |tmp| vs.save(tmp))
}

/// Writes safetensors weights with `write` to a temporary file, then atomically to
/// `DIR/model.safetensors`; returns the file's entry for the card.
pub fn save_safetensors(
    dir: &Path,
    write: impl FnOnce(&Path) -> Result<(), tch::TchError>,
) -> Result<WeightsFile, ModelError> {
    let tmp = dir.join(format!(".{SAFETENSORS_FILE}.{}.partial.safetensors", std::process::id()));
    write(&tmp).map_err(|e| ModelError::Torch { path: tmp.clone(), message: e.to_string() })?;
    let bytes = std::fs::read(&tmp).map_err(|source| ModelError::Io { path: tmp.clone(), source })?;
    let _ = std::fs::remove_file(&tmp);
    let path = dir.join(SAFETENSORS_FILE);
    drape_core::write_atomic(&path, &bytes).map_err(|source| ModelError::Io { path, source })?;
    Ok(WeightsFile {
        format: WeightsFormat::Safetensors,
        file: SAFETENSORS_FILE.into(),
        bytes: bytes.len() as u64,
        sha256: drape_core::sha256_hex(&bytes),
    })
}

/// Loads safetensors weights into `vs`, checking that the file holds exactly the tensors the
/// architecture has, with the same shapes.
fn load_varstore(vs: &mut nn::VarStore, path: &Path, card: &ModelCard) -> Result<(), ModelError> {
    let err = |message: String| ModelError::Weights { path: path.into(), message };
    let tensors = Tensor::read_safetensors(path).map_err(|e| err(format!("not readable as safetensors: {e}")))?;
    let file: HashMap<String, Tensor> = tensors.into_iter().collect();
    let mut vars = vs.variables();
    let arch = card.architecture;
    let mut missing: Vec<&String> = vars.keys().filter(|k| !file.contains_key(*k)).collect();
    missing.sort();
    if let Some(first) = missing.first() {
        return Err(err(format!(
            "{} tensors of the card's {:?} (width {}, input {}) are missing, first `{first}`: the weights are for another network",
            missing.len(),
            card.network,
            arch.width,
            arch.input_size
        )));
    }
    let mut extra: Vec<&String> = file.keys().filter(|k| !vars.contains_key(*k)).collect();
    extra.sort();
    if let Some(first) = extra.first() {
        return Err(err(format!("holds {} tensors the card's network does not have, first `{first}`", extra.len())));
    }
    for (name, var) in vars.iter_mut() {
        let src = &file[name];
        if src.size() != var.size() {
            return Err(err(format!(
                "`{name}` has shape {:?} but the card's architecture (width {}, input {}, head {}) needs {:?}: card and weights disagree",
                src.size(),
                arch.width,
                arch.input_size,
                arch.head,
                var.size()
            )));
        }
        tch::no_grad(|| var.f_copy_(&src.to_kind(var.kind()).to_device(var.device())))
            .map_err(|e| err(format!("`{name}`: {e}")))?;
    }
    Ok(())
}

fn load_script(path: &Path, device: Device) -> Result<CModule, ModelError> {
    let mut m = CModule::load_on_device(path, device)
        .map_err(|e| ModelError::Torch { path: path.into(), message: format!("not a TorchScript module: {e}") })?;
    m.set_eval();
    Ok(m)
}

fn check_network(card: &ModelCard, dir: &Path, want_garnet: bool) -> Result<(), ModelError> {
    let is_garnet = matches!(card.network, Network::GarNet { .. });
    if is_garnet != want_garnet {
        return Err(ModelError::Invalid {
            path: dir.join(drape_perception::card::CARD_FILE),
            message: format!(
                "this is a {:?} model; load it as {}",
                card.network,
                if is_garnet { "a GarNet" } else { "a KCNet" }
            ),
        });
    }
    Ok(())
}

/// Turns preprocessed images (`size²` values each) into a `[N, 1, S, S]` tensor.
pub fn input_tensor(images: &[&[f32]], size: u32, device: Device) -> Result<Tensor, InferError> {
    let s = size as usize;
    let mut flat = Vec::with_capacity(images.len() * s * s);
    for (i, img) in images.iter().enumerate() {
        if img.len() != s * s {
            return Err(InferError::input(format!(
                "image {i} has {} values, the model takes {size}x{size}",
                img.len()
            )));
        }
        flat.extend_from_slice(img);
    }
    Ok(Tensor::from_slice(&flat).view([images.len() as i64, 1, size as i64, size as i64]).to_device(device))
}

/// A trained GarNet with its card.
#[derive(Debug)]
pub struct GarNetModel {
    card: ModelCard,
    imp: Imp<GarNet>,
    device: Device,
    regions: Option<Arc<GsmRegions>>,
}

impl GarNetModel {
    /// Wraps a freshly trained network (its card's `weights` is filled in by [`save`](Self::save)).
    pub fn from_trained(vs: nn::VarStore, net: GarNet, card: ModelCard) -> GarNetModel {
        let folded = FoldedBackbone::new(&net.backbone);
        let device = vs.device();
        let regions = card.gsm.clone().map(Arc::new);
        GarNetModel { card, imp: Imp::Native { vs, net, folded }, device, regions }
    }

    /// Loads `DIR/card.ron` and the weights it names (safetensors or TorchScript).
    pub fn load(dir: &Path, device: Device) -> Result<GarNetModel, ModelError> {
        let card = ModelCard::load(dir)?;
        check_network(&card, dir, true)?;
        let (path, _) = card.check_weights(dir)?;
        let imp = match card.weights.format {
            WeightsFormat::Safetensors => {
                let mut vs = nn::VarStore::new(device);
                let net = GarNet::new(&vs.root(), &card.architecture);
                load_varstore(&mut vs, &path, &card)?;
                let folded = FoldedBackbone::new(&net.backbone);
                Imp::Native { vs, net, folded }
            }
            WeightsFormat::TorchScript => Imp::Script(load_script(&path, device)?),
        };
        let regions = card.gsm.clone().map(Arc::new);
        let m = GarNetModel { card, imp, device, regions };
        m.smoke_test(&path)?;
        Ok(m)
    }

    fn smoke_test(&self, path: &Path) -> Result<(), ModelError> {
        let s = self.card.architecture.input_size as i64;
        let x = Tensor::zeros([1, 1, s, s], (Kind::Float, self.device));
        let y = self.forward(&x).map_err(|e| ModelError::Torch {
            path: path.into(),
            message: format!("does not run on a 1x1x{s}x{s} input as the card says: {e}"),
        })?;
        if y.size() != [1, 2] {
            return Err(ModelError::Weights {
                path: path.into(),
                message: format!("outputs shape {:?} for one frame; a GarNet outputs [1, 2]", y.size()),
            });
        }
        Ok(())
    }

    /// Saves weights (safetensors) and card into `dir` (created if missing); returns the card.
    pub fn save(&mut self, dir: &Path) -> Result<&ModelCard, ModelError> {
        std::fs::create_dir_all(dir).map_err(|source| ModelError::Io { path: dir.into(), source })?;
        match &self.imp {
            Imp::Native { vs, .. } => self.card.weights = save_varstore(vs, dir)?,
            Imp::Script(m) => {
                let path = dir.join(TORCHSCRIPT_FILE);
                let tmp = dir.join(format!(".{TORCHSCRIPT_FILE}.{}.partial", std::process::id()));
                m.save(&tmp).map_err(|e| ModelError::Torch { path: tmp.clone(), message: e.to_string() })?;
                let bytes = std::fs::read(&tmp).map_err(|source| ModelError::Io { path: tmp.clone(), source })?;
                let _ = std::fs::remove_file(&tmp);
                drape_core::write_atomic(&path, &bytes).map_err(|source| ModelError::Io { path, source })?;
                self.card.weights = WeightsFile {
                    format: WeightsFormat::TorchScript,
                    file: TORCHSCRIPT_FILE.into(),
                    bytes: bytes.len() as u64,
                    sha256: drape_core::sha256_hex(&bytes),
                };
            }
        }
        self.card.save(dir)?;
        Ok(&self.card)
    }

    /// The card.
    pub fn card(&self) -> &ModelCard {
        &self.card
    }

    /// The device it runs on.
    pub fn device(&self) -> Device {
        self.device
    }

    /// Chooses how native weights run: `Kind::Float` (default, exact) or `Kind::BFloat16`
    /// (faster on CPUs with AMX / AVX-512-BF16, about 1% off on a GSM point), and whether
    /// activations use the channels-last layout. TorchScript modules keep their own settings.
    pub fn set_inference(&mut self, kind: Kind, channels_last: bool) {
        if let Imp::Native { net, folded, .. } = &mut self.imp {
            *folded = refold(&net.backbone, kind, channels_last);
        }
    }

    /// Replaces the GSM regions (after fitting them to this model's training points).
    pub fn set_regions(&mut self, regions: GsmRegions) {
        self.card.gsm = Some(regions.clone());
        self.regions = Some(Arc::new(regions));
    }

    /// `[N, 1, S, S]` normalised inputs -> `[N, 2]` GSM points (eval mode, no gradients; batch
    /// norm folded into the convolutions for native weights).
    pub fn forward(&self, x: &Tensor) -> Result<Tensor, InferError> {
        tch::no_grad(|| match &self.imp {
            Imp::Native { net, folded, .. } => Ok(net.head(&folded.forward(x))),
            Imp::Script(m) => Ok(m.forward_ts(&[x])?),
        })
    }

    /// GSM points of preprocessed (normalised) images.
    pub fn embed(&self, images: &[&[f32]]) -> Result<Vec<[f64; 2]>, InferError> {
        let x = input_tensor(images, self.card.architecture.input_size, self.device)?;
        let y = self.forward(&x)?.to_device(Device::Cpu).to_kind(Kind::Double);
        let v: Vec<f64> = Vec::try_from(y.flatten(0, -1))?;
        Ok(v.chunks(2).map(|c| [c[0], c[1]]).collect())
    }

    /// Preprocesses one raw frame with the card's settings and maps it to the GSM.
    pub fn embed_frame(&self, frame: &DepthFrame, mask: Option<&Mask>) -> Result<[f64; 2], InferError> {
        let input = self.card.preprocess.apply(frame, mask)?;
        Ok(self.embed(&[&input])?[0])
    }

    /// A fresh continuous-perception session over this model's GSM regions.
    pub fn perception(&self) -> Result<FramePerception<'_>, InferError> {
        let regions = self.regions.clone().ok_or_else(|| {
            InferError::model(
                "the model card has no fitted GSM regions: train it with drape, or fit regions with set_regions".into(),
            )
        })?;
        Ok(FramePerception { model: self, rule: ContinuousPerception::new(regions) })
    }

    /// Native network and variables, when not TorchScript.
    pub fn native(&self) -> Option<(&GarNet, &nn::VarStore)> {
        match &self.imp {
            Imp::Native { vs, net, .. } => Some((net, vs)),
            Imp::Script(_) => None,
        }
    }
}

/// Continuous perception over raw depth frames: GarNet plus the early-stop rule.
#[derive(Debug)]
pub struct FramePerception<'m> {
    model: &'m GarNetModel,
    rule: ContinuousPerception,
}

impl FramePerception<'_> {
    /// Feeds the next frame (raw depth, optional mask).
    pub fn feed_frame(&mut self, frame: &DepthFrame, mask: Option<&Mask>) -> Result<Decision, InferError> {
        if let d @ Decision::Decided { .. } = self.rule.status() {
            return Ok(d);
        }
        let p = self.model.embed_frame(frame, mask)?;
        Ok(self.rule.feed_point(p)?)
    }

    /// Feeds a GSM point directly.
    pub fn feed_point(&mut self, point: [f64; 2]) -> Result<Decision, InferError> {
        Ok(self.rule.feed_point(point)?)
    }

    /// Ends the sequence: decided, or unknown.
    pub fn finish(&self) -> Decision {
        self.rule.finish()
    }

    /// The underlying rule state.
    pub fn rule(&self) -> &ContinuousPerception {
        &self.rule
    }
}

/// A trained KCNet with its card.
#[derive(Debug)]
pub struct KcNetModel {
    card: ModelCard,
    imp: Imp<KcNet>,
    device: Device,
}

impl KcNetModel {
    /// Wraps a freshly trained network.
    pub fn from_trained(vs: nn::VarStore, net: KcNet, card: ModelCard) -> KcNetModel {
        let folded = FoldedBackbone::new(&net.backbone);
        let device = vs.device();
        KcNetModel { card, imp: Imp::Native { vs, net, folded }, device }
    }

    /// Loads `DIR/card.ron` and the weights it names.
    pub fn load(dir: &Path, device: Device) -> Result<KcNetModel, ModelError> {
        let card = ModelCard::load(dir)?;
        check_network(&card, dir, false)?;
        let (path, _) = card.check_weights(dir)?;
        let imp = match card.weights.format {
            WeightsFormat::Safetensors => {
                let mut vs = nn::VarStore::new(device);
                let net = KcNet::new(&vs.root(), &card.architecture);
                load_varstore(&mut vs, &path, &card)?;
                let folded = FoldedBackbone::new(&net.backbone);
                Imp::Native { vs, net, folded }
            }
            WeightsFormat::TorchScript => Imp::Script(load_script(&path, device)?),
        };
        let m = KcNetModel { card, imp, device };
        let s = m.card.architecture.input_size as i64;
        let y =
            m.forward(&Tensor::zeros([1, 1, s, s], (Kind::Float, device)), &[0]).map_err(|e| ModelError::Torch {
                path: path.clone(),
                message: format!("does not run on a 1x1x{s}x{s} input and a one-hot shape: {e}"),
            })?;
        if y.size() != [1, 50] {
            return Err(ModelError::Weights {
                path,
                message: format!("outputs shape {:?}; a KCNet outputs [1, 50]", y.size()),
            });
        }
        Ok(m)
    }

    /// Saves weights and card into `dir`.
    pub fn save(&mut self, dir: &Path) -> Result<&ModelCard, ModelError> {
        std::fs::create_dir_all(dir).map_err(|source| ModelError::Io { path: dir.into(), source })?;
        match &self.imp {
            Imp::Native { vs, .. } => self.card.weights = save_varstore(vs, dir)?,
            Imp::Script(_) => {
                return Err(ModelError::Invalid {
                    path: dir.into(),
                    message: "a TorchScript KCNet is saved by copying its folder".into(),
                });
            }
        }
        self.card.save(dir)?;
        Ok(&self.card)
    }

    /// The card.
    pub fn card(&self) -> &ModelCard {
        &self.card
    }

    /// Chooses how native weights run (see [`GarNetModel::set_inference`]).
    pub fn set_inference(&mut self, kind: Kind, channels_last: bool) {
        if let Imp::Native { net, folded, .. } = &mut self.imp {
            *folded = refold(&net.backbone, kind, channels_last);
        }
    }

    /// `[N, 1, S, S]` inputs and shape indices -> `[N, 50]` log-probabilities.
    pub fn forward(&self, x: &Tensor, shapes: &[usize]) -> Result<Tensor, InferError> {
        if shapes.len() as i64 != x.size().first().copied().unwrap_or(-1) {
            return Err(InferError::input(format!("{} shapes for {:?} images", shapes.len(), x.size())));
        }
        let oh = one_hot(shapes, self.device);
        tch::no_grad(|| match &self.imp {
            Imp::Native { net, folded, .. } => Ok(net.head(&folded.forward(x), &oh)),
            Imp::Script(m) => Ok(m.forward_ts(&[x, &oh])?),
        })
    }

    /// Classifies one preprocessed image given the (predicted) shape; `restrict` limits the
    /// answer to that shape's 10 configurations.
    pub fn classify(&self, image: &[f32], shape: Shape, restrict: bool) -> Result<KcPrediction, InferError> {
        let x = input_tensor(&[image], self.card.architecture.input_size, self.device)?;
        let y = self.forward(&x, &[shape.index()])?.to_device(Device::Cpu);
        let log_probs: Vec<f32> = Vec::try_from(y.flatten(0, -1))?;
        let (id, probability) = pick_configuration(&log_probs, shape, restrict)
            .ok_or_else(|| InferError::model(format!("{} outputs, expected 50", log_probs.len())))?;
        Ok(KcPrediction { id, probability, log_probs })
    }

    /// Preprocesses a raw frame with the card's settings and classifies it.
    pub fn classify_frame(
        &self,
        frame: &DepthFrame,
        mask: Option<&Mask>,
        shape: Shape,
        restrict: bool,
    ) -> Result<KcPrediction, InferError> {
        let input = self.card.preprocess.apply(frame, mask)?;
        self.classify(&input, shape, restrict)
    }

    /// Native network and variables, when not TorchScript.
    pub fn native(&self) -> Option<(&KcNet, &nn::VarStore)> {
        match &self.imp {
            Imp::Native { vs, net, .. } => Some((net, vs)),
            Imp::Script(_) => None,
        }
    }
}

/// Installs a TorchScript module (traced in PyTorch) as a drape model folder: copies it to
/// `DIR/model.pt` and writes the card (`card.weights` is filled in here), then loads it back to
/// check that it runs as the card says.
pub fn install_torchscript(module: &Path, mut card: ModelCard, dir: &Path) -> Result<ModelCard, ModelError> {
    let bytes = std::fs::read(module).map_err(|source| ModelError::Io { path: module.into(), source })?;
    std::fs::create_dir_all(dir).map_err(|source| ModelError::Io { path: dir.into(), source })?;
    let path = dir.join(TORCHSCRIPT_FILE);
    drape_core::write_atomic(&path, &bytes).map_err(|source| ModelError::Io { path: path.clone(), source })?;
    card.format = CARD_FORMAT;
    card.weights = WeightsFile {
        format: WeightsFormat::TorchScript,
        file: TORCHSCRIPT_FILE.into(),
        bytes: bytes.len() as u64,
        sha256: drape_core::sha256_hex(&bytes),
    };
    card.validate()
        .map_err(|message| ModelError::Invalid { path: dir.join(drape_perception::card::CARD_FILE), message })?;
    card.save(dir)?;
    match card.network {
        Network::GarNet { .. } => GarNetModel::load(dir, Device::Cpu).map(|_| ()),
        Network::KcNet => KcNetModel::load(dir, Device::Cpu).map(|_| ()),
    }?;
    Ok(card)
}

/// A card for a network before training fills in weights, GSM and training info.
pub fn new_card(
    network: Network,
    architecture: Architecture,
    preprocess: drape_perception::preprocess::Preprocess,
) -> ModelCard {
    ModelCard::new(network, architecture, preprocess)
}
