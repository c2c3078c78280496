//! Per-channel normalisation statistics of the retargeting input (SPEC §2.7).

/// Window length and stride of the statistics (and of retargeting training), in motion frames.
pub const WINDOW: usize = 64;
/// Stride between windows.
pub const STRIDE: usize = 32;

/// Mean and standard deviation per channel.
#[derive(Clone, Debug, PartialEq)]
pub struct NormStats {
    /// Mean μ.
    pub mean: Vec<f32>,
    /// Standard deviation σ (square root of the unbiased variance; below 1e-5 it is replaced by 1).
    pub std: Vec<f32>,
}

/// The start frames of the windows of a take of `frames` frames: ⌊T/32⌋ − 1 windows at 32·i.
pub fn window_starts(frames: usize) -> Vec<usize> {
    (0..(frames / STRIDE).saturating_sub(1)).map(|i| i * STRIDE).collect()
}

/// Running per-channel moments over window frames, mergeable across takes (Chan et al.'s
/// parallel update), so statistics need not keep every take in memory.
#[derive(Clone, Debug, PartialEq)]
pub struct Moments {
    count: f64,
    mean: Vec<f64>,
    m2: Vec<f64>,
}

impl Moments {
    /// No frames yet.
    pub fn new(channels: usize) -> Moments {
        Moments { count: 0.0, mean: vec![0.0; channels], m2: vec![0.0; channels] }
    }

    /// The moments of every frame of every window of one take (`frames × channels`). Frames in
    /// two overlapping windows count twice, as training sees them twice. A take too short for a
    /// window contributes all its frames once, so that every take counts.
    pub fn of_take(take: &[f32], channels: usize) -> Moments {
        let frames = take.len() / channels.max(1);
        let starts = window_starts(frames);
        let ranges: Vec<std::ops::Range<usize>> = if starts.is_empty() {
            std::iter::once(0..frames).collect()
        } else {
            starts.into_iter().map(|s| s..s + WINDOW).collect()
        };
        let mut m = Moments::new(channels);
        let count: usize = ranges.iter().map(|r| r.len()).sum();
        if count == 0 {
            return m;
        }
        for r in &ranges {
            for f in r.clone() {
                for (c, mean) in m.mean.iter_mut().enumerate() {
                    *mean += f64::from(take[f * channels + c]);
                }
            }
        }
        m.mean.iter_mut().for_each(|x| *x /= count as f64);
        for r in &ranges {
            for f in r.clone() {
                for (c, m2) in m.m2.iter_mut().enumerate() {
                    *m2 += (f64::from(take[f * channels + c]) - m.mean[c]).powi(2);
                }
            }
        }
        m.count = count as f64;
        m
    }

    /// Adds another set of moments.
    pub fn merge(&mut self, other: &Moments) {
        if other.count == 0.0 {
            return;
        }
        let total = self.count + other.count;
        for c in 0..self.mean.len() {
            let delta = other.mean[c] - self.mean[c];
            self.m2[c] += other.m2[c] + delta * delta * self.count * other.count / total;
            self.mean[c] += delta * other.count / total;
        }
        self.count = total;
    }

    /// Mean and unbiased standard deviation (σ < 1e-5 becomes 1).
    pub fn finish(&self) -> NormStats {
        let denom = (self.count - 1.0).max(1.0);
        let std = self.m2.iter().map(|m2| (m2 / denom).sqrt()).map(|s| if s < 1e-5 { 1.0 } else { s as f32 }).collect();
        NormStats { mean: self.mean.iter().map(|m| *m as f32).collect(), std }
    }
}

/// Statistics over the windows of the given takes (each `frames × channels`, row-major).
pub fn compute_stats(takes: &[&[f32]], channels: usize) -> NormStats {
    let mut m = Moments::new(channels);
    for take in takes {
        m.merge(&Moments::of_take(take, channels));
    }
    m.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_counts_follow_spec() {
        assert_eq!(window_starts(2065).len(), 2065 / 32 - 1);
        assert_eq!(window_starts(63), Vec::<usize>::new());
        assert_eq!(window_starts(96), vec![0, 32]);
    }

    #[test]
    fn unbiased_std_and_constant_channels() {
        // One take of 64 frames: channel 0 = frame index, channel 1 constant.
        let take: Vec<f32> = (0..64).flat_map(|f| [f as f32, 3.0]).collect();
        let s = compute_stats(&[&take], 2);
        assert!((s.mean[0] - 31.5).abs() < 1e-6);
        let expected = ((0..64).map(|f| (f as f64 - 31.5).powi(2)).sum::<f64>() / 63.0).sqrt();
        assert!((f64::from(s.std[0]) - expected).abs() < 1e-4);
        assert_eq!((s.mean[1], s.std[1]), (3.0, 1.0));
    }

    #[test]
    fn merged_moments_equal_pooled_two_pass_statistics() {
        let a: Vec<f32> = (0..130).map(|i| ((i * 37) % 101) as f32 * 0.1).collect();
        let b: Vec<f32> = (0..200).map(|i| ((i * 53) % 97) as f32 * -0.3 + 5.0).collect();
        let merged = compute_stats(&[&a, &b], 1);
        // Pool the window frames of both takes and compute directly.
        let mut pooled = Vec::new();
        for take in [&a, &b] {
            for s in window_starts(take.len()) {
                pooled.extend_from_slice(&take[s..s + WINDOW]);
            }
        }
        let mean = pooled.iter().map(|x| f64::from(*x)).sum::<f64>() / pooled.len() as f64;
        let var = pooled.iter().map(|x| (f64::from(*x) - mean).powi(2)).sum::<f64>() / (pooled.len() - 1) as f64;
        assert!((f64::from(merged.mean[0]) - mean).abs() < 1e-5);
        assert!((f64::from(merged.std[0]) - var.sqrt()).abs() < 1e-5);
    }
}
