//! `unigesture bench`: throughput figures, measured on this machine.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use ug_motion::bvh::{parse_bvh, write_bvh_to};
use ug_motion::{ReadOptions, WriteOptions};

use crate::cli::BenchCommand;

const DEFAULT_BVH: &str = "../shared/data/zeggs/067_Speech_2_x_1_0.bvh";

pub fn run(cmd: BenchCommand, ctx: &super::Context) -> anyhow::Result<ExitCode> {
    match cmd {
        BenchCommand::Ik { files, seconds } => ik(files, seconds, ctx),
        BenchCommand::Wavlm { seconds, layers, model } => wavlm(seconds, layers, model),
        BenchCommand::Bvh { file, repeat } => bvh(file, repeat.max(1)),
        BenchCommand::Audio { file } => audio(file),
        BenchCommand::Prepare { minutes } => prepare(minutes, ctx),
        BenchCommand::Retarget { steps, batch } => retarget(steps, batch, ctx),
        BenchCommand::Diffusion { seconds, skip_ddpm } => diffusion(seconds, skip_ddpm),
        BenchCommand::Quality(args) => super::eval::quality(&args, ctx),
        BenchCommand::Metrics { minutes, joints } => super::eval::bench_metrics(minutes, joints),
    }
}

const DEFAULT_WAV: &str = "../shared/data/zeggs/067_Speech_2_x_1_0.wav";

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

struct NoProgress;

impl ug_train::retarget::TrainProgress for NoProgress {
    fn start(&self, _: usize, _: usize) {}
    fn step(&self, _: usize, _: &ug_train::retarget::Losses) {}
    fn checkpoint(&self, _: usize, _: &Path) {}
}

