//! Reading WavLM state dicts: safetensors, PyTorch `.bin`/`.pt` (zip or legacy pickle, through
//! burn's PyTorch reader), in three naming schemes, brought to one canonical (Hugging Face) set
//! of names with the positional convolution's weight norm folded in.
//!
//! Naming schemes:
//! - Hugging Face with the new weight-norm parametrisation
//!   (`encoder.pos_conv_embed.conv.parametrizations.weight.original0` = g, `original1` = v);
//! - Hugging Face with `weight_g` / `weight_v` (checkpoints published on model hubs);
//! - Microsoft's original names (`post_extract_proj`, `encoder.pos_conv.0.weight_g`,
//!   `encoder.layers.N.self_attn.grep_linear`, `fc1`, …), as in `WavLM-Large.pt`.
//!
//! A `wavlm.` prefix (task heads of `WavLMFor…`) is dropped.

use std::path::Path;

use super::WavLmError;

pub use crate::checkpoint::{Entry, StateDict};

fn format(e: crate::ModelError) -> WavLmError {
    WavLmError::Format(e.to_string())
}

/// Reads a safetensors file.
pub fn read_safetensors(path: &Path) -> Result<StateDict, WavLmError> {
    crate::checkpoint::read_safetensors(path).map_err(format)
}

/// Reads a PyTorch checkpoint: the state dict under `key` (e.g. "model"), or at the top level.
pub fn read_pytorch(path: &Path, key: Option<&str>) -> Result<StateDict, WavLmError> {
    crate::checkpoint::read_pytorch(path, key).map_err(format)
}

/// Whether the names are Microsoft's.
fn is_microsoft(dict: &StateDict) -> bool {
    dict.keys().any(|k| {
        k.starts_with("post_extract_proj.") || k.starts_with("encoder.pos_conv.0.") || k.contains(".self_attn.")
    })
}

/// The Hugging Face name of a Microsoft name (None for names this port does not know).
fn from_microsoft(key: &str) -> Option<String> {
    if let Some(rest) = key.strip_prefix("feature_extractor.conv_layers.") {
        let (layer, tail) = rest.split_once('.')?;
        let part = match tail {
            "0.weight" => "conv.weight",
            "0.bias" => "conv.bias",
            "2.1.weight" | "2.weight" => "layer_norm.weight",
            "2.1.bias" | "2.bias" => "layer_norm.bias",
            _ => return None,
        };
        return Some(format!("feature_extractor.conv_layers.{layer}.{part}"));
    }
    let simple = [
        ("layer_norm.", "feature_projection.layer_norm."),
        ("post_extract_proj.", "feature_projection.projection."),
        ("encoder.pos_conv.0.", "encoder.pos_conv_embed.conv."),
        ("encoder.layer_norm.", "encoder.layer_norm."),
    ];
    for (from, to) in simple {
        if let Some(rest) = key.strip_prefix(from) {
            return Some(format!("{to}{rest}"));
        }
    }
    if key == "mask_emb" {
        return Some("masked_spec_embed".into());
    }
    let rest = key.strip_prefix("encoder.layers.")?;
    let (n, tail) = rest.split_once('.')?;
    let renames = [
        ("self_attn.grep_linear.", "attention.gru_rel_pos_linear."),
        ("self_attn.relative_attention_bias.", "attention.rel_attn_embed."),
        ("self_attn_layer_norm.", "layer_norm."),
        ("self_attn.", "attention."),
        ("fc1.", "feed_forward.intermediate_dense."),
        ("fc2.", "feed_forward.output_dense."),
        ("final_layer_norm.", "final_layer_norm."),
    ];
    if tail == "self_attn.grep_a" {
        return Some(format!("encoder.layers.{n}.attention.gru_rel_pos_const"));
    }
    for (from, to) in renames {
        if let Some(r) = tail.strip_prefix(from) {
            return Some(format!("encoder.layers.{n}.{to}{r}"));
        }
    }
    None
}

/// Weight norm with `dim = 2`: w[o, i, k] = g[k]·v[o, i, k] / ‖v[·, ·, k]‖.
fn fold_weight_norm(g: &Entry, v: &Entry) -> Result<Entry, WavLmError> {
    let [o, i, k] = v.shape[..] else {
        return Err(WavLmError::Shape {
            key: "positional convolution weight_v".into(),
            found: v.shape.clone(),
            expected: vec![0, 0, 0],
        });
    };
    if g.values.len() != k {
        return Err(WavLmError::Shape {
            key: "positional convolution weight_g".into(),
            found: g.shape.clone(),
            expected: vec![1, 1, k],
        });
    }
    let mut norms = vec![0.0f64; k];
    for (n, &x) in v.values.iter().enumerate() {
        norms[n % k] += f64::from(x) * f64::from(x);
    }
    let values = v
        .values
        .iter()
        .enumerate()
        .map(|(n, &x)| (f64::from(g.values[n % k]) * f64::from(x) / norms[n % k].sqrt().max(1e-12)) as f32)
        .collect();
    Ok(Entry { shape: vec![o, i, k], values })
}

