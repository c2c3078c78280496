//! The configurations of unigesture's networks and training runs as their run folders store
//! them (`RUN/config.toml`, `OUT/add_skeleton.toml`, …), with the checks that refuse a damaged
//! one with one clear line before anything is allocated or built.
//!
//! Nothing here needs a tensor library: the networks (`ug-models`) and the training stages
//! (`ug-generate`, `ug-train`) re-export these types where they are used, and the fuzz targets
//! read them without building burn.

pub mod add_skeleton;
pub mod denoiser;
pub mod diffusion;
pub mod features;
pub mod fgd;
pub mod retarget;
pub mod reward;
pub mod vq;

pub use add_skeleton::{AddSkeletonConfig, AddWeights};
pub use denoiser::DenoiserConfig;
pub use diffusion::{DiffusionTrainConfig, DistillConfig};
pub use features::FeatureSpec;
pub use fgd::FgdConfig;
pub use retarget::{GlobalRule, LossWeights, RetargetConfig, RetargetTrainConfig};
pub use reward::{ReinforceConfig, RewardConfig, RewardTrainConfig};
pub use vq::{VqConfig, VqTrainConfig};

use serde::{Deserialize, Serialize};

/// Why a network could not be built from its configuration.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A configuration whose values do not make a network.
    #[error("{0}")]
    Config(String),
    /// A skeleton the network cannot be built for.
    #[error("skeleton '{name}': {message}")]
    Skeleton {
        /// The skeleton's name.
        name: String,
        /// What does not fit.
        message: String,
    },
    /// A checkpoint file that cannot be read or does not fit the network (one line per file:
    /// the key and the expected shape where one is to blame).
    #[error("{file}: {message}")]
    Checkpoint {
        /// The file.
        file: String,
        /// What is wrong with it.
        message: String,
    },
}

/// Which numerics a run follows, recorded in its configuration and never guessed (SPEC, "Two
/// run profiles"): `paper` follows the paper's method and is the default for training; `compat`
/// reproduces the reference implementation's numerics so that its released checkpoints load and
/// compute what they computed there.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RunProfile {
    /// The paper's method (and this project's fixes of the reference's bugs).
    #[default]
    Paper,
    /// The reference implementation's numerics, quirks included (SPEC §10).
    Compat,
}

impl RunProfile {
    /// The name used in configuration files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            RunProfile::Paper => "paper",
            RunProfile::Compat => "compat",
        }
    }

    /// Whether this is the compat profile.
    pub fn is_compat(self) -> bool {
        self == RunProfile::Compat
    }
}

impl std::fmt::Display for RunProfile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for RunProfile {
    type Err = String;
    fn from_str(s: &str) -> Result<RunProfile, String> {
        match s {
            "paper" => Ok(RunProfile::Paper),
            "compat" => Ok(RunProfile::Compat),
            other => Err(format!("unknown profile '{other}' (expected paper or compat)")),
        }
    }
}

/// The largest any one size of a network's configuration may be: a configuration over it is
/// damaged or not this program's, and is refused before anything is allocated.
pub const MAX_DIMENSION: usize = 1 << 16;

/// Refuses a configuration one of whose `sizes` (name, value) exceeds [`MAX_DIMENSION`].
pub fn check_sizes(what: &str, sizes: &[(&str, usize)]) -> Result<(), ModelError> {
    match sizes.iter().find(|(_, v)| *v > MAX_DIMENSION) {
        Some((name, v)) => Err(ModelError::Config(format!(
            "{what}: {name} = {v} is over {MAX_DIMENSION}; the configuration is damaged or not this program's"
        ))),
        None => Ok(()),
    }
}

/// Refuses a configuration one of whose rates or weights is not a finite number: `positive`
/// ones (name, value) must be above 0, `non_negative` ones at least 0.
pub fn check_rates(what: &str, positive: &[(&str, f64)], non_negative: &[(&str, f64)]) -> Result<(), ModelError> {
    for (name, v) in positive {
        if !(v.is_finite() && *v > 0.0) {
            return Err(ModelError::Config(format!("{what}: {name} = {v} must be a positive number")));
        }
    }
    for (name, v) in non_negative {
        if !(v.is_finite() && *v >= 0.0) {
            return Err(ModelError::Config(format!("{what}: {name} = {v} must be a number not below 0")));
        }
    }
    Ok(())
}
