//! The foot-contact IK (`ug_motion::ops::foot_ik`) judged by the evaluation suite's foot-skating
//! metric: injected sliding must fall by a large factor while hands and head stay where they
//! were, and real motion capture must not get worse.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use ug_eval::load::positions_of_motion;
use ug_eval::skating::{Skating, foot_joints, foot_skating};
use ug_motion::ops::{FootIkOptions, foot_ik};
use ug_motion::{Axis, Motion, Profile, ProfileSet, Quat, ReadOptions, read_bvh};

fn skating(m: &Motion) -> Skating {
    let p = positions_of_motion(m);
    foot_skating(&p, &foot_joints(&p), m.fps())
}

fn profile(name: &str) -> Profile {
    ProfileSet::builtin().get(name).cloned().unwrap()
}

/// A standing Trinity skeleton that gestures with spine, arms and head while both feet slide on
/// the floor: the thighs sway sideways and forwards at under the contact threshold's speed.
fn sliding_motion(frames: usize) -> Motion {
    let p = profile("trinity");
    let skeleton = p.rest_skeleton().unwrap();
    let rest = Motion::rest_pose(skeleton.clone(), frames, 1.0 / 30.0).unwrap();
    let n = skeleton.len();
    let find = |name: &str| skeleton.find(name).unwrap();
    let (lthigh, rthigh) = (find("LeftUpLeg"), find("RightUpLeg"));
    let (spine, larm, rarm, neck) = (find("Spine1"), find("LeftArm"), find("RightArm"), find("Neck"));
    let mut rotations = vec![Quat::identity(); frames * n];
    for t in 0..frames {
        let w = 2.0 * std::f64::consts::PI * t as f64 / 60.0;
        let r = &mut rotations[t * n..(t + 1) * n];
        r[lthigh] = Axis::Z.rotation(2.0 * w.sin());
        r[rthigh] = Axis::X.rotation(2.0 * (w + 1.0).sin());
        r[spine] = Axis::Y.rotation(8.0 * (0.7 * w).sin());
        r[larm] = Axis::Z.rotation(-60.0 + 20.0 * (1.3 * w).sin());
        r[rarm] = Axis::Z.rotation(60.0 + 15.0 * (1.1 * w).cos());
        r[neck] = Axis::X.rotation(10.0 * (0.5 * w).sin());
    }
    let translations = (0..n).map(|j| rest.translation_track(j).map(<[_]>::to_vec)).collect();
    Motion::new(skeleton, rest.rotation_orders().to_vec(), 1.0 / 30.0, rotations, translations).unwrap()
}

#[test]
fn injected_sliding_falls_and_hands_and_head_stay() {
    let m = sliding_motion(150);
    let p = profile("trinity");
    let h = p.height(m.skeleton()).unwrap();
    let (fixed, report) = foot_ik(&m, &p, &FootIkOptions { height: h, smooth_root: false }).unwrap();
    let (before, after) = (skating(&m), skating(&fixed));
    println!("sliding: skating {:.3} → {:.3} cm/s; {report:?}", before.speed, after.speed);
    assert!(before.speed > 5.0 && before.contact_steps > 400, "{before:?}");
    assert!(after.speed * 20.0 < before.speed, "{before:?} → {after:?}");
    // Ankles land exactly; toes only as close as the foot's length allows (the mean of positions
    // on an arc is a little nearer the ankle's mean than the foot is long).
    assert!(report.max_residual < 0.05, "{report:?}");

    let (a, b) = (m.fk(), fixed.fk());
    for name in ["LeftHand", "RightHand", "Head", "Neck", "Spine3", "Hips"] {
        let j = m.skeleton().find(name).unwrap();
        for t in 0..m.frames() {
            let d = (a.position(t, j) - b.position(t, j)).norm();
            assert!(d < 1e-3, "{name} moved {d} cm at frame {t}");
        }
    }
    // Bones keep their lengths: the solve only rotates.
    let knee = m.skeleton().find("LeftLeg").unwrap();
    let ankle = m.skeleton().find("LeftFoot").unwrap();
    for t in 0..m.frames() {
        let len = (b.position(t, knee) - b.position(t, ankle)).norm();
        assert!((len - 44.0).abs() < 1e-9, "{len}");
    }
}

#[test]
fn smoothed_root_follows_the_savitzky_golay_trajectory() {
    let mut m = sliding_motion(90);
    // A jittery root: the smoothed one must be the filter's output, feet still pinned.
    let jitter: Vec<ug_motion::Vec3> =
        (0..90).map(|t| ug_motion::Vec3::new(0.3 * ((t * 7) % 5) as f64, 92.0, 0.01 * t as f64)).collect();
    let rest = m.skeleton().clone();
    let translations =
        (0..m.joints()).map(|j| if j == 0 { Some(jitter.clone()) } else { m.translation_track(j).map(<[_]>::to_vec) });
    let rotations: Vec<Quat> = (0..m.frames()).flat_map(|t| m.frame_rotations(t).to_vec()).collect();
    m = Motion::new(rest, m.rotation_orders().to_vec(), 1.0 / 30.0, rotations, translations.collect()).unwrap();
    let p = profile("trinity");
    let (fixed, report) = foot_ik(&m, &p, &FootIkOptions { height: 180.0, smooth_root: true }).unwrap();
    assert!(report.smoothed_root);
    let want = ug_motion::ops::footlock::smooth_root(&jitter);
    for (t, w) in want.iter().enumerate() {
        assert!((fixed.translation(t, 0) - w).norm() < 1e-12);
    }
    assert!(skating(&fixed).speed < skating(&m).speed);
}

#[test]
fn real_motion_capture_does_not_skate_more() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/zeggs/067_Speech_2_x_1_0.bvh");
    if !path.exists() {
        println!("skipped: {} is absent", path.display());
        return;
    }
    let m = read_bvh(&path, &ReadOptions::default()).unwrap().motion;
    let p = profile("zeggs");
    let h = p.height(m.skeleton()).unwrap();
    let clock = std::time::Instant::now();
    let (fixed, report) = foot_ik(&m, &p, &FootIkOptions { height: h, smooth_root: false }).unwrap();
    let seconds = clock.elapsed().as_secs_f64();
    let (before, after) = (skating(&m), skating(&fixed));
    println!(
        "ZEGGS 067 ({} frames, IK {seconds:.2} s): skating {:.3} → {:.3} cm/s, contact steps {} → {}; {report:?}",
        m.frames(),
        before.speed,
        after.speed,
        before.contact_steps,
        after.contact_steps
    );
    assert!(after.speed <= before.speed * 1.001, "{before:?} → {after:?}");
}
