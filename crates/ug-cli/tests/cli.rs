//! End-to-end tests of the `unigesture` binary.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn example() -> PathBuf {
    root().join("assets/examples/wave.bvh")
}

fn shared(rel: &str) -> Option<PathBuf> {
    let p = root().join("../shared/data").join(rel);
    if p.exists() {
        Some(p)
    } else {
        eprintln!("skipping: {} is absent (the shared test data is not part of the project)", p.display());
        None
    }
}

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_unigesture")).args(args).env_remove("UNIGESTURE_PROFILES").output().unwrap()
}

fn text(out: &Output) -> (String, String) {
    (String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn device_names_are_checked_before_any_work() {
    let one_line = |out: &Output, words: &[&str]| {
        let (_, stderr) = text(out);
        assert_eq!(out.status.code(), Some(1), "{stderr}");
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        for w in words {
            assert!(stderr.contains(w), "'{stderr}' lacks '{w}'");
        }
    };
    let example = example();
    let info = ["bvh", "info", s(&example)];
    assert!(run(&[&["--device", "cpu"][..], &info].concat()).status.success());
    #[cfg(not(feature = "gpu"))]
    one_line(&run(&[&["--device", "gpu:1"][..], &info].concat()), &["gpu:1", "--features gpu"]);
    let bad =
        Command::new(env!("CARGO_BIN_EXE_unigesture")).args(info).env("UNIGESTURE_DEVICE", "tpu").output().unwrap();
    one_line(&bad, &["UNIGESTURE_DEVICE", "unknown device 'tpu'"]);
    let clap = run(&[&["--device", "tpu"][..], &info].concat());
    assert_eq!(clap.status.code(), Some(2), "{}", text(&clap).1);
    let dir = tempfile::tempdir().unwrap();
    let train = |devices: &str| {
        let run_dir = dir.path().join("run");
        let latents = dir.path().join("latents");
        run(&[
            "train",
            "diffusion",
            "--latents",
            s(&latents),
            "--preset",
            "tiny",
            "--run",
            s(&run_dir),
            "--devices",
            devices,
        ])
    };
    one_line(&train("cpu,cpu"), &["--devices", "listed twice"]);
    one_line(&train(""), &["--devices", "no device given"]);
    one_line(&train("cpu,gpu:9x"), &["unknown device 'gpu:9x'"]);
    assert!(!dir.path().join("run").exists(), "a refused run writes nothing");
}

#[test]
fn info_on_the_shipped_example() {
    let out = run(&["bvh", "info", s(&example())]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(stdout.contains("joints     29"), "{stdout}");
    assert!(stdout.contains("90 at 30.000 fps"), "{stdout}");
    assert!(stdout.contains("profile    zeggs (27 joints kept)"), "{stdout}");
    assert!(stdout.contains("T-pose"), "{stdout}");
}

#[test]
fn info_json_lists_joints() {
    let out = run(&["bvh", "info", "--json", "--joints", s(&example())]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v[0]["joints"], 29);
    assert_eq!(v[0]["profile"]["name"], "zeggs");
    assert_eq!(v[0]["joint_list"][1]["parent"], "Hips");
}

/// Writes broken variants of the example and checks each fails alone with a one-line located
/// message, and that a folder run reports every one, still prints the good file, and fails.
#[test]
fn broken_files_fail_with_located_one_line_messages() {
    let good = std::fs::read_to_string(example()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let motion_line = good.lines().position(|l| l == "MOTION").unwrap() + 1;
    let first_frame = motion_line + 3;
    let frame = good.lines().nth(first_frame - 1).unwrap();
    let short = frame.rsplitn(4, ' ').nth(3).unwrap();
    let nan = format!("NaN {}", frame.split_once(' ').unwrap().1);
    let cases = [
        ("truncated.bvh", good[..good.find("JOINT LeftArm").unwrap()].to_string(), "found end of file".to_string()),
        ("cut_frame.bvh", good[..good.len() / 3].to_string(), "values, expected 90".to_string()),
        (
            "no_motion.bvh",
            good[..good.find("MOTION").unwrap()].to_string(),
            "expected 'MOTION', found end of file".into(),
        ),
        (
            "short_frame.bvh",
            good.replacen(frame, short, 1),
            format!("short_frame.bvh:{first_frame}: frame 0 has 87 values, expected 90"),
        ),
        (
            "nan.bvh",
            good.replacen(frame, &nan, 1),
            format!("nan.bvh:{first_frame}: value 1 of frame 0 'NaN' is not a finite number"),
        ),
    ];
    for (name, content, expect) in &cases {
        let path = dir.path().join(name);
        std::fs::write(&path, content).unwrap();
        let out = run(&["bvh", "info", s(&path)]);
        let (_, stderr) = text(&out);
        assert!(!out.status.success(), "{name} should fail");
        assert_eq!(stderr.trim().lines().count(), 1, "{name}: {stderr}");
        assert!(stderr.contains(expect.as_str()), "{name}: {stderr}");
        let located = stderr.trim().strip_prefix("error: ").unwrap();
        assert!(located.starts_with(s(&path)) && located[s(&path).len()..].starts_with(':'), "{name}: {stderr}");
    }
    std::fs::copy(example(), dir.path().join("good.bvh")).unwrap();
    let out = run(&["bvh", "info", s(dir.path())]);
    let (stdout, stderr) = text(&out);
    assert!(!out.status.success());
    assert!(stdout.contains("good.bvh"), "{stdout}");
    assert_eq!(stderr.matches("error: ").count(), 5, "{stderr}");
    assert!(stderr.contains("5 of 6 files failed"), "{stderr}");
}

#[test]
fn convert_with_profile_and_unify_then_reread() {
    let dir = tempfile::tempdir().unwrap();
    let out_path = dir.path().join("unified.bvh");
    let out = run(&["bvh", "convert", s(&example()), s(&out_path), "--profile", "zeggs", "--unify", "--fps", "15"]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(stdout.contains("T-pose by RightShoulder +90°, LeftShoulder -90°"), "{stdout}");
    let info = run(&["bvh", "info", "--json", s(&out_path)]);
    let v: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(v[0]["joints"], 27);
    assert_eq!(v[0]["frames"], 45);
    let elevation = &v[0]["profile"]["arm_elevation_degrees"];
    assert!(elevation[0].as_f64().unwrap().abs() < 1e-6 && elevation[1].as_f64().unwrap().abs() < 1e-6);
    // Refuses to overwrite its input.
    let again = run(&["bvh", "convert", s(&out_path), s(&out_path)]);
    assert!(!again.status.success());
    assert!(text(&again).1.contains("overwrite the input"));
}

#[test]
fn convert_a_folder_reports_failures_and_converts_the_rest() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in");
    std::fs::create_dir_all(input.join("sub")).unwrap();
    std::fs::copy(example(), input.join("a.bvh")).unwrap();
    std::fs::copy(example(), input.join("sub/b.bvh")).unwrap();
    std::fs::write(input.join("bad.bvh"), "HIERARCHY\nROOT Hips\n").unwrap();
    let output = dir.path().join("out");
    let out = run(&["bvh", "convert", s(&input), s(&output), "--layout", "standard", "--units-out", "m"]);
    let (stdout, stderr) = text(&out);
    assert!(!out.status.success());
    assert!(stderr.contains("bad.bvh:2: expected '{' after joint 'Hips', found end of file"), "{stderr}");
    assert!(stdout.contains("converted 2 of 3 files"), "{stdout}");
    let written = std::fs::read_to_string(output.join("sub/b.bvh")).unwrap();
    assert!(written.contains("CHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation"));
    assert!(written.contains("OFFSET 0.000000 0.920000 0.000000"), "metres");
    let info = run(&["bvh", "info", "--json", s(&output.join("a.bvh"))]);
    let v: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(v[0]["units"], "m");
}

#[test]
fn user_profile_file_adds_a_skeleton_standard() {
    let Some(bvh) = shared("bvh/bvhtools_test2.bvh") else { return };
    let dir = tempfile::tempdir().unwrap();
    let toml = std::fs::read_to_string(root().join("assets/profiles/mixamo22.toml")).unwrap();
    std::fs::write(dir.path().join("mixamo22.toml"), toml).unwrap();
    let out = run(&["--profile-dir", s(dir.path()), "bvh", "info", s(&bvh)]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(stdout.contains("profile    mixamo22 (22 joints kept)"), "{stdout}");
    // Its rest pose lies along the bones' local axes, not upright: info says so instead of failing.
    assert!(
        stdout.contains("cannot be unified: profile mixamo22: in the rest pose the feet are not below the root"),
        "{stdout}"
    );
    let list = text(&run(&["--profile-dir", s(dir.path()), "profile", "list"])).0;
    assert!(list.contains("mixamo22") && list.contains("zeggs") && list.contains("trinity"), "{list}");
    let converted = dir.path().join("out.bvh");
    let profile_path = dir.path().join("mixamo22.toml");
    let out = run(&["bvh", "convert", s(&bvh), s(&converted), "--profile", s(&profile_path)]);
    assert!(out.status.success(), "{}", text(&out).1);
}

#[test]
fn real_takes_convert_and_retarget() {
    let (Some(zeggs), Some(trinity)) =
        (shared("zeggs/067_Speech_2_x_1_0.bvh"), shared("trinity/gesticulatorUnity_gen_motion.bvh"))
    else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let z = dir.path().join("zeggs.bvh");
    assert!(run(&["bvh", "convert", s(&zeggs), s(&z), "--profile", "zeggs", "--unify"]).status.success());
    let t = dir.path().join("trinity.bvh");
    assert!(
        run(&["bvh", "convert", s(&trinity), s(&t), "--profile", "trinity", "--unify", "--fps", "30"]).status.success()
    );
    let v: serde_json::Value = serde_json::from_slice(&run(&["bvh", "info", "--json", s(&z), s(&t)]).stdout).unwrap();
    assert_eq!((v[0]["joints"].as_u64(), v[0]["frames"].as_u64()), (Some(27), Some(2065)));
    assert_eq!((v[1]["joints"].as_u64(), v[1]["frames"].as_u64()), (Some(26), Some(779)));
    let r = dir.path().join("zeggs_on_trinity.bvh");
    let out = run(&["bvh", "retarget-classic", s(&zeggs), "--to", s(&trinity), s(&r)]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(stdout.contains("LeftForeFoot, RightForeFoot"), "{stdout}");
    let v: serde_json::Value = serde_json::from_slice(&run(&["bvh", "info", "--json", s(&r)]).stdout).unwrap();
    assert_eq!(v[0]["profile"]["name"], "trinity");
    assert_eq!(v[0]["frames"], 2065);
    // A profile whose joints the input lacks is reached through the profile's rest skeleton.
    let out = run(&["bvh", "retarget-classic", s(&zeggs), "--to", "trinity", s(&r)]);
    assert!(out.status.success(), "{}", text(&out).1);
    let v: serde_json::Value = serde_json::from_slice(&run(&["bvh", "info", "--json", s(&r)]).stdout).unwrap();
    assert_eq!((v[0]["joints"].as_u64(), v[0]["profile"]["name"].as_str()), (Some(26), Some("trinity")));
    // A profile without one needs a BVH of the target skeleton.
    let dir2 = tempfile::tempdir().unwrap();
    let bare = std::fs::read_to_string(root().join("profiles/trinity.toml")).unwrap();
    let bare = &bare[..bare.find("[rest]").unwrap()];
    std::fs::write(dir2.path().join("bare.toml"), bare.replace("name = \"trinity\"", "name = \"bare\"")).unwrap();
    let out = run(&["bvh", "retarget-classic", s(&zeggs), "--to", s(&dir2.path().join("bare.toml")), s(&r)]);
    assert!(text(&out).1.contains("pass a BVH file of the target skeleton"), "{}", text(&out).1);
}

#[test]
fn positions_json_matches_rest_offsets_at_first_frame() {
    let out = run(&["bvh", "positions", s(&example()), "--frames", "0"]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["joints"][0], "Hips");
    let hips = &v["frames"][0]["positions_cm"][0];
    assert!((hips[1].as_f64().unwrap() - 91.0).abs() < 1e-6, "{hips}");
    let bad = run(&["bvh", "positions", s(&example()), "--frames", "90"]);
    assert!(text(&bad).1.contains("out of range"));
}

#[test]
fn help_explains_every_command() {
    for args in [
        &["--help"][..],
        &["bvh", "--help"],
        &["bvh", "convert", "--help"],
        &["bvh", "retarget-classic", "--help"],
        &["bench", "bvh", "--help"],
        &["bench", "ik", "--help"],
        &["ik", "--help"],
        &["render", "--help"],
        &["serve", "--help"],
        &["profile", "--help"],
    ] {
        let out = run(args);
        assert!(out.status.success(), "{args:?}");
        assert!(text(&out).0.contains("Usage: unigesture"), "{args:?}");
    }
    let out = run(&["bvh", "frobnicate"]);
    assert_eq!(out.status.code(), Some(2));
}

/// `bench gemm` times every shape on one thread and on all, and reports positive rates.
#[test]
fn bench_gemm_reports_every_shape() {
    let out = run(&["bench", "gemm", "--seconds", "0.01"]);
    assert!(out.status.success(), "{}", text(&out).1);
    let stdout = text(&out).0;
    let rates: Vec<&str> = stdout.lines().filter(|l| l.contains("GFLOP/s")).collect();
    assert_eq!(rates.len(), 8, "{stdout}");
    for line in rates {
        let numbers: Vec<f64> =
            line.split(|c: char| !(c.is_ascii_digit() || c == '.')).filter_map(|w| w.parse().ok()).collect();
        // m, k, k, n, then four rates.
        assert!(numbers.len() >= 8 && numbers[numbers.len() - 4..].iter().all(|&r| r > 0.1), "{line}");
    }
}

#[test]
fn synth_then_prepare_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let synth = dir.path().join("synth");
    let args = ["synth", "--profile", "zeggs", "--profile", "trinity", "--minutes", "0.2", "--take-seconds", "4..6"];
    let out = run(&[&args[..], &["--speech", "procedural", "--seed", "9", "--out", s(&synth)]].concat());
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(stdout.contains("procedural speech, seed 9"), "{stdout}");
    assert!(synth.join("synth.json").is_file() && synth.join("zeggs/000_Happy_synth.bvh").is_file());
    assert!(synth.join("trinity/trinity_synth_000.wav").is_file());
    let corpus = dir.path().join("corpus");
    let zeggs = format!("zeggs={}", s(&synth.join("zeggs")));
    let trinity = format!("trinity={}", s(&synth.join("trinity")));
    let prep = ["prepare", "--skeleton", &zeggs, "--skeleton", &trinity, "--out", s(&corpus)];
    let out = run(&prep);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(stdout.contains("skeleton") && stdout.contains("107") && stdout.contains("103"), "{stdout}");
    assert!(corpus.join("corpus.json").is_file());
    let (stdout, _) = text(&run(&prep));
    assert!(stdout.contains("(0 takes computed"), "{stdout}");
    // WavLM features of every take, from a small checkpoint in the model-hub layout; a second
    // run finds them all in the cache.
    let hub = root().join("crates/ug-models/tests/golden/wavlm/large_like.hub");
    let features = format!("wavlm:{}", s(&hub));
    let with = [&prep[..], &["--features", &features]].concat();
    let (stdout, stderr) = text(&run(&with));
    assert!(stdout.contains("WavLM features (wavlm (64-d, last hidden state"), "{stdout}{stderr}");
    assert!(stdout.contains("takes computed") && stdout.contains(", 0 cached"), "{stdout}");
    assert!(corpus.join("features/wavlm.json").is_file());
    let (stdout, _) = text(&run(&with));
    assert!(stdout.contains(": 0 takes computed"), "{stdout}");
    // The demo model was trained on FBANK96: WavLM features are refused with the reason.
    let wav = root().join("assets/speech/speech.wav");
    let generated =
        run(&["generate", "--audio", s(&wav), "--out", s(&dir.path().join("g.bvh")), "--features", &features]);
    assert!(text(&generated).1.contains("the run was trained on fbank96"), "{}", text(&generated).1);
    let bogus = run(&["prepare", "--skeleton", &zeggs, "--out", s(&corpus), "--features", "hubert:x"]);
    assert!(text(&bogus).1.contains("expected wavlm:PATH"), "{}", text(&bogus).1);
    let missing = run(&["prepare", "--skeleton", &zeggs, "--out", s(&corpus), "--features", "wavlm:/nonexistent"]);
    assert!(text(&missing).1.contains("/nonexistent"), "{}", text(&missing).1);
    // Mistakes get clear messages.
    let bad = run(&["prepare", "--skeleton", "zeggs", "--out", s(&corpus)]);
    assert!(text(&bad).1.contains("expected PROFILE=DIR"), "{}", text(&bad).1);
    let bare = dir.path().join("bare.toml");
    let toml = std::fs::read_to_string(root().join("profiles/zeggs.toml")).unwrap();
    std::fs::write(&bare, toml[..toml.find("[rest]").unwrap()].replace("name = \"zeggs\"", "name = \"bare\"")).unwrap();
    let no_rest = run(&["synth", "--profile", s(&bare), "--minutes", "0.1", "--out", s(&dir.path().join("x"))]);
    assert!(text(&no_rest).1.contains("has no [rest] skeleton"), "{}", text(&no_rest).1);
}

#[test]
fn train_retarget_encode_and_evaluate_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let synth = dir.path().join("synth");
    let out = run(&[
        "synth",
        "--profile",
        "zeggs",
        "--profile",
        "trinity",
        "--minutes",
        "0.15",
        "--take-seconds",
        "4..5",
        "--speech",
        "procedural",
        "--out",
        s(&synth),
    ]);
    assert!(out.status.success(), "{}", text(&out).1);
    let corpus = dir.path().join("corpus");
    let zeggs = format!("zeggs={}", s(&synth.join("zeggs")));
    let trinity = format!("trinity={}", s(&synth.join("trinity")));
    assert!(
        run(&["-q", "prepare", "--skeleton", &zeggs, "--skeleton", &trinity, "--out", s(&corpus)]).status.success()
    );
    let run_dir = dir.path().join("run");
    let train = [
        "train",
        "retarget",
        "--corpus",
        s(&corpus),
        "--run",
        s(&run_dir),
        "--preset",
        "tiny",
        "--batch",
        "2",
        "--checkpoint-every",
        "5",
    ];
    let out = run(&[&train[..], &["--steps", "10"]].concat());
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(stdout.contains("10 steps from step 0") && stdout.contains("rec "), "{stdout}");
    assert!(run_dir.join("losses.png").is_file() && run_dir.join("config.toml").is_file());
    // Training again into the same folder without --resume is refused; with it, it continues.
    let again = run(&[&train[..], &["--steps", "12"]].concat());
    assert!(!again.status.success() && text(&again).1.contains("--resume"));
    let resumed = run(&["train", "retarget", "--run", s(&run_dir), "--resume", "--steps", "12"]);
    assert!(text(&resumed).0.contains("2 steps from step 10"), "{}", text(&resumed).0);
    // A narrower latent: two channels per node, recorded in the run's configuration.
    let narrow = dir.path().join("narrow");
    let mut narrow_train = train.to_vec();
    narrow_train[5] = s(&narrow);
    let out = run(&[&narrow_train[..], &["--steps", "2", "--latent-channels", "2"]].concat());
    assert!(out.status.success(), "{}", text(&out).1);
    let config: String = std::fs::read_to_string(narrow.join("config.toml")).unwrap().split_whitespace().collect();
    assert!(config.contains("motion_channels=[4,4,2,]"), "{config}");
    let none = dir.path().join("none");
    narrow_train[5] = s(&none);
    let out = run(&[&narrow_train[..], &["--latent-channels", "0"]].concat());
    assert!(!out.status.success() && text(&out).1.contains("--latent-channels must be at least 1"));
    // Retarget a ZEGGS take to Trinity in both layouts.
    let take = synth.join("zeggs/000_Happy_synth.bvh");
    for (layout, joints) in [("virtual", 32), ("skeleton", 26)] {
        let bvh = dir.path().join(format!("{layout}.bvh"));
        let out = run(&["retarget", s(&take), "--run", s(&run_dir), "--to", "trinity", s(&bvh), "--layout", layout]);
        assert!(out.status.success(), "{}", text(&out).1);
        let v: serde_json::Value = serde_json::from_slice(&run(&["bvh", "info", "--json", s(&bvh)]).stdout).unwrap();
        assert_eq!(v[0]["joints"].as_u64(), Some(joints), "{layout}");
    }
    let bad = run(&["retarget", s(&take), "--run", s(&run_dir), "--to", "beat", s(&dir.path().join("x.bvh"))]);
    assert!(text(&bad).1.contains("not 'beat'"), "{}", text(&bad).1);
    // Encode the corpus and evaluate.
    let out = run(&["encode", "--corpus", s(&corpus), "--run", s(&run_dir)]);
    assert!(out.status.success(), "{}", text(&out).1);
    let index: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run_dir.join("latents/latents.json")).unwrap()).unwrap();
    assert_eq!(index["channels"], 56);
    assert_eq!(index["upper"], serde_json::json!([16, 48]));
    let out = run(&["eval-retarget", "--corpus", s(&corpus), "--run", s(&run_dir), "--split", "all", "--json"]);
    let eval: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = &eval["rows"];
    assert_eq!(rows.as_array().unwrap().len(), 4, "{rows}");
    assert!(rows[0]["network"].as_f64().unwrap().is_finite());
    // One skeleton's latents only, for single-skeleton diffusion.
    let only = dir.path().join("zeggs-latents");
    let out = run(&["encode", "--corpus", s(&corpus), "--run", s(&run_dir), "--skeleton", "zeggs", "--out", s(&only)]);
    assert!(out.status.success(), "{}", text(&out).1);
    let index: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(only.join("latents.json")).unwrap()).unwrap();
    assert!(index["takes"].as_array().unwrap().iter().all(|t| t["skeleton"] == "zeggs"), "{index}");
    let bad = run(&["encode", "--corpus", s(&corpus), "--run", s(&run_dir), "--skeleton", "beat", "--out", s(&only)]);
    assert!(text(&bad).1.contains("no skeleton 'beat'"), "{}", text(&bad).1);
    // Paired takes (the same speech and rules on both skeletons, the same names) give the
    // cross-skeleton rows, per body part, beside the classical baseline.
    let paired = dir.path().join("paired");
    let synth_args =
        ["synth", "--profile", "zeggs", "--profile", "trinity", "--minutes", "0.2", "--take-seconds", "4..5"];
    let out =
        run(&[&synth_args[..], &["--speech", "procedural", "--seed", "4", "--paired", "--out", s(&paired)]].concat());
    assert!(out.status.success() && text(&out).0.contains("the same takes on every profile"), "{}", text(&out).1);
    for take in ["000_Happy_synth", "001_Sad_synth"] {
        let wav = |p: &str| std::fs::read(paired.join(p).join(format!("{take}.wav"))).unwrap();
        assert_eq!(wav("zeggs"), wav("trinity"), "{take}: paired takes share their speech");
        assert!(paired.join("trinity").join(format!("{take}.bvh")).is_file());
    }
    let pcorpus = dir.path().join("pcorpus");
    let (pz, pt) = (format!("zeggs={}", s(&paired.join("zeggs"))), format!("trinity={}", s(&paired.join("trinity"))));
    assert!(run(&["-q", "prepare", "--skeleton", &pz, "--skeleton", &pt, "--out", s(&pcorpus)]).status.success());
    let out = run(&["eval-retarget", "--corpus", s(&pcorpus), "--run", s(&run_dir), "--split", "all", "--json"]);
    let eval: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let cross: Vec<&serde_json::Value> =
        eval["rows"].as_array().unwrap().iter().filter(|r| r["kind"] == "cross").collect();
    assert_eq!(cross.len(), 2, "{eval}");
    // The probe compares the same performances on both skeletons.
    let probe = eval["probe"].as_array().unwrap();
    assert_eq!(probe.len(), 4, "{eval}");
    assert!(probe.iter().all(|p| p["basis"].as_str().unwrap().starts_with("paired")), "{eval}");
    // Latent agreement: one paired row, a cycle row for every ordered pair; a tiny run's latents
    // are far from one code, but never further than unrelated values can be by much.
    let agreement = eval["agreement"].as_array().unwrap();
    assert_eq!(agreement.iter().filter(|r| r["kind"] == "paired").count(), 1, "{eval}");
    assert_eq!(agreement.iter().filter(|r| r["kind"] == "cycle").count(), 4, "{eval}");
    assert!(agreement.iter().all(|r| (0.0..3.0).contains(&r["rms_sd"].as_f64().unwrap())), "{eval}");
    for r in cross {
        assert!(r["classical"].as_f64().unwrap() < 10.0, "the rules' own retargeting is close: {r}");
        for part in ["all", "legs", "feet", "spine", "arms", "head"] {
            assert!(r["network_parts"][part].as_f64().unwrap().is_finite(), "{part}: {r}");
        }
    }
    let (table, _) = text(&run(&["eval-retarget", "--corpus", s(&pcorpus), "--run", s(&run_dir), "--split", "all"]));
    assert!(
        table.contains("cross")
            && table.contains("% of the target's height")
            && table.contains("skeleton probe")
            && table.contains("latent agreement"),
        "{table}"
    );

    // Train a tiny denoiser on the latents and generate from a WAV.
    let diffusion = dir.path().join("diffusion");
    let latents = run_dir.join("latents");
    let train = ["train", "diffusion", "--latents", s(&latents), "--run", s(&diffusion), "--preset", "tiny"];
    let out = run(&[&train[..], &["--steps", "6", "--batch", "2", "--checkpoint-every", "3"]].concat());
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(stdout.contains("6 steps from step 0") && stdout.contains("untrained"), "{stdout}");
    let resumed = run(&["--device", "cpu", "train", "diffusion", "--run", s(&diffusion), "--resume", "--steps", "8"]);
    assert!(text(&resumed).0.contains("2 steps from step 6"), "{}", text(&resumed).1);
    let wav = dir.path().join("speech.wav");
    write_wav(&wav, 2.5, 16_000);
    let generate = |out: &Path, extra: &[&str]| {
        let args = ["generate", "--audio", s(&wav), "--run", s(&diffusion), "--out", s(out), "--steps", "5"];
        run(&[&args[..], extra].concat())
    };
    let a = dir.path().join("a.bvh");
    let out = generate(&a, &["--skeleton", "trinity", "--seed", "7"]);
    assert!(out.status.success(), "{}", text(&out).1);
    let v: serde_json::Value = serde_json::from_slice(&run(&["bvh", "info", "--json", s(&a)]).stdout).unwrap();
    assert_eq!(v[0]["frames"].as_u64(), Some(75), "2.5 s at 30 fps: {v}");
    let b = dir.path().join("b.bvh");
    assert!(generate(&b, &["--skeleton", "trinity", "--seed", "7"]).status.success());
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap(), "the same seed gives the same file");
    let c = dir.path().join("c.bvh");
    assert!(generate(&c, &["--skeleton", "trinity", "--seed", "8"]).status.success());
    assert_ne!(std::fs::read(&a).unwrap(), std::fs::read(&c).unwrap(), "another seed gives another file");
    // A seed gesture from a ZEGGS take, generating for Trinity.
    let seeded = dir.path().join("seeded.bvh");
    let out = generate(&seeded, &["--skeleton", "trinity", "--seed", "7", "--seed-gesture", s(&take)]);
    assert!(out.status.success(), "{}", text(&out).1);
    assert_ne!(std::fs::read(&a).unwrap(), std::fs::read(&seeded).unwrap(), "the seed gesture changes the motion");
    // Several WAVs into a folder, with a style blend and the DDPM sampler's options checked.
    let many = dir.path().join("many");
    let wav2 = dir.path().join("second.wav");
    write_wav(&wav2, 1.2, 44_100);
    let out = run(&[
        "generate",
        "--audio",
        s(&wav),
        "--audio",
        s(&wav2),
        "--run",
        s(&diffusion),
        "--out",
        s(&many),
        "--steps",
        "4",
        "--style",
        "Happy",
        "--style-to",
        "Sad",
        "--gamma",
        "1.5",
    ]);
    assert!(out.status.success(), "{}", text(&out).1);
    assert!(many.join("speech.bvh").is_file() && many.join("second.bvh").is_file());

    // Bad input: one clear line, a non-zero exit, and no output file.
    let not_wav = dir.path().join("notes.wav");
    std::fs::write(&not_wav, "these are notes, not audio").unwrap();
    let missing = dir.path().join("missing.wav");
    let cases: [(Vec<&str>, &str); 7] = [
        (vec!["generate", "--audio", s(&missing), "--run", s(&diffusion)], "missing.wav"),
        (vec!["generate", "--audio", s(&not_wav), "--run", s(&diffusion)], "notes.wav"),
        (vec!["generate", "--audio", s(&wav), "--run", s(&diffusion), "--skeleton", "beat"], "unknown skeleton 'beat'"),
        (vec!["generate", "--audio", s(&wav), "--run", s(&diffusion), "--style", "Bored"], "unknown style 'Bored'"),
        (vec!["generate", "--audio", s(&wav), "--run", s(&run_dir)], "not a diffusion run"),
        (vec!["generate", "--audio", s(&wav), "--run", s(&diffusion), "--steps", "7"], "must divide 1000"),
        (
            vec!["generate", "--audio", s(&wav), "--run", s(&diffusion), "--sampler", "distilled"],
            "no distilled sampler: make one with `unigesture train distill",
        ),
    ];
    for (args, expect) in cases {
        let bad = dir.path().join("bad.bvh");
        let out = run(&[&args[..], &["--out", s(&bad)]].concat());
        let stderr = text(&out).1;
        assert!(!out.status.success(), "{args:?}");
        assert!(stderr.contains(expect), "{args:?}: {stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{args:?}: {stderr}");
        assert!(!bad.exists(), "{args:?} left an output file");
    }
    // The few-step sampler: distil (a step ratio that is not a power of two is refused first),
    // then generate with it.
    let distill =
        ["train", "distill", "--run", s(&diffusion), "--batch", "2", "--steps", "3", "--checkpoint-every", "3"];
    let out = run(&[&distill[..], &["--teacher-steps", "6", "--student-steps", "4"]].concat());
    assert!(
        !out.status.success() && text(&out).1.contains("must be the student's 4 times 2, 4, 8"),
        "{}",
        text(&out).1
    );
    assert!(!diffusion.join("distilled").exists());
    let out = run(&[&distill[..], &["--teacher-steps", "4", "--student-steps", "2"]].concat());
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stdout.contains("distilling 4 steps into 2 in 1 round of 3 steps") && stdout.contains("3 steps from step 0"),
        "{stdout}"
    );
    let fast = dir.path().join("fast.bvh");
    let out = generate(&fast, &["--skeleton", "trinity", "--seed", "7", "--sampler", "distilled"]);
    assert!(out.status.success(), "{}", text(&out).1);
    let v: serde_json::Value = serde_json::from_slice(&run(&["bvh", "info", "--json", s(&fast)]).stdout).unwrap();
    assert_eq!(v[0]["frames"].as_u64(), Some(75), "{v}");
    assert_ne!(std::fs::read(&a).unwrap(), std::fs::read(&fast).unwrap(), "the student samples its own motion");

    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

/// A mono 16-bit WAV of procedural speech.
fn write_wav(path: &Path, seconds: f64, rate: u32) {
    let voice = ug_data::synth::speech::Voice::new(170.0, ug_data::Style::Neutral);
    let speech = ug_data::synth::speech::procedural_speech(seconds, voice, 5);
    let samples: Vec<f32> = if rate == 16_000 { speech } else { ug_audio::resample(&speech, 16_000, rate).unwrap() };
    let spec =
        hound::WavSpec { channels: 1, sample_rate: rate, bits_per_sample: 16, sample_format: hound::SampleFormat::Int };
    let mut w = hound::WavWriter::create(path, spec).unwrap();
    for x in samples {
        w.write_sample((x.clamp(-1.0, 1.0) * 32767.0) as i16).unwrap();
    }
    w.finalize().unwrap();
}
