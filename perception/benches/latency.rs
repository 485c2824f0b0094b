//! Inference latency per 256x256 depth frame on the CPU (2 threads): GarNet alone, KCNet alone,
//! both, for several inference paths. Prints medians; run with
//! `cargo bench -p drape-perception --features torch --bench latency`.

use std::time::Instant;

use drape_perception::card::{Architecture, GarNetTarget, Network};
use drape_perception::model::{GarNetModel, KcNetModel, new_card};
use drape_perception::nets::{FoldedBackbone, GarNet, KcNet, one_hot};
use drape_perception::preprocess::{DepthBand, DepthFrame, Preprocess};
use tch::{Device, Kind, Tensor, nn};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn time(runs: usize, mut f: impl FnMut()) -> f64 {
    for _ in 0..3 {
        f();
    }
    median(
        (0..runs)
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect(),
    )
}

/// NCHW shape, NHWC memory: libtorch's "channels last" layout.
fn channels_last(t: &Tensor) -> Tensor {
    t.permute([0, 2, 3, 1]).contiguous().permute([0, 3, 1, 2])
}

fn main() {
    let threads: i32 = std::env::var("DRAPE_BENCH_THREADS").ok().and_then(|v| v.parse().ok()).unwrap_or(2);
    let runs: usize = std::env::var("DRAPE_BENCH_RUNS").ok().and_then(|v| v.parse().ok()).unwrap_or(21);
    tch::set_num_threads(threads);
    tch::set_num_interop_threads(1);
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

    // 1. Plain eval mode (batch norm as separate passes), gradients tracked.
    let g = time(runs, || {
        let _ = garnet.forward_t(&x, false);
    });
    let k = time(runs, || {
        let _ = kcnet.forward_t(&x, &oh, false);
    });
    let b = time(runs, || {
        let _ = garnet.forward_t(&x, false);
        let _ = kcnet.forward_t(&x, &oh, false);
    });
    println!("{:<44} {:>8} {:>8} {:>8}", "inference path", "GarNet", "KCNet", "both");
    println!("{:<44} {g:>6.1}ms {k:>6.1}ms {b:>6.1}ms", "eval mode, autograd on");

    // 2. no_grad.
    let (g, k, b) = tch::no_grad(|| {
        (
            time(runs, || {
                let _ = garnet.forward_t(&x, false);
            }),
            time(runs, || {
                let _ = kcnet.forward_t(&x, &oh, false);
            }),
            time(runs, || {
                let _ = garnet.forward_t(&x, false);
                let _ = kcnet.forward_t(&x, &oh, false);
            }),
        )
    });
    println!("{:<44} {g:>6.1}ms {k:>6.1}ms {b:>6.1}ms", "eval mode, no_grad");

    // 3. no_grad + batch norm folded into the convolutions (what drape's models run).
    let gf = FoldedBackbone::new(&garnet.backbone);
    let kf = FoldedBackbone::new(&kcnet.backbone);
    let (g, k, b) = tch::no_grad(|| {
        (
            time(runs, || {
                let _ = garnet.head(&gf.forward(&x));
            }),
            time(runs, || {
                let _ = kcnet.head(&kf.forward(&x), &oh);
            }),
            time(runs, || {
                let _ = garnet.head(&gf.forward(&x));
                let _ = kcnet.head(&kf.forward(&x), &oh);
            }),
        )
    });
    println!("{:<44} {g:>6.1}ms {k:>6.1}ms {b:>6.1}ms", "no_grad, batch norm folded");

    // 4. As 3 with a channels-last input.
    let xl = channels_last(&x);
    let (g, k, b) = tch::no_grad(|| {
        (
            time(runs, || {
                let _ = garnet.head(&gf.forward(&xl).contiguous());
            }),
            time(runs, || {
                let _ = kcnet.head(&kf.forward(&xl).contiguous(), &oh);
            }),
            time(runs, || {
                let _ = garnet.head(&gf.forward(&xl).contiguous());
                let _ = kcnet.head(&kf.forward(&xl).contiguous(), &oh);
            }),
        )
    });
    println!("{:<44} {g:>6.1}ms {k:>6.1}ms {b:>6.1}ms", "no_grad, folded, channels-last input");

    // 5. The public model API end to end: preprocessing of a 640x480 16-bit frame + GarNet + KCNet.
    let mut p = Preprocess::new(256);
    p.segmentation.band = Some(DepthBand { near: 500.0, far: 1500.0 });
    let mut mm = vec![2500u16; 640 * 480];
    for y in 100..400 {
        for x in 250..420 {
            mm[y * 640 + x] = 900 + ((x * 7 + y * 3) % 200) as u16;
        }
    }
    let frame = DepthFrame::from_millimetres(640, 480, mm).unwrap();
    let pre = time(runs, || {
        let _ = p.apply(&frame, None).unwrap();
    });
    let gm = GarNetModel::from_trained(gvs, garnet, new_card(Network::GarNet { target: GarNetTarget::Shape }, arch, p));
    let km = KcNetModel::from_trained(kvs, kcnet, new_card(Network::KcNet, arch, p));
    let input = p.apply(&frame, None).unwrap();
    let g = time(runs, || {
        let _ = gm.embed(&[&input]).unwrap();
    });
    let k = time(runs, || {
        let _ = km.classify(&input, drape_core::Shape::Towel, true).unwrap();
    });
    let b = time(runs, || {
        let input = p.apply(&frame, None).unwrap();
        let _ = gm.embed(&[&input]).unwrap();
        let _ = km.classify(&input, drape_core::Shape::Towel, true).unwrap();
    });
    println!("{:<44} {:>8.1}ms", "preprocess 640x480 16-bit -> 256x256", pre);
    println!("{:<44} {g:>6.1}ms {k:>6.1}ms {b:>6.1}ms", "model API (both: incl. one preprocess)");
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("load average at end: {}", load.trim());
}
