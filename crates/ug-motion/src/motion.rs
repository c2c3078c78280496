//! A skeleton animated over frames, and forward kinematics.

use crate::rotation::{Mat3, Quat, RotationOrder, Vec3};
use crate::skeleton::{Skeleton, SkeletonError};

/// Why a motion could not be built or transformed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MotionError {
    /// An array has the wrong length.
    #[error("{what} has {found} entries, expected {expected}")]
    Shape {
        /// What was measured.
        what: &'static str,
        /// Its length.
        found: usize,
        /// The length it needs.
        expected: usize,
    },
    /// A frame time that is zero, negative or not finite.
    #[error("frame time {0} s is not a positive finite number")]
    FrameTime(f64),
    /// A NaN or infinite value in the animation.
    #[error("joint '{joint}' has a non-finite {what} at frame {frame}")]
    NonFinite {
        /// The joint's name.
        joint: String,
        /// Rotation or translation.
        what: &'static str,
        /// The frame.
        frame: usize,
    },
    /// The skeleton is invalid.
    #[error(transparent)]
    Skeleton(#[from] SkeletonError),
    /// A joint name that the skeleton lacks.
    #[error("joint '{0}' is not in the skeleton")]
    UnknownJoint(String),
    /// Joints to keep that do not form a tree in the given order.
    #[error("cannot keep this joint list: {0}")]
    Subset(String),
    /// A requested rate that is not a positive finite number.
    #[error("target rate {0} fps is not a positive finite number")]
    Rate(f64),
}

/// A skeleton animated over `frames` frames at a fixed frame time.
///
/// Per frame and joint it stores the local rotation `parent_from_joint` (a unit quaternion) and,
/// for joints whose translation is animated (the root, and any joint with position channels),
/// the local translation. Other joints translate by their rest offset. Lengths are centimetres.
#[derive(Clone, Debug, PartialEq)]
pub struct Motion {
    pub(crate) skeleton: Skeleton,
    pub(crate) orders: Vec<RotationOrder>,
    pub(crate) frame_time: f64,
    pub(crate) frames: usize,
    /// `rotations[frame * joints + joint]`.
    pub(crate) rotations: Vec<Quat>,
    /// Per joint: `Some(track)` with one translation per frame when animated.
    pub(crate) translations: Vec<Option<Vec<Vec3>>>,
}

impl Motion {
    /// Builds a motion and checks that every array fits the skeleton and every value is finite.
    ///
    /// `orders` is the Euler order each joint is written with; `rotations` is frame-major
    /// (`frames × joints`); `translations` has one entry per joint.
    pub fn new(
        skeleton: Skeleton,
        orders: Vec<RotationOrder>,
        frame_time: f64,
        rotations: Vec<Quat>,
        translations: Vec<Option<Vec<Vec3>>>,
    ) -> Result<Motion, MotionError> {
        let joints = skeleton.len();
        let shape = |what, found, expected| (found != expected).then_some(MotionError::Shape { what, found, expected });
        if let Some(e) = shape("rotation orders", orders.len(), joints)
            .or_else(|| shape("translation tracks", translations.len(), joints))
        {
            return Err(e);
        }
        if !(frame_time.is_finite() && frame_time > 0.0) {
            return Err(MotionError::FrameTime(frame_time));
        }
        if !rotations.len().is_multiple_of(joints) {
            return Err(MotionError::Shape {
                what: "rotations",
                found: rotations.len(),
                expected: rotations.len().div_ceil(joints) * joints,
            });
        }
        let frames = rotations.len() / joints;
        for (j, track) in translations.iter().enumerate() {
            let Some(track) = track else { continue };
            if let Some(e) = shape("a translation track", track.len(), frames) {
                return Err(e);
            }
            if let Some(frame) = track.iter().position(|t| !t.iter().all(|c| c.is_finite())) {
                let joint = skeleton.name(j).to_string();
                return Err(MotionError::NonFinite { joint, what: "translation", frame });
            }
        }
        if let Some(k) = rotations.iter().position(|q| !q.coords.iter().all(|c| c.is_finite())) {
            let joint = skeleton.name(k % joints).to_string();
            return Err(MotionError::NonFinite { joint, what: "rotation", frame: k / joints });
        }
        Ok(Motion { skeleton, orders, frame_time, frames, rotations, translations })
    }

