//! A VQ-VAE run: its configuration (`RUN/config.toml`) and the trained network with its codebook
//! in use, quantising generated upper-body latents into gesture units (SPEC §6).

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
use ug_models::vqvae::{Codebook, VqConfig, VqVae, quantise};

use crate::run::{RunDir, RunError};

fn other(e: impl std::fmt::Display) -> RunError {
    RunError::Other(e.to_string())
}

pub use ug_config::VqTrainConfig;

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
