//! Training from a dataset folder and leave-one-garment-instance-out cross-validation
//! (feature `torch`): what `drape perception train` and `drape perception eval` run.
//!
//! The thesis's protocol: four garment instances per shape, four folds; each fold trains on three
//! instances and tests on the unseen fourth. GarNet is scored per video with the early-stop rule
//! (accuracy per class, confusion, mean frames to a decision); KCNet per image, with the true shape
//! as the one-hot prior, both over all 50 classes and restricted to that shape's 10.

use std::path::{Path, PathBuf};

use drape_core::{Shape, StrategyId};
use serde::{Deserialize, Serialize};
use tch::{Device, nn};

use crate::model::{GarNetModel, InferError, KcNetModel, new_card, pick_configuration};
use crate::nets::{GarNet, KcNet, load_pretrained_backbone};
use crate::train::{self, ImageSet, Progress, TrainConfig, TrainError};
use drape_perception::card::{Architecture, GarNetTarget, ModelCard, ModelError, Network, TrainingInfo};
use drape_perception::dataset::{Manifest, WeightClass};
use drape_perception::gsm::{Decision, DecisionRule, GsmError, GsmRegions};
use drape_perception::preprocess::{Normalisation, Preprocess, PreprocessError, load_unit_images};

/// Everything training needs besides the data.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainOptions {
    /// Network sizes.
    pub architecture: Architecture,
    /// Preprocessing; its normalisation is replaced by one fitted to the training images unless
    /// `fixed_normalisation` is set.
    pub preprocess: Preprocess,
    /// Use `preprocess.normalisation` as given (e.g. [`Normalisation::THESIS`]).
    pub fixed_normalisation: bool,
    /// Optimiser schedule.
    pub train: TrainConfig,
    /// GSM decision rule (GarNet).
    pub rule: DecisionRule,
    /// ImageNet-style ResNet18 weights for the backbone.
    pub pretrained: Option<PathBuf>,
    /// Where to run.
    pub device: Device,
}

impl TrainOptions {
    /// The thesis's settings on the CPU.
    pub fn thesis() -> TrainOptions {
        TrainOptions {
            architecture: Architecture::THESIS,
            preprocess: Preprocess::new(256),
            fixed_normalisation: false,
            train: TrainConfig::default(),
            rule: DecisionRule::default(),
            pretrained: None,
            device: Device::Cpu,
        }
    }
}

/// What is going on, for progress bars.
#[derive(Debug, Clone, Copy)]
pub enum Event<'a> {
    /// Images loaded and preprocessed so far.
    Load {
        /// Done.
        done: usize,
        /// Total.
        total: usize,
    },
    /// A training step.
    Train(&'a Progress),
    /// A cross-validation fold starts.
    Fold {
        /// The instance held out.
        held_out: u8,
        /// 1-based fold number.
        index: usize,
        /// Folds in all.
        folds: usize,
    },
}

