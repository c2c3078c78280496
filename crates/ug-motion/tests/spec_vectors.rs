//! SPEC.md §12 test vectors T3 (Euler ↔ quaternion, heading flip, ZEGGS T-pose conjugation).
//! The expected numbers were computed in float64 for SPEC.md by an independent implementation;
//! they are given to 8 decimals (angles to 6 for the T-pose cases).
#![allow(clippy::unwrap_used)]
// The vectors are SPEC.md's printed digits, kept as printed even where they round a constant.
#![allow(clippy::approx_constant)]

use ug_motion::motion::Motion;
use ug_motion::ops::{rotate_rest_below, rotate_world};
use ug_motion::rotation::{
    euler_to_matrix, euler_to_quat, network_quaternion, network_xyz_euler, quat_to_euler, quat_to_wxyz,
};
use ug_motion::{Axis, Joint, Quat, RotationOrder, Skeleton, Vec3};

use RotationOrder::{Zxy, Zyx};

fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

struct Case {
    order: RotationOrder,
    angles: [f64; 3],
    q_file: [f64; 4],
    xyz: [f64; 3],
    q_net: [f64; 4],
}

const T3: [Case; 5] = [
    Case {
        order: Zyx,
        angles: [30.0, -45.0, 60.0],
        q_file: [0.72331741, 0.53197570, -0.20056212, 0.39190384],
        xyz: [69.11879032, 7.28624519, 51.87656826],
        q_net: [0.72331741, 0.53197570, -0.20056212, 0.39190384],
    },
    Case {
        order: Zyx,
        angles: [-120.0, 10.0, 170.0],
        q_file: [-0.03177982, 0.50278037, -0.85564891, -0.11860391],
        xyz: [-166.38366871, -3.71988831, 119.56716419],
        q_net: [0.03177982, -0.50278037, 0.85564891, 0.11860391],
    },
    Case {
        order: Zxy,
        angles: [10.0, 20.0, 170.0],
        q_file: [0.07042819, -0.07042819, 0.97864608, 0.17980985],
        xyz: [-158.64327819, 6.46067120, 170.54814336],
        q_net: [0.07042819, -0.07042819, 0.97864608, 0.17980985],
    },
    Case {
        order: Zxy,
        angles: [-35.0, 80.0, -100.0],
        q_file: [0.32154522, 0.21759146, -0.68390847, -0.61768263],
        xyz: [-92.44930417, -45.12274023, -171.88507610],
        q_net: [0.32154522, 0.21759146, -0.68390847, -0.61768263],
    },
    Case {
        order: Zyx,
        angles: [0.0, 90.0, 0.0],
        q_file: [0.70710678, 0.0, 0.70710678, 0.0],
        xyz: [0.0, 90.0, 0.0],
        q_net: [0.70710678, 0.0, 0.70710678, 0.0],
    },
];

#[test]
fn t3_file_quaternion_xyz_euler_and_network_quaternion() {
    for (i, c) in T3.iter().enumerate() {
        let q = quat_to_wxyz(&euler_to_quat(c.order, c.angles));
        assert!(close(&q, &c.q_file, 1e-8), "T3.{}: q_file {q:?}", i + 1);
        let xyz = network_xyz_euler(q);
        assert!(close(&xyz, &c.xyz, 1e-6), "T3.{}: xyz {xyz:?}", i + 1);
        let net = network_quaternion(q);
        assert!(close(&net, &c.q_net, 1e-8), "T3.{}: q_net {net:?}", i + 1);
        // The general decomposition agrees with the closed-form XYZ formulas.
        let general = quat_to_euler(RotationOrder::Xyz, &euler_to_quat(c.order, c.angles));
        assert!(close(&general, &c.xyz, 1e-6), "T3.{}: matrix_to_euler {general:?}", i + 1);
    }
}

#[test]
fn t3_1_rotation_matrix() {
    let m = euler_to_matrix(Zyx, [30.0, -45.0, 60.0]);
    let rows = [
        [0.61237244, -0.78033009, 0.12682648],
        [0.35355339, 0.12682648, -0.92677670],
        [0.70710678, 0.61237244, 0.35355339],
    ];
    for (r, row) in rows.iter().enumerate() {
        let got = [m[(r, 0)], m[(r, 1)], m[(r, 2)]];
        assert!(close(&got, row, 1e-8), "row {r}: {got:?}");
    }
}

fn single_joint(rotation: Quat, position: Vec3) -> Motion {
    let s = Skeleton::new(vec![Joint::new("Hips", None, Vec3::zeros())]).unwrap();
    Motion::new(s, vec![Zxy], 1.0 / 30.0, vec![rotation], vec![Some(vec![position])]).unwrap()
}

#[test]
fn t3_trinity_heading_flip() {
    let mut m = single_joint(euler_to_quat(Zxy, [15.0, -5.0, 30.0]), Vec3::new(10.0, 90.0, -20.0));
    rotate_world(&mut m, Axis::Y.rotation(180.0));
    let expected = euler_to_quat(Zxy, [-15.0, 5.0, 210.0]);
    assert!(m.rotation(0, 0).angle_to(&expected) < 1e-9);
    assert!((m.translation(0, 0) - Vec3::new(-10.0, 90.0, 20.0)).norm() < 1e-12);
}

