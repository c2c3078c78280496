//! The VQ-VAE of upper-body gesture units (SPEC §6), Jukebox-style as in Bailando.
//!
//! Input: the upper-body channels of the primal latent `(batch, C_in, T)` at 7.5 fps,
//! unnormalised, T even. Encoder: Conv1d(C_in → W, kernel 4, stride 2, padding 1) halves time,
//! three residual blocks with dilations 1, 3, 9 (x + Conv1d_k1(ReLU(Conv1d_k3,dilated(ReLU(x))))),
//! Conv1d(W → W, k 3). Each output step u_t is replaced by its nearest codebook vector
//! (‖u‖² − 2u·e + ‖e‖², no normalisation), with the straight-through estimator
//! u_q = u + sg(e_z − u). Decoder: Conv1d(W → W, k 3), residual blocks with dilations 9, 3, 1,
//! ConvTranspose1d(W → W, kernel 4, stride 2, padding 1) doubles time, Conv1d(W → C_in, k 3).
//!
//! The codebook is not a parameter: it is maintained by exponential moving averages of the
//! vectors assigned to each code ([`Codebook::update`], μ = 0.99), and codes used less than once
//! (in the average) are replaced by random current encoder outputs.

use burn::module::Module;
use burn::nn::PaddingConfig1d;
use burn::nn::conv::{Conv1d, Conv1dConfig, ConvTranspose1d, ConvTranspose1dConfig};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Int, Tensor, TensorData};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

pub use ug_config::VqConfig;

/// x + Conv1d_k1(ReLU(Conv1d_k3,dilation δ(ReLU(x)))).
#[derive(Module, Debug)]
pub struct ResBlock {
    dilated: Conv1d,
    pointwise: Conv1d,
}

impl ResBlock {
    fn new(width: usize, dilation: usize, device: &Device) -> ResBlock {
        ResBlock {
            dilated: Conv1dConfig::new(width, width, 3)
                .with_dilation(dilation)
                .with_padding(PaddingConfig1d::Explicit(dilation, dilation))
                .init(device),
            pointwise: Conv1dConfig::new(width, width, 1).init(device),
        }
    }

    fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        x.clone() + self.pointwise.forward(relu(self.dilated.forward(relu(x))))
    }
}

/// The encoder and decoder (the codebook lives in [`Codebook`]).
#[derive(Module, Debug)]
pub struct VqVae {
    enc_down: Conv1d,
    enc_res: Vec<ResBlock>,
    enc_out: Conv1d,
    dec_in: Conv1d,
    dec_res: Vec<ResBlock>,
    dec_up: ConvTranspose1d,
    dec_out: Conv1d,
}

fn same(c_in: usize, c_out: usize, device: &Device) -> Conv1d {
    Conv1dConfig::new(c_in, c_out, 3).with_padding(PaddingConfig1d::Explicit(1, 1)).init(device)
}

impl VqVae {
    /// A network with burn's default initialisation.
    pub fn new(c: &VqConfig, device: &Device) -> VqVae {
        let dilations: Vec<usize> = (0..c.depth).map(|i| 3usize.pow(i as u32)).collect();
        let code = c.code_width();
        VqVae {
            enc_down: Conv1dConfig::new(c.channels, c.width, 4)
                .with_stride(2)
                .with_padding(PaddingConfig1d::Explicit(1, 1))
                .init(device),
            enc_res: dilations.iter().map(|&d| ResBlock::new(c.width, d, device)).collect(),
            enc_out: same(c.width, code, device),
            dec_in: same(code, c.width, device),
            dec_res: dilations.iter().rev().map(|&d| ResBlock::new(c.width, d, device)).collect(),
            dec_up: ConvTranspose1dConfig::new([c.width, code], 4).with_stride(2).with_padding(1).init(device),
            dec_out: same(code, c.channels, device),
        }
    }

    /// Encoder output u `(batch, code width, T/2)` of `(batch, channels, T)`.
    pub fn encode(&self, x: Tensor<3>) -> Tensor<3> {
        let mut h = self.enc_down.forward(x);
        for b in &self.enc_res {
            h = b.forward(h);
        }
        self.enc_out.forward(h)
    }

    /// Reconstruction `(batch, channels, T)` of quantised vectors `(batch, code width, T/2)`.
    pub fn decode(&self, q: Tensor<3>) -> Tensor<3> {
        let mut h = self.dec_in.forward(q);
        for b in &self.dec_res {
            h = b.forward(h);
        }
        self.dec_out.forward(self.dec_up.forward(h))
    }
}

