//! The up axis of motion files. The project's convention is y up; Blender and several other
//! tools write BVH with z up. [`UpAxis::detect`] tells them apart from the rest pose and
//! [`z_up_to_y_up`] turns a z-up motion into the convention without changing the motion itself.

use std::fmt;
use std::str::FromStr;
use std::sync::OnceLock;

use crate::motion::Motion;
use crate::rotation::{Quat, Vec3};
use crate::skeleton::Skeleton;

/// The axis a file's character stands along.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UpAxis {
    /// +y up (BVH's usual convention and the project's).
    Y,
    /// +z up (Blender's exporter, some game engines), facing −y as Blender's front view shows it.
    Z,
}

impl UpAxis {
    /// Guesses the up axis from the rest pose: the direction from the legs' ends to the hips
    /// (below the root's single-child chain, the root's children other than the one with the
    /// most joints are the legs), or, for a skeleton without legs, from the hips to the ends of
    /// the upper body. Whichever of y and z that direction leans along more is up; a rest pose
    /// that gives no direction (all joints at one point) is taken as y up.
    pub fn detect(skeleton: &Skeleton) -> UpAxis {
        let up = body_up(skeleton);
        if up.z.abs() > up.y.abs() && up.z.abs() > up.x.abs() && up.z > 0.0 { UpAxis::Z } else { UpAxis::Y }
    }

    /// The lower-case name (`y`, `z`).
    pub fn name(self) -> &'static str {
        match self {
            UpAxis::Y => "y",
            UpAxis::Z => "z",
        }
    }
}

impl fmt::Display for UpAxis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for UpAxis {
    type Err = String;
    fn from_str(s: &str) -> Result<UpAxis, String> {
        match s.to_ascii_lowercase().as_str() {
            "y" => Ok(UpAxis::Y),
            "z" => Ok(UpAxis::Z),
            other => Err(format!("unknown up axis '{other}' (expected y or z)")),
        }
    }
}

static DEFAULT_UP: OnceLock<UpAxis> = OnceLock::new();

/// Sets the up axis every reader assumes when its [`ReadOptions`](crate::ReadOptions) give none
/// (the command line's `--up`); without it, each file's axis is detected. Only the first call
/// takes effect; returns whether this one did.
pub fn set_default_up(up: UpAxis) -> bool {
    DEFAULT_UP.set(up).is_ok()
}

/// The up axis set by [`set_default_up`], if any.
pub fn default_up() -> Option<UpAxis> {
    DEFAULT_UP.get().copied()
}

/// The rotation taking z-up coordinates to y-up ones: −90° about x, so +z becomes +y and
/// Blender's front (−y) becomes +z.
pub fn z_to_y() -> Quat {
    Quat::from_axis_angle(&Vec3::x_axis(), -std::f64::consts::FRAC_PI_2)
}

/// Re-expresses a motion in coordinates turned by `s`: every offset, End Site and translation
/// is turned by `s` and every joint rotation conjugated (`s·R·s⁻¹`), so every world position
/// becomes `s·p` and the animation is otherwise unchanged.
pub fn change_basis(motion: &mut Motion, s: Quat) {
    let s_inv = s.inverse();
    for joint in motion.skeleton.joints_mut() {
        joint.offset = s * joint.offset;
        joint.end_sites.iter_mut().for_each(|e| *e = s * *e);
    }
    for track in motion.translations.iter_mut().flatten() {
        track.iter_mut().for_each(|t| *t = s * *t);
    }
    for r in &mut motion.rotations {
        *r = s * *r * s_inv;
    }
}

/// Turns a z-up motion into the project's y-up convention ([`change_basis`] by [`z_to_y`]).
pub fn z_up_to_y_up(motion: &mut Motion) {
    change_basis(motion, z_to_y());
}

/// The rest pose's upward direction (unnormalised), as [`UpAxis::detect`] describes.
fn body_up(skeleton: &Skeleton) -> Vec3 {
    let rest = skeleton.rest_positions();
    let children = skeleton.children();
    // Every joint's subtree: its size and the mean of its leaves' ends (End Sites included).
    let n = skeleton.len();
    let mut size = vec![1usize; n];
    let mut tip_sum = vec![Vec3::zeros(); n];
    let mut tips = vec![0usize; n];
    for j in (0..n).rev() {
        let joint = &skeleton.joints()[j];
        if children[j].is_empty() {
            if joint.end_sites.is_empty() {
                tip_sum[j] = rest[j];
                tips[j] = 1;
            } else {
                for e in &joint.end_sites {
                    tip_sum[j] += rest[j] + e;
                }
                tips[j] = joint.end_sites.len();
            }
        }
        if let Some(p) = joint.parent {
            size[p] += size[j];
            let (sum, count) = (tip_sum[j], tips[j]);
            tip_sum[p] += sum;
            tips[p] += count;
        }
    }
    let mean_tip = |j: usize| tip_sum[j] / tips[j].max(1) as f64;
    // The hips: down the root's chain of single children.
    let mut hips = 0;
    while children[hips].len() == 1 {
        hips = children[hips][0];
    }
    let kids = &children[hips];
    if kids.is_empty() {
        return rest[hips] - rest[0];
    }
    let upper = *kids.iter().max_by_key(|&&c| size[c]).unwrap_or(&kids[0]);
    let legs: Vec<usize> = kids.iter().copied().filter(|&c| c != upper && size[c] >= 2).collect();
    if legs.is_empty() {
        mean_tip(upper) - rest[hips]
    } else {
        let feet = legs.iter().map(|&l| mean_tip(l)).fold(Vec3::zeros(), |a, b| a + b) / legs.len() as f64;
        rest[hips] - feet
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::{ReadOptions, parse_bvh};
    use std::path::Path;

    fn example() -> Motion {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/examples/wave.bvh");
        let text = std::fs::read_to_string(&path).unwrap();
        parse_bvh(&text, &path, &ReadOptions { up: Some(UpAxis::Y), ..ReadOptions::default() }).unwrap().motion
    }

    #[test]
    fn the_example_stands_along_y_and_its_z_up_copy_along_z() {
        let mut m = example();
        assert_eq!(UpAxis::detect(m.skeleton()), UpAxis::Y);
        change_basis(&mut m, z_to_y().inverse());
        assert_eq!(UpAxis::detect(m.skeleton()), UpAxis::Z);
    }

    #[test]
    fn a_change_of_basis_turns_every_world_position() {
        let m = example();
        let s = z_to_y().inverse();
        let mut turned = m.clone();
        change_basis(&mut turned, s);
        let (a, b) = (m.fk(), turned.fk());
        for f in [0, m.frames() / 2, m.frames() - 1] {
            for j in 0..m.joints() {
                let d = (s * a.position(f, j) - b.position(f, j)).norm();
                assert!(d < 1e-9, "frame {f} joint {j}: {d}");
            }
        }
        z_up_to_y_up(&mut turned);
        let c = turned.fk();
        for j in 0..m.joints() {
            assert!((a.position(3, j) - c.position(3, j)).norm() < 1e-9);
        }
    }

    #[test]
    fn names_parse() {
        assert_eq!("Z".parse::<UpAxis>(), Ok(UpAxis::Z));
        assert!("x".parse::<UpAxis>().unwrap_err().contains("y or z"));
    }
}
