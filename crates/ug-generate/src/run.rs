//! Self-describing run directories: configuration, metadata, checkpoints written atomically,
//! and the loss log (written by the training stages).
//!
//! ```text
//! RUN/config.toml              the stage's configuration (unknown keys rejected)
//! RUN/meta.json                version, git revision, seed, creation time, stage
//! RUN/checkpoints/step_000000500/   one folder per checkpoint, renamed into place when complete
//! RUN/losses.csv               step, then one column per named loss
//! RUN/losses.png               the curves
//! ```

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use ug_data::corpus::{tensors_from_bytes, tensors_to_bytes};
use ug_motion::fsutil::write_atomic;

/// Why a run directory operation failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// A file could not be read or written.
    #[error("{path}: {source}", path = path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A file's content is wrong.
    #[error("{path}: {message}", path = path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A new training run was asked for in a folder that holds one.
    #[error("{path} already holds a training run; pass --resume to continue it or choose another folder", path = path.display())]
    Exists {
        /// The run directory.
        path: PathBuf,
    },
    /// Precomputed speech features were given to a run trained on the built-in ones.
    #[error("this run was trained on {trained} features, computed from the speech; precomputed features were given")]
    UnwantedFeatures {
        /// The run's features.
        trained: String,
    },
    /// Gesture units were to be held fixed without a VQ-VAE in use.
    #[error("forcing gesture units needs the VQ-VAE in use")]
    NoVq,
    /// Speech features could not be made or read.
    #[error(transparent)]
    Features(#[from] crate::features::FeatureError),
    /// A network could not be built from the run's configuration.
    #[error(transparent)]
    Model(#[from] ug_models::ModelError),
    /// Anything else.
    #[error("{0}")]
    Other(String),
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> RunError + '_ {
    move |source| RunError::Io { path: path.to_path_buf(), source }
}

/// Metadata written once when a run starts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunMeta {
    /// The training stage (e.g. "retarget").
    pub stage: String,
    /// unigesture version.
    pub version: String,
    /// `git rev-parse --short HEAD` of the working directory, when available.
    pub git_revision: Option<String>,
    /// The seed.
    pub seed: u64,
    /// Seconds since the Unix epoch.
    pub created_unix: u64,
}

impl RunMeta {
    /// Metadata for a new run of `stage`.
    pub fn now(stage: &str, seed: u64) -> RunMeta {
        let git_revision = std::process::Command::new("git")
            .args(["rev-parse", "--short", "HEAD"])
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
        let created_unix =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
        RunMeta { stage: stage.into(), version: env!("CARGO_PKG_VERSION").into(), git_revision, seed, created_unix }
    }
}

/// A run directory.
#[derive(Clone, Debug)]
pub struct RunDir {
    /// Its path.
    pub path: PathBuf,
}

impl RunDir {
    /// Opens (creating if needed) the run directory at `path`.
    pub fn new(path: impl AsRef<Path>) -> Result<RunDir, RunError> {
        let path = path.as_ref().to_path_buf();
        std::fs::create_dir_all(path.join("checkpoints")).map_err(io(&path))?;
        Ok(RunDir { path })
    }

    /// An existing run directory.
    pub fn open(path: impl AsRef<Path>) -> Result<RunDir, RunError> {
        let path = path.as_ref().to_path_buf();
        if !path.join("config.toml").is_file() {
            return Err(RunError::Format { path, message: "not a run directory (no config.toml)".into() });
        }
        Ok(RunDir { path })
    }

    /// An existing run directory made by the training stage `stage` (its `meta.json` says so;
    /// a run without one is taken as it is). `what` names that kind of run in the error, e.g.
    /// "a diffusion run".
    pub fn open_stage(path: impl AsRef<Path>, stage: &str, what: &str) -> Result<RunDir, RunError> {
        let run = RunDir::open(path)?;
        if let Ok(meta) = run.read_json::<RunMeta>("meta.json")
            && meta.stage != stage
        {
            return Err(RunError::Other(format!(
                "{} is a '{}' run, not {what}; pass the run made by `train {stage}`",
                run.path.display(),
                meta.stage
            )));
        }
        Ok(run)
    }

    /// The configuration of a training session in this run directory: `config` for a new run
    /// (refused when the directory already holds one), or with `resume` the run's saved
    /// `config.toml` with its step count (`steps`) raised to `config`'s.
    pub fn session_config<C: Clone + DeserializeOwned>(
        &self,
        config: &C,
        resume: bool,
        steps: fn(&mut C) -> &mut usize,
    ) -> Result<C, RunError> {
        if resume {
            let mut saved: C = RunDir::open(&self.path)?.read_toml("config.toml")?;
            let wanted = *steps(&mut config.clone());
            let s = steps(&mut saved);
            *s = (*s).max(wanted);
            return Ok(saved);
        }
        if !self.checkpoints()?.is_empty() {
            return Err(RunError::Exists { path: self.path.clone() });
        }
        Ok(config.clone())
    }

