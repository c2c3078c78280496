//! A BVH written piece by piece ([`ug_motion::BvhStream`]) is byte for byte the file
//! `write_bvh` writes for the whole motion, and nothing is at the path before it finishes.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{Rng, random_motion};
use ug_motion::bvh::write_bvh_to;
use ug_motion::{BvhStream, Motion, WriteOptions};

/// Frames `[a, b)` of `m`.
fn piece(m: &Motion, a: usize, b: usize) -> Motion {
    let j = m.joints();
    let rotations = (a..b).flat_map(|f| m.frame_rotations(f).to_vec()).collect();
    let translations = (0..j).map(|k| m.translation_track(k).map(|t| t[a..b].to_vec())).collect();
    Motion::new(m.skeleton().clone(), m.rotation_orders().to_vec(), m.frame_time(), rotations, translations).unwrap()
}

#[test]
fn a_streamed_bvh_is_the_whole_file() {
    for seed in 0..6 {
        let m = random_motion(&mut Rng(seed), 3 + seed as usize * 3, 47);
        let mut whole = Vec::new();
        write_bvh_to(&mut whole, &m, &WriteOptions::default()).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.bvh");
        let mut s = BvhStream::new(&path, WriteOptions::default()).unwrap();
        let mut at = 0;
        for len in [1, 4, 13, 4, 25].iter().cycle() {
            let end = (at + len).min(m.frames());
            s.append(&piece(&m, at, end)).unwrap();
            at = end;
            if at == m.frames() {
                break;
            }
        }
        assert_eq!(s.frames(), m.frames());
        assert!(!path.exists(), "nothing at the path before finish");
        s.finish().unwrap();
        assert!(std::fs::read(&path).unwrap() == whole, "seed {seed}: the streamed file differs");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "no temporary file left");
    }
}
