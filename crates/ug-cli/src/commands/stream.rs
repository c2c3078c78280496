//! `unigesture stream`: gestures while the speech is still arriving. Speech in as it comes (raw
//! PCM or a WAV stream on stdin, or a file played at real-time pace), motion out frame by frame
//! as JSON lines, and a complete BVH at the end.
//!
//! The JSON lines, each flushed as soon as it is made:
//! - `{"type":"skeleton", "fps", "joints":[{"name","parent","offset"}], "lookahead", "hop", "sampler"}` first;
//! - `{"type":"frame", "frame", "time", "root":[x,y,z], "rotations":[[w,x,y,z],…], "positions":[[x,y,z],…]}`
//!   per 30 fps frame (centimetres, Y up; rotations local to each joint's parent, world
//!   positions by forward kinematics);
//! - `{"type":"end", "frames", "seconds", "windows"}` last.

use std::collections::VecDeque;
use std::io::{Read, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use clap::{Args, ValueEnum};
use serde_json::json;
use ug_audio::live::{LiveReader, SampleFormat, StreamFormat};
use ug_generate::diffusion::GenerateOptions;
use ug_generate::stream::{StreamChunk, StreamConfig, Streamer, default_sampler};
use ug_models::diffusion::Sampler;
use ug_motion::{BvhStream, Skeleton, WriteOptions};

use super::{Context, OutputLayout};

#[derive(Debug, Args)]
pub struct StreamArgs {
    /// Play this WAV file into the stream instead of reading stdin (see --pace).
    #[arg(long, value_name = "WAV")]
    pub audio: Option<PathBuf>,
    /// How --audio is fed: `realtime`, at the speed it would be spoken (for demos and
    /// latency measurements), or `asap`, as fast as the model goes.
    #[arg(long, value_enum, default_value_t = Pace::Realtime, requires = "audio")]
    pub pace: Pace,
    /// What stdin carries: `auto` (a WAV stream when it starts with RIFF, raw PCM otherwise),
    /// `wav` or `raw` (interleaved little-endian samples; see --rate, --channels, --format).
    #[arg(long, value_enum, default_value_t = Input::Auto)]
    pub input: Input,
    /// Sample rate of raw PCM on stdin, in Hz.
    #[arg(long, default_value_t = 16_000)]
    pub rate: u32,
    /// Interleaved channels of raw PCM on stdin (mixed to mono).
    #[arg(long, default_value_t = 1)]
    pub channels: u16,
    /// Sample encoding of raw PCM on stdin.
    #[arg(long, value_enum, default_value_t = RawFormat::S16)]
    pub format: RawFormat,
    /// Where the JSON lines go (default: stdout).
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Also write the whole motion as a BVH file when the speech ends.
    #[arg(long, value_name = "FILE")]
    pub bvh: Option<PathBuf>,
    /// A diffusion run made by `unigesture train diffusion` (default: the embedded demo model).
    #[arg(long, value_name = "RUN")]
    pub run: Option<PathBuf>,
    /// Decode with this retargeting run (one extended by `unigesture add-skeleton`).
    #[arg(long, value_name = "RUN")]
    pub retarget: Option<PathBuf>,
    /// Target skeleton (default: the run's first).
    #[arg(long, value_name = "PROFILE")]
    pub skeleton: Option<String>,
    /// Style: Happy, Sad, Neutral, Old, Angry, Relaxed or Still.
    #[arg(long, default_value = "Neutral")]
    pub style: String,
    /// Seed of the sampling noise.
    #[arg(long, default_value_t = 123456)]
    pub seed: u64,
    /// DDIM steps per window instead of the run's distilled sampler (the default when the run
    /// has one; else DDIM-10). Each window must be made within the hop to keep up.
    #[arg(long, value_name = "N")]
    pub steps: Option<usize>,
    /// Seconds of speech after each pose's instant that the pose may use (0 to 3): the
    /// latency floor. Speech past it is never read.
    #[arg(long, default_value_t = 0.4, value_name = "S")]
    pub lookahead: f64,
    /// Latent frames (133 ms each) committed per window: larger hops need less computation,
    /// and the later poses of a hop see less of the lookahead.
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub hop: usize,
    /// Windows whose predictions of a frame are blended (1: none).
    #[arg(long, default_value_t = 3, value_name = "N")]
    pub crossfade: usize,
    /// Output layout (see `unigesture retarget --help`).
    #[arg(long, value_enum, default_value_t = OutputLayout::Virtual)]
    pub layout: OutputLayout,
    /// Keep the diffusion model's upper body as it is (no gesture units).
    #[arg(long)]
    pub no_vq: bool,
}

/// See [`StreamArgs::pace`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Pace {
    /// The file's own speed.
    Realtime,
    /// As fast as generation goes.
    Asap,
}

/// See [`StreamArgs::input`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Input {
    /// WAV if the stream starts with RIFF, raw PCM otherwise.
    Auto,
    /// A WAV stream.
    Wav,
    /// Raw PCM.
    Raw,
}

/// See [`StreamArgs::format`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum RawFormat {
    /// 16-bit signed integers.
    S16,
    /// 24-bit signed integers.
    S24,
    /// 32-bit signed integers.
    S32,
    /// 32-bit floats.
    F32,
}

