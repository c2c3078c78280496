//! Retargeting error, as the RMS joint-position error in percent of the target skeleton's
//! height: √(mean over frames and joints of ‖P − P̂‖²) / h × 100, world positions in
//! centimetres, for the whole body and for each body part (legs, feet, spine, arms, head).
//!
//! - **Reconstruction** (A → A): each take encoded and decoded on its own skeleton.
//! - **Cross** (A → B): takes with the same name on two skeletons are the same performance
//!   (`unigesture synth --paired` makes such takes), so B's take is the ground truth of
//!   retargeting A's take to B. Every ordered pair of skeletons with paired takes gets a row,
//!   beside the classical name-mapping baseline on the same takes.
//! - **Scaled copy** (A → A′): A′ is A with longer legs (×1.10), shorter arms (×0.90) and a
//!   longer neck (×1.05). The true motion on A′ is A's joint rotations on A′'s bones with the root
//!   translation scaled by the height ratio (what the classical method computes, exactly, for
//!   same-named joints with unchanged bone directions). The network decodes A's latent with A′'s
//!   offsets.
//!
//! **Skeleton probe.** A latent that is shared cannot tell which skeleton it came from. A
//! logistic regression (standardised features, ridge 1e-2, Newton's method) is fitted on latent
//! frames, the same number from each skeleton, and scored on other takes' frames, balanced the
//! same way (chance: 1 / skeletons), for all channels and for the lower-body, upper-body and root
//! channels alone. With paired takes (the same performance on every skeleton) it fits on half of
//! them and scores the other half, both ways, so that the frames differ by skeleton alone;
//! without, it fits on the training split and scores the other splits, where the datasets' own
//! differences also show (synthetic Trinity takes, like the real dataset, have one style).

use nalgebra::{DMatrix, DVector};
use serde::Serialize;
use ug_data::representation::{channels, edge_frames, motion_from_edges, positions_from_edges};
use ug_data::{Corpus, Split};
use ug_generate::run::RunError;
use ug_models::retarget::SkeletonSpec;
use ug_motion::ops::{RetargetOptions, retarget_classic};
use ug_motion::{Skeleton, Vec3};

use ug_generate::retarget::RetargetRun;

/// The body parts errors are reported for.
pub const PARTS: [&str; 5] = ["legs", "feet", "spine", "arms", "head"];

/// RMS errors in percent of the height: the whole body and each of [`PARTS`].
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct PartErrors {
    /// All joints.
    pub all: f64,
    /// Hip, knee, ankle and toe joints of both legs (not the root).
    pub legs: f64,
    /// Ankles, toes and toe ends.
    pub feet: f64,
    /// The root and the spine up to the chest.
    pub spine: f64,
    /// Shoulders to hands.
    pub arms: f64,
    /// Neck and head.
    pub head: f64,
}

impl PartErrors {
    /// The value of a part by name (`all` or one of [`PARTS`]).
    pub fn get(&self, part: &str) -> f64 {
        match part {
            "legs" => self.legs,
            "feet" => self.feet,
            "spine" => self.spine,
            "arms" => self.arms,
            "head" => self.head,
            _ => self.all,
        }
    }
}

/// One row of the evaluation table.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EvalRow {
    /// "reconstruction", "cross" or "scaled copy".
    pub kind: String,
    /// Source skeleton.
    pub source: String,
    /// Target skeleton.
    pub target: String,
    /// Takes evaluated.
    pub takes: usize,
    /// RMS error of the network, % of the target's height.
    pub network: f64,
    /// Per body part.
    pub network_parts: PartErrors,
    /// The classical baseline's error, where it applies.
    pub classical: Option<f64>,
    /// Per body part.
    pub classical_parts: Option<PartErrors>,
    /// Feet distance of the network's output against the truth's.
    pub feet_apart: FeetApart,
}

/// The skeleton probe on one set of latent channels.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ProbeRow {
    /// "all", "lower", "upper" or "root".
    pub channels: String,
    /// What the probe fitted on and scored: paired held-out takes in two folds, or the
    /// training split against the others.
    pub basis: String,
    /// Latent frames fitted on, per skeleton.
    pub train_frames: usize,
    /// Held-out latent frames scored, per skeleton.
    pub test_frames: usize,
    /// Held-out accuracy (chance: 1 / skeletons).
    pub accuracy: f64,
}

