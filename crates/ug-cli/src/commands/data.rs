//! `unigesture prepare` and `unigesture synth`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Args, ValueEnum};
use indicatif::ProgressBar;
use ug_data::prepare::{PrepareOptions, PrepareReport, Progress, UnknownStyle};
use ug_data::synth::{SpeechSource, SynthOptions};
use ug_data::{Split, prepare as run_prepare};

use super::Context;
use super::FeatureArgs;

#[derive(Debug, Args)]
pub struct PrepareArgs {
    /// A skeleton standard and its folder, as PROFILE=DIR (a profile name or .toml path); BVH
    /// and WAV files are paired by file stem. Repeat for each dataset.
    #[arg(long = "skeleton", value_name = "PROFILE=DIR", required = true)]
    pub skeletons: Vec<String>,
    /// The corpus folder to write (created if needed; re-running reuses unchanged takes).
    #[arg(long, value_name = "CORPUS")]
    pub out: PathBuf,
    /// What to do with takes whose style is not one of the seven (Happy, Sad, Neutral, Old,
    /// Angry, Relaxed, Still): skip them (the paper's protocol) or keep them as Neutral.
    #[arg(long, value_enum, default_value_t = UnknownStyleArg::Skip)]
    pub unknown_style: UnknownStyleArg,
    /// How each take is brought to the common rest pose (SPEC §2.4): the paper's, or the
    /// reference implementation's, which the networks of a run made by `import reference` expect
    /// (`encode` with such a run needs a corpus prepared this way).
    #[arg(long, value_enum, default_value_t = UnificationArg::Paper)]
    pub unification: UnificationArg,
    /// Takes longer than this many seconds (motion or speech) are read block by block and
    /// prepared as consecutive parts of this length, each a take of the corpus named
    /// `STEM.partNN` and in its file's split, so memory does not grow with the recording; 0
    /// prepares every take whole.
    #[arg(long = "part", value_name = "SECONDS", default_value_t = ug_data::prepare::PART_SECONDS)]
    pub part_seconds: f64,
    #[command(flatten)]
    pub features: FeatureArgs,
}

/// See [`PrepareArgs::unification`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum UnificationArg {
    /// Exact T-pose turns, feet on the ground, the root re-centred.
    Paper,
    /// The reference's: T-pose turns by permuting Euler channels, the file's root height,
    /// absolute root positions.
    Compat,
}

/// See [`PrepareArgs::unknown_style`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum UnknownStyleArg {
    /// Leave such takes out.
    Skip,
    /// Keep them with the Neutral style.
    Neutral,
}

#[derive(Debug, Args)]
pub struct SynthArgs {
    /// Skeleton profiles to generate for (each needs a `[rest]` skeleton); repeat for several.
    #[arg(long = "profile", value_name = "NAME|FILE", required = true)]
    pub profiles: Vec<String>,
    /// Minutes of takes per profile.
    #[arg(long, default_value_t = 10.0)]
    pub minutes: f64,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Seed: the same seed gives the same files.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Speech source: espeak-ng sentences when installed (auto), or the procedural generator.
    #[arg(long, value_enum, default_value_t = SpeechArg::Auto)]
    pub speech: SpeechArg,
    /// Shortest and longest take in seconds, as MIN..MAX.
    #[arg(long, default_value = "15..40", value_name = "MIN..MAX")]
    pub take_seconds: String,
    /// Render the same takes (speech, style, gesture rules, name) on every profile, so that
    /// each take's BVHs are one motion on several skeletons: the ground truth `eval-retarget`
    /// measures cross-skeleton retargeting against. For evaluation; train on unpaired takes.
    #[arg(long)]
    pub paired: bool,
    /// Cycle through all seven styles on every profile, also on a profile whose `[style]` rule
    /// is one fixed label (mixamo22, toon16): its takes then hold every style, named
    /// `<profile>_synth_<index>_<Style>`, though `prepare` still gives them the fixed label.
    /// For stages that read no style labels: `add-skeleton`, retargeting training.
    #[arg(long)]
    pub all_styles: bool,
}

/// See [`SynthArgs::speech`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum SpeechArg {
    /// espeak-ng when installed, else procedural.
    Auto,
    /// Procedural speech-like audio.
    Procedural,
    /// espeak-ng (fails when it is not installed).
    Espeak,
}

/// A progress bar as the libraries' progress sink.
pub struct Bar(pub ProgressBar);

impl Progress for Bar {
    fn start(&self, takes: usize) {
        self.0.set_length(takes as u64);
    }
    fn done(&self, _: &str) {
        self.0.inc(1);
    }
}

