//! The diffusion training loop: Huber loss on x̂0 at uniformly drawn steps, condition dropout on
//! style and seed, AdamW, a validation loss on held-out windows at every checkpoint, exact resume.

use std::path::Path;

use burn::module::Module;
use burn::nn::loss::{HuberLossConfig, Reduction};
use burn::optim::{AdamWConfig, GradientsParams, ModuleOptimizer, MultiGradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use ug_models::diffusion::sampler::normal;
use ug_models::diffusion::{CosineSchedule, Denoiser};

use super::DiffusionTrainConfig;
use super::data::{DiffusionData, Windows, load};
use crate::run::{Progress, RunDir, RunError, RunMeta, Schedule, run_steps, start_session};
use ug_generate::diffusion::Standardisation;

/// What a training session did.
pub type DiffusionReport = crate::run::TrainReport;

fn other(e: impl std::fmt::Display) -> RunError {
    RunError::Other(e.to_string())
}

fn step_rng(seed: u64, step: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xD1FF);
    rng.set_stream(step as u64 + 1);
    rng
}

/// A batch of windows as tensors.
struct Batch {
    x0: Tensor<3>,
    audio: Tensor<3>,
    style: Tensor<2>,
    seed: Tensor<3>,
}

fn batch(windows: &Windows, picks: &[usize], data: &DiffusionData, seed_frames: usize, device: &Device) -> Batch {
    let b = picks.len();
    let window = windows.x0[0].len() / data.x_dim;
    let x0: Vec<f32> = picks.iter().flat_map(|&i| windows.x0[i].iter().copied()).collect();
    let audio: Vec<f32> = picks.iter().flat_map(|&i| windows.audio[i].iter().copied()).collect();
    let style: Vec<f32> =
        picks.iter().flat_map(|&i| (0..7).map(move |k| if k == windows.style[i] { 1.0 } else { 0.0 })).collect();
    let x0 = Tensor::<3>::from_data(TensorData::new(x0, [b, data.x_dim, window]), device);
    Batch {
        seed: x0.clone().narrow(2, 0, seed_frames),
        x0,
        audio: Tensor::from_data(TensorData::new(audio, [b, window, data.audio_mean.len()]), device),
        style: Tensor::from_data(TensorData::new(style, [b, 7]), device),
    }
}

/// Huber loss of the prediction at the given steps and noise.
fn loss(
    model: &Denoiser,
    batch: &Batch,
    steps: &[usize],
    noise: Vec<f32>,
    keep: (Vec<f32>, Vec<f32>),
    schedule: &CosineSchedule,
    device: &Device,
) -> Tensor<1> {
    let [b, x, t] = batch.x0.dims();
    let coef = |f: &dyn Fn(usize) -> f64| {
        Tensor::<1>::from_data(TensorData::new(steps.iter().map(|&i| f(i) as f32).collect::<Vec<_>>(), [b]), device)
            .reshape([b, 1, 1])
    };
    let (a, s) = (coef(&|i| schedule.forward_coefficients(i).0), coef(&|i| schedule.forward_coefficients(i).1));
    let eps = Tensor::<3>::from_data(TensorData::new(noise, [b, x, t]), device);
    let x_t = batch.x0.clone() * a + eps * s;
    let ones = |v: Vec<f32>| Tensor::<1>::from_data(TensorData::new(v, [b]), device);
    let cond =
        model.condition(batch.audio.clone(), batch.style.clone(), batch.seed.clone(), ones(keep.0), ones(keep.1));
    let pred = model.forward(x_t, steps, &cond);
    HuberLossConfig::new(1.0).init().forward(pred, batch.x0.clone(), Reduction::Mean)
}

