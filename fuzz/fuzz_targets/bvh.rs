//! BVH text of any bytes: the reader returns a motion or a located error, never panics; a motion
//! it returns writes and reads back.
#![no_main]

use libfuzzer_sys::fuzz_target;
use ug_motion::{ReadOptions, WriteOptions};

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let path = std::path::Path::new("fuzz.bvh");
    if let Ok(file) = ug_motion::bvh::parse_bvh(&text, path, &ReadOptions::default()) {
        let mut out = Vec::new();
        if ug_motion::bvh::write_bvh_to(&mut out, &file.motion, &WriteOptions::default()).is_ok() {
            let again = String::from_utf8_lossy(&out);
            let options = ReadOptions { up: Some(ug_motion::UpAxis::Y), ..ReadOptions::default() };
            ug_motion::bvh::parse_bvh(&again, path, &options).expect("a written BVH reads back");
        }
    }
});
