//! A lenient reader of `torch.save` ZIP checkpoints, for files burn's PyTorch reader refuses:
//! those that pickle instances of arbitrary Python classes beside the weights. The reference's
//! codebook checkpoint is one (`{"args": easydict.EasyDict(…), "epoch": …, "model_dict": …}`;
//! an `EasyDict` is a `dict` subclass, pickled as NEWOBJ followed by SETITEMS, which burn's
//! reader does not accept on an object it cannot construct).
//!
//! It runs the pickle opcodes a Python 3 `torch.save` emits, keeps every object of an unknown
//! class as an inert record (its items, list entries and state are kept but never called), and
//! turns `torch._utils._rebuild_tensor_v2` calls on persistent storage ids into tensors read from
//! the archive's `data/` entries. No Python code is ever run: globals are names only.

use std::collections::HashMap;
use std::io::Read;

use super::{Entry, StateDict, to_f32};

#[derive(Clone, Debug)]
enum Value {
    None,
    /// Booleans, floats and byte strings: their values are never needed.
    Scalar,
    Int(i64),
    Str(String),
    Tuple(Vec<Value>),
    List(Vec<Value>),
    Dict(Vec<(Value, Value)>),
    Global(String),
    /// An instance of a class this reader does not know, kept inert.
    Object,
    Storage {
        key: String,
        dtype: &'static str,
    },
    Tensor {
        key: String,
        dtype: &'static str,
        offset: usize,
        shape: Vec<usize>,
        stride: Vec<usize>,
    },
    Mark,
}

fn err(message: impl Into<String>) -> String {
    message.into()
}

fn storage_dtype(class: &str) -> &'static str {
    match class.rsplit('.').next().unwrap_or("") {
        "FloatStorage" => "F32",
        "DoubleStorage" => "F64",
        "HalfStorage" => "F16",
        "BFloat16Storage" => "BF16",
        "LongStorage" => "I64",
        "IntStorage" => "I32",
        _ => "",
    }
}

struct Machine {
    stack: Vec<Value>,
    memo: HashMap<u32, Value>,
}

impl Machine {
    fn pop(&mut self) -> Result<Value, String> {
        self.stack.pop().ok_or_else(|| err("pickle stack underflow"))
    }

    fn pop_mark(&mut self) -> Result<Vec<Value>, String> {
        let at = self.stack.iter().rposition(|v| matches!(v, Value::Mark)).ok_or_else(|| err("pickle MARK missing"))?;
        let items = self.stack.split_off(at + 1);
        self.stack.pop();
        Ok(items)
    }

    fn top(&mut self) -> Result<&mut Value, String> {
        self.stack.last_mut().ok_or_else(|| err("pickle stack underflow"))
    }

    fn set_items(&mut self, items: Vec<Value>) -> Result<(), String> {
        let mut pairs = Vec::with_capacity(items.len() / 2);
        let mut it = items.into_iter();
        while let (Some(k), Some(v)) = (it.next(), it.next()) {
            pairs.push((k, v));
        }
        match self.top()? {
            Value::Dict(d) => d.extend(pairs),
            Value::Object => {}
            other => return Err(err(format!("SETITEMS on {other:?}"))),
        }
        Ok(())
    }

    fn append(&mut self, items: Vec<Value>) -> Result<(), String> {
        match self.top()? {
            Value::List(l) => l.extend(items),
            Value::Object => {}
            other => return Err(err(format!("APPENDS on {other:?}"))),
        }
        Ok(())
    }

