//! Run configurations: the presets and the shipped runs validate and survive TOML; damaged ones
//! are refused with one line naming what is wrong. The damaged cases are the defects the
//! `run_config` fuzz target and the review of its validators found.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use ug_config::{
    AddSkeletonConfig, DiffusionTrainConfig, DistillConfig, FeatureSpec, FgdConfig, ReinforceConfig,
    RetargetTrainConfig, RewardTrainConfig, VqTrainConfig,
};

fn models() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/demo"))
}

fn read<C: serde::de::DeserializeOwned>(file: &str) -> C {
    let path = models().join(file);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn round_trip<C: serde::Serialize + serde::de::DeserializeOwned + PartialEq + std::fmt::Debug>(c: &C) {
    let text = toml::to_string(c).unwrap();
    assert_eq!(&toml::from_str::<C>(&text).unwrap(), c, "{text}");
}

fn refused(result: Result<(), ug_config::ModelError>, needle: &str) {
    let message = result.expect_err("a damaged configuration was accepted").to_string();
    assert!(message.contains(needle), "'{message}' does not mention '{needle}'");
    assert!(!message.contains('\n'), "'{message}' is not one line");
}

#[test]
fn the_shipped_demo_runs_validate_and_survive_toml() {
    let diffusion: DiffusionTrainConfig = read("diffusion/config.toml");
    diffusion.validate_stored().unwrap();
    round_trip(&diffusion);
    let distill: DistillConfig = read("diffusion/distilled/config.toml");
    distill.validate().unwrap();
    round_trip(&distill);
    let retarget: RetargetTrainConfig = read("retarget/config.toml");
    retarget.validate().unwrap();
    round_trip(&retarget);
}

#[test]
fn every_preset_validates_and_survives_toml() {
    for name in ["paper", "small", "tiny"] {
        let d = DiffusionTrainConfig::preset(name, 363, 96).unwrap();
        d.validate_stored().unwrap();
        round_trip(&d);
        round_trip(&DistillConfig::for_run(&d));
        DistillConfig::for_run(&d).validate().unwrap();
        let v = VqTrainConfig::preset(name, "latents", [48, 112], 112).unwrap();
        v.validate().unwrap();
        round_trip(&v);
        let r = RewardTrainConfig::preset(name, "latents", "vq", 512).unwrap();
        r.validate().unwrap();
        round_trip(&r);
    }
    let mut compat = DiffusionTrainConfig::preset("compat", 363, 1024).unwrap();
    compat.features = FeatureSpec::Wavlm { dims: 1024, layer: None, fingerprint: "ab".into(), normalize: true };
    compat.validate_stored().unwrap();
    round_trip(&compat);
    for name in ["paper", "tiny"] {
        let r = RetargetTrainConfig::preset(name, "corpus").unwrap();
        r.validate().unwrap();
        round_trip(&r);
    }
    let mut f = FgdConfig::paper((0..5).map(|j| format!("j{j}")).collect());
    f.validate().unwrap();
    f.fit_input(&[vec![1.0; 15 * 4]]);
    f.validate().unwrap();
    round_trip(&f);
    let a = AddSkeletonConfig::new(Path::new("run"), Path::new("bvh"));
    a.validate().unwrap();
    round_trip(&a);
    let p = ReinforceConfig::paper("diffusion", "reward");
    p.validate().unwrap();
    round_trip(&p);
}

#[test]
fn learning_rates_that_are_not_numbers_are_refused() {
    let mut d = DiffusionTrainConfig::preset("tiny", 69, 96).unwrap();
    d.learning_rate = f64::NAN;
    refused(d.validate(), "learning_rate");
    d.learning_rate = 1e-3;
    d.weight_decay = -1.0;
    refused(d.validate(), "weight_decay");
    let mut v = VqTrainConfig::preset("tiny", "l", [48, 112], 112).unwrap();
    v.learning_rate = f64::INFINITY;
    refused(v.validate(), "learning_rate");
    v.learning_rate = 1e-3;
    v.betas = [0.5, 1.0];
    refused(v.validate(), "betas");
    let mut r = RetargetTrainConfig::preset("tiny", "c").unwrap();
    r.weights.adv = f64::NAN;
    refused(r.validate(), "weights.adv");
    let mut f = FgdConfig::paper(vec!["a".into(); 2]);
    f.slope = f64::NAN;
    refused(f.validate(), "slope");
    let mut p = ReinforceConfig::paper("d", "r");
    p.max_grad_norm = 0.0;
    refused(p.validate(), "max_grad_norm");
    let mut a = AddSkeletonConfig::new(Path::new("run"), Path::new("bvh"));
    a.learning_rate = 0.0;
    refused(a.validate(), "learning_rate");
    a.learning_rate = 1e-3;
    a.weights.ee_pos = f64::NAN;
    refused(a.validate(), "weights.ee_pos");
}

#[test]
fn a_diffusion_network_that_reads_other_audio_than_its_features_give_is_refused() {
    let mut d = DiffusionTrainConfig::preset("small", 69, 96).unwrap();
    d.validate_stored().unwrap();
    d.features = FeatureSpec::Wavlm { dims: 1024, layer: None, fingerprint: "ab".into(), normalize: true };
    d.validate().unwrap();
    refused(d.validate_stored(), "audio columns");
    d.features = FeatureSpec::Wavlm { dims: 0, layer: None, fingerprint: "ab".into(), normalize: true };
    refused(d.validate(), "WavLM features of 0 dimensions");
    d.features = FeatureSpec::Wavlm { dims: usize::MAX, layer: None, fingerprint: "ab".into(), normalize: true };
    refused(d.validate(), "damaged");
}

#[test]
fn reward_runs_that_make_no_network_or_no_pairs_are_refused() {
    let mut r = RewardTrainConfig::preset("tiny", "l", "vq", 32).unwrap();
    r.levels = vec![18];
    refused(r.validate(), "two corruption levels");
    r.levels = vec![19, 0];
    refused(r.validate(), "two corruption levels");
    r.levels = vec![18, 0];
    r.model.heads = 5;
    refused(r.model.validate(), "heads");
    r.model.heads = 0;
    refused(r.model.validate(), "positive");
    r.model.heads = 4;
    r.model.hidden = 1 << 20;
    refused(r.validate(), "hidden");
    let mut p = ReinforceConfig::paper("d", "r");
    p.sampler_steps = 0;
    refused(p.validate(), "sampler_steps");
}

#[test]
fn damaged_sizes_in_training_configurations_are_refused() {
    let mut v = VqTrainConfig::preset("tiny", "l", [48, 112], 112).unwrap();
    v.model.code_width = Some(0);
    refused(v.validate(), "do not make a network");
    let mut v = VqTrainConfig::preset("tiny", "l", [48, 112], 112).unwrap();
    v.batch_size = usize::MAX;
    refused(v.validate(), "batch_size");
    assert!(VqTrainConfig::preset("tiny", "l", [112, 48], 112).is_none());
    let mut f = FgdConfig::paper(vec!["a".into(); 2]);
    f.fit_input(&[vec![1.0; 6 * 3]]);
    f.input_std[0] = 0.0;
    refused(f.validate(), "standard deviations");
    f.input_std.clear();
    refused(f.validate(), "statistics");
    let mut d = DiffusionTrainConfig::preset("tiny", 69, 96).unwrap();
    d.batch_size = 1 << 40;
    refused(d.validate(), "batch_size");
}
