//! `unigesture train fgd`, `unigesture eval`, `unigesture bench quality` and `bench metrics`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context as _;
use clap::{Args, ValueEnum};
use ug_data::{Corpus, Split, Style};
use ug_eval::fgd::{FgdConfig, FgdRun};
use ug_eval::load::{
    Layout, PositionReader, common_joints, corpus_positions, edge_positions, pair_by_stem, positions_of_motion,
    read_positions, select_joints,
};
use ug_eval::suite::{GroundTruth, Method, SequenceSummary, SuiteOptions, SuiteResult, evaluate, evaluate_summaries};
use ug_eval::{Positions, Protocol, report};
use ug_generate::diffusion::GenerateOptions;
use ug_generate::{Generator, Request, Speech};
use ug_models::diffusion::Sampler;
use ug_motion::fsutil::write_atomic;
use ug_train::fgd::{FgdData, train_fgd as train_network};

use super::Context;
use super::{FeatureArgs, TrainingArgs};

#[derive(Debug, Args)]
pub struct TrainFgdArgs {
    /// A prepared corpus: its training takes are the ground truth (validation on its val split).
    #[arg(long, value_name = "CORPUS", conflicts_with = "bvh")]
    pub corpus: Option<PathBuf>,
    /// Instead of a corpus, a folder of ground-truth BVH files (every tenth file is held out for
    /// validation).
    #[arg(long, value_name = "DIR")]
    pub bvh: Option<PathBuf>,
    /// The corpus skeleton (default: its first).
    #[arg(long, value_name = "PROFILE")]
    pub skeleton: Option<String>,
    /// Joints of corpus takes: `skeleton` the profile's own joints (the whole body; the default),
    /// `virtual` the layout `generate` writes (33 joints for ZEGGS, as in the reference's
    /// metrics). A network of the skeleton's joints also reads `generate`'s virtual-layout files.
    #[arg(long, value_enum, default_value_t = EvalLayoutArg::Skeleton)]
    pub layout: EvalLayoutArg,
    /// Passes over the training windows (sets the steps unless --steps is given).
    #[arg(long, default_value_t = 100.0)]
    pub epochs: f64,
    /// Frames per window (120 = 4 s, the reference's).
    #[arg(long, default_value_t = 120)]
    pub window: usize,
    /// Slope of the fully connected layers' leaky ReLU: 0.2 (the paper); 1.0 reproduces the
    /// reference's linear layers (Q50).
    #[arg(long, default_value_t = 0.2)]
    pub slope: f64,
    /// Standardise each joint coordinate with the training set's statistics before the network
    /// (default); `false` reads raw centimetres as the reference does.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set, value_name = "BOOL")]
    pub standardise: bool,
    #[command(flatten)]
    pub training: TrainingArgs,
}

/// See [`TrainFgdArgs::layout`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum EvalLayoutArg {
    /// The output layout of `generate` (zero-offset `_virtual` joints at branches).
    Virtual,
    /// The profile's joints.
    Skeleton,
}

/// See [`EvalArgs::protocol`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ProtocolArg {
    /// The paper's definitions with the reference's bugs fixed (30 fps scaling, both wrists,
    /// onsets in motion frames, correct kinetic acceleration).
    Paper,
    /// The reference implementation's numbers, bugs included (×20 fps scaling, its histogram
    /// columns, raw onset indices, the kinetic precedence bug), for comparison with the
    /// published tables.
    Compat,
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Generated motion: a folder of BVH files, optionally named as NAME=DIR (the table's row).
    /// Repeat for several methods.
    #[arg(long, required = true, value_name = "[NAME=]DIR")]
    pub pred: Vec<String>,
    /// The ground-truth BVH folder; files are paired with the predictions by file stem.
    #[arg(long, value_name = "DIR")]
    pub gt: PathBuf,
    /// The speech: WAV files named like the ground truth (for the Beat Align Score).
    #[arg(long, value_name = "DIR")]
    pub audio: Option<PathBuf>,
    /// An FGD network made by `unigesture train fgd` (without it FGD is left out).
    #[arg(long, value_name = "RUN")]
    pub fgd: Option<PathBuf>,
    /// Bootstrap resamples of the sequences for 95% confidence intervals (0: none).
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub bootstrap: usize,
    /// Seed of the bootstrap.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Metric definitions.
    #[arg(long, value_enum, default_value_t = ProtocolArg::Paper)]
    pub protocol: ProtocolArg,
    /// Folder for eval.md, eval.csv, eval.json and speed_histogram.png.
    #[arg(long, value_name = "DIR", default_value = "eval")]
    pub out: PathBuf,
    /// Print the JSON instead of the tables.
    #[arg(long)]
    pub json: bool,
    /// Takes are read and summarised in parts of this many seconds, one part at a time, and the
    /// parts' summaries merged (moments, histograms and FGD windows pooled, averages weighted),
    /// so memory does not grow with the take; a take shorter than two parts is read whole. 0
    /// reads every take whole.
    #[arg(long = "part", value_name = "SECONDS", default_value_t = 300.0)]
    pub part_seconds: f64,
}

