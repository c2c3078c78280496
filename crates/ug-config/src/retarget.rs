//! Sizes of the skeleton-aware retargeting network (SPEC §4) and the configuration of its
//! training run.

use crate::{ModelError, RunProfile, check_rates, check_sizes};
use serde::{Deserialize, Serialize};

/// How the global node's neighbour list is built.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GlobalRule {
    /// The global node is its own neighbour (the paper's intent).
    Paper,
    /// The reference implementation's rule: the global node's list excludes itself (SPEC Q16).
    Compat,
}

/// Sizes of the retargeting networks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RetargetConfig {
    /// Name of the preset this came from.
    pub preset: String,
    /// Channels per node of the motion path: input (4, a quaternion), level 0, level 1 (the latent).
    pub motion_channels: [usize; 3],
    /// Channels per node of the static encoder: input (3, an offset), level 0, level 1.
    pub static_channels: [usize; 3],
    /// Channels per node of the discriminator: input (3, a position), level 0, level 1.
    pub disc_channels: [usize; 3],
    /// Temporal kernel of the skeletal convolutions (odd).
    pub kernel: usize,
    /// Neighbourhood radius in edges.
    pub neighbour_distance: usize,
    /// Whether the global node neighbours itself.
    pub global_rule: GlobalRule,
}

impl RetargetConfig {
    /// The paper's channel plan: 4 → 8 → 16 per node, kernel 15, distance 2 (latent 7 × 16).
    pub fn paper() -> RetargetConfig {
        RetargetConfig {
            preset: "paper".into(),
            motion_channels: [4, 8, 16],
            static_channels: [3, 6, 12],
            disc_channels: [3, 6, 12],
            kernel: 15,
            neighbour_distance: 2,
            global_rule: GlobalRule::Paper,
        }
    }

    /// A small model for tests: 4 → 4 → 8 per node, kernel 5 (latent 7 × 8).
    pub fn tiny() -> RetargetConfig {
        RetargetConfig {
            preset: "tiny".into(),
            motion_channels: [4, 4, 8],
            static_channels: [3, 4, 8],
            disc_channels: [3, 4, 8],
            kernel: 5,
            neighbour_distance: 2,
            global_rule: GlobalRule::Paper,
        }
    }

    /// A preset by name.
    pub fn preset(name: &str) -> Option<RetargetConfig> {
        match name {
            "paper" => Some(RetargetConfig::paper()),
            "tiny" => Some(RetargetConfig::tiny()),
            _ => None,
        }
    }

    /// Latent channels: 7 primal nodes × level-1 channels.
    pub fn latent_channels(&self) -> usize {
        7 * self.motion_channels[2]
    }

    /// Checks the values make a network.
    pub fn validate(&self) -> Result<(), ModelError> {
        let channels = self.motion_channels.iter().chain(&self.static_channels).chain(&self.disc_channels);
        let mut sizes: Vec<(&str, usize)> = channels.map(|&c| ("a channel count", c)).collect();
        sizes.extend([("kernel", self.kernel), ("neighbour_distance", self.neighbour_distance)]);
        check_sizes("the retargeting network", &sizes)?;
        if self.kernel.is_multiple_of(2) || self.kernel < 3 {
            return Err(ModelError::Config(format!("kernel must be odd and at least 3, not {}", self.kernel)));
        }
        if self.motion_channels[0] != 4 || self.static_channels[0] != 3 || self.disc_channels[0] != 3 {
            return Err(ModelError::Config(
                "input channels are fixed: motion 4 (a quaternion), static 3 and discriminator 3".into(),
            ));
        }
        if self.motion_channels.iter().chain(&self.static_channels).chain(&self.disc_channels).any(|&c| c == 0) {
            return Err(ModelError::Config("channel counts must be positive".into()));
        }
        Ok(())
    }
}

