//! Speech features of the diffusion stage: the built-in FBANK96 (computed per window from the
//! samples) or WavLM (computed once per file, cached on disk by content hash, then cut into
//! windows).
//!
//! WavLM features of a take or of the speech given to `generate` come from the whole file,
//! processed in chunks of 20 s with 4 s of context on each side ([`WavLm::features`]), so memory
//! stays bounded for any length. A window then takes the F feature frames its samples would give
//! on their own (F = 239 for 4.8 s: frames of 400 samples every 320, starting at the window's
//! first sample rounded to the 320-sample grid; frames before the start or after the end of the
//! file repeat the first or last frame) and brings them to the window's frames exactly as FBANK96
//! is (interpolation with aligned corners, or pooling). Running WavLM on each window's own
//! samples, as the reference does, would cost one model run per window (a dozen per second of
//! speech at the training stride) and give each frame less context.
//!
//! Cache files are `<key>.safetensors` holding one tensor `features` (frames × dims), where key =
//! SHA-256 of the checkpoint's fingerprint, the layer and the 16 kHz samples. A corpus keeps
//! its in `CORPUS/features/wavlm/`, described by `CORPUS/features/wavlm.json`.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use ug_audio::{interpolate_frames, pool_frames};
use ug_data::corpus::{tensors_from_bytes, tensors_to_bytes};
use ug_models::wavlm::WavLm;

/// Audio samples per latent frame (16000 / 7.5).
pub const SAMPLES_PER_FRAME: f64 = 16_000.0 / 7.5;

/// WavLM's hop and receptive field in samples (its front end is fixed: strides 5·2⁶, kernels
/// 10, 3, 3, 3, 3, 2, 2).
pub const WAVLM_HOP: usize = 320;
/// See [`WAVLM_HOP`].
pub const WAVLM_FIELD: usize = 400;

pub use ug_config::features::{FeatureSpec, ONSET_COLUMNS, conditioning_dims};

