//! Speech-driven diffusion on the primal latent (SPEC §5): the denoiser, the cosine schedule and
//! its samplers (DDPM, DDIM), classifier-free combination and clip splicing.

pub mod denoiser;
pub mod engine;
pub mod layers;
pub mod sampler;
pub mod schedule;

use serde::{Deserialize, Serialize};

pub use denoiser::{Condition, Denoiser};
pub use engine::{DenoiserEngine, EngineCondition};
pub use sampler::{Guidance, Network, Sampler, Traced, sample, sample_traced, sample_traced_from, sample_traced_on};
pub use schedule::CosineSchedule;

/// Sizes of the denoiser.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DenoiserConfig {
    /// Name of the preset this came from.
    pub preset: String,
    /// Width of the target x0 per frame: 3 × latent + 27 (363 for the paper's latent of 112).
    pub x_dim: usize,
    /// Audio feature width (96 for FBANK96, 1024 for WavLM-Large).
    pub audio_dim: usize,
    /// Token width D.
    pub d_model: usize,
    /// Transformer layers.
    pub layers: usize,
    /// Self-attention heads (paper 8 × 32).
    pub heads: usize,
    /// Cross-local attention heads (8 × 32 in both profiles).
    pub local_heads: usize,
    /// Feed-forward width.
    pub ffn: usize,
    /// Audio embedding width.
    pub audio_emb: usize,
    /// Style embedding width.
    pub style_emb: usize,
    /// Seed embedding width (style + seed = D).
    pub seed_emb: usize,
    /// Seed frames N_seed.
    pub seed_frames: usize,
    /// Window length in latent frames (seed included).
    pub window: usize,
    /// Cross-local attention window.
    pub local_window: usize,
    /// Dropout in attention and FFN.
    pub dropout: f64,
    /// Positional encoding and head layout: `paper` rotates q and k inside every attention;
    /// `compat` rotates the token features themselves, once before the cross-local attention
    /// (q = k = v) and once before the self-attention stack, in `local_heads` blocks (SPEC §5.3,
    /// Q24).
    #[serde(default)]
    pub profile: crate::RunProfile,
}

impl DenoiserConfig {
    /// The paper's network (SPEC §11): D 256, 8 layers of 8 heads, FFN 1024, embeddings 64/64/192.
    pub fn paper(x_dim: usize, audio_dim: usize) -> DenoiserConfig {
        DenoiserConfig {
            preset: "paper".into(),
            x_dim,
            audio_dim,
            d_model: 256,
            layers: 8,
            heads: 8,
            local_heads: 8,
            ffn: 1024,
            audio_emb: 64,
            style_emb: 64,
            seed_emb: 192,
            seed_frames: 6,
            window: 36,
            local_window: 6,
            dropout: 0.1,
            profile: crate::RunProfile::Paper,
        }
    }

    /// The reference's network as its released checkpoint holds it: the paper's sizes with 4
    /// self-attention heads of 64 and the compat positional encoding (SPEC §5.3, Q23, Q24).
    pub fn compat(x_dim: usize, audio_dim: usize) -> DenoiserConfig {
        DenoiserConfig {
            preset: "compat".into(),
            heads: 4,
            profile: crate::RunProfile::Compat,
            ..DenoiserConfig::paper(x_dim, audio_dim)
        }
    }

    /// A smaller network for CPU-trained demos: D 128, 4 layers.
    pub fn small(x_dim: usize, audio_dim: usize) -> DenoiserConfig {
        DenoiserConfig {
            preset: "small".into(),
            d_model: 128,
            layers: 4,
            heads: 4,
            local_heads: 4,
            ffn: 512,
            audio_emb: 32,
            style_emb: 32,
            seed_emb: 96,
            ..DenoiserConfig::paper(x_dim, audio_dim)
        }
    }