/// Why training or evaluation failed.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The dataset does not fit the task.
    #[error("{dir}: {message}")]
    Data {
        /// The dataset folder.
        dir: PathBuf,
        /// What is missing and what to change.
        message: String,
    },
    /// An image could not be read or preprocessed.
    #[error(transparent)]
    Preprocess(#[from] PreprocessError),
    /// Training failed.
    #[error(transparent)]
    Train(#[from] TrainError),
    /// GSM regions could not be fitted.
    #[error("fitting GSM regions: {0}")]
    Gsm(#[from] GsmError),
    /// A model's card lacks what the evaluation needs.
    #[error("{model}: {message}")]
    Card {
        /// The model folder.
        model: PathBuf,
        /// What is missing and what to do.
        message: String,
    },
    /// Pretrained weights could not be used.
    #[error("--pretrained: {0}")]
    Pretrained(String),
    /// A model file problem.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// Inference failed.
    #[error(transparent)]
    Infer(#[from] InferError),
    /// The dataset's digest could not be computed.
    #[error(transparent)]
    Dataset(#[from] drape_perception::dataset::DatasetError),
}

impl EvalError {
    /// The file or folder the error is about, where it names one.
    pub fn path(&self) -> Option<&Path> {
        match self {
            EvalError::Data { dir, .. } => Some(dir),
            EvalError::Card { model, .. } => Some(model),
            EvalError::Model(e) => Some(e.path()),
            EvalError::Preprocess(e) => e.path(),
            _ => None,
        }
    }
}

fn data_err(dir: &Path, message: String) -> EvalError {
    EvalError::Data { dir: dir.into(), message }
}

/// The records GarNet uses (video frames with a label for `target`) and their labels.
pub fn garnet_records(manifest: &Manifest, target: GarNetTarget) -> Vec<(usize, usize)> {
    manifest
        .records
        .iter()
        .enumerate()
        .filter(|(_, r)| r.video.is_some())
        .filter_map(|(i, r)| match target {
            GarNetTarget::Shape => Some((i, r.shape.index())),
            GarNetTarget::Weight => r.weight.map(|w| (i, w.index())),
        })
        .collect()
}

/// The records KCNet uses (those with a configuration) and their 50-way labels.
pub fn kcnet_records(manifest: &Manifest) -> Vec<(usize, usize)> {
    manifest.records.iter().enumerate().filter_map(|(i, r)| r.strategy_id().map(|id| (i, id.class_index()))).collect()
}

struct Loaded {
    set: ImageSet,
    normalisation: Normalisation,
}

fn load_set(
    dir: &Path,
    manifest: &Manifest,
    recs: &[(usize, usize)],
    opts: &TrainOptions,
    normalisation: Option<Normalisation>,
    events: &mut dyn FnMut(Event),
) -> Result<Loaded, EvalError> {
    let idx: Vec<usize> = recs.iter().map(|r| r.0).collect();
    let mut p = opts.preprocess;
    p.input_size = opts.architecture.input_size;
    let mut unit = load_unit_images(dir, manifest, &idx, &p, &mut |done, total| events(Event::Load { done, total }))?;
    let n = match normalisation {
        Some(n) => n,
        None if opts.fixed_normalisation => opts.preprocess.normalisation,
        None => Normalisation::fit(unit.iter().map(|v| v.as_slice())),
    };
    for img in unit.iter_mut() {
        img.iter_mut().for_each(|v| *v = (*v - n.mean) / n.std);
    }
    let labels = recs.iter().map(|r| r.1).collect();
    let shapes = idx.iter().map(|&i| manifest.records[i].shape.index()).collect();
    Ok(Loaded { set: ImageSet::new(&unit, p.input_size, labels, shapes)?, normalisation: n })
}

fn training_info(
    dir: &Path,
    manifest: &Manifest,
    recs: &[(usize, usize)],
    opts: &TrainOptions,
    losses: Vec<f64>,
    garnet: bool,
) -> Result<TrainingInfo, EvalError> {
    let idx: Vec<usize> = recs.iter().map(|r| r.0).collect();
    let mut instances: Vec<u8> = idx.iter().map(|&i| manifest.records[i].instance).collect();
    instances.sort_unstable();
    instances.dedup();
    let pretrained = match &opts.pretrained {
        Some(p) => {
            let bytes = std::fs::read(p).map_err(|e| EvalError::Pretrained(format!("{}: {e}", p.display())))?;
            Some((p.display().to_string(), drape_core::sha256_hex(&bytes)))
        }
        None => None,
    };
    Ok(TrainingInfo {
        dataset: dir.display().to_string(),
        data_digest: manifest.digest(dir, &idx)?,
        records: idx.len(),
        instances,
        epochs: opts.train.epochs,
        batch_size: opts.train.batch_size,
        learning_rate: opts.train.learning_rate,
        lr_step: opts.train.lr_step,
        lr_gamma: opts.train.lr_gamma,
        margin: garnet.then_some(opts.train.margin),
        seed: opts.train.seed,
        epoch_losses: losses,
        pretrained,
        recalibrated_batch_norm: opts.train.recalibrate_batch_norm,
    })
}

fn labels_for(target: GarNetTarget) -> Vec<String> {
    match target {
        GarNetTarget::Shape => Shape::ALL.iter().map(|s| s.name().to_string()).collect(),
        GarNetTarget::Weight => WeightClass::ALL.iter().map(|w| w.name().to_string()).collect(),
    }
}

fn check_classes(dir: &Path, recs: &[(usize, usize)], n: usize, what: &str) -> Result<(), EvalError> {
    if recs.is_empty() {
        return Err(data_err(dir, format!("no records usable for {what}")));
    }
    let mut count = vec![0usize; n];
    for r in recs {
        count[r.1] += 1;
    }
    let present = count.iter().filter(|&&c| c > 0).count();
    if present < 2 {
        return Err(data_err(
            dir,
            format!("{what} needs at least two classes in the training records; found {present}"),
        ));
    }
    Ok(())
}

/// Trains a GarNet on the given records of a dataset and fits its GSM regions on the training
/// points. `recs` defaults to all usable records when `None`.
pub fn train_garnet_model(
    dir: &Path,
    manifest: &Manifest,
    target: GarNetTarget,
    recs: Option<&[(usize, usize)]>,
    opts: &TrainOptions,
    events: &mut dyn FnMut(Event),
) -> Result<GarNetModel, EvalError> {
    opts.architecture.validate().map_err(|m| data_err(dir, m))?;
    let all = garnet_records(manifest, target);
    let recs = recs.unwrap_or(&all);
    if recs.is_empty() {
        return Err(data_err(
            dir,
            format!(
                "no video frames for a {target:?} GarNet: rows need `video` and `frame`{}",
                if target == GarNetTarget::Weight { " and `weight`" } else { "" }
            ),
        ));
    }
    let labels = labels_for(target);
    check_classes(dir, recs, labels.len(), "GarNet")?;
    let loaded = load_set(dir, manifest, recs, opts, None, events)?;
    train::seed(opts.train.seed);
    let vs = nn::VarStore::new(opts.device);
    let net = GarNet::new(&vs.root(), &opts.architecture);
    if let Some(p) = &opts.pretrained {
        load_pretrained_backbone(&vs, p).map_err(EvalError::Pretrained)?;
    }
    let report = train::train_garnet(&net, &vs, &loaded.set, &opts.train, &mut |p| events(Event::Train(p)))?;
    let pts = train::embed(&net, &loaded.set, opts.device, 64);
    let mut sets = vec![Vec::new(); labels.len()];
    for (p, &(_, l)) in pts.iter().zip(recs) {
        sets[l].push(*p);
    }
    let regions = GsmRegions::fit(opts.rule, labels, &sets)?;
    let mut preprocess = opts.preprocess;
    preprocess.input_size = opts.architecture.input_size;
    preprocess.normalisation = loaded.normalisation;
    let mut card = new_card(Network::GarNet { target }, opts.architecture, preprocess);
    card.gsm = Some(regions);
    card.training = Some(training_info(dir, manifest, recs, opts, report.epoch_losses, true)?);
    Ok(GarNetModel::from_trained(vs, net, card))
}

/// Trains a KCNet on the given records (default: all with a configuration).
pub fn train_kcnet_model(
    dir: &Path,
    manifest: &Manifest,
    recs: Option<&[(usize, usize)]>,
    opts: &TrainOptions,
    events: &mut dyn FnMut(Event),
) -> Result<KcNetModel, EvalError> {
    opts.architecture.validate().map_err(|m| data_err(dir, m))?;
    let all = kcnet_records(manifest);
    let recs = recs.unwrap_or(&all);
    if recs.is_empty() {
        return Err(data_err(
            dir,
            "no records with a `configuration`: KCNet trains on known-configuration images".into(),
        ));
    }
    check_classes(dir, recs, 50, "KCNet")?;
    let loaded = load_set(dir, manifest, recs, opts, None, events)?;
    train::seed(opts.train.seed);
    let vs = nn::VarStore::new(opts.device);
    let net = KcNet::new(&vs.root(), &opts.architecture);
    if let Some(p) = &opts.pretrained {
        load_pretrained_backbone(&vs, p).map_err(EvalError::Pretrained)?;
    }
    let report = train::train_kcnet(&net, &vs, &loaded.set, &opts.train, &mut |p| events(Event::Train(p)))?;
    let mut preprocess = opts.preprocess;
    preprocess.input_size = opts.architecture.input_size;
    preprocess.normalisation = loaded.normalisation;
    let mut card = new_card(Network::KcNet, opts.architecture, preprocess);
    card.training = Some(training_info(dir, manifest, recs, opts, report.epoch_losses, false)?);
    Ok(KcNetModel::from_trained(vs, net, card))
}

/// GSM points of test frames, each with its true class index.
pub type TestPoints = Vec<(usize, [f64; 2])>;

/// One test video's outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VideoOutcome {
    /// Garment shape.
    pub shape: Shape,
    /// Garment instance.
    pub instance: u8,
    /// Video number.
    pub video: u32,
    /// True class index.
    pub truth: usize,
    /// The rule's answer.
    pub decision: Decision,
}

/// One GarNet fold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GarNetFold {
    /// The instance held out (`None` when evaluating a given model).
    pub held_out: Option<u8>,
    /// The regions fitted on the training instances.
    pub regions: GsmRegions,
    /// GSM points of the test frames with their true class.
    pub test_points: TestPoints,
    /// Outcome per test video.
    pub videos: Vec<VideoOutcome>,
    /// Training losses per epoch.
    pub epoch_losses: Vec<f64>,
}

/// Per-class figures over videos or images.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassScores {
    /// Class labels.
    pub classes: Vec<String>,
    /// Accuracy (%) per class, `None` for a class without test items.
    pub per_class: Vec<Option<f64>>,
    /// Overall accuracy (%).
    pub accuracy: f64,
    /// `confusion[truth][predicted]`; for GarNet a last column counts unknown.
    pub confusion: Vec<Vec<usize>>,
    /// Items scored.
    pub items: usize,
}

fn scores(
    classes: Vec<String>,
    pairs: impl Iterator<Item = (usize, Option<usize>)>,
    unknown_column: bool,
) -> ClassScores {
    let n = classes.len();
    let cols = n + unknown_column as usize;
    let mut confusion = vec![vec![0usize; cols]; n];
    let (mut ok, mut items) = (0, 0);
    for (t, p) in pairs {
        items += 1;
        ok += (p == Some(t)) as usize;
        let col = p.unwrap_or(n);
        if t < n && col < cols {
            confusion[t][col] += 1;
        }
    }
    let per_class = confusion
        .iter()
        .enumerate()
        .map(|(t, row)| {
            let total: usize = row.iter().sum();
            (total > 0).then(|| 100.0 * row[t] as f64 / total as f64)
        })
        .collect();
    ClassScores {
        classes,
        per_class,
        accuracy: if items == 0 { 0.0 } else { 100.0 * ok as f64 / items as f64 },
        confusion,
        items,
    }
}

/// GarNet cross-validation results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GarNetReport {
    /// What was clustered.
    pub target: GarNetTarget,
    /// One entry per fold.
    pub folds: Vec<GarNetFold>,
}