/// The codebook with its moving averages (row-major `codes × width`).
#[derive(Clone, Debug, PartialEq)]
pub struct Codebook {
    /// Codes.
    pub codes: usize,
    /// Vector width.
    pub width: usize,
    /// The code vectors.
    pub vectors: Vec<f32>,
    /// Moving average of the sum of the vectors assigned to each code.
    pub sum: Vec<f32>,
    /// Moving average of the number of vectors assigned to each code.
    pub count: Vec<f32>,
}

/// EMA decay.
pub const MU: f32 = 0.99;

/// `n` random rows of `pool` (`rows × width`): the pool is first tiled to at least `n` rows with
/// Gaussian noise of std 0.01/√width on the copies (SPEC §6.2).
fn random_rows(pool: &[f32], width: usize, n: usize, rng: &mut ChaCha8Rng) -> Vec<f32> {
    let rows = pool.len() / width;
    let mut tiled = pool.to_vec();
    if rows < n {
        let reps = n.div_ceil(rows.max(1));
        let std = 0.01 / (width as f64).sqrt();
        let noise = crate::diffusion::sampler::normal(rng, rows * width * (reps - 1));
        for r in 1..reps {
            for (i, v) in pool.iter().enumerate() {
                tiled.push(v + noise[(r - 1) * rows * width + i] * std as f32);
            }
        }
    }
    let total = tiled.len() / width;
    let mut order: Vec<usize> = (0..total).collect();
    for i in 0..n.min(total) {
        let j = rng.random_range(i..total);
        order.swap(i, j);
    }
    order[..n].iter().flat_map(|&r| tiled[r * width..(r + 1) * width].to_vec()).collect()
}

impl Codebook {
    /// A codebook initialised from encoder outputs `u` (`rows × width`).
    pub fn init(codes: usize, width: usize, u: &[f32], rng: &mut ChaCha8Rng) -> Codebook {
        let vectors = random_rows(u, width, codes, rng);
        Codebook { codes, width, sum: vectors.clone(), count: vec![1.0; codes], vectors }
    }

    /// The codebook as a `(codes, width)` tensor.
    pub fn tensor(&self, device: &Device) -> Tensor<2> {
        Tensor::from_data(TensorData::new(self.vectors.clone(), [self.codes, self.width]), device)
    }

    /// Squared distances `(rows, codes)` of vectors `(rows, width)` to every code.
    pub fn distances(&self, u: Tensor<2>) -> Tensor<2> {
        let e = self.tensor(&u.device());
        let uu = u.clone().square().sum_dim(1);
        let ee = e.clone().square().sum_dim(1).reshape([1, self.codes]);
        uu + ee - u.matmul(e.transpose()) * 2.0
    }

    /// The nearest code of each row of `u` `(rows, width)`.
    pub fn nearest(&self, u: Tensor<2>) -> Vec<usize> {
        let idx = self.distances(u).argmin(1);
        idx.into_data().iter::<i64>().map(|v| v as usize).collect()
    }

    /// The code vectors of `codes` as `(len, width)`.
    pub fn lookup(&self, codes: &[usize], device: &Device) -> Tensor<2> {
        let idx = Tensor::<1, Int>::from_data(
            TensorData::new(codes.iter().map(|&c| c as i64).collect::<Vec<_>>(), [codes.len()]),
            device,
        );
        self.tensor(device).select(0, idx)
    }

    /// One EMA step with encoder outputs `u` (`rows × width`) assigned to `codes`; codes whose
    /// average count falls below 1 are replaced by random rows of `u`. Returns the number of such
    /// dead codes.
    pub fn update(&mut self, u: &[f32], codes: &[usize], rng: &mut ChaCha8Rng) -> usize {
        let w = self.width;
        let mut batch_sum = vec![0.0f32; self.codes * w];
        let mut batch_count = vec![0.0f32; self.codes];
        for (r, &c) in codes.iter().enumerate() {
            batch_count[c] += 1.0;
            for k in 0..w {
                batch_sum[c * w + k] += u[r * w + k];
            }
        }
        for (s, b) in self.sum.iter_mut().zip(&batch_sum) {
            *s = MU * *s + (1.0 - MU) * b;
        }
        for (n, b) in self.count.iter_mut().zip(&batch_count) {
            *n = MU * *n + (1.0 - MU) * b;
        }
        let replacement = random_rows(u, w, self.codes, rng);
        let mut dead = 0;
        for j in 0..self.codes {
            if self.count[j] >= 1.0 {
                for k in 0..w {
                    self.vectors[j * w + k] = self.sum[j * w + k] / self.count[j];
                }
            } else {
                dead += 1;
                self.vectors[j * w..(j + 1) * w].copy_from_slice(&replacement[j * w..(j + 1) * w]);
            }
        }
        dead
    }
}

