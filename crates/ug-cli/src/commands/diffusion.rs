//! `unigesture train diffusion` and `unigesture generate`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Args, ValueEnum};
use ug_data::Style;
use ug_generate::diffusion::GenerateOptions;
use ug_generate::latents::LatentIndex;
use ug_generate::segmented::SpeechReader;
use ug_generate::{Generator, Output, Request, Speech};
use ug_models::diffusion::Sampler;
use ug_train::diffusion::{DiffusionTrainConfig, DistillConfig, distill, train_diffusion_on};

use super::Context;
use super::{FeatureArgs, OutputLayout, TrainingArgs};

#[derive(Debug, Args)]
pub struct TrainDiffusionArgs {
    /// The latents folder written by `unigesture encode` (it names its corpus and retargeting run).
    #[arg(long, value_name = "DIR", required_unless_present = "resume")]
    pub latents: Option<PathBuf>,
    /// Network sizes and defaults: `paper` (D 256, 8 layers, AdamW 3e-5, batch 256), `small`, `tiny`.
    #[arg(long, default_value = "paper")]
    pub preset: String,
    #[command(flatten)]
    pub inputs: DenoiserInputArgs,
    /// Condition on the built-in FBANK96 features even when the corpus has WavLM features
    /// (made by `unigesture prepare --features wavlm:PATH`, used by default).
    #[arg(long)]
    pub fbank96: bool,
    /// Cut the speech of this share of the training windows at a random latent frame after the
    /// seed (silence after it), so the network also learns what `unigesture stream` gives it:
    /// speech that ends a lookahead after the frames being made. 0 to 1; default 0.
    #[arg(long, value_name = "P")]
    pub stream_cut: Option<f64>,
    /// Start from the weights (and speech and target statistics) of this diffusion run, of the
    /// same preset: fine-tuning, e.g. with --stream-cut on the same latents.
    #[arg(long, value_name = "RUN", conflicts_with = "resume")]
    pub init: Option<PathBuf>,
    /// The network's dropout probability (default: the preset's, 0.1).
    #[arg(long, value_name = "P")]
    pub dropout: Option<f64>,
    /// Train data-parallel on these devices, e.g. `gpu:0,gpu:1` (the batch is split between
    /// them; burn gathers the gradients). Default: the one device of --device.
    #[arg(long, value_name = "LIST")]
    pub devices: Option<String>,
    #[command(flatten)]
    pub training: TrainingArgs,
}

/// How the denoiser of `train diffusion` reads its target and its speech.
#[derive(Debug, Args)]
pub struct DenoiserInputArgs {
    /// Standardise the target per block (latent, velocity, acceleration, foot features) before
    /// diffusion (default: on for `small`, off for `paper` and `tiny`, which train on the raw
    /// target as the paper does).
    #[arg(long, value_name = "BOOL")]
    pub standardise_target: Option<bool>,
    /// Average the audio features over each latent frame's span instead of interpolating them
    /// (default: on for `small`, off for `paper` and `tiny`).
    #[arg(long, value_name = "BOOL")]
    pub pool_audio: Option<bool>,
    /// Give the network the speech's onset strength at each of a latent frame's four motion
    /// frames beside the speech features, so strokes can start where the syllables do
    /// (default: on for `small`, off for `paper`, the paper's conditioning, and `tiny`).
    #[arg(long, value_name = "BOOL")]
    pub onset_audio: Option<bool>,
}

impl DenoiserInputArgs {
    /// Sets the options given on the command line (the onset columns only for a new run).
    fn apply(&self, config: &mut DiffusionTrainConfig, new_run: bool) {
        super::set(&mut config.standardise_target, self.standardise_target);
        super::set(&mut config.pool_audio, self.pool_audio);
        if new_run {
            super::set(&mut config.onset_audio, self.onset_audio);
            config.model.audio_dim = config.audio_dims();
        }
    }
}

