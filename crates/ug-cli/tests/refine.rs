//! End to end through the binary: a tiny pipeline (retarget, encode, diffusion, VQ-VAE, reward,
//! REINFORCE) on a synthetic corpus, then `generate --codes-out` and `--force-codes` in the span
//! syntax and the file syntax.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::process::{Command, Output};

fn run(args: &[&str]) -> Output {
    let out =
        Command::new(env!("CARGO_BIN_EXE_unigesture")).args(args).env_remove("UNIGESTURE_PROFILES").output().unwrap();
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    out
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn codes(path: &Path) -> Vec<u64> {
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    v["codes"].as_array().unwrap().iter().map(|c| c.as_u64().unwrap()).collect()
}

#[test]
fn gesture_units_can_be_written_and_forced() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let synth = d.join("synth");
    run(&[
        "synth",
        "--profile",
        "zeggs",
        "--minutes",
        "1.5",
        "--take-seconds",
        "8..12",
        "--speech",
        "procedural",
        "--seed",
        "2",
        "--out",
        s(&synth),
        "-q",
    ]);
    let corpus = d.join("corpus");
    run(&["prepare", "--skeleton", &format!("zeggs={}", s(&synth.join("zeggs"))), "--out", s(&corpus), "-q"]);
    let retarget = d.join("retarget");
    run(&[
        "train",
        "retarget",
        "--corpus",
        s(&corpus),
        "--run",
        s(&retarget),
        "--preset",
        "tiny",
        "--steps",
        "20",
        "--batch",
        "4",
        "-q",
    ]);
    let latents = d.join("latents");
    run(&["encode", "--corpus", s(&corpus), "--run", s(&retarget), "--out", s(&latents), "-q"]);
    let diffusion = d.join("diffusion");
    run(&[
        "train",
        "diffusion",
        "--latents",
        s(&latents),
        "--run",
        s(&diffusion),
        "--preset",
        "tiny",
        "--steps",
        "20",
        "--batch",
        "4",
        "-q",
    ]);
    let vq = d.join("vq");
    run(&["train", "vqvae", "--latents", s(&latents), "--run", s(&vq), "--preset", "tiny", "--steps", "40", "-q"]);

    let wav = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/speech/speech.wav");
    // Generates the clip with `extra` options, writing its units to `codes_out`.
    let generate = |extra: &[&str], codes_out: &Path, bvh: &str| {
        let (wav, diffusion, vq, out) = (s(&wav), s(&diffusion), s(&vq), d.join(bvh));
        let mut args = vec!["generate", "--audio", wav, "--run", diffusion, "--vq", vq, "--steps", "10"];
        args.extend_from_slice(extra);
        args.extend(["--codes-out", s(codes_out), "--out", s(&out), "-q"]);
        run(&args);
    };
    let free = d.join("free.json");
    generate(&[], &free, "a.bvh");
    let units = codes(&free);
    assert_eq!(units.len(), 15, "4 s of speech: 30 latent frames, one unit per two");
    // Span syntax: positions 2 and 3 forced, the others as before.
    let held = d.join("held.json");
    generate(&["--force-codes", "2:4=5,6"], &held, "b.bvh");
    let forced = codes(&held);
    assert_eq!(forced[2..4], [5, 6]);
    assert_eq!(forced[..2], units[..2]);
    assert_eq!(forced[4..], units[4..]);
    // File syntax: a codes file forces every position.
    let again = d.join("again.json");
    generate(&["--force-codes", s(&held)], &again, "c.bvh");
    assert_eq!(codes(&again), forced);
    // A bad span is refused with the reason.
    let bad = Command::new(env!("CARGO_BIN_EXE_unigesture"))
        .args([
            "generate",
            "--audio",
            s(&wav),
            "--run",
            s(&diffusion),
            "--vq",
            s(&vq),
            "--force-codes",
            "4:2=1",
            "--out",
            s(&d.join("d.bvh")),
        ])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&bad.stderr).contains("START < END"));

    // Reward model and REINFORCE through the binary; the result is a diffusion run.
    let reward = d.join("reward");
    let out = run(&[
        "train",
        "reward",
        "--latents",
        s(&latents),
        "--vq",
        s(&vq),
        "--run",
        s(&reward),
        "--preset",
        "tiny",
        "--steps",
        "30",
    ]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("held-out pairwise ranking accuracy"));
    std::fs::rename(&vq, diffusion.join("vqvae")).unwrap();
    let rl = d.join("rl");
    run(&[
        "train",
        "reinforce",
        "--run",
        s(&diffusion),
        "--reward",
        s(&reward),
        "--out",
        s(&rl),
        "--steps",
        "10",
        "--lr",
        "1e-4",
        "-q",
    ]);
    run(&[
        "generate",
        "--audio",
        s(&wav),
        "--run",
        s(&rl),
        "--steps",
        "10",
        "--codes-out",
        s(&d.join("rl.json")),
        "--out",
        s(&d.join("rl.bvh")),
        "-q",
    ]);
    assert!(d.join("rl.bvh").is_file() && d.join("rl.json").is_file());
}
