//! Skeleton profiles: one TOML file per skeleton standard (Trinity, ZEGGS, …) naming the joints
//! to keep, the end effectors, the foot-contact joints, the style-label rule for file names and
//! the rest-pose unification rules. A new standard needs one more file and no code; see
//! `profiles/zeggs.toml` for a commented example.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::rotation::{Axis, RotationOrder};
use crate::skeleton::Skeleton;

/// The profiles shipped inside the library.
pub const BUILTIN_PROFILES: [(&str, &str); 2] = [
    ("trinity", include_str!("../../../profiles/trinity.toml")),
    ("zeggs", include_str!("../../../profiles/zeggs.toml")),
];

/// A skeleton standard, as read from its TOML file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Profile {
    /// Short identifier (`zeggs`).
    pub name: String,
    /// One line for listings.
    #[serde(default)]
    pub description: String,
    /// Kept joints in internal order (root first, parents before children).
    pub joints: Vec<String>,
    /// The five end effectors.
    pub end_effectors: EndEffectors,
    /// The joints of the foot-contact features.
    pub contact: ContactJoints,
    /// How a take's style label follows from its file name.
    pub style: StyleRule,
    /// Rest-pose unification rules.
    #[serde(default)]
    pub unify: UnifyRules,
    /// A representative rest skeleton of the standard, for generating synthetic motion and as a
    /// retargeting target when no BVH of the skeleton is at hand.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rest: Option<RestSkeleton>,
}

/// A skeleton in the unified rest pose (T-pose, facing +z, feet on y = 0), in centimetres,
/// listed in the order of the profile's `joints`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RestSkeleton {
    /// Euler order of every joint's channels, e.g. "ZYX".
    pub rotation_order: RotationOrder,
    /// Parent index of each joint, −1 for the root.
    pub parents: Vec<i64>,
    /// Offset of each joint from its parent; the root's is its height above the floor.
    pub offsets: Vec<[f64; 3]>,
}

/// The five end effectors of a profile.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EndEffectors {
    /// Left toe tip.
    pub left_foot: String,
    /// Right toe tip.
    pub right_foot: String,
    /// Head.
    pub head: String,
    /// Left hand.
    pub left_hand: String,
    /// Right hand.
    pub right_hand: String,
}

impl EndEffectors {
    /// In the order SPEC.md uses: left foot, right foot, head, left hand, right hand.
    pub fn ordered(&self) -> [&str; 5] {
        [&self.left_foot, &self.right_foot, &self.head, &self.left_hand, &self.right_hand]
    }
}

/// The four joints whose positions and velocities make the foot-contact features.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactJoints {
    /// Right toe (ZEGGS/Trinity `RightToeBase`).
    pub right_toe: String,
    /// Left toe.
    pub left_toe: String,
    /// Left ankle (`LeftFoot`).
    pub left_ankle: String,
    /// Right ankle.
    pub right_ankle: String,
}

impl ContactJoints {
    /// In feature order: right toe, left toe, left ankle, right ankle.
    pub fn ordered(&self) -> [&str; 4] {
        [&self.right_toe, &self.left_toe, &self.left_ankle, &self.right_ankle]
    }
}

/// How a take's style label is read from its file stem.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "rule", rename_all = "kebab-case", deny_unknown_fields)]
pub enum StyleRule {
    /// Every take has the same label.
    Fixed {
        /// The label.
        label: String,
    },
    /// The label is one field of the stem split at `separator` (0-based `field`).
    NameField {
        /// Field separator, e.g. `_`.
        separator: String,
        /// Which field.
        field: usize,
    },
}

impl StyleRule {
    /// The style label of a take, or `None` when the stem has too few fields.
    pub fn label(&self, stem: &str) -> Option<String> {
        match self {
            StyleRule::Fixed { label } => Some(label.clone()),
            StyleRule::NameField { separator, field } => {
                stem.split(separator.as_str()).nth(*field).filter(|s| !s.is_empty()).map(str::to_string)
            }
        }
    }
}

