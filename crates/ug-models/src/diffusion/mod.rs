//! Speech-driven diffusion on the primal latent (SPEC §5): the denoiser, the cosine schedule and
//! its samplers (DDPM, DDIM), classifier-free combination and clip splicing.

pub mod denoiser;
pub mod engine;
pub mod layers;
pub mod sampler;
pub mod schedule;

pub use denoiser::{Condition, Denoiser};
pub use engine::{DenoiserEngine, EngineCondition};
pub use sampler::{Guidance, Network, Sampler, Traced, sample, sample_traced, sample_traced_from, sample_traced_on};
pub use schedule::CosineSchedule;

pub use ug_config::DenoiserConfig;

/// The 363-d target per latent frame (SPEC §5.1, paper signs): [L, L(t) − L(t−1), second
/// difference, aux], with the differences zero where undefined. `latent` is `frames × channels`,
/// `aux` `frames × 27`; returns `frames × (3·channels + 27)`.
pub fn x0_target(latent: &[f32], channels: usize, aux: &[f32]) -> Vec<f32> {
    x0_target_for(crate::RunProfile::Paper, latent, channels, aux)
}

/// [`x0_target`] in either profile: compat's velocity is L(t−1) − L(t), the negative of the
/// paper's (SPEC §5.1, Q13), which the released diffusion weights need; acceleration is the
/// second difference in both.
pub fn x0_target_for(profile: crate::RunProfile, latent: &[f32], channels: usize, aux: &[f32]) -> Vec<f32> {
    let sign = if profile.is_compat() { -1.0 } else { 1.0 };
    let frames = latent.len() / channels;
    let at = |t: usize, c: usize| latent[t * channels + c];
    let mut out = Vec::with_capacity(frames * (3 * channels + 27));
    for t in 0..frames {
        out.extend_from_slice(&latent[t * channels..(t + 1) * channels]);
        out.extend((0..channels).map(|c| if t >= 1 { sign * (at(t, c) - at(t - 1, c)) } else { 0.0 }));
        out.extend((0..channels).map(|c| if t >= 2 { at(t, c) - 2.0 * at(t - 1, c) + at(t - 2, c) } else { 0.0 }));
        out.extend_from_slice(&aux[t * 27..(t + 1) * 27]);
    }
    out
}

/// Splices windows (each `window × dims`, frame-major) as SPEC §5.7 "paper" does: W_0[seed, new),
/// then for each later window a crossfade of its seed frames with the previous window's last
/// frames (weights (seed−j)/(seed+1) and (j+1)/(seed+1)), then its frames [seed, new), and the
/// last window's tail [new, window); trimmed to `frames`.
pub fn splice(windows: &[Vec<f32>], dims: usize, seed: usize, window: usize, frames: usize) -> Vec<f32> {
    let mut out: Vec<f32> = Vec::with_capacity(frames * dims);
    for (i, w) in windows.iter().enumerate() {
        let previous = i.checked_sub(1).map(|p| windows[p].as_slice());
        out.extend(splice_window(previous, w, dims, seed, window, i + 1 == windows.len()));
    }
    out.truncate(frames * dims);
    out
}

/// The frames [`splice`] takes from window `w` given the window before it (`None` for the
/// first): the crossfade of its seed frames, then its frames [seed, new), or [seed, window) when
/// it is the `last`. For splicing windows as they are sampled.
pub fn splice_window(
    previous: Option<&[f32]>,
    w: &[f32],
    dims: usize,
    seed: usize,
    window: usize,
    last: bool,
) -> Vec<f32> {
    let new = window - seed;
    let mut out: Vec<f32> = Vec::with_capacity(window * dims);
    if let Some(prev) = previous {
        for j in 0..seed {
            let (a, b) = ((seed - j) as f32 / (seed + 1) as f32, (j + 1) as f32 / (seed + 1) as f32);
            out.extend((0..dims).map(|d| prev[(new + j) * dims + d] * a + w[j * dims + d] * b));
        }
    }
    let end = if last { window } else { new };
    out.extend_from_slice(&w[seed * dims..end * dims]);
    out
}

/// Splices windows as the reference does (SPEC §5.7 "compat"): W_0[0, new), then for each later
/// window its frame 0 replaced by the mean of the previous window's frame `new` and its own frame
/// 0, then its frames [0, new). The last window's frames from `new` on are dropped, so the output
/// has `new` frames per window and lags the audio by the seed's length (Q28, Q29).
pub fn splice_compat(windows: &[Vec<f32>], dims: usize, new: usize) -> Vec<f32> {
    let mut out: Vec<f32> = Vec::with_capacity(windows.len() * new * dims);
    for (i, w) in windows.iter().enumerate() {
        let previous = i.checked_sub(1).map(|p| windows[p].as_slice());
        out.extend(splice_compat_window(previous, w, dims, new));
    }
    out
}