#[derive(Debug, Args)]
pub struct GenerateArgs {
    /// Speech to gesture to (WAV, any encoding and rate); repeat for several files.
    #[arg(long, required = true, value_name = "WAV")]
    pub audio: Vec<PathBuf>,
    /// A diffusion run made by `unigesture train diffusion` (default: the embedded demo model).
    #[arg(long, value_name = "RUN")]
    pub run: Option<PathBuf>,
    /// Decode with this retargeting run instead of the diffusion run's own: one extended by
    /// `unigesture add-skeleton`, whose added skeletons --skeleton may then name.
    #[arg(long, value_name = "RUN")]
    pub retarget: Option<PathBuf>,
    /// Output BVH file, or a folder when several --audio are given.
    #[arg(long, value_name = "BVH|DIR")]
    pub out: PathBuf,
    /// Target skeleton (a profile the runs were trained on; default: the first).
    #[arg(long, value_name = "PROFILE")]
    pub skeleton: Option<String>,
    /// Style: Happy, Sad, Neutral, Old, Angry, Relaxed or Still.
    #[arg(long, default_value = "Neutral")]
    pub style: String,
    /// A second style to blend with: with --gamma G the motion is G·style + (1−G)·style-to
    /// (G in (0, 1) interpolates, G > 1 extrapolates beyond --style).
    #[arg(long, value_name = "STYLE")]
    pub style_to: Option<String>,
    /// The γ of --style-to (default 0.5).
    #[arg(long, value_name = "G")]
    pub gamma: Option<f64>,
    /// Classifier-free guidance scale against the unconditional model (1 = off).
    #[arg(long, value_name = "G")]
    pub guidance: Option<f64>,
    /// Seed of the sampling noise: the same seed gives the same file.
    #[arg(long, default_value_t = 123456)]
    pub seed: u64,
    /// Sampler.
    #[arg(long, value_enum, default_value_t = SamplerArg::Ddim)]
    pub sampler: SamplerArg,
    /// DDIM steps (a divisor of 1000).
    #[arg(long, default_value_t = 50)]
    pub steps: usize,
    /// DDIM noise scale η (0 deterministic, 1 like DDPM).
    #[arg(long, default_value_t = 0.0)]
    pub eta: f64,
    /// A BVH on one of the run's skeletons whose last 0.8 s seed the first window (default: the
    /// average gesture).
    #[arg(long, value_name = "BVH")]
    pub seed_gesture: Option<PathBuf>,
    /// Output layout (see `unigesture retarget --help`).
    #[arg(long, value_enum, default_value_t = OutputLayout::Virtual)]
    pub layout: OutputLayout,
    /// A VQ-VAE run (`unigesture train vqvae`) that re-quantises the upper body into gesture
    /// units (default: the diffusion run's own `vqvae/` folder, when it has one).
    #[arg(long, value_name = "RUN")]
    pub vq: Option<PathBuf>,
    /// Keep the diffusion model's upper body as it is (no gesture units).
    #[arg(long, conflicts_with_all = ["vq", "force_codes", "codes_out"])]
    pub no_vq: bool,
    /// Write the gesture units (one per 0.27 s) to this JSON file (with several --audio, one file
    /// per input named after it in this folder).
    #[arg(long, value_name = "JSON")]
    pub codes_out: Option<PathBuf>,
    #[command(flatten)]
    pub features: FeatureArgs,
    /// Where WavLM features of the speech are cached (default: ~/.cache/unigesture/wavlm).
    #[arg(long, value_name = "DIR")]
    pub feature_cache: Option<PathBuf>,
    /// Post-process with the foot-contact IK (`unigesture ik`): feet stay put while in contact.
    #[arg(long)]
    pub ik: bool,
    /// Hold gesture units fixed: a codes JSON (as --codes-out writes; null entries stay free),
    /// `A:B=codes.json` (positions A to B−1 from that file) or `A:B=c1,c2,…`. Repeatable.
    #[arg(long, value_name = "SPEC")]
    pub force_codes: Vec<String>,
    /// Condition on the reference implementation's hard-coded style, 3 × Relaxed, instead of
    /// --style (what its sampler does; for matching its output with an imported run).
    #[arg(long, conflicts_with_all = ["style_to", "guidance"])]
    pub compat_style_relaxed3: bool,
    /// Speech longer than this many seconds is generated in segments of this length, in memory
    /// that does not grow with the input: the speech is read as it is needed and the motion
    /// written as it is made (not with --ik, --codes-out, --force-codes or precomputed WavLM
    /// features, which need the whole file). 0 generates every input whole.
    #[arg(long, value_name = "SECONDS", default_value_t = 300.0)]
    pub segment: f64,
}

