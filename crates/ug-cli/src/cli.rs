//! The top-level command line: global options, the subcommand tree and the dispatch to the
//! commands. Each subcommand's arguments live beside its code in `commands/`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Parser, Subcommand};
use ug_motion::ProfileSet;

use crate::commands;

use crate::commands::bench::BenchCommand;
use crate::commands::bvh::BvhCommand;
use crate::commands::data::{PrepareArgs, SynthArgs};
use crate::commands::diffusion::{
    GenerateArgs, TrainDiffusionArgs, TrainDistillArgs, TrainReinforceArgs, TrainRewardArgs, TrainVqArgs,
};
use crate::commands::eval::{EvalArgs, TrainFgdArgs};
use crate::commands::ik::IkArgs;
use crate::commands::import::ImportCommand;
use crate::commands::profile::ProfileCommand;
use crate::commands::render::RenderArgs;
use crate::commands::retarget::{AddSkeletonArgs, EncodeArgs, EvalRetargetArgs, RetargetNetArgs, TrainRetargetArgs};
use crate::commands::serve::ServeArgs;
use crate::commands::stream::StreamArgs;

/// Co-speech gesture tools for any motion-capture skeleton: inspect, convert and retarget BVH files.
#[derive(Debug, Parser)]
#[command(name = "unigesture", version, propagate_version = true)]
pub struct Cli {
    /// Worker threads (default: all cores). Sets RAYON_NUM_THREADS for every stage.
    #[arg(long, global = true, value_name = "N")]
    pub threads: Option<usize>,

    /// Where the networks run: cpu (default), gpu (wgpu's pick), gpu:N (the N-th discrete GPU),
    /// gpu:integrated[:N] or gpu:software. The GPU names need a build with `--features gpu`.
    /// Also read from UNIGESTURE_DEVICE.
    #[arg(long, global = true, value_name = "DEVICE")]
    pub device: Option<ug_models::device::DeviceName>,

    /// The up axis of every BVH file read: y or z. Without it, each file's axis is detected from
    /// its rest pose (Blender's exporter writes z up), and z-up files are turned to y up.
    #[arg(long, global = true, value_name = "AXIS")]
    pub up: Option<ug_motion::UpAxis>,

    /// More log output: -v for progress details, -vv for debugging.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,

    /// Print only errors.
    #[arg(short, long, global = true)]
    pub quiet: bool,

    /// A folder of extra skeleton profiles (*.toml), searched after the built-in ones. May be
    /// repeated; folders listed in UNIGESTURE_PROFILES are searched too.
    #[arg(long = "profile-dir", global = true, value_name = "DIR")]
    pub profile_dirs: Vec<PathBuf>,

    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Inspect, convert and retarget BVH motion files.
    #[command(subcommand)]
    Bvh(BvhCommand),
    /// Turn folders of BVH + WAV (one folder per skeleton standard) into a training corpus.
    Prepare(PrepareArgs),
    /// Generate a synthetic speech–gesture corpus (paired WAV + BVH) with known rules.
    Synth(SynthArgs),
    /// Train a model stage.
    #[command(subcommand)]
    Train(TrainCommand),
    /// Generate gesture motion for speech: WAV in, BVH of the chosen skeleton out.
    Generate(GenerateArgs),
    /// Generate while the speech is still arriving: PCM or WAV on stdin (or a file played at
    /// real-time pace) in, motion out frame by frame as JSON lines, and a BVH at the end.
    Stream(StreamArgs),
    /// Retarget a BVH file from one trained skeleton to another with a retargeting run.
    Retarget(RetargetNetArgs),
    /// Add a skeleton to a trained retargeting run from unpaired BVH takes: trains only the new
    /// skeleton's encoders and decoder against the run's frozen networks, so that every diffusion
    /// model trained on the run's latent generates for it.
    AddSkeleton(AddSkeletonArgs),
    /// Encode a corpus to primal latents with a retargeting run (the input of later stages).
    Encode(EncodeArgs),
    /// Measure a retargeting run's error (height-normalised squared joint-position error) and
    /// the classical baseline's.
    EvalRetarget(EvalRetargetArgs),
    /// Score generated motion against ground truth with the field's metrics (CCA, FGD, diversity,
    /// jerk, acceleration, Hellinger, beat alignment, foot skating) and write the paper's tables.
    Eval(EvalArgs),
    /// Pin the feet while they touch the ground: foot-contact detection, blended foot targets and
    /// a two-bone leg IK that changes only the legs (and the root with --smooth-root).
    Ik(IkArgs),
    /// Draw BVH motion as a stick figure from a fixed camera: a PNG frame, an animated GIF, or an
    /// MP4 with the speech muxed in (MP4 needs ffmpeg on the PATH).
    Render(RenderArgs),
    /// Serve the local web viewer: play BVH with its audio, upload a WAV, generate and download,
    /// or gesture live from the microphone.
    Serve(ServeArgs),
    /// List and show skeleton profiles (the TOML files describing each skeleton standard).
    #[command(subcommand)]
    Profile(ProfileCommand),
    /// Measure throughput and print the figures.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Import models made elsewhere (the reference implementation's released models) as a run.
    #[command(subcommand)]
    Import(ImportCommand),
}

