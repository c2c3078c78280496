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
    /// A file too large to decode in memory (over 4 GiB: RF64, or a RIFF file past its limit).
    #[error("{path}: {gib:.1} GiB of audio data, over the 4 GiB this reader decodes at once; split it into shorter files (e.g. ffmpeg -i IN -f segment -segment_time 3600 -c copy OUT%03d.wav)", path = path.display())]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Its size (or its data chunk's) in GiB.
        gib: f64,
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
    for Chunk { id, size, body, .. } in chunks(bytes) {
        if id == *b"fmt " {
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
    }
    Err(AudioError::Truncated { path: path_buf(), detail: "no 'fmt ' chunk before the end of the file".into() })
}

/// The most audio data [`read_wav`] decodes (a RIFF size field's limit).
const MAX_DATA: u64 = u32::MAX as u64;

const GIB: f64 = (1u64 << 30) as f64;

/// Reads a WAV file and mixes it to mono. Files over 4 GiB are refused before they are read.
pub fn read_wav(path: impl AsRef<Path>) -> Result<Audio, AudioError> {
    let path = path.as_ref();
    let io = |source| AudioError::Io { path: path.into(), source };
    let len = std::fs::metadata(path).map_err(io)?.len();
    if len > MAX_DATA + 4096 {
        return Err(AudioError::TooLarge { path: path.into(), gib: len as f64 / GIB });
    }
    let bytes = std::fs::read(path).map_err(io)?;
    decode_wav(bytes, path)
}

/// Brings the header sizes that streaming writers and RF64 leave to what a RIFF decoder reads:
/// a `data` size of 0 or 0xFFFFFFFF (the writer never came back to fill it in) means "to the
/// end of the file", as does one that runs past the end; an RF64 file whose data fits 4 GiB is
/// read as RIFF with the size its `ds64` chunk gives; larger data is refused.
/// `bytes` is the start of a file of `total` bytes (the whole file, or its header).
fn normalise_header(bytes: &mut [u8], total: u64, path: &Path) -> Result<(), AudioError> {
    if bytes.len() < 12 || &bytes[8..12] != b"WAVE" {
        return Ok(());
    }
    let rf64 = &bytes[0..4] == b"RF64";
    if !rf64 && &bytes[0..4] != b"RIFF" {
        return Ok(());
    }
    let mut data64 = None;
    let mut data = None;
    for Chunk { id, start, size, body } in chunks(bytes) {
        match &id {
            b"ds64" if body + 16 <= bytes.len() => {
                let mut d = [0u8; 8];
                d.copy_from_slice(&bytes[body + 8..body + 16]);
                data64 = Some(u64::from_le_bytes(d));
            }
            b"data" => {
                data = Some((start, size, body));
                break;
            }
            _ => {}
        }
    }
    let Some((start, size, body)) = data else { return Ok(()) };
    let remaining = total.saturating_sub(body as u64);
    let declared = match (rf64, size as u32) {
        (true, u32::MAX) => data64.unwrap_or(remaining),
        (_, 0 | u32::MAX) => remaining,
        (_, n) => u64::from(n),
    };
    if declared > MAX_DATA {
        return Err(AudioError::TooLarge { path: path.into(), gib: declared as f64 / GIB });
    }
    let size = declared.min(remaining) as u32;
    bytes[start + 4..start + 8].copy_from_slice(&size.to_le_bytes());
    let riff = total.saturating_sub(8).min(u64::from(u32::MAX)) as u32;
    bytes[0..4].copy_from_slice(b"RIFF");
    bytes[4..8].copy_from_slice(&riff.to_le_bytes());
    Ok(())
}

/// One RIFF chunk: its id, where its header starts, its declared size and where its body starts.
struct Chunk {
    id: [u8; 4],
    start: usize,
    size: usize,
    body: usize,
}

/// The chunks after a RIFF/RF64 `....WAVE` header, in order, while a whole chunk header fits
/// (bodies are padded to an even length; a size past the end ends the walk there).
fn chunks(bytes: &[u8]) -> impl Iterator<Item = Chunk> + '_ {
    let mut pos = 12;
    std::iter::from_fn(move || {
        if pos + 8 > bytes.len() {
            return None;
        }
        let start = pos;
        let mut id = [0u8; 4];
        id.copy_from_slice(&bytes[pos..pos + 4]);
        let size = u32::from_le_bytes([bytes[pos + 4], bytes[pos + 5], bytes[pos + 6], bytes[pos + 7]]) as usize;
        let body = pos + 8;
        pos = body.saturating_add(size).saturating_add(size & 1);
        Some(Chunk { id, start, size, body })
    })
}

