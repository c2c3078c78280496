//! PyTorch `torch.save` ZIP checkpoints read by the project's own lenient reader (the one used
//! when burn's reader refuses a file that pickles objects of other classes), of any bytes:
//! tensors whose values fill their shapes, or an error, never a panic. The reader is compiled
//! in from its source files, which need no tensor library.
#![no_main]

#[allow(dead_code)]
#[path = "../../crates/ug-models/src/checkpoint/parse.rs"]
mod parse;
#[allow(dead_code)]
#[path = "../../crates/ug-models/src/checkpoint/pickle.rs"]
mod pickle;

#[allow(unused_imports)]
use parse::{Entry, StateDict, to_f32};

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    for key in [None, Some("model")] {
        if let Ok(tensors) = pickle::read_zip(data, key) {
            for entry in tensors.values() {
                assert_eq!(entry.values.len(), entry.shape.iter().product::<usize>());
            }
        }
    }
});
