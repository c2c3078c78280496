//! Hellinger distance between joint-speed histograms (SPEC §9.6).
//!
//! Speeds v_{t,j} = fps·‖p_{t+1,j} − p_{t,j}‖ (cm/s) are counted in 1180 bins of width 0.05 on
//! [0, 59] (edges 0, 0.05, …, 59, the last bin closed); faster speeds are not counted (Q53).
//! Histograms are summed over sequences. H(P, Q) = √(1 − Σ_b √(p̂_b q̂_b)) with p̂ = P/ΣP.
//!
//! - paper: fps 30, the summed counts of the two wrists (LeftHand and RightHand), normalised.
//! - compat: fps 20 (Q49); the first two joints dropped (Q54); the curve is
//!   (column −2 + column −5) / (sum of all columns), bin by bin (0 where a bin is empty), then
//!   normalised — the reference's columns, RightHand and RightShoulder in the 33-joint layout (Q53).

use crate::{Positions, Protocol};

/// Number of bins.
pub const BINS: usize = 1180;
/// Bin width in cm/s.
pub const WIDTH: f64 = 0.05;
/// Upper edge in cm/s.
pub const TOP: f64 = 59.0;

/// The bin of a speed, or `None` outside [0, 59] (numpy's histogram rule: half-open bins, the
/// last one closed).
pub fn bin_of(v: f64) -> Option<usize> {
    if !(0.0..=TOP).contains(&v) {
        return None;
    }
    let edge = |b: usize| b as f64 * WIDTH;
    let mut b = ((v / WIDTH) as usize).min(BINS - 1);
    while b > 0 && v < edge(b) {
        b -= 1;
    }
    while b + 1 < BINS && v >= edge(b + 1) {
        b += 1;
    }
    Some(b)
}

/// Per-joint speed histograms of a sequence: `joints × BINS` counts.
pub fn joint_histograms(p: &Positions, fps: f64) -> Vec<Vec<f64>> {
    let (t, j) = (p.frames(), p.joints());
    let mut h = vec![vec![0.0; BINS]; j];
    for s in 0..t.saturating_sub(1) {
        for (joint, hist) in h.iter_mut().enumerate() {
            let (a, b) = (p.at(s + 1, joint), p.at(s, joint));
            let v = fps * ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
            if let Some(k) = bin_of(v) {
                hist[k] += 1.0;
            }
        }
    }
    h
}

/// The two wrist joints (LeftHand and RightHand, else LeftWrist and RightWrist).
pub fn wrists(p: &Positions) -> Option<[usize; 2]> {
    [("LeftHand", "RightHand"), ("LeftWrist", "RightWrist"), ("l_wrist", "r_wrist")]
        .iter()
        .find_map(|(l, r)| Some([p.find(l)?, p.find(r)?]))
}

/// The un-normalised curve of one sequence that the protocol compares.
pub fn curve(p: &Positions, protocol: Protocol) -> Result<Vec<f64>, crate::EvalError> {
    let h = joint_histograms(p, protocol.speed_fps());
    match protocol {
        Protocol::Paper => {
            let [l, r] = wrists(p).ok_or_else(|| {
                crate::EvalError::Input(
                    "no LeftHand/RightHand (or LeftWrist/RightWrist) joints for the histogram".into(),
                )
            })?;
            Ok((0..BINS).map(|b| h[l][b] + h[r][b]).collect())
        }
        Protocol::Compat => compat_curve(&h),
    }
}

/// The compat curve of a per-joint histogram table (`joints × BINS`).
pub fn compat_curve(h: &[Vec<f64>]) -> Result<Vec<f64>, crate::EvalError> {
    let kept = &h[2.min(h.len())..];
    if kept.len() < 5 {
        return Err(crate::EvalError::Input("the compat histogram needs at least 7 joints".into()));
    }
    let (a, c) = (&kept[kept.len() - 2], &kept[kept.len() - 5]);
    Ok((0..BINS)
        .map(|b| {
            let total: f64 = kept.iter().map(|k| k[b]).sum();
            if total > 0.0 { (a[b] + c[b]) / total } else { 0.0 }
        })
        .collect())
}

/// Normalises to sum 1 (all zeros stay zeros).
pub fn normalised(h: &[f64]) -> Vec<f64> {
    let s: f64 = h.iter().sum();
    h.iter().map(|v| if s > 0.0 { v / s } else { 0.0 }).collect()
}

/// The Hellinger distance of two histograms (normalised here).
pub fn hellinger(p: &[f64], q: &[f64]) -> f64 {
    let (p, q) = (normalised(p), normalised(q));
    let bc: f64 = p.iter().zip(&q).map(|(a, b)| (a * b).sqrt()).sum();
    (1.0 - bc).max(0.0).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spec_t12_value_and_identity() {
        assert!((hellinger(&[1.0, 2.0, 3.0, 4.0], &[4.0, 3.0, 2.0, 1.0]) - 0.33181629).abs() < 1e-8);
        assert_eq!(hellinger(&[1.0, 2.0], &[2.0, 4.0]), 0.0);
        assert!((hellinger(&[1.0, 0.0], &[0.0, 1.0]) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn bins_follow_numpy() {
        assert_eq!(bin_of(0.0), Some(0));
        assert_eq!(bin_of(0.05), Some(1));
        assert_eq!(bin_of(0.1), Some(2));
        assert_eq!(bin_of(59.0), Some(BINS - 1));
        assert_eq!(bin_of(58.97), Some(BINS - 1));
        assert_eq!(bin_of(59.0001), None);
    }

    #[test]
    fn constant_speed_fills_one_bin() {
        // A wrist moving 0.1025 cm per frame: 3.075 cm/s at 30 fps, bin 61.
        let names: Vec<String> = ["Hips", "LeftHand", "RightHand"].map(String::from).to_vec();
        let data = (0..11).flat_map(|t| [0.0, 0.0, 0.0, 0.1025 * t as f64, 0.0, 0.0, 0.0, 0.0, 0.0]).collect();
        let p = Positions::new(30.0, names, data);
        let c = curve(&p, Protocol::Paper).unwrap();
        assert_eq!(c[61], 10.0);
        assert_eq!(c[0], 10.0); // the still right hand
        assert_eq!(c.iter().sum::<f64>(), 20.0);
    }
}
