//! The settings of an `add-skeleton` run: a new skeleton's networks trained against a frozen
//! retargeting run.

use std::path::Path;

use crate::{ModelError, check_rates, check_sizes};
use serde::{Deserialize, Serialize};

/// The settings of one `add-skeleton` run (`OUT/add_skeleton.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AddSkeletonConfig {
    /// The retargeting run the skeleton is added to (left unchanged).
    pub base_run: String,
    /// The folder of the new skeleton's BVH takes.
    pub bvh: String,
    /// Windows per step.
    pub batch_size: usize,
    /// Adam learning rate.
    pub learning_rate: f64,
    /// Total steps.
    pub steps: usize,
    /// Steps between checkpoints (and validations).
    pub checkpoint_every: usize,
    /// Checkpoints kept.
    pub keep_checkpoints: usize,
    /// Seed of the new networks' initialisation and of the batches.
    pub seed: u64,
    /// Loss weights.
    pub weights: AddWeights,
}

/// Weights of the add-skeleton losses.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AddWeights {
    /// Reconstruction on the new skeleton.
    pub rec: f64,
    /// Reconstruction through each run skeleton's decoder and encoder.
    pub cycle: f64,
    /// Latent consistency.
    pub latent: f64,
    /// End-effector velocity.
    pub ee: f64,
    /// End-effector position.
    pub ee_pos: f64,
}

impl Default for AddWeights {
    /// The run's own weights for the shared terms (1, 1, 2, 1), and 1 for the cycle.
    fn default() -> AddWeights {
        AddWeights { rec: 1.0, cycle: 1.0, latent: 1.0, ee: 2.0, ee_pos: 1.0 }
    }
}

impl AddSkeletonConfig {
    /// Defaults: batch 16, Adam 2e-4, 1000 steps, checkpoints every 100.
    pub fn new(base_run: &Path, bvh: &Path) -> AddSkeletonConfig {
        AddSkeletonConfig {
            base_run: base_run.display().to_string(),
            bvh: bvh.display().to_string(),
            batch_size: 16,
            learning_rate: 2e-4,
            steps: 1000,
            checkpoint_every: 100,
            keep_checkpoints: 3,
            seed: 0,
            weights: AddWeights::default(),
        }
    }

    /// Checks the values.
    pub fn validate(&self) -> Result<(), ModelError> {
        if self.batch_size == 0 || self.steps == 0 || self.checkpoint_every == 0 {
            return Err(ModelError::Config("batch size, steps and checkpoint interval must be positive".into()));
        }
        check_sizes("add-skeleton", &[("batch_size", self.batch_size)])?;
        let w = self.weights;
        check_rates(
            "add-skeleton",
            &[("learning_rate", self.learning_rate)],
            &[
                ("weights.rec", w.rec),
                ("weights.cycle", w.cycle),
                ("weights.latent", w.latent),
                ("weights.ee", w.ee),
                ("weights.ee_pos", w.ee_pos),
            ],
        )
    }
}
