//! ug-audio against values computed independently by numpy/scipy/librosa
//! (`scripts/golden_audio.py`; the fixture's `provenance` field names the versions).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use serde::Deserialize;
use ug_audio::fbank::{self, Fbank96};
use ug_audio::onset;

#[derive(Deserialize)]
struct Row {
    first: usize,
    weights: Vec<f64>,
}

#[derive(Deserialize)]
struct Onset {
    envelope: Vec<f64>,
    frames: Vec<usize>,
}

#[derive(Deserialize)]
struct Golden {
    stft_power: std::collections::HashMap<String, Vec<f64>>,
    htk_mel: Vec<Row>,
    slaney_mel: Vec<Row>,
    onset_bursts: Onset,
    onset_modulated: Onset,
}

fn golden() -> Golden {
    serde_json::from_str(include_str!("fixtures/golden_audio.json")).expect("fixture parses")
}

const SR: f64 = 16_000.0;

fn three_tones(n: usize) -> Vec<f64> {
    use std::f64::consts::TAU;
    (0..n)
        .map(|i| {
            let t = i as f64 / SR;
            0.3 * (TAU * 440.0 * t).sin()
                + 0.2 * (TAU * 1234.5 * t + 0.3).sin()
                + 0.1 * (TAU * 3000.0 * t).sin() * (TAU * 3.0 * t).cos()
        })
        .collect()
}

/// SPEC T13: silence with 5 ms bursts of a 1 kHz tone (0.8) at 0.5, 1.0, …, 3.5 s.
fn bursts() -> Vec<f32> {
    let mut y = vec![0.0f32; 64_000];
    for k in 1..8 {
        for n in 0..80 {
            y[8000 * k + n] = (0.8 * (std::f64::consts::TAU * 1000.0 * n as f64 / SR).sin()) as f32;
        }
    }
    y
}

fn modulated() -> Vec<f32> {
    use std::f64::consts::TAU;
    (0..48_000)
        .map(|i| {
            let t = i as f64 / SR;
            (0.5 * (TAU * 4.0 * t).sin().max(0.0).powi(3) * (TAU * 300.0 * t).sin()) as f32
        })
        .collect()
}

fn assert_rows(ours: &[f64], bins: usize, theirs: &[Row], what: &str) {
    assert_eq!(ours.len(), theirs.len() * bins, "{what}: shape");
    for (i, row) in theirs.iter().enumerate() {
        let mine = &ours[i * bins..(i + 1) * bins];
        for (b, w) in mine.iter().enumerate() {
            let want = b.checked_sub(row.first).and_then(|o| row.weights.get(o)).copied().unwrap_or(0.0);
            assert!((w - want).abs() <= 1e-9 * want.abs().max(1e-3), "{what} filter {i} bin {b}: {w} vs {want}");
        }
    }
}

#[test]
fn stft_power_matches_numpy() {
    let x = three_tones(4000);
    let g = golden();
    let fb = Fbank96::new();
    for (k, want) in &g.stft_power {
        let got = fb.power_spectrum(&x, k.parse().unwrap());
        assert_eq!(got.len(), 257);
        let scale = want.iter().copied().fold(0.0, f64::max);
        for (b, (a, w)) in got.iter().zip(want).enumerate() {
            assert!((a - w).abs() <= 1e-9 * scale, "frame {k} bin {b}: {a} vs {w}");
        }
    }
}

#[test]
fn htk_filterbank_matches_librosa() {
    assert_rows(&fbank::mel_filterbank(), 257, &golden().htk_mel, "HTK mel");
}

#[test]
fn slaney_filterbank_matches_librosa() {
    assert_rows(&onset::slaney_filterbank(SR), 1025, &golden().slaney_mel, "Slaney mel");
}

/// librosa works in float32, so envelopes agree to ~1e-4 of their peak; onset frames must match
/// within ±1 frame (SPEC §9.7), and do so exactly for T13.
fn check_onsets(signal: &[f32], want: &Onset, exact: bool) {
    let env = onset::onset_envelope(signal, SR);
    assert_eq!(env.len(), want.envelope.len());
    let peak = want.envelope.iter().copied().fold(0.0, f64::max);
    for (t, (a, b)) in env.iter().zip(&want.envelope).enumerate() {
        assert!((a - b).abs() < 1e-3 * peak, "envelope frame {t}: {a} vs {b}");
    }
    let frames = onset::pick_onsets(&env);
    if exact {
        assert_eq!(frames, want.frames);
    } else {
        for f in &want.frames {
            assert!(frames.iter().any(|g| g.abs_diff(*f) <= 1), "librosa onset {f} missing from {frames:?}");
        }
        for g in &frames {
            assert!(want.frames.iter().any(|f| g.abs_diff(*f) <= 1), "extra onset {g} (librosa: {:?})", want.frames);
        }
    }
}

#[test]
fn t13_onsets_match_librosa() {
    let g = golden();
    check_onsets(&bursts(), &g.onset_bursts, true);
    assert_eq!(g.onset_bursts.frames, [16, 17, 32, 33, 47, 48, 63, 64, 79, 94, 95, 110, 111], "SPEC T13");
    let times = onset::onset_times(&bursts(), SR);
    assert!((times[0] - 16.0 * 512.0 / SR).abs() < 1e-12);
}

#[test]
fn modulated_tone_onsets_match_librosa() {
    check_onsets(&modulated(), &golden().onset_modulated, false);
}
