//! Skeletal convolution, skeletal linear, pooling, unpooling and upsampling (SPEC §4.1).
//!
//! Channels are node-major: node i owns channels [i·c, (i+1)·c). A skeletal layer is a dense
//! layer whose weight is multiplied by a fixed 0/1 mask, so output node i only sees the input
//! nodes in its neighbour list. Weights are stored (out, in[, kernel]) like PyTorch's, so
//! released checkpoints map onto them directly.

use burn::module::{Module, Param};
use burn::tensor::module::conv1d;
use burn::tensor::ops::{ConvOptions, PadMode};
use burn::tensor::{Device, Tensor, TensorData};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// The 0/1 mask of a skeletal layer, row-major (out, in): output channel block i sees input
/// block j when j ∈ `neighbours[i]`.
pub fn skeletal_mask(neighbours: &[Vec<usize>], c_in: usize, c_out: usize) -> Vec<f32> {
    let n = neighbours.len();
    let (rows, cols) = (n * c_out, n * c_in);
    let mut mask = vec![0.0; rows * cols];
    for (i, list) in neighbours.iter().enumerate() {
        for &j in list {
            for r in i * c_out..(i + 1) * c_out {
                for c in j * c_in..(j + 1) * c_in {
                    mask[r * cols + c] = 1.0;
                }
            }
        }
    }
    mask
}

/// Weights uniform in ±1/√fan_in per output block, fan_in = unmasked inputs × kernel (SPEC §4.1).
fn masked_uniform(
    rng: &mut ChaCha8Rng,
    neighbours: &[Vec<usize>],
    c_in: usize,
    c_out: usize,
    kernel: usize,
) -> (Vec<f32>, Vec<f32>) {
    let n = neighbours.len();
    let cols = n * c_in;
    let mut w = vec![0.0f32; n * c_out * cols * kernel];
    let mut b = vec![0.0f32; n * c_out];
    for (i, list) in neighbours.iter().enumerate() {
        let fan_in = (list.len() * c_in * kernel).max(1) as f32;
        let bound = 1.0 / fan_in.sqrt();
        for r in i * c_out..(i + 1) * c_out {
            for &j in list {
                for c in j * c_in..(j + 1) * c_in {
                    for k in 0..kernel {
                        w[(r * cols + c) * kernel + k] = rng.random_range(-bound..bound);
                    }
                }
            }
            b[r] = rng.random_range(-bound..bound);
        }
    }
    (w, b)
}

/// The 0/1 mask of a skeletal convolution, (out, in, kernel): [`skeletal_mask`] repeated over the
/// kernel.
pub fn conv_mask(neighbours: &[Vec<usize>], c_in: usize, c_out: usize, kernel: usize) -> Vec<f32> {
    skeletal_mask(neighbours, c_in, c_out).iter().flat_map(|&m| std::iter::repeat_n(m, kernel)).collect()
}

/// A masked 1-D convolution over time with reflection (or no) padding.
#[derive(Module, Debug)]
pub struct SkeletalConv {
    /// (out, in, kernel); masked entries are ignored.
    pub weight: Param<Tensor<3>>,
    /// One per output channel.
    pub bias: Option<Param<Tensor<1>>>,
    mask: Tensor<3>,
    stride: usize,
    padding: usize,
}

impl SkeletalConv {
    /// A skeletal convolution over `neighbours` from `c_in` to `c_out` channels per node.
    pub fn new(
        neighbours: &[Vec<usize>],
        (c_in, c_out): (usize, usize),
        (kernel, stride, padding): (usize, usize, usize),
        bias: bool,
        rng: &mut ChaCha8Rng,
        device: &Device,
    ) -> SkeletalConv {
        let n = neighbours.len();
        let (rows, cols) = (n * c_out, n * c_in);
        let (w, b) = masked_uniform(rng, neighbours, c_in, c_out, kernel);
        let mask3 = conv_mask(neighbours, c_in, c_out, kernel);
        SkeletalConv {
            weight: Param::from_tensor(Tensor::from_data(TensorData::new(w, [rows, cols, kernel]), device)),
            bias: bias.then(|| Param::from_tensor(Tensor::from_data(TensorData::new(b, [rows]), device))),
            mask: Tensor::from_data(TensorData::new(mask3, [rows, cols, kernel]), device),
            stride,
            padding,
        }
    }

    /// `(batch, in, time)` → `(batch, out, time')`. Sequences too short to reflect (time ≤
    /// padding) are padded by repeating their end frames instead.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let [_, _, time] = x.dims();
        let x = match self.padding {
            0 => x,
            p if time > p => x.pad([(p, p)], PadMode::Reflect),
            p => x.pad([(p, p)], PadMode::Edge),
        };
        let weight = self.weight.val() * self.mask.clone();
        conv1d(x, weight, self.bias.as_ref().map(|b| b.val()), ConvOptions::new([self.stride], [0], [1], 1))
    }
}

