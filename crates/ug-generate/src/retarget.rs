//! A retargeting run: its configuration (`RUN/config.toml`, loss weights included), and the
//! trained run in use: encode motion to the primal latent, decode it on any of the run's
//! skeletons, retarget between them.

use std::path::Path;

use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};
use ug_models::ModelError;
use ug_models::retarget::{RetargetConfig, RetargetModel, SkeletonSpec};

use crate::run::{RunDir, RunError};

/// Everything that defines a retargeting run (`RUN/config.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RetargetTrainConfig {
    /// Network sizes.
    pub model: RetargetConfig,
    /// Windows per skeleton in each step.
    pub batch_size: usize,
    /// Adam learning rate of generator and discriminators.
    pub learning_rate: f64,
    /// Total optimisation steps.
    pub steps: usize,
    /// Steps between checkpoints.
    pub checkpoint_every: usize,
    /// Checkpoints kept on disk (the newest).
    pub keep_checkpoints: usize,
    /// Seed of initialisation, batches, augmentation and the image pools.
    pub seed: u64,
    /// Loss weights.
    pub weights: LossWeights,
    /// Window length in motion frames.
    pub window: usize,
    /// Stride between windows.
    pub stride: usize,
    /// Probability of reversing a window in time.
    pub reverse_probability: f64,
    /// Fakes kept in each discriminator's image pool.
    pub pool_size: usize,
    /// The corpus trained on.
    pub corpus: String,
    /// Smallest standard deviation of a quaternion channel's normalisation (0 in runs made before
    /// the floor existed: SPEC §2.7's statistics as they are).
    #[serde(default)]
    pub quaternion_std_floor: f64,
    /// Smallest standard deviation of a root-position channel, in cm (0 in older runs).
    #[serde(default)]
    pub root_std_floor: f64,
    /// The numerics (`compat`: networks imported from the reference's checkpoints, whose static
    /// encoder reads joint k's offset at node k, SPEC Q17; `paper` otherwise).
    #[serde(default)]
    pub profile: ug_models::RunProfile,
}

impl RetargetTrainConfig {
    /// The defaults of a preset: `paper` (SPEC §11: batch 256, Adam 2e-4) or `tiny` (for tests).
    pub fn preset(name: &str, corpus: &str) -> Option<RetargetTrainConfig> {
        let model = RetargetConfig::preset(name)?;
        let tiny = name == "tiny";
        Some(RetargetTrainConfig {
            model,
            batch_size: if tiny { 8 } else { 256 },
            learning_rate: 2e-4,
            steps: if tiny { 300 } else { 20_000 },
            checkpoint_every: if tiny { 50 } else { 500 },
            keep_checkpoints: 3,
            seed: 0,
            weights: LossWeights::shared_latent(),
            window: 64,
            stride: 32,
            reverse_probability: 0.5,
            pool_size: 50,
            corpus: corpus.to_string(),
            quaternion_std_floor: 0.02,
            root_std_floor: 1.0,
            profile: ug_models::RunProfile::Paper,
        })
    }

    /// Checks the values.
    pub fn validate(&self) -> Result<(), ModelError> {
        self.model.validate()?;
        if !self.window.is_multiple_of(4) || self.window < 16 {
            return Err(ModelError::Config(format!(
                "window must be a multiple of 4 and at least 16 frames, not {}",
                self.window
            )));
        }
        if self.batch_size < 2 {
            return Err(ModelError::Config(
                "batch_size must be at least 2 (the discriminator uses batch normalisation)".into(),
            ));
        }
        if self.checkpoint_every == 0 || self.stride == 0 {
            return Err(ModelError::Config("checkpoint_every and stride must be positive".into()));
        }
        if !(self.learning_rate > 0.0 && self.learning_rate.is_finite()) {
            return Err(ModelError::Config("learning_rate must be positive".into()));
        }
        Ok(())
    }
}

/// Weights of the loss terms (paper: 1, 1, 2, 0.25).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LossWeights {
    /// Reconstruction.
    pub rec: f64,
    /// Latent consistency.
    pub latent: f64,
    /// End-effector velocity.
    pub ee: f64,
    /// Adversarial (generator side).
    pub adv: f64,
    /// Latent distribution alignment across skeletons (0 in runs made before the term existed).
    #[serde(default)]
    pub align: f64,
    /// Chain-normalised end-effector positions of cross pairs (0 in older runs).
    #[serde(default)]
    pub ee_pos: f64,
}

impl LossWeights {
    /// The paper's four weights alone (1, 1, 2, 0.25), without the alignment terms.
    pub fn paper() -> LossWeights {
        LossWeights { rec: 1.0, latent: 1.0, ee: 2.0, adv: 0.25, align: 0.0, ee_pos: 0.0 }
    }

    /// The presets' weights: the paper's four, plus latent alignment 1 and end-effector
    /// position 1, which make the latents of different skeletons one space.
    pub fn shared_latent() -> LossWeights {
        LossWeights { align: 1.0, ee_pos: 1.0, ..LossWeights::paper() }
    }
}

