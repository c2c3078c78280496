//! `unigesture ik`, `render` and `serve` end to end: the IK command on generated motion, PNG,
//! GIF and MP4 output, the viewer's HTTP API, and the viewer in headless Chromium.
//!
//! The browser test needs Node.js, Debian's Chromium (or `$CHROMIUM`) and `npm ci` in `viewer/`;
//! it skips with the reason when one is missing, unless `UNIGESTURE_REQUIRE_BROWSER=1` (as CI
//! sets it), when a missing piece fails the test. The MP4 test likewise needs ffmpeg
//! (`UNIGESTURE_REQUIRE_FFMPEG=1` makes it required).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn speech() -> PathBuf {
    root().join("assets/speech/speech.wav")
}

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_unigesture")).args(args).env_remove("UNIGESTURE_PROFILES").output().unwrap()
}

fn ok(out: &Output) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Skips (returns false) or, when `env` is set to 1, fails.
fn required(env: &str, what: &str) -> bool {
    if std::env::var(env).as_deref() == Ok("1") {
        panic!("{what} ({env}=1 makes this required)");
    }
    eprintln!("skipping: {what}");
    false
}

fn generated(dir: &Path, name: &str, extra: &[&str]) -> PathBuf {
    let out = dir.join(name);
    let wav = speech();
    let mut args = vec!["generate", "--audio", s(&wav), "--out", s(&out), "--steps", "10"];
    args.extend_from_slice(extra);
    ok(&run(&args));
    out
}

/// The foot skating figures `ik` prints: "foot skating A → B cm/s".
fn skating_line(stdout: &str) -> (f64, f64) {
    let rest = stdout.split("foot skating ").nth(1).unwrap_or_else(|| panic!("{stdout}"));
    let mut it = rest.split_whitespace();
    let a = it.next().unwrap().parse().unwrap();
    assert_eq!(it.next(), Some("→"));
    let b = it.next().unwrap().parse().unwrap();
    (a, b)
}

#[test]
fn ik_pins_generated_feet_and_keeps_the_hands() {
    let dir = tempfile::tempdir().unwrap();
    let plain = generated(dir.path(), "plain.bvh", &[]);
    let fixed = dir.path().join("fixed.bvh");
    let stdout = ok(&run(&["ik", s(&plain), s(&fixed)]));
    let (before, after) = skating_line(&stdout);
    println!("{stdout}");
    assert!(after < before, "{stdout}");
    // `generate --ik` is the same post-processing.
    let direct = generated(dir.path(), "direct.bvh", &["--ik"]);
    let read = |p: &Path| ug_motion::read_bvh(p, &ug_motion::ReadOptions::default()).unwrap().motion;
    let (a, b, c) = (read(&plain), read(&fixed), read(&direct));
    let (fa, fb, fc) = (a.fk(), b.fk(), c.fk());
    let worst = (0..a.frames())
        .flat_map(|t| (0..a.joints()).map(move |j| (t, j)))
        .map(|(t, j)| (fb.position(t, j) - fc.position(t, j)).norm())
        .fold(0.0, f64::max);
    assert!(worst < 1e-3, "generate --ik differs from ik by {worst} cm");
    // Hands and head are where they were.
    for joint in ["LeftHand", "RightHand", "Head"] {
        let j = a.skeleton().find(joint).unwrap();
        for t in 0..a.frames() {
            let d = (fa.position(t, j) - fb.position(t, j)).norm();
            assert!(d < 1e-3, "{joint} moved {d} cm at frame {t}");
        }
    }
    // Bad input: a clear error, nothing written.
    let out = run(&["ik", s(&dir.path().join("missing.bvh")), s(&dir.path().join("x.bvh"))]);
    assert!(!out.status.success());
    assert!(!dir.path().join("x.bvh").exists());
}

