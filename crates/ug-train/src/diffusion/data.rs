//! Training windows of the diffusion stage (SPEC §5.2): 36 latent frames (6 seed + 30) at
//! stride 3, their 363-d targets, the FBANK96 features of the same 4.8 s of audio (computed on
//! the window's own samples, as at inference, interpolated (or pooled) to 36 frames and standardised), and
//! the take's style.

use std::path::Path;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use ug_audio::fbank::{self, Fbank96};
use ug_data::corpus::tensors_from_bytes;
use ug_data::{Corpus, Split};
use ug_models::diffusion::x0_target;

use ug_generate::features::{FeatureSpec, SAMPLES_PER_FRAME};
use ug_generate::latents::LatentIndex;
use ug_generate::run::RunError;

/// A set of windows.
#[derive(Clone, Debug, Default)]
pub struct Windows {
    /// Targets, each `x_dim × window` channel-major.
    pub x0: Vec<Vec<f32>>,
    /// Audio features, each `window × audio_dim`, standardised with the training statistics.
    pub audio: Vec<Vec<f32>>,
    /// One-hot style index.
    pub style: Vec<usize>,
}

impl Windows {
    /// Number of windows.
    pub fn len(&self) -> usize {
        self.x0.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.x0.is_empty()
    }

    fn extend(&mut self, other: Windows) {
        self.x0.extend(other.x0);
        self.audio.extend(other.audio);
        self.style.extend(other.style);
    }

    fn push(&mut self, x0: Vec<f32>, audio: Vec<f32>, style: usize) {
        self.x0.push(x0);
        self.audio.push(audio);
        self.style.push(style);
    }
}

/// The training and validation windows and their statistics.
#[derive(Clone, Debug)]
pub struct DiffusionData {
    /// Target width.
    pub x_dim: usize,
    /// Latent channels.
    pub latent_channels: usize,
    /// Training windows.
    pub train: Windows,
    /// Validation windows.
    pub val: Windows,
    /// Per-dimension audio feature mean over the training windows.
    pub audio_mean: Vec<f32>,
    /// Per-dimension audio feature standard deviation (≥ 1e-5, else 1).
    pub audio_std: Vec<f32>,
    /// The average gesture: mean x0 over training frames (the first window's seed).
    pub x0_mean: Vec<f32>,
    /// Per-dimension scale of the standardised target (its block's RMS standard deviation), or
    /// ones when the target is not standardised.
    pub x0_scale: Vec<f32>,
}

/// Per-dimension scale of per-block standardisation for latent width `l` (blocks: latent,
/// velocity, acceleration, the 27 foot features): the RMS of the block's standard deviations,
/// 1 for a block that does not vary.
pub fn block_scale(std: &[f32], l: usize) -> Vec<f32> {
    let blocks = [0..l, l..2 * l, 2 * l..3 * l, 3 * l..std.len()];
    let mut scale = vec![1.0f32; std.len()];
    for b in blocks {
        let n = b.len().max(1) as f64;
        let rms = (std[b.clone()].iter().map(|s| f64::from(*s).powi(2)).sum::<f64>() / n).sqrt();
        let rms = if rms < 1e-6 { 1.0 } else { rms as f32 };
        scale[b].iter_mut().for_each(|v| *v = rms);
    }
    scale
}

/// Standardises a channel-major `x_dim × frames` target window in place: (x − mean) / scale.
pub fn standardise_window(w: &mut [f32], mean: &[f32], scale: &[f32]) {
    let frames = w.len() / mean.len();
    for (c, row) in w.chunks_exact_mut(frames).enumerate() {
        row.iter_mut().for_each(|v| *v = (*v - mean[c]) / scale[c]);
    }
}

