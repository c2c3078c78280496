//! The generation API against the embedded demo model: the runnable example writes a BVH that
//! Blender-style readers accept, streaming window by window gives exactly the windows of the
//! whole-file rollout, and the pipeline's BVH equals the one the steps give when run by hand.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use ug_generate::diffusion::{GenerateOptions, WindowStream};
use ug_generate::{Generator, Layout, Request, Speech};
use ug_models::diffusion::Sampler;
use ug_motion::{ReadOptions, read_bvh};

fn clip() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/speech/speech.wav")
}

/// The example binary, built by `cargo test` beside the test binaries (`deps/..`).
fn example() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let dir = exe.parent()?.parent()?.join("examples");
    let path = dir.join(format!("generate{}", std::env::consts::EXE_SUFFIX));
    path.is_file().then_some(path)
}

#[test]
fn the_example_writes_a_bvh_of_the_clip() {
    let Some(example) = example() else {
        panic!("the example binary is missing: `cargo test` builds examples beside the test binaries");
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("zeggs.bvh");
    let status = std::process::Command::new(example).arg(clip()).arg(&out).arg("trinity").status().unwrap();
    assert!(status.success());
    let file = read_bvh(&out, &ReadOptions::default()).unwrap();
    let seconds = Speech::from_wav(clip()).unwrap().seconds();
    assert_eq!(file.motion.frames(), (seconds * 30.0).round() as usize);
    assert!(file.motion.skeleton().find("Hips").is_some());
}

#[test]
fn streaming_window_by_window_gives_the_rollout_windows() {
    let generator = Generator::demo().unwrap();
    let run = generator.run();
    // Three times the 4 s clip: several windows.
    let speech = Speech { samples: Speech::from_wav(clip()).unwrap().samples.repeat(3) };
    let options = GenerateOptions { sampler: Sampler::Ddim { steps: 10, eta: 0.0 }, seed: 3, ..Default::default() };
    let whole = run.rollout(run.model(), &speech.samples, &options, &|_, _| {}).unwrap();
    assert_eq!(whole.len(), run.windows_for(speech.samples.len()));
    assert!(whole.len() >= 2, "the clip should need several windows");
    // Feed only the samples each window reads, as a live caller would have them.
    let mut stream = WindowStream::new(run, run.model(), &options).unwrap();
    for (i, expected) in whole.iter().enumerate() {
        assert_eq!(stream.index(), i);
        let have = (stream.samples_needed().max(0) as usize).min(speech.samples.len());
        let got = stream.next_window(&speech.samples[..have]).unwrap();
        assert_eq!(got.start_sample, expected.start_sample);
        assert_eq!(got.seed, expected.seed, "window {i}: seed frames");
        assert_eq!(got.x0, expected.x0, "window {i}: sampled frames");
    }
}

#[test]
fn the_pipeline_matches_its_steps_run_by_hand() {
    let generator = Generator::demo().unwrap();
    let speech = Speech::from_wav(clip()).unwrap();
    let k = generator.skeleton("ZEGGS").unwrap();
    let options = GenerateOptions { skeleton: k, sampler: Sampler::Ddim { steps: 10, eta: 0.0 }, ..Default::default() };
    let request = Request { options: options.clone(), layout: Layout::Skeleton, ..Request::default() };
    let output = generator.generate(&speech, &request, &|_, _| {}).unwrap();
    // By hand: sample, decode on the skeleton, convert to its own joints.
    let run = generator.run();
    let generated = run.generate(&speech.samples, &options, &|_, _| {}).unwrap();
    let target = run.retarget.skeletons[k].spec.skeleton().unwrap();
    let by_hand = ug_data::representation::motion_from_edges(&generated.motion, &target, 1.0 / 30.0).unwrap();
    assert_eq!(output.generated.latent, generated.latent);
    assert_eq!(output.motion.frames(), by_hand.frames());
    let mut bvh = Vec::new();
    ug_motion::bvh::write_bvh_to(&mut bvh, &by_hand, &ug_motion::WriteOptions::default()).unwrap();
    assert_eq!(output.bvh().unwrap(), bvh);
    assert_eq!(output.skeleton, "zeggs");
    assert!(output.ik.is_none());
    // The world positions are the motion's forward kinematics.
    assert_eq!(output.positions().frames(), output.motion.frames());
    // Bad input names the problem.
    let err = generator.skeleton("beat").unwrap_err().to_string();
    assert!(err.contains("unknown skeleton 'beat'") && err.contains("zeggs"), "{err}");
}

#[test]
fn speech_at_another_rate_is_resampled() {
    let speech = Speech::from_wav(clip()).unwrap();
    let up = ug_audio::resample(&speech.samples, 16_000, 48_000).unwrap();
    let back = Speech::from_samples(&up, 48_000).unwrap();
    assert!((back.samples.len() as i64 - speech.samples.len() as i64).abs() <= 2);
    assert!(Speech::from_samples(&speech.samples, 0).is_err());
}