#[derive(Debug, Args)]
pub struct QualityArgs {
    /// The prepared corpus whose test split is generated and scored.
    #[arg(long, value_name = "CORPUS")]
    pub corpus: PathBuf,
    /// The diffusion run of the main row (default: the embedded demo model).
    #[arg(long, value_name = "RUN")]
    pub run: Option<PathBuf>,
    /// More rows, such as the ablations: NAME=RUN (a diffusion run). Skeletons a run was not
    /// trained on are left empty in its row.
    #[arg(long = "row", value_name = "NAME=RUN")]
    pub rows: Vec<String>,
    /// An FGD network for a skeleton, as SKELETON=RUN; skeletons without one get a network
    /// trained on the corpus's training split into OUT/fgd-SKELETON (resumed if present).
    #[arg(long = "fgd", value_name = "SKELETON=RUN")]
    pub fgd: Vec<String>,
    /// Steps of those FGD networks (default: 100 epochs).
    #[arg(long, value_name = "N")]
    pub fgd_steps: Option<usize>,
    /// Output folder: per skeleton the generated BVH files and eval.md/csv/json/png, and
    /// quality.md with every table.
    #[arg(long, value_name = "DIR", default_value = "quality")]
    pub out: PathBuf,
    /// Score every test take on this skeleton: other skeletons' takes are compared with their
    /// mocap retargeted to it by the main run's retargeting network (`--target zeggs` is the
    /// reference's protocol). Default: each skeleton on itself.
    #[arg(long, value_name = "SKELETON")]
    pub target: Option<String>,
    /// Metric definitions.
    #[arg(long, value_enum, default_value_t = ProtocolArg::Paper)]
    pub protocol: ProtocolArg,
    /// DDIM steps (a divisor of 1000).
    #[arg(long, default_value_t = 50)]
    pub steps: usize,
    /// Score the main run once per sampler instead, as a comma-separated list of `ddpm` (all
    /// 1000 steps) and `ddimK` (K dividing 1000), e.g. `ddpm,ddim100,ddim50,ddim25,ddim10,ddim5`.
    #[arg(long, value_delimiter = ',', value_name = "LIST")]
    pub samplers: Vec<String>,
    /// Which takes of the corpus are generated and scored: test, val, train or all (`all` for a
    /// corpus made only for evaluation, such as `synth --paired` with another seed).
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Joints the metrics and the FGD networks read: the skeleton's own (default) or the
    /// virtual-joint layout of `generate`.
    #[arg(long, value_enum, default_value_t = EvalLayoutArg::Skeleton)]
    pub layout: EvalLayoutArg,
    /// Seed of generation (the paper's protocol: 123456).
    #[arg(long, default_value_t = 123456)]
    pub seed: u64,
    /// Bootstrap resamples for the 95% confidence intervals (0: none).
    #[arg(long, default_value_t = 200, value_name = "N")]
    pub bootstrap: usize,
    /// For runs trained on WavLM features: the same checkpoint.
    #[command(flatten)]
    pub features: FeatureArgs,
}

fn protocol(p: ProtocolArg) -> Protocol {
    match p {
        ProtocolArg::Paper => Protocol::Paper,
        ProtocolArg::Compat => Protocol::Compat,
    }
}

/// Training and validation sequences of an FGD source (a corpus or a BVH folder).
fn fgd_sequences(config: &FgdConfig, ctx: &Context) -> anyhow::Result<(Vec<Positions>, Vec<Positions>)> {
    let source = Path::new(&config.source);
    if source.join("corpus.json").is_file() {
        let corpus = Corpus::open(source)?;
        let get = |split| -> anyhow::Result<Vec<Positions>> {
            Ok(corpus_positions(&corpus, &config.skeleton, Some(split), config.layout)?
                .into_iter()
                .map(|(_, p)| p)
                .collect())
        };
        return Ok((get(Split::Train)?, get(Split::Val)?));
    }
    let files = ug_eval::load::files_by_stem(source, "bvh")?;
    anyhow::ensure!(!files.is_empty(), "{}: no corpus.json and no .bvh files", source.display());
    let bar = ctx.progress(files.len(), "reading");
    let (mut train, mut val) = (Vec::new(), Vec::new());
    for (i, path) in files.values().enumerate() {
        let p = read_positions(path)?;
        bar.inc(1);
        if i % 10 == 9 { val.push(p) } else { train.push(p) }
    }
    bar.finish_and_clear();
    Ok((train, val))
}

/// The FGD configuration of `train fgd`'s arguments (the run's own with `--resume`).
fn fgd_config(args: &TrainFgdArgs) -> anyhow::Result<FgdConfig> {
    Ok(match (&args.corpus, &args.bvh) {
        (Some(c), _) => {
            let corpus = Corpus::open(c)?;
            let skeleton = match &args.skeleton {
                Some(s) => s.clone(),
                None => corpus.index.skeletons.first().context("the corpus has no skeletons")?.name.clone(),
            };
            let mut config = FgdConfig::paper(Vec::new());
            config.source = c.display().to_string();
            config.skeleton = skeleton;
            config
        }
        (None, Some(dir)) => {
            let mut config = FgdConfig::paper(Vec::new());
            config.source = dir.display().to_string();
            config
        }
        (None, None) => {
            anyhow::ensure!(args.training.resume, "give the ground truth with --corpus CORPUS or --bvh DIR");
            ug_generate::run::RunDir::open(&args.training.run)?.read_toml("config.toml")?
        }
    })
}

