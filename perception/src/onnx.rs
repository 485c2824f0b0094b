//! GarNet and KCNet without libtorch: a model folder's safetensors weights become an ONNX graph
//! (batch norms folded into the convolutions), run by tract, a pure-Rust inference engine.
//!
//! Every build perceives this way, so the default build (no `torch` feature) runs the trained
//! networks; training and evaluation stay on tch. The graph is the one [`crate::nets`] computes in
//! eval mode: `conv1 -> ReLU -> max pool`, four ResNet stages of two basic blocks, flatten, then the
//! heads (`Gemm` + `PRelu`; KCNet's image and one-hot shape branches concatenated, log-softmax).
//! [`export`] writes the same graph as a standalone `.onnx` file for other runtimes.
//!
//! ```no_run
//! use drape_perception::onnx::OnnxGarNet;
//! use drape_perception::preprocess::DepthFrame;
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let garnet = OnnxGarNet::load("models/garnet".as_ref())?;
//! let point = garnet.embed_frame(&DepthFrame::load("f000.png".as_ref())?, None)?;
//! println!("GSM point {point:?}");
//! # Ok(()) }
//! ```

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use drape_core::{Shape, StrategyId};
use prost::Message;
use tract_onnx::pb;
use tract_onnx::prelude::{InferenceModelExt, IntoRunnable, IntoTValue, TValue, Tensor, TypedRunnableModel, tvec};

use crate::card::{Architecture, ModelCard, ModelError, Network, WeightsFormat};
use crate::gsm::{ContinuousPerception, GsmError, GsmRegions};
use crate::preprocess::{DepthFrame, Mask, PreprocessError};

/// Number of KCNet classes (5 shapes x 10 configurations).
pub const KCNET_CLASSES: usize = 50;

/// Batch norm's epsilon in PyTorch and tch.
const BN_EPS: f32 = 1e-5;

/// Why inference failed.
#[derive(Debug, thiserror::Error)]
pub enum InferError {
    /// The frame could not be preprocessed.
    #[error(transparent)]
    Preprocess(#[from] PreprocessError),
    /// The decision rule refused a point.
    #[error(transparent)]
    Gsm(#[from] GsmError),
    /// The input does not fit the model.
    #[error("{0}")]
    Input(String),
    /// The inference engine failed.
    #[error("{0}")]
    Engine(String),
    /// The model cannot do this.
    #[error("{0}")]
    Model(String),
}

/// A network's parameters by PyTorch `state_dict` name, as `f32`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Weights {
    tensors: BTreeMap<String, Param>,
}

/// One parameter tensor.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    /// Its shape.
    pub shape: Vec<usize>,
    /// Its values, row-major.
    pub data: Vec<f32>,
}

impl Weights {
    /// Reads safetensors bytes (`F32`, `F64`, `F16` or `BF16` tensors; tch writes `F32`).
    pub fn from_safetensors(bytes: &[u8]) -> Result<Weights, String> {
        use safetensors::Dtype;
        let st = safetensors::SafeTensors::deserialize(bytes).map_err(|e| format!("not a safetensors file: {e}"))?;
        let mut tensors = BTreeMap::new();
        for (name, view) in st.tensors() {
            let raw = view.data();
            let data: Vec<f32> = match view.dtype() {
                Dtype::F32 => raw.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect(),
                Dtype::F64 => {
                    raw.chunks_exact(8).map(|c| f64::from_le_bytes(std::array::from_fn(|i| c[i])) as f32).collect()
                }
                Dtype::BF16 => raw
                    .chunks_exact(2)
                    .map(|c| f32::from_bits((u16::from_le_bytes([c[0], c[1]]) as u32) << 16))
                    .collect(),
                Dtype::F16 => raw.chunks_exact(2).map(|c| f16_to_f32(u16::from_le_bytes([c[0], c[1]]))).collect(),
                other => return Err(format!("tensor `{name}` is {other:?}; drape reads floating-point weights")),
            };
            let shape = view.shape().to_vec();
            if shape.iter().product::<usize>() != data.len() {
                return Err(format!("tensor `{name}` holds {} values for shape {shape:?}", data.len()));
            }
            tensors.insert(name, Param { shape, data });
        }
        Ok(Weights { tensors })
    }