/// Validation loss: every validation window (at most 64) with steps and noise from a fixed seed,
/// full conditions, dropout off.
fn validation(model: &Denoiser, data: &DiffusionData, config: &DiffusionTrainConfig, schedule: &CosineSchedule) -> f64 {
    let windows = if data.val.is_empty() { &data.train } else { &data.val };
    let n = windows.len().min(64);
    let device = ug_models::default_device();
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x7A1);
    let mut total = 0.0;
    for chunk in (0..n).collect::<Vec<_>>().chunks(16) {
        let b = batch(windows, chunk, data, config.model.seed_frames, &device);
        let steps: Vec<usize> = chunk.iter().map(|_| rng.random_range(0..1000)).collect();
        let noise = normal(&mut rng, chunk.len() * data.x_dim * config.model.window);
        let l = loss(model, &b, &steps, noise, (vec![1.0; chunk.len()], vec![1.0; chunk.len()]), schedule, &device);
        total += f64::from(l.into_scalar::<f32>()) * chunk.len() as f64;
    }
    total / n.max(1) as f64
}

fn save_stats(run: &RunDir, data: &DiffusionData) -> Result<(), RunError> {
    let (d, x) = (data.audio_mean.len(), data.x_dim);
    let audio = [("mean", vec![d], data.audio_mean.as_slice()), ("std", vec![d], data.audio_std.as_slice())];
    run.write_tensors("audio_stats.safetensors", &audio, "fbank96")?;
    let x0 = [("mean", vec![x], data.x0_mean.as_slice()), ("scale", vec![x], data.x0_scale.as_slice())];
    run.write_tensors("x0_mean.safetensors", &x0, "average gesture and target scale")
}

/// The training and validation windows a configuration describes.
fn data_of(config: &DiffusionTrainConfig) -> Result<DiffusionData, RunError> {
    match init_run(config)? {
        // A fine-tuned network keeps the inputs it was trained on: its run's statistics.
        Some((dir, init)) => load(Path::new(&config.latents), config, Some(&Standardisation::read(&dir, &init)?)),
        None => load(Path::new(&config.latents), config, None),
    }
}

/// The run `config.init` names, checked to have the same network sizes.
fn init_run(config: &DiffusionTrainConfig) -> Result<Option<(RunDir, DiffusionTrainConfig)>, RunError> {
    if config.init.is_empty() {
        return Ok(None);
    }
    let dir = RunDir::open_stage(&config.init, "diffusion", "a diffusion run")?;
    let init: DiffusionTrainConfig = dir.read_toml("config.toml")?;
    if init.model != config.model || init.standardise_target != config.standardise_target {
        return Err(other(format!(
            "{}: its network sizes or target standardisation differ from this run's; fine-tune with the same preset and options",
            dir.path.display()
        )));
    }
    Ok(Some((dir, init)))
}

/// Seconds of each of `runs` training steps (after one untimed) of a freshly initialised
/// denoiser of `model` sizes on random windows of `batch`: forward, Huber loss on x0, backward and
/// AdamW, exactly as [`train_diffusion`] steps. For benchmarks.
pub fn time_training_steps(
    model: &ug_models::diffusion::DenoiserConfig,
    batch_size: usize,
    runs: usize,
) -> Result<Vec<f64>, RunError> {
    let device = ug_models::default_device().autodiff();
    device.seed(1);
    let schedule = CosineSchedule::new();
    let mut net = Some(Denoiser::new(model, &device).map_err(other)?);
    let mut optim: ModuleOptimizer = AdamWConfig::new().init();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let (b, x, t) = (batch_size, model.x_dim, model.window);
    let random = |rng: &mut ChaCha8Rng, shape: [usize; 3]| {
        Tensor::<3>::from_data(TensorData::new(normal(rng, shape.iter().product()), shape), &device)
    };
    let mut times = Vec::with_capacity(runs);
    // As in `run_steps`: freed buffers are kept for the next step where `ReuseAlloc` is installed.
    let _keep = crate::alloc::KeepFreed::new();
    for run in 0..=runs {
        let x0 = random(&mut rng, [b, x, t]);
        let batch = Batch {
            seed: x0.clone().narrow(2, 0, model.seed_frames),
            x0,
            audio: random(&mut rng, [b, t, model.audio_dim]),
            style: Tensor::<3>::ones([b, 7, 1], &device).reshape([b, 7]) / 7.0,
        };
        let steps: Vec<usize> = (0..b).map(|_| rng.random_range(0..1000)).collect();
        let noise = normal(&mut rng, b * x * t);
        let clock = std::time::Instant::now();
        let m = net.take().ok_or_else(|| other("the model was lost in a failed step"))?;
        let l = loss(&m, &batch, &steps, noise, (vec![1.0; b], vec![1.0; b]), &schedule, &device);
        let grads = GradientsParams::from_grads(l.backward(), &m);
        net = Some(optim.step(1e-4, m, grads));
        if run > 0 {
            times.push(clock.elapsed().as_secs_f64());
        }
    }
    Ok(times)
}

