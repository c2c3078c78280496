//! A synthetic speech–gesture corpus whose rules are known: paired WAV + BVH takes on any
//! skeleton profile that has a `[rest]` skeleton.
//!
//! Each take has a style (cycling through the seven, or the profile's fixed label unless
//! [`SynthOptions::all_styles`]), a voice (the first profile speaks with a 200 Hz voice, the
//! second with 115 Hz, alternating), speech from [`speech`] and the gesture that
//! [`gesture::gesture_for_audio`] computes from that speech. The audio is quantised to 16-bit
//! before the gesture is computed, so recomputing the gesture from the written WAV gives the
//! written BVH. Everything is deterministic for a seed.
//!
//! ```text
//! OUT/synth.json                 what was generated (styles, durations, seeds)
//! OUT/<profile>/<take>.wav       16 kHz mono PCM16
//! OUT/<profile>/<take>.bvh       30 fps, the profile's rest skeleton and Euler order
//! ```
//!
//! With [`SynthOptions::paired`], every profile gets the same takes: one plan of names, styles,
//! durations, voices and seeds, so each take's speech and gesture rules are identical on every
//! skeleton and its BVHs are the same motion retargeted by the rules (the same joint rotations
//! on each rig). Paired takes give cross-skeleton retargeting a ground truth; the voice
//! alternates between takes instead of between profiles.

pub mod gesture;
pub mod speech;

use std::path::{Path, PathBuf};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use ug_motion::fsutil::write_atomic;
use ug_motion::profile::StyleRule;
use ug_motion::{Profile, WriteOptions};

use crate::prepare::Progress;
use crate::styles::Style;
use speech::Voice;

/// Where the speech comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SpeechSource {
    /// espeak-ng when it is installed, else procedural.
    Auto,
    /// The procedural generator.
    Procedural,
    /// espeak-ng (an error when it is not installed).
    Espeak,
}

/// Settings of [`synth_corpus`].
#[derive(Clone, Debug)]
pub struct SynthOptions {
    /// The skeleton profiles to generate for (each needs a `[rest]` skeleton).
    pub profiles: Vec<Profile>,
    /// Minutes of takes per profile.
    pub minutes: f64,
    /// Output folder.
    pub out: PathBuf,
    /// Seed of everything.
    pub seed: u64,
    /// Speech source.
    pub speech: SpeechSource,
    /// Shortest and longest take, in seconds.
    pub take_seconds: (f64, f64),
    /// The same takes (speech, style, seed and name) on every profile.
    pub paired: bool,
    /// Cycle through all seven styles on every profile, also on those whose style rule is one
    /// fixed label (their take names then carry the style after the index, but `prepare` reads
    /// the fixed label back): motion of every style for stages that read no style labels, such
    /// as `add-skeleton` and retargeting training.
    pub all_styles: bool,
}

/// One generated take.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SynthTake {
    /// Profile name.
    pub profile: String,
    /// File stem.
    pub name: String,
    /// Style.
    pub style: Style,
    /// Duration in seconds.
    pub seconds: f64,
    /// Speech source used.
    pub speech: SpeechSource,
    /// The take's own seed (gesture phases and speech).
    pub seed: u64,
    /// Mean f0 of the voice (Hz).
    pub f0: f64,
}

/// `synth.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SynthManifest {
    /// The corpus seed.
    pub seed: u64,
    /// Minutes per profile asked for.
    pub minutes: f64,
    /// The takes, by profile then index.
    pub takes: Vec<SynthTake>,
    /// Whether every profile has the same takes under the same names.
    #[serde(default)]
    pub paired: bool,
}

/// Why generation failed.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// A profile without a rest skeleton.
    #[error("profile '{0}' has no [rest] skeleton to animate; add one to its TOML file")]
    NoRest(String),
    /// espeak-ng was asked for and is missing.
    #[error("espeak-ng is not installed (Debian: apt-get install espeak-ng); use --speech procedural")]
    NoEspeak,
    /// Anything else, with context.
    #[error("{0}")]
    Other(String),
}