/// The files that make a checkpoint, for its fingerprint.
fn checkpoint_files(path: &Path) -> Vec<PathBuf> {
    if path.is_dir() {
        ["config.json", "model.safetensors", "pytorch_model.bin"]
            .iter()
            .map(|f| path.join(f))
            .filter(|p| p.is_file())
            .collect()
    } else {
        let mut files = vec![path.to_path_buf()];
        if let Some(c) = path.parent().map(|d| d.join("config.json")).filter(|p| p.is_file()) {
            files.push(c);
        }
        files
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// A WavLM checkpoint ready to featurise speech.
pub struct WavLmFeatures {
    model: WavLm,
    layer: Option<usize>,
    fingerprint: String,
    normalize: bool,
    /// Where the checkpoint was read from.
    pub path: PathBuf,
}

/// Whether a checkpoint asks for waveform normalisation: `normalize` in the `cfg` of Microsoft's
/// `.pt`, `do_normalize` in a hub folder's `preprocessor_config.json`; None when it does not say.
pub fn checkpoint_normalizes(path: &Path) -> Option<bool> {
    #[derive(Deserialize)]
    struct Cfg {
        normalize: Option<bool>,
    }
    #[derive(Deserialize)]
    struct Pre {
        do_normalize: Option<bool>,
    }
    let dir = if path.is_dir() { Some(path.to_path_buf()) } else { path.parent().map(Path::to_path_buf) };
    if let Some(pre) = dir.map(|d| d.join("preprocessor_config.json")).filter(|p| p.is_file()) {
        let text = std::fs::read_to_string(pre).ok()?;
        return serde_json::from_str::<Pre>(&text).ok()?.do_normalize;
    }
    if path.is_file() && path.extension().is_none_or(|e| e != "safetensors") {
        use ug_models::burn::store::pytorch_reader::PytorchReader;
        return PytorchReader::load_config::<Cfg, _>(path, Some("cfg")).ok()?.normalize;
    }
    None
}

/// Zero mean and unit variance (variance + 1e-7 under the root, as the Hugging Face feature
/// extractor does).
pub fn normalize_waveform(samples: &[f32]) -> Vec<f32> {
    let n = samples.len().max(1) as f64;
    let mean = samples.iter().map(|&x| f64::from(x)).sum::<f64>() / n;
    let var = samples.iter().map(|&x| (f64::from(x) - mean).powi(2)).sum::<f64>() / n;
    let scale = 1.0 / (var + 1e-7).sqrt();
    samples.iter().map(|&x| ((f64::from(x) - mean) * scale) as f32).collect()
}

/// Why speech features could not be made or read.
#[derive(Debug, thiserror::Error)]
pub enum FeatureError {
    /// A file could not be read or written.
    #[error("{path}: {source}", path = path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A file's content is wrong.
    #[error("{path}: {message}", path = path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The WavLM checkpoint could not be loaded.
    #[error("{}", named(path, source))]
    Checkpoint {
        /// The checkpoint.
        path: PathBuf,
        /// The cause.
        source: ug_models::wavlm::WavLmError,
    },
    /// The hidden state asked for is not one of the model's.
    #[error("layer {layer}: the model has hidden states 0 to {layers}")]
    Layer {
        /// The layer asked for.
        layer: usize,
        /// The model's last hidden state.
        layers: usize,
    },
    /// The corpus could not be read.
    #[error(transparent)]
    Corpus(#[from] ug_data::corpus::CorpusError),
    /// Features a run needs are not there (not cached in a corpus).
    #[error("{what} has no {features} features")]
    Missing {
        /// What lacks them (a corpus, a take).
        what: String,
        /// Which features.
        features: String,
    },
    /// One take failed.
    #[error("take {take}: {source}")]
    Take {
        /// The take.
        take: String,
        /// The cause.
        source: Box<FeatureError>,
    },
}

/// `error` prefixed with `path` unless it names it already.
fn named(path: &Path, error: &impl std::fmt::Display) -> String {
    let (p, e) = (path.display().to_string(), error.to_string());
    if e.starts_with(&p) { e } else { format!("{p}: {e}") }
}

fn io_error(path: &Path) -> impl Fn(std::io::Error) -> FeatureError + '_ {
    move |source| FeatureError::Io { path: path.to_path_buf(), source }
}

impl WavLmFeatures {
    /// Loads a checkpoint (see [`WavLm::open`]); `layer` picks a hidden state (default: the last);
    /// `normalize` overrides whether waveforms are normalised (default: what the checkpoint's
    /// configuration says, else yes, as WavLM Large expects).
    pub fn open(path: &Path, layer: Option<usize>, normalize: Option<bool>) -> Result<WavLmFeatures, FeatureError> {
        let model = WavLm::open(path, &ug_models::default_device())
            .map_err(|source| FeatureError::Checkpoint { path: path.to_path_buf(), source })?;
        if let Some(l) = layer
            && l > model.config().layers
        {
            return Err(FeatureError::Layer { layer: l, layers: model.config().layers });
        }
        let mut h = Sha256::new();
        for f in checkpoint_files(path) {
            let bytes = std::fs::read(&f).map_err(io_error(&f))?;
            h.update((bytes.len() as u64).to_le_bytes());
            h.update(&bytes);
        }
        let fingerprint = hex(&h.finalize()[..16]);
        let normalize = normalize.or_else(|| checkpoint_normalizes(path)).unwrap_or(true);
        Ok(WavLmFeatures { model, layer, fingerprint, normalize, path: path.to_path_buf() })
    }

    /// The spec a run trained on these features records.
    pub fn spec(&self) -> FeatureSpec {
        FeatureSpec::Wavlm {
            dims: self.model.config().hidden,
            layer: self.layer,
            fingerprint: self.fingerprint.clone(),
            normalize: self.normalize,
        }
    }

    /// Features of 16 kHz `samples`, `frames × dims`, read from `cache` when computed before.
    /// Returns whether they came from the cache.
    pub fn features(&self, samples: &[f32], cache: &Path) -> Result<(Vec<f32>, bool), FeatureError> {
        let spec = self.spec();
        let key = cache_key(&spec, samples);
        let frames = self.model.config().frames(samples.len());
        if let Some(f) = read_cached(cache, &key, spec.dims()).filter(|f| f.len() == frames * spec.dims()) {
            return Ok((f, true));
        }
        let f = if self.normalize {
            self.model.features(&normalize_waveform(samples), self.layer)
        } else {
            self.model.features(samples, self.layer)
        };
        std::fs::create_dir_all(cache).map_err(io_error(cache))?;
        let path = cache.join(format!("{key}.safetensors"));
        let bytes = tensors_to_bytes(&[("features", vec![frames, spec.dims()], &f)], "{}")
            .map_err(|message| FeatureError::Format { path: path.clone(), message })?;
        ug_motion::fsutil::write_atomic(&path, |w| w.write_all(&bytes)).map_err(io_error(&path))?;
        Ok((f, false))
    }
}

impl WavLmFeatures {
    /// The features of one window of `frames` latent frames from `start_sample` (zero outside the
    /// file), computed from the window's own samples and interpolated to its frames with aligned
    /// corners: what the reference's sampler feeds its denoiser (`frames × dims`).
    pub fn window_features(&self, audio: &[f32], start_sample: i64, frames: usize) -> Vec<f32> {
        let samples = window_samples(audio, start_sample, frames);
        let f = if self.normalize {
            self.model.features(&normalize_waveform(&samples), self.layer)
        } else {
            self.model.features(&samples, self.layer)
        };
        let dims = self.model.config().hidden;
        interpolate_frames(&f, f.len() / dims.max(1), dims, frames)
    }
}

/// The cache key of features of `samples` under `spec`.
pub fn cache_key(spec: &FeatureSpec, samples: &[f32]) -> String {
    let mut h = Sha256::new();
    h.update(b"unigesture-features-1");
    h.update(serde_json::to_string(spec).unwrap_or_default().as_bytes());
    for s in samples {
        h.update(s.to_le_bytes());
    }
    hex(&h.finalize()[..16])
}

/// Cached features of `key`, if present and `dims` wide.
pub fn read_cached(cache: &Path, key: &str, dims: usize) -> Option<Vec<f32>> {
    let bytes = std::fs::read(cache.join(format!("{key}.safetensors"))).ok()?;
    let (shape, values) = tensors_from_bytes(&bytes).ok()?.remove("features")?;
    (shape.len() == 2 && shape[1] == dims).then_some(values)
}

/// The cached features of one take of a corpus (its 16 kHz `audio`), as `prepare --features`
/// wrote them; a missing entry is [`FeatureError::Missing`].
pub fn corpus_take_features(
    corpus: &Path,
    spec: &FeatureSpec,
    take: &str,
    audio: &[f32],
) -> Result<Vec<f32>, FeatureError> {
    let (_, cache) = corpus_paths(corpus);
    read_cached(&cache, &cache_key(spec, audio), spec.dims()).ok_or_else(|| FeatureError::Missing {
        what: format!("take {take} of the corpus {}", corpus.display()),
        features: format!("cached {}", spec.describe()),
    })
}

/// The `frames` latent frames' worth of samples of `audio` from `start_sample`, zero outside the
/// file.
fn window_samples(audio: &[f32], start_sample: i64, frames: usize) -> Vec<f32> {
    let length = (frames as f64 * SAMPLES_PER_FRAME).round() as usize;
    (0..length as i64)
        .map(|n| usize::try_from(start_sample + n).ok().and_then(|i| audio.get(i)).copied().unwrap_or(0.0))
        .collect()
}

/// A window's speech features: cut from a file's precomputed 50 Hz `features` (`dims` wide)
/// when given, else FBANK96 of the window's own samples; with `onset`, each latent frame's row
/// ends with the [`ONSET_COLUMNS`] values of [`onset_columns`].
pub fn window_speech(
    fb: &ug_audio::Fbank96,
    audio: &[f32],
    features: Option<(&[f32], usize)>,
    start_sample: i64,
    frames: usize,
    pool: bool,
    onset: bool,
) -> Vec<f32> {
    let (speech, dims) = match features {
        Some((f, dims)) => (window_from_frames(f, dims, start_sample, frames, pool), dims),
        None => (window_features(fb, audio, start_sample, frames, pool), ug_audio::fbank::DIMS),
    };
    if !onset {
        return speech;
    }
    let strength = onset_columns(audio, start_sample, frames);
    speech
        .chunks_exact(dims)
        .zip(strength.chunks_exact(ONSET_COLUMNS))
        .flat_map(|(row, extra)| row.iter().chain(extra).copied())
        .collect()
}

/// The onset strength (`ug_audio::onset::onset_envelope`, the detector behind the beat metrics)
/// of the window of `frames` latent frames starting at `start_sample`, computed from the
/// window's own samples (zero outside the file) and read at each of its 30 fps motion frames by
/// linear interpolation: `frames × ONSET_COLUMNS`. Pooled or interpolated speech features give
/// a latent frame the average of its 133 ms; these columns say where in it the syllables start,
/// which is where the gestures' strokes start.
pub fn onset_columns(audio: &[f32], start_sample: i64, frames: usize) -> Vec<f32> {
    use ug_audio::onset::{HOP, onset_envelope};
    let envelope = onset_envelope(&window_samples(audio, start_sample, frames), 16_000.0);
    if envelope.is_empty() {
        return vec![0.0; frames * ONSET_COLUMNS];
    }
    let last = envelope.len() - 1;
    (0..frames * ONSET_COLUMNS)
        .map(|m| {
            let position = (m as f64 / 30.0 * 16_000.0 / HOP as f64).min(last as f64);
            let i = position.floor() as usize;
            let f = position - i as f64;
            let next = envelope[(i + 1).min(last)];
            (envelope[i] * (1.0 - f) + next * f) as f32
        })
        .collect()
}

/// FBANK96 of the 4.8 s of audio starting at latent frame `start` (zero-padded), interpolated to
/// `frames` frames: `frames × 96`. Window i of generation uses the same function.
/// With `pool`, frames are averaged over their spans ([`pool_frames`]) instead of interpolated.
pub fn window_features(
    fb: &ug_audio::Fbank96,
    audio: &[f32],
    start_sample: i64,
    frames: usize,
    pool: bool,
) -> Vec<f32> {
    let f = fb.compute(&window_samples(audio, start_sample, frames));
    if pool {
        pool_frames(&f.data, f.frames, ug_audio::fbank::DIMS, frames)
    } else {
        interpolate_frames(&f.data, f.frames, ug_audio::fbank::DIMS, frames)
    }
}

/// A window's features from a file's 50 Hz features (see the module documentation):
/// `frames × dims` for the window of `frames` latent frames starting at `start_sample`.
pub fn window_from_frames(features: &[f32], dims: usize, start_sample: i64, frames: usize, pool: bool) -> Vec<f32> {
    let total = features.len() / dims.max(1);
    let length = (frames as f64 * SAMPLES_PER_FRAME).round() as usize;
    let f = if length < WAVLM_FIELD { 1 } else { (length - WAVLM_FIELD) / WAVLM_HOP + 1 };
    if total == 0 {
        return vec![0.0; frames * dims];
    }
    let offset = (start_sample as f64 / WAVLM_HOP as f64).round() as i64;
    let mut slice = Vec::with_capacity(f * dims);
    for j in 0..f as i64 {
        let g = (offset + j).clamp(0, total as i64 - 1) as usize;
        slice.extend_from_slice(&features[g * dims..(g + 1) * dims]);
    }
    if pool { pool_frames(&slice, f, dims, frames) } else { interpolate_frames(&slice, f, dims, frames) }
}

/// `CORPUS/features/wavlm.json`: which checkpoint a corpus's WavLM features come from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CorpusFeatures {
    /// The features' spec.
    pub spec: FeatureSpec,
    /// The checkpoint they were computed with.
    pub checkpoint: String,
    /// Takes featurised.
    pub takes: usize,
}

/// The manifest's path and the cache folder of a corpus.
pub fn corpus_paths(corpus: &Path) -> (PathBuf, PathBuf) {
    (corpus.join("features/wavlm.json"), corpus.join("features/wavlm"))
}

/// The corpus's WavLM manifest, if it has one.
pub fn corpus_features(corpus: &Path) -> Result<Option<CorpusFeatures>, FeatureError> {
    let (manifest, _) = corpus_paths(corpus);
    if !manifest.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&manifest).map_err(io_error(&manifest))?;
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| FeatureError::Format { path: manifest.clone(), message: e.to_string() })
}