    /// The parameters as safetensors bytes (`F32`), as tch writes them.
    pub fn to_safetensors(&self) -> Vec<u8> {
        let bytes: Vec<(&String, Vec<u8>)> =
            self.tensors.iter().map(|(n, p)| (n, p.data.iter().flat_map(|v| v.to_le_bytes()).collect())).collect();
        let views = bytes.iter().zip(self.tensors.values()).map(|((n, b), p)| {
            let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, p.shape.clone(), b)
                .expect("a shape and its values agree (checked on insert)");
            (n.as_str(), view)
        });
        safetensors::tensor::serialize(views, None).expect("F32 tensors serialise")
    }

    /// Adds or replaces a parameter.
    pub fn insert(&mut self, name: impl Into<String>, shape: Vec<usize>, data: Vec<f32>) {
        self.tensors.insert(name.into(), Param { shape, data });
    }

    /// The parameter names, sorted.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.tensors.keys().map(String::as_str)
    }

    fn get(&self, name: &str, shape: &[usize]) -> Result<&Param, String> {
        let p = self
            .tensors
            .get(name)
            .ok_or_else(|| format!("has no tensor `{name}`: the weights are for another network"))?;
        if p.shape != shape {
            return Err(format!(
                "`{name}` has shape {:?} but the card's architecture needs {shape:?}: card and weights disagree",
                p.shape
            ));
        }
        Ok(p)
    }
}

fn f16_to_f32(h: u16) -> f32 {
    let sign = ((h >> 15) as u32) << 31;
    let exp = ((h >> 10) & 0x1f) as u32;
    let frac = (h & 0x3ff) as u32;
    let bits = match exp {
        0 if frac == 0 => sign,
        0 => {
            // Subnormal: normalise.
            let mut e = 127 - 15 + 1;
            let mut f = frac;
            while f & 0x400 == 0 {
                f <<= 1;
                e -= 1;
            }
            sign | ((e as u32) << 23) | ((f & 0x3ff) << 13)
        }
        0x1f => sign | 0x7f80_0000 | (frac << 13),
        _ => sign | ((exp + 127 - 15) << 23) | (frac << 13),
    };
    f32::from_bits(bits)
}

/// Builds the ONNX graph of a network from its card's architecture and its weights.
pub(crate) struct GraphBuilder<'w> {
    weights: &'w Weights,
    nodes: Vec<pb::NodeProto>,
    initializers: Vec<pb::TensorProto>,
    /// Names of the parameters the graph used, to find leftovers.
    used: Vec<String>,
    next: usize,
}

pub(crate) fn attr_ints(name: &str, v: &[i64]) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: pb::attribute_proto::AttributeType::Ints as i32,
        ints: v.to_vec(),
        ..Default::default()
    }
}

pub(crate) fn attr_int(name: &str, v: i64) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: pb::attribute_proto::AttributeType::Int as i32,
        i: v,
        ..Default::default()
    }
}

