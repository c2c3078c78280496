//! The FGD feature network: shapes, training lowers the reconstruction loss, exported weights
//! (with batch-norm statistics) give the same features after loading, exact resume, and FGD of a
//! set against itself is 0 while a distorted set is far.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ug_eval::fgd::{FgdConfig, FgdRun, seeded_net, window_starts};
use ug_eval::{Positions, frechet};
use ug_train::Silent;
use ug_train::fgd::{FgdData, train_fgd};

fn seq(seed: f64, frames: usize) -> Positions {
    let names: Vec<String> = ["Hips", "LeftHand", "RightHand"].map(String::from).to_vec();
    let data = (0..frames)
        .flat_map(|t| {
            let t = t as f64 / 30.0;
            (0..9).map(move |k| 10.0 * (1.3 * t * (1.0 + 0.1 * k as f64) + seed * k as f64).sin() + 5.0 * k as f64)
        })
        .collect();
    Positions::new(30.0, names, data)
}

fn tiny(steps: usize) -> FgdConfig {
    let mut c = FgdConfig::paper(["Hips", "LeftHand", "RightHand"].map(String::from).to_vec());
    c.window = 24;
    c.train_stride = 4;
    c.eval_stride = 12;
    c.batch_size = 16;
    c.steps = steps;
    c.checkpoint_every = 10;
    c.learning_rate = 2e-3;
    c.seed = 3;
    c
}

#[test]
fn window_enumeration_leaves_out_the_exact_fit_window() {
    assert_eq!(window_starts(120, 120, 60), Vec::<usize>::new());
    assert_eq!(window_starts(121, 120, 60), vec![0]);
    assert_eq!(window_starts(300, 120, 60), vec![0, 60, 120]);
    assert_eq!(FgdConfig::paper(vec!["a".into(); 33]).encoded_frames(), 55);
}

#[test]
fn the_paper_network_has_the_spec_shapes() {
    let config = FgdConfig::paper((0..33).map(|i| format!("j{i}")).collect());
    let device = ug_models::default_device();
    let net = seeded_net(&config, &device, 0);
    let x = burn::tensor::Tensor::<3>::zeros([2, 120, 99], &device);
    assert_eq!(net.encode(x.clone()).dims(), [2, 32]);
    assert_eq!(net.forward(x).dims(), [2, 120, 99]);
}

#[test]
fn training_lowers_the_loss_and_weights_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("fgd");
    let train: Vec<Positions> = (0..4).map(|i| seq(i as f64 * 0.7, 200)).collect();
    let val = vec![seq(5.0, 120)];
    let config = tiny(60);
    let data = FgdData::from_sequences(&train, &val, &config);
    assert_eq!(data.train.len(), 4 * window_starts(200, 24, 4).len());
    let report = train_fgd(&run, &config, false, &data, &Silent).unwrap();
    let untrained = report.untrained_val.unwrap();
    let last = report.losses.iter().rev().find_map(|(_, v)| v.get(1).copied().filter(|x| x.is_finite())).unwrap();
    println!("FGD validation loss {untrained:.3} → {last:.3}");
    assert!(last < 0.5 * untrained, "validation loss {untrained} → {last}");

    // Exported weights, batch-norm running statistics included, give identical features.
    let loaded = FgdRun::open(&run).unwrap();
    assert_eq!(loaded.step, 60);
    let f1 = loaded.features(&val[0]).unwrap();
    let f2 = FgdRun::open(&run).unwrap().features(&val[0]).unwrap();
    assert_eq!(f1.len(), window_starts(120, 24, 12).len());
    assert_eq!(f1, f2);
    assert!(f1.iter().flatten().all(|v| v.is_finite()));

    // FGD: a set against itself is 0; a distorted set is far.
    let feats =
        |seqs: &[Positions]| -> Vec<Vec<f64>> { seqs.iter().flat_map(|p| loaded.features(p).unwrap()).collect() };
    let real = feats(&train);
    assert!(frechet::frechet_of_features(&real, &real).abs() < 1e-6);
    let noisy: Vec<Positions> = train
        .iter()
        .map(|p| {
            let data = p.data.iter().enumerate().map(|(i, v)| v + 8.0 * ((i * 7919) % 13) as f64 / 13.0).collect();
            Positions::new(30.0, p.names.clone(), data)
        })
        .collect();
    let shifted: Vec<Positions> = (0..4).map(|i| seq(i as f64 * 0.7 + 0.05, 200)).collect();
    let (near, far) =
        (frechet::frechet_of_features(&real, &feats(&shifted)), frechet::frechet_of_features(&real, &feats(&noisy)));
    assert!(near < far, "slightly changed {near}, noisy {far}");

    // A motion with other joints is refused with the reason.
    let other = Positions::new(30.0, vec!["a".into()], vec![0.0; 3 * 200]);
    assert!(loaded.features(&other).unwrap_err().to_string().contains("trained on 3 joints"));
}

#[test]
fn resume_continues_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let train: Vec<Positions> = (0..3).map(|i| seq(i as f64, 150)).collect();
    let config = tiny(20);
    let data = FgdData::from_sequences(&train, &[], &config);
    let whole = train_fgd(&dir.path().join("a"), &config, false, &data, &Silent).unwrap();
    let half = FgdConfig { steps: 10, ..config.clone() };
    train_fgd(&dir.path().join("b"), &half, false, &data, &Silent).unwrap();
    let rest = train_fgd(&dir.path().join("b"), &config, true, &data, &Silent).unwrap();
    assert_eq!(rest.started_at, 10);
    let loss = |r: &ug_train::fgd::FgdReport| -> Vec<f64> { r.losses.iter().map(|(_, v)| v[0]).collect() };
    assert_eq!(loss(&whole), loss(&rest));
}
