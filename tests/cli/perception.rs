//! End-to-end tests of `drape perception ...`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

#[cfg(feature = "torch")]
use drape_core::{Configuration, Shape};
#[cfg(feature = "torch")]
use drape_perception::dataset::{Manifest, Record};
use drape_perception::preprocess::DepthFrame;

use super::support::shared;

fn drape(args: &[&str]) -> Output {
    // No LD_LIBRARY_PATH: the binary must find libtorch through its rpath.
    Command::new(env!("CARGO_BIN_EXE_drape")).args(args).env_remove("LD_LIBRARY_PATH").output().unwrap()
}

fn text(o: &Output) -> (String, String) {
    (String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

/// Uniform pseudo-random numbers in [0, 1) (splitmix64).
fn noise(i: u64) -> f64 {
    let mut x = i.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^= x >> 31;
    (x >> 11) as f64 / (1u64 << 53) as f64
}

/// A synthetic embeddings file: 5 shapes x 2 garments x 3 videos x 30 frames, plus two rows with
/// empty cells.
fn embeddings(dir: &Path) -> PathBuf {
    let mut s = String::from("no,x,y,shape_labels,video_labels\n");
    for shape in 1..=5 {
        let a = shape as f64 * 1.2566;
        for g in 0..2 {
            for v in 1..=3 {
                for f in 0..30 {
                    let k = (((shape * 7 + g) * 13 + v) * 1000 + f) as u64;
                    let (dx, dy) = (0.8 * (noise(2 * k) - 0.5), 0.8 * (noise(2 * k + 1) - 0.5));
                    s += &format!("{shape},{},{},{shape},{v}\n", 3.0 * a.cos() + dx, 3.0 * a.sin() + dy);
                }
            }
        }
    }
    s += "6,0.5,,,\n6,0.7,,,\n";
    let p = dir.join("emb.csv");
    std::fs::write(&p, s).unwrap();
    p
}

#[test]
fn gsm_eval_human_and_json() {
    let dir = tempfile::tempdir().unwrap();
    let f = embeddings(dir.path());
    let plot = dir.path().join("gsm.svg");
    let o = drape(&["perception", "gsm-eval", f.to_str().unwrap(), "--plot", plot.to_str().unwrap()]);
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{out}{err}");
    assert!(out.contains("10 garments, 30 videos") && out.contains("accuracy 100.0%"), "{out}");
    assert!(out.contains("unknown 0 of 30") && out.contains("confusion"), "{out}");
    assert!(err.contains("2 rows with empty cells skipped (lines 902-903"), "{err}");
    let svg = std::fs::read_to_string(&plot).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("towel"));

    let o = drape(&["--format", "json", "perception", "gsm-eval", f.to_str().unwrap(), "--min-frames", "25"]);
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let keys: Vec<&String> = v.as_object().unwrap().keys().collect();
    assert_eq!(keys, ["accuracy", "mean_frames_to_decision", "per_shape", "unknown", "videos"]);
    assert_eq!(v["videos"], 30);
    assert_eq!(v["mean_frames_to_decision"], 25.0, "the threshold is configurable");
    assert_eq!(v["per_shape"]["tshirt"], 100.0);
}

#[test]
fn gsm_eval_errors_are_clear() {
    let dir = tempfile::tempdir().unwrap();
    let o = drape(&["perception", "gsm-eval", dir.path().join("nope.csv").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("nope.csv"));
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "no,x,y,shape_labels,video_labels\n1,0.1,zz,1,1\n").unwrap();
    let o = drape(&["perception", "gsm-eval", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("bad.csv:2: y `zz` is not a number"), "{}", text(&o).1);
    let f = embeddings(dir.path());
    let o = drape(&["perception", "gsm-eval", f.to_str().unwrap(), "--vote-share", "1.5"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("vote share 1.5"), "{}", text(&o).1);
}

#[test]
fn perception_errors_answer_tools_in_json() {
    // A tool reading `--format json` gets one error object, with the exit status, for a bad model
    // folder and for a bad preprocessing request alike; stderr says the same to people.
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("no-model");
    std::fs::create_dir_all(&model).unwrap();
    let o = drape(&["--format", "json", "perception", "info", model.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let (out, err) = text(&o);
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("{e}: {out}"));
    assert_eq!(v["error"]["exit"], 2);
    let message = v["error"]["message"].as_str().unwrap();
    assert!(message.contains("no-model"), "{message}");
    assert!(err.contains(message), "{err}");
    let frame = dir.path().join("frame.png");
    std::fs::write(&frame, b"not a png").unwrap();
    let o = drape(&["--format", "json", "perception", "preprocess", frame.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let v: serde_json::Value = serde_json::from_str(text(&o).0.trim()).unwrap();
    assert!(v["error"]["message"].as_str().unwrap().contains("nothing to write"), "{v}");
    let out = dir.path().join("inputs");
    let o = drape(&[
        "--format",
        "json",
        "perception",
        "preprocess",
        frame.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let v: serde_json::Value = serde_json::from_str(text(&o).0.trim()).unwrap();
    assert!(v["error"]["message"].as_str().unwrap().contains("frame.png"), "{v}");
}

#[test]
fn gsm_eval_on_the_authors_embeddings() {
    let Some(shared) = shared() else { return };
    let f = shared.join("thesis-data/garnet_embeddings/embeddings_no_03.csv");
    let o = drape(&["--format", "json", "perception", "gsm-eval", f.to_str().unwrap()]);
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(err.contains("3000 rows with empty cells skipped (lines 9002-12001"), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["videos"], 150);
    assert!(v["accuracy"].as_f64().unwrap() > 90.0, "{v}");
}

#[test]
fn preprocess_writes_inputs_and_a_montage() {
    let dir = tempfile::tempdir().unwrap();
    let mut mm = vec![3000u16; 80 * 60];
    for y in 10..50 {
        for x in 30..50 {
            mm[y * 80 + x] = 1000;
        }
    }
    let f = dir.path().join("frame.png");
    DepthFrame::from_millimetres(80, 60, mm).unwrap().save_png(&f).unwrap();
    let out = dir.path().join("out");
    let montage = dir.path().join("m.png");
    let o = drape(&[
        "perception",
        "preprocess",
        f.to_str().unwrap(),
        "--band",
        "500:1500",
        "--size",
        "32",
        "--out",
        out.to_str().unwrap(),
        "--montage",
        montage.to_str().unwrap(),
    ]);
    let (stdout, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(stdout.contains("garment covers"), "{stdout}");
    let input = DepthFrame::load(&out.join("frame.png")).unwrap();
    assert_eq!((input.width, input.height), (32, 32));
    assert!(input.data[16 * 32 + 16] > 0.0 && input.data[0] == 0.0);
    assert!(montage.exists());
    let o = drape(&["perception", "preprocess", f.to_str().unwrap(), "--band", "9:1", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("NEAR <= FAR"), "{}", text(&o).1);
}

#[cfg(feature = "torch")]
/// A small dataset: per shape, 4 instances x 1 video x 22 frames of a distinct silhouette (48x48
/// mm frames), and 2 configurations per shape as stills.
fn dataset(dir: &Path) {
    std::fs::create_dir_all(dir.join("v")).unwrap();
    std::fs::create_dir_all(dir.join("kc")).unwrap();
    let mut m = Manifest::default();
    let (w, h) = (48usize, 48usize);
    for shape in Shape::ALL {
        let k = shape.index();
        for instance in 1..=4u8 {
            for video in 1..=1u32 {
                for frame in 0..22u32 {
                    let mut mm = vec![3000u16; w * h];
                    let (hx, hy) = (4 + 3 * k, 18 - 2 * k);
                    let (cx, cy) = (24 + (frame as usize % 3), 24 + (instance as usize % 2));
                    for y in 0..h {
                        for x in 0..w {
                            let (dx, dy) = (x as f64 - cx as f64, y as f64 - cy as f64);
                            if (dx / hx as f64).powi(2) + (dy / hy as f64).powi(2) <= 1.0 {
                                mm[y * w + x] = 900 + (k as u16) * 60 + ((x + y + frame as usize) % 7) as u16;
                            }
                        }
                    }
                    let name = format!("v/{}_{instance}_{video}_{frame:02}.png", shape.name());
                    DepthFrame::from_millimetres(w as u32, h as u32, mm).unwrap().save_png(&dir.join(&name)).unwrap();
                    m.records.push(Record {
                        image: name.into(),
                        mask: None,
                        shape,
                        instance,
                        video: Some(video),
                        frame: Some(frame),
                        configuration: None,
                        weight: None,
                    });
                }
            }
            for c in 1..=2u8 {
                for j in 0..3 {
                    let mut mm = vec![3000u16; w * h];
                    // Configuration 1 hangs left, 2 hangs right; shapes differ in width.
                    let x0 = if c == 1 { 4 } else { 26 } + j;
                    for y in 4..44 {
                        for x in x0..x0 + 6 + 2 * k {
                            mm[y * w + x.min(w - 1)] = 1000;
                        }
                    }
                    let name = format!("kc/{}_{instance}_{c}_{j}.png", shape.name());
                    DepthFrame::from_millimetres(w as u32, h as u32, mm).unwrap().save_png(&dir.join(&name)).unwrap();
                    m.records.push(Record::still(name, shape, instance, Configuration::new(c)));
                }
            }
        }
    }
    m.save(dir).unwrap();
}

#[cfg(not(feature = "torch"))]
#[test]
fn training_needs_the_torch_feature() {
    let dir = tempfile::tempdir().unwrap();
    let o = drape(&["perception", "train", "garnet", "--data", dir.path().to_str().unwrap(), "--out", "x"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("--features torch"), "{}", text(&o).1);
}

#[cfg(feature = "torch")]
#[test]
fn train_info_and_eval_tiny_networks() {
    let data = tempfile::tempdir().unwrap();
    dataset(data.path());
    let d = data.path().to_str().unwrap();
    let models = tempfile::tempdir().unwrap();
    let g = models.path().join("garnet");
    let tiny = [
        "--width",
        "4",
        "--input-size",
        "32",
        "--head",
        "32",
        "--shape-embedding",
        "8",
        "--band",
        "500:1500",
        "--batch-size",
        "16",
    ];

    let mut args = vec![
        "--format",
        "json",
        "perception",
        "train",
        "garnet",
        "--data",
        d,
        "--out",
        g.to_str().unwrap(),
        "--epochs",
        "4",
        "--holdout",
        "4",
    ];
    args.extend(tiny);
    let o = drape(&args);
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["records"], 5 * 3 * 22);
    let losses: Vec<f64> = v["epoch_losses"].as_array().unwrap().iter().map(|l| l.as_f64().unwrap()).collect();
    assert!(losses.last().unwrap() < &losses[0], "{losses:?}");

    let o = drape(&["perception", "info", g.to_str().unwrap()]);
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(
        out.contains("GarNet")
            && out.contains("jeans shirt sweater towel tshirt")
            && out.contains("instances [1, 2, 3]"),
        "{out}"
    );

    // The trained model on the unseen instance 4.
    let plot = models.path().join("gsm.svg");
    let o = drape(&[
        "perception",
        "eval",
        "garnet",
        "--data",
        d,
        "--model",
        g.to_str().unwrap(),
        "--folds",
        "4",
        "--plot",
        plot.to_str().unwrap(),
    ]);
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(out.contains("5 videos") && out.contains("mean frames to decision") && out.contains("confusion"), "{out}");
    assert!(std::fs::read_to_string(&plot).unwrap().contains("<path"));

    // Cross-validation over two folds, JSON.
    let mut args =
        vec!["--format", "json", "perception", "eval", "garnet", "--data", d, "--folds", "1,2", "--epochs", "2"];
    args.extend(tiny);
    let o = drape(&args);
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["summary"]["scores"]["items"], 10);
    assert_eq!(v["summary"]["per_fold"].as_array().unwrap().len(), 2);

    // KCNet: train with a holdout, evaluate on it.
    let k = models.path().join("kcnet");
    let mut args = vec![
        "perception",
        "train",
        "kcnet",
        "--data",
        d,
        "--out",
        k.to_str().unwrap(),
        "--epochs",
        "6",
        "--holdout",
        "4",
    ];
    args.extend(tiny);
    let o = drape(&args);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o).1);
    let o = drape(&[
        "--format",
        "json",
        "perception",
        "eval",
        "kcnet",
        "--data",
        d,
        "--model",
        k.to_str().unwrap(),
        "--folds",
        "4",
    ]);
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["summary"]["restricted"]["items"], 5 * 2 * 3);
    assert!(
        v["summary"]["restricted"]["accuracy"].as_f64().unwrap()
            >= v["summary"]["unrestricted"]["accuracy"].as_f64().unwrap()
    );
    // A mirror partner's answer counts as the same hang: never less than the exact answers.
    assert!(
        v["mirror_group_accuracy"].as_f64().unwrap() >= v["summary"]["restricted"]["accuracy"].as_f64().unwrap(),
        "{out}"
    );

    // A corrupted model is a clear error, not a crash.
    std::fs::write(g.join("model.safetensors"), b"garbage").unwrap();
    let o = drape(&["perception", "info", g.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("truncated"), "{}", text(&o).1);
    let o = drape(&["perception", "train", "garnet", "--data", d, "--out", "x", "--input-size", "33"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("multiple of 32"), "{}", text(&o).1);
}

/// Fine-tune cloud records of sheets hanging from their top-left corner in front of the camera,
/// as `drape sim run --clouds` writes them: `garments` sheets of distinct sizes, one pick each.
#[cfg(feature = "torch")]
fn corner_clouds(dir: &Path, garments: usize) {
    use drape_core::Arm;
    use drape_runtime::backend::GarmentTruth;
    use drape_runtime::finetune::FineTuneCloud;
    for g in 0..garments {
        let (w, h) = (0.30 + 0.01 * g as f64, 0.40 + 0.005 * g as f64);
        let (mut vertices, mut flat) = (Vec::new(), Vec::new());
        for i in 0..=30 {
            for j in 0..=30 {
                let (u, v) = (w * i as f64 / 30.0, h * j as f64 / 30.0);
                flat.push([u, v]);
                vertices.push([0.6 + 0.01 * (v * 9.0).sin(), u - w / 2.0, 1.0 - v]);
            }
        }
        let record = FineTuneCloud {
            step: 7,
            slot: 1,
            arm: Arm::Right,
            feature: "corner".into(),
            designed: [0.6, 0.0, 1.0 - h / 2.0],
            search: [0.3, 0.3, 0.3],
            holder: Some([0.6, -w / 2.0, 1.0]),
            // The rule's pick: the middle of the bottom edge, no corner.
            picked: [0.6, 0.0, 1.0 - h],
            other_corner: None,
            garment: vertices.clone(),
            truth: Some(GarmentTruth { vertices, flat, flat_size: [w, h] }),
        };
        record.write_into(&dir.join(format!("towel-1-random{g}-s1.clouds"))).unwrap();
    }
}

#[cfg(feature = "torch")]
#[test]
fn train_corner_trains_tests_on_unseen_garments_and_refuses_bad_records() {
    let clouds = tempfile::tempdir().unwrap();
    corner_clouds(clouds.path(), 10);
    let out = tempfile::tempdir().unwrap();
    let model = out.path().join("corner");
    let c = clouds.path().to_str().unwrap();
    let o = drape(&[
        "perception",
        "train-corner",
        c,
        "--out",
        model.to_str().unwrap(),
        "--epochs",
        "3",
        "--format",
        "json",
    ]);
    let (stdout, stderr) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    // Ten garments, every fifth held out: two test picks, eight to train on.
    assert_eq!((v["records"].as_u64(), v["holder_off_corner"].as_u64()), (Some(10), Some(0)));
    let t = &v["training"];
    assert_eq!((t["train_samples"].as_u64(), t["test_samples"].as_u64()), (Some(8), Some(2)));
    assert_eq!((t["rule_test_hits"].as_u64(), t["test_ceiling"].as_u64()), (Some(0), Some(2)));
    // Three epochs for each of the ensemble's members.
    let members = drape_perception::corner::MEMBERS;
    assert_eq!(t["epoch_losses"].as_array().unwrap().len(), 3 * members);
    // The folder loads on tract, as a run would load it.
    drape_perception::corner::OnnxCornerNet::load(&model).unwrap();
    // Human output says what it measured.
    let o = drape(&["perception", "train-corner", c, "--out", model.to_str().unwrap(), "--epochs", "1"]);
    let (stdout, stderr) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{stderr}");
    assert!(stdout.contains("tested on the 2 picks of garments it never saw"), "{stdout}");
    // A record that is not one: exit 2, the file named.
    let bad = clouds.path().join("towel-1-random0-s1.clouds").join("step-009.json");
    std::fs::write(&bad, "{\"step\": 9").unwrap();
    let o = drape(&["perception", "train-corner", c, "--out", model.to_str().unwrap(), "--format", "json"]);
    let (stdout, _) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{stdout}");
    assert!(stdout.contains("step-009.json") && stdout.contains("not a fine-tune cloud record"), "{stdout}");
    // A folder with no corner pick: exit 2, saying what it found.
    let empty = tempfile::tempdir().unwrap();
    let o = drape(&["perception", "train-corner", empty.path().to_str().unwrap(), "--out", "x"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("no corner pick"), "{}", text(&o).1);
}

#[cfg(not(feature = "torch"))]
#[test]
fn corner_training_needs_the_torch_feature() {
    let o = drape(&["perception", "train-corner", ".", "--out", "x"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("--features torch"), "{}", text(&o).1);
}
