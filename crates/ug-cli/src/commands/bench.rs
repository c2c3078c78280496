//! `unigesture bench`: throughput figures, measured on this machine.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use clap::Subcommand;
use ug_motion::bvh::{parse_bvh, write_bvh_to};
use ug_motion::{ReadOptions, WriteOptions};

use ug_generate::stream::{StreamConfig, Streamer};
use ug_models::diffusion::{Denoiser, Sampler};

use super::eval::QualityArgs;

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// WavLM feature speed (seconds of audio per second) with a WavLM-Large-sized model of
    /// random weights (or --model), on the inference engine (median of 3 after a warm-up) and on
    /// burn (one run), beside the built-in FBANK96 featuriser.
    Wavlm {
        /// Seconds of procedural speech to featurise.
        #[arg(long, default_value_t = 30.0)]
        seconds: f64,
        /// Transformer layers of the random model (WavLM Large has 24).
        #[arg(long, default_value_t = 24)]
        layers: usize,
        /// A real checkpoint to time instead of the random model.
        #[arg(long, value_name = "PATH")]
        model: Option<PathBuf>,
        /// Seconds of speech per chunk, each with --context seconds of the neighbouring speech
        /// on both sides; at least --seconds for one pass over the whole input. Default: as
        /// `prepare` and `generate` run WavLM (20 s).
        #[arg(long, value_name = "SECONDS")]
        chunk: Option<f64>,
        /// Seconds of context on each side of a chunk. Default: as `prepare` and `generate` (4 s).
        #[arg(long, value_name = "SECONDS")]
        context: Option<f64>,
        /// Time the inference engine only, not burn's forward pass.
        #[arg(long)]
        skip_burn: bool,
        /// Print each timed figure as one JSON object per line, `{"figure", "ms", "runs"}` (the
        /// median's milliseconds), in the shape `scripts/time_reference.py` prints the reference's.
        #[arg(long)]
        json: bool,
    },
    /// Foot skating before and after the foot-contact IK, and its speed, on motion the demo model
    /// generates and on real motion capture.
    Ik {
        /// Real BVH files (default: the shared ZEGGS take, when present). Each needs a profile.
        #[arg(long = "bvh", value_name = "BVH")]
        files: Vec<PathBuf>,
        /// Seconds of procedural speech generated per skeleton and style.
        #[arg(long, default_value_t = 20.0)]
        seconds: f64,
    },
    /// The reference's released models: the time `import reference` takes on DIR (laid out as
    /// the download is) and the time to generate speech with the imported run, with DDPM over
    /// 1000 steps as the reference samples and with DDIM-50. `scripts/compat_golden.py` with
    /// PAPER_SIZE=1 writes such a folder with random weights of the released sizes.
    Released {
        /// The folder (see `unigesture import reference --help`).
        dir: PathBuf,
        /// Seconds of procedural speech to generate.
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        /// Time DDIM-50 only.
        #[arg(long)]
        skip_ddpm: bool,
    },
    /// BVH parse, forward-kinematics and write throughput on one file.
    Bvh {
        /// The file to measure (default: ../shared/data/zeggs/067_Speech_2_x_1_0.bvh).
        file: Option<PathBuf>,
        /// Repetitions; the median is reported.
        #[arg(long, default_value_t = 10)]
        repeat: usize,
        /// Print each timed figure as one JSON object per line, `{"figure", "ms", "runs"}` (the
        /// median's milliseconds), in the shape `scripts/time_reference.py` prints the reference's.
        #[arg(long)]
        json: bool,
    },
    /// Audio decoding, resampling, FBANK96 and onset speed, in seconds of audio per second.
    Audio {
        /// A WAV file (default: ../shared/data/zeggs/067_Speech_2_x_1_0.wav, else 60 s of
        /// procedural speech).
        file: Option<PathBuf>,
    },
    /// Retargeting training steps per second (paper and tiny presets) and encode throughput.
    Retarget {
        /// Steps timed per preset.
        #[arg(long, default_value_t = 5)]
        steps: usize,
        /// Windows per skeleton per step for the paper preset (its default is 256).
        #[arg(long, default_value_t = 32)]
        batch: usize,
    },
    /// Training speed of the paper presets (retargeting and diffusion, batch 256) on --device,
    /// or data-parallel on --devices: seconds and steps per second after one warm-up step.
    Train {
        /// Steps timed per stage.
        #[arg(long, default_value_t = 3)]
        steps: usize,
        /// Windows per step (retargeting: per skeleton).
        #[arg(long, default_value_t = 256)]
        batch: usize,
        /// Devices to train on data-parallel, e.g. `gpu:0,gpu:1` (default: --device's).
        #[arg(long, value_name = "LIST")]
        devices: Option<String>,
    },
    /// Denoiser step time (the reference's sizes: 256 wide, 8 layers, 4 heads, 1024-d audio) on
    /// burn and on the inference engine, and the time to generate 60 s of speech per sampler
    /// (paper preset, inference engine unless UNIGESTURE_ENGINE=burn).
    Diffusion {
        /// Seconds of speech to generate.
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        /// Skip DDPM-1000 (slow on a CPU).
        #[arg(long)]
        skip_ddpm: bool,
        /// Windows per timed training step (forward, Huber loss, backward, AdamW) at the
        /// reference's sizes; 0 skips it.
        #[arg(long, default_value_t = 64)]
        train_batch: usize,
        /// Print each timed figure as one JSON object per line, `{"figure", "ms", "runs"}` (the
        /// median's milliseconds), in the shape `scripts/time_reference.py` prints the reference's.
        #[arg(long)]
        json: bool,
    },
    /// The paper's Table 1-4 rows that can be computed: each skeleton's test split generated by
    /// the given runs and scored against its mocap, beside the ground truth against itself.
    Quality(Box<QualityArgs>),
    /// Time of every metric for minutes of motion.
    Metrics {
        /// Minutes of motion (30 fps).
        #[arg(long, default_value_t = 10.0)]
        minutes: f64,
        /// Joints (33: the ZEGGS output layout).
        #[arg(long, default_value_t = 33)]
        joints: usize,
    },
    /// Streaming generation (`unigesture stream`) at real-time pace, for the embedded model and
    /// the `paper` preset's denoiser (random weights, on the embedded model's retargeting
    /// network; DDIM-4, the cost of a 4-step distilled sampler): latency from a speech sample's
    /// arrival to the pose of its instant (p50, p95, max), the time to the first pose, and a
    /// sustained run reporting how far generation lags the speech at its start and end and the
    /// peak memory.
    Stream {
        /// Seconds of procedural speech for the latency figures.
        #[arg(long, default_value_t = 20.0)]
        seconds: f64,
        /// Minutes of the sustained run of the paper preset (0 skips it).
        #[arg(long, default_value_t = 10.0)]
        minutes: f64,
        /// Seconds of lookahead.
        #[arg(long, default_value_t = 0.4)]
        lookahead: f64,
        /// Latent frames per window.
        #[arg(long, default_value_t = 1)]
        hop: usize,
        /// Measure the embedded model only.
        #[arg(long)]
        skip_paper: bool,
    },
    /// Matrix products on the inference engines' GEMM (`ug_models::kernels::matmul`, the
    /// `gemm` crate with its kernels chosen for this CPU at run time): GFLOP/s on one thread and
    /// on all, at the shapes of a `paper` denoiser step (batch 1 and 8), of WavLM Large on 10 s
    /// of speech, and of a large square product — the ceiling the engines work under here.
    Gemm {
        /// Seconds to time each shape for.
        #[arg(long, default_value_t = 0.5)]
        seconds: f64,
    },
    /// Adding a skeleton (`unigesture add-skeleton`) to the embedded demo model's retargeting run:
    /// the wall time for `--minutes` of unpaired synthetic motion of the profile (all seven
    /// styles, `synth --all-styles`), and the retargeting error it reaches from and to the
    /// trained skeletons on new paired takes, beside the error between the trained skeletons
    /// and the classical name-mapping baseline.
    AddSkeleton {
        /// The skeleton to add (a profile name or .toml path with a `[rest]`).
        #[arg(long, default_value = "assets/profiles/mixamo22.toml")]
        profile: String,
        /// Minutes of its motion to train on.
        #[arg(long, default_value_t = 5.0)]
        minutes: f64,
        /// Training steps.
        #[arg(long, default_value_t = 1000)]
        steps: usize,
    },
    /// `prepare` throughput on a synthetic corpus, first from scratch, then from its cache.
    Prepare {
        /// Minutes per profile (zeggs and trinity).
        #[arg(long, default_value_t = 2.0)]
        minutes: f64,
    },
}

