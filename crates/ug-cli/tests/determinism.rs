//! The same seed gives the same bytes: `generate` writes a byte-identical BVH with one thread
//! and with two, and on a second run, for the default sampler and for the distilled sampler with
//! foot-contact IK on the other skeleton.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

fn speech() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/speech/speech.wav")
}

/// The BVH `generate` writes with `threads` threads, `seed` and `extra` options.
fn generated(dir: &Path, name: &str, threads: &str, seed: &str, extra: &[&str]) -> Vec<u8> {
    let out = dir.join(format!("{name}.bvh"));
    let wav = speech();
    let args = ["-q", "--threads", threads, "generate", "--audio", wav.to_str().unwrap(), "--seed", seed];
    let status = Command::new(env!("CARGO_BIN_EXE_unigesture"))
        .args(args)
        .args(extra)
        .args(["--out", out.to_str().unwrap()])
        .env_remove("UNIGESTURE_DEVICE")
        .env_remove("UNIGESTURE_ENGINE")
        .status()
        .unwrap();
    assert!(status.success(), "generate {extra:?} failed");
    std::fs::read(out).unwrap()
}

#[test]
fn the_same_seed_gives_the_same_bytes_on_one_thread_and_two() {
    let dir = tempfile::tempdir().unwrap();
    for (case, extra) in
        [("ddim", &[][..]), ("distilled-ik", &["--sampler", "distilled", "--skeleton", "zeggs", "--ik"][..])]
    {
        let one = generated(dir.path(), &format!("{case}-1"), "1", "5", extra);
        let two = generated(dir.path(), &format!("{case}-2"), "2", "5", extra);
        let again = generated(dir.path(), &format!("{case}-2b"), "2", "5", extra);
        assert!(one.len() > 1000, "{case}: a BVH");
        assert!(one == two, "{case}: one thread and two threads differ");
        assert!(two == again, "{case}: two runs differ");
    }
    let (five, six) = (generated(dir.path(), "five", "2", "5", &[]), generated(dir.path(), "six", "2", "6", &[]));
    assert!(five != six, "another seed gives other motion");
}
