//! The GPU build (`--features gpu`, burn's wgpu backend) against the CPU, through the binary:
//! every training stage, a few steps of a tiny model on `--device gpu`, logs the CPU's losses to
//! a stated tolerance; `generate` on the GPU writes the CPU's motion to a stated tolerance; and
//! data-parallel training on two devices (`--devices gpu,gpu:software`: two logical devices of
//! one adapter where the machine has one, as on the software Vulkan device) logs the one-device loss
//! curve with the same global batch.
//!
//! Without a GPU these tests run on SwiftShader, the software Vulkan device Debian's `chromium`
//! package ships (`VK_ICD_FILENAMES` is pointed at it when unset). Where no Vulkan device can
//! be reached at all they skip with a printed reason, or fail when `UNIGESTURE_REQUIRE_GPU` is
//! set. (On SwiftShader they fail today: see the README, Training on GPUs.)
#![cfg(feature = "gpu")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

const SWIFTSHADER: &str = "/usr/lib/chromium/vk_swiftshader_icd.json";

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The binary with the GPU environment: SwiftShader's ICD unless one is given, a runtime dir.
fn command(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_unigesture"));
    c.args(args).env_remove("UNIGESTURE_DEVICE").env_remove("UNIGESTURE_PROFILES");
    if std::env::var_os("VK_ICD_FILENAMES").is_none() && Path::new(SWIFTSHADER).is_file() {
        c.env("VK_ICD_FILENAMES", SWIFTSHADER);
    }
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        c.env("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    c
}

fn run(args: &[&str]) -> Output {
    command(args).output().unwrap()
}

fn ok(args: &[&str]) -> String {
    let out = run(args);
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{args:?} failed: {stdout}\n{stderr}");
    stdout.into_owned()
}

/// Whether a Vulkan device can be reached: the Vulkan loader and an ICD (`VK_ICD_FILENAMES`,
/// SwiftShader's, or a system one); the reason when not. A device that is found but fails is a
/// test failure, not a skip.
fn gpu_available() -> Result<(), String> {
    let loader =
        ["/lib/x86_64-linux-gnu/libvulkan.so.1", "/usr/lib/x86_64-linux-gnu/libvulkan.so.1", "/usr/lib/libvulkan.so.1"];
    if !loader.iter().any(|p| Path::new(p).exists()) {
        return Err("no Vulkan loader (libvulkan.so.1; Debian: apt install libvulkan1)".into());
    }
    let system_icds = ["/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d"];
    let has_system = system_icds.iter().any(|d| std::fs::read_dir(d).is_ok_and(|mut e| e.next().is_some()));
    if std::env::var_os("VK_ICD_FILENAMES").is_none() && !Path::new(SWIFTSHADER).is_file() && !has_system {
        return Err(format!(
            "no Vulkan driver: neither VK_ICD_FILENAMES, {SWIFTSHADER} (Debian: apt install chromium) nor a system ICD"
        ));
    }
    Ok(())
}

/// Skips (returns false) without a GPU device, or fails when `UNIGESTURE_REQUIRE_GPU` is set.
fn have_gpu() -> bool {
    match gpu_available() {
        Ok(()) => true,
        Err(why) => {
            assert!(std::env::var_os("UNIGESTURE_REQUIRE_GPU").is_none(), "no GPU device: {why}");
            println!("skipped: no GPU device could be opened ({why})");
            false
        }
    }
}

/// `losses.csv` as rows of finite-or-NaN values (the step column dropped).
fn losses(run: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(run.join("losses.csv")).unwrap();
    text.lines().skip(1).map(|l| l.split(',').skip(1).map(|v| v.parse().unwrap_or(f64::NAN)).collect()).collect()
}

/// The largest relative difference between two loss logs (over finite values, a floor of 1e-3).
fn largest_difference(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    assert_eq!(a.len(), b.len(), "the logs have different lengths");
    let mut worst = 0.0f64;
    for (ra, rb) in a.iter().zip(b) {
        for (x, y) in ra.iter().zip(rb).filter(|(x, y)| x.is_finite() && y.is_finite()) {
            worst = worst.max((x - y).abs() / x.abs().max(1e-3));
        }
    }
    worst
}

/// A small synthetic two-skeleton corpus, a tiny retargeting run on the CPU and its latents,
/// shared by the tests of this file.
struct Fixture {
    _dir: tempfile::TempDir,
    dir: PathBuf,
    corpus: PathBuf,
    latents: PathBuf,
}

fn fixture() -> &'static Fixture {
    static FIXTURE: OnceLock<Fixture> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().to_path_buf();
        let synth = dir.join("synth");
        let profiles = ["--profile", "zeggs", "--profile", "trinity"];
        let rest = ["--minutes", "0.15", "--take-seconds", "4..5", "--speech", "procedural", "--out", s(&synth)];
        ok(&[&["-q", "synth"][..], &profiles, &rest].concat());
        let corpus = dir.join("corpus");
        let (z, t) = (format!("zeggs={}", s(&synth.join("zeggs"))), format!("trinity={}", s(&synth.join("trinity"))));
        ok(&["-q", "prepare", "--skeleton", &z, "--skeleton", &t, "--out", s(&corpus)]);
        let retarget = dir.join("retarget");
        ok(&[
            "-q",
            "train",
            "retarget",
            "--corpus",
            s(&corpus),
            "--run",
            s(&retarget),
            "--preset",
            "tiny",
            "--batch",
            "4",
            "--steps",
            "20",
        ]);
        let latents = dir.join("latents");
        ok(&["-q", "encode", "--corpus", s(&corpus), "--run", s(&retarget), "--out", s(&latents)]);
        Fixture { _dir: tmp, dir, corpus, latents }
    })
}