/// A one-frame BVH of the Trinity rest pose.
fn rest_pose(dir: &Path) -> PathBuf {
    let profile = ug_motion::ProfileSet::builtin().get("trinity").cloned().unwrap();
    let motion = ug_motion::Motion::rest_pose(profile.rest_skeleton().unwrap(), 1, 1.0 / 30.0).unwrap();
    let path = dir.join("rest.bvh");
    ug_motion::write_bvh(&path, &motion, &ug_motion::WriteOptions::default()).unwrap();
    path
}

#[test]
fn render_png_of_the_rest_pose_is_centred_and_inside() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("rest.png");
    ok(&run(&["render", s(&rest_pose(dir.path())), "--out", s(&png), "--yaw", "0", "--no-labels"]));
    let pixmap = tiny_skia::Pixmap::load_png(&png).unwrap();
    let (w, h) = (pixmap.width() as usize, pixmap.height() as usize);
    assert_eq!((w, h), (480, 480));
    let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
    for (k, p) in pixmap.pixels().iter().enumerate() {
        // Anything that is not the background (246, 246, 243) is figure or shadow.
        let distance =
            (i32::from(p.red()) - 246).abs() + (i32::from(p.green()) - 246).abs() + (i32::from(p.blue()) - 243).abs();
        if distance > 24 {
            let (x, y) = (k % w, k / w);
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
        }
    }
    println!("figure at x {x0}–{x1}, y {y0}–{y1} of {w}×{h}");
    assert!(x0 > 5 && y0 > 5 && x1 + 6 < w && y1 + 6 < h, "not inside: {x0},{y0}–{x1},{y1}");
    let (cx, cy) = ((x0 + x1) as f64 / 2.0, (y0 + y1) as f64 / 2.0);
    assert!((cx - 240.0).abs() < 10.0 && (cy - 240.0).abs() < 20.0, "not centred: ({cx}, {cy})");

    let out = run(&["render", s(&rest_pose(dir.path())), "--out", s(&dir.path().join("x.webm"))]);
    assert!(String::from_utf8_lossy(&out.stderr).contains(".png, .gif or .mp4"));
}

#[test]
fn render_gif_grid_and_mp4_with_audio() {
    let dir = tempfile::tempdir().unwrap();
    let a = generated(dir.path(), "a.bvh", &[]);
    let b = generated(dir.path(), "b.bvh", &["--style", "Happy", "--skeleton", "zeggs"]);
    let gif = dir.path().join("grid.gif");
    ok(&run(&["render", s(&a), s(&b), "--out", s(&gif), "--size", "160x160", "--fps", "15"]));
    let mut decoder = gif::DecodeOptions::new().read_info(std::fs::File::open(&gif).unwrap()).unwrap();
    assert_eq!((decoder.width(), decoder.height()), (320, 160));
    let mut frames = 0;
    let mut centis = 0;
    while let Some(frame) = decoder.read_next_frame().unwrap() {
        frames += 1;
        centis += u32::from(frame.delay);
    }
    // 4 s at 15 fps, and the delays add up to the duration.
    assert_eq!(frames, 60);
    assert_eq!(centis, 400);

    // MP4: H.264 with the speech, as long as the speech.
    let ffmpeg = std::env::var_os("PATH")
        .map(|p| std::env::split_paths(&p).any(|d| d.join("ffmpeg").is_file() && d.join("ffprobe").is_file()))
        .unwrap_or(false);
    let mp4 = dir.path().join("a.mp4");
    if !ffmpeg {
        let out = run(&["render", s(&a), "--out", s(&mp4)]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && stderr.contains("needs ffmpeg"), "{stderr}");
        required("UNIGESTURE_REQUIRE_FFMPEG", "ffmpeg/ffprobe are not on the PATH");
        return;
    }
    ok(&run(&["render", s(&a), "--audio", s(&speech()), "--out", s(&mp4), "--size", "160x160"]));
    let probe = Command::new("ffprobe")
        .args(["-v", "error", "-show_entries", "stream=codec_name,codec_type:format=duration", "-of", "json"])
        .arg(&mp4)
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&probe.stdout).unwrap();
    let codecs: Vec<&str> =
        v["streams"].as_array().unwrap().iter().map(|s| s["codec_name"].as_str().unwrap()).collect();
    assert_eq!(codecs, ["h264", "aac"], "{v}");
    let duration: f64 = v["format"]["duration"].as_str().unwrap().parse().unwrap();
    assert!((duration - 4.0).abs() < 0.1, "{duration}");
    // No temporary files are left beside the output.
    assert!(
        std::fs::read_dir(dir.path()).unwrap().all(|e| !e.unwrap().file_name().to_string_lossy().ends_with(".tmp"))
    );
}

