//! A retargeting run: its configuration (`RUN/config.toml`, loss weights included), and the
//! trained run in use: encode motion to the primal latent, decode it on any of the run's
//! skeletons, retarget between them.

use std::path::Path;

use burn::tensor::{Device, Tensor, TensorData};
use ug_models::retarget::{RetargetModel, SkeletonSpec};

use crate::run::{RunDir, RunError};

pub use ug_config::{LossWeights, RetargetTrainConfig};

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
        config.validate().map_err(|e| crate::diffusion::stored(&run, e))?;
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
