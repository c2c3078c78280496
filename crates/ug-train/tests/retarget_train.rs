//! Training the tiny retargeting model on a small synthetic corpus: the losses fall, the
//! reconstruction error gets small, and an interrupted run resumed from its checkpoint gives
//! exactly the losses of an uninterrupted one.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::Path;

use ug_train::retarget::{Losses, RetargetTrainConfig, TrainProgress, train_retarget, train_retarget_on};

use ug_generate::retarget::RetargetRun;

struct Quiet;

impl TrainProgress for Quiet {
    fn start(&self, _: usize, _: usize) {}
    fn step(&self, _: usize, _: &Losses) {}
    fn checkpoint(&self, _: usize, _: &Path) {}
}

fn config(corpus: &Path, steps: usize) -> RetargetTrainConfig {
    let mut c = RetargetTrainConfig::preset("tiny", corpus.to_str().unwrap()).unwrap();
    c.steps = steps;
    c.checkpoint_every = 10;
    c.batch_size = 4;
    c.window = 32;
    c.stride = 16;
    c.learning_rate = 1e-3;
    c.seed = 5;
    c
}

#[test]
fn resume_reproduces_the_uninterrupted_loss_sequence() {
    let dir = tempfile::tempdir().unwrap();
    let corpus = common::corpus(dir.path(), 0.3, 2);
    let whole = train_retarget(&dir.path().join("whole"), &config(&corpus, 30), false, &Quiet).unwrap();
    assert_eq!(whole.losses.len(), 30);
    // "Killed" after step 25: the last checkpoint is at step 20, and steps 20–24 were logged.
    let part = dir.path().join("part");
    train_retarget(&part, &config(&corpus, 25), false, &Quiet).unwrap();
    std::fs::remove_dir_all(part.join("checkpoints/step_000000025")).unwrap();
    let resumed = train_retarget(&part, &config(&corpus, 30), true, &Quiet).unwrap();
    assert_eq!(resumed.started_at, 20);
    assert_eq!(resumed.losses.len(), 30);
    for ((sa, a), (sb, b)) in whole.losses.iter().zip(&resumed.losses) {
        assert_eq!(sa, sb);
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() <= 1e-6 * x.abs().max(1e-3), "step {sa}: {a:?} vs {b:?}");
        }
    }
    // A second "new" run into a used folder is refused.
    let err = train_retarget(&part, &config(&corpus, 30), false, &Quiet).unwrap_err().to_string();
    assert!(err.contains("--resume"), "{err}");
    // The run describes itself and can be loaded for inference.
    for file in ["config.toml", "meta.json", "skeletons.json", "stats/zeggs.safetensors", "losses.csv", "losses.png"] {
        assert!(part.join(file).is_file(), "{file}");
    }
    let run = RetargetRun::open(&part).unwrap();
    assert_eq!(run.step, 30);
}

/// Data-parallel training on two devices (here two shares of the batch on the one CPU device,
/// which runs the same code as two GPUs: per-device replicas, losses weighted by share, burn's
/// gradient gathering) gives the one-device loss curve with the same global batch — the first
/// step's batch-decomposable losses within 1e-4 relative, every step's losses within 3e-2 — and
/// resumes exactly. The latent-alignment term compares batch moments per device, so it is
/// switched off here for the comparison (its column is left out).
#[test]
fn data_parallel_training_gives_the_one_device_loss_curve() {
    let dir = tempfile::tempdir().unwrap();
    let corpus = common::corpus(dir.path(), 0.3, 2);
    let mut c = config(&corpus, 30);
    c.weights.align = 0.0;
    let cpu = ug_models::burn::tensor::Device::flex();
    let one = train_retarget_on(&dir.path().join("one"), &c, false, &Quiet, std::slice::from_ref(&cpu)).unwrap();
    let two = [cpu.clone(), cpu.clone()];
    let parallel = train_retarget_on(&dir.path().join("two"), &c, false, &Quiet, &two).unwrap();
    let align = Losses::NAMES.iter().position(|n| *n == "align").unwrap();
    let mut worst = 0.0f64;
    for ((s, a), (_, b)) in one.losses.iter().zip(&parallel.losses) {
        for (k, (x, y)) in a.iter().zip(b).enumerate().filter(|(k, _)| *k != align) {
            let rel = (x - y).abs() / x.abs().max(1e-3);
            worst = worst.max(rel);
            // The first step's losses come from the same weights (only the summation order
            // differs), except the adversarial term (and the total holding it): the
            // discriminator's batch norm normalises each device's share by its own moments.
            // Later steps also carry Adam's reading of rounding-sized gradients, which the
            // adversarial game amplifies.
            let per_device = ["adv", "total"].contains(&Losses::NAMES[k]);
            let bound = if *s == 0 && !per_device { 1e-4 } else { 3e-2 };
            assert!(rel <= bound, "step {s}, {}: one device {x}, two {y}", Losses::NAMES[k]);
        }
    }
    println!("largest relative difference over 30 steps: {worst:.2e}");
    assert_eq!(parallel.losses.len(), 30);

    let part = dir.path().join("part");
    train_retarget_on(&part, &RetargetTrainConfig { steps: 25, ..c.clone() }, false, &Quiet, &two).unwrap();
    std::fs::remove_dir_all(part.join("checkpoints/step_000000025")).unwrap();
    let resumed = train_retarget_on(&part, &c, true, &Quiet, &two).unwrap();
    assert_eq!(resumed.started_at, 20);
    for ((s, a), (_, b)) in parallel.losses.iter().zip(&resumed.losses) {
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() <= 1e-6 * x.abs().max(1e-3), "resumed, step {s}: {a:?} vs {b:?}");
        }
    }
    let err = train_retarget_on(&dir.path().join("many"), &c, false, &Quiet, &vec![cpu; 5]).unwrap_err().to_string();
    assert!(err.contains("at least one window"), "{err}");
}