/// Rest-pose unification (SPEC §2.4): T-pose, facing +z, root above the origin, feet on y = 0.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnifyRules {
    /// Arm chains to put into a T-pose.
    #[serde(default)]
    pub t_pose: Vec<TPoseRule>,
    /// Fixed rest-offset rotations below joints, compensated so the motion is unchanged (for
    /// example to stand up a Z-up skeleton).
    #[serde(default)]
    pub rest_rotation: Vec<RestRotation>,
    /// Turn the whole motion by the multiple of 90° about the vertical that makes the character
    /// face +z on average (Trinity's captures face −z and turn by 180°; a file already facing +z
    /// is left alone).
    #[serde(default = "yes")]
    pub face_forward: bool,
    /// A further fixed turn of the whole motion about the vertical, in degrees.
    #[serde(default)]
    pub heading_degrees: f64,
    /// Subtract the first frame's root x and z from every frame.
    #[serde(default = "yes")]
    pub recenter: bool,
}

fn yes() -> bool {
    true
}

impl Default for UnifyRules {
    fn default() -> Self {
        UnifyRules {
            t_pose: Vec::new(),
            rest_rotation: Vec::new(),
            face_forward: true,
            heading_degrees: 0.0,
            recenter: true,
        }
    }
}

/// Puts one arm into a T-pose: the rest offsets strictly below `joint` (a shoulder) are rotated
/// about `axis` by the multiple of 90° that brings the rest direction from the shoulder's child
/// to `end` (the hand) closest to `direction`, with compensating joint rotations. The rule is
/// idempotent: a file already in a T-pose is left as it is.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TPoseRule {
    /// The shoulder; its own offset does not move.
    pub joint: String,
    /// The hand at the end of the chain.
    pub end: String,
    /// The T-pose direction of the chain (+x for the left arm, −x for the right).
    pub direction: [f64; 3],
    /// The axis of the quarter turns.
    pub axis: Axis,
}

/// Rotate the rest offsets of every joint strictly below `joint` by `degrees` about `axis`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RestRotation {
    /// The joint whose descendants' offsets rotate (its own offset does not).
    pub joint: String,
    /// Rotation axis.
    pub axis: Axis,
    /// Angle in degrees (right-handed).
    pub degrees: f64,
}

/// Where a profile came from.
#[derive(Clone, Debug, PartialEq)]
pub enum ProfileSource {
    /// Shipped inside the library.
    Builtin,
    /// Read from a file.
    File(PathBuf),
}

impl std::fmt::Display for ProfileSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ProfileSource::Builtin => f.write_str("built-in"),
            ProfileSource::File(p) => write!(f, "{}", p.display()),
        }
    }
}

/// Why a profile could not be loaded or applied.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    /// The file could not be read.
    #[error("{path}: {source}", path = path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The TOML does not describe a profile.
    #[error("profile {origin}: {message}")]
    Invalid {
        /// Where it came from.
        origin: String,
        /// What is wrong.
        message: String,
    },
    /// No profile of that name.
    #[error("no profile named '{name}' (known: {known}); pass a path to a .toml file to use your own")]
    Unknown {
        /// The requested name.
        name: String,
        /// The names on offer.
        known: String,
    },
    /// The skeleton lacks joints the profile needs.
    #[error("the skeleton lacks {count} joint(s) that profile '{profile}' needs: {missing}", count = missing.len(), missing = missing.join(", "))]
    MissingJoints {
        /// The profile.
        profile: String,
        /// The names not found.
        missing: Vec<String>,
    },
}

