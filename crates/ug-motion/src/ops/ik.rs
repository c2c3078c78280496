//! Foot-contact IK post-processing (SPEC §8): detect foot contacts, pin the feet during contact
//! with blending at the boundaries, and move the legs so the feet reach their targets.
//!
//! Contacts and targets come from [`footlock`](super::footlock) (steps 1–5 of SPEC §8). The
//! solve is an analytic two-bone leg IK per frame instead of the reference's 100 Adam iterations
//! over every joint: it reaches reachable targets exactly and it changes only the hip, knee and
//! ankle rotations of each leg, so everything above the legs (spine, arms, hands, head) keeps its
//! world position to rounding. With [`FootIkOptions::smooth_root`] the Hips also follow their
//! smoothed trajectory (SPEC §8 step 6's root constraint), which moves the whole body with them.
//!
//! Per frame and leg (hip `a`, knee `b`, ankle `c`, toe `d`, ankle target `T`, toe target `D`):
//! 1. bend the knee about the leg plane's normal until `|c − a| = |T − a|` (clamped to the
//!    reachable range);
//! 2. swing the hip by the shortest arc taking `c − a` onto `T − a`;
//! 3. turn the ankle by the shortest arc taking `d − c` onto `D − c`.

use thiserror::Error;

use super::footlock;
use crate::motion::Motion;
use crate::profile::{Profile, ProfileError};
use crate::rotation::{Quat, Vec3, shortest_arc};

/// How the foot IK runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FootIkOptions {
    /// The reference height h that normalises speeds (the target skeleton's own height in the
    /// paper profile; the reference uses the ZEGGS take's 181.409 cm for every skeleton).
    pub height: f64,
    /// Also move the Hips onto their Savitzky–Golay smoothed trajectory.
    pub smooth_root: bool,
}

/// What [`foot_ik`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct FootIkReport {
    /// Names of the four contact joints (right toe, left toe, left ankle, right ankle).
    pub joints: [String; 4],
    /// Frames in contact, per contact joint.
    pub contact_frames: [usize; 4],
    /// Frames of the motion.
    pub frames: usize,
    /// The largest distance (cm) between a foot joint and its target after the solve; non-zero
    /// only where a target was out of the leg's reach.
    pub max_residual: f64,
    /// Whether the Hips were moved onto the smoothed trajectory.
    pub smoothed_root: bool,
}