/// One skeleton of a run, with its normalisation statistics.
#[derive(Clone, Debug)]
pub struct SkeletonModel {
    /// The skeleton.
    pub spec: SkeletonSpec,
    /// Per-channel mean.
    pub mean: Vec<f32>,
    /// Per-channel standard deviation.
    pub std: Vec<f32>,
}

/// A trained run loaded for inference (newest checkpoint, evaluation mode).
pub struct RetargetRun {
    /// Its configuration.
    pub config: RetargetTrainConfig,
    /// Its skeletons, in model order.
    pub skeletons: Vec<SkeletonModel>,
    /// The step of the loaded checkpoint.
    pub step: usize,
    model: RetargetModel,
    device: Device,
}

impl RetargetRun {
    /// Loads the newest checkpoint of the run at `path`.
    pub fn open(path: &Path) -> Result<RetargetRun, RunError> {
        let run = RunDir::open(path)?;
        let config: RetargetTrainConfig = run.read_toml("config.toml")?;
        let specs: Vec<SkeletonSpec> = run.read_json("skeletons.json")?;
        let device = ug_models::default_device();
        let fresh = RetargetModel::new(&config.model, &specs, config.seed, &device)?;
        let (model, step) = crate::weights::load_latest(fresh, &run, "generator.bpk")?;
        let mut skeletons = Vec::new();
        for spec in specs {
            let [mean, std] = run.read_tensors(&format!("stats/{}.safetensors", spec.name), ["mean", "std"])?;
            skeletons.push(SkeletonModel { mean, std, spec });
        }
        Ok(RetargetRun { config, skeletons, step, model, device })
    }

    /// The rest-pose unification its networks expect of a BVH file: the reference's for a compat
    /// run (SPEC §2.4, Q1, Q3), the paper's otherwise.
    pub fn unification(&self) -> ug_motion::ops::Unification {
        if self.config.profile.is_compat() {
            ug_motion::ops::Unification::Compat
        } else {
            ug_motion::ops::Unification::Paper
        }
    }

    /// The run's skeleton names, comma-separated (for messages).
    pub fn skeleton_names(&self) -> String {
        self.skeletons.iter().map(|s| s.spec.name.as_str()).collect::<Vec<_>>().join(", ")
    }

    /// The index of the skeleton named `name`.
    pub fn skeleton_index(&self, name: &str) -> Option<usize> {
        self.skeletons.iter().position(|s| s.spec.name.eq_ignore_ascii_case(name))
    }

    /// Latent channels.
    pub fn latent_channels(&self) -> usize {
        self.config.model.latent_channels()
    }

    fn statics(&self, k: usize, offsets: &[[f64; 3]]) -> ug_models::retarget::Statics {
        let input = if self.config.profile.is_compat() {
            ug_models::reference::static_input(offsets, &self.device)
        } else {
            SkeletonSpec::static_input(offsets, &self.device)
        };
        self.model.skeletons[k].statics.forward(input)
    }

    /// Encodes `frames × channels` raw (denormalised) motion of skeleton `k` (frames a multiple
    /// of 4) to `frames/4 × latent` values.
    pub fn encode(&self, k: usize, motion: &[f32]) -> Vec<f32> {
        let s = &self.skeletons[k];
        let c = s.spec.channels();
        let frames = motion.len() / c;
        let normalised: Vec<f32> = motion.iter().enumerate().map(|(i, v)| (v - s.mean[i % c]) / s.std[i % c]).collect();
        let x = Tensor::<2>::from_data(TensorData::new(normalised, [frames, c]), &self.device)
            .transpose()
            .unsqueeze_dim::<3>(0);
        let latent = self.model.skeletons[k].encoder.forward(x, &self.statics(k, &s.spec.offsets));
        let [_, l, t] = latent.dims();
        latent.reshape([l, t]).transpose().into_data().try_to_vec::<f32>().unwrap_or_default()
    }

    /// Decodes `latent_frames × latent` values on skeleton `k` (with `offsets` as its rest
    /// offsets, or its own) to `4·latent_frames × channels` raw motion.
    pub fn decode(&self, k: usize, latent: &[f32], offsets: Option<&[[f64; 3]]>) -> Vec<f32> {
        let s = &self.skeletons[k];
        let l = self.latent_channels();
        let t = latent.len() / l;
        let z = Tensor::<2>::from_data(TensorData::new(latent.to_vec(), [t, l]), &self.device)
            .transpose()
            .unsqueeze_dim::<3>(0);
        let out = self.model.skeletons[k].decoder.forward(z, &self.statics(k, offsets.unwrap_or(&s.spec.offsets)));
        let [_, c, frames] = out.dims();
        let values = out.reshape([c, frames]).transpose().into_data().try_to_vec::<f32>().unwrap_or_default();
        values.iter().enumerate().map(|(i, v)| v * s.std[i % c] + s.mean[i % c]).collect()
    }

    /// Retargets raw motion of skeleton `src` to skeleton `dst`.
    pub fn retarget(&self, src: usize, dst: usize, motion: &[f32]) -> Vec<f32> {
        self.decode(dst, &self.encode(src, motion), None)
    }
}
