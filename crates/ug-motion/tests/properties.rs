//! Property tests of rotations, forward kinematics and the motion operations on random
//! skeletons and motions.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{Rng, max_position_gap, random_motion};
use proptest::prelude::*;
use ug_motion::bvh::{ChannelLayout, WriteOptions, parse_bvh, write_bvh_to};
use ug_motion::ops::{RetargetOptions, retarget_classic, rotate_rest_below, select_joints};
use ug_motion::rotation::{
    euler_to_matrix, euler_to_quat, matrix_from_6d, matrix_to_6d, matrix_to_euler, quat_to_euler,
};
use ug_motion::{Motion, ReadOptions, RotationOrder, Units, Vec3};

fn order() -> impl Strategy<Value = RotationOrder> {
    (0usize..6).prop_map(|i| RotationOrder::ALL[i])
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    #[test]
    fn euler_quat_euler_is_identity(order in order(), a in -179.9f64..179.9, b in -89.9f64..89.9, c in -179.9f64..179.9) {
        let back = quat_to_euler(order, &euler_to_quat(order, [a, b, c]));
        for (x, y) in back.iter().zip([a, b, c]) {
            prop_assert!((x - y).abs() < 1e-7, "{order}: {:?} vs {:?}", back, [a, b, c]);
        }
    }

    #[test]
    fn matrix_and_quaternion_agree(order in order(), a in -180f64..180.0, b in -180f64..180.0, c in -180f64..180.0) {
        let m = euler_to_matrix(order, [a, b, c]);
        let from_matrix = euler_to_matrix(order, matrix_to_euler(order, &m));
        prop_assert!((m - from_matrix).abs().max() < 1e-9);
        let back = matrix_from_6d(matrix_to_6d(&m)).unwrap();
        prop_assert!((m - back).abs().max() < 1e-12);
        // The composition really is R_a·R_b·R_c of elementary rotations.
        let [x, y, z] = order.axes();
        let product = euler_to_matrix(RotationOrder::from_axes([x, y, z]).unwrap(), [a, 0.0, 0.0])
            * euler_to_matrix(order, [0.0, b, 0.0])
            * euler_to_matrix(order, [0.0, 0.0, c]);
        prop_assert!((m - product).abs().max() < 1e-12);
    }

    #[test]
    fn fk_matches_reference_path(seed in any::<u64>(), joints in 1usize..30) {
        let m = random_motion(&mut Rng(seed), joints, 3);
        let fk = m.fk();
        for f in 0..3 {
            for (j, p) in m.fk_frame_reference(f).iter().enumerate() {
                prop_assert!((fk.position(f, j) - p).norm() < 1e-9);
            }
        }
    }

    #[test]
    fn fk_of_identity_pose_is_accumulated_offsets(seed in any::<u64>(), joints in 1usize..30) {
        let m = random_motion(&mut Rng(seed), joints, 1);
        let rest = Motion::rest_pose(m.skeleton().clone(), 1, 1.0 / 30.0).unwrap();
        let fk = rest.fk();
        let root = m.skeleton().joint(0).offset;
        for (j, p) in m.skeleton().rest_positions().iter().enumerate() {
            prop_assert!((fk.position(0, j) - (p + root)).norm() < 1e-9);
        }
    }

    #[test]
    fn joint_subset_keeps_world_positions(seed in any::<u64>(), joints in 2usize..25) {
        let mut rng = Rng(seed);
        let m = random_motion(&mut rng, joints, 4);
        let names: Vec<String> = (0..joints).filter(|&j| j == 0 || rng.below(2) == 0).map(|j| m.skeleton().name(j).to_string()).collect();
        let kept = select_joints(&m, &names).unwrap();
        prop_assert_eq!(kept.joints(), names.len());
        prop_assert!(max_position_gap(&kept, &m) < 1e-9);
        let (fk, fm) = (kept.fk(), m.fk());
        for (k, name) in names.iter().enumerate() {
            let j = m.skeleton().find(name).unwrap();
            for f in 0..4 {
                prop_assert!((fk.rotation(f, k) - fm.rotation(f, j)).abs().max() < 1e-9);
            }
        }
        // And it survives writing and reading (folded joints are written with position channels).
        prop_assert!(max_position_gap(&round_trip(&kept), &kept) < 1e-4);
    }

    #[test]
    fn rest_rotation_keeps_world_positions(seed in any::<u64>(), joints in 2usize..20, axis in 0usize..3, degrees in -180f64..180.0) {
        let mut rng = Rng(seed);
        let m = random_motion(&mut rng, joints, 3);
        let mut r = m.clone();
        let axis = [ug_motion::Axis::X, ug_motion::Axis::Y, ug_motion::Axis::Z][axis];
        rotate_rest_below(&mut r, rng.below(joints), axis.rotation(degrees));
        prop_assert!(max_position_gap(&r, &m) < 1e-9);
    }

    /// The frame reader's number parser (fast_float2) against `str::parse`, bit for bit, in the
    /// forms BVH writers use.
    #[test]
    fn fast_number_parsing_is_str_parse(x in any::<f64>().prop_filter("finite", |x| x.is_finite()), form in 0usize..5) {
        let text = match form {
            0 => format!("{x}"),
            1 => format!("{x:.6}"),
            2 => format!("{x:e}"),
            3 => format!("{:.3}", x / 1e300),
            _ => format!("{x:+.9E}"),
        };
        let fast: f64 = fast_float2::parse(&text).unwrap();
        prop_assert_eq!(fast.to_bits(), text.parse::<f64>().unwrap().to_bits(), "{}", text);
    }

    /// Frames read in parallel are the frames a plain sequential reading gives: every channel
    /// value parsed by `str::parse` and composed in the file's channel order.
    #[test]
    fn parallel_frame_reading_matches_sequential_reading(seed in any::<u64>(), frames in 1usize..300) {
        let mut rng = Rng(seed);
        let mut text = String::from(
            "HIERARCHY\nROOT Hips\n{\n OFFSET 0 90 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n \
             JOINT Spine\n {\n  OFFSET 0 10 0\n  CHANNELS 3 Zrotation Yrotation Xrotation\n  End Site\n  {\n   OFFSET 0 5 0\n  }\n }\n}\n",
        );
        text.push_str(&format!("MOTION\nFrames: {frames}\nFrame Time: 0.0333333\n"));
        let mut rows = Vec::new();
        for f in 0..frames {
            let row: Vec<String> = (0..9).map(|_| format!("{:.6}", rng.uniform(-180.0, 180.0))).collect();
            text.push_str(&row.join(if f % 3 == 0 { "\t" } else { " " }));
            text.push_str(if f % 5 == 0 { " \r\n" } else { "\n" });
            if f % 7 == 0 {
                text.push_str("   \n");
            }
            rows.push(row);
        }
        let m = parse_bvh(&text, std::path::Path::new("t.bvh"), &ReadOptions { units: Some(Units::Centimeters), up: Some(ug_motion::UpAxis::Y) }).unwrap().motion;
        prop_assert_eq!(m.frames(), frames);
        for (f, row) in rows.iter().enumerate() {
            let v: Vec<f64> = row.iter().map(|t| t.parse().unwrap()).collect();
            let root = euler_to_quat(RotationOrder::Zxy, [v[3], v[4], v[5]]);
            let spine = euler_to_quat(RotationOrder::Zyx, [v[6], v[7], v[8]]);
            prop_assert!(m.rotation(f, 0).angle_to(&root) < 1e-12 && m.rotation(f, 1).angle_to(&spine) < 1e-12);
            prop_assert!((m.translation(f, 0) - Vec3::new(v[0], v[1], v[2])).norm() < 1e-12);
        }
    }

    #[test]
    fn write_read_round_trip(seed in any::<u64>(), joints in 1usize..20, standard in any::<bool>()) {
        let m = random_motion(&mut Rng(seed), joints, 5);
        let layout = if standard { ChannelLayout::Standard } else { ChannelLayout::Preserve };
        let mut text = Vec::new();
        write_bvh_to(&mut text, &m, &WriteOptions { layout, ..Default::default() }).unwrap();
        let back = parse_bvh(std::str::from_utf8(&text).unwrap(), "rt.bvh".as_ref(), &ReadOptions { units: Some(Units::Centimeters), up: Some(ug_motion::UpAxis::Y) }).unwrap().motion;
        prop_assert!(max_position_gap(&back, &m) < 1e-4);
        if !standard {
            for j in 0..joints {
                let k = back.skeleton().find(m.skeleton().name(j)).unwrap();
                prop_assert_eq!(back.rotation_orders()[k], m.rotation_orders()[j]);
            }
        }
    }

    #[test]
    fn retarget_to_own_skeleton_is_identity(seed in any::<u64>(), joints in 1usize..20) {
        let m = random_motion(&mut Rng(seed), joints, 3);
        let options = RetargetOptions { root_scale: 1.0, rotation_orders: None };
        let out = retarget_classic(&m, m.skeleton(), &options).unwrap();
        // Only the root has a translation track in the output, so compare on a motion whose
        // other joints translate by their offsets.
        let mut plain = m.clone();
        for j in 1..joints {
            plain = strip_track(plain, j);
        }
        prop_assert!(max_position_gap(&out, &plain) < 1e-9);
    }

    #[test]
    fn retarget_to_scaled_skeleton_scales_positions(seed in any::<u64>(), joints in 1usize..20, scale in 0.5f64..2.0) {
        let mut m = random_motion(&mut Rng(seed), joints, 3);
        for j in 1..joints {
            m = strip_track(m, j);
        }
        let mut big = m.skeleton().clone();
        big.scale(scale);
        let out = retarget_classic(&m, &big, &RetargetOptions { root_scale: scale, rotation_orders: None }).unwrap();
        let (fo, fm) = (out.fk(), m.fk());
        for f in 0..3 {
            for j in 0..joints {
                prop_assert!((fo.position(f, j) - fm.position(f, j) * scale).norm() < 1e-8);
            }
        }
    }
}

