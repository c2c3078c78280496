//! Kinetic features and diversity (SPEC §9.4, as in Bailando).
//!
//! Per joint, with Δt = 1/30 s and the frame-0 root position subtracted (which velocities
//! ignore):
//! - horizontal kinetic energy: (1/(T−1)) Σ_{i=1}^{T−1} ‖v̄_i,xz‖²;
//! - vertical kinetic energy: (1/(T−1)) Σ v̄_i,y²;
//! - energy expenditure: (1/(T−1)) Σ ‖ā_i‖;
//!
//! where v̄_i averages (p_{i+k} − p_{i+k−1})/Δt over k = −2…2 (terms inside the sequence) and ā_i
//! averages (v2 − v1)/Δt with v2 = (p_{i+k+1} − p_{i+k})/Δt over k = −2…2. The paper's
//! v1 = (p_{i+k} − p_{i+k−1})/Δt; the reference computes v1 = p_{i+k} − p_{i+k−1}/Δt, an
//! operator-precedence bug (Q51) kept only by [`Protocol::Compat`].
//!
//! Diversity is the mean pairwise Euclidean distance between the sequences' feature vectors after
//! standardising every dimension with the ground truth's mean and population standard deviation
//! (+1e-10).

use crate::{Positions, Protocol};

const DT: f64 = 1.0 / 30.0;
const WINDOW: i64 = 2;

/// The 3·J kinetic features `[horizontal, vertical, expenditure]` per joint (NaN for fewer than
/// 3 frames).
pub fn kinetic_features(p: &Positions, protocol: Protocol) -> Vec<f64> {
    let (t, j) = (p.frames() as i64, p.joints());
    let mut out = Vec::with_capacity(3 * j);
    if t < 3 {
        return vec![f64::NAN; 3 * j];
    }
    let root = p.at(0, 0);
    let pos = |i: i64, joint: usize| -> [f64; 3] {
        let q = p.at(i as usize, joint);
        [q[0] - root[0], q[1] - root[1], q[2] - root[2]]
    };
    for joint in 0..j {
        let (mut h, mut v, mut e) = (0.0, 0.0, 0.0);
        for i in 1..t {
            let mut vel = [0.0; 3];
            let mut n = 0.0;
            for k in -WINDOW..=WINDOW {
                if i + k - 1 < 0 || i + k > t - 1 {
                    continue;
                }
                let (a, b) = (pos(i + k, joint), pos(i + k - 1, joint));
                (0..3).for_each(|c| vel[c] += a[c] - b[c]);
                n += 1.0;
            }
            let vel = vel.map(|x| x / (n * DT));
            h += vel[0] * vel[0] + vel[2] * vel[2];
            v += vel[1] * vel[1];
            let mut acc = [0.0; 3];
            let mut m = 0.0;
            for k in -WINDOW..=WINDOW {
                if i + k - 1 < 0 || i + k + 1 > t - 1 {
                    continue;
                }
                let (next, cur, prev) = (pos(i + k + 1, joint), pos(i + k, joint), pos(i + k - 1, joint));
                for c in 0..3 {
                    let v2 = (next[c] - cur[c]) / DT;
                    let v1 = match protocol {
                        Protocol::Paper => (cur[c] - prev[c]) / DT,
                        Protocol::Compat => cur[c] - prev[c] / DT,
                    };
                    acc[c] += (v2 - v1) / DT;
                }
                m += 1.0;
            }
            if m > 0.0 {
                e += (acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2]).sqrt() / m;
            }
        }
        let d = (t - 1) as f64;
        out.extend([h / d, v / d, e / d]);
    }
    out
}

/// Per-dimension mean and population standard deviation (+1e-10) of feature vectors.
pub fn normaliser(features: &[Vec<f64>]) -> (Vec<f64>, Vec<f64>) {
    let d = features.first().map_or(0, Vec::len);
    let n = features.len() as f64;
    let mean: Vec<f64> = (0..d).map(|k| features.iter().map(|f| f[k]).sum::<f64>() / n).collect();
    let std: Vec<f64> =
        (0..d).map(|k| (features.iter().map(|f| (f[k] - mean[k]).powi(2)).sum::<f64>() / n).sqrt() + 1e-10).collect();
    (mean, std)
}

