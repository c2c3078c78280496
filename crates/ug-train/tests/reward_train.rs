//! The reward model on a small synthetic corpus: units from a tiny VQ-VAE, demonstrations ranked
//! by corruption, and a tiny reward transformer that ranks held-out pairs far above chance.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::Quiet;

use rand::SeedableRng;
use ug_generate::latents::LatentIndex;
use ug_generate::vq::VqRun;
use ug_train::reward::{RewardTrainConfig, corrupt, train_reward};
use ug_train::vqvae::{VqTrainConfig, train_vqvae};

#[test]
fn corruption_replaces_exactly_the_chosen_positions() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let clean: Vec<usize> = (0..18).collect();
    assert_eq!(corrupt(&clean, 0, 512, &mut rng), clean);
    for k in [4, 9, 13, 18] {
        let c = corrupt(&clean, k, 512, &mut rng);
        let changed = c.iter().zip(&clean).filter(|(a, b)| a != b).count();
        // A replacement may draw the original unit again.
        assert!(changed <= k && changed + 2 >= k, "k {k}: {changed} changed");
        assert!(c.iter().all(|&x| x < 512));
    }
}

#[test]
fn tiny_reward_model_ranks_held_out_trajectories() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let latents = common::latents(root, 1.5, 8, 60);
    let index = LatentIndex::read(&latents).unwrap();
    let mut v = VqTrainConfig::preset("tiny", latents.to_str().unwrap(), index.upper, index.channels).unwrap();
    (v.steps, v.checkpoint_every) = (150, 150);
    let vq = root.join("vq");
    train_vqvae(&vq, &v, false, &Quiet).unwrap();
    let codes = VqRun::open(&vq).unwrap().codes();
    let mut r = RewardTrainConfig::preset("tiny", latents.to_str().unwrap(), vq.to_str().unwrap(), codes).unwrap();
    (r.steps, r.checkpoint_every, r.val_pairs, r.seed) = (300, 100, 1000, 4);
    let report = train_reward(&root.join("reward"), &r, false, &Quiet).unwrap();
    println!(
        "reward model: held-out ranking accuracy {:.3} ({} training, {} validation windows)",
        report.accuracy, report.windows.0, report.windows.1
    );
    assert!(report.windows.1 > 0, "the corpus has validation takes");
    assert!(report.accuracy > 0.8, "accuracy {}", report.accuracy);
    let first: f64 = report.training.losses[..20].iter().map(|(_, v)| v[0]).sum::<f64>() / 20.0;
    let last: f64 = report.training.losses[280..].iter().map(|(_, v)| v[0]).sum::<f64>() / 20.0;
    assert!(last < first, "loss {first} → {last}");
    assert!(root.join("reward/weights.safetensors").is_file());
}