/// What [`featurise_corpus`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct FeaturiseReport {
    /// Takes computed now.
    pub computed: usize,
    /// Takes found in the cache.
    pub cached: usize,
    /// Seconds of audio computed now.
    pub seconds: f64,
}

/// Computes (or finds cached) WavLM features of every take of a corpus and writes its manifest.
/// `progress(done, of)` is called after each take.
pub fn featurise_corpus(
    corpus_dir: &Path,
    wavlm: &WavLmFeatures,
    progress: &dyn Fn(usize, usize),
) -> Result<FeaturiseReport, FeatureError> {
    let corpus = ug_data::Corpus::open(corpus_dir)?;
    let (manifest, cache) = corpus_paths(corpus_dir);
    let takes = &corpus.index.takes;
    let mut report = FeaturiseReport { computed: 0, cached: 0, seconds: 0.0 };
    for (i, take) in takes.iter().enumerate() {
        let audio = corpus.load_take(take)?.audio;
        let (_, cached) = wavlm
            .features(&audio, &cache)
            .map_err(|e| FeatureError::Take { take: take.name.clone(), source: Box::new(e) })?;
        if cached {
            report.cached += 1;
        } else {
            report.computed += 1;
            report.seconds += audio.len() as f64 / 16_000.0;
        }
        progress(i + 1, takes.len());
    }
    let info = CorpusFeatures { spec: wavlm.spec(), checkpoint: wavlm.path.display().to_string(), takes: takes.len() };
    let text = serde_json::to_string_pretty(&info)
        .map_err(|e| FeatureError::Format { path: manifest.clone(), message: e.to_string() })?;
    ug_motion::fsutil::write_atomic(&manifest, |w| w.write_all(text.as_bytes())).map_err(io_error(&manifest))?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_window_takes_the_frames_its_samples_would_give() {
        // Feature frame g holds the value g in each of 2 dims.
        let dims = 2;
        let feats: Vec<f32> = (0..400).flat_map(|g| [g as f32, -(g as f32)]).collect();
        // 36 latent frames = 76,800 samples = 239 WavLM frames; start at sample 3200 = frame 10.
        let w = window_from_frames(&feats, dims, 3200, 36, false);
        assert_eq!(w.len(), 36 * dims);
        // Aligned corners: frame j reads position 10 + j·238/35.
        for j in [0, 1, 17, 35] {
            let want = 10.0 + j as f32 * 238.0 / 35.0;
            assert!((w[j * 2] - want).abs() < 1e-3, "{j}: {}", w[j * 2]);
            assert!((w[j * 2 + 1] + want).abs() < 1e-3);
        }
        // Before the start of the file the first frame repeats.
        let w = window_from_frames(&feats, dims, -12_800, 36, false);
        assert_eq!(w[0], 0.0);
    }

    /// 16 kHz silence with 0.1 s bursts of a 440 Hz tone starting at `onsets` (seconds).
    fn bursts(seconds: f64, onsets: &[f64]) -> Vec<f32> {
        (0..(seconds * 16_000.0) as usize)
            .map(|n| {
                let t = n as f64 / 16_000.0;
                let on = onsets.iter().any(|&o| t >= o && t < o + 0.1);
                if on { (0.5 * (std::f64::consts::TAU * 440.0 * t).sin()) as f32 } else { 0.0 }
            })
            .collect()
    }

    #[test]
    fn onset_columns_peak_at_the_motion_frames_where_sounds_start() {
        // 36 latent frames (4.8 s, 144 motion frames) from sample 16,000 (1 s) of a file whose
        // bursts start at 1.5, 2.7 and 4.1 s: window times 0.5, 1.7, 3.1 s = motion frames 15, 51, 93.
        let audio = bursts(6.0, &[1.5, 2.7, 4.1]);
        let c = onset_columns(&audio, 16_000, 36);
        assert_eq!(c.len(), 36 * ONSET_COLUMNS);
        let top = c.iter().copied().fold(0.0f32, f32::max);
        assert!(top > 0.0);
        let mut peaks: Vec<usize> =
            (1..c.len() - 1).filter(|&m| c[m] >= c[m - 1] && c[m] > c[m + 1] && c[m] > 0.5 * top).collect();
        peaks.dedup_by(|a, b| a.abs_diff(*b) <= 2);
        assert_eq!(peaks.len(), 3, "{peaks:?}");
        for (p, want) in peaks.iter().zip([15, 51, 93]) {
            assert!(p.abs_diff(want) <= 2, "onset peak at motion frame {p}, sound starts at {want}");
        }
        // Outside the file the window reads silence.
        assert!(onset_columns(&audio, 200_000, 36).iter().all(|&v| v == 0.0));
    }

    #[test]
    fn onset_audio_appends_the_columns_to_each_frame() {
        let audio = bursts(6.0, &[1.5, 2.7]);
        let fb = ug_audio::Fbank96::new();
        let plain = window_speech(&fb, &audio, None, 8_000, 36, true, false);
        let with = window_speech(&fb, &audio, None, 8_000, 36, true, true);
        let onset = onset_columns(&audio, 8_000, 36);
        let d = ug_audio::fbank::DIMS;
        assert_eq!(with.len(), 36 * (d + ONSET_COLUMNS));
        for j in 0..36 {
            let row = &with[j * (d + ONSET_COLUMNS)..(j + 1) * (d + ONSET_COLUMNS)];
            assert_eq!(&row[..d], &plain[j * d..(j + 1) * d]);
            assert_eq!(&row[d..], &onset[j * ONSET_COLUMNS..(j + 1) * ONSET_COLUMNS]);
        }
    }

    #[test]
    fn normalised_waveforms_have_zero_mean_and_unit_variance() {
        let x: Vec<f32> = (0..1000).map(|i| 0.3 + 0.05 * (i as f32 * 0.1).sin()).collect();
        let y = normalize_waveform(&x);
        let mean = y.iter().map(|&v| f64::from(v)).sum::<f64>() / 1000.0;
        let var = y.iter().map(|&v| (f64::from(v) - mean).powi(2)).sum::<f64>() / 1000.0;
        assert!(mean.abs() < 1e-6 && (var - 1.0).abs() < 1e-4, "{mean} {var}");
        assert!(normalize_waveform(&[0.0; 4]).iter().all(|v| *v == 0.0));
    }

    #[test]
    fn specs_round_trip_and_key_on_everything() {
        let spec = FeatureSpec::Wavlm { dims: 1024, layer: None, fingerprint: "ab".into(), normalize: true };
        let text = serde_json::to_string(&spec).unwrap();
        assert_eq!(serde_json::from_str::<FeatureSpec>(&text).unwrap(), spec);
        assert_eq!(serde_json::from_str::<FeatureSpec>(r#"{"kind":"fbank96"}"#).unwrap(), FeatureSpec::Fbank96);
        let other = FeatureSpec::Wavlm { dims: 1024, layer: Some(3), fingerprint: "ab".into(), normalize: true };
        let raw = FeatureSpec::Wavlm { dims: 1024, layer: None, fingerprint: "ab".into(), normalize: false };
        assert_ne!(cache_key(&spec, &[0.1, 0.2]), cache_key(&raw, &[0.1, 0.2]));
        let s = [0.1f32, 0.2];
        assert_ne!(cache_key(&spec, &s), cache_key(&other, &s));
        assert_ne!(cache_key(&spec, &s), cache_key(&spec, &[0.1, 0.3]));
    }
}
