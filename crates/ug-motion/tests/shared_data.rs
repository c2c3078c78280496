//! Tests on the real motion capture in `../shared/data` (skipped with a message when absent).
//! Expected constants are SPEC.md §2.3 and §12 T4, computed there from the same public files.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{max_position_gap, shared_bvh_files, shared_data};
use ug_motion::bvh::{ChannelLayout, WriteOptions, parse_bvh, write_bvh_to};
use ug_motion::ops::{
    RetargetOptions, apply_profile, contact_features, resample, retarget_classic, rotate_rest_below, unify,
};
use ug_motion::{Axis, Motion, Profile, ProfileSet, ReadOptions, Vec3, read_bvh};

const ZEGGS: &str = "zeggs/067_Speech_2_x_1_0.bvh";
const TRINITY: &str = "trinity/gesticulatorUnity_gen_motion.bvh";

fn load(rel: &str) -> Option<Motion> {
    Some(read_bvh(shared_data(rel)?, &ReadOptions::default()).unwrap().motion)
}

fn profile(name: &str) -> Profile {
    ProfileSet::builtin().resolve(name).unwrap()
}

fn round_trip(m: &Motion, layout: ChannelLayout) -> Motion {
    let mut text = Vec::new();
    write_bvh_to(&mut text, m, &WriteOptions { layout, ..Default::default() }).unwrap();
    let text = String::from_utf8(text).unwrap();
    parse_bvh(
        &text,
        "round-trip.bvh".as_ref(),
        &ReadOptions { units: Some(ug_motion::Units::Centimeters), ..ReadOptions::default() },
    )
    .unwrap()
    .motion
}

fn assert_same_motion(a: &Motion, b: &Motion, tol: f64, what: &str) {
    assert_eq!(a.joints(), b.joints(), "{what}: joints");
    assert_eq!(a.frames(), b.frames(), "{what}: frames");
    assert!((a.frame_time() - b.frame_time()).abs() < 1e-6, "{what}: frame time");
    assert!(max_position_gap(a, b) < tol, "{what}: positions differ by {}", max_position_gap(a, b));
    let (fa, fb) = (a.fk(), b.fk());
    for j in 0..a.joints() {
        let k = b.skeleton().find(a.skeleton().name(j)).unwrap();
        let offset_gap = (a.skeleton().joint(j).offset - b.skeleton().joint(k).offset).norm();
        assert!(offset_gap < tol, "{what}: offset of {}", a.skeleton().name(j));
        for f in 0..a.frames() {
            let gap = (fa.rotation(f, j) - fb.rotation(f, k)).abs().max();
            assert!(gap < tol, "{what}: rotation of {} at frame {f} differs by {gap}", a.skeleton().name(j));
        }
    }
}

#[test]
fn every_shared_file_parses_and_round_trips() {
    let files = shared_bvh_files();
    let expected = [
        ("bvhtoolbox_test_mocapbank.bvh", 19, 455),
        ("bvhtools_test2.bvh", 22, 3945),
        ("gesticulatorUnity_gen_motion.bvh", 57, 520),
        ("067_Speech_2_x_1_0.bvh", 75, 2065),
    ];
    for path in &files {
        let file = read_bvh(path, &ReadOptions::default()).unwrap();
        let name = path.file_name().unwrap().to_str().unwrap();
        if let Some((_, joints, frames)) = expected.iter().find(|(n, ..)| *n == name) {
            assert_eq!((file.motion.joints(), file.motion.frames()), (*joints, *frames), "{name}");
        }
        assert_eq!(file.units, ug_motion::Units::Centimeters, "{name}");
        for layout in [ChannelLayout::Preserve, ChannelLayout::Standard] {
            let back = round_trip(&file.motion, layout);
            assert_same_motion(&file.motion, &back, 1e-4, &format!("{name} {layout:?}"));
        }
    }
}

#[test]
fn zeggs_profile_matches_spec() {
    let Some(m) = load(ZEGGS) else { return };
    let zeggs = profile("zeggs");
    assert_eq!(
        ProfileSet::builtin().matching(m.skeleton()).iter().map(|p| p.name.as_str()).collect::<Vec<_>>(),
        ["zeggs"]
    );
    let kept = apply_profile(&m, &zeggs).unwrap();
    assert_eq!(
        kept.skeleton().parent_array(),
        [-1, 0, 1, 2, 3, 4, 0, 6, 7, 8, 9, 0, 11, 12, 13, 14, 15, 16, 17, 14, 19, 20, 21, 14, 23, 24, 25]
    );
    assert_eq!(zeggs.end_effector_indices(kept.skeleton()).unwrap(), [5, 10, 17, 22, 26]);
    let s = kept.skeleton();
    let leg = s.chain_length_to_root(5);
    let spine_head = s.chain_length_to_root(17);
    assert!((leg - 112.218479).abs() < 1e-5 && (spine_head - 69.190768).abs() < 1e-5, "{leg} {spine_head}");
    assert!((zeggs.height(s).unwrap() - 181.40924869).abs() < 1e-6);
    // Dropping fingers and the "…End" leaves does not move any kept joint.
    assert!(max_position_gap(&kept, &m) < 1e-9);
}