pub(crate) fn value_info(name: &str, dims: &[i64]) -> pb::ValueInfoProto {
    use pb::tensor_shape_proto::{Dimension, dimension::Value};
    pb::ValueInfoProto {
        name: name.into(),
        r#type: Some(pb::TypeProto {
            value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                elem_type: pb::tensor_proto::DataType::Float as i32,
                shape: Some(pb::TensorShapeProto {
                    dim: dims
                        .iter()
                        .map(|&d| Dimension { value: Some(Value::DimValue(d)), ..Default::default() })
                        .collect(),
                }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    }
}

impl<'w> GraphBuilder<'w> {
    pub(crate) fn new(weights: &'w Weights) -> GraphBuilder<'w> {
        GraphBuilder { weights, nodes: Vec::new(), initializers: Vec::new(), used: Vec::new(), next: 0 }
    }

    fn constant(&mut self, name: &str, dims: &[usize], data: Vec<f32>) -> String {
        let name = format!("{name}#{}", self.initializers.len());
        self.initializers.push(pb::TensorProto {
            name: name.clone(),
            dims: dims.iter().map(|&d| d as i64).collect(),
            data_type: pb::tensor_proto::DataType::Float as i32,
            float_data: data,
            ..Default::default()
        });
        name
    }

    fn param(&mut self, name: &str, shape: &[usize]) -> Result<&'w Param, String> {
        self.used.push(name.to_string());
        self.weights.get(name, shape)
    }

    pub(crate) fn node(&mut self, op: &str, inputs: &[&str], attributes: Vec<pb::AttributeProto>) -> String {
        let out = format!("{}_{}", op.to_lowercase(), self.next);
        self.next += 1;
        self.nodes.push(pb::NodeProto {
            input: inputs.iter().map(|s| s.to_string()).collect(),
            output: vec![out.clone()],
            name: out.clone(),
            op_type: op.into(),
            attribute: attributes,
            ..Default::default()
        });
        out
    }

    /// `conv` (no bias) followed by batch norm `bn`, folded: `w * s`, `beta - mean * s` with
    /// `s = gamma / sqrt(var + eps)`.
    fn conv_bn(
        &mut self,
        x: &str,
        conv: &str,
        bn: &str,
        (cin, cout, k): (usize, usize, usize),
        stride: i64,
        padding: i64,
    ) -> Result<String, String> {
        self.conv_bn_dilated(x, conv, bn, (cin, cout, k), stride, padding, 1)
    }

    /// [`GraphBuilder::conv_bn`] with a dilated kernel.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn conv_bn_dilated(
        &mut self,
        x: &str,
        conv: &str,
        bn: &str,
        (cin, cout, k): (usize, usize, usize),
        stride: i64,
        padding: i64,
        dilation: i64,
    ) -> Result<String, String> {
        let w = self.param(&format!("{conv}.weight"), &[cout, cin, k, k])?;
        let gamma = self.param(&format!("{bn}.weight"), &[cout])?;
        let beta = self.param(&format!("{bn}.bias"), &[cout])?;
        let mean = self.param(&format!("{bn}.running_mean"), &[cout])?;
        let var = self.param(&format!("{bn}.running_var"), &[cout])?;
        // tch keeps the batch count too; it does not enter inference.
        self.used.push(format!("{bn}.num_batches_tracked"));
        let s: Vec<f32> = (0..cout).map(|o| gamma.data[o] / (var.data[o] + BN_EPS).sqrt()).collect();
        let per = cin * k * k;
        let folded: Vec<f32> = w.data.iter().enumerate().map(|(i, v)| v * s[i / per]).collect();
        let bias: Vec<f32> = (0..cout).map(|o| beta.data[o] - mean.data[o] * s[o]).collect();
        let wn = self.constant(&format!("{conv}.weight"), &[cout, cin, k, k], folded);
        let bn_ = self.constant(&format!("{conv}.bias"), &[cout], bias);
        let k = k as i64;
        Ok(self.node(
            "Conv",
            &[x, &wn, &bn_],
            vec![
                attr_ints("kernel_shape", &[k, k]),
                attr_ints("strides", &[stride, stride]),
                attr_ints("pads", &[padding, padding, padding, padding]),
                attr_ints("dilations", &[dilation, dilation]),
                attr_int("group", 1),
            ],
        ))
    }

    /// The backbone: `[1, 1, S, S]` -> `[1, features]`.
    fn backbone(&mut self, x: &str, width: usize) -> Result<String, String> {
        let mut y = self.conv_bn(x, "backbone.conv1", "backbone.bn1", (1, width, 7), 2, 3)?;
        y = self.node("Relu", &[&y], vec![]);
        y = self.node(
            "MaxPool",
            &[&y],
            vec![attr_ints("kernel_shape", &[3, 3]), attr_ints("strides", &[2, 2]), attr_ints("pads", &[1, 1, 1, 1])],
        );
        let mut cin = width;
        for (i, mult) in [1, 2, 4, 8].into_iter().enumerate() {
            let cout = width * mult;
            for b in 0..2 {
                let p = format!("backbone.layer{}.{b}", i + 1);
                let (bin, stride) = if b == 0 { (cin, if i == 0 { 1 } else { 2 }) } else { (cout, 1) };
                let a = self.conv_bn(&y, &format!("{p}.conv1"), &format!("{p}.bn1"), (bin, cout, 3), stride, 1)?;
                let a = self.node("Relu", &[&a], vec![]);
                let a = self.conv_bn(&a, &format!("{p}.conv2"), &format!("{p}.bn2"), (cout, cout, 3), 1, 1)?;
                let skip = if stride != 1 || bin != cout {
                    self.conv_bn(
                        &y,
                        &format!("{p}.downsample.0"),
                        &format!("{p}.downsample.1"),
                        (bin, cout, 1),
                        stride,
                        0,
                    )?
                } else {
                    y.clone()
                };
                let sum = self.node("Add", &[&a, &skip], vec![]);
                y = self.node("Relu", &[&sum], vec![]);
            }
            cin = cout;
        }
        Ok(self.node("Flatten", &[&y], vec![attr_int("axis", 1)]))
    }

    /// A `k x k` convolution with a bias, stride 1, no padding.
    pub(crate) fn conv_biased(
        &mut self,
        x: &str,
        name: &str,
        (cin, cout, k): (usize, usize, usize),
    ) -> Result<String, String> {
        let w = self.param(&format!("{name}.weight"), &[cout, cin, k, k])?.data.clone();
        let b = self.param(&format!("{name}.bias"), &[cout])?.data.clone();
        let wn = self.constant(&format!("{name}.weight"), &[cout, cin, k, k], w);
        let bn = self.constant(&format!("{name}.bias"), &[cout], b);
        let k = k as i64;
        Ok(self.node("Conv", &[x, &wn, &bn], vec![attr_ints("kernel_shape", &[k, k]), attr_int("group", 1)]))
    }

    /// PyTorch's `Linear(cin, cout)` (`weight` is `[cout, cin]`).
    fn linear(&mut self, x: &str, name: &str, cin: usize, cout: usize) -> Result<String, String> {
        let w = self.param(&format!("{name}.weight"), &[cout, cin])?.data.clone();
        let b = self.param(&format!("{name}.bias"), &[cout])?.data.clone();
        let wn = self.constant(&format!("{name}.weight"), &[cout, cin], w);
        let bn = self.constant(&format!("{name}.bias"), &[cout], b);
        Ok(self.node("Gemm", &[x, &wn, &bn], vec![attr_int("transB", 1)]))
    }

    /// `nn.PReLU()`: one shared slope.
    fn prelu(&mut self, x: &str, name: &str) -> Result<String, String> {
        let a = self.param(&format!("{name}.weight"), &[1])?.data.clone();
        let an = self.constant(&format!("{name}.weight"), &[1], a);
        Ok(self.node("PRelu", &[x, &an], vec![]))
    }

    pub(crate) fn finish(
        self,
        inputs: Vec<pb::ValueInfoProto>,
        output: (&str, &[i64]),
        doc: String,
    ) -> Result<pb::ModelProto, String> {
        let mut leftover: Vec<&str> = self.weights.names().filter(|n| !self.used.iter().any(|u| u == n)).collect();
        leftover.sort();
        if let Some(first) = leftover.first() {
            return Err(format!(
                "holds {} tensors the card's network does not have, first `{first}`: the weights are for another network",
                leftover.len()
            ));
        }
        let mut nodes = self.nodes;
        // Name the last node's output as the graph's output.
        let last = nodes.last_mut().ok_or("an empty graph")?;
        last.output = vec![output.0.to_string()];
        Ok(pb::ModelProto {
            ir_version: 8,
            opset_import: vec![pb::OperatorSetIdProto { domain: String::new(), version: 13 }],
            producer_name: "drape".into(),
            producer_version: env!("CARGO_PKG_VERSION").into(),
            doc_string: doc,
            graph: Some(pb::GraphProto {
                node: nodes,
                name: "drape".into(),
                initializer: self.initializers,
                input: inputs,
                output: vec![value_info(output.0, output.1)],
                ..Default::default()
            }),
            ..Default::default()
        })
    }
}

