//! A VQ-VAE run: its configuration (`RUN/config.toml`) and the trained network with its codebook
//! in use, quantising generated upper-body latents into gesture units (SPEC §6).

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};
use ug_models::ModelError;
use ug_models::vqvae::{Codebook, VqConfig, VqVae, quantise};

use crate::latents::LatentIndex;
use crate::run::{RunDir, RunError};

fn other(e: impl std::fmt::Display) -> RunError {
    RunError::Other(e.to_string())
}

/// Everything that defines a VQ-VAE run (`RUN/config.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VqTrainConfig {
    /// Network sizes.
    pub model: VqConfig,
    /// The latents folder written by `unigesture encode`.
    pub latents: String,
    /// The upper-body channel range of the latent, [start, end).
    pub upper: [usize; 2],
    /// Latent channels per body node.
    pub node_channels: usize,
    /// Window length in latent frames (even).
    pub window: usize,
    /// Window stride.
    pub stride: usize,
    /// Windows per step.
    pub batch_size: usize,
    /// Adam learning rate.
    pub learning_rate: f64,
    /// Adam β1 and β2.
    pub betas: [f64; 2],
    /// Weight of the velocity term.
    pub alpha1: f64,
    /// Weight of the acceleration term.
    pub alpha2: f64,
    /// Weight of the commitment term.
    pub beta: f64,
    /// Total steps.
    pub steps: usize,
    /// Steps between checkpoints and validation.
    pub checkpoint_every: usize,
    /// Checkpoints kept.
    pub keep_checkpoints: usize,
    /// Seed of initialisation, batches and code resets.
    pub seed: u64,
}

impl VqTrainConfig {
    /// A preset (`paper`: width 512, 512 codes, batch 128, Adam 1e-4 with betas 0.5/0.98, β 0.1;
    /// `small`; `tiny` for tests) for latents with this index.
    pub fn preset(name: &str, latents: &str, index: &LatentIndex) -> Option<VqTrainConfig> {
        let channels = index.upper[1] - index.upper[0];
        let model = VqConfig::preset(name, channels)?;
        let (batch_size, learning_rate, steps) = match name {
            "paper" => (128, 1e-4, 40_000),
            "small" => (64, 3e-4, 6000),
            _ => (16, 2e-3, 300),
        };
        Some(VqTrainConfig {
            model,
            latents: latents.to_string(),
            upper: index.upper,
            node_channels: index.channels / 7,
            window: 30,
            stride: 3,
            batch_size,
            learning_rate,
            betas: [0.5, 0.98],
            alpha1: 1.0,
            alpha2: 1.0,
            beta: 0.1,
            steps,
            checkpoint_every: 500,
            keep_checkpoints: 2,
            seed: 0,
        })
    }

    /// Checks the sizes.
    pub fn validate(&self) -> Result<(), ModelError> {
        let m = &self.model;
        let sizes = [
            ("channels", m.channels),
            ("width", m.width),
            ("code_width", m.code_width.unwrap_or(0)),
            ("depth", m.depth),
            ("codes", m.codes),
            ("window", self.window),
        ];
        ug_models::check_sizes("the VQ-VAE", &sizes)?;
        if m.depth > 64 || m.channels == 0 || m.width == 0 || m.codes == 0 {
            return Err(ModelError::Config(format!(
                "the VQ-VAE: {} channels, width {}, depth {} and {} codes do not make a network",
                m.channels, m.width, m.depth, m.codes
            )));
        }
        if self.window < 4 || !self.window.is_multiple_of(2) {
            return Err(ModelError::Config(format!(
                "window {} must be even and at least 4 latent frames",
                self.window
            )));
        }
        if self.upper[1] <= self.upper[0] || self.upper[1] - self.upper[0] != self.model.channels {
            return Err(ModelError::Config("the upper-body channel range does not match the model's input".into()));
        }
        if self.batch_size == 0 || self.stride == 0 || self.checkpoint_every == 0 || self.node_channels == 0 {
            return Err(ModelError::Config(
                "batch, stride, node channels and checkpoint interval must be positive".into(),
            ));
        }
        Ok(())
    }
}

