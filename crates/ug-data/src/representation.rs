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

fn quat_of(frame: &[f32], edge: usize) -> Quat {
    let wxyz = [frame[4 * edge], frame[4 * edge + 1], frame[4 * edge + 2], frame[4 * edge + 3]].map(f64::from);
    quat_from_wxyz(wxyz).unwrap_or_else(Quat::identity)
}

fn root_of(frame: &[f32]) -> Vec3 {
    let n = frame.len();
    Vec3::new(f64::from(frame[n - 3]), f64::from(frame[n - 2]), f64::from(frame[n - 1]))
}

/// A motion on `skeleton` from `frames × channels` representation rows, as close to the rows'
/// per-edge FK ([`positions_from_edges`]) as one rotation per joint allows.
///
/// A branching joint appears once per child edge, and decoder output gives each copy its own
/// value. Each joint's global rotation is the average of the per-edge global rotations that
/// place its children (sign-aligned quaternions weighted by the child offset's length), and its
/// local rotation follows from its parent's: every joint below a branch then turns exactly as in
/// the per-edge FK, and only the children of a branching joint are placed with the average (a
/// few millimetres where the copies differ by a degree or two). Taking one copy for all
/// children instead would turn the legs with the spine's copy of the hips: feet centimetres off.
/// For rows made from a BVH the copies agree and the rotations come back exactly. Leaves keep
/// the identity, the root gets the root position.
pub fn motion_from_edges(
    rows: &[f32],
    skeleton: &ug_motion::Skeleton,
    frame_time: f64,
) -> Result<Motion, ug_motion::MotionError> {
    let n = skeleton.len();
    let c = channels(n);
    let children = skeleton.children();
    let mut rotations = Vec::with_capacity(rows.len() / c * n);
    let mut root = Vec::new();
    for frame in rows.chunks_exact(c) {
        // placing[k]: the global rotation that places joint k's offset in the per-edge FK.
        let mut placing = vec![Quat::identity(); n];
        for k in 1..n {
            placing[k] = placing[skeleton.parent(k).unwrap_or(0)] * quat_of(frame, k - 1);
        }
        let mut global = vec![Quat::identity(); n];
        for j in 0..n {
            let parent = skeleton.parent(j).map_or_else(Quat::identity, |p| global[p]);
            global[j] = if children[j].is_empty() {
                parent
            } else {
                weighted_mean(children[j].iter().map(|&k| (placing[k], skeleton.joint(k).offset.norm())))
            };
            rotations.push(parent.inverse() * global[j]);
        }
        root.push(root_of(frame));
    }
    let mut translations = vec![None; n];
    translations[0] = Some(root);
    Motion::new(skeleton.clone(), vec![ug_motion::RotationOrder::Xyz; n], frame_time, rotations, translations)
}

/// The normalised weighted sum of quaternions, each sign-aligned with the first (equal weights
/// where all are zero).
fn weighted_mean(items: impl Iterator<Item = (Quat, f64)>) -> Quat {
    let items: Vec<(Quat, f64)> = items.collect();
    let Some(&(first, _)) = items.first() else { return Quat::identity() };
    if items.len() == 1 {
        return first;
    }
    let total: f64 = items.iter().map(|(_, w)| w).sum();
    let reference = quat_to_wxyz(&first);
    let mut sum = [0.0; 4];
    for (q, w) in &items {
        let w = if total > 0.0 { *w } else { 1.0 };
        let v = quat_to_wxyz(q);
        let sign = if v.iter().zip(&reference).map(|(a, b)| a * b).sum::<f64>() < 0.0 { -w } else { w };
        for (s, x) in sum.iter_mut().zip(v) {
            *s += sign * x;
        }
    }
    quat_from_wxyz(sum).unwrap_or(first)
}

/// A motion on `written` whose joint j takes the rotation of edge `edge_of[j]` of each
/// `channels`-wide representation row (the identity for `None`) and whose root takes the root
/// position.
fn motion_of_edges(
    rows: &[f32],
    channels: usize,
    written: ug_motion::Skeleton,
    edge_of: &[Option<usize>],
    frame_time: f64,
) -> Result<Motion, ug_motion::MotionError> {
    let m = written.len();
    let mut rotations = Vec::with_capacity(rows.len() / channels * m);
    let mut root = Vec::new();
    for frame in rows.chunks_exact(channels) {
        rotations.extend(edge_of.iter().map(|e| e.map_or_else(Quat::identity, |e| quat_of(frame, e))));
        root.push(root_of(frame));
    }
    let mut translations = vec![None; m];
    translations[0] = Some(root);
    Motion::new(written, vec![ug_motion::RotationOrder::Xyz; m], frame_time, rotations, translations)
}