/// The frames [`splice_compat`] takes from window `w` given the window before it (`None` for the
/// first).
pub fn splice_compat_window(previous: Option<&[f32]>, w: &[f32], dims: usize, new: usize) -> Vec<f32> {
    let mut out = w[..new * dims].to_vec();
    if let Some(prev) = previous {
        for d in 0..dims {
            out[d] = 0.5 * prev[new * dims + d] + 0.5 * w[d];
        }
    }
    out
}

/// Windows the reference generates for `latent_frames` (SPEC §5.7): ⌊frames/new⌋ in compat (the
/// tail is dropped, Q30), ⌈frames/new⌉ in paper.
pub fn window_count(profile: crate::RunProfile, latent_frames: usize, new: usize) -> usize {
    if profile.is_compat() { latent_frames / new } else { latent_frames.div_ceil(new) }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SPEC §12 T11 (compat): 30 zeros, then 0.5, then 29 ones.
    #[test]
    fn t11_splicing_compat() {
        let out = splice_compat(&[vec![0.0; 36], vec![1.0; 36]], 1, 30);
        assert_eq!(out.len(), 60);
        assert!(out[..30].iter().all(|v| *v == 0.0));
        assert_eq!(out[30], 0.5);
        assert!(out[31..].iter().all(|v| *v == 1.0));
        assert_eq!(window_count(crate::RunProfile::Compat, 59, 30), 1);
        assert_eq!(window_count(crate::RunProfile::Paper, 59, 30), 2);
    }

    /// SPEC §12 T15 (compat signs).
    #[test]
    fn t15_latent_derivatives_compat() {
        let x = x0_target_for(crate::RunProfile::Compat, &[0.0, 1.0, 3.0, 6.0], 1, &[0.0; 4 * 27]);
        let w = 3 + 27;
        let vel: Vec<f32> = (0..4).map(|t| x[t * w + 1]).collect();
        let acc: Vec<f32> = (0..4).map(|t| x[t * w + 2]).collect();
        assert_eq!(vel, [0.0, -1.0, -2.0, -3.0]);
        assert_eq!(acc, [0.0, 0.0, 1.0, 1.0]);
    }

    /// SPEC §12 T11 (paper): W_0 ≡ 0, W_1 ≡ 1 → 24 zeros, 1/7 … 6/7, 30 ones.
    #[test]
    fn t11_splicing() {
        let out = splice(&[vec![0.0; 36], vec![1.0; 36]], 1, 6, 36, 60);
        assert_eq!(out.len(), 60);
        assert!(out[..24].iter().all(|v| *v == 0.0));
        for j in 0..6 {
            assert!((out[24 + j] - (j + 1) as f32 / 7.0).abs() < 1e-6);
        }
        assert!(out[30..].iter().all(|v| *v == 1.0));
    }

    /// SPEC §12 T15 (paper signs).
    #[test]
    fn t15_latent_derivatives() {
        let x = x0_target(&[0.0, 1.0, 3.0, 6.0], 1, &[0.0; 4 * 27]);
        let w = 3 + 27;
        let vel: Vec<f32> = (0..4).map(|t| x[t * w + 1]).collect();
        let acc: Vec<f32> = (0..4).map(|t| x[t * w + 2]).collect();
        assert_eq!(vel, [0.0, 1.0, 2.0, 3.0]);
        assert_eq!(acc, [0.0, 0.0, 1.0, 1.0]);
    }

    #[test]
    fn damaged_sizes_are_refused_before_anything_is_built() {
        let paper = DenoiserConfig::preset("paper", 363, 96).unwrap();
        let with = |f: &dyn Fn(&mut DenoiserConfig)| {
            let mut c = paper.clone();
            f(&mut c);
            c.validate().map(drop).map_err(|e| e.to_string())
        };
        // No heads used to divide by zero; a width of 2^20 tokens would allocate terabytes.
        let zero = with(&|c| {
            c.heads = 0;
            c.local_heads = 0;
        });
        assert!(zero.unwrap_err().contains("must be positive"));
        assert!(with(&|c| c.d_model = 1 << 20).unwrap_err().contains("d_model = 1048576 is over 65536"));
        let wide = with(&|c| {
            c.d_model = 1 << 15;
            c.style_emb = 1 << 14;
            c.seed_emb = 1 << 14;
            c.heads = 8;
            c.layers = 64;
        });
        assert!(wide.unwrap_err().contains("parameters, over 2^30"));
        assert!(with(&|_| {}).is_ok());
    }

    #[test]
    fn presets_validate() {
        for p in ["paper", "small", "tiny", "compat"] {
            DenoiserConfig::preset(p, 363, 96).unwrap().validate().unwrap();
        }
    }
}