    fn reduce(&mut self, callable: Value, args: Value) -> Result<Value, String> {
        let name = match callable {
            Value::Global(n) => n,
            other => return Err(err(format!("REDUCE of {other:?}"))),
        };
        let args = match args {
            Value::Tuple(a) => a,
            _ => Vec::new(),
        };
        let usize_list = |v: &Value| -> Result<Vec<usize>, String> {
            match v {
                Value::Tuple(xs) | Value::List(xs) => xs
                    .iter()
                    .map(|x| match x {
                        Value::Int(i) if *i >= 0 => Ok(*i as usize),
                        _ => Err(err("a tensor size or stride that is not a non-negative integer")),
                    })
                    .collect(),
                _ => Err(err("a tensor size or stride that is not a tuple")),
            }
        };
        Ok(match name.as_str() {
            "torch._utils._rebuild_tensor_v2" | "torch._utils._rebuild_tensor" => {
                let (Some(Value::Storage { key, dtype }), Some(Value::Int(offset)), Some(size), Some(stride)) =
                    (args.first(), args.get(1), args.get(2), args.get(3))
                else {
                    return Err(err("a _rebuild_tensor call with unexpected arguments"));
                };
                Value::Tensor {
                    key: key.clone(),
                    dtype,
                    offset: *offset as usize,
                    shape: usize_list(size)?,
                    stride: usize_list(stride)?,
                }
            }
            "torch._utils._rebuild_parameter" => args.into_iter().next().unwrap_or(Value::None),
            "collections.OrderedDict" | "builtins.dict" => Value::Dict(Vec::new()),
            _ => Value::Object,
        })
    }

