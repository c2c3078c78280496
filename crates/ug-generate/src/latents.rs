//! The latents folder: a corpus encoded to primal latents by a retargeting run, the input of
//! the diffusion, VQ-VAE and reward stages (SPEC §4.9).
//!
//! ```text
//! OUT/latents.json                  index: run, corpus, channel ranges, takes
//! OUT/<skeleton>__<take>.safetensors   `latent` (T/4 × L) and `aux` (T/4 × 27)
//! ```
//! Latents are kept unnormalised. `aux` holds the 27 foot-contact features at 7.5 fps (motion
//! frames 0, 4, 8, …; the velocities stay one-motion-frame differences).

use std::path::Path;

use serde::{Deserialize, Serialize};
use ug_data::Split;

use crate::run::RunError;

/// One encoded take.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LatentTake {
    /// Take name.
    pub name: String,
    /// Skeleton.
    pub skeleton: String,
    /// One-hot style index.
    pub style: usize,
    /// Split.
    pub split: Split,
    /// Latent frames (7.5 fps).
    pub frames: usize,
    /// The file, relative to the index.
    pub file: String,
    /// The corpus shard of the take (audio and features).
    pub shard: String,
}

/// `latents.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LatentIndex {
    /// The retargeting run.
    pub run: String,
    /// Its checkpoint step.
    pub step: usize,
    /// The corpus.
    pub corpus: String,
    /// Latent channels (7 nodes × c).
    pub channels: usize,
    /// Latent frames per second.
    pub fps: f64,
    /// Channel ranges of the lower body (legs), upper body (spine, head, arms) and root nodes.
    pub lower: [usize; 2],
    /// See `lower`.
    pub upper: [usize; 2],
    /// See `lower`.
    pub root: [usize; 2],
    /// The takes.
    pub takes: Vec<LatentTake>,
}

impl LatentIndex {
    /// Reads `DIR/latents.json`.
    pub fn read(latents: &Path) -> Result<LatentIndex, RunError> {
        let path = latents.join("latents.json");
        let text = std::fs::read_to_string(&path).map_err(|source| RunError::Io { path: path.clone(), source })?;
        serde_json::from_str(&text).map_err(|e| RunError::Format {
            message: format!("not a latents index (the folder a corpus is encoded into): {e}"),
            path,
        })
    }
}
