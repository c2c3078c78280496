//! WavLM's inference engine on the CPU: the same network as [`WavLm::forward`](super::WavLm::forward)
//! with its weights copied into plain row-major buffers and run on [`crate::kernels`].
//!
//! - Activations stay time-major `(frames, channels)` from the first convolution on, so every
//!   strided convolution of the feature extractor is one GEMM whose input rows are overlapping
//!   windows of the previous output (row stride = stride × channels), with no im2col copy.
//! - The grouped positional convolution is one small GEMM per group and tap on strided rows, the
//!   groups in parallel.
//! - q, k and v come from one fused projection (q's rows pre-scaled by 1/√d); the gated relative
//!   position bias is built per head from a `2T − 1` table of bucket values instead of a
//!   `(heads, T, T)` tensor; heads run in parallel.
//!
//! It gives what the burn forward pass gives (to float rounding; see the parity tests) and is
//! what [`WavLm::features`](super::WavLm::features) runs on the CPU.

use rayon::prelude::*;

use super::{ExtractorNorm, WavLm, WavLmConfig, bucket};
use crate::kernels::{self, Dense, rows_par};

/// A convolution of the feature extractor as a GEMM: `(kernel · c_in, c_out)` weights whose row
/// `j · c_in + c` is tap `j` of input channel `c`.
#[derive(Clone, Debug)]
struct Conv {
    weight: Vec<f32>,
    bias: Vec<f32>,
    kernel: usize,
    stride: usize,
    c_in: usize,
    c_out: usize,
    norm: Option<(Vec<f32>, Vec<f32>)>,
}

#[derive(Clone, Debug)]
struct Layer {
    /// `h → 3h`: q (scaled by 1/√d), k, v side by side.
    qkv: Dense,
    out: Dense,
    /// `d → 8`, applied to every head's slice of the layer input.
    gate: Dense,
    /// Per head.
    gate_const: Vec<f32>,
    attn_norm: (Vec<f32>, Vec<f32>),
    ff_in: Dense,
    ff_out: Dense,
    ff_norm: (Vec<f32>, Vec<f32>),
}

/// WavLM's weights ready for [`WavLmEngine::run`].
#[derive(Clone, Debug)]
pub struct WavLmEngine {
    config: WavLmConfig,
    conv: Vec<Conv>,
    proj_norm: (Vec<f32>, Vec<f32>),
    proj: Dense,
    /// Per group and tap, the `(c, c)` block (input channel × output channel) of the group's
    /// `c = hidden / groups` channels: `[(g · kernel + j) · c + ci] · c + co`.
    pos_weight: Vec<f32>,
    pos_bias: Vec<f32>,
    encoder_norm: (Vec<f32>, Vec<f32>),
    layers: Vec<Layer>,
    /// `(buckets, heads)`.
    rel_embed: Vec<f32>,
    /// Attention scores held per block of queries ([`SCORE_BLOCK`]; smaller in tests).
    score_block: usize,
}

fn host<const D: usize>(t: &burn::tensor::Tensor<D>) -> Vec<f32> {
    crate::values(t.clone())
}

fn dense(d: &super::Dense) -> Dense {
    let [input, output] = d.weight.dims();
    Dense { weight: host(&d.weight), bias: host(&d.bias), input, output }
}

fn norm(n: &super::Norm) -> (Vec<f32>, Vec<f32>) {
    (host(&n.weight), host(&n.bias))
}