    fn run(&mut self, data: &[u8]) -> Result<Value, String> {
        let mut r = data;
        let take = |n: usize, r: &mut &[u8]| -> Result<Vec<u8>, String> {
            if r.len() < n {
                return Err(err("the pickle ends early (truncated file?)"));
            }
            let (a, b) = r.split_at(n);
            *r = b;
            Ok(a.to_vec())
        };
        let le = |b: &[u8]| b.iter().rev().fold(0u64, |acc, &x| (acc << 8) | u64::from(x));
        loop {
            let op = take(1, &mut r)?[0];
            match op {
                0x80 => {
                    take(1, &mut r)?;
                }
                0x95 => {
                    take(8, &mut r)?;
                }
                b'.' => return self.pop(),
                b'(' => self.stack.push(Value::Mark),
                b'N' => self.stack.push(Value::None),
                0x88 => self.stack.push(Value::Scalar),
                0x89 => self.stack.push(Value::Scalar),
                b'J' => {
                    let b = take(4, &mut r)?;
                    self.stack.push(Value::Int(i64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]]))));
                }
                b'K' => {
                    let b = take(1, &mut r)?;
                    self.stack.push(Value::Int(i64::from(b[0])));
                }
                b'M' => {
                    let b = take(2, &mut r)?;
                    self.stack.push(Value::Int(le(&b) as i64));
                }
                0x8a => {
                    let n = take(1, &mut r)?[0] as usize;
                    let b = take(n, &mut r)?;
                    let mut v = le(&b) as i64;
                    if n > 0 && n < 8 && b[n - 1] & 0x80 != 0 {
                        v -= 1i64 << (8 * n);
                    }
                    self.stack.push(Value::Int(v));
                }
                b'G' => {
                    take(8, &mut r)?;
                    self.stack.push(Value::Scalar);
                }
                b'X' | 0x8c | 0x8d => {
                    let n = match op {
                        b'X' => le(&take(4, &mut r)?) as usize,
                        0x8c => take(1, &mut r)?[0] as usize,
                        _ => le(&take(8, &mut r)?) as usize,
                    };
                    let s =
                        String::from_utf8(take(n, &mut r)?).map_err(|_| err("a pickle string that is not UTF-8"))?;
                    self.stack.push(Value::Str(s));
                }
                b'C' | b'B' | 0x8e => {
                    let n = match op {
                        b'C' => take(1, &mut r)?[0] as usize,
                        b'B' => le(&take(4, &mut r)?) as usize,
                        _ => le(&take(8, &mut r)?) as usize,
                    };
                    take(n, &mut r)?;
                    self.stack.push(Value::Scalar);
                }
                b'}' => self.stack.push(Value::Dict(Vec::new())),
                b']' => self.stack.push(Value::List(Vec::new())),
                b')' => self.stack.push(Value::Tuple(Vec::new())),
                b't' => {
                    let items = self.pop_mark()?;
                    self.stack.push(Value::Tuple(items));
                }
                b'l' => {
                    let items = self.pop_mark()?;
                    self.stack.push(Value::List(items));
                }
                b'd' => {
                    let items = self.pop_mark()?;
                    self.stack.push(Value::Dict(Vec::new()));
                    self.set_items(items)?;
                }
                0x85..=0x87 => {
                    let n = (op - 0x84) as usize;
                    if self.stack.len() < n {
                        return Err(err("pickle stack underflow"));
                    }
                    let items = self.stack.split_off(self.stack.len() - n);
                    self.stack.push(Value::Tuple(items));
                }
                b'q' | b'r' | 0x94 => {
                    let idx = match op {
                        b'q' => u32::from(take(1, &mut r)?[0]),
                        b'r' => le(&take(4, &mut r)?) as u32,
                        _ => self.memo.len() as u32,
                    };
                    let top = self.top()?.clone();
                    self.memo.insert(idx, top);
                }
                b'h' | b'j' => {
                    let idx = if op == b'h' { u32::from(take(1, &mut r)?[0]) } else { le(&take(4, &mut r)?) as u32 };
                    let v = self.memo.get(&idx).cloned().ok_or_else(|| err(format!("pickle memo {idx} missing")))?;
                    self.stack.push(v);
                }
                b's' => {
                    let v = self.pop()?;
                    let k = self.pop()?;
                    self.set_items(vec![k, v])?;
                }
                b'u' => {
                    let items = self.pop_mark()?;
                    self.set_items(items)?;
                }
                b'a' => {
                    let v = self.pop()?;
                    self.append(vec![v])?;
                }
                b'e' => {
                    let items = self.pop_mark()?;
                    self.append(items)?;
                }
                b'c' => {
                    let mut line = || -> Result<String, String> {
                        let end = r.iter().position(|&b| b == b'\n').ok_or_else(|| err("the pickle ends early"))?;
                        let s = String::from_utf8_lossy(&r[..end]).into_owned();
                        r = &r[end + 1..];
                        Ok(s)
                    };
                    let (module, name) = (line()?, line()?);
                    self.stack.push(Value::Global(format!("{module}.{name}")));
                }
                0x93 => {
                    let name = self.pop()?;
                    let module = self.pop()?;
                    let (Value::Str(m), Value::Str(n)) = (module, name) else {
                        return Err(err("STACK_GLOBAL of non-strings"));
                    };
                    self.stack.push(Value::Global(format!("{m}.{n}")));
                }
                b'R' => {
                    let args = self.pop()?;
                    let callable = self.pop()?;
                    let v = self.reduce(callable, args)?;
                    self.stack.push(v);
                }
                0x81 => {
                    let _args = self.pop()?;
                    let class = self.pop()?;
                    let name = match class {
                        Value::Global(n) => n,
                        other => return Err(err(format!("NEWOBJ of {other:?}"))),
                    };
                    self.stack.push(if name == "collections.OrderedDict" {
                        Value::Dict(Vec::new())
                    } else {
                        Value::Object
                    });
                }
                b'b' => {
                    let _state = self.pop()?;
                }
                b'Q' => {
                    let pid = self.pop()?;
                    let Value::Tuple(fields) = pid else { return Err(err("a persistent id that is not a tuple")) };
                    let (Some(Value::Global(class)), Some(Value::Str(key))) = (fields.get(1), fields.get(2)) else {
                        return Err(err("a persistent id that is not ('storage', type, key, location, size)"));
                    };
                    self.stack.push(Value::Storage { key: key.clone(), dtype: storage_dtype(class) });
                }
                b'0' => {
                    self.pop()?;
                }
                b'1' => {
                    self.pop_mark()?;
                }
                b'2' => {
                    let top = self.top()?.clone();
                    self.stack.push(top);
                }
                other => return Err(err(format!("pickle opcode 0x{other:02x} is not supported"))),
            }
        }
    }
}

/// Tensors of a nested dictionary, named by their dotted paths.
fn collect(prefix: &str, value: Value, out: &mut Vec<(String, Value)>) {
    match value {
        Value::Dict(pairs) => {
            for (k, v) in pairs {
                let name = match k {
                    Value::Str(s) => s,
                    Value::Int(i) => i.to_string(),
                    _ => continue,
                };
                let full = if prefix.is_empty() { name } else { format!("{prefix}.{name}") };
                collect(&full, v, out);
            }
        }
        t @ Value::Tensor { .. } => out.push((prefix.to_string(), t)),
        _ => {}
    }
}

fn element_size(dtype: &str) -> usize {
    match dtype {
        "F64" | "I64" => 8,
        "F16" | "BF16" => 2,
        _ => 4,
    }
}

