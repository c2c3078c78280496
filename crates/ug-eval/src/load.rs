//! Getting joint positions to evaluate: from BVH files (forward kinematics at 30 fps), from a
//! prepared corpus's takes, and pairing prediction and ground-truth folders by file stem.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use ug_data::{Corpus, Split};
use ug_motion::{Motion, ReadOptions, read_bvh};

use crate::Positions;

/// The rate every metric assumes.
pub const FPS: f64 = 30.0;

/// World joint positions of every frame of a motion.
pub fn positions_of_motion(m: &Motion) -> Positions {
    let fk = m.fk();
    let names = m.skeleton().joints().iter().map(|j| j.name.clone()).collect();
    let mut data = Vec::with_capacity(fk.frames() * fk.joints() * 3);
    for t in 0..fk.frames() {
        for p in fk.frame_positions(t) {
            data.extend([p.x, p.y, p.z]);
        }
    }
    Positions::new(m.fps(), names, data)
}

/// Reads a BVH file and returns its joint positions at 30 fps (resampled if needed).
pub fn read_positions(path: &Path) -> Result<Positions, crate::EvalError> {
    let file = read_bvh(path, &ReadOptions::default()).map_err(|e| crate::EvalError::Input(e.to_string()))?;
    let mut m = file.motion;
    if (m.fps() - FPS).abs() > 1e-6 {
        m = ug_motion::ops::resample(&m, FPS)
            .map_err(|e| crate::EvalError::Input(format!("{}: {e}", path.display())))?;
    }
    if m.frames() < 4 {
        return Err(crate::EvalError::Input(format!(
            "{}: {} frames; the metrics need at least 4",
            path.display(),
            m.frames()
        )));
    }
    Ok(positions_of_motion(&m))
}

/// A BVH file's joint positions at 30 fps read part by part ([`ug_motion::BvhReader`]'s blocks,
/// resampled part by part where the file has another rate), for evaluating a take of any
/// length in bounded memory. Read whole, it gives [`read_positions`]'s positions.
pub struct PositionReader {
    path: PathBuf,
    reader: ug_motion::BvhReader,
    empty: Motion,
}

impl PositionReader {
    /// Opens `path` and reads its header.
    pub fn open(path: &Path) -> Result<PositionReader, crate::EvalError> {
        let input = |e: ug_motion::BvhError| crate::EvalError::Input(e.to_string());
        let reader = ug_motion::BvhReader::open(path, &ReadOptions::default()).map_err(input)?;
        let empty = reader.empty_motion().map_err(input)?;
        Ok(PositionReader { path: path.to_path_buf(), reader, empty })
    }

    /// The joint names, in the file's order.
    pub fn names(&self) -> Vec<String> {
        self.empty.skeleton().joints().iter().map(|j| j.name.clone()).collect()
    }

    /// The duration the header declares, in seconds.
    pub fn seconds(&self) -> f64 {
        self.reader.declared_frames() as f64 * self.reader.frame_time()
    }

    /// The positions from where the last read ended up to `until_s` seconds into the file (to
    /// its end with `None`), at 30 fps.
    pub fn read_until(&mut self, until_s: Option<f64>) -> Result<Positions, crate::EvalError> {
        let input = |e: ug_motion::BvhError| crate::EvalError::Input(e.to_string());
        let ft = self.reader.frame_time();
        let end = until_s.map_or(usize::MAX, |t| (t / ft).round() as usize);
        let mut m = self.empty.clone();
        while self.reader.frames_read() < end {
            let want = (end - self.reader.frames_read()).min(1024);
            let Some(block) = self.reader.next_block(want).map_err(input)? else { break };
            m.append(&block).map_err(|e| crate::EvalError::Input(format!("{}: {e}", self.path.display())))?;
        }
        if (m.fps() - FPS).abs() > 1e-6 && m.frames() > 0 {
            m = ug_motion::ops::resample(&m, FPS)
                .map_err(|e| crate::EvalError::Input(format!("{}: {e}", self.path.display())))?;
        }
        Ok(positions_of_motion(&m))
    }
}

pub use ug_data::representation::Layout;

/// The skeleton of a corpus's skeleton entry.
pub fn corpus_skeleton(corpus: &Corpus, skeleton: &str) -> Result<ug_motion::Skeleton, crate::EvalError> {
    let specs = ug_models::retarget::corpus_specs(corpus);
    let spec = specs.iter().find(|s| s.name == skeleton).ok_or_else(|| {
        let names: Vec<&str> = specs.iter().map(|s| s.name.as_str()).collect();
        crate::EvalError::Input(format!("the corpus has no skeleton '{skeleton}' (it has {})", names.join(", ")))
    })?;
    spec.skeleton().map_err(|e| crate::EvalError::Input(e.to_string()))
}

