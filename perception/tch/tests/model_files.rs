//! Model files: save/load round trips, refusal of wrong, truncated and mismatched files, and
//! TorchScript modules written by the installed PyTorch loaded with identical outputs.
#![cfg(feature = "torch")]

use std::path::{Path, PathBuf};
use std::process::Command;

use drape_core::Shape;
use drape_perception::card::{Architecture, GarNetTarget, ModelCard, Network, SAFETENSORS_FILE};
use drape_perception::gsm::{DecisionRule, GsmRegions};
use drape_perception::preprocess::{Normalisation, Preprocess};
use drape_perception_tch::model::{GarNetModel, KcNetModel, install_torchscript, new_card};
use drape_perception_tch::nets::{GarNet, KcNet};
use tch::{Device, Kind, Tensor, nn};

fn tiny() -> Architecture {
    Architecture { width: 4, input_size: 64, head: 16, shape_embedding: 8 }
}

fn preprocess() -> Preprocess {
    let mut p = Preprocess::new(64);
    p.normalisation = Normalisation { mean: 0.01, std: 0.05 };
    p
}

fn regions() -> GsmRegions {
    let sets: Vec<Vec<[f64; 2]>> = (0..5)
        .map(|k| {
            (0..30).map(|i| [k as f64 * 2.0 + (i as f64 * 0.9).sin() * 0.3, (i as f64 * 1.7).cos() * 0.3]).collect()
        })
        .collect();
    GsmRegions::fit(DecisionRule::default(), Shape::ALL.iter().map(|s| s.name().to_string()).collect(), &sets).unwrap()
}

fn trained_garnet() -> GarNetModel {
    tch::manual_seed(11);
    let vs = nn::VarStore::new(Device::Cpu);
    let net = GarNet::new(&vs.root(), &tiny());
    // Non-trivial batch-norm statistics.
    let _ = net.forward_t(&(Tensor::rand([6, 1, 64, 64], (Kind::Float, Device::Cpu)) * 3.0), true);
    let mut card = new_card(Network::GarNet { target: GarNetTarget::Shape }, tiny(), preprocess());
    card.gsm = Some(regions());
    GarNetModel::from_trained(vs, net, card)
}

/// Drawn from libtorch's one global generator, which the other tests (threads) reseed: draw it
/// once per test and reuse it.
fn input() -> Tensor {
    tch::manual_seed(5);
    Tensor::rand([3, 1, 64, 64], (Kind::Float, Device::Cpu))
}

fn max_diff(a: &Tensor, b: &Tensor) -> f64 {
    (a - b).abs().max().double_value(&[])
}

#[test]
fn garnet_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let mut m = trained_garnet();
    let x = input();
    let want = m.forward(&x).unwrap();
    // The folded inference path equals the plain eval-mode network.
    let (net, _) = m.native().unwrap();
    let plain = tch::no_grad(|| net.forward_t(&x, false));
    assert!(max_diff(&want, &plain) < 1e-4, "{}", max_diff(&want, &plain));
    let card = m.save(dir.path()).unwrap().clone();
    assert!(card.weights.sha256.len() == 64 && card.weights.bytes > 0);
    let mut back = GarNetModel::load(dir.path(), Device::Cpu).unwrap();
    assert_eq!(back.card(), &card);
    assert_eq!(max_diff(&want, &back.forward(&x).unwrap()), 0.0);
    // bfloat16 + channels-last inference stays close; float32 again is exact.
    back.set_inference(Kind::BFloat16, true);
    let scale = want.abs().max().double_value(&[]);
    assert!(max_diff(&want, &back.forward(&x).unwrap()) < 0.05 * scale.max(1e-6));
    back.set_inference(Kind::Float, false);
    assert_eq!(max_diff(&want, &back.forward(&x).unwrap()), 0.0);
    // Continuous perception comes with the card's regions.
    let mut seen = back.perception().unwrap();
    for _ in 0..25 {
        seen.feed_point([4.0, 0.0]).unwrap();
    }
    assert_eq!(seen.finish().class(), Some(2));
}

