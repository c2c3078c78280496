//! Foot contact detection and foot targets for the IK post-processing (SPEC §8, steps 1–5).
//!
//! - Foot speeds v_f(t) = ‖G_f(t) − G_f(t−1)‖/h (height-normalised, v_f(0) = 0).
//! - The root trajectory is smoothed per axis with a Savitzky–Golay filter (window 41, order 2,
//!   "interp" edges: the polynomial fitted to the first or last 41 samples is evaluated there);
//!   clips shorter than the window are left as they are.
//! - Root acceleration from the smoothed root: rv(t) = (P(t) − P(t−1))/h (0 at t = 0),
//!   ra(t) = rv(t) − rv(t−1) (0 for t < 2), downward components set to 0, a(t) = ‖ra(t)‖.
//! - Contact: v_f(t)·exp(−1000·a(t)) < 0.003, so a strong root acceleration makes contact likelier.
//! - Targets: each run of contact frames is pinned to the run's mean position; non-contact frames
//!   within 5 frames of a contact frame blend towards it with α(x) = 2x³ − 3x² + 1 (weights
//!   0.740741, 0.5, 0.259259, 0.074074, 0 at distances 1…5).

use nalgebra::{DMatrix, DVector};

use crate::rotation::Vec3;

/// Contact threshold on the attenuated, height-normalised foot speed.
pub const THRESHOLD: f64 = 0.003;
/// Savitzky–Golay window.
pub const SAVGOL_WINDOW: usize = 41;
/// Frames blended on each side of a contact run.
pub const BLEND: usize = 5;

/// Weights `w[p][k]`: the value at position `p` of the degree-`order` least-squares polynomial
/// through samples `k = 0 … window−1`.
pub fn savgol_weights(window: usize, order: usize) -> Vec<Vec<f64>> {
    let c = (window as f64 - 1.0) / 2.0;
    let v = DMatrix::from_fn(window, order + 1, |k, j| ((k as f64 - c) / c.max(1.0)).powi(j as i32));
    let vt = v.transpose();
    let Some(inv) = (&vt * &v).try_inverse() else { return vec![vec![0.0; window]; window] };
    let proj = &v * inv * vt;
    (0..window).map(|p| proj.row(p).iter().copied().collect()).collect()
}

/// Savitzky–Golay smoothing with "interp" edges (unchanged when shorter than `window`).
pub fn savgol(x: &[f64], window: usize, order: usize) -> Vec<f64> {
    let n = x.len();
    if n < window || window < order + 2 {
        return x.to_vec();
    }
    let w = savgol_weights(window, order);
    let half = window / 2;
    (0..n)
        .map(|i| {
            let start = i.saturating_sub(half).min(n - window);
            let row = &w[i - start];
            let seg = DVector::from_row_slice(&x[start..start + window]);
            row.iter().zip(seg.iter()).map(|(a, b)| a * b).sum()
        })
        .collect()
}

/// The blend weight α(x) = 2x³ − 3x² + 1.
pub fn alpha(x: f64) -> f64 {
    2.0 * x.powi(3) - 3.0 * x.powi(2) + 1.0
}

/// The root trajectory smoothed per axis (SPEC §8 step 2).
pub fn smooth_root(root: &[Vec3]) -> Vec<Vec3> {
    let axis = |a: usize| savgol(&root.iter().map(|p| p[a]).collect::<Vec<_>>(), SAVGOL_WINDOW, 2);
    let (x, y, z) = (axis(0), axis(1), axis(2));
    (0..root.len()).map(|t| Vec3::new(x[t], y[t], z[t])).collect()
}

/// a(t): the norm of the smoothed root's acceleration (per frame², height-normalised), with
/// downward components ignored.
pub fn root_acceleration(smoothed_root: &[Vec3], height: f64) -> Vec<f64> {
    let n = smoothed_root.len();
    let rv: Vec<Vec3> = (0..n)
        .map(|t| if t == 0 { Vec3::zeros() } else { (smoothed_root[t] - smoothed_root[t - 1]) / height })
        .collect();
    (0..n)
        .map(|t| {
            if t < 2 {
                return 0.0;
            }
            let mut ra = rv[t] - rv[t - 1];
            ra.y = ra.y.max(0.0);
            ra.norm()
        })
        .collect()
}

/// Contact flags of one foot track given the root acceleration.
pub fn contacts(foot: &[Vec3], acceleration: &[f64], height: f64) -> Vec<bool> {
    (0..foot.len())
        .map(|t| {
            let v = if t == 0 { 0.0 } else { (foot[t] - foot[t - 1]).norm() / height };
            v * (-1000.0 * acceleration[t]).exp() < THRESHOLD
        })
        .collect()
}

