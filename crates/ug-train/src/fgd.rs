//! Training the FGD feature network (`unigesture train fgd`; the network is
//! [`ug_models::fgd`]): ground-truth windows with stride 10, Adam (lr 4e-4,
//! betas 0.5 and 0.999), batch 64, per sample the mean L1 reconstruction error plus the mean L1
//! error of its frame differences, summed over the batch; 100 epochs by default. Batches are
//! drawn at random from a generator seeded by the step, so `--resume` is exact. A validation loss
//! on held-out windows is logged at every checkpoint.

use std::path::Path;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use ug_models::fgd::{FgdConfig, FgdNet, batch, seeded_net, window_starts};

use crate::run::{Progress, RunError, RunMeta, Schedule, run_steps, start_session};

/// The training loss of a batch: Σ_b [mean |x̂ − x| + mean |Δx̂ − Δx|].
pub fn reconstruction_loss(pred: Tensor<3>, target: Tensor<3>) -> Tensor<1> {
    let [b, t, _] = pred.dims();
    let diff = |x: Tensor<3>| x.clone().narrow(1, 1, t - 1) - x.narrow(1, 0, t - 1);
    let l1 = (pred.clone() - target.clone()).abs().mean();
    let dl1 = (diff(pred) - diff(target)).abs().mean();
    (l1 + dl1) * b as f32
}

/// Training windows (each `window × 3·J` values, row-major) of the training and validation sets.
#[derive(Clone, Debug, Default)]
pub struct FgdData {
    /// Training windows.
    pub train: Vec<Vec<f32>>,
    /// Validation windows.
    pub val: Vec<Vec<f32>>,
}

impl FgdData {
    /// Windows of sequences (each `frames × 3·joints` positions) for training (`train_stride`)
    /// and validation.
    pub fn from_sequences<P: AsRef<[f64]>>(train: &[P], val: &[P], config: &FgdConfig) -> FgdData {
        let w = 3 * config.joints;
        let windows = |seqs: &[P]| -> Vec<Vec<f32>> {
            seqs.iter()
                .map(AsRef::as_ref)
                .flat_map(|p| {
                    let frames = p.len() / w.max(1);
                    window_starts(frames, config.window, config.train_stride)
                        .into_iter()
                        .map(move |s| config.input(&p[s * w..(s + config.window) * w]))
                })
                .collect()
        };
        FgdData { train: windows(train), val: windows(val) }
    }
}

fn other(e: impl std::fmt::Display) -> RunError {
    RunError::Other(e.to_string())
}

/// Mean per-window validation loss (at most 256 windows, batches of 64).
fn validation(model: &FgdNet, data: &FgdData, config: &FgdConfig) -> f64 {
    let windows = if data.val.is_empty() { &data.train } else { &data.val };
    let n = windows.len().min(256);
    let device = ug_models::default_device();
    let mut total = 0.0;
    for chunk in (0..n).collect::<Vec<_>>().chunks(64) {
        let x = batch(windows, chunk, config, &device);
        total += f64::from(reconstruction_loss(model.forward(x.clone()), x).into_scalar::<f32>());
    }
    total / n.max(1) as f64
}

/// What a training session did (losses per window).
pub type FgdReport = crate::TrainReport;

/// The reference's optimiser: Adam with betas (0.5, 0.999).
fn adam() -> ModuleOptimizer {
    AdamConfig::new().with_beta_1(0.5).with_beta_2(0.999).init()
}

/// The network and its optimiser between steps.
struct Stepper<'a> {
    /// Always present between steps (moved through the optimiser during one).
    model: Option<FgdNet>,
    optim: ModuleOptimizer,
    data: &'a FgdData,
    config: &'a FgdConfig,
    device: Device,
}

/// Trains (or with `resume` continues) the FGD network of `run` on `data`.
pub fn train_fgd(
    run_path: &Path,
    config: &FgdConfig,
    resume: bool,
    data: &FgdData,
    progress: &dyn Progress,
) -> Result<FgdReport, RunError> {
    let (run, config) = start_session(run_path, config, resume)?;
    if data.train.len() < 2 {
        return Err(other(format!(
            "{} training windows of {} frames; the ground truth is too short for this window",
            data.train.len(),
            config.window
        )));
    }
    if !resume {
        run.write_toml("config.toml", &config)?;
        run.write_json("meta.json", &RunMeta::now("fgd", config.seed))?;
    }
    let device = ug_models::default_device().autodiff();
    let model = seeded_net(&config, &device, config.seed);
    let optim = adam();
    let mut stepper = Stepper { model: Some(model), optim, data, config: &config, device };
    let plan = Schedule::new("FGD autoencoder losses", config.steps, config.checkpoint_every, config.keep_checkpoints);
    let report = run_steps(&run, &mut stepper, resume, &plan, progress)?;
    crate::weights::export(&stepper.model()?.valid(), &run, report.started_at + report.steps_run)?;
    Ok(report)
}

impl Stepper<'_> {
    fn model(&self) -> Result<&FgdNet, RunError> {
        self.model.as_ref().ok_or_else(|| other("the model was lost in a failed step"))
    }
}

impl crate::Stepper for Stepper<'_> {
    fn step(&mut self, step: usize) -> Result<Vec<f64>, RunError> {
        let mut rng = ChaCha8Rng::seed_from_u64(self.config.seed ^ 0xF6D);
        rng.set_stream(step as u64 + 1);
        let n = self.data.train.len();
        let b = self.config.batch_size.min(n);
        let picks: Vec<usize> = (0..b).map(|_| rng.random_range(0..n)).collect();
        let x = batch(&self.data.train, &picks, self.config, &self.device);
        let model = self.model.take().ok_or_else(|| other("the model was lost in a failed step"))?;
        let loss = reconstruction_loss(model.forward(x.clone()), x);
        let value = f64::from(loss.clone().into_scalar::<f32>()) / b as f64;
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        self.model = Some(self.optim.step(self.config.learning_rate, model, grads));
        Ok(vec![value])
    }

    fn validate(&mut self) -> f64 {
        self.model().map_or(f64::NAN, |m| validation(&m.valid(), self.data, self.config))
    }

    fn save(&self, dir: &Path) -> Result<(), RunError> {
        self.model()?.clone().save_file(dir.join("fgd.bpk")).map_err(other)?;
        self.optim.save(dir.join("optim.bpk")).map_err(other)
    }

    fn load(&mut self, dir: &Path) -> Result<(), RunError> {
        let model = self.model.take().ok_or_else(|| other("the model was lost in a failed step"))?;
        self.model = Some(model.try_load_file(dir.join("fgd.bpk")).map_err(other)?);
        self.optim = std::mem::replace(&mut self.optim, adam()).load(dir.join("optim.bpk")).map_err(other)?;
        Ok(())
    }
}