/// exp(entropy) of the code histogram: the effective number of codes used.
pub fn perplexity(codes: &[usize], n_codes: usize) -> f64 {
    let mut hist = vec![0.0f64; n_codes];
    codes.iter().for_each(|&c| hist[c] += 1.0);
    let n = codes.len().max(1) as f64;
    let h: f64 = hist.iter().filter(|&&c| c > 0.0).map(|&c| -(c / n) * (c / n).ln()).sum();
    h.exp()
}

/// Quantises `(batch, width, T)` encoder outputs: the nearest codes (batch-major) and the
/// straight-through vectors u + sg(e_z − u) (as `(batch, width, T)`).
pub fn quantise(u: Tensor<3>, book: &Codebook) -> (Vec<usize>, Tensor<3>, Tensor<3>) {
    let [b, w, t] = u.dims();
    let flat = u.clone().swap_dims(1, 2).reshape([b * t, w]);
    let codes = book.nearest(flat.clone().detach());
    let e = book.lookup(&codes, &u.device()).reshape([b, t, w]).swap_dims(1, 2);
    let st = u.clone() + (e.clone() - u).detach();
    (codes, st, e)
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;

    #[test]
    fn the_paper_model_has_the_spec_parameter_count() {
        let device = Device::flex();
        let m = VqVae::new(&VqConfig::paper(64), &device);
        // Encoder 4,067,328 + decoder 5,083,200 (SPEC §6.1).
        assert_eq!(m.num_params(), 9_150_528);
        let x = Tensor::<3>::zeros([2, 64, 30], &device);
        let u = m.encode(x);
        assert_eq!(u.dims(), [2, 512, 15]);
        assert_eq!(m.decode(u).dims(), [2, 64, 30]);
    }

    #[test]
    fn nearest_codes_and_ema_follow_the_definitions() {
        let device = Device::flex();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut book = Codebook {
            codes: 3,
            width: 2,
            vectors: vec![0.0, 0.0, 10.0, 0.0, 0.0, 10.0],
            sum: vec![0.0, 0.0, 10.0, 0.0, 0.0, 10.0],
            count: vec![1.0; 3],
        };
        let u = [1.0, 1.0, 9.0, 1.0, 8.0, -1.0, 0.5, 7.0];
        let codes = book.nearest(Tensor::from_data(TensorData::new(u.to_vec(), [4, 2]), &device));
        assert_eq!(codes, vec![0, 1, 1, 2]);
        let dead = book.update(&u, &codes, &mut rng);
        // Code 1: sum 0.99·(10, 0) + 0.01·(17, 0) over count 0.99 + 0.02 = 1.01.
        assert_eq!(dead, 0);
        assert!((book.vectors[2] - (9.9 + 0.17) / 1.01).abs() < 1e-5);
        assert!((book.vectors[3] - 0.0).abs() < 1e-6);
        // A code whose average count falls below 1 is replaced by an encoder output.
        book.count = vec![1.5, 0.5, 1.5];
        let batch = [0.1, 0.1, 0.2, 0.0];
        let dead = book.update(&batch, &[0, 2], &mut rng);
        assert_eq!(dead, 1, "{:?}", book.count);
        let replaced = &book.vectors[2..4];
        assert!(
            replaced.iter().zip(&batch[..2]).all(|(a, b)| (a - b).abs() < 0.01)
                || replaced.iter().zip(&batch[2..]).all(|(a, b)| (a - b).abs() < 0.01),
            "{replaced:?}"
        );
        assert!(perplexity(&[0, 1, 1, 2], 3) > 2.0 && perplexity(&[1, 1], 3) == 1.0);
    }

    #[test]
    fn straight_through_vectors_equal_the_codes_in_value() {
        let device = Device::flex();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let u: Vec<f32> = (0..2 * 4 * 6).map(|i| (i as f32 * 0.37).sin()).collect();
        let ut = Tensor::<3>::from_data(TensorData::new(u.clone(), [2, 4, 6]), &device);
        let flat: Vec<f32> = ut.clone().swap_dims(1, 2).reshape([12, 4]).into_data().iter::<f32>().collect();
        let book = Codebook::init(5, 4, &flat, &mut rng);
        let (codes, st, e) = quantise(ut, &book);
        assert_eq!(codes.len(), 12);
        let (a, b): (Vec<f32>, Vec<f32>) =
            (st.into_data().iter::<f32>().collect(), e.into_data().iter::<f32>().collect());
        assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-6));
    }
}
