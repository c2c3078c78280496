//! Every common WAV encoding decodes; 48 and 44.1 kHz come out at 16 kHz with the right duration;
//! what cannot be read gets a clear error. All fixtures are generated here.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use ug_audio::{AudioError, read_wav, resample, to_16k};

fn sine(rate: u32, seconds: f64, freq: f64, amp: f64) -> Vec<f64> {
    let n = (f64::from(rate) * seconds).round() as usize;
    (0..n).map(|i| amp * (std::f64::consts::TAU * freq * i as f64 / f64::from(rate)).sin()).collect()
}

/// Writes `channels` copies of `signal` (the second channel negated, so the mix halves it) with
/// hound in the given format.
fn write_hound(path: &Path, signal: &[f64], rate: u32, channels: u16, bits: u16, float: bool) {
    let format = if float { hound::SampleFormat::Float } else { hound::SampleFormat::Int };
    let spec = hound::WavSpec { channels, sample_rate: rate, bits_per_sample: bits, sample_format: format };
    let mut w = hound::WavWriter::create(path, spec).unwrap();
    for &x in signal {
        for c in 0..channels {
            let v = if c == 1 { 0.0 } else { x };
            match (float, bits) {
                (true, _) => w.write_sample(v as f32).unwrap(),
                (false, 8) => w.write_sample((v * 127.0).round() as i8).unwrap(),
                (false, 16) => w.write_sample((v * 32767.0).round() as i16).unwrap(),
                (false, 24) => w.write_sample((v * 8_388_607.0).round() as i32).unwrap(),
                (false, _) => w.write_sample((v * 2_147_483_647.0).round() as i32).unwrap(),
            }
        }
    }
    w.finalize().unwrap();
}

/// A minimal RIFF/WAVE file with the given format tag and raw data (hound cannot write f64).
fn write_raw(path: &Path, tag: u16, channels: u16, rate: u32, bits: u16, data: &[u8]) {
    let block = channels * bits / 8;
    let mut b = Vec::new();
    b.extend_from_slice(b"RIFF");
    b.extend_from_slice(&(36 + data.len() as u32).to_le_bytes());
    b.extend_from_slice(b"WAVEfmt ");
    b.extend_from_slice(&16u32.to_le_bytes());
    b.extend_from_slice(&tag.to_le_bytes());
    b.extend_from_slice(&channels.to_le_bytes());
    b.extend_from_slice(&rate.to_le_bytes());
    b.extend_from_slice(&(rate * u32::from(block)).to_le_bytes());
    b.extend_from_slice(&block.to_le_bytes());
    b.extend_from_slice(&bits.to_le_bytes());
    b.extend_from_slice(b"data");
    b.extend_from_slice(&(data.len() as u32).to_le_bytes());
    b.extend_from_slice(data);
    std::fs::write(path, b).unwrap();
}

fn max_error(a: &[f32], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (f64::from(*x) - y).abs()).fold(0.0, f64::max)
}

