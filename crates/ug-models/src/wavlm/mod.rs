//! WavLM (Chen et al. 2022) for inference on burn, loaded from published checkpoints: the
//! speech features the paper conditions on (the last layer of WavLM Large, 1024-d at 50 Hz).
//!
//! Architecture, as in Hugging Face's `WavLMModel` and Microsoft's original:
//! - convolutional feature extractor (7 layers, total stride 320, receptive field 400) with a
//!   layer norm after every convolution (Large) or a per-channel group norm after the first
//!   (Base), GELU after each;
//! - feature projection: layer norm (its output is `extract_features`), then a linear layer;
//! - a grouped positional convolution with weight norm (the last output frame dropped for even
//!   kernels), GELU, added to the input of the transformer;
//! - transformer layers with gated relative position bias: the bias of bucketed relative
//!   distances, learnt in the first layer and shared by all, is scaled per head and query by a
//!   gate computed from the layer's input; pre-LN (Large, with a final layer norm) or post-LN
//!   (Base, with the layer norm before the first layer).
//!
//! Hidden states are numbered as Hugging Face does: state 0 is the transformer's input and state
//! N the output of layer N. The last hidden state (what the paper uses) is the output of the last
//! layer after the encoder's final layer norm in the pre-LN layout, and the last layer's output
//! itself in the post-LN layout (as `transformers` 5.27 returns them: its `hidden_states[-1]` of a
//! pre-LN model is the output before that norm).
//!
//! The model is frozen: tensors, not trainable modules.

mod config;
mod engine;
pub mod weights;

use std::path::Path;

use burn::tensor::activation::{gelu, sigmoid, softmax};
use burn::tensor::module::conv1d;
use burn::tensor::ops::ConvOptions;
use burn::tensor::{Device, Tensor, TensorData};
pub use config::{ExtractorNorm, MicrosoftConfig, WavLmConfig, parse_conv_layers};
pub use engine::WavLmEngine;
use weights::{Entry, StateDict};

/// Why a WavLM checkpoint could not be used.
#[derive(Debug, thiserror::Error)]
pub enum WavLmError {
    /// A file could not be read.
    #[error("{0}: {1}")]
    Io(String, std::io::Error),
    /// The file is not a checkpoint this port reads.
    #[error("{0}")]
    Format(String),
    /// The configuration is missing or wrong.
    #[error("{0}")]
    Config(String),
    /// The state dict lacks a tensor the configuration needs.
    #[error("missing key '{0}' in the checkpoint")]
    Missing(String),
    /// The state dict has tensors the configuration does not use.
    #[error("unexpected key{} in the checkpoint: {}", if .0.len() > 1 { "s" } else { "" }, .0.join(", "))]
    Unexpected(Vec<String>),
    /// A tensor has the wrong shape.
    #[error("'{key}' has shape {found:?}; the configuration needs {expected:?}")]
    Shape {
        /// The key.
        key: String,
        /// Its shape in the file.
        found: Vec<usize>,
        /// The shape the configuration implies.
        expected: Vec<usize>,
    },
}

/// Keys a checkpoint may hold that inference does not use.
const UNUSED: &[&str] = &["masked_spec_embed"];

/// Frames per chunk of [`WavLm::features`] (20 s of speech at 50 frames per second).
pub const CHUNK_FRAMES: usize = 1000;
/// Frames of context on each side of a chunk in [`WavLm::features`] (4 s).
pub const CONTEXT_FRAMES: usize = 200;

struct Norm {
    weight: Tensor<1>,
    bias: Tensor<1>,
    eps: f64,
}

impl Norm {
    /// (x − mean)/√(var + eps) over dimension 2 of a 3-d tensor.
    fn standardised(&self, x: Tensor<3>) -> Tensor<3> {
        let centred = x.clone() - x.mean_dim(2);
        let var = centred.clone().powi_scalar(2).mean_dim(2);
        centred / (var + self.eps).sqrt()
    }

    /// Layer norm over the last dimension of `(B, T, C)`.
    fn last(&self, x: Tensor<3>) -> Tensor<3> {
        let y = self.standardised(x);
        y * self.weight.clone().unsqueeze_dims::<3>(&[0, 1]) + self.bias.clone().unsqueeze_dims::<3>(&[0, 1])
    }

