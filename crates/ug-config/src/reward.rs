//! Sizes of the reward transformer (SPEC §7.2), and the configurations of the reward-model
//! stage (§7.3) and of REINFORCE fine-tuning (§7.4).

use crate::{ModelError, check_rates, check_sizes};
use serde::{Deserialize, Serialize};

/// Sizes of a reward model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardConfig {
    /// Width of the speech features (96 for FBANK96, 1024 for WavLM).
    pub audio_dim: usize,
    /// Codebook size.
    pub codes: usize,
    /// Code steps per trajectory.
    pub steps: usize,
    /// Hidden width.
    pub hidden: usize,
    /// Attention heads.
    pub heads: usize,
    /// Transformer blocks.
    pub blocks: usize,
    /// Width of the MLP.
    pub ff: usize,
    /// Dropout.
    pub dropout: f64,
}

impl RewardConfig {
    /// The paper's model (hidden 768, 12 heads, one block, MLP 3072).
    pub fn paper(audio_dim: usize, codes: usize) -> RewardConfig {
        RewardConfig { audio_dim, codes, steps: 18, hidden: 768, heads: 12, blocks: 1, ff: 3072, dropout: 0.1 }
    }

    /// A preset by name (`paper`, `small`, `tiny`).
    pub fn preset(name: &str, audio_dim: usize, codes: usize) -> Option<RewardConfig> {
        let p = RewardConfig::paper(audio_dim, codes);
        match name {
            "paper" => Some(p),
            "small" => Some(RewardConfig { hidden: 128, heads: 4, ff: 512, ..p }),
            "tiny" => Some(RewardConfig { hidden: 32, heads: 4, ff: 64, ..p }),
            _ => None,
        }
    }

    /// Checks the sizes make a network.
    pub fn validate(&self) -> Result<(), ModelError> {
        check_sizes(
            "the reward model",
            &[
                ("audio_dim", self.audio_dim),
                ("codes", self.codes),
                ("steps", self.steps),
                ("hidden", self.hidden),
                ("heads", self.heads),
                ("blocks", self.blocks),
                ("ff", self.ff),
            ],
        )?;
        if [self.audio_dim, self.codes, self.steps, self.hidden, self.heads, self.blocks, self.ff].contains(&0) {
            return Err(ModelError::Config("the reward model's sizes must be positive".into()));
        }
        if self.blocks > 64 || !self.hidden.is_multiple_of(self.heads) {
            return Err(ModelError::Config(format!(
                "the reward model: {} blocks of width {} in {} heads do not make a network",
                self.blocks, self.hidden, self.heads
            )));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return Err(ModelError::Config("the reward model's dropout must be in [0, 1)".into()));
        }
        Ok(())
    }
}

/// Everything that defines a reward run (`RUN/config.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardTrainConfig {
    /// Network sizes.
    pub model: RewardConfig,
    /// The latents folder written by `unigesture encode`.
    pub latents: String,
    /// The VQ-VAE run that gives the gesture units.
    pub vq_run: String,
    /// Corrupted units per level, noisiest first.
    pub levels: Vec<usize>,
    /// Pairs per step.
    pub batch_size: usize,
    /// Adam learning rate.
    pub learning_rate: f64,
    /// L2 penalty (coupled, as in classic Adam).
    pub weight_decay: f64,
    /// Gradient-norm clip.
    pub grad_clip: f64,
    /// Held-out pairs for the validation accuracy.
    pub val_pairs: usize,
    /// Total steps.
    pub steps: usize,
    /// Steps between checkpoints and validation.
    pub checkpoint_every: usize,
    /// Checkpoints kept.
    pub keep_checkpoints: usize,
    /// Seed of initialisation, corruption, pairs and dropout.
    pub seed: u64,
}

