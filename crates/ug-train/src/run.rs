//! The training loop shared by every stage: the loss log (`RUN/losses.csv`, `RUN/losses.png`),
//! progress reports, and a resumable stepping loop over a run directory
//! ([`ug_generate::run::RunDir`], whose layout lives with the code that reads runs).

use std::path::{Path, PathBuf};

pub use ug_generate::run::{RunDir, RunError, RunMeta};
use ug_motion::fsutil::write_atomic;

fn io(path: &Path) -> impl Fn(std::io::Error) -> RunError + '_ {
    move |source| RunError::Io { path: path.to_path_buf(), source }
}

/// The loss log's file name, in a run and in each of its checkpoints.
const LOSSES: &str = "losses.csv";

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
        LossLog::open_from(path.clone(), &path, names, keep_before)
    }

    /// Opens the log of a run resumed from the checkpoint folder `checkpoint`: the rows come
    /// from the copy the checkpoint holds (written with it, so a process killed between the two
    /// writes loses no row), or from `path` for checkpoints without one.
    pub fn open_resumed(
        path: PathBuf,
        checkpoint: &Path,
        names: &[&str],
        keep_before: usize,
    ) -> Result<LossLog, RunError> {
        let copy = checkpoint.join(LOSSES);
        let source = if copy.is_file() { copy } else { path.clone() };
        LossLog::open_from(path, &source, names, keep_before)
    }

    fn open_from(path: PathBuf, source: &Path, names: &[&str], keep_before: usize) -> Result<LossLog, RunError> {
        let mut rows = Vec::new();
        if let Ok(text) = std::fs::read_to_string(source) {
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
        self.save_to(&self.path)
    }

    /// Writes a copy of the log into a checkpoint folder being written.
    pub fn save_in_checkpoint(&self, dir: &Path) -> Result<(), RunError> {
        self.save_to(&dir.join(LOSSES))
    }

    fn save_to(&self, path: &Path) -> Result<(), RunError> {
        let mut text = format!("step,{}\n", self.names.join(","));
        for (step, values) in &self.rows {
            text.push_str(&step.to_string());
            for v in values {
                text.push(',');
                text.push_str(&format!("{v:e}"));
            }
            text.push('\n');
        }
        write_atomic(path, |w| w.write_all(text.as_bytes())).map_err(io(path))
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
                ug_plot::Series { name: name.clone(), points }
            })
            .collect::<Vec<_>>();
        ug_plot::plot_losses(path, title, "step", &series).map_err(RunError::Other)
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

