//! Classical name-mapping retargeting: the baseline the neural retargeting must beat.

use crate::motion::{Motion, MotionError};
use crate::rotation::{Quat, RotationOrder, Vec3, best_rotation};
use crate::skeleton::Skeleton;

/// Settings of [`retarget_classic`].
#[derive(Clone, Debug, PartialEq)]
pub struct RetargetOptions {
    /// Factor applied to the root translation (usually target height / source height).
    pub root_scale: f64,
    /// Euler order of each target joint in the output; `None` uses each mapped source joint's
    /// order (ZYX for unmapped joints).
    pub rotation_orders: Option<Vec<RotationOrder>>,
}

/// Moves `source` onto the `target` skeleton by joint name.
///
/// Both skeletons should be in comparable rest poses (unify both first). Each target joint with
/// a source joint of the same name (namespace and case ignored; roots always match) takes that
/// joint's world rotation, corrected by the rotation that aligns the target's rest bone
/// directions with the source's (shortest arc for one child, least squares for several), so bone
/// directions follow the source even where the rest poses differ slightly. Target joints without
/// a match keep the identity local rotation. The root translation is scaled by `root_scale`.
pub fn retarget_classic(source: &Motion, target: &Skeleton, options: &RetargetOptions) -> Result<Motion, MotionError> {
    let src = source.skeleton();
    let map: Vec<Option<usize>> =
        (0..target.len()).map(|j| if j == 0 { Some(0) } else { src.find(target.name(j)) }).collect();
    let align = alignments(src, target, &map);
    let n = target.len();
    let mut rotations = Vec::with_capacity(source.frames() * n);
    let mut src_world = vec![Quat::identity(); src.len()];
    let mut tgt_world = vec![Quat::identity(); n];
    for f in 0..source.frames() {
        for j in 0..src.len() {
            let local = source.rotation(f, j);
            src_world[j] = match src.parent(j) {
                Some(p) => src_world[p] * local,
                None => local,
            };
        }
        for j in 0..n {
            let parent_world = target.parent(j).map_or(Quat::identity(), |p| tgt_world[p]);
            tgt_world[j] = match map[j] {
                Some(s) => src_world[s] * align[j],
                None => parent_world,
            };
            rotations.push(parent_world.inverse() * tgt_world[j]);
        }
    }
    let root_track: Vec<Vec3> = (0..source.frames()).map(|f| source.translation(f, 0) * options.root_scale).collect();
    let mut translations = vec![None; n];
    translations[0] = Some(root_track);
    let orders = match &options.rotation_orders {
        Some(o) => o.clone(),
        None => map.iter().map(|m| m.map_or(RotationOrder::Zyx, |s| source.rotation_orders()[s])).collect(),
    };
    Motion::new(target.clone(), orders, source.frame_time(), rotations, translations)
}

/// Per target joint, the rotation taking its rest bone directions (towards the nearest matched
/// joint in each child subtree) onto the source's.
fn alignments(src: &Skeleton, target: &Skeleton, map: &[Option<usize>]) -> Vec<Quat> {
    let src_rest = src.rest_positions();
    let tgt_rest = target.rest_positions();
    let children = target.children();
    let first_mapped = |start: usize| {
        let mut stack = vec![start];
        while let Some(j) = stack.pop() {
            if map[j].is_some() {
                return Some(j);
            }
            stack.extend(children[j].iter().rev());
        }
        None
    };
    (0..target.len())
        .map(|j| {
            let Some(s) = map[j] else { return Quat::identity() };
            let (from, to): (Vec<Vec3>, Vec<Vec3>) = children[j]
                .iter()
                .filter_map(|&c| first_mapped(c))
                .filter_map(|m| map[m].map(|sm| (tgt_rest[m] - tgt_rest[j], src_rest[sm] - src_rest[s])))
                .unzip();
            best_rotation(&from, &to)
        })
        .collect()
}
