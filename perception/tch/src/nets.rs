//! GarNet and KCNet on tch, as the authors built them (feature `torch`).
//!
//! Both start from ResNet18 with its average pool and `fc` removed and `conv1` replaced by
//! `Conv2d(1, 64, 7, stride 2, padding 3, bias=False)`: a 256x256 depth frame gives 512x8x8 =
//! 32,768 features.
//!
//! - **GarNet**: features -> `Linear(32768, 256) PReLU Linear(256, 256) PReLU Linear(256, 2)`: one
//!   point on the Garment Similarity Map.
//! - **KCNet**: features -> `Linear(32768, 256) PReLU`; one-hot shape (5) -> `Linear(5, 76) PReLU`;
//!   concatenated (332) -> `Linear(332, 332) PReLU Linear(332, 50)` -> log-softmax.
//!
//! Variable names follow PyTorch: the backbone's are torchvision's ResNet18 names under
//! `backbone.` (`backbone.layer2.0.downsample.1.running_var`), the heads are `nn.Sequential`s
//! (`head.0.weight`, `head.1.weight` for the PReLU, ...). So a PyTorch module with the same
//! structure shares its `state_dict` keys, and ImageNet weights load with
//! [`load_pretrained_backbone`]. Widths and input size come from [`Architecture`], so tests train
//! tiny versions.

use std::path::Path;

use tch::nn::{self, Module, ModuleT};
use tch::{Kind, Tensor};

use drape_perception::card::Architecture;

fn conv(p: nn::Path, cin: i64, cout: i64, k: i64, stride: i64, padding: i64) -> nn::Conv2D {
    // torchvision's ResNet init: kaiming normal, fan out, ReLU.
    let ws_init = nn::Init::Kaiming {
        dist: nn::init::NormalOrUniform::Normal,
        fan: nn::init::FanInOut::FanOut,
        non_linearity: nn::init::NonLinearity::ReLU,
    };
    nn::conv2d(p, cin, cout, k, nn::ConvConfig { stride, padding, bias: false, ws_init, ..Default::default() })
}

fn bn(p: nn::Path, c: i64) -> nn::BatchNorm {
    nn::batch_norm2d(p, c, Default::default())
}

/// A ResNet basic block: two 3x3 convolutions with a residual connection.
#[derive(Debug)]
pub struct BasicBlock {
    conv1: nn::Conv2D,
    bn1: nn::BatchNorm,
    conv2: nn::Conv2D,
    bn2: nn::BatchNorm,
    downsample: Option<(nn::Conv2D, nn::BatchNorm)>,
    stride: i64,
}

impl BasicBlock {
    fn new(p: nn::Path, cin: i64, cout: i64, stride: i64) -> BasicBlock {
        let downsample = (stride != 1 || cin != cout)
            .then(|| (conv(&p / "downsample" / 0, cin, cout, 1, stride, 0), bn(&p / "downsample" / 1, cout)));
        BasicBlock {
            conv1: conv(&p / "conv1", cin, cout, 3, stride, 1),
            bn1: bn(&p / "bn1", cout),
            conv2: conv(&p / "conv2", cout, cout, 3, 1, 1),
            bn2: bn(&p / "bn2", cout),
            downsample,
            stride,
        }
    }

    fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let y = x.apply(&self.conv1).apply_t(&self.bn1, train).relu().apply(&self.conv2).apply_t(&self.bn2, train);
        let skip = match &self.downsample {
            Some((c, b)) => x.apply(c).apply_t(b, train),
            None => x.shallow_clone(),
        };
        (y + skip).relu()
    }
}

/// ResNet18 without average pool and `fc`, with a 1-channel `conv1`, flattened.
#[derive(Debug)]
pub struct Backbone {
    conv1: nn::Conv2D,
    bn1: nn::BatchNorm,
    layers: Vec<Vec<BasicBlock>>,
    width: i64,
}