    /// Per-channel norm over time of `(B, C, T)` (a group norm with one group per channel).
    fn over_time(&self, x: Tensor<3>) -> Tensor<3> {
        let y = self.standardised(x);
        y * self.weight.clone().unsqueeze_dims::<3>(&[0, 2]) + self.bias.clone().unsqueeze_dims::<3>(&[0, 2])
    }
}

struct Dense {
    /// `(in, out)`, the transpose of PyTorch's `(out, in)`.
    weight: Tensor<2>,
    bias: Tensor<1>,
}

impl Dense {
    fn forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        let dims = x.dims();
        let [inp, out] = self.weight.dims();
        let rows = dims.iter().product::<usize>() / inp;
        let y = x.reshape([rows, inp]).matmul(self.weight.clone()) + self.bias.clone().unsqueeze::<2>();
        let mut shape = dims;
        shape[D - 1] = out;
        y.reshape(shape)
    }
}

struct ConvLayer {
    weight: Tensor<3>,
    bias: Option<Tensor<1>>,
    stride: usize,
    norm: Option<Norm>,
}

struct Layer {
    q: Dense,
    k: Dense,
    v: Dense,
    out: Dense,
    gate: Dense,
    /// `(1, heads, 1, 1)`.
    gate_const: Tensor<4>,
    attn_norm: Norm,
    ff_in: Dense,
    ff_out: Dense,
    ff_norm: Norm,
}

/// The outputs of one forward pass, batch first.
pub struct WavLmOutput {
    /// Conv features after the feature projection's layer norm, `(B, T, conv channels)`.
    pub extract_features: Tensor<3>,
    /// Hidden states 0 … up to the requested layer, each `(B, T, hidden)`.
    pub hidden_states: Vec<Tensor<3>>,
    /// The model's output (see the module documentation), when every layer ran.
    pub last_hidden_state: Option<Tensor<3>>,
}

impl WavLmOutput {
    /// Hidden state `layer`, or the last hidden state for `None`.
    pub fn state(&self, layer: Option<usize>) -> Option<Tensor<3>> {
        match layer {
            None => self.last_hidden_state.clone(),
            Some(n) => self.hidden_states.get(n).cloned(),
        }
    }
}

/// A loaded WavLM model.
pub struct WavLm {
    config: WavLmConfig,
    conv: Vec<ConvLayer>,
    proj_norm: Norm,
    proj: Dense,
    pos_weight: Tensor<3>,
    pos_bias: Tensor<1>,
    encoder_norm: Norm,
    layers: Vec<Layer>,
    /// The relative-position embedding `(buckets, heads)`, kept on the host to build biases.
    rel_embed: Vec<f32>,
    device: Device,
    /// The CPU inference engine's copy of the weights, made on first use.
    engine: std::sync::OnceLock<WavLmEngine>,
}

/// Takes tensors out of a canonical state dict, checking shapes, or (with `random`) makes them:
/// norms start at weight 1 and bias 0, everything else uniform in ±1/√fan-in.
struct Taker {
    dict: StateDict,
    device: Device,
    random: Option<rand_chacha::ChaCha8Rng>,
}

impl Taker {
    fn entry(&mut self, key: &str, shape: &[usize]) -> Result<Entry, WavLmError> {
        if let Some(rng) = &mut self.random {
            use rand::RngExt;
            let n: usize = shape.iter().product();
            let norm = key.contains("layer_norm.");
            let values = if norm {
                vec![if key.ends_with(".weight") { 1.0 } else { 0.0 }; n]
            } else {
                let fan_in = if shape.len() > 1 { shape[1..].iter().product::<usize>() } else { shape[0] };
                let a = 1.0 / (fan_in.max(1) as f32).sqrt();
                (0..n).map(|_| rng.random_range(-a..a)).collect()
            };
            return Ok(Entry { shape: shape.to_vec(), values });
        }
        let e = self.dict.remove(key).ok_or_else(|| WavLmError::Missing(key.to_string()))?;
        if e.shape != shape {
            return Err(WavLmError::Shape { key: key.into(), found: e.shape, expected: shape.to_vec() });
        }
        Ok(e)
    }

    fn tensor<const D: usize>(&mut self, key: &str, shape: [usize; D]) -> Result<Tensor<D>, WavLmError> {
        let e = self.entry(key, &shape)?;
        Ok(Tensor::from_data(TensorData::new(e.values, shape), &self.device))
    }

    fn norm(&mut self, prefix: &str, width: usize, eps: f64) -> Result<Norm, WavLmError> {
        Ok(Norm {
            weight: self.tensor(&format!("{prefix}.weight"), [width])?,
            bias: self.tensor(&format!("{prefix}.bias"), [width])?,
            eps,
        })
    }