/// Target positions of one foot track: contact runs pinned to their mean, neighbours blended.
pub fn foot_targets(foot: &[Vec3], contact: &[bool]) -> Vec<Vec3> {
    let n = foot.len();
    let mut target = foot.to_vec();
    let mut t = 0;
    while t < n {
        if !contact[t] {
            t += 1;
            continue;
        }
        let start = t;
        while t < n && contact[t] {
            t += 1;
        }
        let mean = foot[start..t].iter().fold(Vec3::zeros(), |a, p| a + p) / (t - start) as f64;
        target[start..t].iter_mut().for_each(|p| *p = mean);
    }
    let pinned = target.clone();
    for s in 0..n {
        if contact[s] {
            continue;
        }
        let left = (1..=BLEND).map(|d| s.checked_sub(d)).find_map(|l| l.filter(|&l| contact[l]));
        let right = (1..=BLEND).map(|d| s + d).find(|&r| r < n && contact[r]);
        let towards = |other: usize, d: usize| {
            let a = alpha((d + 1) as f64 / (BLEND + 1) as f64);
            foot[s] * (1.0 - a) + pinned[other] * a
        };
        target[s] = match (left, right) {
            (None, None) => foot[s],
            (Some(l), None) => towards(l, s - l),
            (None, Some(r)) => towards(r, r - s),
            (Some(l), Some(r)) => {
                let b = alpha((s - l + 1) as f64 / (r - l + 1) as f64);
                towards(r, r - s) * (1.0 - b) + towards(l, s - l) * b
            }
        };
    }
    target
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spec_t14_savgol_coefficients() {
        let w = savgol_weights(41, 2);
        assert!((w[20][20] - 0.05493259).abs() < 1e-8, "{}", w[20][20]);
        assert!((w[20][0] + 0.03233125).abs() < 1e-8, "{}", w[20][0]);
        assert!((w[20].iter().sum::<f64>() - 1.0).abs() < 1e-12);
        // A quadratic is reproduced exactly, edges included.
        let q: Vec<f64> = (0..100).map(|t| 0.5 * (t as f64).powi(2) - 3.0 * t as f64 + 2.0).collect();
        assert!(savgol(&q, 41, 2).iter().zip(&q).all(|(a, b)| (a - b).abs() < 1e-6));
        assert_eq!(savgol(&q[..30], 41, 2), q[..30].to_vec());
    }

    #[test]
    fn savgol_matches_scipy_interp_mode() {
        // scipy.signal.savgol_filter(x, 41, 2, mode="interp") of x = sin(0.1t) + 0.3 cos(0.37t).
        let x: Vec<f64> = (0..100).map(|t| (0.1 * t as f64).sin() + 0.3 * (0.37 * t as f64).cos()).collect();
        let y = savgol(&x, 41, 2);
        let want = [
            (0, 0.14319322907782148),
            (5, 0.5418015310953751),
            (20, 0.8328217938022203),
            (50, -0.9668171940386184),
            (80, 0.9741118329790734),
            (99, -0.7226927177968807),
        ];
        for (i, v) in want {
            assert!((y[i] - v).abs() < 1e-10, "{i}: {} vs {v}", y[i]);
        }
    }

    #[test]
    fn spec_t14_contact_thresholds() {
        let h = 180.0;
        let still = vec![0.0; 3];
        let track = |step: f64| -> Vec<Vec3> { (0..3).map(|t| Vec3::new(step * t as f64, 0.0, 0.0)).collect() };
        assert_eq!(contacts(&track(0.5), &still, h), vec![true, true, true]);
        assert_eq!(contacts(&track(0.6), &still, h), vec![true, false, false]);
        // ‖root acc‖ = 0.001 attenuates by e⁻¹: 0.6 cm becomes a contact.
        assert_eq!(contacts(&track(0.6), &[0.0, 0.001, 0.001], h), vec![true, true, true]);
    }

    #[test]
    fn spec_t14_blend_weights_and_targets() {
        let w: Vec<f64> = (1..=5).map(|d| alpha((d + 1) as f64 / 6.0)).collect();
        for (g, e) in w.iter().zip([0.740741, 0.5, 0.259259, 0.074074, 0.0]) {
            assert!((g - e).abs() < 1e-6, "{w:?}");
        }
        // Frames 0–4 in contact around x ≈ 1, then free motion: frame 5 is pulled 74% of the way.
        let foot: Vec<Vec3> =
            (0..12).map(|t| Vec3::new(if t < 5 { 1.0 + 0.01 * t as f64 } else { t as f64 }, 0.0, 0.0)).collect();
        let contact: Vec<bool> = (0..12).map(|t| t < 5).collect();
        let target = foot_targets(&foot, &contact);
        assert!(target[..5].iter().all(|p| (p.x - 1.02).abs() < 1e-12));
        assert!((target[5].x - (0.259259 * 5.0 + 0.740741 * 1.02)).abs() < 1e-5);
        assert_eq!(target[10], foot[10]);
    }

    #[test]
    fn root_acceleration_ignores_downward_motion() {
        let fall: Vec<Vec3> = (0..5).map(|t| Vec3::new(0.0, -((t * t) as f64), 0.0)).collect();
        assert!(root_acceleration(&fall, 1.0).iter().all(|&a| a == 0.0));
        let rise: Vec<Vec3> = (0..5).map(|t| Vec3::new(0.0, (t * t) as f64, 0.0)).collect();
        assert_eq!(root_acceleration(&rise, 1.0)[2..], [2.0, 2.0, 2.0]);
    }
}
