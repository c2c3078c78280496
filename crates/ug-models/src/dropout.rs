//! Dropout whose mask is drawn in bulk on the CPU.
//!
//! burn's [`burn::nn::Dropout`] asks the backend for a Bernoulli tensor, which burn-flex fills one
//! element at a time through rand's distribution sampler on a ChaCha12 generator, then
//! multiplies twice (by the mask, then by 1/keep). On the paper-size denoiser at batch 64 that
//! drawing was 8–14% of a training step. [`Dropout`] here has the same semantics and the same
//! switches (training flag, autodiff device, probability 0), but on burn-flex it draws one seed
//! from the device's generator (so `device.seed(s)` still fixes every mask, and a resumed run
//! draws what an uninterrupted one draws) and expands it with ChaCha8 into the final mask, 0 or
//! 1/keep, 32 random bits per element in blocks that threads fill independently: the mask is
//! the same whatever the thread count. On other devices (wgpu) it is burn's dropout.

use burn::module::Module;
use burn::nn::DropoutConfig;
use burn::tensor::{Device, Distribution, Tensor, TensorData};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// Elements per independently generated block of a mask (its own ChaCha8 stream).
const BLOCK: usize = 1 << 16;

/// Randomly zeroes elements during training and scales the kept ones by 1/(1 − prob).
#[derive(Module, Debug)]
pub struct Dropout {
    inner: burn::nn::Dropout,
}

impl Dropout {
    /// A dropout layer with drop probability `prob` (0 ≤ prob < 1; panics otherwise, as burn's).
    pub fn new(prob: f64) -> Dropout {
        Dropout { inner: DropoutConfig::new(prob).init() }
    }

    /// The drop probability.
    pub fn prob(&self) -> f64 {
        self.inner.prob
    }

    /// The input with dropout applied when training on an autodiff device, else the input.
    pub fn forward<const D: usize>(&self, input: Tensor<D>) -> Tensor<D> {
        let device = input.device();
        if !self.inner.training.is_enabled() || !device.is_autodiff() || self.inner.prob == 0.0 {
            return input;
        }
        let plain = device.clone().without_autodiff();
        if plain != Device::flex() {
            return self.inner.forward(input);
        }
        // One seed from the device's generator (48 random bits from two uniform draws).
        let draws = Tensor::<1>::random([2], Distribution::Uniform(0.0, 1.0), &plain).into_data();
        let draws = draws.try_to_vec::<f32>().unwrap_or_default();
        let bits = |v: Option<&f32>| u64::from((v.copied().unwrap_or(0.0) * 16_777_216.0) as u32);
        let seed = bits(draws.first()) << 24 | bits(draws.get(1));
        let shape = input.shape();
        let mask = dropout_mask(shape.num_elements(), 1.0 - self.inner.prob, seed);
        input * Tensor::<D>::from_data(TensorData::new(mask, shape), &device)
    }
}

/// `n` mask values, each 1/keep with probability `keep` and 0 otherwise: element i is kept when
/// the i-th 32-bit word of its block's ChaCha8 stream (seed `seed`, stream = block index) is
/// below keep·2³². Threads fill whole blocks, so the mask does not depend on their number.
pub fn dropout_mask(n: usize, keep: f64, seed: u64) -> Vec<f32> {
    let threshold = (keep.clamp(0.0, 1.0) * 4_294_967_296.0).round();
    let scale = (1.0 / keep) as f32;
    let mut mask = vec![0f32; n];
    mask.par_chunks_mut(BLOCK).enumerate().for_each(|(b, chunk)| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(b as u64);
        let mut words = vec![0u32; chunk.len()];
        rng.fill(&mut words[..]);
        for (m, w) in chunk.iter_mut().zip(&words) {
            *m = if f64::from(*w) < threshold { scale } else { 0.0 };
        }
    });
    mask
}
