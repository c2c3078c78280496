//! A small synthetic two-skeleton corpus for the training tests.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use ug_data::prepare::{PrepareOptions, Silent, UnknownStyle};
use ug_data::synth::{SpeechSource, SynthOptions, synth_corpus};
use ug_motion::ProfileSet;

/// Synthesises `minutes` per profile (zeggs, trinity) and prepares it under `root`.
pub fn corpus(root: &Path, minutes: f64, seed: u64) -> PathBuf {
    let set = ProfileSet::builtin();
    let profiles = vec![set.resolve("zeggs").unwrap(), set.resolve("trinity").unwrap()];
    let synth = root.join("synth");
    let options = SynthOptions {
        profiles: profiles.clone(),
        minutes,
        out: synth.clone(),
        seed,
        speech: SpeechSource::Procedural,
        take_seconds: (8.0, 12.0),
    };
    synth_corpus(&options, &Silent).unwrap();
    let out = root.join("corpus");
    let sources = profiles.into_iter().map(|p| (p.clone(), synth.join(&p.name))).collect();
    ug_data::prepare(&PrepareOptions { sources, out: out.clone(), unknown_style: UnknownStyle::Skip }, &Silent)
        .unwrap();
    out
}
