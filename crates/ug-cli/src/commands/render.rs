//! `unigesture render`: BVH files drawn as stick figures into a PNG frame, an animated GIF, or an
//! MP4 with the speech muxed in by ffmpeg.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};

use anyhow::Context as _;
use clap::{Args, ValueEnum};
use rayon::prelude::*;
use ug_motion::ops::resample;
use ug_motion::{ReadOptions, read_bvh};

use super::Context;
use crate::render::{Figure, Layout, Renderer, rgba};

/// What `render` writes, from the output's extension unless given.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum RenderFormat {
    /// One frame (see --frame).
    Png,
    /// An animated GIF.
    Gif,
    /// H.264 video with the audio (needs ffmpeg).
    Mp4,
}

#[derive(Debug, Args)]
pub struct RenderArgs {
    /// BVH files; several are drawn side by side in one image (see --grid).
    #[arg(value_name = "IN.bvh", required = true)]
    pub inputs: Vec<PathBuf>,
    /// Output file: .png (one frame), .gif or .mp4.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Speech to mux into an MP4 (ignored for PNG and GIF).
    #[arg(long, value_name = "WAV")]
    pub audio: Option<PathBuf>,
    /// Columns of the grid when several files are given (default: all in one row up to 4).
    #[arg(long, value_name = "COLUMNS")]
    pub grid: Option<usize>,
    /// Output format (default: from the extension of --out).
    #[arg(long, value_enum)]
    pub format: Option<RenderFormat>,
    /// Size of each panel in pixels, WIDTHxHEIGHT.
    #[arg(long, default_value = "480x480", value_name = "WxH")]
    pub size: String,
    /// Frames per second of GIF and MP4 output (motion is sampled at this rate).
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// The frame a PNG shows (default 0).
    #[arg(long, default_value_t = 0)]
    pub frame: usize,
    /// Camera heading in degrees around the vertical axis (0 looks at a character facing +z
    /// from the front).
    #[arg(long, default_value_t = 20.0, allow_hyphen_values = true)]
    pub yaw: f64,
    /// A title above each panel (default: the file name).
    #[arg(long, value_name = "TEXT")]
    pub label: Vec<String>,
    /// Draw no titles.
    #[arg(long)]
    pub no_labels: bool,
}

/// The ffmpeg program: `UNIGESTURE_FFMPEG`, else `ffmpeg` on the PATH.
pub fn ffmpeg_program() -> anyhow::Result<PathBuf> {
    if let Some(p) = std::env::var_os("UNIGESTURE_FFMPEG") {
        let p = PathBuf::from(p);
        anyhow::ensure!(p.is_file(), "UNIGESTURE_FFMPEG={} is not a file", p.display());
        return Ok(p);
    }
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path).map(|d| d.join("ffmpeg")).find(|p| p.is_file()).context(
        "MP4 output needs ffmpeg, which is not on the PATH: install it (Debian/Ubuntu: apt-get install ffmpeg) \
         or set UNIGESTURE_FFMPEG, or write .gif or .png instead",
    )
}

fn parse_size(s: &str) -> anyhow::Result<(u32, u32)> {
    let parse = || -> Option<(u32, u32)> {
        let (w, h) = s.split_once(['x', 'X'])?;
        Some((w.trim().parse().ok()?, h.trim().parse().ok()?))
    };
    let (w, h) = parse().with_context(|| format!("--size {s}: expected WIDTHxHEIGHT, e.g. 480x480"))?;
    anyhow::ensure!((64..=4096).contains(&w) && (64..=4096).contains(&h), "--size {s}: each side must be 64–4096 px");
    // Even sides, as H.264 in yuv420p needs.
    Ok((w & !1, h & !1))
}

fn format_of(args: &RenderArgs) -> anyhow::Result<RenderFormat> {
    if let Some(f) = args.format {
        return Ok(f);
    }
    let ext = args.out.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("png") => Ok(RenderFormat::Png),
        Some("gif") => Ok(RenderFormat::Gif),
        Some("mp4") => Ok(RenderFormat::Mp4),
        _ => anyhow::bail!("--out {}: name a .png, .gif or .mp4 file (or pass --format)", args.out.display()),
    }
}

