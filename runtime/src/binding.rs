//! Binding perception to one plan, under gates; anything uncertain means no motion.

use drape_core::{Shape, StrategyId};
use serde::{Deserialize, Serialize};

use crate::library::Library;
use crate::perception::{ConfigurationEvidence, ShapeEvidence, Source};

/// When a perception result is good enough to act on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Gates {
    /// Smallest GarNet vote share accepted (the thesis's early stop uses 0.8).
    pub min_vote_share: f64,
    /// Smallest KCNet probability of the chosen configuration.
    pub min_configuration_probability: f64,
    /// Restrict KCNet's answer to the predicted shape's ten classes (the thesis's shape prior).
    pub restrict_to_shape: bool,
}

impl Default for Gates {
    fn default() -> Gates {
        Gates { min_vote_share: 0.8, min_configuration_probability: 0.5, restrict_to_shape: true }
    }
}

impl Gates {
    /// Checks the thresholds are probabilities.
    pub fn validate(&self) -> Result<(), String> {
        for (v, name) in [
            (self.min_vote_share, "min_vote_share"),
            (self.min_configuration_probability, "min_configuration_probability"),
        ] {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return Err(format!("{name} = {v} must be between 0 and 1"));
            }
        }
        Ok(())
    }
}

/// The plan chosen and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Binding {
    /// The strategy bound.
    pub strategy: StrategyId,
    /// Where the evidence came from (an oracle binding is labelled as such everywhere).
    pub source: Source,
    /// The shape evidence.
    pub shape: ShapeEvidence,
    /// The configuration's probability (after restriction, if any).
    pub configuration_probability: f64,
    /// Whether KCNet's answer was restricted to the predicted shape.
    pub restricted: bool,
    /// The gates it passed.
    pub gates: Gates,
    /// The plan's duration, seconds.
    pub plan_duration: f64,
}

/// Why nothing was bound (so nothing moves).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, thiserror::Error)]
#[serde(tag = "refusal", rename_all = "snake_case")]
pub enum Refusal {
    /// GarNet did not decide on a shape.
    #[error(
        "unknown shape: GarNet did not decide after {frames} frames; nothing moved (lift the garment again, or check the shape camera)"
    )]
    UnknownShape {
        /// Frames seen.
        frames: usize,
    },
    /// The shape's vote share is under the gate.
    #[error("shape {shape} has only {vote_share:.2} of the votes (gate {gate:.2}); nothing moved")]
    LowVoteShare {
        /// The shape.
        shape: Shape,
        /// Its share.
        vote_share: f64,
        /// The gate.
        gate: f64,
    },
    /// KCNet's evidence is unusable (wrong length, NaN, no mass).
    #[error("the configuration evidence is malformed ({reason}); nothing moved")]
    BadConfiguration {
        /// What is wrong.
        reason: String,
    },
    /// KCNet's answer disagrees with the shape and restriction is off.
    #[error(
        "KCNet says {configuration} but GarNet says {shape}; nothing moved (turn shape restriction on, or check both models)"
    )]
    ShapeMismatch {
        /// GarNet's shape.
        shape: Shape,
        /// KCNet's class.
        configuration: StrategyId,
    },
    /// The configuration's probability is under the gate.
    #[error("configuration {configuration} has probability {probability:.2} (gate {gate:.2}); nothing moved")]
    LowConfidence {
        /// The best class.
        configuration: StrategyId,
        /// Its probability.
        probability: f64,
        /// The gate.
        gate: f64,
    },
    /// No plan for the recognised pair.
    #[error("no compiled plan for {strategy} (write strategies/{}/{}.drape and compile it); nothing moved", strategy.shape, strategy.configuration)]
    MissingStrategy {
        /// The pair.
        strategy: StrategyId,
    },
    /// The library had a plan file for the pair but refused it (stale, tampered, unverified).
    #[error("the plan for {strategy} was refused when the plans were loaded: {reason}; nothing moved")]
    RefusedPlan {
        /// The pair.
        strategy: StrategyId,
        /// Why the library refused it.
        reason: String,
    },
}

/// Binds the evidence to one plan of `library`, or refuses.
pub fn bind(
    library: &Library,
    shape: &ShapeEvidence,
    configuration: &ConfigurationEvidence,
    gates: &Gates,
) -> Result<Binding, Refusal> {
    let Some(s) = shape.shape else {
        return Err(Refusal::UnknownShape { frames: shape.frames });
    };
    if !(shape.vote_share.is_finite() && shape.vote_share >= gates.min_vote_share) {
        return Err(Refusal::LowVoteShare { shape: s, vote_share: shape.vote_share, gate: gates.min_vote_share });
    }
    let mut evidence = configuration.clone();
    evidence.restricted_to = gates.restrict_to_shape.then_some(s);
    let (id, p) = evidence.best().ok_or_else(|| Refusal::BadConfiguration {
        reason: format!(
            "{} probabilities, expected 50 finite non-negative ones with some mass",
            evidence.probabilities.len()
        ),
    })?;
    if id.shape != s {
        return Err(Refusal::ShapeMismatch { shape: s, configuration: id });
    }
    if p < gates.min_configuration_probability {
        return Err(Refusal::LowConfidence {
            configuration: id,
            probability: p,
            gate: gates.min_configuration_probability,
        });
    }
    let plan = library.get(id).ok_or_else(|| match library.refusal(id) {
        Some(reason) => Refusal::RefusedPlan { strategy: id, reason: reason.to_string() },
        None => Refusal::MissingStrategy { strategy: id },
    })?;
    // The weakest evidence names the binding: ground truth or a declaration, not perception,
    // whenever either part was one.
    let source = [Source::Oracle, Source::Operator]
        .into_iter()
        .find(|s| shape.source == *s || configuration.source == *s)
        .unwrap_or(Source::Models);
    Ok(Binding {
        strategy: id,
        source,
        shape: shape.clone(),
        configuration_probability: p,
        restricted: gates.restrict_to_shape,
        gates: *gates,
        plan_duration: plan.header.duration,
    })
}