impl Backbone {
    /// Creates the variables under `p` (e.g. `root / "backbone"`).
    pub fn new(p: nn::Path, width: i64) -> Backbone {
        let mut layers = Vec::new();
        let mut cin = width;
        for (i, mult) in [1, 2, 4, 8].into_iter().enumerate() {
            let cout = width * mult;
            let lp = &p / format!("layer{}", i + 1);
            let stride = if i == 0 { 1 } else { 2 };
            layers.push(vec![BasicBlock::new(&lp / 0, cin, cout, stride), BasicBlock::new(&lp / 1, cout, cout, 1)]);
            cin = cout;
        }
        Backbone { conv1: conv(&p / "conv1", 1, width, 7, 2, 3), bn1: bn(&p / "bn1", width), layers, width }
    }

    /// `[N, 1, S, S]` -> `[N, 8 width (S/32)²]`.
    pub fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let mut y =
            x.apply(&self.conv1).apply_t(&self.bn1, train).relu().max_pool2d([3, 3], [2, 2], [1, 1], [1, 1], false);
        for layer in &self.layers {
            for block in layer {
                y = block.forward_t(&y, train);
            }
        }
        y.flatten(1, -1)
    }

    /// The first-stage width.
    pub fn width(&self) -> i64 {
        self.width
    }
}

/// A `PReLU` with one shared slope (PyTorch's `nn.PReLU()`), initialised to 0.25.
#[derive(Debug)]
pub struct PRelu {
    weight: Tensor,
}

impl PRelu {
    fn new(p: nn::Path) -> PRelu {
        PRelu { weight: p.var("weight", &[1], nn::Init::Const(0.25)) }
    }
}

impl Module for PRelu {
    fn forward(&self, x: &Tensor) -> Tensor {
        x.prelu(&self.weight)
    }
}

/// GarNet: a depth frame to a 2-D GSM point.
#[derive(Debug)]
pub struct GarNet {
    /// The ResNet18 feature extractor.
    pub backbone: Backbone,
    head: nn::Sequential,
}

impl GarNet {
    /// Creates the variables under `root`.
    pub fn new(root: &nn::Path, arch: &Architecture) -> GarNet {
        let h = root / "head";
        let head = nn::seq()
            .add(nn::linear(&h / 0, arch.features(), arch.head, Default::default()))
            .add(PRelu::new(&h / 1))
            .add(nn::linear(&h / 2, arch.head, arch.head, Default::default()))
            .add(PRelu::new(&h / 3))
            .add(nn::linear(&h / 4, arch.head, 2, Default::default()));
        GarNet { backbone: Backbone::new(root / "backbone", arch.width), head }
    }

    /// `[N, 1, S, S]` -> `[N, 2]`.
    pub fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        self.backbone.forward_t(x, train).apply(&self.head)
    }

    /// The head applied to backbone features.
    pub fn head(&self, features: &Tensor) -> Tensor {
        features.apply(&self.head)
    }
}

/// KCNet: a hanging garment's depth image and its one-hot shape to 50 log-probabilities.
#[derive(Debug)]
pub struct KcNet {
    /// The ResNet18 feature extractor.
    pub backbone: Backbone,
    image: nn::Sequential,
    shape: nn::Sequential,
    fused: nn::Sequential,
}

/// Number of KCNet classes.
pub const KCNET_CLASSES: i64 = 50;

impl KcNet {
    /// Creates the variables under `root`.
    pub fn new(root: &nn::Path, arch: &Architecture) -> KcNet {
        let (i, s, f) = (root / "image", root / "shape", root / "fused");
        let fused_in = arch.head + arch.shape_embedding;
        KcNet {
            backbone: Backbone::new(root / "backbone", arch.width),
            image: nn::seq()
                .add(nn::linear(&i / 0, arch.features(), arch.head, Default::default()))
                .add(PRelu::new(&i / 1)),
            shape: nn::seq()
                .add(nn::linear(&s / 0, 5, arch.shape_embedding, Default::default()))
                .add(PRelu::new(&s / 1)),
            fused: nn::seq()
                .add(nn::linear(&f / 0, fused_in, fused_in, Default::default()))
                .add(PRelu::new(&f / 1))
                .add(nn::linear(&f / 2, fused_in, KCNET_CLASSES, Default::default())),
        }
    }