/// Reads a codebook (`DIR/codebook.safetensors`) of the sizes in `config`.
pub fn load_codebook(dir: &Path, config: &VqConfig) -> Result<Codebook, RunError> {
    let [vectors, sum, count] =
        RunDir { path: dir.to_path_buf() }.read_tensors("codebook.safetensors", ["vectors", "sum", "count"])?;
    if vectors.len() != config.codes * config.code_width() || count.len() != config.codes {
        return Err(RunError::Format {
            path: dir.join("codebook.safetensors"),
            message: format!("the codebook is not {} × {}", config.codes, config.code_width()),
        });
    }
    Ok(Codebook { codes: config.codes, width: config.code_width(), vectors, sum, count })
}

/// A trained VQ-VAE, ready to quantise latents.
pub struct VqRun {
    /// Its configuration.
    pub config: VqTrainConfig,
    /// Its folder.
    pub path: PathBuf,
    /// Step of the loaded weights.
    pub step: usize,
    model: VqVae,
    book: Codebook,
    device: Device,
}

impl VqRun {
    /// Loads a run made by `unigesture train vqvae` (its best exported weights, or the newest
    /// checkpoint when nothing was exported yet).
    pub fn open(path: &Path) -> Result<VqRun, RunError> {
        let run = RunDir::open_stage(path, "vqvae", "a VQ-VAE run")?;
        let config: VqTrainConfig = run.read_toml("config.toml")?;
        config.validate().map_err(|e| other(format!("{}: {e}", path.join("config.toml").display())))?;
        let device = ug_models::default_device();
        let fresh = ug_models::seeded(&device, 0, || VqVae::new(&config.model, &device));
        let (model, step, book) = match crate::weights::import(fresh.clone(), &run)? {
            Some((m, step)) => (m, step, load_codebook(path, &config.model)?),
            None => {
                let (step, dir) = run.latest_checkpoint()?.ok_or_else(|| {
                    other(format!("{} has no weights or checkpoint yet; train it first", path.display()))
                })?;
                (fresh.try_load_file(dir.join("vqvae.bpk")).map_err(other)?, step, load_codebook(&dir, &config.model)?)
            }
        };
        Ok(VqRun { config, path: path.to_path_buf(), step, model, book, device })
    }

    /// A frozen copy of the network on `device` (the reinforcement-learning stage differentiates
    /// through the encoder on the training device).
    pub fn network_on(&self, device: &Device) -> Result<VqVae, RunError> {
        let run = RunDir::open(&self.path)?;
        let fresh = ug_models::seeded(device, 0, || VqVae::new(&self.config.model, device));
        let model = match crate::weights::import(fresh.clone(), &run)? {
            Some((m, _)) => m,
            None => {
                let (_, dir) = run.latest_checkpoint()?.ok_or_else(|| other("no weights"))?;
                fresh.try_load_file(dir.join("vqvae.bpk")).map_err(other)?
            }
        };
        Ok(model.no_grad())
    }

    /// The codebook.
    pub fn codebook(&self) -> &Codebook {
        &self.book
    }

    /// The network.
    pub fn network(&self) -> &VqVae {
        &self.model
    }

    /// The codebook size.
    pub fn codes(&self) -> usize {
        self.config.model.codes
    }

    fn upper_tensor(&self, upper: &[f32], frames: usize) -> Tensor<3> {
        let c = self.config.model.channels;
        Tensor::<2>::from_data(TensorData::new(upper.to_vec(), [frames, c]), &self.device)
            .transpose()
            .unsqueeze_dim::<3>(0)
    }

    /// The gesture units of an upper-body latent (`frames × channels`, frames even): one code per
    /// two latent frames.
    pub fn encode_codes(&self, upper: &[f32]) -> Vec<usize> {
        let frames = upper.len() / self.config.model.channels;
        let u = self.model.encode(self.upper_tensor(upper, frames));
        quantise(u, &self.book).0
    }

    /// The upper-body latent (`2·codes × channels`) of a code sequence.
    pub fn decode_codes(&self, codes: &[usize]) -> Vec<f32> {
        let w = self.config.model.code_width();
        let e = self.book.lookup(codes, &self.device).transpose().reshape([1, w, codes.len()]);
        let y = self.model.decode(e);
        let [_, c, t] = y.dims();
        y.reshape([c, t]).transpose().into_data().try_to_vec::<f32>().unwrap_or_default()
    }
}
