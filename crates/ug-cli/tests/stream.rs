//! `unigesture stream` through the binary: speech fed to stdin at real-time pace, the JSON lines
//! read as they come, the BVH written when stdin closes; and the refusals of bad streams.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use ug_data::Style;
use ug_data::synth::speech::{Voice, procedural_speech};

fn pcm16(samples: &[f32]) -> Vec<u8> {
    samples.iter().flat_map(|s| ((s.clamp(-1.0, 1.0) * 32_767.0) as i16).to_le_bytes()).collect()
}

#[test]
fn streams_twenty_seconds_at_real_time_pace() {
    let seconds = 20.0;
    let speech = procedural_speech(seconds, Voice::new(140.0, Style::Neutral), 31);
    let scratch = tempfile::tempdir().unwrap();
    let bvh = scratch.path().join("live.bvh");
    let mut child = spawn_stream(&["--skeleton", "trinity", "--rate", "16000", "--bvh", bvh.to_str().unwrap()]);
    let stdout = child.stdout.take().unwrap();
    let started = Instant::now();
    // Lines with the instant each arrived, read on their own thread as the binary writes them.
    let reader = std::thread::spawn(move || {
        BufReader::new(stdout)
            .lines()
            .map(|l| (started.elapsed().as_secs_f64(), serde_json::from_str::<serde_json::Value>(&l.unwrap()).unwrap()))
            .collect::<Vec<_>>()
    });
    let mut stdin = child.stdin.take().unwrap();
    let bytes = pcm16(&speech);
    // 20 ms pieces, each written once it has been "spoken".
    for (i, piece) in bytes.chunks(640).enumerate() {
        let due = Duration::from_secs_f64((i + 1) as f64 * 0.02);
        if let Some(wait) = due.checked_sub(started.elapsed()) {
            std::thread::sleep(wait);
        }
        stdin.write_all(piece).unwrap();
        stdin.flush().unwrap();
    }
    let audio_end = started.elapsed().as_secs_f64();
    drop(stdin); // a closed stdin ends the stream
    let lines = reader.join().unwrap();
    let output = child.wait_with_output().unwrap();
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    eprintln!("{}", String::from_utf8_lossy(&output.stderr));

    let (_, skeleton) = &lines[0];
    assert_eq!(skeleton["type"], "skeleton");
    let joints: Vec<String> =
        skeleton["joints"].as_array().unwrap().iter().map(|j| j["name"].as_str().unwrap().to_string()).collect();
    let frames: Vec<&(f64, serde_json::Value)> = lines.iter().filter(|(_, l)| l["type"] == "frame").collect();
    let expected = (seconds * 30.0) as usize;
    assert_eq!(frames.len(), expected, "one frame per 1/30 s of speech");
    for (i, (_, f)) in frames.iter().enumerate() {
        assert_eq!(f["frame"].as_u64().unwrap() as usize, i, "frames in order without gaps");
        let t = f["time"].as_f64().unwrap();
        assert!((t - i as f64 / 30.0).abs() < 1e-3, "frame {i} at {t} s, not at 30 fps");
        assert_eq!(f["positions"].as_array().unwrap().len(), joints.len());
        assert_eq!(f["rotations"].as_array().unwrap().len(), joints.len());
    }
    // Motion arrives while the speech does: the first pose within lookahead + 1 s, and all but
    // the last lookahead's worth before the speech ends.
    let first = frames[0].0;
    assert!(first <= 0.4 + 1.0, "the first pose came after {first:.2} s");
    let before_end = frames.iter().filter(|(at, _)| *at < audio_end).count();
    assert!(
        before_end as f64 >= expected as f64 - 30.0 * (0.4 + 0.5),
        "only {before_end} of {expected} frames before the speech ended at {audio_end:.2} s"
    );
    // Each pose within lookahead + 1 s of its instant.
    for (at, f) in &frames {
        let t = f["time"].as_f64().unwrap();
        assert!(at - t <= 0.4 + 1.0, "frame at {t:.2} s came at {at:.2} s");
    }
    assert_eq!(lines.last().unwrap().1["type"], "end");

    // The BVH: the speech's duration, the skeleton's joints.
    let file = ug_motion::read_bvh(&bvh, &ug_motion::ReadOptions::default()).unwrap();
    assert_eq!(file.motion.frames(), expected);
    let names: Vec<String> = (0..file.motion.joints()).map(|j| file.motion.skeleton().name(j).to_string()).collect();
    assert_eq!(names, joints);
    // The streamed poses are the BVH's (to the JSON's rounding).
    let fk = file.motion.fk();
    for (f, (_, line)) in frames.iter().enumerate().step_by(97) {
        for (j, p) in line["positions"].as_array().unwrap().iter().enumerate() {
            let q = fk.position(f, j);
            let d = (p[0].as_f64().unwrap() - q.x).abs()
                + (p[1].as_f64().unwrap() - q.y).abs()
                + (p[2].as_f64().unwrap() - q.z).abs();
            assert!(d < 1e-2, "frame {f} joint {j}: {p} vs {q:?}");
        }
    }
}

