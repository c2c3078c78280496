//! Retargeting error: the height-normalised mean squared joint-position error,
//! mean over frames and joints of ‖P − P̂‖² / h², with world positions in centimetres.
//!
//! - **Reconstruction** (A → A): each take encoded and decoded on its own skeleton.
//! - **Scaled copy** (A → A′): A′ is A with longer legs (×1.10), shorter arms (×0.90) and a
//!   longer neck (×1.05). The true motion on A′ is A's joint rotations on A′'s bones with the root
//!   translation scaled by the height ratio (what the classical method computes, exactly, for
//!   same-named joints with unchanged bone directions). The network decodes A's latent with A′'s
//!   offsets.
//! - **Paired takes** (A → B): takes with the same name on two skeletons are the same
//!   performance, so B's take is the ground truth of retargeting A's take to B.
//!
//! The classical name-mapping baseline is measured on the same pairs (on scaled copies it is the
//! ground truth itself, error 0).

use serde::Serialize;
use ug_data::representation::{channels, edge_frames, motion_from_edges, positions_from_edges};
use ug_data::{Corpus, Split};
use ug_motion::ops::{RetargetOptions, retarget_classic};
use ug_motion::{Skeleton, Vec3};

use super::RetargetRun;

/// One row of the evaluation table.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EvalRow {
    /// "reconstruction", "scaled copy" or "paired takes".
    pub kind: String,
    /// Source skeleton.
    pub source: String,
    /// Target skeleton.
    pub target: String,
    /// Takes evaluated.
    pub takes: usize,
    /// Error of the network.
    pub network: f64,
    /// Error of the classical baseline, where it applies.
    pub classical: Option<f64>,
}

/// Mean of ‖a − b‖² / h² over frames and joints of two `frames × channels` motions.
fn position_error(a: &[f32], b: &[f32], skeleton_a: &Skeleton, skeleton_b: &Skeleton, height: f64) -> f64 {
    let c = channels(skeleton_a.len());
    let frames = (a.len() / c).min(b.len() / c);
    let mut total = 0.0;
    for f in 0..frames {
        let pa = positions_from_edges(&a[f * c..(f + 1) * c], skeleton_a);
        let pb = positions_from_edges(&b[f * c..(f + 1) * c], skeleton_b);
        total += pa.iter().zip(&pb).map(|(x, y)| (x - y).norm_squared()).sum::<f64>() / pa.len() as f64;
    }
    total / frames.max(1) as f64 / (height * height)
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

fn with_offsets(skeleton: &Skeleton, offsets: &[[f64; 3]]) -> Result<Skeleton, String> {
    let joints = skeleton
        .joints()
        .iter()
        .zip(offsets)
        .map(|(j, o)| ug_motion::Joint { offset: Vec3::from(*o), ..j.clone() })
        .collect();
    Skeleton::new(joints).map_err(|e| e.to_string())
}

/// Evaluates a run on the takes of `split` of a corpus (all takes when the split is empty).
pub fn evaluate(run: &RetargetRun, corpus: &Corpus, split: Option<Split>) -> Result<Vec<EvalRow>, String> {
    let mut takes: Vec<_> = corpus.index.takes.iter().filter(|t| split.is_none_or(|s| t.split == s)).collect();
    if takes.is_empty() {
        takes = corpus.index.takes.iter().collect();
    }
    let mut data = Vec::new();
    for t in &takes {
        let Some(k) = run.skeleton_index(&t.skeleton) else { continue };
        let mut d = corpus.load_take(t).map_err(|e| e.to_string())?;
        let c = run.skeletons[k].spec.channels();
        d.motion.truncate(d.motion.len() / c / 4 * 4 * c);
        data.push((k, t.name.clone(), d.motion));
    }
    let skeletons: Vec<Skeleton> = run.skeletons.iter().map(|s| s.spec.skeleton()).collect::<Result<_, _>>()?;
    let mut rows = Vec::new();
    for (k, s) in run.skeletons.iter().enumerate() {
        let mine: Vec<&(usize, String, Vec<f32>)> = data.iter().filter(|(j, _, _)| *j == k).collect();
        if mine.is_empty() {
            continue;
        }
        let skel = &skeletons[k];
        let h = s.spec.height;
        let rec: f64 =
            mine.iter().map(|(_, _, m)| position_error(m, &run.retarget(k, k, m), skel, skel, h)).sum::<f64>()
                / mine.len() as f64;
        rows.push(EvalRow {
            kind: "reconstruction".into(),
            source: s.spec.name.clone(),
            target: s.spec.name.clone(),
            takes: mine.len(),
            network: rec,
            classical: None,
        });
        // Scaled copy.
        let offsets = scaled_offsets(skel);
        let copy = with_offsets(skel, &offsets)?;
        let h2 = s.spec.profile.height(&copy).map_err(|e| e.to_string())?;
        let mut err = 0.0;
        for (_, _, m) in &mine {
            let c = s.spec.channels();
            let mut truth = m.clone();
            for frame in truth.chunks_exact_mut(c) {
                for v in &mut frame[c - 3..] {
                    *v = (f64::from(*v) * h2 / h) as f32;
                }
            }
            let net = run.decode(k, &run.encode(k, m), Some(&offsets));
            err += position_error(&net, &truth, &copy, &copy, h2);
        }
        rows.push(EvalRow {
            kind: "scaled copy".into(),
            source: s.spec.name.clone(),
            target: format!("{} ×(1.1 legs, 0.9 arms)", s.spec.name),
            takes: mine.len(),
            network: err / mine.len() as f64,
            classical: Some(0.0),
        });
    }
    // Paired takes across skeletons.
    for (a, sa) in run.skeletons.iter().enumerate() {
        for (b, sb) in run.skeletons.iter().enumerate() {
            if a == b {
                continue;
            }
            let pairs: Vec<(&Vec<f32>, &Vec<f32>)> = data
                .iter()
                .filter(|(k, _, _)| *k == a)
                .filter_map(|(_, name, ma)| {
                    data.iter().find(|(k, n, _)| *k == b && n == name).map(|(_, _, mb)| (ma, mb))
                })
                .collect();
            if pairs.is_empty() {
                continue;
            }
            let (hb, skb) = (sb.spec.height, &skeletons[b]);
            let mut net = 0.0;
            let mut classical = 0.0;
            let options = RetargetOptions { root_scale: hb / sa.spec.height, rotation_orders: None };
            for (ma, mb) in &pairs {
                net += position_error(&run.retarget(a, b, ma), mb, skb, skb, hb);
                let source = motion_from_edges(ma, &skeletons[a], 1.0 / 30.0).map_err(|e| e.to_string())?;
                let moved = retarget_classic(&source, skb, &options).map_err(|e| e.to_string())?;
                classical += position_error(&edge_frames(&moved), mb, skb, skb, hb);
            }
            let n = pairs.len() as f64;
            rows.push(EvalRow {
                kind: "paired takes".into(),
                source: sa.spec.name.clone(),
                target: sb.spec.name.clone(),
                takes: pairs.len(),
                network: net / n,
                classical: Some(classical / n),
            });
        }
    }
    Ok(rows)
}