#[test]
fn trinity_profile_matches_spec() {
    let Some(m) = load(TRINITY) else { return };
    let trinity = profile("trinity");
    let kept = apply_profile(&m, &trinity).unwrap();
    assert_eq!(
        kept.skeleton().parent_array(),
        [-1, 0, 1, 2, 3, 4, 0, 6, 7, 8, 9, 0, 11, 12, 13, 14, 15, 16, 14, 18, 19, 20, 14, 22, 23, 24]
    );
    assert_eq!(trinity.end_effector_indices(kept.skeleton()).unwrap(), [5, 10, 17, 21, 25]);
    let s = kept.skeleton();
    assert!((s.chain_length_to_root(5) - 115.282590).abs() < 1e-5);
    assert!((s.chain_length_to_root(17) - 64.452166).abs() < 1e-5);
    assert!((trinity.height(s).unwrap() - 179.73475621).abs() < 1e-6);
    assert!(max_position_gap(&kept, &m) < 1e-9);
}

/// World positions after unification equal those before, turned by the heading and shifted by
/// the re-centring: only the representation changed.
fn assert_motion_preserved(before: &Motion, after: &Motion, report: &ug_motion::ops::UnifyReport) {
    let turn = Axis::Y.rotation(report.heading_degrees);
    let (fa, fb) = (before.fk(), after.fk());
    let mut worst: f64 = 0.0;
    for f in 0..before.frames() {
        for j in 0..before.joints() {
            let expected = turn * fa.position(f, j) - report.recentred_by;
            worst = worst.max((expected - fb.position(f, j)).norm());
        }
    }
    assert!(worst < 1e-3, "unification moved a joint by {worst} cm");
}

#[test]
fn zeggs_unify_keeps_motion_and_spec_offsets() {
    let Some(m) = load(ZEGGS) else { return };
    let zeggs = profile("zeggs");
    let kept = apply_profile(&m, &zeggs).unwrap();
    let (unified, report) = unify(&kept, &zeggs).unwrap();
    assert_motion_preserved(&kept, &unified, &report);
    // This take was already converted to a T-pose by the reference pipeline: no quarter turns.
    assert_eq!(report.t_pose_degrees.iter().map(|(_, d)| *d).collect::<Vec<_>>(), [0.0, 0.0]);
    assert_eq!(report.heading_degrees, 0.0);
    assert!((report.hip_height - 78.101181).abs() < 1e-6, "{}", report.hip_height);
    assert!(report.arm_elevation_degrees.iter().all(|e| e.abs() < 5.0), "{:?}", report.arm_elevation_degrees);
    let s = unified.skeleton();
    let offset = |name: &str| s.joint(s.find(name).unwrap()).offset;
    for (name, expected) in [
        ("Hips", [0.0, 78.101181, 0.0]),
        ("LeftUpLeg", [11.315661, 0.0, 0.0]),
        ("LeftLeg", [0.0, -38.200325, 0.0]),
        ("LeftFoot", [0.0, -39.900856, 0.0]),
        ("LeftToeBase", [0.0, 0.0, 15.261641]),
        ("LeftToeBaseEnd", [0.0, 0.0, 7.539996]),
        ("RightToeBaseEnd", [0.0, 0.0, 7.370709]),
        ("Spine", [0.0, 8.814246, -2.080107]),
        ("LeftShoulder", [2.625389, 11.17521, 0.0]),
        ("LeftArm", [10.813635, 0.0, 0.0]),
        ("RightArm", [-10.434715, 0.0, 0.0]),
    ] {
        assert!((offset(name) - Vec3::from(expected)).norm() < 1e-6, "{name}: {:?}", offset(name));
    }
    let first = unified.translation(0, 0);
    assert!(first.x.abs() < 1e-12 && first.z.abs() < 1e-12);
}

