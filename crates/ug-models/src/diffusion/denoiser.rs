//! The denoiser (SPEC §5.3): predicts the clean window x̂0 from x_t, the step, the audio
//! features, the style and the seed gesture.

use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::activation::silu;
use burn::tensor::{Device, Int, Tensor, TensorData};

use super::DenoiserConfig;
use super::engine::{DenoiserEngine, EngineLayer};
use super::layers::{EncoderLayer, LocalAttention, merge_heads, rope, rope_tables, split_heads, timestep_encoding};
use super::schedule::STEPS;
use crate::kernels::Dense;
use crate::values;

/// The parts of the conditioning that do not depend on x_t or the step: computed once per window
/// and reused at every sampling step.
#[derive(Clone, Debug)]
pub struct Condition {
    /// `(batch, style_emb)`: the (masked) style token.
    pub style: Tensor<2>,
    /// `(batch, seed_emb)`: the seed token (a masked seed gives the bias alone).
    pub seed: Tensor<2>,
    /// `(batch, frames, audio_emb)`: projected audio features.
    pub audio: Tensor<3>,
}

impl Condition {
    /// Stacks conditions along the batch (e.g. the two branches of a guided step).
    pub fn cat(parts: Vec<Condition>) -> Condition {
        let style = Tensor::cat(parts.iter().map(|c| c.style.clone()).collect(), 0);
        let seed = Tensor::cat(parts.iter().map(|c| c.seed.clone()).collect(), 0);
        let audio = Tensor::cat(parts.into_iter().map(|c| c.audio).collect(), 0);
        Condition { style, seed, audio }
    }
}

/// The denoiser network.
#[derive(Module, Debug)]
pub struct Denoiser {
    time1: Linear,
    time2: Linear,
    style: Linear,
    seed: Linear,
    audio: Linear,
    pose: Linear,
    fusion: Linear,
    local: LocalAttention,
    layers: Vec<EncoderLayer>,
    output: Linear,
    timestep_table: Tensor<2>,
    cos: Tensor<2>,
    sin: Tensor<2>,
    /// Blocks the compat profile rotates the token sequence in before the stack (0 in paper).
    rotate_blocks: usize,
}

impl Denoiser {
    /// Builds the network (burn's default initialisation, seeded by the device).
    pub fn new(c: &DenoiserConfig, device: &Device) -> Result<Denoiser, crate::ModelError> {
        c.validate()?;
        let d = c.d_model;
        let table: Vec<f32> = (0..STEPS).flat_map(|t| timestep_encoding(t, d)).collect();
        let compat = c.profile.is_compat();
        // paper: per-head RoPE tables of the stack; compat: the tables of the pre-rotation, in
        // blocks of the cross-local attention's head width.
        let rotary_width = if compat { d / c.local_heads } else { d / c.heads };
        let (cos, sin) = rope_tables(c.window + 1, rotary_width, device);
        let lin = |i, o| LinearConfig::new(i, o).init(device);
        let layer = |_| {
            let l = EncoderLayer::new(d, c.heads, c.ffn, c.dropout, device);
            if compat { l.without_rope() } else { l }
        };
        Ok(Denoiser {
            time1: lin(d, d),
            time2: lin(d, d),
            style: lin(7, c.style_emb),
            seed: lin(c.x_dim * c.seed_frames, c.seed_emb),
            audio: lin(c.audio_dim, c.audio_emb),
            pose: lin(c.x_dim, d),
            fusion: lin(2 * d + c.audio_emb, d),
            local: LocalAttention::new(d, c.local_heads, c.window, c.local_window, c.dropout, device)
                .with_rotated_values(compat),
            layers: (0..c.layers).map(layer).collect(),
            output: lin(d, c.x_dim),
            timestep_table: Tensor::from_data(TensorData::new(table, [STEPS, d]), device),
            cos,
            sin,
            rotate_blocks: if compat { c.local_heads } else { 0 },
        })
    }

    /// The step-independent conditioning. `audio` is `(batch, frames, audio_dim)` standardised
    /// features, `style` `(batch, 7)`, `seed` `(batch, x_dim, seed_frames)`; the masks are 1 to
    /// keep and 0 to drop (style after its linear layer, seed before — SPEC Q27).
    pub fn condition(
        &self,
        audio: Tensor<3>,
        style: Tensor<2>,
        seed: Tensor<3>,
        style_keep: Tensor<1>,
        seed_keep: Tensor<1>,
    ) -> Condition {
        let [b, x_dim, frames] = seed.dims();
        let style = self.style.forward(style) * style_keep.unsqueeze_dim(1);
        let flat = seed.reshape([b, x_dim * frames]) * seed_keep.unsqueeze_dim(1);
        Condition { style, seed: self.seed.forward(flat), audio: self.audio.forward(audio) }
    }