/// Summary of a GarNet evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GarNetSummary {
    /// Scores per video (confusion has an `unknown` column).
    pub scores: ClassScores,
    /// Mean frames to a decision over decided videos.
    pub mean_frames_to_decision: Option<f64>,
    /// Videos left unknown.
    pub unknown: usize,
    /// Accuracy (%) per fold, in fold order.
    pub per_fold: Vec<f64>,
}

impl GarNetReport {
    /// Pooled over folds.
    pub fn summary(&self) -> GarNetSummary {
        let labels = labels_for(self.target);
        let all: Vec<&VideoOutcome> = self.folds.iter().flat_map(|f| &f.videos).collect();
        let s = scores(labels.clone(), all.iter().map(|v| (v.truth, v.decision.class())), true);
        let frames: Vec<usize> = all
            .iter()
            .filter_map(|v| match v.decision {
                Decision::Decided { frames, .. } => Some(frames),
                _ => None,
            })
            .collect();
        let per_fold = self
            .folds
            .iter()
            .map(|f| scores(labels.clone(), f.videos.iter().map(|v| (v.truth, v.decision.class())), true).accuracy)
            .collect();
        GarNetSummary {
            mean_frames_to_decision: (!frames.is_empty())
                .then(|| frames.iter().sum::<usize>() as f64 / frames.len() as f64),
            unknown: all.len() - frames.len(),
            scores: s,
            per_fold,
        }
    }
}

