//! WAV decoding (any common encoding) and writing.

use std::io::Cursor;
use std::path::{Path, PathBuf};

use symphonia::core::codecs::audio::AudioDecoderOptions;
use symphonia::core::errors::Error as SymphoniaError;
use symphonia::core::formats::probe::Hint;
use symphonia::core::formats::{FormatOptions, TrackType};
use symphonia::core::io::MediaSourceStream;
use symphonia::core::meta::MetadataOptions;

/// Why audio could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum AudioError {
    /// The file could not be read or written.
    #[error("{path}: {source}", path = path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is empty.
    #[error("{path}: the file is empty (0 bytes), not a WAV file", path = path.display())]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// The file is not RIFF/WAVE.
    #[error("{path}: not a WAV file (it starts with {start:?}, a WAV file starts with \"RIFF....WAVE\")", path = path.display())]
    NotWav {
        /// The file.
        path: PathBuf,
        /// Its first bytes, printable ones as text.
        start: String,
    },
    /// The header ends early or has no format chunk.
    #[error("{path}: truncated WAV header: {detail}", path = path.display())]
    Truncated {
        /// The file.
        path: PathBuf,
        /// What is missing.
        detail: String,
    },
    /// A WAV encoding this decoder does not handle.
    #[error("{path}: unsupported WAV encoding ({what}); supported: PCM 8/16/24/32-bit and IEEE float 32/64", path = path.display())]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// The encoding found.
        what: String,
    },
    /// The data could not be decoded.
    #[error("{path}: {message}", path = path.display())]
    Decode {
        /// The file.
        path: PathBuf,
        /// The decoder's message.
        message: String,
    },
}

/// Decoded audio, mixed to mono.
#[derive(Clone, Debug, PartialEq)]
pub struct Audio {
    /// Mono samples in [−1, 1] (the mean of the file's channels).
    pub samples: Vec<f32>,
    /// Samples per second.
    pub sample_rate: u32,
    /// Channels in the file before mixing.
    pub channels: usize,
    /// The file's encoding, e.g. "PCM 24-bit" or "IEEE float 64-bit".
    pub encoding: String,
}

impl Audio {
    /// Duration in seconds.
    pub fn duration(&self) -> f64 {
        self.samples.len() as f64 / f64::from(self.sample_rate)
    }
}

/// The parts of a WAV `fmt ` chunk needed to describe the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WavFormat {
    /// Format tag (1 PCM, 3 IEEE float, 0xFFFE extensible, …); for extensible files, the tag of
    /// the sub-format.
    pub format_tag: u16,
    /// Channels.
    pub channels: u16,
    /// Samples per second.
    pub sample_rate: u32,
    /// Bits per sample.
    pub bits_per_sample: u16,
}

impl WavFormat {
    /// A readable name of the encoding.
    pub fn encoding(&self) -> String {
        let bits = self.bits_per_sample;
        match self.format_tag {
            1 => format!("PCM {bits}-bit"),
            3 => format!("IEEE float {bits}-bit"),
            6 => "A-law".into(),
            7 => "µ-law".into(),
            0x11 => "IMA ADPCM".into(),
            0x55 => "MPEG layer 3".into(),
            tag => format!("format tag 0x{tag:04x}, {bits}-bit"),
        }
    }

    fn supported(&self) -> bool {
        matches!((self.format_tag, self.bits_per_sample), (1, 8 | 16 | 24 | 32) | (3, 32 | 64))
    }
}

fn printable_start(bytes: &[u8]) -> String {
    bytes.iter().take(12).map(|&b| if b.is_ascii_graphic() || b == b' ' { b as char } else { '.' }).collect()
}

