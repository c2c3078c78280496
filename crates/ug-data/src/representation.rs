//! The per-edge quaternion representation the retargeting network reads (SPEC §2.6).
//!
//! One edge per non-root joint j = e + 1, from its parent to it. Edge e carries the network
//! quaternion (SPEC §2.1) of the edge's **parent** joint, so branching joints appear once per
//! child edge and leaves' own rotations are dropped. A frame is
//! `[q_edge0 (4), …, q_edge(E−1) (4), root position (3)]`: 103 channels for Trinity's 26 joints,
//! 107 for ZEGGS's 27.

use ug_motion::rotation::{network_quaternion, quat_from_wxyz, quat_to_wxyz};
use ug_motion::{Motion, Quat, Skeleton, Vec3};

/// Channels per frame for a skeleton of `joints` joints: 4 per edge plus the root position.
pub fn channels(joints: usize) -> usize {
    4 * joints.saturating_sub(1) + 3
}

/// The representation of every frame, row-major `frames × channels`.
pub fn edge_frames(motion: &Motion) -> Vec<f32> {
    let s = motion.skeleton();
    let n = s.len();
    let mut out = Vec::with_capacity(motion.frames() * channels(n));
    for f in 0..motion.frames() {
        for child in 1..n {
            let parent = s.parent(child).unwrap_or(0);
            let q = network_quaternion(quat_to_wxyz(&motion.rotation(f, parent)));
            out.extend(q.iter().map(|&c| c as f32));
        }
        let root = motion.translation(f, 0);
        out.extend([root.x as f32, root.y as f32, root.z as f32]);
    }
    out
}

/// World joint positions of one frame of the representation (SPEC §2.6 "FK from this
/// representation"): identity at the root slot, edge e's quaternion at joint e + 1's slot,
/// accumulated down the chains; quaternions are normalised first.
pub fn positions_from_edges(frame: &[f32], skeleton: &Skeleton) -> Vec<Vec3> {
    let n = skeleton.len();
    let mut accumulated = vec![Quat::identity(); n];
    let mut positions = vec![Vec3::zeros(); n];
    positions[0] =
        Vec3::new(f64::from(frame[4 * (n - 1)]), f64::from(frame[4 * (n - 1) + 1]), f64::from(frame[4 * (n - 1) + 2]));
    for j in 1..n {
        let e = j - 1;
        let wxyz = [frame[4 * e], frame[4 * e + 1], frame[4 * e + 2], frame[4 * e + 3]].map(f64::from);
        let q = quat_from_wxyz(wxyz).unwrap_or_else(Quat::identity);
        let p = skeleton.parent(j).unwrap_or(0);
        // The edge holds the parent's rotation, so A_j is the parent's global rotation.
        accumulated[j] = accumulated[p] * q;
        positions[j] = positions[p] + accumulated[j] * skeleton.joint(j).offset;
    }
    positions
}
