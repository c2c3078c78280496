//! The embedded demo model must stand like the synthetic mocap it was trained on, on every
//! skeleton: for new synthetic speech, the lower-body posture of generated motion (feet distance,
//! hip height, knee angle, foot skating; `ug_eval::posture`) lies within the range of the
//! synthetic mocap's for the same speech, widened by `posture::TOLERANCE`. A lunge (feet far
//! apart, the hips low, knees bent) fails it, as does a frozen crouch or sliding feet. The
//! retargeting network's reconstruction of the same mocap is held to the same range, which
//! tells a decoder at fault from a diffusion model at fault. Motion is measured as written with
//! `--layout skeleton`, one rotation per joint.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use ug_data::Style;
use ug_data::representation::edge_frames;
use ug_data::synth::gesture::gesture_for_audio;
use ug_data::synth::speech::{Voice, espeak_available, espeak_speech, procedural_speech};
use ug_eval::load::{Layout, edge_positions, positions_of_motion};
use ug_eval::posture::{LegJoints, LowerBody, accepted_range, lower_body, outside};
use ug_generate::diffusion::{DiffusionRun, GenerateOptions};
use ug_models::diffusion::Sampler;
use ug_motion::RotationOrder;

fn demo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/demo/diffusion")
}

#[test]
fn generated_lower_body_stands_like_the_mocap_on_every_skeleton() {
    if !demo().join("weights.safetensors").is_file() {
        eprintln!("skipping: {} has no demo model (run scripts/train_demo.sh)", demo().display());
        return;
    }
    let run = DiffusionRun::open(&demo()).unwrap();
    let scratch = tempfile::tempdir().unwrap();
    let styles = [Style::Neutral, Style::Happy, Style::Angry, Style::Relaxed];
    let mut failures = Vec::new();
    for name in ["zeggs", "trinity"] {
        let k = run.retarget.skeleton_index(name).unwrap();
        let spec = &run.retarget.skeletons[k].spec;
        let skeleton = spec.skeleton().unwrap();
        let (mut truth, mut generated, mut reconstructed) = (Vec::new(), Vec::new(), Vec::new());
        for (clip, &style) in styles.iter().enumerate() {
            let voice = Voice::new(110.0 + 30.0 * clip as f64, style);
            let seed = 900 + clip as u64;
            let audio = if espeak_available() {
                espeak_speech(10.0, voice, clip % 2 == 0, seed, scratch.path()).unwrap()
            } else {
                procedural_speech(10.0, voice, seed)
            };
            let take = gesture_for_audio(&audio, style, &skeleton, &spec.profile, RotationOrder::Zyx, seed).unwrap();
            let mocap = positions_of_motion(&take);
            let legs = LegJoints::of(&spec.profile, &skeleton, &mocap).unwrap();
            truth.push(lower_body(&mocap, &legs));
            // The retargeting network alone: the mocap encoded and decoded on its own skeleton.
            let mut edges = edge_frames(&take);
            let c = spec.channels();
            edges.truncate(edges.len() / c / 4 * 4 * c);
            let p = edge_positions(&run.retarget.retarget(k, k, &edges), &skeleton, Layout::Skeleton).unwrap();
            reconstructed.push(lower_body(&p, &LegJoints::of(&spec.profile, &skeleton, &p).unwrap()));
            let options = GenerateOptions {
                skeleton: k,
                style,
                seed: clip as u64,
                sampler: Sampler::Ddim { steps: 25, eta: 0.0 },
                ..GenerateOptions::default()
            };
            let g = run.generate(&audio, &options, &|_, _| {}).unwrap();
            let p = edge_positions(&g.motion, &skeleton, Layout::Skeleton).unwrap();
            generated.push(lower_body(&p, &LegJoints::of(&spec.profile, &skeleton, &p).unwrap()));
        }
        let range = accepted_range(&truth);
        let show = |b: &LowerBody| b.values().map(|v| format!("{v:.2}")).join(" / ");
        for ((t, g), r) in truth.iter().zip(&generated).zip(&reconstructed) {
            println!("{name}: mocap {} | reconstructed {} | generated {}", show(t), show(r), show(g));
        }
        for (kind, set) in [("generated", &generated), ("reconstructed", &reconstructed)] {
            for (clip, g) in set.iter().enumerate() {
                for line in outside(g, &range) {
                    failures.push(format!("{name} clip {clip} {kind}: {line}"));
                }
            }
        }
    }
    assert!(failures.is_empty(), "generated motion does not stand like the mocap:\n{}", failures.join("\n"));
}
