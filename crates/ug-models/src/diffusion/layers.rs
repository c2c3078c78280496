//! Building blocks of the denoiser: the sinusoidal timestep encoding, rotary position embedding,
//! cross-local attention, and a post-LN transformer layer.
//!
//! Positional encoding has two forms (SPEC §5.3, Q24). The paper's profile puts a true rotary
//! embedding on q and k inside every attention and leaves v unrotated. The reference
//! implementation, which its released checkpoints need (the compat profile), rotates the token
//! features themselves once before the cross-local attention (which then uses them as q, k and v)
//! and once before the self-attention stack, whose layers see no further position information.

use burn::module::Module;
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::activation::softmax;
use burn::tensor::{Bool, Device, Tensor, TensorData};

use crate::dropout::Dropout;
use crate::gelu::gelu;

/// PE(t) ∈ R^d: `PE[2i] = sin(t·10000^{−2i/d})`, `PE[2i+1] = cos(…)` (SPEC §5.3, T7).
pub fn timestep_encoding(t: usize, d: usize) -> Vec<f32> {
    (0..d)
        .map(|k| {
            let i = (k / 2) as f64;
            let angle = t as f64 * 10000f64.powf(-2.0 * i / d as f64);
            (if k % 2 == 0 { angle.sin() } else { angle.cos() }) as f32
        })
        .collect()
}

/// The rotary frequencies 10000^{−2j/h} for j < h/2 (h = head width).
pub fn rope_inv_freq(head: usize) -> Vec<f64> {
    (0..head / 2).map(|j| 10000f64.powf(-2.0 * j as f64 / head as f64)).collect()
}

/// cos and sin tables `(positions, head)` of the rotary embedding: freq(p) = [p·inv_freq, p·inv_freq].
pub fn rope_tables(positions: usize, head: usize, device: &Device) -> (Tensor<2>, Tensor<2>) {
    let inv = rope_inv_freq(head);
    let mut cos = Vec::with_capacity(positions * head);
    let mut sin = Vec::with_capacity(positions * head);
    for p in 0..positions {
        for k in 0..head {
            let angle = p as f64 * inv[k % (head / 2)];
            cos.push(angle.cos() as f32);
            sin.push(angle.sin() as f32);
        }
    }
    let t = |v: Vec<f32>| Tensor::from_data(TensorData::new(v, [positions, head]), device);
    (t(cos), t(sin))
}

/// Applies the rotary embedding to `(batch, heads, positions, head)`: x·cos + rot_half(x)·sin,
/// rot_half([x1; x2]) = [−x2; x1].
pub fn rope(x: Tensor<4>, cos: &Tensor<2>, sin: &Tensor<2>) -> Tensor<4> {
    let [_, _, _, h] = x.dims();
    let half = h / 2;
    let rotated = Tensor::cat(vec![x.clone().narrow(3, half, half).neg(), x.clone().narrow(3, 0, half)], 3);
    x * cos.clone().unsqueeze_dims::<4>(&[0, 0]) + rotated * sin.clone().unsqueeze_dims::<4>(&[0, 0])
}

/// The cross-local attention mask `(positions, positions)`: query i may see key j when
/// ⌊j/w⌋ ∈ {⌊i/w⌋ − 1, ⌊i/w⌋} and j ≤ i (window w with one window of look-back, causal).
pub fn local_mask(positions: usize, window: usize) -> Vec<bool> {
    let mut m = vec![false; positions * positions];
    for i in 0..positions {
        let a = i / window;
        for j in 0..=i {
            let b = j / window;
            m[i * positions + j] = b == a || b + 1 == a;
        }
    }
    m
}

/// Splits `(batch, positions, d)` into `(batch, heads, positions, d/heads)`.
pub fn split_heads(x: Tensor<3>, heads: usize) -> Tensor<4> {
    let [b, t, d] = x.dims();
    x.reshape([b, t, heads, d / heads]).swap_dims(1, 2)
}

/// The inverse of [`split_heads`].
pub fn merge_heads(x: Tensor<4>) -> Tensor<3> {
    let [b, h, t, k] = x.dims();
    x.swap_dims(1, 2).reshape([b, t, h * k])
}