/// A running `unigesture serve`, stopped when dropped.
struct Served {
    child: Child,
    addr: String,
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn serve(extra: &[&str]) -> Served {
    let mut child = Command::new(env!("CARGO_BIN_EXE_unigesture"))
        .args(["serve", "--port", "0"])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let addr = line.split("http://").nth(1).and_then(|r| r.split('/').next()).unwrap_or_else(|| panic!("{line}"));
    Served { addr: addr.to_string(), child }
}

/// One HTTP/1.1 request; returns (status, headers, body).
fn http(addr: &str, method: &str, path: &str, body: &[u8]) -> (u16, String, Vec<u8>) {
    let mut stream = TcpStream::connect(addr).unwrap();
    let head = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    );
    stream.write_all(head.as_bytes()).unwrap();
    // The server may answer (and close) before reading a refused body.
    let _ = stream.write_all(body);
    let mut raw = Vec::new();
    let _ = stream.read_to_end(&mut raw);
    let split = raw.windows(4).position(|w| w == b"\r\n\r\n").unwrap_or_else(|| panic!("no response to {path}"));
    let headers = String::from_utf8_lossy(&raw[..split]).into_owned();
    let status = headers.split_whitespace().nth(1).unwrap().parse().unwrap();
    let mut body = raw[split + 4..].to_vec();
    if headers.to_ascii_lowercase().contains("transfer-encoding: chunked") {
        let (mut plain, mut rest) = (Vec::new(), &body[..]);
        loop {
            let line_end = rest.windows(2).position(|w| w == b"\r\n").unwrap();
            let size = usize::from_str_radix(std::str::from_utf8(&rest[..line_end]).unwrap().trim(), 16).unwrap();
            if size == 0 {
                break;
            }
            plain.extend_from_slice(&rest[line_end + 2..line_end + 2 + size]);
            rest = &rest[line_end + 4 + size..];
        }
        body = plain;
    }
    (status, headers, body)
}

#[test]
fn serve_api_generates_caps_uploads_and_never_uses_names_as_paths() {
    let server = serve(&["--max-upload-mb", "0.2"]);
    assert!(server.addr.starts_with("127.0.0.1:"), "{}", server.addr);
    let (status, _, body) = http(&server.addr, "GET", "/api/info", b"");
    assert_eq!(status, 200);
    let info: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(info["skeletons"][0], "trinity");
    assert_eq!(info["max_upload_bytes"], 200_000);
    for page in ["/", "/app.js", "/style.css", "/vendor/three-bundle.js"] {
        assert_eq!(http(&server.addr, "GET", page, b"").0, 200, "{page}");
    }

    let wav = std::fs::read(speech()).unwrap();
    let (status, _, body) = http(&server.addr, "POST", "/api/generate?style=Happy&steps=10&seed=7&ik=1", &wav);
    let reply: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(status, 200, "{reply}");
    assert_eq!(reply["frames"], 120);
    let skating = reply["foot_skating"].as_array().unwrap();
    assert!(skating[1].as_f64().unwrap() <= skating[0].as_f64().unwrap());
    let (status, headers, bvh) =
        http(&server.addr, "GET", &format!("{}?download=1", reply["bvh"].as_str().unwrap()), b"");
    assert_eq!(status, 200);
    assert!(bvh.starts_with(b"HIERARCHY"));
    assert!(headers.contains("attachment; filename=\"unigesture-1-trinity-happy.bvh\""), "{headers}");
    let (status, _, audio) = http(&server.addr, "GET", reply["audio"].as_str().unwrap(), b"");
    assert_eq!((status, audio.len()), (200, wav.len()));

    // Refusals, each with a reason.
    let big = vec![0u8; 300_000];
    let (status, _, body) = http(&server.addr, "POST", "/api/generate", &big);
    assert_eq!(status, 413, "{}", String::from_utf8_lossy(&body));
    let (status, _, body) = http(&server.addr, "POST", "/api/generate", b"not a wav");
    assert_eq!(status, 400);
    assert!(String::from_utf8_lossy(&body).contains("not a WAV"));
    for bad in ["style=Bogus", "steps=7", "skeleton=mixamo", "gamma=0.5", "frobnicate=1"] {
        let (status, _, body) = http(&server.addr, "POST", &format!("/api/generate?{bad}"), &wav);
        assert_eq!(status, 400, "{bad}: {}", String::from_utf8_lossy(&body));
    }
    for path in
        ["/api/result/../../etc/passwd", "/api/result/%2e%2e%2fCargo.toml", "/api/result/99.bvh", "/../Cargo.toml"]
    {
        assert_eq!(http(&server.addr, "GET", path, b"").0, 404, "{path}");
    }
}

