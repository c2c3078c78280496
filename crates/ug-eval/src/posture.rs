//! Lower-body posture: does a motion stand like a person? Four figures per sequence, each a mean
//! over frames:
//!
//! - **feet distance** (cm): the horizontal distance ‖(Δx, Δz)‖ between the two ankles;
//! - **hip height** (cm): the root's height above the lowest of the ankles and toes in the same
//!   frame (a lunge or a crouch lowers it; a floor offset does not change it);
//! - **knee angle** (degrees): the flexion at each knee, 180° minus the angle between thigh and
//!   shank, averaged over both legs (0 for a straight leg);
//! - **foot skating** (cm/s): [`crate::skating`] over the ankles and toes.
//!
//! The joints come from a skeleton profile: its contact ankles and toes, each ankle's parent as
//! the knee and the knee's parent as the hip joint, and the skeleton's root.

use serde::{Deserialize, Serialize};
use ug_motion::{Profile, Skeleton};

use crate::Positions;
use crate::skating::foot_skating;

/// The joints the figures read, as indices into a [`Positions`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LegJoints {
    /// The root.
    pub root: usize,
    /// Hip joint, knee and ankle of the left leg.
    pub left: [usize; 3],
    /// The same on the right.
    pub right: [usize; 3],
    /// Ankles and toes.
    pub feet: Vec<usize>,
}

impl LegJoints {
    /// The leg joints of `profile` on `skeleton`, found by name in `positions`.
    pub fn of(profile: &Profile, skeleton: &Skeleton, positions: &Positions) -> Result<LegJoints, crate::EvalError> {
        let contact = profile.contact_indices(skeleton).map_err(|e| crate::EvalError::Input(e.to_string()))?;
        let name = |j: usize| skeleton.joints()[j].name.clone();
        let find = |j: usize| {
            positions.find(&name(j)).ok_or_else(|| {
                crate::EvalError::Input(format!("the motion has no joint '{}' of profile '{}'", name(j), profile.name))
            })
        };
        let leg = |ankle: usize| -> Result<[usize; 3], crate::EvalError> {
            let knee = skeleton
                .parent(ankle)
                .ok_or_else(|| crate::EvalError::Input(format!("ankle '{}' has no parent", name(ankle))))?;
            let hip = skeleton
                .parent(knee)
                .ok_or_else(|| crate::EvalError::Input(format!("knee '{}' has no parent", name(knee))))?;
            Ok([find(hip)?, find(knee)?, find(ankle)?])
        };
        // Contact order: right toe, left toe, left ankle, right ankle.
        let [right_toe, left_toe, left_ankle, right_ankle] = contact;
        Ok(LegJoints {
            root: find(0)?,
            left: leg(left_ankle)?,
            right: leg(right_ankle)?,
            feet: [left_ankle, right_ankle, left_toe, right_toe].iter().map(|&j| find(j)).collect::<Result<_, _>>()?,
        })
    }
}

/// The posture figures of one sequence (see the module documentation).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LowerBody {
    /// Mean horizontal ankle distance, cm.
    pub feet_distance: f64,
    /// Mean root height above the lowest foot joint, cm.
    pub hip_height: f64,
    /// Mean knee flexion, degrees.
    pub knee_angle: f64,
    /// Foot skating, cm/s.
    pub skating: f64,
}

impl LowerBody {
    /// The figures' names, in [`LowerBody::values`] order.
    pub const NAMES: [&'static str; 4] =
        ["feet distance (cm)", "hip height (cm)", "knee angle (°)", "foot skating (cm/s)"];

    /// The values in [`LowerBody::NAMES`] order.
    pub fn values(&self) -> [f64; 4] {
        [self.feet_distance, self.hip_height, self.knee_angle, self.skating]
    }
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// Knee flexion in degrees: 180° minus the angle at the knee between hip and ankle.
fn flexion(hip: [f64; 3], knee: [f64; 3], ankle: [f64; 3]) -> f64 {
    let (u, v) = (sub(hip, knee), sub(ankle, knee));
    let cos = (u[0] * v[0] + u[1] * v[1] + u[2] * v[2]) / (norm(u) * norm(v)).max(1e-12);
    180.0 - cos.clamp(-1.0, 1.0).acos().to_degrees()
}

/// The posture figures of `p` (30 fps or any rate: skating uses `p.fps`).
pub fn lower_body(p: &Positions, legs: &LegJoints) -> LowerBody {
    let t = p.frames();
    if t == 0 {
        return LowerBody::default();
    }
    let (mut feet, mut hip, mut knee) = (0.0, 0.0, 0.0);
    for s in 0..t {
        let (la, ra) = (p.at(s, legs.left[2]), p.at(s, legs.right[2]));
        feet += ((la[0] - ra[0]).powi(2) + (la[2] - ra[2]).powi(2)).sqrt();
        let floor = legs.feet.iter().map(|&f| p.at(s, f)[1]).fold(f64::INFINITY, f64::min);
        hip += p.at(s, legs.root)[1] - floor;
        let k = |l: &[usize; 3]| flexion(p.at(s, l[0]), p.at(s, l[1]), p.at(s, l[2]));
        knee += 0.5 * (k(&legs.left) + k(&legs.right));
    }
    let n = t as f64;
    LowerBody {
        feet_distance: feet / n,
        hip_height: hip / n,
        knee_angle: knee / n,
        skating: foot_skating(p, &legs.feet, p.fps).speed,
    }
}

/// Tolerances around the ground truth's range within which a generated motion's figures count
/// as standing like it (feet distance, hip height, knee angle, skating), in the figures' units:
/// the synthetic corpus's legs barely move, so its range is nearly a point, and a model that
/// stands as it does still differs by decoding noise.
pub const TOLERANCE: [f64; 4] = [4.0, 3.0, 6.0, 1.0];

/// For each figure, the `[min, max]` over `truth` widened by [`TOLERANCE`] (the skating range
/// starts at 0).
pub fn accepted_range(truth: &[LowerBody]) -> [(f64, f64); 4] {
    let mut out = [(f64::INFINITY, f64::NEG_INFINITY); 4];
    for b in truth {
        for (k, v) in b.values().into_iter().enumerate() {
            out[k] = (out[k].0.min(v), out[k].1.max(v));
        }
    }
    for (k, r) in out.iter_mut().enumerate() {
        *r = (r.0 - TOLERANCE[k], r.1 + TOLERANCE[k]);
    }
    out[3].0 = 0.0;
    out
}

/// The figures of `generated` that fall outside `range`, as readable lines.
pub fn outside(generated: &LowerBody, range: &[(f64, f64); 4]) -> Vec<String> {
    generated
        .values()
        .into_iter()
        .zip(range)
        .zip(LowerBody::NAMES)
        .filter(|((v, (lo, hi)), _)| v < lo || v > hi)
        .map(|((v, (lo, hi)), name)| format!("{name} {v:.2} outside [{lo:.2}, {hi:.2}]"))
        .collect()
}
