//! The diffusion stage: training the speech-driven denoiser on primal latents (SPEC §5). The
//! trained run is used through `ug_generate::diffusion::DiffusionRun`.

pub mod data;
mod distill;
mod train;

pub use distill::{DistillReport, distill};
pub use train::{DiffusionReport, time_training_steps, train_diffusion, train_diffusion_on, validation_loss};
pub use ug_generate::diffusion::{DiffusionTrainConfig, DistillConfig};