#[test]
fn zeggs_capture_rest_pose_with_raised_arms_becomes_the_same_t_pose() {
    let Some(m) = load(ZEGGS) else { return };
    let zeggs = profile("zeggs");
    let processed = apply_profile(&m, &zeggs).unwrap();
    // Undo the T-pose conversion: ZEGGS captures have both arms pointing up in the rest pose.
    let mut raw = processed.clone();
    let s = raw.skeleton().clone();
    rotate_rest_below(&mut raw, s.find("RightShoulder").unwrap(), Axis::Z.rotation(-90.0));
    rotate_rest_below(&mut raw, s.find("LeftShoulder").unwrap(), Axis::Z.rotation(90.0));
    let arm = raw.skeleton().joint(s.find("LeftArm").unwrap()).offset;
    assert!((arm - Vec3::new(0.0, 10.813635, 0.0)).norm() < 1e-6, "raised arm {arm:?}");
    let (unified, report) = unify(&raw, &zeggs).unwrap();
    assert_eq!(report.t_pose_degrees.iter().map(|(_, d)| *d).collect::<Vec<_>>(), [90.0, -90.0]);
    assert_motion_preserved(&raw, &unified, &report);
    let (reference, _) = unify(&processed, &zeggs).unwrap();
    for (a, b) in unified.skeleton().joints().iter().zip(reference.skeleton().joints()) {
        assert!((a.offset - b.offset).norm() < 1e-9, "{}", a.name);
    }
}

#[test]
fn trinity_unify_turns_to_face_forward_and_keeps_motion() {
    let Some(m) = load(TRINITY) else { return };
    let trinity = profile("trinity");
    let kept = apply_profile(&m, &trinity).unwrap();
    // This file is a gesture model's output with the root rotation at zero: it already faces +z.
    let (unified, report) = unify(&kept, &trinity).unwrap();
    assert_eq!(report.heading_degrees, 0.0);
    assert_motion_preserved(&kept, &unified, &report);
    assert!((report.hip_height - 90.80369).abs() < 1e-5, "{}", report.hip_height);
    // Trinity captures face −z; they are turned by 180° (SPEC U2) onto the same result.
    let mut captured = kept.clone();
    ug_motion::ops::rotate_world(&mut captured, Axis::Y.rotation(180.0));
    let (turned, turn_report) = unify(&captured, &trinity).unwrap();
    assert_eq!(turn_report.heading_degrees, 180.0);
    assert_motion_preserved(&captured, &turned, &turn_report);
    assert!(max_position_gap(&turned, &unified) < 1e-9);
    let s = unified.skeleton();
    let offset = |name: &str| s.joint(s.find(name).unwrap()).offset;
    for (name, expected) in [
        ("LeftUpLeg", [9.98441, 0.0, 0.0]),
        ("LeftLeg", [0.0, -42.118, 0.0]),
        ("LeftFoot", [0.0, -45.0007, 0.0]),
        ("LeftForeFoot", [0.0, -3.74824, 0.0]),
        ("LeftToeBase", [0.0, 0.06325, 14.4311]),
        ("Spine", [0.0, 13.2085, -1.60436]),
        ("LeftShoulder", [0.01, 7.91373, 5.19711]),
        ("LeftArm", [18.4158, 0.0, 0.0]),
    ] {
        assert!((offset(name) - Vec3::from(expected)).norm() < 1e-6, "{name}: {:?}", offset(name));
    }
    // Unifying twice changes nothing more: every rule is idempotent.
    let (again, second) = unify(&unified, &trinity).unwrap();
    assert_eq!(second.heading_degrees, 0.0);
    assert!(max_position_gap(&again, &unified) < 1e-9);
}

#[test]
fn trinity_resamples_from_20_to_30_fps() {
    let Some(m) = load(TRINITY) else { return };
    assert!((m.fps() - 20.0).abs() < 1e-9);
    let r = resample(&m, 30.0).unwrap();
    assert_eq!(r.frames(), 779);
    // t = 0.1 s is source frame 2 and output frame 3: an exact sample.
    for j in 0..m.joints() {
        assert!(r.rotation(3, j).angle_to(&m.rotation(2, j)) < 1e-9);
    }
    // Halfway between source frames 0 and 1 (output frame 1.5 does not exist; frame 1 is at 2/3).
    let mid = ug_motion::rotation::slerp(&m.rotation(0, 10), &m.rotation(1, 10), 2.0 / 3.0);
    assert!(r.rotation(1, 10).angle_to(&mid) < 1e-12);
}

