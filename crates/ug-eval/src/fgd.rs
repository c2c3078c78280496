//! The FGD feature network (SPEC §9.3): a convolutional autoencoder over windows of joint
//! positions whose 32-d bottleneck is the feature space of the Fréchet gesture distance.
//!
//! Input `(B, window, 3·J)`, raw centimetres. Encoder: three Conv1d + BatchNorm + LeakyReLU(0.2)
//! (kernels 3, 3, 4 with stride 2), a fourth Conv1d, then Linear 256 and 128 with BatchNorm and
//! an activation, and Linear → 32. Decoder: Linear 64 (BatchNorm, activation), Linear to
//! `(4, window)`, two ConvTranspose1d + BatchNorm + LeakyReLU(0.2), two Conv1d. For the default
//! 120 frames time runs 120 → 118 → 116 → 57 → 55 and the flattened size is 1760.
//!
//! The fully connected activation is LeakyReLU(0.2) (the paper); the reference passed a boolean
//! as the slope, i.e. 1.0, the identity (Q50): `slope = 1.0` reproduces it.
//!
//! Training (`unigesture train fgd`): ground-truth windows with stride 10, Adam (lr 4e-4,
//! betas 0.5 and 0.999), batch 64, per sample the mean L1 reconstruction error plus the mean L1
//! error of its frame differences, summed over the batch; 100 epochs by default. Batches are
//! drawn at random from a generator seeded by the step, so `--resume` is exact. A validation loss
//! on held-out windows is logged at every checkpoint.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::nn::conv::{Conv1d, Conv1dConfig, ConvTranspose1d, ConvTranspose1dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, Linear, LinearConfig};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::activation::leaky_relu;
use burn::tensor::{Device, Tensor, TensorData};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use ug_train::run::{Progress, RunDir, RunError, RunMeta, Schedule, run_steps};

use crate::Positions;
use crate::load::Layout;

/// Feature size.
pub const FEATURES: usize = 32;

/// Configuration of an FGD feature network and its training (`config.toml` of its run).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FgdConfig {
    /// Joints of the positions (the input is 3·joints wide).
    pub joints: usize,
    /// Their names, in order: evaluated motions must have the same joints.
    pub joint_names: Vec<String>,
    /// Frames per window (120 = 4 s at 30 fps).
    pub window: usize,
    /// Window stride of the training data.
    pub train_stride: usize,
    /// Window stride when computing features for the metric.
    pub eval_stride: usize,
    /// Slope of the fully connected layers' leaky ReLU (0.2 paper, 1.0 the reference's identity).
    pub slope: f64,
    /// Windows per step.
    pub batch_size: usize,
    /// Adam learning rate.
    pub learning_rate: f64,
    /// Total steps.
    pub steps: usize,
    /// Steps between checkpoints and validation losses.
    pub checkpoint_every: usize,
    /// Checkpoints kept.
    pub keep_checkpoints: usize,
    /// Seed of initialisation and batches.
    pub seed: u64,
    /// Where the ground truth comes from: a corpus folder or a folder of BVH files.
    pub source: String,
    /// The corpus skeleton (empty for a BVH folder).
    pub skeleton: String,
    /// The joints of corpus takes.
    pub layout: Layout,
    /// Standardise each joint coordinate with the training set's mean and standard deviation
    /// before the network (off in networks made before the option, and in the reference, which
    /// reads raw centimetres): without it the network spends its 32 features on the large,
    /// slow coordinates and barely sees legs that stand wrong or a lower body that stopped.
    #[serde(default)]
    pub standardise: bool,
    /// Per-coordinate mean of the training set (`3·joints`, empty until fitted).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub input_mean: Vec<f64>,
    /// Per-coordinate standard deviation, at least [`MIN_INPUT_STD`] cm.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub input_std: Vec<f64>,
}

/// Smallest standard deviation a standardised coordinate is divided by, in cm.
pub const MIN_INPUT_STD: f64 = 0.5;

impl FgdConfig {
    /// The reference's settings for `joints` joints (steps are set from the data: 100 epochs).
    pub fn paper(joint_names: Vec<String>) -> FgdConfig {
        FgdConfig {
            joints: joint_names.len(),
            joint_names,
            window: 120,
            train_stride: 10,
            eval_stride: 60,
            slope: 0.2,
            batch_size: 64,
            learning_rate: 4e-4,
            steps: 0,
            checkpoint_every: 500,
            keep_checkpoints: 2,
            seed: 0,
            source: String::new(),
            skeleton: String::new(),
            layout: Layout::Skeleton,
            standardise: true,
            input_mean: Vec::new(),
            input_std: Vec::new(),
        }
    }

