//! Reading other programs' weight files into name → tensor maps: safetensors and PyTorch
//! `torch.save` files (zip or legacy pickle, through burn's PyTorch reader), any float dtype
//! brought to f32; and moving such a map into a burn module by an explicit key map, with one
//! line per tensor that is missing or has the wrong shape.

use std::collections::BTreeMap;
use std::path::Path;

use burn::store::{ModuleSnapshot, SafetensorsStore};

use crate::ModelError;

mod parse;
mod pickle;

use parse::parse_npy;
pub use parse::{Entry, StateDict, to_f32};

/// A [`ModelError::Checkpoint`] for `path`.
pub(crate) fn fail(path: &Path, message: impl std::fmt::Display) -> ModelError {
    ModelError::Checkpoint { file: path.display().to_string(), message: message.to_string() }
}

/// Reads a safetensors file.
pub fn read_safetensors(path: &Path) -> Result<StateDict, ModelError> {
    let bytes = std::fs::read(path).map_err(|e| fail(path, e))?;
    let st = safetensors::SafeTensors::deserialize(&bytes)
        .map_err(|e| fail(path, format!("not a safetensors file ({e})")))?;
    let mut out = StateDict::new();
    for (name, view) in st.tensors() {
        let values = to_f32(view.data(), &format!("{:?}", view.dtype()))
            .map_err(|e| fail(path, format!("tensor '{name}' has {e}")))?;
        out.insert(name, Entry { shape: view.shape().to_vec(), values });
    }
    Ok(out)
}

/// Reads a PyTorch checkpoint (with burn's reader, or for ZIP files that pickle objects of other
/// classes, a lenient reader of its own): the float and 32/64-bit integer tensors of the dictionary under
/// `key` (e.g. "model"), or of the top level; tensors of other types (bool masks, bytes) are
/// skipped.
pub fn read_pytorch(path: &Path, key: Option<&str>) -> Result<StateDict, ModelError> {
    use burn::store::pytorch_reader::PytorchReader;
    if !path.is_file() {
        return Err(fail(path, "no such file"));
    }
    let opened = match key {
        Some(k) => PytorchReader::with_top_level_key(path, k),
        None => PytorchReader::new(path),
    };
    let reader = match opened {
        Ok(reader) => reader,
        Err(first) => {
            // Checkpoints that pickle objects of arbitrary classes beside the weights.
            let bytes = std::fs::read(path).map_err(|e| fail(path, e))?;
            return if bytes.starts_with(b"PK") {
                pickle::read_zip(&bytes, key)
                    .map_err(|e| fail(path, format!("not a readable PyTorch checkpoint ({e}); is the file complete?")))
            } else {
                Err(fail(path, format!("not a readable PyTorch checkpoint ({first})")))
            };
        }
    };
    let mut out = StateDict::new();
    for (name, tensor) in reader.tensors() {
        let dtype = format!("{:?}", tensor.dtype()).to_ascii_uppercase();
        if !matches!(dtype.as_str(), "F32" | "F64" | "F16" | "BF16" | "I64" | "I32") {
            continue;
        }
        let bytes = tensor.read().map_err(|e| fail(path, format!("tensor '{name}': {e} (truncated file?)")))?;
        let values = to_f32(&bytes, &dtype).map_err(|e| fail(path, format!("tensor '{name}' has {e}")))?;
        let shape = tensor.shape().to_vec();
        if values.len() != shape.iter().product::<usize>() {
            return Err(fail(path, format!("tensor '{name}' holds {} values for shape {shape:?}", values.len())));
        }
        out.insert(name.clone(), Entry { shape, values });
    }
    Ok(out)
}

/// How a source tensor becomes a module tensor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    /// The same shape and order.
    Same,
    /// A 2-d matrix transposed (PyTorch's `Linear` weight (out, in) → burn's (in, out)).
    Transposed,
}

/// One module tensor and where it comes from.
#[derive(Clone, Debug, PartialEq)]
pub struct Mapping {
    /// The module's tensor path (e.g. `layers.0.in_proj.weight`).
    pub ours: String,
    /// The source's key (e.g. `seqTransEncoder.layers.0.self_attn.in_proj_weight`).
    pub theirs: String,
    /// How the values are laid out.
    pub layout: Layout,
}

impl Mapping {
    /// A tensor taken as it is.
    pub fn same(ours: impl Into<String>, theirs: impl Into<String>) -> Mapping {
        Mapping { ours: ours.into(), theirs: theirs.into(), layout: Layout::Same }
    }

    /// A layer's weight and bias under two prefixes, both as they are (convolutions, and layers
    /// whose weight this project keeps as (out, in) too).
    pub fn weight_bias(ours: &str, theirs: &str) -> [Mapping; 2] {
        [
            Mapping::same(format!("{ours}.weight"), format!("{theirs}.weight")),
            Mapping::same(format!("{ours}.bias"), format!("{theirs}.bias")),
        ]
    }