/// The float and integer tensors of a ZIP checkpoint's dictionary under `key` (or the top level).
pub fn read_zip(bytes: &[u8], key: Option<&str>) -> Result<StateDict, String> {
    let mut archive =
        zip::ZipArchive::new(std::io::Cursor::new(bytes)).map_err(|e| err(format!("not a ZIP checkpoint ({e})")))?;
    let pkl = (0..archive.len())
        .filter_map(|i| archive.name_for_index(i).and_then(Result::ok).map(|n| n.to_string()))
        .find(|n| n.ends_with("/data.pkl") || n == "data.pkl")
        .ok_or_else(|| err("no data.pkl in the archive"))?;
    let root = pkl.trim_end_matches("data.pkl").to_string();
    // PyTorch stores its entries uncompressed; a compressed one may expand to this much at most.
    let limit = (bytes.len() as u64).saturating_mul(64);
    let mut data = Vec::new();
    archive
        .by_name(&pkl)
        .map_err(|e| err(e.to_string()))?
        .take(limit)
        .read_to_end(&mut data)
        .map_err(|e| err(e.to_string()))?;
    let mut machine = Machine { stack: Vec::new(), memo: HashMap::new() };
    let mut top = machine.run(&data)?;
    if let Some(k) = key {
        let Value::Dict(pairs) = top else { return Err(err(format!("the checkpoint is not a dictionary with '{k}'"))) };
        top = pairs
            .into_iter()
            .find(|(name, _)| matches!(name, Value::Str(s) if s == k))
            .map(|(_, v)| v)
            .ok_or_else(|| err(format!("the checkpoint has no '{k}' entry")))?;
    }
    let mut tensors = Vec::new();
    collect("", top, &mut tensors);
    let mut storages: HashMap<String, Vec<u8>> = HashMap::new();
    let mut out = StateDict::new();
    for (name, t) in tensors {
        let Value::Tensor { key, dtype, offset, shape, stride } = t else { continue };
        if dtype.is_empty() {
            continue;
        }
        if !storages.contains_key(&key) {
            let mut b = Vec::new();
            archive
                .by_name(&format!("{root}data/{key}"))
                .map_err(|e| err(format!("tensor '{name}': storage {key}: {e} (truncated file?)")))?
                .take(limit)
                .read_to_end(&mut b)
                .map_err(|e| err(format!("tensor '{name}': storage {key}: {e}")))?;
            storages.insert(key.clone(), b);
        }
        let storage = &storages[&key];
        let size = element_size(dtype);
        let held = storage.len() / size;
        // Every element's index within the storage: offset + Σ (dᵢ − 1)·sᵢ at most, checked so
        // that a damaged header is an error rather than a wrapped index or a huge allocation.
        let too_big = || err(format!("tensor '{name}': shape {shape:?} has more elements than memory can hold"));
        let n = shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d)).ok_or_else(too_big)?;
        let reach = shape
            .iter()
            .zip(&stride)
            .try_fold(offset, |a, (&d, &s)| a.checked_add(d.saturating_sub(1).checked_mul(s)?));
        if n > 0 && (stride.len() < shape.len() || reach.is_none_or(|r| r >= held)) {
            return Err(err(format!("tensor '{name}' reaches past its storage (truncated file?)")));
        }
        // More elements than the storage holds only by repeating some (a stride of 0).
        if n > held && (stride.iter().all(|&s| s != 0) || n > 1 << 28) {
            return Err(too_big());
        }
        let mut raw = Vec::with_capacity(n * size);
        for flat in 0..n {
            let (mut rest, mut at) = (flat, offset);
            for (d, s) in shape.iter().zip(&stride).rev() {
                at += (rest % d) * s;
                rest /= d;
            }
            let bytes = storage
                .get(at * size..(at + 1) * size)
                .ok_or_else(|| err(format!("tensor '{name}' reaches past its storage (truncated file?)")))?;
            raw.extend_from_slice(bytes);
        }
        let values = to_f32(&raw, dtype).map_err(|e| err(format!("tensor '{name}': {e}")))?;
        out.insert(name, Entry { shape, values });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use std::path::Path;

    /// On files both can read, the lenient reader gives exactly what burn's reader gives.
    #[test]
    fn agrees_with_burns_reader() {
        let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden");
        for (file, key) in [("ref_denoiser/small.pt", None), ("wavlm/base_like.microsoft.pt", Some("model"))] {
            let path = golden.join(file);
            let burn = super::super::read_pytorch(&path, key).unwrap();
            let ours = super::read_zip(&std::fs::read(&path).unwrap(), key).unwrap();
            assert!(!ours.is_empty());
            assert_eq!(burn, ours, "{file}");
        }
    }

    /// A truncated archive or pickle is an error, never a panic or a partial dictionary.
    #[test]
    fn truncated_files_are_errors() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/ref_vqvae/small.bin");
        let bytes = std::fs::read(path).unwrap();
        assert!(super::read_zip(&bytes, Some("model_dict")).is_ok());
        for cut in [bytes.len() / 2, bytes.len() - 100, 200] {
            assert!(super::read_zip(&bytes[..cut], Some("model_dict")).is_err(), "cut at {cut}");
        }
    }

    /// A ZIP checkpoint of one float tensor `w` with the given header values (as a damaged or
    /// hostile file may give them) over a storage of four floats.
    fn checkpoint(offset: u8, shape: &[u64], stride: &[u64]) -> Vec<u8> {
        use std::io::Write;
        let int = |v: u64| [&[0x8a, 8][..], &v.to_le_bytes()].concat();
        let text = |t: &str| [&[b'X'][..], &(t.len() as u32).to_le_bytes(), t.as_bytes()].concat();
        let mut p: Vec<u8> = vec![0x80, 2, b'}', b'('];
        p.extend(text("w"));
        p.extend(b"ctorch._utils\n_rebuild_tensor_v2\n(");
        p.extend(b"(");
        p.extend(text("storage"));
        p.extend(b"ctorch\nFloatStorage\n");
        p.extend(text("0"));
        p.extend(text("cpu"));
        p.extend(int(4));
        p.extend(b"tQ");
        p.extend([b'K', offset]);
        p.push(b'(');
        shape.iter().for_each(|&d| p.extend(int(d)));
        p.extend(b"t(");
        stride.iter().for_each(|&d| p.extend(int(d)));
        p.extend(b"ttRu.");
        let mut out = std::io::Cursor::new(Vec::new());
        let mut zip = zip::ZipWriter::new(&mut out);
        let stored = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
        zip.start_file("archive/data.pkl", stored).unwrap();
        zip.write_all(&p).unwrap();
        zip.start_file("archive/data/0", stored).unwrap();
        zip.write_all(&[1.0f32, 2.0, 3.0, 4.0].iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>()).unwrap();
        zip.finish().unwrap();
        out.into_inner()
    }

    /// Sizes, strides and offsets that reach past the storage or multiply past memory are
    /// errors, not wrapped indices or an allocation the size of the header's claim.
    #[test]
    fn tensor_headers_past_their_storage_are_refused() {
        let ok = super::read_zip(&checkpoint(0, &[2, 2], &[1, 2]), None).unwrap();
        assert_eq!(ok["w"].shape, vec![2, 2]);
        assert_eq!(ok["w"].values, vec![1.0, 3.0, 2.0, 4.0]);
        let repeated = super::read_zip(&checkpoint(1, &[3], &[0]), None).unwrap();
        assert_eq!(repeated["w"].values, vec![2.0; 3]);
        for (offset, shape, stride, what) in [
            (0, vec![1u64 << 40, 1 << 40], vec![1u64, 1], "more elements than memory can hold"),
            (0, vec![1 << 30], vec![0], "more elements than memory can hold"),
            (0, vec![1 << 40], vec![1], "reaches past its storage"),
            (0, vec![2, 3], vec![3, 1], "reaches past its storage"),
            (4, vec![1], vec![1], "reaches past its storage"),
            (0, vec![2, 2], vec![1], "reaches past its storage"),
            (0, vec![2], vec![1 << 62], "reaches past its storage"),
        ] {
            let err = super::read_zip(&checkpoint(offset, &shape, &stride), None).unwrap_err();
            assert!(err.contains(what), "offset {offset}, shape {shape:?}, stride {stride:?}: {err}");
        }
    }
}