impl WavLmEngine {
    /// The engine form of `model` (a copy of its weights).
    pub fn new(model: &WavLm) -> WavLmEngine {
        let config = model.config.clone();
        let mut c_in = 1;
        let conv = model
            .conv
            .iter()
            .map(|l| {
                let [c_out, _, kernel] = l.weight.dims();
                let w = host(&l.weight);
                let mut weight = vec![0.0; kernel * c_in * c_out];
                for o in 0..c_out {
                    for c in 0..c_in {
                        for j in 0..kernel {
                            weight[(j * c_in + c) * c_out + o] = w[(o * c_in + c) * kernel + j];
                        }
                    }
                }
                let conv = Conv {
                    weight,
                    bias: l.bias.as_ref().map_or_else(|| vec![0.0; c_out], host),
                    kernel,
                    stride: l.stride,
                    c_in,
                    c_out,
                    norm: l.norm.as_ref().map(norm),
                };
                c_in = c_out;
                conv
            })
            .collect();
        let (h, groups, k) = (config.hidden, config.pos_conv_groups, config.pos_conv_kernel);
        let cg = h / groups;
        let w = host(&model.pos_weight);
        let mut pos_weight = vec![0.0; groups * k * cg * cg];
        for g in 0..groups {
            for co in 0..cg {
                for ci in 0..cg {
                    for j in 0..k {
                        pos_weight[((g * k + j) * cg + ci) * cg + co] = w[((g * cg + co) * cg + ci) * k + j];
                    }
                }
            }
        }
        let scale = 1.0 / ((h / config.heads) as f32).sqrt();
        let layers = model
            .layers
            .iter()
            .map(|l| {
                let (q, kk, v) = (dense(&l.q), dense(&l.k), dense(&l.v));
                let mut weight = vec![0.0; h * 3 * h];
                for r in 0..h {
                    let row = &mut weight[r * 3 * h..(r + 1) * 3 * h];
                    for (dst, src) in row[..h].iter_mut().zip(&q.weight[r * h..(r + 1) * h]) {
                        *dst = src * scale;
                    }
                    row[h..2 * h].copy_from_slice(&kk.weight[r * h..(r + 1) * h]);
                    row[2 * h..].copy_from_slice(&v.weight[r * h..(r + 1) * h]);
                }
                let bias = q.bias.iter().map(|b| b * scale).chain(kk.bias.iter().copied()).chain(v.bias).collect();
                Layer {
                    qkv: Dense { weight, bias, input: h, output: 3 * h },
                    out: dense(&l.out),
                    gate: dense(&l.gate),
                    gate_const: host(&l.gate_const),
                    attn_norm: norm(&l.attn_norm),
                    ff_in: dense(&l.ff_in),
                    ff_out: dense(&l.ff_out),
                    ff_norm: norm(&l.ff_norm),
                }
            })
            .collect();
        WavLmEngine {
            conv,
            proj_norm: norm(&model.proj_norm),
            proj: dense(&model.proj),
            pos_weight,
            pos_bias: host(&model.pos_bias),
            encoder_norm: norm(&model.encoder_norm),
            layers,
            rel_embed: model.rel_embed.clone(),
            config,
            score_block: SCORE_BLOCK,
        }
    }

    /// Hidden state `layer` of one waveform (as [`WavLmOutput::state`](super::WavLmOutput::state):
    /// `None` for the last hidden state; a layer past the last gives the extractor's features),
    /// `(frames, width)` row-major, with its width. Empty when the input is shorter than the
    /// receptive field.
    pub fn run(&self, samples: &[f32], layer: Option<usize>) -> (Vec<f32>, usize) {
        let c = &self.config;
        let eps = c.eps as f32;
        // Feature extractor, time-major from the start (the waveform is one channel).
        let mut x = samples.to_vec();
        let mut frames = samples.len();
        for conv in &self.conv {
            if frames < conv.kernel {
                return (Vec::new(), c.hidden);
            }
            let t = (frames - conv.kernel) / conv.stride + 1;
            let mut y = vec![0.0; t * conv.c_out];
            for row in y.chunks_exact_mut(conv.c_out) {
                row.copy_from_slice(&conv.bias);
            }
            kernels::matmul_strided(
                &mut y,
                conv.c_out,
                &x,
                conv.stride * conv.c_in,
                &conv.weight,
                t,
                conv.kernel * conv.c_in,
                conv.c_out,
                true,
                true,
            );
            match (&conv.norm, c.extractor_norm) {
                (Some((g, b)), ExtractorNorm::Layer) => {
                    rows_par(&mut y, conv.c_out, |r| kernels::layer_norm(r, conv.c_out, g, b, eps));
                }
                (Some((g, b)), ExtractorNorm::Group) => norm_over_time(&mut y, conv.c_out, g, b, eps),
                (None, _) => {}
            }
            rows_par(&mut y, conv.c_out, kernels::gelu);
            x = y;
            frames = t;
        }
        let channels = self.conv.last().map_or(1, |l| l.c_out);
        let t = frames;
        rows_par(&mut x, channels, |r| kernels::layer_norm(r, channels, &self.proj_norm.0, &self.proj_norm.1, eps));
        if layer.is_some_and(|n| n > c.layers) {
            return (x, channels);
        }
        let up_to = layer.unwrap_or(c.layers);
        let h = c.hidden;
        let mut hs = self.proj.forward(&x, t);
        drop(x);
        self.add_positional(&mut hs, t);
        if !c.pre_ln {
            rows_par(&mut hs, h, |r| kernels::layer_norm(r, h, &self.encoder_norm.0, &self.encoder_norm.1, eps));
        }
        let rel = self.relative_table(t);
        for l in self.layers.iter().take(up_to) {
            self.layer(l, &mut hs, t, &rel);
        }
        if layer.is_none() && c.pre_ln {
            rows_par(&mut hs, h, |r| kernels::layer_norm(r, h, &self.encoder_norm.0, &self.encoder_norm.1, eps));
        }
        (hs, h)
    }

