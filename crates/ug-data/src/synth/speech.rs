//! Speech-like audio for the synthetic corpus.
//!
//! **Procedural speech** (always available, deterministic for a seed): phrases of 4–12
//! syllables separated by pauses of 0.25–0.7 s. A syllable lasts 1/rate·U(0.7, 1.3) s; with
//! probability 0.6 it starts with a 40–90 ms burst of high-passed noise (a consonant), then a
//! voiced nucleus with a raised-cosine envelope and a random stress of 0.5–1. The voiced sound is a
//! sum of harmonics of f0(t) up to 3.8 kHz, shaped by the three formants of one of five vowels.
//! f0 falls over each phrase (declination) and rises on stressed syllables. The voice (f0, rate,
//! loudness, pitch range) depends on the speaker and the style: happy and angry are faster, louder
//! and livelier, sad and old slower, softer and flatter.
//!
//! **espeak-ng** (when installed): random sentences from a small vocabulary, spoken with the
//! same style-dependent rate and pitch, resampled to 16 kHz and joined with pauses.

use std::path::Path;
use std::process::Command;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::styles::Style;

/// Sample rate of generated speech.
pub const RATE: f64 = 16_000.0;

/// The voice of a speaker in a style.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Voice {
    /// Mean fundamental frequency (Hz).
    pub f0: f64,
    /// Relative pitch range.
    pub range: f64,
    /// Syllables per second.
    pub rate: f64,
    /// Peak loudness (linear, ≤ 1).
    pub loudness: f64,
}

impl Voice {
    /// A speaker's base voice (f0 in Hz) changed by the style.
    pub fn new(base_f0: f64, style: Style) -> Voice {
        let (rate, range, loud) = match style {
            Style::Happy => (5.2, 0.35, 0.85),
            Style::Angry => (5.0, 0.3, 0.95),
            Style::Sad => (3.4, 0.1, 0.45),
            Style::Old => (3.2, 0.12, 0.5),
            Style::Relaxed => (4.0, 0.2, 0.6),
            Style::Still => (4.0, 0.15, 0.55),
            Style::Neutral => (4.5, 0.2, 0.7),
        };
        let f0 = match style {
            Style::Happy => base_f0 * 1.15,
            Style::Angry => base_f0 * 1.1,
            Style::Sad | Style::Old => base_f0 * 0.9,
            _ => base_f0,
        };
        Voice { f0, range, rate, loudness: loud }
    }
}

/// Formants (Hz) of five vowels: a, e, i, o, u.
const VOWELS: [[f64; 3]; 5] = [
    [730.0, 1090.0, 2440.0],
    [530.0, 1840.0, 2480.0],
    [270.0, 2290.0, 3010.0],
    [570.0, 840.0, 2410.0],
    [300.0, 870.0, 2240.0],
];

/// Procedural speech of `seconds` seconds.
pub fn procedural_speech(seconds: f64, voice: Voice, seed: u64) -> Vec<f32> {
    let n = (seconds * RATE).round() as usize;
    let mut out = vec![0.0f64; n];
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut t = rng.random_range(0.1..0.4);
    while t < seconds {
        let syllables = rng.random_range(4..=12);
        let mut phase = 0.0;
        for s in 0..syllables {
            let dur = rng.random_range(0.7..1.3) / voice.rate;
            if t + dur > seconds {
                break;
            }
            let progress = s as f64 / syllables as f64;
            let stress = rng.random_range(0.5..1.0);
            let vowel = VOWELS[rng.random_range(0..VOWELS.len())];
            let mut start = t;
            if rng.random_bool(0.6) {
                let burst = rng.random_range(0.04..0.09);
                consonant(&mut out, start, burst, voice.loudness * 0.25 * stress, &mut rng);
                start += burst;
            }
            let f0 = voice.f0 * (1.0 + voice.range * (0.5 - progress) + 0.15 * voice.range * (stress - 0.75) * 4.0);
            phase = vowel_nucleus(&mut out, start, t + dur - start, f0, vowel, voice.loudness * stress, phase);
            t += dur;
        }
        t += rng.random_range(0.25..0.7);
    }
    let peak = out.iter().fold(0.0f64, |m, x| m.max(x.abs())).max(1e-9);
    out.iter().map(|x| (x / peak * voice.loudness * 0.8) as f32).collect()
}