const DEFAULT_BVH: &str = "../shared/data/zeggs/067_Speech_2_x_1_0.bvh";

pub fn run(cmd: BenchCommand, ctx: &super::Context) -> anyhow::Result<ExitCode> {
    match cmd {
        BenchCommand::Ik { files, seconds } => ik(files, seconds, ctx),
        BenchCommand::Wavlm { seconds, layers, model, chunk, context, skip_burn, json } => {
            wavlm(seconds, layers, model, Chunking { chunk, context, skip_burn }, Out { json })
        }
        BenchCommand::Bvh { file, repeat, json } => bvh(file, repeat.max(1), Out { json }),
        BenchCommand::Released { dir, seconds, skip_ddpm } => released(&dir, seconds, skip_ddpm),
        BenchCommand::Audio { file } => audio(file),
        BenchCommand::Prepare { minutes } => prepare(minutes, ctx),
        BenchCommand::AddSkeleton { profile, minutes, steps } => add_skeleton(&profile, minutes, steps, ctx),
        BenchCommand::Gemm { seconds } => gemm_rates(seconds),
        BenchCommand::Retarget { steps, batch } => retarget(steps, batch, ctx),
        BenchCommand::Train { steps, batch, devices } => train_speed(steps, batch, devices.as_deref(), ctx),
        BenchCommand::Diffusion { seconds, skip_ddpm, train_batch, json } => {
            diffusion(seconds, skip_ddpm, train_batch, Out { json })
        }
        BenchCommand::Quality(args) => super::eval::quality(&args, ctx),
        BenchCommand::Metrics { minutes, joints } => super::eval::bench_metrics(minutes, joints),
        BenchCommand::Stream { seconds, minutes, lookahead, hop, skip_paper } => {
            stream(seconds, minutes, StreamConfig { lookahead, hop, ..StreamConfig::default() }, skip_paper)
        }
    }
}

/// Where figures go: human lines, or with `--json` one `{"figure", "ms", "runs"}` object per
/// timed figure (and nothing else on stdout).
#[derive(Clone, Copy)]
struct Out {
    json: bool,
}

impl Out {
    /// A line of context (not printed with `--json`).
    fn say(self, line: impl std::fmt::Display) {
        if !self.json {
            println!("{line}");
        }
    }

    /// A timed figure: `line` for people, or the JSON object.
    fn figure(self, figure: &str, ms: f64, runs: usize, line: impl std::fmt::Display) {
        if self.json {
            println!("{}", serde_json::json!({ "figure": figure, "ms": (ms * 1e3).round() / 1e3, "runs": runs }));
        } else {
            println!("{line}");
        }
    }
}

const DEFAULT_WAV: &str = "../shared/data/zeggs/067_Speech_2_x_1_0.wav";