/// Runs a GarNet over the videos among `recs` (frame by frame, early-stop rule with the model's
/// regions) and returns the test points and outcomes.
pub fn evaluate_garnet(
    model: &GarNetModel,
    dir: &Path,
    manifest: &Manifest,
    recs: &[(usize, usize)],
    events: &mut dyn FnMut(Event),
) -> Result<(TestPoints, Vec<VideoOutcome>), EvalError> {
    let label: std::collections::HashMap<usize, usize> = recs.iter().copied().collect();
    let idx: Vec<usize> = recs.iter().map(|r| r.0).collect();
    let unit = load_unit_images(dir, manifest, &idx, &model.card().preprocess, &mut |done, total| {
        events(Event::Load { done, total })
    })?;
    let n = model.card().preprocess.normalisation;
    let mut points = std::collections::HashMap::new();
    for (chunk_idx, chunk) in idx.chunks(64).zip(unit.chunks(64)) {
        let norm: Vec<Vec<f32>> = chunk.iter().map(|u| u.iter().map(|v| (v - n.mean) / n.std).collect()).collect();
        let refs: Vec<&[f32]> = norm.iter().map(|v| v.as_slice()).collect();
        for (&i, p) in chunk_idx.iter().zip(model.embed(&refs)?) {
            points.insert(i, p);
        }
    }
    let mut test_points = Vec::new();
    let mut outcomes = Vec::new();
    for v in manifest.videos() {
        let frames: Vec<usize> = v.records.iter().copied().filter(|i| label.contains_key(i)).collect();
        if frames.is_empty() {
            continue;
        }
        let truth = label[&frames[0]];
        let mut seen = model.perception()?;
        let mut decision = Decision::Pending { frames: 0 };
        for i in &frames {
            test_points.push((truth, points[i]));
            decision = seen.feed_point(points[i])?;
        }
        if !matches!(decision, Decision::Decided { .. }) {
            decision = seen.finish();
        }
        outcomes.push(VideoOutcome { shape: v.shape, instance: v.instance, video: v.video, truth, decision });
    }
    Ok((test_points, outcomes))
}

