//! Training stages of unigesture: self-describing run directories with atomic checkpoints and
//! exact resume, loss logs and plots, the retargeting stage, the diffusion stage with
//! generation, and the VQ-VAE of upper-body gesture units.

pub mod diffusion;
pub mod features;
mod init;
pub mod plot;
pub mod reinforce;
pub mod retarget;
pub mod reward;
pub mod run;
pub mod vqvae;
pub mod weights;

pub use init::seeded;
pub use run::{LossLog, Progress, RunDir, RunError, RunMeta, Schedule, Silent, Stepper, TrainReport, run_steps};