    /// `h += GELU(pos_conv(h))`: the grouped convolution with "same" padding, the last output
    /// frame of an even kernel dropped.
    fn add_positional(&self, hs: &mut [f32], t: usize) {
        let c = &self.config;
        let (h, groups, k) = (c.hidden, c.pos_conv_groups, c.pos_conv_kernel);
        let (cg, pad) = (h / groups, k / 2);
        let src: &[f32] = hs;
        let per_group: Vec<Vec<f32>> = (0..groups)
            .into_par_iter()
            .map(|g| {
                let mut out = vec![0.0; t * cg];
                for row in out.chunks_exact_mut(cg) {
                    row.copy_from_slice(&self.pos_bias[g * cg..(g + 1) * cg]);
                }
                // Output frame f sees input frame f + j − pad through tap j.
                for j in 0..k {
                    let lo = pad.saturating_sub(j);
                    let hi = (t + pad).saturating_sub(j).min(t);
                    if lo >= hi {
                        continue;
                    }
                    let first = lo + j - pad;
                    kernels::matmul_strided(
                        &mut out[lo * cg..],
                        cg,
                        &src[first * h + g * cg..],
                        h,
                        &self.pos_weight[(g * k + j) * cg * cg..][..cg * cg],
                        hi - lo,
                        cg,
                        cg,
                        true,
                        false,
                    );
                }
                kernels::gelu(&mut out);
                out
            })
            .collect();
        for (g, out) in per_group.iter().enumerate() {
            for (row, add) in hs.chunks_exact_mut(h).zip(out.chunks_exact(cg)) {
                for (v, a) in row[g * cg..(g + 1) * cg].iter_mut().zip(add) {
                    *v += a;
                }
            }
        }
    }

    /// Per head, the bucket values of relative distances −(t − 1) … t − 1: `[head][rel + t − 1]`.
    fn relative_table(&self, t: usize) -> Vec<f32> {
        let c = &self.config;
        let width = 2 * t - 1;
        let mut table = vec![0.0; c.heads * width];
        for r in 0..width {
            let b = bucket(r as i64 - (t as i64 - 1), c.num_buckets, c.max_distance);
            for head in 0..c.heads {
                table[head * width + r] = self.rel_embed[b * c.heads + head];
            }
        }
        table
    }

    fn layer(&self, l: &Layer, x: &mut [f32], t: usize, rel: &[f32]) {
        let c = &self.config;
        let (h, eps) = (c.hidden, c.eps as f32);
        let ln =
            |v: &mut [f32], n: &(Vec<f32>, Vec<f32>)| rows_par(v, h, |r| kernels::layer_norm(r, h, &n.0, &n.1, eps));
        if c.pre_ln {
            let mut y = x.to_vec();
            ln(&mut y, &l.attn_norm);
            let a = self.attention(l, &y, t, rel);
            add(x, &a);
            y.copy_from_slice(x);
            ln(&mut y, &l.ff_norm);
            self.feed_forward(l, &y, x, t);
        } else {
            let a = self.attention(l, x, t, rel);
            add(x, &a);
            ln(x, &l.attn_norm);
            let y = x.to_vec();
            self.feed_forward(l, &y, x, t);
            ln(x, &l.ff_norm);
        }
    }

