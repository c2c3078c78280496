//! Speech that arrives as it is spoken: a reader of PCM from a pipe or socket — raw
//! little-endian samples, or a WAV stream whose header is read first and whose `data` size may
//! be unknown (0 or 0xFFFFFFFF, as streaming writers leave it) — giving mono 16 kHz samples in
//! pieces as they arrive, with a [`StreamResampler`] for other rates.

use std::io::Read;

use crate::resample::{SAMPLE_RATE, StreamResampler};

/// How the samples of a stream are encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleFormat {
    /// Signed integers of 16, 24 or 32 bits.
    Int(u16),
    /// IEEE float of 32 bits.
    Float32,
}

impl SampleFormat {
    /// Bytes per sample.
    pub fn bytes(self) -> usize {
        match self {
            SampleFormat::Int(bits) => usize::from(bits / 8),
            SampleFormat::Float32 => 4,
        }
    }

    fn decode(self, b: &[u8]) -> f32 {
        match self {
            SampleFormat::Int(16) => f32::from(i16::from_le_bytes([b[0], b[1]])) / 32_768.0,
            SampleFormat::Int(24) => (i32::from_le_bytes([0, b[0], b[1], b[2]]) >> 8) as f32 / 8_388_608.0,
            SampleFormat::Int(_) => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32 / 2_147_483_648.0,
            SampleFormat::Float32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
        }
    }
}

/// The encoding of a stream: rate, channels and sample format.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StreamFormat {
    /// Samples per second per channel.
    pub rate: u32,
    /// Interleaved channels (mixed down to mono).
    pub channels: u16,
    /// The sample encoding.
    pub format: SampleFormat,
}

/// Why a stream could not be read.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// Reading failed.
    #[error("{what}: {source}")]
    Io {
        /// The stream.
        what: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The header or the format is not one this reader takes.
    #[error("{what}: {message}")]
    Format {
        /// The stream.
        what: String,
        /// What is wrong, with the byte offset where it applies.
        message: String,
    },
}

/// Rates a stream may have.
pub const RATES: std::ops::RangeInclusive<u32> = 8_000..=192_000;

impl StreamFormat {
    /// Checks the rate and channel count.
    pub fn check(&self, what: &str) -> Result<(), LiveError> {
        let err = |message: String| LiveError::Format { what: what.to_string(), message };
        if !RATES.contains(&self.rate) {
            return Err(err(format!(
                "a sample rate of {} Hz is not supported (give {} to {} Hz)",
                self.rate,
                RATES.start(),
                RATES.end()
            )));
        }
        if self.channels == 0 || self.channels > 32 {
            return Err(err(format!("{} channels is not supported (1 to 32)", self.channels)));
        }
        Ok(())
    }
}

/// A reader of live speech: raw PCM or a WAV stream from any [`Read`], giving mono 16 kHz
/// samples as they arrive.
pub struct LiveReader<R: Read> {
    reader: R,
    what: String,
    format: StreamFormat,
    resampler: StreamResampler,
    /// Bytes of an incomplete sample frame carried to the next read.
    carry: Vec<u8>,
    /// Bytes of `data` left when the header gave its size.
    left: Option<u64>,
    done: bool,
}

impl<R: Read> std::fmt::Debug for LiveReader<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "LiveReader({}, {:?})", self.what, self.format)
    }
}

fn read_exact_or(reader: &mut impl Read, buf: &mut [u8], what: &str, offset: u64) -> Result<(), LiveError> {
    reader.read_exact(buf).map_err(|e| {
        if e.kind() == std::io::ErrorKind::UnexpectedEof {
            LiveError::Format {
                what: what.to_string(),
                message: format!("the stream ends inside its WAV header (byte {offset})"),
            }
        } else {
            LiveError::Io { what: what.to_string(), source: e }
        }
    })
}

impl<R: Read> LiveReader<R> {
    /// Raw interleaved little-endian samples of `format`; `what` names the stream in errors.
    pub fn raw(reader: R, format: StreamFormat, what: &str) -> Result<LiveReader<R>, LiveError> {
        format.check(what)?;
        Self::with(reader, format, what, None)
    }

    fn with(reader: R, format: StreamFormat, what: &str, left: Option<u64>) -> Result<LiveReader<R>, LiveError> {
        let resampler = StreamResampler::new(format.rate, SAMPLE_RATE)
            .map_err(|e| LiveError::Format { what: what.to_string(), message: e.to_string() })?;
        Ok(LiveReader { reader, what: what.to_string(), format, resampler, carry: Vec::new(), left, done: false })
    }

