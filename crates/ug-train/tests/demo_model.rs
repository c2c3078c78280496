//! The shipped demo model (`models/demo`, trained on the synthetic corpus by
//! `scripts/train_demo.sh`) on new synthetic speech, where the true gestures are known: the
//! synthetic rules start an arm stroke at every audio onset, so the true hand speed is a train of
//! stroke-shaped peaks following the onsets. A generated motion's hand-speed peaks must follow
//! the onsets of its own audio better than those of a motion generated for the same audio
//! cut into pieces and shuffled (same sounds, onsets elsewhere).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand::seq::SliceRandom;
use ug_data::Style;
use ug_data::representation::{edge_frames, positions_from_edges};
use ug_data::synth::gesture::gesture_for_audio;
use ug_data::synth::speech::{Voice, espeak_available, espeak_speech};
use ug_generate::diffusion::{DiffusionRun, GenerateOptions};
use ug_models::diffusion::Sampler;
use ug_motion::RotationOrder;

fn demo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/demo/diffusion")
}

/// Summed speed (cm/s) of both hands per frame of `frames × channels` representation rows.
fn hand_speed(rows: &[f32], run: &DiffusionRun, k: usize) -> Vec<f64> {
    let spec = &run.retarget.skeletons[k].spec;
    let skeleton = spec.skeleton().unwrap();
    let ends = &spec.profile.end_effectors;
    let hands = [skeleton.find(&ends.left_hand).unwrap(), skeleton.find(&ends.right_hand).unwrap()];
    let positions: Vec<_> = rows.chunks_exact(spec.channels()).map(|f| positions_from_edges(f, &skeleton)).collect();
    let mut speed: Vec<f64> =
        positions.windows(2).map(|w| hands.iter().map(|&h| (w[1][h] - w[0][h]).norm() * 30.0).sum()).collect();
    speed.push(*speed.last().unwrap_or(&0.0));
    speed
}

/// Pearson correlation of `a` and `b` shifted by `lag` frames (b later), over their overlap.
fn correlation(a: &[f64], b: &[f64], lag: isize) -> f64 {
    let pairs: Vec<(f64, f64)> = (0..a.len())
        .filter_map(|i| {
            let j = i as isize + lag;
            (j >= 0 && (j as usize) < b.len()).then(|| (a[i], b[j as usize]))
        })
        .collect();
    let n = pairs.len() as f64;
    let (ma, mb) = (pairs.iter().map(|p| p.0).sum::<f64>() / n, pairs.iter().map(|p| p.1).sum::<f64>() / n);
    let cov: f64 = pairs.iter().map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = pairs.iter().map(|(x, _)| (x - ma).powi(2)).sum();
    let vb: f64 = pairs.iter().map(|(_, y)| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt().max(1e-12)
}

/// How well the hand speed `generated` follows the onset-driven true hand speed `truth`: the best
/// correlation over lags of up to ±0.2 s.
fn onset_following(generated: &[f64], truth: &[f64]) -> f64 {
    (-6..=6).map(|lag| correlation(truth, generated, lag)).fold(f64::NEG_INFINITY, f64::max)
}

/// The fraction of the generated motion's hand-speed peaks that land on a true stroke peak
/// (within 0.1 s). Generated peaks: local maxima of the 3-frame moving average above its upper
/// quartile; true peaks: local maxima above a quarter of the true maximum.
fn peak_precision(generated: &[f64], truth: &[f64]) -> f64 {
    let smooth: Vec<f64> = (0..generated.len())
        .map(|i| {
            let (lo, hi) = (i.saturating_sub(1), (i + 2).min(generated.len()));
            generated[lo..hi].iter().sum::<f64>() / (hi - lo) as f64
        })
        .collect();
    let peaks = |s: &[f64], floor: f64| -> Vec<usize> {
        (1..s.len() - 1).filter(|&i| s[i] > s[i - 1] && s[i] >= s[i + 1] && s[i] > floor).collect()
    };
    let quartile = {
        let mut g = smooth.clone();
        g.sort_by(f64::total_cmp);
        g[g.len() * 3 / 4]
    };
    let top = truth.iter().copied().fold(0.0, f64::max);
    let (t, g) = (peaks(truth, 0.25 * top), peaks(&smooth, quartile));
    let hits = g.iter().filter(|&&j| t.iter().any(|&i| i.abs_diff(j) <= 3)).count();
    hits as f64 / g.len().max(1) as f64
}

/// `audio` cut into 0.6 s pieces in a fixed random order.
fn shuffled(audio: &[f32]) -> Vec<f32> {
    let mut pieces: Vec<&[f32]> = audio.chunks(9_600).collect();
    pieces.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(9));
    pieces.concat()
}