/// Trains with the arguments `train` gives for a run folder into `<name>-cpu` and
/// `<name>-gpu` and compares their loss logs.
fn cpu_against_gpu(name: &str, train: &dyn Fn(&Path) -> Vec<String>, gpu: &[&str]) {
    let f = fixture();
    let (cpu_run, gpu_run) = (f.dir.join(format!("{name}-cpu")), f.dir.join(format!("{name}-gpu")));
    let args = train(&cpu_run);
    ok(&[&["-q", "--device", "cpu"][..], &args.iter().map(String::as_str).collect::<Vec<_>>()].concat());
    let args = train(&gpu_run);
    ok(&[&["-q"][..], gpu, &args.iter().map(String::as_str).collect::<Vec<_>>()].concat());
    check_against_cpu(name, &losses(&cpu_run), &losses(&gpu_run));
}

/// The loss logs of the same training on the CPU and the GPU: the first step's losses (the same
/// initial weights and batch, so the forward passes alone) within 1e-3 relative, every step's
/// within 5e-2 (Adam's first steps move each weight by about the learning rate whatever the
/// gradient's size, so rounding in near-zero gradients shows in the next losses).
fn check_against_cpu(name: &str, cpu: &[Vec<f64>], gpu: &[Vec<f64>]) {
    let first = largest_difference(&cpu[..1], &gpu[..1]);
    let worst = largest_difference(cpu, gpu);
    println!("{name}: relative loss difference GPU against CPU: first step {first:.2e}, largest {worst:.2e}");
    assert!(first < 1e-3 && worst < 5e-2, "{name}: first step {first:.2e}, largest {worst:.2e}");
}

