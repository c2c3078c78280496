//! Audio for unigesture, with no machine-learning dependency: WAV decoding in every common
//! encoding (mixed to mono), resampling to 16 kHz, the weights-free FBANK96 featuriser (50 Hz),
//! an onset detector, interpolation of feature sequences, and live speech from a pipe
//! ([`live::LiveReader`]).

pub mod fbank;
pub mod interp;
pub mod live;
pub mod onset;
pub mod resample;
pub mod wav;

pub use fbank::{Fbank96, Features};
pub use interp::{interpolate_frames, pool_frames};
pub use resample::{SAMPLE_RATE, StreamResampler, resample, to_16k};
pub use wav::{Audio, AudioError, WavReader, decode_wav, read_wav, wav_pcm16_bytes};

use std::path::{Path, PathBuf};

/// Reads a WAV file and returns its mono samples at 16 kHz.
pub fn load_16k(path: impl AsRef<std::path::Path>) -> Result<Vec<f32>, LoadError> {
    let audio = read_wav(path)?;
    Ok(to_16k(&audio)?)
}

/// Why [`load_16k`] failed.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// Decoding failed.
    #[error(transparent)]
    Audio(#[from] AudioError),
    /// Resampling failed.
    #[error(transparent)]
    Resample(#[from] resample::ResampleError),
}

/// Speech read from a WAV file block by block, at 16 kHz mono: [`WavReader`]'s blocks, resampled
/// by [`StreamResampler`] when the file has another rate.
#[derive(Debug)]
pub struct SpeechReader {
    path: PathBuf,
    wav: WavReader,
    resampler: Option<StreamResampler>,
    samples: usize,
    done: bool,
    /// Samples read from the file and not yet handed out.
    pending: Vec<f32>,
}

impl SpeechReader {
    /// Opens `path` and reads its header.
    pub fn open(path: impl AsRef<Path>) -> Result<SpeechReader, LoadError> {
        let path = path.as_ref().to_path_buf();
        let wav = WavReader::open(&path)?;
        let rate = wav.format().sample_rate;
        let target = SAMPLE_RATE;
        let resampler = if rate == target { None } else { Some(StreamResampler::new(rate, target)?) };
        // The resampler gives ⌈N·16000/rate⌉ samples, as the whole-file resampler does.
        let samples = (wav.samples() as f64 * f64::from(target) / f64::from(rate.max(1))).ceil() as usize;
        Ok(SpeechReader { path, wav, resampler, samples, done: false, pending: Vec::new() })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// 16 kHz samples in all.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// The duration in seconds.
    pub fn seconds(&self) -> f64 {
        self.samples as f64 / 16_000.0
    }

    /// The next 16 kHz samples; `None` after the last.
    pub fn next_block(&mut self) -> Result<Option<Vec<f32>>, LoadError> {
        if !self.pending.is_empty() {
            return Ok(Some(std::mem::take(&mut self.pending)));
        }
        if self.done {
            return Ok(None);
        }
        let block = self.wav.next_block()?;
        let out = match (block, &mut self.resampler) {
            (Some(b), None) => b,
            (Some(b), Some(r)) => r.push(&b)?,
            (None, None) => {
                self.done = true;
                return Ok(None);
            }
            (None, Some(r)) => {
                self.done = true;
                r.finish()?
            }
        };
        Ok(Some(out))
    }

    /// The next `n` samples, or fewer where the file ends.
    pub fn read(&mut self, n: usize) -> Result<Vec<f32>, LoadError> {
        let mut out = Vec::with_capacity(n.min(1 << 24));
        while out.len() < n {
            let Some(mut block) = self.next_block()? else { break };
            let want = n - out.len();
            if block.len() > want {
                self.pending = block.split_off(want);
            }
            out.extend_from_slice(&block);
        }
        Ok(out)
    }
}
