//! Training stages of unigesture: the resumable training loop with loss logs and plots, the
//! retargeting stage, the diffusion stage, the VQ-VAE of upper-body gesture units, the reward
//! model and the reinforcement-learning fine-tuning. Runs are read back for use by
//! `ug-generate`, which also defines their directories and configurations.

pub mod alloc;
pub mod diffusion;
pub mod fgd;
pub mod reinforce;
pub mod retarget;
pub mod reward;
pub mod run;
pub mod vqvae;

pub use run::{LossLog, Progress, RunDir, RunError, RunMeta, Schedule, Silent, Stepper, TrainReport, run_steps};
pub use ug_generate::{features, weights};
pub use ug_models::seeded;