/// Decodes WAV bytes and mixes them to mono; `path` names the source in errors.
pub fn decode_wav(mut bytes: Vec<u8>, path: &Path) -> Result<Audio, AudioError> {
    let total = bytes.len() as u64;
    normalise_header(&mut bytes, total, path)?;
    let format = sniff_wav(&bytes, path)?;
    if !format.supported() {
        return Err(AudioError::Unsupported { path: path.into(), what: format.encoding() });
    }
    let channels = usize::from(format.channels.max(1));
    let mut blocks = Decoder::new(Box::new(Cursor::new(bytes)), path)?;
    let mut interleaved: Vec<f32> = Vec::new();
    while blocks.next_interleaved(&mut interleaved)? {}
    let samples = interleaved.chunks_exact(channels).map(|frame| frame.iter().sum::<f32>() / channels as f32).collect();
    Ok(Audio { samples, sample_rate: format.sample_rate, channels, encoding: format.encoding() })
}

/// Symphonia's WAV reader and PCM decoder on a source, packet by packet.
struct Decoder {
    path: PathBuf,
    reader: Box<dyn symphonia::core::formats::FormatReader>,
    decoder: Box<dyn symphonia::core::codecs::audio::AudioDecoder>,
    track_id: u32,
    chunk: Vec<f32>,
}

impl Decoder {
    fn new(source: Box<dyn symphonia::core::io::MediaSource>, path: &Path) -> Result<Decoder, AudioError> {
        let decode_err = |e: SymphoniaError| decode_error(e, path);
        let mss = MediaSourceStream::new(source, Default::default());
        let mut hint = Hint::new();
        hint.with_extension("wav");
        let reader = symphonia::default::get_probe()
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
        let decoder = symphonia::default::get_codecs()
            .make_audio_decoder(params, &AudioDecoderOptions::default())
            .map_err(decode_err)?;
        let track_id = track.id;
        Ok(Decoder { path: path.into(), reader, decoder, track_id, chunk: Vec::new() })
    }

    /// Appends the next packet's interleaved samples to `out`; false at the end of the data.
    fn next_interleaved(&mut self, out: &mut Vec<f32>) -> Result<bool, AudioError> {
        loop {
            let Some(packet) = self.reader.next_packet().map_err(|e| decode_error(e, &self.path))? else {
                return Ok(false);
            };
            if packet.track_id != self.track_id {
                continue;
            }
            let buf = self.decoder.decode(&packet).map_err(|e| decode_error(e, &self.path))?;
            self.chunk.resize(buf.samples_interleaved(), 0.0);
            buf.copy_to_slice_interleaved(&mut self.chunk);
            out.extend_from_slice(&self.chunk);
            return Ok(true);
        }
    }
}

fn decode_error(e: SymphoniaError, path: &Path) -> AudioError {
    match e {
        SymphoniaError::Unsupported(what) => AudioError::Unsupported { path: path.into(), what: what.into() },
        other => AudioError::Decode { path: path.into(), message: other.to_string() },
    }
}

/// The most header bytes (every chunk before `data`) [`WavReader`] reads to find the data.
const MAX_HEADER: u64 = 1 << 20;

/// A WAV file decoded block by block and mixed to mono, with memory that does not grow with
/// the file: the same header handling, decoder and mixing as [`read_wav`], so the blocks put
/// together are [`read_wav`]'s samples.
///
/// ```no_run
/// let mut wav = ug_audio::wav::WavReader::open("talk.wav")?;
/// println!("{} samples at {} Hz", wav.samples(), wav.format().sample_rate);
/// while let Some(block) = wav.next_block()? {
///     // `block`: mono samples in [−1, 1], in order
/// }
/// # Ok::<(), ug_audio::AudioError>(())
/// ```
pub struct WavReader {
    format: WavFormat,
    samples: u64,
    decoder: Decoder,
    channels: usize,
    interleaved: Vec<f32>,
}

impl std::fmt::Debug for WavReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "WavReader({}, {:?}, {} samples)", self.decoder.path.display(), self.format, self.samples)
    }
}

