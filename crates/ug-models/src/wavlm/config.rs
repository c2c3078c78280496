//! WavLM hyperparameters, read from a Hugging Face `config.json` or from the `cfg` dictionary
//! inside Microsoft's `WavLM-Large.pt`.

use serde::Deserialize;

use super::WavLmError;

/// How the convolutional feature extractor normalises.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExtractorNorm {
    /// A layer norm over channels after every convolution (WavLM Large; `feat_extract_norm =
    /// "layer"`, Microsoft's `extractor_mode = "layer_norm"`).
    Layer,
    /// A per-channel group norm after the first convolution only (WavLM Base/Base+; `"group"`,
    /// Microsoft's `"default"`).
    Group,
}

/// The architecture of a WavLM model.
#[derive(Clone, Debug, PartialEq)]
pub struct WavLmConfig {
    /// Output channels, kernel and stride of each feature-extractor convolution.
    pub conv: Vec<(usize, usize, usize)>,
    /// Whether the feature-extractor convolutions have biases.
    pub conv_bias: bool,
    /// Feature-extractor normalisation.
    pub extractor_norm: ExtractorNorm,
    /// Transformer width.
    pub hidden: usize,
    /// Transformer layers.
    pub layers: usize,
    /// Attention heads.
    pub heads: usize,
    /// Feed-forward width.
    pub intermediate: usize,
    /// Positional convolution kernel and groups.
    pub pos_conv_kernel: usize,
    /// Groups of the positional convolution.
    pub pos_conv_groups: usize,
    /// Relative-position buckets and the distance where the last bucket starts.
    pub num_buckets: usize,
    /// See `num_buckets`.
    pub max_distance: usize,
    /// Layer norm before attention and feed-forward (WavLM Large), else after (Base).
    pub pre_ln: bool,
    /// Layer-norm epsilon.
    pub eps: f64,
}

impl WavLmConfig {
    /// WavLM Large: 24 layers of width 1024, 16 heads, layer-norm extractor, pre-LN.
    pub fn large() -> WavLmConfig {
        let mut conv = vec![(512, 10, 5)];
        conv.extend([(512, 3, 2); 4]);
        conv.extend([(512, 2, 2); 2]);
        WavLmConfig {
            conv,
            conv_bias: false,
            extractor_norm: ExtractorNorm::Layer,
            hidden: 1024,
            layers: 24,
            heads: 16,
            intermediate: 4096,
            pos_conv_kernel: 128,
            pos_conv_groups: 16,
            num_buckets: 320,
            max_distance: 800,
            pre_ln: true,
            eps: 1e-5,
        }
    }

    /// Samples per output frame (the product of the strides; 320 for WavLM).
    pub fn hop(&self) -> usize {
        self.conv.iter().map(|c| c.2).product()
    }

    /// Samples one output frame sees (400 for WavLM).
    pub fn receptive_field(&self) -> usize {
        self.conv.iter().rev().fold(1, |r, &(_, k, s)| (r - 1) * s + k)
    }

    /// Output frames for `samples` input samples (0 when shorter than the receptive field).
    pub fn frames(&self, samples: usize) -> usize {
        self.conv.iter().fold(samples, |n, &(_, k, s)| if n < k { 0 } else { (n - k) / s + 1 })
    }

    /// Checks the sizes fit together.
    pub fn validate(&self) -> Result<(), WavLmError> {
        let bad = |m: String| Err(WavLmError::Config(m));
        if self.conv.is_empty() || self.conv.len() > 64 {
            return bad(format!("{} feature-extractor convolutions (1 to 64 make an extractor)", self.conv.len()));
        }
        let mut sizes = vec![
            ("hidden", self.hidden),
            ("layers", self.layers),
            ("heads", self.heads),
            ("intermediate", self.intermediate),
            ("pos_conv_kernel", self.pos_conv_kernel),
            ("num_buckets", self.num_buckets),
            ("max_distance", self.max_distance),
        ];
        sizes.extend(
            self.conv.iter().flat_map(|&(d, k, s)| [("a convolution's channels", d), ("a kernel", k), ("a stride", s)]),
        );
        ug_config::check_sizes("WavLM", &sizes).map_err(|e| WavLmError::Config(e.to_string()))?;
        if let Some(&(d, k, s)) = self.conv.iter().find(|&&(d, k, s)| d == 0 || k == 0 || s == 0) {
            return bad(format!("a feature-extractor convolution of {d} channels, kernel {k} and stride {s}"));
        }
        let field = self.conv.iter().rev().try_fold(1usize, |r, &(_, k, s)| (r - 1).checked_mul(s)?.checked_add(k));
        if self.conv.iter().try_fold(1usize, |h, c| h.checked_mul(c.2)).is_none_or(|h| h > 1 << 20)
            || field.is_none_or(|f| f > 1 << 20)
        {
            return bad("the feature extractor's strides and kernels span over 2^20 samples".into());
        }
        if self.layers == 0 || self.intermediate == 0 || self.pos_conv_kernel == 0 {
            return bad("layers, intermediate size and positional kernel must be positive".into());
        }
        if !(self.eps.is_finite() && self.eps > 0.0) {
            return bad(format!("layer-norm epsilon {} must be a positive number", self.eps));
        }
        if self.heads == 0 || !self.hidden.is_multiple_of(self.heads) {
            return bad(format!("hidden size {} is not divisible by {} heads", self.hidden, self.heads));
        }
        if self.pos_conv_groups == 0 || !self.hidden.is_multiple_of(self.pos_conv_groups) {
            return bad(format!(
                "hidden size {} is not divisible by {} positional groups",
                self.hidden, self.pos_conv_groups
            ));
        }
        if self.num_buckets < 4 || self.max_distance <= self.num_buckets / 4 {
            return bad(format!(
                "{} buckets with max distance {} do not make a bucket table",
                self.num_buckets, self.max_distance
            ));
        }
        Ok(())
    }