pub fn prepare(args: &PrepareArgs, ctx: &Context) -> anyhow::Result<ExitCode> {
    let mut sources = Vec::new();
    for spec in &args.skeletons {
        let (profile, dir) = spec
            .split_once('=')
            .with_context(|| format!("--skeleton {spec}: expected PROFILE=DIR, e.g. zeggs=data/zeggs"))?;
        sources.push((ctx.profiles.resolve(profile)?, PathBuf::from(dir)));
    }
    let unknown_style = match args.unknown_style {
        UnknownStyleArg::Skip => UnknownStyle::Skip,
        UnknownStyleArg::Neutral => UnknownStyle::Neutral,
    };
    // A bad checkpoint fails before any take is prepared.
    let wavlm = super::wavlm_features(&args.features)?;
    let unification = match args.unification {
        UnificationArg::Paper => ug_motion::ops::Unification::Paper,
        UnificationArg::Compat => ug_motion::ops::Unification::Compat,
    };
    if !(args.part_seconds == 0.0 || args.part_seconds >= 1.0) {
        anyhow::bail!(
            "--part {}: give the part length in seconds, at least 1 (0: every take whole)",
            args.part_seconds
        );
    }
    let part_seconds = if args.part_seconds == 0.0 { f64::INFINITY } else { args.part_seconds };
    let options = PrepareOptions { sources, out: args.out.clone(), unknown_style, unification, part_seconds };
    let bar = Bar(ctx.progress(0, "preparing"));
    let report = run_prepare(&options, &bar);
    bar.0.finish_and_clear();
    let report = report?;
    if !ctx.quiet {
        print_report(&report, &args.out);
    }
    if let Some(wavlm) = wavlm {
        let bar = ctx.progress(0, "WavLM features");
        let clock = std::time::Instant::now();
        let done = ug_generate::features::featurise_corpus(&args.out, &wavlm, &|i, n| {
            bar.set_length(n as u64);
            bar.set_position(i as u64);
        });
        bar.finish_and_clear();
        let done = done?;
        if !ctx.quiet {
            let seconds = clock.elapsed().as_secs_f64();
            println!(
                "WavLM features ({}): {} takes computed ({:.1} s of audio in {seconds:.1} s, {:.2} s of audio per second), {} cached",
                wavlm.spec().describe(),
                done.computed,
                done.seconds,
                done.seconds / seconds.max(1e-9),
                done.cached
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

pub fn print_report(report: &PrepareReport, out: &std::path::Path) {
    let index = &report.index;
    for s in &index.skipped {
        eprintln!("skipped {}: {}", s.path, s.reason);
    }
    println!(
        "{:<12} {:>6} {:>9} {:>16} {:>9} {:>10}",
        "skeleton", "takes", "minutes", "train/val/test", "channels", "height cm"
    );
    for s in &index.skeletons {
        let count = |split| index.takes.iter().filter(|t| t.skeleton == s.name && t.split == split).count();
        let splits = format!("{}/{}/{}", count(Split::Train), count(Split::Val), count(Split::Test));
        println!(
            "{:<12} {:>6} {:>9.2} {:>16} {:>9} {:>10.2}",
            s.name, s.takes, s.minutes, splits, s.channels, s.height_cm
        );
    }
    let minutes: f64 = index.skeletons.iter().map(|s| s.minutes).sum();
    println!("skipped      {:>6}", index.skipped.len());
    println!(
        "wrote {} ({} takes computed, {} reused from cache) in {:.1} s: {:.1} s of data per second",
        out.display(),
        report.computed,
        report.cached,
        report.seconds,
        minutes * 60.0 / report.seconds.max(1e-9)
    );
}

fn parse_range(s: &str) -> anyhow::Result<(f64, f64)> {
    let (lo, hi) = s.split_once("..").with_context(|| format!("--take-seconds {s}: expected MIN..MAX, e.g. 15..40"))?;
    let (lo, hi): (f64, f64) = (lo.trim().parse()?, hi.trim().parse()?);
    anyhow::ensure!(lo > 0.5 && hi >= lo, "--take-seconds {s}: need 0.5 < MIN ≤ MAX");
    Ok((lo, hi))
}

pub fn synth(args: &SynthArgs, ctx: &Context) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.minutes > 0.0 && args.minutes.is_finite(), "--minutes must be positive");
    let profiles = args.profiles.iter().map(|p| ctx.profiles.resolve(p)).collect::<Result<Vec<_>, _>>()?;
    let speech = match args.speech {
        SpeechArg::Auto => SpeechSource::Auto,
        SpeechArg::Procedural => SpeechSource::Procedural,
        SpeechArg::Espeak => SpeechSource::Espeak,
    };
    let options = SynthOptions {
        profiles,
        minutes: args.minutes,
        out: args.out.clone(),
        seed: args.seed,
        speech,
        take_seconds: parse_range(&args.take_seconds)?,
        paired: args.paired,
        all_styles: args.all_styles,
    };
    let bar = Bar(ctx.progress(0, "generating"));
    let manifest = ug_data::synth::synth_corpus(&options, &bar);
    bar.0.finish_and_clear();
    let manifest = manifest?;
    if !ctx.quiet {
        for p in &options.profiles {
            let takes: Vec<_> = manifest.takes.iter().filter(|t| t.profile == p.name).collect();
            let seconds: f64 = takes.iter().map(|t| t.seconds).sum();
            println!("{:<12} {:>4} takes, {:>7.2} min", p.name, takes.len(), seconds / 60.0);
        }
        let source = manifest
            .takes
            .first()
            .map_or("procedural", |t| if t.speech == SpeechSource::Espeak { "espeak-ng" } else { "procedural" });
        let paired = if manifest.paired { ", the same takes on every profile" } else { "" };
        println!("wrote {} ({source} speech, seed {}{paired})", args.out.display(), args.seed);
    }
    Ok(ExitCode::SUCCESS)
}
