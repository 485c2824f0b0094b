//! Model cards: the RON file beside a model's weights that says what the weights are.
//!
//! A model folder holds `card.ron` and one weights file: tch VarStore weights
//! (`model.safetensors`) or a TorchScript module traced in PyTorch (`model.pt`). The card records
//! the network and its architecture, the input size and preprocessing (segmentation and
//! normalisation), the class order, the fitted GSM regions (GarNet), the training data's digest and
//! the weights file's size and SHA-256, so that a wrong, truncated or mismatched file is refused
//! with an error that says what differs. Plain Rust: cards can be read and checked without
//! libtorch.
//!
//! Class orders (fixed by `drape_core`, checked on load):
//! - GarNet for shape: [`Shape::ALL`] (jeans, shirt, sweater, towel, tshirt) — also the authors'
//!   label order 1..=5.
//! - GarNet for weight: [`WeightClass::ALL`] (light, medium, heavy).
//! - KCNet: 50 classes, index [`StrategyId::class_index`] = `shape * 10 + configuration - 1`; its
//!   shape one-hot input uses [`Shape::ALL`] order. (The authors' code used the same label
//!   formula with an alphabetical one-hot order; in drape both orders are the one alphabetical
//!   order, so they cannot disagree.)

use std::path::{Path, PathBuf};

use drape_core::{Shape, StrategyId};
use serde::{Deserialize, Serialize};

use crate::dataset::WeightClass;
use crate::gsm::GsmRegions;
use crate::preprocess::Preprocess;

/// File name of the card inside a model folder.
pub const CARD_FILE: &str = "card.ron";
/// File name of VarStore weights.
pub const SAFETENSORS_FILE: &str = "model.safetensors";
/// File name of a TorchScript module.
pub const TORCHSCRIPT_FILE: &str = "model.pt";
/// The card format this build reads and writes.
pub const CARD_FORMAT: u32 = 1;

/// Which network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Network {
    /// GarNet: a depth frame to a point on the 2-D Garment Similarity Map.
    GarNet {
        /// What its map clusters.
        target: GarNetTarget,
    },
    /// KCNet: a hanging garment's depth image and its one-hot shape to 50 log-probabilities.
    KcNet,
}

/// What a GarNet is trained to tell apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum GarNetTarget {
    /// The five shapes.
    Shape,
    /// The three weight classes.
    Weight,
}

/// The backbone and head sizes.
///
/// The thesis's networks are `width = 64, input_size = 256, head = 256, shape_embedding = 76`:
/// ResNet18 with a 1-channel `conv1` gives `8 * width * (input_size / 32)²` = 32,768 features.
/// Smaller values give tiny networks for tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Architecture {
    /// Channels of ResNet18's first stage (64); stages have width, 2x, 4x, 8x.
    pub width: i64,
    /// Side of the square input; a multiple of 32.
    pub input_size: u32,
    /// Hidden width of the heads (256).
    pub head: i64,
    /// KCNet's shape embedding width (76; 256 + 76 = 332 fused features).
    pub shape_embedding: i64,
}

impl Architecture {
    /// The thesis's sizes.
    pub const THESIS: Architecture = Architecture { width: 64, input_size: 256, head: 256, shape_embedding: 76 };

    /// Number of backbone features: `8 width (input/32)²`.
    pub fn features(&self) -> i64 {
        let cells = (self.input_size / 32) as i64;
        8 * self.width * cells * cells
    }

    /// Checks the sizes.
    pub fn validate(&self) -> Result<(), String> {
        if self.width < 1 || self.width > 1024 {
            return Err(format!("width {} must be in 1..=1024 (64 in the thesis)", self.width));
        }
        if self.input_size < 32 || !self.input_size.is_multiple_of(32) || self.input_size > 2048 {
            return Err(format!(
                "input size {} must be a multiple of 32 from 32 to 2048 (256 in the thesis)",
                self.input_size
            ));
        }
        if self.head < 1 || self.shape_embedding < 1 {
            return Err("head and shape embedding widths must be positive".into());
        }
        Ok(())
    }
}

