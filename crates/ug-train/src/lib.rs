//! Training stages of unigesture: self-describing run directories with atomic checkpoints and
//! exact resume, loss logs and plots, and the retargeting stage.

pub mod plot;
pub mod retarget;
pub mod run;

pub use run::{LossLog, RunDir, RunError, RunMeta};
