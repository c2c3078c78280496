//! WAV bytes of any kind: decoded or refused with an error, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = ug_audio::decode_wav(data.to_vec(), std::path::Path::new("fuzz.wav"));
});