    /// Predicts x̂0 `(batch, x_dim, frames)` from x_t `(batch, x_dim, frames)` at code steps
    /// `steps` (one per batch row).
    pub fn forward(&self, x_t: Tensor<3>, steps: &[usize], cond: &Condition) -> Tensor<3> {
        let [b, _, t] = x_t.dims();
        let device = x_t.device();
        let idx = Tensor::<1, Int>::from_data(
            TensorData::new(steps.iter().map(|&s| s as i64).collect::<Vec<_>>(), [b]),
            &device,
        );
        let e_t = self.time2.forward(silu(self.time1.forward(self.timestep_table.clone().select(0, idx))));
        let c = Tensor::cat(vec![cond.style.clone(), cond.seed.clone()], 1) + e_t;
        let h = self.pose.forward(x_t.swap_dims(1, 2));
        let c_seq = c.clone().unsqueeze_dim::<3>(1).repeat_dim(1, t);
        let u = self.fusion.forward(Tensor::cat(vec![c_seq, h, cond.audio.clone()], 2));
        let o = self.local.forward(u);
        let mut v = Tensor::cat(vec![c.unsqueeze_dim::<3>(1), o], 1);
        if self.rotate_blocks > 0 {
            v = merge_heads(rope(split_heads(v, self.rotate_blocks), &self.cos, &self.sin));
        }
        for layer in &self.layers {
            v = layer.forward(v, &self.cos, &self.sin);
        }
        self.output.forward(v.narrow(1, 1, t)).swap_dims(1, 2)
    }

    /// The network's CPU inference engine for sampling ([`DenoiserEngine`]): its weights copied
    /// (later changes to `self` are not seen). `c` is the configuration it was built from.
    pub fn engine(&self, c: &DenoiserConfig) -> DenoiserEngine {
        let dense = |l: &Linear| {
            let [input, output] = l.weight.val().dims();
            let bias = l.bias.as_ref().map_or_else(|| vec![0.0; output], |b| values(b.val()));
            Dense { weight: values(l.weight.val()), bias, input, output }
        };
        let rows = |l: &Linear, from: usize, to: usize, bias: bool| {
            let full = dense(l);
            let o = full.output;
            Dense {
                weight: full.weight[from * o..to * o].to_vec(),
                bias: if bias { full.bias } else { vec![0.0; o] },
                input: to - from,
                output: o,
            }
        };
        let d = c.d_model;
        let compat = c.profile.is_compat();
        let norm = |n: &burn::nn::LayerNorm| {
            let g = values(n.gamma.val());
            let b = n.beta.as_ref().map_or_else(|| vec![0.0; g.len()], |b| values(b.val()));
            (g, b)
        };
        let table = |t: &Tensor<2>| values(t.clone());
        let (local_cos, local_sin) = rope_tables(c.window, d / c.local_heads, &self.cos.device());
        DenoiserEngine {
            d,
            x_dim: c.x_dim,
            window: c.window,
            heads: c.heads,
            local_heads: c.local_heads,
            local_window: c.local_window,
            rope_in_layers: !compat,
            rotate_values: compat,
            rotate_blocks: self.rotate_blocks,
            time1: dense(&self.time1),
            time2: dense(&self.time2),
            pose: dense(&self.pose),
            fusion_c: rows(&self.fusion, 0, d, true),
            fusion_h: rows(&self.fusion, d, 2 * d, false),
            fusion_a: rows(&self.fusion, 2 * d, 2 * d + c.audio_emb, false),
            output: dense(&self.output),
            layers: self
                .layers
                .iter()
                .map(|l| EngineLayer {
                    in_proj: dense(&l.in_proj),
                    out_proj: dense(&l.out_proj),
                    linear1: dense(&l.linear1),
                    linear2: dense(&l.linear2),
                    norm1: norm(&l.norm1),
                    norm2: norm(&l.norm2),
                })
                .collect(),
            timestep_table: table(&self.timestep_table),
            local_cos: table(&local_cos),
            local_sin: table(&local_sin),
            stack_cos: table(&self.cos),
            stack_sin: table(&self.sin),
            stack_width: if compat { d / c.local_heads } else { d / c.heads },
        }
    }
}