/// Everything `eval-retarget` reports.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RetargetEval {
    /// Error rows.
    pub rows: Vec<EvalRow>,
    /// Skeleton probe rows (empty without training and held-out takes of two skeletons).
    pub probe: Vec<ProbeRow>,
    /// Latent agreement rows (see [`AgreementRow`]).
    pub agreement: Vec<AgreementRow>,
}

/// How alike two latents of the same motion are: the RMS over frames and channels of their
/// difference, each channel in units of its standard deviation over the evaluated frames
/// (0: the same code; two unrelated values of equal spread: √2 = 1.41).
///
/// - `paired`: A's take encoded by A against B's paired take (the same performance) encoded by
///   B, the standard deviations pooled over both. A shared latent gives the same motion the
///   same code on every skeleton.
/// - `cycle`: A's latent z against E_B(D_B(z)), the source's standard deviations (what the
///   latent consistency term trains): a code survives a decode and re-encode.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AgreementRow {
    /// "paired" or "cycle".
    pub kind: String,
    /// Source skeleton.
    pub source: String,
    /// The other skeleton (paired take, or the decoder and encoder of the cycle).
    pub target: String,
    /// Takes compared.
    pub takes: usize,
    /// RMS difference in standard deviations.
    pub rms_sd: f64,
}

/// Accumulates squared errors per body part.
/// Accumulates squared errors per body part, and the horizontal distance between the ankles
/// of both motions ([`BodyParts::ankles`]).
#[derive(Default)]
struct ErrorSum {
    sums: [f64; 6],
    counts: [f64; 6],
    /// Σ feet distance of the evaluated motion and of the truth (cm), and frames.
    apart: [f64; 3],
}

/// The horizontal (x, z) distance between two joints.
fn horizontal(p: &[Vec3], [i, j]: [usize; 2]) -> f64 {
    (p[i].x - p[j].x).hypot(p[i].z - p[j].z)
}

impl ErrorSum {
    fn add(&mut self, a: &[f32], b: &[f32], skeleton: &Skeleton, parts: &BodyParts) {
        let c = channels(skeleton.len());
        let frames = (a.len() / c).min(b.len() / c);
        for f in 0..frames {
            let pa = positions_from_edges(&a[f * c..(f + 1) * c], skeleton);
            let pb = positions_from_edges(&b[f * c..(f + 1) * c], skeleton);
            let d: Vec<f64> = pa.iter().zip(&pb).map(|(x, y)| (x - y).norm_squared()).collect();
            for (k, joints) in parts.joints.iter().enumerate() {
                self.sums[k] += joints.iter().map(|&j| d[j]).sum::<f64>();
                self.counts[k] += joints.len() as f64;
            }
            self.apart[0] += horizontal(&pa, parts.ankles);
            self.apart[1] += horizontal(&pb, parts.ankles);
            self.apart[2] += 1.0;
        }
    }

    /// Mean feet distance (cm) of the evaluated motion and of the truth.
    fn feet_apart(&self) -> FeetApart {
        let n = self.apart[2].max(1.0);
        FeetApart { output: self.apart[0] / n, truth: self.apart[1] / n }
    }

    fn result(&self, height: f64) -> PartErrors {
        let v = |k: usize| (self.sums[k] / self.counts[k].max(1.0)).sqrt() / height * 100.0;
        PartErrors { all: v(0), legs: v(1), feet: v(2), spine: v(3), arms: v(4), head: v(5) }
    }
}

/// The mean horizontal distance between the ankles (cm) of a row's output and of its truth: a
/// stance too wide (a lunge) or too narrow shows here when the errors above are small.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct FeetApart {
    /// The network's (or the baseline's) motion.
    pub output: f64,
    /// The ground truth.
    pub truth: f64,
}

/// The joints each error is measured over, and the two ankles.
pub struct BodyParts {
    /// The whole body, then each of [`PARTS`].
    pub joints: Vec<Vec<usize>>,
    /// Left and right ankle (the profile's contact ankles).
    pub ankles: [usize; 2],
}

