//! End-to-end tests of `unigesture train fgd`, `eval` and `bench quality` on synthetic takes.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::process::{Command, Output};

use rand::SeedableRng;
use rand::seq::SliceRandom;
use ug_motion::{Motion, ReadOptions, WriteOptions, read_bvh, write_bvh};

fn run(args: &[&str]) -> Output {
    let out =
        Command::new(env!("CARGO_BIN_EXE_unigesture")).args(args).env_remove("UNIGESTURE_PROFILES").output().unwrap();
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    out
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The motion with its frames reordered (`order[i]` is the source frame of frame i).
fn reorder(m: &Motion, order: &[usize]) -> Motion {
    let j = m.joints();
    let rotations = order.iter().flat_map(|&f| m.frame_rotations(f).to_vec()).collect();
    let translations = (0..j).map(|k| m.translation_track(k).map(|t| order.iter().map(|&f| t[f]).collect())).collect();
    Motion::new(m.skeleton().clone(), m.rotation_orders().to_vec(), m.frame_time(), rotations, translations).unwrap()
}

fn figure(v: &serde_json::Value, key: &str) -> f64 {
    v[key]["value"].as_f64().unwrap_or_else(|| panic!("{key}: {v}"))
}

/// Ground truth against itself, against itself 0.5 s later, and against its own frames in
/// random order: every metric with an expected order must give it.
#[test]
fn eval_orders_ground_truth_shifted_and_random_motion() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    run(&["synth", "--profile", "zeggs", "--minutes", "2", "--take-seconds", "15..25", "--speech", "procedural"]
        .iter()
        .copied()
        .chain(["--seed", "3", "--out", s(&d.join("synth")), "-q"])
        .collect::<Vec<_>>());
    let gt = d.join("synth/zeggs");
    let (shifted, random) = (d.join("shifted"), d.join("random"));
    std::fs::create_dir_all(&shifted).unwrap();
    std::fs::create_dir_all(&random).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut takes = 0;
    for e in std::fs::read_dir(&gt).unwrap() {
        let path = e.unwrap().path();
        if path.extension().is_none_or(|x| x != "bvh") {
            continue;
        }
        let m = read_bvh(&path, &ReadOptions::default()).unwrap().motion;
        let later: Vec<usize> = (15..m.frames()).collect();
        let mut shuffled: Vec<usize> = (0..m.frames()).collect();
        shuffled.shuffle(&mut rng);
        let name = path.file_name().unwrap();
        write_bvh(shifted.join(name), &reorder(&m, &later), &WriteOptions::default()).unwrap();
        write_bvh(random.join(name), &reorder(&m, &shuffled), &WriteOptions::default()).unwrap();
        takes += 1;
    }
    assert!(takes >= 5);
    let fgd = d.join("fgd");
    run(&["train", "fgd", "--bvh", s(&gt), "--run", s(&fgd), "--window", "40", "--steps", "60", "-q"]);
    let out = d.join("out");
    let shifted_arg = format!("shifted={}", s(&shifted));
    let random_arg = format!("random={}", s(&random));
    let printed = run(&[
        "eval",
        "--pred",
        &shifted_arg,
        "--pred",
        &random_arg,
        "--gt",
        s(&gt),
        "--audio",
        s(&gt),
        "--fgd",
        s(&fgd),
        "--bootstrap",
        "20",
        "--out",
        s(&out),
    ]);
    let table = String::from_utf8_lossy(&printed.stdout);
    assert!(table.contains("global CCA") && table.contains("average jerk") && table.contains("shifted"), "{table}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("eval.json")).unwrap()).unwrap();
    let (g, sh, rnd) = (&v["ground_truth"], &v["methods"][0], &v["methods"][1]);
    assert_eq!(sh["name"], "shifted");
    // Closer to 1 is better.
    for key in ["global_cca", "cca_per_sequence"] {
        let (a, b, c) = (figure(g, key), figure(sh, key), figure(rnd, key));
        assert!((a - 1.0).abs() < 1e-9 && a > b && b > c, "{key}: {a} {b} {c}");
    }
    // Lower is better, 0 for the ground truth.
    for key in ["fgd", "hellinger"] {
        let (a, b, c) = (figure(g, key), figure(sh, key), figure(rnd, key));
        assert!(a.abs() < 1e-6 && a < b && b < c, "{key}: {a} {b} {c}");
    }
    // Closer to the ground truth's value is better.
    for key in ["jerk", "acceleration", "diversity", "foot_skating"] {
        let (a, b, c) = (figure(g, key), figure(sh, key), figure(rnd, key));
        assert!((b - a).abs() < (c - a).abs(), "{key}: {a} {b} {c}");
    }
    // Every figure has a bootstrap interval; beat alignment was computed from the audio.
    assert!(sh["jerk"]["ci"].is_array() && g["beat_align"]["value"].is_f64());
    for f in ["eval.md", "eval.csv", "speed_histogram.png"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    // The compat protocol scales jerk by 20³ instead of 30³ (Q49).
    let compat = d.join("compat");
    run(&["eval", "--pred", &shifted_arg, "--gt", s(&gt), "--protocol", "compat", "--out", s(&compat), "-q"]);
    let c: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(compat.join("eval.json")).unwrap()).unwrap();
    let ratio = figure(&c["ground_truth"], "jerk") / figure(g, "jerk");
    assert!((ratio - (2.0f64 / 3.0).powi(3)).abs() < 1e-9, "{ratio}");
    assert!(figure(&c["methods"][0], "hellinger") > 0.0 && c["ground_truth"]["fgd"].is_null());
    let csv = std::fs::read_to_string(out.join("eval.csv")).unwrap();
    assert!(csv.starts_with("name,global_cca,global_cca_std") && csv.lines().count() == 4, "{csv}");

    // The FGD network refuses motion of another skeleton, with the reason.
    let other = d.join("other");
    std::fs::create_dir_all(&other).unwrap();
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/examples/wave.bvh");
    std::fs::copy(&example, other.join("wave.bvh")).unwrap();
    let bad = Command::new(env!("CARGO_BIN_EXE_unigesture"))
        .args(["eval", "--pred", s(&other), "--gt", s(&other), "--fgd", s(&fgd), "--out", s(&d.join("o2"))])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success() && err.contains("trained on 27 joints"), "{err}");
    // Folders without common file names are refused.
    let bad = Command::new(env!("CARGO_BIN_EXE_unigesture"))
        .args(["eval", "--pred", s(&other), "--gt", s(&gt), "--out", s(&d.join("o3"))])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success() && err.contains("no BVH file"), "{err}");

    // Read in parts of 6 s (the takes run 15 to 25 s), the figures are the whole takes': the
    // CCA moments merge exactly; what straddles a part boundary (a speed, a jerk, a window)
    // is all that is lost.
    let parted = d.join("parted");
    let whole = d.join("whole");
    for (dir, part) in [(&parted, "6"), (&whole, "0")] {
        let args = ["eval", "--pred", &shifted_arg, "--pred", &random_arg, "--gt", s(&gt), "--audio", s(&gt)];
        run(&[&args[..], &["--fgd", s(&fgd), "--part", part, "--out", s(dir), "-q"]].concat());
    }
    let read = |dir: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join("eval.json")).unwrap()).unwrap()
    };
    let (p, w) = (read(&parted), read(&whole));
    let default = &v["methods"][0];
    for (row_p, row_w) in [
        (&p["ground_truth"], &w["ground_truth"]),
        (&p["methods"][0], &w["methods"][0]),
        (&p["methods"][1], &w["methods"][1]),
    ] {
        let name = row_w["name"].as_str().unwrap();
        for key in ["global_cca", "cca_per_sequence"] {
            let (a, b) = (figure(row_p, key), figure(row_w, key));
            assert!((a - b).abs() < 1e-9, "{name} {key}: {a} in parts, {b} whole");
        }
        for (key, tolerance) in
            [("jerk", 0.05), ("acceleration", 0.05), ("diversity", 0.1), ("foot_skating", 0.05), ("beat_align", 0.1)]
        {
            let (a, b) = (figure(row_p, key), figure(row_w, key));
            assert!((a - b).abs() <= tolerance * b.abs().max(1e-9), "{name} {key}: {a} in parts, {b} whole");
        }
        // Hellinger's 1180 bins of 0.05 cm/s are sparse: a few speeds more or less move it by
        // thousandths.
        let (a, b) = (figure(row_p, "hellinger"), figure(row_w, "hellinger"));
        assert!((a - b).abs() <= 0.01, "{name} hellinger: {a} in parts, {b} whole");
        let (a, b) = (figure(row_p, "fgd"), figure(row_w, "fgd"));
        assert!((a - b).abs() <= 0.1 * b.abs() + 1e-6, "{name} fgd: {a} in parts, {b} whole");
    }
    // The default part (300 s) reads these takes whole.
    assert_eq!(figure(default, "jerk"), figure(&w["methods"][0], "jerk"));
    assert_eq!(figure(default, "fgd"), figure(&w["methods"][0], "fgd"));
}