    fn dense(&mut self, prefix: &str, inp: usize, out: usize) -> Result<Dense, WavLmError> {
        let w: Tensor<2> = self.tensor(&format!("{prefix}.weight"), [out, inp])?;
        Ok(Dense { weight: w.transpose(), bias: self.tensor(&format!("{prefix}.bias"), [out])? })
    }
}

impl WavLm {
    /// Builds the model from a state dict in any supported naming scheme. Every tensor the
    /// configuration needs must be there with its shape, and nothing else may be.
    pub fn from_state_dict(config: WavLmConfig, dict: StateDict, device: &Device) -> Result<WavLm, WavLmError> {
        let t = Taker { dict: weights::canonicalise(dict)?, device: device.clone(), random: None };
        WavLm::build(config, t)
    }

    /// A model with random weights (for benchmarks and tests of shapes and speed).
    pub fn random(config: WavLmConfig, seed: u64, device: &Device) -> Result<WavLm, WavLmError> {
        use rand::SeedableRng;
        let rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        WavLm::build(config, Taker { dict: StateDict::new(), device: device.clone(), random: Some(rng) })
    }

    fn build(config: WavLmConfig, mut t: Taker) -> Result<WavLm, WavLmError> {
        config.validate()?;
        let device = t.device.clone();
        let eps = config.eps;
        let mut conv = Vec::new();
        let mut channels = 1;
        for (i, &(out, kernel, stride)) in config.conv.iter().enumerate() {
            let p = format!("feature_extractor.conv_layers.{i}");
            let weight = t.tensor(&format!("{p}.conv.weight"), [out, channels, kernel])?;
            let bias = if config.conv_bias { Some(t.tensor(&format!("{p}.conv.bias"), [out])?) } else { None };
            let norm = match config.extractor_norm {
                ExtractorNorm::Layer => Some(t.norm(&format!("{p}.layer_norm"), out, eps)?),
                ExtractorNorm::Group if i == 0 => Some(t.norm(&format!("{p}.layer_norm"), out, eps)?),
                ExtractorNorm::Group => None,
            };
            conv.push(ConvLayer { weight, bias, stride, norm });
            channels = out;
        }
        let h = config.hidden;
        let proj_norm = t.norm("feature_projection.layer_norm", channels, eps)?;
        let proj = t.dense("feature_projection.projection", channels, h)?;
        let pos_weight =
            t.tensor("encoder.pos_conv_embed.conv.weight", [h, h / config.pos_conv_groups, config.pos_conv_kernel])?;
        let pos_bias = t.tensor("encoder.pos_conv_embed.conv.bias", [h])?;
        let encoder_norm = t.norm("encoder.layer_norm", h, eps)?;
        let heads = config.heads;
        let rel_embed =
            t.entry("encoder.layers.0.attention.rel_attn_embed.weight", &[config.num_buckets, heads])?.values;
        let mut layers = Vec::new();
        for n in 0..config.layers {
            let p = format!("encoder.layers.{n}");
            layers.push(Layer {
                q: t.dense(&format!("{p}.attention.q_proj"), h, h)?,
                k: t.dense(&format!("{p}.attention.k_proj"), h, h)?,
                v: t.dense(&format!("{p}.attention.v_proj"), h, h)?,
                out: t.dense(&format!("{p}.attention.out_proj"), h, h)?,
                gate: t.dense(&format!("{p}.attention.gru_rel_pos_linear"), h / heads, 8)?,
                gate_const: t.tensor(&format!("{p}.attention.gru_rel_pos_const"), [1, heads, 1, 1])?,
                attn_norm: t.norm(&format!("{p}.layer_norm"), h, eps)?,
                ff_in: t.dense(&format!("{p}.feed_forward.intermediate_dense"), h, config.intermediate)?,
                ff_out: t.dense(&format!("{p}.feed_forward.output_dense"), config.intermediate, h)?,
                ff_norm: t.norm(&format!("{p}.final_layer_norm"), h, eps)?,
            });
        }
        for k in UNUSED {
            t.dict.remove(*k);
        }
        if !t.dict.is_empty() {
            return Err(WavLmError::Unexpected(t.dict.into_keys().collect()));
        }
        Ok(WavLm {
            config,
            conv,
            proj_norm,
            proj,
            pos_weight,
            pos_bias,
            encoder_norm,
            layers,
            rel_embed,
            device,
            engine: std::sync::OnceLock::new(),
        })
    }