    /// A motion of `frames` frames that holds the rest pose, with the root translated by its
    /// offset; every joint is written with ZYX channels.
    pub fn rest_pose(skeleton: Skeleton, frames: usize, frame_time: f64) -> Result<Motion, MotionError> {
        let joints = skeleton.len();
        let root = skeleton.joint(0).offset;
        let mut translations = vec![None; joints];
        translations[0] = Some(vec![root; frames]);
        let orders = vec![RotationOrder::Zyx; joints];
        Motion::new(skeleton, orders, frame_time, vec![Quat::identity(); frames * joints], translations)
    }

    /// The skeleton.
    pub fn skeleton(&self) -> &Skeleton {
        &self.skeleton
    }

    /// Number of joints.
    pub fn joints(&self) -> usize {
        self.skeleton.len()
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Seconds per frame.
    pub fn frame_time(&self) -> f64 {
        self.frame_time
    }

    /// Frames per second.
    pub fn fps(&self) -> f64 {
        1.0 / self.frame_time
    }

    /// Duration in seconds (frames × frame time).
    pub fn duration(&self) -> f64 {
        self.frames as f64 * self.frame_time
    }

    /// The Euler order each joint is written with.
    pub fn rotation_orders(&self) -> &[RotationOrder] {
        &self.orders
    }

    /// Sets the Euler order joint `j` is written with (the motion itself is unchanged).
    pub fn set_rotation_order(&mut self, j: usize, order: RotationOrder) {
        self.orders[j] = order;
    }

    /// The local rotation (`parent_from_joint`) of joint `j` at `frame`.
    pub fn rotation(&self, frame: usize, j: usize) -> Quat {
        self.rotations[frame * self.joints() + j]
    }

    /// All local rotations of one frame, in joint order.
    pub fn frame_rotations(&self, frame: usize) -> &[Quat] {
        let n = self.joints();
        &self.rotations[frame * n..(frame + 1) * n]
    }

    /// The local translation of joint `j` at `frame`: its track if animated, else its offset.
    pub fn translation(&self, frame: usize, j: usize) -> Vec3 {
        match &self.translations[j] {
            Some(track) => track[frame],
            None => self.skeleton.joint(j).offset,
        }
    }

    /// The animated translation of joint `j`, if any.
    pub fn translation_track(&self, j: usize) -> Option<&[Vec3]> {
        self.translations[j].as_deref()
    }

    /// Forward kinematics of every frame.
    pub fn fk(&self) -> Fk {
        let n = self.joints();
        let mut fk = Fk {
            joints: n,
            frames: self.frames,
            positions: Vec::with_capacity(self.frames * n),
            rotations: Vec::with_capacity(self.frames * n),
        };
        for f in 0..self.frames {
            let base = f * n;
            for j in 0..n {
                let local: Mat3 = self.rotations[base + j].to_rotation_matrix().into_inner();
                let t = self.translation(f, j);
                let (world_rot, world_pos) = match self.skeleton.parent(j) {
                    Some(p) => {
                        let parent_rot = fk.rotations[base + p];
                        (parent_rot * local, fk.positions[base + p] + parent_rot * t)
                    }
                    None => (local, t),
                };
                fk.rotations.push(world_rot);
                fk.positions.push(world_pos);
            }
        }
        fk
    }

    /// World positions of one frame, computed joint by joint by walking each joint's chain up to
    /// the root with quaternions. Slow; it is the reference that [`Motion::fk`] is tested against.
    pub fn fk_frame_reference(&self, frame: usize) -> Vec<Vec3> {
        (0..self.joints())
            .map(|j| {
                let mut chain = vec![j];
                let mut k = j;
                while let Some(p) = self.skeleton.parent(k) {
                    chain.push(p);
                    k = p;
                }
                let mut world_q = Quat::identity();
                let mut pos = Vec3::zeros();
                for &k in chain.iter().rev() {
                    pos += world_q * self.translation(frame, k);
                    world_q *= self.rotation(frame, k);
                }
                pos
            })
            .collect()
    }

    /// Appends the frames of `other`, a motion of the same skeleton, rotation orders, frame time
    /// and animated joints (blocks of one file, say).
    pub fn append(&mut self, other: &Motion) -> Result<(), MotionError> {
        let same = self.skeleton == other.skeleton
            && self.orders == other.orders
            && self.frame_time == other.frame_time
            && self.translations.iter().zip(&other.translations).all(|(a, b)| a.is_some() == b.is_some());
        if !same {
            return Err(MotionError::Subset(
                "the motions appended differ in skeleton, rotation orders, frame time or animated joints".into(),
            ));
        }
        self.rotations.extend_from_slice(&other.rotations);
        for (track, more) in self.translations.iter_mut().zip(&other.translations) {
            if let (Some(track), Some(more)) = (track, more) {
                track.extend_from_slice(more);
            }
        }
        self.frames += other.frames;
        Ok(())
    }

    /// Keeps only the first `frames` frames (no-op if the motion is shorter).
    pub fn truncate(&mut self, frames: usize) {
        if frames >= self.frames {
            return;
        }
        self.rotations.truncate(frames * self.joints());
        for track in self.translations.iter_mut().flatten() {
            track.truncate(frames);
        }
        self.frames = frames;
    }

    /// Mutable rotations of one frame.
    pub(crate) fn frame_rotations_mut(&mut self, frame: usize) -> &mut [Quat] {
        let n = self.joints();
        &mut self.rotations[frame * n..(frame + 1) * n]
    }

    /// Gives joint `j` an explicit translation track (its offset in every frame) if it has none.
    pub(crate) fn ensure_translation_track(&mut self, j: usize) -> &mut Vec<Vec3> {
        let offset = self.skeleton.joint(j).offset;
        let frames = self.frames;
        self.translations[j].get_or_insert_with(|| vec![offset; frames])
    }
}

/// World-space joint transforms for every frame: `world_from_joint` rotations and positions.
#[derive(Clone, Debug)]
pub struct Fk {
    joints: usize,
    frames: usize,
    positions: Vec<Vec3>,
    rotations: Vec<Mat3>,
}

impl Fk {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Number of joints.
    pub fn joints(&self) -> usize {
        self.joints
    }