/// Sends raw bytes, then waits `pause` before reading; returns the answer's status, or `None`
/// when the server closed without one.
fn raw(addr: &str, bytes: &[u8], pause: std::time::Duration) -> Option<u16> {
    let mut stream = TcpStream::connect(addr).ok()?;
    stream.set_read_timeout(Some(std::time::Duration::from_secs(30))).unwrap();
    let _ = stream.write_all(bytes);
    std::thread::sleep(pause);
    let mut out = Vec::new();
    let _ = stream.read_to_end(&mut out);
    String::from_utf8_lossy(&out).split_whitespace().nth(1)?.parse().ok()
}

/// Resident memory of a process, in MB.
fn rss_mb(pid: u32) -> f64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let kb: f64 =
        status.lines().find(|l| l.starts_with("VmRSS:")).unwrap().split_whitespace().nth(1).unwrap().parse().unwrap();
    kb / 1024.0
}

/// Eight clients for 20 s against one server with a queue of one: pages, information and results,
/// valid and invalid uploads, malformed and oversized request heads, clients too slow to send
/// their head, unknown paths. Every answer has the status its request calls for (a generation is
/// 200 with a BVH of the speech's length, or 503 with Retry-After while the queue is full), pages
/// are answered within a second while generations run, the server stays up, and its memory stays
/// within 150 MB of where it started.
#[test]
fn serve_survives_a_mixed_load() {
    use std::time::{Duration, Instant};
    let server = serve(&["--queue", "1", "--client-timeout", "1"]);
    let addr = server.addr.clone();
    let wav = std::fs::read(speech()).unwrap();
    // Warm up (the first generation loads the model's engines), then measure.
    assert_eq!(http(&addr, "POST", "/api/generate?steps=10", &wav).0, 200);
    let start_mb = rss_mb(server.child.id());
    let deadline = Instant::now() + Duration::from_secs(20);
    let counts = std::sync::Mutex::new(std::collections::BTreeMap::<String, usize>::new());
    let slowest_page = std::sync::Mutex::new(Duration::ZERO);
    std::thread::scope(|scope| {
        for client in 0..8usize {
            let (addr, wav, counts, slowest_page) = (&addr, &wav, &counts, &slowest_page);
            scope.spawn(move || {
                let mut i = client;
                while Instant::now() < deadline {
                    let kind = i % 8;
                    i += 1;
                    let (name, status) = match kind {
                        0 | 1 => {
                            let t = Instant::now();
                            let (status, _, body) = http(addr, "GET", if kind == 0 { "/" } else { "/api/info" }, b"");
                            let took = t.elapsed();
                            let mut slowest = slowest_page.lock().unwrap();
                            *slowest = (*slowest).max(took);
                            assert_eq!(status, 200);
                            assert!(!body.is_empty());
                            ("page", status)
                        }
                        2 => {
                            let (status, headers, body) = http(addr, "POST", "/api/generate?steps=10&seed=3", wav);
                            if status == 503 {
                                assert!(headers.contains("Retry-After"), "{headers}");
                                ("generate busy", status)
                            } else {
                                assert_eq!(status, 200, "{}", String::from_utf8_lossy(&body));
                                let reply: serde_json::Value = serde_json::from_slice(&body).unwrap();
                                assert_eq!(reply["frames"].as_u64(), Some(120), "4 s at 30 fps: {reply}");
                                let (status, _, bvh) = http(addr, "GET", reply["bvh"].as_str().unwrap(), b"");
                                // A result may have been pushed out by 16 newer ones.
                                if status == 200 {
                                    let text = String::from_utf8_lossy(&bvh);
                                    assert!(text.starts_with("HIERARCHY") && text.contains("Frames: 120"));
                                }
                                ("generate", 200)
                            }
                        }
                        3 => {
                            let (status, _, _) = http(addr, "POST", "/api/generate", b"RIFF not really a wav");
                            assert_eq!(status, 400);
                            ("bad upload", status)
                        }
                        4 => {
                            let status = raw(addr, b"\x16\x03\x01 not http at all\r\n\r\n", Duration::ZERO);
                            assert!(status.is_none_or(|s| s == 400), "{status:?}");
                            ("garbage", status.unwrap_or(0))
                        }
                        5 => {
                            let big = format!("GET / HTTP/1.1\r\nX-Big: {}\r\n\r\n", "a".repeat(40_000));
                            let status = raw(addr, big.as_bytes(), Duration::ZERO);
                            assert!(status.is_none_or(|s| s == 431), "{status:?}");
                            ("oversized head", status.unwrap_or(0))
                        }
                        6 => {
                            let status = raw(addr, b"GET / HTTP/1.1\r\nHost: x\r\n", Duration::from_millis(1500));
                            assert!(status.is_none_or(|s| s == 408), "{status:?}");
                            ("slow client", status.unwrap_or(0))
                        }
                        _ => {
                            for path in ["/api/result/999999.bvh", "/../../etc/passwd", "/api/result/1.exe"] {
                                assert_eq!(http(addr, "GET", path, b"").0, 404, "{path}");
                            }
                            ("unknown", 404)
                        }
                    };
                    *counts.lock().unwrap().entry(format!("{name} {status}")).or_default() += 1;
                }
            });
        }
    });
    let counts = counts.into_inner().unwrap();
    let slowest = slowest_page.into_inner().unwrap();
    let end_mb = rss_mb(server.child.id());
    println!(
        "answers: {counts:?}; slowest page {:.0} ms; memory {start_mb:.0} → {end_mb:.0} MB",
        slowest.as_secs_f64() * 1e3
    );
    assert!(counts.get("generate 200").is_some_and(|&n| n > 0), "{counts:?}");
    assert!(counts.get("slow client 408").is_some_and(|&n| n > 0), "{counts:?}");
    assert!(counts.get("oversized head 431").is_some_and(|&n| n > 0), "{counts:?}");
    assert!(slowest < Duration::from_secs(1), "a page took {slowest:?} while generations ran");
    assert!(end_mb < start_mb + 150.0, "memory grew from {start_mb:.0} to {end_mb:.0} MB");
    assert_eq!(http(&addr, "GET", "/api/info", b"").0, 200, "the server still answers");
}

