//! The reference implementation's released models, end to end through the binary: `unigesture
//! import reference` on a folder laid out exactly as the reference's README asks (small
//! random-weight models saved by the reference's own classes, with a small WavLM in Microsoft's
//! format), then `unigesture generate` against what the reference's own inference code produced
//! from the same files and the same noise (`tests/fixtures/reference/`, made by
//! `scripts/compat_golden.py`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use ug_models::checkpoint::read_npy;
use ug_motion::{ReadOptions, Units, read_bvh};

fn fixture(part: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/reference").join(part)
}

fn unigesture(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_unigesture")).args(args).env_remove("UNIGESTURE_PROFILES").output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn import(dir: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["import", "reference", dir.to_str().unwrap(), "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    unigesture(&args)
}

fn wavlm() -> String {
    format!("wavlm:{}", fixture("released/diffusion_latent/wavlm_cache/WavLM-Large.pt").display())
}

/// Largest distance (cm) between the joints of two BVH files of the same skeleton, frame by frame.
fn position_error(ours: &Path, theirs: &Path) -> f64 {
    let options = ReadOptions { units: Some(Units::Centimeters), ..ReadOptions::default() };
    let (a, b) = (read_bvh(ours, &options).unwrap().motion, read_bvh(theirs, &options).unwrap().motion);
    assert_eq!(a.frames(), b.frames(), "frames");
    let names: Vec<String> = (0..a.joints()).map(|j| a.skeleton().name(j).to_string()).collect();
    let theirs_names: Vec<String> = (0..b.joints()).map(|j| b.skeleton().name(j).to_string()).collect();
    assert_eq!(names, theirs_names, "the same joints in the same order");
    let (fa, fb) = (a.fk(), b.fk());
    let mut worst = 0.0f64;
    for f in 0..a.frames() {
        for j in 0..a.joints() {
            worst = worst.max((fa.position(f, j) - fb.position(f, j)).norm());
        }
    }
    worst
}

