//! What perception tells the runtime: the evidence a binding is made on.
//!
//! Evidence comes from the trained networks (GarNet's GSM early-stop decision, KCNet's 50 class
//! probabilities) or, on the simulator, from the scene's ground truth ([`Source::Oracle`]). The
//! source travels with every piece of evidence so that no output can present an oracle run as a
//! perception result.

use drape_core::{Shape, StrategyId};
use drape_perception::gsm::Decision;
use serde::{Deserialize, Serialize};

/// Where evidence came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// The simulator's ground truth: no perception happened.
    Oracle,
    /// Trained GarNet / KCNet models.
    Models,
    /// The operator said what hangs in the gripper (`--shape`, `--configuration` on the robot):
    /// no perception happened.
    Operator,
}

impl Source {
    /// `oracle` or `models`.
    pub fn name(self) -> &'static str {
        match self {
            Source::Oracle => "oracle",
            Source::Models => "models",
            Source::Operator => "operator",
        }
    }

    /// How outputs label it.
    pub fn label(self) -> &'static str {
        match self {
            Source::Oracle => "oracle (simulator ground truth, not a perception result)",
            Source::Models => "models (GarNet + KCNet)",
            Source::Operator => "declared by the operator (--shape, --configuration), not recognised",
        }
    }
}

/// GarNet's answer while lifting: a shape, or none.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShapeEvidence {
    /// Where it came from.
    pub source: Source,
    /// The decided shape; `None` = unknown (no early stop, or the class is not a shape).
    pub shape: Option<Shape>,
    /// Share of the frames' votes the decided class holds (0..=1).
    pub vote_share: f64,
    /// Frames seen when the decision was made (or in all, when none was).
    pub frames: usize,
}

impl ShapeEvidence {
    /// The ground truth.
    pub fn oracle(shape: Shape) -> ShapeEvidence {
        ShapeEvidence { source: Source::Oracle, shape: Some(shape), vote_share: 1.0, frames: 0 }
    }

    /// What the operator declared.
    pub fn declared(shape: Shape) -> ShapeEvidence {
        ShapeEvidence { source: Source::Operator, ..ShapeEvidence::oracle(shape) }
    }

    /// From the GSM rule's decision; `classes` is the model's class order (shape names).
    pub fn from_decision(decision: &Decision, classes: &[String]) -> ShapeEvidence {
        match *decision {
            Decision::Decided { class, frames, vote_share } => ShapeEvidence {
                source: Source::Models,
                shape: classes.get(class).and_then(|n| n.parse().ok()),
                vote_share,
                frames,
            },
            Decision::Pending { frames } | Decision::Unknown { frames } => {
                ShapeEvidence { source: Source::Models, shape: None, vote_share: 0.0, frames }
            }
        }
    }
}

/// KCNet's answer on the hanging garment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConfigurationEvidence {
    /// Where it came from.
    pub source: Source,
    /// Probabilities of the 50 (shape, configuration) classes, in [`StrategyId::class_index`] order.
    pub probabilities: Vec<f64>,
    /// Whether only the predicted shape's ten classes count (renormalised among themselves).
    pub restricted_to: Option<Shape>,
}

impl ConfigurationEvidence {
    /// The ground truth: probability 1 for `id`.
    pub fn oracle(id: StrategyId) -> ConfigurationEvidence {
        let mut probabilities = vec![0.0; 50];
        probabilities[id.class_index()] = 1.0;
        ConfigurationEvidence { source: Source::Oracle, probabilities, restricted_to: None }
    }

    /// What the operator declared: probability 1 for `id`.
    pub fn declared(id: StrategyId) -> ConfigurationEvidence {
        ConfigurationEvidence { source: Source::Operator, ..ConfigurationEvidence::oracle(id) }
    }

    /// From KCNet's 50 log-probabilities.
    pub fn from_log_probs(log_probs: &[f32], restricted_to: Option<Shape>) -> ConfigurationEvidence {
        let probabilities = log_probs.iter().map(|&v| (v as f64).exp()).collect();
        ConfigurationEvidence { source: Source::Models, probabilities, restricted_to }
    }

    /// The most probable class and its probability (renormalised over the restricting shape's
    /// ten classes when restricted); `None` when the evidence is malformed (not 50 finite,
    /// non-negative numbers) or carries no probability mass.
    pub fn best(&self) -> Option<(StrategyId, f64)> {
        if self.probabilities.len() != 50 || self.probabilities.iter().any(|p| !(p.is_finite() && *p >= 0.0)) {
            return None;
        }
        let range = match self.restricted_to {
            Some(s) => s.index() * 10..s.index() * 10 + 10,
            None => 0..50,
        };
        let mass: f64 = self.probabilities[range.clone()].iter().sum();
        if mass <= 0.0 {
            return None;
        }
        let (i, p) = self.probabilities[range.clone()].iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
        Some((StrategyId::from_class_index(i + range.start)?, p / mass))
    }
}
