//! NumPy `.npy` arrays (the released normalisation statistics), of any bytes: an array whose
//! values fill its shape, or an error, never a panic. The parser is compiled in from its source
//! file, which needs no tensor library.
#![no_main]

#[allow(dead_code)]
#[path = "../../crates/ug-models/src/checkpoint/parse.rs"]
mod parse;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(entry) = parse::parse_npy(data) {
        assert_eq!(entry.values.len(), entry.shape.iter().product::<usize>());
    }
});
