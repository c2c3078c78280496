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