/// Softmax attention with an optional boolean mask (true = allowed).
fn attend(q: Tensor<4>, k: Tensor<4>, v: Tensor<4>, mask: Option<&Tensor<2, Bool>>, dropout: &Dropout) -> Tensor<4> {
    let [_, _, _, h] = q.dims();
    let mut scores = q.matmul(k.swap_dims(2, 3)) / (h as f64).sqrt();
    if let Some(m) = mask {
        scores = scores.mask_fill(m.clone().bool_not().unsqueeze_dims::<4>(&[0, 0]), -1e9);
    }
    dropout.forward(softmax(scores, 3)).matmul(v)
}

/// Parameter-free cross-local attention (SPEC §5.4): per head q = k = RoPE(u), v = u; with
/// `rotate_values` (compat) v = RoPE(u) too.
#[derive(Module, Debug)]
pub struct LocalAttention {
    heads: usize,
    rotate_values: bool,
    dropout: Dropout,
    mask: Tensor<2, Bool>,
    cos: Tensor<2>,
    sin: Tensor<2>,
}

impl LocalAttention {
    /// For `positions` frames of width `d`, `heads` heads, windows of `window` frames.
    pub fn new(
        d: usize,
        heads: usize,
        positions: usize,
        window: usize,
        dropout: f64,
        device: &Device,
    ) -> LocalAttention {
        let (cos, sin) = rope_tables(positions, d / heads, device);
        let mask = Tensor::<2, Bool>::from_data(
            TensorData::new(local_mask(positions, window), [positions, positions]),
            device,
        );
        LocalAttention { heads, rotate_values: false, dropout: Dropout::new(dropout), mask, cos, sin }
    }

    /// The compat form: the rotated features are the values too.
    pub fn with_rotated_values(self, rotate_values: bool) -> LocalAttention {
        LocalAttention { rotate_values, ..self }
    }

    /// `(batch, positions, d)` → same.
    pub fn forward(&self, u: Tensor<3>) -> Tensor<3> {
        let v = split_heads(u, self.heads);
        let qk = rope(v.clone(), &self.cos, &self.sin);
        let v = if self.rotate_values { qk.clone() } else { v };
        merge_heads(attend(qk.clone(), qk, v, Some(&self.mask), &self.dropout))
    }
}

/// A post-LN transformer encoder layer: x ← LN1(x + Drop(MHA(x))), x ← LN2(x + Drop(FFN(x))),
/// with exact (erf) GELU and, unless built without (compat), RoPE on queries and keys of every
/// head.
#[derive(Module, Debug)]
pub struct EncoderLayer {
    /// Packed q, k, v projection (d → 3d).
    pub in_proj: Linear,
    /// Output projection.
    pub out_proj: Linear,
    /// FFN first layer.
    pub linear1: Linear,
    /// FFN second layer.
    pub linear2: Linear,
    /// After attention.
    pub norm1: LayerNorm,
    /// After the FFN.
    pub norm2: LayerNorm,
    dropout: Dropout,
    heads: usize,
    rope: bool,
}

impl EncoderLayer {
    /// Width `d`, `heads` heads, FFN width `ffn`.
    pub fn new(d: usize, heads: usize, ffn: usize, dropout: f64, device: &Device) -> EncoderLayer {
        EncoderLayer {
            in_proj: LinearConfig::new(d, 3 * d).init(device),
            out_proj: LinearConfig::new(d, d).init(device),
            linear1: LinearConfig::new(d, ffn).init(device),
            linear2: LinearConfig::new(ffn, d).init(device),
            norm1: LayerNormConfig::new(d).init(device),
            norm2: LayerNormConfig::new(d).init(device),
            dropout: Dropout::new(dropout),
            heads,
            rope: true,
        }
    }

    /// Without rotary embedding on q and k (the compat stack, whose input is pre-rotated).
    pub fn without_rope(self) -> EncoderLayer {
        EncoderLayer { rope: false, ..self }
    }