/// See [`GenerateArgs::sampler`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum SamplerArg {
    /// DDIM with --steps steps (fast; deterministic with --eta 0).
    Ddim,
    /// DDPM ancestral sampling over all 1000 steps (the paper's sampler).
    Ddpm,
    /// The run's distilled few-step student (made by `unigesture train distill`; its own step
    /// count, one network evaluation per step).
    Distilled,
}

#[derive(Debug, Args)]
pub struct TrainDistillArgs {
    /// The diffusion run to distil; the student is written to its `distilled/` folder, which
    /// `generate --sampler distilled` then uses.
    #[arg(long, value_name = "RUN")]
    pub run: PathBuf,
    /// The latents folder to distil on (default: the run's own, as its config.toml names it).
    #[arg(long, value_name = "DIR")]
    pub latents: Option<PathBuf>,
    /// Trailing DDIM steps of the run's network, the first teacher.
    #[arg(long, default_value_t = 16)]
    pub teacher_steps: usize,
    /// Steps of the final student: the teacher's halved once per round (4 → two rounds from 16).
    #[arg(long, default_value_t = 4)]
    pub student_steps: usize,
    /// Training steps per round (default 600).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Windows per step (default: the run's batch).
    #[arg(long)]
    pub batch: Option<usize>,
    /// AdamW learning rate (default 1e-4; the optimiser restarts each round).
    #[arg(long)]
    pub lr: Option<f64>,
    /// Steps between checkpoints and validation (default 200).
    #[arg(long)]
    pub checkpoint_every: Option<usize>,
    /// Seed of batches, noise and condition dropout.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Continue a stopped distillation from its newest checkpoint, with its saved configuration.
    #[arg(long)]
    pub resume: bool,
}

pub fn train_distill(args: &TrainDistillArgs, ctx: &Context) -> anyhow::Result<ExitCode> {
    let run = ug_generate::run::RunDir::open_stage(&args.run, "diffusion", "a diffusion run")?;
    let train: DiffusionTrainConfig = run.read_toml("config.toml")?;
    let mut config = DistillConfig::for_run(&train);
    config.teacher_steps = args.teacher_steps;
    config.student_steps = args.student_steps;
    super::set(&mut config.steps, args.steps);
    super::set(&mut config.batch_size, args.batch);
    super::set(&mut config.learning_rate, args.lr);
    super::set(&mut config.checkpoint_every, args.checkpoint_every);
    super::set(&mut config.seed, args.seed);
    if let Some(l) = &args.latents {
        config.latents = l.display().to_string();
    }
    config.validate()?;
    if !ctx.quiet && !args.resume {
        println!(
            "distilling {} steps into {} in {} round{} of {} steps",
            config.teacher_steps,
            config.student_steps,
            config.rounds(),
            if config.rounds() == 1 { "" } else { "s" },
            config.steps
        );
    }
    let report = ctx.with_step_bar(|bar| distill(&args.run, &config, args.resume, bar))?;
    if !ctx.quiet {
        let out = args.run.join(ug_generate::diffusion::DISTILLED_DIR);
        println!("{}", super::training_summary(&out, &report));
    }
    Ok(ExitCode::SUCCESS)
}

#[derive(Debug, Args)]
pub struct TrainRewardArgs {
    /// The latents folder written by `unigesture encode`.
    #[arg(long, value_name = "DIR", required_unless_present = "resume")]
    pub latents: Option<PathBuf>,
    /// The VQ-VAE run whose units the trajectories are made of.
    #[arg(long, value_name = "RUN", required_unless_present = "resume")]
    pub vq: Option<PathBuf>,
    /// Sizes and defaults: `paper` (hidden 768, 12 heads, batch 128, Adam 5e-4), `small`, `tiny`.
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// The transformer's dropout probability (default: the preset's, 0.1).
    #[arg(long, value_name = "P")]
    pub dropout: Option<f64>,
    #[command(flatten)]
    pub training: TrainingArgs,
}

