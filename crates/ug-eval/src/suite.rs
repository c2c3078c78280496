//! Every metric for a set of methods against one ground truth, with bootstrap confidence
//! intervals.
//!
//! Each sequence is summarised once (CCA moments, FGD features, kinetic features, jerk,
//! acceleration, speed histograms, beat alignment, foot skating); aggregates are then computed
//! over a list of sequence indices. The ground truth is evaluated as a method against itself, so
//! its row shows CCA 1, FGD 0 and Hellinger 0 by construction. A bootstrap draws the sequences
//! with replacement `bootstrap` times (the same draws for the ground-truth side: FGD's reference
//! Gaussian, the diversity normaliser and the reference histogram) and reports the 2.5% and 97.5%
//! percentiles of each aggregate. Diversity over a draw leaves out pairs of copies of one sequence.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::cca::Moments;
use crate::fgd::FgdRun;
use crate::{MeanStd, Positions, Protocol, beat, hellinger, kinetic, skating, smoothness};

/// A ground-truth sequence.
#[derive(Clone, Debug)]
pub struct GroundTruth {
    /// Its name (file stem).
    pub name: String,
    /// Joint positions.
    pub positions: Positions,
    /// Onset frames of its audio (hop 512 at 16 kHz), when audio is given.
    pub onsets: Option<Vec<usize>>,
}

/// A method's sequences, one per ground-truth sequence, in the same order.
#[derive(Clone, Debug)]
pub struct Method {
    /// Row name.
    pub name: String,
    /// Its motions.
    pub sequences: Vec<Positions>,
}

/// How to evaluate.
pub struct SuiteOptions<'a> {
    /// Metric definitions.
    pub protocol: Protocol,
    /// The FGD network (no FGD without one).
    pub fgd: Option<&'a FgdRun>,
    /// Bootstrap resamples (0: none).
    pub bootstrap: usize,
    /// Seed of the bootstrap draws.
    pub seed: u64,
}

/// One figure: the value over all sequences, the spread over sequences where the metric has one,
/// and the bootstrap interval when asked for.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Figure {
    /// The value.
    pub value: f64,
    /// Population standard deviation over sequences (per-sequence metrics).
    pub std: Option<f64>,
    /// 95% bootstrap interval.
    pub ci: Option<[f64; 2]>,
}

/// All figures of one method.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MethodScores {
    /// Row name.
    pub name: String,
    /// Global CCA (one fit over all frames).
    pub global_cca: Figure,
    /// CCA refitted per sequence, mean ± std.
    pub cca_per_sequence: Figure,
    /// Fréchet gesture distance (with an FGD network).
    pub fgd: Option<Figure>,
    /// Diversity of kinetic features.
    pub diversity: Figure,
    /// Average jerk, mean ± std over sequences.
    pub jerk: Figure,
    /// Average acceleration, mean ± std over sequences.
    pub acceleration: Figure,
    /// Hellinger distance of speed histograms to the ground truth's.
    pub hellinger: Figure,
    /// Beat Align Score (with audio).
    pub beat_align: Option<Figure>,
    /// Mean horizontal foot speed in contact (cm/s).
    pub foot_skating: Figure,
    /// The normalised speed-histogram curve (for plots).
    pub histogram: Vec<f64>,
}

/// The evaluation of all methods.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SuiteResult {
    /// Metric definitions used.
    pub protocol: Protocol,
    /// Sequences.
    pub sequences: usize,
    /// Frames of ground truth.
    pub frames: usize,
    /// Joints compared.
    pub joints: usize,
    /// Bootstrap resamples.
    pub bootstrap: usize,
    /// The ground truth against itself.
    pub ground_truth: MethodScores,
    /// The methods, in the order given.
    pub methods: Vec<MethodScores>,
    /// Remarks on what was or was not computed.
    pub notes: Vec<String>,
}

/// Everything one sequence contributes.
struct Summary {
    moments: Moments,
    cca: f64,
    fgd: Option<Vec<Vec<f64>>>,
    kinetic: Vec<f64>,
    jerk: f64,
    acceleration: f64,
    /// The paper's wrist curve as one row, or the compat per-joint table.
    histogram: Vec<Vec<f64>>,
    beat_align: Option<f64>,
    skating: (f64, usize),
}

