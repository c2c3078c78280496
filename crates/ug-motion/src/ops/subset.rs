//! Keeping a subset of joints (SPEC §2.3) while leaving every kept joint's world transform
//! unchanged.

use crate::motion::{Motion, MotionError};
use crate::profile::{Profile, ProfileError};
use crate::rotation::{Quat, Vec3};
use crate::skeleton::{Joint, Skeleton};

/// Keeps the named joints, in the given order (root first, parents before children).
///
/// A removed joint between two kept ones is folded into the kept child: the child's local
/// rotation becomes the product of the chain's rotations and its translation the chain's
/// composed translation, so world positions and rotations of kept joints do not change. When that
/// translation varies over time (a removed joint that rotates) the child gets a translation track
/// and is written with position channels. A joint left without children gets an End Site at the
/// mean of its former children's offsets, so viewers draw it with its length.
pub fn select_joints<S: AsRef<str>>(motion: &Motion, names: &[S]) -> Result<Motion, MotionError> {
    let src = motion.skeleton();
    let old: Vec<usize> = names
        .iter()
        .map(|n| src.find(n.as_ref()).ok_or_else(|| MotionError::UnknownJoint(n.as_ref().into())))
        .collect::<Result<_, _>>()?;
    let mut new_index: Vec<Option<usize>> = vec![None; src.len()];
    for (k, &o) in old.iter().enumerate() {
        if let Some(first) = new_index[o] {
            let msg =
                format!("'{}' and '{}' both name joint '{}'", names[first].as_ref(), names[k].as_ref(), src.name(o));
            return Err(MotionError::Subset(msg));
        }
        new_index[o] = Some(k);
    }
    let kept_ancestor = |o: usize| {
        let mut j = src.parent(o);
        while let Some(p) = j {
            if new_index[p].is_some() {
                return Some(p);
            }
            j = src.parent(p);
        }
        None
    };
    let children = src.children();
    let mut joints = Vec::with_capacity(old.len());
    let mut chains = Vec::with_capacity(old.len());
    for (k, &o) in old.iter().enumerate() {
        let ancestor = kept_ancestor(o);
        let parent = ancestor.and_then(|a| new_index[a]);
        match (k, parent) {
            (0, Some(p)) => {
                let msg = format!(
                    "the first joint '{}' must be the top-most kept joint, but '{}' is above it",
                    src.name(o),
                    src.name(old[p])
                );
                return Err(MotionError::Subset(msg));
            }
            (k, None) if k > 0 => {
                let msg = format!("'{}' is not below the first joint '{}'", src.name(o), src.name(old[0]));
                return Err(MotionError::Subset(msg));
            }
            (k, Some(p)) if p > k => {
                let msg = format!(
                    "'{}' is listed before its ancestor '{}'; list parents first",
                    src.name(o),
                    src.name(old[p])
                );
                return Err(MotionError::Subset(msg));
            }
            _ => {}
        }
        let chain = chain_below(src, ancestor, o);
        let rest_offset: Vec3 = chain.iter().map(|&c| src.joint(c).offset).sum();
        let mut joint = Joint { parent, ..src.joint(o).clone() };
        joint.offset = rest_offset;
        let has_kept_child = (0..src.len()).any(|d| new_index[d].is_some() && src.is_ancestor(o, d));
        if !has_kept_child && joint.end_sites.is_empty() && !children[o].is_empty() {
            let mean = children[o].iter().map(|&c| src.joint(c).offset).sum::<Vec3>() / children[o].len() as f64;
            joint.end_sites.push(mean);
        }
        joints.push(joint);
        chains.push(chain);
    }
    let skeleton = Skeleton::new(joints)?;
    fold(motion, skeleton, &old, &chains)
}

/// The joints from just below `ancestor` (or from the root) down to `joint`, top-down.
fn chain_below(src: &Skeleton, ancestor: Option<usize>, joint: usize) -> Vec<usize> {
    let mut chain = vec![joint];
    let mut j = joint;
    while let Some(p) = src.parent(j) {
        if Some(p) == ancestor {
            break;
        }
        chain.push(p);
        j = p;
    }
    chain.reverse();
    chain
}

fn fold(motion: &Motion, mut skeleton: Skeleton, old: &[usize], chains: &[Vec<usize>]) -> Result<Motion, MotionError> {
    let frames = motion.frames();
    let mut rotations = Vec::with_capacity(frames * old.len());
    let mut tracks: Vec<Vec<Vec3>> = vec![Vec::with_capacity(frames); old.len()];
    for f in 0..frames {
        for (k, chain) in chains.iter().enumerate() {
            let (mut q, mut t) = (Quat::identity(), Vec3::zeros());
            for &c in chain {
                t += q * motion.translation(f, c);
                q *= motion.rotation(f, c);
            }
            rotations.push(q);
            tracks[k].push(t);
        }
    }
    let mut translations = Vec::with_capacity(old.len());
    for (k, track) in tracks.into_iter().enumerate() {
        let animated = motion.translation_track(old[k]).is_some();
        let constant = track.iter().all(|t| (t - track[0]).norm() < 1e-9);
        if animated || (!constant && !track.is_empty()) {
            translations.push(Some(track));
        } else {
            if let Some(t) = track.first() {
                skeleton.joints_mut()[k].offset = *t;
            }
            translations.push(None);
        }
    }
    let orders = old.iter().map(|&o| motion.rotation_orders()[o]).collect();
    Motion::new(skeleton, orders, motion.frame_time(), rotations, translations)
}

/// Keeps the profile's joints in the profile's order and names them as the profile does
/// (dropping namespace prefixes).
pub fn apply_profile(motion: &Motion, profile: &Profile) -> Result<Motion, ProfileError> {
    let missing = profile.missing_joints(motion.skeleton());
    if !missing.is_empty() {
        return Err(ProfileError::MissingJoints { profile: profile.name.clone(), missing });
    }
    let invalid = |e: MotionError| ProfileError::Invalid { origin: profile.name.clone(), message: e.to_string() };
    let mut out = select_joints(motion, &profile.joints).map_err(invalid)?;
    for (i, name) in profile.joints.iter().enumerate() {
        out.skeleton.rename(i, name).map_err(|e| invalid(e.into()))?;
    }
    Ok(out)
}
