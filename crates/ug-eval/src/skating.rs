//! Foot skating: how fast feet slide while they are on the ground.
//!
//! For each foot joint f (LeftFoot, RightFoot, LeftToeBase, RightToeBase where present; else
//! joints named like a foot, ankle or toe), its floor is its lowest height in the sequence, and it
//! is in contact over the frame step t → t+1 when both heights are within [`CONTACT_HEIGHT`]
//! (2.5 cm) of that floor. The metric is the mean horizontal speed fps·‖(Δx, Δz)‖ (cm/s at the
//! data's 30 fps) over all contact steps of all feet; the fraction of steps in contact is
//! reported beside it. A motion whose feet are planted scores 0; closer to the ground truth's value
//! is better.

use serde::{Deserialize, Serialize};

use crate::Positions;

/// Height above a foot's lowest point that counts as contact, in cm.
pub const CONTACT_HEIGHT: f64 = 2.5;

/// The foot-skating figures of one sequence.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Skating {
    /// Mean horizontal foot speed during contact, cm/s (0 without contact).
    pub speed: f64,
    /// Contact steps.
    pub contact_steps: usize,
    /// All foot steps.
    pub steps: usize,
}

/// The foot joints used.
pub fn foot_joints(p: &Positions) -> Vec<usize> {
    let named: Vec<usize> =
        ["LeftFoot", "RightFoot", "LeftToeBase", "RightToeBase"].iter().filter_map(|n| p.find(n)).collect();
    if !named.is_empty() {
        return named;
    }
    (0..p.joints())
        .filter(|&j| {
            let n = p.names[j].to_ascii_lowercase();
            (n.contains("foot") || n.contains("ankle") || n.contains("toe")) && !n.contains("end")
        })
        .collect()
}

/// Foot skating of a sequence over the given foot joints, at `fps`.
pub fn foot_skating(p: &Positions, feet: &[usize], fps: f64) -> Skating {
    let t = p.frames();
    let (mut total, mut contact, mut steps) = (0.0, 0, 0);
    for &f in feet {
        let floor = (0..t).map(|s| p.at(s, f)[1]).fold(f64::INFINITY, f64::min);
        for s in 0..t.saturating_sub(1) {
            let (a, b) = (p.at(s, f), p.at(s + 1, f));
            steps += 1;
            if a[1] - floor <= CONTACT_HEIGHT && b[1] - floor <= CONTACT_HEIGHT {
                contact += 1;
                total += fps * ((b[0] - a[0]).powi(2) + (b[2] - a[2]).powi(2)).sqrt();
            }
        }
    }
    Skating { speed: if contact > 0 { total / contact as f64 } else { 0.0 }, contact_steps: contact, steps }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_feet(left: impl Fn(usize) -> [f64; 3], right: impl Fn(usize) -> [f64; 3]) -> Positions {
        let names = ["Hips", "LeftFoot", "RightFoot"].map(String::from).to_vec();
        let data = (0..31).flat_map(|t| [[0.0, 90.0, 0.0], left(t), right(t)].concat()).collect();
        Positions::new(30.0, names, data)
    }

    #[test]
    fn planted_feet_do_not_skate_and_sliding_feet_do() {
        let p = two_feet(|_| [10.0, 8.0, 0.0], |_| [-10.0, 8.0, 0.0]);
        let s = foot_skating(&p, &foot_joints(&p), 30.0);
        assert_eq!((s.speed, s.contact_steps, s.steps), (0.0, 60, 60));
        // The left foot slides 0.5 cm per frame along z on the floor: 15 cm/s.
        let p = two_feet(|t| [10.0, 8.0, 0.5 * t as f64], |_| [-10.0, 8.0, 0.0]);
        let s = foot_skating(&p, &foot_joints(&p), 30.0);
        assert!((s.speed - 7.5).abs() < 1e-9, "{s:?}");
    }

    #[test]
    fn a_lifted_foot_is_not_in_contact() {
        // The right foot rises 1 cm per frame: only the steps within 2.5 cm of its floor count.
        let p = two_feet(|_| [10.0, 8.0, 0.0], |t| [-10.0 + t as f64, 8.0 + t as f64, 0.0]);
        let s = foot_skating(&p, &[2], 30.0);
        assert_eq!(s.contact_steps, 2);
        assert!((s.speed - 30.0).abs() < 1e-9);
    }
}