fn summarise(pred: &Positions, gt: &GroundTruth, options: &SuiteOptions) -> Result<Summary, crate::EvalError> {
    let protocol = options.protocol;
    let t = pred.frames().min(gt.positions.frames());
    let fps = protocol.speed_fps();
    let histogram = match protocol {
        Protocol::Paper => vec![hellinger::curve(pred, protocol)?],
        Protocol::Compat => hellinger::joint_histograms(pred, fps),
    };
    let beat_align = gt.onsets.as_ref().and_then(|onsets| {
        beat::beat_align(&beat::audio_beats(onsets, protocol), &beat::motion_beats(&pred.truncated(t)))
    });
    let feet = skating::foot_joints(pred);
    let s = skating::foot_skating(pred, &feet, crate::load::FPS);
    Ok(Summary {
        moments: Moments::of_pair(pred, &gt.positions),
        cca: crate::cca::pair_cca(pred, &gt.positions),
        fgd: None,
        kinetic: kinetic::kinetic_features(pred, protocol),
        jerk: smoothness::average_jerk(pred, fps),
        acceleration: smoothness::average_acceleration(pred, fps),
        histogram,
        beat_align,
        skating: (s.speed * s.contact_steps as f64, s.contact_steps),
    })
}

fn summarise_all(
    seqs: &[&Positions],
    gts: &[GroundTruth],
    options: &SuiteOptions,
) -> Result<Vec<Summary>, crate::EvalError> {
    let mut out: Vec<Summary> = seqs
        .par_iter()
        .zip(gts)
        .map(|(p, g)| summarise(p, g, options).map_err(|e| crate::EvalError::Input(format!("{}: {e}", g.name))))
        .collect::<Result<_, _>>()?;
    if let Some(net) = options.fgd {
        for ((s, p), g) in out.iter_mut().zip(seqs).zip(gts) {
            s.fgd = Some(net.features(p).map_err(|e| crate::EvalError::Input(format!("{}: {e}", g.name)))?);
        }
    }
    Ok(out)
}

/// The aggregates of one method over the sequences `idx` (the ground-truth side over the same).
struct Aggregate {
    global_cca: f64,
    cca: MeanStd,
    fgd: Option<f64>,
    diversity: f64,
    jerk: MeanStd,
    acceleration: MeanStd,
    hellinger: f64,
    beat_align: Option<f64>,
    skating: f64,
    curve: Vec<f64>,
}

fn curve_of(s: &[Summary], idx: &[usize], protocol: Protocol) -> Result<Vec<f64>, crate::EvalError> {
    let rows = s[idx[0]].histogram.len();
    let mut table = vec![vec![0.0; hellinger::BINS]; rows];
    for &i in idx {
        for (t, h) in table.iter_mut().zip(&s[i].histogram) {
            t.iter_mut().zip(h).for_each(|(a, b)| *a += b);
        }
    }
    Ok(hellinger::normalised(&match protocol {
        Protocol::Paper => table.swap_remove(0),
        Protocol::Compat => hellinger::compat_curve(&table)?,
    }))
}

fn aggregate(m: &[Summary], gt: &[Summary], idx: &[usize], protocol: Protocol) -> Result<Aggregate, crate::EvalError> {
    let pick = |f: &dyn Fn(&Summary) -> f64| -> Vec<f64> { idx.iter().map(|&i| f(&m[i])).collect() };
    let moments: Vec<&Moments> = idx.iter().map(|&i| &m[i].moments).collect();
    let global_cca = Moments::merge(moments).map_or(f64::NAN, |x| x.score());
    let fgd = match (idx.iter().map(|&i| m[i].fgd.as_ref()).collect::<Option<Vec<_>>>(), gt[0].fgd.is_some()) {
        (Some(feats), true) => {
            let a: Vec<Vec<f64>> = feats.into_iter().flatten().cloned().collect();
            let b: Vec<Vec<f64>> = idx.iter().flat_map(|&i| gt[i].fgd.iter().flatten().cloned()).collect();
            (a.len() >= 2 && b.len() >= 2).then(|| crate::frechet::frechet_of_features(&a, &b))
        }
        _ => None,
    };
    let gt_kinetic: Vec<Vec<f64>> = idx.iter().map(|&i| gt[i].kinetic.clone()).collect();
    let (mean, std) = kinetic::normaliser(&gt_kinetic);
    let kin: Vec<Vec<f64>> = idx.iter().map(|&i| m[i].kinetic.clone()).collect();
    let ba: Vec<f64> = idx.iter().filter_map(|&i| m[i].beat_align).collect();
    let (speed, contacts) = idx.iter().fold((0.0, 0), |(a, b), &i| (a + m[i].skating.0, b + m[i].skating.1));
    let curve = curve_of(m, idx, protocol)?;
    let reference = curve_of(gt, idx, protocol)?;
    Ok(Aggregate {
        global_cca,
        cca: MeanStd::of(&pick(&|s| s.cca)),
        fgd,
        diversity: kinetic::diversity_of_draw(&kin, idx, (&mean, &std)),
        jerk: MeanStd::of(&pick(&|s| s.jerk)),
        acceleration: MeanStd::of(&pick(&|s| s.acceleration)),
        hellinger: hellinger::hellinger(&curve, &reference),
        beat_align: (!ba.is_empty()).then(|| ba.iter().sum::<f64>() / ba.len() as f64),
        skating: if contacts > 0 { speed / contacts as f64 } else { 0.0 },
        curve,
    })
}

