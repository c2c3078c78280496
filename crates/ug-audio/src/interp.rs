//! Linear interpolation of feature sequences along time.

/// Resamples `frames × dims` row-major features to `target` frames by linear interpolation with
/// "align corners": output frame j reads source position j·(F − 1)/(target − 1), so the first
/// and last frames are kept exactly (239 → 36 reads positions 0, 6.8, 13.6, …).
pub fn interpolate_frames(data: &[f32], frames: usize, dims: usize, target: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(target * dims);
    if frames == 0 || dims == 0 {
        out.resize(target * dims, 0.0);
        return out;
    }
    for j in 0..target {
        let pos = if target > 1 { j as f64 * (frames - 1) as f64 / (target - 1) as f64 } else { 0.0 };
        let i0 = (pos.floor() as usize).min(frames - 1);
        let i1 = (i0 + 1).min(frames - 1);
        let w = (pos - i0 as f64) as f32;
        let (a, b) = (&data[i0 * dims..(i0 + 1) * dims], &data[i1 * dims..(i1 + 1) * dims]);
        out.extend(a.iter().zip(b).map(|(x, y)| x + (y - x) * w));
    }
    out
}

/// Resamples `frames × dims` row-major features to `target` frames by averaging: output frame j
/// is the mean of the source frames within half an output frame period, (F / target) / 2, of
/// the position [`interpolate_frames`] reads, j·(F − 1)/(target − 1). The time alignment is the
/// same, but every source frame contributes instead of the two next to each position, so a
/// short event between two output frames is not lost (an anti-aliasing filter for downsampling).
pub fn pool_frames(data: &[f32], frames: usize, dims: usize, target: usize) -> Vec<f32> {
    if frames <= target {
        return interpolate_frames(data, frames, dims, target);
    }
    let half = frames as f64 / target as f64 / 2.0;
    let mut out = Vec::with_capacity(target * dims);
    for pos in source_positions(frames, target) {
        let lo = (pos - half).ceil().max(0.0) as usize;
        let hi = ((pos + half).floor() as usize).min(frames - 1);
        let mut acc = vec![0.0f64; dims];
        for row in data[lo * dims..(hi + 1) * dims].chunks_exact(dims) {
            acc.iter_mut().zip(row).for_each(|(a, v)| *a += f64::from(*v));
        }
        let n = (hi + 1 - lo) as f64;
        out.extend(acc.iter().map(|a| (a / n) as f32));
    }
    out
}

/// The source positions [`interpolate_frames`] reads.
pub fn source_positions(frames: usize, target: usize) -> Vec<f64> {
    (0..target)
        .map(|j| if target > 1 { j as f64 * (frames.max(1) - 1) as f64 / (target - 1) as f64 } else { 0.0 })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pooling against a direct sum over each span, and against interpolation where they agree.
    #[test]
    fn pooling_averages_every_source_frame_of_a_span() {
        // 239 frames (4.8 s of FBANK96 at 50 fps) → 36: spans of about 6.6 frames.
        let (frames, dims, target) = (239, 2, 36);
        let data: Vec<f32> = (0..frames).flat_map(|i| [i as f32, ((i * 7919) % 13) as f32]).collect();
        let pooled = pool_frames(&data, frames, dims, target);
        assert_eq!(pooled.len(), target * dims);
        // A linear ramp averages to its value at the span's centre, which is interpolation's
        // position except where the span is cut at the ends.
        let linear = interpolate_frames(&data, frames, dims, target);
        for j in 1..target - 1 {
            assert!((pooled[j * dims] - linear[j * dims]).abs() < 0.51, "frame {j}");
        }
        let half = frames as f64 / target as f64 / 2.0;
        for (j, pos) in source_positions(frames, target).into_iter().enumerate() {
            let members: Vec<usize> = (0..frames).filter(|&i| (i as f64 - pos).abs() <= half).collect();
            let mean = members.iter().map(|&i| data[i * dims + 1]).sum::<f32>() / members.len() as f32;
            assert!((pooled[j * dims + 1] - mean).abs() < 1e-4, "frame {j}");
        }
        // A single-frame click between two output positions survives pooling, not interpolation.
        let mut click = vec![0.0f32; frames];
        click[3] = 1.0; // between the positions 0 and 6.83 that interpolation reads
        assert!(interpolate_frames(&click, frames, 1, target).iter().all(|v| *v == 0.0));
        assert!(pool_frames(&click, frames, 1, target).iter().any(|v| *v > 0.0));
        // Upsampling falls back to interpolation.
        assert_eq!(pool_frames(&data[..20], 10, 2, 36), interpolate_frames(&data[..20], 10, 2, 36));
    }
}
