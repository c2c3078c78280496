//! The reference implementation's released checkpoints (YoungSeng/UnifiedGesture): how their
//! tensors map onto this project's networks, and the network sizes read from the tensors' shapes
//! (SPEC §4.7, §5.3 "Checkpoint key map", §6). Everything here builds compat-profile networks.

use std::path::Path;

use burn::tensor::Device;

use crate::ModelError;
use crate::checkpoint::{Mapping, StateDict, fail, load_mapped};
use crate::diffusion::{Denoiser, DenoiserConfig};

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
    if heads == 0 || !d.is_multiple_of(heads) || !(d / heads).is_multiple_of(2) {
        return Err(fail(
            file,
            format!(
                "{heads} self-attention heads do not split the denoiser's width {d} \
                 ('input_process.poseEmbedding.weight' {pose:?}) into heads of even width; the released model has {REFERENCE_HEADS}"
            ),
        ));
    }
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
    let conv = Mapping::weight_bias;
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

/// Channels per node of one of the reference's layers, from a weight's rows and the node count.
fn per_node(rows: usize, nodes: usize, key: &str, file: &Path) -> Result<usize, ModelError> {
    if nodes == 0 || !rows.is_multiple_of(nodes) {
        return Err(fail(
            file,
            format!("'{key}' has {rows} rows, not a multiple of the skeleton's {nodes} nodes: a topology mismatch"),
        ));
    }
    Ok(rows / nodes)
}

/// The retargeting network's sizes for `spec` from the reference's `auto_encoder.pt` and
/// `static_encoder.pt` state dicts (`ae`, `st`), with the compat global rule (Q16).
pub fn retarget_config(
    ae: &StateDict,
    st: &StateDict,
    spec: &crate::retarget::SkeletonSpec,
    files: (&Path, &Path),
) -> Result<crate::retarget::RetargetConfig, ModelError> {
    sizes(ae, st, spec, &spec.graph(&compat_graph_config())?, files)
}

/// The graph settings of the reference (distance 2, the compat global rule), sizes aside.
fn compat_graph_config() -> crate::retarget::RetargetConfig {
    crate::retarget::RetargetConfig {
        global_rule: crate::retarget::GlobalRule::Compat,
        ..crate::retarget::RetargetConfig::paper()
    }
}

/// [`retarget_config`] on the skeleton's compat graph `g`.
fn sizes(
    ae: &StateDict,
    st: &StateDict,
    spec: &crate::retarget::SkeletonSpec,
    g: &crate::retarget::SkeletonGraph,
    files: (&Path, &Path),
) -> Result<crate::retarget::RetargetConfig, ModelError> {
    let (n0, n1) = (g.nodes0(), g.nodes1());
    let conv0 = shape(ae, "enc.layers.0.0.weight", 3, files.0)?;
    let conv1 = shape(ae, "enc.layers.1.0.weight", 3, files.0)?;
    let lin0 = shape(st, "layers.0.0.weight", 2, files.1)?;
    let lin1 = shape(st, "layers.1.0.weight", 2, files.1)?;
    let m1 = per_node(conv0[0], n0, "enc.layers.0.0.weight", files.0)?;
    let m2 = per_node(conv1[0], n1, "enc.layers.1.0.weight", files.0)?;
    let s1 = per_node(lin0[0], n0, "layers.0.0.weight", files.1)?;
    let s2 = per_node(lin1[0], n1, "layers.1.0.weight", files.1)?;
    if conv0[1] != 4 * n0 || lin0[1] != 3 * n0 {
        return Err(fail(
            files.0,
            format!(
                "'enc.layers.0.0.weight' reads {} channels; skeleton '{}' has {n0} nodes × 4: a topology mismatch",
                conv0[1], spec.name
            ),
        ));
    }
    let config = crate::retarget::RetargetConfig {
        preset: "compat".into(),
        motion_channels: [4, m1, m2],
        static_channels: [3, s1, s2],
        kernel: conv0[2],
        ..compat_graph_config()
    };
    config.validate().map_err(|e| fail(files.0, format!("the sizes do not make a retargeting network: {e}")))?;
    Ok(config)
}