fn folds_of(dir: &Path, manifest: &Manifest, recs: &[(usize, usize)], held_out: &[u8]) -> Result<Vec<u8>, EvalError> {
    let mut inst: Vec<u8> = recs.iter().map(|r| manifest.records[r.0].instance).collect();
    inst.sort_unstable();
    inst.dedup();
    let folds = if held_out.is_empty() { inst.clone() } else { held_out.to_vec() };
    if inst.len() < 2 {
        return Err(data_err(dir, format!("cross-validation needs two garment instances or more; found {inst:?}")));
    }
    if let Some(f) = folds.iter().find(|f| !inst.contains(f)) {
        return Err(data_err(dir, format!("instance {f} has no usable records (instances present: {inst:?})")));
    }
    Ok(folds)
}

/// Leave-one-instance-out cross-validation of GarNet: for each held-out instance (default: every
/// instance present, 4 in the thesis), trains on the others and runs the early-stop rule on the
/// held-out instance's videos.
pub fn cross_validate_garnet(
    dir: &Path,
    manifest: &Manifest,
    target: GarNetTarget,
    held_out: &[u8],
    opts: &TrainOptions,
    events: &mut dyn FnMut(Event),
) -> Result<GarNetReport, EvalError> {
    let recs = garnet_records(manifest, target);
    let folds = folds_of(dir, manifest, &recs, held_out)?;
    let mut out = Vec::new();
    for (k, &h) in folds.iter().enumerate() {
        events(Event::Fold { held_out: h, index: k + 1, folds: folds.len() });
        let (test, train): (Vec<_>, Vec<_>) = recs.iter().copied().partition(|r| manifest.records[r.0].instance == h);
        let model = train_garnet_model(dir, manifest, target, Some(&train), opts, events)?;
        let (test_points, videos) = evaluate_garnet(&model, dir, manifest, &test, events)?;
        let card = model.card();
        out.push(GarNetFold {
            held_out: Some(h),
            regions: card.gsm.clone().ok_or_else(|| data_err(dir, "training fitted no regions".into()))?,
            test_points,
            videos,
            epoch_losses: card.training.as_ref().map(|t| t.epoch_losses.clone()).unwrap_or_default(),
        });
    }
    Ok(GarNetReport { target, folds: out })
}