    /// Writes a TOML file atomically.
    pub fn write_toml<T: Serialize>(&self, name: &str, value: &T) -> Result<(), RunError> {
        let path = self.path.join(name);
        let text = toml::to_string_pretty(value)
            .map_err(|e| RunError::Format { path: path.clone(), message: e.to_string() })?;
        write_atomic(&path, |w| w.write_all(text.as_bytes())).map_err(io(&path))
    }

    /// Reads a TOML file.
    pub fn read_toml<T: DeserializeOwned>(&self, name: &str) -> Result<T, RunError> {
        let path = self.path.join(name);
        let text = std::fs::read_to_string(&path).map_err(io(&path))?;
        toml::from_str(&text).map_err(|e| RunError::Format { path, message: e.to_string() })
    }

    /// Writes a JSON file atomically.
    pub fn write_json<T: Serialize>(&self, name: &str, value: &T) -> Result<(), RunError> {
        let path = self.path.join(name);
        let text = serde_json::to_string_pretty(value)
            .map_err(|e| RunError::Format { path: path.clone(), message: e.to_string() })?;
        write_atomic(&path, |w| w.write_all(text.as_bytes())).map_err(io(&path))
    }

    /// Reads a JSON file.
    pub fn read_json<T: DeserializeOwned>(&self, name: &str) -> Result<T, RunError> {
        let path = self.path.join(name);
        let text = std::fs::read_to_string(&path).map_err(io(&path))?;
        serde_json::from_str(&text).map_err(|e| RunError::Format { path, message: e.to_string() })
    }

    /// Writes named f32 tensors (name, shape, values) to the safetensors file `name` atomically.
    pub fn write_tensors(
        &self,
        name: &str,
        tensors: &[(&str, Vec<usize>, &[f32])],
        description: &str,
    ) -> Result<(), RunError> {
        let path = self.path.join(name);
        let bytes = tensors_to_bytes(tensors, description)
            .map_err(|message| RunError::Format { path: path.clone(), message })?;
        write_atomic(&path, |w| w.write_all(&bytes)).map_err(io(&path))
    }

    /// Reads the f32 tensors `keys` of the safetensors file `name`.
    pub fn read_tensors<const N: usize>(&self, name: &str, keys: [&str; N]) -> Result<[Vec<f32>; N], RunError> {
        let path = self.path.join(name);
        let bytes = std::fs::read(&path).map_err(io(&path))?;
        let mut tensors =
            tensors_from_bytes(&bytes).map_err(|message| RunError::Format { path: path.clone(), message })?;
        let mut out = Vec::with_capacity(N);
        for key in keys {
            let values = tensors
                .remove(key)
                .ok_or_else(|| RunError::Format { path: path.clone(), message: format!("no tensor '{key}'") })?;
            out.push(values.1);
        }
        Ok(out.try_into().unwrap_or_else(|_| unreachable!("one tensor per key")))
    }

    /// Completed checkpoints as (step, folder), oldest first.
    pub fn checkpoints(&self) -> Result<Vec<(usize, PathBuf)>, RunError> {
        let dir = self.path.join("checkpoints");
        if !dir.exists() {
            // A run shipped with its exported weights alone.
            return Ok(Vec::new());
        }
        let mut out: Vec<(usize, PathBuf)> = std::fs::read_dir(&dir)
            .map_err(io(&dir))?
            .filter_map(Result::ok)
            .filter_map(|e| {
                let name = e.file_name().to_string_lossy().into_owned();
                name.strip_prefix("step_").and_then(|s| s.parse().ok()).map(|step| (step, e.path()))
            })
            .collect();
        out.sort();
        Ok(out)
    }

    /// The newest completed checkpoint.
    pub fn latest_checkpoint(&self) -> Result<Option<(usize, PathBuf)>, RunError> {
        Ok(self.checkpoints()?.pop())
    }