fn released(dir: &Path, seconds: f64, skip_ddpm: bool) -> anyhow::Result<ExitCode> {
    use ug_generate::import::{ImportOptions, import_reference};
    use ug_models::diffusion::Sampler;
    let tmp = tempfile::tempdir()?;
    let run = tmp.path().join("released");
    let options = ImportOptions { dir: dir.to_path_buf(), out: run.clone(), heads: 4, diffusion: None, wavlm: None };
    let t = Instant::now();
    let report = import_reference(&options)?;
    let import = t.elapsed().as_secs_f64();
    let [d, v, r] = report.parameters;
    println!(
        "machine  {} logical cores, {} rayon threads\nimport   {import:.1} s (denoiser {d} parameters, VQ-VAE {v}, retargeting {r})",
        cores(),
        rayon::current_num_threads()
    );
    let t = Instant::now();
    let generator = ug_generate::Generator::open(&run)?;
    let wavlm =
        ug_generate::features::WavLmFeatures::open(&dir.join(ug_generate::import::WAVLM_FILE), None, Some(false))?;
    let wavlm = ug_generate::diffusion::WindowWavlm(std::sync::Arc::new(wavlm));
    println!("open     {:.1} s (the run and WavLM)", t.elapsed().as_secs_f64());
    let voice = ug_data::synth::speech::Voice::new(180.0, ug_data::Style::Neutral);
    let speech = ug_generate::Speech { samples: ug_data::synth::speech::procedural_speech(seconds, voice, 5) };
    let mut samplers = Vec::new();
    if !skip_ddpm {
        samplers.push(("DDPM-1000", Sampler::Ddpm));
    }
    samplers.push(("DDIM-50", Sampler::Ddim { steps: 50, eta: 0.0 }));
    for (name, sampler) in samplers {
        let mut request = ug_generate::Request::new(0);
        request.options.sampler = sampler;
        request.options.window_wavlm = Some(wavlm.clone());
        let t = Instant::now();
        let out = generator.generate(&speech, &request, &|_, _| {})?;
        let s = t.elapsed().as_secs_f64();
        println!(
            "generate {name:<9} {seconds:.0} s of speech → {} frames in {s:.1} s (real-time factor {:.2})",
            out.generated.frames,
            s / seconds
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn seconds_of(f: impl FnOnce()) -> f64 {
    let t = Instant::now();
    f();
    t.elapsed().as_secs_f64()
}

fn audio(file: Option<PathBuf>) -> anyhow::Result<ExitCode> {
    use ug_audio::{Fbank96, onset, resample};
    let path = file.unwrap_or_else(|| PathBuf::from(DEFAULT_WAV));
    let (label, samples) = if path.is_file() {
        let t = Instant::now();
        let audio = ug_audio::read_wav(&path)?;
        let decode = t.elapsed().as_secs_f64();
        let label =
            format!("{} ({}, {} Hz, {:.1} s)", path.display(), audio.encoding, audio.sample_rate, audio.duration());
        println!("decode   {:8.1} ms  {:10.0} s of audio per second", decode * 1e3, audio.duration() / decode);
        (label, ug_audio::to_16k(&audio)?)
    } else {
        let voice = ug_data::synth::speech::Voice::new(200.0, ug_data::Style::Neutral);
        (
            "60 s of procedural speech (no file given or found)".to_string(),
            ug_data::synth::speech::procedural_speech(60.0, voice, 1),
        )
    };
    let seconds = samples.len() as f64 / 16_000.0;
    println!("audio    {label}");
    println!("machine  {} logical cores, single-threaded timings", cores());
    let fbank = Fbank96::new();
    let t = seconds_of(|| drop(std::hint::black_box(fbank.compute(&samples))));
    println!("fbank96  {:8.1} ms  {:10.0} s of audio per second", t * 1e3, seconds / t);
    let t = seconds_of(|| drop(std::hint::black_box(onset::onset_times(&samples, 16_000.0))));
    println!("onsets   {:8.1} ms  {:10.0} s of audio per second", t * 1e3, seconds / t);
    let up: Vec<f32> = resample(&samples, 16_000, 48_000)?;
    let t = seconds_of(|| drop(std::hint::black_box(resample(&up, 48_000, 16_000))));
    println!("48k→16k  {:8.1} ms  {:10.0} s of audio per second", t * 1e3, seconds / t);
    Ok(ExitCode::SUCCESS)
}

fn prepare(minutes: f64, ctx: &super::Context) -> anyhow::Result<ExitCode> {
    use ug_data::prepare::{PrepareOptions, Silent, UnknownStyle};
    use ug_data::synth::{SpeechSource, SynthOptions, synth_corpus};
    let dir = tempfile::tempdir()?;
    let profiles = vec![ctx.profiles.resolve("zeggs")?, ctx.profiles.resolve("trinity")?];
    let synth = SynthOptions {
        profiles: profiles.clone(),
        minutes,
        out: dir.path().join("synth"),
        seed: 7,
        speech: SpeechSource::Procedural,
        take_seconds: (20.0, 40.0),
        paired: false,
        all_styles: false,
    };
    let t = Instant::now();
    synth_corpus(&synth, &Silent)?;
    let synth_s = t.elapsed().as_secs_f64();
    println!("machine  {} logical cores, {} rayon threads", cores(), rayon::current_num_threads());
    println!("synth    {:.1} min per profile × 2 in {synth_s:.2} s", minutes);
    let options = PrepareOptions {
        sources: profiles.iter().map(|p| (p.clone(), synth.out.join(&p.name))).collect(),
        out: dir.path().join("corpus"),
        unknown_style: UnknownStyle::Skip,
        unification: Default::default(),
        part_seconds: ug_data::prepare::PART_SECONDS,
    };
    for pass in ["cold", "cached"] {
        let report = ug_data::prepare(&options, &Silent)?;
        let data_s: f64 = report.index.takes.iter().map(|t| t.duration_s).sum();
        println!(
            "prepare  {pass:<6} {:3} takes, {:6.1} s of data in {:6.2} s: {:7.1} s of data per second",
            report.index.takes.len(),
            data_s,
            report.seconds,
            data_s / report.seconds
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// `bench add-skeleton`: see [`BenchCommand::AddSkeleton`].
fn add_skeleton(profile: &str, minutes: f64, steps: usize, ctx: &super::Context) -> anyhow::Result<ExitCode> {
    use ug_data::prepare::{PrepareOptions, Silent, UnknownStyle};
    use ug_data::synth::{SpeechSource, SynthOptions, synth_corpus};
    use ug_train::retarget::add::{AddSkeletonConfig, add_skeleton};
    anyhow::ensure!(minutes > 0.0 && steps > 0, "--minutes and --steps must be positive");
    let new = ctx.profiles.resolve(profile)?;
    anyhow::ensure!(new.rest.is_some(), "the profile '{}' has no [rest] skeleton to make motion for", new.name);
    let (demo_dir, _) = ug_generate::demo::unpack()?;
    let base = demo_dir.path().join("retarget");
    let dir = tempfile::tempdir()?;
    let synth = |profiles: Vec<ug_motion::Profile>, minutes: f64, seed: u64, paired: bool, out: &Path| {
        let options = SynthOptions {
            profiles,
            minutes,
            out: out.to_path_buf(),
            seed,
            speech: SpeechSource::Procedural,
            take_seconds: (8.0, 12.0),
            paired,
            // Training takes of every style, as the trained skeletons' corpora hold, for a
            // test of every style.
            all_styles: true,
        };
        synth_corpus(&options, &Silent)
    };
    synth(vec![new.clone()], minutes, 41, false, &dir.path().join("train"))?;
    let old = [ctx.profiles.resolve("zeggs")?, ctx.profiles.resolve("trinity")?];
    let all: Vec<ug_motion::Profile> = old.iter().cloned().chain([new.clone()]).collect();
    synth(all.clone(), 1.0, 42, true, &dir.path().join("test"))?;
    let corpus = dir.path().join("corpus");
    ug_data::prepare(
        &PrepareOptions {
            sources: all.iter().map(|p| (p.clone(), dir.path().join("test").join(&p.name))).collect(),
            out: corpus.clone(),
            unknown_style: UnknownStyle::Skip,
            unification: Default::default(),
            part_seconds: ug_data::prepare::PART_SECONDS,
        },
        &Silent,
    )?;
    let mut config = AddSkeletonConfig::new(&base, &dir.path().join("train").join(&new.name));
    config.steps = steps;
    config.checkpoint_every = steps;
    let out = dir.path().join("run");
    let bar = super::StepBar(ctx.training_bar());
    let t = Instant::now();
    let report = add_skeleton(&out, &new, &config, false, &bar);
    bar.0.finish_and_clear();
    let report = report?;
    let seconds = t.elapsed().as_secs_f64();
    println!("machine  {} logical cores, {} rayon threads", cores(), rayon::current_num_threads());
    println!(
        "add-skeleton  '{}' ({} joints) to the demo model's retargeting run: {} takes, {:.1} min of motion, {steps} steps in {seconds:.1} s ({:.2} steps/s)",
        new.name,
        new.joints.len(),
        report.takes,
        report.minutes,
        steps as f64 / seconds
    );
    let run = ug_generate::retarget::RetargetRun::open(&out)?;
    let eval = ug_train::retarget::eval::evaluate(&run, &ug_data::Corpus::open(&corpus)?, None)?;
    println!("retargeting error on new paired takes (RMS joint position, % of the target's height):");
    for r in eval.rows.iter().filter(|r| r.kind == "cross" || r.kind == "reconstruction") {
        let classical = r.classical.map_or_else(|| "—".to_string(), |c| format!("{c:.2}%"));
        println!(
            "  {:<14} {:>9} → {:<9} network {:6.2}%   name mapping {classical}",
            r.kind, r.source, r.target, r.network
        );
    }
    drop(demo_dir);
    Ok(ExitCode::SUCCESS)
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

fn bvh(file: Option<PathBuf>, repeat: usize, out_: Out) -> anyhow::Result<ExitCode> {
    let path = file.unwrap_or_else(|| PathBuf::from(DEFAULT_BVH));
    let bytes = std::fs::read(&path)
        .with_context(|| format!("{}: cannot read the benchmark file (pass one as an argument)", path.display()))?;
    let text = String::from_utf8_lossy(&bytes).into_owned();
    let options = ReadOptions::default();
    let parsed = parse_bvh(&text, &path, &options)?;
    let m = &parsed.motion;
    let mb = bytes.len() as f64 / 1e6;
    let frames = m.frames() as f64;
    let name = path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned());
    out_.say(format!(
        "file     {} ({mb:.2} MB, {} joints, {} channels, {} frames)",
        path.display(),
        m.joints(),
        parsed.channel_count(),
        m.frames()
    ));
    out_.say(format!(
        "machine  {} logical cores, {} threads available to rayon",
        cores(),
        rayon::current_num_threads()
    ));
    out_.say(format!("timing   median of {repeat} runs (parse and write use every rayon thread; --threads 1 for one)"));

    let parse = median(repeat, || parse_bvh(&text, Path::new("bench.bvh"), &options).map(drop).map_err(Into::into))?;
    let s = parse.as_secs_f64();
    out_.figure(
        &format!("BVH parse, {name}"),
        s * 1e3,
        repeat,
        format!("parse    {:8.2} ms  {:8.1} MB/s  {:10.0} frames/s", s * 1e3, mb / s, frames / s),
    );

    let fk = median(repeat, || {
        std::hint::black_box(m.fk());
        Ok(())
    })?;
    let s = fk.as_secs_f64();
    out_.figure(
        &format!("forward kinematics, {name}"),
        s * 1e3,
        repeat,
        format!(
            "fk       {:8.2} ms  {:10.0} frames/s  {:6.1} M joint transforms/s",
            s * 1e3,
            frames / s,
            frames * m.joints() as f64 / s / 1e6
        ),
    );

    let mut out = Vec::with_capacity(bytes.len());
    let write = median(repeat, || {
        out.clear();
        write_bvh_to(&mut out, m, &WriteOptions::default())?;
        Ok(())
    })?;
    let s = write.as_secs_f64();
    out_.figure(
        &format!("BVH write, {name}"),
        s * 1e3,
        repeat,
        format!("write    {:8.2} ms  {:8.1} MB/s  {:10.0} frames/s", s * 1e3, out.len() as f64 / 1e6 / s, frames / s),
    );
    Ok(ExitCode::SUCCESS)
}

fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

struct NoProgress;

impl ug_train::retarget::TrainProgress for NoProgress {
    fn start(&self, _: usize, _: usize) {}
    fn step(&self, _: usize, _: &ug_train::retarget::Losses) {}
    fn checkpoint(&self, _: usize, _: &Path) {}
}

/// A corpus of `minutes` of synthetic speech and motion per skeleton (zeggs, trinity) in `dir`.
fn synthetic_corpus(dir: &Path, minutes: f64, ctx: &super::Context) -> anyhow::Result<PathBuf> {
    use ug_data::prepare::{PrepareOptions, Silent, UnknownStyle};
    use ug_data::synth::{SpeechSource, SynthOptions, synth_corpus};
    let profiles = vec![ctx.profiles.resolve("zeggs")?, ctx.profiles.resolve("trinity")?];
    let synth = SynthOptions {
        profiles: profiles.clone(),
        minutes,
        out: dir.join("synth"),
        seed: 3,
        speech: SpeechSource::Procedural,
        take_seconds: (20.0, 30.0),
        paired: false,
        all_styles: false,
    };
    synth_corpus(&synth, &Silent)?;
    let corpus = dir.join("corpus");
    let sources = profiles.iter().map(|p| (p.clone(), synth.out.join(&p.name))).collect();
    ug_data::prepare(
        &PrepareOptions {
            sources,
            out: corpus.clone(),
            unknown_style: UnknownStyle::Skip,
            unification: Default::default(),
            part_seconds: ug_data::prepare::PART_SECONDS,
        },
        &Silent,
    )?;
    Ok(corpus)
}

/// Training steps per second of the paper presets, retargeting then diffusion (on latents of
/// the paper-size retargeting network, untrained: the arithmetic is a trained one's), on the
/// given devices (data-parallel when more than one).
fn train_speed(steps: usize, batch: usize, devices: Option<&str>, ctx: &super::Context) -> anyhow::Result<ExitCode> {
    use ug_generate::retarget::RetargetRun;
    use ug_train::diffusion::{DiffusionTrainConfig, train_diffusion_on};
    use ug_train::retarget::{RetargetTrainConfig, encode::encode_corpus, train_retarget_on};
    anyhow::ensure!(steps > 0 && batch > 0, "--steps and --batch must be at least 1");
    let devices_list = super::training_devices(devices)?;
    let names = devices.map_or_else(|| ug_models::device::chosen().to_string(), str::to_string);
    let dir = tempfile::tempdir()?;
    let corpus = synthetic_corpus(dir.path(), 2.0, ctx)?;
    println!(
        "machine  {} logical cores, {} rayon threads; devices {names}; corpus: 2 min synthetic speech per skeleton",
        cores(),
        rayon::current_num_threads()
    );
    let mut config =
        RetargetTrainConfig::preset("paper", &corpus.display().to_string()).ok_or_else(|| anyhow::anyhow!("preset"))?;
    (config.batch_size, config.checkpoint_every, config.steps) = (batch, 1_000_000, 1);
    let run = dir.path().join("retarget");
    // One warm-up step, then the timed ones.
    train_retarget_on(&run, &config, false, &NoProgress, &devices_list)?;
    let more = RetargetTrainConfig { steps: 1 + steps, ..config.clone() };
    let r = train_retarget_on(&run, &more, true, &NoProgress, &devices_list)?;
    let seconds = r.seconds / r.steps_run as f64;
    println!(
        "retarget paper batch {batch:>3} × 2 skeletons, 64 frames: {seconds:7.3} s/step, {:7.3} steps/s",
        1.0 / seconds
    );
    let latents = dir.path().join("latents");
    let loaded = RetargetRun::open(&run)?;
    let index = encode_corpus(&loaded, &run, &ug_data::Corpus::open(&corpus)?, &latents, &[], &|_| {})?;
    let mut config =
        DiffusionTrainConfig::preset("paper", 3 * index.channels + 27, 96).ok_or_else(|| anyhow::anyhow!("preset"))?;
    config.latents = latents.display().to_string();
    (config.corpus, config.retarget_run) = (index.corpus.clone(), index.run.clone());
    (config.batch_size, config.checkpoint_every, config.steps) = (batch, 1_000_000, 1);
    let run = dir.path().join("diffusion");
    let silent = ug_train::run::Silent;
    train_diffusion_on(&run, &config, false, &silent, &devices_list)?;
    let more = DiffusionTrainConfig { steps: 1 + steps, ..config.clone() };
    let r = train_diffusion_on(&run, &more, true, &silent, &devices_list)?;
    let seconds = r.seconds / r.steps_run as f64;
    println!(
        "diffusion paper batch {batch:>3}, {} frames, {}-d target: {seconds:7.3} s/step, {:7.3} steps/s",
        config.model.window,
        config.model.x_dim,
        1.0 / seconds
    );
    Ok(ExitCode::SUCCESS)
}

fn retarget(steps: usize, batch: usize, ctx: &super::Context) -> anyhow::Result<ExitCode> {
    use ug_generate::retarget::RetargetRun;
    use ug_train::retarget::{RetargetTrainConfig, train_retarget};
    let dir = tempfile::tempdir()?;
    let corpus = synthetic_corpus(dir.path(), 1.0, ctx)?;
    println!(
        "machine  {} logical cores, {} rayon threads; corpus: 1 min synthetic speech per skeleton (zeggs, trinity)",
        cores(),
        rayon::current_num_threads()
    );
    for (preset, b) in [("tiny", 8), ("paper", batch)] {
        let mut config = RetargetTrainConfig::preset(preset, &corpus.display().to_string())
            .ok_or_else(|| anyhow::anyhow!("preset"))?;
        config.batch_size = b;
        config.checkpoint_every = 1_000_000;
        // One warm-up step, then the timed ones.
        config.steps = 1;
        let run = dir.path().join(format!("run_{preset}"));
        train_retarget(&run, &config, false, &NoProgress)?;
        config.steps = 1 + steps;
        let report = train_retarget(&run, &config, true, &NoProgress)?;
        println!(
            "train    {preset:<5} batch {b:>3} × 2 skeletons, 64 frames: {:6.3} s/step, {:6.2} steps/s",
            report.seconds / report.steps_run as f64,
            report.steps_run as f64 / report.seconds
        );
        let loaded = RetargetRun::open(&run)?;
        let corpus = ug_data::Corpus::open(&corpus)?;
        let take =
            corpus.index.takes.iter().find(|t| t.skeleton == "zeggs").ok_or_else(|| anyhow::anyhow!("no take"))?;
        let data = corpus.load_take(take)?;
        let frames = data.frames() / 4 * 4;
        let motion = &data.motion[..frames * data.channels];
        let k = loaded.skeleton_index("zeggs").unwrap_or(0);
        let t = seconds_of(|| drop(std::hint::black_box(loaded.encode(k, motion))));
        println!("encode   {preset:<5} {frames} frames in {:7.2} ms: {:9.0} frames/s", t * 1e3, frames as f64 / t);
    }
    Ok(ExitCode::SUCCESS)
}

/// Denoiser step time at batch 1 and 8, and the time to generate `seconds` of speech per sampler,
/// with the `paper` preset (random weights: the arithmetic is the same as a trained model's).
/// Times one denoiser call at batch 1 and 8.
fn time_denoiser(
    model: &ug_models::diffusion::Denoiser,
    c: &ug_models::diffusion::DenoiserConfig,
    out: Out,
) -> anyhow::Result<()> {
    use burn::tensor::Tensor;
    use ug_models::burn;
    const RUNS: usize = 31;
    let device = ug_models::default_device();
    for b in [1usize, 8] {
        let audio = Tensor::<3>::zeros([b, c.window, c.audio_dim], &device);
        let style = Tensor::<2>::zeros([b, 7], &device);
        let seed = Tensor::<3>::zeros([b, c.x_dim, c.seed_frames], &device);
        let cond = model.condition(audio, style, seed, Tensor::ones([b], &device), Tensor::ones([b], &device));
        let x = Tensor::<3>::ones([b, c.x_dim, c.window], &device);
        let steps = vec![500; b];
        let step = median(RUNS, || {
            let y = model.forward(x.clone(), &steps, &cond);
            std::hint::black_box(y.into_data());
            Ok(())
        })?;
        let engine = model.engine(c);
        let (ec, xv) = (engine.condition(&cond), vec![1.0f32; b * c.x_dim * c.window]);
        let fast = median(RUNS, || {
            std::hint::black_box(engine.forward(&xv, &steps, &ec));
            Ok(())
        })?;
        for (name, t, suffix) in [("burn", step, " (burn)"), ("engine", fast, "")] {
            let ms = t.as_secs_f64() * 1e3;
            out.figure(
                &format!("denoiser step, paper size, batch {b}{suffix}"),
                ms,
                RUNS,
                format!(
                    "step     batch {b} {name:<6}: {ms:8.2} ms per denoiser call ({:.2} ms per window)",
                    ms / b as f64
                ),
            );
        }
    }
    Ok(())
}

fn diffusion(seconds: f64, skip_ddpm: bool, train_batch: usize, out: Out) -> anyhow::Result<ExitCode> {
    use burn::tensor::{Tensor, TensorData};
    use rand::SeedableRng;
    use ug_generate::diffusion::window_start_sample;
    use ug_generate::features::window_features;
    use ug_models::burn;
    use ug_models::diffusion::{CosineSchedule, Denoiser, DenoiserConfig, Network, Sampler, sample_traced_on};

    let device = ug_models::default_device();
    // The step at the reference's sizes (its released network: 4 heads, WavLM-Large audio).
    let reference = DenoiserConfig::compat(363, 1024);
    let model = Denoiser::new(&reference, &device)?;
    out.say(format!(
        "machine  {} logical cores, {} rayon threads; denoiser at the reference's sizes ({} parameters, window {} latent frames)",
        cores(),
        rayon::current_num_threads(),
        burn::module::Module::num_params(&model),
        reference.window
    ));
    time_denoiser(&model, &reference, out)?;
    if train_batch > 0 {
        const RUNS: usize = 5;
        let mut times = ug_train::diffusion::time_training_steps(&reference, train_batch, RUNS)?;
        times.sort_by(f64::total_cmp);
        let ms = times[times.len() / 2] * 1e3;
        out.figure(
            &format!("training step, paper size, batch {train_batch} (forward, Huber, backward, AdamW)"),
            ms,
            RUNS,
            format!("train    batch {train_batch}: {ms:8.0} ms per step (forward, Huber loss on x0, backward, AdamW; median of {RUNS})"),
        );
    }
    let c = DenoiserConfig::paper(363, 96);
    let model = Denoiser::new(&c, &device)?;
    let engine = ug_models::engine_wanted().then(|| model.engine(&c));
    let net = engine.as_ref().map_or(Network::Burn(&model), Network::Engine);
    let voice = ug_data::synth::speech::Voice::new(180.0, ug_data::Style::Neutral);
    let audio = ug_data::synth::speech::procedural_speech(seconds, voice, 11);
    let fb = ug_audio::Fbank96::new();
    let new = c.new_frames();
    let windows = ((seconds * 7.5).ceil() as usize).div_ceil(new);
    let schedule = CosineSchedule::new();
    let mut samplers = vec![];
    if !skip_ddpm {
        samplers.push(("DDPM-1000", Sampler::Ddpm));
    }
    samplers.push(("DDIM-50", Sampler::Ddim { steps: 50, eta: 0.0 }));
    samplers.push(("DDIM-25", Sampler::Ddim { steps: 25, eta: 0.0 }));
    // A distilled student has the network's sizes: its cost is that of 4 trailing steps.
    samplers.push(("distilled-4", Sampler::Distilled { steps: 4 }));
    out.say(format!(
        "generate {seconds:.0} s of speech = {windows} windows of {} new latent frames (paper preset)",
        new
    ));
    let zeros = |shape: [usize; 3]| Tensor::<3>::zeros(shape, &device);
    for (name, sampler) in samplers {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let t = Instant::now();
        for i in 0..windows {
            let features = window_features(&fb, &audio, window_start_sample(i, new, c.seed_frames), c.window, false);
            let a = Tensor::<3>::from_data(TensorData::new(features, [1, c.window, c.audio_dim]), &device);
            let (style, seed) = (Tensor::zeros([1, 7], &device), zeros([1, c.x_dim, c.seed_frames]));
            let cond = model.condition(a, style, seed, Tensor::ones([1], &device), Tensor::ones([1], &device));
            let x = sample_traced_on(net, &schedule, sampler, &cond, None, [c.x_dim, c.window], &mut rng);
            std::hint::black_box(x.sample.into_data());
        }
        let s = t.elapsed().as_secs_f64();
        out.figure(
            &format!("sample {name}, {seconds:.0} s of speech"),
            s * 1e3,
            1,
            format!(
                "sample   {name:<9}: {s:8.2} s for {seconds:.0} s of speech, real-time factor {:7.3} ({:.1}× real time)",
                s / seconds,
                seconds / s
            ),
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// `bench ik`: skating before → after on generated and real motion, with the solve's speed.
fn ik(files: Vec<PathBuf>, seconds: f64, ctx: &super::Context) -> anyhow::Result<ExitCode> {
    use ug_generate::diffusion::GenerateOptions;
    anyhow::ensure!(seconds > 0.0 && seconds.is_finite(), "--seconds must be positive");
    println!("machine  {} logical cores, single-threaded IK timings", cores());
    println!(
        "{:<44} {:>7} {:>10} {:>10} {:>9} {:>10}",
        "motion", "frames", "before", "after", "contact", "IK ms/frame"
    );
    let row = |name: &str, motion: &ug_motion::Motion, profile: &ug_motion::Profile| -> anyhow::Result<()> {
        let clock = Instant::now();
        let (fixed, report) = super::ik::apply(motion, profile, None, false)?;
        let ms = clock.elapsed().as_secs_f64() * 1e3 / motion.frames().max(1) as f64;
        let (before, after) = (super::ik::skating(motion), super::ik::skating(&fixed));
        let contact = report.contact_frames.iter().sum::<usize>() as f64 / (4 * report.frames.max(1)) as f64;
        println!(
            "{name:<44} {:>7} {:>7.2} cm/s {:>5.2} cm/s {:>8.0}% {:>10.4}",
            motion.frames(),
            before.speed,
            after.speed,
            100.0 * contact,
            ms
        );
        Ok(())
    };
    let generator = super::diffusion::open_generator(None)?;
    let voice = ug_data::synth::speech::Voice::new(190.0, ug_data::Style::Neutral);
    let speech = ug_generate::Speech { samples: ug_data::synth::speech::procedural_speech(seconds, voice, 5) };
    for (k, skeleton) in generator.run().retarget.skeletons.iter().enumerate() {
        for style in [ug_data::Style::Neutral, ug_data::Style::Happy, ug_data::Style::Angry] {
            let options = GenerateOptions { skeleton: k, style, seed: 7, ..GenerateOptions::default() };
            let request = ug_generate::Request { options, ..ug_generate::Request::default() };
            let motion = generator.generate(&speech, &request, &|_, _| {})?.motion;
            let profile = ctx.profiles.get(&skeleton.spec.name).unwrap_or(&skeleton.spec.profile);
            row(&format!("demo model, {}, {}", skeleton.spec.name, style.name()), &motion, profile)?;
        }
    }
    let files = if files.is_empty() {
        let default = PathBuf::from("../shared/data/zeggs/067_Speech_2_x_1_0.bvh");
        if default.is_file() { vec![default] } else { Vec::new() }
    } else {
        files
    };
    for path in &files {
        let motion = ug_motion::read_bvh(path, &ug_motion::ReadOptions::default())?.motion;
        let Some(profile) = ctx.choose_profile(None, motion.skeleton(), true).ok().flatten() else {
            println!("{:<44} no profile matches: skipped", path.display().to_string());
            continue;
        };
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        row(&format!("{name} ({})", profile.name), &motion, &profile)?;
    }
    println!("skating: mean horizontal foot speed within 2.5 cm of the floor (unigesture eval's metric)");
    Ok(ExitCode::SUCCESS)
}

/// How `bench wavlm` splits its input (seconds; `None` for `WavLm::features`' own), and whether
/// it times burn too.
struct Chunking {
    chunk: Option<f64>,
    context: Option<f64>,
    skip_burn: bool,
}

/// `bench wavlm`: seconds of audio featurised per second by WavLM and by FBANK96.
fn wavlm(
    seconds: f64,
    layers: usize,
    model: Option<PathBuf>,
    chunking: Chunking,
    out: Out,
) -> anyhow::Result<ExitCode> {
    use ug_models::wavlm::{WavLm, WavLmConfig};
    anyhow::ensure!(seconds > 0.0 && seconds.is_finite(), "--seconds must be positive");
    let Chunking { chunk, context, skip_burn } = chunking;
    anyhow::ensure!(chunk.is_none_or(|s| s > 0.0 && s.is_finite()), "--chunk must be positive");
    anyhow::ensure!(context.is_none_or(|s| s >= 0.0 && s.is_finite()), "--context must not be negative");
    let voice = ug_data::synth::speech::Voice::new(190.0, ug_data::Style::Neutral);
    let samples = ug_data::synth::speech::procedural_speech(seconds, voice, 3);
    let threads = rayon::current_num_threads();
    out.say(format!("machine  {} logical cores, {threads} threads; {seconds} s of procedural speech", cores()));
    let fb = ug_audio::Fbank96::new();
    let t = seconds_of(|| drop(std::hint::black_box(fb.compute(&samples))));
    out.figure(
        &format!("FBANK96, {seconds} s of speech"),
        t * 1e3,
        1,
        format!("fbank96  {:8.2} s  {:10.1} s of audio per second (single thread)", t, seconds / t),
    );
    let device = ug_models::default_device();
    let clock = Instant::now();
    let (net, what) = match &model {
        Some(p) => (WavLm::open(p, &device)?, p.display().to_string()),
        None => {
            let mut config = WavLmConfig::large();
            config.layers = layers;
            (
                WavLm::random(config, 1, &device)?,
                format!("random WavLM-Large-sized model ({layers} layers, width 1024)"),
            )
        }
    };
    out.say(format!("wavlm    {what}, built in {:.1} s", clock.elapsed().as_secs_f64()));
    let c = net.config();
    // Frames per second of 16 kHz speech.
    let rate = 16_000.0 / c.hop() as f64;
    let chunk_frames = chunk.map_or(ug_models::wavlm::CHUNK_FRAMES, |s| (s * rate).round().max(1.0) as usize);
    let context_frames = context.map_or(ug_models::wavlm::CONTEXT_FRAMES, |s| (s * rate).round() as usize);
    let frames = c.frames(samples.len());
    let split = (chunk_frames < frames)
        .then(|| format!("chunks of {} s with {} s context", chunk_frames as f64 / rate, context_frames as f64 / rate));
    let what = format!("last layer, {frames} frames × {}, {}", c.hidden, split.as_deref().unwrap_or("one pass"));
    let t = seconds_of(|| {
        let _ = std::hint::black_box(net.engine());
    });
    out.say(format!("engine   weights copied in {t:.2} s"));
    // As `scripts/time_reference.py` times the reference: one run to warm up, the median of 3.
    const RUNS: usize = 3;
    drop(std::hint::black_box(net.features_on_engine(&samples, None, chunk_frames, context_frames)));
    let t = median(RUNS, || {
        drop(std::hint::black_box(net.features_on_engine(&samples, None, chunk_frames, context_frames)));
        Ok(())
    })?
    .as_secs_f64();
    let figure = split.map(|s| format!(" ({s})")).unwrap_or_default();
    out.figure(
        &format!("WavLM Large, {seconds} s of speech{figure}"),
        t * 1e3,
        RUNS,
        format!(
            "wavlm    {:8.2} s  {:10.2} s of audio per second, inference engine, median of {RUNS} after one warm-up ({what})",
            t,
            seconds / t
        ),
    );
    if skip_burn {
        return Ok(ExitCode::SUCCESS);
    }
    let t =
        seconds_of(|| drop(std::hint::black_box(net.features_on_burn(&samples, None, chunk_frames, context_frames))));
    out.figure(
        &format!("WavLM Large on burn, {seconds} s of speech{figure}"),
        t * 1e3,
        1,
        format!("wavlm    {:8.2} s  {:10.2} s of audio per second, burn (one run)", t, seconds / t),
    );
    Ok(ExitCode::SUCCESS)
}

/// What a stream at real-time pace measured.
struct Paced {
    /// Seconds from each frame's instant arriving to the frame being made.
    latencies: Vec<f64>,
    first_pose: f64,
    /// (speech time, seconds from a window's speech arriving to the window being done).
    lags: Vec<(f64, f64)>,
    frames: usize,
}

/// Streams `audio` through `run` at real-time pace: a thread delivers 20 ms pieces when they
/// have been spoken, the caller's thread generates.
fn paced(
    run: &ug_generate::diffusion::DiffusionRun,
    options: &ug_generate::diffusion::GenerateOptions,
    config: &StreamConfig,
    audio: Vec<f32>,
) -> anyhow::Result<Paced> {
    let mut streamer = Streamer::new(run, options.clone(), ug_generate::Layout::Virtual, config.clone())?;
    let (tx, rx) = std::sync::mpsc::channel::<(Vec<f32>, Instant)>();
    let started = Instant::now();
    let feeder = std::thread::spawn(move || {
        for (i, piece) in audio.chunks(320).enumerate() {
            let due = started + std::time::Duration::from_secs_f64((i * 320 + piece.len()) as f64 / 16_000.0);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
            if tx.send((piece.to_vec(), Instant::now())).is_err() {
                return;
            }
        }
    });
    let mut arrivals: std::collections::VecDeque<(u64, Instant)> = std::collections::VecDeque::new();
    let mut out = Paced { latencies: Vec::new(), first_pose: f64::NAN, lags: Vec::new(), frames: 0 };
    let take = |chunks: Vec<ug_generate::stream::StreamChunk>,
                arrivals: &mut std::collections::VecDeque<(u64, Instant)>,
                out: &mut Paced| {
        let now = Instant::now();
        for c in chunks {
            if out.frames == 0 {
                out.first_pose = now.duration_since(started).as_secs_f64();
            }
            for f in c.first_frame..c.first_frame + c.motion.frames() {
                let sample = (f as f64 / 30.0 * 16_000.0) as u64;
                while arrivals.len() > 1 && arrivals[1].0 <= sample {
                    arrivals.pop_front();
                }
                if let Some((_, at)) = arrivals.iter().find(|(n, _)| *n > sample) {
                    out.latencies.push(now.duration_since(*at).as_secs_f64());
                }
            }
            out.frames += c.motion.frames();
            std::hint::black_box(c.motion.fk());
        }
    };
    let mut received = 0u64;
    for (piece, at) in rx {
        received += piece.len() as u64;
        arrivals.push_back((received, at));
        let chunks = streamer.push(&piece)?;
        if !chunks.is_empty() {
            out.lags.push((received as f64 / 16_000.0, at.elapsed().as_secs_f64()));
        }
        take(chunks, &mut arrivals, &mut out);
    }
    take(streamer.finish()?, &mut arrivals, &mut out);
    feeder.join().map_err(|_| anyhow::anyhow!("the speech feeder panicked"))?;
    Ok(out)
}

/// Peak and current resident memory of this process, in MB (Linux).
fn memory_mb() -> (f64, f64) {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse::<f64>().ok())
            .map_or(f64::NAN, |kb| kb / 1024.0)
    };
    (field("VmHWM:"), field("VmRSS:"))
}

/// A diffusion run of the `paper` preset's sizes with random weights on the retargeting run at
/// `retarget`, written to `dir`.
fn paper_run(dir: &Path, retarget: &Path) -> anyhow::Result<ug_generate::diffusion::DiffusionRun> {
    use ug_generate::diffusion::{DiffusionRun, DiffusionTrainConfig};
    let l = ug_generate::retarget::RetargetRun::open(retarget)?.latent_channels();
    let x_dim = 3 * l + 27;
    let mut config = DiffusionTrainConfig::preset("paper", x_dim, 96).context("paper preset")?;
    config.retarget_run = retarget.display().to_string();
    let run = ug_generate::run::RunDir::new(dir)?;
    run.write_toml("config.toml", &config)?;
    let d = config.audio_dims();
    let (zeros, ones) = (vec![0.0; d.max(x_dim)], vec![1.0; d]);
    run.write_tensors(
        "audio_stats.safetensors",
        &[("mean", vec![d], &zeros[..d]), ("std", vec![d], &ones)],
        "fbank96",
    )?;
    run.write_tensors("x0_mean.safetensors", &[("mean", vec![x_dim], &zeros[..x_dim])], "average gesture")?;
    let model = Denoiser::new(&config.model, &ug_models::default_device())?;
    ug_generate::weights::export(&model, &run, 0)?;
    Ok(DiffusionRun::open(dir)?)
}

/// `bench stream`: see [`BenchCommand::Stream`].
fn stream(seconds: f64, minutes: f64, config: StreamConfig, skip_paper: bool) -> anyhow::Result<ExitCode> {
    use ug_generate::diffusion::GenerateOptions;
    anyhow::ensure!(seconds > 0.0 && minutes >= 0.0, "--seconds must be positive and --minutes at least 0");
    println!(
        "machine  {} logical cores, {} threads; lookahead {:.0} ms, a window every {} latent frame(s) ({:.0} ms)",
        cores(),
        rayon::current_num_threads(),
        config.lookahead * 1e3,
        config.hop,
        config.hop as f64 * 1e3 / 7.5
    );
    let speech = |secs: f64, seed: u64| {
        ug_data::synth::speech::procedural_speech(
            secs,
            ug_data::synth::speech::Voice::new(170.0, ug_data::Style::Neutral),
            seed,
        )
    };
    let (_unpacked, demo) = ug_generate::demo::unpack()?;
    let demo_run = ug_generate::diffusion::DiffusionRun::open(&demo)?;
    let scratch = tempfile::tempdir()?;
    let demo_sampler = ug_generate::stream::default_sampler(&demo_run);
    let retarget = demo.join(&demo_run.config.retarget_run);
    let mut models = vec![("embedded model", demo_run, demo_sampler)];
    if !skip_paper {
        let paper = paper_run(&scratch.path().join("paper"), &retarget)?;
        models.push(("paper preset", paper, Sampler::Ddim { steps: 4, eta: 0.0 }));
    }
    let quantile = |v: &[f64], q: f64| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        v.get(((v.len() as f64 - 1.0) * q).round() as usize).copied().unwrap_or(f64::NAN) * 1e3
    };
    for (name, run, sampler) in &models {
        let options = GenerateOptions { sampler: *sampler, use_vq: false, ..GenerateOptions::default() };
        let p = paced(run, &options, &config, speech(seconds, 3))?;
        println!(
            "{name:<15} {}: {seconds:.0} s of speech, {} frames; latency p50 {:.0} ms, p95 {:.0} ms, max {:.0} ms; first pose after {:.2} s",
            options.sampler.label(),
            p.frames,
            quantile(&p.latencies, 0.5),
            quantile(&p.latencies, 0.95),
            quantile(&p.latencies, 1.0),
            p.first_pose
        );
    }
    if minutes > 0.0 && !skip_paper {
        let (name, run, sampler) = &models[1];
        let options = GenerateOptions { sampler: *sampler, use_vq: false, ..GenerateOptions::default() };
        let before = memory_mb();
        let p = paced(run, &options, &config, speech(minutes * 60.0, 5))?;
        let after = memory_mb();
        let mean = |v: &[f64]| 1e3 * v.iter().sum::<f64>() / v.len().max(1) as f64;
        let span = 30.0f64.min(minutes * 30.0);
        let end = minutes * 60.0;
        let start: Vec<f64> = p.lags.iter().filter(|(t, _)| *t < span).map(|(_, l)| *l).collect();
        let last: Vec<f64> = p.lags.iter().filter(|(t, _)| *t > end - span).map(|(_, l)| *l).collect();
        println!(
            "{name:<15} sustained {minutes:.1} min at real-time pace: a window done {:.0} ms after its speech arrived in the first {span:.0} s, {:.0} ms in the last {span:.0} s (max {:.0} ms); latency p95 {:.0} ms; peak memory {:.0} MB before, {:.0} MB after (resident {:.0} → {:.0} MB)",
            mean(&start),
            mean(&last),
            p.lags.iter().map(|(_, l)| *l).fold(0.0, f64::max) * 1e3,
            quantile(&p.latencies, 0.95),
            before.0,
            after.0,
            before.1,
            after.1
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// `bench gemm`: see [`BenchCommand::Gemm`].
fn gemm_rates(seconds: f64) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(seconds > 0.0, "--seconds must be positive");
    println!("machine  {} logical cores, {} threads", cores(), rayon::current_num_threads());
    // (label, m, k, n): a denoiser step's products are the feed-forward pair and the fused
    // q/k/v at 37 rows (36 frames and the condition token) per window.
    let shapes = [
        ("denoiser b1 FFN in", 37, 256, 1024),
        ("denoiser b1 FFN out", 37, 1024, 256),
        ("denoiser b1 q/k/v", 37, 256, 768),
        ("denoiser b8 FFN in", 296, 256, 1024),
        ("denoiser b8 FFN out", 296, 1024, 256),
        ("WavLM 10 s FFN in", 500, 1024, 4096),
        ("WavLM 10 s FFN out", 500, 4096, 1024),
        ("square 2048", 2048, 2048, 2048),
    ];
    for (label, m, k, n) in shapes {
        let a: Vec<f32> = (0..m * k).map(|i| ((i * 7 % 13) as f32 - 6.0) * 0.01).collect();
        let b: Vec<f32> = (0..k * n).map(|i| ((i * 5 % 11) as f32 - 5.0) * 0.01).collect();
        let mut out = vec![0.0f32; m * n];
        let flops = 2.0 * (m * k * n) as f64;
        let mut rate = |parallel: bool| {
            let product = |out: &mut [f32]| {
                if parallel {
                    ug_models::kernels::matmul(out, &a, &b, m, k, n, false);
                } else {
                    ug_models::kernels::matmul_serial(out, &a, &b, m, k, n, false);
                }
            };
            product(&mut out);
            let (start, mut times) = (Instant::now(), Vec::new());
            while start.elapsed().as_secs_f64() < seconds || times.len() < 3 {
                let t = Instant::now();
                product(&mut out);
                times.push(t.elapsed().as_secs_f64());
            }
            std::hint::black_box(&out);
            times.sort_by(f64::total_cmp);
            (flops / times[0] / 1e9, flops / times[times.len() / 2] / 1e9)
        };
        let (one, all) = (rate(false), rate(true));
        println!(
            "{label:<20} {m:>4}×{k:<4}·{k:>4}×{n:<4}  1 thread {:>5.1} GFLOP/s (median {:>5.1}); all threads {:>5.1} (median {:>5.1})",
            one.0, one.1, all.0, all.1
        );
    }
    Ok(ExitCode::SUCCESS)
}