/// A masked dense layer.
#[derive(Module, Debug)]
pub struct SkeletalLinear {
    /// (out, in); masked entries are ignored.
    pub weight: Param<Tensor<2>>,
    /// One per output channel.
    pub bias: Param<Tensor<1>>,
    mask: Tensor<2>,
}

impl SkeletalLinear {
    /// A skeletal linear layer over `neighbours` from `c_in` to `c_out` channels per node. The
    /// bias bound uses the full input width, ±1/√(n·c_in).
    pub fn new(
        neighbours: &[Vec<usize>],
        c_in: usize,
        c_out: usize,
        rng: &mut ChaCha8Rng,
        device: &Device,
    ) -> SkeletalLinear {
        let n = neighbours.len();
        let (rows, cols) = (n * c_out, n * c_in);
        let (w, _) = masked_uniform(rng, neighbours, c_in, c_out, 1);
        let bound = 1.0 / ((n * c_in) as f32).sqrt();
        let b: Vec<f32> = (0..rows).map(|_| rng.random_range(-bound..bound)).collect();
        SkeletalLinear {
            weight: Param::from_tensor(Tensor::from_data(TensorData::new(w, [rows, cols]), device)),
            bias: Param::from_tensor(Tensor::from_data(TensorData::new(b, [rows]), device)),
            mask: Tensor::from_data(TensorData::new(skeletal_mask(neighbours, c_in, c_out), [rows, cols]), device),
        }
    }

    /// `(batch, in)` → `(batch, out)`.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let w = (self.weight.val() * self.mask.clone()).transpose();
        x.matmul(w) + self.bias.val().unsqueeze_dim(0)
    }
}

/// The mean-pooling matrix (out nodes·c, in nodes·c) of `groups` over `in_nodes` nodes.
pub fn pool_matrix(groups: &[Vec<usize>], in_nodes: usize, c: usize) -> Vec<f32> {
    let cols = in_nodes * c;
    let mut m = vec![0.0; groups.len() * c * cols];
    for (i, g) in groups.iter().enumerate() {
        for &j in g {
            for ch in 0..c {
                m[(i * c + ch) * cols + j * c + ch] = 1.0 / g.len() as f32;
            }
        }
    }
    m
}

/// The unpooling matrix (in nodes·c, out nodes·c) copying each pooled node to its members.
pub fn unpool_matrix(groups: &[Vec<usize>], in_nodes: usize, c: usize) -> Vec<f32> {
    let rows = in_nodes * c;
    let cols = groups.len() * c;
    let mut m = vec![0.0; rows * cols];
    for (i, g) in groups.iter().enumerate() {
        for &j in g {
            for ch in 0..c {
                m[(j * c + ch) * cols + i * c + ch] = 1.0;
            }
        }
    }
    m
}

/// A fixed channel-mixing matrix applied at every time step: `(batch, in, time)` →
/// `(batch, out, time)`.
#[derive(Module, Debug)]
pub struct ChannelMap {
    matrix: Tensor<3>,
}

impl ChannelMap {
    /// From a row-major (out, in) matrix.
    pub fn new(values: Vec<f32>, out: usize, inp: usize, device: &Device) -> ChannelMap {
        ChannelMap { matrix: Tensor::from_data(TensorData::new(values, [1, out, inp]), device) }
    }

    /// Applies the map.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        self.matrix.clone().matmul(x)
    }

    /// Applies the map to `(batch, in)` vectors.
    pub fn forward_vec(&self, x: Tensor<2>) -> Tensor<2> {
        let [_, out, inp] = self.matrix.dims();
        x.matmul(self.matrix.clone().reshape([out, inp]).transpose())
    }
}

/// The (time_in, 2·time_in) matrix of linear ×2 upsampling with align_corners = false (PyTorch's
/// `Upsample(scale_factor=2, mode="linear")`): output t reads source (t + 0.5)/2 − 0.5, clamped.
pub fn upsample2_matrix(time: usize) -> Vec<f32> {
    let out = 2 * time;
    let mut m = vec![0.0f32; time * out];
    for t in 0..out {
        let src = ((t as f64 + 0.5) / 2.0 - 0.5).max(0.0);
        let i0 = (src.floor() as usize).min(time - 1);
        let i1 = (i0 + 1).min(time - 1);
        let w = (src - i0 as f64) as f32;
        m[i0 * out + t] += 1.0 - w;
        m[i1 * out + t] += w;
    }
    m
}

/// Linear ×2 upsampling along time: `(batch, channels, time)` → `(batch, channels, 2·time)`.
pub fn upsample2(x: Tensor<3>) -> Tensor<3> {
    let [_, _, time] = x.dims();
    let m = Tensor::<2>::from_data(TensorData::new(upsample2_matrix(time), [time, 2 * time]), &x.device());
    x.matmul(m.unsqueeze_dim(0))
}