impl Profile {
    /// Parses and validates a profile; `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Profile, ProfileError> {
        let invalid = |message: String| ProfileError::Invalid { origin: origin.into(), message };
        let profile: Profile = toml::from_str(text).map_err(|e| invalid(e.to_string()))?;
        profile.validate().map_err(invalid)?;
        Ok(profile)
    }

    /// Reads a profile file.
    pub fn from_file(path: &Path) -> Result<Profile, ProfileError> {
        let text = std::fs::read_to_string(path).map_err(|source| ProfileError::Io { path: path.into(), source })?;
        Profile::from_toml(&text, &path.display().to_string())
    }

    fn validate(&self) -> Result<(), String> {
        if self.name.trim().is_empty() {
            return Err("'name' is empty".into());
        }
        if self.joints.len() < 2 {
            return Err("'joints' needs at least two joints".into());
        }
        for (i, j) in self.joints.iter().enumerate() {
            if self.joints[..i].contains(j) {
                return Err(format!("joint '{j}' is listed twice in 'joints'"));
            }
        }
        let referenced = self
            .end_effectors
            .ordered()
            .into_iter()
            .map(|n| ("end_effectors", n))
            .chain(self.contact.ordered().into_iter().map(|n| ("contact", n)))
            .chain(self.unify.rest_rotation.iter().map(|r| ("unify.rest_rotation", r.joint.as_str())))
            .chain(
                self.unify
                    .t_pose
                    .iter()
                    .flat_map(|r| [("unify.t_pose", r.joint.as_str()), ("unify.t_pose", r.end.as_str())]),
            );
        for (section, name) in referenced {
            if !self.joints.iter().any(|j| j == name) {
                return Err(format!("[{section}] names '{name}', which is not in 'joints'"));
            }
        }
        if !self.unify.heading_degrees.is_finite() || self.unify.rest_rotation.iter().any(|r| !r.degrees.is_finite()) {
            return Err("[unify] angles must be finite".into());
        }
        if self.unify.t_pose.iter().any(|r| r.direction.iter().map(|c| c * c).sum::<f64>() < 1e-12) {
            return Err("[unify.t_pose] direction must be a non-zero vector".into());
        }
        if let StyleRule::NameField { separator, .. } = &self.style
            && separator.is_empty()
        {
            return Err("[style] separator is empty".into());
        }
        if let Some(rest) = &self.rest {
            let n = self.joints.len();
            if rest.parents.len() != n || rest.offsets.len() != n {
                let (p, o) = (rest.parents.len(), rest.offsets.len());
                return Err(format!("[rest] has {p} parents and {o} offsets for {n} joints"));
            }
            self.build_rest(rest).map_err(|e| format!("[rest]: {e}"))?;
        }
        Ok(())
    }

    fn build_rest(&self, rest: &RestSkeleton) -> Result<Skeleton, crate::skeleton::SkeletonError> {
        Skeleton::from_parts(&self.joints, &rest.parents, &rest.offsets)
    }

    /// The profile's rest skeleton, if it has one.
    pub fn rest_skeleton(&self) -> Option<Skeleton> {
        // Validated when the profile was read.
        self.rest.as_ref().and_then(|r| self.build_rest(r).ok())
    }

    /// The profile joints a skeleton lacks (matched by name without namespace prefix).
    pub fn missing_joints(&self, skeleton: &Skeleton) -> Vec<String> {
        self.joints.iter().filter(|n| skeleton.find(n).is_none()).cloned().collect()
    }

    /// Indices of the named joints in `skeleton`.
    fn indices<const N: usize>(&self, skeleton: &Skeleton, names: [&str; N]) -> Result<[usize; N], ProfileError> {
        let found = names.map(|n| skeleton.find(n));
        let missing: Vec<String> =
            names.iter().zip(&found).filter(|(_, f)| f.is_none()).map(|(n, _)| n.to_string()).collect();
        if !missing.is_empty() {
            return Err(ProfileError::MissingJoints { profile: self.name.clone(), missing });
        }
        Ok(found.map(|f| f.unwrap_or_default()))
    }

    /// End-effector joint indices in `skeleton`, in [`EndEffectors::ordered`] order.
    pub fn end_effector_indices(&self, skeleton: &Skeleton) -> Result<[usize; 5], ProfileError> {
        self.indices(skeleton, self.end_effectors.ordered())
    }

    /// Contact joint indices in `skeleton`, in [`ContactJoints::ordered`] order.
    pub fn contact_indices(&self, skeleton: &Skeleton) -> Result<[usize; 4], ProfileError> {
        self.indices(skeleton, self.contact.ordered())
    }

    /// The skeleton height h of SPEC §2.3: bone lengths from the left-foot end effector up to the
    /// root plus those from the head up to the root (the root's own offset excluded).
    pub fn height(&self, skeleton: &Skeleton) -> Result<f64, ProfileError> {
        let [left_foot, _, head, _, _] = self.end_effector_indices(skeleton)?;
        Ok(skeleton.chain_length_to_root(left_foot) + skeleton.chain_length_to_root(head))
    }
}

/// A set of profiles: the built-in ones plus those found in folders.
#[derive(Clone, Debug)]
pub struct ProfileSet {
    profiles: Vec<(Profile, ProfileSource)>,
}