impl<'a> Schedule<'a> {
    /// `steps` steps, checkpointing every `checkpoint_every` and keeping the newest `keep`.
    pub fn new(title: &'a str, steps: usize, checkpoint_every: usize, keep: usize) -> Schedule<'a> {
        Schedule { steps, checkpoint_every, keep, title }
    }
}

/// A stage's configuration as a training session reads it.
pub trait SessionConfig: Clone + serde::de::DeserializeOwned {
    /// The total step count, which `--resume` may raise.
    fn steps_mut(&mut self) -> &mut usize;
    /// Checks the values.
    fn check(&self) -> Result<(), ug_models::ModelError>;
}

/// Opens (creating it if needed) the run directory at `path` and returns it with the
/// configuration of this session ([`RunDir::session_config`]), checked.
pub fn start_session<C: SessionConfig>(path: &Path, config: &C, resume: bool) -> Result<(RunDir, C), RunError> {
    let run = RunDir::new(path)?;
    let config = run.session_config(config, resume, C::steps_mut)?;
    config.check()?;
    Ok((run, config))
}

macro_rules! session_config {
    ($($t:ty),*) => {$(
        impl SessionConfig for $t {
            fn steps_mut(&mut self) -> &mut usize {
                &mut self.steps
            }
            fn check(&self) -> Result<(), ug_models::ModelError> {
                self.validate()
            }
        }
    )*};
}

session_config!(
    ug_generate::diffusion::DiffusionTrainConfig,
    ug_generate::diffusion::DistillConfig,
    ug_generate::retarget::RetargetTrainConfig,
    ug_generate::vq::VqTrainConfig,
    ug_models::fgd::FgdConfig
);

/// The autodiff devices of a data-parallel session: `devices` (at least one, at most one per
/// window of the batch) made autodiff.
pub fn training_devices(devices: &[burn::tensor::Device], batch: usize) -> Result<Vec<burn::tensor::Device>, RunError> {
    if devices.is_empty() {
        return Err(RunError::Other("no training device given".into()));
    }
    if devices.len() > batch.max(1) {
        return Err(RunError::Other(format!(
            "{} devices for a batch of {batch}: each device needs at least one window",
            devices.len()
        )));
    }
    Ok(devices.iter().map(|d| if d.is_autodiff() { d.clone() } else { d.clone().autodiff() }).collect())
}

/// `n` items split into `parts` consecutive ranges whose sizes differ by at most one, the
/// larger first.
pub fn shards(n: usize, parts: usize) -> impl Iterator<Item = std::ops::Range<usize>> {
    let parts = parts.max(1);
    let (size, extra) = (n / parts, n % parts);
    (0..parts).map(move |k| {
        let start = k * size + k.min(extra);
        start..start + size + usize::from(k < extra)
    })
}

/// The newest checkpoint of `run` that passes [`RunDir::verify_checkpoint`] and that `load`
/// accepts, as (step, folder, what `load` returned). A checkpoint that fails (truncated by a
/// killed process, damaged) is named in a warning and the one before it is tried. `None` when
/// the run has no checkpoint; an error when it has some and none can be read.
pub fn resume_checkpoint<T>(
    run: &RunDir,
    mut load: impl FnMut(&Path) -> Result<T, RunError>,
) -> Result<Option<(usize, PathBuf, T)>, RunError> {
    let mut first_error = None;
    let all = run.checkpoints()?;
    for (k, (step, dir)) in all.into_iter().enumerate().rev() {
        match RunDir::verify_checkpoint(&dir).and_then(|()| load(&dir)) {
            Ok(t) => return Ok(Some((step, dir, t))),
            Err(e) => {
                if k > 0 {
                    tracing::warn!("{e}; resuming from the checkpoint before {}", dir.display());
                }
                first_error.get_or_insert(e);
            }
        }
    }
    match first_error {
        None => Ok(None),
        Some(e) => Err(RunError::Other(format!(
            "{}: none of the run's checkpoints can be read (the newest: {e})",
            run.path.display()
        ))),
    }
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
    let mut names = stepper.columns().to_vec();
    names.push("val");
    let resumed = if resume { resume_checkpoint(run, |dir| stepper.load(dir))? } else { None };
    let (start, mut log) = match resumed {
        Some((s, dir, ())) => (s, LossLog::open_resumed(run.path.join(LOSSES), &dir, &names, s)?),
        None => (0, LossLog::open(run.path.join(LOSSES), &names, 0)?),
    };
    progress.start(start, schedule.steps);
    // Where `ReuseAlloc` is the global allocator, the steps reuse each other's freed buffers.
    let _keep = crate::alloc::KeepFreed::new();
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
            let path = run.checkpoint(step, schedule.keep, |dir| {
                stepper.save(dir)?;
                log.save_in_checkpoint(dir)
            })?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_the_batch_in_order() {
        assert_eq!(shards(10, 3).collect::<Vec<_>>(), vec![0..4, 4..7, 7..10]);
        assert_eq!(shards(4, 1).collect::<Vec<_>>(), vec![0..4]);
        assert_eq!(shards(2, 2).collect::<Vec<_>>(), vec![0..1, 1..2]);
    }

    #[test]
    fn a_batch_needs_a_window_per_device() {
        let cpu = burn::tensor::Device::flex();
        assert!(training_devices(&[], 4).is_err());
        assert!(training_devices(&[cpu.clone(), cpu.clone()], 1).is_err());
        assert!(training_devices(&[cpu], 1).unwrap()[0].is_autodiff());
    }
}