    /// `x += ff_out(GELU(ff_in(y)))`.
    fn feed_forward(&self, l: &Layer, y: &[f32], x: &mut [f32], t: usize) {
        let mut f = l.ff_in.forward(y, t);
        rows_par(&mut f, l.ff_in.output, kernels::gelu);
        for row in x.chunks_exact_mut(l.ff_out.output) {
            add(row, &l.ff_out.bias);
        }
        kernels::matmul(x, &f, &l.ff_out.weight, t, l.ff_out.input, l.ff_out.output, true);
    }

    /// Self-attention with the gated relative position bias, output projection included.
    fn attention(&self, l: &Layer, x: &[f32], t: usize, rel: &[f32]) -> Vec<f32> {
        let c = &self.config;
        let (h, heads) = (c.hidden, c.heads);
        let d = h / heads;
        let qkv = l.qkv.forward(x, t);
        // The gate per head and query: rows of `x` split into heads are `(t · heads, d)`.
        let g = l.gate.forward(x, t * heads);
        let sigmoid = |v: f32| 1.0 / (1.0 + (-v).exp());
        let width = 2 * t - 1;
        let per_head: Vec<Vec<f32>> = (0..heads)
            .into_par_iter()
            .map(|head| {
                let (mut q, mut kt, mut v) = (vec![0.0; t * d], vec![0.0; d * t], vec![0.0; t * d]);
                for i in 0..t {
                    let row = &qkv[i * 3 * h..(i + 1) * 3 * h];
                    q[i * d..(i + 1) * d].copy_from_slice(&row[head * d..(head + 1) * d]);
                    for (cc, val) in row[h + head * d..h + (head + 1) * d].iter().enumerate() {
                        kt[cc * t + i] = *val;
                    }
                    v[i * d..(i + 1) * d].copy_from_slice(&row[2 * h + head * d..2 * h + (head + 1) * d]);
                }
                let table = &rel[head * width..(head + 1) * width];
                // Queries a block at a time, so that the block's scores stay in cache between
                // the two products however long the input is.
                let block = (self.score_block / t).max(16).min(t);
                let mut o = vec![0.0; t * d];
                let mut scores = vec![0.0; block * t];
                for i0 in (0..t).step_by(block) {
                    let rows = block.min(t - i0);
                    let s = &mut scores[..rows * t];
                    kernels::matmul_serial(s, &q[i0 * d..(i0 + rows) * d], &kt, rows, d, t, false);
                    for (r, row) in s.chunks_exact_mut(t).enumerate() {
                        let i = i0 + r;
                        let gi = &g[(i * heads + head) * 8..][..8];
                        let a = sigmoid(gi[..4].iter().sum());
                        let b = sigmoid(gi[4..].iter().sum());
                        let gate = a * (b * l.gate_const[head] - 1.0) + 2.0;
                        // Key j is at distance j − i: table index j − i + t − 1.
                        for (sv, bias) in row.iter_mut().zip(&table[t - 1 - i..]) {
                            *sv += gate * bias;
                        }
                        kernels::softmax_rows(row, t, None);
                    }
                    kernels::matmul_serial(&mut o[i0 * d..(i0 + rows) * d], s, &v, rows, t, d, false);
                }
                o
            })
            .collect();
        let mut att = vec![0.0; t * h];
        for (head, o) in per_head.iter().enumerate() {
            for (row, src) in att.chunks_exact_mut(h).zip(o.chunks_exact(d)) {
                row[head * d..(head + 1) * d].copy_from_slice(src);
            }
        }
        l.out.forward(&att, t)
    }
}

/// Scores per block of queries in attention (1 MiB; at least 16 queries a block): 10 s of
/// speech (500 frames) in one block, a minute (3000) in blocks of 87 queries.
const SCORE_BLOCK: usize = 1 << 18;

fn add(x: &mut [f32], y: &[f32]) {
    for (a, b) in x.iter_mut().zip(y) {
        *a += b;
    }
}