    /// With [`FgdConfig::standardise`], fits the per-coordinate statistics on `train` (every
    /// frame of every sequence); otherwise clears them.
    pub fn fit_input(&mut self, train: &[Positions]) {
        self.input_mean.clear();
        self.input_std.clear();
        let Some(d) = train.first().map(|p| 3 * p.joints()) else { return };
        if !self.standardise || d == 0 {
            return;
        }
        let (mut sum, mut sq, mut n) = (vec![0.0; d], vec![0.0; d], 0.0);
        for p in train.iter().filter(|p| 3 * p.joints() == d) {
            for row in p.data.chunks_exact(d) {
                for (k, v) in row.iter().enumerate() {
                    sum[k] += v;
                    sq[k] += v * v;
                }
                n += 1.0;
            }
        }
        let n = f64::max(n, 1.0);
        self.input_mean = sum.iter().map(|s| s / n).collect();
        self.input_std =
            sq.iter().zip(&self.input_mean).map(|(q, m)| (q / n - m * m).max(0.0).sqrt().max(MIN_INPUT_STD)).collect();
    }

    /// A window's values as the network reads them (standardised when fitted).
    fn input(&self, values: &[f64]) -> Vec<f32> {
        let d = self.input_mean.len();
        if d == 0 {
            return values.iter().map(|&v| v as f32).collect();
        }
        values.iter().enumerate().map(|(i, v)| ((v - self.input_mean[i % d]) / self.input_std[i % d]) as f32).collect()
    }

    /// Checks sizes.
    pub fn validate(&self) -> Result<(), String> {
        if !self.input_mean.is_empty()
            && (self.input_mean.len() != 3 * self.joints || self.input_std.len() != 3 * self.joints)
        {
            return Err("the input statistics do not match the joint count".into());
        }
        if self.window < 16 {
            return Err(format!("window {} is too short (at least 16 frames)", self.window));
        }
        if self.joints == 0 || self.joint_names.len() != self.joints {
            return Err("the joint list is empty or does not match the joint count".into());
        }
        if self.batch_size < 2 {
            return Err("batch normalisation needs batches of at least 2 windows".into());
        }
        if self.train_stride == 0 || self.eval_stride == 0 || self.checkpoint_every == 0 {
            return Err("strides and the checkpoint interval must be positive".into());
        }
        Ok(())
    }

    /// Time length after the encoder's convolutions.
    pub fn encoded_frames(&self) -> usize {
        (self.window - 4 - 4) / 2 + 1 - 2
    }
}

/// Window starts 0, stride, … below `frames − window`: the reference's enumeration, which leaves
/// out the final exact-fit window (Q57).
pub fn window_starts(frames: usize, window: usize, stride: usize) -> Vec<usize> {
    (0..frames.saturating_sub(window)).step_by(stride.max(1)).collect()
}

/// The autoencoder.
#[derive(Module, Debug)]
pub struct FgdNet {
    enc_conv: Vec<Conv1d>,
    enc_conv_bn: Vec<BatchNorm>,
    enc_fc: Vec<Linear>,
    enc_fc_bn: Vec<BatchNorm>,
    dec_fc: Vec<Linear>,
    dec_fc_bn: BatchNorm,
    dec_up: Vec<ConvTranspose1d>,
    dec_up_bn: Vec<BatchNorm>,
    dec_conv: Vec<Conv1d>,
    slope: f64,
    window: usize,
}

/// A network initialised from the device generator seeded with `seed` (the same seed gives the
/// same weights whatever else runs at the time).
pub fn seeded_net(config: &FgdConfig, device: &Device, seed: u64) -> FgdNet {
    ug_train::seeded(device, seed, || FgdNet::new(config, device))
}

fn bn1(x: &BatchNorm, v: Tensor<2>) -> Tensor<2> {
    let [b, f] = v.dims();
    x.forward(v.reshape([b, f, 1])).reshape([b, f])
}