    /// Opens a checkpoint: a folder in the model-hub layout (`config.json` with
    /// `model.safetensors` or `pytorch_model.bin`), such a weights file with `config.json`
    /// beside it, or Microsoft's `WavLM-Large.pt` (weights under `model`, config under `cfg`).
    pub fn open(path: &Path, device: &Device) -> Result<WavLm, WavLmError> {
        let io = |e| WavLmError::Io(path.display().to_string(), e);
        let (weights, config_json) = if path.is_dir() {
            let weights = ["model.safetensors", "pytorch_model.bin"].iter().map(|f| path.join(f)).find(|p| p.is_file());
            let weights = weights.ok_or_else(|| {
                WavLmError::Format(format!(
                    "{}: no model.safetensors or pytorch_model.bin in the folder",
                    path.display()
                ))
            })?;
            (weights, Some(path.join("config.json")))
        } else if path.is_file() {
            let beside = path.parent().map(|d| d.join("config.json")).filter(|p| p.is_file());
            (path.to_path_buf(), beside)
        } else {
            return Err(io(std::io::Error::new(std::io::ErrorKind::NotFound, "no such file or folder")));
        };
        let mut head = [0u8; 8];
        {
            use std::io::Read;
            let mut f = std::fs::File::open(&weights).map_err(|e| WavLmError::Io(weights.display().to_string(), e))?;
            let _ = f.read(&mut head);
        }
        let is_safetensors = weights.extension().is_some_and(|e| e == "safetensors");
        let (dict, microsoft_cfg) = if is_safetensors {
            (weights::read_safetensors(&weights)?, None)
        } else if head.starts_with(b"PK") || head[0] == 0x80 {
            // A PyTorch file: Microsoft's {cfg, model} dictionary or a bare state dict.
            use burn::store::pytorch_reader::PytorchReader;
            match PytorchReader::load_config::<MicrosoftConfig, _>(&weights, Some("cfg")) {
                Ok(cfg) => (weights::read_pytorch(&weights, Some("model"))?, Some(cfg)),
                Err(_) => (weights::read_pytorch(&weights, None)?, None),
            }
        } else {
            return Err(WavLmError::Format(format!(
                "{}: neither safetensors nor a PyTorch checkpoint",
                weights.display()
            )));
        };
        let config = match (microsoft_cfg, config_json) {
            (Some(cfg), _) => WavLmConfig::from_microsoft(&cfg)?,
            (None, Some(json)) if json.is_file() => {
                let text = std::fs::read_to_string(&json).map_err(|e| WavLmError::Io(json.display().to_string(), e))?;
                WavLmConfig::from_hf_json(&text).map_err(|e| WavLmError::Config(format!("{}: {e}", json.display())))?
            }
            _ => {
                return Err(WavLmError::Config(format!(
                    "{}: no config.json beside the weights and no cfg inside them",
                    weights.display()
                )));
            }
        };
        WavLm::from_state_dict(config, dict, device)
    }

    /// The configuration.
    pub fn config(&self) -> &WavLmConfig {
        &self.config
    }

    /// Runs the model on `(B, samples)` waveforms and returns hidden states 0 … `up_to`
    /// (default: all, with the last hidden state).
    pub fn forward(&self, input: Tensor<2>, up_to: Option<usize>) -> WavLmOutput {
        let up_to = up_to.unwrap_or(self.config.layers).min(self.config.layers);
        let mut x: Tensor<3> = input.unsqueeze_dim(1);
        for layer in &self.conv {
            x = conv1d(x, layer.weight.clone(), layer.bias.clone(), ConvOptions::new([layer.stride], [0], [1], 1));
            x = match (&layer.norm, self.config.extractor_norm) {
                (Some(n), ExtractorNorm::Layer) => n.last(x.swap_dims(1, 2)).swap_dims(1, 2),
                (Some(n), ExtractorNorm::Group) => n.over_time(x),
                (None, _) => x,
            };
            x = gelu(x);
        }
        let features = self.proj_norm.last(x.swap_dims(1, 2));
        let mut h = self.proj.forward(features.clone());
        // Positional convolution ("same" padding, the extra frame of an even kernel dropped).
        let [_, t, _] = h.dims();
        let k = self.config.pos_conv_kernel;
        let options = ConvOptions::new([1], [k / 2], [1], self.config.pos_conv_groups);
        let pos = conv1d(h.clone().swap_dims(1, 2), self.pos_weight.clone(), Some(self.pos_bias.clone()), options);
        h = h + gelu(pos.narrow(2, 0, t)).swap_dims(1, 2);
        if !self.config.pre_ln {
            h = self.encoder_norm.last(h);
        }
        let bias = self.position_bias(t);
        let mut states = vec![h.clone()];
        for layer in self.layers.iter().take(up_to) {
            h = self.layer(layer, h, &bias);
            states.push(h.clone());
        }
        let last_hidden_state = (up_to == self.config.layers).then(|| {
            let last = h;
            if self.config.pre_ln { self.encoder_norm.last(last) } else { last }
        });
        WavLmOutput { extract_features: features, hidden_states: states, last_hidden_state }
    }