/// Where the speech comes from.
enum Source {
    Live(Box<LiveReader<Box<dyn Read>>>),
    File { samples: Vec<f32>, at: usize, realtime: bool, started: Instant },
}

/// Samples a file source gives at a time (20 ms).
const PIECE: usize = 320;

impl Source {
    /// The next samples (16 kHz mono), or `None` at the end.
    fn next(&mut self) -> anyhow::Result<Option<Vec<f32>>> {
        match self {
            Source::Live(r) => Ok(r.read_next()?),
            Source::File { samples, at, realtime, started } => {
                if *at >= samples.len() {
                    return Ok(None);
                }
                let end = (*at + PIECE).min(samples.len());
                if *realtime {
                    // A piece is given once it has been spoken.
                    let due = *started + Duration::from_secs_f64(end as f64 / 16_000.0);
                    if let Some(wait) = due.checked_duration_since(Instant::now()) {
                        std::thread::sleep(wait);
                    }
                }
                let piece = samples[*at..end].to_vec();
                *at = end;
                Ok(Some(piece))
            }
        }
    }
}

/// When each piece of speech arrived: (16 kHz samples received by then, instant).
struct Arrivals {
    marks: VecDeque<(u64, Instant)>,
    latencies: Vec<f64>,
}

impl Arrivals {
    fn new() -> Arrivals {
        Arrivals { marks: VecDeque::new(), latencies: Vec::new() }
    }

    fn record(&mut self, received: u64) {
        self.marks.push_back((received, Instant::now()));
    }

    /// Seconds from the arrival of frame `f`'s instant in the speech to now (negative when the
    /// pose was made before its instant was spoken, from the lookahead of an earlier one).
    fn latency(&mut self, f: usize) -> Option<f64> {
        let sample = (f as f64 / 30.0 * 16_000.0) as u64;
        // Marks before the one that covers `sample` are no longer needed.
        while self.marks.len() > 1 && self.marks[1].0 <= sample {
            self.marks.pop_front();
        }
        let &(_, at) = self.marks.iter().find(|(n, _)| *n > sample)?;
        let l = Instant::now().duration_since(at).as_secs_f64();
        self.latencies.push(l);
        Some(l)
    }
}

/// The first JSON line: the skeleton and the stream's settings.
pub fn skeleton_line(s: &Skeleton, config: &StreamConfig, sampler: Sampler) -> serde_json::Value {
    let joints: Vec<serde_json::Value> = (0..s.len())
        .map(|j| {
            let o = s.joint(j).offset;
            json!({"name": s.name(j), "parent": s.parent(j).map_or(-1, |p| p as i64), "offset": [o.x, o.y, o.z]})
        })
        .collect();
    json!({"type": "skeleton", "fps": 30, "joints": joints, "lookahead": config.lookahead, "hop": config.hop, "sampler": sampler.label()})
}

/// The JSON line of each frame of `chunk`.
pub fn frame_lines(chunk: &StreamChunk) -> Vec<serde_json::Value> {
    let m = &chunk.motion;
    let fk = m.fk();
    let round = |v: f64| (v * 1e4).round() / 1e4;
    (0..m.frames())
        .map(|f| {
            let index = chunk.first_frame + f;
            let root = m.translation(f, 0);
            let rotations: Vec<[f64; 4]> =
                m.frame_rotations(f).iter().map(|q| [round(q.w), round(q.i), round(q.j), round(q.k)]).collect();
            let positions: Vec<[f64; 3]> =
                fk.frame_positions(f).iter().map(|p| [round(p.x), round(p.y), round(p.z)]).collect();
            json!({
                "type": "frame",
                "frame": index,
                "time": round(index as f64 / 30.0),
                "root": [round(root.x), round(root.y), round(root.z)],
                "rotations": rotations,
                "positions": positions,
            })
        })
        .collect()
}

/// The stream settings and sampler of the arguments for `run`.
pub fn settings(
    run: &ug_generate::diffusion::DiffusionRun,
    steps: Option<usize>,
    lookahead: f64,
    hop: usize,
    crossfade: usize,
) -> anyhow::Result<(StreamConfig, Sampler)> {
    let sampler = match steps {
        Some(s) => {
            anyhow::ensure!(s > 0 && 1000 % s == 0, "--steps {s} must divide 1000 (e.g. 4, 5, 10, 20)");
            Sampler::Ddim { steps: s, eta: 0.0 }
        }
        None => default_sampler(run),
    };
    Ok((StreamConfig { lookahead, hop, crossfade, ..StreamConfig::default() }, sampler))
}

