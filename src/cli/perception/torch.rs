//! `drape perception train` and `eval` on libtorch: the options, progress bars and reports.

use super::*;
use drape_perception::card::GarNetTarget;
use drape_perception::dataset::Manifest;
use drape_perception::preprocess::Normalisation;
use drape_perception_tch::eval::{self, Event, TrainOptions};
use drape_perception_tch::tch::Device;
use drape_perception_tch::train::TrainConfig;
use indicatif::{ProgressBar, ProgressStyle};

fn options(o: &TrainOpts) -> Result<TrainOptions, Failure> {
    let mut p = o.seg.preprocess(o.input_size);
    if o.thesis_normalisation {
        p.normalisation = Normalisation::THESIS;
    }
    let opts = TrainOptions {
        architecture: drape_perception::card::Architecture {
            width: o.width,
            input_size: o.input_size,
            head: o.head,
            shape_embedding: o.shape_embedding,
        },
        preprocess: p,
        fixed_normalisation: o.thesis_normalisation,
        train: TrainConfig {
            epochs: o.epochs,
            batch_size: o.batch_size,
            learning_rate: o.lr,
            lr_step: o.lr_step,
            lr_gamma: o.lr_gamma,
            margin: o.margin,
            seed: o.seed,
            recalibrate_batch_norm: !o.no_bn_recalibration,
        },
        rule: o.rule.rule(),
        pretrained: o.pretrained.clone(),
        device: if o.cuda { Device::Cuda(0) } else { Device::Cpu },
    };
    if o.cuda && !drape_perception_tch::tch::Cuda::is_available() {
        return Err(Failure::usage(
            "--cuda: libtorch sees no CUDA device in this process; train on the CPU (drop --cuda)",
        ));
    }
    opts.architecture.validate().map_err(Failure::Usage)?;
    opts.train.validate()?;
    opts.rule.validate()?;
    p.validate()?;
    if o.threads < 1 {
        return Err(Failure::usage("--threads must be at least 1"));
    }
    drape_perception_tch::tch::set_num_threads(o.threads);
    Ok(opts)
}

fn target(t: TargetArg) -> GarNetTarget {
    match t {
        TargetArg::Shape => GarNetTarget::Shape,
        TargetArg::Weight => GarNetTarget::Weight,
    }
}

/// Progress bars on stderr (hidden when it is not a terminal).
struct Bars {
    load: Option<ProgressBar>,
    train: Option<ProgressBar>,
    prefix: String,
}

impl Bars {
    fn new() -> Bars {
        Bars { load: None, train: None, prefix: String::new() }
    }

    fn on(&mut self, e: Event) {
        match e {
            Event::Fold { held_out, index, folds } => {
                self.prefix = format!("fold {index}/{folds} (instance {held_out} held out) ");
                self.load = None;
                self.train = None;
            }
            Event::Load { done, total } => {
                let bar = self.load.get_or_insert_with(|| {
                    let b = ProgressBar::new(total as u64);
                    b.set_style(
                        ProgressStyle::with_template("{prefix}loading {bar:30} {pos}/{len} images {eta}")
                            .unwrap_or_else(|_| ProgressStyle::default_bar()),
                    );
                    b.set_prefix(self.prefix.clone());
                    b
                });
                bar.set_position(done as u64);
                if done == total {
                    bar.finish_and_clear();
                    self.load = None;
                }
            }
            Event::Train(p) => {
                let total = (p.epochs * p.steps) as u64;
                let bar = self.train.get_or_insert_with(|| {
                    let b = ProgressBar::new(total);
                    b.set_style(
                        ProgressStyle::with_template("{prefix}training {bar:30} {pos}/{len} steps {msg} {eta}")
                            .unwrap_or_else(|_| ProgressStyle::default_bar()),
                    );
                    b.set_prefix(self.prefix.clone());
                    b
                });
                bar.set_length(total);
                bar.set_position(((p.epoch - 1) * p.steps + p.step) as u64);
                bar.set_message(format!(
                    "epoch {}/{} loss {:.4} lr {:.0e}",
                    p.epoch, p.epochs, p.loss, p.learning_rate
                ));
                if p.epoch == p.epochs && p.step == p.steps {
                    bar.finish_and_clear();
                    self.train = None;
                }
            }
        }
    }
}