/// Loads the windows of every take in a latents folder as `config` reads them (its window,
/// stride and features), standardised with `given` statistics or, without them, with the
/// training windows' own.
/// With `standardise_target`, the targets are standardised per block (see
/// [`super::DiffusionTrainConfig::standardise_target`]).
/// With `pool_audio`, features are pooled rather than interpolated
/// ([`crate::features::window_features`]); with
/// `onset_audio`, each frame's features end with its onset columns
/// ([`crate::features::onset_columns`]).
pub fn load(
    latents_dir: &Path,
    config: &super::DiffusionTrainConfig,
    given: Option<&ug_generate::diffusion::Standardisation>,
) -> Result<DiffusionData, RunError> {
    let (window, stride, features) = (config.model.window, config.stride, &config.features);
    let (standardise_target, pool_audio, onset_audio) =
        (config.standardise_target, config.pool_audio, config.onset_audio);
    let index = LatentIndex::read(latents_dir)?;
    let corpus = Corpus::open(&index.corpus).map_err(|e| RunError::Other(e.to_string()))?;
    // Generation computes the features from speech, so training uses the same built-in
    // featuriser on each window's own samples; a corpus must name it.
    let info = &corpus.index.audio_features;
    if info.name != "fbank96" || info.dims != fbank::DIMS {
        return Err(RunError::Other(format!(
            "the corpus's audio features are '{}' ({} dims); the diffusion stage computes fbank96 (96 dims) and cannot use them",
            info.name, info.dims
        )));
    }
    // WavLM features come from the corpus's cache, made by `unigesture prepare --features`.
    let wavlm = match features {
        FeatureSpec::Fbank96 => false,
        FeatureSpec::Wavlm { .. } => {
            let have = crate::features::corpus_features(Path::new(&index.corpus))?;
            match have {
                Some(h) if &h.spec == features => true,
                Some(h) => {
                    return Err(RunError::Other(format!(
                        "the corpus has {} features, not the {} this run needs",
                        h.spec.describe(),
                        features.describe()
                    )));
                }
                None => {
                    return Err(RunError::Features(ug_generate::features::FeatureError::Missing {
                        what: format!("the corpus {}", index.corpus),
                        features: "WavLM".into(),
                    }));
                }
            }
        }
    };
    let dims = features.dims();
    let l = index.channels;
    let x_dim = 3 * l + 27;
    let fb = Fbank96::new();
    let per_take: Vec<Result<(Split, Windows), RunError>> = index
        .takes
        .par_iter()
        .map(|t| {
            let path = latents_dir.join(&t.file);
            let bytes = std::fs::read(&path).map_err(|source| RunError::Io { path: path.clone(), source })?;
            let format = |message: String| RunError::Format { path: path.clone(), message };
            let mut tensors = tensors_from_bytes(&bytes).map_err(format)?;
            let latent = tensors.remove("latent").ok_or_else(|| format("no latent".into()))?.1;
            let aux = tensors.remove("aux").ok_or_else(|| format("no aux".into()))?.1;
            let x0 = x0_target(&latent, l, &aux);
            let entry = corpus
                .index
                .takes
                .iter()
                .find(|c| c.name == t.name && c.skeleton == t.skeleton)
                .ok_or_else(|| RunError::Other(format!("take {} is not in the corpus", t.name)))?;
            let audio = corpus.load_take(entry).map_err(|e| RunError::Other(e.to_string()))?.audio;
            let take_features = match wavlm {
                false => None,
                true => {
                    Some(crate::features::corpus_take_features(Path::new(&index.corpus), features, &t.name, &audio)?)
                }
            };
            let frames = t.frames;
            let mut out = Windows::default();
            let mut s = 0;
            while s + window <= frames {
                let mut w = vec![0.0f32; x_dim * window];
                for k in 0..window {
                    for c in 0..x_dim {
                        w[c * window + k] = x0[(s + k) * x_dim + c];
                    }
                }
                let start = (s as f64 * SAMPLES_PER_FRAME).floor() as i64;
                let precomputed = take_features.as_deref().map(|f| (f, dims));
                let a =
                    crate::features::window_speech(&fb, &audio, precomputed, start, window, pool_audio, onset_audio);
                out.push(w, a, t.style);
                s += stride;
            }
            Ok((t.split, out))
        })
        .collect();
    let (mut train, mut val) = (Windows::default(), Windows::default());
    for r in per_take {
        // Test takes stay unseen: they are for evaluation, not for choosing checkpoints.
        match r? {
            (Split::Train, w) => train.extend(w),
            (Split::Val, w) => val.extend(w),
            (Split::Test, _) => {}
        }
    }
    if val.is_empty() && train.len() >= 10 {
        // No held-out take: hold out every tenth window.
        let all = std::mem::take(&mut train);
        for (i, ((x0, audio), style)) in all.x0.into_iter().zip(all.audio).zip(all.style).enumerate() {
            if i % 10 == 9 { val.push(x0, audio, style) } else { train.push(x0, audio, style) }
        }
    }
    if train.is_empty() {
        return Err(RunError::Other(format!(
            "no take has {window} latent frames ({:.1} s) or more to train on",
            window as f64 / 7.5
        )));
    }
    let audio_dims = crate::features::conditioning_dims(dims, onset_audio);
    if let Some(g) = given
        && (g.audio_mean.len() != audio_dims
            || g.x0_mean.len() != x_dim
            || (standardise_target && g.x0_scale.as_ref().is_none_or(|s| s.len() != x_dim)))
    {
        return Err(RunError::Other(format!(
            "the latents give x0 width {x_dim} and audio width {audio_dims}, the run's statistics {} and {}{}",
            g.x0_mean.len(),
            g.audio_mean.len(),
            if standardise_target && g.x0_scale.is_none() { " without a target scale" } else { "" }
        )));
    }
    let (audio_mean, audio_std) = match given {
        Some(g) => (g.audio_mean.clone(), g.audio_std.clone()),
        None => column_stats(&train.audio, audio_dims),
    };
    for features in train.audio.iter_mut().chain(val.audio.iter_mut()) {
        standardise(features, &audio_mean, &audio_std);
    }
    if config.stream_cut > 0.0 {
        // Silence where a stream's speech has not arrived yet, as the network sees it there.
        let mut silence =
            crate::features::window_speech(&Fbank96::new(), &[], None, 0, window, pool_audio, onset_audio);
        standardise(&mut silence, &audio_mean, &audio_std);
        cut_speech(&mut train, &silence, config);
        cut_speech(&mut val, &silence, config);
    }
    let (x0_mean, x0_scale) = match given {
        Some(g) => (g.x0_mean.clone(), g.x0_scale.clone().filter(|_| standardise_target)),
        None => {
            let (mean, std) =
                column_stats_raw(&train.x0.iter().map(|w| transpose(w, x_dim, window)).collect::<Vec<_>>(), x_dim);
            (mean, standardise_target.then(|| block_scale(&std, l)))
        }
    };
    let x0_scale = match x0_scale {
        Some(scale) => {
            for w in train.x0.iter_mut().chain(val.x0.iter_mut()) {
                standardise_window(w, &x0_mean, &scale);
            }
            scale
        }
        None => vec![1.0; x_dim],
    };
    Ok(DiffusionData { x_dim, latent_channels: l, train, val, audio_mean, audio_std, x0_mean, x0_scale })
}