    /// A tiny network for tests: D 32, 2 layers.
    pub fn tiny(x_dim: usize, audio_dim: usize) -> DenoiserConfig {
        DenoiserConfig {
            preset: "tiny".into(),
            d_model: 32,
            layers: 2,
            heads: 2,
            local_heads: 2,
            ffn: 64,
            audio_emb: 16,
            style_emb: 8,
            seed_emb: 24,
            ..DenoiserConfig::paper(x_dim, audio_dim)
        }
    }

    /// A preset by name.
    pub fn preset(name: &str, x_dim: usize, audio_dim: usize) -> Option<DenoiserConfig> {
        match name {
            "paper" => Some(DenoiserConfig::paper(x_dim, audio_dim)),
            "small" => Some(DenoiserConfig::small(x_dim, audio_dim)),
            "tiny" => Some(DenoiserConfig::tiny(x_dim, audio_dim)),
            "compat" => Some(DenoiserConfig::compat(x_dim, audio_dim)),
            _ => None,
        }
    }

    /// New frames per window (window − seed).
    pub fn new_frames(&self) -> usize {
        self.window - self.seed_frames
    }

    /// Checks the sizes fit together.
    pub fn validate(&self) -> Result<(), crate::ModelError> {
        crate::check_sizes(
            "the denoiser",
            &[
                ("d_model", self.d_model),
                ("ffn", self.ffn),
                ("heads", self.heads),
                ("local_heads", self.local_heads),
                ("layers", self.layers),
                ("window", self.window),
                ("local_window", self.local_window),
                ("x_dim", self.x_dim),
                ("audio_dim", self.audio_dim),
                ("audio_emb", self.audio_emb),
                ("style_emb", self.style_emb),
                ("seed_emb", self.seed_emb),
                ("seed_frames", self.seed_frames),
            ],
        )?;
        if self.heads == 0 || self.local_heads == 0 || self.local_window == 0 || self.layers == 0 {
            return Err(crate::ModelError::Config(
                "heads, local heads, local window and layers must be positive".into(),
            ));
        }
        let d = self.d_model as u128;
        let parameters = self.layers as u128 * (4 * d * d + 2 * d * self.ffn as u128)
            + 2 * d * self.x_dim as u128
            + (self.x_dim * self.seed_frames) as u128 * self.seed_emb as u128
            + self.audio_dim as u128 * self.audio_emb as u128;
        if parameters > 1 << 30 {
            return Err(crate::ModelError::Config(format!(
                "the denoiser would have {parameters} parameters, over 2^30; the configuration is damaged"
            )));
        }
        if self.style_emb.checked_add(self.seed_emb) != Some(self.d_model) {
            return Err(crate::ModelError::Config(format!(
                "style_emb + seed_emb must equal d_model ({} + {} ≠ {})",
                self.style_emb, self.seed_emb, self.d_model
            )));
        }
        if !self.d_model.is_multiple_of(self.heads)
            || !self.d_model.is_multiple_of(self.local_heads)
            || !(self.d_model / self.heads).is_multiple_of(2)
        {
            return Err(crate::ModelError::Config("d_model must split into heads of even width".into()));
        }
        if !self.window.is_multiple_of(self.local_window) || self.seed_frames >= self.window {
            return Err(crate::ModelError::Config(
                "the window must be a multiple of the local window and longer than the seed".into(),
            ));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return Err(crate::ModelError::Config("dropout must be in [0, 1)".into()));
        }
        Ok(())
    }
}

/// The 363-d target per latent frame (SPEC §5.1, paper signs): [L, L(t) − L(t−1), second
/// difference, aux], with the differences zero where undefined. `latent` is `frames × channels`,
/// `aux` `frames × 27`; returns `frames × (3·channels + 27)`.
pub fn x0_target(latent: &[f32], channels: usize, aux: &[f32]) -> Vec<f32> {
    x0_target_for(crate::RunProfile::Paper, latent, channels, aux)
}

