//! Beat Align Score (SPEC §9.7).
//!
//! Motion beats: the kinetic velocity k_t = mean_j ‖p_{t+1,j} − p_{t,j}‖ (T − 1 values), smoothed
//! with a Gaussian filter (σ = 5 frames, reflecting boundary, truncated at 4σ, as scipy's
//! `gaussian_filter1d`), and its strict local minima excluding the end points.
//!
//! Audio beats: the onsets of `ug_audio::onset` (31.25 frames per second at 16 kHz). The paper
//! protocol converts them to the 30 fps motion grid, b = onset·512/16000·30 (fractional); the
//! compat protocol compares the raw onset indices with motion frame indices (Q52).
//!
//! BA = (1/|B_a|) Σ_{b ∈ B_a} exp(−min_{m ∈ B_m} (m − b)² / (2σ²)) with σ² = 9 (0.1 s). A sequence
//! without motion beats scores 0; one without audio beats has no score.

use crate::{Positions, Protocol};

/// σ² of the score, in motion frames².
pub const SIGMA2: f64 = 9.0;
/// σ of the kinetic-velocity smoothing, in frames.
pub const SMOOTHING: f64 = 5.0;

/// scipy's `gaussian_filter1d(x, sigma, mode="reflect", truncate=4.0)`.
pub fn gaussian_filter(x: &[f64], sigma: f64) -> Vec<f64> {
    let n = x.len() as i64;
    if n == 0 {
        return Vec::new();
    }
    let radius = (4.0 * sigma + 0.5) as i64;
    let mut w: Vec<f64> = (-radius..=radius).map(|k| (-0.5 * (k * k) as f64 / (sigma * sigma)).exp()).collect();
    let s: f64 = w.iter().sum();
    w.iter_mut().for_each(|v| *v /= s);
    // "reflect": (d c b a | a b c d | d c b a), repeated with period 2n.
    let index = |i: i64| -> usize {
        let m = i.rem_euclid(2 * n);
        (if m < n { m } else { 2 * n - 1 - m }) as usize
    };
    (0..n).map(|i| (-radius..=radius).zip(&w).map(|(k, wk)| wk * x[index(i + k)]).sum()).collect()
}

/// The kinetic velocity k_t = mean_j ‖p_{t+1,j} − p_{t,j}‖.
pub fn kinetic_velocity(p: &Positions) -> Vec<f64> {
    let (t, j) = (p.frames(), p.joints());
    (0..t.saturating_sub(1))
        .map(|s| {
            (0..j)
                .map(|joint| {
                    let (a, b) = (p.at(s + 1, joint), p.at(s, joint));
                    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
                })
                .sum::<f64>()
                / j.max(1) as f64
        })
        .collect()
}

/// Strict local minima, end points excluded.
pub fn local_minima(x: &[f64]) -> Vec<usize> {
    (1..x.len().saturating_sub(1)).filter(|&i| x[i] < x[i - 1] && x[i] < x[i + 1]).collect()
}

/// The motion beats of a sequence (frame indices).
pub fn motion_beats(p: &Positions) -> Vec<usize> {
    local_minima(&gaussian_filter(&kinetic_velocity(p), SMOOTHING))
}

/// Audio onset frames (hop 512 at 16 kHz) on the scale the protocol compares with motion frames.
pub fn audio_beats(onset_frames: &[usize], protocol: Protocol) -> Vec<f64> {
    let scale = match protocol {
        Protocol::Paper => ug_audio::onset::HOP as f64 / 16_000.0 * 30.0,
        Protocol::Compat => 1.0,
    };
    onset_frames.iter().map(|&f| f as f64 * scale).collect()
}

/// The Beat Align Score of audio beats against motion beats (`None` without audio beats).
pub fn beat_align(audio: &[f64], motion: &[usize]) -> Option<f64> {
    if audio.is_empty() {
        return None;
    }
    if motion.is_empty() {
        return Some(0.0);
    }
    let total: f64 = audio
        .iter()
        .map(|&b| {
            let d2 = motion.iter().map(|&m| (m as f64 - b).powi(2)).fold(f64::INFINITY, f64::min);
            (-d2 / (2.0 * SIGMA2)).exp()
        })
        .sum();
    Some(total / audio.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spec_t12_value() {
        let audio = audio_beats(&[], Protocol::Paper);
        assert!(audio.is_empty());
        // Onsets at 0.5, 1.0, 1.5 s are motion frames 15, 30, 45.
        let ba = beat_align(&[15.0, 30.0, 45.0], &[14, 31, 44]).unwrap();
        assert!((ba - (-1.0f64 / 18.0).exp()).abs() < 1e-12);
        assert!((ba - 0.94595947).abs() < 1e-8);
        assert_eq!(beat_align(&[15.0], &[15]), Some(1.0));
        assert_eq!(beat_align(&[15.0], &[]), Some(0.0));
        assert_eq!(beat_align(&[], &[3]), None);
    }

    #[test]
    fn shifting_the_beats_lowers_the_score_as_a_gaussian() {
        let audio: Vec<f64> = (1..10).map(|k| 40.0 * k as f64).collect();
        for shift in 0..=8usize {
            let motion: Vec<usize> = audio.iter().map(|&b| b as usize + shift).collect();
            let want = (-((shift * shift) as f64) / 18.0).exp();
            assert!((beat_align(&audio, &motion).unwrap() - want).abs() < 1e-12, "shift {shift}");
        }
    }

    #[test]
    fn onsets_convert_to_motion_frames() {
        // 31.25 onset frames per second: frame 125 is 4 s, motion frame 120.
        assert!((audio_beats(&[125], Protocol::Paper)[0] - 120.0).abs() < 1e-12);
        assert_eq!(audio_beats(&[125], Protocol::Compat)[0], 125.0);
    }

    #[test]
    fn filter_preserves_constants_and_mass() {
        let c = gaussian_filter(&[2.0; 7], 5.0);
        assert!(c.iter().all(|v| (v - 2.0).abs() < 1e-12));
        let impulse: Vec<f64> = (0..101).map(|i| if i == 50 { 1.0 } else { 0.0 }).collect();
        let f = gaussian_filter(&impulse, 5.0);
        assert!((f.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(local_minima(&f).is_empty());
    }

    #[test]
    fn beats_of_a_periodic_stroke_are_its_stops() {
        // A hand oscillating with a 1 s period stops twice a second, at t = 0.25 + k/2 s.
        let data: Vec<f64> =
            (0..300).flat_map(|t| [20.0 * (std::f64::consts::TAU * t as f64 / 30.0).sin(), 0.0, 0.0]).collect();
        let p = Positions::new(30.0, vec!["hand".into()], data);
        let beats = motion_beats(&p);
        assert!(beats.len() >= 18, "{beats:?}");
        for b in &beats[1..beats.len() - 1] {
            let phase = (*b as f64 + 0.5 - 7.5).rem_euclid(15.0);
            assert!(phase.min(15.0 - phase) <= 1.0, "{beats:?}");
        }
    }
}