/// The validation loss (fixed noise and steps, as logged during training) of `model` on the
/// held-out windows of the run's latents.
pub fn validation_loss(model: &Denoiser, config: &DiffusionTrainConfig) -> Result<f64, RunError> {
    let data = data_of(config)?;
    Ok(validation(model, &data, config, &CosineSchedule::new()))
}

/// The denoiser and its optimiser between steps.
struct Stepper<'a> {
    /// Always present between steps (moved through the optimiser during one).
    model: Option<Denoiser>,
    optim: ModuleOptimizer,
    data: &'a DiffusionData,
    config: &'a DiffusionTrainConfig,
    schedule: CosineSchedule,
    /// The autodiff devices the batch is shared between; the model lives on the first.
    devices: Vec<Device>,
}

/// Trains (or with `resume` continues) the denoiser of `run` on the process's device
/// ([`ug_models::default_device`]).
pub fn train_diffusion(
    run_path: &Path,
    config: &DiffusionTrainConfig,
    resume: bool,
    progress: &dyn Progress,
) -> Result<DiffusionReport, RunError> {
    train_diffusion_on(run_path, config, resume, progress, &[ug_models::default_device()])
}

/// [`train_diffusion`] data-parallel on `devices`: each step's batch is split between them in
/// order (sizes differing by at most one window), each device's replica computes its share's
/// loss (weighted by its share of the batch) and gradients, and burn's optimiser gathers and
/// sums the gradients across devices ([`ModuleOptimizer::step_multi`]). The loss curve is the
/// one-device run's with the same global batch, up to floating-point summation order and the
/// per-device dropout masks. The model is kept on the first device (validation runs there).
pub fn train_diffusion_on(
    run_path: &Path,
    config: &DiffusionTrainConfig,
    resume: bool,
    progress: &dyn Progress,
    devices: &[Device],
) -> Result<DiffusionReport, RunError> {
    let (run, config) = start_session(run_path, config, resume)?;
    let devices = crate::run::training_devices(devices, config.batch_size)?;
    let data = data_of(&config)?;
    if data.x_dim != config.model.x_dim || data.audio_mean.len() != config.model.audio_dim {
        return Err(other(format!(
            "the latents give x0 width {} and audio width {}, the model expects {} and {}",
            data.x_dim,
            data.audio_mean.len(),
            config.model.x_dim,
            config.model.audio_dim
        )));
    }
    if !resume {
        run.write_toml("config.toml", &config)?;
        run.write_json("meta.json", &RunMeta::now("diffusion", config.seed))?;
        save_stats(&run, &data)?;
    }
    let device = devices[0].clone();
    device.seed(config.seed);
    let schedule = CosineSchedule::new();
    let mut model = Denoiser::new(&config.model, &device).map_err(other)?;
    if let Some((dir, _)) = init_run(&config)?.filter(|_| !resume) {
        model = ug_generate::weights::load_latest(model, &dir, "denoiser.bpk")?.0;
    }
    let optim: ModuleOptimizer =
        AdamWConfig::new().with_weight_decay(config.weight_decay as f32).with_beta_1(0.9).with_beta_2(0.999).init();
    let mut stepper = Stepper { model: Some(model), optim, data: &data, config: &config, schedule, devices };
    let plan = Schedule::new("diffusion losses", config.steps, config.checkpoint_every, config.keep_checkpoints);
    let report = run_steps(&run, &mut stepper, resume, &plan, progress)?;
    crate::weights::export(&stepper.model()?.valid(), &run, report.started_at + report.steps_run)?;
    Ok(report)
}

