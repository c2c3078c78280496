//! The diffusion stage end to end on a small synthetic corpus: a tiny retargeting run encodes
//! it, a tiny denoiser trains on the latents (its validation loss falls well below the untrained
//! one), an interrupted run resumes exactly, and generation gives motion of the audio's length
//! that depends on the noise seed and the style and not on anything else.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::Quiet;

use std::path::{Path, PathBuf};

use ug_data::Style;
use ug_generate::diffusion::{DiffusionRun, GenerateOptions};
use ug_models::diffusion::Sampler;
use ug_train::diffusion::{DiffusionTrainConfig, train_diffusion, train_diffusion_on};
use ug_train::retarget::encode;

fn latents(root: &Path) -> PathBuf {
    common::latents(root, 1.0, 8, 40)
}

/// The tests of this file run one at a time: both train a denoiser, whose dropout draws from
/// the device generator that every thread shares, so two at once would interleave their draws
/// and a resumed run would not repeat its uninterrupted twin.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn config(latents: &Path, steps: usize) -> DiffusionTrainConfig {
    let index = encode::LatentIndex::read(latents).unwrap();
    let mut c = DiffusionTrainConfig::preset("tiny", 3 * index.channels + 27, 96).unwrap();
    (c.steps, c.checkpoint_every, c.batch_size, c.seed) = (steps, 100, 8, 3);
    c.latents = latents.display().to_string();
    c.corpus = index.corpus;
    c.retarget_run = index.run;
    c
}

fn speech(seconds: f64, seed: u64) -> Vec<f32> {
    ug_data::synth::speech::procedural_speech(seconds, ug_data::synth::speech::Voice::new(190.0, Style::Neutral), seed)
}

fn options(seed: u64, style: Style) -> GenerateOptions {
    GenerateOptions {
        skeleton: 0,
        style,
        seed,
        sampler: Sampler::Ddim { steps: 10, eta: 0.0 },
        use_vq: false,
        ..GenerateOptions::default()
    }
}

fn distance(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| f64::from(x - y).powi(2)).sum::<f64>().sqrt()
}

