//! Streaming generation ([`ug_generate::stream::Streamer`], 0.4 s of lookahead) against offline
//! generation of the whole file with the same model, sampler and seed, on new synthetic speech
//! whose true gestures the rules give (the measures of `demo_model.rs`): how the hand speed
//! follows the true hand speed, and FGD to the true motion.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{demo, positions};
use ug_data::synth::speech::espeak_available;
use ug_eval::Positions;
use ug_eval::follow::{self, onset_following};
use ug_generate::Layout;
use ug_generate::diffusion::{DiffusionRun, GenerateOptions};
use ug_generate::stream::{StreamConfig, Streamer, default_sampler};

/// Streams `audio` in 0.1 s pieces; returns the representation rows of every frame.
fn stream(run: &DiffusionRun, options: &GenerateOptions, config: &StreamConfig, audio: &[f32]) -> Vec<f32> {
    let mut s = Streamer::new(run, options.clone(), Layout::Virtual, config.clone()).unwrap();
    let mut rows = Vec::new();
    let mut frames = 0;
    for piece in audio.chunks(1600) {
        for c in s.push(piece).unwrap() {
            assert_eq!(c.first_frame, frames, "frames in order without gaps");
            frames += c.motion.frames();
            rows.extend(c.rows);
        }
    }
    for c in s.finish().unwrap() {
        assert_eq!(c.first_frame, frames);
        frames += c.motion.frames();
        rows.extend(c.rows);
    }
    assert_eq!(frames, (audio.len() as f64 / 16_000.0 * 30.0).round() as usize, "the speech's duration");
    rows
}

/// The share of offline generation's hand-speed following that streaming must keep.
const RATIO: f64 = 0.8;

#[test]
fn streamed_motion_keeps_offline_quality() {
    if !demo().join("weights.safetensors").is_file() || !espeak_available() {
        eprintln!("skipping: needs the demo model (scripts/train_demo.sh) and espeak-ng");
        return;
    }
    let run = DiffusionRun::open(&demo()).unwrap();
    let k = run.retarget.skeleton_index("zeggs").unwrap();
    let scratch = tempfile::tempdir().unwrap();
    let fgd_net = common::fgd_network(&run, k, &scratch.path().join("fgd"));
    let features =
        |ps: &[Positions]| -> Vec<Vec<f64>> { ps.iter().flat_map(|p| fgd_net.features(p).unwrap()).collect() };
    let clips = common::held_out_clips(scratch.path(), 120.0, false, 900);
    let truth: Vec<Positions> =
        clips.iter().map(|(a, s)| positions(&common::truth_of(&run, k, a, *s, 1), &run, k)).collect();
    let truth_features = features(&truth);
    let hands = common::hands(&run, k);
    let measure = |make: &dyn Fn(&[f32], &GenerateOptions) -> Vec<f32>| -> (f64, f64) {
        let mut generated = Vec::new();
        let mut following = 0.0;
        for (c, (audio, style)) in clips.iter().enumerate() {
            let options = GenerateOptions {
                skeleton: k,
                style: *style,
                seed: c as u64,
                sampler: default_sampler(&run),
                use_vq: false,
                ..GenerateOptions::default()
            };
            let p = positions(&make(audio, &options), &run, k).truncated(truth[c].frames());
            following += onset_following(&follow::hand_speed(&p, &hands), &follow::hand_speed(&truth[c], &hands))
                / clips.len() as f64;
            generated.push(p);
        }
        (following, ug_eval::frechet::frechet_of_features(&truth_features, &features(&generated)))
    };
    // Two draws of the noise: one draw's following varies by ±0.05 (offline: 0.446, 0.373 and
    // 0.361 for three seed sets).
    let config = StreamConfig::default();
    let (mut offline, mut streamed) = ((0.0, 0.0), (0.0, 0.0));
    let sets = [0u64, 100];
    for shift in sets {
        let with = |o: &GenerateOptions| GenerateOptions { seed: o.seed + shift, ..o.clone() };
        let a = measure(&|audio, o| run.generate(audio, &with(o), &|_, _| {}).unwrap().motion);
        let b = measure(&|audio, o| stream(&run, &with(o), &config, audio));
        println!(
            "seeds +{shift}: hand speed follows the truth offline {:.3}, streamed {:.3}; FGD offline {:.2}, streamed {:.2}",
            a.0, b.0, a.1, b.1
        );
        let n = sets.len() as f64;
        offline = (offline.0 + a.0 / n, offline.1 + a.1 / n);
        streamed = (streamed.0 + b.0 / n, streamed.1 + b.1 / n);
    }
    println!(
        "mean: following offline {:.3}, streamed {:.3} ({:.0}%); FGD offline {:.2}, streamed {:.2} ({:+.1}%)",
        offline.0,
        streamed.0,
        100.0 * streamed.0 / offline.0,
        offline.1,
        streamed.1,
        100.0 * (streamed.1 / offline.1 - 1.0)
    );
    if std::env::var_os("UG_STREAM_VARIANTS").is_some() {
        for (name, c) in [
            ("lookahead 0.8 s", StreamConfig { lookahead: 0.8, ..config.clone() }),
            ("lookahead 0.2 s", StreamConfig { lookahead: 0.2, ..config.clone() }),
            ("cross-fade 3", StreamConfig { crossfade: 3, ..config.clone() }),
            ("hop 3", StreamConfig { hop: 3, ..config.clone() }),
        ] {
            let m = measure(&|audio, options| stream(&run, options, &c, audio));
            println!("{name} (seeds +0): following {:.3}, FGD {:.2}", m.0, m.1);
        }
    }
    // Measured with the shipped model (0.4 s lookahead, a window per latent frame, three windows
    // blended): following 0.359 and 0.347 against offline's 0.446 and 0.365 (87%), FGD 34.93
    // and 35.75 against 34.83 and 34.66 (+1.7%). The bounds are the targets: 80% and +15%.
    assert!(streamed.0 >= RATIO * offline.0, "following {:.3} vs offline {:.3}", streamed.0, offline.0);
    assert!(streamed.1 <= 1.15 * offline.1, "FGD {:.2} vs offline {:.2}", streamed.1, offline.1);
}