/// Joint indices of the whole body and of each of [`PARTS`], from the profile's end effectors
/// and contact joints: a joint belongs to the legs, head or arms when it lies on the chain from
/// the branching joint (root or chest) to that end effector, or below the effector; joints on
/// the way from the root to a branching joint are the spine; the feet are the contact joints
/// and everything below them.
pub fn body_parts(spec: &SkeletonSpec) -> Result<BodyParts, RunError> {
    let skeleton = spec.skeleton()?;
    let [lf, rf, head, lh, rh] = spec.end_effectors()?;
    let contact = spec.profile.contact_indices(&skeleton).map_err(|e| RunError::Other(e.to_string()))?;
    let n = skeleton.len();
    let children = skeleton.children();
    let ancestors = |mut j: usize| {
        let mut out = vec![j];
        while let Some(p) = skeleton.parent(j) {
            out.push(p);
            j = p;
        }
        out
    };
    let below = |j: usize, of: usize| ancestors(j).contains(&of);
    // Chain of an effector: from it up to (not including) the nearest branching ancestor.
    let chain = |e: usize| {
        let mut out = vec![e];
        let mut j = e;
        while let Some(p) = skeleton.parent(j) {
            if children[p].len() > 1 || skeleton.parent(p).is_none() {
                break;
            }
            out.push(p);
            j = p;
        }
        out
    };
    let in_part = |j: usize, effectors: &[usize]| effectors.iter().any(|&e| chain(e).contains(&j) || below(j, e));
    let legs: Vec<usize> = (0..n).filter(|&j| in_part(j, &[lf, rf])).collect();
    let feet: Vec<usize> = (0..n).filter(|&j| contact.iter().any(|&c| j == c || below(j, c))).collect();
    let heads: Vec<usize> = (0..n).filter(|&j| in_part(j, &[head])).collect();
    let arms: Vec<usize> = (0..n).filter(|&j| in_part(j, &[lh, rh])).collect();
    let spine: Vec<usize> = (0..n).filter(|j| !legs.contains(j) && !heads.contains(j) && !arms.contains(j)).collect();
    // Contact order: right toe, left toe, left ankle, right ankle.
    Ok(BodyParts { joints: vec![(0..n).collect(), legs, feet, spine, arms, heads], ankles: [contact[2], contact[3]] })
}

/// Per-joint bone scale of the scaled copy: legs 1.10, arms 0.90, neck and head 1.05.
fn scale_of(name: &str) -> f64 {
    let n = name.to_ascii_lowercase();
    if n.contains("leg") || n.contains("foot") || n.contains("toe") {
        1.10
    } else if n.contains("arm") || n.contains("hand") {
        0.90
    } else if n.contains("neck") || n.contains("head") {
        1.05
    } else {
        1.0
    }
}

fn scaled_offsets(skeleton: &Skeleton) -> Vec<[f64; 3]> {
    skeleton
        .joints()
        .iter()
        .enumerate()
        .map(|(i, j)| if i == 0 { j.offset } else { j.offset * scale_of(&j.name) })
        .map(|o: Vec3| [o.x, o.y, o.z])
        .collect()
}

fn with_offsets(skeleton: &Skeleton, offsets: &[[f64; 3]]) -> Result<Skeleton, RunError> {
    let joints = skeleton
        .joints()
        .iter()
        .zip(offsets)
        .map(|(j, o)| ug_motion::Joint { offset: Vec3::from(*o), ..j.clone() })
        .collect();
    Skeleton::new(joints).map_err(|e| RunError::Other(e.to_string()))
}

struct Take {
    skeleton: usize,
    name: String,
    split: Split,
    motion: Vec<f32>,
}

