//! Live speech: the block-by-block resampler against the whole-file one, and the stream
//! reader on raw PCM and WAV streams of unknown length, fed in uneven pieces.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::Read;

use ug_audio::live::{LiveReader, SampleFormat, StreamFormat};
use ug_audio::{StreamResampler, resample};

fn tone(rate: u32, seconds: f64) -> Vec<f32> {
    (0..(f64::from(rate) * seconds) as usize)
        .map(|i| {
            let t = i as f64 / f64::from(rate);
            (0.4 * (std::f64::consts::TAU * 220.0 * t).sin() + 0.2 * (std::f64::consts::TAU * 1_300.0 * t).sin()) as f32
        })
        .collect()
}

/// A reader that returns at most `n` bytes per read, like a pipe.
struct Trickle<R>(R, usize);

impl<R: Read> Read for Trickle<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = buf.len().min(self.1);
        self.0.read(&mut buf[..n])
    }
}

#[test]
fn the_stream_resampler_matches_the_whole_file_resampler() {
    for (from, to) in [(48_000, 16_000), (44_100, 16_000), (8_000, 16_000), (16_000, 16_000)] {
        let input = tone(from, 1.3);
        let whole = resample(&input, from, to).unwrap();
        let mut r = StreamResampler::new(from, to).unwrap();
        let mut streamed = Vec::new();
        for piece in input.chunks(777) {
            streamed.extend(r.push(piece).unwrap());
        }
        streamed.extend(r.finish().unwrap());
        assert_eq!(streamed.len(), whole.len(), "{from} → {to} Hz: ⌈N·to/from⌉ samples");
        // Both are the same band-limited signal; away from the ends they agree closely.
        let edge = 200;
        let rms = (streamed[edge..whole.len() - edge]
            .iter()
            .zip(&whole[edge..whole.len() - edge])
            .map(|(a, b)| f64::from(a - b).powi(2))
            .sum::<f64>()
            / (whole.len() - 2 * edge) as f64)
            .sqrt();
        assert!(rms < 2e-3, "{from} → {to} Hz: RMS difference {rms}");
    }
    assert!(StreamResampler::new(0, 16_000).is_err());
}

fn read_all<R: Read>(mut r: LiveReader<R>) -> Vec<f32> {
    let mut out = Vec::new();
    while let Some(piece) = r.read_next().unwrap() {
        out.extend(piece);
    }
    out
}

#[test]
fn raw_and_wav_streams_read_in_pieces() {
    let samples = tone(16_000, 0.5);
    let pcm: Vec<u8> = samples.iter().flat_map(|s| ((s * 32_767.0) as i16).to_le_bytes()).collect();
    let format = StreamFormat { rate: 16_000, channels: 1, format: SampleFormat::Int(16) };
    let raw = read_all(LiveReader::raw(Trickle(&pcm[..], 333), format, "raw").unwrap());
    assert_eq!(raw.len(), samples.len());
    assert!(raw.iter().zip(&samples).all(|(a, b)| (a - b).abs() < 1e-4));
    // A stereo float WAV stream with an unknown data size, and a LIST chunk before the data.
    let mut wav = b"RIFF\xff\xff\xff\xffWAVEfmt ".to_vec();
    wav.extend(16u32.to_le_bytes());
    wav.extend(3u16.to_le_bytes());
    wav.extend(2u16.to_le_bytes());
    wav.extend(16_000u32.to_le_bytes());
    wav.extend((16_000u32 * 8).to_le_bytes());
    wav.extend(8u16.to_le_bytes());
    wav.extend(32u16.to_le_bytes());
    wav.extend(b"LIST\x03\x00\x00\x00abc\x00");
    wav.extend(b"data\xff\xff\xff\xff");
    for s in &samples {
        wav.extend(s.to_le_bytes());
        wav.extend((-s).to_le_bytes());
    }
    let r = LiveReader::wav(Trickle(&wav[..], 1_000), "wav").unwrap();
    assert_eq!(r.format(), StreamFormat { rate: 16_000, channels: 2, format: SampleFormat::Float32 });
    let mixed = read_all(r);
    assert_eq!(mixed.len(), samples.len());
    assert!(mixed.iter().all(|v| v.abs() < 1e-6), "the two channels cancel in the mono mix");
    // A data size in the header stops the reading there.
    let mut sized = wav.clone();
    let at = sized.len() - samples.len() * 8 - 4;
    sized[at..at + 4].copy_from_slice(&(800u32).to_le_bytes());
    sized.extend([1u8; 64]);
    assert_eq!(read_all(LiveReader::wav(&sized[..], "sized").unwrap()).len(), 100);
    // Refusals name the problem.
    let err = |r: Result<LiveReader<&[u8]>, ug_audio::live::LiveError>| r.unwrap_err().to_string();
    assert!(err(LiveReader::wav(&b"OggS\0\0\0\0\0\0\0\0\0\0\0\0"[..], "x")).contains("not a WAV stream"));
    assert!(err(LiveReader::wav(&wav[..20], "x")).contains("ends inside its WAV header"));
    let mut mulaw = wav.clone();
    mulaw[20..22].copy_from_slice(&7u16.to_le_bytes());
    assert!(err(LiveReader::wav(&mulaw[..], "x")).contains("format tag 0x0007"));
    let bad = StreamFormat { rate: 1_000, ..format };
    assert!(err(LiveReader::raw(&pcm[..], bad, "x")).contains("1000 Hz is not supported"));
}
