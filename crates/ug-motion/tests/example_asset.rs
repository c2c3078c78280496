//! `assets/examples/wave.bvh` is exactly what `examples/make_example.rs` writes.
#![allow(clippy::unwrap_used)]

#[path = "../examples/make_example.rs"]
mod make_example;

#[test]
fn shipped_example_is_reproducible() {
    let mut text = Vec::new();
    ug_motion::bvh::write_bvh_to(&mut text, &make_example::wave(), &ug_motion::WriteOptions::default()).unwrap();
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/examples/wave.bvh");
    let shipped = std::fs::read(path).unwrap();
    assert!(
        text == shipped,
        "assets/examples/wave.bvh is stale: run `cargo run --release -p ug-motion --example make_example -- assets/examples/wave.bvh`"
    );
}
