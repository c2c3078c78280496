//! `unigesture train retarget`, `retarget`, `encode`, `eval-retarget`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;
use clap::Args;
use indicatif::ProgressBar;
use ug_data::Corpus;
use ug_data::representation::{edge_frames, edge_motion};
use ug_generate::retarget::RetargetRun;
use ug_motion::ops::{apply_profile, resample, unify_with};
use ug_motion::{ReadOptions, WriteOptions, read_bvh, write_bvh};
use ug_train::retarget::encode::encode_corpus;
use ug_train::retarget::eval::{PARTS, PartErrors, RetargetEval, evaluate};
use ug_train::retarget::{Losses, RetargetTrainConfig, TrainProgress, train_retarget_on};

use super::Context;
use super::{OutputLayout, TrainingArgs};

/// The loss weights `train retarget` may change from the preset's.
#[derive(Debug, Args)]
pub struct LossWeightArgs {
    /// Weight of the latent alignment term, which matches the mean and spread of every latent
    /// channel across skeletons so that one skeleton's latent decodes correctly on another
    /// (default 1; 0 trains with the paper's four terms alone).
    #[arg(long, value_name = "W")]
    pub align_weight: Option<f64>,
    /// Weight of the cross-skeleton end-effector position term: hands, head and feet of the
    /// retargeted motion where the source's are, measured along each chain and divided by the
    /// chain's length (default 1).
    #[arg(long, value_name = "W")]
    pub ee_position_weight: Option<f64>,
    /// Weight of the latent consistency (cycle) term (default: the paper's 1).
    #[arg(long, value_name = "W")]
    pub cycle_weight: Option<f64>,
}

#[derive(Debug, Args)]
pub struct TrainRetargetArgs {
    /// The prepared corpus.
    #[arg(long, value_name = "CORPUS", required_unless_present = "resume")]
    pub corpus: Option<PathBuf>,
    /// Network sizes and defaults: `paper` (4 → 8 → 16 channels per node, batch 256) or `tiny`.
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// Latent channels per body node (default: the preset's, paper 16 and tiny 8); the primal
    /// latent is 7 × N wide. A narrower latent leaves the skeletons' encoders less room to write
    /// what only their own decoder reads (see `eval-retarget`'s skeleton probe).
    #[arg(long, value_name = "N")]
    pub latent_channels: Option<usize>,
    #[command(flatten)]
    pub weights: LossWeightArgs,
    /// Train data-parallel on these devices, e.g. `gpu:0,gpu:1` (each skeleton's batch is split
    /// between them; burn gathers the gradients). Default: the one device of --device.
    #[arg(long, value_name = "LIST")]
    pub devices: Option<String>,
    #[command(flatten)]
    pub training: TrainingArgs,
}

#[derive(Debug, Args)]
pub struct RetargetNetArgs {
    /// The motion to retarget (any skeleton the run was trained on).
    pub input: PathBuf,
    /// The retargeting run.
    #[arg(long, value_name = "RUN")]
    pub run: PathBuf,
    /// The target skeleton (a profile name the run was trained on).
    #[arg(long, value_name = "PROFILE")]
    pub to: String,
    /// Where to write the result.
    pub output: PathBuf,
    /// The input's skeleton (default: the run's profile that matches it).
    #[arg(long, value_name = "PROFILE")]
    pub from: Option<String>,
    /// Output layout: `virtual` writes the decoder's output exactly (SPEC §2.9: a zero-offset
    /// joint before each child of a branching joint); `skeleton` writes the target's own joints.
    #[arg(long, value_enum, default_value_t = OutputLayout::Virtual)]
    pub layout: OutputLayout,
}

#[derive(Debug, Args)]
pub struct EncodeArgs {
    /// The prepared corpus.
    #[arg(long, value_name = "CORPUS")]
    pub corpus: PathBuf,
    /// The retargeting run.
    #[arg(long, value_name = "RUN")]
    pub run: PathBuf,
    /// Output folder (default: RUN/latents).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Encode only this skeleton's takes (repeat for several; default: every skeleton of the
    /// run), e.g. for a single-skeleton diffusion model to compare with the unified one.
    #[arg(long = "skeleton", value_name = "PROFILE")]
    pub skeletons: Vec<String>,
}

