//! How well a generated motion's hand speed follows a known true hand speed: the measure of the
//! synthetic corpus, whose rules start an arm stroke at every audio onset, so that the true hand
//! speed of any speech is a train of stroke-shaped peaks following its onsets. Used on
//! generated motion for speech whose true gestures the rules give.

/// Summed speed (cm/s) of joints `hands` per frame of `p` (the last frame repeats the one before).
pub fn hand_speed(p: &crate::Positions, hands: &[usize]) -> Vec<f64> {
    let mut speed: Vec<f64> = (1..p.frames())
        .map(|t| {
            hands
                .iter()
                .map(|&h| {
                    let (a, b) = (p.at(t - 1, h), p.at(t, h));
                    ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt() * p.fps
                })
                .sum()
        })
        .collect();
    speed.push(speed.last().copied().unwrap_or(0.0));
    speed
}

/// Pearson correlation of `a` and `b` shifted by `lag` frames (b later), over their overlap
/// (0 where either is constant).
pub fn correlation(a: &[f64], b: &[f64], lag: isize) -> f64 {
    let pairs: Vec<(f64, f64)> = (0..a.len())
        .filter_map(|i| {
            let j = i as isize + lag;
            (j >= 0 && (j as usize) < b.len()).then(|| (a[i], b[j as usize]))
        })
        .collect();
    let n = pairs.len().max(1) as f64;
    let (ma, mb) = (pairs.iter().map(|p| p.0).sum::<f64>() / n, pairs.iter().map(|p| p.1).sum::<f64>() / n);
    let cov: f64 = pairs.iter().map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = pairs.iter().map(|(x, _)| (x - ma).powi(2)).sum();
    let vb: f64 = pairs.iter().map(|(_, y)| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt().max(1e-12)
}

/// How well the hand speed `generated` follows the true hand speed `truth` (both at 30 fps):
/// the best correlation over lags of up to ±0.2 s.
pub fn onset_following(generated: &[f64], truth: &[f64]) -> f64 {
    (-6..=6).map(|lag| correlation(truth, generated, lag)).fold(f64::NEG_INFINITY, f64::max)
}

/// The fraction of the generated motion's hand-speed peaks that land on a true stroke peak
/// (within 0.1 s). Generated peaks: local maxima of the 3-frame moving average above its upper
/// quartile; true peaks: local maxima above a quarter of the true maximum.
pub fn peak_precision(generated: &[f64], truth: &[f64]) -> f64 {
    if generated.len() < 3 || truth.len() < 3 {
        return 0.0;
    }
    let smooth: Vec<f64> = (0..generated.len())
        .map(|i| {
            let (lo, hi) = (i.saturating_sub(1), (i + 2).min(generated.len()));
            generated[lo..hi].iter().sum::<f64>() / (hi - lo) as f64
        })
        .collect();
    let peaks = |s: &[f64], floor: f64| -> Vec<usize> {
        (1..s.len() - 1).filter(|&i| s[i] > s[i - 1] && s[i] >= s[i + 1] && s[i] > floor).collect()
    };
    let quartile = {
        let mut g = smooth.clone();
        g.sort_by(f64::total_cmp);
        g[g.len() * 3 / 4]
    };
    let top = truth.iter().copied().fold(0.0, f64::max);
    let (t, g) = (peaks(truth, 0.25 * top), peaks(&smooth, quartile));
    let hits = g.iter().filter(|&&j| t.iter().any(|&i| i.abs_diff(j) <= 3)).count();
    hits as f64 / g.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn strokes(n: usize, at: &[usize]) -> Vec<f64> {
        (0..n).map(|i| at.iter().map(|&a| (-((i as f64 - a as f64) / 3.0).powi(2)).exp()).sum()).collect()
    }

    #[test]
    fn a_delayed_copy_follows_and_misplaced_strokes_do_not() {
        let truth = strokes(300, &[20, 70, 130, 180, 250]);
        let late = strokes(300, &[24, 74, 134, 184, 254]);
        let near = strokes(300, &[22, 72, 132, 182, 252]);
        let elsewhere = strokes(300, &[45, 100, 155, 215, 280]);
        assert!((correlation(&truth, &truth, 0) - 1.0).abs() < 1e-12);
        assert!(onset_following(&late, &truth) > 0.99, "4 frames late is within the lags");
        assert!(onset_following(&elsewhere, &truth) < 0.2, "{}", onset_following(&elsewhere, &truth));
        assert_eq!((peak_precision(&near, &truth), peak_precision(&elsewhere, &truth)), (1.0, 0.0));
        let scaled: Vec<f64> = late.iter().map(|v| 3.0 * v + 1.0).collect();
        assert!((onset_following(&scaled, &truth) - onset_following(&late, &truth)).abs() < 1e-9);
    }

    #[test]
    fn hand_speed_is_the_summed_joint_speed() {
        // Joint 0 moves 1 cm per frame along x, joint 1 stands still, joint 2 moves 2 cm along y.
        let data: Vec<f64> =
            (0..4).flat_map(|t| [t as f64, 0.0, 0.0, 5.0, 5.0, 5.0, 0.0, 2.0 * t as f64, 0.0]).collect();
        let p = crate::Positions::new(30.0, vec!["a".into(), "b".into(), "c".into()], data);
        assert_eq!(hand_speed(&p, &[0, 1]), vec![30.0; 4]);
        assert_eq!(hand_speed(&p, &[0, 2]), vec![90.0; 4]);
    }
}
