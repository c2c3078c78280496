//! The shipped demo model (`models/demo`, trained on the synthetic corpus by
//! `scripts/train_demo.sh`) on new synthetic speech, where the true gestures are known: the
//! synthetic rules start an arm stroke at every audio onset, so the true hand speed is a train of
//! stroke-shaped peaks following the onsets. A generated motion's hand-speed peaks must follow
//! the onsets of its own audio better than those of a motion generated for the same audio
//! cut into pieces and shuffled (same sounds, onsets elsewhere). Its distilled 4-step sampler
//! must keep the quality of the paper's DDPM-1000 by that measure and by FGD.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{demo, positions};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use ug_data::Style;
use ug_data::representation::edge_frames;
use ug_data::synth::gesture::gesture_for_audio;
use ug_data::synth::speech::{Voice, espeak_available, espeak_speech};
use ug_eval::Positions;
use ug_eval::follow::{self, onset_following, peak_precision};
use ug_generate::diffusion::{DiffusionRun, GenerateOptions};
use ug_models::diffusion::Sampler;
use ug_motion::RotationOrder;

/// Summed speed (cm/s) of both hands per frame of `frames × channels` representation rows.
fn hand_speed(rows: &[f32], run: &DiffusionRun, k: usize) -> Vec<f64> {
    follow::hand_speed(&positions(rows, run, k), &common::hands(run, k))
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
            seed: clip as u64,
            sampler: Sampler::Ddim { steps: 25, eta: 0.0 },
            use_vq: false,
            ..GenerateOptions::default()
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

/// Hand-speed following and FGD of DDPM-1000 and of the distilled sampler, for one seed set.
type SeedSet = [(f64, f64); 2];

/// DDPM-1000 against the demo model's distilled sampler on new synthetic speech whose true
/// gestures the rules give, on the ZEGGS skeleton, for each set of sampling seeds (set `s` draws
/// clip `c`'s noise from seed `c + 1000·s`): how the hand speed follows the true hand speed (as
/// above), and FGD to the true motion with an FGD network trained on other synthetic mocap of the
/// skeleton. `None` (with the reason printed) when the model or espeak-ng is missing.
fn distilled_against_ddpm(sets: std::ops::Range<u64>) -> Option<(Sampler, Vec<SeedSet>)> {
    if !demo().join("weights.safetensors").is_file() || !espeak_available() {
        eprintln!("skipping: needs the demo model and espeak-ng (see the test above)");
        return None;
    }
    let run = DiffusionRun::open(&demo()).unwrap();
    let Ok(distilled) = run.distilled_sampler() else {
        panic!("the demo model has no distilled sampler: scripts/train_demo.sh makes it");
    };
    let k = run.retarget.skeleton_index("zeggs").unwrap();
    let truth_of = |audio: &[f32], style: Style, seed: u64| common::truth_of(&run, k, audio, style, seed);
    let scratch = tempfile::tempdir().unwrap();
    let fgd_net = common::fgd_network(&run, k, &scratch.path().join("fgd"));
    let features =
        |ps: &[Positions]| -> Vec<Vec<f64>> { ps.iter().flat_map(|p| fgd_net.features(p).unwrap()).collect() };

    // Held-out speech: its true motion, and another draw of the rules for the spread of the truth.
    let clips = common::held_out_clips(scratch.path(), 110.0, true, 700);
    let truth: Vec<Vec<f32>> = clips.iter().map(|(a, s)| truth_of(a, *s, 1)).collect();
    let truth_positions: Vec<Positions> = truth.iter().map(|t| positions(t, &run, k)).collect();
    let truth_features = features(&truth_positions);
    let redraw: Vec<Positions> = clips.iter().map(|(a, s)| positions(&truth_of(a, *s, 2), &run, k)).collect();
    let spread = ug_eval::frechet::frechet_of_features(&truth_features, &features(&redraw));
    let hands = common::hands(&run, k);
    let measure = |sampler: Sampler, set: u64| -> (f64, f64) {
        let mut generated = Vec::new();
        let mut following = 0.0;
        for (c, (audio, style)) in clips.iter().enumerate() {
            let frames = truth_positions[c].frames();
            let seed = c as u64 + 1000 * set;
            let p = common::generated_positions(&run, k, (audio, *style), seed, sampler, frames);
            let true_speed = follow::hand_speed(&truth_positions[c], &hands);
            following += onset_following(&follow::hand_speed(&p, &hands), &true_speed) / clips.len() as f64;
            generated.push(p);
        }
        (following, ug_eval::frechet::frechet_of_features(&truth_features, &features(&generated)))
    };
    let results: Vec<SeedSet> = sets
        .map(|set| {
            let (ddpm, fast) = (measure(Sampler::Ddpm, set), measure(distilled, set));
            println!(
                "seed set {set}: hand speed follows the truth: DDPM-1000 {:.3}, {} {:.3}; FGD to the truth: DDPM-1000 {:.2}, {} {:.2} (another draw of the rules: {spread:.2})",
                ddpm.0,
                distilled.label(),
                fast.0,
                ddpm.1,
                distilled.label(),
                fast.1
            );
            [ddpm, fast]
        })
        .collect();
    Some((distilled, results))
}

/// The demo model's distilled sampler (`unigesture train distill`: 4 network evaluations per
/// window) against the paper's DDPM-1000 (1000) on the first set of seeds: the hand speed's
/// following within 5% of DDPM-1000's, FGD within 10% (one set's FGD varies by a few percent
/// with the seeds; the test below averages sixteen).
#[test]
fn the_distilled_sampler_keeps_ddpm_quality_in_four_evaluations() {
    let Some((distilled, results)) = distilled_against_ddpm(0..1) else { return };
    let [ddpm, fast] = results[0];
    // Measured with the shipped model (16 → 4 steps, 2 × 600 steps): following 0.380 vs 0.379,
    // FGD 35.8 vs 33.6 (+6.6%). The undistilled network on the same 4 trailing steps: 0.384,
    // 36.3; on the reference's evenly spaced DDIM-4 grid, 0.301, 37.5.
    assert!(
        fast.0 >= 0.95 * ddpm.0,
        "{}: hand speed following {:.3} vs DDPM-1000's {:.3}",
        distilled.label(),
        fast.0,
        ddpm.0
    );
    assert!(fast.1 <= 1.10 * ddpm.1, "{}: FGD {:.2} vs DDPM-1000's {:.2}", distilled.label(), fast.1, ddpm.1);
}

/// The same over sixteen sets of sampling seeds (about four minutes on two cores, so run by hand):
/// the mean FGD within 5% of DDPM-1000's and the mean hand-speed following at least 95% of it.
#[test]
#[ignore = "about 4 minutes on 2 cores: cargo test --release --workspace --test demo_model -- --ignored"]
fn over_sixteen_seed_sets_the_distilled_sampler_is_within_five_percent_of_ddpm() {
    let Some((distilled, results)) = distilled_against_ddpm(0..16) else { return };
    let mean = |of: fn(&SeedSet) -> f64| results.iter().map(of).sum::<f64>() / results.len() as f64;
    let (follow_ddpm, fgd_ddpm) = (mean(|r| r[0].0), mean(|r| r[0].1));
    let (follow_fast, fgd_fast) = (mean(|r| r[1].0), mean(|r| r[1].1));
    println!(
        "over {} seed sets: hand speed following DDPM-1000 {follow_ddpm:.3}, {} {follow_fast:.3}; FGD DDPM-1000 {fgd_ddpm:.2}, {} {fgd_fast:.2} ({:+.1}%)",
        results.len(),
        distilled.label(),
        distilled.label(),
        (fgd_fast / fgd_ddpm - 1.0) * 100.0
    );
    assert!(fgd_fast <= 1.05 * fgd_ddpm, "mean FGD {fgd_fast:.2} vs DDPM-1000's {fgd_ddpm:.2}");
    assert!(follow_fast >= 0.95 * follow_ddpm, "mean following {follow_fast:.3} vs DDPM-1000's {follow_ddpm:.3}");
}