/// Evaluates a run on the takes of `split` of a corpus (all takes when the split is empty or
/// None); the probe uses every take (see [`ProbeRow::basis`]).
pub fn evaluate(run: &RetargetRun, corpus: &Corpus, split: Option<Split>) -> Result<RetargetEval, RunError> {
    let mut takes = Vec::new();
    for t in &corpus.index.takes {
        let Some(k) = run.skeleton_index(&t.skeleton) else { continue };
        let mut d = corpus.load_take(t).map_err(|e| RunError::Other(e.to_string()))?;
        let c = run.skeletons[k].spec.channels();
        d.motion.truncate(d.motion.len() / c / 4 * 4 * c);
        if d.motion.is_empty() {
            continue;
        }
        takes.push(Take { skeleton: k, name: t.name.clone(), split: t.split, motion: d.motion });
    }
    let mut chosen: Vec<&Take> = takes.iter().filter(|t| split.is_none_or(|s| t.split == s)).collect();
    if chosen.is_empty() {
        chosen = takes.iter().collect();
    }
    let mut rows = error_rows(run, &chosen)?;
    rows.extend(scaled_copy_rows(run, &chosen)?);
    let probe = probe_rows(run, &takes);
    let agreement = agreement_rows(run, &chosen);
    Ok(RetargetEval { rows, probe, agreement })
}

/// Each of `l` channels' standard deviation over the frames of `latents` (each frames × `l`).
fn channel_sd(latents: &[&[f32]], l: usize) -> Vec<f64> {
    let (_, sd) = crate::diffusion::data::column_stats_raw(latents, l);
    sd.into_iter().map(|s| f64::from(s).max(1e-12)).collect()
}

/// Accumulates squared differences of latent frames in units of per-channel standard deviations.
#[derive(Default)]
struct SdDistance {
    sum: f64,
    count: f64,
}

impl SdDistance {
    /// Adds the frames both `a` and `b` (frames × `sd.len()`) have.
    fn add(&mut self, a: &[f32], b: &[f32], sd: &[f64]) {
        for (fa, fb) in a.chunks_exact(sd.len()).zip(b.chunks_exact(sd.len())) {
            for ((x, y), s) in fa.iter().zip(fb).zip(sd) {
                self.sum += ((f64::from(*x) - f64::from(*y)) / s).powi(2);
                self.count += 1.0;
            }
        }
    }

    fn rms(&self) -> f64 {
        (self.sum / self.count.max(1.0)).sqrt()
    }
}

fn agreement_rows(run: &RetargetRun, takes: &[&Take]) -> Vec<AgreementRow> {
    let l = run.latent_channels();
    let latents: Vec<Vec<f32>> = takes.iter().map(|t| run.encode(t.skeleton, &t.motion)).collect();
    let of = |k: usize| takes.iter().zip(&latents).filter(move |(t, _)| t.skeleton == k);
    let latents_of = |k: usize| -> Vec<&[f32]> { of(k).map(|(_, z)| z.as_slice()).collect() };
    let n = run.skeletons.len();
    let row = |kind: &str, a: usize, b: usize, sd: &[f64], compared: Vec<(&[f32], Vec<f32>)>| {
        let mut d = SdDistance::default();
        compared.iter().for_each(|(x, y)| d.add(x, y, sd));
        (!compared.is_empty()).then(|| AgreementRow {
            kind: kind.into(),
            source: run.skeletons[a].spec.name.clone(),
            target: run.skeletons[b].spec.name.clone(),
            takes: compared.len(),
            rms_sd: d.rms(),
        })
    };
    let mut rows = Vec::new();
    for a in 0..n {
        for b in a + 1..n {
            let pooled = channel_sd(&[latents_of(a), latents_of(b)].concat(), l);
            let paired = of(a)
                .filter_map(|(ta, za)| {
                    of(b).find(|(tb, _)| tb.name == ta.name).map(|(_, zb)| (za.as_slice(), zb.clone()))
                })
                .collect();
            rows.extend(row("paired", a, b, &pooled, paired));
        }
    }
    for a in 0..n {
        let sd = channel_sd(&latents_of(a), l);
        for b in 0..n {
            let cycled = of(a).map(|(_, z)| (z.as_slice(), run.encode(b, &run.decode(b, z, None)))).collect();
            rows.extend(row("cycle", a, b, &sd, cycled));
        }
    }
    rows
}

