//! The weight-file parsing that needs no tensor library: the name → tensor map, raw values of
//! any float or integer dtype as f32, and NumPy `.npy` arrays. Kept free of burn so that the
//! fuzz targets (`fuzz/`) compile it on its own.

use std::collections::BTreeMap;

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

pub fn parse_npy(bytes: &[u8]) -> Result<Entry, String> {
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
    let width = if matches!(dtype, "F32" | "I32") { 4 } else { 8 };
    let (size, bytes_needed) = shape
        .iter()
        .try_fold(1usize, |acc, &n| acc.checked_mul(n))
        .and_then(|size| Some((size, size.checked_mul(width)?)))
        .ok_or_else(|| format!("shape {shape:?} has more elements than memory can hold"))?;
    let data = &bytes[start + header_len..];
    if data.len() < bytes_needed {
        return Err(format!(
            "{} bytes of data for shape {shape:?} ({bytes_needed} expected; truncated file?)",
            data.len()
        ));
    }
    let mut values = to_f32(&data[..bytes_needed], dtype)?;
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

    /// A header whose shape multiplies past `usize` (or whose bytes do) is refused with a line,
    /// not a wrapped size that reads past the data.
    #[test]
    fn a_shape_whose_size_overflows_is_refused() {
        for shape in ["(4294967296, 4294967297)", "(4611686018427387904,)", "(3, 6148914691236517206)"] {
            let err = parse_npy(&npy("<f4", shape, &[0; 16])).unwrap_err();
            assert!(err.contains("more elements than memory can hold"), "{shape}: {err}");
        }
    }
}