fn percentiles(mut v: Vec<f64>) -> Option<[f64; 2]> {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((q * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)];
    Some([at(0.025), at(0.975)])
}

fn scores(
    name: &str,
    m: &[Summary],
    gt: &[Summary],
    draws: &[Vec<usize>],
    protocol: Protocol,
) -> Result<MethodScores, crate::EvalError> {
    let all: Vec<usize> = (0..m.len()).collect();
    let a = aggregate(m, gt, &all, protocol)?;
    let boot: Vec<Aggregate> =
        draws.par_iter().map(|d| aggregate(m, gt, d, protocol)).collect::<Result<Vec<_>, crate::EvalError>>()?;
    let ci = |f: &dyn Fn(&Aggregate) -> Option<f64>| -> Option<[f64; 2]> {
        if boot.is_empty() { None } else { percentiles(boot.iter().filter_map(f).collect()) }
    };
    let fig = |value: f64, std: Option<f64>, f: &dyn Fn(&Aggregate) -> Option<f64>| Figure { value, std, ci: ci(f) };
    Ok(MethodScores {
        name: name.to_string(),
        global_cca: fig(a.global_cca, None, &|x| Some(x.global_cca)),
        cca_per_sequence: fig(a.cca.mean, Some(a.cca.std), &|x| Some(x.cca.mean)),
        fgd: a.fgd.map(|v| fig(v, None, &|x| x.fgd)),
        diversity: fig(a.diversity, None, &|x| Some(x.diversity)),
        jerk: fig(a.jerk.mean, Some(a.jerk.std), &|x| Some(x.jerk.mean)),
        acceleration: fig(a.acceleration.mean, Some(a.acceleration.std), &|x| Some(x.acceleration.mean)),
        hellinger: fig(a.hellinger, None, &|x| Some(x.hellinger)),
        beat_align: a.beat_align.map(|v| fig(v, None, &|x| x.beat_align)),
        foot_skating: fig(a.skating, None, &|x| Some(x.skating)),
        histogram: a.curve,
    })
}

/// Evaluates `methods` against `gt` (sequences already truncated or not: each pair is compared
/// over its common length where the metric pairs frames).
pub fn evaluate(
    gt: &[GroundTruth],
    methods: &[Method],
    options: &SuiteOptions,
) -> Result<SuiteResult, crate::EvalError> {
    if gt.is_empty() {
        return Err(crate::EvalError::Input("no sequences to evaluate".into()));
    }
    let joints = gt[0].positions.joints();
    for m in methods {
        if m.sequences.len() != gt.len() {
            return Err(crate::EvalError::Input(format!(
                "'{}' has {} sequences for {} ground-truth ones",
                m.name,
                m.sequences.len(),
                gt.len()
            )));
        }
        for (p, g) in m.sequences.iter().zip(gt) {
            if p.joints() != g.positions.joints() {
                return Err(crate::EvalError::Input(format!(
                    "{} of '{}': {} joints, the ground truth has {}",
                    g.name,
                    m.name,
                    p.joints(),
                    g.positions.joints()
                )));
            }
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let n = gt.len();
    let draws: Vec<Vec<usize>> =
        (0..options.bootstrap).map(|_| (0..n).map(|_| rng.random_range(0..n)).collect()).collect();
    let gt_refs: Vec<&Positions> = gt.iter().map(|g| &g.positions).collect();
    let gt_summary = summarise_all(&gt_refs, gt, options)?;
    let ground_truth = scores("Ground truth", &gt_summary, &gt_summary, &draws, options.protocol)?;
    let mut out = Vec::new();
    for m in methods {
        let refs: Vec<&Positions> = m.sequences.iter().collect();
        let s = summarise_all(&refs, gt, options)?;
        out.push(scores(&m.name, &s, &gt_summary, &draws, options.protocol)?);
    }
    let mut notes = Vec::new();
    if options.fgd.is_none() {
        notes.push("FGD not computed: no FGD network was given".into());
    } else if ground_truth.fgd.is_none() {
        notes.push("FGD not computed: fewer than two windows longer than the network's window".into());
    }
    if gt.iter().all(|g| g.onsets.is_none()) {
        notes.push("Beat Align Score not computed: no speech was given".into());
    }
    if n < 2 {
        notes.push("diversity needs at least two sequences".into());
    }
    Ok(SuiteResult {
        protocol: options.protocol,
        sequences: n,
        frames: gt.iter().map(|g| g.positions.frames()).sum(),
        joints,
        bootstrap: options.bootstrap,
        ground_truth,
        methods: out,
        notes,
    })
}