/// The GarNet saved in `model_dir` evaluated on the videos of `instances` (all when empty), with the
/// model's own GSM regions: the report of one fold, held out from nothing (`drape perception eval
/// --model`).
pub fn evaluate_saved_garnet(
    model_dir: &Path,
    device: Device,
    dir: &Path,
    manifest: &Manifest,
    target: GarNetTarget,
    instances: &[u8],
    events: &mut dyn FnMut(Event),
) -> Result<GarNetReport, EvalError> {
    let model = GarNetModel::load(model_dir, device)?;
    let regions = model.card().gsm.clone().ok_or_else(|| EvalError::Card {
        model: model_dir.into(),
        message: "the model card has no GSM regions; retrain the model".into(),
    })?;
    let recs: Vec<_> = garnet_records(manifest, target)
        .into_iter()
        .filter(|r| instances.is_empty() || instances.contains(&manifest.records[r.0].instance))
        .collect();
    let (test_points, videos) = evaluate_garnet(&model, dir, manifest, &recs, events)?;
    Ok(GarNetReport {
        target,
        folds: vec![GarNetFold { held_out: None, regions, test_points, videos, epoch_losses: vec![] }],
    })
}

/// One KCNet test image's outcome.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StillOutcome {
    /// The truth.
    pub truth: StrategyId,
    /// Argmax over all 50 classes.
    pub unrestricted: StrategyId,
    /// Argmax over the true shape's 10 classes.
    pub restricted: StrategyId,
}

/// KCNet cross-validation results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KcNetReport {
    /// Outcomes per fold: `(held-out instance, outcomes)`.
    pub folds: Vec<(Option<u8>, Vec<StillOutcome>)>,
}

/// Summary of a KCNet evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KcNetSummary {
    /// Over the 50 classes, unrestricted answer.
    pub unrestricted: ClassScores,
    /// Over the 50 classes, answer restricted to the true shape.
    pub restricted: ClassScores,
    /// Restricted accuracy (%) per shape.
    pub per_shape: Vec<(Shape, Option<f64>)>,
    /// Restricted accuracy (%) per fold.
    pub per_fold: Vec<f64>,
}

impl KcNetReport {
    /// Pooled over folds.
    pub fn summary(&self) -> KcNetSummary {
        let labels: Vec<String> = StrategyId::all().map(|i| i.to_string()).collect();
        let all: Vec<&StillOutcome> = self.folds.iter().flat_map(|f| &f.1).collect();
        let unrestricted = scores(
            labels.clone(),
            all.iter().map(|o| (o.truth.class_index(), Some(o.unrestricted.class_index()))),
            false,
        );
        let restricted = scores(
            labels.clone(),
            all.iter().map(|o| (o.truth.class_index(), Some(o.restricted.class_index()))),
            false,
        );
        let per_shape = Shape::ALL
            .iter()
            .map(|&s| {
                let of: Vec<_> = all.iter().filter(|o| o.truth.shape == s).collect();
                (
                    s,
                    (!of.is_empty()).then(|| {
                        100.0 * of.iter().filter(|o| o.restricted == o.truth).count() as f64 / of.len() as f64
                    }),
                )
            })
            .collect();
        let per_fold = self
            .folds
            .iter()
            .map(|f| {
                if f.1.is_empty() {
                    0.0
                } else {
                    100.0 * f.1.iter().filter(|o| o.restricted == o.truth).count() as f64 / f.1.len() as f64
                }
            })
            .collect();
        KcNetSummary { unrestricted, restricted, per_shape, per_fold }
    }
}

impl KcNetSummary {
    /// Restricted accuracy (%) counting an answer `same(truth, answer)` calls the same hang as
    /// right: on a symmetric simulated garment, mirror-partner configurations hang as the same
    /// shape, and no depth image can tell them apart.
    pub fn accuracy_within(&self, same: impl Fn(StrategyId, StrategyId) -> bool) -> f64 {
        let (mut ok, mut items) = (0, 0);
        for (t, row) in self.restricted.confusion.iter().enumerate() {
            for (p, &n) in row.iter().enumerate() {
                items += n;
                let right = t == p
                    || StrategyId::from_class_index(t)
                        .zip(StrategyId::from_class_index(p))
                        .is_some_and(|(t, p)| same(t, p));
                if right {
                    ok += n;
                }
            }
        }
        if items == 0 { 0.0 } else { 100.0 * ok as f64 / items as f64 }
    }
}

