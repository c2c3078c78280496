//! REINFORCE on a small synthetic corpus: tiny retargeting, diffusion, VQ-VAE and reward runs,
//! then a short fine-tuning run that raises the held-out reward while the denoiser's validation
//! loss stays close to where it was.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::Quiet;

use ug_train::diffusion::{DiffusionTrainConfig, train_diffusion, validation_loss};

use ug_generate::diffusion::DiffusionRun;
use ug_generate::latents::LatentIndex;
use ug_generate::vq::VqRun;
use ug_train::reinforce::{ReinforceConfig, train_reinforce};
use ug_train::reward::{RewardTrainConfig, train_reward};
use ug_train::vqvae::{VqTrainConfig, train_vqvae};

#[test]
fn reinforce_raises_the_held_out_reward() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let latents = common::latents(root, 1.5, 8, 60);
    let index = LatentIndex::read(&latents).unwrap();
    let mut d = DiffusionTrainConfig::preset("tiny", 3 * index.channels + 27, 96).unwrap();
    (d.steps, d.checkpoint_every, d.batch_size, d.seed) = (60, 60, 8, 3);
    d.latents = latents.display().to_string();
    d.corpus = index.corpus.clone();
    d.retarget_run = index.run.clone();
    let diffusion = root.join("diffusion");
    let untrained = train_diffusion(&diffusion, &d, false, &Quiet).unwrap().untrained_val.unwrap();
    let mut v = VqTrainConfig::preset("tiny", latents.to_str().unwrap(), index.upper, index.channels).unwrap();
    (v.steps, v.checkpoint_every) = (150, 150);
    train_vqvae(&diffusion.join("vqvae"), &v, false, &Quiet).unwrap();
    let codes = VqRun::open(&diffusion.join("vqvae")).unwrap().codes();
    let vq = diffusion.join("vqvae");
    let mut r = RewardTrainConfig::preset("tiny", latents.to_str().unwrap(), vq.to_str().unwrap(), codes).unwrap();
    (r.steps, r.checkpoint_every, r.seed) = (200, 200, 4);
    train_reward(&root.join("reward"), &r, false, &Quiet).unwrap();

    // A learning rate 30× the paper's and a validation every 3 updates: large enough to move
    // the tiny policy in 39 updates, small enough that its first steps follow the gradient
    // (at 5e-4 the held-out reward collapses within 6 updates, and whether it first rises
    // depends on float rounding).
    let mut rl = ReinforceConfig::paper(diffusion.to_str().unwrap(), root.join("reward").to_str().unwrap());
    (rl.epochs, rl.learning_rate, rl.sampler_steps, rl.checkpoint_every) = (3, 3e-5, 10, 3);
    let out = root.join("rl");
    let report = train_reinforce(&out, &rl, &Quiet).unwrap();
    let start = report.validation[0].1;
    let best = report.validation.iter().map(|v| v.1).fold(f64::MIN, f64::max);
    println!(
        "REINFORCE: {} updates, held-out reward {start:.3} → best {best:.3} ({:?})",
        report.rewards.len(),
        report.validation
    );
    assert!(best > start, "held-out reward {start} → {best}");

    // The fine-tuned policy is a diffusion run; its denoising loss stays near the original's.
    let before = DiffusionRun::open(&diffusion).unwrap();
    let after = DiffusionRun::open(&out).unwrap();
    assert!(after.vq.is_some());
    let (l0, l1) = (
        validation_loss(before.model(), &before.config).unwrap(),
        validation_loss(after.model(), &after.config).unwrap(),
    );
    println!("denoiser validation loss {l0:.4} → {l1:.4} (untrained {untrained:.4})");
    // The bound: the fine-tuned denoiser keeps at least 80% of what training gained over the
    // untrained network.
    assert!(l1 < l0 + 0.2 * (untrained - l0), "validation loss {l0} → {l1}, untrained {untrained}");
}
