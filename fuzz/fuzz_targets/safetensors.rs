//! The safetensors files of corpora, runs and checkpoints, of any bytes: tensors or an error,
//! never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = ug_data::corpus::tensors_from_bytes(data);
});
