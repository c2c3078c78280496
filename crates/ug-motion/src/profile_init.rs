//! A starting profile for an unknown rig (`unigesture profile init TAKE.bvh`): the joints to
//! keep, end effectors and contact joints guessed from the hierarchy and the joint names, with
//! a comment on every guess, and the rig's unified rest skeleton as `[rest]`.
//!
//! The guess, on the rest pose as read:
//! 1. The **legs** are the two chains from the root to the lowest leaves of the hierarchy (one
//!    on each side); a joint named like a toe ends the chain when one exists, else its last joint.
//! 2. The **head** chain ends at the joint named `head` (else the highest leaf); the **hands**
//!    are the joints named `hand`/`wrist` on the chains to the two leaves farthest out to each
//!    side (else the last joint before those chains branch into fingers).
//! 3. The **spine** runs from the root to the joint where the head and both arms part, the
//!    neck from there to the head, each arm from there to its hand.
//! 4. **Left** and **right** come from the names (`Left…`, `L_…`, `…_l`, `….L`) where they
//!    say it, else from the sign of x (the character's left is +x when it faces +z).
//!
//! Fingers, eyes, jaw, twist and end joints below those are left out.

use std::fmt::Write as _;

use crate::ops::{Unification, apply_profile, unify_with};
use crate::profile::{Profile, RestSkeleton};
use crate::{Motion, Vec3};

/// Which side a joint's name says, if any (`Some(true)` for left): the whole word anywhere (`LeftArm`), its letter as a
/// prefix or suffix (`L_Arm`, `Arm.L`, `arm-l`), or its abbreviation first (`LftArm`).
pub fn side_of_name(name: &str) -> Option<bool> {
    let n = name.to_ascii_lowercase();
    let says = |word: &str, letter: char, short: &str| {
        n.contains(word)
            || n.starts_with(short)
            || ['_', '.'].iter().any(|sep| n.starts_with(&format!("{letter}{sep}")))
            || ['_', '.', '-'].iter().any(|sep| n.ends_with(&format!("{sep}{letter}")))
    };
    match (says("left", 'l', "lft"), says("right", 'r', "rgt")) {
        (true, false) => Some(true),
        (false, true) => Some(false),
        _ => None,
    }
}

fn named(name: &str, words: &[&str]) -> bool {
    let n = name.to_ascii_lowercase();
    words.iter().any(|w| n.contains(w))
}

/// The path from the root to `j`, root first.
fn path_to(parents: &[Option<usize>], j: usize) -> Vec<usize> {
    let mut out = vec![j];
    let mut k = j;
    while let Some(p) = parents[k] {
        out.push(p);
        k = p;
    }
    out.reverse();
    out
}