    /// The relative position bias `(1, heads, T, T)` from the bucket table.
    fn position_bias(&self, t: usize) -> Tensor<4> {
        let heads = self.config.heads;
        let mut bias = vec![0f32; heads * t * t];
        for i in 0..t {
            for j in 0..t {
                let b = bucket(j as i64 - i as i64, self.config.num_buckets, self.config.max_distance);
                for hh in 0..heads {
                    bias[(hh * t + i) * t + j] = self.rel_embed[b * heads + hh];
                }
            }
        }
        Tensor::from_data(TensorData::new(bias, [1, heads, t, t]), &self.device)
    }

    fn layer(&self, l: &Layer, x: Tensor<3>, bias: &Tensor<4>) -> Tensor<3> {
        if self.config.pre_ln {
            let a = self.attention(l, l.attn_norm.last(x.clone()), bias);
            let x = x + a;
            let f = l.ff_out.forward(gelu(l.ff_in.forward(l.ff_norm.last(x.clone()))));
            x + f
        } else {
            let a = self.attention(l, x.clone(), bias);
            let x = l.attn_norm.last(x + a);
            let f = l.ff_out.forward(gelu(l.ff_in.forward(x.clone())));
            l.ff_norm.last(x + f)
        }
    }

    fn attention(&self, l: &Layer, x: Tensor<3>, bias: &Tensor<4>) -> Tensor<3> {
        let [b, t, h] = x.dims();
        let heads = self.config.heads;
        let d = h / heads;
        let split = |y: Tensor<3>| y.reshape([b, t, heads, d]).swap_dims(1, 2);
        // Gate per head and query from the layer's input: σ(Linear(x_h)) summed in pairs of 4.
        let g = l.gate.forward(split(x.clone())).reshape([b, heads, t, 2, 4]).sum_dim(4).reshape([b, heads, t, 2]);
        let g = sigmoid(g);
        let (ga, gb) = (g.clone().narrow(3, 0, 1), g.narrow(3, 1, 1));
        let gate = ga * (gb * l.gate_const.clone() - 1.0) + 2.0;
        let q = split(l.q.forward(x.clone())) / (d as f64).sqrt();
        let k = split(l.k.forward(x.clone()));
        let v = split(l.v.forward(x));
        let scores = q.matmul(k.swap_dims(2, 3)) + gate * bias.clone();
        let y = softmax(scores, 3).matmul(v).swap_dims(1, 2).reshape([b, t, h]);
        l.out.forward(y)
    }

    /// The model's CPU inference engine (a copy of the weights, made on first call).
    pub fn engine(&self) -> &WavLmEngine {
        self.engine.get_or_init(|| WavLmEngine::new(self))
    }

    /// Features of one mono 16 kHz waveform from hidden state `layer` (default: the last
    /// hidden state, after the final layer norm of a pre-LN model),
    /// `frames × hidden` row-major. Long input is processed in chunks of `chunk` frames, each
    /// run with `context` frames of audio on both sides whose outputs are discarded, so memory
    /// is bounded by the chunk, not the file; within `context` frames of a chunk boundary the
    /// transformer sees less than the whole file (see [`WavLm::features_with`]).
    ///
    /// Runs on the CPU inference engine ([`WavLmEngine`]) unless `UNIGESTURE_ENGINE=burn` (or
    /// a GPU device) asks for burn's forward pass.
    pub fn features(&self, samples: &[f32], layer: Option<usize>) -> Vec<f32> {
        self.features_with(samples, layer, CHUNK_FRAMES, CONTEXT_FRAMES)
    }