impl FgdNet {
    /// A randomly initialised network (from the device's generator; see [`seeded_net`]).
    pub fn new(config: &FgdConfig, device: &Device) -> FgdNet {
        let c = 3 * config.joints;
        let conv = |i, o, k| Conv1dConfig::new(i, o, k).init(device);
        let bn = |n| BatchNormConfig::new(n).init(device);
        let fc = |i, o| LinearConfig::new(i, o).init(device);
        let flat = 32 * config.encoded_frames();
        FgdNet {
            enc_conv: vec![
                conv(c, 32, 3),
                conv(32, 64, 3),
                Conv1dConfig::new(64, 64, 4).with_stride(2).init(device),
                conv(64, 32, 3),
            ],
            enc_conv_bn: vec![bn(32), bn(64), bn(64)],
            enc_fc: vec![fc(flat, 256), fc(256, 128), fc(128, FEATURES)],
            enc_fc_bn: vec![bn(256), bn(128)],
            dec_fc: vec![fc(FEATURES, 64), fc(64, 4 * config.window)],
            dec_fc_bn: bn(64),
            dec_up: vec![
                ConvTranspose1dConfig::new([4, 32], 3).init(device),
                ConvTranspose1dConfig::new([32, 32], 3).init(device),
            ],
            dec_up_bn: vec![bn(32), bn(32)],
            dec_conv: vec![conv(32, 32, 3), conv(32, c, 3)],
            slope: config.slope,
            window: config.window,
        }
    }

    /// Features `(B, 32)` of windows `(B, window, 3·J)`.
    pub fn encode(&self, x: Tensor<3>) -> Tensor<2> {
        let mut h = x.swap_dims(1, 2);
        for (conv, bn) in self.enc_conv.iter().zip(&self.enc_conv_bn) {
            h = leaky_relu(bn.forward(conv.forward(h)), 0.2);
        }
        let h = self.enc_conv[3].forward(h);
        let [b, ch, t] = h.dims();
        let mut f = h.reshape([b, ch * t]);
        for (fc, bn) in self.enc_fc.iter().zip(&self.enc_fc_bn) {
            f = leaky_relu(bn1(bn, fc.forward(f)), self.slope);
        }
        self.enc_fc[2].forward(f)
    }

    /// Reconstruction `(B, window, 3·J)` of features `(B, 32)`.
    pub fn decode(&self, z: Tensor<2>) -> Tensor<3> {
        let b = z.dims()[0];
        let h = leaky_relu(bn1(&self.dec_fc_bn, self.dec_fc[0].forward(z)), self.slope);
        let mut h = self.dec_fc[1].forward(h).reshape([b, 4, self.window]);
        for (up, bn) in self.dec_up.iter().zip(&self.dec_up_bn) {
            h = leaky_relu(bn.forward(up.forward(h)), 0.2);
        }
        let h = self.dec_conv[0].forward(h);
        self.dec_conv[1].forward(h).swap_dims(1, 2)
    }

    /// Encode then decode.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        self.decode(self.encode(x))
    }
}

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
    /// Windows of sequences for training (`train_stride`) and validation.
    pub fn from_sequences(train: &[Positions], val: &[Positions], config: &FgdConfig) -> FgdData {
        let windows = |seqs: &[Positions]| -> Vec<Vec<f32>> {
            seqs.iter()
                .flat_map(|p| {
                    window_starts(p.frames(), config.window, config.train_stride).into_iter().map(move |s| {
                        let w = 3 * p.joints();
                        config.input(&p.data[s * w..(s + config.window) * w])
                    })
                })
                .collect()
        };
        FgdData { train: windows(train), val: windows(val) }
    }
}

