//! FBANK96: the weights-free audio featuriser of SPEC §3.3, 96 dimensions at 50 Hz.
//!
//! Frames are 400 samples (25 ms) at a hop of 320 (20 ms), without padding, so frame k covers
//! samples [320k, 320k + 400) and a 76,800-sample window gives 239 frames, as WavLM does. Per
//! frame, in this order:
//! - 0–79: log-mel energies (periodic Hann, 512-point FFT power, 80 HTK-mel triangles 0–8 kHz,
//!   no area normalisation, ln with floor 1e-10);
//! - 80–91: MFCC c1…c12 (orthonormal DCT-II of the log-mels, c0 dropped);
//! - 92: log energy of the raw frame;
//! - 93: onset strength, the mean positive log-mel rise from the previous frame;
//! - 94–95: YIN pitch, ln(16000/τ̂) and a voicing flag (both 0 when unvoiced).
//!
//! Everything is computed in f64 and stored as f32.

use std::ops::Range;
use std::sync::Arc;

use realfft::{RealFftPlanner, RealToComplex};

/// Samples per second the featuriser expects.
pub const RATE: f64 = 16_000.0;
/// Frame length in samples.
pub const FRAME: usize = 400;
/// Hop in samples.
pub const HOP: usize = 320;
/// FFT size.
pub const NFFT: usize = 512;
/// Mel bands.
pub const MELS: usize = 80;
/// MFCC coefficients kept (c1…c12).
pub const MFCCS: usize = 12;
/// Feature dimensions.
pub const DIMS: usize = 96;

/// Where each feature lives in the 96-d vector.
pub mod layout {
    use std::ops::Range;
    /// Log-mel energies.
    pub const LOG_MEL: Range<usize> = 0..80;
    /// MFCC c1…c12.
    pub const MFCC: Range<usize> = 80..92;
    /// Log energy.
    pub const LOG_ENERGY: usize = 92;
    /// Onset strength.
    pub const ONSET: usize = 93;
    /// ln(f0) when voiced, else 0.
    pub const LOG_F0: usize = 94;
    /// 1 when voiced, else 0.
    pub const VOICED: usize = 95;
}

const FLOOR: f64 = 1e-10;
const YIN_SEGMENT: usize = 640;
const YIN_WINDOW: usize = 320;
const YIN_MAX_LAG: usize = 268;
const YIN_MIN_SEARCH: usize = 40;
const YIN_MAX_SEARCH: usize = 267;
const YIN_THRESHOLD: f64 = 0.1;

/// A sample type the featuriser accepts (f32 audio; f64 for reference computations).
pub trait Sample: Copy {
    /// The value as f64.
    fn to_f64(self) -> f64;
}

impl Sample for f32 {
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
}

impl Sample for f64 {
    fn to_f64(self) -> f64 {
        self
    }
}

/// Number of FBANK96 frames for `samples` samples: ⌊(N − 400)/320⌋ + 1, or 0 if N < 400.
pub fn frame_count(samples: usize) -> usize {
    if samples < FRAME { 0 } else { (samples - FRAME) / HOP + 1 }
}

/// Features of a signal: `frames × 96`, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Features {
    /// Number of frames.
    pub frames: usize,
    /// Values, frame after frame.
    pub data: Vec<f32>,
}

impl Features {
    /// Frame `k`.
    pub fn frame(&self, k: usize) -> &[f32] {
        &self.data[k * DIMS..(k + 1) * DIMS]
    }

    /// One dimension over all frames.
    pub fn column(&self, dim: usize) -> Vec<f32> {
        (0..self.frames).map(|k| self.data[k * DIMS + dim]).collect()
    }

    /// A range of dimensions of frame `k`.
    pub fn slice(&self, k: usize, range: Range<usize>) -> &[f32] {
        &self.frame(k)[range]
    }
}

