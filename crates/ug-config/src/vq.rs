//! Sizes of the VQ-VAE of upper-body gesture units (SPEC §6) and the configuration of its
//! training run.

use crate::{ModelError, check_rates, check_sizes};
use serde::{Deserialize, Serialize};

/// Sizes of a VQ-VAE.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VqConfig {
    /// Input channels (the upper-body latent: 64 for the paper's latent of 112).
    pub channels: usize,
    /// Width of the convolutions (and of the code vectors unless `code_width` says otherwise).
    pub width: usize,
    /// Width of the code vectors where it differs from `width` (the reference's `emb_width`):
    /// the encoder's last convolution, the decoder's first and its transposed convolution's
    /// output have this width.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub code_width: Option<usize>,
    /// Residual blocks per side (dilations 3⁰, 3¹, …).
    pub depth: usize,
    /// Codebook size.
    pub codes: usize,
}

impl VqConfig {
    /// The paper's model: width 512, depth 3, 512 codes.
    pub fn paper(channels: usize) -> VqConfig {
        VqConfig { channels, width: 512, code_width: None, depth: 3, codes: 512 }
    }

    /// A few-thousand-parameter model for tests.
    pub fn tiny(channels: usize) -> VqConfig {
        VqConfig { channels, width: 16, code_width: None, depth: 2, codes: 32 }
    }

    /// Width of the code vectors.
    pub fn code_width(&self) -> usize {
        self.code_width.unwrap_or(self.width)
    }

    /// A preset by name.
    pub fn preset(name: &str, channels: usize) -> Option<VqConfig> {
        match name {
            "paper" => Some(VqConfig::paper(channels)),
            "small" => Some(VqConfig { channels, width: 128, code_width: None, depth: 3, codes: 256 }),
            "tiny" => Some(VqConfig::tiny(channels)),
            _ => None,
        }
    }
}

/// Everything that defines a VQ-VAE run (`RUN/config.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VqTrainConfig {
    /// Network sizes.
    pub model: VqConfig,
    /// The latents folder written by `unigesture encode`.
    pub latents: String,
    /// The upper-body channel range of the latent, [start, end).
    pub upper: [usize; 2],
    /// Latent channels per body node.
    pub node_channels: usize,
    /// Window length in latent frames (even).
    pub window: usize,
    /// Window stride.
    pub stride: usize,
    /// Windows per step.
    pub batch_size: usize,
    /// Adam learning rate.
    pub learning_rate: f64,
    /// Adam β1 and β2.
    pub betas: [f64; 2],
    /// Weight of the velocity term.
    pub alpha1: f64,
    /// Weight of the acceleration term.
    pub alpha2: f64,
    /// Weight of the commitment term.
    pub beta: f64,
    /// Total steps.
    pub steps: usize,
    /// Steps between checkpoints and validation.
    pub checkpoint_every: usize,
    /// Checkpoints kept.
    pub keep_checkpoints: usize,
    /// Seed of initialisation, batches and code resets.
    pub seed: u64,
}

impl VqTrainConfig {
    /// A preset (`paper`: width 512, 512 codes, batch 128, Adam 1e-4 with betas 0.5/0.98, β 0.1;
    /// `small`; `tiny` for tests) for latents whose upper body is the channel range `upper`
    /// of `latent_channels` (7 nodes' worth).
    pub fn preset(name: &str, latents: &str, upper: [usize; 2], latent_channels: usize) -> Option<VqTrainConfig> {
        let channels = upper[1].checked_sub(upper[0])?;
        let model = VqConfig::preset(name, channels)?;
        let (batch_size, learning_rate, steps) = match name {
            "paper" => (128, 1e-4, 40_000),
            "small" => (64, 3e-4, 6000),
            _ => (16, 2e-3, 300),
        };
        Some(VqTrainConfig {
            model,
            latents: latents.to_string(),
            upper,
            node_channels: latent_channels / 7,
            window: 30,
            stride: 3,
            batch_size,
            learning_rate,
            betas: [0.5, 0.98],
            alpha1: 1.0,
            alpha2: 1.0,
            beta: 0.1,
            steps,
            checkpoint_every: 500,
            keep_checkpoints: 2,
            seed: 0,
        })
    }

    /// Checks the sizes.
    pub fn validate(&self) -> Result<(), ModelError> {
        let m = &self.model;
        let sizes = [
            ("channels", m.channels),
            ("width", m.width),
            ("code_width", m.code_width.unwrap_or(0)),
            ("depth", m.depth),
            ("codes", m.codes),
            ("window", self.window),
            ("batch_size", self.batch_size),
        ];
        check_sizes("the VQ-VAE", &sizes)?;
        check_rates(
            "the VQ-VAE run",
            &[],
            &[
                ("learning_rate", self.learning_rate),
                ("alpha1", self.alpha1),
                ("alpha2", self.alpha2),
                ("beta", self.beta),
            ],
        )?;
        if !self.betas.iter().all(|b| (0.0..1.0).contains(b)) {
            return Err(ModelError::Config(format!("Adam's betas {:?} must be in [0, 1)", self.betas)));
        }
        if m.depth > 64 || m.channels == 0 || m.width == 0 || m.code_width == Some(0) || m.codes == 0 {
            return Err(ModelError::Config(format!(
                "the VQ-VAE: {} channels, width {}, depth {} and {} codes do not make a network",
                m.channels, m.width, m.depth, m.codes
            )));
        }
        if self.window < 4 || !self.window.is_multiple_of(2) {
            return Err(ModelError::Config(format!(
                "window {} must be even and at least 4 latent frames",
                self.window
            )));
        }
        if self.upper[1] <= self.upper[0] || self.upper[1] - self.upper[0] != self.model.channels {
            return Err(ModelError::Config("the upper-body channel range does not match the model's input".into()));
        }
        if self.batch_size == 0 || self.stride == 0 || self.checkpoint_every == 0 || self.node_channels == 0 {
            return Err(ModelError::Config(
                "batch, stride, node channels and checkpoint interval must be positive".into(),
            ));
        }
        Ok(())
    }
}