#[derive(Debug, Args)]
pub struct EvalRetargetArgs {
    /// The prepared corpus.
    #[arg(long, value_name = "CORPUS")]
    pub corpus: PathBuf,
    /// The retargeting run.
    #[arg(long, value_name = "RUN")]
    pub run: PathBuf,
    /// Which takes: test, val, train or all.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

struct Bar(ProgressBar);

impl TrainProgress for Bar {
    fn start(&self, step: usize, total: usize) {
        super::start_steps(&self.0, step, total);
    }
    fn step(&self, step: usize, l: &Losses) {
        self.0.set_position(step as u64);
        self.0.set_message(format!(
            "rec {:.4} latent {:.4} ee {:.4} adv {:.3} disc {:.3} align {:.4} ee_pos {:.4}",
            l.rec, l.latent, l.ee, l.adv, l.disc, l.align, l.ee_pos
        ));
    }
    fn checkpoint(&self, step: usize, path: &Path) {
        self.0.println(format!("step {step}: checkpoint {}", path.display()));
    }
}

pub fn train(args: &TrainRetargetArgs, ctx: &Context) -> anyhow::Result<ExitCode> {
    let devices = super::training_devices(args.devices.as_deref())?;
    let corpus = args.corpus.as_ref().map(|c| c.display().to_string()).unwrap_or_default();
    let mut config = RetargetTrainConfig::preset(&args.preset, &corpus)
        .with_context(|| format!("unknown preset '{}' (use paper or tiny)", args.preset))?;
    let t = &args.training;
    t.apply(&mut config);
    if let Some(n) = args.latent_channels {
        anyhow::ensure!(n > 0, "--latent-channels must be at least 1");
        config.model.motion_channels[2] = n;
    }
    if let Some(w) = args.weights.align_weight {
        config.weights.align = w;
    }
    if let Some(w) = args.weights.ee_position_weight {
        config.weights.ee_pos = w;
    }
    if let Some(w) = args.weights.cycle_weight {
        config.weights.latent = w;
    }
    anyhow::ensure!(
        [config.weights.align, config.weights.ee_pos, config.weights.latent].iter().all(|w| w.is_finite() && *w >= 0.0),
        "--align-weight, --ee-position-weight and --cycle-weight must be finite and not negative"
    );
    let progress = Bar(ctx.training_bar());
    let report = train_retarget_on(&args.training.run, &config, t.resume, &progress, &devices);
    progress.0.finish_and_clear();
    let report = report?;
    if !ctx.quiet {
        let last = report.losses.last().map(|(_, v)| v.clone()).unwrap_or_default();
        let named: Vec<String> = Losses::NAMES.iter().zip(&last).map(|(n, v)| format!("{n} {v:.4}")).collect();
        println!(
            "{}: {} steps from step {} in {:.1} s ({:.2} steps/s); last losses: {}",
            args.training.run.display(),
            report.steps_run,
            report.started_at,
            report.seconds,
            report.steps_run as f64 / report.seconds.max(1e-9),
            named.join(", ")
        );
        println!(
            "losses: {}, curves: {}",
            args.training.run.join("losses.csv").display(),
            args.training.run.join("losses.png").display()
        );
    }
    Ok(ExitCode::SUCCESS)
}

pub fn retarget(args: &RetargetNetArgs, _ctx: &Context) -> anyhow::Result<ExitCode> {
    let run = RetargetRun::open(&args.run)?;
    let dst = run
        .skeleton_index(&args.to)
        .with_context(|| format!("the run knows the skeletons {}, not '{}'", run.skeleton_names(), args.to))?;
    let file = read_bvh(&args.input, &ReadOptions::default())?;
    let src = match &args.from {
        Some(n) => run
            .skeleton_index(n)
            .with_context(|| format!("the run knows the skeletons {}, not '{n}'", run.skeleton_names()))?,
        None => run
            .skeletons
            .iter()
            .position(|s| s.spec.profile.missing_joints(file.motion.skeleton()).is_empty())
            .with_context(|| {
                format!(
                    "{} matches none of the run's skeletons ({}); pass --from",
                    args.input.display(),
                    run.skeleton_names()
                )
            })?,
    };
    let profile = &run.skeletons[src].spec.profile;
    let kept = apply_profile(&file.motion, profile)?;
    let (unified, _) = unify_with(&kept, profile, run.unification())?;
    let mut motion = resample(&unified, 30.0)?;
    let frames = motion.frames() / 4 * 4;
    anyhow::ensure!(
        frames >= 4,
        "{}: too short to retarget ({} frames at 30 fps)",
        args.input.display(),
        motion.frames()
    );
    motion.truncate(frames);
    let out = run.retarget(src, dst, &edge_frames(&motion));
    let target = run.skeletons[dst].spec.skeleton()?;
    let written = edge_motion(&out, &target, args.layout.into())?;
    write_bvh(&args.output, &written, &WriteOptions::default())?;
    println!(
        "{} → {}: {} frames from '{}' to '{}' (run step {}, {} joints written)",
        args.input.display(),
        args.output.display(),
        frames,
        run.skeletons[src].spec.name,
        run.skeletons[dst].spec.name,
        run.step,
        written.joints()
    );
    Ok(ExitCode::SUCCESS)
}

pub fn encode(args: &EncodeArgs, ctx: &Context) -> anyhow::Result<ExitCode> {
    let run = RetargetRun::open(&args.run)?;
    let corpus = Corpus::open(&args.corpus)?;
    let out = args.out.clone().unwrap_or_else(|| args.run.join("latents"));
    let bar = ctx.progress(corpus.index.takes.len(), "encoding");
    let index = encode_corpus(&run, &args.run, &corpus, &out, &args.skeletons, &|_| bar.inc(1))?;
    bar.finish_and_clear();
    if !ctx.quiet {
        let frames: usize = index.takes.iter().map(|t| t.frames).sum();
        println!(
            "wrote {} latents ({} × {} channels at 7.5 fps, {} latent frames) to {}",
            index.takes.len(),
            index.takes.len(),
            index.channels,
            frames,
            out.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}

pub fn eval(args: &EvalRetargetArgs) -> anyhow::Result<ExitCode> {
    let run = RetargetRun::open(&args.run)?;
    let corpus = Corpus::open(&args.corpus)?;
    let split = super::eval::split_arg(&args.split)?;
    let result = evaluate(&run, &corpus, split)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&result)?);
        return Ok(ExitCode::SUCCESS);
    }
    print_eval(&result, run.step, &args.split, run.skeletons.len());
    Ok(ExitCode::SUCCESS)
}