/// Where each tensor of a compat [`crate::retarget::SkeletonNets`] comes from: `auto_encoder.`
/// and `static_encoder.` prefix the keys of the two files.
pub fn retarget_map() -> Vec<Mapping> {
    let mut map = Vec::new();
    for (ours, theirs) in [
        ("statics.l0", "static_encoder.layers.0.0"),
        ("statics.l1", "static_encoder.layers.1.0"),
        ("encoder.conv0", "auto_encoder.enc.layers.0.0"),
        ("encoder.off0", "auto_encoder.enc.layers.0.0.offset_enc"),
        ("encoder.conv1", "auto_encoder.enc.layers.1.0"),
        ("encoder.off1", "auto_encoder.enc.layers.1.0.offset_enc"),
        ("decoder.conv0", "auto_encoder.dec.layers.0.2"),
        ("decoder.off0", "auto_encoder.dec.layers.0.2.offset_enc"),
        ("decoder.conv1", "auto_encoder.dec.layers.1.2"),
        ("decoder.off1", "auto_encoder.dec.layers.1.2.offset_enc"),
    ] {
        map.extend(Mapping::weight_bias(ours, theirs));
    }
    map
}

/// Checks that a mask or pooling matrix of the checkpoint is the one this skeleton's graph gives.
fn same_structure(dict: &StateDict, key: &str, ours: &[f32], skeleton: &str, file: &Path) -> Result<(), ModelError> {
    let theirs = dict.get(key).ok_or_else(|| fail(file, format!("missing '{key}'")))?;
    let differs =
        theirs.values.len() != ours.len() || theirs.values.iter().zip(ours).any(|(a, b)| (a - b).abs() > 1e-6);
    if differs {
        return Err(fail(
            file,
            format!(
                "'{key}' is not the structure of skeleton '{skeleton}': a topology mismatch (topology0 is Trinity, topology1 ZEGGS)"
            ),
        ));
    }
    Ok(())
}

/// One skeleton's compat retargeting networks (static encoder, encoder, decoder) from the
/// reference's `auto_encoder.pt` and `static_encoder.pt` (read into `ae` and `st` from `files`).
/// The checkpoint's masks and pooling matrices must be those of `spec`'s graph.
pub fn load_retarget(
    ae: &StateDict,
    st: &StateDict,
    spec: &crate::retarget::SkeletonSpec,
    files: (&Path, &Path),
    device: &Device,
) -> Result<(crate::retarget::SkeletonNets, crate::retarget::RetargetConfig), ModelError> {
    use crate::retarget::layers::{conv_mask, pool_matrix, skeletal_mask, unpool_matrix};
    let g = spec.graph(&compat_graph_config())?;
    let config = sizes(ae, st, spec, &g, files)?;
    let [_, m1, m2] = config.motion_channels;
    let [_, s1, _] = config.static_channels;
    let conv_mask = |n: &[Vec<usize>], i, o| conv_mask(n, i, o, config.kernel);
    let (n0, n1) = (g.nodes0(), g.nodes1());
    let name = spec.name.as_str();
    same_structure(ae, "enc.layers.0.0.mask", &conv_mask(&g.neighbours0, 4, m1), name, files.0)?;
    same_structure(ae, "enc.layers.1.0.mask", &conv_mask(&g.neighbours1, m1, m2), name, files.0)?;
    same_structure(ae, "dec.layers.0.2.mask", &conv_mask(&g.neighbours1, m2, m1), name, files.0)?;
    same_structure(ae, "dec.layers.1.2.mask", &conv_mask(&g.neighbours0, m1, 4), name, files.0)?;
    same_structure(ae, "enc.layers.0.1.weight", &pool_matrix(&g.pool1.groups, n0, m1), name, files.0)?;
    same_structure(ae, "enc.layers.1.1.weight", &pool_matrix(&g.pool2.groups, n1, m2), name, files.0)?;
    same_structure(ae, "dec.unpools.0.weight", &unpool_matrix(&g.pool2.groups, n1, m2), name, files.0)?;
    same_structure(ae, "dec.unpools.1.weight", &unpool_matrix(&g.pool1.groups, n0, m1), name, files.0)?;
    same_structure(st, "layers.0.0.mask", &skeletal_mask(&g.neighbours0, 3, s1), name, files.1)?;
    let mut dict = StateDict::new();
    for (prefix, d) in [("auto_encoder.", ae), ("static_encoder.", st)] {
        for (key, e) in d {
            dict.insert(format!("{prefix}{key}"), e.clone());
        }
    }
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    let fresh = crate::retarget::SkeletonNets::new(&g, &config, spec.channels(), &mut rng, device);
    let (nets, _) = load_mapped(fresh, &dict, &retarget_map(), files.0)?;
    Ok((nets, config))
}

/// The static encoder's input in the reference's pairing (Q17): joint k's OFFSET for node k,
/// the root's first, flattened joint-major as `(1, 3·J)`.
pub fn static_input(offsets: &[[f64; 3]], device: &Device) -> burn::tensor::Tensor<2> {
    let flat: Vec<f32> = offsets.iter().flat_map(|o| o.map(|x| x as f32)).collect();
    burn::tensor::Tensor::from_data(burn::tensor::TensorData::new(flat, [1, 3 * offsets.len()]), device)
}
