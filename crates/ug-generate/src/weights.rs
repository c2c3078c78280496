//! Inference weights as safetensors (`RUN/weights.safetensors` + `RUN/weights.toml`), written
//! at the end of training: what `generate`, `retarget` and the embedded demo model load. Loading
//! checks the key set strictly.

use burn::module::Module;
use burn::store::{ModuleSnapshot, SafetensorsStore};
use serde::{Deserialize, Serialize};

use crate::run::{RunDir, RunError};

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

/// Writes a module's parameters to `RUN/weights.safetensors` (atomically) and its step.
pub fn export<M: ModuleSnapshot>(model: &M, run: &RunDir, step: usize) -> Result<(), RunError> {
    let dir = &run.path;
    let tmp = ug_motion::fsutil::temp_file_in(dir, ".weights-")
        .map_err(|source| RunError::Io { path: dir.into(), source })?;
    let mut store = SafetensorsStore::from_file(tmp.path()).overwrite(true);
    model.save_into(&mut store).map_err(other)?;
    tmp.persist(dir.join(WEIGHTS)).map_err(|e| RunError::Io { path: dir.join(WEIGHTS), source: e.error })?;
    run.write_toml(WEIGHTS_INFO, &WeightsInfo { step })
}

/// Loads `RUN/weights.safetensors` into `model`, failing on any missing or unused tensor.
/// Returns the model and the step, or `None` when the run has no exported weights.
pub fn import<M: ModuleSnapshot>(mut model: M, run: &RunDir) -> Result<Option<(M, usize)>, RunError> {
    let path = run.path.join(WEIGHTS);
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
    let info: WeightsInfo = run.read_toml(WEIGHTS_INFO)?;
    Ok(Some((model, info.step)))
}

/// The model of a run for inference: its exported weights, or its newest checkpoint's
/// `checkpoint_file` where that is newer (a resumed run) or nothing was exported yet.
pub fn load_latest<M: ModuleSnapshot + Module + Clone>(
    fresh: M,
    run: &RunDir,
    checkpoint_file: &str,
) -> Result<(M, usize), RunError> {
    match (import(fresh.clone(), run)?, run.latest_checkpoint()?) {
        (Some((m, step)), latest) if latest.as_ref().is_none_or(|(s, _)| *s <= step) => Ok((m, step)),
        (_, Some((step, dir))) => Ok((fresh.try_load_file(dir.join(checkpoint_file)).map_err(other)?, step)),
        (_, None) => Err(other(format!("{} has no weights or checkpoint yet; train it first", run.path.display()))),
    }
}