#[test]
fn kcnet_round_trip_and_restriction() {
    let dir = tempfile::tempdir().unwrap();
    tch::manual_seed(2);
    let vs = nn::VarStore::new(Device::Cpu);
    let net = KcNet::new(&vs.root(), &tiny());
    let mut m = KcNetModel::from_trained(vs, net, new_card(Network::KcNet, tiny(), preprocess()));
    let x = input();
    let want = m.forward(&x, &[0, 3, 4]).unwrap();
    m.save(dir.path()).unwrap();
    let back = KcNetModel::load(dir.path(), Device::Cpu).unwrap();
    assert_eq!(max_diff(&want, &back.forward(&x, &[0, 3, 4]).unwrap()), 0.0);
    let img: Vec<f32> = Vec::try_from(x.get(0).flatten(0, -1)).unwrap();
    for shape in Shape::ALL {
        let r = back.classify(&img, shape, true).unwrap();
        assert_eq!(r.id.shape, shape, "restricted answers stay in the shape");
        assert!(r.probability > 0.0 && r.probability <= 1.0);
        assert_eq!(r.log_probs.len(), 50);
    }
    let u = back.classify(&img, Shape::Towel, false).unwrap();
    let best = u.log_probs.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap().0;
    assert_eq!(u.id.class_index(), best);
    // A KCNet folder is not a GarNet.
    let e = GarNetModel::load(dir.path(), Device::Cpu).unwrap_err().to_string();
    assert!(e.contains("KcNet model"), "{e}");
}

#[test]
fn wrong_truncated_and_mismatched_files_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let mut m = trained_garnet();
    m.save(dir.path()).unwrap();
    let weights = dir.path().join(SAFETENSORS_FILE);
    let bytes = std::fs::read(&weights).unwrap();

    // Truncated.
    std::fs::write(&weights, &bytes[..bytes.len() / 2]).unwrap();
    let e = GarNetModel::load(dir.path(), Device::Cpu).unwrap_err().to_string();
    assert!(e.contains("truncated"), "{e}");

    // Same size, different bytes.
    let mut flipped = bytes.clone();
    let last = flipped.len() - 1;
    flipped[last] ^= 0x55;
    std::fs::write(&weights, &flipped).unwrap();
    let e = GarNetModel::load(dir.path(), Device::Cpu).unwrap_err().to_string();
    assert!(e.contains("different models"), "{e}");

    // A card that lies about the architecture (and re-stamped hash): shapes disagree.
    std::fs::write(&weights, &bytes).unwrap();
    let mut card = ModelCard::load(dir.path()).unwrap();
    card.architecture.width = 8;
    card.save(dir.path()).unwrap();
    let e = GarNetModel::load(dir.path(), Device::Cpu).unwrap_err().to_string();
    assert!(e.contains("has shape") && e.contains("card and weights disagree"), "{e}");

    // Weights of another network under a GarNet card.
    let kdir = tempfile::tempdir().unwrap();
    let vs = nn::VarStore::new(Device::Cpu);
    let net = KcNet::new(&vs.root(), &tiny());
    let mut k = KcNetModel::from_trained(vs, net, new_card(Network::KcNet, tiny(), preprocess()));
    let kcard = k.save(kdir.path()).unwrap().clone();
    std::fs::copy(kdir.path().join(SAFETENSORS_FILE), &weights).unwrap();
    let mut card = ModelCard::load(dir.path()).unwrap();
    card.architecture = tiny();
    card.weights = kcard.weights.clone();
    card.save(dir.path()).unwrap();
    let e = GarNetModel::load(dir.path(), Device::Cpu).unwrap_err().to_string();
    assert!(e.contains("missing") && e.contains("another network"), "{e}");

    // Not safetensors at all (hash re-stamped so the format check is what fails).
    std::fs::write(&weights, b"this is not a tensor file").unwrap();
    card.weights.bytes = 25;
    card.weights.sha256 = drape_core::sha256_hex(b"this is not a tensor file");
    card.save(dir.path()).unwrap();
    let e = GarNetModel::load(dir.path(), Device::Cpu).unwrap_err().to_string();
    assert!(e.contains("not readable as safetensors"), "{e}");

    // No card.
    let empty = tempfile::tempdir().unwrap();
    let e = GarNetModel::load(empty.path(), Device::Cpu).unwrap_err().to_string();
    assert!(e.contains("card.ron"), "{e}");
}