/// Reads the RIFF header and the `fmt ` chunk, with errors that say what is wrong.
pub fn sniff_wav(bytes: &[u8], path: &Path) -> Result<WavFormat, AudioError> {
    let path_buf = || path.to_path_buf();
    if bytes.is_empty() {
        return Err(AudioError::Empty { path: path_buf() });
    }
    if bytes.len() < 12 || &bytes[0..4] != b"RIFF" || &bytes[8..12] != b"WAVE" {
        let riff_start = bytes.len() < 12 && b"RIFF".starts_with(&bytes[..bytes.len().min(4)]);
        if riff_start {
            let detail = format!("only {} bytes", bytes.len());
            return Err(AudioError::Truncated { path: path_buf(), detail });
        }
        return Err(AudioError::NotWav { path: path_buf(), start: printable_start(bytes) });
    }
    let mut pos = 12;
    while pos + 8 <= bytes.len() {
        let id = &bytes[pos..pos + 4];
        let size = u32::from_le_bytes([bytes[pos + 4], bytes[pos + 5], bytes[pos + 6], bytes[pos + 7]]) as usize;
        let body = pos + 8;
        if id == b"fmt " {
            if size < 16 || body + 16 > bytes.len() {
                let detail =
                    format!("the 'fmt ' chunk is cut short ({} of 16 bytes)", bytes.len().saturating_sub(body));
                return Err(AudioError::Truncated { path: path_buf(), detail });
            }
            let u16_at = |o: usize| u16::from_le_bytes([bytes[body + o], bytes[body + o + 1]]);
            let u32_at = |o: usize| {
                u32::from_le_bytes([bytes[body + o], bytes[body + o + 1], bytes[body + o + 2], bytes[body + o + 3]])
            };
            let mut format_tag = u16_at(0);
            if format_tag == 0xFFFE && size >= 40 && body + 26 <= bytes.len() {
                format_tag = u16_at(24);
            }
            return Ok(WavFormat {
                format_tag,
                channels: u16_at(2),
                sample_rate: u32_at(4),
                bits_per_sample: u16_at(14),
            });
        }
        pos = body + size + (size & 1);
    }
    Err(AudioError::Truncated { path: path_buf(), detail: "no 'fmt ' chunk before the end of the file".into() })
}

/// Reads a WAV file and mixes it to mono.
pub fn read_wav(path: impl AsRef<Path>) -> Result<Audio, AudioError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| AudioError::Io { path: path.into(), source })?;
    decode_wav(bytes, path)
}

/// Decodes WAV bytes and mixes them to mono; `path` names the source in errors.
pub fn decode_wav(bytes: Vec<u8>, path: &Path) -> Result<Audio, AudioError> {
    let format = sniff_wav(&bytes, path)?;
    if !format.supported() {
        return Err(AudioError::Unsupported { path: path.into(), what: format.encoding() });
    }
    let decode_err = |e: SymphoniaError| match e {
        SymphoniaError::Unsupported(what) => AudioError::Unsupported { path: path.into(), what: what.into() },
        other => AudioError::Decode { path: path.into(), message: other.to_string() },
    };
    let mss = MediaSourceStream::new(Box::new(Cursor::new(bytes)), Default::default());
    let mut hint = Hint::new();
    hint.with_extension("wav");
    let mut reader = symphonia::default::get_probe()
        .probe(&hint, mss, FormatOptions::default(), MetadataOptions::default())
        .map_err(decode_err)?;
    let track = reader
        .default_track(TrackType::Audio)
        .ok_or_else(|| AudioError::Decode { path: path.into(), message: "no audio track".into() })?;
    let params = track
        .codec_params
        .as_ref()
        .and_then(|p| p.audio())
        .ok_or_else(|| AudioError::Decode { path: path.into(), message: "no audio codec parameters".into() })?;
    let mut decoder = symphonia::default::get_codecs()
        .make_audio_decoder(params, &AudioDecoderOptions::default())
        .map_err(decode_err)?;
    let track_id = track.id;
    let channels = usize::from(format.channels.max(1));
    let mut interleaved: Vec<f32> = Vec::new();
    let mut chunk: Vec<f32> = Vec::new();
    while let Some(packet) = reader.next_packet().map_err(decode_err)? {
        if packet.track_id != track_id {
            continue;
        }
        let buf = decoder.decode(&packet).map_err(decode_err)?;
        chunk.resize(buf.samples_interleaved(), 0.0);
        buf.copy_to_slice_interleaved(&mut chunk);
        interleaved.extend_from_slice(&chunk);
    }
    let samples = interleaved.chunks_exact(channels).map(|frame| frame.iter().sum::<f32>() / channels as f32).collect();
    Ok(Audio { samples, sample_rate: format.sample_rate, channels, encoding: format.encoding() })
}

/// Encodes mono samples as a 16-bit PCM WAV file in memory (samples clipped to [−1, 1]). Write
/// it with an atomic writer (`ug_motion::fsutil::write_atomic`).
pub fn wav_pcm16_bytes(samples: &[f32], sample_rate: u32) -> Vec<u8> {
    let spec =
        hound::WavSpec { channels: 1, sample_rate, bits_per_sample: 16, sample_format: hound::SampleFormat::Int };
    let mut bytes = std::io::Cursor::new(Vec::with_capacity(44 + 2 * samples.len()));
    // Writing into memory cannot fail for lengths a Vec can hold.
    if let Ok(mut writer) = hound::WavWriter::new(&mut bytes, spec) {
        for &s in samples {
            let _ = writer.write_sample((s.clamp(-1.0, 1.0) * 32767.0).round() as i16);
        }
        let _ = writer.finalize();
    }
    bytes.into_inner()
}
