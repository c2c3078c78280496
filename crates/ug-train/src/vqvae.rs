//! The VQ-VAE stage (SPEC §6): training on the upper-body channels of encoded latents. At
//! inference, `ug_generate::vq::VqRun` quantises generated latents into gesture units.
//!
//! ```text
//! RUN/config.toml            sizes, optimiser, the latents and their upper-body channel range
//! RUN/checkpoints/step_…/    vqvae.bpk, optim.bpk, codebook.safetensors (vectors and averages)
//! RUN/losses.csv, losses.png loss, reconstruction, commitment, perplexity, dead codes, val
//! RUN/weights.safetensors    the best checkpoint's network (lowest validation error)
//! RUN/codebook.safetensors   and its codebook
//! ```
//!
//! Training windows are 30 latent frames at stride 3 of the training split. The loss is
//! ‖x̂ − x‖₁ + α1‖Δx̂ − Δx‖₁ + α2‖Δ²x̂ − Δ²x‖₁ + β·mean((sg(e_z) − u)²) (means of absolute values);
//! the codebook follows the encoder by EMA, not by gradient. Validation is the mean per-node
//! Euclidean error of the quantised reconstruction on the validation split, and the best
//! checkpoint is the one exported.

use std::path::Path;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor, TensorData};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use ug_data::Split;
use ug_data::corpus::tensors_from_bytes;
use ug_generate::latents::LatentIndex;
use ug_models::vqvae::{Codebook, VqVae, perplexity, quantise};

use crate::run::{Progress, RunDir, RunError, RunMeta, Schedule, TrainReport, run_steps, start_session};
pub use ug_generate::vq::VqTrainConfig;
use ug_generate::vq::load_codebook;

/// Upper-body windows (`channels × window`, channel-major) of the training and validation takes.
#[derive(Clone, Debug, Default)]
pub struct VqData {
    /// Training windows.
    pub train: Vec<Vec<f32>>,
    /// Validation windows.
    pub val: Vec<Vec<f32>>,
}

/// Loads the windows of `config.latents`.
pub fn load(config: &VqTrainConfig) -> Result<VqData, RunError> {
    let dir = Path::new(&config.latents);
    let index = LatentIndex::read(dir)?;
    let (lo, hi) = (config.upper[0], config.upper[1]);
    let c = hi - lo;
    let mut out = VqData::default();
    for t in &index.takes {
        let path = dir.join(&t.file);
        let bytes = std::fs::read(&path).map_err(|source| RunError::Io { path: path.clone(), source })?;
        let format = |message: String| RunError::Format { path: path.clone(), message };
        let latent =
            tensors_from_bytes(&bytes).map_err(format)?.remove("latent").ok_or_else(|| format("no latent".into()))?.1;
        let l = index.channels;
        let frames = latent.len() / l;
        let mut s = 0;
        while s + config.window <= frames {
            let mut w = vec![0.0f32; c * config.window];
            for k in 0..config.window {
                for ch in 0..c {
                    w[ch * config.window + k] = latent[(s + k) * l + lo + ch];
                }
            }
            match t.split {
                Split::Train => out.train.push(w),
                Split::Val => out.val.push(w),
                Split::Test => {}
            }
            s += config.stride;
        }
    }
    if out.train.is_empty() {
        return Err(RunError::Other(format!(
            "no training window of {} latent frames in {}",
            config.window,
            dir.display()
        )));
    }
    Ok(out)
}

fn other(e: impl std::fmt::Display) -> RunError {
    RunError::Other(e.to_string())
}

fn batch(windows: &[Vec<f32>], picks: &[usize], c: usize, t: usize, device: &Device) -> Tensor<3> {
    let v: Vec<f32> = picks.iter().flat_map(|&i| windows[i].iter().copied()).collect();
    Tensor::from_data(TensorData::new(v, [picks.len(), c, t]), device)
}

/// Mean absolute value.
fn l1(x: Tensor<3>) -> Tensor<1> {
    x.abs().mean()
}

