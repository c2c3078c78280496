//! The image pool of past fakes each discriminator sees (SPEC §4.7): once full, each query
//! returns a stored fake with probability 0.5 (replacing it with the new one), otherwise the new
//! fake. Kept on the host so checkpoints can save it.

use burn::tensor::{Tensor, TensorData};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// A pool of discriminator inputs, one sample (`features × time`) each.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImagePool {
    capacity: usize,
    /// Stored samples.
    pub samples: Vec<Vec<f32>>,
    /// `[features, time]` of every sample.
    pub shape: [usize; 2],
}

impl ImagePool {
    /// An empty pool of `capacity` samples.
    pub fn new(capacity: usize) -> ImagePool {
        ImagePool { capacity, samples: Vec::new(), shape: [0, 0] }
    }

    /// Restores a pool's contents.
    pub fn with_samples(capacity: usize, shape: [usize; 2], samples: Vec<Vec<f32>>) -> ImagePool {
        ImagePool { capacity, samples, shape }
    }

    /// Exchanges a batch `(B, features, time)` of new fakes for the batch the discriminator sees.
    pub fn query(&mut self, batch: Tensor<3>, rng: &mut ChaCha8Rng) -> Tensor<3> {
        let [b, f, t] = batch.dims();
        let device = batch.device();
        if self.capacity == 0 {
            return batch;
        }
        self.shape = [f, t];
        let data = batch.into_data().try_to_vec::<f32>().unwrap_or_default();
        let mut out = Vec::with_capacity(data.len());
        for sample in data.chunks_exact(f * t) {
            if self.samples.len() < self.capacity {
                self.samples.push(sample.to_vec());
                out.extend_from_slice(sample);
            } else if rng.random_bool(0.5) {
                let k = rng.random_range(0..self.capacity);
                out.extend_from_slice(&self.samples[k]);
                self.samples[k] = sample.to_vec();
            } else {
                out.extend_from_slice(sample);
            }
        }
        Tensor::from_data(TensorData::new(out, [b, f, t]), &device)
    }
}
