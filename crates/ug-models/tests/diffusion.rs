//! The denoiser's size (SPEC §5.3), the samplers against each other, and guidance endpoints.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use burn::module::Module;
use burn::tensor::{Device, Distribution, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use ug_models::diffusion::{CosineSchedule, Denoiser, DenoiserConfig, Guidance, Sampler, sample};

#[test]
fn paper_parameter_counts_match_spec() {
    let dev = Device::flex();
    assert_eq!(Denoiser::new(&DenoiserConfig::paper(363, 1024), &dev).unwrap().num_params(), 7_268_331);
    assert_eq!(Denoiser::new(&DenoiserConfig::paper(363, 96), &dev).unwrap().num_params(), 7_208_939);
}

/// DDIM over all 1000 steps with η = 1 is DDPM: the same mean coefficients and noise at every
/// step, so the same distribution.
#[test]
fn ddim_1000_eta_1_is_ddpm() {
    let s = CosineSchedule::new();
    for i in 0..1000 {
        let p = s.ddpm(i);
        let d = s.ddim(i, i.checked_sub(1), 1.0);
        assert!(
            (p.c1 - d.a).abs() < 1e-9 && (p.c2 - d.b).abs() < 1e-9 && (p.sigma - d.sigma).abs() < 1e-9,
            "step {i}: {p:?} vs {d:?}"
        );
    }
    // η = 0 adds no noise after the start.
    assert!((0..50).all(|k| s.ddim(k * 20, k.checked_sub(1).map(|p| p * 20), 0.0).sigma == 0.0));
}

fn setup() -> (Denoiser, ug_models::diffusion::Condition, ug_models::diffusion::Condition, Device) {
    let dev = Device::flex();
    let cfg = DenoiserConfig::tiny(12, 5);
    let model = Denoiser::new(&cfg, &dev).unwrap();
    let audio = Tensor::<3>::random([1, 36, 5], Distribution::Normal(0.0, 1.0), &dev);
    let seed = Tensor::<3>::random([1, 12, 6], Distribution::Normal(0.0, 1.0), &dev);
    let one = Tensor::<1>::ones([1], &dev);
    let style = |k: usize| {
        let mut v = vec![0.0f32; 7];
        v[k] = 1.0;
        Tensor::<2>::from_data(burn::tensor::TensorData::new(v, [1, 7]), &dev)
    };
    let c1 = model.condition(audio.clone(), style(0), seed.clone(), one.clone(), one.clone());
    let c2 = model.condition(audio, style(4), seed, one.clone(), one);
    (model, c1, c2, dev)
}

fn run(
    model: &Denoiser,
    c: &ug_models::diffusion::Condition,
    g: Option<&Guidance>,
    sampler: Sampler,
    seed: u64,
) -> Vec<f32> {
    let s = CosineSchedule::new();
    sample(model, &s, sampler, c, g, [12, 36], &mut ChaCha8Rng::seed_from_u64(seed))
        .into_data()
        .try_to_vec::<f32>()
        .unwrap()
}

#[test]
fn same_seed_same_sample_and_guidance_endpoints() {
    let (model, c1, c2, _) = setup();
    let ddim = Sampler::Ddim { steps: 20, eta: 0.0 };
    let a = run(&model, &c1, None, ddim, 7);
    assert_eq!(a, run(&model, &c1, None, ddim, 7));
    assert_ne!(a, run(&model, &c1, None, ddim, 8));
    assert!(a.iter().all(|v| v.is_finite()));
    // The guided path (both conditions as a batch of two) at γ = 1 reproduces c1 alone and at
    // γ = 0 c2 alone; between them the result differs from both.
    let b = run(&model, &c2, None, ddim, 7);
    let g = |gamma| Guidance { other: c2.clone(), gamma };
    let near = |x: &[f32], y: &[f32]| x.iter().zip(y).all(|(p, q)| (p - q).abs() < 1e-4);
    assert!(near(&run(&model, &c1, Some(&g(1.0)), ddim, 7), &a));
    assert!(near(&run(&model, &c1, Some(&g(0.0)), ddim, 7), &b));
    let mid = run(&model, &c1, Some(&g(0.5)), ddim, 7);
    assert!(mid != a && mid != b);
    // DDPM runs too.
    let p = run(&model, &c1, None, Sampler::Ddpm, 7);
    assert!(p.iter().all(|v| v.is_finite()));
}
