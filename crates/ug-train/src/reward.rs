//! The reward-model stage (SPEC §7.1, §7.3): demonstrations ranked by corruption, and the
//! pairwise ranking loss.
//!
//! Every 36-frame latent window (even starts, so its 18 gesture units are the take's units
//! [s/2, s/2 + 18)) gives a state — its 4.8 s of FBANK96 interpolated to 18 frames, standardised —
//! and its ground-truth units from the VQ-VAE. Each window is stored at five corruption levels,
//! K ∈ {18, 13, 9, 4, 0} units replaced by uniformly random ones (noisiest first), drawn once from
//! the seed; the validation windows get their own draws. A training pair takes two distinct
//! levels and one trajectory of each (independently, so usually of different windows and speech);
//! the loss is −log σ(R(cleaner) − R(noisier)) with R the summed per-step reward. Validation is the
//! ranking error (1 − accuracy) on a fixed set of held-out pairs; the best checkpoint is exported.

use std::path::Path;

use burn::module::Module;
use burn::optim::decay::WeightDecayConfig;
use burn::optim::grad_clipping::GradientClippingConfig;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::activation::log_sigmoid;
use burn::tensor::{Device, Int, Tensor, TensorData};
use rand::seq::index::sample;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use ug_audio::{Fbank96, fbank, interpolate_frames};
use ug_data::corpus::tensors_from_bytes;
use ug_data::{Corpus, Split};
use ug_models::reward::RewardModel;

use crate::diffusion::data::standardise;
use crate::features::{SAMPLES_PER_FRAME, window_features};
use crate::retarget::encode::LatentIndex;
use crate::run::{Progress, RunDir, RunError, RunMeta, Schedule, TrainReport, run_steps};
use ug_generate::vq::VqRun;

pub use ug_config::RewardTrainConfig;

/// Ranked demonstrations: states and, per level, every window's units.
#[derive(Clone, Debug, Default)]
pub struct Trajectories {
    /// `steps × audio_dim` standardised speech state of each window.
    pub states: Vec<Vec<f32>>,
    /// `[level][window]` units (18 each); level 0 is the noisiest.
    pub codes: Vec<Vec<Vec<usize>>>,
}

/// The training and validation demonstrations with the audio statistics.
#[derive(Clone, Debug, Default)]
pub struct RewardData {
    /// Training trajectories.
    pub train: Trajectories,
    /// Validation trajectories.
    pub val: Trajectories,
    /// Per-dimension mean of the training states.
    pub audio_mean: Vec<f32>,
    /// Per-dimension standard deviation of the training states.
    pub audio_std: Vec<f32>,
}

/// Replaces `k` of `codes` (distinct positions) by uniform random units of `n`.
pub fn corrupt(codes: &[usize], k: usize, n: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
    let mut out = codes.to_vec();
    for i in sample(rng, codes.len(), k.min(codes.len())) {
        out[i] = rng.random_range(0..n);
    }
    out
}

/// Builds the demonstrations of `config` (units from its VQ-VAE run).
pub fn load(config: &RewardTrainConfig) -> Result<RewardData, RunError> {
    let dir = Path::new(&config.latents);
    let index = LatentIndex::read(dir)?;
    let vq = VqRun::open(Path::new(&config.vq_run)).map_err(|e| RunError::Other(e.to_string()))?;
    let corpus = Corpus::open(&index.corpus).map_err(|e| RunError::Other(e.to_string()))?;
    let [lo, hi] = vq.config.upper;
    let (l, steps) = (index.channels, config.model.steps);
    let window = 2 * steps;
    let fb = Fbank96::new();
    let (mut train, mut val) = (Vec::new(), Vec::new());
    for t in &index.takes {
        let path = dir.join(&t.file);
        let bytes = std::fs::read(&path).map_err(|source| RunError::Io { path: path.clone(), source })?;
        let format = |message: String| RunError::Format { path: path.clone(), message };
        let latent =
            tensors_from_bytes(&bytes).map_err(format)?.remove("latent").ok_or_else(|| format("no latent".into()))?.1;
        let frames = latent.len() / l / 2 * 2;
        if frames < window {
            continue;
        }
        let upper: Vec<f32> = (0..frames).flat_map(|f| latent[f * l + lo..f * l + hi].to_vec()).collect();
        let units = vq.encode_codes(&upper);
        let entry = corpus
            .index
            .takes
            .iter()
            .find(|c| c.name == t.name && c.skeleton == t.skeleton)
            .ok_or_else(|| RunError::Other(format!("take {} is not in the corpus", t.name)))?;
        let audio = corpus.load_take(entry).map_err(|e| RunError::Other(e.to_string()))?.audio;
        let mut s = 0;
        while s + window <= frames {
            let start = (s as f64 * SAMPLES_PER_FRAME).floor() as i64;
            let f = window_features(&fb, &audio, start, window, false);
            let state = interpolate_frames(&f, window, fbank::DIMS, steps);
            let item = (state, units[s / 2..s / 2 + steps].to_vec());
            match t.split {
                Split::Train => train.push(item),
                Split::Val => val.push(item),
                Split::Test => {}
            }
            s += 2;
        }
    }
    if train.is_empty() {
        return Err(RunError::Other(format!("no training window of {window} latent frames in {}", dir.display())));
    }
    let d = fbank::DIMS;
    let n = (train.len() * steps) as f64;
    let mut mean = vec![0.0f64; d];
    let mut var = vec![0.0f64; d];
    for (s, _) in &train {
        s.iter().enumerate().for_each(|(i, v)| mean[i % d] += f64::from(*v) / n);
    }
    for (s, _) in &train {
        s.iter().enumerate().for_each(|(i, v)| var[i % d] += (f64::from(*v) - mean[i % d]).powi(2) / n);
    }
    let audio_mean: Vec<f32> = mean.iter().map(|&m| m as f32).collect();
    let audio_std: Vec<f32> = var.iter().map(|&v| (v.sqrt() as f32).max(1e-5)).collect();
    let build = |items: Vec<(Vec<f32>, Vec<usize>)>, salt: u64| -> Trajectories {
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ salt);
        let mut out = Trajectories::default();
        let mut clean = Vec::new();
        for (mut s, c) in items {
            standardise(&mut s, &audio_mean, &audio_std);
            out.states.push(s);
            clean.push(c);
        }
        out.codes = config
            .levels
            .iter()
            .map(|&k| clean.iter().map(|c| corrupt(c, k, config.model.codes, &mut rng)).collect())
            .collect();
        out
    };
    Ok(RewardData { train: build(train, 0x7E1), val: build(val, 0x7E2), audio_mean, audio_std })
}

