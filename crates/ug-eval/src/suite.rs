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
#[derive(Clone, Debug)]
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
    /// Frames of the motion summarised, and audio beats scored: the weights of [`Summary::merge`].
    frames: usize,
    beats: usize,
}

/// The frame-weighted mean of two per-sequence averages over `frames − lost` terms each (a
/// side with no terms, whose average is NaN, has no weight).
fn weighted(a: f64, fa: usize, b: f64, fb: usize, lost: usize) -> f64 {
    let (wa, wb) = (fa.saturating_sub(lost) as f64, fb.saturating_sub(lost) as f64);
    match (wa > 0.0 && a.is_finite(), wb > 0.0 && b.is_finite()) {
        (true, true) => (a * wa + b * wb) / (wa + wb),
        (true, false) => a,
        (false, true) => b,
        (false, false) => a,
    }
}

impl Summary {
    /// The summary of a sequence whose consecutive parts `self` and `next` summarise: the moments
    /// merged (so CCA is the whole sequence's), FGD windows and speed histograms pooled, averages
    /// over frames weighted by their frames and Beat Align by its audio beats.
    fn merge(self, next: Summary) -> Summary {
        let (fa, fb) = (self.frames, next.frames);
        let moments = Moments::merge([&self.moments, &next.moments]).unwrap_or(self.moments);
        let fgd = match (self.fgd, next.fgd) {
            (Some(mut a), Some(b)) => {
                a.extend(b);
                Some(a)
            }
            _ => None,
        };
        let kinetic = self.kinetic.iter().zip(&next.kinetic).map(|(&a, &b)| weighted(a, fa, b, fb, 1)).collect();
        let mut histogram = self.histogram;
        for (row, more) in histogram.iter_mut().zip(&next.histogram) {
            row.iter_mut().zip(more).for_each(|(a, b)| *a += b);
        }
        let beat_align = match (self.beat_align, next.beat_align) {
            (Some(a), Some(b)) if self.beats + next.beats > 0 => {
                Some((a * self.beats as f64 + b * next.beats as f64) / (self.beats + next.beats) as f64)
            }
            (a, b) => a.or(b),
        };
        Summary {
            cca: moments.score(),
            moments,
            fgd,
            kinetic,
            jerk: weighted(self.jerk, fa, next.jerk, fb, 3),
            acceleration: weighted(self.acceleration, fa, next.acceleration, fb, 2),
            histogram,
            beat_align,
            skating: (self.skating.0 + next.skating.0, self.skating.1 + next.skating.1),
            frames: fa + fb,
            beats: self.beats + next.beats,
        }
    }
}

fn summarise(pred: &Positions, gt: &GroundTruth, options: &SuiteOptions) -> Result<Summary, crate::EvalError> {
    let protocol = options.protocol;
    let t = pred.frames().min(gt.positions.frames());
    let fps = protocol.speed_fps();
    let histogram = match protocol {
        Protocol::Paper => vec![hellinger::curve(pred, protocol)?],
        Protocol::Compat => hellinger::joint_histograms(pred, fps),
    };
    let audio_beats = gt.onsets.as_ref().map(|onsets| beat::audio_beats(onsets, protocol));
    let beat_align =
        audio_beats.as_ref().and_then(|audio| beat::beat_align(audio, &beat::motion_beats(&pred.truncated(t))));
    let feet = skating::foot_joints(pred);
    let s = skating::foot_skating(pred, &feet, crate::load::FPS);
    let moments = Moments::of_pair(pred, &gt.positions);
    Ok(Summary {
        cca: moments.score(),
        moments,
        fgd: None,
        kinetic: kinetic::kinetic_features(pred, protocol),
        jerk: smoothness::average_jerk(pred, fps),
        acceleration: smoothness::average_acceleration(pred, fps),
        histogram,
        beat_align,
        skating: (s.speed * s.contact_steps as f64, s.contact_steps),
        frames: pred.frames(),
        beats: audio_beats.map_or(0, |a| a.len()),
    })
}

/// What one sequence contributes to an evaluation: its ground truth's summary and each
/// method's. Summaries are small (moments, FGD features, histograms, averages), so a caller can
/// read a sequence, summarise it and let it go ([`evaluate_summaries`]); a long sequence can be
/// summarised part by part and the parts merged ([`SequenceSummary::merge`]).
#[derive(Clone, Debug)]
pub struct SequenceSummary {
    name: String,
    frames: usize,
    has_onsets: bool,
    gt: Summary,
    methods: Vec<Summary>,
}

impl SequenceSummary {
    /// Summarises the ground truth `gt` and the methods' motions `preds` for it (in the order of
    /// the methods), with FGD features when `options` has an FGD network.
    pub fn new(gt: &GroundTruth, preds: &[&Positions], options: &SuiteOptions) -> Result<Self, crate::EvalError> {
        let mut s = SequenceSummary::without_fgd(gt, preds, options)?;
        s.add_fgd(gt, preds, options)?;
        Ok(s)
    }