/// Everything that defines a retargeting run (`RUN/config.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RetargetTrainConfig {
    /// Network sizes.
    pub model: RetargetConfig,
    /// Windows per skeleton in each step.
    pub batch_size: usize,
    /// Adam learning rate of generator and discriminators.
    pub learning_rate: f64,
    /// Total optimisation steps.
    pub steps: usize,
    /// Steps between checkpoints.
    pub checkpoint_every: usize,
    /// Checkpoints kept on disk (the newest).
    pub keep_checkpoints: usize,
    /// Seed of initialisation, batches, augmentation and the image pools.
    pub seed: u64,
    /// Loss weights.
    pub weights: LossWeights,
    /// Window length in motion frames.
    pub window: usize,
    /// Stride between windows.
    pub stride: usize,
    /// Probability of reversing a window in time.
    pub reverse_probability: f64,
    /// Fakes kept in each discriminator's image pool.
    pub pool_size: usize,
    /// The corpus trained on.
    pub corpus: String,
    /// Smallest standard deviation of a quaternion channel's normalisation (0 in runs made before
    /// the floor existed: SPEC §2.7's statistics as they are).
    #[serde(default)]
    pub quaternion_std_floor: f64,
    /// Smallest standard deviation of a root-position channel, in cm (0 in older runs).
    #[serde(default)]
    pub root_std_floor: f64,
    /// The numerics (`compat`: networks imported from the reference's checkpoints, whose static
    /// encoder reads joint k's offset at node k, SPEC Q17; `paper` otherwise).
    #[serde(default)]
    pub profile: RunProfile,
}

impl RetargetTrainConfig {
    /// The defaults of a preset: `paper` (SPEC §11: batch 256, Adam 2e-4) or `tiny` (for tests).
    pub fn preset(name: &str, corpus: &str) -> Option<RetargetTrainConfig> {
        let model = RetargetConfig::preset(name)?;
        let tiny = name == "tiny";
        Some(RetargetTrainConfig {
            model,
            batch_size: if tiny { 8 } else { 256 },
            learning_rate: 2e-4,
            steps: if tiny { 300 } else { 20_000 },
            checkpoint_every: if tiny { 50 } else { 500 },
            keep_checkpoints: 3,
            seed: 0,
            weights: LossWeights::shared_latent(),
            window: 64,
            stride: 32,
            reverse_probability: 0.5,
            pool_size: 50,
            corpus: corpus.to_string(),
            quaternion_std_floor: 0.02,
            root_std_floor: 1.0,
            profile: RunProfile::Paper,
        })
    }

    /// Checks the values.
    pub fn validate(&self) -> Result<(), ModelError> {
        self.model.validate()?;
        if !self.window.is_multiple_of(4) || self.window < 16 {
            return Err(ModelError::Config(format!(
                "window must be a multiple of 4 and at least 16 frames, not {}",
                self.window
            )));
        }
        if self.batch_size < 2 {
            return Err(ModelError::Config(
                "batch_size must be at least 2 (the discriminator uses batch normalisation)".into(),
            ));
        }
        if self.checkpoint_every == 0 || self.stride == 0 {
            return Err(ModelError::Config("checkpoint_every and stride must be positive".into()));
        }
        let w = &self.weights;
        check_rates(
            "the retargeting run",
            &[("learning_rate", self.learning_rate)],
            &[
                ("weights.rec", w.rec),
                ("weights.latent", w.latent),
                ("weights.ee", w.ee),
                ("weights.adv", w.adv),
                ("weights.align", w.align),
                ("weights.ee_pos", w.ee_pos),
                ("quaternion_std_floor", self.quaternion_std_floor),
                ("root_std_floor", self.root_std_floor),
            ],
        )?;
        if !(0.0..=1.0).contains(&self.reverse_probability) {
            return Err(ModelError::Config("reverse_probability must be in [0, 1]".into()));
        }
        check_sizes(
            "the retargeting run",
            &[("window", self.window), ("pool_size", self.pool_size), ("batch_size", self.batch_size)],
        )?;
        Ok(())
    }
}

/// Weights of the loss terms (paper: 1, 1, 2, 0.25).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LossWeights {
    /// Reconstruction.
    pub rec: f64,
    /// Latent consistency.
    pub latent: f64,
    /// End-effector velocity.
    pub ee: f64,
    /// Adversarial (generator side).
    pub adv: f64,
    /// Latent distribution alignment across skeletons (0 in runs made before the term existed).
    #[serde(default)]
    pub align: f64,
    /// Chain-normalised end-effector positions of cross pairs (0 in older runs).
    #[serde(default)]
    pub ee_pos: f64,
}

impl LossWeights {
    /// The paper's four weights alone (1, 1, 2, 0.25), without the alignment terms.
    pub fn paper() -> LossWeights {
        LossWeights { rec: 1.0, latent: 1.0, ee: 2.0, adv: 0.25, align: 0.0, ee_pos: 0.0 }
    }

    /// The presets' weights: the paper's four, plus latent alignment 1 and end-effector
    /// position 1, which make the latents of different skeletons one space.
    pub fn shared_latent() -> LossWeights {
        LossWeights { align: 1.0, ee_pos: 1.0, ..LossWeights::paper() }
    }
}
