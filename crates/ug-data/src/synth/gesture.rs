//! The gesture rules of the synthetic corpus: the "true" motion for a given audio and style.
//!
//! Everything is a deterministic function of the 16 kHz audio, the style, the skeleton (a
//! profile's rest skeleton in the unified T-pose) and a seed (which only sets phases and the arm
//! alternation). At 30 fps, with t = frame / 30:
//!
//! 1. **Energy** e(t): RMS of the audio over ±25 ms around t, divided by the take's 95th
//!    percentile of that RMS and clipped to [0, 1.5].
//! 2. **Beats**: the audio's onsets (the librosa-style detector of `ug_audio::onset`). Each onset
//!    at t_b with e(t_b) ≥ 0.2 starts a stroke of strength e(t_b) and duration D (per style):
//!    the pulse sin²(π(t − t_b)/D) for t_b ≤ t < t_b + D. Strokes go to the right arm, the left
//!    arm, or both (when e(t_b) > 1 and the style's amplitude is at least 1), in an order drawn
//!    from the seed. An arm's activation a(t) is the sum of its pulses, clipped to 1.5.
//! 3. **Arms** (local rotations of the upper arm and forearm, T-pose convention): the upper arm
//!    hangs 70° below horizontal and a stroke lifts it by 25·A·a degrees and swings it forward by
//!    40·A·a; the elbow bends forward by 20 + 50·A·a degrees; the wrist turns by 10·A·a.
//! 4. **Idle**: each spine joint sways sideways by 0.3·S·sin(2π f t + φ) and twists by
//!    0.5·S·sin(2π 0.7 f t + φ′); the first spine joint breathes, Rx(1°·sin(2π 0.25 t)); the head
//!    nods by 6·A times the mean of both arms' activation; sad and old bend the spine (and the
//!    head) forward.
//! 5. **Knees**: both legs flex together by α(t) = K·(1 − cos(2π (f/2) t + φ″))/2 + 4·A
//!    times the mean of both arms' activation, in degrees (each stroke is a small bounce): the
//!    thigh turns forward by α, the knee bends by 2α and the ankle turns back by α, so the foot
//!    stays flat and the ankle stays where it stood while the hips sink by
//!    (L_thigh + L_shank)(1 − cos α) and move back by (L_thigh − L_shank)·sin α.
//! 6. **Pelvis**: the root turns about the vertical towards the stroking arm by
//!    6·A·(a_left − a_right) degrees, and each thigh turns back by the same angle, so the legs
//!    keep their direction.
//! 7. **Root**: over the origin at its rest height less the knees' sinking, bobbing 0.5 cm at
//!    the breathing rate and swaying 0.5·S cm sideways.
//!
//! | style | A (amplitude) | D (s) | S (sway, °) | f (Hz) | bend (°) | K (knees, °) |
//! |---|---|---|---|---|---|---|
//! | Happy | 1.2 | 0.25 | 3.0 | 0.35 | 0 | 6 |
//! | Sad | 0.45 | 0.55 | 1.0 | 0.15 | 8 | 3 |
//! | Neutral | 1.0 | 0.32 | 1.5 | 0.25 | 0 | 4 |
//! | Old | 0.4 | 0.6 | 1.5 | 0.12 | 10 | 8 |
//! | Angry | 1.5 | 0.18 | 2.0 | 0.3 | 0 | 5 |
//! | Relaxed | 0.8 | 0.45 | 2.5 | 0.2 | 0 | 5 |
//! | Still | 0.1 | 0.4 | 0.3 | 0.2 | 0 | 1 |

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use ug_motion::{Axis, Motion, Profile, ProfileError, Quat, RotationOrder, Skeleton, Vec3};

use crate::styles::Style;

/// Motion frames per second of synthetic takes.
pub const FPS: f64 = 30.0;

/// The per-style constants of the rules.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StyleParams {
    /// Stroke amplitude A.
    pub amplitude: f64,
    /// Stroke duration D in seconds.
    pub stroke_s: f64,
    /// Idle sway S in degrees.
    pub sway: f64,
    /// Idle frequency f in Hz.
    pub idle_hz: f64,
    /// Forward bend of spine and head in degrees.
    pub bend: f64,
    /// Largest slow knee flexion K in degrees.
    pub knees: f64,
}