    fn without_fgd(gt: &GroundTruth, preds: &[&Positions], options: &SuiteOptions) -> Result<Self, crate::EvalError> {
        let sides: Vec<&Positions> = std::iter::once(&gt.positions).chain(preds.iter().copied()).collect();
        let mut all: Vec<Summary> = sides
            .par_iter()
            .map(|p| summarise(p, gt, options).map_err(|e| crate::EvalError::Input(format!("{}: {e}", gt.name))))
            .collect::<Result<_, _>>()?;
        let gt_summary = all.remove(0);
        Ok(SequenceSummary {
            name: gt.name.clone(),
            frames: gt.positions.frames(),
            has_onsets: gt.onsets.is_some(),
            gt: gt_summary,
            methods: all,
        })
    }

    fn add_fgd(
        &mut self,
        gt: &GroundTruth,
        preds: &[&Positions],
        options: &SuiteOptions,
    ) -> Result<(), crate::EvalError> {
        let Some(net) = options.fgd else { return Ok(()) };
        let sides = std::iter::once(&gt.positions).chain(preds.iter().copied());
        for (s, p) in std::iter::once(&mut self.gt).chain(self.methods.iter_mut()).zip(sides) {
            s.fgd = Some(net.features(p).map_err(|e| crate::EvalError::Input(format!("{}: {e}", gt.name)))?);
        }
        Ok(())
    }

    /// Joins the summary of the next part of the same sequence (same methods, in order).
    pub fn merge(self, next: SequenceSummary) -> SequenceSummary {
        SequenceSummary {
            name: self.name,
            frames: self.frames + next.frames,
            has_onsets: self.has_onsets && next.has_onsets,
            gt: self.gt.merge(next.gt),
            methods: self.methods.into_iter().zip(next.methods).map(|(a, b)| a.merge(b)).collect(),
        }
    }

    /// The sequence's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Frames of its ground truth.
    pub fn frames(&self) -> usize {
        self.frames
    }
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
    let preds = |i: usize| -> Vec<&Positions> { methods.iter().map(|m| &m.sequences[i]).collect() };
    let mut sequences: Vec<SequenceSummary> = (0..gt.len())
        .into_par_iter()
        .map(|i| SequenceSummary::without_fgd(&gt[i], &preds(i), options))
        .collect::<Result<_, _>>()?;
    for (i, s) in sequences.iter_mut().enumerate() {
        s.add_fgd(&gt[i], &preds(i), options)?;
    }
    let names: Vec<String> = methods.iter().map(|m| m.name.clone()).collect();
    evaluate_summaries(&names, sequences, joints, options)
}

/// Evaluates the methods named `methods` from the summaries of each sequence ([`evaluate`]'s
/// figures, for a caller that summarised the sequences one at a time); `joints` is the number of
/// joints compared, for the report.
pub fn evaluate_summaries(
    methods: &[String],
    sequences: Vec<SequenceSummary>,
    joints: usize,
    options: &SuiteOptions,
) -> Result<SuiteResult, crate::EvalError> {
    if sequences.is_empty() {
        return Err(crate::EvalError::Input("no sequences to evaluate".into()));
    }
    if let Some(s) = sequences.iter().find(|s| s.methods.len() != methods.len()) {
        return Err(crate::EvalError::Input(format!(
            "{}: summaries of {} methods for {} named",
            s.name,
            s.methods.len(),
            methods.len()
        )));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let n = sequences.len();
    let draws: Vec<Vec<usize>> =
        (0..options.bootstrap).map(|_| (0..n).map(|_| rng.random_range(0..n)).collect()).collect();
    let frames = sequences.iter().map(|s| s.frames).sum();
    let no_onsets = sequences.iter().all(|s| !s.has_onsets);
    let mut gt_summary = Vec::with_capacity(n);
    let mut per_method: Vec<Vec<Summary>> = vec![Vec::with_capacity(n); methods.len()];
    for s in sequences {
        gt_summary.push(s.gt);
        for (m, summary) in per_method.iter_mut().zip(s.methods) {
            m.push(summary);
        }
    }
    let ground_truth = scores("Ground truth", &gt_summary, &gt_summary, &draws, options.protocol)?;
    let mut out = Vec::new();
    for (name, s) in methods.iter().zip(&per_method) {
        out.push(scores(name, s, &gt_summary, &draws, options.protocol)?);
    }
    let mut notes = Vec::new();
    if options.fgd.is_none() {
        notes.push("FGD not computed: no FGD network was given".into());
    } else if ground_truth.fgd.is_none() {
        notes.push("FGD not computed: fewer than two windows longer than the network's window".into());
    }
    if no_onsets {
        notes.push("Beat Align Score not computed: no speech was given".into());
    }
    if n < 2 {
        notes.push("diversity needs at least two sequences".into());
    }
    Ok(SuiteResult {
        protocol: options.protocol,
        sequences: n,
        frames,
        joints,
        bootstrap: options.bootstrap,
        ground_truth,
        methods: out,
        notes,
    })
}
