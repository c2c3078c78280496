//! `assets/speech/speech.wav` is exactly what `examples/make_speech.rs` writes.
#![allow(clippy::unwrap_used)]

#[path = "../examples/make_speech.rs"]
mod make_speech;

#[test]
fn shipped_speech_clip_is_reproducible() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/speech/speech.wav");
    let shipped = std::fs::read(path).unwrap();
    assert!(
        make_speech::speech_wav() == shipped,
        "assets/speech/speech.wav is stale: run `cargo run --release -p ug-data --example make_speech -- assets/speech/speech.wav`"
    );
}