#[derive(Debug, Args)]
pub struct TrainReinforceArgs {
    /// The diffusion run to fine-tune; it needs a VQ-VAE in RUN/vqvae.
    #[arg(long, value_name = "RUN")]
    pub run: PathBuf,
    /// The reward run (`unigesture train reward`).
    #[arg(long, value_name = "RUN")]
    pub reward: PathBuf,
    /// Where to write the fine-tuned diffusion run (its best validation-reward policy).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Passes over the training takes.
    #[arg(long, default_value_t = 1)]
    pub epochs: usize,
    /// AdamW learning rate (the paper's 1e-6).
    #[arg(long, default_value_t = 1e-6)]
    pub lr: f64,
    /// Gradient-norm clip.
    #[arg(long, default_value_t = 0.1)]
    pub max_grad_norm: f64,
    /// DDIM steps of the rollouts (a divisor of 1000).
    #[arg(long, default_value_t = 50)]
    pub steps: usize,
    /// Updates (takes) between validation rewards.
    #[arg(long, default_value_t = 20)]
    pub validate_every: usize,
    /// Use the raw rewards instead of standardising them over each take's windows.
    #[arg(long)]
    pub no_normalise: bool,
    /// Seed of the take order, rollouts and sampled units.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

#[derive(Debug, Args)]
pub struct TrainVqArgs {
    /// The latents folder written by `unigesture encode`.
    #[arg(long, value_name = "DIR", required_unless_present = "resume")]
    pub latents: Option<PathBuf>,
    /// Sizes and defaults: `paper` (width 512, 512 codes, batch 128, Adam 1e-4), `small`, `tiny`.
    #[arg(long, default_value = "paper")]
    pub preset: String,
    #[command(flatten)]
    pub training: TrainingArgs,
}

pub fn train(args: &TrainDiffusionArgs, ctx: &Context) -> anyhow::Result<ExitCode> {
    let devices = super::training_devices(args.devices.as_deref())?;
    let mut config = match &args.latents {
        Some(latents) => {
            let index = LatentIndex::read(latents)?;
            // WavLM features when the corpus has them, unless --fbank96.
            let features = match ug_generate::features::corpus_features(Path::new(&index.corpus))? {
                Some(f) if !args.fbank96 => f.spec,
                _ => ug_generate::features::FeatureSpec::Fbank96,
            };
            if !ctx.quiet {
                println!("speech features: {}", features.describe());
            }
            let mut c = DiffusionTrainConfig::preset(&args.preset, 3 * index.channels + 27, features.dims())
                .with_context(|| format!("unknown preset '{}' (use paper, small or tiny)", args.preset))?;
            c.features = features;
            c.latents = latents.display().to_string();
            c.corpus = index.corpus;
            c.retarget_run = index.run;
            c
        }
        None => DiffusionTrainConfig::preset("tiny", 0, 0).context("preset")?,
    };
    let t = &args.training;
    t.apply(&mut config);
    args.inputs.apply(&mut config, args.latents.is_some());
    super::set(&mut config.stream_cut, args.stream_cut);
    super::set(&mut config.model.dropout, args.dropout);
    if let Some(init) = &args.init {
        config.init = init.display().to_string();
    }
    config.validate()?;
    let report = ctx.with_step_bar(|bar| train_diffusion_on(&args.training.run, &config, t.resume, bar, &devices))?;
    if !ctx.quiet {
        println!("{}", super::training_summary(&args.training.run, &report));
    }
    Ok(ExitCode::SUCCESS)
}

pub(super) fn style(name: &str) -> anyhow::Result<Style> {
    Style::from_label(name)
        .with_context(|| format!("unknown style '{name}' (use {})", Style::ALL.map(|s| s.name()).join(", ")))
}

/// The model to generate with: `--run`, or the embedded demo model.
pub(super) fn open_generator(run: Option<&Path>) -> anyhow::Result<Generator> {
    open_generator_with(run, None)
}

/// [`open_generator`], decoding with the retargeting run `retarget` when given (`--retarget`: one
/// that `unigesture add-skeleton` extended from the diffusion run's own).
pub(super) fn open_generator_with(run: Option<&Path>, retarget: Option<&Path>) -> anyhow::Result<Generator> {
    let mut generator = match run {
        Some(p) => Generator::open(p)?,
        None => Generator::demo().context("unpacking the embedded demo model")?,
    };
    if let Some(path) = retarget {
        let r = ug_generate::retarget::RetargetRun::open(path)?;
        generator.run_mut().use_retarget(r, path)?;
    }
    Ok(generator)
}

/// `--sampler`, `--steps` and `--eta` as a sampler (for `distilled`, the run's student; without
/// a run, only the arguments are checked).
fn sampler(args: &GenerateArgs, run: Option<&ug_generate::diffusion::DiffusionRun>) -> anyhow::Result<Sampler> {
    Ok(match args.sampler {
        SamplerArg::Ddpm => Sampler::Ddpm,
        SamplerArg::Distilled => match run {
            Some(r) => r.distilled_sampler()?,
            None => Sampler::Distilled { steps: 1 },
        },
        SamplerArg::Ddim => {
            anyhow::ensure!(
                args.steps > 0 && 1000 % args.steps == 0,
                "--steps {} must divide 1000 (e.g. 25, 50, 100)",
                args.steps
            );
            Sampler::Ddim { steps: args.steps, eta: args.eta }
        }
    })
}

/// The request of `generate`'s arguments for an opened model (without speech features).
fn request(args: &GenerateArgs, generator: &Generator, ctx: &Context) -> anyhow::Result<Request> {
    let style_to = match &args.style_to {
        Some(s) => Some((style(s)?, args.gamma.unwrap_or(0.5))),
        None => {
            anyhow::ensure!(args.gamma.is_none(), "--gamma needs --style-to");
            None
        }
    };
    let force_codes = parse_forced(&args.force_codes)?;
    anyhow::ensure!(
        generator.run().vq.is_some() || (args.codes_out.is_none() && force_codes.is_empty()),
        "--codes-out and --force-codes need a VQ-VAE: this run has no vqvae/ folder; pass --vq RUN"
    );
    let skeleton = match &args.skeleton {
        Some(n) => generator.skeleton(n)?,
        None => 0,
    };
    let seed_gesture = match &args.seed_gesture {
        Some(p) => Some(generator.seed_gesture(p)?),
        None => None,
    };
    let options = GenerateOptions {
        skeleton,
        style: style(&args.style)?,
        style_to,
        guidance: args.guidance,
        seed: args.seed,
        sampler: sampler(args, Some(generator.run()))?,
        seed_gesture,
        use_vq: !args.no_vq,
        force_codes,
        audio_features: None,
        window_wavlm: None,
        compat_style_relaxed3: args.compat_style_relaxed3,
    };
    let name = &generator.run().retarget.skeletons[skeleton].spec.name;
    Ok(Request { options, layout: args.layout.into(), ik: args.ik, ik_profile: ctx.profiles.get(name).cloned() })
}

/// `FILE` in the output folder when several inputs are given, else `single`.
fn output_path(several: bool, folder: &Path, input: &Path, extension: &str) -> anyhow::Result<PathBuf> {
    if !several {
        return Ok(folder.to_path_buf());
    }
    std::fs::create_dir_all(folder).with_context(|| folder.display().to_string())?;
    Ok(folder.join(input.file_stem().unwrap_or_default()).with_extension(extension))
}

/// Writes the gesture units of a generated motion as JSON.
fn write_codes(path: &Path, codes: &[usize], generator: &Generator, audio: &Path) -> anyhow::Result<()> {
    let vq = generator.run().vq.as_ref();
    let json = serde_json::json!({
        "codes": codes,
        "code_rate_hz": 3.75,
        "codebook": vq.map_or(0, |v| v.codes()),
        "vq_run": vq.map(|v| v.path.display().to_string()),
        "audio": audio.display().to_string(),
    });
    let text = serde_json::to_string_pretty(&json)?;
    ug_motion::fsutil::write_atomic(path, |w| w.write_all(text.as_bytes())).with_context(|| path.display().to_string())
}

pub fn generate(args: &GenerateArgs, ctx: &Context) -> anyhow::Result<ExitCode> {
    // Check every input before generating anything.
    style(&args.style)?;
    sampler(args, None)?;
    anyhow::ensure!(
        args.segment.is_finite() && args.segment >= 0.0,
        "--segment {}: give seconds, 0 or more",
        args.segment
    );
    // Short inputs are decoded now, long ones opened (their headers read) and decoded as they
    // are generated.
    let mut speech = Vec::new();
    for path in &args.audio {
        let reader = SpeechReader::open(path)?;
        speech.push(if args.segment > 0.0 && reader.seconds() > args.segment {
            Input::Long(Box::new(reader))
        } else {
            Input::Whole(Speech::from_wav(path)?)
        });
    }
    let several = args.audio.len() > 1;
    let mut generator = open_generator_with(args.run.as_deref(), args.retarget.as_deref())?;
    let wavlm = super::wavlm_features_for(&args.features, Some(&generator.run().config.features))?;
    if let Some(vq) = &args.vq {
        generator.run_mut().attach_vq(ug_generate::vq::VqRun::open(vq)?)?;
    }
    let mut request = request(args, &generator, ctx)?;
    super::check_features(generator.run(), wavlm.as_ref())?;
    let wavlm = wavlm.map(std::sync::Arc::new);
    if generator.run().is_compat() {
        // The reference featurises each window's own speech.
        request.options.window_wavlm = wavlm.clone().map(ug_generate::diffusion::WindowWavlm);
    }
    let cache = args.feature_cache.clone().unwrap_or_else(default_feature_cache);
    let progress = ctx.bar("{msg} [{bar:25}] window {pos}/{len}, ETA {eta}");
    for (path, input) in args.audio.iter().zip(speech) {
        let out = output_path(several, &args.out, path, "bvh")?;
        progress.set_message(path.display().to_string());
        let clock = std::time::Instant::now();
        let wavlm_whole = wavlm.is_some() && !generator.run().is_compat();
        let speech = match input {
            Input::Long(mut reader)
                if !(request.ik
                    || wavlm_whole
                    || args.codes_out.is_some()
                    || !request.options.force_codes.is_empty()) =>
            {
                let summary = generate_long(&generator, &mut reader, &request, args.segment, &out, &progress)?;
                if !ctx.quiet {
                    let skeleton = &generator.run().retarget.skeletons[request.options.skeleton].spec.name;
                    let line = speech_line(
                        path,
                        &out,
                        reader.seconds(),
                        summary.frames,
                        skeleton,
                        clock.elapsed().as_secs_f64(),
                    );
                    let line = format!("{line}, in {} segments", summary.segments);
                    progress.suspend(|| println!("{line}"));
                }
                continue;
            }
            Input::Long(_) => Speech::from_wav(path)?,
            Input::Whole(speech) => speech,
        };
        let speech = &speech;
        if let Some(w) = wavlm.as_ref().filter(|_| !generator.run().is_compat()) {
            let (f, _) = w.features(&speech.samples, &cache)?;
            request.options.audio_features = Some(std::sync::Arc::new(f));
        }
        let output = generator.generate(speech, &request, &|i, n| {
            progress.set_length(n as u64);
            progress.set_position(i as u64);
        })?;
        output.write_bvh(&out)?;
        if let (Some(codes_out), Some(codes)) = (&args.codes_out, &output.generated.codes) {
            write_codes(&output_path(several, codes_out, path, "json")?, codes, &generator, path)?;
        }
        if !ctx.quiet {
            let line = summary_line(path, &out, speech, &output, clock.elapsed().as_secs_f64())?;
            progress.suspend(|| println!("{line}"));
        }
    }
    progress.finish_and_clear();
    Ok(ExitCode::SUCCESS)
}

/// One input of `generate`: decoded whole, or opened to be read as it is generated.
enum Input {
    Whole(Speech),
    Long(Box<SpeechReader>),
}

/// Generates `reader`'s speech in segments of `segment` seconds into the BVH file `out`, written
/// as the motion is made (its frames in a temporary file beside it) and put in place when done.
fn generate_long(
    generator: &Generator,
    reader: &mut SpeechReader,
    request: &ug_generate::Request,
    segment: f64,
    out: &Path,
    progress: &indicatif::ProgressBar,
) -> anyhow::Result<ug_generate::segmented::SegmentedSummary> {
    let mut bvh = ug_motion::BvhStream::new(out, ug_motion::WriteOptions::default())?;
    let frames = ((segment * 7.5).round() as usize).max(2);
    let summary = ug_generate::segmented::generate_segmented(
        generator,
        reader,
        request,
        frames,
        &|i, n| {
            progress.set_length(n as u64);
            progress.set_position(i as u64);
        },
        &mut |motion| Ok(bvh.append(motion)?),
    )?;
    bvh.finish()?;
    Ok(summary)
}

/// What `generate` prints for one input: duration, frames, speed and, with the IK, its summary.
fn summary_line(path: &Path, out: &Path, speech: &Speech, output: &Output, elapsed: f64) -> anyhow::Result<String> {
    let ik_line = match &output.ik {
        Some(ik) => {
            let (before, after) = (super::ik::skating(&ik.before), super::ik::skating(&output.motion));
            format!("; {}", super::ik::summary(&ik.report, &before, &after))
        }
        None => String::new(),
    };
    let line = speech_line(path, out, speech.seconds(), output.generated.frames, &output.skeleton, elapsed);
    Ok(format!("{line}{ik_line}"))
}

/// The part of `generate`'s line for one input that every path prints.
fn speech_line(path: &Path, out: &Path, seconds: f64, frames: usize, skeleton: &str, elapsed: f64) -> String {
    format!(
        "{} → {}: {seconds:.2} s of speech, {frames} frames for '{skeleton}' in {elapsed:.1} s (real-time factor {:.2})",
        path.display(),
        out.display(),
        elapsed / seconds.max(1e-9)
    )
}

/// `$XDG_CACHE_HOME/unigesture/wavlm`, else `~/.cache/unigesture/wavlm`, else a folder in the
/// system's temporary directory.
fn default_feature_cache() -> PathBuf {
    let base = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
        .unwrap_or_else(std::env::temp_dir);
    base.join("unigesture/wavlm")
}

/// The codes of a codes JSON (`{"codes": [..]}` with null for free positions).
fn codes_file(path: &Path) -> anyhow::Result<Vec<Option<usize>>> {
    let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
    let v: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    let list = v
        .get("codes")
        .and_then(|c| c.as_array())
        .with_context(|| format!("{}: no \"codes\" list (write one with --codes-out)", path.display()))?;
    list.iter()
        .map(|c| match c {
            serde_json::Value::Null => Ok(None),
            c => c
                .as_u64()
                .map(|n| Some(n as usize))
                .with_context(|| format!("{}: code {c} is not a number", path.display())),
        })
        .collect()
}

/// `--force-codes` specs as (position, code) pairs: `FILE.json`, `A:B=FILE.json` or `A:B=c1,c2,…`.
fn parse_forced(specs: &[String]) -> anyhow::Result<Vec<(usize, usize)>> {
    let mut out = Vec::new();
    for spec in specs {
        let Some((span, what)) = spec.split_once('=') else {
            out.extend(codes_file(Path::new(spec))?.into_iter().enumerate().filter_map(|(i, c)| c.map(|c| (i, c))));
            continue;
        };
        let (a, b) = span
            .split_once(':')
            .and_then(|(a, b)| Some((a.trim().parse::<usize>().ok()?, b.trim().parse::<usize>().ok()?)))
            .filter(|(a, b)| a < b)
            .with_context(|| format!("--force-codes {spec}: the span must be START:END with START < END"))?;
        let codes: Vec<Option<usize>> = if what.ends_with(".json") {
            let all = codes_file(Path::new(what))?;
            anyhow::ensure!(b <= all.len(), "--force-codes {spec}: {what} has {} codes", all.len());
            all[a..b].to_vec()
        } else {
            let list = what
                .split(',')
                .map(|c| c.trim().parse::<usize>().map(Some))
                .collect::<Result<Vec<_>, _>>()
                .with_context(|| format!("--force-codes {spec}: expected codes like 3,17,42"))?;
            anyhow::ensure!(list.len() == b - a, "--force-codes {spec}: {} codes for {} positions", list.len(), b - a);
            list
        };
        out.extend(codes.into_iter().enumerate().filter_map(|(i, c)| c.map(|c| (a + i, c))));
    }
    Ok(out)
}

pub fn train_vq(args: &TrainVqArgs, ctx: &Context) -> anyhow::Result<ExitCode> {
    use ug_train::vqvae::{VqTrainConfig, train_vqvae};
    let t = &args.training;
    let mut config = match &args.latents {
        Some(dir) => {
            let index = LatentIndex::read(dir)?;
            VqTrainConfig::preset(&args.preset, &dir.display().to_string(), index.upper, index.channels)
                .with_context(|| format!("unknown preset '{}' (use paper, small or tiny)", args.preset))?
        }
        None => ug_generate::run::RunDir::open(&args.training.run)?.read_toml("config.toml")?,
    };
    t.apply(&mut config);
    let report = ctx.with_step_bar(|bar| train_vqvae(&args.training.run, &config, t.resume, bar))?;
    if !ctx.quiet {
        println!("{}", super::training_summary(&args.training.run, &report));
        if let Some((_, v)) = report.losses.last() {
            println!(
                "last step: reconstruction {:.4}, perplexity {:.1} of {} codes, {} dead codes",
                v[1], v[3], config.model.codes, v[4]
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

pub fn train_reward(args: &TrainRewardArgs, ctx: &Context) -> anyhow::Result<ExitCode> {
    use ug_train::reward::{RewardTrainConfig, train_reward as train};
    let t = &args.training;
    let mut config = match (&args.latents, &args.vq) {
        (Some(dir), Some(vq)) => {
            let codes = ug_generate::vq::VqRun::open(vq)?.codes();
            RewardTrainConfig::preset(&args.preset, &dir.display().to_string(), &vq.display().to_string(), codes)
                .with_context(|| format!("unknown preset '{}' (use paper, small or tiny)", args.preset))?
        }
        _ => ug_generate::run::RunDir::open(&args.training.run)?.read_toml("config.toml")?,
    };
    t.apply(&mut config);
    if let Some(p) = args.dropout {
        anyhow::ensure!((0.0..1.0).contains(&p), "--dropout must be in [0, 1)");
        config.model.dropout = p;
    }
    let report = ctx.with_step_bar(|bar| train(&args.training.run, &config, t.resume, bar))?;
    if !ctx.quiet {
        println!("{}", super::training_summary(&args.training.run, &report.training));
        println!(
            "held-out pairwise ranking accuracy {:.3} (chance 0.5; {} training and {} validation windows)",
            report.accuracy, report.windows.0, report.windows.1
        );
    }
    Ok(ExitCode::SUCCESS)
}

struct RlBar(indicatif::ProgressBar);

impl ug_train::reinforce::ReinforceProgress for RlBar {
    fn start(&self, updates: usize) {
        self.0.set_length(updates as u64);
    }
    fn update(&self, update: usize, reward: f64) {
        self.0.set_position(update as u64);
        self.0.set_message(format!("reward {reward:.3}"));
    }
    fn validation(&self, update: usize, reward: f64) {
        self.0.println(format!("update {update}: validation reward {reward:.3}"));
    }
}

pub fn train_reinforce(args: &TrainReinforceArgs, ctx: &Context) -> anyhow::Result<ExitCode> {
    use ug_train::reinforce::{ReinforceConfig, train_reinforce as train};
    anyhow::ensure!(args.steps > 0 && 1000 % args.steps == 0, "--steps {} must divide 1000", args.steps);
    let mut config = ReinforceConfig::paper(&args.run.display().to_string(), &args.reward.display().to_string());
    config.epochs = args.epochs;
    config.learning_rate = args.lr;
    config.max_grad_norm = args.max_grad_norm;
    config.sampler_steps = args.steps;
    config.checkpoint_every = args.validate_every;
    config.normalise = !args.no_normalise;
    config.seed = args.seed;
    let bar = RlBar(ctx.bar("[{bar:25}] {pos}/{len} takes, ETA {eta} | {msg}"));
    let report = train(&args.out, &config, &bar);
    bar.0.finish_and_clear();
    let report = report?;
    if !ctx.quiet {
        let best = report.validation.iter().map(|v| v.1).fold(f64::MIN, f64::max);
        println!(
            "{}: {} updates in {:.1} s; validation reward {:.3} → best {:.3} (written as a diffusion run)",
            args.out.display(),
            report.rewards.len(),
            report.seconds,
            report.validation.first().map_or(f64::NAN, |v| v.1),
            best
        );
    }
    Ok(ExitCode::SUCCESS)
}