#[test]
fn tiny_denoiser_trains_resumes_and_generates() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let latents = latents(dir.path());

    // Training: the held-out validation loss (fixed noise and steps) falls well below the
    // untrained model's.
    let run = dir.path().join("diffusion");
    let report = train_diffusion(&run, &config(&latents, 300), false, &Quiet).unwrap();
    let untrained = report.untrained_val.unwrap();
    let vals: Vec<f64> = report.losses.iter().map(|(_, v)| v[1]).filter(|v| v.is_finite()).collect();
    let trained = *vals.last().unwrap();
    println!("validation loss: untrained {untrained:.4}, at checkpoints {vals:?}");
    assert_eq!(vals.len(), 3);
    assert!(trained < 0.5 * untrained, "validation loss {untrained:.4} → {trained:.4}");
    for file in
        ["config.toml", "meta.json", "losses.csv", "losses.png", "weights.safetensors", "audio_stats.safetensors"]
    {
        assert!(run.join(file).is_file(), "{file}");
    }

    // Resume: killed after step 150 (last checkpoint 100), resumed to 300, the same losses.
    let part = dir.path().join("part");
    train_diffusion(&part, &config(&latents, 150), false, &Quiet).unwrap();
    std::fs::remove_dir_all(part.join("checkpoints/step_000000150")).unwrap();
    let resumed = train_diffusion(&part, &config(&latents, 300), true, &Quiet).unwrap();
    assert_eq!(resumed.started_at, 100);
    for ((sa, a), (sb, b)) in report.losses.iter().zip(&resumed.losses) {
        assert_eq!(sa, sb);
        for (x, y) in a.iter().zip(b).filter(|(x, _)| x.is_finite()) {
            assert!((x - y).abs() <= 1e-5 * x.abs().max(1e-3), "step {sa}: {a:?} vs {b:?}");
        }
    }

    // Generation: 10.3 s of speech needs three windows spliced together.
    let model = DiffusionRun::open(&run).unwrap();
    let audio = speech(10.3, 4);
    let a = model.generate(&audio, &options(1, Style::Neutral), &|_, _| {}).unwrap();
    let channels = model.retarget.skeletons[0].spec.channels();
    assert_eq!(a.frames, 309, "10.3 s at 30 fps");
    assert_eq!(a.motion.len(), a.frames * channels);
    assert!(a.motion.iter().chain(&a.latent).all(|x| x.is_finite()));
    assert_eq!(a.latent.len() / model.retarget.latent_channels(), 78, "ceil(10.3 · 7.5) latent frames");

    let again = model.generate(&audio, &options(1, Style::Neutral), &|_, _| {}).unwrap();
    assert_eq!(a.motion, again.motion, "the same seed gives the same motion");
    let reseeded = model.generate(&audio, &options(2, Style::Neutral), &|_, _| {}).unwrap();
    let restyled = model.generate(&audio, &options(1, Style::Angry), &|_, _| {}).unwrap();
    let scale = a.motion.iter().map(|x| f64::from(*x).powi(2)).sum::<f64>().sqrt();
    for (what, other) in [("seed", &reseeded), ("style", &restyled)] {
        let d = distance(&a.latent, &other.latent);
        println!("another {what}: latent distance {d:.4}");
        assert!(d > 1e-3, "another {what} gives the same latent");
        assert!(distance(&a.motion, &other.motion) > 1e-6 * scale, "another {what} gives the same motion");
    }

    // Any skeleton of the run, any length: a short clip on the second skeleton.
    let short = model
        .generate(&audio[..16_000 * 2], &GenerateOptions { skeleton: 1, ..options(1, Style::Neutral) }, &|_, _| {})
        .unwrap();
    assert_eq!(short.frames, 60);
    assert_eq!(short.motion.len(), 60 * model.retarget.skeletons[1].spec.channels());

    // The `small` preset's options: per-block standardised targets and pooled audio features.
    // The model learns in standardised units and generation returns raw latents: near the
    // average gesture, at the scale of the training latents (a missing de-standardisation would
    // leave values of unit scale around zero).
    let std_run = dir.path().join("standardised");
    let mut c = config(&latents, 300);
    (c.standardise_target, c.pool_audio) = (true, true);
    let report = train_diffusion(&std_run, &c, false, &Quiet).unwrap();
    let (untrained, trained) = (report.untrained_val.unwrap(), report.losses.last().unwrap().1[1]);
    println!("standardised validation loss: untrained {untrained:.4}, trained {trained:.4}");
    assert!(trained < 0.6 * untrained, "standardised validation loss {untrained:.4} → {trained:.4}");
    let stats =
        ug_data::corpus::tensors_from_bytes(&std::fs::read(std_run.join("x0_mean.safetensors")).unwrap()).unwrap();
    let (mean, scale) = (&stats["mean"].1, &stats["scale"].1);
    let l = model.retarget.latent_channels();
    assert!(scale[..l].iter().all(|s| *s > 0.0 && *s < 1.0), "latent block scale {}", scale[0]);
    let g = DiffusionRun::open(&std_run).unwrap().generate(&audio, &options(1, Style::Neutral), &|_, _| {}).unwrap();
    let deviation =
        g.latent.chunks_exact(l).flat_map(|f| f.iter().zip(&mean[..l]).map(|(x, m)| f64::from(x - m).abs()));
    let mean_deviation = deviation.sum::<f64>() / g.latent.len() as f64;
    println!("standardised run: mean |latent − average| {mean_deviation:.4}, latent block scale {:.4}", scale[0]);
    assert!(mean_deviation < 3.0 * f64::from(scale[0]), "{mean_deviation} vs scale {}", scale[0]);
    assert_eq!(g.frames, 309);
    assert!(g.motion.iter().all(|x| x.is_finite()));

    // A retargeting run is not a diffusion run.
    let err = DiffusionRun::open(&dir.path().join("retarget")).err().unwrap().to_string();
    assert!(err.contains("not a diffusion run"), "{err}");
}