impl WavReader {
    /// Opens `path` and reads its header; the data is decoded by [`WavReader::next_block`].
    pub fn open(path: impl AsRef<Path>) -> Result<WavReader, AudioError> {
        use std::io::Read;
        let path = path.as_ref();
        let io = |source| AudioError::Io { path: path.into(), source };
        let mut file = std::fs::File::open(path).map_err(io)?;
        let total = file.metadata().map_err(io)?.len();
        if total > MAX_DATA + 4096 {
            return Err(AudioError::TooLarge { path: path.into(), gib: total as f64 / GIB });
        }
        let mut head = Vec::new();
        (&mut file).take(total.min(MAX_HEADER)).read_to_end(&mut head).map_err(io)?;
        normalise_header(&mut head, total, path)?;
        let format = sniff_wav(&head, path)?;
        if !format.supported() {
            return Err(AudioError::Unsupported { path: path.into(), what: format.encoding() });
        }
        let Some(data) = chunks(&head).find(|c| c.id == *b"data") else {
            return Err(AudioError::Truncated {
                path: path.into(),
                detail: format!("no 'data' chunk in its first {} bytes", head.len()),
            });
        };
        let channels = usize::from(format.channels.max(1));
        let frame = (channels * usize::from(format.bits_per_sample).div_ceil(8)).max(1) as u64;
        let samples = data.size as u64 / frame;
        let source = Patched { head, file, pos: 0, len: total };
        let decoder = Decoder::new(Box::new(source), path)?;
        Ok(WavReader { format, samples, decoder, channels, interleaved: Vec::new() })
    }

    /// The file's format.
    pub fn format(&self) -> WavFormat {
        self.format
    }

    /// Mono samples in the file (its sample frames).
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// Duration in seconds.
    pub fn duration(&self) -> f64 {
        self.samples as f64 / f64::from(self.format.sample_rate.max(1))
    }

    /// The next decoded samples, mixed to mono; `None` after the last.
    pub fn next_block(&mut self) -> Result<Option<Vec<f32>>, AudioError> {
        let channels = self.channels;
        while self.interleaved.len() < channels {
            if !self.decoder.next_interleaved(&mut self.interleaved)? {
                return Ok(None);
            }
        }
        let whole = self.interleaved.len() / channels * channels;
        let block = self.interleaved[..whole]
            .chunks_exact(channels)
            .map(|frame| frame.iter().sum::<f32>() / channels as f32)
            .collect();
        self.interleaved.drain(..whole);
        Ok(Some(block))
    }
}

/// A file read through its header as [`normalise_header`] left it.
struct Patched {
    head: Vec<u8>,
    file: std::fs::File,
    pos: u64,
    len: u64,
}

impl std::io::Read for Patched {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        use std::io::Seek;
        let head = self.head.len() as u64;
        let n = if self.pos < head {
            let from = &self.head[self.pos as usize..];
            let n = from.len().min(buf.len());
            buf[..n].copy_from_slice(&from[..n]);
            n
        } else {
            self.file.seek(std::io::SeekFrom::Start(self.pos))?;
            self.file.read(buf)?
        };
        self.pos += n as u64;
        Ok(n)
    }
}

impl std::io::Seek for Patched {
    fn seek(&mut self, to: std::io::SeekFrom) -> std::io::Result<u64> {
        let pos = match to {
            std::io::SeekFrom::Start(p) => Some(p),
            std::io::SeekFrom::End(d) => self.len.checked_add_signed(d),
            std::io::SeekFrom::Current(d) => self.pos.checked_add_signed(d),
        };
        self.pos = pos.ok_or_else(|| std::io::Error::new(std::io::ErrorKind::InvalidInput, "seek before the start"))?;
        Ok(self.pos)
    }
}

impl symphonia::core::io::MediaSource for Patched {
    fn is_seekable(&self) -> bool {
        true
    }