#[test]
fn every_encoding_decodes_to_the_same_mono_signal() {
    let dir = tempfile::tempdir().unwrap();
    let signal = sine(16_000, 0.25, 440.0, 0.6);
    let cases: [(&str, u16, u16, bool, f64); 9] = [
        ("pcm8", 1, 8, false, 1.0 / 100.0),
        ("pcm16", 1, 16, false, 1e-4),
        ("pcm24", 1, 24, false, 1e-6),
        ("pcm32", 1, 32, false, 1e-6),
        ("float32", 1, 32, true, 1e-6),
        ("stereo16", 2, 16, false, 1e-4),
        ("stereo24", 2, 24, false, 1e-6),
        ("six_channel16", 6, 16, false, 1e-4),
        ("stereo_float32", 2, 32, true, 1e-6),
    ];
    for (name, channels, bits, float, tol) in cases {
        let path = dir.path().join(format!("{name}.wav"));
        write_hound(&path, &signal, 16_000, channels, bits, float);
        let audio = read_wav(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!((audio.sample_rate, audio.channels), (16_000, usize::from(channels)), "{name}");
        assert_eq!(audio.samples.len(), signal.len(), "{name}");
        // Channel 1 is silent, so the mix is the signal scaled by (channels − 1)/channels … or
        // the signal itself for mono.
        let gain = if channels == 1 { 1.0 } else { f64::from(channels - 1) / f64::from(channels) };
        let expected: Vec<f64> = signal.iter().map(|x| x * gain).collect();
        assert!(max_error(&audio.samples, &expected) < tol, "{name}: error {}", max_error(&audio.samples, &expected));
        assert!(audio.encoding.contains(&bits.to_string()), "{name}: {}", audio.encoding);
    }
    let path = dir.path().join("float64.wav");
    let data: Vec<u8> = signal.iter().flat_map(|x| x.to_le_bytes()).collect();
    write_raw(&path, 3, 1, 16_000, 64, &data);
    let audio = read_wav(&path).unwrap();
    assert_eq!(audio.encoding, "IEEE float 64-bit");
    assert!(max_error(&audio.samples, &signal) < 1e-7);
}

fn dominant_frequency(x: &[f32], rate: f64) -> f64 {
    // Zero crossings of a clean sine: two per period.
    let crossings = x.windows(2).filter(|w| w[0] <= 0.0 && w[1] > 0.0).count();
    crossings as f64 * rate / x.len() as f64
}

#[test]
fn common_rates_resample_to_16k_with_the_right_duration() {
    let dir = tempfile::tempdir().unwrap();
    for rate in [48_000u32, 44_100, 22_050, 8_000] {
        let seconds = 1.37;
        let signal = sine(rate, seconds, 1000.0, 0.5);
        let path = dir.path().join(format!("r{rate}.wav"));
        write_hound(&path, &signal, rate, 1, 16, false);
        let audio = read_wav(&path).unwrap();
        assert_eq!(audio.sample_rate, rate);
        let y = to_16k(&audio).unwrap();
        let expected_len = (signal.len() as f64 * 16_000.0 / f64::from(rate)).ceil() as usize;
        assert_eq!(y.len(), expected_len, "{rate} Hz");
        assert!((y.len() as f64 / 16_000.0 - seconds).abs() < 1.0 / 16_000.0 + 1e-9, "{rate} Hz duration");
        assert!(
            (dominant_frequency(&y, 16_000.0) - 1000.0).abs() < 2.0,
            "{rate} Hz: {}",
            dominant_frequency(&y, 16_000.0)
        );
        // Away from the edges the output is the same sine: same amplitude, and the same start
        // instant to within half an input sample.
        let (amplitude, delay) = fit_sine(&y[2000..y.len() - 2000], 2000, 1000.0, 16_000.0);
        assert!((amplitude - 0.5).abs() < 1e-3, "{rate} Hz: amplitude {amplitude}");
        let delay_in_input_samples = delay * f64::from(rate) / 16_000.0;
        assert!(delay_in_input_samples.abs() <= 0.5 + 1e-3, "{rate} Hz: delay {delay_in_input_samples} input samples");
    }
}

/// Amplitude and delay (in samples) of a sine of `freq` in `y`, whose first sample is sample
/// `offset` of the signal, by projection on sin and cos.
fn fit_sine(y: &[f32], offset: usize, freq: f64, rate: f64) -> (f64, f64) {
    let w = std::f64::consts::TAU * freq / rate;
    let (mut s, mut c) = (0.0, 0.0);
    for (i, v) in y.iter().enumerate() {
        let t = w * (i + offset) as f64;
        s += f64::from(*v) * t.sin();
        c += f64::from(*v) * t.cos();
    }
    (2.0 * s.hypot(c) / y.len() as f64, -c.atan2(s) / w)
}

#[test]
fn resampling_removes_content_above_8_khz() {
    let x: Vec<f32> = sine(48_000, 0.5, 12_000.0, 0.5).iter().map(|&v| v as f32).collect();
    let y = resample(&x, 48_000, 16_000).unwrap();
    let rms =
        (y[1000..y.len() - 1000].iter().map(|v| f64::from(*v).powi(2)).sum::<f64>() / (y.len() - 2000) as f64).sqrt();
    assert!(rms < 1e-3, "12 kHz leaks through: rms {rms}");
}

fn error_of(bytes: &[u8]) -> (AudioError, String) {
    let dir = tempfile::tempdir().unwrap();
    let path: PathBuf = dir.path().join("bad.wav");
    std::fs::write(&path, bytes).unwrap();
    let err = read_wav(&path).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("bad.wav"), "{msg}");
    (err, msg)
}

#[test]
fn unreadable_files_get_clear_errors() {
    let (e, msg) = error_of(b"");
    assert!(matches!(e, AudioError::Empty { .. }), "{msg}");
    let (e, msg) = error_of(b"ID3\x03\x00\x00\x00\x00\x00\x0fTIT2 mp3 data");
    assert!(matches!(e, AudioError::NotWav { .. }) && msg.contains("ID3"), "{msg}");
    let (e, msg) = error_of(b"RIFF\x24\x00");
    assert!(matches!(e, AudioError::Truncated { .. }), "{msg}");
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.wav");
    write_hound(&good, &sine(16_000, 0.1, 440.0, 0.5), 16_000, 1, 16, false);
    let bytes = std::fs::read(&good).unwrap();
    let (e, msg) = error_of(&bytes[..28]);
    assert!(matches!(e, AudioError::Truncated { .. }) && msg.contains("fmt"), "{msg}");
    let alaw = dir.path().join("alaw.wav");
    write_raw(&alaw, 6, 1, 8000, 8, &[0u8; 800]);
    let err = read_wav(&alaw).unwrap_err().to_string();
    assert!(err.contains("unsupported WAV encoding (A-law)"), "{err}");
    let missing = read_wav(dir.path().join("nope.wav")).unwrap_err().to_string();
    assert!(missing.contains("nope.wav"), "{missing}");
}

#[test]
fn written_pcm16_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("out.wav");
    let x: Vec<f32> = sine(16_000, 0.2, 300.0, 0.7).iter().map(|&v| v as f32).collect();
    std::fs::write(&path, ug_audio::wav_pcm16_bytes(&x, 16_000)).unwrap();
    let audio = read_wav(&path).unwrap();
    assert_eq!(audio.encoding, "PCM 16-bit");
    assert!(audio.samples.iter().zip(&x).all(|(a, b)| (a - b).abs() < 1e-4));
}
