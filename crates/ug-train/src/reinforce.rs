//! REINFORCE fine-tuning of the denoiser (SPEC §7.4, the paper profile).
//!
//! The policy is the diffusion model followed by the frozen VQ-VAE encoder: for each code step t
//! of a generated window the encoder output u_t defines π(a_t) = softmax(−‖u_t − e_a‖²). For every
//! training take, in a seeded random order, each epoch:
//! 1. **Rollout** (no gradient): the take's speech is generated window by window with the current
//!    policy; each window keeps the input of its final denoiser call and its condition.
//! 2. **Actions**: a_t ~ π on the upper body of each window's sample.
//! 3. **Rewards** on the sampled units: R_w = Σ_t R_ψ(state_w, a_w)_t; the advantage is R_w
//!    standardised over the take's windows (mean 0, std 1; `normalise = false` keeps R_w).
//! 4. **Gradient**: the final denoiser call is recomputed with gradient (dropout off),
//!    log π(a_w) = Σ_t log softmax(−d′_t)\[a_t\], loss = −mean_w(log π(a_w)·A_w), gradient-norm clip,
//!    AdamW step.
//!
//! Every `checkpoint_every` updates the mean reward of the greedy units (the ones generation uses)
//! on the validation takes is measured with a fixed seed, and the best policy is written as a
//! diffusion run (`OUT/`, with the VQ-VAE in `OUT/vqvae`) that `generate --run OUT` uses.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::optim::grad_clipping::GradientClippingConfig;
use burn::optim::{AdamWConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::activation::log_softmax;
use burn::tensor::{Device, Int, Tensor, TensorData};
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use ug_audio::{Fbank96, fbank, interpolate_frames};
use ug_data::{Corpus, Split, Style};
use ug_models::diffusion::{Denoiser, Sampler};
use ug_models::reward::RewardModel;
use ug_models::vqvae::{Codebook, VqVae};

use crate::diffusion::data::standardise;
use crate::features::FeatureSpec;
use crate::features::window_features;
use crate::reward::RewardTrainConfig;
use crate::run::{LossLog, RunDir, RunError, RunMeta};
use ug_generate::diffusion::{DiffusionRun, DiffusionTrainConfig, GenerateOptions, WindowTrace};

pub use ug_config::ReinforceConfig;

fn other(e: impl std::fmt::Display) -> RunError {
    RunError::Other(e.to_string())
}

/// Progress callbacks.
pub trait ReinforceProgress {
    /// Training starts with this many updates.
    fn start(&self, updates: usize);
    /// An update finished with the mean reward of its sampled units.
    fn update(&self, update: usize, reward: f64);
    /// A validation reward was measured.
    fn validation(&self, update: usize, reward: f64);
}

/// What a REINFORCE run did.
#[derive(Clone, Debug)]
pub struct ReinforceReport {
    /// Mean reward of the sampled units, per update.
    pub rewards: Vec<f64>,
    /// (update, validation reward) pairs; update 0 is the starting policy.
    pub validation: Vec<(usize, f64)>,
    /// Wall time.
    pub seconds: f64,
}

/// The speech of one take with its style, and its WavLM features when the run uses them (from
/// the corpus's cache, see [`crate::features`]).
struct Take {
    audio: Vec<f32>,
    style: Style,
    features: Option<std::sync::Arc<Vec<f32>>>,
}

fn takes(config: &DiffusionTrainConfig, split: Split) -> Result<Vec<Take>, RunError> {
    let index = crate::retarget::encode::LatentIndex::read(Path::new(&config.latents)).map_err(other)?;
    let corpus = Corpus::open(&index.corpus).map_err(other)?;
    let mut out = Vec::new();
    for t in index.takes.iter().filter(|t| t.split == split) {
        let entry = corpus
            .index
            .takes
            .iter()
            .find(|c| c.name == t.name && c.skeleton == t.skeleton)
            .ok_or_else(|| other(format!("take {} is not in the corpus", t.name)))?;
        let audio = corpus.load_take(entry).map_err(other)?.audio;
        let features = match &config.features {
            FeatureSpec::Fbank96 => None,
            spec => {
                let f = crate::features::corpus_take_features(Path::new(&index.corpus), spec, &t.name, &audio)?;
                Some(std::sync::Arc::new(f))
            }
        };
        out.push(Take { audio, style: Style::ALL.get(t.style).copied().unwrap_or(Style::Neutral), features });
    }
    Ok(out)
}

/// The reward model with its state statistics.
struct Critic {
    model: RewardModel,
    mean: Vec<f32>,
    std: Vec<f32>,
    device: Device,
}

impl Critic {
    fn open(path: &Path) -> Result<Critic, RunError> {
        let run = RunDir::open(path)?;
        let config: RewardTrainConfig = run.read_toml("config.toml")?;
        config
            .validate()
            .map_err(|e| RunError::Format { path: run.path.join("config.toml"), message: e.to_string() })?;
        let device = ug_models::default_device();
        let fresh = crate::seeded(&device, 0, || RewardModel::new(&config.model, &device));
        let (model, _) = crate::weights::import(fresh, &run)?
            .ok_or_else(|| other(format!("{} has no exported weights; train it first", path.display())))?;
        let [mean, std] = run.read_tensors("audio_stats.safetensors", ["mean", "std"])?;
        Ok(Critic { model, mean, std, device })
    }

    /// The speech state (18 × 96) of the window starting at `start` in `audio`.
    fn state(&self, fb: &Fbank96, audio: &[f32], start: i64, window: usize) -> Vec<f32> {
        let f = window_features(fb, audio, start, window, false);
        let mut s = interpolate_frames(&f, window, fbank::DIMS, self.model.steps());
        standardise(&mut s, &self.mean, &self.std);
        s
    }

    /// Trajectory rewards of windows' units.
    fn rewards(&self, states: &[Vec<f32>], codes: &[Vec<usize>]) -> Vec<f64> {
        let (n, t) = (states.len(), self.model.steps());
        let a: Vec<f32> = states.iter().flatten().copied().collect();
        let c: Vec<i64> = codes.iter().flat_map(|w| w.iter().map(|&x| x as i64)).collect();
        let audio = Tensor::<3>::from_data(TensorData::new(a, [n, t, fbank::DIMS]), &self.device);
        let codes = Tensor::<2, Int>::from_data(TensorData::new(c, [n, t]), &self.device);
        let r = self.model.trajectory(audio, codes).into_data().try_to_vec::<f32>().unwrap_or_default();
        r.into_iter().map(f64::from).collect()
    }
}

/// The upper-body latent `(windows, channels, frames)` of samples `(windows, x_dim, frames)` in
/// network units.
fn upper_of(x: Tensor<3>, run: &DiffusionRun, upper: [usize; 2]) -> Tensor<3> {
    let [n, _, t] = x.dims();
    let c = upper[1] - upper[0];
    let x = x.narrow(1, upper[0], c);
    match run.target_scale() {
        Some((mean, scale)) => {
            let device = x.device();
            let m = Tensor::<1>::from_data(TensorData::new(mean[upper[0]..upper[1]].to_vec(), [c]), &device);
            let s = Tensor::<1>::from_data(TensorData::new(scale[upper[0]..upper[1]].to_vec(), [c]), &device);
            x * s.reshape([1, c, 1]).expand([n, c, t]) + m.reshape([1, c, 1]).expand([n, c, t])
        }
        None => x,
    }
}

/// log π rows `(windows·steps, codes)` = log softmax(−d) of the encoder outputs of `upper`.
fn log_policy(vq: &VqVae, book: &Codebook, upper: Tensor<3>) -> Tensor<2> {
    let u = vq.encode(upper);
    let [n, w, t] = u.dims();
    let flat = u.swap_dims(1, 2).reshape([n * t, w]);
    log_softmax(book.distances(flat).neg(), 1)
}

/// The traces' samples as `(windows, x_dim, frames)`.
fn samples(traces: &[WindowTrace], x_dim: usize, window: usize, device: &Device) -> Tensor<3> {
    let v: Vec<f32> = traces.iter().flat_map(|t| t.x0.iter().copied()).collect();
    Tensor::<3>::from_data(TensorData::new(v, [traces.len(), window, x_dim]), device).swap_dims(1, 2)
}

/// Draws one unit per row of log-probabilities.
fn draw(logp: &[f32], codes: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
    logp.chunks_exact(codes)
        .map(|row| {
            let u: f64 = rng.random();
            let mut acc = 0.0;
            for (k, lp) in row.iter().enumerate() {
                acc += f64::from(lp.exp());
                if u < acc {
                    return k;
                }
            }
            codes - 1
        })
        .collect()
}

fn argmax_rows(logp: &[f32], codes: usize) -> Vec<usize> {
    logp.chunks_exact(codes)
        .map(|r| r.iter().enumerate().fold((0, f32::MIN), |b, (k, &v)| if v > b.1 { (k, v) } else { b }).0)
        .collect()
}

/// Mean greedy-unit reward of the validation takes under `policy` (fixed seed).
fn validation_reward(run: &DiffusionRun, policy: &Denoiser, critic: &Critic, val: &[Take], steps: usize) -> f64 {
    let vq = run.vq.as_ref().map(|v| (v.network(), v.codebook(), v.config.upper));
    let Some((net, book, upper)) = vq else { return f64::NAN };
    let c = &run.config.model;
    let fb = Fbank96::new();
    let device = ug_models::default_device();
    let mut total = (0.0, 0usize);
    for (i, take) in val.iter().enumerate() {
        let options = options(take, 7000 + i as u64, steps);
        let Ok(traces) = run.rollout(policy, &take.audio, &options, &|_, _| {}) else { continue };
        let x = samples(&traces, c.x_dim, c.window, &device);
        let logp = log_policy(net, book, upper_of(x, run, upper)).into_data().try_to_vec::<f32>().unwrap_or_default();
        let codes: Vec<Vec<usize>> = argmax_rows(&logp, book.codes).chunks(c.window / 2).map(|w| w.to_vec()).collect();
        let states: Vec<Vec<f32>> =
            traces.iter().map(|t| critic.state(&fb, &take.audio, t.start_sample, c.window)).collect();
        let r = critic.rewards(&states, &codes);
        total.0 += r.iter().sum::<f64>();
        total.1 += r.len();
    }
    total.0 / total.1.max(1) as f64
}

fn options(take: &Take, seed: u64, steps: usize) -> GenerateOptions {
    GenerateOptions {
        style: take.style,
        audio_features: take.features.clone(),
        seed,
        sampler: Sampler::Ddim { steps, eta: 0.0 },
        use_vq: false,
        ..GenerateOptions::default()
    }
}

/// Writes `policy` as a diffusion run in `out` (config, statistics, weights, the VQ-VAE).
fn export(run_path: &Path, run: &DiffusionRun, policy: &Denoiser, out: &RunDir, step: usize) -> Result<(), RunError> {
    let mut config = run.config.clone();
    let retarget = PathBuf::from(&config.retarget_run);
    let retarget =
        if retarget.is_relative() && run_path.join(&retarget).is_dir() { run_path.join(retarget) } else { retarget };
    config.retarget_run = std::path::absolute(&retarget).unwrap_or(retarget).display().to_string();
    out.write_toml("config.toml", &config)?;
    out.write_json("meta.json", &RunMeta::now("diffusion", 0))?;
    for f in ["audio_stats.safetensors", "x0_mean.safetensors"] {
        std::fs::copy(run_path.join(f), out.path.join(f))
            .map_err(|source| RunError::Io { path: out.path.join(f), source })?;
    }
    if let Some(vq) = &run.vq {
        let dst = out.path.join("vqvae");
        std::fs::create_dir_all(&dst).map_err(|source| RunError::Io { path: dst.clone(), source })?;
        for f in ["config.toml", "meta.json", "weights.safetensors", "weights.toml", "codebook.safetensors"] {
            std::fs::copy(vq.path.join(f), dst.join(f)).map_err(|source| RunError::Io { path: dst.join(f), source })?;
        }
    }
    crate::weights::export(&policy.valid(), out, step)
}

/// Fine-tunes the diffusion run of `config` with REINFORCE into `out` (a new diffusion run).
pub fn train_reinforce(
    out_path: &Path,
    config: &ReinforceConfig,
    progress: &dyn ReinforceProgress,
) -> Result<ReinforceReport, RunError> {
    config.validate()?;
    let run_path = Path::new(&config.diffusion_run);
    let run = DiffusionRun::open(run_path)?;
    let vq = run.vq.as_ref().ok_or_else(|| {
        other(format!("{} has no VQ-VAE (train one into {}/vqvae)", run_path.display(), run_path.display()))
    })?;
    let critic = Critic::open(Path::new(&config.reward_run))?;
    if critic.model.steps() != run.config.model.window / 2 {
        return Err(other("the reward model's trajectories do not match the diffusion window"));
    }
    let out = RunDir::new(out_path)?;
    if out.path.join("reinforce.toml").is_file() {
        return Err(other(format!("{} already holds a REINFORCE run; choose another folder", out_path.display())));
    }
    out.write_toml("reinforce.toml", config)?;
    let c = run.config.model.clone();
    let device = ug_models::default_device().autodiff();
    // Dropout off in the gradient pass: the policy is the same network with dropout 0.
    let mut no_dropout = run.config.clone();
    no_dropout.model.dropout = 0.0;
    let fresh = Denoiser::new(&no_dropout.model, &device).map_err(other)?;
    let (mut policy, start_step) = crate::weights::load_latest(fresh, &RunDir::open(run_path)?, "denoiser.bpk")?;
    let vq_net = vq.network_on(&device)?;
    let book = vq.codebook().clone();
    let upper = vq.config.upper;
    let mut optim: ModuleOptimizer = AdamWConfig::new()
        .with_weight_decay(config.weight_decay as f32)
        .with_grad_clipping(Some(GradientClippingConfig::Norm(config.max_grad_norm as f32)))
        .init();
    let train = takes(&run.config, Split::Train)?;
    let mut val = takes(&run.config, Split::Val)?;
    if val.is_empty() {
        return Err(other("the latents have no validation takes to measure the reward on"));
    }
    val.truncate(config.val_takes.max(1));
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x2E1);
    let mut order: Vec<usize> = Vec::new();
    for _ in 0..config.epochs {
        let mut o: Vec<usize> = (0..train.len()).collect();
        o.shuffle(&mut rng);
        order.extend(o);
    }
    let fb = Fbank96::new();
    let clock = std::time::Instant::now();
    progress.start(order.len());
    let start_val = validation_reward(&run, &policy.valid(), &critic, &val, config.sampler_steps);
    progress.validation(0, start_val);
    let mut report = ReinforceReport { rewards: Vec::new(), validation: vec![(0, start_val)], seconds: 0.0 };
    let mut best = start_val;
    export(run_path, &run, &policy, &out, start_step)?;
    let mut log = LossLog::open(out.path.join("losses.csv"), &["reward", "val_reward"], 0)?;
    for (update, &ti) in order.iter().enumerate() {
        let take = &train[ti];
        // 1. Rollout with the current policy.
        let traces =
            run.rollout(&policy.valid(), &take.audio, &options(take, rng.random(), config.sampler_steps), &|_, _| {})?;
        let n = traces.len();
        // 2. Actions sampled from π on the rollout's samples.
        let inner = ug_models::default_device();
        let x = samples(&traces, c.x_dim, c.window, &inner);
        let logp = log_policy(vq.network(), vq.codebook(), upper_of(x, &run, upper))
            .into_data()
            .try_to_vec::<f32>()
            .map_err(other)?;
        let actions = draw(&logp, book.codes, &mut rng);
        let per_window: Vec<Vec<usize>> = actions.chunks(c.window / 2).map(|w| w.to_vec()).collect();
        // 3. Rewards of the sampled units, standardised over the take.
        let states: Vec<Vec<f32>> =
            traces.iter().map(|t| critic.state(&fb, &take.audio, t.start_sample, c.window)).collect();
        let rewards = critic.rewards(&states, &per_window);
        let mean = rewards.iter().sum::<f64>() / n as f64;
        let sd = (rewards.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        let adv: Vec<f32> = rewards
            .iter()
            .map(|r| if config.normalise { ((r - mean) / (sd + 1e-8)) as f32 } else { *r as f32 })
            .collect();
        // 4. The final denoiser call again, with gradient.
        let last: Vec<f32> = traces.iter().flat_map(|t| t.last_input.iter().copied()).collect();
        let x_last = Tensor::<3>::from_data(TensorData::new(last, [n, c.x_dim, c.window]), &device);
        let audio: Vec<f32> = traces.iter().flat_map(|t| t.audio.iter().copied()).collect();
        let a = Tensor::<3>::from_data(TensorData::new(audio, [n, c.window, c.audio_dim]), &device);
        let seeds: Vec<f32> = traces.iter().flat_map(|t| t.seed.iter().copied()).collect();
        let s = Tensor::<3>::from_data(TensorData::new(seeds, [n, c.seed_frames, c.x_dim]), &device).swap_dims(1, 2);
        let style: Vec<f32> = (0..n).flat_map(|_| take.style.one_hot()).collect();
        let style = Tensor::<2>::from_data(TensorData::new(style, [n, 7]), &device);
        let ones = || Tensor::<1>::ones([n], &device);
        let cond = policy.condition(a, style, s, ones(), ones());
        let steps: Vec<usize> = traces.iter().map(|t| t.last_step).collect();
        let pred = policy.forward(x_last, &steps, &cond);
        let lp = log_policy(&vq_net, &book, upper_of(pred, &run, upper));
        let idx = Tensor::<2, Int>::from_data(
            TensorData::new(actions.iter().map(|&k| k as i64).collect::<Vec<_>>(), [actions.len(), 1]),
            &device,
        );
        let chosen = lp.gather(1, idx).reshape([n, c.window / 2]).sum_dim(1).reshape([n]);
        let advantage = Tensor::<1>::from_data(TensorData::new(adv, [n]), &device);
        let loss = (chosen * advantage).mean().neg();
        let grads = GradientsParams::from_grads(loss.backward(), &policy);
        policy = optim.step(config.learning_rate, policy, grads);
        report.rewards.push(mean);
        progress.update(update + 1, mean);
        let validate = (update + 1) % config.checkpoint_every.max(1) == 0 || update + 1 == order.len();
        let val_reward = if validate {
            let v = validation_reward(&run, &policy.valid(), &critic, &val, config.sampler_steps);
            progress.validation(update + 1, v);
            report.validation.push((update + 1, v));
            if v > best {
                best = v;
                export(run_path, &run, &policy, &out, start_step + update + 1)?;
            }
            v
        } else {
            f64::NAN
        };
        log.push(update, vec![mean, val_reward]);
        log.save()?;
    }
    report.seconds = clock.elapsed().as_secs_f64();
    Ok(report)
}