fn error_rows(run: &RetargetRun, takes: &[&Take]) -> Result<Vec<EvalRow>, RunError> {
    let skeletons: Vec<Skeleton> = run.skeletons.iter().map(|s| s.spec.skeleton()).collect::<Result<_, _>>()?;
    let mut rows = Vec::new();
    for (a, sa) in run.skeletons.iter().enumerate() {
        for (b, sb) in run.skeletons.iter().enumerate() {
            let pairs: Vec<(&Take, &Take)> = takes
                .iter()
                .filter(|t| t.skeleton == a)
                .filter_map(|ta| takes.iter().find(|t| t.skeleton == b && t.name == ta.name).map(|tb| (*ta, *tb)))
                .collect();
            if pairs.is_empty() {
                continue;
            }
            let (hb, skb) = (sb.spec.height, &skeletons[b]);
            let parts = body_parts(&sb.spec)?;
            let (mut net, mut classical) = (ErrorSum::default(), ErrorSum::default());
            let options = RetargetOptions { root_scale: hb / sa.spec.height, rotation_orders: None };
            for (ta, tb) in &pairs {
                net.add(&run.retarget(a, b, &ta.motion), &tb.motion, skb, &parts);
                if a != b {
                    let source = motion_from_edges(&ta.motion, &skeletons[a], 1.0 / 30.0)
                        .map_err(|e| RunError::Other(e.to_string()))?;
                    let moved = retarget_classic(&source, skb, &options).map_err(|e| RunError::Other(e.to_string()))?;
                    classical.add(&edge_frames(&moved), &tb.motion, skb, &parts);
                }
            }
            let network_parts = net.result(hb);
            let classical_parts = (a != b).then(|| classical.result(hb));
            rows.push(EvalRow {
                kind: if a == b { "reconstruction" } else { "cross" }.into(),
                source: sa.spec.name.clone(),
                target: sb.spec.name.clone(),
                takes: pairs.len(),
                network: network_parts.all,
                network_parts,
                classical: classical_parts.as_ref().map(|p| p.all),
                classical_parts,
                feet_apart: net.feet_apart(),
            });
        }
    }
    Ok(rows)
}

fn scaled_copy_rows(run: &RetargetRun, takes: &[&Take]) -> Result<Vec<EvalRow>, RunError> {
    let mut rows = Vec::new();
    for (k, s) in run.skeletons.iter().enumerate() {
        let mine: Vec<&&Take> = takes.iter().filter(|t| t.skeleton == k).collect();
        if mine.is_empty() {
            continue;
        }
        let skel = s.spec.skeleton()?;
        let h = s.spec.height;
        let offsets = scaled_offsets(&skel);
        let copy = with_offsets(&skel, &offsets)?;
        let h2 = s.spec.profile.height(&copy).map_err(|e| RunError::Other(e.to_string()))?;
        let parts = body_parts(&s.spec)?;
        let mut err = ErrorSum::default();
        let c = s.spec.channels();
        for t in &mine {
            let mut truth = t.motion.clone();
            for frame in truth.chunks_exact_mut(c) {
                for v in &mut frame[c - 3..] {
                    *v = (f64::from(*v) * h2 / h) as f32;
                }
            }
            let net = run.decode(k, &run.encode(k, &t.motion), Some(&offsets));
            err.add(&net, &truth, &copy, &parts);
        }
        let network_parts = err.result(h2);
        rows.push(EvalRow {
            kind: "scaled copy".into(),
            source: s.spec.name.clone(),
            target: format!("{} ×(1.1 legs, 0.9 arms)", s.spec.name),
            takes: mine.len(),
            network: network_parts.all,
            network_parts,
            classical: Some(0.0),
            classical_parts: Some(PartErrors::default()),
            feet_apart: err.feet_apart(),
        });
    }
    Ok(rows)
}

/// At most this many latent frames per skeleton and side go into the probe.
const PROBE_FRAMES: usize = 3000;

