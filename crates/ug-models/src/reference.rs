//! The reference implementation's released checkpoints (YoungSeng/UnifiedGesture): how their
//! tensors map onto this project's networks, and the network sizes read from the tensors' shapes
//! (SPEC §4.7, §5.3 "Checkpoint key map", §6). Everything here builds compat-profile networks.

use std::path::Path;

use burn::tensor::Device;

use crate::ModelError;
use crate::checkpoint::{Mapping, StateDict, load_mapped};
use crate::diffusion::{Denoiser, DenoiserConfig};

fn fail(file: &Path, message: impl Into<String>) -> ModelError {
    ModelError::Checkpoint { file: file.display().to_string(), message: message.into() }
}

fn shape<'a>(dict: &'a StateDict, key: &str, rank: usize, file: &Path) -> Result<&'a [usize], ModelError> {
    match dict.get(key) {
        Some(e) if e.shape.len() == rank => Ok(&e.shape),
        Some(e) => Err(fail(file, format!("'{key}' has shape {:?}, expected a {rank}-d tensor", e.shape))),
        None => Err(fail(file, format!("missing '{key}' (not a UnifiedGesture diffusion checkpoint?)"))),
    }
}

/// Heads of the reference's cross-local attention (`MDM.num_head`, fixed in its code).
pub const REFERENCE_LOCAL_HEADS: usize = 8;
/// Self-attention heads of the released denoiser (`num_heads` of the reference's `MDM`).
pub const REFERENCE_HEADS: usize = 4;

/// The denoiser's sizes from a reference state dict (`cross_local_attention3_style1`). The
/// head count is not in the shapes (a wrong one loads silently, Q23): it is `heads`.
pub fn denoiser_config(dict: &StateDict, heads: usize, file: &Path) -> Result<DenoiserConfig, ModelError> {
    let pose = shape(dict, "input_process.poseEmbedding.weight", 2, file)?;
    let (d, x_dim) = (pose[0], pose[1]);
    let audio = shape(dict, "WavEncoder.audio_feature_map.weight", 2, file)?;
    let style = shape(dict, "embed_style.weight", 2, file)?;
    let seed = shape(dict, "embed_text.weight", 2, file)?;
    let ffn = shape(dict, "seqTransEncoder.layers.0.linear1.weight", 2, file)?[0];
    let layers = (0..).take_while(|n| dict.contains_key(&format!("seqTransEncoder.layers.{n}.linear1.weight"))).count();
    if style[1] != 7 {
        return Err(fail(file, format!("'embed_style.weight' has shape {style:?}, expected [_, 7] (7 styles)")));
    }
    if x_dim == 0 || !seed[1].is_multiple_of(x_dim) {
        return Err(fail(
            file,
            format!("'embed_text.weight' has shape {seed:?}; its input is not a multiple of {x_dim}"),
        ));
    }
    if let Some(inv) = dict.get("rel_pos.inv_freq")
        && inv.values.len() * 2 * REFERENCE_LOCAL_HEADS != d
    {
        return Err(fail(
            file,
            format!(
                "'rel_pos.inv_freq' has {} values; a width of {d} needs {}",
                inv.values.len(),
                d / REFERENCE_LOCAL_HEADS / 2
            ),
        ));
    }
    let config = DenoiserConfig {
        preset: "compat".into(),
        x_dim,
        audio_dim: audio[1],
        d_model: d,
        layers,
        heads,
        local_heads: REFERENCE_LOCAL_HEADS,
        ffn,
        audio_emb: audio[0],
        style_emb: style[0],
        seed_emb: seed[0],
        seed_frames: seed[1] / x_dim,
        ..DenoiserConfig::compat(x_dim, audio[1])
    };
    config.validate().map_err(|e| fail(file, format!("the sizes do not make a denoiser: {e}")))?;
    Ok(config)
}

/// Where each tensor of a compat [`Denoiser`] comes from in the reference's state dict.
pub fn denoiser_map(config: &DenoiserConfig) -> Vec<Mapping> {
    let mut map = Vec::new();
    for (ours, theirs) in [
        ("time1", "embed_timestep.time_embed.0"),
        ("time2", "embed_timestep.time_embed.2"),
        ("style", "embed_style"),
        ("seed", "embed_text"),
        ("audio", "WavEncoder.audio_feature_map"),
        ("pose", "input_process.poseEmbedding"),
        ("fusion", "input_process2"),
        ("output", "output_process.poseFinal"),
    ] {
        map.extend(Mapping::linear(ours, theirs));
    }
    for n in 0..config.layers {
        let (o, t) = (format!("layers.{n}"), format!("seqTransEncoder.layers.{n}"));
        let [w, b] = Mapping::linear(&format!("{o}.in_proj"), &format!("{t}.self_attn"));
        map.push(Mapping { theirs: format!("{t}.self_attn.in_proj_weight"), ..w });
        map.push(Mapping { theirs: format!("{t}.self_attn.in_proj_bias"), ..b });
        map.extend(Mapping::linear(&format!("{o}.out_proj"), &format!("{t}.self_attn.out_proj")));
        map.extend(Mapping::linear(&format!("{o}.linear1"), &format!("{t}.linear1")));
        map.extend(Mapping::linear(&format!("{o}.linear2"), &format!("{t}.linear2")));
        map.extend(Mapping::layer_norm(&format!("{o}.norm1"), &format!("{t}.norm1")));
        map.extend(Mapping::layer_norm(&format!("{o}.norm2"), &format!("{t}.norm2")));
    }
    map
}

/// Buffers of the reference's denoiser that this port computes itself.
const DENOISER_BUFFERS: [&str; 3] =
    ["sequence_pos_encoder.pe", "embed_timestep.sequence_pos_encoder.pe", "rel_pos.inv_freq"];