fn print_eval(result: &RetargetEval, step: usize, split: &str, skeletons: usize) {
    println!(
        "retargeting error: RMS joint-position error in % of the target's height (run step {step}, split {split})"
    );
    let cell = |p: Option<&PartErrors>, part: &str| p.map_or("-".to_string(), |p| format!("{:.2}", p.get(part)));
    print!("{:<15} {:<10} {:<28} {:>5}", "kind", "source", "target", "takes");
    for part in std::iter::once("all").chain(PARTS) {
        print!(" {part:>6}");
    }
    println!(" {:>9} {:>8} {:>12}", "classical", "vs rec", "feet apart");
    for r in &result.rows {
        print!("{:<15} {:<10} {:<28} {:>5}", r.kind, r.source, r.target, r.takes);
        for part in std::iter::once("all").chain(PARTS) {
            print!(" {:>6}", cell(Some(&r.network_parts), part));
        }
        // Cross rows against the target skeleton's own reconstruction of the same takes.
        let rec =
            result.rows.iter().find(|x| x.kind == "reconstruction" && x.source == r.target && x.target == r.target);
        let ratio = match (r.kind.as_str(), rec) {
            ("cross", Some(rec)) => format!("{:.2}×", r.network / rec.network.max(1e-12)),
            _ => "-".into(),
        };
        let apart = format!("{:.1}/{:.1}", r.feet_apart.output, r.feet_apart.truth);
        println!(" {:>9} {ratio:>8} {apart:>12}", cell(r.classical_parts.as_ref(), "all"));
    }
    println!("(feet apart: mean horizontal distance between the ankles in cm, output/truth)");
    if result.rows.iter().all(|r| r.kind != "cross") {
        println!(
            "(no takes share a name across skeletons: make paired takes with `unigesture synth --paired` to measure cross-skeleton retargeting)"
        );
    }
    for r in &result.rows {
        if let Some(c) = &r.classical_parts
            && r.kind == "cross"
        {
            let parts: Vec<String> = PARTS.iter().map(|p| format!("{p} {:.2}", c.get(p))).collect();
            println!("classical {} → {}: {}", r.source, r.target, parts.join(", "));
        }
    }
    match result.probe.first() {
        None => {
            println!("skeleton probe: needs paired takes, or training and held-out takes, of two or more skeletons")
        }
        Some(p) => println!("skeleton probe on {}:", p.basis),
    }
    for p in &result.probe {
        println!(
            "  {} channels: {:.1}% of {} held-out latent frames per skeleton told apart (fitted on {}; chance {:.0}%)",
            p.channels,
            p.accuracy * 100.0,
            p.test_frames,
            p.train_frames,
            100.0 / skeletons.max(1) as f64
        );
    }
    print_agreement(&result.agreement);
}