#[test]
fn generated_arm_speed_follows_the_audio_onsets() {
    if !demo().join("weights.safetensors").is_file() {
        eprintln!("skipping: {} has no demo model (run scripts/train_demo.sh)", demo().display());
        return;
    }
    if !espeak_available() {
        eprintln!("skipping: espeak-ng is not installed (the demo model was trained on espeak-ng speech)");
        return;
    }
    let run = DiffusionRun::open(&demo()).unwrap();
    let scratch = tempfile::tempdir().unwrap();
    let (mut real, mut shuf, mut hits_real, mut hits_shuf) = (vec![], vec![], vec![], vec![]);
    let (mut recon, mut rules) = (vec![], vec![]);
    for clip in 0..8 {
        let name = ["zeggs", "trinity"][clip % 2];
        let k = run.retarget.skeleton_index(name).unwrap();
        let style = [
            Style::Neutral,
            Style::Happy,
            Style::Angry,
            Style::Neutral,
            Style::Relaxed,
            Style::Angry,
            Style::Happy,
            Style::Relaxed,
        ][clip];
        let audio = espeak_speech(
            12.0,
            Voice::new(110.0 + 20.0 * clip as f64, style),
            clip % 4 < 2,
            500 + clip as u64,
            scratch.path(),
        )
        .unwrap();
        let spec = &run.retarget.skeletons[k].spec;
        let truth_motion =
            gesture_for_audio(&audio, style, &spec.skeleton().unwrap(), &spec.profile, RotationOrder::Zyx, 1).unwrap();
        let truth_rows = edge_frames(&truth_motion);
        let truth = hand_speed(&truth_rows, &run, k);
        // What the latent keeps: the true motion encoded and decoded on its own skeleton.
        let c = spec.channels();
        let usable = truth_rows.len() / c / 4 * 4 * c;
        let decoded = hand_speed(&run.retarget.retarget(k, k, &truth_rows[..usable]), &run, k);
        recon.push(onset_following(&decoded, &truth));
        // What a perfect model could reach: another draw of the rules for the same speech.
        let redraw =
            gesture_for_audio(&audio, style, &spec.skeleton().unwrap(), &spec.profile, RotationOrder::Zyx, 2).unwrap();
        rules.push(onset_following(&hand_speed(&edge_frames(&redraw), &run, k), &truth));
        let options = GenerateOptions {
            skeleton: k,
            style,
            style_to: None,
            guidance: None,
            seed: clip as u64,
            sampler: Sampler::Ddim { steps: 25, eta: 0.0 },
            seed_gesture: None,
            use_vq: false,
            force_codes: Vec::new(),
            audio_features: None,
            window_wavlm: None,
            compat_style_relaxed3: false,
        };
        let speed_of = |audio: &[f32]| {
            let g = run.generate(audio, &options, &|_, _| {}).unwrap();
            let mut s = hand_speed(&g.motion, &run, k);
            s.truncate(truth.len());
            s
        };
        let (a, b) = (speed_of(&audio), speed_of(&shuffled(&audio)));
        real.push(onset_following(&a, &truth));
        shuf.push(onset_following(&b, &truth));
        hits_real.push(peak_precision(&a, &truth));
        hits_shuf.push(peak_precision(&b, &truth));
        println!(
            "clip {clip} ({name}, {style:?}): correlation with the onset-driven hand speed {:.3} (shuffled audio {:.3}); generated peaks on true strokes {:.2} (shuffled {:.2})",
            real[clip], shuf[clip], hits_real[clip], hits_shuf[clip]
        );
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    println!(
        "mean: correlation {:.3} vs {:.3} shuffled (the true motion encoded and decoded: {:.3}; another draw of the rules: {:.3}); peaks on strokes {:.2} vs {:.2}",
        mean(&real),
        mean(&shuf),
        mean(&recon),
        mean(&rules),
        mean(&hits_real),
        mean(&hits_shuf)
    );
    // Measured with the shipped model: correlation 0.365 vs 0.118, higher in all 8 clips; peaks
    // on strokes 0.82 vs 0.74 (the true motion encoded and decoded: 0.823, another draw of the
    // rules: 0.868). The relative thresholds keep about a third of each margin in reserve; the
    // absolute one holds the model near the 0.35 it was trained to reach.
    let wins = real.iter().zip(&shuf).filter(|(r, s)| r > s).count();
    assert!(mean(&real) >= 0.34, "correlation {:.3} with the onset-driven hand speed", mean(&real));
    assert!(wins >= 7, "the real audio's motion follows its onsets better in only {wins} of 8 clips");
    assert!(mean(&real) > mean(&shuf) + 0.1, "correlation {:.3} vs {:.3} for shuffled audio", mean(&real), mean(&shuf));
    assert!(mean(&hits_real) > mean(&hits_shuf) + 0.05, "peaks {:.2} vs {:.2}", mean(&hits_real), mean(&hits_shuf));
}