    /// `([N, 1, S, S], [N, 5])` -> `[N, 50]` log-probabilities.
    pub fn forward_t(&self, x: &Tensor, one_hot: &Tensor, train: bool) -> Tensor {
        self.head(&self.backbone.forward_t(x, train), one_hot)
    }

    /// The heads applied to backbone features.
    pub fn head(&self, features: &Tensor, one_hot: &Tensor) -> Tensor {
        let a = features.apply(&self.image);
        let b = one_hot.apply(&self.shape);
        Tensor::cat(&[a, b], 1).apply(&self.fused).log_softmax(-1, Kind::Float)
    }
}

/// One-hot `[N, 5]` rows for shape indices.
pub fn one_hot(shapes: &[usize], device: tch::Device) -> Tensor {
    let idx = Tensor::from_slice(&shapes.iter().map(|&s| s as i64).collect::<Vec<_>>()).to_device(device);
    idx.one_hot(5).to_kind(Kind::Float)
}

/// Copies an ImageNet-style ResNet18 `state_dict` (torchvision names, `fc.*` ignored) into the
/// `backbone.` variables of `vs`. A 3-channel `conv1.weight` is summed over its input channels
/// (a gray image is R = G = B, so this keeps the pretrained filter responses). Files:
/// `.safetensors`, `.pt`/`.pth`/`.bin` (`torch.save` pickles), `.npz`, or libtorch archives.
/// Returns the number of tensors copied.
pub fn load_pretrained_backbone(vs: &nn::VarStore, file: &Path) -> Result<usize, String> {
    let ext = file.extension().and_then(|e| e.to_str()).unwrap_or("");
    let tensors = match ext {
        "safetensors" => Tensor::read_safetensors(file),
        "pt" | "pth" | "bin" => Tensor::loadz_multi(file),
        "npz" => Tensor::read_npz(file),
        _ => Tensor::load_multi(file),
    }
    .map_err(|e| format!("cannot read {} as tensors: {e}", file.display()))?;
    let by_name: std::collections::HashMap<String, Tensor> =
        tensors.into_iter().map(|(k, v)| (k.strip_prefix("module.").unwrap_or(&k).to_string(), v)).collect();
    let mut vars = vs.variables();
    let mut copied = 0;
    let mut missing = Vec::new();
    let mut names: Vec<String> = vars.keys().filter(|k| k.starts_with("backbone.")).cloned().collect();
    names.sort();
    for name in names {
        let key = name.trim_start_matches("backbone.");
        let Some(src) = by_name.get(key).or_else(|| by_name.get(name.as_str())) else {
            missing.push(key.to_string());
            continue;
        };
        let dst = vars.get_mut(&name).ok_or_else(|| format!("variable {name} vanished"))?;
        let mut src = src.to_kind(Kind::Float).to_device(dst.device());
        if key == "conv1.weight" && src.size().get(1) == Some(&3) && dst.size().get(1) == Some(&1) {
            src = src.sum_dim_intlist([1i64].as_slice(), true, Kind::Float);
        }
        if src.size() != dst.size() {
            return Err(format!(
                "{}: `{key}` has shape {:?} but this backbone needs {:?}; pretrained weights need width 64 (torchvision's resnet18)",
                file.display(),
                src.size(),
                dst.size()
            ));
        }
        tch::no_grad(|| dst.copy_(&src));
        copied += 1;
    }
    if !missing.is_empty() {
        return Err(format!(
            "{} has no {} of the backbone's tensors (first: {}); give a torchvision resnet18 state_dict",
            file.display(),
            missing.len(),
            missing[0]
        ));
    }
    Ok(copied)
}

