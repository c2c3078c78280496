//! Onset strength and onset times, mirroring the common librosa default detector (SPEC §9.7),
//! for the beat-alignment metric and for timing synthetic gestures.
//!
//! Mel power spectrogram (n_fft 2048, hop 512, periodic Hann, centred frames with zero padding,
//! 128 Slaney-scale bands from 0 Hz to sr/2, each area-normalised), converted to dB (floor
//! 1e-10, top 80 dB). The envelope is the mean over bands of the positive rise from the previous
//! frame, delayed by 3 frames for the lag and the centring. Onsets are picked on the envelope
//! min-max normalised to [0, 1] (pre_max 0, post_max 1, pre_avg 3, post_avg 4, delta 0.07,
//! wait 0).

use realfft::RealFftPlanner;

/// FFT size of the onset spectrogram.
pub const N_FFT: usize = 2048;
/// Hop in samples (31.25 frames per second at 16 kHz).
pub const HOP: usize = 512;
/// Mel bands.
pub const BANDS: usize = 128;

const AMIN: f64 = 1e-10;
const TOP_DB: f64 = 80.0;
const PRE_AVG: usize = 3;
const POST_AVG: usize = 4;
const DELTA: f64 = 0.07;

/// The Slaney mel scale (linear below 1 kHz, logarithmic above).
pub fn hz_to_mel_slaney(f: f64) -> f64 {
    let f_sp = 200.0 / 3.0;
    if f < 1000.0 { f / f_sp } else { 1000.0 / f_sp + (f / 1000.0).ln() / (6.4f64.ln() / 27.0) }
}

/// Inverse of [`hz_to_mel_slaney`].
pub fn mel_to_hz_slaney(m: f64) -> f64 {
    let f_sp = 200.0 / 3.0;
    let min_log_mel = 1000.0 / f_sp;
    if m < min_log_mel { m * f_sp } else { 1000.0 * ((m - min_log_mel) * (6.4f64.ln() / 27.0)).exp() }
}

/// The 128 × 1025 area-normalised Slaney filterbank (row-major) for `rate` Hz.
pub fn slaney_filterbank(rate: f64) -> Vec<f64> {
    let bins = N_FFT / 2 + 1;
    let top = hz_to_mel_slaney(rate / 2.0);
    let corners: Vec<f64> = (0..BANDS + 2).map(|i| mel_to_hz_slaney(top * i as f64 / (BANDS + 1) as f64)).collect();
    let mut w = vec![0.0; BANDS * bins];
    for i in 0..BANDS {
        let (lo, mid, hi) = (corners[i], corners[i + 1], corners[i + 2]);
        let norm = 2.0 / (hi - lo);
        for b in 0..bins {
            let f = b as f64 * rate / N_FFT as f64;
            w[i * bins + b] = norm * ((f - lo) / (mid - lo)).min((hi - f) / (hi - mid)).max(0.0);
        }
    }
    w
}

/// The mel spectrogram in dB: `frames × 128`, with 1 + ⌊N/512⌋ frames.
pub fn mel_db(samples: &[f32], rate: f64) -> Vec<[f64; BANDS]> {
    let bins = N_FFT / 2 + 1;
    let filters = slaney_filterbank(rate);
    let window: Vec<f64> =
        (0..N_FFT).map(|n| 0.5 - 0.5 * (std::f64::consts::TAU * n as f64 / N_FFT as f64).cos()).collect();
    let fft = RealFftPlanner::<f64>::new().plan_fft_forward(N_FFT);
    let frames = 1 + samples.len() / HOP;
    let half = (N_FFT / 2) as i64;
    let mut input = vec![0.0; N_FFT];
    let mut spectrum = fft.make_output_vec();
    let mut out = Vec::with_capacity(frames);
    for t in 0..frames {
        for (n, x) in input.iter_mut().enumerate() {
            let i = (t * HOP) as i64 + n as i64 - half;
            let s = if i >= 0 && (i as usize) < samples.len() { f64::from(samples[i as usize]) } else { 0.0 };
            *x = s * window[n];
        }
        // Buffers have the plan's lengths, so this cannot fail.
        let _ = fft.process(&mut input, &mut spectrum);
        let mut row = [0.0; BANDS];
        for (i, r) in row.iter_mut().enumerate() {
            let f = &filters[i * bins..(i + 1) * bins];
            let power: f64 = f.iter().zip(&spectrum).filter(|(w, _)| **w > 0.0).map(|(w, c)| w * c.norm_sqr()).sum();
            *r = 10.0 * power.max(AMIN).log10();
        }
        out.push(row);
    }
    let peak = out.iter().flat_map(|r| r.iter()).copied().fold(f64::MIN, f64::max);
    for row in &mut out {
        row.iter_mut().for_each(|v| *v = v.max(peak - TOP_DB));
    }
    out
}

/// The onset strength envelope, one value per spectrogram frame (31.25 Hz at 16 kHz).
pub fn onset_envelope(samples: &[f32], rate: f64) -> Vec<f64> {
    let spec = mel_db(samples, rate);
    let frames = spec.len();
    let delay = 1 + N_FFT / (2 * HOP);
    (0..frames)
        .map(|t| {
            if t < delay {
                return 0.0;
            }
            let (cur, prev) = (&spec[t - delay + 1], &spec[t - delay]);
            cur.iter().zip(prev).map(|(a, b)| (a - b).max(0.0)).sum::<f64>() / BANDS as f64
        })
        .collect()
}

/// Onset frames picked from an envelope (min-max normalised first).
pub fn pick_onsets(envelope: &[f64]) -> Vec<usize> {
    let n = envelope.len();
    if n == 0 {
        return Vec::new();
    }
    let lo = envelope.iter().copied().fold(f64::MAX, f64::min);
    let hi = envelope.iter().copied().fold(f64::MIN, f64::max);
    let x: Vec<f64> = envelope.iter().map(|v| (v - lo) / (hi - lo + f64::MIN_POSITIVE)).collect();
    (0..n)
        .filter(|&i| {
            let window = &x[i.saturating_sub(PRE_AVG)..(i + POST_AVG).min(n)];
            let mean = window.iter().sum::<f64>() / window.len() as f64;
            // With pre_max 0 and post_max 1 every frame is its own local maximum.
            x[i] > 0.0 && x[i] >= mean + DELTA
        })
        .collect()
}

/// Onset times in seconds of a signal at `rate` Hz.
pub fn onset_times(samples: &[f32], rate: f64) -> Vec<f64> {
    pick_onsets(&onset_envelope(samples, rate)).into_iter().map(|f| f as f64 * HOP as f64 / rate).collect()
}
