//! `drape perception ...`: GSM decision rule on embeddings, depth preprocessing, training and
//! evaluation of GarNet and KCNet (the last two need the `torch` feature).

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand, ValueEnum};
use drape_core::Shape;
use drape_perception::card::{ModelCard, ModelError};
use drape_perception::embeddings::{EmbeddingSet, EmbeddingsError};
use drape_perception::gsm::{DecisionRule, GsmError, GsmRegions};
use drape_perception::plot::GsmPlot;
use drape_perception::preprocess::{
    DepthBand, DepthFrame, Mask, MaskPolarity, Preprocess, PreprocessError, Roi, Segmentation,
};

use super::{Exit, Format};

/// Why a `drape perception` command stopped: a bad argument, or an input, model or output that
/// the perception library refused (its typed error, with the file it names). Every one is
/// [`Exit::Usage`] and reported once, by [`run`].
#[derive(Debug, thiserror::Error)]
enum Failure {
    /// The arguments do not make a command.
    #[error("{0}")]
    Usage(String),
    /// An output could not be written.
    #[error("{}: {source}", path.display())]
    Write { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Embeddings(#[from] EmbeddingsError),
    #[error(transparent)]
    Gsm(#[from] GsmError),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Preprocess(#[from] PreprocessError),
    /// A frame that could not be prepared for the networks.
    #[error("{}: {source}", path.display())]
    Frame { path: PathBuf, source: PreprocessError },
    #[cfg(feature = "torch")]
    #[error(transparent)]
    Dataset(#[from] drape_perception::dataset::DatasetError),
    #[cfg(feature = "torch")]
    #[error(transparent)]
    Eval(#[from] drape_perception_tch::eval::EvalError),
    #[cfg(feature = "torch")]
    #[error(transparent)]
    Train(#[from] drape_perception_tch::train::TrainError),
    #[cfg(feature = "torch")]
    #[error(transparent)]
    CornerPicks(#[from] drape_runtime::corner_picks::CornerPicksError),
    #[cfg(feature = "torch")]
    #[error(transparent)]
    CornerTrain(#[from] drape_perception_tch::corner::CornerTrainError),
    #[error("cannot encode the result as JSON: {0}")]
    Json(#[from] serde_json::Error),
}

impl Failure {
    fn usage(message: impl Into<String>) -> Failure {
        Failure::Usage(message.into())
    }

    /// The file the failure is about, where it names one.
    fn file(&self) -> Option<&Path> {
        match self {
            Failure::Write { path, .. } | Failure::Frame { path, .. } => Some(path),
            Failure::Model(e) => Some(e.path()),
            Failure::Embeddings(e) => Some(e.path()),
            Failure::Preprocess(e) => e.path(),
            #[cfg(feature = "torch")]
            Failure::Eval(e) => e.path(),
            _ => None,
        }
    }
}

/// Writes `bytes` to `path` atomically.
fn write(path: &Path, bytes: &[u8]) -> Result<(), Failure> {
    drape_core::write_atomic(path, bytes).map_err(|source| Failure::Write { path: path.to_path_buf(), source })
}

/// Arguments of `drape perception`.
#[derive(Debug, Args)]
pub struct PerceptionArgs {
    #[command(subcommand)]
    command: PerceptionCommand,
}

#[derive(Debug, Subcommand)]
enum PerceptionCommand {
    /// Run the GSM early-stop rule on GSM embeddings (the thesis authors' CSV), leave-one-garment-out.
    GsmEval(GsmEvalArgs),
    /// Preprocess depth frames (segment, resize, scale) and write the network inputs as PNGs.
    Preprocess(PreprocessArgs),
    /// Train GarNet or KCNet on a dataset folder (needs the `torch` feature).
    Train(TrainArgs),
    /// Cross-validate leaving one garment instance out, or evaluate a trained model (needs `torch`).
    Eval(EvalArgs),
    /// Train the corner network (`pick learned_corner`) on the corner picks of `drape sim survey
    /// --clouds` folders, and test it on garments it never saw (needs `torch`).
    TrainCorner(TrainCornerArgs),
    /// Check a model folder (card, weights size and hash) and print its card.
    Info {
        /// The model folder.
        model: PathBuf,
    },
    /// Write a model folder's network as a standalone ONNX file (batch norms folded), the graph
    /// drape itself runs without libtorch.
    Export {
        /// The model folder (safetensors weights).
        model: PathBuf,
        /// The `.onnx` file to write.
        #[arg(long)]
        out: PathBuf,
    },
}

/// Thresholds of the GSM decision rule.
#[derive(Debug, Clone, Args)]
struct RuleArgs {
    /// No decision before this many frames.
    #[arg(long, default_value_t = 20)]
    min_frames: usize,
    /// Share of the votes (over all frames so far) one class needs.
    #[arg(long, default_value_t = 0.8)]
    vote_share: f64,
    /// A class region is where the density is at least this percentile of its training points' densities.
    #[arg(long, default_value_t = 5.0)]
    region_percentile: f64,
    /// GSM points are scaled by this before the density estimate.
    #[arg(long, default_value_t = 10.0)]
    gsm_scale: f64,
}

impl RuleArgs {
    fn rule(&self) -> DecisionRule {
        DecisionRule {
            scale: self.gsm_scale,
            region_percentile: self.region_percentile,
            min_frames: self.min_frames,
            vote_share: self.vote_share,
            ..DecisionRule::default()
        }
    }
}

#[derive(Debug, Args)]
struct GsmEvalArgs {
    /// Embeddings CSV (columns no,x,y,shape_labels,video_labels).
    file: PathBuf,
    #[command(flatten)]
    rule: RuleArgs,
    /// Also draw the GSM (all points, regions fitted on every garment) as SVG.
    #[arg(long)]
    plot: Option<PathBuf>,
}

/// Segmentation and input size.
#[derive(Debug, Clone, Args)]
struct SegArgs {
    /// Keep depth values in NEAR:FAR (frame units: mm for 16-bit, gray levels for 8-bit).
    #[arg(long, value_parser = parse_band)]
    band: Option<DepthBand>,
    /// Region of interest X,Y,WIDTH,HEIGHT in source pixels.
    #[arg(long, value_parser = parse_roi)]
    roi: Option<Roi>,
    /// Keep only the largest connected blob.
    #[arg(long)]
    largest_component: bool,
    /// Crop to the region of interest before resizing.
    #[arg(long)]
    crop: bool,
    /// Rescale each frame so its most common level becomes this before the band (8-bit frames
    /// contrast-stretched per frame, like the thesis's GarNet videos).
    #[arg(long)]
    level_reference: Option<f32>,
}

impl SegArgs {
    fn preprocess(&self, size: u32) -> Preprocess {
        let mut p = Preprocess::new(size);
        p.segmentation = Segmentation {
            band: self.band,
            roi: self.roi,
            largest_component: self.largest_component,
            level_reference: self.level_reference,
        };
        p.crop_to_roi = self.crop;
        p
    }
}

fn parse_band(s: &str) -> Result<DepthBand, String> {
    let (a, b) = s.split_once(':').ok_or("expected NEAR:FAR, e.g. 500:1500")?;
    let near: f32 = a.trim().parse().map_err(|_| format!("`{a}` is not a number"))?;
    let far: f32 = b.trim().parse().map_err(|_| format!("`{b}` is not a number"))?;
    if !(near.is_finite() && far.is_finite() && near <= far) {
        return Err("need NEAR <= FAR".into());
    }
    Ok(DepthBand { near, far })
}

fn parse_roi(s: &str) -> Result<Roi, String> {
    let v: Vec<u32> = s
        .split(',')
        .map(|t| t.trim().parse::<u32>().map_err(|_| format!("`{t}` is not a pixel count")))
        .collect::<Result<_, _>>()?;
    let [x, y, width, height] = v[..] else { return Err("expected X,Y,WIDTH,HEIGHT".into()) };
    if width == 0 || height == 0 {
        return Err("width and height must be positive".into());
    }
    Ok(Roi { x, y, width, height })
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Polarity {
    /// White is garment (drape datasets).
    White,
    /// Black is garment (the thesis's mask.png files).
    Black,
}

#[derive(Debug, Args)]
struct PreprocessArgs {
    /// Depth frames (PNG, 16-bit mm or 8-bit).
    #[arg(required = true)]
    frames: Vec<PathBuf>,
    /// A garment mask for each frame, in order (otherwise band and ROI segment).
    #[arg(long)]
    mask: Vec<PathBuf>,
    /// Which mask value marks the garment.
    #[arg(long, value_enum, default_value_t = Polarity::White)]
    mask_polarity: Polarity,
    #[command(flatten)]
    seg: SegArgs,
    /// Side of the square network input.
    #[arg(long, default_value_t = 256)]
    size: u32,
    /// Folder for one `<frame>.png` network input per frame ([0, 1] as 0..255).
    #[arg(long)]
    out: Option<PathBuf>,
    /// One picture with each raw frame beside its input (brightness stretched).
    #[arg(long)]
    montage: Option<PathBuf>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum NetKind {
    /// GarNet (shape or weight on the GSM, early stop over video frames).
    Garnet,
    /// KCNet (known configuration, 50 classes, with the shape prior).
    Kcnet,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum TargetArg {
    /// The five shapes.
    Shape,
    /// Light / medium / heavy.
    Weight,
}

/// Network, data and schedule options shared by `train` and `eval`.
#[derive(Debug, Clone, Args)]
struct TrainOpts {
    /// What a GarNet clusters.
    #[arg(long, value_enum, default_value_t = TargetArg::Shape)]
    target: TargetArg,
    /// Epochs.
    #[arg(long, default_value_t = 30)]
    epochs: usize,
    /// Batch size.
    #[arg(long, default_value_t = 32)]
    batch_size: usize,
    /// Adam's initial learning rate.
    #[arg(long, default_value_t = 1e-3)]
    lr: f64,
    /// StepLR: multiply the rate by --lr-gamma every this many epochs.
    #[arg(long, default_value_t = 8)]
    lr_step: usize,
    /// StepLR factor.
    #[arg(long, default_value_t = 0.1)]
    lr_gamma: f64,
    /// Triplet margin (GarNet).
    #[arg(long, default_value_t = 1.0)]
    margin: f64,
    /// Random seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// ResNet18 first-stage width (64 in the thesis; smaller for quick runs).
    #[arg(long, default_value_t = 64)]
    width: i64,
    /// Side of the square input, a multiple of 32.
    #[arg(long, default_value_t = 256)]
    input_size: u32,
    /// Hidden width of the heads.
    #[arg(long, default_value_t = 256)]
    head: i64,
    /// KCNet's shape embedding width.
    #[arg(long, default_value_t = 76)]
    shape_embedding: i64,
    /// ImageNet-style ResNet18 weights for the backbone (torchvision state_dict: .pth, .safetensors).
    #[arg(long)]
    pretrained: Option<PathBuf>,
    /// Normalise with the authors' constants (mean 0.00586554, std 0.03234654) instead of the training set's.
    #[arg(long)]
    thesis_normalisation: bool,
    /// Keep batch-norm running statistics from training as they are (the authors' behaviour)
    /// instead of re-estimating them with the final weights.
    #[arg(long)]
    no_bn_recalibration: bool,
    /// CPU threads for libtorch.
    #[arg(long, default_value_t = 2)]
    threads: i32,
    /// Run on the first CUDA device (an error when libtorch sees none).
    #[arg(long)]
    cuda: bool,
    #[command(flatten)]
    seg: SegArgs,
    #[command(flatten)]
    rule: RuleArgs,
}

#[derive(Debug, Args)]
struct TrainArgs {
    /// Which network.
    #[arg(value_enum)]
    network: NetKind,
    /// Dataset folder (manifest.csv and images).
    #[arg(long)]
    data: PathBuf,
    /// Model folder to write (card.ron and model.safetensors).
    #[arg(long)]
    out: PathBuf,
    /// Leave this garment instance out of training.
    #[arg(long)]
    holdout: Option<u8>,
    #[command(flatten)]
    opts: TrainOpts,
}

#[derive(Debug, Args)]
struct EvalArgs {
    /// Which network.
    #[arg(value_enum)]
    network: NetKind,
    /// Dataset folder.
    #[arg(long)]
    data: PathBuf,
    /// Evaluate this trained model on the dataset instead of cross-validating.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Held-out instances: the folds (default every instance, 4 in the thesis); with --model, the
    /// instances to test on (default all).
    #[arg(long, value_delimiter = ',')]
    folds: Vec<u8>,
    /// Draw the GSM of each fold (test points, regions) as SVG: FILE.svg, or FILE-<fold>.svg per fold.
    #[arg(long)]
    plot: Option<PathBuf>,
    #[command(flatten)]
    opts: TrainOpts,
}

#[derive(Debug, Args)]
struct TrainCornerArgs {
    /// Folders of fine-tune cloud records (`step-NNN.json`, searched recursively).
    #[arg(required = true)]
    clouds: Vec<PathBuf>,
    /// Model folder to write (card.ron and model.safetensors).
    #[arg(long)]
    out: PathBuf,
    /// Passes over the training picks.
    #[arg(long, default_value_t = 30)]
    epochs: usize,
    /// Seed of the initialisation, order and mirroring.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Do not mirror training images left-right.
    #[arg(long)]
    no_mirror: bool,
    /// CPU threads for libtorch.
    #[arg(long, default_value_t = 1)]
    threads: i32,
}

/// Runs `drape perception ...`.
pub fn run(args: PerceptionArgs, format: Format) -> Exit {
    let result = match args.command {
        PerceptionCommand::GsmEval(a) => gsm_eval(a, format),
        PerceptionCommand::Preprocess(a) => preprocess(a, format),
        PerceptionCommand::Info { model } => info(&model, format),
        PerceptionCommand::Export { model, out } => export(&model, &out, format),
        PerceptionCommand::Train(a) => torch::train(a, format),
        PerceptionCommand::Eval(a) => torch::eval(a, format),
        PerceptionCommand::TrainCorner(a) => torch::train_corner(a, format),
    };
    match result {
        Ok(exit) => exit,
        Err(e) => super::fail(format, Exit::Usage, None, e.file(), &e),
    }
}

fn gsm_eval(a: GsmEvalArgs, format: Format) -> Result<Exit, Failure> {
    let rule = a.rule.rule();
    rule.validate()?;
    let set = EmbeddingSet::load(&a.file)?;
    if set.skipped.rows > 0 {
        eprintln!("warning: {}: {}", a.file.display(), set.skipped.describe());
    }
    let eval = set.evaluate(rule)?;
    let s = eval.summary();
    if let Some(path) = &a.plot {
        let mut sets = vec![Vec::new(); 5];
        let mut points = Vec::new();
        for g in &set.garments {
            for v in &g.videos {
                sets[g.shape.index()].extend_from_slice(&v.points);
                points.extend(v.points.iter().map(|p| (g.shape.index(), *p)));
            }
        }
        let labels = Shape::ALL.iter().map(|s| s.name().to_string()).collect();
        let regions = GsmRegions::fit(rule, labels, &sets)?;
        let title = format!(
            "{}: GSM points and 95% regions (all garments)",
            a.file.file_name().unwrap_or_default().to_string_lossy()
        );
        let svg = GsmPlot { title, points, regions: Some(&regions), labels: vec![], grid: 150 }.to_svg();
        write(path, svg.as_bytes())?;
    }
    match format {
        Format::Json => println!("{}", serde_json::to_string(&s)?),
        _ => {
            println!(
                "{}: {} garments, {} videos, leave-one-garment-out",
                a.file.display(),
                set.garments.len(),
                s.videos
            );
            println!("accuracy {:.1}%", s.accuracy);
            for (shape, acc) in &s.per_shape {
                println!("  {shape:<8} {acc:5.1}%");
            }
            match s.mean_frames_to_decision {
                Some(m) => println!("mean frames to decision {m:.1} (decided videos)"),
                None => println!("mean frames to decision: none decided"),
            }
            println!("unknown {} of {}", s.unknown, s.videos);
            println!("confusion (rows true, columns predicted):");
            print_confusion(&Shape::ALL.map(|s| s.name().to_string()), &eval.confusion().map(|r| r.to_vec()), true);
            if let Some(p) = &a.plot {
                println!("plot: {}", p.display());
            }
        }
    }
    Ok(Exit::Ok)
}

fn print_confusion(labels: &[String], m: &[Vec<usize>], unknown: bool) {
    let w = labels.iter().map(|l| l.len()).max().unwrap_or(4).max(7);
    let mut head = format!("  {:w$}", "");
    for l in labels {
        head += &format!(" {l:>w$}");
    }
    if unknown {
        head += &format!(" {:>w$}", "unknown");
    }
    println!("{head}");
    for (l, row) in labels.iter().zip(m) {
        let mut line = format!("  {l:w$}");
        for v in row {
            line += &format!(" {v:>w$}");
        }
        println!("{line}");
    }
}

fn preprocess(a: PreprocessArgs, format: Format) -> Result<Exit, Failure> {
    if !a.mask.is_empty() && a.mask.len() != a.frames.len() {
        return Err(Failure::usage(format!(
            "{} masks for {} frames: give one --mask per frame, or none",
            a.mask.len(),
            a.frames.len()
        )));
    }
    if a.out.is_none() && a.montage.is_none() {
        return Err(Failure::usage("nothing to write: give --out DIR and/or --montage FILE.png"));
    }
    let p = a.seg.preprocess(a.size);
    p.validate()?;
    let polarity = match a.mask_polarity {
        Polarity::White => MaskPolarity::GarmentWhite,
        Polarity::Black => MaskPolarity::GarmentBlack,
    };
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).map_err(|source| Failure::Write { path: dir.clone(), source })?;
    }
    let mut rows = Vec::new();
    let mut written = Vec::new();
    for (k, f) in a.frames.iter().enumerate() {
        let frame = DepthFrame::load(f)?;
        let mask = match a.mask.get(k) {
            Some(m) => Some(Mask::load(m, polarity)?),
            None => None,
        };
        let unit = p.to_unit(&frame, mask.as_ref()).map_err(|source| Failure::Frame { path: f.clone(), source })?;
        let kept = unit.iter().filter(|&&v| v > 0.0).count() as f64 / unit.len() as f64;
        if let Some(dir) = &a.out {
            let name = f.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| format!("frame{k}"));
            let out = dir.join(format!("{name}.png"));
            drape_perception::preprocess::save_unit_png(&out, a.size, a.size, &unit)?;
            written.push(serde_json::json!({"frame": f, "input": out, "garment_fraction": kept}));
        } else {
            written.push(serde_json::json!({"frame": f, "garment_fraction": kept}));
        }
        rows.push((frame, unit));
    }
    if let Some(m) = &a.montage {
        let refs: Vec<(&DepthFrame, &[f32])> = rows.iter().map(|(f, u)| (f, u.as_slice())).collect();
        drape_perception::preprocess::save_montage(m, &refs, a.size)?;
    }
    match format {
        Format::Json => println!("{}", serde_json::json!({"frames": written, "montage": a.montage})),
        _ => {
            for w in &written {
                println!(
                    "{}: garment covers {:.1}% of the input{}",
                    w["frame"].as_str().unwrap_or(""),
                    100.0 * w["garment_fraction"].as_f64().unwrap_or(0.0),
                    w.get("input").and_then(|i| i.as_str()).map(|i| format!(" -> {i}")).unwrap_or_default()
                );
            }
            if let Some(m) = &a.montage {
                println!("montage: {}", m.display());
            }
        }
    }
    Ok(Exit::Ok)
}

fn info(dir: &Path, format: Format) -> Result<Exit, Failure> {
    let card = ModelCard::load(dir)?;
    card.check_weights(dir)?;
    match format {
        Format::Json => println!("{}", serde_json::to_string(&card)?),
        _ => {
            let a = card.architecture;
            println!(
                "{}: {:?}, {:?} weights ({} bytes, sha256 {})",
                dir.display(),
                card.network,
                card.weights.format,
                card.weights.bytes,
                card.weights.sha256
            );
            println!(
                "  architecture: ResNet18 width {}, input {}x{}, head {}, {} features",
                a.width,
                a.input_size,
                a.input_size,
                a.head,
                a.features()
            );
            println!(
                "  normalisation: mean {} std {}",
                card.preprocess.normalisation.mean, card.preprocess.normalisation.std
            );
            println!("  classes ({}): {}", card.classes.len(), card.classes.join(" "));
            if let Some(g) = &card.gsm {
                println!("  GSM regions: {} classes, rule {:?}", g.classes.len(), g.rule);
            }
            if let Some(t) = &card.training {
                println!(
                    "  trained on {} ({} records, instances {:?}, digest {}), {} epochs, final loss {:.4}",
                    t.dataset,
                    t.records,
                    t.instances,
                    t.data_digest,
                    t.epochs,
                    t.epoch_losses.last().copied().unwrap_or(f64::NAN)
                );
            }
        }
    }
    Ok(Exit::Ok)
}

fn export(dir: &Path, out: &Path, format: Format) -> Result<Exit, Failure> {
    let bytes = drape_perception::onnx::export(dir, out)?;
    match format {
        Format::Json => println!("{}", serde_json::json!({ "model": dir, "onnx": out, "bytes": bytes })),
        _ => println!("{}: ONNX model written to {} ({bytes} bytes)", dir.display(), out.display()),
    }
    Ok(Exit::Ok)
}

#[cfg(not(feature = "torch"))]
mod torch {
    use super::*;

    const NO_TORCH: &str = "this drape was built without the `torch` feature, so it has no networks; \
        rebuild with `cargo build --features torch` (scripts/setup.d/torch.sh installs libtorch)";

    pub fn train(_: TrainArgs, _: Format) -> Result<Exit, Failure> {
        Err(Failure::usage(NO_TORCH))
    }

    pub fn eval(_: EvalArgs, _: Format) -> Result<Exit, Failure> {
        Err(Failure::usage(NO_TORCH))
    }

    pub fn train_corner(_: TrainCornerArgs, _: Format) -> Result<Exit, Failure> {
        Err(Failure::usage(NO_TORCH))
    }
}

#[cfg(feature = "torch")]
mod torch;
