//! The VQ-VAE stage on a small synthetic corpus: a tiny retargeting run encodes it, a tiny
//! VQ-VAE trains on the upper-body latents (reconstruction falls, the codebook stays in use), an
//! interrupted run resumes exactly, and the exported run quantises and decodes latents.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::Quiet;

use std::path::{Path, PathBuf};

use ug_data::Style;
use ug_generate::diffusion::{DiffusionRun, GenerateOptions};
use ug_generate::latents::LatentIndex;
use ug_generate::vq::VqRun;
use ug_models::diffusion::Sampler;
use ug_train::diffusion::{DiffusionTrainConfig, train_diffusion};
use ug_train::vqvae::{VqTrainConfig, train_vqvae};

/// The tests of this file run one at a time: the other one trains a denoiser, whose dropout
/// draws from the device generator that every thread shares, and a draw during this one's
/// seeded initialisation would make its resumed run start from other weights.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn latents(root: &Path) -> PathBuf {
    common::latents(root, 1.0, 8, 60)
}

fn config(latents: &Path, steps: usize) -> VqTrainConfig {
    let index = LatentIndex::read(latents).unwrap();
    let mut c = VqTrainConfig::preset("tiny", latents.to_str().unwrap(), index.upper, index.channels).unwrap();
    (c.steps, c.checkpoint_every, c.seed) = (steps, 50, 2);
    c
}

#[test]
fn tiny_vqvae_trains_keeps_its_codebook_in_use_and_resumes() {
    let _one_at_a_time = serial();
    let dir = tempfile::tempdir().unwrap();
    let latents = latents(dir.path());
    let c = config(&latents, 300);
    assert_eq!(c.model.channels, 32, "tiny latent: 7 nodes × 8, the upper body is nodes 2–5");
    let report = train_vqvae(&dir.path().join("vq"), &c, false, &Quiet).unwrap();
    let col = |k: usize, rows: &[(usize, Vec<f64>)]| -> f64 {
        rows.iter().map(|(_, v)| v[k]).sum::<f64>() / rows.len() as f64
    };
    let (first, last) = (&report.losses[..20], &report.losses[report.losses.len() - 20..]);
    let (r0, r1) = (col(1, first), col(1, last));
    let usage = col(3, last) / c.model.codes as f64;
    println!("VQ reconstruction {r0:.4} → {r1:.4}; perplexity {:.1} of {} codes", col(3, last), c.model.codes);
    assert!(r1 < 0.5 * r0, "reconstruction {r0} → {r1}");
    assert!(usage > 0.2, "the codebook collapsed: perplexity {} of {}", col(3, last), c.model.codes);
    let vals: Vec<f64> =
        report.losses.iter().filter_map(|(_, v)| v.last().copied().filter(|x| x.is_finite())).collect();
    assert_eq!(vals.len(), 6);

    // The exported weights are the checkpoint with the lowest validation error.
    let run = VqRun::open(&dir.path().join("vq")).unwrap();
    let (best_step, _) =
        report.losses.iter().filter(|(_, v)| v[5].is_finite()).min_by(|a, b| a.1[5].total_cmp(&b.1[5])).unwrap();
    assert_eq!(run.step, best_step + 1);
    // It quantises and decodes: one code per two latent frames.
    let upper: Vec<f32> = (0..20 * 32).map(|i| 0.01 * ((i as f32) * 0.13).sin()).collect();
    let codes = run.encode_codes(&upper);
    assert_eq!(codes.len(), 10);
    assert!(codes.iter().all(|&k| k < run.codes()));
    assert_eq!(run.decode_codes(&codes).len(), upper.len());

    // Resuming an interrupted run reproduces the uninterrupted losses.
    let half = VqTrainConfig { steps: 100, ..config(&latents, 100) };
    train_vqvae(&dir.path().join("vq2"), &half, false, &Quiet).unwrap();
    let rest = train_vqvae(&dir.path().join("vq2"), &config(&latents, 150), true, &Quiet).unwrap();
    assert_eq!(rest.started_at, 100);
    for ((sa, a), (sb, b)) in report.losses[..150].iter().zip(&rest.losses) {
        assert_eq!(sa, sb);
        assert_eq!(a[..5], b[..5], "step {sa}");
    }
}