/// How the weights are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum WeightsFormat {
    /// tch VarStore tensors in safetensors format.
    Safetensors,
    /// A TorchScript module (e.g. traced in PyTorch): `forward(image)` for GarNet,
    /// `forward(image, one_hot_shape)` for KCNet.
    TorchScript,
}

/// The weights file and its fingerprint.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct WeightsFile {
    /// Format.
    pub format: WeightsFormat,
    /// File name inside the model folder.
    pub file: String,
    /// Size in bytes.
    pub bytes: u64,
    /// Lowercase hex SHA-256 of the file.
    pub sha256: String,
}

/// How a model was trained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingInfo {
    /// The dataset folder, as given.
    pub dataset: String,
    /// SHA-256 over the manifest rows used and the bytes of their images.
    pub data_digest: String,
    /// Records trained on.
    pub records: usize,
    /// Garment instances trained on.
    pub instances: Vec<u8>,
    /// Epochs.
    pub epochs: usize,
    /// Batch size.
    pub batch_size: usize,
    /// Adam's initial learning rate.
    pub learning_rate: f64,
    /// StepLR: the rate is multiplied by `lr_gamma` every `lr_step` epochs.
    pub lr_step: usize,
    /// StepLR factor.
    pub lr_gamma: f64,
    /// Triplet margin (GarNet).
    pub margin: Option<f64>,
    /// Random seed.
    pub seed: u64,
    /// Mean loss of each epoch.
    pub epoch_losses: Vec<f64>,
    /// Pretrained backbone file and its SHA-256, when one was loaded.
    pub pretrained: Option<(String, String)>,
    /// Whether batch-norm statistics were re-estimated after training.
    #[serde(default)]
    pub recalibrated_batch_norm: bool,
}

/// Everything about a model except its weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelCard {
    /// Card format ([`CARD_FORMAT`]).
    pub format: u32,
    /// The drape version that wrote it.
    pub drape_version: String,
    /// Which network.
    pub network: Network,
    /// Its sizes.
    pub architecture: Architecture,
    /// The weights file.
    pub weights: WeightsFile,
    /// Preprocessing, including input size and normalisation.
    pub preprocess: Preprocess,
    /// Output class labels, in class order.
    pub classes: Vec<String>,
    /// Order of the one-hot shape input (KCNet), empty for GarNet.
    pub shape_order: Vec<Shape>,
    /// Fitted GSM regions (GarNet).
    pub gsm: Option<GsmRegions>,
    /// How it was trained (absent for imported TorchScript modules).
    pub training: Option<TrainingInfo>,
}

/// Why a model folder could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The card is not valid RON for a model card.
    #[error("{path}: not a drape model card: {message}")]
    Card {
        /// The card.
        path: PathBuf,
        /// The parse error, with its position.
        message: String,
    },
    /// The card is inconsistent or does not fit this build.
    #[error("{path}: {message}")]
    Invalid {
        /// The card.
        path: PathBuf,
        /// What is wrong and what to change.
        message: String,
    },
    /// The weights file is not the one the card describes.
    #[error("{path}: {message}")]
    Weights {
        /// The weights file.
        path: PathBuf,
        /// What differs.
        message: String,
    },
    /// libtorch refused the weights or the module.
    #[error("{path}: {message}")]
    Torch {
        /// The file.
        path: PathBuf,
        /// libtorch's message, with context.
        message: String,
    },
}

impl ModelError {
    /// The file the error is about.
    pub fn path(&self) -> &Path {
        match self {
            ModelError::Io { path, .. }
            | ModelError::Card { path, .. }
            | ModelError::Invalid { path, .. }
            | ModelError::Weights { path, .. }
            | ModelError::Torch { path, .. } => path,
        }
    }
}

/// The class labels a network must have, in order.
pub fn expected_classes(network: Network) -> Vec<String> {
    match network {
        Network::GarNet { target: GarNetTarget::Shape } => Shape::ALL.iter().map(|s| s.name().to_string()).collect(),
        Network::GarNet { target: GarNetTarget::Weight } => {
            WeightClass::ALL.iter().map(|w| w.name().to_string()).collect()
        }
        Network::KcNet => StrategyId::all().map(|id| id.to_string()).collect(),
    }
}

