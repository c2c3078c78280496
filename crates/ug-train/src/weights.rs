//! Inference weights as safetensors (`RUN/weights.safetensors` + `RUN/weights.toml`), written
//! at the end of training: what `generate`, `retarget` and the embedded demo model load. Loading
//! checks the key set strictly.

use std::path::Path;

use burn::store::{ModuleSnapshot, SafetensorsStore};
use serde::{Deserialize, Serialize};

use crate::run::RunError;

/// File name of the exported weights.
pub const WEIGHTS: &str = "weights.safetensors";
/// File name of their description.
pub const WEIGHTS_INFO: &str = "weights.toml";

/// What the exported weights are.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeightsInfo {
    /// The training step they come from.
    pub step: usize,
}

fn other(e: impl std::fmt::Display) -> RunError {
    RunError::Other(e.to_string())
}

/// Writes a module's parameters to `dir/weights.safetensors` (atomically) and its step.
pub fn export<M: ModuleSnapshot>(model: &M, dir: &Path, step: usize) -> Result<(), RunError> {
    let tmp = ug_motion::fsutil::temp_file_in(dir, ".weights-")
        .map_err(|source| RunError::Io { path: dir.into(), source })?;
    let mut store = SafetensorsStore::from_file(tmp.path()).overwrite(true);
    model.save_into(&mut store).map_err(other)?;
    tmp.persist(dir.join(WEIGHTS)).map_err(|e| RunError::Io { path: dir.join(WEIGHTS), source: e.error })?;
    let info = toml::to_string(&WeightsInfo { step }).map_err(other)?;
    ug_motion::fsutil::write_atomic(&dir.join(WEIGHTS_INFO), |w| w.write_all(info.as_bytes()))
        .map_err(|source| RunError::Io { path: dir.join(WEIGHTS_INFO), source })
}

/// Loads `dir/weights.safetensors` into `model`, failing on any missing or unused tensor.
/// Returns the model and the step, or `None` when the folder has no exported weights.
pub fn import<M: ModuleSnapshot>(mut model: M, dir: &Path) -> Result<Option<(M, usize)>, RunError> {
    let path = dir.join(WEIGHTS);
    if !path.is_file() {
        return Ok(None);
    }
    let mut store = SafetensorsStore::from_file(&path);
    let result =
        model.load_from(&mut store).map_err(|e| RunError::Format { path: path.clone(), message: e.to_string() })?;
    if !result.missing.is_empty() || !result.unused.is_empty() || !result.errors.is_empty() {
        let message = format!(
            "weights do not fit the configured model ({} missing, {} unused, {} errors; first missing: {:?})",
            result.missing.len(),
            result.unused.len(),
            result.errors.len(),
            result.missing.first().map(|m| &m.0)
        );
        return Err(RunError::Format { path, message });
    }
    let text = std::fs::read_to_string(dir.join(WEIGHTS_INFO))
        .map_err(|source| RunError::Io { path: dir.join(WEIGHTS_INFO), source })?;
    let info: WeightsInfo =
        toml::from_str(&text).map_err(|e| RunError::Format { path: dir.join(WEIGHTS_INFO), message: e.to_string() })?;
    Ok(Some((model, info.step)))
}
