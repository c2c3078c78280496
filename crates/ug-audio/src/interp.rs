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

/// The source positions [`interpolate_frames`] reads.
pub fn source_positions(frames: usize, target: usize) -> Vec<f64> {
    (0..target)
        .map(|j| if target > 1 { j as f64 * (frames.max(1) - 1) as f64 / (target - 1) as f64 } else { 0.0 })
        .collect()
}