/// The ONNX model of a card's network with `weights`, batch size 1: inputs `image`
/// `[1, 1, S, S]` (and KCNet's `shape` one-hot `[1, 5]`), output `gsm` `[1, 2]` (GarNet) or
/// `log_probs` `[1, 50]` (KCNet).
pub fn graph(card: &ModelCard, weights: &Weights) -> Result<pb::ModelProto, String> {
    let Architecture { width, input_size, head, shape_embedding } = card.architecture;
    let (width, head, emb, s) = (width as usize, head as usize, shape_embedding as usize, input_size as i64);
    let features = card.architecture.features() as usize;
    let mut g = GraphBuilder::new(weights);
    let image = value_info("image", &[1, 1, s, s]);
    let doc = format!("{:?}, {:?}, written by drape {}", card.network, card.architecture, env!("CARGO_PKG_VERSION"));
    match card.network {
        Network::GarNet { .. } => {
            let f = g.backbone("image", width)?;
            let y = g.linear(&f, "head.0", features, head)?;
            let y = g.prelu(&y, "head.1")?;
            let y = g.linear(&y, "head.2", head, head)?;
            let y = g.prelu(&y, "head.3")?;
            g.linear(&y, "head.4", head, 2)?;
            g.finish(vec![image], ("gsm", &[1, 2]), doc)
        }
        Network::KcNet => {
            let f = g.backbone("image", width)?;
            let a = g.linear(&f, "image.0", features, head)?;
            let a = g.prelu(&a, "image.1")?;
            let b = g.linear("shape", "shape.0", 5, emb)?;
            let b = g.prelu(&b, "shape.1")?;
            let y = g.node("Concat", &[&a, &b], vec![attr_int("axis", 1)]);
            let y = g.linear(&y, "fused.0", head + emb, head + emb)?;
            let y = g.prelu(&y, "fused.1")?;
            let y = g.linear(&y, "fused.2", head + emb, KCNET_CLASSES)?;
            g.node("LogSoftmax", &[&y], vec![attr_int("axis", 1)]);
            g.finish(vec![image, value_info("shape", &[1, 5])], ("log_probs", &[1, KCNET_CLASSES as i64]), doc)
        }
    }
}