/// Import, then generate 10 s on both skeletons with the reference's sampler (DDPM over 1000
/// steps, seed 123456, style 3 × Relaxed): the joints are where the reference put them, to
/// 1e-3 cm, in every one of the 240 frames.
#[test]
fn generate_on_imported_models_matches_the_reference() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("imported");
    let o = import(&fixture("released"), &run, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(config.contains("profile = \"compat\""), "{config}");
    let features = wavlm();
    let speech = fixture("golden/speech.wav");
    for skeleton in ["zeggs", "trinity"] {
        let out = dir.path().join(format!("{skeleton}.bvh"));
        let o = unigesture(&[
            "generate",
            "--run",
            run.to_str().unwrap(),
            "--features",
            &features,
            "--audio",
            speech.to_str().unwrap(),
            "--skeleton",
            skeleton,
            "--sampler",
            "ddpm",
            "--compat-style-relaxed3",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let e = position_error(&out, &fixture(&format!("golden/{skeleton}.bvh")));
        println!("{skeleton}: largest joint-position difference from the reference {e:.2e} cm");
        assert!(e <= 1e-3, "{skeleton}: {e} cm");
    }
    // The imported retargeting run retargets BVH files too, with the reference's unification.
    let zeggs = fixture("released/retargeting/datasets/Mixamo_new_2/std_bvhs/ZEGGS.bvh");
    let out = dir.path().join("retargeted.bvh");
    let retarget_run = run.join("retarget");
    let o = unigesture(&[
        "retarget",
        zeggs.to_str().unwrap(),
        "--run",
        retarget_run.to_str().unwrap(),
        "--to",
        "trinity",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let m = read_bvh(&out, &ReadOptions { units: Some(Units::Centimeters), ..ReadOptions::default() }).unwrap().motion;
    assert_eq!((m.frames(), m.joints()), (8, 32), "Trinity in the virtual-joint layout");
}

/// The library path, step by step against the reference's intermediate results: the spliced
/// 112-d latent after the codebook, and the decoded per-edge motion of each skeleton.
#[test]
fn the_latent_and_the_decoded_motion_match_the_reference() {
    use std::sync::Arc;
    use ug_generate::diffusion::WindowWavlm;
    use ug_generate::features::WavLmFeatures;
    use ug_generate::import::{ImportOptions, import_reference};
    use ug_generate::{Generator, Request, Speech};
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("imported");
    let options = ImportOptions { dir: fixture("released"), out: run.clone(), heads: 4, diffusion: None, wavlm: None };
    import_reference(&options).unwrap();
    let generator = Generator::open(&run).unwrap();
    let path = fixture("released/diffusion_latent/wavlm_cache/WavLM-Large.pt");
    let speech = Speech::from_wav(fixture("golden/speech.wav")).unwrap();
    let want_latent = read_npy(&fixture("golden/latent.npy")).unwrap();
    for (name, file) in [("trinity", "golden/trinity_motion.npy"), ("zeggs", "golden/zeggs_motion.npy")] {
        let mut request = Request::new(generator.skeleton(name).unwrap());
        request.options.sampler = ug_models::diffusion::Sampler::Ddpm;
        request.options.compat_style_relaxed3 = true;
        request.options.window_wavlm =
            Some(WindowWavlm(Arc::new(WavLmFeatures::open(&path, None, Some(false)).unwrap())));
        let out = generator.generate(&speech, &request, &|_, _| {}).unwrap();
        let latent = &out.generated.latent;
        assert_eq!(latent.len(), want_latent.values.len());
        let e = latent.iter().zip(&want_latent.values).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        println!("{name}: latent max |error| {e:.2e}");
        assert!(e <= 1e-4, "latent {e}");
        let want = read_npy(&fixture(file)).unwrap();
        assert_eq!(out.generated.motion.len(), want.values.len());
        let e = out.generated.motion.iter().zip(&want.values).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        println!("{name}: decoded motion max |error| {e:.2e}");
        assert!(e <= 1e-3, "motion {e}");
    }
}

fn copy_dir(from: &Path, to: &Path) {
    for entry in walk(from) {
        let target = to.join(entry.strip_prefix(from).unwrap());
        std::fs::create_dir_all(target.parent().unwrap()).unwrap();
        std::fs::copy(&entry, &target).unwrap();
        let mut perms = std::fs::metadata(&target).unwrap().permissions();
        #[allow(clippy::permissions_set_readonly_false)]
        perms.set_readonly(false);
        std::fs::set_permissions(&target, perms).unwrap();
    }
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().map(Result::unwrap) {
        if e.path().is_dir() { out.extend(walk(&e.path())) } else { out.push(e.path()) }
    }
    out
}

/// `encode` with the imported run reads a corpus prepared with the reference's unification, and
/// refuses one prepared with the paper's, naming the flag.
#[test]
fn encode_with_an_imported_run_needs_the_compat_unification() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let o = import(&fixture("released"), &dir.path().join("run"), &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let synth = ["synth", "--profile", "zeggs", "--profile", "trinity", "--minutes", "0.15", "--take-seconds", "4..5"];
    let o = unigesture(&[&synth[..], &["--speech", "procedural", "--out", &p("synth")]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let (zeggs, trinity) = (format!("zeggs={}/zeggs", p("synth")), format!("trinity={}/trinity", p("synth")));
    for how in ["compat", "paper"] {
        let corpus = p(&format!("corpus-{how}"));
        let o = unigesture(&[
            "prepare",
            "--skeleton",
            &zeggs,
            "--skeleton",
            &trinity,
            "--unknown-style",
            "neutral",
            "--unification",
            how,
            "--out",
            &corpus,
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let o = unigesture(&[
            "encode",
            "--corpus",
            &corpus,
            "--run",
            &p("run/retarget"),
            "--out",
            &p(&format!("latents-{how}")),
        ]);
        if how == "compat" {
            assert!(o.status.success(), "{}", stderr(&o));
            assert!(dir.path().join("latents-compat/latents.json").is_file());
        } else {
            assert_eq!(o.status.code(), Some(1));
            assert!(stderr(&o).contains("--unification compat"), "{}", stderr(&o));
        }
    }
}

/// A broken-download case: its name, what breaks the copy, extra flags, the line's text.
type Case<'a> = (&'a str, &'a dyn Fn(&Path), &'a [&'a str], &'a str);

/// A broken download: each problem is one line naming the file (and the key or what it should
/// hold), and the command exits with status 1 without writing the run.
#[test]
fn broken_downloads_are_named_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let topology0 = "retargeting/my_model_new_3/models/topology0/16000";
    let topology1 = "retargeting/my_model_new_3/models/topology1/16000";
    let diffusion = ug_generate::import::DIFFUSION_FILE;
    let cases: [Case; 5] = [
        ("heads", &|_| {}, &["--heads", "3"], "3 self-attention heads do not split the denoiser's width 64"),
        (
            "missing-key",
            &|d| {
                std::fs::copy(d.join(topology0).join("static_encoder.pt"), d.join(diffusion)).unwrap();
            },
            &[],
            "missing 'input_process.poseEmbedding.weight'",
        ),
        (
            "topology",
            &|d| {
                for f in ["auto_encoder.pt", "static_encoder.pt"] {
                    std::fs::copy(d.join(topology1).join(f), d.join(topology0).join(f)).unwrap();
                }
            },
            &[],
            "a topology mismatch",
        ),
        (
            "truncated",
            &|d| {
                let f = d.join(topology0).join("auto_encoder.pt");
                let bytes = std::fs::read(&f).unwrap();
                std::fs::write(&f, &bytes[..bytes.len() / 3]).unwrap();
            },
            &[],
            "auto_encoder.pt: not a readable PyTorch checkpoint",
        ),
        (
            "statistics",
            &|d| std::fs::remove_file(d.join("retargeting/datasets/Mixamo_new_2/mean_var/ZEGGS_var.npy")).unwrap(),
            &[],
            "ZEGGS_var.npy: not found (ZEGGS's per-channel standard deviation, (107, 1) float32)",
        ),
    ];
    for (name, breakage, extra, want) in cases {
        let released = dir.path().join(name);
        copy_dir(&fixture("released"), &released);
        breakage(&released);
        let out = dir.path().join(format!("{name}-run"));
        let o = import(&released, &out, extra);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{name}: {err}");
        let lines: Vec<&str> = err.lines().collect();
        assert_eq!(lines.len(), 1, "{name}: one line, not {lines:?}");
        assert!(lines[0].starts_with("error: ") && lines[0].contains(want), "{name}: {}", lines[0]);
        assert!(!out.join("config.toml").exists(), "{name}: nothing written");
    }
}