pub fn train_fgd(args: &TrainFgdArgs, ctx: &Context) -> anyhow::Result<ExitCode> {
    let t = &args.training;
    let mut config = fgd_config(args)?;
    if !t.resume {
        config.layout = layout_of(args.layout);
        config.window = args.window;
        config.slope = args.slope;
        config.standardise = args.standardise;
    }
    let (train, val) = fgd_sequences(&config, ctx)?;
    let first = train.first().context("no ground-truth sequences to train on")?;
    if !t.resume {
        config.joint_names = first.names.clone();
        config.joints = first.joints();
        config.fit_input(&train);
    }
    for p in train.iter().chain(&val) {
        anyhow::ensure!(
            p.names == config.joint_names,
            "the ground truth mixes skeletons: a sequence has {} joints ({}…), others {}",
            p.joints(),
            p.names.first().cloned().unwrap_or_default(),
            config.joints
        );
    }
    let data = FgdData::from_sequences(&train, &val, &config);
    let default_steps = ((args.epochs * data.train.len() as f64) / config.batch_size as f64).ceil().max(1.0) as usize;
    if !t.resume {
        config.steps = default_steps;
    }
    t.apply(&mut config);
    if !ctx.quiet {
        println!(
            "FGD network: {} joints, {} training windows of {} frames ({} validation), {} steps of {}",
            config.joints,
            data.train.len(),
            config.window,
            data.val.len(),
            config.steps,
            config.batch_size
        );
    }
    let report = ctx.with_step_bar(|bar| train_network(&args.training.run, &config, t.resume, &data, bar))?;
    if !ctx.quiet {
        println!("{}", super::training_summary(&args.training.run, &report));
    }
    Ok(ExitCode::SUCCESS)
}

/// "NAME=VALUE" or "VALUE" (named by `default_name`).
fn named(s: &str, default_name: impl Fn(&str) -> String) -> (String, String) {
    match s.split_once('=') {
        Some((n, v)) if !n.is_empty() => (n.to_string(), v.to_string()),
        _ => (default_name(s), s.to_string()),
    }
}

/// Writes the report files into `out` and prints the tables (or the JSON).
fn write_reports(out: &Path, result: &SuiteResult, json: bool, quiet: bool) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| out.display().to_string())?;
    let text = report::json(result)?;
    for (name, body) in
        [("eval.md", report::markdown(result)), ("eval.csv", report::csv(result)), ("eval.json", text.clone())]
    {
        let path = out.join(name);
        write_atomic(&path, |w| w.write_all(body.as_bytes())).with_context(|| path.display().to_string())?;
    }
    ug_eval::plot::write_histograms(&out.join("speed_histogram.png"), result)?;
    if json {
        println!("{text}");
    } else if !quiet {
        print!("{}", report::text(result));
        println!("written: {}/{{eval.md, eval.csv, eval.json, speed_histogram.png}}", out.display());
    }
    Ok(())
}

/// `--pred` folders by method name, each method's (prediction, ground truth) files by stem, and
/// the stems every method has.
type Pairing = (Vec<(String, PathBuf)>, Vec<BTreeMap<String, (PathBuf, PathBuf)>>, Vec<String>);

fn pair_methods(args: &EvalArgs) -> anyhow::Result<Pairing> {
    let methods: Vec<(String, PathBuf)> = args
        .pred
        .iter()
        .map(|s| {
            let (n, d) = named(s, |d| {
                Path::new(d).file_name().map_or_else(|| d.to_string(), |f| f.to_string_lossy().into_owned())
            });
            (n, PathBuf::from(d))
        })
        .collect();
    let mut paired: Vec<BTreeMap<String, (PathBuf, PathBuf)>> = Vec::new();
    for (name, dir) in &methods {
        let pairing = pair_by_stem(dir, &args.gt)?;
        if !pairing.only_pred.is_empty() {
            tracing::warn!("{name}: {} files without ground truth left out", pairing.only_pred.len());
        }
        paired.push(pairing.pairs.into_iter().map(|(stem, p, g)| (stem, (p, g))).collect());
    }
    let stems: Vec<String> = paired[0].keys().filter(|s| paired.iter().all(|m| m.contains_key(*s))).cloned().collect();
    anyhow::ensure!(
        !stems.is_empty(),
        "no BVH file of {} has a ground-truth file of the same name in {}",
        methods.iter().map(|m| m.1.display().to_string()).collect::<Vec<_>>().join(", "),
        args.gt.display()
    );
    Ok((methods, paired, stems))
}

/// For each method and stem, the indices of the compared joints in its files.
type JointPicks = Vec<Vec<Vec<usize>>>;

/// The ground-truth joints compared (those every method's motions have, by name) and, for each
/// method and stem, the indices of those joints in its files: from the files' headers.
fn compared_joints(
    stems: &[String],
    methods: &[(String, PathBuf)],
    paired: &[BTreeMap<String, (PathBuf, PathBuf)>],
) -> anyhow::Result<(Vec<usize>, JointPicks)> {
    let names_of = |p: &Path| PositionReader::open(p).map(|r| r.names()).map_err(anyhow::Error::from);
    let gt_names = names_of(&paired[0][&stems[0]].1)?;
    for stem in stems {
        anyhow::ensure!(
            names_of(&paired[0][stem].1)? == gt_names,
            "{stem}: the ground-truth files have different skeletons"
        );
    }
    let mut pred_names = Vec::new();
    let mut keep: Vec<usize> = (0..gt_names.len()).collect();
    for ((name, _), files) in methods.iter().zip(paired) {
        let names: Vec<Vec<String>> = stems.iter().map(|s| names_of(&files[s].0)).collect::<anyhow::Result<_>>()?;
        let (_, gi) = common_joints(&names[0], &gt_names).map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
        keep.retain(|j| gi.contains(j));
        pred_names.push(names);
    }
    let kept: Vec<String> = keep.iter().map(|&j| gt_names[j].clone()).collect();
    if keep.len() < gt_names.len() {
        tracing::warn!(
            "comparing the {} of {} ground-truth joints that every prediction has",
            keep.len(),
            gt_names.len()
        );
    }
    let mut picks = Vec::new();
    for ((name, _), names) in methods.iter().zip(pred_names) {
        let mut per_stem = Vec::new();
        for (stem, n) in stems.iter().zip(names) {
            let (pi, _) = common_joints(&n, &kept).map_err(|e| anyhow::anyhow!("{name}/{stem}: {e}"))?;
            anyhow::ensure!(pi.len() == kept.len(), "{name}/{stem}: lacks some of the compared joints");
            per_stem.push(pi);
        }
        picks.push(per_stem);
    }
    Ok((keep, picks))
}