pub fn train(a: TrainArgs, format: Format) -> Result<Exit, Failure> {
    let opts = options(&a.opts)?;
    let manifest = Manifest::load(&a.data)?;
    let mut bars = Bars::new();
    let keep = |recs: Vec<(usize, usize)>| -> Vec<(usize, usize)> {
        recs.into_iter().filter(|r| Some(manifest.records[r.0].instance) != a.holdout).collect()
    };
    let card = match a.network {
        NetKind::Garnet => {
            let t = target(a.opts.target);
            let recs = keep(eval::garnet_records(&manifest, t));
            let mut m = eval::train_garnet_model(&a.data, &manifest, t, Some(&recs), &opts, &mut |e| bars.on(e))?;
            m.save(&a.out)?.clone()
        }
        NetKind::Kcnet => {
            let recs = keep(eval::kcnet_records(&manifest));
            let mut m = eval::train_kcnet_model(&a.data, &manifest, Some(&recs), &opts, &mut |e| bars.on(e))?;
            m.save(&a.out)?.clone()
        }
    };
    let t = card.training.as_ref();
    let losses = t.map(|t| t.epoch_losses.clone()).unwrap_or_default();
    match format {
        Format::Json => println!(
            "{}",
            serde_json::json!({
                "model": a.out,
                "network": format!("{:?}", card.network),
                "classes": card.classes,
                "records": t.map(|t| t.records),
                "epoch_losses": losses,
                "data_digest": t.map(|t| t.data_digest.clone()),
                "weights_sha256": card.weights.sha256,
            })
        ),
        _ => {
            println!(
                "trained {:?} on {} records of {} -> {}",
                card.network,
                t.map(|t| t.records).unwrap_or(0),
                a.data.display(),
                a.out.display()
            );
            println!(
                "loss: first epoch {:.4}, last epoch {:.4}",
                losses.first().copied().unwrap_or(f64::NAN),
                losses.last().copied().unwrap_or(f64::NAN)
            );
            println!("weights {} ({} bytes, sha256 {})", card.weights.file, card.weights.bytes, card.weights.sha256);
        }
    }
    Ok(Exit::Ok)
}

fn plot_path(base: &Path, fold: Option<u8>, folds: usize) -> PathBuf {
    match (fold, folds) {
        (Some(f), n) if n > 1 => {
            let stem = base.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "gsm".into());
            let ext = base.extension().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "svg".into());
            base.with_file_name(format!("{stem}-{f}.{ext}"))
        }
        _ => base.to_path_buf(),
    }
}

pub fn eval(a: EvalArgs, format: Format) -> Result<Exit, Failure> {
    let opts = options(&a.opts)?;
    let manifest = Manifest::load(&a.data)?;
    let mut bars = Bars::new();
    match a.network {
        NetKind::Garnet => {
            let t = target(a.opts.target);
            let report = match &a.model {
                None => eval::cross_validate_garnet(&a.data, &manifest, t, &a.folds, &opts, &mut |e| bars.on(e))?,
                Some(dir) => {
                    eval::evaluate_saved_garnet(dir, opts.device, &a.data, &manifest, t, &a.folds, &mut |e| bars.on(e))?
                }
            };
            let mut plots = Vec::new();
            if let Some(base) = &a.plot {
                for f in &report.folds {
                    let path = plot_path(base, f.held_out, report.folds.len());
                    let title = match f.held_out {
                        Some(h) => format!("GSM, instance {h} held out: test frames and training regions"),
                        None => "GSM: test frames and the model's regions".to_string(),
                    };
                    let svg = GsmPlot {
                        title,
                        points: f.test_points.clone(),
                        regions: Some(&f.regions),
                        labels: vec![],
                        grid: 120,
                    }
                    .to_svg();
                    write(&path, svg.as_bytes())?;
                    plots.push(path);
                }
            }
            let s = report.summary();
            match format {
                Format::Json => println!("{}", serde_json::json!({"summary": s, "plots": plots})),
                _ => {
                    println!("GarNet ({t:?}), {} videos over {} fold(s)", s.scores.items, report.folds.len());
                    println!(
                        "accuracy {:.1}% (per fold: {})",
                        s.scores.accuracy,
                        s.per_fold.iter().map(|v| format!("{v:.1}%")).collect::<Vec<_>>().join(", ")
                    );
                    for (c, acc) in s.scores.classes.iter().zip(&s.scores.per_class) {
                        match acc {
                            Some(v) => println!("  {c:<8} {v:5.1}%"),
                            None => println!("  {c:<8}     -"),
                        }
                    }
                    match s.mean_frames_to_decision {
                        Some(m) => println!("mean frames to decision {m:.1}"),
                        None => println!("mean frames to decision: none decided"),
                    }
                    println!("unknown {} of {}", s.unknown, s.scores.items);
                    println!("confusion (rows true, columns predicted):");
                    print_confusion(&s.scores.classes, &s.scores.confusion, true);
                    for p in &plots {
                        println!("plot: {}", p.display());
                    }
                }
            }
        }
        NetKind::Kcnet => {
            let report = match &a.model {
                None => eval::cross_validate_kcnet(&a.data, &manifest, &a.folds, &opts, &mut |e| bars.on(e))?,
                Some(dir) => {
                    eval::evaluate_saved_kcnet(dir, opts.device, &a.data, &manifest, &a.folds, &mut |e| bars.on(e))?
                }
            };
            let s = report.summary();
            let same_hang = Shape::ALL.map(drape_sim::Segments::same_hang);
            // Mirror partners hang alike on a symmetric simulated garment (docs/perception).
            let within_mirror = s.accuracy_within(|t, p| {
                t.shape == p.shape
                    && same_hang[t.shape.index()].as_ref().is_ok_and(|same| same(t.configuration, p.configuration))
            });
            match format {
                Format::Json => {
                    println!("{}", serde_json::json!({"summary": s, "mirror_group_accuracy": within_mirror}))
                }
                _ => {
                    println!(
                        "KCNet, {} images over {} fold(s), true shape as prior",
                        s.restricted.items,
                        report.folds.len()
                    );
                    println!(
                        "accuracy {:.1}% restricted to the shape's 10 configurations, {:.1}% over all 50 (per fold: {})",
                        s.restricted.accuracy,
                        s.unrestricted.accuracy,
                        s.per_fold.iter().map(|v| format!("{v:.1}%")).collect::<Vec<_>>().join(", ")
                    );
                    println!("{within_mirror:.1}% counting a mirror partner's answer as the same hang");
                    for (shape, acc) in &s.per_shape {
                        let Some(acc) = acc else { continue };
                        println!("  {:<8} {acc:5.1}%", shape.name());
                        let k = shape.index() * 10;
                        let labels: Vec<String> = (1..=10).map(|c| c.to_string()).collect();
                        let block: Vec<Vec<usize>> =
                            (0..10).map(|r| s.restricted.confusion[k + r][k..k + 10].to_vec()).collect();
                        print_confusion(&labels, &block, false);
                    }
                }
            }
        }
    }
    Ok(Exit::Ok)
}