fn python() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("DRAPE_PYTHON") {
        return Some(p.into());
    }
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv-torch/bin/python");
    p.exists().then_some(p)
}

fn read_f32(path: &Path, shape: &[i64]) -> Tensor {
    let bytes = std::fs::read(path).unwrap();
    let v: Vec<f32> = bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    Tensor::from_slice(&v).view(shape)
}

/// Copies a PyTorch state_dict (same names as drape's) into a native network's variables.
fn load_state_dict(vs: &nn::VarStore, file: &Path) {
    let state: std::collections::HashMap<String, Tensor> = Tensor::loadz_multi(file).unwrap().into_iter().collect();
    let mut vars = vs.variables();
    for (name, var) in vars.iter_mut() {
        let src = state.get(name).unwrap_or_else(|| panic!("{name} not in the PyTorch state_dict"));
        tch::no_grad(|| var.copy_(src));
    }
}

#[test]
fn torchscript_from_pytorch_gives_the_same_outputs() {
    let Some(py) = python() else {
        println!("skipped: .venv-torch not found (scripts/setup.d/torch.sh creates it)");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/torchscript_reference.py");
    let a = tiny();
    let out = Command::new(&py)
        .arg(&script)
        .arg(dir.path())
        .args([a.width, a.input_size as i64, a.head, a.shape_embedding].map(|v| v.to_string()))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = a.input_size as i64;
    let x = read_f32(&dir.path().join("input.bin"), &[2, 1, s, s]);
    let oh = read_f32(&dir.path().join("onehot.bin"), &[2, 5]);

    // GarNet: TorchScript module with a drape card.
    let want = read_f32(&dir.path().join("garnet_out.bin"), &[2, 2]);
    let gdir = dir.path().join("garnet-model");
    let mut card = new_card(Network::GarNet { target: GarNetTarget::Shape }, a, preprocess());
    card.gsm = Some(regions());
    install_torchscript(&dir.path().join("garnet.pt"), card, &gdir).unwrap();
    let g = GarNetModel::load(&gdir, Device::Cpu).unwrap();
    let got = g.forward(&x).unwrap();
    assert!(max_diff(&got, &want) < 1e-5, "TorchScript GarNet differs from PyTorch by {}", max_diff(&got, &want));
    // The same weights in drape's own network: the architectures agree.
    let vs = nn::VarStore::new(Device::Cpu);
    let net = GarNet::new(&vs.root(), &a);
    load_state_dict(&vs, &dir.path().join("garnet_state.pt"));
    let native = tch::no_grad(|| net.forward_t(&x, false));
    assert!(max_diff(&native, &want) < 1e-4, "native GarNet differs from PyTorch by {}", max_diff(&native, &want));

    // KCNet.
    let want = read_f32(&dir.path().join("kcnet_out.bin"), &[2, 50]);
    let kdir = dir.path().join("kcnet-model");
    install_torchscript(&dir.path().join("kcnet.pt"), new_card(Network::KcNet, a, preprocess()), &kdir).unwrap();
    let k = KcNetModel::load(&kdir, Device::Cpu).unwrap();
    let got = k.forward(&x, &[1, 3]).unwrap();
    assert!(max_diff(&got, &want) < 1e-5, "TorchScript KCNet differs by {}", max_diff(&got, &want));
    let vs = nn::VarStore::new(Device::Cpu);
    let net = KcNet::new(&vs.root(), &a);
    load_state_dict(&vs, &dir.path().join("kcnet_state.pt"));
    let native = tch::no_grad(|| net.forward_t(&x, &oh, false));
    assert!(max_diff(&native, &want) < 1e-4, "native KCNet differs by {}", max_diff(&native, &want));

    // A card whose input size differs from what the module takes is refused when loading.
    let bad = dir.path().join("bad-model");
    let mut card = new_card(
        Network::GarNet { target: GarNetTarget::Shape },
        Architecture { input_size: 96, ..a },
        Preprocess { input_size: 96, ..preprocess() },
    );
    card.gsm = Some(regions());
    let e = install_torchscript(&dir.path().join("garnet.pt"), card, &bad).unwrap_err().to_string();
    assert!(e.contains("does not run on a 1x1x96x96 input"), "{e}");
}