fn consonant(out: &mut [f64], start: f64, dur: f64, amp: f64, rng: &mut ChaCha8Rng) {
    let (a, b) = ((start * RATE) as usize, ((start + dur) * RATE) as usize);
    let mut prev = 0.0;
    for i in a..b.min(out.len()) {
        let x: f64 = rng.random_range(-1.0..1.0);
        let env = (std::f64::consts::PI * (i - a) as f64 / (b - a).max(1) as f64).sin();
        out[i] += amp * env * (x - 0.95 * prev);
        prev = x;
    }
}

/// Adds a voiced nucleus; returns the running phase so pitch stays continuous.
fn vowel_nucleus(out: &mut [f64], start: f64, dur: f64, f0: f64, formants: [f64; 3], amp: f64, phase: f64) -> f64 {
    let (a, b) = ((start * RATE) as usize, ((start + dur) * RATE) as usize);
    let harmonics = (3800.0 / f0).floor().max(1.0) as usize;
    let weights: Vec<f64> = (1..=harmonics)
        .map(|k| {
            let f = k as f64 * f0;
            formants.iter().zip([1.0, 0.6, 0.3]).map(|(fm, g)| g / (1.0 + ((f - fm) / 90.0).powi(2))).sum::<f64>()
                / k as f64
        })
        .collect();
    let mut phase = phase;
    let len = (b - a).max(1) as f64;
    for i in a..b.min(out.len()) {
        let x = (i - a) as f64 / len;
        let env = if x < 0.2 {
            0.5 - 0.5 * (std::f64::consts::PI * x / 0.2).cos()
        } else {
            0.5 + 0.5 * (std::f64::consts::PI * (x - 0.2) / 0.8).cos()
        };
        let f = f0 * (1.0 - 0.08 * x);
        phase += std::f64::consts::TAU * f / RATE;
        let s: f64 = weights.iter().enumerate().map(|(k, w)| w * ((k + 1) as f64 * phase).sin()).sum();
        out[i] += amp * env * s;
    }
    phase % std::f64::consts::TAU
}

const WORDS: [&str; 48] = [
    "the",
    "a",
    "we",
    "they",
    "people",
    "friends",
    "really",
    "always",
    "never",
    "think",
    "know",
    "said",
    "went",
    "found",
    "city",
    "river",
    "morning",
    "evening",
    "story",
    "music",
    "window",
    "garden",
    "little",
    "great",
    "old",
    "new",
    "quickly",
    "slowly",
    "together",
    "today",
    "yesterday",
    "home",
    "because",
    "and",
    "but",
    "so",
    "very",
    "maybe",
    "wonderful",
    "strange",
    "quiet",
    "bright",
    "talk",
    "walk",
    "remember",
    "everything",
    "nothing",
    "again",
];

/// Whether `espeak-ng` can be run.
pub fn espeak_available() -> bool {
    Command::new("espeak-ng").arg("--version").output().is_ok_and(|o| o.status.success())
}

/// Speech from espeak-ng of about `seconds` seconds (random sentences; exact length).
pub fn espeak_speech(seconds: f64, voice: Voice, male: bool, seed: u64, scratch: &Path) -> Result<Vec<f32>, String> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = (seconds * RATE).round() as usize;
    let mut out: Vec<f32> = Vec::with_capacity(n);
    let speed = (voice.rate * 38.0).round() as u32; // words per minute
    let pitch = if male { 30.0 } else { 60.0 } * (1.0 + voice.range);
    let mut k = 0;
    while out.len() < n {
        let words: Vec<&str> = (0..rng.random_range(5..12)).map(|_| WORDS[rng.random_range(0..WORDS.len())]).collect();
        let wav = scratch.join(format!("espeak_{seed}_{k}.wav"));
        k += 1;
        let status = Command::new("espeak-ng")
            .args([
                "-v",
                if male { "en-us+m3" } else { "en-us+f3" },
                "-s",
                &speed.to_string(),
                "-p",
                &format!("{pitch:.0}"),
                "-w",
            ])
            .arg(&wav)
            .arg(words.join(" "))
            .output()
            .map_err(|e| format!("running espeak-ng: {e}"))?;
        if !status.status.success() {
            return Err(format!("espeak-ng failed: {}", String::from_utf8_lossy(&status.stderr).trim()));
        }
        let samples = ug_audio::load_16k(&wav).map_err(|e| e.to_string())?;
        let _ = std::fs::remove_file(&wav);
        let peak = samples.iter().fold(0.0f32, |m, x| m.max(x.abs())).max(1e-6);
        out.extend(samples.iter().map(|x| x / peak * voice.loudness as f32 * 0.8));
        out.extend(std::iter::repeat_n(0.0, (rng.random_range(0.25..0.7) * RATE) as usize));
    }
    out.truncate(n);
    Ok(out)
}