/// The HTK mel scale.
pub fn hz_to_mel_htk(f: f64) -> f64 {
    2595.0 * (1.0 + f / 700.0).log10()
}

/// Inverse of [`hz_to_mel_htk`].
pub fn mel_to_hz_htk(m: f64) -> f64 {
    700.0 * (10f64.powf(m / 2595.0) - 1.0)
}

/// The 82 corner frequencies (Hz) of the 80 filters, equally spaced in HTK mel from 0 to 8 kHz.
pub fn mel_corners() -> Vec<f64> {
    let top = hz_to_mel_htk(RATE / 2.0);
    (0..MELS + 2).map(|i| mel_to_hz_htk(top * i as f64 / (MELS + 1) as f64)).collect()
}

/// The 80 × 257 triangular filterbank (row-major): filter i rises from corner i to i+1 and falls
/// to i+2.
pub fn mel_filterbank() -> Vec<f64> {
    let corners = mel_corners();
    let bins = NFFT / 2 + 1;
    let mut w = vec![0.0; MELS * bins];
    for i in 0..MELS {
        let (lo, mid, hi) = (corners[i], corners[i + 1], corners[i + 2]);
        for b in 0..bins {
            let f = b as f64 * RATE / NFFT as f64;
            let rise = (f - lo) / (mid - lo);
            let fall = (hi - f) / (hi - mid);
            w[i * bins + b] = rise.min(fall).max(0.0);
        }
    }
    w
}

/// The periodic Hann window of length 400.
pub fn hann_periodic(n: usize) -> Vec<f64> {
    (0..n).map(|i| 0.5 - 0.5 * (std::f64::consts::TAU * i as f64 / n as f64).cos()).collect()
}

/// A reusable FBANK96 featuriser (window, filterbank, DCT and FFT plan computed once).
pub struct Fbank96 {
    window: Vec<f64>,
    filters: Vec<f64>,
    /// Per filter, the range of FFT bins with a non-zero weight.
    filter_bins: Vec<Range<usize>>,
    dct: Vec<f64>,
    fft: Arc<dyn RealToComplex<f64>>,
}

impl Default for Fbank96 {
    fn default() -> Self {
        Fbank96::new()
    }
}

impl Fbank96 {
    /// Builds the featuriser.
    pub fn new() -> Fbank96 {
        let filters = mel_filterbank();
        let bins = NFFT / 2 + 1;
        let filter_bins = (0..MELS)
            .map(|i| {
                let row = &filters[i * bins..(i + 1) * bins];
                let first = row.iter().position(|w| *w > 0.0).unwrap_or(0);
                let last = row.iter().rposition(|w| *w > 0.0).map_or(0, |l| l + 1);
                first..last.max(first)
            })
            .collect();
        let scale = (2.0 / MELS as f64).sqrt();
        let dct = (1..=MFCCS)
            .flat_map(|n| {
                (0..MELS).map(move |i| scale * (std::f64::consts::PI * n as f64 * (i as f64 + 0.5) / MELS as f64).cos())
            })
            .collect();
        let fft = RealFftPlanner::<f64>::new().plan_fft_forward(NFFT);
        Fbank96 { window: hann_periodic(FRAME), filters, filter_bins, dct, fft }
    }

    /// The power spectrum |X\[b\]|², b = 0…256, of frame `k` (windowed, zero-padded to 512).
    pub fn power_spectrum<S: Sample>(&self, samples: &[S], k: usize) -> Vec<f64> {
        let mut input = vec![0.0; NFFT];
        for (n, x) in input.iter_mut().take(FRAME).enumerate() {
            *x = samples[k * HOP + n].to_f64() * self.window[n];
        }
        let mut spectrum = self.fft.make_output_vec();
        // Buffers have the lengths the plan was made for, so this cannot fail.
        let _ = self.fft.process(&mut input, &mut spectrum);
        spectrum.iter().map(|c| c.norm_sqr()).collect()
    }

