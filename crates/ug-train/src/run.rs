//! Self-describing run directories: configuration, metadata, checkpoints written atomically,
//! and the loss log.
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
            return Err(RunError::Other(format!(
                "{} already holds a training run; pass --resume to continue it or choose another folder",
                self.path.display()
            )));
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
    /// `checkpoints/step_NNNNNNNNN`, so a checkpoint is either complete or absent. Keeps the
    /// newest `keep` checkpoints.
    pub fn checkpoint(
        &self,
        step: usize,
        keep: usize,
        write: impl FnOnce(&Path) -> Result<(), RunError>,
    ) -> Result<PathBuf, RunError> {
        let dir = self.path.join("checkpoints");
        let tmp = tempfile::Builder::new().prefix(".incomplete-").tempdir_in(&dir).map_err(io(&dir))?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(tmp.path(), std::fs::Permissions::from_mode(0o755)).map_err(io(tmp.path()))?;
        }
        write(tmp.path())?;
        let final_path = dir.join(format!("step_{step:09}"));
        if final_path.exists() {
            std::fs::remove_dir_all(&final_path).map_err(io(&final_path))?;
        }
        let tmp_path = tmp.keep();
        std::fs::rename(&tmp_path, &final_path).map_err(io(&final_path))?;
        let all = self.checkpoints()?;
        for (_, old) in all.iter().take(all.len().saturating_sub(keep.max(1))) {
            std::fs::remove_dir_all(old).map_err(io(old))?;
        }
        Ok(final_path)
    }
}

/// `losses.csv`: a header `step,name1,name2,…` and one row per step.
pub struct LossLog {
    path: PathBuf,
    names: Vec<String>,
    rows: Vec<(usize, Vec<f64>)>,
}

impl LossLog {
    /// Opens the log, keeping only rows with step < `keep_before` (an interrupted run may have
    /// logged steps after its last checkpoint).
    pub fn open(path: PathBuf, names: &[&str], keep_before: usize) -> Result<LossLog, RunError> {
        let mut rows = Vec::new();
        if let Ok(text) = std::fs::read_to_string(&path) {
            for line in text.lines().skip(1) {
                let mut fields = line.split(',');
                let Some(step) = fields.next().and_then(|s| s.parse::<usize>().ok()) else { continue };
                if step < keep_before {
                    rows.push((step, fields.filter_map(|v| v.parse().ok()).collect()));
                }
            }
        }
        Ok(LossLog { path, names: names.iter().map(|s| s.to_string()).collect(), rows })
    }

    /// Adds a row.
    pub fn push(&mut self, step: usize, values: Vec<f64>) {
        self.rows.push((step, values));
    }

    /// All rows.
    pub fn rows(&self) -> &[(usize, Vec<f64>)] {
        &self.rows
    }

    /// Writes the whole log atomically.
    pub fn save(&self) -> Result<(), RunError> {
        let mut text = format!("step,{}\n", self.names.join(","));
        for (step, values) in &self.rows {
            text.push_str(&step.to_string());
            for v in values {
                text.push(',');
                text.push_str(&format!("{v:e}"));
            }
            text.push('\n');
        }
        write_atomic(&self.path, |w| w.write_all(text.as_bytes())).map_err(io(&self.path))
    }

    /// Draws the curves to a PNG (moving averages over 1% of the steps, for readability).
    pub fn plot(&self, path: &Path, title: &str) -> Result<(), RunError> {
        let window = (self.rows.len() / 100).max(1);
        let series = self
            .names
            .iter()
            .enumerate()
            .map(|(k, name)| {
                let raw: Vec<(f64, f64)> =
                    self.rows.iter().filter_map(|(s, v)| v.get(k).map(|&y| (*s as f64, y))).collect();
                let points = raw
                    .chunks(window)
                    .map(|c| (c[c.len() / 2].0, c.iter().map(|p| p.1).sum::<f64>() / c.len() as f64))
                    .collect();
                crate::plot::Series { name: name.clone(), points }
            })
            .collect::<Vec<_>>();
        crate::plot::plot_losses(path, title, "step", &series).map_err(RunError::Other)
    }
}

