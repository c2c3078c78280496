//! Sample-rate conversion with rubato's FFT resampler (band-limited, Blackman–Harris windowed
//! anti-aliasing filter), the recommended choice for fixed ratios such as 48 kHz → 16 kHz.

use rubato::audioadapter_buffers::direct::InterleavedSlice;
use rubato::{Fft, FixedSync, Resampler};

use crate::wav::Audio;

/// The rate every stage works at.
pub const SAMPLE_RATE: u32 = 16_000;

/// Why resampling failed (only for degenerate rates).
#[derive(Debug, thiserror::Error)]
#[error("cannot resample from {from} Hz to {to} Hz: {message}")]
pub struct ResampleError {
    from: u32,
    to: u32,
    message: String,
}

/// Resamples mono samples from `from` Hz to `to` Hz. The output has ⌈N·to/from⌉ samples and
/// starts at the same instant as the input to within half an input sample (the filter delay is
/// removed; for ratios such as 44.1 kHz → 16 kHz the remaining offset is 0.5 input samples,
/// 11 µs, measured in the tests).
pub fn resample(samples: &[f32], from: u32, to: u32) -> Result<Vec<f32>, ResampleError> {
    let err = |message: String| ResampleError { from, to, message };
    if from == 0 || to == 0 {
        return Err(err("rates must be positive".into()));
    }
    if from == to || samples.is_empty() {
        return Ok(samples.to_vec());
    }
    let input: Vec<f64> = samples.iter().map(|&s| f64::from(s)).collect();
    let adapter = InterleavedSlice::new(&input, 1, input.len()).map_err(|e| err(e.to_string()))?;
    let mut resampler =
        Fft::<f64>::new(from as usize, to as usize, 1024, 1, FixedSync::Input).map_err(|e| err(e.to_string()))?;
    let out = resampler.process_all(&adapter, input.len(), None).map_err(|e| err(e.to_string()))?;
    Ok(out.take_data().into_iter().map(|s| s as f32).collect())
}

/// The audio at 16 kHz (unchanged if it already is).
pub fn to_16k(audio: &Audio) -> Result<Vec<f32>, ResampleError> {
    resample(&audio.samples, audio.sample_rate, SAMPLE_RATE)
}
