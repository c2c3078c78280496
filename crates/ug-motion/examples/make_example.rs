#![allow(clippy::expect_used)] // An example program: a broken built-in table should stop it loudly.
//! Writes `assets/examples/wave.bvh`, the project's own example take: a 29-joint skeleton with
//! ZEGGS joint names and the ZEGGS capture convention (arms pointing up in the rest pose), three
//! seconds at 30 fps of a character who sways, nods and waves the right hand.
//!
//! ```text
//! cargo run --release -p ug-motion --example make_example -- assets/examples/wave.bvh
//! ```
//!
//! The proportions and motion are made up here; nothing is taken from any dataset.

use std::f64::consts::TAU;

use ug_motion::ops::rotate_rest_below;
use ug_motion::{Axis, Joint, Motion, Quat, RotationOrder, Skeleton, Vec3, WriteOptions};

/// (name, parent name, offset in cm) in a T-pose facing +z.
const JOINTS: [(&str, &str, [f64; 3]); 29] = [
    ("Hips", "", [0.0, 92.0, 0.0]),
    ("Spine", "Hips", [0.0, 9.0, -1.5]),
    ("Spine1", "Spine", [0.0, 9.0, 0.0]),
    ("Spine2", "Spine1", [0.0, 11.0, 0.0]),
    ("Spine3", "Spine2", [0.0, 11.0, 0.0]),
    ("Neck", "Spine3", [0.0, 16.0, 0.0]),
    ("Neck1", "Neck", [0.0, 5.0, 0.0]),
    ("Head", "Neck1", [0.0, 7.0, 0.0]),
    ("HeadEnd", "Head", [0.0, 16.0, 0.0]),
    ("RightShoulder", "Spine3", [-3.0, 10.0, 0.0]),
    ("RightArm", "RightShoulder", [-12.0, 0.0, 0.0]),
    ("RightForeArm", "RightArm", [-28.0, 0.0, 0.0]),
    ("RightHand", "RightForeArm", [-25.0, 0.0, 0.0]),
    ("RightHandIndex1", "RightHand", [-8.0, 0.0, 1.5]),
    ("LeftShoulder", "Spine3", [3.0, 10.0, 0.0]),
    ("LeftArm", "LeftShoulder", [12.0, 0.0, 0.0]),
    ("LeftForeArm", "LeftArm", [28.0, 0.0, 0.0]),
    ("LeftHand", "LeftForeArm", [25.0, 0.0, 0.0]),
    ("LeftHandIndex1", "LeftHand", [8.0, 0.0, 1.5]),
    ("RightUpLeg", "Hips", [-10.0, -2.0, 0.0]),
    ("RightLeg", "RightUpLeg", [0.0, -42.0, 0.0]),
    ("RightFoot", "RightLeg", [0.0, -42.0, 0.0]),
    ("RightToeBase", "RightFoot", [0.0, -6.0, 12.0]),
    ("RightToeBaseEnd", "RightToeBase", [0.0, 0.0, 7.0]),
    ("LeftUpLeg", "Hips", [10.0, -2.0, 0.0]),
    ("LeftLeg", "LeftUpLeg", [0.0, -42.0, 0.0]),
    ("LeftFoot", "LeftLeg", [0.0, -42.0, 0.0]),
    ("LeftToeBase", "LeftFoot", [0.0, -6.0, 12.0]),
    ("LeftToeBaseEnd", "LeftToeBase", [0.0, 0.0, 7.0]),
];

const FRAMES: usize = 90;
const FPS: f64 = 30.0;

/// The local rotation of `name` at time `t` seconds, in the T-pose convention.
fn pose(name: &str, t: f64) -> Quat {
    let wave = (TAU * 1.5 * t).sin();
    let sway = (TAU * 0.5 * t).sin();
    match name {
        "Spine1" => Axis::Y.rotation(6.0 * sway),
        "Neck1" => Axis::X.rotation(4.0 * (TAU * t).sin()),
        "LeftArm" => Axis::Z.rotation(-72.0) * Axis::X.rotation(5.0 * sway),
        "LeftForeArm" => Axis::Y.rotation(-15.0),
        "RightArm" => Axis::Z.rotation(-35.0) * Axis::Y.rotation(20.0),
        "RightForeArm" => Axis::Z.rotation(-70.0 + 25.0 * wave),
        "RightHand" => Axis::X.rotation(10.0 * wave),
        _ => Quat::identity(),
    }
}

/// The example motion, in the ZEGGS capture convention.
pub fn wave() -> Motion {
    let joints: Vec<Joint> = JOINTS
        .iter()
        .map(|(name, parent, offset)| {
            let parent = JOINTS.iter().position(|(n, _, _)| n == parent);
            Joint::new(*name, parent, Vec3::from(*offset))
        })
        .collect();
    let mut joints = joints;
    for j in &mut joints {
        if j.name.ends_with("End") || j.name.ends_with("Index1") {
            j.end_sites.push(Vec3::zeros());
        }
    }
    let skeleton = Skeleton::new(joints).expect("the example skeleton is valid");
    let mut rotations = Vec::with_capacity(FRAMES * JOINTS.len());
    let mut root = Vec::with_capacity(FRAMES);
    for f in 0..FRAMES {
        let t = f as f64 / FPS;
        rotations.extend(JOINTS.iter().map(|(name, _, _)| pose(name, t)));
        root.push(Vec3::new(2.0 * (TAU * 0.5 * t).sin(), 90.5 + 0.5 * (TAU * t).cos(), 0.0));
    }
    let mut translations = vec![None; JOINTS.len()];
    translations[0] = Some(root);
    let orders = vec![RotationOrder::Zyx; JOINTS.len()];
    let mut motion =
        Motion::new(skeleton, orders, 1.0 / FPS, rotations, translations).expect("the example motion is valid");
    // ZEGGS captures have the arms pointing up in the rest pose: turn the rest offsets below each
    // shoulder a quarter turn (the motion itself does not change).
    for (shoulder, degrees) in [("RightShoulder", -90.0), ("LeftShoulder", 90.0)] {
        let j = motion.skeleton().find(shoulder).expect("shoulder exists");
        rotate_rest_below(&mut motion, j, Axis::Z.rotation(degrees));
    }
    motion
}

#[allow(dead_code)]
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args().nth(1).unwrap_or_else(|| "assets/examples/wave.bvh".into());
    ug_motion::write_bvh(&out, &wave(), &WriteOptions::default())?;
    println!("wrote {out}");
    Ok(())
}