    /// A PyTorch `Linear` (weight transposed, bias as it is) under two prefixes.
    pub fn linear(ours: &str, theirs: &str) -> [Mapping; 2] {
        let [weight, bias] = Mapping::weight_bias(ours, theirs);
        [Mapping { layout: Layout::Transposed, ..weight }, bias]
    }

    /// A PyTorch `LayerNorm` (weight → gamma, bias → beta).
    pub fn layer_norm(ours: &str, theirs: &str) -> [Mapping; 2] {
        [
            Mapping::same(format!("{ours}.gamma"), format!("{theirs}.weight")),
            Mapping::same(format!("{ours}.beta"), format!("{theirs}.bias")),
        ]
    }
}

fn transpose(e: &Entry) -> Entry {
    let [r, c] = e.shape[..] else { return e.clone() };
    let mut values = vec![0.0; r * c];
    for i in 0..r {
        for j in 0..c {
            values[j * r + i] = e.values[i * c + j];
        }
    }
    Entry { shape: vec![c, r], values }
}

/// Loads `dict` (read from `file`) into `model` by `map`, which must name every tensor of the
/// module exactly once. Every source tensor that is absent or has the wrong shape is reported,
/// one line each (`FILE: missing 'KEY' (expected shape […])`); tensors of `dict` that no mapping uses are
/// returned (the reference loads its diffusion checkpoint non-strictly, so a caller may allow
/// them).
pub fn load_mapped<M: ModuleSnapshot>(
    mut model: M,
    dict: &StateDict,
    map: &[Mapping],
    file: &Path,
) -> Result<(M, Vec<String>), ModelError> {
    let wanted: BTreeMap<String, Vec<usize>> =
        model.collect(None, None, true).into_iter().map(|t| (t.name.clone(), t.shape.to_vec())).collect();
    let mut problems = Vec::new();
    let mut tensors: Vec<(String, Entry)> = Vec::new();
    for m in map {
        let Some(expected) = wanted.get(&m.ours) else {
            return Err(ModelError::Config(format!("key map names '{}', which the network does not have", m.ours)));
        };
        let theirs_shape: Vec<usize> = match m.layout {
            Layout::Same => expected.clone(),
            Layout::Transposed => expected.iter().rev().copied().collect(),
        };
        match dict.get(&m.theirs) {
            None => problems.push(format!("missing '{}' (expected shape {theirs_shape:?})", m.theirs)),
            Some(e) if e.shape != theirs_shape => {
                problems.push(format!("'{}' has shape {:?}, expected {theirs_shape:?}", m.theirs, e.shape))
            }
            Some(e) => {
                let e = if m.layout == Layout::Transposed { transpose(e) } else { e.clone() };
                tensors.push((m.ours.clone(), e));
            }
        }
    }
    if let Some(unmapped) = wanted.keys().find(|k| !map.iter().any(|m| &m.ours == *k)) {
        return Err(ModelError::Config(format!("key map leaves the network's '{unmapped}' unset")));
    }
    if !problems.is_empty() {
        // One line per tensor, each naming the file.
        return Err(fail(file, problems.join(&format!("\n{}: ", file.display()))));
    }
    let used: std::collections::BTreeSet<&str> = map.iter().map(|m| m.theirs.as_str()).collect();
    let unused = dict.keys().filter(|k| !used.contains(k.as_str())).cloned().collect();
    let raw: Vec<(String, Vec<usize>, Vec<u8>)> = tensors
        .into_iter()
        .map(|(name, e)| (name, e.shape, e.values.iter().flat_map(|v| v.to_le_bytes()).collect()))
        .collect();
    let mut views = Vec::with_capacity(raw.len());
    for (name, shape, bytes) in &raw {
        let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape.clone(), bytes)
            .map_err(|e| fail(file, format!("tensor '{name}': {e}")))?;
        views.push((name.clone(), view));
    }
    let bytes = safetensors::serialize(views, None).map_err(|e| fail(file, e))?;
    let result = model.load_from(&mut SafetensorsStore::from_bytes(Some(bytes))).map_err(|e| fail(file, e))?;
    if !result.errors.is_empty() || !result.missing.is_empty() {
        return Err(fail(file, format!("{result}")));
    }
    Ok((model, unused))
}

/// Reads a NumPy `.npy` array (format 1.0–3.0, C or Fortran order; little-endian float32, float64, int32 or
/// int64), as the reference's normalisation statistics are stored. A small reader of its own:
/// these four element types are all the released files use.
pub fn read_npy(path: &Path) -> Result<Entry, ModelError> {
    let bytes = std::fs::read(path).map_err(|e| fail(path, e))?;
    parse_npy(&bytes).map_err(|e| fail(path, format!("not a readable .npy array ({e})")))
}
