//! `unigesture serve`'s request heads and their query strings, of any bytes: a head or a refusal
//! with a status, never a panic. The server's HTTP layer is compiled in from its source file.
#![no_main]

#[allow(dead_code)]
#[path = "../../crates/ug-cli/src/commands/http.rs"]
mod http;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let limits = http::Limits::default();
    // Every prefix, as the server sees the head arrive in pieces.
    for cut in [data.len() / 3, data.len() / 2, data.len()] {
        if let Ok(Some((head, end))) = http::parse_head(&data[..cut], &limits) {
            assert!(end <= cut);
            let _ = (head.path(), head.header("Content-Length"));
            for (key, value) in http::query(&head.url) {
                assert!(key.len() + value.len() <= head.url.len() * 3, "a decoded pair outgrew its query");
            }
        }
    }
});
