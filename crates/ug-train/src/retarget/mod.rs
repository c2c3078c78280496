//! The retargeting stage: training the skeleton-aware autoencoders of every skeleton in a
//! corpus around one primal latent (SPEC §4.8), and using the result.

pub mod data;
pub mod encode;
pub mod eval;
pub mod infer;
pub mod losses;
mod pool;
mod train;

use serde::{Deserialize, Serialize};
use ug_models::retarget::RetargetConfig;

pub use infer::{RetargetRun, SkeletonModel};
pub use losses::{LossWeights, Losses};
pub use train::{TrainProgress, train_retarget};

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
        })
    }

    /// Checks the values.
    pub fn validate(&self) -> Result<(), String> {
        self.model.validate()?;
        if !self.window.is_multiple_of(4) || self.window < 16 {
            return Err(format!("window must be a multiple of 4 and at least 16 frames, not {}", self.window));
        }
        if self.batch_size < 2 {
            return Err("batch_size must be at least 2 (the discriminator uses batch normalisation)".into());
        }
        if self.checkpoint_every == 0 || self.stride == 0 {
            return Err("checkpoint_every and stride must be positive".into());
        }
        if !(self.learning_rate > 0.0 && self.learning_rate.is_finite()) {
            return Err("learning_rate must be positive".into());
        }
        Ok(())
    }
}
