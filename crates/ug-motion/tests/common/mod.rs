//! Helpers shared by the integration tests.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use ug_motion::{Joint, Motion, Quat, RotationOrder, Skeleton, Vec3};

/// A file under `../shared/data` (the real motion capture next to the project), or `None` with
/// a printed reason when it is absent, as in a user's fresh clone. `UNIGESTURE_SHARED_DATA`
/// points elsewhere.
pub fn shared_data(rel: &str) -> Option<PathBuf> {
    let root = std::env::var_os("UNIGESTURE_SHARED_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"));
    let path = root.join(rel);
    if path.exists() {
        Some(path)
    } else {
        eprintln!("skipping: {} is absent (the shared test data is not part of the project)", path.display());
        None
    }
}

/// Every BVH file under `../shared/data`, or an empty list with a printed reason.
pub fn shared_bvh_files() -> Vec<PathBuf> {
    let Some(root) = shared_data("") else { return Vec::new() };
    let mut out = Vec::new();
    let mut stack = vec![root];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("bvh")) {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

/// A small deterministic generator (SplitMix64), so tests need no extra dependency.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
    pub fn vec3(&mut self, scale: f64) -> Vec3 {
        Vec3::new(self.uniform(-scale, scale), self.uniform(-scale, scale), self.uniform(-scale, scale))
    }
    pub fn rotation(&mut self) -> Quat {
        let order = RotationOrder::ALL[self.below(6)];
        ug_motion::rotation::euler_to_quat(
            order,
            [self.uniform(-180.0, 180.0), self.uniform(-89.0, 89.0), self.uniform(-180.0, 180.0)],
        )
    }
}

/// A random tree of `joints` joints with random offsets, rotations, Euler orders and a root
/// trajectory, over `frames` frames at 30 fps. Some non-root joints get translation tracks too.
pub fn random_motion(rng: &mut Rng, joints: usize, frames: usize) -> Motion {
    let mut list = vec![Joint::new("J0", None, rng.vec3(50.0))];
    for j in 1..joints {
        list.push(Joint::new(format!("J{j}"), Some(rng.below(j)), rng.vec3(20.0)));
    }
    let skeleton = Skeleton::new(list).unwrap();
    let orders = (0..joints).map(|_| RotationOrder::ALL[rng.below(6)]).collect();
    let rotations = (0..frames * joints).map(|_| rng.rotation()).collect();
    let translations = (0..joints)
        .map(|j| (j == 0 || rng.below(5) == 0).then(|| (0..frames).map(|_| rng.vec3(100.0)).collect()))
        .collect();
    Motion::new(skeleton, orders, 1.0 / 30.0, rotations, translations).unwrap()
}

/// Largest distance between corresponding world positions of two motions with the same joints
/// (matched by name) and frames.
pub fn max_position_gap(a: &Motion, b: &Motion) -> f64 {
    assert_eq!(a.frames(), b.frames());
    let (fa, fb) = (a.fk(), b.fk());
    let mut worst: f64 = 0.0;
    for j in 0..a.joints() {
        let k = b.skeleton().find(a.skeleton().name(j)).unwrap();
        for f in 0..a.frames() {
            worst = worst.max((fa.position(f, j) - fb.position(f, k)).norm());
        }
    }
    worst
}