/// Reads a model folder's card and checked weights and builds its ONNX model.
fn folder_graph(dir: &Path) -> Result<(ModelCard, pb::ModelProto), ModelError> {
    let card = ModelCard::load(dir)?;
    if card.weights.format != WeightsFormat::Safetensors {
        return Err(ModelError::Invalid {
            path: dir.join(crate::card::CARD_FILE),
            message: format!(
                "its weights are a {:?} module, which only libtorch runs; train the model with drape (safetensors weights) to run it without libtorch",
                card.weights.format
            ),
        });
    }
    let (path, bytes) = card.check_weights(dir)?;
    let weights =
        Weights::from_safetensors(&bytes).map_err(|message| ModelError::Weights { path: path.clone(), message })?;
    let proto = graph(&card, &weights).map_err(|message| ModelError::Weights { path, message })?;
    Ok((card, proto))
}

/// Writes the ONNX model of the model folder `dir` to `out` (atomically); returns its size in bytes.
pub fn export(dir: &Path, out: &Path) -> Result<u64, ModelError> {
    let (_, proto) = folder_graph(dir)?;
    let bytes = proto.encode_to_vec();
    drape_core::write_atomic(out, &bytes).map_err(|source| ModelError::Io { path: out.into(), source })?;
    Ok(bytes.len() as u64)
}

/// An optimised tract plan for one ONNX model.
pub(crate) struct Runner {
    plan: Arc<TypedRunnableModel>,
    input_size: usize,
}

impl std::fmt::Debug for Runner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Runner({}x{})", self.input_size, self.input_size)
    }
}

impl Runner {
    pub(crate) fn new(proto: &pb::ModelProto, input_size: u32, path: &Path) -> Result<Runner, ModelError> {
        let err = |e: tract_onnx::prelude::TractError| ModelError::Weights {
            path: path.into(),
            message: format!("the inference engine cannot run the network: {e:#}"),
        };
        let model = tract_onnx::onnx().parse(proto, None).map_err(err)?.model;
        let plan = model.into_optimized().map_err(err)?.into_runnable().map_err(err)?;
        Ok(Runner { plan, input_size: input_size as usize })
    }

    fn image(&self, image: &[f32]) -> Result<TValue, InferError> {
        let s = self.input_size;
        if image.len() != s * s {
            return Err(InferError::Input(format!("the image has {} values, the model takes {s}x{s}", image.len())));
        }
        let t = Tensor::from_shape(&[1, 1, s, s], image).map_err(|e| InferError::Engine(e.to_string()))?;
        Ok(t.into_tvalue())
    }

    pub(crate) fn run(&self, inputs: tract_onnx::prelude::TVec<TValue>) -> Result<Vec<f32>, InferError> {
        let out = self.plan.run(inputs).map_err(|e| InferError::Engine(format!("{e:#}")))?;
        let view = out[0].to_plain_array_view::<f32>().map_err(|e| InferError::Engine(e.to_string()))?;
        Ok(view.iter().copied().collect())
    }
}

fn check_kind(card: &ModelCard, dir: &Path, want_garnet: bool) -> Result<(), ModelError> {
    let is_garnet = matches!(card.network, Network::GarNet { .. });
    if is_garnet != want_garnet {
        return Err(ModelError::Invalid {
            path: dir.join(crate::card::CARD_FILE),
            message: format!(
                "this is a {:?} model; load it as {}",
                card.network,
                if is_garnet { "a GarNet" } else { "a KCNet" }
            ),
        });
    }
    Ok(())
}

/// A trained GarNet, run by tract.
#[derive(Debug)]
pub struct OnnxGarNet {
    card: ModelCard,
    runner: Runner,
    regions: Option<Arc<GsmRegions>>,
}

impl OnnxGarNet {
    /// Loads `DIR/card.ron` and its safetensors weights (size and SHA-256 checked).
    pub fn load(dir: &Path) -> Result<OnnxGarNet, ModelError> {
        let (card, proto) = folder_graph(dir)?;
        check_kind(&card, dir, true)?;
        let runner = Runner::new(&proto, card.architecture.input_size, &dir.join(&card.weights.file))?;
        let regions = card.gsm.clone().map(Arc::new);
        Ok(OnnxGarNet { card, runner, regions })
    }

    /// The card.
    pub fn card(&self) -> &ModelCard {
        &self.card
    }

    /// The GSM point of one preprocessed (normalised) image.
    pub fn embed(&self, image: &[f32]) -> Result<[f64; 2], InferError> {
        let y = self.runner.run(tvec!(self.runner.image(image)?))?;
        match y[..] {
            [a, b] => Ok([a as f64, b as f64]),
            _ => Err(InferError::Model(format!("{} outputs, a GarNet gives 2", y.len()))),
        }
    }