/// Parts a take of `seconds` is read in: `part_seconds` each, the last up to twice that (one
/// part for a take shorter than two, or with `part_seconds` 0).
fn parts_of(seconds: f64, part_seconds: f64) -> usize {
    if part_seconds > 0.0 { ((seconds / part_seconds).floor() as usize).max(1) } else { 1 }
}

/// Summarises one stem part by part: the ground truth, the speech's onsets (with `wav`) and
/// each method's motion, holding one part at a time.
#[allow(clippy::too_many_arguments)]
fn summarise_stem(
    stem: &str,
    files: &[(PathBuf, PathBuf)],
    method_names: &[&str],
    keep: &[usize],
    picks: &[&[usize]],
    wav: Option<&Path>,
    part_seconds: f64,
    options: &SuiteOptions,
    on_part: &dyn Fn(),
) -> anyhow::Result<SequenceSummary> {
    let mut gt_reader = PositionReader::open(&files[0].1)?;
    let mut readers: Vec<PositionReader> =
        files.iter().map(|(p, _)| PositionReader::open(p)).collect::<Result<_, _>>()?;
    let mut speech = wav.map(ug_audio::SpeechReader::open).transpose()?;
    let parts = parts_of(gt_reader.seconds(), part_seconds);
    let mut summary: Option<SequenceSummary> = None;
    let mut samples_read = 0usize;
    for k in 0..parts {
        let until = (k + 1 < parts).then(|| (k + 1) as f64 * part_seconds);
        let positions = gt_reader.read_until(until)?;
        if parts == 1 && positions.frames() < 4 {
            anyhow::bail!("{}: {} frames; the metrics need at least 4", files[0].1.display(), positions.frames());
        }
        let onsets = match &mut speech {
            Some(reader) => {
                let want = until.map_or(usize::MAX, |t| (t * 16_000.0).round() as usize - samples_read);
                let samples = reader.read(want)?;
                samples_read += samples.len();
                Some(ug_audio::onset::pick_onsets(&ug_audio::onset::onset_envelope(&samples, 16_000.0)))
            }
            None => None,
        };
        let gt = GroundTruth { name: stem.to_string(), positions: select_joints(&positions, keep), onsets };
        let mut preds = Vec::new();
        for ((reader, pick), name) in readers.iter_mut().zip(picks).zip(method_names) {
            let p = reader.read_until(until)?;
            if p.frames() < 4 {
                anyhow::bail!(
                    "{name}/{stem}: the motion ends {:.1} s into the take, before the ground truth's part from {:.1} s; evaluate motions of about the ground truth's length",
                    reader.seconds(),
                    k as f64 * part_seconds
                );
            }
            preds.push(select_joints(&p, pick));
        }
        let refs: Vec<&Positions> = preds.iter().collect();
        let part = SequenceSummary::new(&gt, &refs, options)?;
        summary = Some(match summary {
            Some(s) => s.merge(part),
            None => part,
        });
        on_part();
    }
    summary.context("no parts")
}

pub fn eval(args: &EvalArgs, ctx: &Context) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        args.part_seconds == 0.0 || args.part_seconds >= 1.0,
        "--part {}: give the part length in seconds, at least 1 (0: every take whole)",
        args.part_seconds
    );
    let (methods, paired, stems) = pair_methods(args)?;
    let (keep, picks) = compared_joints(&stems, &methods, &paired)?;
    let wavs = match &args.audio {
        Some(dir) => Some(ug_eval::load::files_by_stem(dir, "wav")?),
        None => None,
    };
    let fgd = match &args.fgd {
        Some(p) => Some(FgdRun::open(p)?),
        None => None,
    };
    let options = SuiteOptions {
        protocol: protocol(args.protocol),
        fgd: fgd.as_ref(),
        bootstrap: args.bootstrap,
        seed: args.seed,
    };
    let mut parts = 0;
    for stem in &stems {
        parts += parts_of(PositionReader::open(&paired[0][stem].1)?.seconds(), args.part_seconds);
    }
    let bar = ctx.progress(parts, "evaluating");
    let clock = Instant::now();
    let method_names: Vec<&str> = methods.iter().map(|(n, _)| n.as_str()).collect();
    let mut summaries = Vec::new();
    for (i, stem) in stems.iter().enumerate() {
        let wav = match &wavs {
            Some(w) => Some(w.get(stem).with_context(|| {
                format!(
                    "no {stem}.wav in {} for the Beat Align Score",
                    args.audio.as_deref().unwrap_or(Path::new("")).display()
                )
            })?),
            None => None,
        };
        let files: Vec<(PathBuf, PathBuf)> = paired.iter().map(|m| m[stem].clone()).collect();
        let stem_picks: Vec<&[usize]> = picks.iter().map(|p| p[i].as_slice()).collect();
        let part_seconds = args.part_seconds;
        summaries.push(summarise_stem(
            stem,
            &files,
            &method_names,
            &keep,
            &stem_picks,
            wav.map(PathBuf::as_path),
            part_seconds,
            &options,
            &|| bar.inc(1),
        )?);
    }
    bar.finish_and_clear();
    let names: Vec<String> = methods.iter().map(|(n, _)| n.clone()).collect();
    let mut result = evaluate_summaries(&names, summaries, keep.len(), &options)?;
    tracing::info!("read and computed in {:.2} s", clock.elapsed().as_secs_f64());
    if args.fgd.is_none() {
        result.notes.push("for FGD, pass an FGD network made by `unigesture train fgd` with --fgd RUN".into());
    }
    if args.audio.is_none() {
        result.notes.push("for the Beat Align Score, pass the speech with --audio DIR".into());
    }
    write_reports(&args.out, &result, args.json, ctx.quiet)?;
    Ok(ExitCode::SUCCESS)
}