/// Generation re-quantises the upper body only, `force_codes` holds the forced span and leaves
/// the other codes as they were.
#[test]
fn generation_uses_the_vqvae_and_holds_forced_codes() {
    let _one_at_a_time = serial();
    let dir = tempfile::tempdir().unwrap();
    let latents = latents(dir.path());
    let index = LatentIndex::read(&latents).unwrap();
    let mut d = DiffusionTrainConfig::preset("tiny", 3 * index.channels + 27, 96).unwrap();
    (d.steps, d.checkpoint_every, d.batch_size, d.seed) = (30, 30, 8, 3);
    d.latents = latents.display().to_string();
    d.corpus = index.corpus.clone();
    d.retarget_run = index.run.clone();
    let diffusion = dir.path().join("diffusion");
    train_diffusion(&diffusion, &d, false, &Quiet).unwrap();
    // A VQ-VAE inside the diffusion run's folder is found by `open`.
    train_vqvae(&diffusion.join("vqvae"), &config(&latents, 100), false, &Quiet).unwrap();
    let run = DiffusionRun::open(&diffusion).unwrap();
    assert!(run.vq.is_some());
    let audio =
        ug_data::synth::speech::procedural_speech(12.0, ug_data::synth::speech::Voice::new(190.0, Style::Neutral), 5);
    let options = |use_vq: bool, force_codes: Vec<(usize, usize)>| GenerateOptions {
        skeleton: 0,
        style: Style::Neutral,
        style_to: None,
        guidance: None,
        seed: 9,
        sampler: Sampler::Ddim { steps: 10, eta: 0.0 },
        seed_gesture: None,
        use_vq,
        force_codes,
        audio_features: None,
        window_wavlm: None,
        compat_style_relaxed3: false,
    };
    let plain = run.generate(&audio, &options(false, vec![]), &|_, _| {}).unwrap();
    let free = run.generate(&audio, &options(true, vec![]), &|_, _| {}).unwrap();
    assert!(plain.codes.is_none());
    let codes = free.codes.clone().unwrap();
    let l = run.retarget.latent_channels();
    let [lo, hi] = run.vq.as_ref().unwrap().config.upper;
    assert_eq!(codes.len(), (plain.latent.len() / l).div_ceil(2));
    // Only the upper body changes.
    let mut upper_changed = false;
    for (i, (a, b)) in plain.latent.iter().zip(&free.latent).enumerate() {
        if (lo..hi).contains(&(i % l)) {
            upper_changed |= a != b;
        } else {
            assert_eq!(a, b, "channel {} changed", i % l);
        }
    }
    assert!(upper_changed);
    // Force codes 10..14 to values they do not have.
    let k = run.vq.as_ref().unwrap().codes();
    let forced: Vec<(usize, usize)> = (10..14).map(|i| (i, (codes[i] + 1 + i) % k)).collect();
    let held = run.generate(&audio, &options(true, forced.clone()), &|_, _| {}).unwrap();
    let held_codes = held.codes.unwrap();
    for (i, c) in held_codes.iter().enumerate() {
        match forced.iter().find(|(p, _)| *p == i) {
            Some((_, f)) => assert_eq!(c, f, "position {i}"),
            None => assert_eq!(*c, codes[i], "position {i} should stay free"),
        }
    }
    assert_ne!(held.latent, free.latent);
    // Out-of-range positions are refused with the reason.
    let err = run.generate(&audio, &options(true, vec![(10_000, 0)]), &|_, _| {}).err().unwrap();
    assert!(err.to_string().contains("code positions"), "{err}");
}
