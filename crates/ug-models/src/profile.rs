//! The two run profiles (SPEC, "Two run profiles"): `paper` follows the paper's method and is
//! the default for training; `compat` reproduces the reference implementation's numerics so that
//! its released checkpoints load and compute what they computed there.

use serde::{Deserialize, Serialize};

/// Which numerics a run follows, recorded in its configuration and never guessed.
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
