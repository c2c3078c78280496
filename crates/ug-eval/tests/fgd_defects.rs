//! FGD must notice what a viewer notices. An FGD network is trained on the skeleton's own joints
//! (the default layout) of synthetic ZEGGS mocap; two independent sets of synthetic mocap give
//! the spread FGD shows between two samples of the truth. Copies of the second set with planted
//! defects must each score far above that spread:
//!
//! - legs spread into a lunge (one thigh forward, one back);
//! - the lower body frozen (legs and root held at their first frame);
//! - frames shuffled in blocks of a sixth of a second.
//!
//! A fourth defect, the upper body taken from another take (the lower body kept), is measured
//! and printed but not asserted: each half of the body is then plausible motion of the same
//! kind, and FGD, which never sees the speech, scores it like the truth (0.8× the spread here,
//! even with the synthetic rules' pelvis turn and knee bounce on each stroke). Speech-aware
//! measures are what notice it.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use rand::SeedableRng;
use rand::seq::SliceRandom;
use ug_data::Style;
use ug_data::synth::gesture::gesture_for_audio;
use ug_data::synth::speech::{Voice, procedural_speech};
use ug_eval::fgd::{FgdConfig, FgdRun};
use ug_eval::load::{Layout, positions_of_motion};
use ug_eval::{Positions, frechet};
use ug_motion::{Axis, Motion, Profile, ProfileSet, RotationOrder};
use ug_train::Silent;
use ug_train::fgd::{FgdData, train_fgd};

fn profile() -> Profile {
    ProfileSet::builtin().get("zeggs").cloned().unwrap()
}

/// `n` synthetic takes of `seconds` from seed `base` on, cycling through the styles.
fn takes(base: u64, n: usize, seconds: f64) -> Vec<Motion> {
    let p = profile();
    let skeleton = p.rest_skeleton().unwrap();
    (0..n)
        .map(|i| {
            let style = Style::ALL[i % Style::ALL.len()];
            let seed = base + i as u64;
            let audio = procedural_speech(seconds, Voice::new([200.0, 115.0][i % 2], style), seed);
            gesture_for_audio(&audio, style, &skeleton, &p, RotationOrder::Zyx, seed).unwrap()
        })
        .collect()
}

/// Joints of the lower body: the root and everything below the two hip joints.
fn lower_body(m: &Motion) -> Vec<usize> {
    let s = m.skeleton();
    let p = profile();
    let [lf, rf, ..] = p.end_effector_indices(s).unwrap();
    let mut out = vec![0];
    for foot in [lf, rf] {
        let mut j = foot;
        while let Some(parent) = s.parent(j) {
            out.push(j);
            j = parent;
        }
    }
    out
}

/// A copy of `m` with its rotations and root positions changed frame by frame.
fn edited(m: &Motion, edit: impl Fn(usize, &mut [ug_motion::Quat], &mut ug_motion::Vec3)) -> Motion {
    let n = m.skeleton().len();
    let mut rotations = Vec::with_capacity(m.frames() * n);
    let mut root = Vec::with_capacity(m.frames());
    for f in 0..m.frames() {
        let mut pose: Vec<_> = (0..n).map(|j| m.rotation(f, j)).collect();
        let mut r = m.translation(f, 0);
        edit(f, &mut pose, &mut r);
        rotations.extend(pose);
        root.push(r);
    }
    let mut translations = vec![None; n];
    translations[0] = Some(root);
    Motion::new(m.skeleton().clone(), m.rotation_orders().to_vec(), m.frame_time(), rotations, translations).unwrap()
}

fn lunge(m: &Motion) -> Motion {
    let s = m.skeleton();
    let (l, r) = (s.find("LeftUpLeg").unwrap(), s.find("RightUpLeg").unwrap());
    edited(m, |_, pose, _| {
        pose[l] = Axis::X.rotation(-18.0) * pose[l];
        pose[r] = Axis::X.rotation(18.0) * pose[r];
    })
}

fn frozen_lower_body(m: &Motion) -> Motion {
    let lower = lower_body(m);
    let (first, root) = ((0..m.skeleton().len()).map(|j| m.rotation(0, j)).collect::<Vec<_>>(), m.translation(0, 0));
    edited(m, |_, pose, r| {
        for &j in &lower {
            pose[j] = first[j];
        }
        *r = root;
    })
}

fn shuffled(m: &Motion, seed: u64) -> Motion {
    let mut blocks: Vec<usize> = (0..m.frames().div_ceil(5)).collect();
    blocks.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
    let order: Vec<usize> =
        blocks.iter().flat_map(|b| (b * 5..(b * 5 + 5).min(m.frames())).collect::<Vec<_>>()).collect();
    edited(m, |f, pose, r| {
        let g = order[f];
        for (j, q) in pose.iter_mut().enumerate() {
            *q = m.rotation(g, j);
        }
        *r = m.translation(g, 0);
    })
}

fn upper_from(m: &Motion, other: &Motion) -> Motion {
    let lower = lower_body(m);
    let frames = other.frames();
    edited(m, |f, pose, _| {
        for (j, q) in pose.iter_mut().enumerate() {
            if !lower.contains(&j) {
                *q = other.rotation(f % frames, j);
            }
        }
    })
}

#[test]
fn planted_defects_raise_fgd_far_above_the_spread_of_the_truth() {
    let positions = |ms: &[Motion]| -> Vec<Positions> { ms.iter().map(positions_of_motion).collect() };
    let train = positions(&takes(100, 24, 12.0));
    let (a, b) = (takes(500, 10, 16.0), takes(700, 10, 16.0));
    let mut config = FgdConfig::paper(train[0].names.clone());
    assert_eq!(config.layout, Layout::Skeleton, "FGD networks read the skeleton's own joints by default");
    config.joints = train[0].joints();
    config.fit_input(&train);
    (config.steps, config.checkpoint_every, config.seed) = (200, 200, 1);
    let data = FgdData::from_sequences(&train, &[], &config);
    let dir = tempfile::tempdir().unwrap();
    train_fgd(&dir.path().join("fgd"), &config, false, &data, &Silent).unwrap();
    let run = FgdRun::open(&dir.path().join("fgd")).unwrap();
    let feats = |ps: &[Positions]| -> Vec<Vec<f64>> { ps.iter().flat_map(|p| run.features(p).unwrap()).collect() };
    let truth = feats(&positions(&a));
    let fgd = |ms: Vec<Motion>| frechet::frechet_of_features(&truth, &feats(&positions(&ms)));
    let spread = fgd(b.clone());
    let defects = [
        ("legs spread", fgd(b.iter().map(lunge).collect())),
        ("lower body frozen", fgd(b.iter().map(frozen_lower_body).collect())),
        ("frames shuffled", fgd(b.iter().enumerate().map(|(i, m)| shuffled(m, i as u64)).collect())),
        (
            "upper body from another take",
            fgd(b.iter().enumerate().map(|(i, m)| upper_from(m, &b[(i + 3) % b.len()])).collect()),
        ),
    ];
    println!("FGD between two independent sets of ground truth: {spread:.3}");
    for (name, v) in &defects {
        println!("{name}: {v:.3} ({:.1}× the spread)", v / spread);
    }
    for (name, v) in &defects[..3] {
        assert!(*v > 3.0 * spread, "{name}: FGD {v:.3} is not far above the truth's spread {spread:.3}");
    }
}