fn diff(x: Tensor<3>) -> Tensor<3> {
    let t = x.dims()[2];
    x.clone().narrow(2, 1, t - 1) - x.narrow(2, 0, t - 1)
}

/// Mean per-node Euclidean error of `a` against `b` (`(batch, channels, T)`, nodes of `node`
/// consecutive channels).
fn node_error(a: Tensor<3>, b: Tensor<3>, node: usize) -> f64 {
    let [n, c, t] = a.dims();
    let d = (a - b).square().reshape([n, c / node, node, t]).sum_dim(2).sqrt();
    f64::from(d.mean().into_scalar::<f32>())
}

/// Writes a codebook (vectors and moving averages) as safetensors.
fn save_codebook(run_or_dir: &Path, book: &Codebook) -> Result<(), RunError> {
    let dir = RunDir { path: run_or_dir.to_path_buf() };
    let shape = vec![book.codes, book.width];
    dir.write_tensors(
        "codebook.safetensors",
        &[
            ("vectors", shape.clone(), book.vectors.as_slice()),
            ("sum", shape, book.sum.as_slice()),
            ("count", vec![book.codes], book.count.as_slice()),
        ],
        "VQ-VAE codebook",
    )
}

fn adam(config: &VqTrainConfig) -> ModuleOptimizer {
    AdamConfig::new().with_beta_1(config.betas[0] as f32).with_beta_2(config.betas[1] as f32).init()
}

/// The network, optimiser and codebook between steps, and the best model so far.
struct Stepper<'a> {
    model: Option<VqVae>,
    optim: ModuleOptimizer,
    book: Option<Codebook>,
    data: &'a VqData,
    config: &'a VqTrainConfig,
    device: Device,
    best: Option<(f64, VqVae, Codebook)>,
}

impl Stepper<'_> {
    fn model(&self) -> Result<&VqVae, RunError> {
        self.model.as_ref().ok_or_else(|| other("the model was lost in a failed step"))
    }
}

impl crate::run::Stepper for Stepper<'_> {
    fn columns(&self) -> &'static [&'static str] {
        &["loss", "reconstruction", "commitment", "perplexity", "dead_codes"]
    }

    fn step(&mut self, step: usize) -> Result<Vec<f64>, RunError> {
        let (config, data) = (self.config, self.data);
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x7A0E);
        rng.set_stream(step as u64 + 1);
        let picks: Vec<usize> = (0..config.batch_size).map(|_| rng.random_range(0..data.train.len())).collect();
        let x = batch(&data.train, &picks, config.model.channels, config.window, &self.device);
        let model = self.model.take().ok_or_else(|| other("the model was lost in a failed step"))?;
        let u = model.encode(x.clone());
        let [b, w, t] = u.dims();
        let flat: Vec<f32> =
            u.clone().detach().swap_dims(1, 2).reshape([b * t, w]).into_data().try_to_vec::<f32>().map_err(other)?;
        let book = match self.book.take() {
            Some(book) => book,
            None => Codebook::init(config.model.codes, w, &flat, &mut rng),
        };
        let (codes, st, e) = quantise(u.clone(), &book);
        let mut book = book;
        let dead = book.update(&flat, &codes, &mut rng);
        self.book = Some(book);
        let y = model.decode(st);
        let recon = l1(y.clone() - x.clone());
        let vel = l1(diff(y.clone()) - diff(x.clone()));
        let acc = l1(diff(diff(y)) - diff(diff(x)));
        let commit = (e - u).square().mean();
        let loss = recon.clone()
            + vel * config.alpha1 as f32
            + acc * config.alpha2 as f32
            + commit.clone() * config.beta as f32;
        let scalar = |t: Tensor<1>| f64::from(t.into_scalar::<f32>());
        let values = vec![
            scalar(loss.clone()),
            scalar(recon),
            scalar(commit),
            perplexity(&codes, config.model.codes),
            dead as f64,
        ];
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        self.model = Some(self.optim.step(config.learning_rate, model, grads));
        Ok(values)
    }

    fn validate(&mut self) -> f64 {
        let (Ok(model), Some(book)) = (self.model(), self.book.as_ref()) else { return f64::NAN };
        let model = model.valid();
        let windows = if self.data.val.is_empty() { &self.data.train } else { &self.data.val };
        let device = ug_models::default_device();
        let n = windows.len().min(256);
        let mut total = 0.0;
        for chunk in (0..n).collect::<Vec<_>>().chunks(64) {
            let x = batch(windows, chunk, self.config.model.channels, self.config.window, &device);
            let (_, q, _) = quantise(model.encode(x.clone()), book);
            total += node_error(model.decode(q), x, self.config.node_channels) * chunk.len() as f64;
        }
        let val = total / n.max(1) as f64;
        if self.best.as_ref().is_none_or(|(b, _, _)| val < *b)
            && let Ok(m) = self.model()
        {
            self.best = Some((val, m.clone(), book.clone()));
        }
        val
    }

    fn save(&self, dir: &Path) -> Result<(), RunError> {
        self.model()?.clone().save_file(dir.join("vqvae.bpk")).map_err(other)?;
        self.optim.save(dir.join("optim.bpk")).map_err(other)?;
        match &self.book {
            Some(book) => save_codebook(dir, book),
            None => Ok(()),
        }
    }

    fn load(&mut self, dir: &Path) -> Result<(), RunError> {
        let model = self.model.take().ok_or_else(|| other("the model was lost in a failed step"))?;
        self.model = Some(model.try_load_file(dir.join("vqvae.bpk")).map_err(other)?);
        let fresh = adam(self.config);
        self.optim = std::mem::replace(&mut self.optim, fresh).load(dir.join("optim.bpk")).map_err(other)?;
        self.book = Some(load_codebook(dir, &self.config.model)?);
        Ok(())
    }
}