    /// The 80 log-mel energies of frame `k`.
    pub fn log_mel<S: Sample>(&self, samples: &[S], k: usize) -> [f64; MELS] {
        let power = self.power_spectrum(samples, k);
        let bins = NFFT / 2 + 1;
        let mut out = [0.0; MELS];
        for (i, o) in out.iter_mut().enumerate() {
            let range = self.filter_bins[i].clone();
            let e: f64 = range.map(|b| self.filters[i * bins + b] * power[b]).sum();
            *o = e.max(FLOOR).ln();
        }
        out
    }

    /// FBANK96 of a 16 kHz mono signal.
    pub fn compute<S: Sample>(&self, samples: &[S]) -> Features {
        let frames = frame_count(samples.len());
        let mut data = vec![0.0f32; frames * DIMS];
        let mut previous = [0.0; MELS];
        for k in 0..frames {
            let row = &mut data[k * DIMS..(k + 1) * DIMS];
            let mel = self.log_mel(samples, k);
            for (o, l) in row[layout::LOG_MEL].iter_mut().zip(&mel) {
                *o = *l as f32;
            }
            for (n, o) in row[layout::MFCC].iter_mut().enumerate() {
                let basis = &self.dct[n * MELS..(n + 1) * MELS];
                *o = basis.iter().zip(&mel).map(|(b, l)| b * l).sum::<f64>() as f32;
            }
            let frame = &samples[k * HOP..k * HOP + FRAME];
            let energy = frame.iter().map(|x| x.to_f64().powi(2)).sum::<f64>() / FRAME as f64;
            row[layout::LOG_ENERGY] = energy.max(FLOOR).ln() as f32;
            row[layout::ONSET] = if k == 0 {
                0.0
            } else {
                (mel.iter().zip(&previous).map(|(a, b)| (a - b).max(0.0)).sum::<f64>() / MELS as f64) as f32
            };
            if let Some(tau) = yin_period(samples, k) {
                row[layout::LOG_F0] = (RATE / tau).ln() as f32;
                row[layout::VOICED] = 1.0;
            }
            previous = mel;
        }
        Features { frames, data }
    }
}

/// The YIN period estimate τ̂ (in samples) of frame `k`, or `None` when unvoiced. The segment is
/// the 640 samples from 320k − 120 (zero outside the signal), centred on the frame.
pub fn yin_period<S: Sample>(samples: &[S], k: usize) -> Option<f64> {
    let start = (k * HOP) as i64 - 120;
    let seg: Vec<f64> = (0..YIN_SEGMENT as i64)
        .map(|n| {
            let i = start + n;
            if i >= 0 && (i as usize) < samples.len() { samples[i as usize].to_f64() } else { 0.0 }
        })
        .collect();
    let mut d = vec![0.0; YIN_MAX_LAG + 1];
    for (tau, dt) in d.iter_mut().enumerate().skip(1) {
        *dt = (0..YIN_WINDOW).map(|n| (seg[n] - seg[n + tau]).powi(2)).sum();
    }
    let mut cmnd = vec![1.0; YIN_MAX_LAG + 1];
    let mut running = 0.0;
    for tau in 1..=YIN_MAX_LAG {
        running += d[tau];
        cmnd[tau] = if running == 0.0 { 1.0 } else { d[tau] * tau as f64 / running };
    }
    let mut tau = (YIN_MIN_SEARCH..=YIN_MAX_SEARCH).find(|&t| cmnd[t] < YIN_THRESHOLD)?;
    while tau < YIN_MAX_SEARCH && cmnd[tau + 1] < cmnd[tau] {
        tau += 1;
    }
    let (a, b, c) = (cmnd[tau - 1], cmnd[tau], cmnd[tau + 1]);
    let denom = a - 2.0 * b + c;
    let shift = if denom == 0.0 { 0.0 } else { 0.5 * (a - c) / denom };
    Some(tau as f64 + shift)
}
