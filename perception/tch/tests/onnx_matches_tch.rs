//! The pure-Rust inference path (ONNX graph on tract) gives tch's outputs, within 1e-4, for the
//! same saved model folder: GarNet and KCNet, with non-trivial batch-norm statistics, on random
//! inputs.
#![cfg(feature = "torch")]

use drape_core::Shape;
use drape_perception::card::{Architecture, GarNetTarget, Network};
use drape_perception::onnx::{OnnxGarNet, OnnxKcNet};
use drape_perception::preprocess::{Normalisation, Preprocess};
use drape_perception_tch::model::{GarNetModel, KcNetModel, new_card};
use drape_perception_tch::nets::{GarNet, KcNet};
use tch::{Device, Kind, Tensor, nn};

fn arch() -> Architecture {
    Architecture { width: 4, input_size: 64, head: 16, shape_embedding: 8 }
}

fn preprocess() -> Preprocess {
    let mut p = Preprocess::new(64);
    p.normalisation = Normalisation { mean: 0.01, std: 0.05 };
    p
}

/// Random images and the same as flat `f32` rows.
fn images(seed: i64) -> (Tensor, Vec<Vec<f32>>) {
    tch::manual_seed(seed);
    let x = Tensor::randn([4, 1, 64, 64], (Kind::Float, Device::Cpu));
    let rows = (0..4).map(|i| Vec::<f32>::try_from(x.get(i).flatten(0, -1)).unwrap()).collect();
    (x, rows)
}

fn max_abs(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

#[test]
fn garnet_on_tract_matches_tch() {
    let dir = tempfile::tempdir().unwrap();
    tch::manual_seed(21);
    let vs = nn::VarStore::new(Device::Cpu);
    let net = GarNet::new(&vs.root(), &arch());
    // Training-mode passes move the batch-norm statistics off their initial 0 and 1.
    for _ in 0..3 {
        let _ = net.forward_t(&(Tensor::randn([8, 1, 64, 64], (Kind::Float, Device::Cpu)) * 2.0 + 0.5), true);
    }
    let mut m = GarNetModel::from_trained(
        vs,
        net,
        new_card(Network::GarNet { target: GarNetTarget::Shape }, arch(), preprocess()),
    );
    m.save(dir.path()).unwrap();
    let (x, rows) = images(3);
    let want: Vec<f32> = Vec::try_from(m.forward(&x).unwrap().flatten(0, -1)).unwrap();
    let onnx = OnnxGarNet::load(dir.path()).unwrap();
    for (i, row) in rows.iter().enumerate() {
        let got = onnx.embed(row).unwrap();
        let got = [got[0] as f32, got[1] as f32];
        let d = max_abs(&got, &want[2 * i..2 * i + 2]);
        assert!(d < 1e-4, "image {i}: tract {got:?} vs tch {:?} ({d})", &want[2 * i..2 * i + 2]);
    }
}

#[test]
fn kcnet_on_tract_matches_tch() {
    let dir = tempfile::tempdir().unwrap();
    tch::manual_seed(22);
    let vs = nn::VarStore::new(Device::Cpu);
    let net = KcNet::new(&vs.root(), &arch());
    for _ in 0..3 {
        let oh = drape_perception_tch::nets::one_hot(&[0, 1, 2, 3, 4, 0, 1, 2], Device::Cpu);
        let _ = net.forward_t(&(Tensor::randn([8, 1, 64, 64], (Kind::Float, Device::Cpu)) * 2.0 - 0.3), &oh, true);
    }
    let mut m = KcNetModel::from_trained(vs, net, new_card(Network::KcNet, arch(), preprocess()));
    m.save(dir.path()).unwrap();
    let (x, rows) = images(4);
    let shapes = [Shape::Jeans, Shape::Shirt, Shape::Towel, Shape::Tshirt];
    let idx: Vec<usize> = shapes.iter().map(|s| s.index()).collect();
    let want = m.forward(&x, &idx).unwrap();
    let onnx = OnnxKcNet::load(dir.path()).unwrap();
    for (i, row) in rows.iter().enumerate() {
        let w: Vec<f32> = Vec::try_from(want.get(i as i64)).unwrap();
        let got = onnx.log_probs(row, shapes[i]).unwrap();
        let d = max_abs(&got, &w);
        assert!(d < 1e-4, "image {i}: largest log-probability difference {d}");
        let a = onnx.classify(row, shapes[i], true).unwrap();
        let b = m.classify(row, shapes[i], true).unwrap();
        assert_eq!(a.id, b.id);
        assert!((a.probability - b.probability).abs() < 1e-4);
    }
    // A KCNet folder is not a GarNet.
    let e = OnnxGarNet::load(dir.path()).unwrap_err().to_string();
    assert!(e.contains("KcNet model"), "{e}");
}
