//! Which speech features a diffusion network is conditioned on.

use serde::{Deserialize, Serialize};

use crate::{MAX_DIMENSION, ModelError};

/// Which speech features a diffusion run was trained on.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum FeatureSpec {
    /// The built-in 96-d featuriser.
    #[default]
    Fbank96,
    /// A WavLM checkpoint's hidden state.
    Wavlm {
        /// Feature width (1024 for WavLM Large).
        dims: usize,
        /// The hidden state used (None: the last hidden state).
        layer: Option<usize>,
        /// SHA-256 (first 16 bytes, hex) of the checkpoint's files.
        fingerprint: String,
        /// Whether each file's waveform is brought to zero mean and unit variance first, as
        /// WavLM Large expects.
        #[serde(default)]
        normalize: bool,
    },
}

impl FeatureSpec {
    /// Feature width.
    pub fn dims(&self) -> usize {
        match self {
            FeatureSpec::Fbank96 => ug_audio::fbank::DIMS,
            FeatureSpec::Wavlm { dims, .. } => *dims,
        }
    }

    /// Checks a WavLM width is a width (1 to [`MAX_DIMENSION`]) and its layer one of a model's.
    pub fn validate(&self) -> Result<(), ModelError> {
        if let FeatureSpec::Wavlm { dims, layer, .. } = self
            && (*dims == 0 || *dims > MAX_DIMENSION || layer.is_some_and(|l| l > 1000))
        {
            return Err(ModelError::Config(format!(
                "WavLM features of {dims} dimensions{} are not a model's; the configuration is damaged",
                layer.map_or(String::new(), |l| format!(" from hidden state {l}"))
            )));
        }
        Ok(())
    }

    /// A short description for messages.
    pub fn describe(&self) -> String {
        match self {
            FeatureSpec::Fbank96 => "fbank96".into(),
            FeatureSpec::Wavlm { dims, layer, fingerprint, normalize } => format!(
                "wavlm ({dims}-d, {}, {}normalised waveform, checkpoint {fingerprint})",
                layer.map_or("last hidden state".to_string(), |l| format!("hidden state {l}")),
                if *normalize { "" } else { "un" }
            ),
        }
    }
}

/// Onset columns a latent frame gets with `onset_audio`: one per motion frame it stands for
/// (30 fps motion, 7.5 fps latents).
pub const ONSET_COLUMNS: usize = 4;

/// The width of a window's conditioning rows: speech features `speech_dims` wide, and with
/// `onset` the [`ONSET_COLUMNS`] after them.
pub fn conditioning_dims(speech_dims: usize, onset: bool) -> usize {
    speech_dims + if onset { ONSET_COLUMNS } else { 0 }
}
