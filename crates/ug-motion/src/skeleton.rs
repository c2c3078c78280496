//! The joint hierarchy: names, parents and rest offsets.

use crate::rotation::Vec3;

/// One joint of a [`Skeleton`].
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// The name as written in the file (a namespace prefix such as `mixamorig:` is kept).
    pub name: String,
    /// Index of the parent joint; `None` only for the root, which is joint 0.
    pub parent: Option<usize>,
    /// The rest translation from the parent's origin, in the parent's frame (cm).
    pub offset: Vec3,
    /// `End Site` offsets below this joint (in this joint's frame). They are not joints; they
    /// are kept so that files can be written back and bones have a tail in viewers.
    pub end_sites: Vec<Vec3>,
}

impl Joint {
    /// A joint without end sites.
    pub fn new(name: impl Into<String>, parent: Option<usize>, offset: Vec3) -> Joint {
        Joint { name: name.into(), parent, offset, end_sites: Vec::new() }
    }
}

/// Why a list of joints is not a valid skeleton.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SkeletonError {
    /// No joints at all.
    #[error("a skeleton needs at least one joint")]
    Empty,
    /// Joint 0 has a parent, or a later joint has none.
    #[error("joint {index} ('{name}') {problem}; the root must be joint 0 and the only joint without a parent")]
    Root {
        /// Index of the offending joint.
        index: usize,
        /// Its name.
        name: String,
        /// What is wrong.
        problem: &'static str,
    },
    /// A parent index that does not precede its child.
    #[error(
        "joint {index} ('{name}') has parent {parent}, which does not come before it; list parents before their children"
    )]
    ParentOrder {
        /// Index of the child.
        index: usize,
        /// Its name.
        name: String,
        /// The parent index it names.
        parent: usize,
    },
    /// Two joints share a name.
    #[error("joints {first} and {second} are both named '{name}'; joint names must be unique")]
    DuplicateName {
        /// The repeated name.
        name: String,
        /// The first joint with it.
        first: usize,
        /// The second joint with it.
        second: usize,
    },
    /// An empty name.
    #[error("joint {index} has an empty name")]
    EmptyName {
        /// Index of the joint.
        index: usize,
    },
    /// Parallel lists of different lengths.
    #[error("{names} names, {parents} parents and {offsets} offsets do not describe one skeleton")]
    Lengths {
        /// Names given.
        names: usize,
        /// Parents given.
        parents: usize,
        /// Offsets given.
        offsets: usize,
    },
    /// A NaN or infinite offset.
    #[error("joint '{name}' has a non-finite offset {offset:?}")]
    NonFiniteOffset {
        /// Name of the joint.
        name: String,
        /// The offending offset.
        offset: [f64; 3],
    },
}

/// A validated joint hierarchy: joint 0 is the root, every parent precedes its children, names
/// are unique and offsets are finite.
#[derive(Clone, Debug, PartialEq)]
pub struct Skeleton {
    joints: Vec<Joint>,
}

/// The part of a joint name after its namespace prefix (`mixamorig:Hips` → `Hips`).
pub fn base_name(name: &str) -> &str {
    name.split_once(':').map_or(name, |(_, rest)| rest)
}

impl Skeleton {
    /// Validates and builds a skeleton.
    pub fn new(joints: Vec<Joint>) -> Result<Skeleton, SkeletonError> {
        if joints.is_empty() {
            return Err(SkeletonError::Empty);
        }
        let mut seen = std::collections::HashMap::with_capacity(joints.len());
        for (index, joint) in joints.iter().enumerate() {
            let name = joint.name.clone();
            match (index, joint.parent) {
                (0, Some(_)) => {
                    return Err(SkeletonError::Root { index, name, problem: "has a parent" });
                }
                (i, None) if i > 0 => {
                    return Err(SkeletonError::Root { index, name, problem: "has no parent" });
                }
                (i, Some(p)) if p >= i => {
                    return Err(SkeletonError::ParentOrder { index, name, parent: p });
                }
                _ => {}
            }
            if joint.name.trim().is_empty() {
                return Err(SkeletonError::EmptyName { index });
            }
            let finite = |v: &Vec3| v.iter().all(|c| c.is_finite());
            if !finite(&joint.offset) || !joint.end_sites.iter().all(finite) {
                let offset = [joint.offset.x, joint.offset.y, joint.offset.z];
                return Err(SkeletonError::NonFiniteOffset { name, offset });
            }
            if let Some(first) = seen.insert(joint.name.as_str(), index) {
                return Err(SkeletonError::DuplicateName { name, first, second: index });
            }
        }
        Ok(Skeleton { joints })
    }

    /// A skeleton from parallel lists: names, parent indices (negative for the root) and offsets.
    pub fn from_parts(names: &[String], parents: &[i64], offsets: &[[f64; 3]]) -> Result<Skeleton, SkeletonError> {
        if names.len() != parents.len() || names.len() != offsets.len() {
            return Err(SkeletonError::Lengths { names: names.len(), parents: parents.len(), offsets: offsets.len() });
        }
        let joints = names
            .iter()
            .zip(parents)
            .zip(offsets)
            .map(|((name, &p), o)| Joint::new(name.clone(), usize::try_from(p).ok(), Vec3::from(*o)))
            .collect();
        Skeleton::new(joints)
    }

    /// Number of joints (End Sites not counted).
    pub fn len(&self) -> usize {
        self.joints.len()
    }

    /// Always false: a skeleton has at least its root.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// All joints, root first.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// Joint `i`.
    pub fn joint(&self, i: usize) -> &Joint {
        &self.joints[i]
    }

    /// The name of joint `i`.
    pub fn name(&self, i: usize) -> &str {
        &self.joints[i].name
    }