/// Diversity: the mean pairwise distance of `features` standardised with `(mean, std)` (from the
/// ground truth); NaN for fewer than two sequences.
pub fn diversity(features: &[Vec<f64>], norm: (&[f64], &[f64])) -> f64 {
    let ids: Vec<usize> = (0..features.len()).collect();
    diversity_of_draw(features, &ids, norm)
}

/// Diversity of a bootstrap draw: `ids[i]` is the original sequence of `features[i]`; pairs of
/// copies of the same sequence are left out (their distance 0 would only measure the draw).
pub fn diversity_of_draw(features: &[Vec<f64>], ids: &[usize], (mean, std): (&[f64], &[f64])) -> f64 {
    let z: Vec<Vec<f64>> =
        features.iter().map(|f| f.iter().enumerate().map(|(k, v)| (v - mean[k]) / std[k]).collect()).collect();
    let (mut total, mut pairs) = (0.0, 0usize);
    for i in 0..z.len() {
        for j in i + 1..z.len() {
            if ids[i] != ids[j] {
                total += z[i].iter().zip(&z[j]).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt();
                pairs += 1;
            }
        }
    }
    if pairs == 0 { f64::NAN } else { total / pairs as f64 }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec_toy() -> Positions {
        let data = (0..8)
            .flat_map(|t| {
                let t = t as f64;
                [t, 0.5 * t * t, 0.0, t.sin(), 1.0, t.cos()]
            })
            .collect();
        Positions::new(30.0, vec!["a".into(), "b".into()], data)
    }

    #[test]
    fn spec_t12_features_in_both_protocols() {
        let paper = [900.0, 12889.285714, 900.0, 188.970826, 0.0, 438.823058];
        let compat = [900.0, 12889.285714, 8930.184422, 188.970826, 0.0, 870.342646];
        for (protocol, want) in [(Protocol::Paper, paper), (Protocol::Compat, compat)] {
            let got = kinetic_features(&spec_toy(), protocol);
            for (g, w) in got.iter().zip(want) {
                assert!((g - w).abs() <= 1e-6 * w.abs().max(1.0), "{protocol:?}: {got:?}");
            }
        }
    }

    #[test]
    fn a_slow_sine_has_the_analytic_kinetic_energy() {
        // x = A sin(ωt) with t in seconds: mean v² = (Aω)²/2 horizontally, mean |a| = (2/π)Aω².
        // Averaging 5 frame differences scales the velocity by sin(5ωΔt/2) / (5 sin(ωΔt/2)).
        let (a, w) = (10.0, 2.0);
        let data = (0..3000).flat_map(|i| [0.0, 0.0, 0.0, a * (w * i as f64 / 30.0).sin(), 0.0, 0.0]).collect();
        let p = Positions::new(30.0, vec!["root".into(), "hand".into()], data);
        let f = kinetic_features(&p, Protocol::Paper);
        let h = w / 60.0;
        let energy = (a * w).powi(2) / 2.0 * ((5.0 * h).sin() / (5.0 * h.sin())).powi(2);
        assert!((f[3] - energy).abs() < 0.005 * energy, "{f:?}");
        assert_eq!(f[4], 0.0);
        let expenditure = 2.0 / std::f64::consts::PI * a * w * w;
        assert!((f[5] - expenditure).abs() < 0.01 * expenditure, "{f:?}");
    }

    #[test]
    fn diversity_of_known_points() {
        // Three points on a line at 0, 1, 3 with unit normaliser: distances 1, 3, 2.
        let f = vec![vec![0.0], vec![1.0], vec![3.0]];
        assert!((diversity(&f, (&[0.0], &[1.0])) - 2.0).abs() < 1e-12);
        let (mean, std) = normaliser(&f);
        assert!((mean[0] - 4.0 / 3.0).abs() < 1e-12);
        assert!((diversity(&f, (&mean, &std)) - 2.0 / (std[0])).abs() < 1e-9);
    }
}