/// A convolution with batch norm folded in (eval mode only): `conv(x, w * s) + (b - m * s)` with
/// `s = gamma / sqrt(var + eps)`.
#[derive(Debug)]
struct FoldedConv {
    weight: Tensor,
    bias: Tensor,
    stride: i64,
    padding: i64,
}

impl FoldedConv {
    fn new(c: &nn::Conv2D, b: &nn::BatchNorm, stride: i64, padding: i64) -> FoldedConv {
        tch::no_grad(|| {
            let gamma = b.ws.as_ref().map(|w| w.shallow_clone()).unwrap_or_else(|| b.running_var.ones_like());
            let beta = b.bs.as_ref().map(|w| w.shallow_clone()).unwrap_or_else(|| b.running_var.zeros_like());
            let s = &gamma / (&b.running_var + 1e-5).sqrt();
            let weight = (&c.ws * s.view([-1, 1, 1, 1])).contiguous();
            let bias = (beta - &b.running_mean * &s).contiguous();
            FoldedConv { weight, bias, stride, padding }
        })
    }

    fn forward(&self, x: &Tensor) -> Tensor {
        x.conv2d(&self.weight, Some(&self.bias), [self.stride; 2], [self.padding; 2], [1, 1], 1)
    }
}

#[derive(Debug)]
struct FoldedBlock {
    a: FoldedConv,
    b: FoldedConv,
    down: Option<FoldedConv>,
}

/// A backbone with every batch norm folded into its convolution, for inference: the same outputs
/// as [`Backbone::forward_t`] in eval mode, fewer passes over memory. Optionally in another
/// precision ([`to_kind`](Self::to_kind)) or memory layout ([`channels_last`](Self::channels_last)).
#[derive(Debug)]
pub struct FoldedBackbone {
    conv1: FoldedConv,
    blocks: Vec<FoldedBlock>,
    kind: Kind,
    channels_last: bool,
}

/// NCHW shape with NHWC memory ("channels last").
fn to_channels_last(t: &Tensor) -> Tensor {
    t.permute([0, 2, 3, 1]).contiguous().permute([0, 3, 1, 2])
}

impl FoldedConv {
    fn map(&self, f: &dyn Fn(&Tensor) -> Tensor, g: &dyn Fn(&Tensor) -> Tensor) -> FoldedConv {
        FoldedConv { weight: f(&self.weight), bias: g(&self.bias), stride: self.stride, padding: self.padding }
    }
}

impl FoldedBackbone {
    /// Folds a trained backbone (its current running statistics).
    pub fn new(b: &Backbone) -> FoldedBackbone {
        let mut blocks = Vec::new();
        for layer in &b.layers {
            for blk in layer {
                let stride = blk.stride;
                blocks.push(FoldedBlock {
                    a: FoldedConv::new(&blk.conv1, &blk.bn1, stride, 1),
                    b: FoldedConv::new(&blk.conv2, &blk.bn2, 1, 1),
                    down: blk.downsample.as_ref().map(|(c, n)| FoldedConv::new(c, n, stride, 0)),
                });
            }
        }
        FoldedBackbone {
            conv1: FoldedConv::new(&b.conv1, &b.bn1, 2, 3),
            blocks,
            kind: Kind::Float,
            channels_last: false,
        }
    }

    fn map(
        &self,
        f: &dyn Fn(&Tensor) -> Tensor,
        g: &dyn Fn(&Tensor) -> Tensor,
        kind: Kind,
        channels_last: bool,
    ) -> FoldedBackbone {
        FoldedBackbone {
            conv1: self.conv1.map(f, g),
            blocks: self
                .blocks
                .iter()
                .map(|b| FoldedBlock { a: b.a.map(f, g), b: b.b.map(f, g), down: b.down.as_ref().map(|d| d.map(f, g)) })
                .collect(),
            kind,
            channels_last,
        }
    }