/// `unigesture stream ARGS` with stdin, stdout and stderr piped.
fn spawn_stream(args: &[&str]) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_unigesture"))
        .arg("stream")
        .args(args)
        .env_remove("UNIGESTURE_PROFILES")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn stream_stdin(args: &[&str], input: &[u8]) -> std::process::Output {
    let mut child = spawn_stream(args);
    // The binary may refuse before reading everything.
    let _ = child.stdin.take().unwrap().write_all(input);
    child.wait_with_output().unwrap()
}

fn wav_header(tag: u16, channels: u16, rate: u32, bits: u16) -> Vec<u8> {
    let mut h = b"RIFF".to_vec();
    h.extend(u32::MAX.to_le_bytes());
    h.extend(b"WAVEfmt ");
    h.extend(16u32.to_le_bytes());
    h.extend(tag.to_le_bytes());
    h.extend(channels.to_le_bytes());
    h.extend(rate.to_le_bytes());
    h.extend((rate * u32::from(channels * bits / 8)).to_le_bytes());
    h.extend((channels * bits / 8).to_le_bytes());
    h.extend(bits.to_le_bytes());
    h.extend(b"data");
    h.extend(u32::MAX.to_le_bytes());
    h
}

#[test]
fn bad_streams_get_one_clear_line() {
    let speech = pcm16(&procedural_speech(1.0, Voice::new(140.0, Style::Neutral), 3));
    let err = |o: &std::process::Output| String::from_utf8_lossy(&o.stderr).trim().to_string();
    // A rate no microphone has.
    let o = stream_stdin(&["--rate", "4000"], &speech);
    assert_eq!(o.status.code(), Some(1));
    assert!(err(&o).contains("sample rate of 4000 Hz is not supported"), "{}", err(&o));
    assert_eq!(err(&o).lines().count(), 1);
    // A WAV stream that is not PCM (format tag 0x11, IMA ADPCM).
    let mut adpcm = wav_header(0x11, 1, 16_000, 4);
    adpcm.extend(&speech);
    let o = stream_stdin(&[], &adpcm);
    assert_eq!(o.status.code(), Some(1));
    assert!(err(&o).contains("format tag 0x0011") && err(&o).contains("not PCM"), "{}", err(&o));
    assert_eq!(err(&o).lines().count(), 1);
    // Nothing at all.
    let o = stream_stdin(&[], &[]);
    assert_eq!(o.status.code(), Some(1));
    assert!(err(&o).contains("no speech arrived"), "{}", err(&o));
    // A 48 kHz stereo WAV stream of unknown length is read to its end, at its own rate.
    let stereo: Vec<u8> = procedural_speech(1.5, Voice::new(140.0, Style::Neutral), 4)
        .iter()
        .flat_map(|s| {
            let v = ((s * 32_000.0) as i16).to_le_bytes();
            [v, v, v, v, v, v].concat() // three 16 kHz samples become three 48 kHz frames of two channels
        })
        .collect();
    let mut wav = wav_header(1, 2, 48_000, 16);
    wav.extend(&stereo);
    let dir = tempfile::tempdir().unwrap();
    let bvh = dir.path().join("w.bvh");
    let o = stream_stdin(&["--bvh", bvh.to_str().unwrap()], &wav);
    assert!(o.status.success(), "{}", err(&o));
    let end: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&o.stdout).lines().last().unwrap()).unwrap();
    assert_eq!(end["frames"], 45, "1.5 s at 30 fps");
    assert_eq!(ug_motion::read_bvh(&bvh, &ug_motion::ReadOptions::default()).unwrap().motion.frames(), 45);
}