impl ProfileSet {
    /// The built-in profiles.
    pub fn builtin() -> ProfileSet {
        let profiles = BUILTIN_PROFILES
            .iter()
            .filter_map(|(name, text)| {
                // Built-ins are validated by this crate's tests; a broken one is skipped, not fatal.
                Profile::from_toml(text, &format!("built-in '{name}'")).ok()
            })
            .map(|p| (p, ProfileSource::Builtin))
            .collect();
        ProfileSet { profiles }
    }

    /// The built-in profiles plus every `*.toml` in `dirs`; a later profile replaces an earlier one
    /// of the same name.
    pub fn with_dirs(dirs: &[PathBuf]) -> Result<ProfileSet, ProfileError> {
        let mut set = ProfileSet::builtin();
        for dir in dirs {
            let entries = std::fs::read_dir(dir).map_err(|source| ProfileError::Io { path: dir.clone(), source })?;
            let mut files: Vec<PathBuf> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("toml")))
                .collect();
            files.sort();
            for file in files {
                set.insert(Profile::from_file(&file)?, ProfileSource::File(file));
            }
        }
        Ok(set)
    }

    /// Adds a profile, replacing one of the same name.
    pub fn insert(&mut self, profile: Profile, source: ProfileSource) {
        self.profiles.retain(|(p, _)| p.name != profile.name);
        self.profiles.push((profile, source));
    }

    /// All profiles with their sources.
    pub fn iter(&self) -> impl Iterator<Item = (&Profile, &ProfileSource)> {
        self.profiles.iter().map(|(p, s)| (p, s))
    }

    /// A profile by name.
    pub fn get(&self, name: &str) -> Option<&Profile> {
        self.profiles.iter().map(|(p, _)| p).find(|p| p.name.eq_ignore_ascii_case(name))
    }

    /// A profile by name, or from a file when `name_or_path` names an existing file or ends in
    /// `.toml`.
    pub fn resolve(&self, name_or_path: &str) -> Result<Profile, ProfileError> {
        let path = Path::new(name_or_path);
        if path.is_file() || name_or_path.ends_with(".toml") {
            return Profile::from_file(path);
        }
        self.get(name_or_path).cloned().ok_or_else(|| ProfileError::Unknown {
            name: name_or_path.into(),
            known: self.profiles.iter().map(|(p, _)| p.name.as_str()).collect::<Vec<_>>().join(", "),
        })
    }

    /// The profiles whose joints are all present in `skeleton`, most joints first.
    pub fn matching(&self, skeleton: &Skeleton) -> Vec<&Profile> {
        let mut found: Vec<&Profile> =
            self.profiles.iter().map(|(p, _)| p).filter(|p| p.missing_joints(skeleton).is_empty()).collect();
        found.sort_by_key(|p| std::cmp::Reverse(p.joints.len()));
        found
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_parse_with_spec_joint_counts() {
        let set = ProfileSet::builtin();
        assert_eq!(set.get("trinity").map(|p| p.joints.len()), Some(26));
        assert_eq!(set.get("ZEGGS").map(|p| p.joints.len()), Some(27));
    }

    #[test]
    fn style_rules() {
        let zeggs = ProfileSet::builtin().resolve("zeggs").unwrap();
        assert_eq!(zeggs.style.label("005_Neutral_4_x_1_0").as_deref(), Some("Neutral"));
        assert_eq!(zeggs.style.label("take"), None);
        let trinity = ProfileSet::builtin().resolve("trinity").unwrap();
        assert_eq!(trinity.style.label("Recording_001").as_deref(), Some("Neutral"));
    }

    #[test]
    fn rejects_inconsistent_profiles() {
        let good = BUILTIN_PROFILES[1].1;
        let bad = good.replace("head = \"Head\"", "head = \"Skull\"");
        let err = Profile::from_toml(&bad, "test").unwrap_err().to_string();
        assert!(err.contains("'Skull'"), "{err}");
        let unknown_key = format!("{good}\nbogus = 1\n");
        assert!(Profile::from_toml(&unknown_key, "test").is_err());
        let err = ProfileSet::builtin().resolve("beat").unwrap_err().to_string();
        assert!(err.contains("trinity") && err.contains("zeggs"), "{err}");
    }
}