#[test]
fn zeggs_contact_features_follow_spec_layout() {
    let Some(m) = load(ZEGGS) else { return };
    let zeggs = profile("zeggs");
    let kept = apply_profile(&m, &zeggs).unwrap();
    let aux = contact_features(&kept, &zeggs).unwrap();
    assert_eq!(aux.len(), 2065);
    let h = 181.40924869;
    let fk = kept.fk();
    let s = kept.skeleton();
    let order = ["RightToeBase", "LeftToeBase", "LeftFoot", "RightFoot"].map(|n| s.find(n).unwrap());
    for t in [0, 1, 1000, 2064] {
        let row = aux[t];
        assert!((Vec3::new(row[0], row[1], row[2]) * h - fk.position(t, 0)).norm() < 1e-6);
        for (k, &j) in order.iter().enumerate() {
            let p = Vec3::new(row[3 + 3 * k], row[4 + 3 * k], row[5 + 3 * k]) * h;
            assert!((p - fk.position(t, j)).norm() < 1e-6);
            let v = Vec3::new(row[15 + 3 * k], row[16 + 3 * k], row[17 + 3 * k]) * h;
            let expected = if t == 0 { Vec3::zeros() } else { fk.position(t, j) - fk.position(t - 1, j) };
            assert!((v - expected).norm() < 1e-6);
        }
    }
}

#[test]
fn classic_retarget_zeggs_to_trinity_follows_bone_directions() {
    let (Some(z), Some(t)) = (load(ZEGGS), load(TRINITY)) else { return };
    let (zp, tp) = (profile("zeggs"), profile("trinity"));
    let (source, _) = unify(&apply_profile(&z, &zp).unwrap(), &zp).unwrap();
    let (target, _) = unify(&apply_profile(&t, &tp).unwrap(), &tp).unwrap();
    let scale = tp.height(target.skeleton()).unwrap() / zp.height(source.skeleton()).unwrap();
    let options = RetargetOptions { root_scale: scale, rotation_orders: Some(target.rotation_orders().to_vec()) };
    let out = retarget_classic(&source, target.skeleton(), &options).unwrap();
    assert_eq!(out.frames(), source.frames());
    assert_eq!(out.skeleton(), target.skeleton());
    let (fs, ft) = (source.fk(), out.fk());
    let (ss, st) = (source.skeleton(), out.skeleton());
    for (from, to) in [
        ("LeftArm", "LeftForeArm"),
        ("RightForeArm", "RightHand"),
        ("Neck1", "Head"),
        ("LeftUpLeg", "LeftLeg"),
        ("Spine", "Spine1"),
    ] {
        for f in (0..out.frames()).step_by(97) {
            let d_src = fs.position(f, ss.find(to).unwrap()) - fs.position(f, ss.find(from).unwrap());
            let d_tgt = ft.position(f, st.find(to).unwrap()) - ft.position(f, st.find(from).unwrap());
            assert!(d_src.angle(&d_tgt) < 1e-6, "{from}→{to} frame {f}: {}°", d_src.angle(&d_tgt).to_degrees());
        }
    }
    for f in [0, 500, 2000] {
        assert!((ft.position(f, 0) - fs.position(f, 0) * scale).norm() < 1e-9);
    }
}

#[test]
fn builtin_rest_skeletons_are_unified_and_match_spec_topology() {
    for name in ["zeggs", "trinity"] {
        let p = profile(name);
        let s = p.rest_skeleton().expect("built-in profiles carry a rest skeleton");
        assert_eq!(s.len(), p.joints.len());
        let spec: Vec<i64> = if name == "zeggs" {
            vec![-1, 0, 1, 2, 3, 4, 0, 6, 7, 8, 9, 0, 11, 12, 13, 14, 15, 16, 17, 14, 19, 20, 21, 14, 23, 24, 25]
        } else {
            vec![-1, 0, 1, 2, 3, 4, 0, 6, 7, 8, 9, 0, 11, 12, 13, 14, 15, 16, 14, 18, 19, 20, 14, 22, 23, 24]
        };
        assert_eq!(s.parent_array(), spec, "{name}");
        let m = Motion::rest_pose(s.clone(), 3, 1.0 / 30.0).unwrap();
        let (u, report) = unify(&m, &p).unwrap();
        assert_eq!(report.heading_degrees, 0.0, "{name}");
        assert!(report.t_pose_degrees.iter().all(|(_, d)| *d == 0.0), "{name}");
        assert!((report.hip_height - s.joint(0).offset.y).abs() < 1e-9, "{name}: feet on the floor");
        assert!(report.arm_elevation_degrees.iter().all(|e| e.abs() < 1e-9), "{name}");
        assert!(max_position_gap(&u, &m) < 1e-9, "{name}");
        let h = p.height(&s).unwrap();
        assert!((150.0..200.0).contains(&h), "{name}: height {h}");
    }
}
