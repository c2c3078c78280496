//! Frame-rate conversion (SPEC §2.5).

use crate::motion::{Motion, MotionError};
use crate::rotation::slerp;

/// Resamples `motion` to `fps` frames per second.
///
/// When the source rate is an integer multiple k of the target (60 → 30, 120 → 30) every k-th
/// frame is kept, giving ⌈N/k⌉ frames and no interpolation. Any other ratio (20 → 30, 50 → 30)
/// samples at t = n/fps for every t within the source's span, slerping rotations and
/// interpolating translations linearly.
pub fn resample(motion: &Motion, fps: f64) -> Result<Motion, MotionError> {
    if !(fps.is_finite() && fps > 0.0) {
        return Err(MotionError::Rate(fps));
    }
    let ratio = motion.fps() / fps;
    let k = ratio.round();
    let mut out = motion.clone();
    out.frame_time = 1.0 / fps;
    if k >= 1.0 && (ratio - k).abs() < 2e-3 {
        let step = k as usize;
        let keep: Vec<usize> = (0..motion.frames()).step_by(step).collect();
        gather(&mut out, motion, keep.iter().map(|&f| (f, f, 0.0)));
    } else if motion.frames() > 0 {
        let last = motion.frames() - 1;
        let span = last as f64 * motion.frame_time();
        let count = (span * fps + 1e-6).floor() as usize + 1;
        let samples = (0..count).map(|n| {
            let s = (n as f64 * ratio).min(last as f64);
            let i0 = s.floor() as usize;
            (i0, (i0 + 1).min(last), s - i0 as f64)
        });
        gather(&mut out, motion, samples);
    }
    Ok(out)
}

/// Fills `out` with frames blended from `src`: each sample is (frame a, frame b, weight of b).
fn gather(out: &mut Motion, src: &Motion, samples: impl Iterator<Item = (usize, usize, f64)>) {
    let samples: Vec<_> = samples.collect();
    let n = src.joints();
    out.frames = samples.len();
    out.rotations = Vec::with_capacity(samples.len() * n);
    for &(a, b, t) in &samples {
        let (ra, rb) = (src.frame_rotations(a), src.frame_rotations(b));
        out.rotations.extend(ra.iter().zip(rb).map(|(qa, qb)| if t == 0.0 { *qa } else { slerp(qa, qb, t) }));
    }
    for (dst, track) in out.translations.iter_mut().zip(&src.translations) {
        *dst = track.as_ref().map(|track| samples.iter().map(|&(a, b, t)| track[a].lerp(&track[b], t)).collect());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::{Axis, Vec3};
    use crate::skeleton::{Joint, Skeleton};

    fn spinning(frames: usize, fps: f64) -> Motion {
        let s = Skeleton::new(vec![
            Joint::new("Root", None, Vec3::zeros()),
            Joint::new("Child", Some(0), Vec3::new(0.0, 10.0, 0.0)),
        ])
        .unwrap();
        let mut m = Motion::rest_pose(s, frames, 1.0 / fps).unwrap();
        for f in 0..frames {
            m.frame_rotations_mut(f)[1] = Axis::Z.rotation(f as f64);
            m.ensure_translation_track(0)[f] = Vec3::new(f as f64, 0.0, 0.0);
        }
        m
    }

    #[test]
    fn integer_ratio_keeps_frames() {
        let m = resample(&spinning(7, 60.0), 30.0).unwrap();
        assert_eq!(m.frames(), 4);
        assert!((m.fps() - 30.0).abs() < 1e-12);
        assert_eq!(m.rotation(3, 1), Axis::Z.rotation(6.0));
        assert_eq!(m.translation(3, 0).x, 6.0);
    }

    #[test]
    fn fractional_ratio_interpolates() {
        // 20 fps → 30 fps: output frame 1 sits at source frame 2/3.
        let m = resample(&spinning(4, 20.0), 30.0).unwrap();
        assert_eq!(m.frames(), 5);
        assert!(m.rotation(1, 1).angle_to(&Axis::Z.rotation(2.0 / 3.0)) < 1e-12);
        assert!((m.translation(4, 0).x - 8.0 / 3.0).abs() < 1e-12);
        assert!(resample(&m, 0.0).is_err());
    }
}
