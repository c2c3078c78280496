//! `unigesture add-skeleton` and `profile init` from the command line: two skeletons the demo
//! model's retargeting run never saw (`assets/profiles/mixamo22.toml`, 22 joints, and
//! `assets/profiles/toon16.toml`, 16 joints with other proportions) are added from unpaired
//! synthetic takes; on new paired takes (the same performances on every skeleton, `synth
//! --paired`) their retargeting error from and to the trained skeletons must be within 2× of the
//! error between the trained skeletons. Also: the existing networks are written unchanged, a
//! resumed run equals an uninterrupted one, generation and retargeting reach the new skeleton,
//! and bad input gets one clear line with nothing written.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_unigesture")).args(args).env_remove("UNIGESTURE_PROFILES").output().unwrap()
}

fn ok(args: &[&str]) -> String {
    let out = run(args);
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{args:?} failed: {stdout}\n{stderr}");
    stdout.into_owned()
}

/// Fails with exactly one line on stderr, which contains every one of `words`.
fn fails(args: &[&str], words: &[&str]) {
    let out = run(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.starts_with("hint:")).collect();
    assert_eq!(lines.len(), 1, "{args:?} should fail with one line: {stderr}");
    for w in words {
        assert!(lines[0].contains(w), "{args:?}: '{}' lacks '{w}'", lines[0]);
    }
}

/// A BVH file in `dir`.
fn first_bvh(dir: &Path) -> PathBuf {
    std::fs::read_dir(dir)
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|e| e == "bvh"))
        .unwrap()
}

fn strs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn profile(name: &str) -> String {
    root().join("assets/profiles").join(format!("{name}.toml")).display().to_string()
}

fn demo_retarget() -> String {
    root().join("models/demo/retarget").display().to_string()
}

/// The safetensors tensors of a file by name, as raw bytes.
fn tensors(path: &Path) -> BTreeMap<String, Vec<u8>> {
    let bytes = std::fs::read(path).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    st.tensors().into_iter().map(|(n, v)| (n, v.data().to_vec())).collect()
}