/// The FGD network of one skeleton for `bench quality`: given, already trained in the output
/// folder, or trained now.
fn quality_fgd(
    corpus_path: &Path,
    skeleton: &str,
    given: &BTreeMap<String, PathBuf>,
    out: &Path,
    steps: Option<usize>,
    layout: Layout,
    ctx: &Context,
) -> anyhow::Result<FgdRun> {
    if let Some(p) = given.get(skeleton) {
        return Ok(FgdRun::open(p)?);
    }
    let name = match layout {
        Layout::Skeleton => format!("fgd-{skeleton}"),
        Layout::Virtual => format!("fgd-{skeleton}-virtual"),
    };
    let run = out.join(name);
    if run.join(ug_generate::weights::WEIGHTS).is_file() {
        return Ok(FgdRun::open(&run)?);
    }
    let resume = run.join("config.toml").is_file();
    let mut config = if resume {
        ug_generate::run::RunDir::open(&run)?.read_toml("config.toml")?
    } else {
        FgdConfig::paper(Vec::new())
    };
    config.source = corpus_path.display().to_string();
    config.skeleton = skeleton.to_string();
    config.layout = layout;
    let (train, val) = fgd_sequences(&config, ctx)?;
    let first =
        train.first().with_context(|| format!("skeleton '{skeleton}' has no training takes for the FGD network"))?;
    config.joint_names = first.names.clone();
    config.joints = first.joints();
    if !resume {
        config.fit_input(&train);
    }
    let data = FgdData::from_sequences(&train, &val, &config);
    config.steps = steps.unwrap_or_else(|| (100 * data.train.len()).div_ceil(config.batch_size).max(1));
    if !ctx.quiet {
        println!("training the FGD network of '{skeleton}' ({} steps) into {}", config.steps, run.display());
    }
    ctx.with_step_bar(|bar| train_network(&run, &config, resume, &data, bar))?;
    Ok(FgdRun::open(&run)?)
}

fn slug(name: &str) -> String {
    name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' { c.to_ascii_lowercase() } else { '_' }).collect()
}

/// One table of `bench quality`: the skeleton every row is decoded to and its ground truth.
struct Section {
    skeleton: String,
    gt: Vec<GroundTruth>,
    /// 16 kHz speech and style of each take.
    speech: Vec<(Speech, Style)>,
    notes: Vec<String>,
}

/// The takes of `split` (all takes when None) scored on `target`, as positions in `layout`: its
/// own takes' mocap and, with `retarget`, the other skeletons' takes retargeted onto it by that
/// retargeting network (E_A → D_B).
fn section(
    corpus: &Corpus,
    target: &str,
    retarget: Option<&ug_generate::retarget::RetargetRun>,
    split: Option<Split>,
    layout: Layout,
) -> anyhow::Result<Section> {
    let own = ug_eval::load::corpus_skeleton(corpus, target)?;
    let mut out = Section { skeleton: target.to_string(), gt: Vec::new(), speech: Vec::new(), notes: Vec::new() };
    for take in corpus.index.takes.iter().filter(|t| split.is_none_or(|s| t.split == s)) {
        let data = corpus.load_take(take)?;
        let positions = if take.skeleton == target {
            edge_positions(&data.motion, &own, layout)
        } else {
            let Some(net) = retarget else { continue };
            let (Some(src), Some(dst)) = (net.skeleton_index(&take.skeleton), net.skeleton_index(target)) else {
                out.notes.push(format!(
                    "take '{}' of '{}' left out: the network cannot retarget it",
                    take.name, take.skeleton
                ));
                continue;
            };
            let sk = net.skeletons[dst].spec.skeleton()?;
            edge_positions(&net.retarget(src, dst, &data.motion), &sk, layout)
        }
        .map_err(|e| anyhow::anyhow!("take '{}': {e}", take.name))?;
        let onsets = ug_audio::onset::pick_onsets(&ug_audio::onset::onset_envelope(&data.audio, 16_000.0));
        out.speech
            .push((Speech { samples: data.audio }, Style::ALL.get(take.style).copied().unwrap_or(Style::Neutral)));
        out.gt.push(GroundTruth { name: format!("{}_{}", take.skeleton, take.name), positions, onsets: Some(onsets) });
    }
    Ok(out)
}