fn mean(rows: &[(usize, Vec<f64>)], col: usize) -> f64 {
    rows.iter().map(|(_, v)| v[col]).sum::<f64>() / rows.len() as f64
}

/// Reconstruction error (mean |P − P̂|² / h² over frames and joints, the square of the RMS error
/// in % of the height over 100) of the run's newest checkpoint, averaged over the skeletons.
fn reconstruction_error(run: &Path, corpus: &Path) -> f64 {
    let loaded = RetargetRun::open(run).unwrap();
    let corpus = ug_data::Corpus::open(corpus).unwrap();
    let result = ug_train::retarget::eval::evaluate(&loaded, &corpus, None).unwrap();
    let rec: Vec<f64> =
        result.rows.iter().filter(|r| r.kind == "reconstruction").map(|r| (r.network / 100.0).powi(2)).collect();
    assert_eq!(rec.len(), 2);
    rec.iter().sum::<f64>() / 2.0
}

/// 300 steps of the tiny preset: every loss term the optimisers minimise falls (the generator's
/// adversarial term rises as the discriminator learns, as in any GAN's first phase), and the
/// reconstruction error falls below 6.25e-4 (an RMS joint error under 2.5% of the height; the synthetic
/// legs bend and the pelvis turns, and the alignment terms share the small network) and to a
/// third of a one-step model's.
#[test]
fn tiny_model_learns() {
    let dir = tempfile::tempdir().unwrap();
    let corpus = common::corpus(dir.path(), 0.5, 3);
    let mut c = config(&corpus, 300);
    c.checkpoint_every = 100;
    // The default 64-frame windows: with 32 the discriminator overpowers the tiny generator.
    (c.window, c.stride) = (64, 32);
    let report = train_retarget(&dir.path().join("run"), &c, false, &Quiet).unwrap();
    let (first, last) = (&report.losses[..30], &report.losses[report.losses.len() - 30..]);
    for (col, name) in Losses::NAMES.iter().enumerate() {
        println!("{name}: {:.4} → {:.4}", mean(first, col), mean(last, col));
    }
    for (col, name, factor) in
        [(0, "total", 0.8), (1, "rec", 0.8), (2, "latent", 0.8), (3, "ee", 0.95), (5, "disc", 0.8)]
    {
        assert!(
            mean(last, col) < factor * mean(first, col),
            "{name} did not fall: {} → {}",
            mean(first, col),
            mean(last, col)
        );
    }
    let trained = reconstruction_error(&dir.path().join("run"), &corpus);
    let mut once = config(&corpus, 1);
    (once.checkpoint_every, once.window, once.stride) = (1, 64, 32);
    train_retarget(&dir.path().join("once"), &once, false, &Quiet).unwrap();
    let untrained = reconstruction_error(&dir.path().join("once"), &corpus);
    println!("reconstruction error: {untrained:.3e} after 1 step, {trained:.3e} after 300");
    assert!(trained < 6.25e-4 && trained < untrained / 3.0, "{untrained:.3e} → {trained:.3e}");
}