    /// From a Hugging Face `config.json` (`WavLMModel`).
    pub fn from_hf_json(text: &str) -> Result<WavLmConfig, WavLmError> {
        let c: HfConfig = serde_json::from_str(text).map_err(|e| WavLmError::Config(format!("config.json: {e}")))?;
        if c.model_type.as_deref().is_some_and(|t| t != "wavlm") {
            return Err(WavLmError::Config(format!(
                "config.json describes a '{}' model, not WavLM",
                c.model_type.unwrap_or_default()
            )));
        }
        let n = c.conv_dim.len();
        if c.conv_kernel.len() != n || c.conv_stride.len() != n {
            return Err(WavLmError::Config(
                "config.json: conv_dim, conv_kernel and conv_stride differ in length".into(),
            ));
        }
        let extractor_norm = match c.feat_extract_norm.as_str() {
            "layer" => ExtractorNorm::Layer,
            "group" => ExtractorNorm::Group,
            other => return Err(WavLmError::Config(format!("config.json: unknown feat_extract_norm '{other}'"))),
        };
        for (what, act) in [("hidden_act", &c.hidden_act), ("feat_extract_activation", &c.feat_extract_activation)] {
            if act != "gelu" {
                return Err(WavLmError::Config(format!("config.json: {what} '{act}' is not supported (only gelu)")));
            }
        }
        let config = WavLmConfig {
            conv: (0..n).map(|i| (c.conv_dim[i], c.conv_kernel[i], c.conv_stride[i])).collect(),
            conv_bias: c.conv_bias,
            extractor_norm,
            hidden: c.hidden_size,
            layers: c.num_hidden_layers,
            heads: c.num_attention_heads,
            intermediate: c.intermediate_size,
            pos_conv_kernel: c.num_conv_pos_embeddings,
            pos_conv_groups: c.num_conv_pos_embedding_groups,
            num_buckets: c.num_buckets,
            max_distance: c.max_bucket_distance,
            pre_ln: c.do_stable_layer_norm,
            eps: c.layer_norm_eps,
        };
        config.validate()?;
        Ok(config)
    }

    /// From the `cfg` of Microsoft's checkpoint (`WavLMConfig` of the unilm repository).
    pub fn from_microsoft(c: &MicrosoftConfig) -> Result<WavLmConfig, WavLmError> {
        if !c.relative_position_embedding || !c.gru_rel_pos {
            return Err(WavLmError::Config(
                "the checkpoint's cfg turns off the gated relative position bias, which this port needs".into(),
            ));
        }
        let extractor_norm = match c.extractor_mode.as_str() {
            "layer_norm" => ExtractorNorm::Layer,
            "default" => ExtractorNorm::Group,
            other => return Err(WavLmError::Config(format!("cfg: unknown extractor_mode '{other}'"))),
        };
        let config = WavLmConfig {
            conv: parse_conv_layers(&c.conv_feature_layers)?,
            conv_bias: c.conv_bias,
            extractor_norm,
            hidden: c.encoder_embed_dim,
            layers: c.encoder_layers,
            heads: c.encoder_attention_heads,
            intermediate: c.encoder_ffn_embed_dim,
            pos_conv_kernel: c.conv_pos,
            pos_conv_groups: c.conv_pos_groups,
            num_buckets: c.num_buckets,
            max_distance: c.max_distance,
            pre_ln: c.layer_norm_first,
            eps: 1e-5,
        };
        config.validate()?;
        Ok(config)
    }
}