/// Brings any of the three naming schemes to canonical names, with the positional convolution's
/// weight as one folded tensor `encoder.pos_conv_embed.conv.weight`.
pub fn canonicalise(dict: StateDict) -> Result<StateDict, WavLmError> {
    let microsoft = is_microsoft(&dict);
    let mut out = StateDict::new();
    for (key, entry) in dict {
        let key = key.strip_prefix("wavlm.").map(str::to_string).unwrap_or(key);
        let name = if microsoft { from_microsoft(&key).ok_or(WavLmError::Unexpected(vec![key]))? } else { key };
        out.insert(name, entry);
    }
    let base = "encoder.pos_conv_embed.conv.";
    let pairs = [("parametrizations.weight.original0", "parametrizations.weight.original1"), ("weight_g", "weight_v")];
    for (g, v) in pairs {
        let (gk, vk) = (format!("{base}{g}"), format!("{base}{v}"));
        match (out.remove(&gk), out.remove(&vk)) {
            (Some(g), Some(v)) => {
                out.insert(format!("{base}weight"), fold_weight_norm(&g, &v)?);
            }
            (None, None) => {}
            (Some(_), None) => return Err(WavLmError::Missing(vk)),
            (None, Some(_)) => return Err(WavLmError::Missing(gk)),
        }
    }
    Ok(out)
}

/// Renames every key from the canonical Hugging Face scheme into `scheme` (the inverse of
/// [`canonicalise`], for tests and conversions): "parametrizations", "weight_g" or "microsoft".
pub fn rename_hf(dict: &StateDict, scheme: &str) -> StateDict {
    let mut out = StateDict::new();
    for (k, e) in dict {
        let name = match scheme {
            "weight_g" => k
                .replace("pos_conv_embed.conv.parametrizations.weight.original0", "pos_conv_embed.conv.weight_g")
                .replace("pos_conv_embed.conv.parametrizations.weight.original1", "pos_conv_embed.conv.weight_v"),
            "microsoft" => to_microsoft(k),
            _ => k.clone(),
        };
        out.insert(name, e.clone());
    }
    out
}

fn to_microsoft(k: &str) -> String {
    let k = k
        .replace("encoder.pos_conv_embed.conv.parametrizations.weight.original0", "encoder.pos_conv.0.weight_g")
        .replace("encoder.pos_conv_embed.conv.parametrizations.weight.original1", "encoder.pos_conv.0.weight_v")
        .replace("encoder.pos_conv_embed.conv.", "encoder.pos_conv.0.");
    if let Some(rest) = k.strip_prefix("feature_extractor.conv_layers.") {
        let (n, tail) = rest.split_once('.').unwrap_or((rest, ""));
        let tail = tail.replace("conv.", "0.").replace("layer_norm.", "2.1.");
        return format!("feature_extractor.conv_layers.{n}.{tail}");
    }
    if k == "masked_spec_embed" {
        return "mask_emb".into();
    }
    for (from, to) in
        [("feature_projection.layer_norm.", "layer_norm."), ("feature_projection.projection.", "post_extract_proj.")]
    {
        if let Some(r) = k.strip_prefix(from) {
            return format!("{to}{r}");
        }
    }
    k.replace(".attention.gru_rel_pos_linear.", ".self_attn.grep_linear.")
        .replace(".attention.gru_rel_pos_const", ".self_attn.grep_a")
        .replace(".attention.rel_attn_embed.", ".self_attn.relative_attention_bias.")
        .replace(".attention.", ".self_attn.")
        .replace(".layer_norm.", ".self_attn_layer_norm.")
        .replace(".feed_forward.intermediate_dense.", ".fc1.")
        .replace(".feed_forward.output_dense.", ".fc2.")
        .replace("encoder.self_attn_layer_norm.", "encoder.layer_norm.")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn microsoft_names_round_trip() {
        for k in [
            "feature_extractor.conv_layers.0.conv.weight",
            "feature_extractor.conv_layers.3.layer_norm.bias",
            "feature_projection.layer_norm.weight",
            "feature_projection.projection.bias",
            "encoder.layer_norm.weight",
            "encoder.layers.2.attention.q_proj.weight",
            "encoder.layers.0.attention.rel_attn_embed.weight",
            "encoder.layers.1.attention.gru_rel_pos_const",
            "encoder.layers.1.attention.gru_rel_pos_linear.bias",
            "encoder.layers.1.layer_norm.weight",
            "encoder.layers.1.final_layer_norm.bias",
            "encoder.layers.1.feed_forward.output_dense.weight",
            "masked_spec_embed",
        ] {
            let ms = to_microsoft(k);
            // Only the encoder's and each layer's final layer norm keep their names.
            assert_eq!(ms == k, k.starts_with("encoder.layer_norm") || k.contains("final_layer_norm"), "{k}");
            assert_eq!(from_microsoft(&ms).as_deref(), Some(k), "{ms}");
        }
    }

    #[test]
    fn weight_norm_folds_over_the_first_two_dims() {
        let v = Entry { shape: vec![2, 1, 2], values: vec![3.0, 1.0, 4.0, 1.0] };
        let g = Entry { shape: vec![1, 1, 2], values: vec![10.0, 2.0] };
        let w = fold_weight_norm(&g, &v).unwrap();
        // Column k = 0: (3, 4)/5·10; k = 1: (1, 1)/√2·2.
        let want = [6.0, 2.0f32.sqrt(), 8.0, 2.0f32.sqrt()];
        assert!(w.values.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-6), "{:?}", w.values);
    }
}