/// A batch of pairs: (level, window) of the noisier and of the cleaner trajectory.
fn draw_pairs(t: &Trajectories, n: usize, rng: &mut ChaCha8Rng) -> Vec<[(usize, usize); 2]> {
    let levels = t.codes.len();
    let windows = t.states.len();
    (0..n)
        .map(|_| {
            let i = rng.random_range(0..levels);
            let mut j = rng.random_range(0..levels - 1);
            if j >= i {
                j += 1;
            }
            let (a, b) = ((i, rng.random_range(0..windows)), (j, rng.random_range(0..windows)));
            if i < j { [a, b] } else { [b, a] }
        })
        .collect()
}

fn tensors(t: &Trajectories, picks: &[(usize, usize)], d: usize, device: &Device) -> (Tensor<3>, Tensor<2, Int>) {
    let steps = t.codes[0][0].len();
    let audio: Vec<f32> = picks.iter().flat_map(|&(_, w)| t.states[w].iter().copied()).collect();
    let codes: Vec<i64> = picks.iter().flat_map(|&(l, w)| t.codes[l][w].iter().map(|&c| c as i64)).collect();
    (
        Tensor::from_data(TensorData::new(audio, [picks.len(), steps, d]), device),
        Tensor::from_data(TensorData::new(codes, [picks.len(), steps]), device),
    )
}

/// Trajectory rewards of the (noisier, cleaner) halves of `pairs`.
fn pair_rewards(
    model: &RewardModel,
    t: &Trajectories,
    pairs: &[[(usize, usize); 2]],
    device: &Device,
) -> [Tensor<1>; 2] {
    let d = t.states[0].len() / t.codes[0][0].len();
    [0, 1].map(|k| {
        let picks: Vec<(usize, usize)> = pairs.iter().map(|p| p[k]).collect();
        let (a, c) = tensors(t, &picks, d, device);
        model.trajectory(a, c)
    })
}

/// Fraction of pairs whose cleaner trajectory gets the higher reward.
pub fn ranking_accuracy(model: &RewardModel, t: &Trajectories, pairs: &[[(usize, usize); 2]]) -> f64 {
    let device = ug_models::default_device();
    let mut right = 0usize;
    for chunk in pairs.chunks(256) {
        let [worse, better] = pair_rewards(model, t, chunk, &device);
        let diff = (better - worse).into_data().try_to_vec::<f32>().unwrap_or_default();
        right += diff.iter().filter(|d| **d > 0.0).count();
    }
    right as f64 / pairs.len().max(1) as f64
}

fn other(e: impl std::fmt::Display) -> RunError {
    RunError::Other(e.to_string())
}

fn adam(config: &RewardTrainConfig) -> ModuleOptimizer {
    AdamConfig::new()
        .with_weight_decay(Some(WeightDecayConfig::new(config.weight_decay as f32)))
        .with_grad_clipping(Some(GradientClippingConfig::Norm(config.grad_clip as f32)))
        .init()
}

struct Stepper<'a> {
    model: Option<RewardModel>,
    optim: ModuleOptimizer,
    data: &'a RewardData,
    config: &'a RewardTrainConfig,
    device: Device,
    val_pairs: Vec<[(usize, usize); 2]>,
    best: Option<(f64, RewardModel)>,
}

impl Stepper<'_> {
    fn model(&self) -> Result<&RewardModel, RunError> {
        self.model.as_ref().ok_or_else(|| other("the model was lost in a failed step"))
    }

    fn val_set(&self) -> &Trajectories {
        if self.data.val.states.is_empty() { &self.data.train } else { &self.data.val }
    }
}

