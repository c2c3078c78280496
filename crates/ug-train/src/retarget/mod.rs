//! The retargeting stage: training the skeleton-aware autoencoders of every skeleton in a
//! corpus around one primal latent (SPEC §4.8), encoding a corpus with the result and measuring
//! it. The trained run is used through `ug_generate::retarget::RetargetRun`.

pub mod add;
pub mod data;
pub mod encode;
pub mod eval;
pub mod losses;
mod pool;
mod train;

pub use losses::{LossWeights, Losses};
pub use train::{TrainProgress, train_retarget, train_retarget_on};
pub use ug_generate::retarget::RetargetTrainConfig;
