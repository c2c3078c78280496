//! Reading other programs' weight files into name → tensor maps: safetensors and PyTorch
//! `torch.save` files (zip or legacy pickle, through burn's PyTorch reader), any float dtype
//! brought to f32; and moving such a map into a burn module by an explicit key map, with one
//! line per tensor that is missing or has the wrong shape.

use std::collections::BTreeMap;
use std::path::Path;

use burn::store::{ModuleSnapshot, SafetensorsStore};

use crate::ModelError;

mod pickle;

/// One tensor: shape and values.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    /// Shape.
    pub shape: Vec<usize>,
    /// Row-major values.
    pub values: Vec<f32>,
}

/// Tensors by name.
pub type StateDict = BTreeMap<String, Entry>;

/// A [`ModelError::Checkpoint`] for `path`.
pub(crate) fn fail(path: &Path, message: impl std::fmt::Display) -> ModelError {
    ModelError::Checkpoint { file: path.display().to_string(), message: message.to_string() }
}

/// Raw little-endian values of `dtype` (safetensors' names: F32, F64, F16, BF16, I64, I32) as
/// f32 (integers such as code indices or step counters are exact below 2²⁴).
pub fn to_f32(bytes: &[u8], dtype: &str) -> Result<Vec<f32>, String> {
    let pairs = || bytes.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]]));
    Ok(match dtype {
        "F32" => bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect(),
        "F64" => bytes
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f32)
            .collect(),
        "F16" => pairs().map(|b| half::f16::from_bits(b).to_f32()).collect(),
        "BF16" => pairs().map(|b| half::bf16::from_bits(b).to_f32()).collect(),
        "I64" => bytes
            .chunks_exact(8)
            .map(|c| i64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f32)
            .collect(),
        "I32" => bytes.chunks_exact(4).map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f32).collect(),
        other => return Err(format!("dtype {other}; expected a float or integer type")),
    })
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

fn parse_npy(bytes: &[u8]) -> Result<Entry, String> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err("no NUMPY magic".into());
    }
    let (header_len, start) = match bytes[6] {
        1 => (usize::from(u16::from_le_bytes([bytes[8], bytes[9]])), 10),
        2 | 3 if bytes.len() >= 12 => (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12),
        v => return Err(format!("format version {v}")),
    };
    let header = bytes.get(start..start + header_len).ok_or("the header is cut short")?;
    let header = std::str::from_utf8(header).map_err(|_| "the header is not text")?;
    let field = |name: &str| -> Result<&str, String> {
        let at = header.find(&format!("'{name}'")).ok_or(format!("the header has no '{name}'"))?;
        Ok(header[at + name.len() + 2..].trim_start().trim_start_matches(':').trim_start())
    };
    let descr = field("descr")?;
    let descr = descr.get(1..).and_then(|d| d.split('\'').next()).ok_or("unreadable 'descr'")?;
    let fortran = field("fortran_order")?.starts_with("True");
    let shape_text = field("shape")?;
    let shape_text = shape_text.strip_prefix('(').and_then(|s| s.split(')').next()).ok_or("unreadable 'shape'")?;
    let shape: Vec<usize> = shape_text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().map_err(|_| format!("unreadable shape '{shape_text}'")))
        .collect::<Result<_, _>>()?;
    let dtype = match descr {
        "<f4" => "F32",
        "<f8" => "F64",
        "<i4" => "I32",
        "<i8" => "I64",
        other => return Err(format!("element type '{other}' (float32, float64, int32 or int64 expected)")),
    };
    let size: usize = shape.iter().product();
    let width = if matches!(dtype, "F32" | "I32") { 4 } else { 8 };
    let data = &bytes[start + header_len..];
    if data.len() < size * width {
        return Err(format!(
            "{} bytes of data for shape {shape:?} ({} expected; truncated file?)",
            data.len(),
            size * width
        ));
    }
    let mut values = to_f32(&data[..size * width], dtype)?;
    if fortran && shape.len() > 1 {
        // Column-major storage: element (i0, i1, …) sits at i0 + n0·(i1 + n1·(…)).
        let stored = std::mem::take(&mut values);
        let strides: Vec<usize> = shape.iter().scan(1, |acc, &n| Some(std::mem::replace(acc, *acc * n))).collect();
        values = (0..size)
            .map(|row_major| {
                let (mut rest, mut offset) = (row_major, 0);
                for k in (0..shape.len()).rev() {
                    offset += (rest % shape[k]) * strides[k];
                    rest /= shape[k];
                }
                stored[offset]
            })
            .collect();
    }
    Ok(Entry { shape, values })
}

#[cfg(test)]
mod npy_tests {
    use super::parse_npy;

    fn npy(descr: &str, shape: &str, data: &[u8]) -> Vec<u8> {
        npy_order(descr, "False", shape, data)
    }

    fn npy_order(descr: &str, fortran: &str, shape: &str, data: &[u8]) -> Vec<u8> {
        let mut header = format!("{{'descr': '{descr}', 'fortran_order': {fortran}, 'shape': {shape}, }}");
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend((header.len() as u16).to_le_bytes());
        out.extend(header.as_bytes());
        out.extend(data);
        out
    }

    #[test]
    fn reads_float32_and_float64_columns() {
        let data: Vec<u8> = [1.5f32, -2.0, 0.25].iter().flat_map(|v| v.to_le_bytes()).collect();
        let e = parse_npy(&npy("<f4", "(3, 1)", &data)).unwrap();
        assert_eq!((e.shape, e.values), (vec![3, 1], vec![1.5, -2.0, 0.25]));
        let data: Vec<u8> = [7.0f64, 8.5].iter().flat_map(|v| v.to_le_bytes()).collect();
        let e = parse_npy(&npy("<f8", "(2,)", &data)).unwrap();
        assert_eq!((e.shape, e.values), (vec![2], vec![7.0, 8.5]));
    }

    /// A transposed array saved as it is: (2, 3) in column-major order reads row-major.
    #[test]
    fn reads_fortran_order() {
        let data: Vec<u8> = [1.0f32, 4.0, 2.0, 5.0, 3.0, 6.0].iter().flat_map(|v| v.to_le_bytes()).collect();
        let e = parse_npy(&npy_order("<f4", "True", "(2, 3)", &data)).unwrap();
        assert_eq!((e.shape, e.values), (vec![2, 3], vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]));
    }

    #[test]
    fn refuses_what_it_cannot_read() {
        let data: Vec<u8> = [1.0f32, 2.0].iter().flat_map(|v| v.to_le_bytes()).collect();
        assert!(parse_npy(&npy("<f4", "(3,)", &data)).unwrap_err().contains("truncated"));
        assert!(parse_npy(&npy(">f4", "(2,)", &data)).unwrap_err().contains("'>f4'"));
        assert!(parse_npy(b"not numpy").unwrap_err().contains("magic"));
    }
}
