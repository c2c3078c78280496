//! Average jerk and average acceleration (SPEC §9.5, the GENEA numerical evaluations).
//!
//! Per joint j: AJ_j = mean_t ‖Δ³p_{t,j}‖ · fps³ and AA_j = mean_t ‖Δ²p_{t,j}‖ · fps², averaged
//! over joints for each sequence. `fps` is the scaling factor: the paper protocol uses the data's
//! 30 fps, the compat protocol the GENEA-2020 factor of 20 (Q49) that the published Table 3 used.
//! Values are in cm/s³ and cm/s² at that rate.

use crate::Positions;

/// Mean over joints and frames of ‖Δⁿp‖ · fpsⁿ (NaN when the sequence has n frames or fewer).
pub fn mean_difference_norm(p: &Positions, order: usize, fps: f64) -> f64 {
    let (t, j) = (p.frames(), p.joints());
    if t <= order || j == 0 {
        return f64::NAN;
    }
    // Binomial coefficients of the n-th forward difference.
    let mut coef = vec![1.0f64];
    for _ in 0..order {
        let mut next = vec![0.0; coef.len() + 1];
        for (i, c) in coef.iter().enumerate() {
            next[i + 1] += c;
            next[i] -= c;
        }
        coef = next;
    }
    let mut total = 0.0;
    for joint in 0..j {
        for s in 0..t - order {
            let mut d = [0.0; 3];
            for (k, c) in coef.iter().enumerate() {
                let q = p.at(s + k, joint);
                (0..3).for_each(|a| d[a] += c * q[a]);
            }
            total += (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        }
    }
    total / ((t - order) * j) as f64 * fps.powi(order as i32)
}

/// Average jerk of a sequence (mean over joints of mean_t ‖Δ³p‖ · fps³).
pub fn average_jerk(p: &Positions, fps: f64) -> f64 {
    mean_difference_norm(p, 3, fps)
}

/// Average acceleration of a sequence (mean over joints of mean_t ‖Δ²p‖ · fps²).
pub fn average_acceleration(p: &Positions, fps: f64) -> f64 {
    mean_difference_norm(p, 2, fps)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spec_t12_cubic() {
        let data = (0..10).flat_map(|t| [(t * t * t) as f64, 0.0, 0.0]).collect();
        let p = Positions::new(30.0, vec!["j".into()], data);
        assert!((average_jerk(&p, 30.0) - 162_000.0).abs() < 1e-6);
        assert!((average_jerk(&p, 20.0) - 48_000.0).abs() < 1e-6);
        assert!((average_acceleration(&p, 30.0) - 24_300.0).abs() < 1e-6);
        assert!((average_acceleration(&p, 20.0) - 10_800.0).abs() < 1e-6);
    }

    #[test]
    fn a_sine_has_the_analytic_derivatives_and_constant_motion_has_none() {
        // x = A sin(ωt): the second difference is −4 sin²(ω/2) x, so its mean norm follows.
        let (a, w) = (10.0, 0.05);
        let data: Vec<f64> = (0..2000).flat_map(|t| [a * (w * t as f64).sin(), 0.0, 0.0]).collect();
        let p = Positions::new(30.0, vec!["j".into()], data);
        let k = 4.0 * (w / 2.0).sin().powi(2);
        let mean_abs_sin = 2.0 / std::f64::consts::PI;
        let want = k * a * mean_abs_sin * 900.0;
        assert!((average_acceleration(&p, 30.0) - want).abs() < 0.01 * want);
        let still = Positions::new(30.0, vec!["j".into()], [1.0, 2.0, 3.0].repeat(10));
        assert_eq!(average_jerk(&still, 30.0), 0.0);
    }
}
