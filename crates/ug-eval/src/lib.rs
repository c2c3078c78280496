//! The field's evaluation metrics for co-speech gesture (SPEC §9), as pure functions over global
//! joint positions in centimetres (y up) and, for beat alignment, audio onsets:
//!
//! | metric | module | better |
//! |---|---|---|
//! | global CCA, CCA per sequence | [`cca`] | closer to 1 |
//! | Fréchet gesture distance (FGD) | [`frechet`], features of a trained network in [`fgd`] | lower |
//! | diversity of kinetic features | [`kinetic`] | closer to the ground truth's |
//! | average jerk and acceleration | [`smoothness`] | closer to the ground truth's |
//! | Hellinger distance of speed histograms | [`hellinger`] | lower |
//! | Beat Align Score | [`beat`] | higher |
//! | foot skating | [`skating`] | closer to the ground truth's |
//! | lower-body posture (feet distance, hip height, knee angle) | [`posture`] | within the ground truth's range |
//! | hand speed following a known true hand speed (synthetic speech) | [`follow`] | higher |
//!
//! [`suite`] computes all of them for a set of (prediction, ground truth) pairs with bootstrap
//! confidence intervals; [`report`] prints the paper's tables and writes Markdown, CSV and JSON.
//!
//! Two protocols ([`Protocol`]): `paper` follows the paper's definitions with the reference
//! implementation's bugs fixed; `compat` keeps those bugs (SPEC §10, Q49–Q54) so that numbers can
//! be compared with the published tables.

pub mod beat;
pub mod cca;
pub mod fgd;
pub mod follow;
pub mod frechet;
pub mod hellinger;
pub mod kinetic;
pub mod load;
pub mod plot;
pub mod posture;
pub mod report;
pub mod skating;
pub mod smoothness;
pub mod suite;

use serde::{Deserialize, Serialize};

/// Why an evaluation could not be made.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The inputs do not fit together or cannot be read: the message names the file, the
    /// sequence or the joints.
    #[error("{0}")]
    Input(String),
}

/// Which definitions the metrics follow.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Protocol {
    /// The paper's definitions with the reference's bugs fixed: jerk, acceleration and speeds at
    /// the data's 30 fps, kinetic acceleration with correct precedence, the two wrists'
    /// histogram, onsets converted to motion frames.
    #[default]
    Paper,
    /// The reference implementation's numbers: the GENEA-2020 factor of 20 fps (Q49), the
    /// kinetic precedence bug (Q51), raw onset indices (Q52), the reference's histogram columns
    /// (Q53, Q54).
    Compat,
}

impl Protocol {
    /// The frame rate jerk, acceleration and histogram speeds are scaled with (the data is 30 fps).
    pub fn speed_fps(self) -> f64 {
        match self {
            Protocol::Paper => 30.0,
            Protocol::Compat => 20.0,
        }
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Protocol::Paper => "paper",
            Protocol::Compat => "compat",
        }
    }
}

/// Global joint positions of one sequence: `frames × joints × 3` values in centimetres, y up.
#[derive(Clone, Debug, PartialEq)]
pub struct Positions {
    /// Frames per second.
    pub fps: f64,
    /// Joint names, one per joint.
    pub names: Vec<String>,
    /// Row-major `frames × joints × 3`.
    pub data: Vec<f64>,
}

impl AsRef<[f64]> for Positions {
    /// The `frames × joints × 3` values.
    fn as_ref(&self) -> &[f64] {
        &self.data
    }
}

impl Positions {
    /// Positions from `frames × joints × 3` values.
    pub fn new(fps: f64, names: Vec<String>, data: Vec<f64>) -> Positions {
        debug_assert!(names.is_empty() || data.len().is_multiple_of(names.len() * 3));
        Positions { fps, names, data }
    }

    /// Joints.
    pub fn joints(&self) -> usize {
        self.names.len()
    }

    /// Frames.
    pub fn frames(&self) -> usize {
        if self.names.is_empty() { 0 } else { self.data.len() / (3 * self.names.len()) }
    }

    /// Position of joint `j` at frame `t`.
    pub fn at(&self, t: usize, j: usize) -> [f64; 3] {
        let i = (t * self.names.len() + j) * 3;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    /// Frame `t` as `joints × 3` values.
    pub fn frame(&self, t: usize) -> &[f64] {
        let w = 3 * self.names.len();
        &self.data[t * w..(t + 1) * w]
    }

    /// The first `frames` frames.
    pub fn truncated(&self, frames: usize) -> Positions {
        let w = 3 * self.names.len();
        Positions {
            fps: self.fps,
            names: self.names.clone(),
            data: self.data[..frames.min(self.frames()) * w].to_vec(),
        }
    }

    /// Index of the joint whose name (namespace such as `mixamorig:` and case ignored) is `name`.
    pub fn find(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| ug_motion::skeleton::base_name(n).eq_ignore_ascii_case(name))
    }
}

/// Mean and population standard deviation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeanStd {
    /// Mean.
    pub mean: f64,
    /// Population standard deviation.
    pub std: f64,
}

impl MeanStd {
    /// Of `values` (NaN for none).
    pub fn of(values: &[f64]) -> MeanStd {
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
        MeanStd { mean, std: var.sqrt() }
    }
}