#[test]
fn serve_opens_with_a_given_file() {
    let dir = tempfile::tempdir().unwrap();
    let bvh = generated(dir.path(), "talk.bvh", &[]);
    let server = serve(&["--bvh", s(&bvh), "--audio", s(&speech())]);
    let (_, _, body) = http(&server.addr, "GET", "/api/info", b"");
    let info: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(info["initial"]["name"], "talk.bvh");
    let (status, _, served) = http(&server.addr, "GET", info["initial"]["bvh"].as_str().unwrap(), b"");
    assert_eq!(status, 200);
    assert!(served == std::fs::read(&bvh).unwrap(), "the served BVH differs from the file");
    let (status, _, audio) = http(&server.addr, "GET", info["initial"]["audio"].as_str().unwrap(), b"");
    assert_eq!((status, audio.len()), (200, std::fs::metadata(speech()).unwrap().len() as usize));
    // A bad start-up file fails before the server listens.
    let out = run(&["serve", "--port", "0", "--bvh", s(&dir.path().join("missing.bvh"))]);
    assert!(!out.status.success());
}

fn program(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).map(|d| d.join(name)).find(|p| p.is_file())
}

/// Runs the browser script `script` (in `viewer/tests`) against a fresh server with the speech
/// file; returns its output lines, or `None` when Node.js, Chromium or the node modules are
/// absent (a skip, unless UNIGESTURE_REQUIRE_BROWSER=1).
fn browser_script(script: &str, shot: &str) -> Option<()> {
    browser_script_with(script, &speech(), shot)
}