/// The best validation error of a run so far (`best.toml`), kept across resumed sessions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Best {
    step: usize,
    val: f64,
}

/// Trains (or with `resume` continues) a VQ-VAE run; exports the network and codebook of the
/// checkpoint with the lowest validation error.
pub fn train_vqvae(
    run_path: &Path,
    config: &VqTrainConfig,
    resume: bool,
    progress: &dyn Progress,
) -> Result<TrainReport, RunError> {
    let (run, config) = start_session(run_path, config, resume)?;
    let data = load(&config).map_err(other)?;
    if !resume {
        run.write_toml("config.toml", &config)?;
        run.write_json("meta.json", &RunMeta::now("vqvae", config.seed))?;
    }
    let device = ug_models::default_device().autodiff();
    let model = crate::seeded(&device, config.seed, || VqVae::new(&config.model, &device));
    let optim = adam(&config);
    let mut stepper =
        Stepper { model: Some(model), optim, book: None, data: &data, config: &config, device, best: None };
    let plan = Schedule::new("VQ-VAE losses", config.steps, config.checkpoint_every, config.keep_checkpoints);
    let previous: Option<Best> = if resume { run.read_toml("best.toml").ok() } else { None };
    let report = run_steps(&run, &mut stepper, resume, &plan, progress)?;
    // The best validation row of this session, against the best of earlier sessions.
    let session_best = report
        .losses
        .iter()
        .filter(|(s, _)| *s >= report.started_at)
        .filter_map(|(s, v)| v.last().copied().filter(|x| x.is_finite()).map(|x| (s + 1, x)))
        .min_by(|a, b| a.1.total_cmp(&b.1));
    if let (Some((step, val)), Some((_, model, book))) = (session_best, &stepper.best)
        && previous.as_ref().is_none_or(|p| val < p.val)
    {
        crate::weights::export(&model.valid(), &run, step)?;
        save_codebook(&run.path, book)?;
        run.write_toml("best.toml", &Best { step, val })?;
    }
    Ok(report)
}
