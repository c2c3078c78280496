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

/// Feature size.
pub const FEATURES: usize = 32;

pub use ug_config::fgd::{FgdConfig, MIN_INPUT_STD};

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