fn strings(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

#[test]
fn every_training_stage_logs_the_cpu_losses_on_the_gpu() {
    if !have_gpu() {
        return;
    }
    let f = fixture();
    let gpu = ["--device", "gpu"];
    let (corpus, latents) = (s(&f.corpus), s(&f.latents));
    let retarget = |run: &Path| {
        strings(&["train", "retarget", "--corpus", corpus, "--run", s(run), "--preset", "tiny", "--batch", "4"])
            .into_iter()
            .chain(strings(&["--steps", "5"]))
            .collect()
    };
    cpu_against_gpu("retarget", &retarget, &gpu);
    let diffusion = |run: &Path| {
        strings(&["train", "diffusion", "--latents", latents, "--run", s(run), "--preset", "tiny", "--batch", "4"])
            .into_iter()
            .chain(strings(&["--steps", "5", "--checkpoint-every", "5", "--dropout", "0"]))
            .collect()
    };
    cpu_against_gpu("diffusion", &diffusion, &gpu);
    let vq = |run: &Path| {
        strings(&["train", "vqvae", "--latents", latents, "--run", s(run), "--preset", "tiny", "--steps", "5"])
    };
    cpu_against_gpu("vqvae", &vq, &gpu);
    let fgd = |run: &Path| {
        strings(&["train", "fgd", "--corpus", corpus, "--skeleton", "zeggs", "--run", s(run), "--steps", "5"])
    };
    cpu_against_gpu("fgd", &fgd, &gpu);
    // The student is written into the diffusion run: each device distils its own copy.
    let base = f.dir.join("diffusion-cpu");
    let mut logs = Vec::new();
    for device in ["cpu", "gpu"] {
        let copy = f.dir.join(format!("distill-{device}"));
        copy_dir(&base, &copy);
        let args = ["--device", device, "-q", "train", "distill", "--run", s(&copy), "--batch", "2", "--steps", "3"];
        ok(&[&args[..], &["--checkpoint-every", "3"]].concat());
        logs.push(losses(&copy.join("distilled")));
    }
    check_against_cpu("distill", &logs[0], &logs[1]);
    let vq_run = f.dir.join("vqvae-cpu");
    let reward = |run: &Path| {
        strings(&["train", "reward", "--latents", latents, "--vq", s(&vq_run), "--run", s(run), "--preset", "tiny"])
            .into_iter()
            .chain(strings(&["--steps", "5", "--dropout", "0"]))
            .collect()
    };
    cpu_against_gpu("reward", &reward, &gpu);
}

fn copy_dir(from: &Path, to: &Path) {
    if to.exists() {
        std::fs::remove_dir_all(to).unwrap();
    }
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// The BVH's motion values (the lines after `Frame Time:`).
fn motion(bvh: &Path) -> Vec<f64> {
    let text = std::fs::read_to_string(bvh).unwrap();
    let start = text.find("Frame Time:").unwrap();
    text[start..].lines().skip(1).flat_map(|l| l.split_whitespace().map(|v| v.parse::<f64>().unwrap())).collect()
}

#[test]
fn generate_on_the_gpu_writes_the_cpus_motion() {
    if !have_gpu() {
        return;
    }
    let f = fixture();
    let demo = root().join("models/demo/diffusion");
    let wav = root().join("assets/speech/speech.wav");
    let (cpu, gpu) = (f.dir.join("generated-cpu.bvh"), f.dir.join("generated-gpu.bvh"));
    let args = |out: &Path| -> Vec<String> {
        strings(&["-q", "generate", "--audio", s(&wav), "--run", s(&demo), "--steps", "10", "--seed", "3", "--out"])
            .into_iter()
            .chain([s(out).to_string()])
            .collect()
    };
    let with = |device: &str, out: &Path| {
        let a = args(out);
        ok(&[&["--device", device][..], &a.iter().map(String::as_str).collect::<Vec<_>>()].concat());
    };
    with("cpu", &cpu);
    with("gpu", &gpu);
    let (a, b) = (motion(&cpu), motion(&gpu));
    assert_eq!(a.len(), b.len());
    // Root positions in centimetres and Euler angles in degrees: 0.05 of either is invisible.
    let worst = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    println!("generate: largest difference GPU against CPU {worst:.2e} (cm or degrees)");
    assert!(worst < 0.05, "GPU motion differs from the CPU's by {worst}");
}

#[test]
fn two_devices_train_the_one_device_loss_curve() {
    if !have_gpu() {
        return;
    }
    let f = fixture();
    let (corpus, latents) = (s(&f.corpus), s(&f.latents));
    // Dropout (each device draws its own masks) and the latent-alignment term (batch moments per
    // device) are off for the comparison.
    for (stage, args) in [
        (
            "diffusion",
            strings(&["train", "diffusion", "--latents", latents, "--preset", "tiny", "--batch", "4", "--steps", "6"])
                .into_iter()
                .chain(strings(&["--dropout", "0"]))
                .collect::<Vec<_>>(),
        ),
        (
            "retarget",
            strings(&["train", "retarget", "--corpus", corpus, "--preset", "tiny", "--batch", "4", "--steps", "6"])
                .into_iter()
                .chain(strings(&["--align-weight", "0"]))
                .collect(),
        ),
    ] {
        let (one, two) = (f.dir.join(format!("{stage}-one")), f.dir.join(format!("{stage}-two")));
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        ok(&[&["-q"][..], &a, &["--run", s(&one), "--devices", "gpu"]].concat());
        ok(&[&["-q"][..], &a, &["--run", s(&two), "--devices", "gpu,gpu:software"]].concat());
        let worst = largest_difference(&losses(&one), &losses(&two));
        println!("{stage}: largest relative loss difference, two devices against one: {worst:.2e}");
        assert!(worst < 1e-3, "{stage}: {worst}");
        // Exact resume on two devices.
        let part = f.dir.join(format!("{stage}-part"));
        let mut short = a.clone();
        let at = short.iter().position(|x| *x == "--steps").unwrap();
        short[at + 1] = "4";
        ok(&[&["-q"][..], &short, &["--run", s(&part), "--devices", "gpu,gpu:software", "--checkpoint-every", "2"]]
            .concat());
        ok(&["-q", "train", stage, "--run", s(&part), "--resume", "--steps", "6", "--devices", "gpu,gpu:software"]);
        assert_eq!(losses(&part).len(), 6);
    }
    let bad = run(&["train", "diffusion", "--latents", latents, "--run", s(&f.dir.join("x")), "--devices", "gpu,gpu"]);
    assert!(String::from_utf8_lossy(&bad.stderr).contains("listed twice"));
}
