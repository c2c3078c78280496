//! Training stages of unigesture: self-describing run directories with atomic checkpoints and
//! exact resume, loss logs and plots, the retargeting stage and the diffusion stage with
//! generation.

pub mod diffusion;
pub mod plot;
pub mod retarget;
pub mod run;
pub mod weights;

pub use run::{LossLog, Progress, RunDir, RunError, RunMeta, Schedule, Stepper, TrainReport, run_steps};