/// `drape perception train-corner`: the picks, training with a progress bar, the held-out test.
pub fn train_corner(a: TrainCornerArgs, format: Format) -> Result<Exit, Failure> {
    use drape_perception_tch::corner::{CornerTrainConfig, train_and_test};
    if a.threads < 1 {
        return Err(Failure::usage("--threads must be at least 1"));
    }
    drape_perception_tch::tch::set_num_threads(a.threads);
    let data = drape_runtime::corner_picks::load_corner_picks(&a.clouds)?;
    let cfg = CornerTrainConfig { epochs: a.epochs, seed: a.seed, mirror: !a.no_mirror, ..Default::default() };
    let bar = ProgressBar::new(a.epochs as u64);
    bar.set_style(
        ProgressStyle::with_template("training {bar:30} epoch {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let sources = a.clouds.iter().map(|c| c.display().to_string()).collect();
    let outcome = train_and_test(&data.picks, &cfg, &a.out, (sources, data.digest.clone()), &mut |p| {
        bar.set_position(p.epoch as u64 - u64::from(p.step < p.steps));
        bar.set_message(format!("loss {:.3}", p.loss));
    })?;
    bar.finish_and_clear();
    let t = outcome.card.training.as_ref().expect("train_and_test records the training");
    match format {
        Format::Json => println!(
            "{}",
            serde_json::json!({
                "out": a.out,
                "records": data.records,
                "holder_off_corner": data.holder_off_corner,
                "training": t,
            })
        ),
        _ => {
            let pct = |k: usize| 100.0 * k as f64 / t.test_samples.max(1) as f64;
            println!(
                "{} corner picks with the holder on a corner ({} records read, {} with the holder off a corner left out)",
                data.picks.len(),
                data.records,
                data.holder_off_corner
            );
            println!(
                "trained on {}, tested on the {} picks of garments it never saw: the network took a target corner (the far end of the held corner's long edge) in {} ({:.0}%), the runs' own feature in {} ({:.0}%); one faced the camera in {} ({:.0}%)",
                t.train_samples,
                t.test_samples,
                t.test_hits,
                pct(t.test_hits),
                t.rule_test_hits,
                pct(t.rule_test_hits),
                t.test_ceiling,
                pct(t.test_ceiling)
            );
            println!("written to {}", a.out.display());
        }
    }
    Ok(Exit::Ok)
}