    /// World position of joint `j` at `frame`.
    pub fn position(&self, frame: usize, j: usize) -> Vec3 {
        self.positions[frame * self.joints + j]
    }

    /// World rotation of joint `j` at `frame`.
    pub fn rotation(&self, frame: usize, j: usize) -> Mat3 {
        self.rotations[frame * self.joints + j]
    }

    /// World positions of all joints at `frame`.
    pub fn frame_positions(&self, frame: usize) -> &[Vec3] {
        &self.positions[frame * self.joints..(frame + 1) * self.joints]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::Axis;
    use crate::skeleton::Joint;

    fn arm() -> Skeleton {
        Skeleton::new(vec![
            Joint::new("Root", None, Vec3::new(0.0, 100.0, 0.0)),
            Joint::new("Shoulder", Some(0), Vec3::new(10.0, 0.0, 0.0)),
            Joint::new("Elbow", Some(1), Vec3::new(30.0, 0.0, 0.0)),
        ])
        .unwrap()
    }

    #[test]
    fn fk_rotates_children_about_parent() {
        let mut m = Motion::rest_pose(arm(), 1, 1.0 / 30.0).unwrap();
        m.frame_rotations_mut(0)[1] = Axis::Z.rotation(90.0);
        let fk = m.fk();
        assert!((fk.position(0, 2) - Vec3::new(10.0, 130.0, 0.0)).norm() < 1e-12);
        assert!((fk.position(0, 2) - m.fk_frame_reference(0)[2]).norm() < 1e-12);
    }

    #[test]
    fn new_rejects_bad_shapes_and_values() {
        let s = arm();
        let err = Motion::new(s.clone(), vec![RotationOrder::Xyz; 2], 0.1, vec![], vec![None; 3]);
        assert!(matches!(err, Err(MotionError::Shape { what: "rotation orders", .. })));
        let err = Motion::new(s.clone(), vec![RotationOrder::Xyz; 3], 0.0, vec![], vec![None; 3]);
        assert_eq!(err, Err(MotionError::FrameTime(0.0)));
        let mut t = vec![None; 3];
        t[0] = Some(vec![Vec3::new(f64::NAN, 0.0, 0.0)]);
        let err = Motion::new(s, vec![RotationOrder::Xyz; 3], 0.1, vec![Quat::identity(); 3], t);
        assert!(matches!(err, Err(MotionError::NonFinite { frame: 0, .. })));
    }
}