impl StyleParams {
    /// The constants of a style (the table in the module documentation).
    pub fn of(style: Style) -> StyleParams {
        let p = |amplitude, stroke_s, sway, idle_hz, bend, knees| StyleParams {
            amplitude,
            stroke_s,
            sway,
            idle_hz,
            bend,
            knees,
        };
        match style {
            Style::Happy => p(1.2, 0.25, 3.0, 0.35, 0.0, 6.0),
            Style::Sad => p(0.45, 0.55, 1.0, 0.15, 8.0, 3.0),
            Style::Neutral => p(1.0, 0.32, 1.5, 0.25, 0.0, 4.0),
            Style::Old => p(0.4, 0.6, 1.5, 0.12, 10.0, 8.0),
            Style::Angry => p(1.5, 0.18, 2.0, 0.3, 0.0, 5.0),
            Style::Relaxed => p(0.8, 0.45, 2.5, 0.2, 0.0, 5.0),
            Style::Still => p(0.1, 0.4, 0.3, 0.2, 0.0, 1.0),
        }
    }
}

/// The joints the rules drive, found from the profile's end effectors.
struct Rig {
    spine: Vec<usize>,
    head: usize,
    arms: [[usize; 3]; 2],
    /// Hip joint, knee and ankle of each leg.
    legs: [[usize; 3]; 2],
}

fn rig(skeleton: &Skeleton, profile: &Profile) -> Result<Rig, ProfileError> {
    let [_, _, head, left_hand, right_hand] = profile.end_effector_indices(skeleton)?;
    let [_, _, left_ankle, right_ankle] = profile.contact_indices(skeleton)?;
    let mut spine = Vec::new();
    let mut j = skeleton.parent(head);
    while let Some(p) = j {
        if p == 0 {
            break;
        }
        spine.push(p);
        j = skeleton.parent(p);
    }
    spine.reverse();
    let arm = |hand: usize| {
        let fore = skeleton.parent(hand).unwrap_or(hand);
        let upper = skeleton.parent(fore).unwrap_or(fore);
        [upper, fore, hand]
    };
    let leg = |ankle: usize| {
        let knee = skeleton.parent(ankle).unwrap_or(ankle);
        [skeleton.parent(knee).unwrap_or(knee), knee, ankle]
    };
    Ok(Rig { spine, head, arms: [arm(left_hand), arm(right_hand)], legs: [leg(left_ankle), leg(right_ankle)] })
}

/// RMS energy per motion frame, normalised by its 95th percentile and clipped to [0, 1.5].
pub fn energy_envelope(audio: &[f32], frames: usize) -> Vec<f64> {
    let half = 400; // 25 ms at 16 kHz
    let rms: Vec<f64> = (0..frames)
        .map(|f| {
            let centre = (f as f64 / FPS * 16_000.0) as usize;
            let (lo, hi) = (centre.saturating_sub(half), (centre + half).min(audio.len()));
            if hi <= lo {
                return 0.0;
            }
            (audio[lo..hi].iter().map(|x| f64::from(*x).powi(2)).sum::<f64>() / (hi - lo) as f64).sqrt()
        })
        .collect();
    let mut sorted = rms.clone();
    sorted.sort_by(f64::total_cmp);
    let p95 = sorted.get(sorted.len() * 95 / 100).copied().unwrap_or(0.0).max(1e-6);
    rms.iter().map(|r| (r / p95).min(1.5)).collect()
}

/// Per-arm activation (left, right) per frame from the audio's beats.
fn arm_activation(audio: &[f32], energy: &[f64], params: &StyleParams, rng: &mut ChaCha8Rng) -> [Vec<f64>; 2] {
    let frames = energy.len();
    let mut act = [vec![0.0; frames], vec![0.0; frames]];
    let mut side = rng.random_range(0..2usize);
    for t_b in ug_audio::onset::onset_times(audio, 16_000.0) {
        let f_b = (t_b * FPS).round() as usize;
        let Some(&strength) = energy.get(f_b) else { continue };
        if strength < 0.2 {
            continue;
        }
        let both = strength > 1.0 && params.amplitude >= 1.0;
        if rng.random_bool(0.35) {
            side = 1 - side;
        }
        let span = (params.stroke_s * FPS).ceil() as usize;
        for f in f_b..(f_b + span).min(frames) {
            let tau = (f as f64 / FPS - t_b) / params.stroke_s;
            if !(0.0..1.0).contains(&tau) {
                continue;
            }
            let pulse = strength * (std::f64::consts::PI * tau).sin().powi(2);
            for (arm, a) in act.iter_mut().enumerate() {
                if both || arm == side {
                    a[f] = (a[f] + pulse).min(1.5);
                }
            }
        }
        side = 1 - side;
    }
    act
}

/// Spine phase pairs every take draws first from its seed's stream (the most spine joints, root
/// and head left out, of the shipped profiles: Trinity's and ZEGGS's six).
const SPINE_PHASES: usize = 6;