/// A take's seed, derived from the corpus seed, the profile and the take index.
pub fn take_seed(seed: u64, profile: &str, index: usize) -> u64 {
    let digest = Sha256::digest(format!("{seed}/{profile}/{index}").as_bytes());
    u64::from_le_bytes([digest[0], digest[1], digest[2], digest[3], digest[4], digest[5], digest[6], digest[7]])
}

/// The style a fixed label gives a take (Neutral for a label that is not one of the seven).
fn fixed_style(label: &str) -> Style {
    Style::from_label(label).unwrap_or(Style::Neutral)
}

/// The styles a profile's takes cycle through: its fixed label, or all seven.
pub fn styles_for(profile: &Profile) -> Vec<Style> {
    match &profile.style {
        StyleRule::Fixed { label } => vec![fixed_style(label)],
        StyleRule::NameField { .. } => Style::ALL.to_vec(),
    }
}

/// The styles a profile's takes cycle through under `options`: [`styles_for`], or all seven
/// with [`SynthOptions::all_styles`].
fn styles_of(profile: &Profile, options: &SynthOptions) -> Vec<Style> {
    if options.all_styles { Style::ALL.to_vec() } else { styles_for(profile) }
}

/// A take name from which the profile's style rule reads `style` back. Under a fixed label
/// the name carries `style` after the index when it is another style than the label's
/// ([`SynthOptions::all_styles`]), so that the files say what they hold.
pub fn take_name(profile: &Profile, index: usize, style: Style) -> String {
    match &profile.style {
        StyleRule::Fixed { label } if fixed_style(label) != style => {
            format!("{}_synth_{index:03}_{}", profile.name, style.name())
        }
        StyleRule::Fixed { .. } => format!("{}_synth_{index:03}", profile.name),
        StyleRule::NameField { separator, field } => {
            let fields: Vec<String> = (0..=(*field).max(2))
                .map(|k| match k {
                    k if k == *field => style.name().to_string(),
                    0 => format!("{index:03}"),
                    _ => "synth".to_string(),
                })
                .collect();
            fields.join(separator)
        }
    }
}

/// Plans the takes of every profile (names, styles, durations, seeds) without generating them.
pub fn plan(options: &SynthOptions) -> Vec<SynthTake> {
    if options.paired {
        return plan_paired(options);
    }
    let mut takes = Vec::new();
    for (p, profile) in options.profiles.iter().enumerate() {
        let styles = styles_of(profile, options);
        let f0 = if p % 2 == 0 { 200.0 } else { 115.0 };
        let total = options.minutes * 60.0;
        let (lo, hi) = options.take_seconds;
        let mut used = 0.0;
        let mut i = 0;
        while used + lo.min(total) <= total + 1e-9 && total > 0.0 {
            let seed = take_seed(options.seed, &profile.name, i);
            let mut seconds: f64 = ChaCha8Rng::seed_from_u64(seed).random_range(lo..=hi.max(lo));
            if total - used - seconds < lo {
                seconds = total - used;
            }
            let style = styles[i % styles.len()];
            takes.push(SynthTake {
                profile: profile.name.clone(),
                name: take_name(profile, i, style),
                style,
                seconds: (seconds * 100.0).round() / 100.0,
                speech: options.speech,
                seed,
                f0,
            });
            used += seconds;
            i += 1;
        }
    }
    takes
}

/// The paired plan: one sequence of takes, named by the first profile whose style rule reads
/// the style from the name (so that every profile's rule finds the style it can), repeated on
/// every profile.
fn plan_paired(options: &SynthOptions) -> Vec<SynthTake> {
    let Some(first) = options.profiles.first() else { return Vec::new() };
    let namer = options.profiles.iter().find(|p| matches!(p.style, StyleRule::NameField { .. })).unwrap_or(first);
    let styles = styles_of(namer, options);
    let total = options.minutes * 60.0;
    let (lo, hi) = options.take_seconds;
    let mut one = Vec::new();
    let (mut used, mut i) = (0.0, 0);
    while used + lo.min(total) <= total + 1e-9 && total > 0.0 {
        let seed = take_seed(options.seed, "paired", i);
        let mut seconds: f64 = ChaCha8Rng::seed_from_u64(seed).random_range(lo..=hi.max(lo));
        if total - used - seconds < lo {
            seconds = total - used;
        }
        let style = styles[i % styles.len()];
        one.push((take_name(namer, i, style), style, (seconds * 100.0).round() / 100.0, seed, [200.0, 115.0][i % 2]));
        used += seconds;
        i += 1;
    }
    options
        .profiles
        .iter()
        .flat_map(|p| {
            one.iter().map(|(name, style, seconds, seed, f0)| SynthTake {
                profile: p.name.clone(),
                name: name.clone(),
                style: *style,
                seconds: *seconds,
                speech: options.speech,
                seed: *seed,
                f0: *f0,
            })
        })
        .collect()
}