    /// The same backbone computing in `kind` (e.g. `Kind::BFloat16`, which oneDNN runs on AMX or
    /// AVX-512-BF16 units; about 3 significant digits). Inputs are cast to it, features come back
    /// as `Float`.
    pub fn to_kind(&self, kind: Kind) -> FoldedBackbone {
        let cl = self.channels_last;
        self.map(
            &|w| if cl { to_channels_last(&w.to_kind(kind)) } else { w.to_kind(kind) },
            &|b| b.to_kind(kind),
            kind,
            cl,
        )
    }

    /// The same backbone with weights and activations in channels-last memory layout.
    pub fn channels_last(&self) -> FoldedBackbone {
        self.map(&to_channels_last, &|b| b.shallow_clone(), self.kind, true)
    }

    /// The precision it computes in.
    pub fn kind(&self) -> Kind {
        self.kind
    }

    /// `[N, 1, S, S]` -> `Float` features, in eval mode.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        let x = if x.kind() == self.kind { x.shallow_clone() } else { x.to_kind(self.kind) };
        let x = if self.channels_last { to_channels_last(&x) } else { x };
        let mut y = self.conv1.forward(&x).relu_().max_pool2d([3, 3], [2, 2], [1, 1], [1, 1], false);
        for blk in &self.blocks {
            let z = blk.b.forward(&blk.a.forward(&y).relu_());
            let skip = match &blk.down {
                Some(d) => d.forward(&y),
                None => y.shallow_clone(),
            };
            y = (z + skip).relu_();
        }
        // flatten needs NCHW order: contiguous() restores it from channels-last.
        let y = y.contiguous().flatten(1, -1);
        if self.kind == Kind::Float { y } else { y.to_kind(Kind::Float) }
    }
}

impl ModuleT for GarNet {
    fn forward_t(&self, xs: &Tensor, train: bool) -> Tensor {
        GarNet::forward_t(self, xs, train)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, nn::VarStore};

    fn tiny() -> Architecture {
        Architecture { width: 4, input_size: 64, head: 16, shape_embedding: 8 }
    }

    #[test]
    fn shapes_and_names_follow_pytorch() {
        let vs = VarStore::new(Device::Cpu);
        let g = GarNet::new(&vs.root(), &tiny());
        let x = Tensor::randn([3, 1, 64, 64], (Kind::Float, Device::Cpu));
        assert_eq!(g.forward_t(&x, false).size(), [3, 2]);
        assert_eq!(g.backbone.forward_t(&x, false).size(), [3, tiny().features()]);
        let vars = vs.variables();
        for name in [
            "backbone.conv1.weight",
            "backbone.bn1.running_var",
            "backbone.layer2.0.downsample.1.weight",
            "backbone.layer4.1.bn2.bias",
            "head.1.weight",
            "head.4.bias",
        ] {
            assert!(vars.contains_key(name), "{name} missing");
        }
        assert_eq!(vars["backbone.conv1.weight"].size(), [4, 1, 7, 7]);
        assert!(!vars.contains_key("backbone.layer1.0.downsample.0.weight"));
        let vs = VarStore::new(Device::Cpu);
        let k = KcNet::new(&vs.root(), &tiny());
        let oh = one_hot(&[0, 4, 2], Device::Cpu);
        let out = k.forward_t(&x, &oh, false);
        assert_eq!(out.size(), [3, 50]);
        let total: f64 = out.exp().sum(Kind::Float).double_value(&[]);
        assert!((total - 3.0).abs() < 1e-4, "log-softmax rows sum to one: {total}");
        assert_eq!(vs.variables()["fused.0.weight"].size(), [24, 24]);
    }

    #[test]
    fn thesis_sizes() {
        let vs = VarStore::new(Device::Cpu);
        let _ = GarNet::new(&vs.root(), &Architecture::THESIS);
        let v = vs.variables();
        assert_eq!(v["head.0.weight"].size(), [256, 32_768]);
        assert_eq!(v["backbone.conv1.weight"].size(), [64, 1, 7, 7]);
        let vs = VarStore::new(Device::Cpu);
        let _ = KcNet::new(&vs.root(), &Architecture::THESIS);
        let v = vs.variables();
        assert_eq!(v["image.0.weight"].size(), [256, 32_768]);
        assert_eq!(v["shape.0.weight"].size(), [76, 5]);
        assert_eq!(v["fused.0.weight"].size(), [332, 332]);
        assert_eq!(v["fused.2.weight"].size(), [50, 332]);
    }

