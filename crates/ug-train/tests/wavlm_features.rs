//! WavLM speech features through the diffusion stage: a corpus is featurised with a small WavLM
//! checkpoint (the golden Large-layout model of ug-models, 64-d) and cached by content hash, a
//! tiny denoiser trains on those features and its validation loss falls, and generation needs the
//! same checkpoint's features of the speech.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use common::Quiet;
use ug_data::Style;
use ug_generate::diffusion::{DiffusionRun, GenerateOptions};
use ug_generate::features::{FeatureSpec, WavLmFeatures, corpus_features, corpus_paths, featurise_corpus};
use ug_generate::vq::VqRun;
use ug_train::diffusion::{DiffusionTrainConfig, train_diffusion};
use ug_train::reinforce::{ReinforceConfig, train_reinforce};
use ug_train::retarget::encode;
use ug_train::reward::{RewardTrainConfig, train_reward};
use ug_train::vqvae::{VqTrainConfig, train_vqvae};

fn checkpoint() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../ug-models/tests/golden/wavlm/large_like.hub")
}

#[test]
fn wavlm_features_train_and_generate() {
    let dir = tempfile::tempdir().unwrap();
    let latents = common::latents(dir.path(), 1.0, 8, 40);
    let index = encode::LatentIndex::read(&latents).unwrap();
    let corpus = PathBuf::from(&index.corpus);

    let wavlm = WavLmFeatures::open(&checkpoint(), None, None).unwrap();
    let takes = ug_data::Corpus::open(&corpus).unwrap().index.takes.len();
    let first = featurise_corpus(&corpus, &wavlm, &|_, _| {}).unwrap();
    assert_eq!((first.computed, first.cached), (takes, 0));
    let again = featurise_corpus(&corpus, &wavlm, &|_, _| {}).unwrap();
    assert_eq!((again.computed, again.cached), (0, takes), "the second pass reads the cache");
    let manifest = corpus_features(&corpus).unwrap().unwrap();
    assert_eq!(manifest.spec, wavlm.spec());
    assert_eq!(std::fs::read_dir(corpus_paths(&corpus).1).unwrap().count(), takes);

    let mut c = DiffusionTrainConfig::preset("tiny", 3 * index.channels + 27, manifest.spec.dims()).unwrap();
    (c.steps, c.checkpoint_every, c.batch_size, c.seed) = (200, 100, 8, 3);
    c.latents = latents.display().to_string();
    c.corpus = index.corpus.clone();
    c.retarget_run = index.run.clone();
    c.features = manifest.spec.clone();
    let run = dir.path().join("diffusion");
    let report = train_diffusion(&run, &c, false, &Quiet).unwrap();
    let untrained = report.untrained_val.unwrap();
    let trained = report.losses.last().unwrap().1[1];
    println!("WavLM-conditioned validation loss: untrained {untrained:.4} → {trained:.4}");
    assert!(trained < 0.6 * untrained);

    let model = DiffusionRun::open(&run).unwrap();
    assert_eq!(model.config.features, wavlm.spec());
    let audio =
        ug_data::synth::speech::procedural_speech(6.0, ug_data::synth::speech::Voice::new(190.0, Style::Neutral), 4);
    let cache = dir.path().join("cache");
    let (features, cached) = wavlm.features(&audio, &cache).unwrap();
    assert!(!cached);
    assert_eq!(features.len(), 299 * 64, "6 s at 50 Hz, 64-d");
    assert!(wavlm.features(&audio, &cache).unwrap().1, "cached by content");
    let options = |f: Option<Arc<Vec<f32>>>| GenerateOptions {
        seed: 1,
        sampler: ug_models::diffusion::Sampler::Ddim { steps: 10, eta: 0.0 },
        use_vq: false,
        audio_features: f,
        ..GenerateOptions::default()
    };
    let g = model.generate(&audio, &options(Some(Arc::new(features.clone()))), &|_, _| {}).unwrap();
    assert_eq!(g.frames, 180);
    assert!(g.motion.iter().all(|x| x.is_finite()));
    // Other speech features give other motion; none at all is refused with the reason.
    let shifted: Vec<f32> = features.iter().map(|x| -x).collect();
    let h = model.generate(&audio, &options(Some(Arc::new(shifted))), &|_, _| {}).unwrap();
    assert_ne!(g.latent, h.latent);
    let e = model.generate(&audio, &options(None), &|_, _| {}).err().unwrap().to_string();
    assert!(e.contains("--features wavlm:PATH"), "{e}");

    // REINFORCE fine-tunes a WavLM run: its rollouts take each take's cached features (the
    // reward model keeps its own FBANK96 state).
    let mut v = VqTrainConfig::preset("tiny", latents.to_str().unwrap(), index.upper, index.channels).unwrap();
    (v.steps, v.checkpoint_every) = (40, 40);
    train_vqvae(&run.join("vqvae"), &v, false, &Quiet).unwrap();
    let codes = VqRun::open(&run.join("vqvae")).unwrap().codes();
    let vq = run.join("vqvae");
    let mut r = RewardTrainConfig::preset("tiny", latents.to_str().unwrap(), vq.to_str().unwrap(), codes).unwrap();
    (r.steps, r.checkpoint_every) = (40, 40);
    train_reward(&dir.path().join("reward"), &r, false, &Quiet).unwrap();
    let mut rl = ReinforceConfig::paper(run.to_str().unwrap(), dir.path().join("reward").to_str().unwrap());
    (rl.epochs, rl.sampler_steps, rl.checkpoint_every) = (1, 5, 100);
    let rl_run = dir.path().join("rl");
    let rl_report = train_reinforce(&rl_run, &rl, &Quiet).unwrap();
    assert!(!rl_report.rewards.is_empty() && rl_report.validation.iter().all(|v| v.1.is_finite()), "{rl_report:?}");
    assert_eq!(DiffusionRun::open(&rl_run).unwrap().config.features, wavlm.spec());

    // A corpus featurised with another layer does not serve this run.
    let layer1 = WavLmFeatures::open(&checkpoint(), Some(1), None).unwrap();
    assert_ne!(layer1.spec(), wavlm.spec());
    assert!(matches!(layer1.spec(), FeatureSpec::Wavlm { layer: Some(1), .. }));
    assert!(WavLmFeatures::open(&checkpoint(), Some(9), None).is_err());
    // Waveform normalisation is on unless the checkpoint or the caller says otherwise, and it is
    // part of the spec (so of the cache key).
    let raw = WavLmFeatures::open(&checkpoint(), None, Some(false)).unwrap();
    assert!(matches!(wavlm.spec(), FeatureSpec::Wavlm { normalize: true, .. }));
    assert_ne!(raw.spec(), wavlm.spec());
    let (unnormalised, _) = raw.features(&audio, &cache).unwrap();
    assert_ne!(unnormalised, features);
    // Microsoft's cfg says `normalize`; the fixture's is false.
    let ms = checkpoint().parent().unwrap().join("base_like.microsoft.pt");
    let ms = WavLmFeatures::open(&ms, None, None).unwrap();
    assert!(matches!(ms.spec(), FeatureSpec::Wavlm { normalize: false, .. }), "{:?}", ms.spec());
}