impl ModelCard {
    /// A card for a network about to be trained: this build's class orders, no weights yet (the
    /// model's `save` fills them in), no GSM regions, no training record.
    pub fn new(network: Network, architecture: Architecture, preprocess: Preprocess) -> ModelCard {
        ModelCard {
            format: CARD_FORMAT,
            drape_version: env!("CARGO_PKG_VERSION").into(),
            network,
            architecture,
            weights: WeightsFile {
                format: WeightsFormat::Safetensors,
                file: SAFETENSORS_FILE.into(),
                bytes: 0,
                sha256: String::new(),
            },
            preprocess,
            classes: expected_classes(network),
            shape_order: if network == Network::KcNet { Shape::ALL.to_vec() } else { Vec::new() },
            gsm: None,
            training: None,
        }
    }

    /// Reads `DIR/card.ron` and checks it against this build's class orders.
    pub fn load(dir: &Path) -> Result<ModelCard, ModelError> {
        let path = dir.join(CARD_FILE);
        let text = std::fs::read_to_string(&path).map_err(|source| ModelError::Io { path: path.clone(), source })?;
        let card: ModelCard =
            ron::from_str(&text).map_err(|e| ModelError::Card { path: path.clone(), message: e.to_string() })?;
        card.validate().map_err(|message| ModelError::Invalid { path, message })?;
        Ok(card)
    }

    /// Writes `DIR/card.ron` atomically.
    pub fn save(&self, dir: &Path) -> Result<(), ModelError> {
        let path = dir.join(CARD_FILE);
        let text = ron::ser::to_string_pretty(self, ron::ser::PrettyConfig::default().depth_limit(4))
            .map_err(|e| ModelError::Card { path: path.clone(), message: e.to_string() })?;
        drape_core::write_atomic(&path, text.as_bytes()).map_err(|source| ModelError::Io { path, source })
    }

    /// Checks the card's own consistency.
    pub fn validate(&self) -> Result<(), String> {
        if self.format != CARD_FORMAT {
            return Err(format!(
                "card format {} is not the format {CARD_FORMAT} this drape reads; re-export the model with this drape",
                self.format
            ));
        }
        self.architecture.validate()?;
        if self.preprocess.input_size != self.architecture.input_size {
            return Err(format!(
                "preprocess input size {} differs from the architecture's {}",
                self.preprocess.input_size, self.architecture.input_size
            ));
        }
        self.preprocess.validate().map_err(|e| e.to_string())?;
        let want = expected_classes(self.network);
        if self.classes != want {
            return Err(format!(
                "class order [{}] is not the order this drape uses for {:?}: [{}]",
                self.classes.join(", "),
                self.network,
                want.join(", ")
            ));
        }
        match self.network {
            Network::KcNet => {
                if self.shape_order != Shape::ALL {
                    return Err(format!("one-hot shape order {:?} is not drape's {:?}", self.shape_order, Shape::ALL));
                }
            }
            Network::GarNet { .. } => {
                if let Some(g) = &self.gsm {
                    let labels: Vec<String> = g.classes.iter().map(|c| c.label.clone()).collect();
                    if labels != self.classes {
                        return Err(format!("GSM regions [{}] do not match the classes", labels.join(", ")));
                    }
                    g.rule.validate().map_err(|e| e.to_string())?;
                }
            }
        }
        if self.weights.file.contains('/') || self.weights.file.contains('\\') || self.weights.file.is_empty() {
            return Err(format!(
                "weights file `{}` must be a plain file name inside the model folder",
                self.weights.file
            ));
        }
        Ok(())
    }

    /// Checks that `DIR/<weights file>` has the size and SHA-256 the card records; returns its
    /// path and bytes.
    pub fn check_weights(&self, dir: &Path) -> Result<(PathBuf, Vec<u8>), ModelError> {
        self.weights.check(dir)
    }
}