    #[test]
    fn folded_backbone_matches_eval_mode() {
        tch::manual_seed(3);
        let vs = VarStore::new(Device::Cpu);
        let g = GarNet::new(&vs.root(), &tiny());
        // Give the batch norms non-trivial statistics: a few training-mode passes.
        for _ in 0..3 {
            let x = Tensor::rand([8, 1, 64, 64], (Kind::Float, Device::Cpu)) * 2.0;
            let _ = g.forward_t(&x, true);
        }
        let x = Tensor::rand([2, 1, 64, 64], (Kind::Float, Device::Cpu));
        let want = tch::no_grad(|| g.backbone.forward_t(&x, false));
        let got = tch::no_grad(|| FoldedBackbone::new(&g.backbone).forward(&x));
        let err = (&want - &got).abs().max().double_value(&[]);
        let scale = want.abs().max().double_value(&[]);
        assert!(err <= 1e-4 * scale.max(1.0), "folded differs by {err} (scale {scale})");
        let folded = FoldedBackbone::new(&g.backbone);
        let cl = tch::no_grad(|| folded.channels_last().forward(&x));
        assert!((&cl - &got).abs().max().double_value(&[]) <= 1e-4 * scale.max(1.0), "channels-last differs");
        let bf = tch::no_grad(|| folded.to_kind(Kind::BFloat16).forward(&x));
        assert_eq!(bf.kind(), Kind::Float);
        let rel = (&bf - &want).abs().max().double_value(&[]) / scale.max(1e-6);
        assert!(rel < 0.05, "bf16 differs by {rel} of the scale");
    }

    #[test]
    fn pretrained_backbone_from_a_torchvision_style_file() {
        let dir = tempfile::tempdir().unwrap();
        // A torchvision-style state dict: names without the prefix, 3-channel conv1, an fc.
        let src = VarStore::new(Device::Cpu);
        let b = Backbone::new(src.root(), 4);
        let _fc = nn::linear(src.root() / "fc", 10, 10, Default::default());
        let mut named: Vec<(String, Tensor)> = src.variables().into_iter().collect();
        for (n, t) in named.iter_mut() {
            if n == "conv1.weight" {
                *t = Tensor::cat(&[&*t, &*t, &*t], 1) / 3.0;
            }
        }
        let file = dir.path().join("resnet18.safetensors");
        Tensor::write_safetensors(&named.iter().map(|(n, t)| (n.as_str(), t)).collect::<Vec<_>>(), &file).unwrap();
        let vs = VarStore::new(Device::Cpu);
        let g = GarNet::new(&vs.root(), &tiny());
        let n = load_pretrained_backbone(&vs, &file).unwrap();
        assert_eq!(n, vs.variables().keys().filter(|k| k.starts_with("backbone.")).count());
        let x = Tensor::rand([1, 1, 64, 64], (Kind::Float, Device::Cpu));
        let (a, b2) = tch::no_grad(|| (b.forward_t(&x, false), g.backbone.forward_t(&x, false)));
        assert!((a - b2).abs().max().double_value(&[]) < 1e-4);
        // A wider backbone does not fit.
        let vs = VarStore::new(Device::Cpu);
        let _ = GarNet::new(&vs.root(), &Architecture { width: 8, ..tiny() });
        let e = load_pretrained_backbone(&vs, &file).unwrap_err();
        assert!(e.contains("has shape"), "{e}");
        std::fs::write(dir.path().join("junk.safetensors"), b"nope").unwrap();
        assert!(load_pretrained_backbone(&vs, &dir.path().join("junk.safetensors")).is_err());
    }
}