/// `init` fine-tunes from another run (its weights and statistics; at learning rate 0 the new
/// run is the old one), refuses a run of other sizes, and `stream_cut` replaces the speech of
/// windows after a cut by silence, leaving what comes before it as it was.
#[test]
fn fine_tuning_from_a_run_and_cut_speech() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let latents = latents(dir.path());
    let base = dir.path().join("base");
    train_diffusion(&base, &config(&latents, 100), false, &Quiet).unwrap();
    let mut c = config(&latents, 100);
    (c.init, c.learning_rate, c.stream_cut, c.seed) = (base.display().to_string(), 0.0, 1.0, 9);
    let tuned = dir.path().join("tuned");
    train_diffusion(&tuned, &c, false, &Quiet).unwrap();
    let audio = speech(5.0, 2);
    let a = DiffusionRun::open(&base).unwrap().generate(&audio, &options(4, Style::Happy), &|_, _| {}).unwrap();
    let b = DiffusionRun::open(&tuned).unwrap().generate(&audio, &options(4, Style::Happy), &|_, _| {}).unwrap();
    assert_eq!(a.motion, b.motion, "at learning rate 0 the fine-tuned run is its start");
    let stats = |run: &Path| std::fs::read(run.join("audio_stats.safetensors")).unwrap();
    assert!(stats(&base) == stats(&tuned), "the fine-tuned run keeps its start's statistics");

    let mut other = config(&latents, 10);
    other.init = base.display().to_string();
    other.model.layers += 1;
    let err = train_diffusion(&dir.path().join("other"), &other, false, &Quiet).unwrap_err().to_string();
    assert!(err.contains("network sizes"), "{err}");

    let whole = ug_train::diffusion::data::load(&latents, &config(&latents, 1), None).unwrap();
    let mut cut_config = config(&latents, 1);
    cut_config.stream_cut = 1.0;
    let cut = ug_train::diffusion::data::load(&latents, &cut_config, None).unwrap();
    let (window, dims) = (cut_config.model.window, whole.audio_mean.len());
    let mut silence = ug_train::features::window_speech(&ug_audio::Fbank96::new(), &[], None, 0, window, false, false);
    ug_generate::diffusion::standardise(&mut silence, &whole.audio_mean, &whole.audio_std);
    let mut cuts = Vec::new();
    for (w, c) in whole.train.audio.iter().zip(&cut.train.audio) {
        // The first frame that differs is the cut; from it on, silence.
        let at = (0..window).find(|&f| w[f * dims..(f + 1) * dims] != c[f * dims..(f + 1) * dims]).unwrap_or(window);
        assert!(at >= cut_config.model.seed_frames, "cut inside the seed, at {at}");
        assert!(c[at * dims..] == silence[at * dims..], "after the cut at {at}, silence");
        cuts.push(at);
    }
    let differ = cuts.iter().filter(|&&c| c < window).count();
    assert!(differ * 10 >= cuts.len() * 9, "only {differ} of {} windows cut", cuts.len());
    assert!(cuts.iter().min() < cuts.iter().max(), "cuts at random frames");
}

/// Data-parallel training on two devices (two shares of the batch on the one CPU device, the
/// code path two GPUs take) gives the one-device loss curve with the same global batch; dropout
/// is off, as each device draws its own masks.
#[test]
fn data_parallel_training_gives_the_one_device_loss_curve() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let latents = latents(dir.path());
    let mut c = config(&latents, 40);
    (c.model.dropout, c.checkpoint_every) = (0.0, 20);
    let cpu = ug_models::burn::tensor::Device::flex();
    let one = train_diffusion_on(&dir.path().join("one"), &c, false, &Quiet, std::slice::from_ref(&cpu)).unwrap();
    let two = train_diffusion_on(&dir.path().join("two"), &c, false, &Quiet, &[cpu.clone(), cpu.clone()]).unwrap();
    let mut worst = 0.0f64;
    for ((s, a), (_, b)) in one.losses.iter().zip(&two.losses) {
        for (x, y) in a.iter().zip(b).filter(|(x, _)| x.is_finite()) {
            let rel = (x - y).abs() / x.abs().max(1e-3);
            worst = worst.max(rel);
            assert!(rel <= 1e-4, "step {s}: one device {a:?}, two {b:?}");
        }
    }
    println!("largest relative difference over 40 steps: {worst:.2e}");
    assert_eq!(two.losses.len(), 40);
}
