//! A prepared corpus on disk.
//!
//! ```text
//! CORPUS/
//!   corpus.json                 the index: skeletons, takes, splits, skipped files
//!   shards/<hash>.safetensors   one take each (named by the content hash of its inputs)
//!   stats/<skeleton>.safetensors  normalisation statistics of the retargeting input
//! ```
//!
//! A take's shard holds, as f32 tensors: `motion` (T × C, the per-edge representation at
//! 30 fps, T a multiple of 4), `contact` (T × 27), `audio` (N, 16 kHz mono, starting with the
//! motion), `fbank96` (F × 96 at 50 Hz) and `offsets` (J × 3, the unified rest offsets).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};
use ug_motion::Profile;

use crate::split::Split;

/// File name of the index.
pub const INDEX_FILE: &str = "corpus.json";
/// Version of the on-disk layout.
pub const FORMAT_VERSION: u32 = 1;

/// Why a corpus could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum CorpusError {
    /// A file could not be read or written.
    #[error("{path}: {source}", path = path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A file's content is not what the corpus format says.
    #[error("{path}: {message}", path = path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

/// The audio feature stored with every take.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeatureInfo {
    /// Name of the featuriser.
    pub name: String,
    /// Dimensions per frame.
    pub dims: usize,
    /// Frames per second.
    pub rate_hz: f64,
    /// Frame length in samples.
    pub frame: usize,
    /// Hop in samples.
    pub hop: usize,
}

/// One skeleton standard in the corpus.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SkeletonEntry {
    /// The profile's name.
    pub name: String,
    /// The profile the takes were prepared with.
    pub profile: Profile,
    /// Parent of each kept joint (−1 for the root).
    pub parents: Vec<i64>,
    /// Unified rest offsets (cm) of the first take, in joint order (SPEC U6 "std skeleton").
    pub offsets: Vec<[f64; 3]>,
    /// Edges (joints − 1).
    pub edges: usize,
    /// Channels of the per-edge representation.
    pub channels: usize,
    /// Skeleton height h (cm).
    pub height_cm: f64,
    /// Takes of this skeleton.
    pub takes: usize,
    /// Their total duration in minutes.
    pub minutes: f64,
    /// The statistics file, relative to the corpus folder.
    pub stats: String,
}

/// One prepared take.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TakeEntry {
    /// File stem shared by the BVH and the WAV.
    pub name: String,
    /// Skeleton profile name.
    pub skeleton: String,
    /// Style label from the file name.
    pub style_label: String,
    /// One-hot style index (SPEC §2.10 order).
    pub style: usize,
    /// Train, validation or test.
    pub split: Split,
    /// Motion frames at 30 fps (a multiple of 4).
    pub frames: usize,
    /// Duration in seconds (frames / 30).
    pub duration_s: f64,
    /// Audio samples at 16 kHz.
    pub audio_samples: usize,
    /// FBANK96 frames at 50 Hz.
    pub feature_frames: usize,
    /// Seconds cut from the longer of motion and audio to make them match.
    pub trimmed_s: f64,
    /// The shard, relative to the corpus folder.
    pub shard: String,
    /// SHA-256 of the inputs (BVH, WAV, profile, preparation version).
    pub hash: String,
    /// The BVH file it came from.
    pub bvh: String,
    /// The WAV file it came from.
    pub wav: String,
    /// For a take longer than the preparation's part length: which part of it this is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub part: Option<Part>,
}

/// Where a part of a long take lies in it (`prepare` cuts takes longer than its part length
/// into consecutive parts, each a take of the corpus).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Part {
    /// The file stem of the whole take (every part of it is in the same split).
    pub take: String,
    /// 1-based part number.
    pub index: usize,
    /// Parts of the take.
    pub of: usize,
    /// Seconds into the take where the part starts.
    pub start_s: f64,
}

/// A file that was not prepared, and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SkippedEntry {
    /// The file.
    pub path: String,
    /// Why.
    pub reason: String,
}

/// `corpus.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CorpusIndex {
    /// Layout version.
    pub format: u32,
    /// Motion frames per second.
    pub motion_fps: f64,
    /// Audio samples per second.
    pub sample_rate: u32,
    /// The stored audio feature.
    pub audio_features: FeatureInfo,
    /// Skeletons, by name.
    pub skeletons: Vec<SkeletonEntry>,
    /// Takes, by skeleton then name.
    pub takes: Vec<TakeEntry>,
    /// Files left out.
    pub skipped: Vec<SkippedEntry>,
    /// The rest-pose unification of its motion (SPEC §2.4; `paper` in corpora made before the
    /// choice existed).
    #[serde(default)]
    pub unification: ug_motion::ops::Unification,
}

/// The tensors of one take.
#[derive(Clone, Debug, PartialEq)]
pub struct TakeData {
    /// `frames × channels` per-edge representation.
    pub motion: Vec<f32>,
    /// Channels of `motion`.
    pub channels: usize,
    /// `frames × 27` foot-contact features.
    pub contact: Vec<f32>,
    /// 16 kHz audio.
    pub audio: Vec<f32>,
    /// `feature_frames × 96`.
    pub fbank96: Vec<f32>,
    /// `joints × 3` rest offsets.
    pub offsets: Vec<f32>,
}