/// A compat denoiser from the reference's state dict `dict` (read from `file`), with `heads`
/// self-attention heads. Returns the network, its configuration and the checkpoint's keys that
/// it does not use (the reference loads this checkpoint non-strictly).
pub fn load_denoiser(
    dict: &StateDict,
    heads: usize,
    file: &Path,
    device: &Device,
) -> Result<(Denoiser, DenoiserConfig, Vec<String>), ModelError> {
    let config = denoiser_config(dict, heads, file)?;
    let fresh = Denoiser::new(&config, device)?;
    let (model, unused) = load_mapped(fresh, dict, &denoiser_map(&config), file)?;
    let unused = unused.into_iter().filter(|k| !DENOISER_BUFFERS.contains(&k.as_str())).collect();
    Ok((model, config, unused))
}

/// One of the three single-level VQ-VAEs of the reference's `VQVAE_ulr` (SPEC §6, compat).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VqPart {
    /// `VQVAE_1`, the upper body (latent channels 32–95): the only one used at inference.
    Upper,
    /// `VQVAE_2`, the lower body (channels 0–31).
    Lower,
    /// `VQVAE_3`, the root (channels 96–111).
    Root,
}

impl VqPart {
    /// The part's module name in the checkpoint.
    pub fn module(self) -> &'static str {
        match self {
            VqPart::Upper => "VQVAE_1",
            VqPart::Lower => "VQVAE_2",
            VqPart::Root => "VQVAE_3",
        }
    }
}

/// The key prefix of `part` in `dict` (with or without the data-parallel wrapper's `module.`).
fn vq_prefix(dict: &StateDict, part: VqPart, file: &Path) -> Result<String, ModelError> {
    ["module.", ""]
        .iter()
        .map(|p| format!("{p}{}.", part.module()))
        .find(|p| dict.keys().any(|k| k.starts_with(p.as_str())))
        .ok_or_else(|| {
            fail(file, format!("no '{}' tensors (not a UnifiedGesture codebook checkpoint?)", part.module()))
        })
}

/// The sizes of one sub-VQ-VAE, read from its tensors' shapes.
pub fn vq_config(dict: &StateDict, part: VqPart, file: &Path) -> Result<crate::vqvae::VqConfig, ModelError> {
    let p = vq_prefix(dict, part, file)?;
    let down = shape(dict, &format!("{p}encoders.0.level_blocks.0.model.0.0.weight"), 3, file)?;
    let out = shape(dict, &format!("{p}encoders.0.level_blocks.0.model.1.weight"), 3, file)?;
    let book = shape(dict, &format!("{p}bottleneck.level_blocks.0.k"), 2, file)?;
    let depth = (0..)
        .take_while(|i| dict.contains_key(&format!("{p}encoders.0.level_blocks.0.model.0.1.model.{i}.model.1.weight")))
        .count();
    Ok(crate::vqvae::VqConfig {
        channels: down[1],
        width: down[0],
        code_width: (out[0] != down[0]).then_some(out[0]),
        depth,
        codes: book[0],
    })
}

/// Where each tensor of a [`crate::vqvae::VqVae`] comes from (`prefix` ends with a dot).
pub fn vq_map(config: &crate::vqvae::VqConfig, prefix: &str) -> Vec<Mapping> {
    let enc = format!("{prefix}encoders.0.level_blocks.0.model");
    let dec = format!("{prefix}decoders.0.level_blocks.0.model");
    let conv = |ours: &str, theirs: &str| {
        [
            Mapping::same(format!("{ours}.weight"), format!("{theirs}.weight")),
            Mapping::same(format!("{ours}.bias"), format!("{theirs}.bias")),
        ]
    };
    let mut map = Vec::new();
    map.extend(conv("enc_down", &format!("{enc}.0.0")));
    for i in 0..config.depth {
        map.extend(conv(&format!("enc_res.{i}.dilated"), &format!("{enc}.0.1.model.{i}.model.1")));
        map.extend(conv(&format!("enc_res.{i}.pointwise"), &format!("{enc}.0.1.model.{i}.model.3")));
        map.extend(conv(&format!("dec_res.{i}.dilated"), &format!("{dec}.1.0.model.{i}.model.1")));
        map.extend(conv(&format!("dec_res.{i}.pointwise"), &format!("{dec}.1.0.model.{i}.model.3")));
    }
    map.extend(conv("enc_out", &format!("{enc}.1")));
    map.extend(conv("dec_in", &format!("{dec}.0")));
    map.extend(conv("dec_up", &format!("{dec}.1.1")));
    map.extend(conv("dec_out", &format!("{prefix}decoders.0.out")));
    map
}

/// One sub-VQ-VAE and its codebook from the reference's codebook checkpoint (the `model_dict`
/// of `codebook_checkpoint_best.bin`, read into `dict` from `file`).
pub fn load_vq(
    dict: &StateDict,
    part: VqPart,
    file: &Path,
    device: &Device,
) -> Result<(crate::vqvae::VqVae, crate::vqvae::Codebook, crate::vqvae::VqConfig), ModelError> {
    let config = vq_config(dict, part, file)?;
    let prefix = vq_prefix(dict, part, file)?;
    let (model, _) = load_mapped(crate::vqvae::VqVae::new(&config, device), dict, &vq_map(&config, &prefix), file)?;
    let k = &dict[&format!("{prefix}bottleneck.level_blocks.0.k")];
    let book = crate::vqvae::Codebook {
        codes: config.codes,
        width: config.code_width(),
        vectors: k.values.clone(),
        sum: k.values.clone(),
        count: vec![1.0; config.codes],
    };
    Ok((model, book, config))
}
