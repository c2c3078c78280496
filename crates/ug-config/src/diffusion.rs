//! The configuration of a diffusion run (SPEC §5) and of its few-step distillation.

use crate::{DenoiserConfig, ModelError, check_rates, check_sizes};
use serde::{Deserialize, Serialize};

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
    /// speech features (`ug_generate::features::onset_columns`), so the network can place strokes
    /// within the 133 ms a latent frame spans. Off in `paper` (the paper's conditioning) and
    /// `tiny`, on in `small`.
    #[serde(default)]
    pub onset_audio: bool,
    /// The speech features the network is conditioned on (default: FBANK96).
    #[serde(default)]
    pub features: crate::features::FeatureSpec,
    /// The share of training windows whose speech is cut at a random latent frame after the
    /// seed, the frames after the cut reading as silence: what `unigesture stream` gives the
    /// network, whose speech ends a lookahead after the frames it commits. 0 (the default)
    /// trains on whole windows only.
    #[serde(default)]
    pub stream_cut: f64,
    /// A diffusion run of the same sizes whose weights (and speech and target statistics) this
    /// run starts from: fine-tuning. Empty: a fresh initialisation.
    #[serde(default)]
    pub init: String,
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
            stream_cut: 0.0,
            init: String::new(),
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
    pub fn validate(&self) -> Result<(), ModelError> {
        self.model.validate()?;
        check_rates(
            "the diffusion run",
            &[],
            &[("learning_rate", self.learning_rate), ("weight_decay", self.weight_decay)],
        )?;
        self.features.validate()?;
        check_sizes("the diffusion run", &[("batch_size", self.batch_size), ("stride", self.stride)])?;
        if self.batch_size == 0 || self.checkpoint_every == 0 || self.stride == 0 {
            return Err(ModelError::Config("batch_size, checkpoint_every and stride must be positive".into()));
        }
        if !(0.0..1.0).contains(&self.condition_dropout) {
            return Err(ModelError::Config("condition_dropout must be in [0, 1)".into()));
        }
        if !(0.0..=1.0).contains(&self.stream_cut) {
            return Err(ModelError::Config("stream_cut must be in [0, 1]".into()));
        }
        Ok(())
    }

    /// [`DiffusionTrainConfig::validate`], and that the network reads as many audio columns as
    /// the speech features and onset columns give: what a finished run's `config.toml` must hold.
    pub fn validate_stored(&self) -> Result<(), ModelError> {
        self.validate()?;
        if self.audio_dims() != self.model.audio_dim {
            return Err(ModelError::Config(format!(
                "the network reads {} audio columns but its speech features ({}) give {}",
                self.model.audio_dim,
                self.features.describe(),
                self.audio_dims()
            )));
        }
        Ok(())
    }
}

/// Progressive distillation of a diffusion run into a few-step student (`RUN/distilled/config.toml`).
///
/// Round r trains a student, initialised from its teacher, so that one deterministic DDIM step
/// of the student on the trailing grid of N steps lands where two DDIM steps of the teacher on
/// the grid of 2N land; the student then teaches the next round. Round 0's teacher is the run's
/// own network sampling `teacher_steps` trailing steps; rounds halve the steps until
/// `student_steps`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DistillConfig {
    /// Trailing DDIM steps of the run's own network, the first teacher.
    pub teacher_steps: usize,
    /// Steps of the final student (`teacher_steps` divided by a power of two).
    pub student_steps: usize,
    /// Training steps per round (so `rounds × steps` in all).
    pub steps: usize,
    /// Windows per step.
    pub batch_size: usize,
    /// AdamW learning rate (the optimiser restarts each round).
    pub learning_rate: f64,
    /// Steps between checkpoints (and validation).
    pub checkpoint_every: usize,
    /// Checkpoints kept.
    pub keep_checkpoints: usize,
    /// Seed of batches, noise and condition dropout.
    pub seed: u64,
    /// Probability of dropping the style and (independently) the seed of a sample, as in
    /// training, so that guidance still works with the student.
    pub condition_dropout: f64,
    /// The encoded latents to distil on (empty: the diffusion run's own).
    pub latents: String,
}

impl DistillConfig {
    /// Defaults for a run trained with `train`: 16 teacher steps to a 4-step student, 600
    /// steps per round at the run's batch size and a tenth of a `small` run's learning rate.
    pub fn for_run(train: &DiffusionTrainConfig) -> DistillConfig {
        DistillConfig {
            teacher_steps: 16,
            student_steps: 4,
            steps: 600,
            batch_size: train.batch_size,
            learning_rate: 1e-4,
            checkpoint_every: 200,
            keep_checkpoints: 2,
            seed: 0,
            condition_dropout: train.condition_dropout,
            latents: String::new(),
        }
    }

    /// Halvings from the teacher's steps to the student's.
    pub fn rounds(&self) -> usize {
        (self.teacher_steps / self.student_steps.max(1)).trailing_zeros() as usize
    }

    /// Checks the values.
    pub fn validate(&self) -> Result<(), ModelError> {
        let ratio = self.teacher_steps / self.student_steps.max(1);
        if self.student_steps == 0
            || self.teacher_steps > 1000
            || !self.teacher_steps.is_multiple_of(self.student_steps)
            || !ratio.is_power_of_two()
            || ratio < 2
        {
            return Err(ModelError::Config(format!(
                "teacher steps {} must be the student's {} times 2, 4, 8, …, and at most 1000",
                self.teacher_steps, self.student_steps
            )));
        }
        check_rates("distillation", &[], &[("learning_rate", self.learning_rate)])?;
        check_sizes("distillation", &[("batch_size", self.batch_size)])?;
        if self.batch_size == 0 || self.checkpoint_every == 0 || self.steps == 0 {
            return Err(ModelError::Config("batch_size, checkpoint_every and steps must be positive".into()));
        }
        if !(0.0..1.0).contains(&self.condition_dropout) {
            return Err(ModelError::Config("condition_dropout must be in [0, 1)".into()));
        }
        Ok(())
    }
}