/// What a training session did.
#[derive(Clone, Debug)]
pub struct TrainReport {
    /// First step of this session.
    pub started_at: usize,
    /// Steps run now.
    pub steps_run: usize,
    /// Their wall time.
    pub seconds: f64,
    /// (step, [loss, further columns…, val]) of every logged step; val is NaN where not computed.
    pub losses: Vec<(usize, Vec<f64>)>,
    /// Validation loss of the untrained model (new runs of stages with a validation loss).
    pub untrained_val: Option<f64>,
}

/// A stage's model and optimiser as [`run_steps`] drives them.
pub trait Stepper {
    /// Names of the values [`Stepper::step`] returns (the first is the training loss).
    fn columns(&self) -> &'static [&'static str] {
        &["loss"]
    }
    /// Runs training step `step` (0-based) and returns its loss (and any further [`columns`]).
    ///
    /// [`columns`]: Stepper::columns
    fn step(&mut self, step: usize) -> Result<Vec<f64>, RunError>;
    /// The validation loss of the current model (a stage may remember its best model here).
    fn validate(&mut self) -> f64;
    /// Writes the model and optimiser state into a checkpoint folder.
    fn save(&self, dir: &Path) -> Result<(), RunError>;
    /// Reads them back from a checkpoint folder.
    fn load(&mut self, dir: &Path) -> Result<(), RunError>;
}

/// Progress callbacks of [`run_steps`] (steps counted from 1).
pub trait Progress {
    /// Training starts (or resumes) at `step` of `total`.
    fn start(&self, step: usize, total: usize);
    /// A step finished with this training loss (and the validation loss at checkpoints).
    fn step(&self, step: usize, loss: f64, val: Option<f64>);
    /// A checkpoint was written.
    fn checkpoint(&self, step: usize, path: &Path, val: f64);
}

/// A [`Progress`] that reports nothing, for library callers and tests.
#[derive(Clone, Copy, Debug, Default)]
pub struct Silent;

impl Progress for Silent {
    fn start(&self, _: usize, _: usize) {}
    fn step(&self, _: usize, _: f64, _: Option<f64>) {}
    fn checkpoint(&self, _: usize, _: &Path, _: f64) {}
}

/// How [`run_steps`] logs and checkpoints.
pub struct Schedule<'a> {
    /// Total steps.
    pub steps: usize,
    /// Steps between validations and checkpoints (also after the last step).
    pub checkpoint_every: usize,
    /// Checkpoints kept.
    pub keep: usize,
    /// Title of `losses.png`.
    pub title: &'a str,
}

/// Trains to `schedule.steps`: a new run first records the untrained model's validation loss; with
/// `resume` the newest checkpoint is loaded and training continues from its step. Every step
/// logs its columns and `val` in `losses.csv`; every `checkpoint_every` steps and after the last one the
/// validation loss is computed, a checkpoint written and `losses.png` redrawn.
pub fn run_steps(
    run: &RunDir,
    stepper: &mut dyn Stepper,
    resume: bool,
    schedule: &Schedule,
    progress: &dyn Progress,
) -> Result<TrainReport, RunError> {
    let untrained_val = (!resume).then(|| stepper.validate());
    let mut start = 0;
    if resume && let Some((s, dir)) = run.latest_checkpoint()? {
        stepper.load(&dir)?;
        start = s;
    }
    progress.start(start, schedule.steps);
    let mut names = stepper.columns().to_vec();
    names.push("val");
    let mut log = LossLog::open(run.path.join("losses.csv"), &names, start)?;
    let clock = std::time::Instant::now();
    let mut step = start;
    while step < schedule.steps {
        let mut values = stepper.step(step)?;
        let value = values.first().copied().unwrap_or(f64::NAN);
        step += 1;
        let checkpoint = step.is_multiple_of(schedule.checkpoint_every.max(1)) || step == schedule.steps;
        let val = checkpoint.then(|| stepper.validate());
        values.push(val.unwrap_or(f64::NAN));
        log.push(step - 1, values);
        progress.step(step, value, val);
        if let Some(val) = val {
            let path = run.checkpoint(step, schedule.keep, |dir| stepper.save(dir))?;
            log.save()?;
            log.plot(&run.path.join("losses.png"), schedule.title)?;
            progress.checkpoint(step, &path, val);
        }
    }
    log.save()?;
    Ok(TrainReport {
        started_at: start,
        steps_run: step - start,
        seconds: clock.elapsed().as_secs_f64(),
        losses: log.rows().to_vec(),
        untrained_val,
    })
}