fn retarget(steps: usize, batch: usize, ctx: &super::Context) -> anyhow::Result<ExitCode> {
    use ug_data::prepare::{PrepareOptions, Silent, UnknownStyle};
    use ug_data::synth::{SpeechSource, SynthOptions, synth_corpus};
    use ug_train::retarget::{RetargetRun, RetargetTrainConfig, train_retarget};
    let dir = tempfile::tempdir()?;
    let profiles = vec![ctx.profiles.resolve("zeggs")?, ctx.profiles.resolve("trinity")?];
    let synth = SynthOptions {
        profiles: profiles.clone(),
        minutes: 1.0,
        out: dir.path().join("synth"),
        seed: 3,
        speech: SpeechSource::Procedural,
        take_seconds: (20.0, 30.0),
        paired: false,
    };
    synth_corpus(&synth, &Silent)?;
    let corpus = dir.path().join("corpus");
    let sources = profiles.iter().map(|p| (p.clone(), synth.out.join(&p.name))).collect();
    ug_data::prepare(&PrepareOptions { sources, out: corpus.clone(), unknown_style: UnknownStyle::Skip }, &Silent)?;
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
fn diffusion(seconds: f64, skip_ddpm: bool) -> anyhow::Result<ExitCode> {
    use burn::tensor::{Tensor, TensorData};
    use rand::SeedableRng;
    use ug_models::burn;
    use ug_models::diffusion::{CosineSchedule, Denoiser, DenoiserConfig, Sampler, sample};
    use ug_train::diffusion::data::{SAMPLES_PER_FRAME, window_features};

    let device = ug_models::default_device();
    let c = DenoiserConfig::paper(363, 96);
    let model = Denoiser::new(&c, &device).map_err(anyhow::Error::msg)?;
    println!(
        "machine  {} logical cores, {} rayon threads; denoiser preset paper ({} parameters, window {} latent frames)",
        cores(),
        rayon::current_num_threads(),
        burn::module::Module::num_params(&model),
        c.window
    );
    let condition = |b: usize| {
        let audio = Tensor::<3>::zeros([b, c.window, c.audio_dim], &device);
        let style = Tensor::<2>::zeros([b, 7], &device);
        let seed = Tensor::<3>::zeros([b, c.x_dim, c.seed_frames], &device);
        model.condition(audio, style, seed, Tensor::ones([b], &device), Tensor::ones([b], &device))
    };
    for b in [1usize, 8] {
        let cond = condition(b);
        let x = Tensor::<3>::ones([b, c.x_dim, c.window], &device);
        let steps = vec![500; b];
        let step = median(21, || {
            let y = model.forward(x.clone(), &steps, &cond);
            std::hint::black_box(y.into_data());
            Ok(())
        })?;
        println!(
            "step     batch {b}: {:8.2} ms per denoiser call ({:.2} ms per window)",
            step.as_secs_f64() * 1e3,
            step.as_secs_f64() * 1e3 / b as f64
        );
    }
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
    println!("generate {seconds:.0} s of speech = {windows} windows of {} new latent frames", new);
    for (name, sampler) in samplers {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let t = Instant::now();
        for i in 0..windows {
            let start = ((i * new) as f64 * SAMPLES_PER_FRAME).round() as i64
                - (c.seed_frames as f64 * SAMPLES_PER_FRAME).round() as i64;
            let features = window_features(&fb, &audio, start, c.window, false);
            let a = Tensor::<3>::from_data(TensorData::new(features, [1, c.window, c.audio_dim]), &device);
            let cond = model.condition(
                a,
                Tensor::zeros([1, 7], &device),
                Tensor::zeros([1, c.x_dim, c.seed_frames], &device),
                Tensor::ones([1], &device),
                Tensor::ones([1], &device),
            );
            let x = sample(&model, &schedule, sampler, &cond, None, [c.x_dim, c.window], &mut rng);
            std::hint::black_box(x.into_data());
        }
        let s = t.elapsed().as_secs_f64();
        println!(
            "sample   {name:<9}: {s:8.2} s for {seconds:.0} s of speech, real-time factor {:7.3} ({:.1}× real time)",
            s / seconds,
            seconds / s
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// `bench ik`: skating before → after on generated and real motion, with the solve's speed.
fn ik(files: Vec<PathBuf>, seconds: f64, ctx: &super::Context) -> anyhow::Result<ExitCode> {
    use ug_train::diffusion::GenerateOptions;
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
    let (run, _demo) = super::diffusion::open_run(None)?;
    let voice = ug_data::synth::speech::Voice::new(190.0, ug_data::Style::Neutral);
    let speech = ug_data::synth::speech::procedural_speech(seconds, voice, 5);
    for (k, skeleton) in run.retarget.skeletons.iter().enumerate() {
        let target = skeleton.spec.skeleton().map_err(anyhow::Error::msg)?;
        for style in [ug_data::Style::Neutral, ug_data::Style::Happy, ug_data::Style::Angry] {
            let options = GenerateOptions { skeleton: k, style, seed: 7, ..GenerateOptions::default() };
            let generated = run.generate(&speech, &options, &|_, _| {})?;
            let motion =
                super::diffusion::output_motion(&generated.motion, &target, crate::cli::OutputLayout::Virtual)?;
            let profile = super::diffusion::target_profile(ctx, &skeleton.spec.name, &motion)?;
            row(&format!("demo model, {}, {}", skeleton.spec.name, style.name()), &motion, &profile)?;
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

/// `bench wavlm`: seconds of audio featurised per second by WavLM and by FBANK96.
fn wavlm(seconds: f64, layers: usize, model: Option<PathBuf>) -> anyhow::Result<ExitCode> {
    use ug_models::wavlm::{WavLm, WavLmConfig};
    anyhow::ensure!(seconds > 0.0 && seconds.is_finite(), "--seconds must be positive");
    let voice = ug_data::synth::speech::Voice::new(190.0, ug_data::Style::Neutral);
    let samples = ug_data::synth::speech::procedural_speech(seconds, voice, 3);
    let threads = rayon::current_num_threads();
    println!("machine  {} logical cores, {threads} threads; {seconds} s of procedural speech", cores());
    let fb = ug_audio::Fbank96::new();
    let t = seconds_of(|| drop(std::hint::black_box(fb.compute(&samples))));
    println!("fbank96  {:8.2} s  {:10.1} s of audio per second (single thread)", t, seconds / t);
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
    println!("wavlm    {what}, built in {:.1} s", clock.elapsed().as_secs_f64());
    let c = net.config();
    let t = seconds_of(|| drop(std::hint::black_box(net.features(&samples, None))));
    println!(
        "wavlm    {:8.2} s  {:10.2} s of audio per second (last layer, {} frames × {}, chunks of 20 s with 4 s context)",
        t,
        seconds / t,
        c.frames(samples.len()),
        c.hidden
    );
    Ok(ExitCode::SUCCESS)
}