/// A sampler named as in `--samplers`: `ddpm` (all 1000 steps) or `ddimK` (K a divisor of 1000).
fn parse_sampler(s: &str) -> anyhow::Result<Sampler> {
    let t = s.trim().to_ascii_lowercase();
    if t == "ddpm" || t == "ddpm1000" {
        return Ok(Sampler::Ddpm);
    }
    if let Some(r) = t.strip_prefix("distilled") {
        let k: usize = r
            .trim_start_matches(['-', ':'])
            .parse()
            .with_context(|| format!("--samplers: '{s}' is not distilledK (for example distilled4)"))?;
        anyhow::ensure!((1..=1000).contains(&k), "--samplers: distilled steps {k} must be 1 to 1000");
        return Ok(Sampler::Distilled { steps: k });
    }
    let k: usize = t
        .strip_prefix("ddim")
        .map(|r| r.trim_start_matches(['-', ':']))
        .and_then(|r| r.parse().ok())
        .with_context(|| format!("--samplers: '{s}' is not ddpm, ddimK or distilledK (for example ddim50)"))?;
    anyhow::ensure!(k > 0 && 1000 % k == 0, "--samplers: DDIM steps {k} must divide 1000");
    Ok(Sampler::Ddim { steps: k, eta: 0.0 })
}

/// One row of `bench quality`: a run, with or without its VQ-VAE, sampled one way.
struct QualityRow<'a> {
    name: String,
    run: &'a Generator,
    use_vq: bool,
    sampler: Sampler,
}

/// The rows: the main run's (with and without its VQ-VAE, or once per `--samplers` entry), then
/// one per `--row`.
fn quality_rows<'a>(runs: &'a [(String, Generator)], samplers: &[Sampler], default: Sampler) -> Vec<QualityRow<'a>> {
    let mut rows = Vec::new();
    for (i, (name, run)) in runs.iter().enumerate() {
        let row = |name: String, use_vq: bool, sampler: Sampler| QualityRow { name, run, use_vq, sampler };
        let has_vq = run.run().vq.is_some();
        if i == 0 && !samplers.is_empty() {
            let what = if has_vq { "without RL" } else { "without RL and VQ-VAE" };
            for s in samplers {
                rows.push(row(format!("{name} ({what}, {})", s.label()), has_vq, *s));
            }
            continue;
        }
        // A run with a VQ-VAE gives the "without RL" row and, with the VQ-VAE switched off, the
        // "without RL and VQ-VAE" row; the main run's rows are named by them.
        let label = |what: &str| if i == 0 { format!("{name} ({what})") } else { name.clone() };
        if has_vq {
            rows.push(row(label("without RL"), true, default));
            if i == 0 {
                rows.push(row(label("without RL and VQ-VAE"), false, default));
            }
        } else {
            rows.push(row(label("without RL and VQ-VAE"), false, default));
        }
    }
    rows
}

pub(crate) fn split_arg(s: &str) -> anyhow::Result<Option<Split>> {
    Ok(match s {
        "all" => None,
        "train" => Some(Split::Train),
        "val" => Some(Split::Val),
        "test" => Some(Split::Test),
        other => anyhow::bail!("--split {other}: use test, val, train or all"),
    })
}

fn layout_of(l: EvalLayoutArg) -> Layout {
    match l {
        EvalLayoutArg::Virtual => Layout::Virtual,
        EvalLayoutArg::Skeleton => Layout::Skeleton,
    }
}

