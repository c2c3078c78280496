//! Skeleton profile TOML of any text: a profile or an error, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let _ = ug_motion::Profile::from_toml(&text, "fuzz.toml");
});