/// Evenly spaced latent frames (rows of `latent` values) of a set of takes, at most `limit`.
fn latent_frames(run: &RetargetRun, takes: &[&Take], limit: usize) -> Vec<Vec<f32>> {
    let l = run.latent_channels();
    let all: Vec<Vec<f32>> = takes
        .iter()
        .flat_map(|t| run.encode(t.skeleton, &t.motion).chunks_exact(l).map(<[f32]>::to_vec).collect::<Vec<_>>())
        .collect();
    let step = all.len().div_ceil(limit.max(1)).max(1);
    all.into_iter().step_by(step).collect()
}

/// Names of the takes present on every one of `n` skeletons, sorted.
fn paired_names(takes: &[Take], n: usize) -> Vec<String> {
    let mut names: Vec<String> = takes.iter().filter(|t| t.skeleton == 0).map(|t| t.name.clone()).collect();
    names.sort();
    names.dedup();
    names.retain(|name| (1..n).all(|k| takes.iter().any(|t| t.skeleton == k && &t.name == name)));
    names
}

/// Per skeleton, the latent frames of the takes `keep` accepts.
fn frames_by_skeleton(run: &RetargetRun, takes: &[Take], keep: &dyn Fn(&Take) -> bool) -> Vec<Vec<Vec<f32>>> {
    (0..run.skeletons.len())
        .map(|k| {
            let mine: Vec<&Take> = takes.iter().filter(|t| t.skeleton == k && keep(t)).collect();
            latent_frames(run, &mine, PROBE_FRAMES)
        })
        .collect()
}

/// The same number of frames from each skeleton, evenly spaced, restricted to `range`.
fn balanced(sets: &[Vec<Vec<f32>>], per: usize, range: &std::ops::Range<usize>) -> Vec<(usize, Vec<f64>)> {
    let mut out = Vec::new();
    for (k, rows) in sets.iter().enumerate() {
        let step = rows.len() as f64 / per as f64;
        for i in 0..per {
            let r = &rows[(i as f64 * step) as usize];
            out.push((k, r[range.clone()].iter().map(|&v| f64::from(v)).collect()));
        }
    }
    out
}

/// The probe's folds: `(fit, score)` frame sets per skeleton, and the basis they stand on.
///
/// With two or more takes paired on every skeleton (the same performance on each), the probe
/// fits on half of the paired takes and scores the other half, both ways: the skeletons' frames
/// then show the same motion, so only the skeleton can tell them apart. Otherwise it fits on the
/// training split and scores the other splits, where the datasets' own differences (a
/// single-style dataset beside a many-style one) add to what the skeleton shows.
type Folds = Vec<(Vec<Vec<Vec<f32>>>, Vec<Vec<Vec<f32>>>)>;

fn probe_folds(run: &RetargetRun, takes: &[Take]) -> (Folds, &'static str) {
    let n = run.skeletons.len();
    let paired = paired_names(takes, n);
    if paired.len() >= 2 {
        let half = |fold: usize| {
            let names: Vec<&String> = paired.iter().skip(fold).step_by(2).collect();
            frames_by_skeleton(run, takes, &|t: &Take| names.contains(&&t.name))
        };
        let (a, b) = (half(0), half(1));
        return (vec![(a.clone(), b.clone()), (b, a)], "paired held-out takes, two folds by take");
    }
    let train = frames_by_skeleton(run, takes, &|t: &Take| t.split == Split::Train);
    let test = frames_by_skeleton(run, takes, &|t: &Take| t.split != Split::Train);
    (vec![(train, test)], "training split, scored on the other splits")
}

fn probe_rows(run: &RetargetRun, takes: &[Take]) -> Vec<ProbeRow> {
    let n = run.skeletons.len();
    if n < 2 {
        return Vec::new();
    }
    let (folds, basis) = probe_folds(run, takes);
    let smallest = |sets: &[Vec<Vec<f32>>]| sets.iter().map(Vec::len).min().unwrap_or(0);
    let per_train = folds.iter().map(|(f, _)| smallest(f)).min().unwrap_or(0);
    let per_test = folds.iter().map(|(_, s)| smallest(s)).min().unwrap_or(0);
    if per_train < 8 || per_test < 4 {
        return Vec::new();
    }
    let l = run.latent_channels();
    let c = l / 7;
    let sets = [("all", 0..l), ("lower", 0..2 * c), ("upper", 2 * c..6 * c), ("root", 6 * c..l)];
    sets.into_iter()
        .map(|(name, range)| {
            let accuracy = folds
                .iter()
                .map(|(fit, score)| {
                    probe_accuracy(&balanced(fit, per_train, &range), &balanced(score, per_test, &range), n)
                })
                .sum::<f64>()
                / folds.len() as f64;
            ProbeRow {
                channels: name.into(),
                basis: basis.into(),
                train_frames: per_train,
                test_frames: per_test,
                accuracy,
            }
        })
        .collect()
}