/// Classifies the images among `recs` with the true shape as prior.
pub fn evaluate_kcnet(
    model: &KcNetModel,
    dir: &Path,
    manifest: &Manifest,
    recs: &[(usize, usize)],
    events: &mut dyn FnMut(Event),
) -> Result<Vec<StillOutcome>, EvalError> {
    let idx: Vec<usize> = recs.iter().map(|r| r.0).collect();
    let unit = load_unit_images(dir, manifest, &idx, &model.card().preprocess, &mut |done, total| {
        events(Event::Load { done, total })
    })?;
    let n = model.card().preprocess.normalisation;
    let mut out = Vec::new();
    for (&i, u) in idx.iter().zip(&unit) {
        let r = &manifest.records[i];
        let truth = r.strategy_id().ok_or_else(|| data_err(dir, format!("record {i} has no configuration")))?;
        let x: Vec<f32> = u.iter().map(|v| (v - n.mean) / n.std).collect();
        let p = model.classify(&x, r.shape, false)?;
        let (restricted, _) =
            pick_configuration(&p.log_probs, r.shape, true).ok_or_else(|| data_err(dir, "bad KCNet output".into()))?;
        out.push(StillOutcome { truth, unrestricted: p.id, restricted });
    }
    Ok(out)
}

/// The KCNet saved in `model_dir` evaluated on the images of `instances` (all when empty): the report
/// of one fold, held out from nothing (`drape perception eval --model`).
pub fn evaluate_saved_kcnet(
    model_dir: &Path,
    device: Device,
    dir: &Path,
    manifest: &Manifest,
    instances: &[u8],
    events: &mut dyn FnMut(Event),
) -> Result<KcNetReport, EvalError> {
    let recs: Vec<_> = kcnet_records(manifest)
        .into_iter()
        .filter(|r| instances.is_empty() || instances.contains(&manifest.records[r.0].instance))
        .collect();
    let model = KcNetModel::load(model_dir, device)?;
    Ok(KcNetReport { folds: vec![(None, evaluate_kcnet(&model, dir, manifest, &recs, events)?)] })
}

/// Leave-one-instance-out cross-validation of KCNet.
pub fn cross_validate_kcnet(
    dir: &Path,
    manifest: &Manifest,
    held_out: &[u8],
    opts: &TrainOptions,
    events: &mut dyn FnMut(Event),
) -> Result<KcNetReport, EvalError> {
    let recs = kcnet_records(manifest);
    let folds = folds_of(dir, manifest, &recs, held_out)?;
    let mut out = Vec::new();
    for (k, &h) in folds.iter().enumerate() {
        events(Event::Fold { held_out: h, index: k + 1, folds: folds.len() });
        let (test, train): (Vec<_>, Vec<_>) = recs.iter().copied().partition(|r| manifest.records[r.0].instance == h);
        let model = train_kcnet_model(dir, manifest, Some(&train), opts, events)?;
        out.push((Some(h), evaluate_kcnet(&model, dir, manifest, &test, events)?));
    }
    Ok(KcNetReport { folds: out })
}

/// Loads whichever network a model folder holds.
pub enum AnyModel {
    /// A GarNet.
    GarNet(GarNetModel),
    /// A KCNet.
    KcNet(KcNetModel),
}

impl AnyModel {
    /// Reads the card to tell which, then loads.
    pub fn load(dir: &Path, device: Device) -> Result<AnyModel, ModelError> {
        match ModelCard::load(dir)?.network {
            Network::GarNet { .. } => Ok(AnyModel::GarNet(GarNetModel::load(dir, device)?)),
            Network::KcNet => Ok(AnyModel::KcNet(KcNetModel::load(dir, device)?)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use drape_core::Configuration;

    fn id(shape: Shape, c: u8) -> StrategyId {
        StrategyId { shape, configuration: Configuration::new(c).unwrap() }
    }

    #[test]
    fn an_answer_within_the_same_hang_counts_only_where_the_relation_says_so() {
        let still = |t: u8, p: u8| StillOutcome {
            truth: id(Shape::Tshirt, t),
            unrestricted: id(Shape::Towel, 1),
            restricted: id(Shape::Tshirt, p),
        };
        // Right, a mirror partner's answer, a neighbour's answer, right.
        let report = KcNetReport { folds: vec![(Some(1), vec![still(1, 1), still(1, 2), still(1, 3), still(4, 4)])] };
        let s = report.summary();
        assert_eq!(s.restricted.accuracy, 50.0);
        let mirror = |a: StrategyId, b: StrategyId| {
            a.shape == b.shape && [a.configuration.get(), b.configuration.get()] == [1, 2]
        };
        assert_eq!(s.accuracy_within(mirror), 75.0);
        assert_eq!(s.accuracy_within(|_, _| false), s.restricted.accuracy);
    }
}
