//! Rest-pose unification (SPEC §2.4): every skeleton in a T-pose, facing +z, root above the
//! origin with the feet on y = 0. Only the representation changes, not the motion, except for
//! the documented heading turn and the re-centring of the root.

use crate::motion::Motion;
use crate::profile::{Profile, ProfileError, TPoseRule};
use crate::rotation::{Axis, Quat, Vec3};
use crate::skeleton::Skeleton;

/// What [`unify`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct UnifyReport {
    /// Height of the root above the feet in the unified rest pose (the new root OFFSET y).
    pub hip_height: f64,
    /// The quarter turns applied by each T-pose rule: (shoulder, degrees).
    pub t_pose_degrees: Vec<(String, f64)>,
    /// The heading turn applied to the whole motion, in degrees.
    pub heading_degrees: f64,
    /// What was subtracted from every root position (x and z of the first frame).
    pub recentred_by: Vec3,
    /// Elevation of the left and right arm above the horizontal in the unified rest pose, in
    /// degrees (near 0 for a T-pose).
    pub arm_elevation_degrees: [f64; 2],
}

/// Rotates the rest offsets of every joint strictly below `joint` by `s`, compensating the joint
/// rotations so that every world position is unchanged: `joint` gets `R·s⁻¹`, each joint below it
/// `s·R·s⁻¹`, and translation tracks and End Sites below it are rotated like the offsets.
pub fn rotate_rest_below(motion: &mut Motion, joint: usize, s: Quat) {
    let below = turn_rest_vectors_below(motion, joint, s);
    let s_inv = s.inverse();
    for f in 0..motion.frames() {
        let rotations = motion.frame_rotations_mut(f);
        rotations[joint] *= s_inv;
        for (r, _) in rotations.iter_mut().zip(&below).filter(|(_, b)| **b) {
            *r = s * *r * s_inv;
        }
    }
}

/// Turns by `s` the rest vectors hanging below `joint`: the offsets and translation tracks of
/// its descendants and the end sites of it and its descendants. Returns which joints are
/// descendants.
fn turn_rest_vectors_below(motion: &mut Motion, joint: usize, s: Quat) -> Vec<bool> {
    let below: Vec<bool> = (0..motion.joints()).map(|j| motion.skeleton.is_ancestor(joint, j)).collect();
    for (j, joint_data) in motion.skeleton.joints_mut().iter_mut().enumerate() {
        if below[j] {
            joint_data.offset = s * joint_data.offset;
        }
        if below[j] || j == joint {
            joint_data.end_sites.iter_mut().for_each(|e| *e = s * *e);
        }
    }
    for (j, track) in motion.translations.iter_mut().enumerate() {
        if let (true, Some(track)) = (below[j], track) {
            track.iter_mut().for_each(|t| *t = s * *t);
        }
    }
    below
}

/// Rotates the whole motion by `s` about the world origin: the root's rotation becomes `s·R` and
/// its translation `s·t`.
pub fn rotate_world(motion: &mut Motion, s: Quat) {
    for t in motion.ensure_translation_track(0).iter_mut() {
        *t = s * *t;
    }
    for f in 0..motion.frames() {
        let root = &mut motion.frame_rotations_mut(f)[0];
        *root = s * *root;
    }
}

/// Applies the profile's unification rules to a motion already reduced to the profile's joints:
/// T-pose quarter turns and fixed rest rotations (U1), the heading turn (U2), root offset
/// (0, h_hip, 0) (U3) and re-centring (U4).
///
/// h_hip is the height of the root above the lower of the two foot end effectors in the rest
/// pose, so those touch y = 0.
pub fn unify(motion: &Motion, profile: &Profile) -> Result<(Motion, UnifyReport), ProfileError> {
    unify_with(motion, profile, Unification::Paper)
}

/// Which rest-pose unification (SPEC §2.4).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Unification {
    /// The paper's: exact T-pose conjugation, root OFFSET (0, h_hip, 0), the root re-centred
    /// where the profile asks for it.
    #[default]
    Paper,
    /// The reference implementation's, which its released networks were trained on: the T-pose
    /// quarter turns about z applied to the file's ZYX Euler angles by permuting and negating
    /// channels (Q1; approximate), the root OFFSET's x and z set to 0 with y kept as in the file
    /// (Q3), no re-centring (U4).
    Compat,
}