/// Hips → Spine3 → Shoulder → Arm, with the shoulder and arm at the given ZYX angles, after the
/// exact U1 conjugation with S = Rz(degrees) below the shoulder.
fn t_pose_angles(shoulder: [f64; 3], arm: [f64; 3], degrees: f64) -> ([f64; 3], [f64; 3]) {
    let s = Skeleton::new(vec![
        Joint::new("Hips", None, Vec3::zeros()),
        Joint::new("Shoulder", Some(0), Vec3::new(2.0, 11.0, 0.0)),
        Joint::new("Arm", Some(1), Vec3::new(0.0, 10.0, 0.0)),
        Joint::new("ForeArm", Some(2), Vec3::new(0.0, 28.0, 0.0)),
    ])
    .unwrap();
    let rotations = vec![Quat::identity(), euler_to_quat(Zyx, shoulder), euler_to_quat(Zyx, arm), Quat::identity()];
    let mut m =
        Motion::new(s, vec![Zyx; 4], 1.0 / 30.0, rotations, vec![Some(vec![Vec3::zeros()]), None, None, None]).unwrap();
    let before = m.fk();
    rotate_rest_below(&mut m, 1, Axis::Z.rotation(degrees));
    let after = m.fk();
    for j in 0..4 {
        assert!((before.position(0, j) - after.position(0, j)).norm() < 1e-9, "joint {j} moved");
    }
    (quat_to_euler(Zyx, &m.rotation(0, 1)), quat_to_euler(Zyx, &m.rotation(0, 2)))
}

#[test]
fn t3_zeggs_t_pose_exact_conjugation() {
    let right = [92.418716, -0.394881, 9.707915];
    let (shoulder, arm) = t_pose_angles(right, right, 90.0);
    assert!(close(&shoulder, &[2.486270, 9.707682, 0.400618], 1e-5), "{shoulder:?}");
    assert!(close(&arm, &[92.486270, 9.707682, 0.400618], 1e-5), "{arm:?}");
    let (shoulder, _) = t_pose_angles([80.0, 20.0, 25.0], [0.0; 3], 90.0);
    assert!(close(&shoulder, &[-19.061594, 23.398962, -21.880233], 1e-5), "{shoulder:?}");
    let (shoulder, _) = t_pose_angles([-90.370065, 0.051974, 5.208683], [0.0; 3], -90.0);
    assert!(close(&shoulder, &[-0.374803, -5.208681, 0.052190], 1e-5), "{shoulder:?}");
}

/// SPEC §2.4 U1 compat (Q1): the reference's channel permutation gives the shoulder (z − 90, x,
/// −y) and the joints below it (z, x, −y) for the right side, leaves every joint where it was only
/// when one of the two swapped angles is zero, and misses the exact rotation by 8.6° at
/// (80°, 20°, 25°).
#[test]
fn t3_zeggs_t_pose_compat_permutation() {
    use ug_motion::ops::compat_quarter_turn;
    let build = |shoulder: [f64; 3], arm: [f64; 3]| {
        let s = Skeleton::new(vec![
            Joint::new("Hips", None, Vec3::zeros()),
            Joint::new("Shoulder", Some(0), Vec3::new(2.0, 11.0, 0.0)),
            Joint::new("Arm", Some(1), Vec3::new(0.0, 10.0, 0.0)),
            Joint::new("ForeArm", Some(2), Vec3::new(0.0, 28.0, 0.0)),
        ])
        .unwrap();
        let rotations = vec![Quat::identity(), euler_to_quat(Zyx, shoulder), euler_to_quat(Zyx, arm), Quat::identity()];
        Motion::new(s, vec![Zyx; 4], 1.0 / 30.0, rotations, vec![Some(vec![Vec3::zeros()]), None, None, None]).unwrap()
    };
    let mut m = build([80.0, 20.0, 25.0], [30.0, -10.0, 5.0]);
    compat_quarter_turn(&mut m, 1, Axis::Z, 90.0).unwrap();
    assert!(close(&quat_to_euler(Zyx, &m.rotation(0, 1)), &[-10.0, 25.0, -20.0], 1e-9));
    assert!(close(&quat_to_euler(Zyx, &m.rotation(0, 2)), &[30.0, 5.0, 10.0], 1e-9));
    let exact = euler_to_quat(Zyx, [-19.061594, 23.398962, -21.880233]);
    let miss = m.rotation(0, 1).angle_to(&exact).to_degrees();
    assert!((miss - 8.6).abs() < 0.05, "{miss}°");
    // The offsets below the shoulder turn exactly: (x, y, z) → (−y, x, z).
    assert!((m.skeleton().joint(2).offset - Vec3::new(-10.0, 0.0, 0.0)).norm() < 1e-12);
    // With one of the swapped angles zero the permutation is exact: nothing moves.
    let mut m = build([80.0, 0.0, 25.0], [30.0, 0.0, 5.0]);
    let before = m.fk();
    compat_quarter_turn(&mut m, 1, Axis::Z, 90.0).unwrap();
    let after = m.fk();
    for j in 0..4 {
        assert!((before.position(0, j) - after.position(0, j)).norm() < 1e-9, "joint {j} moved");
    }
    // The left side: (z + 90, −x, y) and (z, −x, y).
    let mut m = build([-90.0, 3.0, 4.0], [10.0, 2.0, 1.0]);
    compat_quarter_turn(&mut m, 1, Axis::Z, -90.0).unwrap();
    assert!(close(&quat_to_euler(Zyx, &m.rotation(0, 1)), &[0.0, -4.0, 3.0], 1e-9));
    assert!(close(&quat_to_euler(Zyx, &m.rotation(0, 2)), &[10.0, -1.0, 2.0], 1e-9));
    assert!(compat_quarter_turn(&mut m, 1, Axis::X, 90.0).is_err());
}
