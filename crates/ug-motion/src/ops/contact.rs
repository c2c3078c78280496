//! The 27-d foot-contact auxiliary features (SPEC §2.8).

use crate::motion::Motion;
use crate::profile::{Profile, ProfileError};

/// Number of foot-contact features per frame.
pub const CONTACT_FEATURES: usize = 27;

/// Per frame: the root position, the positions of the four contact joints (right toe, left toe,
/// left ankle, right ankle) and their one-frame velocities `P(t) − P(t−1)` (zero at t = 0), all
/// divided by the skeleton height h of the profile.
pub fn contact_features(motion: &Motion, profile: &Profile) -> Result<Vec<[f64; CONTACT_FEATURES]>, ProfileError> {
    let skeleton = motion.skeleton();
    let h = profile.height(skeleton)?;
    let joints = profile.contact_indices(skeleton)?;
    let fk = motion.fk();
    let mut out = Vec::with_capacity(motion.frames());
    for t in 0..motion.frames() {
        let mut row = [0.0; CONTACT_FEATURES];
        let root = fk.position(t, 0);
        row[..3].copy_from_slice(root.as_slice());
        for (k, &j) in joints.iter().enumerate() {
            let p = fk.position(t, j);
            let v = if t == 0 { p * 0.0 } else { p - fk.position(t - 1, j) };
            row[3 + 3 * k..6 + 3 * k].copy_from_slice(p.as_slice());
            row[15 + 3 * k..18 + 3 * k].copy_from_slice(v.as_slice());
        }
        row.iter_mut().for_each(|x| *x /= h);
        out.push(row);
    }
    Ok(out)
}

/// Keeps rows 0, k, 2k, … truncated to ⌊len/k⌋ rows (30 fps → 7.5 fps with k = 4).
pub fn downsample_every<T: Clone>(rows: &[T], k: usize) -> Vec<T> {
    if k == 0 {
        return Vec::new();
    }
    rows.iter().step_by(k).take(rows.len() / k).cloned().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn downsample_truncates() {
        let rows: Vec<usize> = (0..10).collect();
        assert_eq!(downsample_every(&rows, 4), vec![0, 4]);
        assert_eq!(downsample_every(&rows, 1).len(), 10);
        assert!(downsample_every(&rows, 0).is_empty());
    }
}