impl TakeData {
    /// Motion frames.
    pub fn frames(&self) -> usize {
        self.motion.len() / self.channels.max(1)
    }
}

fn bytes_of(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn floats_of(b: &[u8]) -> Vec<f32> {
    b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
}

/// Serialises named f32 tensors (name, shape, values) to safetensors bytes with one metadata
/// entry (a single key keeps the header byte-for-byte reproducible).
pub fn tensors_to_bytes(tensors: &[(&str, Vec<usize>, &[f32])], metadata: &str) -> Result<Vec<u8>, String> {
    let raw: Vec<(String, Vec<usize>, Vec<u8>)> =
        tensors.iter().map(|(n, shape, v)| (n.to_string(), shape.clone(), bytes_of(v))).collect();
    let views = raw
        .iter()
        .map(|(n, shape, b)| TensorView::new(Dtype::F32, shape.clone(), b).map(|v| (n.clone(), v)))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| e.to_string())?;
    let info = HashMap::from([("unigesture".to_string(), metadata.to_string())]);
    safetensors::serialize(views, Some(info)).map_err(|e| e.to_string())
}

/// Named f32 tensors: name → (shape, values).
pub type Tensors = HashMap<String, (Vec<usize>, Vec<f32>)>;

/// Reads named f32 tensors from safetensors bytes.
pub fn tensors_from_bytes(bytes: &[u8]) -> Result<Tensors, String> {
    let st = SafeTensors::deserialize(bytes).map_err(|e| e.to_string())?;
    st.tensors()
        .into_iter()
        .map(|(name, view)| {
            if view.dtype() != Dtype::F32 {
                return Err(format!("tensor '{name}' is {:?}, expected F32", view.dtype()));
            }
            Ok((name, (view.shape().to_vec(), floats_of(view.data()))))
        })
        .collect()
}

/// A corpus opened for reading.
#[derive(Clone, Debug)]
pub struct Corpus {
    /// The corpus folder.
    pub dir: PathBuf,
    /// Its index.
    pub index: CorpusIndex,
}

impl Corpus {
    /// Opens the corpus in `dir`.
    pub fn open(dir: impl AsRef<Path>) -> Result<Corpus, CorpusError> {
        let dir = dir.as_ref().to_path_buf();
        let path = dir.join(INDEX_FILE);
        let text = std::fs::read_to_string(&path).map_err(|source| CorpusError::Io { path: path.clone(), source })?;
        let index: CorpusIndex = serde_json::from_str(&text)
            .map_err(|e| CorpusError::Format { path: path.clone(), message: e.to_string() })?;
        if index.format != FORMAT_VERSION {
            let message =
                format!("corpus format {} is not the supported {FORMAT_VERSION}; prepare it again", index.format);
            return Err(CorpusError::Format { path, message });
        }
        Ok(Corpus { dir, index })
    }

    /// The skeleton entry of a take.
    pub fn skeleton(&self, name: &str) -> Option<&SkeletonEntry> {
        self.index.skeletons.iter().find(|s| s.name == name)
    }

    fn read_tensors(&self, rel: &str) -> Result<(PathBuf, Tensors), CorpusError> {
        let path = self.dir.join(rel);
        let bytes = std::fs::read(&path).map_err(|source| CorpusError::Io { path: path.clone(), source })?;
        let tensors =
            tensors_from_bytes(&bytes).map_err(|message| CorpusError::Format { path: path.clone(), message })?;
        Ok((path, tensors))
    }

    /// Loads a take's tensors.
    pub fn load_take(&self, take: &TakeEntry) -> Result<TakeData, CorpusError> {
        let (path, mut t) = self.read_tensors(&take.shard)?;
        let mut get = |name: &str| {
            t.remove(name)
                .ok_or_else(|| CorpusError::Format { path: path.clone(), message: format!("no tensor '{name}'") })
        };
        let (shape, motion) = get("motion")?;
        let channels = shape.get(1).copied().unwrap_or(0);
        Ok(TakeData {
            motion,
            channels,
            contact: get("contact")?.1,
            audio: get("audio")?.1,
            fbank96: get("fbank96")?.1,
            offsets: get("offsets")?.1,
        })
    }

    /// Loads a skeleton's normalisation statistics.
    pub fn load_stats(&self, skeleton: &SkeletonEntry) -> Result<crate::stats::NormStats, CorpusError> {
        let (path, mut t) = self.read_tensors(&skeleton.stats)?;
        let mut get = |name: &str| {
            t.remove(name)
                .map(|(_, v)| v)
                .ok_or_else(|| CorpusError::Format { path: path.clone(), message: format!("no tensor '{name}'") })
        };
        Ok(crate::stats::NormStats { mean: get("mean")?, std: get("std")? })
    }
}