/// Fits one-against-the-rest logistic regressions on `train` (label, features) and returns the
/// accuracy of the arg-max on `test`.
pub fn probe_accuracy(train: &[(usize, Vec<f64>)], test: &[(usize, Vec<f64>)], classes: usize) -> f64 {
    let d = train.first().map_or(0, |(_, x)| x.len());
    let m = train.len() as f64;
    let mean: Vec<f64> = (0..d).map(|j| train.iter().map(|(_, x)| x[j]).sum::<f64>() / m).collect();
    let std: Vec<f64> = (0..d)
        .map(|j| (train.iter().map(|(_, x)| (x[j] - mean[j]).powi(2)).sum::<f64>() / m).sqrt().max(1e-12))
        .collect();
    let features = |x: &[f64]| {
        let mut v: Vec<f64> = x.iter().zip(&mean).zip(&std).map(|((x, m), s)| (x - m) / s).collect();
        v.push(1.0);
        DVector::from_vec(v)
    };
    let xs: Vec<DVector<f64>> = train.iter().map(|(_, x)| features(x)).collect();
    let models: Vec<DVector<f64>> = (0..classes)
        .map(|class| {
            let ys: Vec<f64> = train.iter().map(|(k, _)| f64::from(u8::from(*k == class))).collect();
            fit_logistic(&xs, &ys, 1e-2)
        })
        .collect();
    let correct = test
        .iter()
        .filter(|(k, x)| {
            let f = features(x);
            let scores: Vec<f64> = models.iter().map(|w| w.dot(&f)).collect();
            let best = (0..classes).max_by(|&a, &b| scores[a].total_cmp(&scores[b])).unwrap_or(0);
            best == *k
        })
        .count();
    correct as f64 / test.len().max(1) as f64
}