/// Per-channel normalisation over time of `(frames, channels)` (a group norm with one group per
/// channel), statistics in f64.
fn norm_over_time(y: &mut [f32], channels: usize, gamma: &[f32], beta: &[f32], eps: f32) {
    let t = y.len() / channels;
    let mut mean = vec![0.0f64; channels];
    for row in y.chunks_exact(channels) {
        for (m, v) in mean.iter_mut().zip(row) {
            *m += f64::from(*v);
        }
    }
    mean.iter_mut().for_each(|m| *m /= t as f64);
    let mut var = vec![0.0f64; channels];
    for row in y.chunks_exact(channels) {
        for ((s, v), m) in var.iter_mut().zip(row).zip(&mean) {
            *s += (f64::from(*v) - m).powi(2);
        }
    }
    let scale: Vec<f32> = var.iter().zip(gamma).map(|(s, g)| g / ((s / t as f64) as f32 + eps).sqrt()).collect();
    let mean: Vec<f32> = mean.iter().map(|m| *m as f32).collect();
    for row in y.chunks_exact_mut(channels) {
        for (((v, m), s), b) in row.iter_mut().zip(&mean).zip(&scale).zip(beta) {
            *v = (*v - m) * s + b;
        }
    }
}

#[cfg(test)]
mod tests {
    use burn::tensor::{Tensor, TensorData};

    use super::super::{ExtractorNorm, WavLm, WavLmConfig};

    fn small(layout: ExtractorNorm, pos_conv_kernel: usize) -> WavLmConfig {
        WavLmConfig {
            conv: vec![(24, 10, 5), (24, 3, 2), (24, 2, 2)],
            conv_bias: layout == ExtractorNorm::Group,
            extractor_norm: layout,
            hidden: 48,
            layers: 3,
            heads: 4,
            intermediate: 96,
            pos_conv_kernel,
            pos_conv_groups: 4,
            num_buckets: 32,
            max_distance: 60,
            pre_ln: layout == ExtractorNorm::Layer,
            eps: 1e-5,
        }
    }

    fn max_diff(a: &[f32], b: &[f32]) -> f32 {
        assert_eq!(a.len(), b.len());
        a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
    }

    /// Every state the engine gives against burn's forward pass, both layouts, odd and even
    /// positional kernels.
    #[test]
    fn engine_matches_burn_in_both_layouts() {
        let device = crate::default_device();
        let samples: Vec<f32> =
            (0..4_321).map(|i| ((i as f32 * 0.013).sin() + (i as f32 * 0.17).cos() * 0.3) * 0.5).collect();
        for (layout, kernel) in [(ExtractorNorm::Layer, 16), (ExtractorNorm::Group, 7), (ExtractorNorm::Layer, 5)] {
            let model = WavLm::random(small(layout, kernel), 3, &device).unwrap();
            let engine = model.engine();
            let x = Tensor::<1>::from_data(TensorData::new(samples.clone(), [samples.len()]), &device).unsqueeze::<2>();
            let out = model.forward(x, None);
            let frames = model.config().frames(samples.len());
            for (layer, want) in [
                (None, out.last_hidden_state.clone().unwrap()),
                (Some(0), out.hidden_states[0].clone()),
                (Some(2), out.hidden_states[2].clone()),
                (Some(9), out.extract_features.clone()),
            ] {
                let want = want.into_data().convert::<f32>().try_to_vec::<f32>().unwrap();
                let (got, width) = engine.run(&samples, layer);
                assert_eq!(got.len(), frames * width, "{layout:?} layer {layer:?}");
                let scale = want.iter().map(|v| v.abs()).fold(0.0, f32::max);
                assert!(scale > 0.1, "outputs of size {scale}");
                let diff = max_diff(&want, &got);
                assert!(diff < 1e-4, "{layout:?}, kernel {kernel}, layer {layer:?}: max |engine − burn| = {diff}");
            }
            // Queries in blocks of 50 (the last 15) give the same states.
            let mut blocked = super::WavLmEngine::new(&model);
            blocked.score_block = 50 * frames;
            for layer in [None, Some(1)] {
                let (a, b) = (engine.run(&samples, layer).0, blocked.run(&samples, layer).0);
                assert!(max_diff(&a, &b) < 1e-5, "{layout:?} layer {layer:?}: {}", max_diff(&a, &b));
            }
            // Chunked features take the same path.
            let a = model.features_with(&samples, None, 4, 2);
            let b = model.features_on_burn(&samples, None, 4, 2);
            assert!(max_diff(&a, &b) < 1e-4);
        }
        // Too short for the receptive field: nothing.
        let model = WavLm::random(small(ExtractorNorm::Layer, 16), 3, &device).unwrap();
        assert!(model.engine().run(&samples[..20], None).0.is_empty());
    }
}