impl RewardTrainConfig {
    /// A preset (`paper`: hidden 768, batch 128, Adam 5e-4 with L2 2.5e-3, clip 0.25; `small`;
    /// `tiny`) for a VQ-VAE with `codes` codes.
    pub fn preset(name: &str, latents: &str, vq_run: &str, codes: usize) -> Option<RewardTrainConfig> {
        let model = RewardConfig::preset(name, ug_audio::fbank::DIMS, codes)?;
        let (batch_size, learning_rate, steps) = match name {
            "paper" => (128, 5e-4, 20_000),
            "small" => (64, 5e-4, 4000),
            _ => (32, 1e-3, 300),
        };
        Some(RewardTrainConfig {
            model,
            latents: latents.to_string(),
            vq_run: vq_run.to_string(),
            levels: vec![18, 13, 9, 4, 0],
            batch_size,
            learning_rate,
            weight_decay: 2.5e-3,
            grad_clip: 0.25,
            val_pairs: 2000,
            steps,
            checkpoint_every: 500,
            keep_checkpoints: 2,
            seed: 0,
        })
    }

    /// Checks the values.
    pub fn validate(&self) -> Result<(), ModelError> {
        self.model.validate()?;
        check_sizes(
            "the reward run",
            &[("batch_size", self.batch_size), ("val_pairs", self.val_pairs), ("levels", self.levels.len())],
        )?;
        check_rates(
            "the reward run",
            &[("grad_clip", self.grad_clip)],
            &[("learning_rate", self.learning_rate), ("weight_decay", self.weight_decay)],
        )?;
        if self.levels.len() < 2 || self.levels.iter().any(|&k| k > self.model.steps) {
            return Err(ModelError::Config(format!(
                "the reward run needs at least two corruption levels of 0 to {} units, not {:?}",
                self.model.steps, self.levels
            )));
        }
        if self.batch_size == 0 || self.checkpoint_every == 0 {
            return Err(ModelError::Config("batch_size and checkpoint_every must be positive".into()));
        }
        Ok(())
    }
}

/// Everything that defines a REINFORCE run (`OUT/reinforce.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReinforceConfig {
    /// The diffusion run to fine-tune (it needs a VQ-VAE: `RUN/vqvae`).
    pub diffusion_run: String,
    /// The reward run.
    pub reward_run: String,
    /// Passes over the training takes.
    pub epochs: usize,
    /// AdamW learning rate (paper 1e-6).
    pub learning_rate: f64,
    /// AdamW weight decay (paper 0).
    pub weight_decay: f64,
    /// Gradient-norm clip (paper 0.1).
    pub max_grad_norm: f64,
    /// DDIM steps of the rollouts.
    pub sampler_steps: usize,
    /// Standardise the rewards over each take's windows.
    pub normalise: bool,
    /// Updates (takes) between validations.
    pub checkpoint_every: usize,
    /// Validation takes used (at most).
    pub val_takes: usize,
    /// Seed of take order, rollouts and actions.
    pub seed: u64,
}

impl ReinforceConfig {
    /// The paper's settings.
    pub fn paper(diffusion_run: &str, reward_run: &str) -> ReinforceConfig {
        ReinforceConfig {
            diffusion_run: diffusion_run.to_string(),
            reward_run: reward_run.to_string(),
            epochs: 1,
            learning_rate: 1e-6,
            weight_decay: 0.0,
            max_grad_norm: 0.1,
            sampler_steps: 50,
            normalise: true,
            checkpoint_every: 20,
            val_takes: 8,
            seed: 0,
        }
    }

    /// Checks the values.
    pub fn validate(&self) -> Result<(), ModelError> {
        check_rates(
            "the REINFORCE run",
            &[("max_grad_norm", self.max_grad_norm)],
            &[("learning_rate", self.learning_rate), ("weight_decay", self.weight_decay)],
        )?;
        if self.sampler_steps == 0 || self.sampler_steps > 1000 {
            return Err(ModelError::Config(format!(
                "sampler_steps {} must be 1 to 1000 (the schedule's steps)",
                self.sampler_steps
            )));
        }
        if self.checkpoint_every == 0 || self.epochs > 1_000_000 {
            return Err(ModelError::Config("checkpoint_every must be positive and epochs at most 10^6".into()));
        }
        Ok(())
    }
}