impl WeightsFile {
    /// Checks that `DIR/<file>` has the recorded size and SHA-256; returns its path and bytes.
    pub fn check(&self, dir: &Path) -> Result<(PathBuf, Vec<u8>), ModelError> {
        let path = dir.join(&self.file);
        let bytes = std::fs::read(&path).map_err(|source| ModelError::Io { path: path.clone(), source })?;
        if bytes.len() as u64 != self.bytes {
            return Err(ModelError::Weights {
                message: format!(
                    "{} bytes, but the card says {}: the file is {}; copy the model folder again",
                    bytes.len(),
                    self.bytes,
                    if (bytes.len() as u64) < self.bytes { "truncated" } else { "not the one the card describes" }
                ),
                path,
            });
        }
        let digest = drape_core::sha256_hex(&bytes);
        if digest != self.sha256 {
            return Err(ModelError::Weights {
                message: format!(
                    "SHA-256 {digest} differs from the card's {}: the weights and card.ron come from different models",
                    self.sha256
                ),
                path,
            });
        }
        Ok((path, bytes))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gsm::DecisionRule;

    pub(crate) fn card(network: Network) -> ModelCard {
        ModelCard {
            format: CARD_FORMAT,
            drape_version: env!("CARGO_PKG_VERSION").into(),
            network,
            architecture: Architecture { width: 4, input_size: 64, head: 16, shape_embedding: 8 },
            weights: WeightsFile {
                format: WeightsFormat::Safetensors,
                file: SAFETENSORS_FILE.into(),
                bytes: 3,
                sha256: drape_core::sha256_hex(b"abc"),
            },
            preprocess: Preprocess::new(64),
            classes: expected_classes(network),
            shape_order: if network == Network::KcNet { Shape::ALL.to_vec() } else { vec![] },
            gsm: None,
            training: None,
        }
    }

    #[test]
    fn round_trip_and_weights_check() {
        let dir = tempfile::tempdir().unwrap();
        let mut c = card(Network::GarNet { target: GarNetTarget::Shape });
        let pts: Vec<Vec<[f64; 2]>> = (0..5)
            .map(|k| (0..20).map(|i| [k as f64 * 3.0 + (i as f64 * 0.7).sin(), (i as f64 * 1.3).cos()]).collect())
            .collect();
        c.gsm = Some(GsmRegions::fit(DecisionRule::default(), c.classes.clone(), &pts).unwrap());
        c.save(dir.path()).unwrap();
        let back = ModelCard::load(dir.path()).unwrap();
        assert_eq!(back.classes, c.classes);
        assert_eq!(back.gsm.as_ref().unwrap().vote([6.0, 0.0]), c.gsm.as_ref().unwrap().vote([6.0, 0.0]));
        std::fs::write(dir.path().join(SAFETENSORS_FILE), b"abc").unwrap();
        back.check_weights(dir.path()).unwrap();
        std::fs::write(dir.path().join(SAFETENSORS_FILE), b"ab").unwrap();
        let e = back.check_weights(dir.path()).unwrap_err().to_string();
        assert!(e.contains("truncated"), "{e}");
        std::fs::write(dir.path().join(SAFETENSORS_FILE), b"abd").unwrap();
        let e = back.check_weights(dir.path()).unwrap_err().to_string();
        assert!(e.contains("different models"), "{e}");
    }

    #[test]
    fn mismatches_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let mut c = card(Network::KcNet);
        c.classes.swap(0, 1);
        c.save(dir.path()).unwrap();
        let e = ModelCard::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("class order"), "{e}");
        let mut c = card(Network::KcNet);
        c.shape_order.reverse();
        assert!(c.validate().unwrap_err().contains("one-hot"));
        let mut c = card(Network::KcNet);
        c.architecture.input_size = 100;
        assert!(c.validate().unwrap_err().contains("multiple of 32"));
        let mut c = card(Network::KcNet);
        c.format = 99;
        assert!(c.validate().unwrap_err().contains("format 99"));
        let mut c = card(Network::KcNet);
        c.weights.file = "../x".into();
        assert!(c.validate().is_err());
        std::fs::write(dir.path().join(CARD_FILE), "ModelCard(format: 1, network: Nope)").unwrap();
        let e = ModelCard::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("not a drape model card"), "{e}");
        assert_eq!(Architecture::THESIS.features(), 32_768);
    }
}