/// [`browser_script`] with another file than the speech as the script's second argument.
fn browser_script_with(script: &str, file: &Path, shot: &str) -> Option<()> {
    // One browser at a time: Live mode generates at real-time pace on the machine's cores, and
    // beside it the other page's media clock was seen to stall on the 2-core CI machine.
    static BROWSER: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one = BROWSER.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let viewer = root().join("viewer");
    let Some(node) = program("node") else {
        required("UNIGESTURE_REQUIRE_BROWSER", "Node.js is not installed");
        return None;
    };
    let chromium =
        std::env::var_os("CHROMIUM").map(PathBuf::from).unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"));
    if !chromium.is_file() {
        required("UNIGESTURE_REQUIRE_BROWSER", &format!("{} is absent (apt-get install chromium)", chromium.display()));
        return None;
    }
    if !viewer.join("node_modules/playwright-core").is_dir() {
        required("UNIGESTURE_REQUIRE_BROWSER", "viewer/node_modules is absent (run npm ci in viewer/)");
        return None;
    }
    let server = serve(&[]);
    let shot = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(shot);
    let out = Command::new(node)
        .current_dir(&viewer)
        .env("CHROMIUM", &chromium)
        .args([&format!("tests/{script}"), &format!("http://{}/", server.addr), s(file), s(&shot)])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = stdout.lines().filter(|l| !l.contains("GL Driver Message")).collect();
    println!("{}", lines.join("\n"));
    assert!(
        out.status.success(),
        "browser test failed:\n{}\n{}",
        lines.join("\n"),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(std::fs::metadata(&shot).unwrap().len() > 10_000);
    println!("screenshot: {}", shot.display());
    Some(())
}

#[test]
fn viewer_in_headless_chromium_generates_and_plays() {
    browser_script("e2e.mjs", "viewer.png");
}

/// A take written z up, opened in the page, stands along y.
#[test]
fn viewer_stands_a_z_up_take_upright() {
    let dir = tempfile::tempdir().unwrap();
    let zup = dir.path().join("z_up.bvh");
    write_z_up(&root().join("assets/examples/wave.bvh"), &zup);
    browser_script_with("upaxis.mjs", &zup, "viewer-z-up.png");
}

/// Writes `input` turned to z up (facing −y), as Blender's exporter writes it.
fn write_z_up(input: &Path, out: &Path) {
    let options = ug_motion::ReadOptions { up: Some(ug_motion::UpAxis::Y), ..Default::default() };
    let mut motion = ug_motion::read_bvh(input, &options).unwrap().motion;
    ug_motion::up::change_basis(&mut motion, ug_motion::up::z_to_y().inverse());
    ug_motion::write_bvh(out, &motion, &ug_motion::WriteOptions::default()).unwrap();
}

/// Live mode with a fake microphone playing the speech file: the figure moves while it plays and
/// the page shows the latency.
#[test]
fn viewer_live_mode_follows_a_fake_microphone() {
    browser_script("live.mjs", "viewer-live.png");
}