/// Why the foot IK cannot run on a motion.
#[derive(Debug, Error)]
pub enum IkError {
    /// The profile's contact joints or end effectors are not in the skeleton.
    #[error(transparent)]
    Profile(#[from] ProfileError),
    /// A foot's chain up to the hip is not a leg.
    #[error("no leg chain above '{joint}': {reason}")]
    Chain {
        /// The foot joint.
        joint: String,
        /// What is wrong.
        reason: String,
    },
    /// The reference height is not a positive number.
    #[error("reference height {0} cm is not a positive number")]
    Height(f64),
}

/// One leg: the joints whose rotations the solve changes and the contact targets it follows.
#[derive(Clone, Copy, Debug)]
struct Leg {
    hip: usize,
    knee: usize,
    ankle: usize,
    toe: usize,
    /// Indices into the four contact tracks.
    ankle_track: usize,
    toe_track: usize,
}

fn leg(motion: &Motion, ankle: usize, toe: usize, ankle_track: usize, toe_track: usize) -> Result<Leg, IkError> {
    let s = motion.skeleton();
    let fail = |reason: String| IkError::Chain { joint: s.name(ankle).to_string(), reason };
    let knee = s.parent(ankle).ok_or_else(|| fail("the foot is the root".into()))?;
    let hip = s.parent(knee).ok_or_else(|| fail("the knee is the root".into()))?;
    if !s.is_ancestor(ankle, toe) || toe == ankle {
        return Err(fail(format!("the toe '{}' is not below it", s.name(toe))));
    }
    for (j, what) in [(knee, "shin"), (ankle, "thigh")] {
        if s.joint(j).offset.norm() < 1e-6 {
            return Err(fail(format!("the {what} ending at '{}' has zero length", s.name(j))));
        }
    }
    Ok(Leg { hip, knee, ankle, toe, ankle_track, toe_track })
}

/// World rotation and position of joint `j` in one frame, from its chain's local transforms.
fn world(motion: &Motion, frame: usize, j: usize) -> (Quat, Vec3) {
    let s = motion.skeleton();
    let mut chain = vec![j];
    while let Some(p) = s.parent(*chain.last().unwrap_or(&j)) {
        chain.push(p);
    }
    let (mut q, mut p) = (Quat::identity(), Vec3::zeros());
    for &k in chain.iter().rev() {
        p += q * motion.translation(frame, k);
        q *= motion.rotation(frame, k);
    }
    (q, p)
}

/// Runs the SPEC §8 contact detection and pins the feet with a two-bone leg IK; returns the new
/// motion and what was done. Foot joints and h come from the profile and the options.
pub fn foot_ik(motion: &Motion, profile: &Profile, options: &FootIkOptions) -> Result<(Motion, FootIkReport), IkError> {
    let h = options.height;
    if !(h.is_finite() && h > 0.0) {
        return Err(IkError::Height(h));
    }
    let contact = profile.contact_indices(motion.skeleton())?;
    // Contact order: right toe, left toe, left ankle, right ankle.
    let legs = [leg(motion, contact[2], contact[1], 2, 1)?, leg(motion, contact[3], contact[0], 3, 0)?];
    let frames = motion.frames();
    let fk = motion.fk();
    let root: Vec<Vec3> = (0..frames).map(|t| fk.position(t, 0)).collect();
    let smoothed = footlock::smooth_root(&root);
    let acceleration = footlock::root_acceleration(&smoothed, h);
    let mut contact_frames = [0; 4];
    let targets: Vec<Vec<Vec3>> = contact
        .iter()
        .enumerate()
        .map(|(k, &j)| {
            let track: Vec<Vec3> = (0..frames).map(|t| fk.position(t, j)).collect();
            let flags = footlock::contacts(&track, &acceleration, h);
            contact_frames[k] = flags.iter().filter(|&&c| c).count();
            footlock::foot_targets(&track, &flags)
        })
        .collect();

    let mut out = motion.clone();
    if options.smooth_root {
        // The root has no parent: its world position is its translation.
        let track = out.ensure_translation_track(0);
        track.copy_from_slice(&smoothed);
    }
    let mut max_residual: f64 = 0.0;
    let goals: Vec<[Vec3; 4]> = (0..frames).map(|t| [0, 1, 2, 3].map(|k| targets[k][t])).collect();
    for (t, goal) in goals.iter().enumerate() {
        let (hips_q, _) = world(&out, t, 0);
        for leg in &legs {
            let (ankle_goal, toe_goal) = (goal[leg.ankle_track], goal[leg.toe_track]);
            solve_leg(&mut out, t, leg, ankle_goal, toe_goal, &hips_q);
            let ankle = world(&out, t, leg.ankle).1;
            let toe = world(&out, t, leg.toe).1;
            max_residual = max_residual.max((ankle - ankle_goal).norm()).max((toe - toe_goal).norm());
        }
    }
    let names = contact.map(|j| motion.skeleton().name(j).to_string());
    let report =
        FootIkReport { joints: names, contact_frames, frames, max_residual, smoothed_root: options.smooth_root };
    Ok((out, report))
}

/// The two-bone solve of one leg in one frame (see the module documentation).
fn solve_leg(m: &mut Motion, t: usize, leg: &Leg, ankle_target: Vec3, toe_target: Vec3, hips: &Quat) {
    let hip_parent = m.skeleton().parent(leg.hip).map_or(Quat::identity(), |p| world(m, t, p).0);
    let (qa, pa) = world(m, t, leg.hip);
    let (qb, pb) = world(m, t, leg.knee);
    let (_, pc) = world(m, t, leg.ankle);
    let (lab, lbc) = ((pb - pa).norm(), (pc - pb).norm());
    let reach = (ankle_target - pa).norm().clamp((lab - lbc).abs(), lab + lbc);

    // 1. Knee: the interior angle that puts the ankle at the target's distance from the hip.
    let angle = |u: Vec3, v: Vec3| u.normalize().dot(&v.normalize()).clamp(-1.0, 1.0).acos();
    let beta0 = angle(pa - pb, pc - pb);
    let beta1 = ((lab * lab + lbc * lbc - reach * reach) / (2.0 * lab * lbc)).clamp(-1.0, 1.0).acos();
    let normal = (pc - pa).cross(&(pb - pa));
    let axis = if normal.norm() > 1e-6 * lab * lbc {
        nalgebra::Unit::new_normalize(normal)
    } else {
        // A straight leg has no plane: bend about the body's lateral axis.
        nalgebra::Unit::new_normalize(hips * Vec3::x())
    };
    let forward = hips * Vec3::z();
    let candidates = [beta1 - beta0, beta0 - beta1].map(|d| {
        let r = Quat::from_axis_angle(&axis, d);
        let c = pb + r * (pc - pb);
        (r, c, ((c - pa).norm() - reach).abs())
    });
    // The closer distance wins; on a tie (a straight leg) the ankle moves back so the knee
    // points forward.
    let [(r0, c0, e0), (r1, c1, e1)] = candidates;
    let (bend, c_bent) = if (e0 - e1).abs() > 1e-9 {
        if e0 < e1 { (r0, c0) } else { (r1, c1) }
    } else if (c0 - pc).dot(&forward) <= (c1 - pc).dot(&forward) {
        (r0, c0)
    } else {
        (r1, c1)
    };
    let qb_bent = bend * qb;
    // 2. Hip: swing the leg so the ankle lands on the target.
    let swing = if (ankle_target - pa).norm() > 1e-9 {
        shortest_arc(&(c_bent - pa), &(ankle_target - pa))
    } else {
        Quat::identity()
    };
    let qa_new = swing * qa;
    let qb_new = swing * qb_bent;
    {
        let n = m.joints();
        let rot = &mut m.rotations[t * n..(t + 1) * n];
        rot[leg.hip] = hip_parent.inverse() * qa_new;
        rot[leg.knee] = qa_new.inverse() * qb_new;
    }
    // 3. Ankle: aim the foot at the toe target.
    let (qc, pc) = world(m, t, leg.ankle);
    let pd = world(m, t, leg.toe).1;
    let (from, to) = (pd - pc, toe_target - pc);
    if from.norm() > 1e-9 && to.norm() > 1e-9 {
        let aim = shortest_arc(&from, &to);
        let n = m.joints();
        m.rotations[t * n + leg.ankle] = qb_new.inverse() * (aim * qc);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::profile::ProfileSet;
    use crate::rotation::Axis;

    fn standing() -> (Motion, Profile) {
        let profile = ProfileSet::builtin().get("trinity").cloned().unwrap();
        let skeleton = profile.rest_skeleton().unwrap();
        (Motion::rest_pose(skeleton, 60, 1.0 / 30.0).unwrap(), profile)
    }

    #[test]
    fn a_reachable_target_is_reached_and_only_the_leg_moves() {
        let (mut m, profile) = standing();
        let n = m.joints();
        let before = m.fk();
        let ankle = m.skeleton().find("LeftFoot").unwrap();
        let toe = m.skeleton().find("LeftToeBase").unwrap();
        let l = leg(&m, ankle, toe, 2, 1).unwrap();
        let target = before.position(0, ankle) + Vec3::new(3.0, 6.0, 4.0);
        let toe_target = target + Vec3::new(0.0, -2.0, 12.0);
        let hips = world(&m, 0, 0).0;
        solve_leg(&mut m, 0, &l, target, toe_target, &hips);
        let after = m.fk();
        assert!((after.position(0, ankle) - target).norm() < 1e-9);
        let foot_dir = (after.position(0, toe) - after.position(0, ankle)).normalize();
        assert!((foot_dir - (toe_target - target).normalize()).norm() < 1e-9);
        // The knee bends forward (+z) and nothing outside the leg moved.
        let knee = m.skeleton().find("LeftLeg").unwrap();
        assert!(after.position(0, knee).z > before.position(0, knee).z);
        let leg_joints: Vec<usize> = (0..n).filter(|&j| m.skeleton().is_ancestor(l.hip, j) || j == l.hip).collect();
        for j in (0..n).filter(|j| !leg_joints.contains(j) || *j == l.hip) {
            assert!((after.position(0, j) - before.position(0, j)).norm() < 1e-12, "{}", m.skeleton().name(j));
        }
        let _ = profile;
    }

    #[test]
    fn planted_feet_stay_where_they_are() {
        let (mut m, profile) = standing();
        // Sway the spine only: the feet stand still, so the solve must leave the legs alone.
        let spine = m.skeleton().find("Spine").unwrap();
        for t in 0..m.frames() {
            m.frame_rotations_mut(t)[spine] = Axis::Z.rotation(5.0 * (t as f64 * 0.2).sin());
        }
        let (fixed, report) = foot_ik(&m, &profile, &FootIkOptions { height: 180.0, smooth_root: false }).unwrap();
        assert_eq!(report.contact_frames, [60; 4]);
        assert!(report.max_residual < 1e-6, "{report:?}");
        let (a, b) = (m.fk(), fixed.fk());
        for t in 0..m.frames() {
            for j in 0..m.joints() {
                assert!((a.position(t, j) - b.position(t, j)).norm() < 1e-6);
            }
        }
        let bad = FootIkOptions { height: 0.0, smooth_root: false };
        assert!(matches!(foot_ik(&m, &profile, &bad), Err(IkError::Height(_))));
    }
}