#[derive(Debug, Subcommand)]
pub enum TrainCommand {
    /// Train the skeleton-aware retargeting networks of every skeleton in a corpus.
    Retarget(TrainRetargetArgs),
    /// Train the speech-driven denoiser on latents made by `unigesture encode`.
    Diffusion(TrainDiffusionArgs),
    /// Distil a diffusion run into a few-step student (progressive distillation), sampled by
    /// `generate --sampler distilled` with 1–8 network evaluations per window.
    Distill(TrainDistillArgs),
    /// Train the VQ-VAE of upper-body gesture units on latents made by `unigesture encode`.
    Vqvae(TrainVqArgs),
    /// Train the reward model on demonstrations ranked by corruption of the gesture units.
    Reward(TrainRewardArgs),
    /// Fine-tune a diffusion run with REINFORCE against a reward model; writes a new diffusion run.
    Reinforce(TrainReinforceArgs),
    /// Train the FGD feature network (the autoencoder whose 32-d features FGD compares) on
    /// ground-truth motion.
    Fgd(TrainFgdArgs),
}

/// Loads the skeleton profiles and runs the subcommand.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    let mut dirs: Vec<PathBuf> =
        std::env::var_os("UNIGESTURE_PROFILES").map(|v| std::env::split_paths(&v).collect()).unwrap_or_default();
    dirs.retain(|d| !d.as_os_str().is_empty());
    dirs.extend(cli.profile_dirs.iter().cloned());
    let profiles = ProfileSet::with_dirs(&dirs).context("loading skeleton profiles")?;
    let ctx = commands::Context { profiles, quiet: cli.quiet };
    match cli.command {
        Command::Bvh(c) => commands::bvh::run(c, &ctx),
        Command::Prepare(args) => commands::data::prepare(&args, &ctx),
        Command::Synth(args) => commands::data::synth(&args, &ctx),
        Command::Train(TrainCommand::Retarget(args)) => commands::retarget::train(&args, &ctx),
        Command::Train(TrainCommand::Diffusion(args)) => commands::diffusion::train(&args, &ctx),
        Command::Train(TrainCommand::Distill(args)) => commands::diffusion::train_distill(&args, &ctx),
        Command::Train(TrainCommand::Fgd(args)) => commands::eval::train_fgd(&args, &ctx),
        Command::Train(TrainCommand::Vqvae(args)) => commands::diffusion::train_vq(&args, &ctx),
        Command::Train(TrainCommand::Reward(args)) => commands::diffusion::train_reward(&args, &ctx),
        Command::Train(TrainCommand::Reinforce(args)) => commands::diffusion::train_reinforce(&args, &ctx),
        Command::Eval(args) => commands::eval::eval(&args, &ctx),
        Command::Generate(args) => commands::diffusion::generate(&args, &ctx),
        Command::Stream(args) => commands::stream::run(&args, &ctx),
        Command::Retarget(args) => commands::retarget::retarget(&args, &ctx),
        Command::AddSkeleton(args) => commands::retarget::add_skeleton(&args, &ctx),
        Command::Encode(args) => commands::retarget::encode(&args, &ctx),
        Command::EvalRetarget(args) => commands::retarget::eval(&args),
        Command::Ik(args) => commands::ik::run(&args, &ctx),
        Command::Render(args) => commands::render::run(&args, &ctx),
        Command::Serve(args) => commands::serve::run(&args, &ctx),
        Command::Profile(c) => commands::profile::run(c, &ctx),
        Command::Bench(c) => commands::bench::run(c, &ctx),
        Command::Import(c) => commands::import::run(c, &ctx),
    }
}