/// Parses the unilm `conv_feature_layers` string, a Python expression such as
/// `"[(512,10,5)] + [(512,3,2)] * 4 + [(512,2,2)] * 2"`.
pub fn parse_conv_layers(s: &str) -> Result<Vec<(usize, usize, usize)>, WavLmError> {
    let err = || WavLmError::Config(format!("cfg: cannot read conv_feature_layers '{s}'"));
    let mut out = Vec::new();
    for term in s.split('+') {
        let term = term.trim();
        let (list, times) = match term.rsplit_once('*') {
            Some((l, n)) if l.trim().ends_with(']') => (l.trim(), n.trim().parse::<usize>().map_err(|_| err())?),
            _ => (term, 1),
        };
        let inner = list.strip_prefix('[').and_then(|l| l.strip_suffix(']')).ok_or_else(err)?;
        let mut tuples = Vec::new();
        for t in inner.split(')').map(str::trim).filter(|t| !t.is_empty()) {
            let t = t.trim_start_matches(',').trim().strip_prefix('(').ok_or_else(err)?;
            let v: Vec<usize> = t.split(',').map(|x| x.trim().parse().map_err(|_| err())).collect::<Result<_, _>>()?;
            match v[..] {
                [d, k, st] => tuples.push((d, k, st)),
                _ => return Err(err()),
            }
        }
        for _ in 0..times {
            out.extend_from_slice(&tuples);
        }
    }
    if out.is_empty() { Err(err()) } else { Ok(out) }
}

fn default_true() -> bool {
    true
}

fn default_eps() -> f64 {
    1e-5
}

fn gelu() -> String {
    "gelu".into()
}

/// The fields of a Hugging Face `WavLMConfig` this port uses.
#[derive(Debug, Deserialize)]
struct HfConfig {
    #[serde(default)]
    model_type: Option<String>,
    conv_dim: Vec<usize>,
    conv_kernel: Vec<usize>,
    conv_stride: Vec<usize>,
    #[serde(default)]
    conv_bias: bool,
    feat_extract_norm: String,
    #[serde(default = "gelu")]
    feat_extract_activation: String,
    #[serde(default = "gelu")]
    hidden_act: String,
    hidden_size: usize,
    num_hidden_layers: usize,
    num_attention_heads: usize,
    intermediate_size: usize,
    num_conv_pos_embeddings: usize,
    num_conv_pos_embedding_groups: usize,
    num_buckets: usize,
    max_bucket_distance: usize,
    #[serde(default)]
    do_stable_layer_norm: bool,
    #[serde(default = "default_eps")]
    layer_norm_eps: f64,
}

/// The fields of the unilm `WavLMConfig` dictionary saved as `cfg` in `WavLM-Large.pt`.
#[derive(Clone, Debug, Deserialize)]
pub struct MicrosoftConfig {
    /// "layer_norm" or "default".
    pub extractor_mode: String,
    /// Transformer layers.
    pub encoder_layers: usize,
    /// Width.
    pub encoder_embed_dim: usize,
    /// Feed-forward width.
    pub encoder_ffn_embed_dim: usize,
    /// Heads.
    pub encoder_attention_heads: usize,
    /// Pre-LN.
    #[serde(default)]
    pub layer_norm_first: bool,
    /// The extractor's layers as a Python expression.
    pub conv_feature_layers: String,
    /// Extractor biases.
    #[serde(default)]
    pub conv_bias: bool,
    /// Positional convolution kernel.
    pub conv_pos: usize,
    /// Positional convolution groups.
    pub conv_pos_groups: usize,
    /// Whether relative position embedding is on.
    #[serde(default = "default_true")]
    pub relative_position_embedding: bool,
    /// Buckets.
    pub num_buckets: usize,
    /// Max distance.
    pub max_distance: usize,
    /// Gated relative position bias.
    #[serde(default = "default_true")]
    pub gru_rel_pos: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn large_geometry_matches_spec() {
        let c = WavLmConfig::large();
        assert_eq!((c.hop(), c.receptive_field()), (320, 400));
        assert_eq!(c.frames(76_800), 239);
        assert_eq!(c.frames(64_000), 199);
        assert_eq!(c.frames(24_000), 74);
        assert_eq!(c.frames(399), 0);
        c.validate().unwrap();
    }

    #[test]
    fn unilm_conv_layer_expression() {
        let c = parse_conv_layers("[(512,10,5)] + [(512,3,2)] * 4 + [(512,2,2)] * 2").unwrap();
        assert_eq!(c, WavLmConfig::large().conv);
        assert_eq!(parse_conv_layers("[(8, 3, 1), (8, 2, 2)]").unwrap(), vec![(8, 3, 1), (8, 2, 2)]);
        assert!(parse_conv_layers("[(512,10)]").is_err());
        assert!(parse_conv_layers("nonsense").is_err());
    }
}