/// `bench quality` with the embedded demo model on a small two-skeleton corpus: the ground truth
/// against itself gives CCA 1 and FGD 0, the model's rows are filled for both skeletons.
#[test]
fn bench_quality_writes_the_tables() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let synth = d.join("synth");
    run(&[
        "synth",
        "--profile",
        "zeggs",
        "--profile",
        "trinity",
        "--minutes",
        "2.4",
        "--take-seconds",
        "6..8",
        "--speech",
        "procedural",
        "--seed",
        "4",
        "--out",
        s(&synth),
        "-q",
    ]);
    let corpus = d.join("corpus");
    let zeggs = format!("zeggs={}", s(&synth.join("zeggs")));
    let trinity = format!("trinity={}", s(&synth.join("trinity")));
    run(&["prepare", "--skeleton", &zeggs, "--skeleton", &trinity, "--out", s(&corpus), "-q"]);
    // The ZEGGS network is trained here (5 steps, then resumed to 10); the Trinity one by the bench.
    let fgd = d.join("fgd-zeggs");
    run(&["train", "fgd", "--corpus", s(&corpus), "--skeleton", "zeggs", "--run", s(&fgd), "--steps", "5", "-q"]);
    run(&["train", "fgd", "--run", s(&fgd), "--resume", "--steps", "10", "-q"]);
    let info = std::fs::read_to_string(fgd.join("weights.toml")).unwrap();
    assert!(info.contains("step = 10"), "{info}");
    let out = d.join("quality");
    let given = format!("zeggs={}", s(&fgd));
    run(&[
        "bench",
        "quality",
        "--corpus",
        s(&corpus),
        "--fgd",
        &given,
        "--fgd-steps",
        "10",
        "--steps",
        "10",
        "--bootstrap",
        "20",
        "--out",
        s(&out),
        "-q",
    ]);
    assert!(!out.join("fgd-zeggs").exists() && out.join("fgd-trinity/weights.safetensors").is_file());
    let md = std::fs::read_to_string(out.join("quality.md")).unwrap();
    assert!(md.contains("## zeggs") && md.contains("## trinity") && md.contains("without RL and VQ-VAE"), "{md}");
    for skeleton in ["zeggs", "trinity"] {
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join(skeleton).join("eval.json")).unwrap()).unwrap();
        let g = &v["ground_truth"];
        assert!((figure(g, "global_cca") - 1.0).abs() < 1e-9, "{v}");
        assert!(figure(g, "fgd").abs() < 1e-6, "{v}");
        let m = &v["methods"][0];
        assert!(figure(m, "global_cca").is_finite() && figure(m, "fgd") > 0.0, "{m}");
        let generated = out.join(skeleton).join("demo_model__without_rl_and_vq-vae_");
        assert!(std::fs::read_dir(&generated).unwrap().count() >= 2, "{}", generated.display());
    }

    // The reference's protocol: everything on ZEGGS, Trinity's mocap retargeted by the network.
    let cross = d.join("cross");
    run(&[
        "bench",
        "quality",
        "--corpus",
        s(&corpus),
        "--fgd",
        &given,
        "--samplers",
        "ddim10,ddim5",
        "--bootstrap",
        "0",
        "--target",
        "zeggs",
        "--out",
        s(&cross),
        "-q",
    ]);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cross.join("zeggs/eval.json")).unwrap()).unwrap();
    assert_eq!(v["sequences"], 4, "two test takes per skeleton, all on zeggs");
    assert_eq!(v["joints"], 27, "the skeleton's own joints by default");
    let names: Vec<&str> = v["methods"].as_array().unwrap().iter().map(|m| m["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["demo model (without RL and VQ-VAE, DDIM-10)", "demo model (without RL and VQ-VAE, DDIM-5)"]);
    assert!(!cross.join("trinity").exists());
    let bad = Command::new(env!("CARGO_BIN_EXE_unigesture"))
        .args(["bench", "quality", "--corpus", s(&corpus), "--samplers", "ddim7", "--out", s(&cross)])
        .output()
        .unwrap();
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("must divide 1000"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
}
