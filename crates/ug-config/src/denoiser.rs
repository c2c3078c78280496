//! Sizes of the speech-driven diffusion denoiser (SPEC §5.3).

use crate::{ModelError, RunProfile, check_sizes};
use serde::{Deserialize, Serialize};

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
    pub profile: RunProfile,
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
            profile: RunProfile::Paper,
        }
    }

    /// The reference's network as its released checkpoint holds it: the paper's sizes with 4
    /// self-attention heads of 64 and the compat positional encoding (SPEC §5.3, Q23, Q24).
    pub fn compat(x_dim: usize, audio_dim: usize) -> DenoiserConfig {
        DenoiserConfig {
            preset: "compat".into(),
            heads: 4,
            profile: RunProfile::Compat,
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
    pub fn validate(&self) -> Result<(), ModelError> {
        check_sizes(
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
            return Err(ModelError::Config("heads, local heads, local window and layers must be positive".into()));
        }
        let d = self.d_model as u128;
        let parameters = self.layers as u128 * (4 * d * d + 2 * d * self.ffn as u128)
            + 2 * d * self.x_dim as u128
            + (self.x_dim * self.seed_frames) as u128 * self.seed_emb as u128
            + self.audio_dim as u128 * self.audio_emb as u128;
        if parameters > 1 << 30 {
            return Err(ModelError::Config(format!(
                "the denoiser would have {parameters} parameters, over 2^30; the configuration is damaged"
            )));
        }
        if self.style_emb.checked_add(self.seed_emb) != Some(self.d_model) {
            return Err(ModelError::Config(format!(
                "style_emb + seed_emb must equal d_model ({} + {} ≠ {})",
                self.style_emb, self.seed_emb, self.d_model
            )));
        }
        if !self.d_model.is_multiple_of(self.heads)
            || !self.d_model.is_multiple_of(self.local_heads)
            || !(self.d_model / self.heads).is_multiple_of(2)
        {
            return Err(ModelError::Config("d_model must split into heads of even width".into()));
        }
        if !self.window.is_multiple_of(self.local_window) || self.seed_frames >= self.window {
            return Err(ModelError::Config(
                "the window must be a multiple of the local window and longer than the seed".into(),
            ));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return Err(ModelError::Config("dropout must be in [0, 1)".into()));
        }
        Ok(())
    }
}