fn batch(windows: &[Vec<f32>], picks: &[usize], config: &FgdConfig, device: &Device) -> Tensor<3> {
    let values: Vec<f32> = picks.iter().flat_map(|&i| windows[i].iter().copied()).collect();
    Tensor::from_data(TensorData::new(values, [picks.len(), config.window, 3 * config.joints]), device)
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
pub type FgdReport = ug_train::TrainReport;

/// The reference's optimiser: Adam with betas (0.5, 0.999).
fn adam() -> ModuleOptimizer {
    AdamConfig::new().with_beta_1(0.5).with_beta_2(0.999).init()
}

/// Trains (or with `resume` continues) the FGD network of `run` on `data`.
pub fn train_fgd(
    run_path: &Path,
    config: &FgdConfig,
    resume: bool,
    data: &FgdData,
    progress: &dyn Progress,
) -> Result<FgdReport, RunError> {
    let run = RunDir::new(run_path)?;
    let config = run.session_config(config, resume, |c: &mut FgdConfig| &mut c.steps)?;
    config.validate().map_err(other)?;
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
    let plan = Schedule {
        steps: config.steps,
        checkpoint_every: config.checkpoint_every,
        keep: config.keep_checkpoints,
        title: "FGD autoencoder losses",
    };
    let report = run_steps(&run, &mut stepper, resume, &plan, progress)?;
    ug_train::weights::export(&stepper.model()?.valid(), &run, report.started_at + report.steps_run)?;
    Ok(report)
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

impl Stepper<'_> {
    fn model(&self) -> Result<&FgdNet, RunError> {
        self.model.as_ref().ok_or_else(|| other("the model was lost in a failed step"))
    }
}

impl ug_train::Stepper for Stepper<'_> {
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

/// A trained FGD network, ready to compute features.
pub struct FgdRun {
    /// Its configuration.
    pub config: FgdConfig,
    /// Its folder.
    pub path: PathBuf,
    /// Step of the loaded weights.
    pub step: usize,
    model: FgdNet,
    device: Device,
}

impl FgdRun {
    /// Loads the run made by `unigesture train fgd` (its exported weights or newest checkpoint).
    pub fn open(path: &Path) -> Result<FgdRun, RunError> {
        let run = RunDir::open(path)?;
        if let Ok(meta) = run.read_json::<RunMeta>("meta.json")
            && meta.stage != "fgd"
        {
            return Err(other(format!(
                "{} is a '{}' run, not an FGD network; pass the run made by `train fgd`",
                path.display(),
                meta.stage
            )));
        }
        let config: FgdConfig = run.read_toml("config.toml")?;
        config.validate().map_err(other)?;
        let device = ug_models::default_device();
        let (model, step) = ug_train::weights::load_latest(seeded_net(&config, &device, 0), &run, "fgd.bpk")?;
        Ok(FgdRun { config, path: path.to_path_buf(), step, model, device })
    }

    /// A network with random weights (seeded), for benchmarks and tests.
    pub fn untrained(config: FgdConfig, seed: u64) -> FgdRun {
        let device = ug_models::default_device();
        let model = seeded_net(&config, &device, seed);
        FgdRun { config, path: PathBuf::new(), step: 0, model, device }
    }

    /// Checks that a sequence has this network's joints.
    pub fn check(&self, p: &Positions) -> Result<(), String> {
        if p.joints() != self.config.joints {
            return Err(format!(
                "the FGD network {} was trained on {} joints ({}, layout {:?}), this motion has {}",
                self.path.display(),
                self.config.joints,
                if self.config.skeleton.is_empty() { "BVH folder" } else { &self.config.skeleton },
                self.config.layout,
                p.joints()
            ));
        }
        Ok(())
    }

    /// The 32-d features of a sequence's windows (stride `eval_stride`; none for a sequence no
    /// longer than the window, Q57). A sequence in the virtual-joint layout of `generate` (the
    /// network's joints plus `_virtual` ones) is read at the network's joints.
    pub fn features(&self, p: &Positions) -> Result<Vec<Vec<f64>>, String> {
        let names = &self.config.joint_names;
        let selected;
        // Only the virtual joints may be left out: another skeleton that shares joint names is
        // still another skeleton.
        let virtual_only = p.names.iter().all(|n| n.ends_with("_virtual") || names.contains(n));
        let p = if p.names != *names && !names.is_empty() && virtual_only && names.iter().all(|n| p.find(n).is_some()) {
            let joints: Vec<usize> = names.iter().filter_map(|n| p.find(n)).collect();
            selected = crate::load::select_joints(p, &joints);
            &selected
        } else {
            p
        };
        self.check(p)?;
        let c = &self.config;
        let w = 3 * p.joints();
        let windows: Vec<Vec<f32>> = window_starts(p.frames(), c.window, c.eval_stride)
            .into_iter()
            .map(|s| c.input(&p.data[s * w..(s + c.window) * w]))
            .collect();
        let mut out = Vec::with_capacity(windows.len());
        for chunk in (0..windows.len()).collect::<Vec<_>>().chunks(64) {
            let x = batch(&windows, chunk, c, &self.device);
            let f = self.model.encode(x).into_data().try_to_vec::<f32>().map_err(|e| format!("{e:?}"))?;
            out.extend(f.chunks_exact(FEATURES).map(|r| r.iter().map(|&v| f64::from(v)).collect()));
        }
        Ok(out)
    }

    /// Parameters of the network.
    pub fn parameters(&self) -> usize {
        self.model.num_params()
    }
}