    /// `(batch, positions, d)` with rotary tables for those positions → same.
    pub fn forward(&self, x: Tensor<3>, cos: &Tensor<2>, sin: &Tensor<2>) -> Tensor<3> {
        let [_, _, d] = x.dims();
        let qkv = self.in_proj.forward(x.clone());
        let rotate = |t: Tensor<4>| if self.rope { rope(t, cos, sin) } else { t };
        let q = rotate(split_heads(qkv.clone().narrow(2, 0, d), self.heads));
        let k = rotate(split_heads(qkv.clone().narrow(2, d, d), self.heads));
        let v = split_heads(qkv.narrow(2, 2 * d, d), self.heads);
        let a = self.out_proj.forward(merge_heads(attend(q, k, v, None, &self.dropout)));
        let x = self.norm1.forward(x + self.dropout.forward(a));
        let f = self.linear2.forward(self.dropout.forward(gelu(self.linear1.forward(x.clone()))));
        self.norm2.forward(x + self.dropout.forward(f))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SPEC §12 T7.
    #[test]
    fn t7_timestep_encoding() {
        let close = |a: &[f32], b: &[f64]| a.iter().zip(b).all(|(x, y)| (f64::from(*x) - y).abs() < 1e-6);
        let pe1 = timestep_encoding(1, 256);
        assert!(close(&pe1[0..4], &[0.84147098, 0.54030231, 0.80196180, 0.59737533]));
        assert!(close(&pe1[126..130], &[0.01074587, 0.99994226, 0.00999983, 0.99995000]));
        let pe500 = timestep_encoding(500, 256);
        assert!(close(&pe500[0..4], &[-0.46777181, -0.88384927, 0.32433414, 0.94594258]));
        assert!(close(&pe500[254..256], &[0.05370454, 0.99855687]));
        let pe999 = timestep_encoding(999, 256);
        assert!(close(&pe999[126..130], &[-0.96632772, -0.25731449, -0.53560333, -0.84446970]));
        assert!(close(&timestep_encoding(0, 256)[0..4], &[0.0, 1.0, 0.0, 1.0]));
    }

    /// SPEC §12 T8.
    #[test]
    fn t8_rotary_embedding() {
        let inv = rope_inv_freq(32);
        assert!((inv[1] - 0.56234133).abs() < 1e-8 && (inv[15] - 0.00017783).abs() < 1e-8);
        let dev = Device::flex();
        let (cos, sin) = rope_tables(6, 32, &dev);
        let x: Vec<f32> = (0..32).map(|i| i as f32 * 0.1).collect();
        let xt = Tensor::<1>::from_data(TensorData::new(x, [32]), &dev).reshape([1, 1, 1, 32]).repeat_dim(2, 6);
        let out = rope(xt, &cos, &sin).into_data().try_to_vec::<f32>().unwrap_or_default();
        let at = |p: usize, d: usize| f64::from(out[p * 32 + d]);
        for (d, v) in
            [(0, -1.34635358), (1, -0.82178544), (2, -0.36968741), (3, -0.04082608), (16, 0.86448369), (19, 1.92310510)]
        {
            assert!((at(1, d) - v).abs() < 1e-5, "position 1 dim {d}: {}", at(1, d));
        }
        for (d, v) in [(0, 1.53427884), (1, -0.64529777), (2, -1.80197219), (3, -1.28638287)] {
            assert!((at(5, d) - v).abs() < 1e-5, "position 5 dim {d}: {}", at(5, d));
        }
    }

    /// SPEC §12 T10.
    #[test]
    fn t10_local_attention_keys() {
        let m = local_mask(36, 6);
        let keys = |i: usize| (0..36).filter(|&j| m[i * 36 + j]).collect::<Vec<_>>();
        assert_eq!(keys(0), vec![0]);
        assert_eq!(keys(5), (0..=5).collect::<Vec<_>>());
        assert_eq!(keys(6), (0..=6).collect::<Vec<_>>());
        assert_eq!(keys(11), (0..=11).collect::<Vec<_>>());
        assert_eq!(keys(12), (6..=12).collect::<Vec<_>>());
        assert_eq!(keys(35), (24..=35).collect::<Vec<_>>());
    }
}