pub fn run(args: &StreamArgs, ctx: &Context) -> anyhow::Result<ExitCode> {
    let style = super::diffusion::style(&args.style)?;
    // The input is checked before the model is opened.
    let mut source = match &args.audio {
        Some(path) => Source::File {
            samples: ug_audio::load_16k(path)?,
            at: 0,
            realtime: args.pace == Pace::Realtime,
            started: Instant::now(),
        },
        None => Source::Live(Box::new(open_stdin(args)?)),
    };
    let generator = super::diffusion::open_generator_with(args.run.as_deref(), args.retarget.as_deref())?;
    let run = generator.run();
    let skeleton = match &args.skeleton {
        Some(n) => generator.skeleton(n)?,
        None => 0,
    };
    let (config, sampler) = settings(run, args.steps, args.lookahead, args.hop, args.crossfade)?;
    let options = GenerateOptions {
        skeleton,
        style,
        seed: args.seed,
        sampler,
        use_vq: !args.no_vq,
        ..GenerateOptions::default()
    };
    let mut streamer = Streamer::new(run, options, args.layout.into(), config.clone())?;
    let mut bvh = match &args.bvh {
        Some(p) => Some(BvhStream::new(p, WriteOptions::default())?),
        None => None,
    };
    let mut out: Box<dyn Write> = match &args.out {
        Some(p) => Box::new(std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("{}: cannot create the output", p.display()))?,
        )),
        None => Box::new(std::io::stdout().lock()),
    };
    if let Source::File { started, .. } = &mut source {
        *started = Instant::now();
    }
    let clock = Instant::now();
    let mut arrivals = Arrivals::new();
    let mut first_pose = None;
    let mut header = false;
    let mut emit = |chunks: Vec<StreamChunk>, arrivals: &mut Arrivals, out: &mut dyn Write| -> anyhow::Result<()> {
        for chunk in chunks {
            if !header {
                writeln!(out, "{}", skeleton_line(chunk.motion.skeleton(), &config, sampler))?;
                header = true;
            }
            for (f, line) in frame_lines(&chunk).into_iter().enumerate() {
                writeln!(out, "{line}")?;
                arrivals.latency(chunk.first_frame + f);
            }
            out.flush().context("writing the motion")?;
            first_pose.get_or_insert_with(|| clock.elapsed().as_secs_f64());
            if let Some(b) = &mut bvh {
                b.append(&chunk.motion)?;
            }
        }
        Ok(())
    };
    while let Some(samples) = source.next()? {
        let chunks = streamer.push(&samples)?;
        arrivals.record(streamer.received());
        emit(chunks, &mut arrivals, &mut out)?;
    }
    anyhow::ensure!(streamer.received() > 0, "no speech arrived before the input ended");
    emit(streamer.finish()?, &mut arrivals, &mut out)?;
    let frames = streamer.emitted();
    let seconds = streamer.received() as f64 / 16_000.0;
    writeln!(out, "{}", json!({"type": "end", "frames": frames, "seconds": seconds, "windows": streamer.windows()}))?;
    out.flush().context("writing the motion")?;
    if let (Some(b), Some(path)) = (bvh, &args.bvh) {
        b.finish()?;
        if !ctx.quiet {
            eprintln!("wrote {} ({frames} frames)", path.display());
        }
    }
    if !ctx.quiet {
        let mut l = std::mem::take(&mut arrivals.latencies);
        l.sort_by(f64::total_cmp);
        let q = |p: f64| l.get(((l.len() as f64 - 1.0) * p).round() as usize).map_or(f64::NAN, |v| v * 1e3);
        eprintln!(
            "{seconds:.2} s of speech, {frames} frames in {} windows; latency from a sample's arrival to its pose p50 {:.0} ms, p95 {:.0} ms, max {:.0} ms (lookahead {:.0} ms); first pose after {:.2} s",
            streamer.windows(),
            q(0.5),
            q(0.95),
            q(1.0),
            config.lookahead * 1e3,
            first_pose.unwrap_or(f64::NAN)
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// Stdin as a live speech stream, as --input, --rate, --channels and --format describe it.
fn open_stdin(args: &StreamArgs) -> anyhow::Result<LiveReader<Box<dyn Read>>> {
    let mut stdin = std::io::stdin();
    let what = "stdin";
    let wav = match args.input {
        Input::Wav => true,
        Input::Raw => false,
        Input::Auto => {
            // Peek at the first four bytes, then give them back in front of the rest.
            let mut head = [0u8; 4];
            let mut n = 0;
            while n < 4 {
                match stdin.read(&mut head[n..]).context("reading stdin")? {
                    0 => break,
                    k => n += k,
                }
            }
            let reader: Box<dyn Read> = Box::new(std::io::Cursor::new(head[..n].to_vec()).chain(stdin));
            return Ok(if &head[..n] == b"RIFF" {
                LiveReader::wav(reader, what)?
            } else {
                LiveReader::raw(reader, raw_format(args), what)?
            });
        }
    };
    let reader: Box<dyn Read> = Box::new(stdin);
    Ok(if wav { LiveReader::wav(reader, what)? } else { LiveReader::raw(reader, raw_format(args), what)? })
}

fn raw_format(args: &StreamArgs) -> StreamFormat {
    let format = match args.format {
        RawFormat::S16 => SampleFormat::Int(16),
        RawFormat::S24 => SampleFormat::Int(24),
        RawFormat::S32 => SampleFormat::Int(32),
        RawFormat::F32 => SampleFormat::Float32,
    };
    StreamFormat { rate: args.rate, channels: args.channels, format }
}
