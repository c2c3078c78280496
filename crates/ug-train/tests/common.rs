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
        paired: false,
        all_styles: false,
    };
    synth_corpus(&options, &Silent).unwrap();
    let out = root.join("corpus");
    let sources = profiles.into_iter().map(|p| (p.clone(), synth.join(&p.name))).collect();
    ug_data::prepare(
        &PrepareOptions {
            sources,
            out: out.clone(),
            unknown_style: UnknownStyle::Skip,
            unification: Default::default(),
            part_seconds: ug_data::prepare::PART_SECONDS,
        },
        &Silent,
    )
    .unwrap();
    out
}

/// Progress callbacks that print nothing.
pub struct Quiet;

impl ug_train::retarget::TrainProgress for Quiet {
    fn start(&self, _: usize, _: usize) {}
    fn step(&self, _: usize, _: &ug_train::retarget::Losses) {}
    fn checkpoint(&self, _: usize, _: &Path) {}
}

impl ug_train::Progress for Quiet {
    fn start(&self, _: usize, _: usize) {}
    fn step(&self, _: usize, _: f64, _: Option<f64>) {}
    fn checkpoint(&self, _: usize, _: &Path, _: f64) {}
}

impl ug_train::reinforce::ReinforceProgress for Quiet {
    fn start(&self, _: usize) {}
    fn update(&self, _: usize, _: f64) {}
    fn validation(&self, _: usize, _: f64) {}
}

/// Corpus ([`corpus`]) → tiny retargeting run of `steps` steps (the tests need an encoder, not a
/// good one) → latents. Returns the latents folder.
pub fn latents(root: &Path, minutes: f64, seed: u64, steps: usize) -> PathBuf {
    use ug_generate::retarget::RetargetRun;
    use ug_train::retarget::{RetargetTrainConfig, encode, train_retarget};
    let corpus = corpus(root, minutes, seed);
    let mut c = RetargetTrainConfig::preset("tiny", corpus.to_str().unwrap()).unwrap();
    (c.steps, c.checkpoint_every, c.batch_size, c.learning_rate) = (steps, steps, 4, 1e-3);
    let run_path = root.join("retarget");
    train_retarget(&run_path, &c, false, &Quiet).unwrap();
    let run = RetargetRun::open(&run_path).unwrap();
    let out = root.join("latents");
    let corpus = ug_data::Corpus::open(&corpus).unwrap();
    encode::encode_corpus(&run, &run_path, &corpus, &out, &[], &|_| {}).unwrap();
    out
}