/// Cuts the speech of a `config.stream_cut` share of `windows` at a latent frame after the
/// seed (drawn uniformly), the frames from it on replaced by `silence`'s. The draws depend on
/// the run's seed and the window's place only, so a resumed run cuts the same windows.
fn cut_speech(windows: &mut Windows, silence: &[f32], config: &super::DiffusionTrainConfig) {
    let (window, seed_frames) = (config.model.window, config.model.seed_frames);
    let dims = silence.len() / window;
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x05C0_7CA7);
    for features in &mut windows.audio {
        if rng.random_bool(config.stream_cut) {
            let cut = rng.random_range(seed_frames..window);
            features[cut * dims..].copy_from_slice(&silence[cut * dims..]);
        }
    }
}

/// `channels × frames` → `frames × channels`.
fn transpose(w: &[f32], channels: usize, frames: usize) -> Vec<f32> {
    (0..frames).flat_map(|k| (0..channels).map(move |c| w[c * frames + k])).collect()
}

/// Mean and standard deviation (a standard deviation below 1e-5 replaced by 1) of each column
/// of row-major blocks.
fn column_stats(blocks: &[Vec<f32>], dims: usize) -> (Vec<f32>, Vec<f32>) {
    let (mean, std) = column_stats_raw(blocks, dims);
    (mean, std.into_iter().map(|s| if s < 1e-5 { 1.0 } else { s }).collect())
}

