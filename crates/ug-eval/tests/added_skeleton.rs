//! A skeleton added to the shipped demo model's retargeting run (`add-skeleton`: only its own
//! networks trained, from unpaired synthetic takes of `assets/profiles/mixamo22.toml`) gets
//! gestures from the demo diffusion model with no retraining that follow the speech as well as
//! those of the skeletons the model was trained on: on new held-out espeak-ng speech, the hand
//! speed follows the rules' true hand speed at least 0.8× as well as on ZEGGS and Trinity.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::Path;

use common::{demo, positions};
use ug_data::Style;
use ug_data::synth::gesture::gesture_for_audio;
use ug_data::synth::speech::{Voice, espeak_available, procedural_speech};
use ug_eval::follow::{self, onset_following};
use ug_generate::diffusion::DiffusionRun;
use ug_generate::retarget::RetargetRun;
use ug_motion::{Profile, RotationOrder, WriteOptions, write_bvh};
use ug_train::Silent;
use ug_train::retarget::add::{AddSkeletonConfig, add_skeleton};

#[test]
fn gestures_for_an_added_skeleton_follow_the_speech_like_the_trained_ones() {
    if !demo().join("weights.safetensors").is_file() || !espeak_available() {
        eprintln!("skipping: needs the demo model and espeak-ng");
        return;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let profile = Profile::from_file(&root.join("assets/profiles/mixamo22.toml")).unwrap();
    let rest = profile.rest_skeleton().unwrap();
    let scratch = tempfile::tempdir().unwrap();
    // Four minutes of unpaired training takes: the rules' motion for procedural speech.
    let takes = scratch.path().join("takes");
    std::fs::create_dir_all(&takes).unwrap();
    for i in 0..20 {
        let style = Style::ALL[i % Style::ALL.len()];
        let audio = procedural_speech(12.0, Voice::new([190.0, 120.0][i % 2], style), 500 + i as u64);
        let m = gesture_for_audio(&audio, style, &rest, &profile, RotationOrder::Zxy, 500 + i as u64).unwrap();
        write_bvh(takes.join(format!("{i:02}.bvh")), &m, &WriteOptions::default()).unwrap();
    }
    let base = demo().join("../retarget");
    let out = scratch.path().join("extended");
    let mut config = AddSkeletonConfig::new(&base, &takes);
    config.steps = 300;
    config.learning_rate = 1e-3;
    config.checkpoint_every = 300;
    let clock = std::time::Instant::now();
    add_skeleton(&out, &profile, &config, false, &Silent).unwrap();
    println!("added mixamo22 in {:.0} s", clock.elapsed().as_secs_f64());

    let mut run = DiffusionRun::open(&demo()).unwrap();
    run.use_retarget(RetargetRun::open(&out).unwrap(), &out).unwrap();
    let sampler = run.distilled_sampler().unwrap();
    let clips = common::held_out_clips(scratch.path(), 105.0, false, 900);
    let following = |name: &str| -> f64 {
        let k = run.retarget.skeleton_index(name).unwrap();
        let hands = common::hands(&run, k);
        let mut total = 0.0;
        for (c, (audio, style)) in clips.iter().enumerate() {
            let truth = positions(&common::truth_of(&run, k, audio, *style, 1), &run, k);
            let p = common::generated_positions(&run, k, (audio, *style), c as u64, sampler, truth.frames());
            total += onset_following(&follow::hand_speed(&p, &hands), &follow::hand_speed(&truth, &hands));
        }
        total / clips.len() as f64
    };
    let (zeggs, trinity, added) = (following("zeggs"), following("trinity"), following("mixamo22"));
    println!("hand speed follows the truth: zeggs {zeggs:.3}, trinity {trinity:.3}, added mixamo22 {added:.3}");
    assert!(added >= 0.8 * (zeggs + trinity) / 2.0, "added {added:.3} against zeggs {zeggs:.3}, trinity {trinity:.3}");
}