    /// Preprocesses one raw frame with the card's settings and maps it to the GSM.
    pub fn embed_frame(&self, frame: &DepthFrame, mask: Option<&Mask>) -> Result<[f64; 2], InferError> {
        let input = self.card.preprocess.apply(frame, mask)?;
        self.embed(&input)
    }

    /// A fresh early-stop decision over this model's GSM regions.
    pub fn rule(&self) -> Result<ContinuousPerception, InferError> {
        let regions = self.regions.clone().ok_or_else(|| {
            InferError::Model("the model card has no fitted GSM regions: train it with `drape perception train`".into())
        })?;
        Ok(ContinuousPerception::new(regions))
    }
}

/// A KCNet answer.
#[derive(Debug, Clone, PartialEq)]
pub struct KcPrediction {
    /// The predicted (shape, configuration).
    pub id: StrategyId,
    /// Its probability (renormalised over the shape's 10 classes when restricted).
    pub probability: f64,
    /// All 50 log-probabilities, class order [`StrategyId::class_index`].
    pub log_probs: Vec<f32>,
}

/// Picks the answer from 50 log-probabilities; `restrict` keeps only `shape`'s 10 classes.
pub fn pick_configuration(log_probs: &[f32], shape: Shape, restrict: bool) -> Option<(StrategyId, f64)> {
    if log_probs.len() != KCNET_CLASSES {
        return None;
    }
    let range = if restrict { shape.index() * 10..shape.index() * 10 + 10 } else { 0..KCNET_CLASSES };
    let (best, &lp) = log_probs[range.clone()].iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
    let best = best + range.start;
    let mass: f64 = log_probs[range].iter().map(|&v| (v as f64).exp()).sum();
    let p = (lp as f64).exp() / mass.max(f64::MIN_POSITIVE);
    Some((StrategyId::from_class_index(best)?, p))
}

/// A trained KCNet, run by tract.
#[derive(Debug)]
pub struct OnnxKcNet {
    card: ModelCard,
    runner: Runner,
}

impl OnnxKcNet {
    /// Loads `DIR/card.ron` and its safetensors weights (size and SHA-256 checked).
    pub fn load(dir: &Path) -> Result<OnnxKcNet, ModelError> {
        let (card, proto) = folder_graph(dir)?;
        check_kind(&card, dir, false)?;
        let runner = Runner::new(&proto, card.architecture.input_size, &dir.join(&card.weights.file))?;
        Ok(OnnxKcNet { card, runner })
    }

    /// The card.
    pub fn card(&self) -> &ModelCard {
        &self.card
    }

    /// The 50 log-probabilities of one preprocessed image of a garment of `shape`.
    pub fn log_probs(&self, image: &[f32], shape: Shape) -> Result<Vec<f32>, InferError> {
        let mut one_hot = [0.0f32; 5];
        one_hot[shape.index()] = 1.0;
        let shape_input = Tensor::from_shape(&[1, 5], &one_hot).map_err(|e| InferError::Engine(e.to_string()))?;
        let y = self.runner.run(tvec!(self.runner.image(image)?, shape_input.into_tvalue()))?;
        if y.len() != KCNET_CLASSES {
            return Err(InferError::Model(format!("{} outputs, a KCNet gives {KCNET_CLASSES}", y.len())));
        }
        Ok(y)
    }

    /// Classifies one preprocessed image given the (predicted) shape; `restrict` limits the
    /// answer to that shape's 10 configurations.
    pub fn classify(&self, image: &[f32], shape: Shape, restrict: bool) -> Result<KcPrediction, InferError> {
        let log_probs = self.log_probs(image, shape)?;
        let (id, probability) = pick_configuration(&log_probs, shape, restrict)
            .ok_or_else(|| InferError::Model(format!("{} outputs, expected 50", log_probs.len())))?;
        Ok(KcPrediction { id, probability, log_probs })
    }