/// Generates every take of a section with one row and returns the positions in `layout`,
/// writing the BVH files into `folder`.
fn generate_row(
    row: &QualityRow,
    sec: &Section,
    args: &QualityArgs,
    wavlm: Option<&ug_generate::features::WavLmFeatures>,
    folder: &Path,
    ctx: &Context,
) -> anyhow::Result<Option<Vec<Positions>>> {
    let Ok(k) = row.run.skeleton(&sec.skeleton) else { return Ok(None) };
    std::fs::create_dir_all(folder).with_context(|| folder.display().to_string())?;
    let bar = ctx.progress(sec.gt.len(), &format!("{} / {}", sec.skeleton, row.name));
    let mut seqs = Vec::new();
    // A compat row runs WavLM on each window's speech, with the waveform as it is.
    let window_wavlm = match wavlm {
        Some(w) if row.run.run().is_compat() => {
            let w = ug_generate::features::WavLmFeatures::open(&w.path, None, Some(false))?;
            anyhow::ensure!(
                row.run.run().config.features == w.spec(),
                "row '{}' was made on {}, not on {}",
                row.name,
                row.run.run().config.features.describe(),
                w.spec().describe()
            );
            Some(ug_generate::diffusion::WindowWavlm(std::sync::Arc::new(w)))
        }
        _ => None,
    };
    for (g, (speech, style)) in sec.gt.iter().zip(&sec.speech) {
        let audio_features = match (&row.run.run().config.features, wavlm) {
            (ug_generate::features::FeatureSpec::Fbank96, _) => None,
            _ if window_wavlm.is_some() => None,
            (spec, Some(w)) if *spec == w.spec() => {
                let cache = args.out.join("features");
                Some(std::sync::Arc::new(w.features(&speech.samples, &cache)?.0))
            }
            (spec, _) => anyhow::bail!(
                "row '{}' was trained on {}: pass that checkpoint with --features wavlm:PATH",
                row.name,
                spec.describe()
            ),
        };
        let options = GenerateOptions {
            skeleton: k,
            style: *style,
            seed: args.seed,
            sampler: row.sampler,
            use_vq: row.use_vq,
            audio_features,
            window_wavlm: window_wavlm.clone(),
            ..GenerateOptions::default()
        };
        let request = Request { options, layout: layout_of(args.layout), ..Request::default() };
        let output = row.run.generate(speech, &request, &|_, _| {})?;
        output.write_bvh(folder.join(format!("{}.bvh", g.name)))?;
        seqs.push(positions_of_motion(&output.motion));
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(Some(seqs))
}

/// The models of `bench quality`: the main run (or the demo model), then one per `--row`.
fn quality_runs(args: &QualityArgs) -> anyhow::Result<Vec<(String, Generator)>> {
    let main = super::diffusion::open_generator(args.run.as_deref())?;
    let main_name = if args.run.is_some() { "this run" } else { "demo model" };
    let mut runs = vec![(main_name.to_string(), main)];
    for r in &args.rows {
        let (name, path) = named(r, |s| s.to_string());
        runs.push((name, Generator::open(Path::new(&path))?));
    }
    Ok(runs)
}

/// The opening paragraph of `quality.md`.
fn quality_header(args: &QualityArgs, samplers: &[Sampler], layout: Layout) -> String {
    let protocol_text = match &args.target {
        Some(t) => format!(
            "every take scored on '{t}': its own takes against their mocap, the other skeletons' takes against their mocap retargeted to '{t}' by the main run's retargeting network (the reference's protocol with --target zeggs)"
        ),
        None => "per-dataset protocol (each skeleton decoded to itself and compared with its own mocap)".into(),
    };
    let sampling = if samplers.is_empty() { format!("DDIM-{}", args.steps) } else { "the sampler of each row".into() };
    format!(
        "# Quality tables\n\nCorpus `{}`, split {}, {protocol_text}; {sampling} with seed {}, metric protocol '{}', joints in the {:?} layout, {} bootstrap resamples. The full model row needs the reinforcement-learning stage; a run with a VQ-VAE gives the 'without RL' row and, with the VQ-VAE switched off, the 'without RL and VQ-VAE' row.\n\n",
        args.corpus.display(),
        args.split,
        args.seed,
        protocol(args.protocol).name(),
        layout,
        args.bootstrap
    )
}

/// Scores every row on one section, writes its reports and returns its Markdown.
fn quality_section(
    sec: &Section,
    rows: &[QualityRow],
    fgd: &FgdRun,
    args: &QualityArgs,
    wavlm: Option<&ug_generate::features::WavLmFeatures>,
    ctx: &Context,
) -> anyhow::Result<String> {
    let dir = args.out.join(&sec.skeleton);
    let mut methods = Vec::new();
    let mut notes = sec.notes.clone();
    for row in rows {
        match generate_row(row, sec, args, wavlm, &dir.join(slug(&row.name)), ctx)? {
            Some(sequences) => methods.push(Method { name: row.name.clone(), sequences }),
            None => notes.push(format!("'{}' was not trained on '{}'", row.name, sec.skeleton)),
        }
    }
    let options =
        SuiteOptions { protocol: protocol(args.protocol), fgd: Some(fgd), bootstrap: args.bootstrap, seed: 0 };
    let mut result = evaluate(&sec.gt, &methods, &options)?;
    result.notes.extend(notes);
    if !ctx.quiet {
        println!("\n== {} ({} takes) ==", sec.skeleton, sec.gt.len());
    }
    write_reports(&dir, &result, false, ctx.quiet)?;
    let md = report::markdown(&result);
    Ok(format!("## {}\n\n{}\n", sec.skeleton, md.trim_start_matches("# Evaluation\n\n")))
}

pub fn quality(args: &QualityArgs, ctx: &Context) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.steps > 0 && 1000 % args.steps == 0, "--steps {} must divide 1000", args.steps);
    let samplers = args.samplers.iter().map(|s| parse_sampler(s)).collect::<anyhow::Result<Vec<_>>>()?;
    let split = split_arg(&args.split)?;
    let layout = layout_of(args.layout);
    let corpus = Corpus::open(&args.corpus)?;
    let runs = quality_runs(args)?;
    let rows = quality_rows(&runs, &samplers, Sampler::Ddim { steps: args.steps, eta: 0.0 });
    let given: BTreeMap<String, PathBuf> =
        args.fgd.iter().map(|s| named(s, |_| String::new())).map(|(k, v)| (k, PathBuf::from(v))).collect();
    let sections = match &args.target {
        Some(t) => vec![section(&corpus, t, Some(&runs[0].1.run().retarget), split, layout)?],
        None => corpus
            .index
            .skeletons
            .iter()
            .map(|s| section(&corpus, &s.name, None, split, layout))
            .collect::<anyhow::Result<Vec<_>>>()?,
    };
    let wavlm = super::wavlm_features(&args.features)?;
    let mut summary = quality_header(args, &samplers, layout);
    for sec in sections {
        if sec.gt.is_empty() {
            summary.push_str(&format!("## {}\n\nNo takes in split {}.\n\n", sec.skeleton, args.split));
            continue;
        }
        let fgd = quality_fgd(&args.corpus, &sec.skeleton, &given, &args.out, args.fgd_steps, layout, ctx)?;
        summary.push_str(&quality_section(&sec, &rows, &fgd, args, wavlm.as_ref(), ctx)?);
    }
    std::fs::create_dir_all(&args.out).with_context(|| args.out.display().to_string())?;
    let path = args.out.join("quality.md");
    write_atomic(&path, |w| w.write_all(summary.as_bytes())).with_context(|| path.display().to_string())?;
    if !ctx.quiet {
        println!("written: {}", path.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// A synthetic 30 fps motion of `joints` joints (wrists, feet and root named) for timings.
fn synthetic(frames: usize, joints: usize, seed: f64) -> Positions {
    let mut names: Vec<String> = (0..joints).map(|j| format!("Joint{j}")).collect();
    for (i, n) in ["Hips", "LeftFoot", "RightFoot", "LeftHand", "RightHand"].iter().enumerate() {
        if i < joints {
            names[i] = n.to_string();
        }
    }
    let mut data = Vec::with_capacity(frames * joints * 3);
    for t in 0..frames {
        let s = t as f64 / 30.0;
        for j in 0..joints {
            for a in 0..3 {
                let f = 0.3 + 0.07 * ((j * 3 + a) % 11) as f64;
                data.push(5.0 * (std::f64::consts::TAU * f * s + seed + j as f64).sin() + 10.0 * a as f64);
            }
        }
    }
    Positions::new(30.0, names, data)
}

/// Prints the wall time of `f` under `name`.
fn time(name: &str, f: &mut dyn FnMut()) {
    let t = Instant::now();
    f();
    let s = t.elapsed().as_secs_f64();
    println!("{name:<32} {:9.1} ms", s * 1e3);
}

/// Times each metric but FGD on its own.
fn time_metrics(pred: &[Positions], gt: &[Positions]) {
    use ug_eval::{beat, cca, hellinger, kinetic, skating, smoothness};
    let pairs: Vec<(&Positions, &Positions)> = pred.iter().zip(gt).collect();
    time("global CCA", &mut || {
        std::hint::black_box(cca::global_cca(&pairs));
    });
    time("CCA per sequence", &mut || {
        std::hint::black_box(cca::per_sequence_cca(&pairs));
    });
    time("kinetic features + diversity", &mut || {
        let f: Vec<Vec<f64>> = pred.iter().map(|p| kinetic::kinetic_features(p, Protocol::Paper)).collect();
        let (m, s) = kinetic::normaliser(&f);
        std::hint::black_box(kinetic::diversity(&f, (&m, &s)));
    });
    time("average jerk + acceleration", &mut || {
        for p in pred {
            std::hint::black_box((smoothness::average_jerk(p, 30.0), smoothness::average_acceleration(p, 30.0)));
        }
    });
    time("speed histograms + Hellinger", &mut || {
        let c: Vec<Vec<f64>> = pred.iter().map(|p| hellinger::joint_histograms(p, 30.0)[3].clone()).collect();
        std::hint::black_box(hellinger::hellinger(&c[0], &c[1]));
    });
    time("motion beats + Beat Align", &mut || {
        for p in pred {
            let b = beat::motion_beats(p);
            std::hint::black_box(beat::beat_align(&[15.0, 300.0, 900.0], &b));
        }
    });
    time("foot skating", &mut || {
        for p in pred {
            std::hint::black_box(skating::foot_skating(p, &skating::foot_joints(p), 30.0));
        }
    });
}

pub fn bench_metrics(minutes: f64, joints: usize) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(joints >= 7, "--joints must be at least 7");
    let per = 1800; // one-minute sequences
    let n = ((minutes * 1800.0) as usize).div_ceil(per).max(2);
    let gt: Vec<Positions> = (0..n).map(|i| synthetic(per, joints, i as f64)).collect();
    let pred: Vec<Positions> = (0..n).map(|i| synthetic(per, joints, i as f64 + 0.5)).collect();
    println!(
        "{n} sequences of 1 min ({} frames, {:.1} min at 30 fps), {joints} joints; {} threads available",
        n * per,
        (n * per) as f64 / 1800.0,
        rayon::current_num_threads()
    );
    time_metrics(&pred, &gt);
    let net = FgdRun::untrained(FgdConfig::paper(gt[0].names.clone()), 1);
    let mut feats = (Vec::new(), Vec::new());
    time("FGD features (paper network)", &mut || {
        feats = (
            pred.iter().flat_map(|p| net.features(p).unwrap_or_default()).collect::<Vec<_>>(),
            gt.iter().flat_map(|p| net.features(p).unwrap_or_default()).collect::<Vec<_>>(),
        );
    });
    time("Fréchet distance (32-d)", &mut || {
        std::hint::black_box(ug_eval::frechet::frechet_of_features(&feats.0, &feats.1));
    });
    let g: Vec<GroundTruth> = gt
        .iter()
        .enumerate()
        .map(|(i, p)| GroundTruth { name: i.to_string(), positions: p.clone(), onsets: Some(vec![10, 100, 500]) })
        .collect();
    let methods = [Method { name: "pred".into(), sequences: pred.clone() }];
    for bootstrap in [0, 100] {
        let options = SuiteOptions { protocol: Protocol::Paper, fgd: Some(&net), bootstrap, seed: 0 };
        let mut r = Ok(());
        time(&format!("whole suite, bootstrap {bootstrap}"), &mut || {
            r = evaluate(&g, &methods, &options).map(drop);
        });
        r?;
    }
    Ok(ExitCode::SUCCESS)
}
