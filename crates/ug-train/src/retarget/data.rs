//! Training windows of the retargeting stage (SPEC §2.7, §4.8): 64-frame windows at stride 32
//! of each skeleton's training takes, normalised with the skeleton's statistics.

use burn::tensor::{Device, Tensor, TensorData};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use ug_data::stats::window_starts;
use ug_data::{Corpus, Split};
use ug_generate::run::RunError;
use ug_models::retarget::SkeletonSpec;

/// One skeleton's share of the training data.
#[derive(Clone, Debug)]
pub struct SkeletonData {
    /// The skeleton.
    pub spec: SkeletonSpec,
    /// Per-channel mean.
    pub mean: Vec<f32>,
    /// Per-channel standard deviation.
    pub std: Vec<f32>,
    /// Channels of the representation.
    pub channels: usize,
    /// Normalised windows, each channel-major `channels × window`.
    pub windows: Vec<Vec<f32>>,
}

pub use ug_models::retarget::corpus_specs;

/// Normalises `frames × channels` motion in place.
pub fn normalise(motion: &mut [f32], mean: &[f32], std: &[f32]) {
    let c = mean.len();
    for (i, v) in motion.iter_mut().enumerate() {
        *v = (*v - mean[i % c]) / std[i % c];
    }
}

/// The `window` frames from frame `s` of `frames × c` motion, channel-major (`c × window`).
pub fn channel_major_window(motion: &[f32], c: usize, s: usize, window: usize) -> Vec<f32> {
    let mut w = vec![0.0f32; c * window];
    for t in 0..window {
        for ch in 0..c {
            w[ch * window + t] = motion[(s + t) * c + ch];
        }
    }
    w
}

/// Raises standard deviations below `floor`: `quaternion` for the rotation channels, `root` (cm)
/// for the last three (root position). A channel that varies by a few hundred-thousandths in the
/// training takes would otherwise scale any larger variation of new motion (another style, another
/// dataset) by tens of thousands and wreck the encoder's input.
pub fn floor_std(std: &mut [f32], quaternion: f64, root: f64) {
    let c = std.len();
    for (i, s) in std.iter_mut().enumerate() {
        let floor = if i + 3 >= c { root } else { quaternion };
        *s = s.max(floor as f32);
    }
}

/// Loads the windows of every skeleton from the takes of `split` (all takes when a skeleton has
/// none in that split), normalised with the corpus statistics after [`floor_std`] with `floors`
/// (quaternion, root).
pub fn load_windows(
    corpus: &Corpus,
    window: usize,
    stride: usize,
    split: Split,
    floors: (f64, f64),
) -> Result<Vec<SkeletonData>, RunError> {
    let mut out = Vec::new();
    for (entry, spec) in corpus.index.skeletons.iter().zip(corpus_specs(corpus)) {
        let mut stats = corpus.load_stats(entry).map_err(|e| RunError::Other(e.to_string()))?;
        floor_std(&mut stats.std, floors.0, floors.1);
        let mut takes: Vec<_> =
            corpus.index.takes.iter().filter(|t| t.skeleton == entry.name && t.split == split).collect();
        if takes.is_empty() {
            takes = corpus.index.takes.iter().filter(|t| t.skeleton == entry.name).collect();
        }
        let c = entry.channels;
        let mut windows = Vec::new();
        for take in takes {
            let mut data = corpus.load_take(take).map_err(|e| RunError::Other(e.to_string()))?;
            normalise(&mut data.motion, &stats.mean, &stats.std);
            let frames = data.motion.len() / c;
            let starts: Vec<usize> = if stride == ug_data::stats::STRIDE && window == ug_data::stats::WINDOW {
                window_starts(frames)
            } else {
                (0..).map(|i| i * stride).take_while(|s| s + window <= frames).collect()
            };
            windows.extend(starts.into_iter().map(|s| channel_major_window(&data.motion, c, s, window)));
        }
        if windows.is_empty() {
            return Err(RunError::Other(format!(
                "skeleton '{}' has no take of {window} frames or more to train on",
                entry.name
            )));
        }
        out.push(SkeletonData { spec, mean: stats.mean, std: stats.std, channels: c, windows });
    }
    if out.is_empty() {
        return Err(RunError::Other("the corpus has no skeletons".into()));
    }
    Ok(out)
}

impl SkeletonData {
    /// A batch of `size` windows drawn with `rng`, each reversed in time with probability
    /// `reverse` (the augmentation), as `(size, channels, window)`.
    pub fn batch(&self, size: usize, reverse: f64, rng: &mut ChaCha8Rng, device: &Device) -> Tensor<3> {
        let window = self.windows[0].len() / self.channels;
        let mut values = Vec::with_capacity(size * self.channels * window);
        for _ in 0..size {
            let w = &self.windows[rng.random_range(0..self.windows.len())];
            if rng.random_bool(reverse) {
                for ch in 0..self.channels {
                    values.extend(w[ch * window..(ch + 1) * window].iter().rev());
                }
            } else {
                values.extend_from_slice(w);
            }
        }
        Tensor::from_data(TensorData::new(values, [size, self.channels, window]), device)
    }
}
