//! PyTorch checkpoints (ZIP, TAR or legacy pickle) read by burn's PyTorch reader, the
//! `pytorch-reader` crate that `import reference` and WavLM loading try first, used as the
//! project uses it: the tensors at the top level and under "model", each tensor's bytes, and the
//! configuration pickled under "cfg". Any bytes: a reader, or an error, never a panic.
#![no_main]

use std::path::PathBuf;
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use pytorch_reader::PytorchReader;

/// The reader takes a path: one file per fuzzing process, rewritten for each input.
static PATH: OnceLock<PathBuf> = OnceLock::new();

fuzz_target!(|data: &[u8]| {
    let path = PATH.get_or_init(|| std::env::temp_dir().join(format!("unigesture-fuzz-{}.pt", std::process::id())));
    if std::fs::write(path, data).is_err() {
        return;
    }
    for key in [None, Some("model")] {
        let reader = match key {
            Some(k) => PytorchReader::with_top_level_key(path, k),
            None => PytorchReader::new(path),
        };
        if let Ok(reader) = reader {
            for tensor in reader.tensors().values() {
                let _ = tensor.read();
            }
        }
    }
    let _ = PytorchReader::load_config::<serde_json::Value, _>(path, Some("cfg"));
});