/// [`x0_target`] in either profile: compat's velocity is L(t−1) − L(t), the negative of the
/// paper's (SPEC §5.1, Q13), which the released diffusion weights need; acceleration is the
/// second difference in both.
pub fn x0_target_for(profile: crate::RunProfile, latent: &[f32], channels: usize, aux: &[f32]) -> Vec<f32> {
    let sign = if profile.is_compat() { -1.0 } else { 1.0 };
    let frames = latent.len() / channels;
    let at = |t: usize, c: usize| latent[t * channels + c];
    let mut out = Vec::with_capacity(frames * (3 * channels + 27));
    for t in 0..frames {
        out.extend_from_slice(&latent[t * channels..(t + 1) * channels]);
        out.extend((0..channels).map(|c| if t >= 1 { sign * (at(t, c) - at(t - 1, c)) } else { 0.0 }));
        out.extend((0..channels).map(|c| if t >= 2 { at(t, c) - 2.0 * at(t - 1, c) + at(t - 2, c) } else { 0.0 }));
        out.extend_from_slice(&aux[t * 27..(t + 1) * 27]);
    }
    out
}

/// Splices windows (each `window × dims`, frame-major) as SPEC §5.7 "paper" does: W_0[seed, new),
/// then for each later window a crossfade of its seed frames with the previous window's last
/// frames (weights (seed−j)/(seed+1) and (j+1)/(seed+1)), then its frames [seed, new), and the
/// last window's tail [new, window); trimmed to `frames`.
pub fn splice(windows: &[Vec<f32>], dims: usize, seed: usize, window: usize, frames: usize) -> Vec<f32> {
    let mut out: Vec<f32> = Vec::with_capacity(frames * dims);
    for (i, w) in windows.iter().enumerate() {
        let previous = i.checked_sub(1).map(|p| windows[p].as_slice());
        out.extend(splice_window(previous, w, dims, seed, window, i + 1 == windows.len()));
    }
    out.truncate(frames * dims);
    out
}

/// The frames [`splice`] takes from window `w` given the window before it (`None` for the
/// first): the crossfade of its seed frames, then its frames [seed, new), or [seed, window) when
/// it is the `last`. For splicing windows as they are sampled.
pub fn splice_window(
    previous: Option<&[f32]>,
    w: &[f32],
    dims: usize,
    seed: usize,
    window: usize,
    last: bool,
) -> Vec<f32> {
    let new = window - seed;
    let mut out: Vec<f32> = Vec::with_capacity(window * dims);
    if let Some(prev) = previous {
        for j in 0..seed {
            let (a, b) = ((seed - j) as f32 / (seed + 1) as f32, (j + 1) as f32 / (seed + 1) as f32);
            out.extend((0..dims).map(|d| prev[(new + j) * dims + d] * a + w[j * dims + d] * b));
        }
    }
    let end = if last { window } else { new };
    out.extend_from_slice(&w[seed * dims..end * dims]);
    out
}

/// Splices windows as the reference does (SPEC §5.7 "compat"): W_0[0, new), then for each later
/// window its frame 0 replaced by the mean of the previous window's frame `new` and its own frame
/// 0, then its frames [0, new). The last window's frames from `new` on are dropped, so the output
/// has `new` frames per window and lags the audio by the seed's length (Q28, Q29).
pub fn splice_compat(windows: &[Vec<f32>], dims: usize, new: usize) -> Vec<f32> {
    let mut out: Vec<f32> = Vec::with_capacity(windows.len() * new * dims);
    for (i, w) in windows.iter().enumerate() {
        let previous = i.checked_sub(1).map(|p| windows[p].as_slice());
        out.extend(splice_compat_window(previous, w, dims, new));
    }
    out
}

/// The frames [`splice_compat`] takes from window `w` given the window before it (`None` for the
/// first).
pub fn splice_compat_window(previous: Option<&[f32]>, w: &[f32], dims: usize, new: usize) -> Vec<f32> {
    let mut out = w[..new * dims].to_vec();
    if let Some(prev) = previous {
        for d in 0..dims {
            out[d] = 0.5 * prev[new * dims + d] + 0.5 * w[d];
        }
    }
    out
}