fn round_trip(m: &Motion) -> Motion {
    let mut text = Vec::new();
    write_bvh_to(&mut text, m, &WriteOptions::default()).unwrap();
    parse_bvh(
        std::str::from_utf8(&text).unwrap(),
        "rt.bvh".as_ref(),
        &ReadOptions { units: Some(Units::Centimeters), up: Some(ug_motion::UpAxis::Y) },
    )
    .unwrap()
    .motion
}

/// The same motion with joint `j`'s translation track replaced by its offset.
fn strip_track(m: Motion, j: usize) -> Motion {
    let n = m.joints();
    let rotations = (0..m.frames()).flat_map(|f| m.frame_rotations(f).to_vec()).collect();
    let translations =
        (0..n).map(|k| if k == j { None } else { m.translation_track(k).map(<[Vec3]>::to_vec) }).collect();
    Motion::new(m.skeleton().clone(), m.rotation_orders().to_vec(), m.frame_time(), rotations, translations).unwrap()
}

/// Found by `matrix_and_quaternion_agree`: a micro-degree from gimbal lock the decomposition took
/// the gimbal branch and was off by 6e-7.
#[test]
fn near_gimbal_lock_decomposition_is_exact() {
    for order in RotationOrder::ALL {
        for b in [-89.99996563725409, 89.9999999, -89.99999999999] {
            let m = euler_to_matrix(order, [0.0, b, 127.47643324863458]);
            let back = euler_to_matrix(order, matrix_to_euler(order, &m));
            assert!((m - back).abs().max() < 1e-9, "{order} {b}");
        }
    }
}
