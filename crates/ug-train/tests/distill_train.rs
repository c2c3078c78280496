//! Progressive distillation of a tiny denoiser: two rounds (trailing DDIM-8 → 4 → 2). The
//! 2-step student lands much nearer the teacher's 8-step samples, from the same noise, than the
//! undistilled network's own 2-step samples do; an interrupted distillation resumes exactly (in
//! the first round and in the second, whose teacher is the first round's student); generation
//! samples the student through `Sampler::Distilled`; bad settings and a run without a student
//! are refused with a clear message.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::Quiet;

use std::path::Path;

use burn::tensor::{Tensor, TensorData};
use rand::SeedableRng;
use ug_data::Style;
use ug_data::corpus::tensors_from_bytes;
use ug_generate::diffusion::{DISTILLED_DIR, DiffusionRun, DistillConfig, GenerateOptions};
use ug_generate::run::RunDir;
use ug_models::diffusion::{CosineSchedule, Denoiser, Sampler, sample};
use ug_train::diffusion::{DiffusionTrainConfig, data, distill, train_diffusion};
use ug_train::retarget::encode;

fn train_config(latents: &Path) -> DiffusionTrainConfig {
    let index = encode::LatentIndex::read(latents).unwrap();
    let mut c = DiffusionTrainConfig::preset("tiny", 3 * index.channels + 27, 96).unwrap();
    (c.steps, c.checkpoint_every, c.batch_size, c.seed) = (300, 300, 8, 3);
    // The demo model's options: standardised targets, pooled audio.
    (c.standardise_target, c.pool_audio) = (true, true);
    c.latents = latents.display().to_string();
    c.corpus = index.corpus;
    c.retarget_run = index.run;
    c
}

fn distill_config() -> DistillConfig {
    DistillConfig {
        teacher_steps: 8,
        student_steps: 2,
        steps: 60,
        batch_size: 8,
        learning_rate: 1e-4,
        checkpoint_every: 30,
        keep_checkpoints: 10,
        seed: 5,
        condition_dropout: 0.1,
        latents: String::new(),
    }
}

fn student_of(run: &Path, config: &DiffusionTrainConfig) -> Denoiser {
    let fresh = Denoiser::new(&config.model, &ug_models::default_device()).unwrap();
    ug_train::weights::load_latest(fresh, &RunDir::open(run.join(DISTILLED_DIR)).unwrap(), "student.bpk").unwrap().0
}

/// The sample of `model` with `sampler` for held-out window `i` from noise seed `i`.
fn sample_of(
    model: &Denoiser,
    sampler: Sampler,
    d: &data::DiffusionData,
    c: &DiffusionTrainConfig,
    i: usize,
) -> Vec<f32> {
    let device = ug_models::default_device();
    let (x, t, sf) = (d.x_dim, c.model.window, c.model.seed_frames);
    let w = &d.val;
    let seed: Vec<f32> = w.x0[i].chunks_exact(t).flat_map(|row| row[..sf].to_vec()).collect();
    let style: Vec<f32> = (0..7).map(|k| if k == w.style[i] { 1.0 } else { 0.0 }).collect();
    let one = Tensor::<1>::from_data(TensorData::new(vec![1.0f32], [1]), &device);
    let cond = model.condition(
        Tensor::from_data(TensorData::new(w.audio[i].clone(), [1, t, d.audio_mean.len()]), &device),
        Tensor::from_data(TensorData::new(style, [1, 7]), &device),
        Tensor::from_data(TensorData::new(seed, [1, x, sf]), &device),
        one.clone(),
        one,
    );
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(100 + i as u64);
    let s = sample(model, &CosineSchedule::new(), sampler, &cond, None, [x, t], &mut rng);
    s.into_data().try_to_vec::<f32>().unwrap()
}