/// Mean and population standard deviation of each column of row-major blocks.
pub(crate) fn column_stats_raw<B: AsRef<[f32]>>(blocks: &[B], dims: usize) -> (Vec<f32>, Vec<f32>) {
    let mut sum = vec![0.0f64; dims];
    let mut sq = vec![0.0f64; dims];
    let mut n = 0usize;
    for b in blocks {
        for row in b.as_ref().chunks_exact(dims) {
            for (d, v) in row.iter().enumerate() {
                sum[d] += f64::from(*v);
                sq[d] += f64::from(*v) * f64::from(*v);
            }
            n += 1;
        }
    }
    let n = n.max(1) as f64;
    let mean: Vec<f64> = sum.iter().map(|s| s / n).collect();
    let std = sq.iter().zip(&mean).map(|(q, m)| (q / n - m * m).max(0.0).sqrt() as f32).collect();
    (mean.iter().map(|m| *m as f32).collect(), std)
}

pub use ug_generate::diffusion::standardise;

#[cfg(test)]
mod tests {
    use super::*;

    /// Each block of the standardised target has zero mean and unit RMS standard deviation.
    #[test]
    fn block_standardisation() {
        let (l, frames) = (3, 50);
        let x_dim = 3 * l + 27;
        // Channel c: mean c, standard deviation (c % 5 + 1) / 100; foot features constant.
        let w: Vec<f32> = (0..x_dim)
            .flat_map(|c| {
                (0..frames).map(move |k| {
                    if c >= 3 * l {
                        0.5
                    } else {
                        c as f32 + (c % 5 + 1) as f32 / 100.0 * if k % 2 == 0 { 1.0 } else { -1.0 }
                    }
                })
            })
            .collect();
        let (mean, std) = column_stats_raw(&[transpose(&w, x_dim, frames)], x_dim);
        let scale = block_scale(&std, l);
        assert_eq!(&scale[3 * l..], &[1.0; 27], "a constant block keeps scale 1");
        let mut z = w.clone();
        standardise_window(&mut z, &mean, &scale);
        for block in [0..l, l..2 * l, 2 * l..3 * l] {
            let rows: Vec<&[f32]> = block.clone().map(|c| &z[c * frames..(c + 1) * frames]).collect();
            let n = (rows.len() * frames) as f64;
            let mean_all: f64 = rows.iter().flat_map(|r| r.iter()).map(|v| f64::from(*v)).sum::<f64>() / n;
            let ms: f64 = rows.iter().flat_map(|r| r.iter()).map(|v| f64::from(*v).powi(2)).sum::<f64>() / n;
            assert!(mean_all.abs() < 1e-4 && (ms - 1.0).abs() < 1e-3, "{block:?}: mean {mean_all}, mean square {ms}");
            // Relative scales inside a block are kept.
            let sd = |r: &[f32]| (r.iter().map(|v| f64::from(*v).powi(2)).sum::<f64>() / frames as f64).sqrt();
            let c0 = block.start;
            let ratio = sd(rows[1]) / sd(rows[0]);
            let expected = ((c0 + 1) % 5 + 1) as f64 / ((c0 % 5) + 1) as f64;
            assert!((ratio - expected).abs() < 1e-3, "{block:?}: ratio {ratio} vs {expected}");
        }
        assert!(z[3 * l * frames..].iter().all(|v| *v == 0.0));
    }
}
