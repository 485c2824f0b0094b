//! Trained GarNet and KCNet as the [`Perceiver`] of a simulated run: GarNet sees the shape camera
//! at 10 Hz while the garment is lifted and hangs, and the GSM early-stop rule decides; KCNet
//! classifies the configuration camera's image of the settled garment. Both run on tract (pure
//! Rust, [`drape_perception::onnx`]), so every build perceives, with or without libtorch.
//!
//! `--models DIR` holds `DIR/garnet/` and `DIR/kcnet/`, each a model folder as
//! `drape perception train --out` writes (a card and its weights).

use std::path::Path;
use std::sync::Arc;

use drape_perception::gsm::{ContinuousPerception, Decision};
use drape_perception::onnx::{OnnxGarNet, OnnxKcNet};
use drape_perception::preprocess::{DepthEncoding, DepthFrame, Mask};
use drape_robot::{CameraRole, Workcell};
use drape_sim::camera::{DepthImage, Noise, RenderScene, render};

use crate::binding::Gates;
use crate::perception::{ConfigurationEvidence, ShapeEvidence, Source};
use crate::run::Perceiver;
use crate::sim::SimScene;

/// GarNet + KCNet on the CPU.
pub struct ModelPerceiver {
    garnet: OnnxGarNet,
    kcnet: OnnxKcNet,
    rule: ContinuousPerception,
    labels: Vec<String>,
    rng: rand_chacha::ChaCha8Rng,
    error: Option<String>,
}

fn frame_of(image: &DepthImage) -> (DepthFrame, Mask) {
    let frame = DepthFrame {
        width: image.width,
        height: image.height,
        encoding: DepthEncoding::Millimetres16,
        data: image.depth_mm.iter().map(|&d| d as f32).collect(),
    };
    let mask = Mask { width: image.width, height: image.height, data: image.mask.iter().map(|&m| m > 0).collect() };
    (frame, mask)
}

impl ModelPerceiver {
    /// Loads `dir/garnet` and `dir/kcnet`; `seed` drives the camera noise.
    pub fn load(dir: &Path, seed: u64) -> Result<ModelPerceiver, String> {
        let garnet = OnnxGarNet::load(&dir.join("garnet"))
            .map_err(|e| format!("cannot load GarNet from {}: {e}", dir.join("garnet").display()))?;
        let kcnet = OnnxKcNet::load(&dir.join("kcnet"))
            .map_err(|e| format!("cannot load KCNet from {}: {e}", dir.join("kcnet").display()))?;
        let regions = garnet.card().gsm.clone().ok_or_else(|| {
            format!("the GarNet card in {} has no GSM regions; train it with `drape perception train`", dir.display())
        })?;
        let labels = regions.labels().into_iter().map(String::from).collect();
        Ok(ModelPerceiver {
            garnet,
            kcnet,
            rule: ContinuousPerception::new(Arc::new(regions)),
            labels,
            rng: drape_sim::seeded_rng(seed ^ 0x6A7E),
            error: None,
        })
    }

    fn image(&mut self, world: &drape_sim::World, workcell: &Workcell, role: CameraRole) -> Result<DepthImage, String> {
        let camera = workcell.camera(role).ok_or_else(|| format!("the workcell has no {role:?} camera"))?;
        Ok(render(&RenderScene::of_world(world), camera, &Noise::XTION, &mut self.rng))
    }
}

impl Perceiver for ModelPerceiver {
    fn source(&self) -> Source {
        Source::Models
    }

    fn watches_lift(&self) -> bool {
        true
    }

    fn lift_frame(&mut self, world: &drape_sim::World, workcell: &Workcell) -> bool {
        let image = match self.image(world, workcell, CameraRole::Shape) {
            Ok(i) => i,
            Err(e) => {
                self.error = Some(e);
                return true;
            }
        };
        let (frame, mask) = frame_of(&image);
        match self
            .garnet
            .embed_frame(&frame, Some(&mask))
            .map_err(|e| e.to_string())
            .and_then(|p| self.rule.feed_point(p).map_err(|e| e.to_string()))
        {
            Ok(d) => matches!(d, Decision::Decided { .. }),
            Err(e) => {
                self.error = Some(format!("GarNet failed on a lift frame: {e}"));
                true
            }
        }
    }

    fn shape(&mut self, _: &SimScene) -> Result<ShapeEvidence, String> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        Ok(ShapeEvidence::from_decision(&self.rule.finish(), &self.labels))
    }

    fn configuration(
        &mut self,
        _: &SimScene,
        world: &drape_sim::World,
        workcell: &Workcell,
        shape: &ShapeEvidence,
        gates: &Gates,
    ) -> Result<ConfigurationEvidence, String> {
        // Without a shape there is nothing to condition KCNet on; the binding refuses anyway.
        let Some(s) = shape.shape else {
            return Ok(ConfigurationEvidence {
                source: Source::Models,
                probabilities: vec![0.0; 50],
                restricted_to: None,
            });
        };
        let image = self.image(world, workcell, CameraRole::Configuration)?;
        let (frame, mask) = frame_of(&image);
        let p = self
            .kcnet
            .classify_frame(&frame, Some(&mask), s, gates.restrict_to_shape)
            .map_err(|e| format!("KCNet failed: {e}"))?;
        Ok(ConfigurationEvidence::from_log_probs(&p.log_probs, gates.restrict_to_shape.then_some(s)))
    }
}