    /// The parent of joint `i`.
    pub fn parent(&self, i: usize) -> Option<usize> {
        self.joints[i].parent
    }

    /// The parent array with −1 for the root (the form SPEC.md lists).
    pub fn parent_array(&self) -> Vec<i64> {
        self.joints.iter().map(|j| j.parent.map_or(-1, |p| p as i64)).collect()
    }

    /// Finds a joint by exact name, then by name without namespace prefix, then ignoring case.
    pub fn find(&self, name: &str) -> Option<usize> {
        let by = |f: &dyn Fn(&Joint) -> bool| self.joints.iter().position(f);
        let base = base_name(name);
        by(&|j| j.name == name)
            .or_else(|| by(&|j| base_name(&j.name) == base))
            .or_else(|| by(&|j| base_name(&j.name).eq_ignore_ascii_case(base)))
    }

    /// The children of every joint, in index order.
    pub fn children(&self) -> Vec<Vec<usize>> {
        let mut children = vec![Vec::new(); self.len()];
        for (i, j) in self.joints.iter().enumerate() {
            if let Some(p) = j.parent {
                children[p].push(i);
            }
        }
        children
    }

    /// True when `ancestor` lies on the path from `joint` to the root (a joint is not its own
    /// ancestor).
    pub fn is_ancestor(&self, ancestor: usize, joint: usize) -> bool {
        let mut j = self.parent(joint);
        while let Some(p) = j {
            if p == ancestor {
                return true;
            }
            j = self.parent(p);
        }
        false
    }

    /// World positions of every joint in the rest pose (all rotations identity), with the root at
    /// the origin.
    pub fn rest_positions(&self) -> Vec<Vec3> {
        let mut out: Vec<Vec3> = Vec::with_capacity(self.len());
        for j in &self.joints {
            let p = match j.parent {
                Some(p) => out[p] + j.offset,
                None => Vec3::zeros(),
            };
            out.push(p);
        }
        out
    }

    /// The sum of bone (offset) lengths from `joint` up to, but excluding, the root.
    pub fn chain_length_to_root(&self, joint: usize) -> f64 {
        let mut length = 0.0;
        let mut j = joint;
        while let Some(p) = self.parent(j) {
            length += self.joints[j].offset.norm();
            j = p;
        }
        length
    }

    /// The largest side of the rest pose's bounding box (joints and End Sites), in the file's
    /// units; used to guess those units.
    pub fn rest_extent(&self) -> f64 {
        let rest = self.rest_positions();
        let mut points = rest.clone();
        for (i, j) in self.joints.iter().enumerate() {
            points.extend(j.end_sites.iter().map(|e| rest[i] + e));
        }
        (0..3)
            .map(|axis| {
                let (lo, hi) =
                    points.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| (lo.min(p[axis]), hi.max(p[axis])));
                hi - lo
            })
            .fold(0.0, f64::max)
    }

    /// Mutable access for the crate's operations, which keep the invariants.
    pub(crate) fn joints_mut(&mut self) -> &mut [Joint] {
        &mut self.joints
    }

    /// Multiplies every offset and End Site by `factor`.
    pub fn scale(&mut self, factor: f64) {
        for j in &mut self.joints {
            j.offset *= factor;
            j.end_sites.iter_mut().for_each(|e| *e *= factor);
        }
    }

    /// Renames joint `i`; fails if the name is empty or used by another joint.
    pub fn rename(&mut self, i: usize, name: &str) -> Result<(), SkeletonError> {
        if name.trim().is_empty() {
            return Err(SkeletonError::EmptyName { index: i });
        }
        if let Some(other) = self.joints.iter().position(|j| j.name == name)
            && other != i
        {
            return Err(SkeletonError::DuplicateName { name: name.into(), first: other, second: i });
        }
        self.joints[i].name = name.to_string();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chain() -> Vec<Joint> {
        vec![
            Joint::new("Hips", None, Vec3::new(0.0, 90.0, 0.0)),
            Joint::new("Spine", Some(0), Vec3::new(0.0, 10.0, 0.0)),
            Joint::new("Head", Some(1), Vec3::new(0.0, 20.0, 0.0)),
        ]
    }

    #[test]
    fn rejects_invalid_hierarchies() {
        assert_eq!(Skeleton::new(vec![]), Err(SkeletonError::Empty));
        let mut j = chain();
        j[2].parent = Some(2);
        assert!(matches!(Skeleton::new(j), Err(SkeletonError::ParentOrder { index: 2, .. })));
        let mut j = chain();
        j[2].name = "Spine".into();
        assert!(matches!(Skeleton::new(j), Err(SkeletonError::DuplicateName { first: 1, second: 2, .. })));
        let mut j = chain();
        j[1].offset.x = f64::NAN;
        let err = Skeleton::new(j).unwrap_err();
        assert!(err.to_string().contains("non-finite"), "{err}");
        let mut j = chain();
        j[1].parent = None;
        assert!(matches!(Skeleton::new(j), Err(SkeletonError::Root { index: 1, .. })));
    }

    #[test]
    fn finds_by_base_name_and_measures_chains() {
        let mut j = chain();
        j[1].name = "mixamorig:Spine".into();
        let s = Skeleton::new(j).unwrap();
        assert_eq!(s.find("Spine"), Some(1));
        assert_eq!(s.find("other:spine"), Some(1));
        assert_eq!(s.find("Neck"), None);
        assert_eq!(s.chain_length_to_root(2), 30.0);
        assert_eq!(s.parent_array(), vec![-1, 0, 1]);
        assert!(s.is_ancestor(0, 2) && !s.is_ancestor(2, 0) && !s.is_ancestor(1, 1));
        assert_eq!(s.rest_positions()[2], Vec3::new(0.0, 30.0, 0.0));
    }
}