/// Ridge-regularised logistic regression by Newton's method (the bias, the last feature, is not
/// penalised).
fn fit_logistic(xs: &[DVector<f64>], ys: &[f64], ridge: f64) -> DVector<f64> {
    let d = xs.first().map_or(0, DVector::len);
    let mut w = DVector::zeros(d);
    let m = xs.len() as f64;
    for _ in 0..25 {
        let mut grad = DVector::zeros(d);
        let mut hess = DMatrix::zeros(d, d);
        for (x, y) in xs.iter().zip(ys) {
            let p = 1.0 / (1.0 + (-w.dot(x)).exp());
            grad += x * ((p - y) / m);
            hess.ger(p * (1.0 - p) / m, x, x, 1.0);
        }
        for j in 0..d.saturating_sub(1) {
            grad[j] += ridge * w[j];
            hess[(j, j)] += ridge;
        }
        hess[(d - 1, d - 1)] += 1e-9;
        let Some(step) = hess.lu().solve(&grad) else { break };
        w -= &step;
        if step.norm() < 1e-8 {
            break;
        }
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    fn gaussian(rng: &mut rand_chacha::ChaCha8Rng, shift: f64, n: usize, label: usize) -> Vec<(usize, Vec<f64>)> {
        (0..n)
            .map(|_| {
                let x: Vec<f64> = (0..6)
                    .map(|k| {
                        let (u, v): (f64, f64) = (rng.random::<f64>().max(1e-12), rng.random());
                        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos() + if k == 0 { shift } else { 0.0 }
                    })
                    .collect();
                (label, x)
            })
            .collect()
    }

    /// Two unit Gaussians whose means differ by d along one axis: the best linear rule's
    /// accuracy is Φ(d/2), 0.5 for d = 0, 0.841 for d = 2 and 0.9987 for d = 6.
    #[test]
    fn probe_accuracy_matches_the_bayes_rate_of_two_gaussians() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for (d, expected) in [(0.0, 0.5), (2.0, 0.841), (6.0, 0.9987)] {
            let mut train = gaussian(&mut rng, 0.0, 1500, 0);
            train.extend(gaussian(&mut rng, d, 1500, 1));
            let mut test = gaussian(&mut rng, 0.0, 1500, 0);
            test.extend(gaussian(&mut rng, d, 1500, 1));
            let a = probe_accuracy(&train, &test, 2);
            assert!((a - expected).abs() < 0.03, "shift {d}: accuracy {a}, expected {expected}");
        }
    }

    #[test]
    fn latent_agreement_counts_standard_deviations() {
        // Two channels over 4 frames: sd 1 (values ±1) and sd 10 (±10).
        let a: Vec<f32> = vec![1.0, 10.0, -1.0, -10.0, 1.0, 10.0, -1.0, -10.0];
        let sd = channel_sd(&[a.as_slice()], 2);
        assert!((sd[0] - 1.0).abs() < 1e-12 && (sd[1] - 10.0).abs() < 1e-12, "{sd:?}");
        let mut same = SdDistance::default();
        same.add(&a, &a, &sd);
        assert_eq!(same.rms(), 0.0);
        // Each channel off by one of its standard deviations in every frame → 1; the longer
        // input's extra frame is left out.
        let b: Vec<f32> = a.iter().enumerate().map(|(i, v)| v + if i % 2 == 0 { 1.0 } else { -10.0 }).collect();
        let mut off = SdDistance::default();
        off.add(&a, &[b.as_slice(), &[5.0, 5.0]].concat(), &sd);
        assert!((off.rms() - 1.0).abs() < 1e-12, "{}", off.rms());
    }

    #[test]
    fn paired_names_are_those_on_every_skeleton() {
        let take =
            |skeleton: usize, name: &str| Take { skeleton, name: name.into(), split: Split::Test, motion: vec![] };
        let takes = [take(0, "b"), take(0, "a"), take(1, "a"), take(0, "c"), take(1, "b"), take(1, "d"), take(2, "a")];
        assert_eq!(paired_names(&takes[..6], 2), vec!["a".to_string(), "b".to_string()]);
        assert_eq!(paired_names(&takes, 3), vec!["a".to_string()]);
    }

    #[test]
    fn body_parts_cover_the_trinity_skeleton() {
        let profile = ug_motion::ProfileSet::builtin().get("trinity").cloned().unwrap();
        let skeleton = profile.rest_skeleton().unwrap();
        let spec = SkeletonSpec {
            name: "trinity".into(),
            parents: skeleton.parent_array(),
            offsets: skeleton.joints().iter().map(|j| [j.offset.x, j.offset.y, j.offset.z]).collect(),
            height: profile.height(&skeleton).unwrap(),
            profile,
        };
        let parts = body_parts(&spec).unwrap().joints;
        let name = |j: usize| skeleton.joints()[j].name.clone();
        let names = |k: usize| parts[k].iter().map(|&j| name(j)).collect::<Vec<_>>();
        assert_eq!(parts[0].len(), skeleton.len());
        assert!(names(1).contains(&"LeftUpLeg".to_string()) && names(1).contains(&"RightToeBase".to_string()));
        assert!(names(2).contains(&"LeftFoot".to_string()) && !names(2).contains(&"LeftLeg".to_string()));
        assert!(names(3).contains(&"Hips".to_string()) && names(3).contains(&"Spine3".to_string()));
        assert!(names(4).contains(&"LeftShoulder".to_string()) && names(4).contains(&"RightHand".to_string()));
        assert!(names(5).contains(&"Head".to_string()) && names(5).contains(&"Neck".to_string()));
        // Legs, spine, arms and head partition the skeleton.
        let mut all: Vec<usize> = [1, 3, 4, 5].iter().flat_map(|&k| parts[k].clone()).collect();
        all.sort_unstable();
        assert_eq!(all, (0..skeleton.len()).collect::<Vec<_>>());
    }
}
