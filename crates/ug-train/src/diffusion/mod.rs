//! The diffusion stage: training the speech-driven denoiser on primal latents (SPEC §5), and
//! generating motion for any skeleton of the retargeting run.

pub mod data;
pub mod generate;
mod train;

use serde::{Deserialize, Serialize};
use ug_models::diffusion::DenoiserConfig;

pub use generate::{DiffusionRun, GenerateOptions, Generated, WindowTrace};
pub use train::{DiffusionReport, train_diffusion, validation_loss};

/// Everything that defines a diffusion run (`RUN/config.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiffusionTrainConfig {
    /// Network sizes.
    pub model: DenoiserConfig,
    /// Windows per step.
    pub batch_size: usize,
    /// AdamW learning rate.
    pub learning_rate: f64,
    /// AdamW weight decay.
    pub weight_decay: f64,
    /// Total steps.
    pub steps: usize,
    /// Steps between checkpoints (and validation).
    pub checkpoint_every: usize,
    /// Checkpoints kept.
    pub keep_checkpoints: usize,
    /// Seed of initialisation, batches, noise and condition dropout.
    pub seed: u64,
    /// Stride between training windows, in latent frames.
    pub stride: usize,
    /// Probability of dropping the style and (independently) the seed of a sample.
    pub condition_dropout: f64,
    /// Per-block standardisation of the target (SPEC Q14): each dimension minus its mean, divided
    /// by its block's scale (latent, velocity, acceleration, foot features: the RMS standard
    /// deviation of the block's dimensions). Off in `paper`, which trains on the raw target as
    /// the paper does; on in `small`, whose latents come from a small retargeting network and
    /// vary by a few hundredths — far below the unit-variance noise of the schedule.
    #[serde(default)]
    pub standardise_target: bool,
    /// Bring the audio features to the window's frames by averaging each frame's span
    /// ([`ug_audio::pool_frames`]) instead of SPEC §3.2's linear interpolation, which reads only
    /// the two feature frames next to each latent frame's position — FBANK96 has 6.8 frames
    /// (20 ms hop) per latent frame (7.5 fps) — and misses the syllable onsets in between. Off in
    /// `paper`, on in `small`.
    #[serde(default)]
    pub pool_audio: bool,
    /// Append the speech's onset strength at each of a latent frame's four motion frames to its
    /// speech features ([`crate::features::onset_columns`]), so the network can place strokes
    /// within the 133 ms a latent frame spans. Off in `paper` (the paper's conditioning) and
    /// `tiny`, on in `small`.
    #[serde(default)]
    pub onset_audio: bool,
    /// The speech features the network is conditioned on (default: FBANK96).
    #[serde(default)]
    pub features: crate::features::FeatureSpec,
    /// The corpus (audio).
    pub corpus: String,
    /// The encoded latents (`latents.json`'s folder).
    pub latents: String,
    /// The retargeting run that made the latents (its decoders turn generated latents into motion).
    pub retarget_run: String,
}

impl DiffusionTrainConfig {
    /// The defaults of a preset (`paper`: AdamW 3e-5, batch 256; `small`; `tiny` for tests), for
    /// speech features `speech_dims` wide (the network's audio input adds the onset columns
    /// where the preset has them).
    pub fn preset(name: &str, x_dim: usize, speech_dims: usize) -> Option<DiffusionTrainConfig> {
        let onset_audio = name == "small";
        let audio_dim = crate::features::conditioning_dims(speech_dims, onset_audio);
        let model = DenoiserConfig::preset(name, x_dim, audio_dim)?;
        let (batch_size, learning_rate, steps, checkpoint_every) = match name {
            "paper" => (256, 3e-5, 1_000_000, 50_000),
            "small" => (32, 2e-4, 20_000, 1_000),
            _ => (8, 1e-3, 300, 100),
        };
        Some(DiffusionTrainConfig {
            model,
            batch_size,
            learning_rate,
            weight_decay: 0.0,
            steps,
            checkpoint_every,
            keep_checkpoints: 3,
            seed: 0,
            stride: 3,
            condition_dropout: 0.1,
            standardise_target: name == "small",
            pool_audio: name == "small",
            onset_audio,
            features: crate::features::FeatureSpec::Fbank96,
            corpus: String::new(),
            latents: String::new(),
            retarget_run: String::new(),
        })
    }

    /// The width of the network's audio input: the speech features and, with `onset_audio`,
    /// the onset columns.
    pub fn audio_dims(&self) -> usize {
        crate::features::conditioning_dims(self.features.dims(), self.onset_audio)
    }

    /// Checks the values.
    pub fn validate(&self) -> Result<(), String> {
        self.model.validate()?;
        if self.batch_size == 0 || self.checkpoint_every == 0 || self.stride == 0 {
            return Err("batch_size, checkpoint_every and stride must be positive".into());
        }
        if !(0.0..1.0).contains(&self.condition_dropout) {
            return Err("condition_dropout must be in [0, 1)".into());
        }
        Ok(())
    }
}
