//! Operations on motions. Each returns a new [`Motion`](crate::Motion) or edits one in place,
//! keeping the skeleton valid.

mod contact;
pub mod footlock;
mod ik;
mod resample;
mod retarget;
mod subset;
mod unify;

pub use contact::{CONTACT_FEATURES, contact_features, downsample_every};
pub use ik::{FootIkOptions, FootIkReport, IkError, foot_ik};
pub use resample::resample;
pub use retarget::{RetargetOptions, retarget_classic};
pub use subset::{apply_profile, select_joints};
pub use unify::{
    Unification, UnifyReport, arm_elevation, compat_quarter_turn, rotate_rest_below, rotate_world, unify, unify_with,
};