pub fn run(args: &RenderArgs, ctx: &Context) -> anyhow::Result<ExitCode> {
    let format = format_of(args)?;
    let panel = parse_size(&args.size)?;
    anyhow::ensure!(args.fps.is_finite() && args.fps > 0.0 && args.fps <= 120.0, "--fps must be in (0, 120]");
    anyhow::ensure!(
        args.label.is_empty() || args.label.len() == args.inputs.len(),
        "--label was given {} times for {} files",
        args.label.len(),
        args.inputs.len()
    );
    // Checked before any drawing, so a missing ffmpeg or WAV fails at once.
    let ffmpeg = if format == RenderFormat::Mp4 { Some(ffmpeg_program()?) } else { None };
    if let Some(audio) = &args.audio {
        ug_audio::read_wav(audio)?;
    }
    let fps = match format {
        RenderFormat::Png => 30.0,
        _ => args.fps,
    };
    let mut figures = Vec::new();
    for (i, path) in args.inputs.iter().enumerate() {
        let motion = read_bvh(path, &ReadOptions::default())?.motion;
        let motion = if (motion.fps() - fps).abs() > 1e-6 { resample(&motion, fps)? } else { motion };
        let label = args.label.get(i).cloned().unwrap_or_else(|| file_name(path));
        figures.push(Figure::of_motion(&motion, &label));
    }
    let columns = args.grid.unwrap_or(figures.len().min(4)).max(1);
    let layout = Layout { panel, columns, titles: !args.no_labels, yaw: args.yaw };
    let renderer = Renderer::new(figures, layout);
    let frames = renderer.frames();
    match format {
        RenderFormat::Png => {
            anyhow::ensure!(args.frame < frames, "--frame {}: the motion has {frames} frames", args.frame);
            let png = renderer.draw(args.frame)?.encode_png().map_err(|e| anyhow::anyhow!("PNG encoding: {e}"))?;
            ug_motion::fsutil::write_atomic(&args.out, |w| w.write_all(&png))
                .with_context(|| args.out.display().to_string())?;
        }
        RenderFormat::Gif => write_gif(&renderer, fps, &args.out, ctx)?,
        RenderFormat::Mp4 => {
            let ffmpeg = ffmpeg.context("ffmpeg")?;
            write_mp4(&renderer, fps, args.audio.as_deref(), &ffmpeg, &args.out, ctx)?;
        }
    }
    if !ctx.quiet {
        let (w, h) = renderer.size();
        let what = if format == RenderFormat::Png {
            format!("frame {}", args.frame)
        } else {
            format!("{frames} frames at {fps} fps")
        };
        println!("{}: {w}×{h}, {what}", args.out.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn file_name(path: &Path) -> String {
    path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
}

fn frame_bar(ctx: &Context, frames: usize, what: &str) -> indicatif::ProgressBar {
    let bar = ctx.bar("{msg} [{bar:30}] {pos}/{len} frames, {per_sec}, ETA {eta}");
    bar.set_length(frames as u64);
    bar.set_message(what.to_string());
    bar
}

/// An animated GIF (looping), each frame quantised to its own palette. GIF delays are whole
/// hundredths of a second, so they are rounded cumulatively to keep the average rate exact.
fn write_gif(renderer: &Renderer, fps: f64, out: &Path, ctx: &Context) -> anyhow::Result<()> {
    let (w, h) = renderer.size();
    let (gw, gh) = (u16::try_from(w)?, u16::try_from(h)?);
    let frames = renderer.frames();
    let bar = frame_bar(ctx, frames, "GIF");
    let result = ug_motion::fsutil::write_atomic(out, |file| {
        let mut encoder = gif::Encoder::new(file, gw, gh, &[]).map_err(std::io::Error::other)?;
        encoder.set_repeat(gif::Repeat::Infinite).map_err(std::io::Error::other)?;
        // Frames are drawn and quantised in parallel, a batch at a time, and written in order.
        let batch = 4 * rayon::current_num_threads().max(1);
        for start in (0..frames).step_by(batch) {
            let encoded: Vec<gif::Frame<'static>> = (start..(start + batch).min(frames))
                .into_par_iter()
                .map(|t| {
                    let mut pixels = rgba(&renderer.draw(t).map_err(std::io::Error::other)?);
                    let mut frame = gif::Frame::from_rgba_speed(gw, gh, &mut pixels, 10);
                    let at = |k: usize| (100.0 * k as f64 / fps).round() as i64;
                    frame.delay = (at(t + 1) - at(t)).clamp(1, 65535) as u16;
                    Ok(frame)
                })
                .collect::<std::io::Result<_>>()?;
            for frame in &encoded {
                encoder.write_frame(frame).map_err(std::io::Error::other)?;
                bar.inc(1);
            }
        }
        Ok(())
    });
    bar.finish_and_clear();
    result.with_context(|| out.display().to_string())
}

/// H.264 (yuv420p, CRF 20) through ffmpeg's stdin, with the WAV as AAC, written by ffmpeg to an
/// unnamed file in `out`'s folder (its standard output, which it opens as `/dev/stdout`) that is
/// named `out` when ffmpeg succeeds: a kill at any moment leaves nothing behind.
fn write_mp4(
    renderer: &Renderer,
    fps: f64,
    audio: Option<&Path>,
    ffmpeg: &Path,
    out: &Path,
    ctx: &Context,
) -> anyhow::Result<()> {
    let (w, h) = renderer.size();
    let temp = ug_motion::fsutil::ChildOutput::for_path(out).with_context(|| out.display().to_string())?;
    let (target, stdout) = temp.target()?;
    let mut cmd = Command::new(ffmpeg);
    cmd.args(["-y", "-hide_banner", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgba"]).args([
        "-s",
        &format!("{w}x{h}"),
        "-r",
        &format!("{fps}"),
        "-i",
        "-",
    ]);
    if let Some(a) = audio {
        cmd.arg("-i").arg(a).args(["-map", "0:v", "-map", "1:a", "-c:a", "aac", "-b:a", "160k"]);
    }
    cmd.args(["-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", "20", "-movflags", "+faststart", "-f", "mp4"])
        .arg(&target)
        .stdin(Stdio::piped())
        .stdout(stdout)
        .stderr(Stdio::piped());
    let mut child = cmd.spawn().with_context(|| format!("starting {}", ffmpeg.display()))?;
    let frames = renderer.frames();
    let bar = frame_bar(ctx, frames, "MP4");
    let mut fed = Ok(());
    if let Some(mut stdin) = child.stdin.take() {
        for t in 0..frames {
            let written = renderer.draw(t).and_then(|p| Ok(stdin.write_all(&rgba(&p))?));
            if let Err(e) = written {
                fed = Err(e);
                break;
            }
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    let output = child.wait_with_output()?;
    if !output.status.success() {
        let err = String::from_utf8_lossy(&output.stderr);
        anyhow::bail!("ffmpeg failed ({}): {}", output.status, err.trim());
    }
    fed.context("writing frames to ffmpeg")?;
    temp.persist(out).with_context(|| out.display().to_string())?;
    Ok(())
}
