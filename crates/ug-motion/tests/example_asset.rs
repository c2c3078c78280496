//! `assets/examples/wave.bvh` is exactly what `examples/make_example.rs` writes.
#![allow(clippy::unwrap_used)]

#[path = "../examples/make_example.rs"]
mod make_example;

#[test]
fn shipped_example_is_reproducible() {
    let mut text = Vec::new();
    ug_motion::bvh::write_bvh_to(&mut text, &make_example::wave(), &ug_motion::WriteOptions::default()).unwrap();
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/examples/wave.bvh");
    let shipped = std::fs::read(path).unwrap();
    assert!(
        text == shipped,
        "assets/examples/wave.bvh is stale: run `cargo run --release -p ug-motion --example make_example -- assets/examples/wave.bvh`"
    );
}

/// SPEC §2.4 U3/U4 in the two unifications of the ZEGGS example: the paper's puts the feet on the
/// ground and the first frame's root over the origin; the reference's (compat) keeps the file's
/// root height and the absolute root positions, and turns the arms by permuting channels, so the
/// rest pose's offsets are the paper's and the rotations stay close to the exact ones.
#[test]
fn compat_unification_keeps_the_file_root() {
    use ug_motion::ops::{Unification, apply_profile, unify_with};
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/examples/wave.bvh");
    let file = ug_motion::read_bvh(path, &ug_motion::ReadOptions::default()).unwrap();
    let zeggs = ug_motion::ProfileSet::builtin().resolve("zeggs").unwrap();
    let kept = apply_profile(&file.motion, &zeggs).unwrap();
    let (paper, p) = unify_with(&kept, &zeggs, Unification::Paper).unwrap();
    let (compat, c) = unify_with(&kept, &zeggs, Unification::Compat).unwrap();
    let file_y = kept.skeleton().joint(0).offset.y;
    assert_eq!(compat.skeleton().joint(0).offset, ug_motion::Vec3::new(0.0, file_y, 0.0));
    assert_eq!(paper.skeleton().joint(0).offset.y, p.hip_height);
    assert_eq!(c.recentred_by, ug_motion::Vec3::zeros());
    for f in [0, kept.frames() / 2] {
        assert!((compat.translation(f, 0) - kept.translation(f, 0)).norm() < 1e-9, "absolute root kept");
        assert!((paper.translation(f, 0) - (kept.translation(f, 0) - p.recentred_by)).norm() < 1e-9);
    }
    assert_eq!(c.t_pose_degrees, p.t_pose_degrees);
    println!("quarter turns: {:?}", c.t_pose_degrees);
    for j in 0..kept.joints() {
        let (a, b) = (paper.skeleton().joint(j).offset, compat.skeleton().joint(j).offset);
        assert!(j == 0 || (a - b).norm() < 1e-9, "joint {j}: offsets {a:?} and {b:?}");
    }
    // The permutation is exact where one of the two swapped angles is zero (as in this example,
    // whose joints turn about one axis at a time) and close otherwise (SPEC vectors: 8.6° at most
    // there).
    let worst = (0..kept.joints())
        .flat_map(|j| (0..kept.frames()).map(move |f| (f, j)))
        .map(|(f, j)| paper.rotation(f, j).angle_to(&compat.rotation(f, j)))
        .fold(0.0, f64::max);
    println!("largest rotation difference between the two unifications: {:.2}°", worst.to_degrees());
    assert!(worst < 0.5, "{worst} rad");
}