/// A profile guessed from `motion`'s skeleton, as commented TOML text with a `[rest]` from the
/// unified rest pose, and the notes of what was guessed how. `name` is the profile's name.
pub fn guess_profile(motion: &Motion, name: &str, source: &str) -> Result<(String, Profile), String> {
    let s = motion.skeleton();
    let n = s.len();
    if n < 10 {
        return Err(format!("{source}: {n} joints are too few for legs, spine, head and two arms"));
    }
    let parents: Vec<Option<usize>> = (0..n).map(|j| s.parent(j)).collect();
    let children = s.children();
    let pos: Vec<Vec3> = s.rest_positions();
    let leaves: Vec<usize> = (0..n).filter(|&j| children[j].is_empty()).collect();
    let extent = s.rest_extent().max(1e-9);
    let side = |j: usize| -> bool {
        // The nearest joint on the path that names a side, else the x sign.
        path_to(&parents, j).iter().rev().find_map(|&k| side_of_name(s.name(k))).unwrap_or(pos[j].x > 0.0)
    };
    let mut notes: Vec<String> = Vec::new();

    // Head: the joint named head, else the highest leaf.
    let head = (0..n)
        .filter(|&j| named(s.name(j), &["head"]) && !named(s.name(j), &["end", "top", "nub", "site"]))
        .min_by_key(|&j| path_to(&parents, j).len())
        .map(|j| (j, "named head"))
        .or_else(|| {
            leaves.iter().copied().max_by(|&a, &b| pos[a].y.total_cmp(&pos[b].y)).map(|j| (j, "the highest leaf"))
        })
        .ok_or_else(|| format!("{source}: no head"))?;
    // Legs: the lowest leaf on each side.
    let lowest = |left: bool| {
        leaves.iter().copied().filter(|&j| side(j) == left).min_by(|&a, &b| pos[a].y.total_cmp(&pos[b].y)).ok_or_else(
            || format!("{source}: no leaf joint on the {} side for a foot", if left { "left" } else { "right" }),
        )
    };
    let leg = |left: bool, notes: &mut Vec<String>| -> Result<Vec<usize>, String> {
        let leaf = lowest(left)?;
        let path = path_to(&parents, leaf);
        // The leg leaves the body where its path parts from the head's.
        let to_head = path_to(&parents, head.0);
        let start = path.iter().zip(&to_head).take_while(|(a, b)| a == b).count().max(1);
        let mut chain: Vec<usize> = path[start..].to_vec();
        if let Some(t) = chain.iter().position(|&k| named(s.name(k), &["toe"])) {
            chain.truncate(t + 1);
        }
        let side_name = if left { "left" } else { "right" };
        notes.push(format!(
            "{side_name} leg: {} (the chain to the lowest leaf on the {side_name})",
            chain.iter().map(|&k| s.name(k)).collect::<Vec<_>>().join(" → ")
        ));
        Ok(chain)
    };
    let left_leg = leg(true, &mut notes)?;
    let right_leg = leg(false, &mut notes)?;
    if left_leg.len() < 2 || right_leg.len() < 2 {
        return Err(format!("{source}: a leg of fewer than two joints (hip and foot) was found"));
    }

    // Hands: the farthest leaf out on each side; on its path the joint named hand/wrist, else
    // the last joint before the path branches (into fingers).
    let hand = |left: bool| -> Result<(usize, &'static str), String> {
        let leaf = leaves
            .iter()
            .copied()
            .filter(|&j| side(j) == left && !path_to(&parents, j).contains(&head.0))
            .max_by(|&a, &b| pos[a].x.abs().total_cmp(&pos[b].x.abs()))
            .ok_or_else(|| format!("{source}: no arm on the {} side", if left { "left" } else { "right" }))?;
        let path = path_to(&parents, leaf);
        if let Some(&k) = path.iter().find(|&&k| named(s.name(k), &["hand", "wrist"])) {
            return Ok((k, "named hand or wrist"));
        }
        let below_shoulder = path.iter().rposition(|&k| children[k].len() > 1 && pos[k].x.abs() > 0.05 * extent);
        Ok(match below_shoulder {
            Some(i) => (path[i], "where the arm branches into fingers"),
            None => (leaf, "the arm's last joint"),
        })
    };
    let (left_hand, lh_why) = hand(true)?;
    let (right_hand, rh_why) = hand(false)?;
    notes.push(format!("head: {} ({})", s.name(head.0), head.1));
    notes.push(format!("left hand: {} ({lh_why})", s.name(left_hand)));
    notes.push(format!("right hand: {} ({rh_why})", s.name(right_hand)));

    // The spine ends where head and arms part: the deepest joint on all three paths.
    let (ph, pl, pr) = (path_to(&parents, head.0), path_to(&parents, left_hand), path_to(&parents, right_hand));
    let common = ph.iter().zip(&pl).zip(&pr).take_while(|((a, b), c)| a == b && b == c).count();
    if common == 0 {
        return Err(format!("{source}: head and hands share no ancestor"));
    }
    let spine: Vec<usize> = ph[1..common].to_vec();
    let neck: Vec<usize> = ph[common..].to_vec();
    let left_arm: Vec<usize> = pl[common..].to_vec();
    let right_arm: Vec<usize> = pr[common..].to_vec();
    if spine.is_empty() || neck.is_empty() || left_arm.len() < 2 || right_arm.len() < 2 {
        return Err(format!(
            "{source}: the chains found (spine {}, neck {}, arms {} and {} joints) cannot make the six body parts",
            spine.len(),
            neck.len(),
            left_arm.len(),
            right_arm.len()
        ));
    }
    notes.push(format!(
        "spine: {} (root to where head and arms part)",
        spine.iter().map(|&k| s.name(k)).collect::<Vec<_>>().join(" → ")
    ));
    let order: Vec<usize> = std::iter::once(0)
        .chain(left_leg.iter().copied())
        .chain(right_leg.iter().copied())
        .chain(spine.iter().copied())
        .chain(neck.iter().copied())
        .chain(left_arm.iter().copied())
        .chain(right_arm.iter().copied())
        .collect();
    if parents[left_leg[0]] != Some(0) || parents[right_leg[0]] != Some(0) {
        notes.push("the legs do not hang from the root directly; the joints between are left out".into());
    }

    // Contact: toe = the leg's last joint, ankle = the one before it when the leg has a toe.
    let ankle = |leg: &[usize]| if leg.len() >= 4 { leg[leg.len() - 2] } else { leg[leg.len() - 1] };
    let name_of = |j: usize| s.name(j).to_string();
    let joints: Vec<String> = order.iter().map(|&j| name_of(j)).collect();
    let q = |v: &str| format!("\"{}\"", v.replace('\\', "\\\\").replace('"', "\\\""));

    let mut t = String::new();
    let _ = writeln!(t, "# A profile guessed by `unigesture profile init` from {source}.");
    let _ = writeln!(t, "# Check every guess below, edit what is wrong, then pass the file as --profile.");
    for note in &notes {
        let _ = writeln!(t, "# guessed {note}");
    }
    let _ = writeln!(t, "name = {}", q(name));
    let _ =
        writeln!(t, "description = {}", q(&format!("{} joints kept of the {n}-joint rig in {source}", joints.len())));
    let _ = writeln!(t);
    let _ = writeln!(t, "# Internal order: root, left leg, right leg, spine, neck and head, left arm, right arm.");
    let _ = writeln!(t, "joints = [");
    let groups: [(&str, &[usize]); 7] = [
        ("root", &order[..1]),
        ("left leg", &left_leg),
        ("right leg", &right_leg),
        ("spine", &spine),
        ("neck and head", &neck),
        ("left arm", &left_arm),
        ("right arm", &right_arm),
    ];
    for (what, js) in groups {
        let list: Vec<String> = js.iter().map(|&j| q(s.name(j))).collect();
        let _ = writeln!(t, "    {}, # {what}", list.join(", "));
    }
    let _ = writeln!(t, "]");
    let _ = writeln!(t);
    let _ = writeln!(t, "# Feet: the legs' last joints; head and hands as guessed above.");
    let _ = writeln!(t, "[end_effectors]");
    let _ = writeln!(t, "left_foot = {}", q(&name_of(*left_leg.last().unwrap_or(&0))));
    let _ = writeln!(t, "right_foot = {}", q(&name_of(*right_leg.last().unwrap_or(&0))));
    let _ = writeln!(t, "head = {}", q(&name_of(head.0)));
    let _ = writeln!(t, "left_hand = {}", q(&name_of(left_hand)));
    let _ = writeln!(t, "right_hand = {}", q(&name_of(right_hand)));
    let _ = writeln!(t);
    let _ = writeln!(t, "# Foot contact: the toes are the legs' last joints, the ankles the joints above them");
    let _ = writeln!(t, "# (the same joint when a leg has no toe).");
    let _ = writeln!(t, "[contact]");
    let _ = writeln!(t, "right_toe = {}", q(&name_of(*right_leg.last().unwrap_or(&0))));
    let _ = writeln!(t, "left_toe = {}", q(&name_of(*left_leg.last().unwrap_or(&0))));
    let _ = writeln!(t, "left_ankle = {}", q(&name_of(ankle(&left_leg))));
    let _ = writeln!(t, "right_ankle = {}", q(&name_of(ankle(&right_leg))));
    let _ = writeln!(t);
    let _ = writeln!(t, "# Every take is labelled Neutral; use rule = \"name-field\" to read styles from file names.");
    let _ = writeln!(t, "[style]\nrule = \"fixed\"\nlabel = \"Neutral\"");
    let _ = writeln!(t);
    let _ = writeln!(t, "# The arms are put into a T-pose (from the first arm joint to the hand) before training.");
    let _ = writeln!(t, "[unify]\nface_forward = true\nrecenter = true");
    for (arm, dir) in [(&left_arm, "1.0"), (&right_arm, "-1.0")] {
        let _ = writeln!(
            t,
            "\n[[unify.t_pose]]\njoint = {}\nend = {}\ndirection = [{dir}, 0.0, 0.0]\naxis = \"z\"",
            q(s.name(arm[0])),
            q(s.name(*arm.last().unwrap_or(&0)))
        );
    }
    let without_rest = Profile::from_toml(&t, source).map_err(|e| format!("{source}: the guessed profile: {e}"))?;

    // [rest]: the rig's rest skeleton after unification (T-pose, facing +z, feet on the floor).
    let mut one = motion.clone();
    one.truncate(1);
    let kept = apply_profile(&one, &without_rest).map_err(|e| format!("{source}: {e}"))?;
    let (unified, _) = unify_with(&kept, &without_rest, Unification::Paper).map_err(|e| format!("{source}: {e}"))?;
    let rest = unified.skeleton();
    let rest_skeleton = RestSkeleton {
        rotation_order: motion.rotation_orders().first().copied().unwrap_or(crate::RotationOrder::Zxy),
        parents: rest.parent_array(),
        offsets: rest.joints().iter().map(|j| j.offset.into()).collect(),
    };
    let _ = writeln!(t);
    let _ = writeln!(t, "# The rig's rest skeleton after unification (cm), for `unigesture synth --profile`.");
    let _ = writeln!(t, "[rest]");
    let _ = writeln!(t, "rotation_order = \"{}\"", rest_skeleton.rotation_order);
    let parents_text: Vec<String> = rest_skeleton.parents.iter().map(|p| p.to_string()).collect();
    let _ = writeln!(t, "parents = [{}]", parents_text.join(", "));
    let _ = writeln!(t, "offsets = [");
    for (j, o) in rest_skeleton.offsets.iter().enumerate() {
        let _ = writeln!(t, "    [{:.4}, {:.4}, {:.4}], # {}", o[0], o[1], o[2], joints[j]);
    }
    let _ = writeln!(t, "]");
    let profile = Profile::from_toml(&t, source).map_err(|e| format!("{source}: the guessed profile: {e}"))?;
    Ok((t, profile))
}

#[cfg(test)]
mod tests {
    use super::side_of_name;

    #[test]
    fn sides_come_from_the_usual_naming_schemes() {
        for left in ["LeftArm", "mixamorig:LeftHand", "L_Thigh", "l.foot", "Arm.L", "arm_l", "arm-l", "LftArm"] {
            assert_eq!(side_of_name(left), Some(true), "{left}");
        }
        for right in ["RightArm", "R_Thigh", "Arm.R", "shin_r", "RgtHand"] {
            assert_eq!(side_of_name(right), Some(false), "{right}");
        }
        for neither in ["Hips", "Head", "Spine1", "LeftRight", "Chest"] {
            assert_eq!(side_of_name(neither), None, "{neither}");
        }
    }
}
