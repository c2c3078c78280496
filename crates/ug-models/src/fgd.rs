//! The FGD feature network (SPEC §9.3): a convolutional autoencoder over windows of joint
//! positions whose 32-d bottleneck is the feature space of the Fréchet gesture distance.
//!
//! Input `(B, window, 3·J)`, raw centimetres. Encoder: three Conv1d + BatchNorm + LeakyReLU(0.2)
//! (kernels 3, 3, 4 with stride 2), a fourth Conv1d, then Linear 256 and 128 with BatchNorm and
//! an activation, and Linear → 32. Decoder: Linear 64 (BatchNorm, activation), Linear to
//! `(4, window)`, two ConvTranspose1d + BatchNorm + LeakyReLU(0.2), two Conv1d. For the default
//! 120 frames time runs 120 → 118 → 116 → 57 → 55 and the flattened size is 1760.
//!
//! The fully connected activation is LeakyReLU(0.2) (the paper); the reference passed a boolean
//! as the slope, i.e. 1.0, the identity (Q50): `slope = 1.0` reproduces it.

use burn::module::Module;
use burn::nn::conv::{Conv1d, Conv1dConfig, ConvTranspose1d, ConvTranspose1dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, Linear, LinearConfig};
use burn::tensor::activation::leaky_relu;
use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};
use ug_data::representation::Layout;

/// Feature size.
pub const FEATURES: usize = 32;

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
    pub fn validate(&self) -> Result<(), crate::ModelError> {
        crate::check_sizes("the FGD network", &[("joints", self.joints), ("window", self.window)])?;
        if !self.input_mean.is_empty()
            && (self.input_mean.len() != 3 * self.joints || self.input_std.len() != 3 * self.joints)
        {
            return Err(crate::ModelError::Config("the input statistics do not match the joint count".into()));
        }
        if self.window < 16 {
            return Err(crate::ModelError::Config(format!("window {} is too short (at least 16 frames)", self.window)));
        }
        if self.joints == 0 || self.joint_names.len() != self.joints {
            return Err(crate::ModelError::Config("the joint list is empty or does not match the joint count".into()));
        }
        if self.batch_size < 2 {
            return Err(crate::ModelError::Config("batch normalisation needs batches of at least 2 windows".into()));
        }
        if self.train_stride == 0 || self.eval_stride == 0 || self.checkpoint_every == 0 {
            return Err(crate::ModelError::Config("strides and the checkpoint interval must be positive".into()));
        }
        Ok(())
    }

    /// Time length after the encoder's convolutions.
    pub fn encoded_frames(&self) -> usize {
        (self.window - 4 - 4) / 2 + 1 - 2
    }
}

/// Window starts 0, stride, … below `frames − window`: the reference's enumeration, which leaves
/// out the final exact-fit window (Q57).
pub fn window_starts(frames: usize, window: usize, stride: usize) -> Vec<usize> {
    (0..frames.saturating_sub(window)).step_by(stride.max(1)).collect()
}

/// The autoencoder.
#[derive(Module, Debug)]
pub struct FgdNet {
    enc_conv: Vec<Conv1d>,
    enc_conv_bn: Vec<BatchNorm>,
    enc_fc: Vec<Linear>,
    enc_fc_bn: Vec<BatchNorm>,
    dec_fc: Vec<Linear>,
    dec_fc_bn: BatchNorm,
    dec_up: Vec<ConvTranspose1d>,
    dec_up_bn: Vec<BatchNorm>,
    dec_conv: Vec<Conv1d>,
    slope: f64,
    window: usize,
}

/// A network initialised from the device generator seeded with `seed` (the same seed gives the
/// same weights whatever else runs at the time).
pub fn seeded_net(config: &FgdConfig, device: &Device, seed: u64) -> FgdNet {
    crate::seeded(device, seed, || FgdNet::new(config, device))
}

fn bn1(x: &BatchNorm, v: Tensor<2>) -> Tensor<2> {
    let [b, f] = v.dims();
    x.forward(v.reshape([b, f, 1])).reshape([b, f])
}

impl FgdNet {
    /// A randomly initialised network (from the device's generator; see [`seeded_net`]).
    pub fn new(config: &FgdConfig, device: &Device) -> FgdNet {
        let c = 3 * config.joints;
        let conv = |i, o, k| Conv1dConfig::new(i, o, k).init(device);
        let bn = |n| BatchNormConfig::new(n).init(device);
        let fc = |i, o| LinearConfig::new(i, o).init(device);
        let flat = 32 * config.encoded_frames();
        FgdNet {
            enc_conv: vec![
                conv(c, 32, 3),
                conv(32, 64, 3),
                Conv1dConfig::new(64, 64, 4).with_stride(2).init(device),
                conv(64, 32, 3),
            ],
            enc_conv_bn: vec![bn(32), bn(64), bn(64)],
            enc_fc: vec![fc(flat, 256), fc(256, 128), fc(128, FEATURES)],
            enc_fc_bn: vec![bn(256), bn(128)],
            dec_fc: vec![fc(FEATURES, 64), fc(64, 4 * config.window)],
            dec_fc_bn: bn(64),
            dec_up: vec![
                ConvTranspose1dConfig::new([4, 32], 3).init(device),
                ConvTranspose1dConfig::new([32, 32], 3).init(device),
            ],
            dec_up_bn: vec![bn(32), bn(32)],
            dec_conv: vec![conv(32, 32, 3), conv(32, c, 3)],
            slope: config.slope,
            window: config.window,
        }
    }

    /// Features `(B, 32)` of windows `(B, window, 3·J)`.
    pub fn encode(&self, x: Tensor<3>) -> Tensor<2> {
        let mut h = x.swap_dims(1, 2);
        for (conv, bn) in self.enc_conv.iter().zip(&self.enc_conv_bn) {
            h = leaky_relu(bn.forward(conv.forward(h)), 0.2);
        }
        let h = self.enc_conv[3].forward(h);
        let [b, ch, t] = h.dims();
        let mut f = h.reshape([b, ch * t]);
        for (fc, bn) in self.enc_fc.iter().zip(&self.enc_fc_bn) {
            f = leaky_relu(bn1(bn, fc.forward(f)), self.slope);
        }
        self.enc_fc[2].forward(f)
    }

    /// Reconstruction `(B, window, 3·J)` of features `(B, 32)`.
    pub fn decode(&self, z: Tensor<2>) -> Tensor<3> {
        let b = z.dims()[0];
        let h = leaky_relu(bn1(&self.dec_fc_bn, self.dec_fc[0].forward(z)), self.slope);
        let mut h = self.dec_fc[1].forward(h).reshape([b, 4, self.window]);
        for (up, bn) in self.dec_up.iter().zip(&self.dec_up_bn) {
            h = leaky_relu(bn.forward(up.forward(h)), 0.2);
        }
        let h = self.dec_conv[0].forward(h);
        self.dec_conv[1].forward(h).swap_dims(1, 2)
    }

    /// Encode then decode.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        self.decode(self.encode(x))
    }
}

/// The network's input `(picks, window, 3·J)` of windows (each `window × 3·J` values, as
/// [`FgdConfig::input`] makes them).
pub fn batch(windows: &[Vec<f32>], picks: &[usize], config: &FgdConfig, device: &Device) -> Tensor<3> {
    let values: Vec<f32> = picks.iter().flat_map(|&i| windows[i].iter().copied()).collect();
    Tensor::from_data(TensorData::new(values, [picks.len(), config.window, 3 * config.joints]), device)
}