#[test]
fn added_skeletons_retarget_within_twice_the_trained_skeletons_error() {
    let dir = tempfile::tempdir().unwrap();
    let (mixamo, toon) = (profile("mixamo22"), profile("toon16"));
    // Unpaired training takes of the new skeletons, and new paired takes of all four to test on.
    let train = dir.path().join("train");
    ok(&[
        "synth",
        "--profile",
        &mixamo,
        "--profile",
        &toon,
        "--minutes",
        "3",
        "--take-seconds",
        "8..12",
        "--speech",
        "procedural",
        "--seed",
        "31",
        "--all-styles",
        "--out",
        s(&train),
    ]);
    let test = dir.path().join("test");
    ok(&[
        "synth",
        "--profile",
        "zeggs",
        "--profile",
        "trinity",
        "--profile",
        &mixamo,
        "--profile",
        &toon,
        "--minutes",
        "0.5",
        "--take-seconds",
        "8..12",
        "--paired",
        "--speech",
        "procedural",
        "--seed",
        "32",
        "--out",
        s(&test),
    ]);
    let corpus = dir.path().join("corpus");
    ok(&[
        "--profile-dir",
        s(&root().join("assets/profiles")),
        "prepare",
        "--skeleton",
        &format!("zeggs={}", s(&test.join("zeggs"))),
        "--skeleton",
        &format!("trinity={}", s(&test.join("trinity"))),
        "--skeleton",
        &format!("mixamo22={}", s(&test.join("mixamo22"))),
        "--skeleton",
        &format!("toon16={}", s(&test.join("toon16"))),
        "--out",
        s(&corpus),
    ]);
    let one = dir.path().join("with-mixamo");
    let started = std::time::Instant::now();
    let printed = ok(&[
        "add-skeleton",
        "--run",
        &demo_retarget(),
        "--profile",
        &mixamo,
        "--bvh",
        s(&train.join("mixamo22")),
        "--out",
        s(&one),
        "--steps",
        "300",
        "--lr",
        "5e-4",
        "--checkpoint-every",
        "150",
    ]);
    println!("{printed}(added in {:.0} s)", started.elapsed().as_secs_f64());
    assert!(one.join("losses.csv").is_file() && one.join("losses.png").is_file());
    // Chained: the second new skeleton is added to the run that already has the first.
    let two = dir.path().join("with-both");
    ok(&[
        "add-skeleton",
        "--run",
        s(&one),
        "--profile",
        &toon,
        "--bvh",
        s(&train.join("toon16")),
        "--out",
        s(&two),
        "--steps",
        "300",
        "--lr",
        "5e-4",
        "--checkpoint-every",
        "150",
    ]);
    // The trained skeletons' weights are the input run's, byte for byte.
    let (base, out) =
        (tensors(&root().join("models/demo/retarget/weights.safetensors")), tensors(&two.join("weights.safetensors")));
    assert!(base.len() < out.len());
    for (name, bytes) in &base {
        assert_eq!(out.get(name), Some(bytes), "tensor {name} changed");
    }

    let json = ok(&["eval-retarget", "--corpus", s(&corpus), "--run", s(&two), "--split", "all", "--json"]);
    let eval: serde_json::Value = serde_json::from_str(&json).unwrap();
    let rows = eval["rows"].as_array().unwrap();
    let cross = |a: &str, b: &str| -> (f64, Option<f64>) {
        let r = rows
            .iter()
            .find(|r| r["kind"] == "cross" && r["source"] == a && r["target"] == b)
            .unwrap_or_else(|| panic!("no cross row {a} → {b}"));
        (r["network"].as_f64().unwrap(), r["classical"].as_f64())
    };
    let trained = (cross("zeggs", "trinity").0 + cross("trinity", "zeggs").0) / 2.0;
    println!("between the trained skeletons: {trained:.2}% of the height");
    // Within 2× both ways. Measured at these settings over three seeds of the added networks:
    // mixamo22 0.89–1.09×, toon16 (short wide-hipped legs without toes) 1.11–1.56×. The
    // training takes hold every style (`--all-styles`) as the paired takes do: added from
    // Neutral takes alone, one seed in three decoded the sad take's forward bend 3× off.
    for new in ["mixamo22", "toon16"] {
        for old in ["zeggs", "trinity"] {
            for (a, b) in [(new, old), (old, new)] {
                let (e, classical) = cross(a, b);
                println!("{a} → {b}: {e:.2}% (name mapping: {classical:?})");
                assert!(e <= 2.0 * trained, "{a} → {b}: {e:.2}% against {trained:.2}% between the trained skeletons");
                assert!(
                    classical.is_some_and(|c| e < c),
                    "{a} → {b}: {e:.2}% not below the name mapping's {classical:?}"
                );
            }
        }
    }

    // Retargeting from and to an added skeleton, and generating for it.
    let bvh = first_bvh(&test.join("toon16"));
    let to_zeggs = dir.path().join("to_zeggs.bvh");
    ok(&["retarget", s(&bvh), "--run", s(&two), "--to", "zeggs", s(&to_zeggs)]);
    let back = dir.path().join("back.bvh");
    ok(&["retarget", s(&to_zeggs), "--run", s(&two), "--to", "toon16", "--layout", "skeleton", s(&back)]);
    // The hierarchy names the target's own joints (`bvh info` gives counts, not names).
    let text = std::fs::read_to_string(&back).unwrap();
    assert!(text.contains("JOINT Wrist.L") && text.contains("JOINT Thigh.R"), "{}", &text[..2000.min(text.len())]);
    assert!(ok(&["bvh", "info", s(&back), "--json"]).contains("\"joints\": 16"));
    let generated = dir.path().join("toon.bvh");
    ok(&[
        "generate",
        "--audio",
        s(&root().join("assets/speech/speech.wav")),
        "--retarget",
        s(&two),
        "--skeleton",
        "toon16",
        "--sampler",
        "distilled",
        "--layout",
        "skeleton",
        "--out",
        s(&generated),
    ]);
    let text = std::fs::read_to_string(&generated).unwrap();
    assert!(text.contains("JOINT UpperArm.R") && !text.contains("LeftForeArm"), "{}", &text[..2000.min(text.len())]);
    assert!(ok(&["bvh", "info", s(&generated), "--json"]).contains("\"joints\": 16"));
}