/// Windows the reference generates for `latent_frames` (SPEC §5.7): ⌊frames/new⌋ in compat (the
/// tail is dropped, Q30), ⌈frames/new⌉ in paper.
pub fn window_count(profile: crate::RunProfile, latent_frames: usize, new: usize) -> usize {
    if profile.is_compat() { latent_frames / new } else { latent_frames.div_ceil(new) }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SPEC §12 T11 (compat): 30 zeros, then 0.5, then 29 ones.
    #[test]
    fn t11_splicing_compat() {
        let out = splice_compat(&[vec![0.0; 36], vec![1.0; 36]], 1, 30);
        assert_eq!(out.len(), 60);
        assert!(out[..30].iter().all(|v| *v == 0.0));
        assert_eq!(out[30], 0.5);
        assert!(out[31..].iter().all(|v| *v == 1.0));
        assert_eq!(window_count(crate::RunProfile::Compat, 59, 30), 1);
        assert_eq!(window_count(crate::RunProfile::Paper, 59, 30), 2);
    }

    /// SPEC §12 T15 (compat signs).
    #[test]
    fn t15_latent_derivatives_compat() {
        let x = x0_target_for(crate::RunProfile::Compat, &[0.0, 1.0, 3.0, 6.0], 1, &[0.0; 4 * 27]);
        let w = 3 + 27;
        let vel: Vec<f32> = (0..4).map(|t| x[t * w + 1]).collect();
        let acc: Vec<f32> = (0..4).map(|t| x[t * w + 2]).collect();
        assert_eq!(vel, [0.0, -1.0, -2.0, -3.0]);
        assert_eq!(acc, [0.0, 0.0, 1.0, 1.0]);
    }

    /// SPEC §12 T11 (paper): W_0 ≡ 0, W_1 ≡ 1 → 24 zeros, 1/7 … 6/7, 30 ones.
    #[test]
    fn t11_splicing() {
        let out = splice(&[vec![0.0; 36], vec![1.0; 36]], 1, 6, 36, 60);
        assert_eq!(out.len(), 60);
        assert!(out[..24].iter().all(|v| *v == 0.0));
        for j in 0..6 {
            assert!((out[24 + j] - (j + 1) as f32 / 7.0).abs() < 1e-6);
        }
        assert!(out[30..].iter().all(|v| *v == 1.0));
    }

    /// SPEC §12 T15 (paper signs).
    #[test]
    fn t15_latent_derivatives() {
        let x = x0_target(&[0.0, 1.0, 3.0, 6.0], 1, &[0.0; 4 * 27]);
        let w = 3 + 27;
        let vel: Vec<f32> = (0..4).map(|t| x[t * w + 1]).collect();
        let acc: Vec<f32> = (0..4).map(|t| x[t * w + 2]).collect();
        assert_eq!(vel, [0.0, 1.0, 2.0, 3.0]);
        assert_eq!(acc, [0.0, 0.0, 1.0, 1.0]);
    }

    #[test]
    fn damaged_sizes_are_refused_before_anything_is_built() {
        let paper = DenoiserConfig::preset("paper", 363, 96).unwrap();
        let with = |f: &dyn Fn(&mut DenoiserConfig)| {
            let mut c = paper.clone();
            f(&mut c);
            c.validate().map(drop).map_err(|e| e.to_string())
        };
        // No heads used to divide by zero; a width of 2^20 tokens would allocate terabytes.
        let zero = with(&|c| {
            c.heads = 0;
            c.local_heads = 0;
        });
        assert!(zero.unwrap_err().contains("must be positive"));
        assert!(with(&|c| c.d_model = 1 << 20).unwrap_err().contains("d_model = 1048576 is over 65536"));
        let wide = with(&|c| {
            c.d_model = 1 << 15;
            c.style_emb = 1 << 14;
            c.seed_emb = 1 << 14;
            c.heads = 8;
            c.layers = 64;
        });
        assert!(wide.unwrap_err().contains("parameters, over 2^30"));
        assert!(with(&|_| {}).is_ok());
    }

    #[test]
    fn presets_validate() {
        for p in ["paper", "small", "tiny", "compat"] {
            DenoiserConfig::preset(p, 363, 96).unwrap().validate().unwrap();
        }
    }
}
