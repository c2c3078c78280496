//! `unigesture bench`: throughput figures, measured on this machine.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use ug_motion::bvh::{parse_bvh, write_bvh_to};
use ug_motion::{ReadOptions, WriteOptions};

use crate::cli::BenchCommand;

const DEFAULT_BVH: &str = "../shared/data/zeggs/067_Speech_2_x_1_0.bvh";

pub fn run(cmd: BenchCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        BenchCommand::Bvh { file, repeat } => bvh(file, repeat.max(1)),
    }
}

/// Median wall time of `repeat` runs of `f`.
fn median(repeat: usize, mut f: impl FnMut() -> anyhow::Result<()>) -> anyhow::Result<Duration> {
    let mut times = Vec::with_capacity(repeat);
    for _ in 0..repeat {
        let t = Instant::now();
        f()?;
        times.push(t.elapsed());
    }
    times.sort();
    Ok(times[times.len() / 2])
}

fn bvh(file: Option<PathBuf>, repeat: usize) -> anyhow::Result<ExitCode> {
    let path = file.unwrap_or_else(|| PathBuf::from(DEFAULT_BVH));
    let bytes = std::fs::read(&path)
        .with_context(|| format!("{}: cannot read the benchmark file (pass one as an argument)", path.display()))?;
    let text = String::from_utf8_lossy(&bytes).into_owned();
    let options = ReadOptions::default();
    let parsed = parse_bvh(&text, &path, &options)?;
    let m = &parsed.motion;
    let mb = bytes.len() as f64 / 1e6;
    let frames = m.frames() as f64;
    println!(
        "file     {} ({mb:.2} MB, {} joints, {} channels, {} frames)",
        path.display(),
        m.joints(),
        parsed.channel_count(),
        m.frames()
    );
    println!("machine  {} logical cores, {} threads available to rayon", cores(), rayon::current_num_threads());
    println!("timing   median of {repeat} runs, single-threaded");

    let parse = median(repeat, || parse_bvh(&text, Path::new("bench.bvh"), &options).map(drop).map_err(Into::into))?;
    let s = parse.as_secs_f64();
    println!("parse    {:8.2} ms  {:8.1} MB/s  {:10.0} frames/s", s * 1e3, mb / s, frames / s);

    let fk = median(repeat, || {
        std::hint::black_box(m.fk());
        Ok(())
    })?;
    let s = fk.as_secs_f64();
    println!(
        "fk       {:8.2} ms  {:10.0} frames/s  {:6.1} M joint transforms/s",
        s * 1e3,
        frames / s,
        frames * m.joints() as f64 / s / 1e6
    );

    let mut out = Vec::with_capacity(bytes.len());
    let write = median(repeat, || {
        out.clear();
        write_bvh_to(&mut out, m, &WriteOptions::default())?;
        Ok(())
    })?;
    let s = write.as_secs_f64();
    println!("write    {:8.2} ms  {:8.1} MB/s  {:10.0} frames/s", s * 1e3, out.len() as f64 / 1e6 / s, frames / s);
    Ok(ExitCode::SUCCESS)
}

fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}
