//! Motion capture for unigesture, with no machine-learning dependency: BVH reading and writing,
//! validated skeletons, rotations, forward kinematics, resampling, joint subsets, rest-pose
//! unification, foot-contact features and classical retargeting.
//!
//! # Conventions
//! - Lengths are centimetres; y points up (z-up files are turned on reading, [`up`]); right-handed. After unification characters face +z.
//! - Quaternions are Hamilton, (w, x, y, z); `a * b` applies `b` first. A vector is rotated as
//!   `q v q*`.
//! - A joint's local transform is `parent_from_joint`: world rotation `G_j = G_parent·R_j`, world
//!   position `P_j = P_parent + G_parent·t_j`, where `t_j` is the joint's offset, or its
//!   translation channels when it has them.
//! - Euler orders are named like BVH channel lists: `Zrotation Xrotation Yrotation` is ZXY and
//!   means `R = Rz·Rx·Ry`, angles in degrees.

pub mod bvh;
pub mod fsutil;
pub mod motion;
pub mod ops;
pub mod profile;
pub mod profile_init;
pub mod rotation;
pub mod skeleton;
pub mod units;
pub mod up;

pub use bvh::{BvhError, BvhFile, BvhReader, BvhStream, ChannelLayout, ReadOptions, WriteOptions, read_bvh, write_bvh};
pub use motion::{Fk, Motion, MotionError};
pub use profile::{Profile, ProfileError, ProfileSet};
pub use rotation::{Axis, Mat3, Quat, RotationOrder, Vec3};
pub use skeleton::{Joint, Skeleton, SkeletonError};
pub use units::Units;
pub use up::UpAxis;