    /// Writes a checkpoint: `write` fills a temporary folder, which is then renamed to
    /// `checkpoints/step_NNNNNNNNN`, so a checkpoint is either complete or absent. Its files are
    /// synced and listed with their sizes and CRC-32 in `manifest.json`, which
    /// [`RunDir::verify_checkpoint`] checks. Keeps the newest `keep` checkpoints, and removes
    /// the unfinished folders a killed process left.
    pub fn checkpoint(
        &self,
        step: usize,
        keep: usize,
        write: impl FnOnce(&Path) -> Result<(), RunError>,
    ) -> Result<PathBuf, RunError> {
        let dir = self.path.join("checkpoints");
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        for entry in std::fs::read_dir(&dir).map_err(io(&dir))?.filter_map(Result::ok) {
            if entry.file_name().to_string_lossy().starts_with(INCOMPLETE) {
                let _ = std::fs::remove_dir_all(entry.path());
            }
        }
        let tmp = tempfile::Builder::new().prefix(INCOMPLETE).tempdir_in(&dir).map_err(io(&dir))?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(tmp.path(), std::fs::Permissions::from_mode(0o755)).map_err(io(tmp.path()))?;
        }
        write(tmp.path())?;
        let manifest = Manifest::of(tmp.path())?;
        let text = serde_json::to_string_pretty(&manifest)
            .map_err(|e| RunError::Format { path: tmp.path().join(MANIFEST), message: e.to_string() })?;
        let manifest_path = tmp.path().join(MANIFEST);
        write_atomic(&manifest_path, |w| w.write_all(text.as_bytes())).map_err(io(&manifest_path))?;
        let final_path = dir.join(format!("step_{step:09}"));
        if final_path.exists() {
            std::fs::remove_dir_all(&final_path).map_err(io(&final_path))?;
        }
        let tmp_path = tmp.keep();
        std::fs::rename(&tmp_path, &final_path).map_err(io(&final_path))?;
        #[cfg(unix)]
        if let Ok(d) = std::fs::File::open(&dir) {
            // The rename itself reaches the disk.
            let _ = d.sync_all();
        }
        let all = self.checkpoints()?;
        for (_, old) in all.iter().take(all.len().saturating_sub(keep.max(1))) {
            std::fs::remove_dir_all(old).map_err(io(old))?;
        }
        Ok(final_path)
    }

    /// Checks a checkpoint folder against its `manifest.json`: every file listed is present with
    /// its size and CRC-32. A checkpoint written before manifests existed passes.
    pub fn verify_checkpoint(dir: &Path) -> Result<(), RunError> {
        let path = dir.join(MANIFEST);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
            Err(e) => return Err(RunError::Io { path, source: e }),
        };
        let manifest: Manifest =
            serde_json::from_str(&text).map_err(|e| RunError::Format { path: path.clone(), message: e.to_string() })?;
        for (name, want) in &manifest.files {
            let file = dir.join(name);
            let bytes = std::fs::read(&file).map_err(io(&file))?;
            let found = FileSum::of(&bytes);
            if found.bytes != want.bytes {
                return Err(RunError::Format {
                    path: file,
                    message: format!(
                        "{} bytes where the checkpoint wrote {}: the file is truncated or damaged",
                        found.bytes, want.bytes
                    ),
                });
            }
            if found.crc32 != want.crc32 {
                return Err(RunError::Format {
                    path: file,
                    message: "its checksum differs from the one the checkpoint wrote: the file is damaged".into(),
                });
            }
        }
        Ok(())
    }
}

/// Prefix of a checkpoint folder being written.
const INCOMPLETE: &str = ".incomplete-";
/// A checkpoint's list of its files.
const MANIFEST: &str = "manifest.json";

/// Size and CRC-32 of one checkpoint file.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
struct FileSum {
    bytes: u64,
    crc32: u32,
}

impl FileSum {
    fn of(bytes: &[u8]) -> FileSum {
        FileSum { bytes: bytes.len() as u64, crc32: crc32fast::hash(bytes) }
    }
}

/// `manifest.json`: every file of a checkpoint folder (subfolders included, `/`-separated).
#[derive(Debug, Default, Serialize, Deserialize)]
struct Manifest {
    files: std::collections::BTreeMap<String, FileSum>,
}

impl Manifest {
    /// Lists (and syncs) the files under `root`.
    fn of(root: &Path) -> Result<Manifest, RunError> {
        use std::io::Read as _;
        let mut manifest = Manifest::default();
        let mut stack = vec![root.to_path_buf()];
        while let Some(dir) = stack.pop() {
            for entry in std::fs::read_dir(&dir).map_err(io(&dir))?.filter_map(Result::ok) {
                let path = entry.path();
                if path.is_dir() {
                    stack.push(path);
                    continue;
                }
                let mut bytes = Vec::new();
                std::fs::File::open(&path)
                    .and_then(|mut f| f.read_to_end(&mut bytes).and_then(|_| f.sync_all()))
                    .map_err(io(&path))?;
                let rel = path.strip_prefix(root).unwrap_or(&path);
                let name = rel.components().map(|c| c.as_os_str().to_string_lossy()).collect::<Vec<_>>().join("/");
                manifest.files.insert(name, FileSum::of(&bytes));
            }
        }
        Ok(manifest)
    }
}