/// [`unify`] with the paper's or the reference's rules.
///
/// In `Compat`, the Euler angles permuted are those of each rotation in ZYX order with the
/// middle angle within ±90°: the file's own angles whenever they are in that range.
pub fn unify_with(motion: &Motion, profile: &Profile, how: Unification) -> Result<(Motion, UnifyReport), ProfileError> {
    let compat = how == Unification::Compat;
    let file_root_y = motion.skeleton.joints()[0].offset.y;
    let mut out = motion.clone();
    let find = |m: &Motion, name: &str| {
        m.skeleton
            .find(name)
            .ok_or_else(|| ProfileError::MissingJoints { profile: profile.name.clone(), missing: vec![name.into()] })
    };
    let mut t_pose_degrees = Vec::new();
    for rule in &profile.unify.t_pose {
        let (joint, end) = (find(&out, &rule.joint)?, find(&out, &rule.end)?);
        let degrees = t_pose_turn(&out.skeleton, joint, end, rule)
            .ok_or_else(|| invalid(profile, format!("[unify.t_pose] '{}' is not below '{}'", rule.end, rule.joint)))?;
        if degrees != 0.0 && compat {
            compat_quarter_turn(&mut out, joint, rule.axis, degrees)
                .map_err(|m| invalid(profile, format!("[unify.t_pose] '{}': {m}", rule.joint)))?;
        } else if degrees != 0.0 {
            rotate_rest_below(&mut out, joint, rule.axis.rotation(degrees));
        }
        t_pose_degrees.push((rule.joint.clone(), degrees));
    }
    for rule in &profile.unify.rest_rotation {
        let j = find(&out, &rule.joint)?;
        rotate_rest_below(&mut out, j, rule.axis.rotation(rule.degrees));
    }
    let facing = if profile.unify.face_forward { facing_turn(&out, profile)? } else { 0.0 };
    let heading = normalise_degrees(profile.unify.heading_degrees + facing);
    if heading != 0.0 {
        rotate_world(&mut out, Axis::Y.rotation(heading));
    }
    let [left_foot, right_foot, ..] = profile.end_effector_indices(&out.skeleton)?;
    let rest = out.skeleton.rest_positions();
    let hip_height = -rest[left_foot].y.min(rest[right_foot].y);
    if hip_height <= 0.0 {
        let msg = "in the rest pose the feet are not below the root; is the file Z-up? Add a \
                   [[unify.rest_rotation]] on the root joint to stand it up";
        return Err(invalid(profile, msg.into()));
    }
    out.ensure_translation_track(0);
    out.skeleton.joints_mut()[0].offset = Vec3::new(0.0, if compat { file_root_y } else { hip_height }, 0.0);
    let mut recentred_by = Vec3::zeros();
    if profile.unify.recenter
        && !compat
        && let Some(track) = &mut out.translations[0]
        && let Some(first) = track.first().copied()
    {
        recentred_by = Vec3::new(first.x, 0.0, first.z);
        track.iter_mut().for_each(|t| *t -= recentred_by);
    }
    let arm_elevation_degrees = arm_elevation(&out.skeleton, profile)?;
    let report =
        UnifyReport { hip_height, t_pose_degrees, heading_degrees: heading, recentred_by, arm_elevation_degrees };
    Ok((out, report))
}