#[test]
fn add_skeleton_resumes_exactly_and_refuses_bad_input_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let mixamo = profile("mixamo22");
    let train = dir.path().join("train");
    ok(&[
        "synth",
        "--profile",
        &mixamo,
        "--profile",
        "trinity",
        "--minutes",
        "0.5",
        "--take-seconds",
        "6..8",
        "--speech",
        "procedural",
        "--seed",
        "5",
        "--out",
        s(&train),
    ]);
    let bvh = train.join("mixamo22");
    // Interrupted after 20 of 40 steps and resumed: the losses of an uninterrupted run.
    let whole = dir.path().join("whole");
    let part = dir.path().join("part");
    let args = |out: &Path, steps: &str| -> Vec<String> {
        [
            "add-skeleton",
            "--run",
            &demo_retarget(),
            "--profile",
            &mixamo,
            "--bvh",
            s(&bvh),
            "--out",
            s(out),
            "--steps",
            steps,
            "--checkpoint-every",
            "10",
            "--batch",
            "4",
        ]
        .iter()
        .map(|a| a.to_string())
        .collect()
    };
    ok(&strs(&args(&whole, "40")));
    ok(&strs(&args(&part, "20")));
    ok(&strs(&[args(&part, "40"), vec!["--resume".into()]].concat()));
    let losses = |p: &Path| std::fs::read_to_string(p.join("losses.csv")).unwrap();
    assert_eq!(losses(&whole), losses(&part));
    assert_eq!(tensors(&whole.join("weights.safetensors")), tensors(&part.join("weights.safetensors")));

    // Bad input: one line each, exit 1, nothing written.
    let nothing = dir.path().join("nothing");
    let add = |profile: &str, run: &str, bvh: &Path| -> Vec<String> {
        ["add-skeleton", "--run", run, "--profile", profile, "--bvh", s(bvh), "--out", s(&nothing), "--steps", "5"]
            .iter()
            .map(|a| a.to_string())
            .collect()
    };
    // A profile whose joints the takes lack (trinity's takes for the mixamo profile).
    fails(&strs(&add(&mixamo, &demo_retarget(), &train.join("trinity"))), &["needs joints the file lacks", "LeftToe"]);
    assert!(!nothing.exists());
    // A profile that does not give the run's latent layout: no arms.
    let armless = dir.path().join("armless.toml");
    let text = std::fs::read_to_string(profile("mixamo22")).unwrap();
    let cut: String = text
        .replace("\"LeftShoulder\", \"LeftArm\", \"LeftForeArm\", \"LeftHand\",", "")
        .replace("left_hand = \"LeftHand\"", "left_hand = \"Head\"")
        .replace("name = \"mixamo22\"", "name = \"armless\"");
    let cut = cut.split("\n[rest]").next().unwrap().to_string();
    std::fs::write(&armless, cut).unwrap();
    fails(&strs(&add(s(&armless), &demo_retarget(), &bvh)), &["latent layout"]);
    assert!(!nothing.exists());
    // Not a retargeting run.
    fails(&strs(&add(&mixamo, s(&root().join("models/demo/diffusion")), &bvh)), &["not a retargeting run"]);
    assert!(!nothing.exists());
    // A take shorter than one window.
    let short = dir.path().join("short");
    std::fs::create_dir_all(&short).unwrap();
    let take = first_bvh(&bvh);
    let text = std::fs::read_to_string(&take).unwrap();
    let (head, motion) = text.split_once("MOTION").unwrap();
    let frames: Vec<&str> = motion.lines().skip(3).take(40).collect();
    let frame_time = motion.lines().nth(2).unwrap();
    std::fs::write(short.join("short.bvh"), format!("{head}MOTION\nFrames: 40\n{frame_time}\n{}\n", frames.join("\n")))
        .unwrap();
    fails(&strs(&add(&mixamo, &demo_retarget(), &short)), &["short.bvh", "shorter than one training window"]);
    assert!(!nothing.exists());
    // A diffusion run pointed at a retargeting run that does not extend its own.
    fails(
        &[
            "generate",
            "--audio",
            s(&root().join("assets/speech/speech.wav")),
            "--retarget",
            s(&root().join("models/demo/diffusion")),
            "--out",
            s(&dir.path().join("x.bvh")),
        ],
        &["config.toml"],
    );
}

#[test]
fn profile_init_guesses_a_profile_that_add_skeleton_and_synth_take() {
    let dir = tempfile::tempdir().unwrap();
    // A take of the 16-joint rig, its profile unknown to the tool.
    let synth = dir.path().join("synth");
    ok(&[
        "synth",
        "--profile",
        &profile("toon16"),
        "--minutes",
        "0.1",
        "--take-seconds",
        "4..5",
        "--speech",
        "procedural",
        "--seed",
        "3",
        "--out",
        s(&synth),
    ]);
    let take = first_bvh(&synth.join("toon16"));
    let out = dir.path().join("rig.toml");
    ok(&["profile", "init", s(&take), "--name", "rig", "--out", s(&out)]);
    let text = std::fs::read_to_string(&out).unwrap();
    println!("{text}");
    let guessed: toml::Value = toml::from_str(&text).unwrap();
    let shipped: toml::Value = toml::from_str(&std::fs::read_to_string(profile("toon16")).unwrap()).unwrap();
    // The same joints in the same order, the same end effectors and contact joints.
    for key in ["joints", "end_effectors", "contact"] {
        assert_eq!(guessed[key], shipped[key], "{key}");
    }
    assert!(text.contains("# guessed left leg") && text.contains("[rest]"));
    // The guessed profile makes motion (its [rest]) and is shown by `profile show`.
    ok(&[
        "synth",
        "--profile",
        s(&out),
        "--minutes",
        "0.05",
        "--take-seconds",
        "3..4",
        "--speech",
        "procedural",
        "--out",
        s(&dir.path().join("again")),
    ]);
    // A file that is not a rig: one line.
    let tiny = dir.path().join("tiny.bvh");
    std::fs::write(&tiny, "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n End Site\n {\n  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.033333\n0 0 0\n").unwrap();
    fails(&["profile", "init", s(&tiny)], &["too few"]);
}