    /// A WAV stream: reads its header (up to the `data` chunk) now. PCM of 16, 24 or 32 bits and
    /// 32-bit float are taken; anything else is refused with a line that says what it is.
    pub fn wav(mut reader: R, what: &str) -> Result<LiveReader<R>, LiveError> {
        let err = |message: String| LiveError::Format { what: what.to_string(), message };
        let mut head = [0u8; 12];
        read_exact_or(&mut reader, &mut head, what, 0)?;
        if &head[0..4] != b"RIFF" || &head[8..12] != b"WAVE" {
            return Err(err("not a WAV stream (no RIFF/WAVE header at byte 0)".into()));
        }
        let mut offset = 12u64;
        let mut format = None;
        loop {
            let mut chunk = [0u8; 8];
            read_exact_or(&mut reader, &mut chunk, what, offset)?;
            let size = u32::from_le_bytes([chunk[4], chunk[5], chunk[6], chunk[7]]);
            let id = &chunk[0..4];
            if id == b"data" {
                let format: StreamFormat =
                    format.ok_or_else(|| err(format!("the data chunk at byte {offset} comes before any fmt chunk")))?;
                format.check(what)?;
                // Streaming writers leave the size 0 or all ones: read to the end.
                let left = (size != 0 && size != u32::MAX).then_some(u64::from(size));
                return Self::with(reader, format, what, left);
            }
            if size > 1 << 20 {
                return Err(err(format!(
                    "the '{}' chunk at byte {offset} claims {size} bytes",
                    String::from_utf8_lossy(id)
                )));
            }
            let mut body = vec![0u8; size as usize + (size as usize & 1)];
            read_exact_or(&mut reader, &mut body, what, offset + 8)?;
            if id == b"fmt " {
                if size < 16 {
                    return Err(err(format!("the fmt chunk at byte {offset} is {size} bytes, under 16")));
                }
                let u16_at = |i: usize| u16::from_le_bytes([body[i], body[i + 1]]);
                let mut tag = u16_at(0);
                if tag == 0xFFFE && size >= 26 {
                    tag = u16_at(24); // WAVE_FORMAT_EXTENSIBLE: the sub-format's first two bytes
                }
                let channels = u16_at(2);
                let rate = u32::from_le_bytes([body[4], body[5], body[6], body[7]]);
                let bits = u16_at(14);
                let sample = match (tag, bits) {
                    (1, 16 | 24 | 32) => SampleFormat::Int(bits),
                    (3, 32) => SampleFormat::Float32,
                    (1 | 3, _) => {
                        return Err(err(format!(
                            "{bits}-bit samples are not supported (16, 24 or 32-bit PCM, 32-bit float)"
                        )));
                    }
                    _ => {
                        return Err(err(format!(
                            "format tag {tag:#06x} at byte {} is not PCM (give 16, 24 or 32-bit PCM or 32-bit float)",
                            offset + 8
                        )));
                    }
                };
                format = Some(StreamFormat { rate, channels, format: sample });
            }
            offset += 8 + body.len() as u64;
        }
    }

    /// The stream's encoding.
    pub fn format(&self) -> StreamFormat {
        self.format
    }

    /// Reads what has arrived (blocking until some bytes do) and returns it as mono 16 kHz
    /// samples; `None` once the stream has ended and everything was returned (the resampler's
    /// tail included).
    pub fn read_next(&mut self) -> Result<Option<Vec<f32>>, LiveError> {
        if self.done {
            return Ok(None);
        }
        let frame = self.format.format.bytes() * usize::from(self.format.channels);
        let mut buf = vec![0u8; (frame * 320).max(4096)];
        let want = self.left.map_or(buf.len(), |l| (l as usize).min(buf.len()));
        let n = if want == 0 {
            0
        } else {
            loop {
                match self.reader.read(&mut buf[..want]) {
                    Ok(n) => break n,
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                    Err(e) => return Err(LiveError::Io { what: self.what.clone(), source: e }),
                }
            }
        };
        let what = self.what.clone();
        let resample_err = |e: crate::resample::ResampleError| LiveError::Format { what, message: e.to_string() };
        if n == 0 {
            self.done = true;
            return Ok(Some(self.resampler.finish().map_err(resample_err)?));
        }
        if let Some(l) = &mut self.left {
            *l -= n as u64;
        }
        self.carry.extend_from_slice(&buf[..n]);
        let whole = self.carry.len() / frame * frame;
        let (channels, format) = (usize::from(self.format.channels), self.format.format);
        let step = format.bytes();
        let mono: Vec<f32> = self.carry[..whole]
            .chunks_exact(frame)
            .map(|f| f.chunks_exact(step).map(|s| format.decode(s)).sum::<f32>() / channels as f32)
            .collect();
        self.carry.drain(..whole);
        self.resampler.push(&mono).map(Some).map_err(resample_err)
    }
}