/// The reference's approximation of a quarter turn `degrees` = ±90° about z below `joint` (SPEC
/// §2.4 U1, compat): the rest offsets (and end sites and translation tracks) below the joint turn
/// exactly as in [`rotate_rest_below`], but the rotations are re-expressed by permuting the ZYX
/// Euler channels (z, y, x): for +90° the joint gets (z − 90, x, −y) and each joint below it
/// (z, x, −y); for −90°, (z + 90, −x, y) and (z, −x, y).
pub fn compat_quarter_turn(motion: &mut Motion, joint: usize, axis: Axis, degrees: f64) -> Result<(), String> {
    if axis != Axis::Z || (degrees.abs() - 90.0).abs() > 1e-9 {
        return Err(format!("the reference's rule is a quarter turn about z, not {degrees}° about {}", axis.letter()));
    }
    use crate::rotation::{RotationOrder, euler_to_quat, quat_to_euler};
    let sign = degrees.signum();
    // The offsets move as the exact turn moves them.
    let below = turn_rest_vectors_below(motion, joint, axis.rotation(degrees));
    let permute = |q: &crate::rotation::Quat, shoulder: bool| {
        let [z, y, x] = quat_to_euler(RotationOrder::Zyx, q);
        let z = if shoulder { z - degrees } else { z };
        euler_to_quat(RotationOrder::Zyx, [z, sign * x, -sign * y])
    };
    for f in 0..motion.frames() {
        let rotations = motion.frame_rotations_mut(f);
        rotations[joint] = permute(&rotations[joint], true);
        for (r, _) in rotations.iter_mut().zip(&below).filter(|(_, b)| **b) {
            *r = permute(r, false);
        }
    }
    Ok(())
}

impl Unification {
    /// Its name in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Unification::Paper => "paper",
            Unification::Compat => "compat",
        }
    }
}

fn invalid(profile: &Profile, message: String) -> ProfileError {
    ProfileError::Invalid { origin: profile.name.clone(), message }
}

/// An angle in (−180°, 180°].
fn normalise_degrees(d: f64) -> f64 {
    let r = d.rem_euclid(360.0);
    if r > 180.0 { r - 360.0 } else { r }
}

/// The multiple of 90° about the rule's axis that points the rest chain from the shoulder's
/// child to the hand closest to the rule's direction; `None` if the hand is not below the joint.
fn t_pose_turn(skeleton: &Skeleton, joint: usize, end: usize, rule: &TPoseRule) -> Option<f64> {
    let mut child = end;
    while skeleton.parent(child)? != joint {
        child = skeleton.parent(child)?;
    }
    let rest = skeleton.rest_positions();
    let chain = rest[end] - rest[child];
    let target = Vec3::from(rule.direction);
    let turns = [0.0, 90.0, 180.0, -90.0];
    let score = |d: &f64| (rule.axis.rotation(*d) * chain).angle(&target);
    turns.into_iter().min_by(|a, b| score(a).total_cmp(&score(b)))
}

/// The multiple of 90° about the vertical that turns the character's mean facing direction
/// closest to +z. The rest pose's facing is left × up, with left from the right ankle to the left.
fn facing_turn(motion: &Motion, profile: &Profile) -> Result<f64, ProfileError> {
    let [_, _, left_ankle, right_ankle] = profile.contact_indices(&motion.skeleton)?;
    let rest = motion.skeleton.rest_positions();
    let left = rest[left_ankle] - rest[right_ankle];
    let forward = left.cross(&Vec3::y());
    let horizontal = |v: Vec3| Vec3::new(v.x, 0.0, v.z);
    if horizontal(forward).norm() < 1e-9 || motion.frames() == 0 {
        return Ok(0.0);
    }
    let mean: Vec3 = (0..motion.frames()).map(|f| horizontal(motion.rotation(f, 0) * forward).normalize()).sum();
    if mean.norm() < 1e-9 {
        return Ok(0.0);
    }
    let turn = -mean.x.atan2(mean.z).to_degrees();
    Ok(normalise_degrees((turn / 90.0).round() * 90.0))
}

/// Elevation above the horizontal, in degrees, of each arm (from the hand's grandparent to the
/// hand) in the rest pose.
pub fn arm_elevation(skeleton: &Skeleton, profile: &Profile) -> Result<[f64; 2], ProfileError> {
    let [_, _, _, left_hand, right_hand] = profile.end_effector_indices(skeleton)?;
    let rest = skeleton.rest_positions();
    let elevation = |hand: usize| {
        let arm = skeleton.parent(hand).and_then(|p| skeleton.parent(p)).unwrap_or(0);
        let d = rest[hand] - rest[arm];
        d.y.atan2(d.x.hypot(d.z)).to_degrees()
    };
    Ok([elevation(left_hand), elevation(right_hand)])
}