    fn byte_len(&self) -> Option<u64> {
        Some(self.len)
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    fn wav(samples: &[f32]) -> Vec<u8> {
        wav_pcm16_bytes(samples, 16_000)
    }

    fn data_at(bytes: &[u8]) -> usize {
        bytes.windows(4).position(|w| w == b"data").unwrap()
    }

    fn tone() -> Vec<f32> {
        (0..3000).map(|i| (i as f32 * 0.05).sin() * 0.5).collect()
    }

    #[test]
    fn streaming_data_sizes_read_to_the_end_of_the_file() {
        let good = decode_wav(wav(&tone()), Path::new("good.wav")).unwrap();
        for size in [0u32, u32::MAX, 1 << 30] {
            let mut bytes = wav(&tone());
            let d = data_at(&bytes);
            bytes[d + 4..d + 8].copy_from_slice(&size.to_le_bytes());
            bytes[4..8].copy_from_slice(&size.to_le_bytes());
            let read = decode_wav(bytes, Path::new("stream.wav")).unwrap();
            assert_eq!(read.samples, good.samples, "data size {size:#x}");
        }
    }

    #[test]
    fn rf64_is_read_and_rf64_over_4_gib_refused() {
        let good = decode_wav(wav(&tone()), Path::new("good.wav")).unwrap();
        let riff = wav(&tone());
        let rf64 = |data_size: u64| {
            let mut out = b"RF64".to_vec();
            out.extend_from_slice(&u32::MAX.to_le_bytes());
            out.extend_from_slice(b"WAVE");
            out.extend_from_slice(b"ds64");
            out.extend_from_slice(&28u32.to_le_bytes());
            out.extend_from_slice(&(riff.len() as u64 + 28).to_le_bytes());
            out.extend_from_slice(&data_size.to_le_bytes());
            out.extend_from_slice(&0u64.to_le_bytes());
            out.extend_from_slice(&0u32.to_le_bytes());
            out.extend_from_slice(&riff[12..]);
            let d = data_at(&out);
            out[d + 4..d + 8].copy_from_slice(&u32::MAX.to_le_bytes());
            out
        };
        let d = data_at(&riff);
        let data_len = u32::from_le_bytes([riff[d + 4], riff[d + 5], riff[d + 6], riff[d + 7]]);
        let read = decode_wav(rf64(u64::from(data_len)), Path::new("rf64.wav")).unwrap();
        assert_eq!(read.samples, good.samples);
        let err = decode_wav(rf64(6 << 30), Path::new("huge.wav")).unwrap_err().to_string();
        assert!(err.starts_with("huge.wav: 6.0 GiB of audio data") && err.contains("split"), "{err}");
    }

    #[test]
    fn a_file_over_4_gib_is_refused_before_it_is_read() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("long.wav");
        let file = std::fs::File::create(&path).unwrap();
        // Sparse: no disk space is used.
        file.set_len(5 << 30).unwrap();
        let err = read_wav(&path).unwrap_err().to_string();
        assert!(err.contains("5.0 GiB") && err.contains("split"), "{err}");
    }

    /// `samples` (interleaved) as a WAV file of `bits`-bit integers or 32-bit floats.
    fn wav_of(samples: &[f32], channels: u16, rate: u32, bits: u16, float: bool) -> Vec<u8> {
        let format = if float { hound::SampleFormat::Float } else { hound::SampleFormat::Int };
        let spec = hound::WavSpec { channels, sample_rate: rate, bits_per_sample: bits, sample_format: format };
        let mut out = std::io::Cursor::new(Vec::new());
        let mut w = hound::WavWriter::new(&mut out, spec).unwrap();
        for &s in samples {
            match (float, bits) {
                (true, _) => w.write_sample(s).unwrap(),
                (false, 8) => w.write_sample((s * 127.0) as i8).unwrap(),
                (false, 16) => w.write_sample((s * 32767.0) as i16).unwrap(),
                (false, _) => w.write_sample((s * ((1i64 << (bits - 1)) - 1) as f32) as i32).unwrap(),
            }
        }
        w.finalize().unwrap();
        out.into_inner()
    }

    #[test]
    fn the_block_reader_gives_the_whole_file_samples() {
        let dir = tempfile::tempdir().unwrap();
        let long: Vec<f32> = (0..40_000).map(|i| (i as f32 * 0.013).sin() * 0.7).collect();
        for (channels, rate, bits, float) in
            [(1, 16_000, 16, false), (2, 48_000, 24, false), (1, 22_050, 8, false), (2, 44_100, 32, true)]
        {
            let mut bytes = wav_of(&long, channels, rate, bits, float);
            let path = dir.path().join(format!("{channels}-{bits}-{float}.wav"));
            std::fs::write(&path, &bytes).unwrap();
            let whole = read_wav(&path).unwrap();
            let mut reader = WavReader::open(&path).unwrap();
            assert_eq!(reader.samples() as usize, whole.samples.len(), "{path:?}");
            assert_eq!(reader.format().sample_rate, rate);
            let mut blocks = Vec::new();
            let mut count = 0;
            while let Some(b) = reader.next_block().unwrap() {
                blocks.extend(b);
                count += 1;
            }
            assert!(count > 1, "{path:?}: one block");
            assert_eq!(blocks, whole.samples, "{path:?}");
            // A streaming writer's data size of 0: read to the end, as read_wav does.
            let d = data_at(&bytes);
            bytes[d + 4..d + 8].copy_from_slice(&0u32.to_le_bytes());
            std::fs::write(&path, &bytes).unwrap();
            let mut reader = WavReader::open(&path).unwrap();
            assert_eq!(reader.samples() as usize, whole.samples.len());
            let mut again = Vec::new();
            while let Some(b) = reader.next_block().unwrap() {
                again.extend(b);
            }
            assert_eq!(again, whole.samples);
        }
        // Bad files get read_wav's errors.
        let path = dir.path().join("text.wav");
        std::fs::write(&path, b"hello, this is not audio").unwrap();
        assert_eq!(WavReader::open(&path).unwrap_err().to_string(), read_wav(&path).unwrap_err().to_string());
    }
}