/// The synthetic gesture for 16 kHz `audio` on `skeleton` (a rest skeleton of `profile`):
/// ⌊duration · 30⌋ frames at 30 fps, written with Euler order `order`.
pub fn gesture_for_audio(
    audio: &[f32],
    style: Style,
    skeleton: &Skeleton,
    profile: &Profile,
    order: RotationOrder,
    seed: u64,
) -> Result<Motion, ProfileError> {
    let params = StyleParams::of(style);
    let rig = rig(skeleton, profile)?;
    let frames = (audio.len() as f64 / 16_000.0 * FPS).floor() as usize;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // The take's stream gives SPINE_PHASES phase pairs whatever the rig's spine, so that every
    // later draw (sway, knees, the arms' strokes) is the same on every rig and paired takes are
    // one performance; a longer spine takes its further pairs from a stream of its own.
    let mut phases: Vec<(f64, f64)> =
        (0..SPINE_PHASES).map(|_| (rng.random::<f64>() * 6.3, rng.random::<f64>() * 6.3)).collect();
    let mut further = ChaCha8Rng::seed_from_u64(seed);
    further.set_stream(1);
    while phases.len() < rig.spine.len() {
        phases.push((further.random::<f64>() * 6.3, further.random::<f64>() * 6.3));
    }
    let sway_phase = rng.random::<f64>() * 6.3;
    let knee_phase = rng.random::<f64>() * 6.3;
    let energy = energy_envelope(audio, frames);
    let act = arm_activation(audio, &energy, &params, &mut rng);
    let n = skeleton.len();
    let hip = skeleton.joint(0).offset;
    let [_, knee, ankle] = rig.legs[0];
    let (thigh, shank) = (skeleton.joint(knee).offset.norm(), skeleton.joint(ankle).offset.norm());
    let mut rotations = Vec::with_capacity(frames * n);
    let mut root = Vec::with_capacity(frames);
    let tau = std::f64::consts::TAU;
    for (f, (left, right)) in act[0].iter().zip(&act[1]).enumerate() {
        let t = f as f64 / FPS;
        let mut pose = vec![Quat::identity(); n];
        let bend_per_joint = params.bend / rig.spine.len().max(1) as f64;
        for (k, &j) in rig.spine.iter().enumerate() {
            let (p1, p2) = phases[k];
            let side = 0.3 * params.sway * (tau * params.idle_hz * t + p1).sin();
            let twist = 0.5 * params.sway * (tau * 0.7 * params.idle_hz * t + p2).sin();
            let breathe = if k == 0 { (tau * 0.25 * t).sin() } else { 0.0 };
            pose[j] = Axis::Y.rotation(twist) * Axis::Z.rotation(side) * Axis::X.rotation(breathe + bend_per_joint);
        }
        let nod = 6.0 * params.amplitude * 0.5 * (left + right);
        pose[rig.head] = Axis::X.rotation(params.bend + nod);
        for (arm, sign, activation) in [(0usize, -1.0, left), (1, 1.0, right)] {
            let a = params.amplitude * activation;
            let [upper, fore, hand] = rig.arms[arm];
            pose[upper] = Axis::X.rotation(-40.0 * a) * Axis::Z.rotation(sign * (70.0 - 25.0 * a));
            pose[fore] = Axis::Y.rotation(sign * (20.0 + 50.0 * a));
            pose[hand] = Axis::Z.rotation(sign * 10.0 * a);
        }
        let slow = 0.5 * (1.0 - (tau * 0.5 * params.idle_hz * t + knee_phase).cos());
        let alpha = params.knees * slow + 4.0 * params.amplitude * 0.5 * (left + right);
        let yaw = 6.0 * params.amplitude * (left - right);
        pose[0] = Axis::Y.rotation(yaw);
        for [up, knee, ankle] in rig.legs {
            pose[up] = Axis::Y.rotation(-yaw) * Axis::X.rotation(-alpha);
            pose[knee] = Axis::X.rotation(2.0 * alpha);
            pose[ankle] = Axis::X.rotation(-alpha);
        }
        rotations.extend(pose);
        let bob = 0.5 * (tau * 0.25 * t).cos();
        let sway = 0.5 * params.sway * (tau * params.idle_hz * t + sway_phase).sin();
        let a = alpha.to_radians();
        let sink = (thigh + shank) * (1.0 - a.cos());
        root.push(Vec3::new(sway, hip.y + bob - sink, -(thigh - shank) * a.sin()));
    }
    let mut translations = vec![None; n];
    translations[0] = Some(root);
    Motion::new(skeleton.clone(), vec![order; n], 1.0 / FPS, rotations, translations)
        .map_err(|e| ProfileError::Invalid { origin: profile.name.clone(), message: e.to_string() })
}