/// Generates the corpus into `options.out`.
pub fn synth_corpus(options: &SynthOptions, progress: &dyn Progress) -> Result<SynthManifest, SynthError> {
    for p in &options.profiles {
        if p.rest.is_none() {
            return Err(SynthError::NoRest(p.name.clone()));
        }
    }
    let espeak = match options.speech {
        SpeechSource::Procedural => false,
        SpeechSource::Espeak if !speech::espeak_available() => return Err(SynthError::NoEspeak),
        SpeechSource::Espeak => true,
        SpeechSource::Auto => speech::espeak_available(),
    };
    let source = if espeak { SpeechSource::Espeak } else { SpeechSource::Procedural };
    let mut takes = plan(options);
    takes.iter_mut().for_each(|t| t.speech = source);
    for p in &options.profiles {
        let dir = options.out.join(&p.name);
        std::fs::create_dir_all(&dir).map_err(|e| SynthError::Other(format!("{}: {e}", dir.display())))?;
    }
    progress.start(takes.len());
    takes.par_iter().try_for_each(|take| {
        let profile = options
            .profiles
            .iter()
            .find(|p| p.name == take.profile)
            .ok_or_else(|| SynthError::Other("internal: unknown profile".into()))?;
        let r = write_take(take, profile, &options.out);
        progress.done(&take.name);
        r
    })?;
    let manifest = SynthManifest { seed: options.seed, minutes: options.minutes, takes, paired: options.paired };
    let json = serde_json::to_string_pretty(&manifest).map_err(|e| SynthError::Other(e.to_string()))?;
    let path = options.out.join("synth.json");
    write_atomic(&path, |w| w.write_all(json.as_bytes()))
        .map_err(|e| SynthError::Other(format!("{}: {e}", path.display())))?;
    Ok(manifest)
}

/// The audio of a take, as written (quantised to 16 bits).
pub fn take_audio(take: &SynthTake, scratch: &Path) -> Result<Vec<f32>, SynthError> {
    let voice = Voice::new(take.f0, take.style);
    let raw = match take.speech {
        SpeechSource::Espeak => speech::espeak_speech(take.seconds, voice, take.f0 < 150.0, take.seed, scratch)
            .map_err(SynthError::Other)?,
        _ => speech::procedural_speech(take.seconds, voice, take.seed),
    };
    Ok(raw.iter().map(|x| (x.clamp(-1.0, 1.0) * 32767.0).round() / 32767.0).collect())
}

fn write_take(take: &SynthTake, profile: &Profile, out: &Path) -> Result<(), SynthError> {
    let dir = out.join(&profile.name);
    let audio = take_audio(take, &dir)?;
    let rest = profile.rest.as_ref().ok_or_else(|| SynthError::NoRest(profile.name.clone()))?;
    let skeleton = profile.rest_skeleton().ok_or_else(|| SynthError::NoRest(profile.name.clone()))?;
    let motion = gesture::gesture_for_audio(&audio, take.style, &skeleton, profile, rest.rotation_order, take.seed)
        .map_err(|e| SynthError::Other(e.to_string()))?;
    let wav = dir.join(format!("{}.wav", take.name));
    let bytes = ug_audio::wav_pcm16_bytes(&audio, 16_000);
    write_atomic(&wav, |w| w.write_all(&bytes)).map_err(|e| SynthError::Other(format!("{}: {e}", wav.display())))?;
    let bvh = dir.join(format!("{}.bvh", take.name));
    ug_motion::write_bvh(&bvh, &motion, &WriteOptions::default()).map_err(|e| SynthError::Other(e.to_string()))?;
    Ok(())
}