impl Stepper<'_> {
    fn model(&self) -> Result<&Denoiser, RunError> {
        self.model.as_ref().ok_or_else(|| other("the model was lost in a failed step"))
    }
}

impl crate::run::Stepper for Stepper<'_> {
    fn step(&mut self, step: usize) -> Result<Vec<f64>, RunError> {
        let (config, data) = (self.config, self.data);
        let mut rng = step_rng(config.seed, step);
        // Dropout draws from the devices' generators: reseed them per step so resuming is exact.
        let dropout_seed = rng.random::<u64>();
        let picks: Vec<usize> = (0..config.batch_size).map(|_| rng.random_range(0..data.train.len())).collect();
        let steps: Vec<usize> = picks.iter().map(|_| rng.random_range(0..1000)).collect();
        let keep = |rng: &mut ChaCha8Rng| {
            picks
                .iter()
                .map(|_| if rng.random_bool(config.condition_dropout) { 0.0 } else { 1.0 })
                .collect::<Vec<f32>>()
        };
        let keep_style = keep(&mut rng);
        let keep_seed = keep(&mut rng);
        let per_window = data.x_dim * config.model.window;
        let noise = normal(&mut rng, picks.len() * per_window);
        let model = self.model.take().ok_or_else(|| other("the model was lost in a failed step"))?;
        let mut grads = MultiGradientsParams::default();
        let mut losses = Vec::with_capacity(self.devices.len());
        for (k, (device, range)) in
            self.devices.iter().zip(crate::run::shards(picks.len(), self.devices.len())).enumerate()
        {
            device.seed(if k == 0 { dropout_seed } else { dropout_seed ^ (k as u64).wrapping_mul(0x9E37_79B9) });
            let replica = if k == 0 { model.clone() } else { model.clone().fork(device) };
            let b = batch(&data.train, &picks[range.clone()], data, config.model.seed_frames, device);
            let part = |v: &[f32]| v[range.clone()].to_vec();
            let noise = noise[range.start * per_window..range.end * per_window].to_vec();
            let mut l = loss(
                &replica,
                &b,
                &steps[range.clone()],
                noise,
                (part(&keep_style), part(&keep_seed)),
                &self.schedule,
                device,
            );
            if self.devices.len() > 1 {
                l = l * (range.len() as f64 / picks.len() as f64);
            }
            grads.grads.push((GradientsParams::from_grads(l.clone().backward(), &replica), device.clone()));
            losses.push(l);
        }
        let value = losses.into_iter().map(|l| f64::from(l.into_scalar::<f32>())).sum();
        let model = if self.devices.len() == 1 {
            let (g, _) = grads.grads.pop().ok_or_else(|| other("no gradients"))?;
            self.optim.step(config.learning_rate, model, g)
        } else {
            self.optim.step_multi(config.learning_rate, model, grads).fork(&self.devices[0])
        };
        self.model = Some(model);
        Ok(vec![value])
    }

    fn validate(&mut self) -> f64 {
        self.model().map_or(f64::NAN, |m| validation(&m.valid(), self.data, self.config, &self.schedule))
    }

    fn save(&self, dir: &Path) -> Result<(), RunError> {
        self.model()?.clone().save_file(dir.join("denoiser.bpk")).map_err(other)?;
        self.optim.save(dir.join("optim.bpk")).map_err(other)
    }

    fn load(&mut self, dir: &Path) -> Result<(), RunError> {
        let model = self.model.take().ok_or_else(|| other("the model was lost in a failed step"))?;
        self.model = Some(model.try_load_file(dir.join("denoiser.bpk")).map_err(other)?);
        let fresh = AdamWConfig::new().init();
        self.optim = std::mem::replace(&mut self.optim, fresh).load(dir.join("optim.bpk")).map_err(other)?;
        Ok(())
    }
}
