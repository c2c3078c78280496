//! SPEC.md §12 T9: FBANK96 framing and values on a 200 Hz tone, and the interpolation positions.
//! The expected numbers were computed for SPEC.md in float64 by an independent implementation of
//! §3.3; tolerance 1e-5 absolute.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ug_audio::fbank::{self, Fbank96, layout};
use ug_audio::interp::{interpolate_frames, source_positions};

/// 4.8 s at 16 kHz, silent except 0.5·sin(2π·200·t) on [1.0, 2.0) s.
fn tone() -> Vec<f64> {
    (0..76_800)
        .map(|n| {
            let t = n as f64 / 16_000.0;
            if (1.0..2.0).contains(&t) { 0.5 * (std::f64::consts::TAU * 200.0 * t).sin() } else { 0.0 }
        })
        .collect()
}

#[test]
fn frame_counts() {
    assert_eq!(fbank::frame_count(76_800), 239);
    assert_eq!(fbank::frame_count(64_000), 199);
    assert_eq!(fbank::frame_count(399), 0);
    assert_eq!(fbank::frame_count(400), 1);
}

#[test]
fn mel_corners_and_filters() {
    let c = fbank::mel_corners();
    assert_eq!(c.len(), 82);
    for (got, want) in c.iter().zip([0.0, 22.120066, 44.939128, 68.479274]) {
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
    }
    let w = fbank::mel_filterbank();
    for i in 0..80 {
        assert!(w[i * 257..(i + 1) * 257].iter().any(|x| *x > 0.0), "filter {i} is empty");
    }
}

#[test]
fn t9_values() {
    // SPEC's float64 signal to its 1e-5 tolerance.
    check_t9(&Fbank96::new().compute(&tone()), 1e-5);
    // The same signal rounded to f32 audio samples: the log-mels of the faint spectral leakage
    // far from 200 Hz move by up to ~1e-4 (the rounding noise is comparable to that leakage).
    let f32_tone: Vec<f32> = tone().iter().map(|&x| x as f32).collect();
    check_t9(&Fbank96::new().compute(&f32_tone), 2e-4);
}

/// One row of SPEC T9's table.
struct T9Row {
    k: usize,
    l7: f64,
    l0: f64,
    c1: f64,
    energy: f64,
    onset: f64,
    voiced: f32,
    f0: Option<f64>,
}

fn check_t9(f: &ug_audio::Features, tol: f64) {
    assert_eq!(f.frames, 239);
    let silent = -23.02585093;
    let row = |k, l7, l0, c1, energy, onset, voiced, f0| T9Row { k, l7, l0, c1, energy, onset, voiced, f0 };
    let rows = [
        row(10, silent, silent, 0.0, silent, 0.0, 0.0, None),
        row(49, 1.65277506, 1.16996200, 31.71297546, -3.68887945, 17.93255228, 0.0, None),
        row(50, 7.53222451, -3.76680220, 72.66167093, -2.07944154, 0.30778095, 0.0, None),
        row(60, 7.53222451, -3.76680220, 72.66167093, -2.07944154, 0.0, 1.0, Some(200.0156021)),
        row(101, silent, silent, 0.0, silent, 0.0, 0.0, None),
    ];
    for T9Row { k, l7, l0, c1, energy, onset, voiced, f0 } in rows {
        let r = f.frame(k);
        let check = |name: &str, got: f32, want: f64, tol: f64| {
            assert!((f64::from(got) - want).abs() < tol, "frame {k} {name}: {got} vs {want}");
        };
        // Values are stored as f32: allow its rounding on top (72.66 has a spacing of 7.6e-6).
        let tol = tol + 8e-6;
        check("L_7", r[7], l7, tol);
        check("L_0", r[0], l0, tol);
        check("c1", r[layout::MFCC.start], c1, tol);
        check("log energy", r[layout::LOG_ENERGY], energy, tol);
        check("onset", r[layout::ONSET], onset, tol);
        assert_eq!(r[layout::VOICED], voiced, "frame {k} voicing");
        if let Some(f0) = f0 {
            check("ln f0", r[layout::LOG_F0], f0.ln(), 1e-6);
        }
    }
}

#[test]
fn t9_interpolation_positions() {
    let p = source_positions(239, 36);
    for (j, v) in p.iter().enumerate() {
        assert!((v - 6.8 * j as f64).abs() < 1e-9);
    }
    let q = source_positions(36, 18);
    assert!((q[1] - 2.0588235).abs() < 1e-6 && (q[2] - 4.1176470).abs() < 1e-6);
    // A ramp is reproduced exactly, including both ends.
    let ramp: Vec<f32> = (0..239).flat_map(|k| [k as f32, -(k as f32)]).collect();
    let out = interpolate_frames(&ramp, 239, 2, 36);
    for j in 0..36 {
        assert!((out[2 * j] - 6.8 * j as f32).abs() < 1e-4 && (out[2 * j + 1] + 6.8 * j as f32).abs() < 1e-4);
    }
}