    /// [`WavLm::features`] with an explicit chunk length and context, in frames (50 per second).
    ///
    /// A file of up to `chunk + 2·context` frames runs whole and gives exactly the model's
    /// output. Longer files run as chunks of `chunk` output frames, each with `context` frames
    /// of audio before and after (fewer at the ends); a chunk's output frames are cut from the
    /// middle of its run. The feature extractor's output is then exact; what changes is that
    /// attention and the positional convolution see only the chunk and its context, and, in the
    /// group-norm (Base) layout, that the first layer's normalisation statistics are the chunk's.
    pub fn features_with(&self, samples: &[f32], layer: Option<usize>, chunk: usize, context: usize) -> Vec<f32> {
        if crate::engine_wanted() {
            self.features_on_engine(samples, layer, chunk, context)
        } else {
            self.features_on_burn(samples, layer, chunk, context)
        }
    }

    /// [`WavLm::features_with`] on the inference engine, whatever the environment says.
    pub fn features_on_engine(&self, samples: &[f32], layer: Option<usize>, chunk: usize, context: usize) -> Vec<f32> {
        let engine = self.engine();
        self.chunked(samples, chunk, context, |input| engine.run(input, layer))
    }

    /// [`WavLm::features_with`] on burn's forward pass, whatever the environment says.
    pub fn features_on_burn(&self, samples: &[f32], layer: Option<usize>, chunk: usize, context: usize) -> Vec<f32> {
        self.chunked(samples, chunk, context, |input| self.burn_features(input, layer))
    }

    fn burn_features(&self, input: &[f32], layer: Option<usize>) -> (Vec<f32>, usize) {
        let x = Tensor::<1>::from_data(TensorData::new(input.to_vec(), [input.len()]), &self.device).unsqueeze::<2>();
        let result = self.forward(x, layer);
        let state = result.state(layer).unwrap_or(result.extract_features);
        let width = state.dims()[2];
        (crate::values(state), width)
    }

    /// The chunking of [`WavLm::features_with`] around `run`, which gives `(frames, width)`
    /// row-major features of a piece of audio and the width.
    fn chunked(
        &self,
        samples: &[f32],
        chunk: usize,
        context: usize,
        run: impl Fn(&[f32]) -> (Vec<f32>, usize),
    ) -> Vec<f32> {
        let hop = self.config.hop();
        let field = self.config.receptive_field();
        let total = self.config.frames(samples.len());
        let chunk = chunk.max(1);
        if total == 0 {
            return Vec::new();
        }
        if total <= chunk + 2 * context {
            return run(samples).0;
        }
        let mut out = Vec::new();
        let mut start = 0;
        while start < total {
            let end = (start + chunk).min(total);
            let (a, b) = (start.saturating_sub(context), (end + context).min(total));
            let input = &samples[a * hop..((b - 1) * hop + field).min(samples.len())];
            let (f, width) = run(input);
            out.extend_from_slice(&f[(start - a) * width..(end - a) * width]);
            start = end;
        }
        out
    }
}

/// The relative-position bucket of distance `rel` = key − query (bidirectional; half the
/// buckets for each sign, exact below a quarter of them, logarithmic up to `max_distance`).
/// Computed in f32 like the reference.
pub fn bucket(rel: i64, num_buckets: usize, max_distance: usize) -> usize {
    let half = (num_buckets / 2) as i64;
    let base = if rel > 0 { half } else { 0 };
    let n = rel.abs();
    let exact = half / 2;
    if n < exact {
        return (base + n) as usize;
    }
    let scale = (max_distance as f64 / exact as f64).ln() as f32;
    let large = (n as f32 / exact as f32).ln() / scale * (half - exact) as f32;
    let v = ((exact as f32 + large) as i64).min(half - 1);
    (base + v) as usize
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_of_the_reference_table() {
        // num_buckets 320, max distance 800 (WavLM Large): exact below 80 per side.
        assert_eq!(bucket(0, 320, 800), 0);
        assert_eq!(bucket(-5, 320, 800), 5);
        assert_eq!(bucket(5, 320, 800), 165);
        assert_eq!(bucket(79, 320, 800), 239);
        assert_eq!(bucket(80, 320, 800), 240);
        assert_eq!(bucket(-10_000, 320, 800), 159);
        assert_eq!(bucket(10_000, 320, 800), 319);
        // Monotone in distance on each side.
        let left: Vec<usize> = (0..900).map(|n| bucket(-n, 320, 800)).collect();
        assert!(left.windows(2).all(|w| w[0] <= w[1]));
    }
}
