//! Inference latency per 256x256 depth frame on the CPU (2 threads by default): GarNet alone,
//! KCNet alone, both, for several inference paths, with the thesis's sizes (ResNet18 width 64,
//! 32,768 features), tch (libtorch) and tract (pure Rust, what the build without libtorch runs)
//! side by side, and the shipped models/ on both. Variants are timed round-robin, so that load from other processes hits them
//! alike; prints the median and the minimum of each. Run with
//! `cargo bench -p drape-perception-tch --features torch --bench latency`
//! (`DRAPE_BENCH_THREADS`, `DRAPE_BENCH_RUNS` override threads and runs).

use std::time::Instant;

use drape_perception::card::{Architecture, GarNetTarget, Network};
use drape_perception::onnx::{OnnxGarNet, OnnxKcNet};
use drape_perception::preprocess::{DepthBand, DepthFrame, Preprocess};
use drape_perception_tch::model::{GarNetModel, KcNetModel, new_card};
use drape_perception_tch::nets::{FoldedBackbone, GarNet, KcNet, one_hot};
use tch::{Device, Kind, Tensor, nn};

fn stats(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[v.len() / 2], v[0])
}

type Job<'a> = Box<dyn FnMut() + 'a>;

fn main() {
    let threads: i32 = std::env::var("DRAPE_BENCH_THREADS").ok().and_then(|v| v.parse().ok()).unwrap_or(2);
    let runs: usize = std::env::var("DRAPE_BENCH_RUNS").ok().and_then(|v| v.parse().ok()).unwrap_or(31);
    tch::set_num_threads(threads);
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("libtorch threads {threads}, {runs} runs per figure, load average at start: {}", load.trim());
    let arch = Architecture::THESIS;
    tch::manual_seed(0);
    let gvs = nn::VarStore::new(Device::Cpu);
    let garnet = GarNet::new(&gvs.root(), &arch);
    let kvs = nn::VarStore::new(Device::Cpu);
    let kcnet = KcNet::new(&kvs.root(), &arch);
    // Running statistics from a few training-mode passes, so folding is not a no-op.
    for _ in 0..2 {
        let x = Tensor::rand([4, 1, 256, 256], (Kind::Float, Device::Cpu));
        let _ = garnet.forward_t(&x, true);
        let _ = kcnet.forward_t(&x, &one_hot(&[0, 1, 2, 3], Device::Cpu), true);
    }
    let x = Tensor::rand([1, 1, 256, 256], (Kind::Float, Device::Cpu));
    let oh = one_hot(&[3], Device::Cpu);
    let gf = FoldedBackbone::new(&garnet.backbone);
    let kf = FoldedBackbone::new(&kcnet.backbone);
    let folded = [
        ("no_grad, batch norm folded", gf.to_kind(Kind::Float), kf.to_kind(Kind::Float)),
        ("no_grad, folded, channels-last", gf.channels_last(), kf.channels_last()),
        ("no_grad, folded, bfloat16", gf.to_kind(Kind::BFloat16), kf.to_kind(Kind::BFloat16)),
        (
            "no_grad, folded, bfloat16, channels-last",
            gf.channels_last().to_kind(Kind::BFloat16),
            kf.channels_last().to_kind(Kind::BFloat16),
        ),
    ];

    // The public model API end to end, on a 640x480 16-bit frame.
    let mut p = Preprocess::new(256);
    p.segmentation.band = Some(DepthBand { near: 500.0, far: 1500.0 });
    let mut mm = vec![2500u16; 640 * 480];
    for y in 100..400 {
        for x in 250..420 {
            mm[y * 640 + x] = 900 + ((x * 7 + y * 3) % 200) as u16;
        }
    }
    let frame = DepthFrame::from_millimetres(640, 480, mm).unwrap();
    let input = p.apply(&frame, None).unwrap();

    // Separate networks (same sizes) for the model API rows.
    let gvs2 = nn::VarStore::new(Device::Cpu);
    let gnet2 = GarNet::new(&gvs2.root(), &arch);
    let mut gm =
        GarNetModel::from_trained(gvs2, gnet2, new_card(Network::GarNet { target: GarNetTarget::Shape }, arch, p));
    let kvs2 = nn::VarStore::new(Device::Cpu);
    let knet2 = KcNet::new(&kvs2.root(), &arch);
    let mut km = KcNetModel::from_trained(kvs2, knet2, new_card(Network::KcNet, arch, p));
    let gvs3 = nn::VarStore::new(Device::Cpu);
    let gnet3 = GarNet::new(&gvs3.root(), &arch);
    let mut gm16 =
        GarNetModel::from_trained(gvs3, gnet3, new_card(Network::GarNet { target: GarNetTarget::Shape }, arch, p));
    let kvs3 = nn::VarStore::new(Device::Cpu);
    let knet3 = KcNet::new(&kvs3.root(), &arch);
    let mut km16 = KcNetModel::from_trained(kvs3, knet3, new_card(Network::KcNet, arch, p));
    gm16.set_inference(Kind::BFloat16, true);
    km16.set_inference(Kind::BFloat16, true);

    let saved = tempfile::tempdir().unwrap();
    let (gdir, kdir) = (saved.path().join("garnet"), saved.path().join("kcnet"));
    gm.save(&gdir).unwrap();
    km.save(&kdir).unwrap();
    let onnx_garnet = &OnnxGarNet::load(&gdir).unwrap();
    let onnx_kcnet = &OnnxKcNet::load(&kdir).unwrap();

    // The shipped models (models/, what `drape run --perception models` loads): tch and tract.
    let models = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models");
    let shipped = (
        GarNetModel::load(&models.join("garnet"), Device::Cpu).unwrap(),
        KcNetModel::load(&models.join("kcnet"), Device::Cpu).unwrap(),
        OnnxGarNet::load(&models.join("garnet")).unwrap(),
        OnnxKcNet::load(&models.join("kcnet")).unwrap(),
    );
    let small = shipped.2.card().preprocess.apply(&frame, None).unwrap();

    let mut rows: Vec<(String, [Job; 3])> = Vec::new();
    {
        let (sg, sk, og, ok, small) = (&shipped.0, &shipped.1, &shipped.2, &shipped.3, &small);
        let side = og.card().architecture.input_size;
        rows.push((
            format!("shipped models ({side}x{side}), tch"),
            [
                Box::new(move || drop(sg.embed(&[small]).unwrap())),
                Box::new(move || drop(sk.classify(small, drape_core::Shape::Towel, true).unwrap())),
                Box::new(move || {
                    drop(sg.embed(&[small]).unwrap());
                    drop(sk.classify(small, drape_core::Shape::Towel, true).unwrap());
                }),
            ],
        ));
        rows.push((
            format!("shipped models ({side}x{side}), tract"),
            [
                Box::new(move || {
                    std::hint::black_box(og.embed(small).unwrap());
                }),
                Box::new(move || drop(ok.classify(small, drape_core::Shape::Towel, true).unwrap())),
                Box::new(move || {
                    std::hint::black_box(og.embed(small).unwrap());
                    drop(ok.classify(small, drape_core::Shape::Towel, true).unwrap());
                }),
            ],
        ));
    }
    rows.push((
        "eval mode, autograd on".into(),
        [
            Box::new(|| drop(garnet.forward_t(&x, false))),
            Box::new(|| drop(kcnet.forward_t(&x, &oh, false))),
            Box::new(|| {
                drop(garnet.forward_t(&x, false));
                drop(kcnet.forward_t(&x, &oh, false));
            }),
        ],
    ));
    rows.push((
        "eval mode, no_grad".into(),
        [
            Box::new(|| tch::no_grad(|| drop(garnet.forward_t(&x, false)))),
            Box::new(|| tch::no_grad(|| drop(kcnet.forward_t(&x, &oh, false)))),
            Box::new(|| {
                tch::no_grad(|| {
                    drop(garnet.forward_t(&x, false));
                    drop(kcnet.forward_t(&x, &oh, false));
                })
            }),
        ],
    ));
    for (name, g, k) in &folded {
        let (garnet, kcnet, x, oh) = (&garnet, &kcnet, &x, &oh);
        rows.push((
            name.to_string(),
            [
                Box::new(move || tch::no_grad(|| drop(garnet.head(&g.forward(x))))),
                Box::new(move || tch::no_grad(|| drop(kcnet.head(&k.forward(x), oh)))),
                Box::new(move || {
                    tch::no_grad(|| {
                        drop(garnet.head(&g.forward(x)));
                        drop(kcnet.head(&k.forward(x), oh));
                    })
                }),
            ],
        ));
    }
    {
        let (gm, km, input, p, frame) = (&gm, &km, &input, &p, &frame);
        rows.push((
            "model API (both: + preprocessing 640x480)".into(),
            [
                Box::new(move || drop(gm.embed(&[input]).unwrap())),
                Box::new(move || drop(km.classify(input, drape_core::Shape::Towel, true).unwrap())),
                Box::new(move || {
                    let input = p.apply(frame, None).unwrap();
                    drop(gm.embed(&[&input]).unwrap());
                    drop(km.classify(&input, drape_core::Shape::Towel, true).unwrap());
                }),
            ],
        ));
        let (gm16, km16) = (&gm16, &km16);
        rows.push((
            "model API, bfloat16 + channels-last".into(),
            [
                Box::new(move || drop(gm16.embed(&[input]).unwrap())),
                Box::new(move || drop(km16.classify(input, drape_core::Shape::Towel, true).unwrap())),
                Box::new(move || {
                    let input = p.apply(frame, None).unwrap();
                    drop(gm16.embed(&[&input]).unwrap());
                    drop(km16.classify(&input, drape_core::Shape::Towel, true).unwrap());
                }),
            ],
        ));
        // The pure-Rust path of the build without libtorch (`drape_perception::onnx`, tract on
        // one thread): the same weights, saved and loaded as a model folder.
        let (og, ok) = (onnx_garnet, onnx_kcnet);
        rows.push((
            "tract (pure Rust, 1 thread), model API".into(),
            [
                Box::new(move || {
                    std::hint::black_box(og.embed(input).unwrap());
                }),
                Box::new(move || drop(ok.classify(input, drape_core::Shape::Towel, true).unwrap())),
                Box::new(move || {
                    let input = p.apply(frame, None).unwrap();
                    std::hint::black_box(og.embed(&input).unwrap());
                    drop(ok.classify(&input, drape_core::Shape::Towel, true).unwrap());
                }),
            ],
        ));
        rows.push((
            "preprocess 640x480 16-bit -> 256x256 alone".into(),
            [Box::new(move || drop(p.apply(frame, None).unwrap())), Box::new(|| ()), Box::new(|| ())],
        ));
    }

    // Warm up every job (oneDNN builds its kernels on first use), then time round-robin.
    for (_, jobs) in rows.iter_mut() {
        for j in jobs.iter_mut() {
            for _ in 0..3 {
                j();
            }
        }
    }
    let mut times = vec![[Vec::new(), Vec::new(), Vec::new()]; rows.len()];
    for _ in 0..runs {
        for (r, (_, jobs)) in rows.iter_mut().enumerate() {
            for (c, j) in jobs.iter_mut().enumerate() {
                let t = Instant::now();
                j();
                times[r][c].push(t.elapsed().as_secs_f64() * 1e3);
            }
        }
    }
    println!("{:<44} {:>17} {:>17} {:>17}", "median (min) per frame", "GarNet", "KCNet", "both");
    for ((name, _), t) in rows.iter().zip(times) {
        let cell = |v: Vec<f64>| {
            let (m, lo) = stats(v);
            format!("{m:7.1} ({lo:5.1}) ms")
        };
        let [a, b, c] = t;
        println!("{name:<44} {:>17} {:>17} {:>17}", cell(a), cell(b), cell(c));
    }
    // Precision cost of bfloat16: GSM point and KCNet log-probabilities against float32.
    let (g32, k32) =
        tch::no_grad(|| (garnet.head(&folded[0].1.forward(&x)), kcnet.head(&folded[0].2.forward(&x), &oh)));
    let (g16, k16) =
        tch::no_grad(|| (garnet.head(&folded[3].1.forward(&x)), kcnet.head(&folded[3].2.forward(&x), &oh)));
    let rel =
        |a: &Tensor, b: &Tensor| (a - b).abs().max().double_value(&[]) / b.abs().max().double_value(&[]).max(1e-12);
    println!(
        "bfloat16 vs float32 (random weights): GSM point off by {:.2}% of its size, KCNet log-probs by {:.2}%, same argmax: {}",
        100.0 * rel(&g16, &g32),
        100.0 * rel(&k16, &k32),
        k16.argmax(-1, false).int64_value(&[0]) == k32.argmax(-1, false).int64_value(&[0])
    );
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("load average at end: {}", load.trim());
}
