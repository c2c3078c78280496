//! The FGD feature network's configuration (SPEC §9.3), which is also its training run's.

use crate::{ModelError, check_rates, check_sizes};
use serde::{Deserialize, Serialize};
use ug_data::representation::Layout;

/// Configuration of an FGD feature network and its training (`config.toml` of its run).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FgdConfig {
    /// Joints of the positions (the input is 3·joints wide).
    pub joints: usize,
    /// Their names, in order: evaluated motions must have the same joints.
    pub joint_names: Vec<String>,
    /// Frames per window (120 = 4 s at 30 fps).
    pub window: usize,
    /// Window stride of the training data.
    pub train_stride: usize,
    /// Window stride when computing features for the metric.
    pub eval_stride: usize,
    /// Slope of the fully connected layers' leaky ReLU (0.2 paper, 1.0 the reference's identity).
    pub slope: f64,
    /// Windows per step.
    pub batch_size: usize,
    /// Adam learning rate.
    pub learning_rate: f64,
    /// Total steps.
    pub steps: usize,
    /// Steps between checkpoints and validation losses.
    pub checkpoint_every: usize,
    /// Checkpoints kept.
    pub keep_checkpoints: usize,
    /// Seed of initialisation and batches.
    pub seed: u64,
    /// Where the ground truth comes from: a corpus folder or a folder of BVH files.
    pub source: String,
    /// The corpus skeleton (empty for a BVH folder).
    pub skeleton: String,
    /// The joints of corpus takes.
    pub layout: Layout,
    /// Standardise each joint coordinate with the training set's mean and standard deviation
    /// before the network (off in networks made before the option, and in the reference, which
    /// reads raw centimetres): without it the network spends its 32 features on the large,
    /// slow coordinates and barely sees legs that stand wrong or a lower body that stopped.
    #[serde(default)]
    pub standardise: bool,
    /// Per-coordinate mean of the training set (`3·joints`, empty until fitted).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub input_mean: Vec<f64>,
    /// Per-coordinate standard deviation, at least [`MIN_INPUT_STD`] cm.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub input_std: Vec<f64>,
}

/// Smallest standard deviation a standardised coordinate is divided by, in cm.
pub const MIN_INPUT_STD: f64 = 0.5;

impl FgdConfig {
    /// The reference's settings for `joints` joints (steps are set from the data: 100 epochs).
    pub fn paper(joint_names: Vec<String>) -> FgdConfig {
        FgdConfig {
            joints: joint_names.len(),
            joint_names,
            window: 120,
            train_stride: 10,
            eval_stride: 60,
            slope: 0.2,
            batch_size: 64,
            learning_rate: 4e-4,
            steps: 0,
            checkpoint_every: 500,
            keep_checkpoints: 2,
            seed: 0,
            source: String::new(),
            skeleton: String::new(),
            layout: Layout::Skeleton,
            standardise: true,
            input_mean: Vec::new(),
            input_std: Vec::new(),
        }
    }

    /// With [`FgdConfig::standardise`], fits the per-coordinate statistics on `train` (every
    /// frame of every sequence: `frames × 3·joints` values, frame-major); otherwise clears them.
    pub fn fit_input<P: AsRef<[f64]>>(&mut self, train: &[P]) {
        self.input_mean.clear();
        self.input_std.clear();
        let d = 3 * self.joints;
        if train.is_empty() || !self.standardise || d == 0 {
            return;
        }
        let (mut sum, mut sq, mut n) = (vec![0.0; d], vec![0.0; d], 0.0);
        for p in train.iter().map(AsRef::as_ref).filter(|p| p.len().is_multiple_of(d)) {
            for row in p.chunks_exact(d) {
                for (k, v) in row.iter().enumerate() {
                    sum[k] += v;
                    sq[k] += v * v;
                }
                n += 1.0;
            }
        }
        let n = f64::max(n, 1.0);
        self.input_mean = sum.iter().map(|s| s / n).collect();
        self.input_std =
            sq.iter().zip(&self.input_mean).map(|(q, m)| (q / n - m * m).max(0.0).sqrt().max(MIN_INPUT_STD)).collect();
    }

    /// A window's values as the network reads them (standardised when fitted).
    pub fn input(&self, values: &[f64]) -> Vec<f32> {
        let d = self.input_mean.len();
        if d == 0 {
            return values.iter().map(|&v| v as f32).collect();
        }
        values.iter().enumerate().map(|(i, v)| ((v - self.input_mean[i % d]) / self.input_std[i % d]) as f32).collect()
    }

    /// Checks sizes.
    pub fn validate(&self) -> Result<(), ModelError> {
        check_sizes(
            "the FGD network",
            &[("joints", self.joints), ("window", self.window), ("batch_size", self.batch_size)],
        )?;
        check_rates("the FGD network", &[], &[("learning_rate", self.learning_rate), ("slope", self.slope)])?;
        if self.input_mean.iter().any(|m| !m.is_finite()) || self.input_std.iter().any(|s| !(s.is_finite() && *s > 0.0))
        {
            return Err(ModelError::Config(
                "the input statistics must be finite, with standard deviations above 0".into(),
            ));
        }
        if self.input_mean.is_empty() != self.input_std.is_empty() {
            return Err(ModelError::Config(
                "the input statistics have a mean without a deviation or the reverse".into(),
            ));
        }
        if !self.input_mean.is_empty()
            && (self.input_mean.len() != 3 * self.joints || self.input_std.len() != 3 * self.joints)
        {
            return Err(ModelError::Config("the input statistics do not match the joint count".into()));
        }
        if self.window < 16 {
            return Err(ModelError::Config(format!("window {} is too short (at least 16 frames)", self.window)));
        }
        if self.joints == 0 || self.joint_names.len() != self.joints {
            return Err(ModelError::Config("the joint list is empty or does not match the joint count".into()));
        }
        if self.batch_size < 2 {
            return Err(ModelError::Config("batch normalisation needs batches of at least 2 windows".into()));
        }
        if self.train_stride == 0 || self.eval_stride == 0 || self.checkpoint_every == 0 {
            return Err(ModelError::Config("strides and the checkpoint interval must be positive".into()));
        }
        Ok(())
    }

    /// Time length after the encoder's convolutions.
    pub fn encoded_frames(&self) -> usize {
        (self.window - 4 - 4) / 2 + 1 - 2
    }
}