    /// Preprocesses a raw frame with the card's settings and classifies it.
    pub fn classify_frame(
        &self,
        frame: &DepthFrame,
        mask: Option<&Mask>,
        shape: Shape,
        restrict: bool,
    ) -> Result<KcPrediction, InferError> {
        let input = self.card.preprocess.apply(frame, mask)?;
        self.classify(&input, shape, restrict)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::card::{GarNetTarget, SAFETENSORS_FILE, WeightsFile};
    use crate::preprocess::Preprocess;
    use rand::{Rng, SeedableRng};
    use tract_onnx::prelude::Framework;

    fn arch() -> Architecture {
        Architecture { width: 2, input_size: 64, head: 8, shape_embedding: 4 }
    }

    /// Every parameter of `network` at `arch`'s sizes, as the tch networks name them, with
    /// random values (batch-norm variances positive).
    fn random_weights(network: Network, a: Architecture, seed: u64) -> Weights {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut w = Weights::default();
        let mut put = |w: &mut Weights, name: String, shape: Vec<usize>, positive: bool| {
            let n = shape.iter().product();
            let data = (0..n)
                .map(|_| if positive { rng.random_range(0.5..1.5) } else { rng.random_range(-0.5..0.5) })
                .collect();
            w.insert(name, shape, data);
        };
        let mut conv_bn = |w: &mut Weights, conv: String, bn: String, shape: [usize; 4]| {
            put(w, format!("{conv}.weight"), shape.to_vec(), false);
            put(w, format!("{bn}.weight"), vec![shape[0]], true);
            put(w, format!("{bn}.bias"), vec![shape[0]], false);
            put(w, format!("{bn}.running_mean"), vec![shape[0]], false);
            put(w, format!("{bn}.running_var"), vec![shape[0]], true);
        };
        let width = a.width as usize;
        conv_bn(&mut w, "backbone.conv1".into(), "backbone.bn1".into(), [width, 1, 7, 7]);
        let mut cin = width;
        for (i, mult) in [1, 2, 4, 8].into_iter().enumerate() {
            let cout = width * mult;
            for b in 0..2 {
                let p = format!("backbone.layer{}.{b}", i + 1);
                let bin = if b == 0 { cin } else { cout };
                conv_bn(&mut w, format!("{p}.conv1"), format!("{p}.bn1"), [cout, bin, 3, 3]);
                conv_bn(&mut w, format!("{p}.conv2"), format!("{p}.bn2"), [cout, cout, 3, 3]);
                if b == 0 && i > 0 {
                    conv_bn(&mut w, format!("{p}.downsample.0"), format!("{p}.downsample.1"), [cout, bin, 1, 1]);
                }
            }
            cin = cout;
        }
        let (f, h, e) = (a.features() as usize, a.head as usize, a.shape_embedding as usize);
        let mut rng2 = rand_chacha::ChaCha8Rng::seed_from_u64(seed + 1);
        let mut linear = |w: &mut Weights, name: &str, cin: usize, cout: usize| {
            let s = 1.0 / (cin as f32).sqrt();
            w.insert(
                format!("{name}.weight"),
                vec![cout, cin],
                (0..cin * cout).map(|_| rng2.random_range(-s..s)).collect(),
            );
            w.insert(format!("{name}.bias"), vec![cout], (0..cout).map(|_| rng2.random_range(-s..s)).collect());
        };
        let prelu = |w: &mut Weights, name: &str| w.insert(format!("{name}.weight"), vec![1], vec![0.25]);
        match network {
            Network::GarNet { .. } => {
                linear(&mut w, "head.0", f, h);
                prelu(&mut w, "head.1");
                linear(&mut w, "head.2", h, h);
                prelu(&mut w, "head.3");
                linear(&mut w, "head.4", h, 2);
            }
            Network::KcNet => {
                linear(&mut w, "image.0", f, h);
                prelu(&mut w, "image.1");
                linear(&mut w, "shape.0", 5, e);
                prelu(&mut w, "shape.1");
                linear(&mut w, "fused.0", h + e, h + e);
                prelu(&mut w, "fused.1");
                linear(&mut w, "fused.2", h + e, KCNET_CLASSES);
            }
        }
        w
    }

    fn safetensors_bytes(w: &Weights) -> Vec<u8> {
        let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = w
            .tensors
            .iter()
            .map(|(k, p)| (k.clone(), p.shape.clone(), p.data.iter().flat_map(|v| v.to_le_bytes()).collect()))
            .collect();
        let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = bytes
            .iter()
            .map(|(k, s, b)| {
                (k.clone(), safetensors::tensor::TensorView::new(safetensors::Dtype::F32, s.clone(), b).unwrap())
            })
            .collect();
        safetensors::serialize(views, None).unwrap()
    }

    /// A model folder: card and safetensors weights with the card's size and hash.
    fn folder(network: Network, w: &Weights) -> (tempfile::TempDir, ModelCard) {
        let dir = tempfile::tempdir().unwrap();
        let bytes = safetensors_bytes(w);
        std::fs::write(dir.path().join(SAFETENSORS_FILE), &bytes).unwrap();
        let mut card = ModelCard::new(network, arch(), Preprocess::new(64));
        card.weights = WeightsFile {
            format: WeightsFormat::Safetensors,
            file: SAFETENSORS_FILE.into(),
            bytes: bytes.len() as u64,
            sha256: drape_core::sha256_hex(&bytes),
        };
        card.save(dir.path()).unwrap();
        (dir, card)
    }

    fn image(seed: u64) -> Vec<f32> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..64 * 64).map(|_| rng.random_range(-1.0..1.0)).collect()
    }

    const GARNET: Network = Network::GarNet { target: GarNetTarget::Shape };

    #[test]
    fn a_garnet_runs_and_its_exported_file_gives_the_same_points() {
        let (dir, _) = folder(GARNET, &random_weights(GARNET, arch(), 1));
        let net = OnnxGarNet::load(dir.path()).unwrap();
        let (a, b) = (net.embed(&image(1)).unwrap(), net.embed(&image(2)).unwrap());
        assert!(a.iter().chain(&b).all(|v| v.is_finite()));
        assert_ne!(a, b, "different images map to different points");
        assert_eq!(net.embed(&image(1)).unwrap(), a, "inference is deterministic");
        // The exported file is a standalone ONNX model with the same outputs.
        let out = dir.path().join("garnet.onnx");
        assert!(export(dir.path(), &out).unwrap() > 0);
        let plan = tract_onnx::onnx().model_for_path(&out).unwrap().into_optimized().unwrap().into_runnable().unwrap();
        let x = Tensor::from_shape(&[1, 1, 64, 64], &image(1)).unwrap();
        let y = plan.run(tvec!(x.into_tvalue())).unwrap();
        let y: Vec<f32> = y[0].to_plain_array_view::<f32>().unwrap().iter().copied().collect();
        assert_eq!([y[0] as f64, y[1] as f64], a);
        // Without fitted regions there is no decision rule to run.
        assert!(net.rule().unwrap_err().to_string().contains("no fitted GSM regions"));
        assert!(net.embed(&[0.0; 10]).unwrap_err().to_string().contains("64x64"));
    }

    #[test]
    fn a_kcnet_gives_fifty_log_probabilities_and_restricts_to_the_shape() {
        let (dir, _) = folder(Network::KcNet, &random_weights(Network::KcNet, arch(), 2));
        let net = OnnxKcNet::load(dir.path()).unwrap();
        for shape in Shape::ALL {
            let lp = net.log_probs(&image(3), shape).unwrap();
            let mass: f64 = lp.iter().map(|v| (*v as f64).exp()).sum();
            assert!((mass - 1.0).abs() < 1e-4, "log-softmax: {mass}");
            let r = net.classify(&image(3), shape, true).unwrap();
            assert_eq!(r.id.shape, shape);
            assert!(r.probability > 0.0 && r.probability <= 1.0);
        }
        // The shape input matters.
        assert_ne!(net.log_probs(&image(3), Shape::Towel).unwrap(), net.log_probs(&image(3), Shape::Jeans).unwrap());
        assert!(OnnxGarNet::load(dir.path()).unwrap_err().to_string().contains("KcNet model"));
    }

    #[test]
    fn weights_of_another_network_are_refused_with_the_tensor_named() {
        let good = random_weights(GARNET, arch(), 3);
        let mut missing = good.clone();
        missing.tensors.remove("backbone.layer3.0.downsample.1.running_var");
        let (dir, _) = folder(GARNET, &missing);
        let e = OnnxGarNet::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("no tensor `backbone.layer3.0.downsample.1.running_var`"), "{e}");
        let mut reshaped = good.clone();
        reshaped.insert("head.4.weight", vec![3, 8], vec![0.0; 24]);
        let (dir, _) = folder(GARNET, &reshaped);
        let e = OnnxGarNet::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("`head.4.weight` has shape [3, 8]") && e.contains("[2, 8]"), "{e}");
        let mut extra = good.clone();
        extra.insert("head.5.weight", vec![1], vec![1.0]);
        let (dir, _) = folder(GARNET, &extra);
        let e = OnnxGarNet::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("1 tensors the card's network does not have, first `head.5.weight`"), "{e}");
        // A TorchScript module needs libtorch.
        let (dir, mut card) = folder(GARNET, &good);
        card.weights.format = WeightsFormat::TorchScript;
        card.save(dir.path()).unwrap();
        let e = OnnxGarNet::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("only libtorch runs"), "{e}");
        // Bytes that are not safetensors at all.
        assert!(Weights::from_safetensors(b"not a tensor file").unwrap_err().contains("not a safetensors file"));
    }

    #[test]
    fn half_precision_values_convert_exactly() {
        for (h, f) in
            [(0x3c00, 1.0f32), (0xc000, -2.0), (0x3555, 0.333_251_95), (0x0001, 5.960_464_5e-8), (0x7bff, 65504.0)]
        {
            assert_eq!(f16_to_f32(h), f, "{h:#06x}");
        }
        assert!(f16_to_f32(0x7c00).is_infinite() && f16_to_f32(0x7e00).is_nan());
    }
}
