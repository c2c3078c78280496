//! Faults through the binary: outputs that cannot be written, processes killed with SIGKILL at
//! any moment (training, `prepare`, `generate`, `render`, `ik`), damaged checkpoints, and BVH
//! files written z up.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn example() -> PathBuf {
    root().join("assets/examples/wave.bvh")
}

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_unigesture"));
    c.env_remove("UNIGESTURE_PROFILES").env_remove("UNIGESTURE_DEVICE");
    c
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Names in a folder, sorted.
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

/// Every file under `dir` with its bytes, by relative path.
fn tree(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((p.strip_prefix(dir).unwrap().display().to_string(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

/// A 16 kHz mono WAV of `seconds` of a voice-like tone.
fn write_wav(path: &Path, seconds: f64) {
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: 16_000,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut w = hound::WavWriter::create(path, spec).unwrap();
    for i in 0..(seconds * 16_000.0) as usize {
        let t = i as f64 / 16_000.0;
        let envelope = (0.5 + 0.5 * (t * 2.1).sin()).powi(2);
        w.write_sample((envelope * 9000.0 * (t * 180.0 * std::f64::consts::TAU).sin()) as i16).unwrap();
    }
    w.finalize().unwrap();
}

/// The command failed with exit 1 and one `error:` line naming `path`.
fn one_error_line(out: &Output, path: &Path, what: &str) {
    let err = stderr(out);
    assert_eq!(out.status.code(), Some(1), "{what}: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.starts_with("hint:")).collect();
    assert_eq!(lines.len(), 1, "{what}: {err}");
    assert!(lines[0].starts_with("error: ") && lines[0].contains(s(path)), "{what}: {err}");
}

/// A tmpfs mounted for the test (needs root with CAP_SYS_ADMIN), unmounted on drop.
struct Mount(PathBuf);

impl Mount {
    fn tmpfs(at: &Path, options: &str) -> Option<Mount> {
        std::fs::create_dir_all(at).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", options, "tmpfs", s(at)])
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|st| st.success());
        ok.then(|| Mount(at.to_path_buf()))
    }
}

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

fn is_root() -> bool {
    Command::new("id").arg("-u").output().is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
}

/// Commands writing into `dir/name` (each one's output file).
fn writers(dir: &Path, name: &str, wav: &Path) -> Vec<(&'static str, Vec<String>, PathBuf)> {
    let ex = s(&example()).to_string();
    let out = |ext: &str| dir.join(format!("{name}.{ext}"));
    vec![
        ("bvh convert", vec!["bvh".into(), "convert".into(), ex.clone(), s(&out("bvh")).into()], out("bvh")),
        ("render", vec!["render".into(), ex.clone(), "--out".into(), s(&out("png")).into()], out("png")),
        ("ik", vec!["ik".into(), ex, s(&out("ik.bvh")).into()], out("ik.bvh")),
        (
            "generate",
            vec!["generate".into(), "--audio".into(), s(wav).into(), "--out".into(), s(&out("gen.bvh")).into()],
            out("gen.bvh"),
        ),
    ]
}

#[test]
fn outputs_that_cannot_be_written_fail_in_one_line_and_keep_the_old_file() {
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("speech.wav");
    write_wav(&wav, 2.0);

    // An output path that is a folder.
    let folders = dir.path().join("folders");
    std::fs::create_dir(&folders).unwrap();
    for (what, args, out) in writers(&folders, "x", &wav) {
        std::fs::create_dir(&out).unwrap();
        let res = bin().args(&args).output().unwrap();
        one_error_line(&res, &out, what);
        assert!(stderr(&res).contains("folder"), "{what}: {}", stderr(&res));
        assert!(out.is_dir() && names(&out).is_empty(), "{what}");
    }

    // A folder that cannot be written: a read-only tmpfs as root, a 0555 folder otherwise.
    let ro = dir.path().join("ro");
    let _mounted = if is_root() {
        let m = Mount::tmpfs(&ro, "ro,size=64k");
        if m.is_none() {
            eprintln!("skipping the read-only case: running as root without the right to mount a tmpfs");
        }
        m
    } else {
        std::fs::create_dir(&ro).unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
        Some(Mount(PathBuf::new()))
    };
    if _mounted.is_some() {
        for (what, args, out) in writers(&ro, "x", &wav) {
            let res = bin().args(&args).output().unwrap();
            one_error_line(&res, &out, what);
            assert!(names(&ro).is_empty(), "{what}: {:?}", names(&ro));
        }
    }

    // A full disk: a 64 KiB tmpfs holding the old files, where it can be mounted.
    let full = dir.path().join("full");
    match Mount::tmpfs(&full, "size=64k") {
        Some(_m) => {
            for (what, args, out) in writers(&full, "x", &wav) {
                std::fs::write(&out, b"old").unwrap();
                // Fill what is left.
                let filler = full.join("filler");
                let _ = std::fs::write(&filler, vec![0u8; 64 * 1024]);
                let res = bin().args(&args).output().unwrap();
                one_error_line(&res, &out, what);
                assert!(stderr(&res).contains("No space left"), "{what}: {}", stderr(&res));
                assert_eq!(std::fs::read(&out).unwrap(), b"old", "{what}");
                std::fs::remove_file(&filler).unwrap();
                assert_eq!(names(&full), vec![out.file_name().unwrap().to_string_lossy().to_string()], "{what}");
                std::fs::remove_file(&out).unwrap();
            }
        }
        None => eprintln!("skipping the full-disk case: a tmpfs cannot be mounted here (the file-size case runs)"),
    }

    // A file-size limit (`ulimit -f`, 32 KiB): the write fails with EFBIG instead of killing
    // the process.
    let limited = dir.path().join("limited");
    std::fs::create_dir(&limited).unwrap();
    let out = limited.join("big.bvh");
    std::fs::write(&out, b"old").unwrap();
    let script = format!("ulimit -f 64 && exec \"$0\" bvh convert {} {}", s(&example()), s(&out));
    let res = Command::new("sh").args(["-c", &script, env!("CARGO_BIN_EXE_unigesture")]).output().unwrap();
    one_error_line(&res, &out, "ulimit");
    assert!(stderr(&res).contains("too large"), "{}", stderr(&res));
    assert_eq!(std::fs::read(&out).unwrap(), b"old");
    assert_eq!(names(&limited), vec!["big.bvh"]);
}

/// Spawns the binary with `args`, waits until `ready` holds (polling every 2 ms), then kills it
/// with SIGKILL; returns whether the kill came before the process ended by itself.
fn kill_when(args: &[String], ready: impl Fn() -> bool) -> bool {
    let mut child: Child = bin().args(args).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return false;
        }
        if ready() {
            child.kill().unwrap();
            let status = child.wait().unwrap();
            use std::os::unix::process::ExitStatusExt;
            return status.signal() == Some(9);
        }
        assert!(start.elapsed() < Duration::from_secs(300), "{args:?} never became ready");
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn checkpoints(run: &Path) -> Vec<PathBuf> {
    let dir = run.join("checkpoints");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map(|r| {
            r.map(|e| e.unwrap().path())
                .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with("step_"))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// A small two-skeleton corpus from the synthetic generator.
fn corpus(dir: &Path, minutes: &str, take_seconds: &str) -> (PathBuf, PathBuf) {
    let synth = dir.join("synth");
    let out = run(&[
        "synth",
        "--profile",
        "zeggs",
        "--profile",
        "trinity",
        "--minutes",
        minutes,
        "--take-seconds",
        take_seconds,
        "--speech",
        "procedural",
        "--out",
        s(&synth),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let corpus = dir.join("corpus");
    let out = bin().args(prepare_args(&synth, &corpus)).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    (synth, corpus)
}

fn prepare_args(synth: &Path, out: &Path) -> Vec<String> {
    let zeggs = format!("zeggs={}", s(&synth.join("zeggs")));
    let trinity = format!("trinity={}", s(&synth.join("trinity")));
    ["-q", "prepare", "--skeleton", &zeggs, "--skeleton", &trinity, "--out", s(out)].map(String::from).to_vec()
}

/// `train STAGE INPUT_FLAG INPUT --run RUN` with the tiny preset at batch 2 for `steps` steps,
/// checkpointing every `every`.
fn train_args(stage: &str, input_flag: &str, input: &Path, run: &Path, steps: usize, every: usize) -> Vec<String> {
    let (steps, every) = (steps.to_string(), every.to_string());
    ["train", stage, input_flag, s(input), "--run", s(run), "--preset", "tiny", "--batch", "2"]
        .into_iter()
        .chain(["--steps", &steps, "--checkpoint-every", &every])
        .map(String::from)
        .collect()
}

/// Retargeting and diffusion training killed with SIGKILL after a checkpoint and resumed write
/// the uninterrupted run's `losses.csv`, byte for byte; a checkpoint damaged by the kill is
/// detected, named in a warning, and the one before it used.
#[test]
fn killed_training_resumes_to_the_uninterrupted_losses() {
    let dir = tempfile::tempdir().unwrap();
    let (_, corpus) = corpus(dir.path(), "0.15", "4..5");
    let retarget = |run: &Path| train_args("retarget", "--corpus", &corpus, run, 60, 10);
    let whole = dir.path().join("retarget_whole");
    let out = bin().args(retarget(&whole)).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let killed = dir.path().join("retarget_killed");
    assert!(kill_when(&retarget(&killed), || !checkpoints(&killed).is_empty()), "the run ended before the kill");
    let out = run(&["train", "retarget", "--run", s(&killed), "--resume", "--steps", "60"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let losses = |run: &Path| std::fs::read_to_string(run.join("losses.csv")).unwrap();
    assert_eq!(losses(&killed), losses(&whole), "retargeting resumed after SIGKILL");
    assert_eq!(losses(&whole).lines().count(), 61);

    // Diffusion on the retargeting run's latents.
    let out = run(&["encode", "--corpus", s(&corpus), "--run", s(&whole)]);
    assert!(out.status.success(), "{}", stderr(&out));
    let latents = whole.join("latents");
    let diffusion = |run: &Path| train_args("diffusion", "--latents", &latents, run, 40, 5);
    let whole_d = dir.path().join("diffusion_whole");
    let out = bin().args(diffusion(&whole_d)).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let killed_d = dir.path().join("diffusion_killed");
    assert!(kill_when(&diffusion(&killed_d), || checkpoints(&killed_d).len() >= 2), "the run ended before the kill");
    // The kill damaged the newest checkpoint: cut one of its files short.
    let newest = checkpoints(&killed_d).pop().unwrap();
    let weights = newest.join("denoiser.bpk");
    let bytes = std::fs::read(&weights).unwrap();
    std::fs::write(&weights, &bytes[..bytes.len() / 2]).unwrap();
    let out = run(&["train", "diffusion", "--run", s(&killed_d), "--resume", "--steps", "40"]);
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("truncated") && err.contains(s(&newest)), "the damaged checkpoint is named: {err}");
    assert_eq!(losses(&killed_d), losses(&whole_d), "diffusion resumed from the checkpoint before the damaged one");

    // Every checkpoint damaged: a clear error, nothing trained.
    for c in checkpoints(&killed_d) {
        std::fs::write(c.join("optim.bpk"), b"").unwrap();
    }
    let out = run(&["train", "diffusion", "--run", s(&killed_d), "--resume", "--steps", "50"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("none of the run's checkpoints can be read"), "{}", stderr(&out));
}

/// `prepare` killed mid-way and run again writes the same corpus, byte for byte.
#[test]
fn prepare_killed_midway_gives_the_same_corpus_on_rerun() {
    let dir = tempfile::tempdir().unwrap();
    let (synth, whole) = corpus(dir.path(), "2", "20..30");
    let shards = whole.join("shards");
    let total = names(&shards).len();
    assert!(total >= 4, "{total} shards");
    let killed = dir.path().join("killed");
    let args = prepare_args(&synth, &killed);
    let was_killed = kill_when(&args, || std::fs::read_dir(killed.join("shards")).is_ok_and(|r| r.count() >= 1));
    if was_killed {
        assert!(!killed.join("corpus.json").exists(), "a killed prepare has no index yet");
    }
    let out = bin().args(&args).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let (a, b) = (tree(&whole), tree(&killed));
    assert_eq!(a.iter().map(|f| &f.0).collect::<Vec<_>>(), b.iter().map(|f| &f.0).collect::<Vec<_>>());
    assert!(a == b, "the re-run corpus differs from the uninterrupted one");
}

/// `generate`, `render` and `ik` killed at any moment leave either no output file or the
/// complete one, and nothing else in the folder.
#[test]
fn killed_writers_leave_no_partial_output() {
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("long.wav");
    write_wav(&wav, 20.0);
    // A long take for render and ik: the example repeated by retargeting-free concatenation is
    // not available, so the generated motion itself is the input.
    let long = dir.path().join("long.bvh");
    let out = run(&["generate", "--audio", s(&wav), "--out", s(&long)]);
    assert!(out.status.success(), "{}", stderr(&out));
    let frames = |p: &Path| -> u64 {
        let out = run(&["bvh", "info", "--json", s(p)]);
        assert!(out.status.success(), "{}: {}", p.display(), stderr(&out));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        v[0]["frames"].as_u64().unwrap()
    };
    let want = frames(&long);
    let cases: Vec<(&str, Vec<String>, &str)> = vec![
        ("generate", vec!["generate".into(), "--audio".into(), s(&wav).into(), "--out".into()], "out.bvh"),
        (
            "generate in segments",
            vec!["generate".into(), "--audio".into(), s(&wav).into(), "--segment".into(), "4".into(), "--out".into()],
            "seg.bvh",
        ),
        ("ik", vec!["ik".into(), s(&long).into()], "out.bvh"),
        ("render", vec!["render".into(), s(&long).into(), "--out".into()], "out.gif"),
    ];
    let mut cases = cases;
    let ffmpeg =
        std::env::var_os("PATH").is_some_and(|p| std::env::split_paths(&p).any(|d| d.join("ffmpeg").is_file()));
    if ffmpeg {
        let args = ["render", s(&long), "--audio", s(&wav), "--size", "160x160", "--out"];
        cases.push(("render mp4", args.map(String::from).to_vec(), "out.mp4"));
    } else {
        assert!(std::env::var("UNIGESTURE_REQUIRE_FFMPEG").as_deref() != Ok("1"), "ffmpeg is not on the PATH");
        eprintln!("skipping the MP4 case: ffmpeg is not on the PATH");
    }
    for (what, args, name) in cases {
        // How long an uninterrupted run takes, then kills spread over that time.
        let folder = dir.path().join(what);
        std::fs::create_dir(&folder).unwrap();
        let target = folder.join(name);
        let mut full: Vec<&str> = args.iter().map(String::as_str).collect();
        full.push(s(&target));
        let t = Instant::now();
        let out = run(&full);
        assert!(out.status.success(), "{what}: {}", stderr(&out));
        let took = t.elapsed();
        let complete = std::fs::read(&target).unwrap();
        std::fs::remove_file(&target).unwrap();
        for k in 1..=4u32 {
            let delay = took * k / 5;
            let mut child = bin().args(&full).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
            std::thread::sleep(delay);
            let _ = child.kill();
            let _ = child.wait();
            let left = names(&folder);
            match left.as_slice() {
                [] => {}
                [one] if one == name => {
                    let bytes = std::fs::read(&target).unwrap();
                    if what == "render" {
                        assert_eq!(bytes, complete, "{what} killed after {delay:?}: a different GIF");
                    } else if what == "render mp4" {
                        let whole = bytes.len() == complete.len() && bytes.get(4..8) == Some(b"ftyp".as_slice());
                        assert!(whole, "{what} killed after {delay:?}: {} bytes of {}", bytes.len(), complete.len());
                    } else {
                        assert_eq!(frames(&target), want, "{what} killed after {delay:?}");
                    }
                    std::fs::remove_file(&target).unwrap();
                }
                other => panic!("{what} killed after {delay:?} left {other:?}"),
            }
        }
    }
}

/// Runs `cmd` to its end and returns whether it succeeded and its peak resident memory (kB),
/// from the kernel's accounting of that one child.
#[allow(clippy::zombie_processes)] // reaped by wait4 below
fn peak_rss_kb(cmd: &mut Command) -> (bool, i64) {
    let child = cmd.stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    // wait4 is the one call that gives a single child's peak memory; std has no wrapper for it.
    #[allow(unsafe_code)]
    // SAFETY: `status` and `usage` are valid for writes; `pid` is our unreaped child.
    let (reaped, usage) = unsafe {
        let mut usage: libc::rusage = std::mem::zeroed();
        (libc::wait4(pid, &mut status, 0, &mut usage), usage)
    };
    assert_eq!(reaped, pid);
    (libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0, usage.ru_maxrss)
}

/// An input's length does not grow `generate`'s memory: in segments, 1 and 8 minutes of speech
/// peak within a few megabytes of each other, while the whole-file path grows with the input.
#[test]
fn long_speech_is_generated_in_bounded_memory() {
    let dir = tempfile::tempdir().unwrap();
    let peak = |minutes: f64, segment: &str| {
        let wav = dir.path().join(format!("{minutes}.wav"));
        if !wav.exists() {
            write_wav(&wav, minutes * 60.0);
        }
        let out = dir.path().join(format!("{minutes}-{segment}.bvh"));
        let args = ["generate", "--audio", s(&wav), "--out", s(&out), "--sampler", "distilled", "--segment", segment];
        let t = Instant::now();
        let (ok, kb) = peak_rss_kb(bin().args(args));
        assert!(ok, "generate {minutes} min --segment {segment} failed");
        let info = run(&["bvh", "info", "--json", s(&out)]);
        let v: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
        assert_eq!(v[0]["frames"].as_u64().unwrap(), (minutes * 60.0 * 30.0) as u64);
        eprintln!("{minutes} min, --segment {segment}: peak {:.1} MB in {:.1?}", kb as f64 / 1024.0, t.elapsed());
        kb as f64 / 1024.0
    };
    let (short, long) = (peak(1.0, "20"), peak(8.0, "20"));
    let whole = peak(8.0, "0");
    assert!(long < short + 8.0, "in segments: {short:.1} MB for 1 min, {long:.1} MB for 8 min");
    assert!(whole > long + 30.0, "whole: {whole:.1} MB for 8 min against {long:.1} MB in segments");
}

/// A take's length does not grow the memory of `prepare` and `eval`: read in parts of 20 s, a
/// 1-minute and a 4-minute take peak within a few megabytes of each other, while read whole the
/// longer take costs more.
#[test]
fn long_takes_are_prepared_and_evaluated_in_bounded_memory() {
    let dir = tempfile::tempdir().unwrap();
    let synth = |minutes: &str| {
        let out = dir.path().join(format!("synth{minutes}"));
        let seconds = format!("{0}..{0}", minutes.parse::<f64>().unwrap() * 60.0);
        let args = ["synth", "--profile", "zeggs", "--minutes", minutes, "--take-seconds", &seconds];
        let done = run(&[&args[..], &["--speech", "procedural", "--out", s(&out), "-q"]].concat());
        assert!(done.status.success(), "{}", stderr(&done));
        out.join("zeggs")
    };
    let (short, long) = (synth("1"), synth("4"));
    let peak = |what: &str, take: &Path, part: &str| {
        let out =
            dir.path().join(format!("{what}-{}-{part}", take.parent().unwrap().file_name().unwrap().to_string_lossy()));
        let source = format!("zeggs={}", s(take));
        let args: Vec<&str> = match what {
            "prepare" => vec!["-q", "prepare", "--skeleton", &source, "--out", s(&out), "--part", part],
            _ => vec![
                "-q",
                "eval",
                "--pred",
                s(take),
                "--gt",
                s(take),
                "--audio",
                s(take),
                "--out",
                s(&out),
                "--part",
                part,
            ],
        };
        let (ok, kb) = peak_rss_kb(bin().args(&args));
        assert!(ok, "{what} {} --part {part} failed", take.display());
        let mb = kb as f64 / 1024.0;
        eprintln!("{what} {} --part {part}: peak {mb:.1} MB", take.display());
        mb
    };
    for what in ["prepare", "eval"] {
        let (a, b, whole) = (peak(what, &short, "20"), peak(what, &long, "20"), peak(what, &long, "0"));
        assert!(b < a + 8.0, "{what} in parts: {a:.1} MB for 1 min, {b:.1} MB for 4 min");
        assert!(whole > b + 20.0, "{what} whole: {whole:.1} MB for 4 min against {b:.1} MB in parts");
    }
    // The corpus of the long take has its parts, in one split.
    let index: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("prepare-synth4-20/corpus.json")).unwrap()).unwrap();
    let takes = index["takes"].as_array().unwrap();
    assert_eq!(takes.len(), 12);
    assert!(takes.iter().all(|t| t["split"] == takes[0]["split"] && t["part"]["of"] == 12));
}

/// A take written z up (as Blender's exporter writes it) is detected, reported by `bvh info`,
/// and read as the y-up take it was made from by `bvh convert --unify` and `retarget`;
/// `--up y` reads it as written.
#[test]
fn z_up_takes_are_detected_and_turned_upright() {
    let dir = tempfile::tempdir().unwrap();
    let zup = dir.path().join("z_up.bvh");
    let options = ug_motion::ReadOptions { up: Some(ug_motion::UpAxis::Y), ..Default::default() };
    let mut motion = ug_motion::read_bvh(example(), &options).unwrap().motion;
    ug_motion::up::change_basis(&mut motion, ug_motion::up::z_to_y().inverse());
    ug_motion::write_bvh(&zup, &motion, &ug_motion::WriteOptions::default()).unwrap();

    let info = |p: &Path, extra: &[&str]| {
        let out = run(&[extra, &["bvh", "info", "--json", s(p)]].concat());
        assert!(out.status.success(), "{}", stderr(&out));
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()[0].clone()
    };
    let y = info(&example(), &[]);
    let z = info(&zup, &[]);
    assert_eq!((y["up"].as_str(), y["up_detected"].as_bool()), (Some("y"), Some(true)));
    assert_eq!((z["up"].as_str(), z["up_detected"].as_bool()), (Some("z"), Some(true)));
    let height = |v: &serde_json::Value| v["profile"]["height_cm"].as_f64().unwrap();
    assert!((height(&y) - height(&z)).abs() < 1e-3, "{} vs {}", height(&y), height(&z));
    let text = String::from_utf8_lossy(&run(&["bvh", "info", s(&zup)]).stdout).into_owned();
    assert!(text.contains("up axis    z (detected from the rest pose; read turned to y up)"), "{text}");
    assert!(text.contains("T-pose"), "{text}");
    // Read as written, it lies on its back: unified, its hips are a fraction of the upright
    // take's height above its feet.
    let lying = info(&zup, &["--up", "y"]);
    assert_eq!((lying["up"].as_str(), lying["up_detected"].as_bool()), (Some("y"), Some(false)));
    let hips = |extra: &[&str], input: &Path, name: &str| {
        let out_path = dir.path().join(name);
        let out = run(&[extra, &["bvh", "convert", "--unify", s(input), s(&out_path)]].concat());
        assert!(out.status.success(), "{}", stderr(&out));
        let v = run(&["bvh", "info", "--json", "--joints", s(&out_path)]);
        serde_json::from_slice::<serde_json::Value>(&v.stdout).unwrap()[0]["joint_list"][0]["offset_cm"][1]
            .as_f64()
            .unwrap()
    };
    let (upright, flat) = (hips(&[], &example(), "h_y.bvh"), hips(&["--up", "y"], &zup, "h_flat.bvh"));
    assert!(upright > 80.0 && flat < 0.5 * upright, "hip heights {upright} and {flat} cm");
    assert!((hips(&[], &zup, "h_z.bvh") - upright).abs() < 1e-3);

    // Unified and retargeted, the z-up take gives the y-up take's positions.
    let positions = |p: &Path| -> Vec<f64> {
        let out = run(&["bvh", "positions", s(p)]);
        assert!(out.status.success(), "{}", stderr(&out));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let mut flat = Vec::new();
        fn walk(v: &serde_json::Value, out: &mut Vec<f64>) {
            match v {
                serde_json::Value::Number(n) => out.push(n.as_f64().unwrap()),
                serde_json::Value::Array(a) => a.iter().for_each(|x| walk(x, out)),
                serde_json::Value::Object(o) => o.values().for_each(|x| walk(x, out)),
                _ => {}
            }
        }
        walk(&v, &mut flat);
        flat
    };
    let close = |a: &Path, b: &Path, tol: f64, what: &str| {
        let (pa, pb) = (positions(a), positions(b));
        assert_eq!(pa.len(), pb.len(), "{what}");
        let worst = pa.iter().zip(&pb).skip(1).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        assert!(worst < tol, "{what}: positions differ by up to {worst} cm");
    };
    let wav = dir.path().join("speech.wav");
    write_wav(&wav, 2.0);
    for (input, tag) in [(example(), "y"), (zup.clone(), "z")] {
        let unified = dir.path().join(format!("unified_{tag}.bvh"));
        let out = run(&["bvh", "convert", "--unify", s(&input), s(&unified)]);
        assert!(out.status.success(), "{}", stderr(&out));
        // Onto the y-up example's own skeleton, and the z-up copy as the target skeleton.
        let retargeted = dir.path().join(format!("classic_{tag}.bvh"));
        let out = run(&["bvh", "retarget-classic", s(&input), "--to", s(&zup), s(&retargeted)]);
        assert!(out.status.success(), "{}", stderr(&out));
        let seeded = dir.path().join(format!("seeded_{tag}.bvh"));
        let args = ["generate", "--audio", s(&wav), "--seed", "3", "--seed-gesture", s(&input), "--out", s(&seeded)];
        let out = run(&args);
        assert!(out.status.success(), "{}", stderr(&out));
    }
    let p = |name: &str| dir.path().join(name);
    close(&p("unified_y.bvh"), &p("unified_z.bvh"), 1e-3, "bvh convert --unify");
    close(&p("classic_y.bvh"), &p("classic_z.bvh"), 1e-3, "bvh retarget-classic");
    close(&p("seeded_y.bvh"), &p("seeded_z.bvh"), 1e-2, "generate --seed-gesture");
}

/// A copy of the demo model's runs (diffusion and retargeting, the distilled student inside).
fn demo_copy(dir: &Path) -> PathBuf {
    let demo = dir.join("demo");
    for (file, bytes) in tree(&root().join("models/demo")) {
        let to = demo.join(file);
        std::fs::create_dir_all(to.parent().unwrap()).unwrap();
        std::fs::write(to, bytes).unwrap();
    }
    demo
}

#[test]
fn damaged_run_configurations_fail_in_one_line_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("talk.wav");
    write_wav(&wav, 3.0);
    let demo = demo_copy(dir.path());
    let out = dir.path().join("out.bvh");
    let generate = || run(&["generate", "--audio", s(&wav), "--run", s(&demo.join("diffusion")), "--out", s(&out)]);
    let status = generate();
    assert!(status.status.success() && out.is_file(), "the copy generates: {}", stderr(&status));
    std::fs::remove_file(&out).unwrap();
    // (file, a line of it, what replaces the line, words of the error)
    let cases = [
        ("diffusion/config.toml", "learning_rate = 0.0005", "learning_rate = nan", "learning_rate"),
        ("diffusion/config.toml", "audio_dim = 100", "audio_dim = 96", "audio columns"),
        ("diffusion/config.toml", "heads = 4", "heads = 0", "heads"),
        ("diffusion/distilled/config.toml", "student_steps = 4", "student_steps = 0", "teacher steps"),
        // The retargeting run as the diffusion run names it (`../retarget`, from its folder).
        ("diffusion/../retarget/config.toml", "window = 64", "window = 10", "window"),
        ("diffusion/../retarget/config.toml", "kernel = 5", "kernel = 1000000", "kernel"),
    ];
    for (file, line, damaged, words) in cases {
        let path = demo.join(file);
        let good = std::fs::read_to_string(&path).unwrap();
        assert!(good.lines().any(|l| l == line), "{file} has no line '{line}'");
        let text: String = good.lines().map(|l| if l == line { damaged } else { l }).collect::<Vec<_>>().join("\n");
        std::fs::write(&path, text).unwrap();
        let failed = generate();
        one_error_line(&failed, &path, damaged);
        assert!(stderr(&failed).contains(words), "{damaged}: {}", stderr(&failed));
        assert!(!out.exists(), "{damaged}: an output was written");
        std::fs::write(&path, good).unwrap();
    }
}