/// The motion of `frames × channels` per-edge representation rows on `skeleton` at 30 fps, in
/// `layout`.
pub fn edge_motion(
    rows: &[f32],
    skeleton: &ug_motion::Skeleton,
    layout: Layout,
) -> Result<ug_motion::Motion, crate::EvalError> {
    ug_data::representation::edge_motion(rows, skeleton, layout).map_err(|e| crate::EvalError::Input(e.to_string()))
}

/// The positions of `frames × channels` per-edge representation rows on `skeleton` at 30 fps.
pub fn edge_positions(
    rows: &[f32],
    skeleton: &ug_motion::Skeleton,
    layout: Layout,
) -> Result<Positions, crate::EvalError> {
    Ok(positions_of_motion(&edge_motion(rows, skeleton, layout)?))
}

/// The positions of a corpus's takes of one skeleton (optionally one split), with their names.
pub fn corpus_positions(
    corpus: &Corpus,
    skeleton: &str,
    split: Option<Split>,
    layout: Layout,
) -> Result<Vec<(String, Positions)>, crate::EvalError> {
    let sk = corpus_skeleton(corpus, skeleton)?;
    let mut out = Vec::new();
    for take in corpus.index.takes.iter().filter(|t| t.skeleton == skeleton && split.is_none_or(|s| t.split == s)) {
        let data = corpus.load_take(take).map_err(|e| crate::EvalError::Input(e.to_string()))?;
        let p = edge_positions(&data.motion, &sk, layout)
            .map_err(|e| crate::EvalError::Input(format!("take '{}': {e}", take.name)))?;
        out.push((take.name.clone(), p));
    }
    Ok(out)
}

/// Files of a folder with one of the extensions, by stem.
pub fn files_by_stem(dir: &Path, extension: &str) -> Result<BTreeMap<String, PathBuf>, crate::EvalError> {
    let entries = std::fs::read_dir(dir).map_err(|e| crate::EvalError::Input(format!("{}: {e}", dir.display())))?;
    let mut out = BTreeMap::new();
    for e in entries.filter_map(Result::ok) {
        let p = e.path();
        if p.is_file() && p.extension().is_some_and(|x| x.eq_ignore_ascii_case(extension)) {
            let stem = p.file_stem().unwrap_or_default().to_string_lossy().into_owned();
            out.insert(stem, p);
        }
    }
    Ok(out)
}

/// Prediction and ground-truth files paired by stem.
#[derive(Clone, Debug, Default)]
pub struct Pairing {
    /// (stem, prediction, ground truth), sorted by stem.
    pub pairs: Vec<(String, PathBuf, PathBuf)>,
    /// Stems only in the prediction folder.
    pub only_pred: Vec<String>,
    /// Stems only in the ground-truth folder.
    pub only_gt: Vec<String>,
}

/// Pairs the BVH files of two folders by file stem.
pub fn pair_by_stem(pred: &Path, gt: &Path) -> Result<Pairing, crate::EvalError> {
    let (p, g) = (files_by_stem(pred, "bvh")?, files_by_stem(gt, "bvh")?);
    let mut out = Pairing::default();
    for (stem, path) in &p {
        match g.get(stem) {
            Some(gpath) => out.pairs.push((stem.clone(), path.clone(), gpath.clone())),
            None => out.only_pred.push(stem.clone()),
        }
    }
    out.only_gt = g.keys().filter(|s| !p.contains_key(*s)).cloned().collect();
    Ok(out)
}

/// The joints two sequences are compared on: all of them when the names agree; otherwise the
/// ground truth's joints that the prediction also has (by name, namespace and case ignored), in
/// the ground truth's order. Returns the index lists into each, or an error when fewer than half
/// of the ground truth's joints are shared.
pub fn common_joints(pred: &[String], gt: &[String]) -> Result<(Vec<usize>, Vec<usize>), crate::EvalError> {
    let base = |s: &str| ug_motion::skeleton::base_name(s).to_ascii_lowercase();
    if pred.len() == gt.len() && pred.iter().zip(gt).all(|(a, b)| base(a) == base(b)) {
        return Ok(((0..pred.len()).collect(), (0..gt.len()).collect()));
    }
    let mut pi = Vec::new();
    let mut gi = Vec::new();
    for (g, name) in gt.iter().enumerate() {
        if let Some(p) = pred.iter().position(|n| base(n) == base(name)) {
            pi.push(p);
            gi.push(g);
        }
    }
    if gi.len() * 2 < gt.len() {
        return Err(crate::EvalError::Input(format!(
            "the prediction shares only {} of the ground truth's {} joints by name; evaluate motions of the same skeleton and layout",
            gi.len(),
            gt.len()
        )));
    }
    Ok((pi, gi))
}

/// The positions of the listed joints only.
pub fn select_joints(p: &Positions, joints: &[usize]) -> Positions {
    let names = joints.iter().map(|&j| p.names[j].clone()).collect();
    let mut data = Vec::with_capacity(p.frames() * joints.len() * 3);
    for t in 0..p.frames() {
        for &j in joints {
            data.extend(p.at(t, j));
        }
    }
    Positions::new(p.fps, names, data)
}