fn print_agreement(rows: &[ug_train::retarget::eval::AgreementRow]) {
    if rows.is_empty() {
        return;
    }
    println!("latent agreement (RMS difference in per-channel standard deviations; same code 0, unrelated 1.41):");
    for r in rows {
        let what = match r.kind.as_str() {
            "paired" => format!("{} and {} latents of the same performance", r.source, r.target),
            _ => format!("{} latent against itself decoded and re-encoded on {}", r.source, r.target),
        };
        println!("  {what}: {:.2} ({} takes)", r.rms_sd, r.takes);
    }
}

#[derive(Debug, Args)]
pub struct AddSkeletonArgs {
    /// The trained retargeting run to add the skeleton to (left unchanged; its networks are frozen).
    #[arg(long, value_name = "RUN")]
    pub run: PathBuf,
    /// The new skeleton's profile (name or .toml path; `unigesture profile init TAKE.bvh` writes
    /// a starting one).
    #[arg(long, value_name = "PROFILE")]
    pub profile: String,
    /// A folder of the new skeleton's BVH takes (searched recursively; unpaired motion of any
    /// frame rate and length unit, each at least one 64-frame window at 30 fps).
    #[arg(long, value_name = "DIR")]
    pub bvh: PathBuf,
    /// The retargeting run to write: the input run's skeletons and the new one.
    #[arg(long, value_name = "RUN")]
    pub out: PathBuf,
    /// Training steps (default 1000).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Windows per step (default 16).
    #[arg(long)]
    pub batch: Option<usize>,
    /// Adam learning rate (default 2e-4).
    #[arg(long)]
    pub lr: Option<f64>,
    /// Steps between checkpoints (default 100).
    #[arg(long)]
    pub checkpoint_every: Option<usize>,
    /// Seed of the new networks and the batches.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Continue a stopped run from its newest checkpoint (`--steps` may extend it).
    #[arg(long)]
    pub resume: bool,
}

pub fn add_skeleton(args: &AddSkeletonArgs, ctx: &Context) -> anyhow::Result<ExitCode> {
    use ug_train::retarget::add::{AddSkeletonConfig, COLUMNS, add_skeleton};
    let profile = ctx.profiles.resolve(&args.profile)?;
    let mut config = AddSkeletonConfig::new(&args.run, &args.bvh);
    super::set(&mut config.steps, args.steps);
    super::set(&mut config.batch_size, args.batch);
    super::set(&mut config.learning_rate, args.lr);
    super::set(&mut config.checkpoint_every, args.checkpoint_every);
    super::set(&mut config.seed, args.seed);
    let progress = super::StepBar(ctx.training_bar());
    let report = add_skeleton(&args.out, &profile, &config, args.resume, &progress);
    progress.0.finish_and_clear();
    let report = report?;
    if !ctx.quiet {
        let last = report.train.losses.last().map(|(_, v)| v.clone()).unwrap_or_default();
        let named: Vec<String> = COLUMNS.iter().zip(&last).map(|(n, v)| format!("{n} {v:.4}")).collect();
        println!(
            "{}: added '{}' ({} takes, {:.1} min of motion) to {} as skeleton {}: {} steps in {:.1} s; last losses: {}",
            args.out.display(),
            profile.name,
            report.takes,
            report.minutes,
            args.run.display(),
            report.index,
            report.train.steps_run,
            report.train.seconds,
            named.join(", ")
        );
        println!(
            "losses: {}, curves: {}",
            args.out.join("losses.csv").display(),
            args.out.join("losses.png").display()
        );
    }
    Ok(ExitCode::SUCCESS)
}