impl crate::run::Stepper for Stepper<'_> {
    fn columns(&self) -> &'static [&'static str] {
        &["loss", "accuracy"]
    }

    fn step(&mut self, step: usize) -> Result<Vec<f64>, RunError> {
        let mut rng = ChaCha8Rng::seed_from_u64(self.config.seed ^ 0x4EA);
        rng.set_stream(step as u64 + 1);
        // Dropout draws from the device's generator: reseed it per step so resuming is exact.
        self.device.seed(rng.random::<u64>());
        let pairs = draw_pairs(&self.data.train, self.config.batch_size, &mut rng);
        let model = self.model.take().ok_or_else(|| other("the model was lost in a failed step"))?;
        let [worse, better] = pair_rewards(&model, &self.data.train, &pairs, &self.device);
        let margin = better - worse;
        let accuracy = margin.clone().into_data().try_to_vec::<f32>().map_err(|e| other(format!("{e:?}")))?;
        let accuracy = accuracy.iter().filter(|d| **d > 0.0).count() as f64 / pairs.len() as f64;
        let loss = log_sigmoid(margin).mean().neg();
        let value = f64::from(loss.clone().into_scalar::<f32>());
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        self.model = Some(self.optim.step(self.config.learning_rate, model, grads));
        Ok(vec![value, accuracy])
    }

    fn validate(&mut self) -> f64 {
        let Ok(model) = self.model() else { return f64::NAN };
        let model = model.valid();
        let error = 1.0 - ranking_accuracy(&model, self.val_set(), &self.val_pairs);
        if self.best.as_ref().is_none_or(|(b, _)| error < *b)
            && let Ok(m) = self.model()
        {
            self.best = Some((error, m.clone()));
        }
        error
    }

    fn save(&self, dir: &Path) -> Result<(), RunError> {
        self.model()?.clone().save_file(dir.join("reward.bpk")).map_err(other)?;
        self.optim.save(dir.join("optim.bpk")).map_err(other)
    }

    fn load(&mut self, dir: &Path) -> Result<(), RunError> {
        let model = self.model.take().ok_or_else(|| other("the model was lost in a failed step"))?;
        self.model = Some(model.try_load_file(dir.join("reward.bpk")).map_err(other)?);
        let fresh = adam(self.config);
        self.optim = std::mem::replace(&mut self.optim, fresh).load(dir.join("optim.bpk")).map_err(other)?;
        Ok(())
    }
}

/// What a reward training session did, with the held-out ranking accuracy of the exported model.
#[derive(Clone, Debug)]
pub struct RewardReport {
    /// The training session.
    pub training: TrainReport,
    /// Held-out pairwise ranking accuracy of the best checkpoint of this session.
    pub accuracy: f64,
    /// Training and validation windows.
    pub windows: (usize, usize),
}

/// Trains (or with `resume` continues) a reward model; exports the checkpoint with the best
/// held-out ranking accuracy of the session.
pub fn train_reward(
    run_path: &Path,
    config: &RewardTrainConfig,
    resume: bool,
    progress: &dyn Progress,
) -> Result<RewardReport, RunError> {
    let run = RunDir::new(run_path)?;
    let config = run.session_config(config, resume, |c: &mut RewardTrainConfig| &mut c.steps)?;
    config.validate()?;
    let data = load(&config).map_err(other)?;
    if !resume {
        run.write_toml("config.toml", &config)?;
        run.write_json("meta.json", &RunMeta::now("reward", config.seed))?;
        let d = data.audio_mean.len();
        let stats = [("mean", vec![d], data.audio_mean.as_slice()), ("std", vec![d], data.audio_std.as_slice())];
        run.write_tensors("audio_stats.safetensors", &stats, "fbank96 state statistics")?;
    }
    let device = ug_models::default_device().autodiff();
    let model = crate::seeded(&device, config.seed, || RewardModel::new(&config.model, &device));
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x7A1);
    let val_set = if data.val.states.is_empty() { &data.train } else { &data.val };
    let val_pairs = draw_pairs(val_set, config.val_pairs, &mut rng);
    let optim = adam(&config);
    let mut stepper =
        Stepper { model: Some(model), optim, data: &data, config: &config, device, val_pairs, best: None };
    let plan = Schedule::new("reward model losses", config.steps, config.checkpoint_every, config.keep_checkpoints);
    let training = run_steps(&run, &mut stepper, resume, &plan, progress)?;
    let best_step = training
        .losses
        .iter()
        .filter(|(s, v)| *s >= training.started_at && v.last().is_some_and(|x| x.is_finite()))
        .min_by(|a, b| a.1[2].total_cmp(&b.1[2]))
        .map(|(s, _)| s + 1);
    let (error, model) = stepper.best.clone().ok_or_else(|| other("no validation was run"))?;
    crate::weights::export(&model.valid(), &run, best_step.unwrap_or(config.steps))?;
    Ok(RewardReport { training, accuracy: 1.0 - error, windows: (data.train.states.len(), data.val.states.len()) })
}