fn rms(a: &[f32], b: &[f32]) -> f64 {
    (a.iter().zip(b).map(|(x, y)| f64::from(x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
}

#[test]
fn a_distilled_student_samples_like_its_teacher_in_a_quarter_of_the_steps() {
    let dir = tempfile::tempdir().unwrap();
    let latents = common::latents(dir.path(), 1.0, 8, 40);
    let run = dir.path().join("diffusion");
    let train = train_config(&latents);
    train_diffusion(&run, &train, false, &Quiet).unwrap();

    // Refused before anything is written: a step ratio that is not a power of two, and a
    // retargeting run in place of a diffusion run.
    let bad = DistillConfig { teacher_steps: 6, student_steps: 4, ..distill_config() };
    let err = distill(&run, &bad, false, &Quiet).err().unwrap().to_string();
    assert!(err.contains("teacher steps 6 must be the student's 4 times 2, 4, 8"), "{err}");
    assert!(!run.join(DISTILLED_DIR).exists());
    let err = distill(&dir.path().join("retarget"), &distill_config(), false, &Quiet).err().unwrap().to_string();
    assert!(err.contains("not a diffusion run"), "{err}");
    // Sampling a run without a student through its distilled sampler.
    let base_run = DiffusionRun::open(&run).unwrap();
    assert_eq!(base_run.distilled_steps(), None);
    let err = base_run.distilled_sampler().err().unwrap().to_string();
    assert!(err.contains("unigesture train distill"), "{err}");
    let speech =
        ug_data::synth::speech::procedural_speech(6.0, ug_data::synth::speech::Voice::new(190.0, Style::Neutral), 4);
    let options = GenerateOptions { sampler: Sampler::Distilled { steps: 2 }, use_vq: false, ..Default::default() };
    let err = base_run.generate(&speech, &options, &|_, _| {}).err().unwrap().to_string();
    assert!(err.contains("no distilled sampler"), "{err}");

    let report = distill(&run, &distill_config(), false, &Quiet).unwrap();
    assert_eq!(report.steps_run, 2 * distill_config().steps, "two rounds");
    for file in ["config.toml", "meta.json", "losses.csv", "losses.png", "weights.safetensors"] {
        assert!(run.join(DISTILLED_DIR).join(file).is_file(), "{file}");
    }

    // The student's 2 steps against the teacher's 8 (trailing DDIM on the run's own network),
    // from the same noise, on held-out windows; the undistilled network's own 2 steps as the
    // baseline.
    let d = data::load(&latents, &train, None).unwrap();
    assert!(d.val.len() >= 4, "{} held-out windows", d.val.len());
    let base = base_run.model();
    let student = student_of(&run, &train);
    let (mut to_student, mut to_base, mut scale) = (0.0, 0.0, 0.0);
    for i in 0..4 {
        let teacher = sample_of(base, Sampler::Distilled { steps: 8 }, &d, &train, i);
        let s = sample_of(&student, Sampler::Distilled { steps: 2 }, &d, &train, i);
        let b = sample_of(base, Sampler::Distilled { steps: 2 }, &d, &train, i);
        to_student += rms(&s, &teacher) / 4.0;
        to_base += rms(&b, &teacher) / 4.0;
        scale += rms(&teacher, &vec![0.0; teacher.len()]) / 4.0;
    }
    println!(
        "RMS distance to the teacher's 8-step samples: distilled 2 steps {to_student:.4}, undistilled 2 steps {to_base:.4} (sample RMS {scale:.4})"
    );
    assert!(to_student < 0.8 * to_base, "distilled {to_student:.4} vs undistilled {to_base:.4}");

    // Generation through the run: the student's sampler, and a step count it was not made for.
    let distilled = DiffusionRun::open(&run).unwrap();
    assert_eq!(distilled.distilled_steps(), Some(2));
    let sampler = distilled.distilled_sampler().unwrap();
    assert_eq!(
        (sampler, sampler.evaluations(), sampler.label()),
        (Sampler::Distilled { steps: 2 }, 2, "distilled-2".into())
    );
    let g = distilled.generate(&speech, &GenerateOptions { sampler, ..options.clone() }, &|_, _| {}).unwrap();
    assert_eq!(g.frames, 180);
    assert!(g.motion.iter().all(|v| v.is_finite()));
    let wrong = GenerateOptions { sampler: Sampler::Distilled { steps: 4 }, ..options };
    let err = distilled.generate(&speech, &wrong, &|_, _| {}).err().unwrap().to_string();
    assert!(err.contains("takes 2 steps, not 4"), "{err}");

    // Resume: from step 90 (second round: its teacher comes from the checkpoint) and from
    // step 60 (the round boundary), the same losses and the same student.
    let full = std::fs::read(run.join(DISTILLED_DIR).join("weights.safetensors")).unwrap();
    for from in [90, 60] {
        let copy = dir.path().join(format!("resumed_{from}"));
        copy_dir(&run, &copy);
        let checkpoints = copy.join(DISTILLED_DIR).join("checkpoints");
        for entry in std::fs::read_dir(&checkpoints).unwrap() {
            let p = entry.unwrap().path();
            let step: usize = p.file_name().unwrap().to_str().unwrap().trim_start_matches("step_").parse().unwrap();
            if step > from {
                std::fs::remove_dir_all(p).unwrap();
            }
        }
        std::fs::remove_file(copy.join(DISTILLED_DIR).join("weights.safetensors")).unwrap();
        let resumed = distill(&copy, &distill_config(), true, &Quiet).unwrap();
        assert_eq!(resumed.started_at, from);
        for ((sa, a), (sb, b)) in report.losses.iter().zip(&resumed.losses) {
            assert_eq!(sa, sb);
            for (x, y) in a.iter().zip(b).filter(|(x, _)| x.is_finite()) {
                assert!((x - y).abs() <= 1e-5 * x.abs().max(1e-3), "resumed at {from}, step {sa}: {a:?} vs {b:?}");
            }
        }
        let again = std::fs::read(copy.join(DISTILLED_DIR).join("weights.safetensors")).unwrap();
        let (a, b) = (tensors_from_bytes(&full).unwrap(), tensors_from_bytes(&again).unwrap());
        assert_eq!(a.len(), b.len());
        let mut worst = 0.0f64;
        for (name, (shape, values)) in &a {
            let (other_shape, other) = &b[name];
            assert_eq!(shape, other_shape, "{name}");
            for (x, y) in values.iter().zip(other) {
                worst = worst.max(f64::from((x - y).abs()) / f64::from(x.abs()).max(1e-2));
            }
        }
        println!("resumed at step {from}: largest relative weight difference {worst:.2e}");
        assert!(worst <= 1e-6, "the student resumed at step {from} differs from the uninterrupted one by {worst:.2e}");
    }
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}
