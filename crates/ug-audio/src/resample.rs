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

/// Input samples per resampling block of [`StreamResampler`].
const STREAM_CHUNK: usize = 256;

/// [`resample`] for audio that arrives in pieces: the same filter, run block by block, with the
/// filter delay removed from the start of the output, so that the concatenated output of
/// [`StreamResampler::push`] and [`StreamResampler::finish`] has ⌈N·to/from⌉ samples and
/// starts at the input's first instant. Memory stays constant however long the input.
pub struct StreamResampler {
    inner: Option<Fft<f64>>,
    from: u32,
    to: u32,
    pending: Vec<f64>,
    /// Output samples still to drop (the filter delay).
    skip: usize,
    input: u64,
    output: u64,
}

impl std::fmt::Debug for StreamResampler {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "StreamResampler({} Hz → {} Hz)", self.from, self.to)
    }
}

impl StreamResampler {
    /// A resampler from `from` Hz to `to` Hz (a pass-through when they are equal).
    pub fn new(from: u32, to: u32) -> Result<StreamResampler, ResampleError> {
        let err = |message: String| ResampleError { from, to, message };
        if from == 0 || to == 0 {
            return Err(err("rates must be positive".into()));
        }
        let inner = if from == to {
            None
        } else {
            Some(
                Fft::<f64>::new(from as usize, to as usize, STREAM_CHUNK, 1, FixedSync::Input)
                    .map_err(|e| err(e.to_string()))?,
            )
        };
        let skip = inner.as_ref().map_or(0, |r| r.output_delay());
        Ok(StreamResampler { inner, from, to, pending: Vec::new(), skip, input: 0, output: 0 })
    }

    /// The input rate.
    pub fn from_rate(&self) -> u32 {
        self.from
    }

    fn run(&mut self, out: &mut Vec<f32>, limit: Option<u64>) -> Result<(), ResampleError> {
        let (from, to) = (self.from, self.to);
        let Some(r) = &mut self.inner else { return Ok(()) };
        loop {
            let need = r.input_frames_next();
            if self.pending.len() < need {
                return Ok(());
            }
            let block: Vec<f64> = self.pending.drain(..need).collect();
            let adapter = InterleavedSlice::new(&block, 1, need).map_err(|e| ResampleError {
                from,
                to,
                message: e.to_string(),
            })?;
            let produced = r.process(&adapter, None).map_err(|e| ResampleError { from, to, message: e.to_string() })?;
            for s in produced.take_data() {
                if self.skip > 0 {
                    self.skip -= 1;
                } else if limit.is_none_or(|l| self.output < l) {
                    out.push(s as f32);
                    self.output += 1;
                }
            }
        }
    }

    /// Takes the next input samples and returns the output they complete.
    pub fn push(&mut self, samples: &[f32]) -> Result<Vec<f32>, ResampleError> {
        self.input += samples.len() as u64;
        if self.inner.is_none() {
            self.output += samples.len() as u64;
            return Ok(samples.to_vec());
        }
        self.pending.extend(samples.iter().map(|&s| f64::from(s)));
        let mut out = Vec::new();
        self.run(&mut out, None)?;
        Ok(out)
    }

    /// Ends the input: returns the rest of the output (the input's end padded with silence
    /// through the filter).
    pub fn finish(&mut self) -> Result<Vec<f32>, ResampleError> {
        let mut out = Vec::new();
        let Some(r) = &self.inner else { return Ok(out) };
        let total = (self.input as f64 * f64::from(self.to) / f64::from(self.from)).ceil() as u64;
        let pad = r.input_frames_max() * 2 + (self.skip as f64 * f64::from(self.from) / f64::from(self.to)) as usize;
        while self.output < total {
            self.pending.extend(std::iter::repeat_n(0.0, pad));
            self.run(&mut out, Some(total))?;
        }
        self.pending.clear();
        Ok(out)
    }
}

/// The audio at 16 kHz (unchanged if it already is).
pub fn to_16k(audio: &Audio) -> Result<Vec<f32>, ResampleError> {
    resample(&audio.samples, audio.sample_rate, SAMPLE_RATE)
}