/// The "virtual-joint" layout of SPEC §2.9 for writing decoder output exactly: the root has a
/// zero offset and the root position in its channels; before each child of a joint with several
/// children a zero-offset joint `<child>_virtual` is inserted, which carries that branch's copy
/// of the parent's rotation (the branching joint itself keeps the identity); leaves keep the
/// identity. FK of the result equals the per-edge FK of the rows.
pub fn virtual_joint_motion(
    rows: &[f32],
    skeleton: &ug_motion::Skeleton,
    frame_time: f64,
) -> Result<Motion, ug_motion::MotionError> {
    let n = skeleton.len();
    let c = channels(n);
    let children = skeleton.children();
    // Written joints: (name, parent in the new list, offset, edge whose rotation it carries).
    let mut joints: Vec<(String, Option<usize>, Vec3, Option<usize>)> = Vec::new();
    let mut stack: Vec<(usize, Option<usize>)> = vec![(0, None)];
    while let Some((j, parent)) = stack.pop() {
        let kids = &children[j];
        let branching = kids.len() > 1;
        let own_edge = if branching { None } else { kids.first().map(|&k| k - 1) };
        let offset = if j == 0 { Vec3::zeros() } else { skeleton.joint(j).offset };
        joints.push((skeleton.name(j).to_string(), parent, offset, own_edge));
        let me = joints.len() - 1;
        let mut next = Vec::with_capacity(kids.len());
        for &k in kids {
            if branching {
                joints.push((format!("{}_virtual", skeleton.name(k)), Some(me), Vec3::zeros(), Some(k - 1)));
                next.push((k, Some(joints.len() - 1)));
            } else {
                next.push((k, Some(me)));
            }
        }
        stack.extend(next.into_iter().rev());
    }
    let list: Vec<ug_motion::Joint> =
        joints.iter().map(|(name, p, o, _)| ug_motion::Joint::new(name.clone(), *p, *o)).collect();
    let written = ug_motion::Skeleton::new(reorder_parents_first(list))?;
    let edge_of: Vec<Option<usize>> = written
        .joints()
        .iter()
        .map(|wj| joints.iter().find(|(n, ..)| *n == wj.name).and_then(|(_, _, _, e)| *e))
        .collect();
    motion_of_edges(rows, c, written, &edge_of, frame_time)
}

/// Reorders joints depth-first (children in the order given), fixing parent indices, so that
/// parents come first and the BVH writer's order matches SPEC §2.9's listing.
fn reorder_parents_first(joints: Vec<ug_motion::Joint>) -> Vec<ug_motion::Joint> {
    let n = joints.len();
    let mut children = vec![Vec::new(); n];
    for (i, j) in joints.iter().enumerate() {
        if let Some(p) = j.parent {
            children[p].push(i);
        }
    }
    let mut order = Vec::with_capacity(n);
    let mut stack = vec![0usize];
    while let Some(i) = stack.pop() {
        order.push(i);
        stack.extend(children[i].iter().rev());
    }
    let mut new_index = vec![0usize; n];
    for (k, &i) in order.iter().enumerate() {
        new_index[i] = k;
    }
    order
        .iter()
        .map(|&i| ug_motion::Joint { parent: joints[i].parent.map(|p| new_index[p]), ..joints[i].clone() })
        .collect()
}

/// The joints of motion made from per-edge rows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Layout {
    /// The output layout of `generate` and `retarget` (SPEC §2.9): the profile's joints plus a
    /// zero-offset `<child>_virtual` joint before each child of a branching joint (33 joints for
    /// ZEGGS, the reference's metric layout): the decoder's output exactly.
    #[default]
    Virtual,
    /// The profile's joints: a branching joint takes the bone-length-weighted average of its
    /// copies, and its children absorb the difference ([`motion_from_edges`]).
    Skeleton,
}

/// `frames × channels` per-edge rows of `skeleton` at 30 fps as a motion in `layout`.
pub fn edge_motion(rows: &[f32], skeleton: &Skeleton, layout: Layout) -> Result<Motion, ug_motion::MotionError> {
    match layout {
        Layout::Virtual => virtual_joint_motion(rows, skeleton, 1.0 / 30.0),
        Layout::Skeleton => motion_from_edges(rows, skeleton, 1.0 / 30.0),
    }
}
