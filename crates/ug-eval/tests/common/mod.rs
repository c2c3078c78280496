//! What the tests of the shipped demo model share: its path, joint positions of its motion,
//! the true motion the synthetic rules give for speech, held-out espeak-ng clips, and an FGD
//! network for a skeleton.
#![allow(clippy::unwrap_used, clippy::expect_used, dead_code)]

use std::path::{Path, PathBuf};

use ug_data::Style;
use ug_data::representation::{edge_frames, positions_from_edges};
use ug_data::synth::gesture::gesture_for_audio;
use ug_data::synth::speech::{Voice, espeak_speech, procedural_speech};
use ug_eval::Positions;
use ug_eval::fgd::{FgdConfig, FgdRun};
use ug_generate::diffusion::{DiffusionRun, GenerateOptions};
use ug_models::diffusion::Sampler;
use ug_motion::RotationOrder;
use ug_train::Silent;
use ug_train::fgd::{FgdData, train_fgd};

/// The shipped demo model's diffusion run.
pub fn demo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/demo/diffusion")
}

/// The joint positions of `frames × channels` representation rows of skeleton `k`.
pub fn positions(rows: &[f32], run: &DiffusionRun, k: usize) -> Positions {
    let spec = &run.retarget.skeletons[k].spec;
    let skeleton = spec.skeleton().unwrap();
    let names = (0..skeleton.len()).map(|j| skeleton.name(j).to_string()).collect();
    let data = rows
        .chunks_exact(spec.channels())
        .flat_map(|f| positions_from_edges(f, &skeleton).into_iter().flat_map(|v| [v.x, v.y, v.z]))
        .collect();
    Positions::new(30.0, names, data)
}

/// The true motion (representation rows) the synthetic rules give for `audio` on skeleton `k`.
pub fn truth_of(run: &DiffusionRun, k: usize, audio: &[f32], style: Style, seed: u64) -> Vec<f32> {
    let spec = &run.retarget.skeletons[k].spec;
    let m =
        gesture_for_audio(audio, style, &spec.skeleton().unwrap(), &spec.profile, RotationOrder::Zyx, seed).unwrap();
    edge_frames(&m)
}

/// The joint positions of motion generated for `audio` on skeleton `k` (`sampler`, noise seed
/// `seed`, no gesture units), cut to `frames`.
pub fn generated_positions(
    run: &DiffusionRun,
    k: usize,
    (audio, style): (&[f32], Style),
    seed: u64,
    sampler: Sampler,
    frames: usize,
) -> Positions {
    let options = GenerateOptions { skeleton: k, style, seed, sampler, use_vq: false, ..GenerateOptions::default() };
    let g = run.generate(audio, &options, &|_, _| {}).unwrap();
    positions(&g.motion, run, k).truncated(frames)
}

/// The joints of skeleton `k`'s two hands.
pub fn hands(run: &DiffusionRun, k: usize) -> [usize; 2] {
    let spec = &run.retarget.skeletons[k].spec;
    let skeleton = spec.skeleton().unwrap();
    let ends = &spec.profile.end_effectors;
    [skeleton.find(&ends.left_hand).unwrap(), skeleton.find(&ends.right_hand).unwrap()]
}

/// An FGD network for skeleton `k`, trained in `dir` on synthetic mocap of 24 procedural
/// utterances (other speech than any test's).
pub fn fgd_network(run: &DiffusionRun, k: usize, dir: &Path) -> FgdRun {
    let train: Vec<Positions> = (0..24)
        .map(|i| {
            let style = Style::ALL[i % Style::ALL.len()];
            let audio = procedural_speech(12.0, Voice::new([200.0, 115.0][i % 2], style), 100 + i as u64);
            positions(&truth_of(run, k, &audio, style, 100 + i as u64), run, k)
        })
        .collect();
    let mut config = FgdConfig::paper(train[0].names.clone());
    config.joints = train[0].joints();
    config.fit_input(&train);
    (config.steps, config.checkpoint_every, config.seed) = (200, 200, 1);
    train_fgd(dir, &config, false, &FgdData::from_sequences(&train, &[], &config), &Silent).unwrap();
    FgdRun::open(dir).unwrap()
}

/// Six held-out 12 s espeak-ng utterances, one in each of six styles, made in `dir`: clip c has
/// a voice of `pitch` + 20·c Hz, a male voice where c is even when `male_even` (odd otherwise),
/// and seed `seed` + c.
pub fn held_out_clips(dir: &Path, pitch: f64, male_even: bool, seed: u64) -> Vec<(Vec<f32>, Style)> {
    let styles = [Style::Neutral, Style::Happy, Style::Angry, Style::Relaxed, Style::Sad, Style::Old];
    styles
        .iter()
        .enumerate()
        .map(|(c, &style)| {
            let voice = Voice::new(pitch + 20.0 * c as f64, style);
            (espeak_speech(12.0, voice, (c % 2 == 0) == male_even, seed + c as u64, dir).unwrap(), style)
        })
        .collect()
}
