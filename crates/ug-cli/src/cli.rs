//! Command-line arguments.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};
use ug_motion::Units;

/// Co-speech gesture tools for any motion-capture skeleton: inspect, convert and retarget BVH files.
#[derive(Debug, Parser)]
#[command(name = "unigesture", version, propagate_version = true)]
pub struct Cli {
    /// Worker threads (default: all cores). Sets RAYON_NUM_THREADS for every stage.
    #[arg(long, global = true, value_name = "N")]
    pub threads: Option<usize>,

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
    /// Retarget a BVH file from one trained skeleton to another with a retargeting run.
    Retarget(RetargetNetArgs),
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
    /// Serve the local web viewer: play BVH with its audio, upload a WAV, generate and download.
    Serve(ServeArgs),
    /// List and show skeleton profiles (the TOML files describing each skeleton standard).
    #[command(subcommand)]
    Profile(ProfileCommand),
    /// Measure throughput and print the figures.
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Debug, Subcommand)]
pub enum BvhCommand {
    /// Print joints, channels, frames, rate, duration, units, height and matching profile of BVH
    /// files. Folders are searched for *.bvh; every failing file is reported and the exit status
    /// is non-zero if any failed.
    Info(InfoArgs),
    /// Convert a BVH file (or a folder of them): keep a profile's joints, unify the rest pose,
    /// resample, change units or channel layout.
    Convert(ConvertArgs),
    /// Retarget a motion onto another skeleton by joint names (the classical baseline): rest
    /// poses are unified, local rotations copied with rest-pose alignment, and the root
    /// translation scaled by the height ratio.
    RetargetClassic(RetargetArgs),
    /// Print world joint positions (cm) of chosen frames as JSON, computed by forward kinematics.
    Positions(PositionsArgs),
}

/// Length unit of an input file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum UnitsIn {
    /// Guess from the rest pose's size (under 10 units tall: metres; over 1000: millimetres).
    Auto,
    /// Millimetres.
    Mm,
    /// Centimetres.
    Cm,
    /// Metres.
    M,
    /// Inches.
    In,
}

impl UnitsIn {
    pub fn units(self) -> Option<Units> {
        match self {
            UnitsIn::Auto => None,
            other => Some(UnitsOut::from(other).units()),
        }
    }
}

/// Length unit of an output file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum UnitsOut {
    /// Millimetres.
    Mm,
    /// Centimetres.
    Cm,
    /// Metres.
    M,
    /// Inches.
    In,
}

impl From<UnitsIn> for UnitsOut {
    fn from(u: UnitsIn) -> Self {
        match u {
            UnitsIn::Mm => UnitsOut::Mm,
            UnitsIn::M => UnitsOut::M,
            UnitsIn::In => UnitsOut::In,
            UnitsIn::Cm | UnitsIn::Auto => UnitsOut::Cm,
        }
    }
}

impl UnitsOut {
    pub fn units(self) -> Units {
        match self {
            UnitsOut::Mm => Units::Millimeters,
            UnitsOut::Cm => Units::Centimeters,
            UnitsOut::M => Units::Meters,
            UnitsOut::In => Units::Inches,
        }
    }
}

/// Channel layout of written files.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Layout {
    /// Keep each joint's Euler order from the input.
    Preserve,
    /// XYZ rotation channels everywhere, position channels on the root.
    Standard,
}

#[derive(Debug, Args)]
pub struct InfoArgs {
    /// BVH files or folders to inspect.
    #[arg(required = true, value_name = "PATH")]
    pub paths: Vec<PathBuf>,
    /// Print one JSON array instead of text.
    #[arg(long)]
    pub json: bool,
    /// List every joint with its parent, channels and offset.
    #[arg(long)]
    pub joints: bool,
    /// Length unit of the files.
    #[arg(long, value_enum, default_value_t = UnitsIn::Auto)]
    pub units: UnitsIn,
}

#[derive(Debug, Args)]
pub struct ConvertArgs {
    /// Input BVH file, or a folder (searched recursively for *.bvh).
    pub input: PathBuf,
    /// Output BVH file, or a folder when the input is a folder.
    pub output: PathBuf,
    /// Resample to this rate (integer ratios such as 60 → 30 keep every k-th frame).
    #[arg(long, value_name = "FPS")]
    pub fps: Option<f64>,
    /// Keep only this profile's joints, in its order (a name such as zeggs, or a .toml path).
    #[arg(long, value_name = "NAME|FILE")]
    pub profile: Option<String>,
    /// Unify the rest pose: T-pose, facing +z, feet on y = 0, root re-centred. Uses --profile, or
    /// the profile that matches the file.
    #[arg(long)]
    pub unify: bool,
    /// Length unit of the input.
    #[arg(long, value_enum, default_value_t = UnitsIn::Auto)]
    pub units_in: UnitsIn,
    /// Length unit of the output.
    #[arg(long, value_enum, default_value_t = UnitsOut::Cm)]
    pub units_out: UnitsOut,
    /// Channel layout of the output.
    #[arg(long, value_enum, default_value_t = Layout::Preserve)]
    pub layout: Layout,
}

#[derive(Debug, Args)]
pub struct RetargetArgs {
    /// The motion to retarget.
    pub input: PathBuf,
    /// The target skeleton: a BVH file whose rest pose is used, or a profile (name or .toml)
    /// whose joints the input contains.
    #[arg(long, value_name = "PROFILE_OR_BVH")]
    pub to: String,
    /// Where to write the result.
    pub output: PathBuf,
    /// Profile of the input (default: the one that matches it).
    #[arg(long, value_name = "NAME|FILE")]
    pub source_profile: Option<String>,
    /// Profile of the target BVH (default: the one that matches it).
    #[arg(long, value_name = "NAME|FILE")]
    pub target_profile: Option<String>,
    /// Length unit of the input files.
    #[arg(long, value_enum, default_value_t = UnitsIn::Auto)]
    pub units_in: UnitsIn,
    /// Length unit of the output.
    #[arg(long, value_enum, default_value_t = UnitsOut::Cm)]
    pub units_out: UnitsOut,
}

#[derive(Debug, Args)]
pub struct PositionsArgs {
    /// The BVH file.
    pub file: PathBuf,
    /// 0-based frames to print (default: the first, middle and last).
    #[arg(long, value_delimiter = ',', value_name = "N,N,…")]
    pub frames: Vec<usize>,
    /// Length unit of the file.
    #[arg(long, value_enum, default_value_t = UnitsIn::Auto)]
    pub units: UnitsIn,
}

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
    #[command(flatten)]
    pub features: FeatureArgs,
}

/// Speech features beyond the built-in FBANK96.
#[derive(Debug, Args)]
pub struct FeatureArgs {
    /// WavLM speech features: `wavlm:PATH`, where PATH is a model-hub folder (config.json with
    /// model.safetensors or pytorch_model.bin), such a weights file, or Microsoft's
    /// WavLM-Large.pt. Default: the built-in FBANK96 featuriser.
    #[arg(long, value_name = "wavlm:PATH")]
    pub features: Option<String>,
    /// The WavLM hidden state to use (0 = the transformer's input; default: the last hidden
    /// state, after the final layer norm of WavLM Large, as in the paper).
    #[arg(long, value_name = "N", requires = "features")]
    pub layer: Option<usize>,
    /// Bring each file's waveform to zero mean and unit variance before WavLM (default: what
    /// the checkpoint's configuration says, else true, as WavLM Large expects; the reference
    /// implementation does not).
    #[arg(long, value_name = "BOOL", requires = "features")]
    pub normalize_waveform: Option<bool>,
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
    /// Skeleton profiles to generate for (each needs a [rest] skeleton); repeat for several.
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

#[derive(Debug, Subcommand)]
pub enum TrainCommand {
    /// Train the skeleton-aware retargeting networks of every skeleton in a corpus.
    Retarget(TrainRetargetArgs),
    /// Train the speech-driven denoiser on latents made by `unigesture encode`.
    Diffusion(TrainDiffusionArgs),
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
    /// The run directory.
    #[arg(long, value_name = "RUN")]
    pub run: PathBuf,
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
}

#[derive(Debug, Args)]
pub struct TrainDiffusionArgs {
    /// The latents folder written by `unigesture encode` (it names its corpus and retargeting run).
    #[arg(long, value_name = "DIR", required_unless_present = "resume")]
    pub latents: Option<PathBuf>,
    /// The run directory.
    #[arg(long, value_name = "RUN")]
    pub run: PathBuf,
    /// Network sizes and defaults: `paper` (D 256, 8 layers, AdamW 3e-5, batch 256), `small`, `tiny`.
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// Standardise the target per block (latent, velocity, acceleration, foot features) before
    /// diffusion (default: on for `small`, off for `paper` and `tiny`, which train on the raw
    /// target as the paper does).
    #[arg(long, value_name = "BOOL")]
    pub standardise_target: Option<bool>,
    /// Average the audio features over each latent frame's span instead of interpolating them
    /// (default: on for `small`, off for `paper` and `tiny`).
    #[arg(long, value_name = "BOOL")]
    pub pool_audio: Option<bool>,
    /// Condition on the built-in FBANK96 features even when the corpus has WavLM features
    /// (made by `unigesture prepare --features wavlm:PATH`, used by default).
    #[arg(long)]
    pub fbank96: bool,
    #[command(flatten)]
    pub training: TrainingArgs,
}

/// See [`GenerateArgs::sampler`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum SamplerArg {
    /// DDIM with --steps steps (fast; deterministic with --eta 0).
    Ddim,
    /// DDPM ancestral sampling over all 1000 steps (the paper's sampler).
    Ddpm,
}

#[derive(Debug, Args)]
pub struct GenerateArgs {
    /// Speech to gesture to (WAV, any encoding and rate); repeat for several files.
    #[arg(long, required = true, value_name = "WAV")]
    pub audio: Vec<PathBuf>,
    /// Output BVH file, or a folder when several --audio are given.
    #[arg(long, value_name = "BVH|DIR")]
    pub out: PathBuf,
    /// A diffusion run made by `unigesture train diffusion` (default: the embedded demo model).
    #[arg(long, value_name = "RUN")]
    pub run: Option<PathBuf>,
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
}

#[derive(Debug, Args)]
pub struct TrainRewardArgs {
    /// The latents folder written by `unigesture encode`.
    #[arg(long, value_name = "DIR", required_unless_present = "resume")]
    pub latents: Option<PathBuf>,
    /// The VQ-VAE run whose units the trajectories are made of.
    #[arg(long, value_name = "RUN", required_unless_present = "resume")]
    pub vq: Option<PathBuf>,
    /// The run directory.
    #[arg(long, value_name = "RUN")]
    pub run: PathBuf,
    /// Sizes and defaults: `paper` (hidden 768, 12 heads, batch 128, Adam 5e-4), `small`, `tiny`.
    #[arg(long, default_value = "paper")]
    pub preset: String,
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
    /// The run directory.
    #[arg(long, value_name = "RUN")]
    pub run: PathBuf,
    /// Sizes and defaults: `paper` (width 512, 512 codes, batch 128, Adam 1e-4), `small`, `tiny`.
    #[arg(long, default_value = "paper")]
    pub preset: String,
    #[command(flatten)]
    pub training: TrainingArgs,
}

#[derive(Debug, Args)]
pub struct TrainRetargetArgs {
    /// The prepared corpus.
    #[arg(long, value_name = "CORPUS", required_unless_present = "resume")]
    pub corpus: Option<PathBuf>,
    /// The run directory (created; it records config, seed, statistics, checkpoints, losses).
    #[arg(long, value_name = "RUN")]
    pub run: PathBuf,
    /// Network sizes and defaults: `paper` (4 → 8 → 16 channels per node, batch 256) or `tiny`.
    #[arg(long, default_value = "paper")]
    pub preset: String,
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
    #[command(flatten)]
    pub training: TrainingArgs,
}

/// The options every training stage shares.
#[derive(Debug, Args)]
pub struct TrainingArgs {
    /// Total steps (default: the preset's; with --resume, extends the run).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Windows per step (for the retargeting stage: per skeleton).
    #[arg(long)]
    pub batch: Option<usize>,
    /// Learning rate.
    #[arg(long)]
    pub lr: Option<f64>,
    /// Steps between checkpoints (for the diffusion stage also the validation interval).
    #[arg(long)]
    pub checkpoint_every: Option<usize>,
    /// Seed of initialisation, batches and noise.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Continue the run from its newest checkpoint with its saved configuration.
    #[arg(long)]
    pub resume: bool,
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

/// See [`RetargetNetArgs::layout`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum OutputLayout {
    /// Exact decoder output with `_virtual` joints.
    Virtual,
    /// The profile's joints (a branching joint takes its first branch's rotation).
    Skeleton,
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

#[derive(Debug, Subcommand)]
pub enum ProfileCommand {
    /// List the known profiles and where they come from.
    List,
    /// Print a profile's TOML.
    Show {
        /// Profile name or .toml path.
        name: String,
    },
}

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// WavLM feature speed (seconds of audio per second) with a WavLM-Large-sized model of
    /// random weights (or --model), beside the built-in FBANK96 featuriser.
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
    /// BVH parse, forward-kinematics and write throughput on one file.
    Bvh {
        /// The file to measure (default: ../shared/data/zeggs/067_Speech_2_x_1_0.bvh).
        file: Option<PathBuf>,
        /// Repetitions; the median is reported.
        #[arg(long, default_value_t = 10)]
        repeat: usize,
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
    /// Denoiser step time (paper preset) and the time to generate 60 s of speech per sampler.
    Diffusion {
        /// Seconds of speech to generate.
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        /// Skip DDPM-1000 (slow on a CPU).
        #[arg(long)]
        skip_ddpm: bool,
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
    /// `prepare` throughput on a synthetic corpus, first from scratch, then from its cache.
    Prepare {
        /// Minutes per profile (zeggs and trinity).
        #[arg(long, default_value_t = 2.0)]
        minutes: f64,
    },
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

#[derive(Debug, Args)]
pub struct IkArgs {
    /// The BVH file to fix.
    #[arg(value_name = "IN.bvh")]
    pub input: PathBuf,
    /// Where to write the result.
    #[arg(value_name = "OUT.bvh")]
    pub output: PathBuf,
    /// Skeleton profile naming the foot joints (default: the best match).
    #[arg(long, value_name = "NAME|FILE")]
    pub profile: Option<String>,
    /// Reference height h in cm that normalises foot speeds (default: the skeleton's own height;
    /// the reference implementation uses 181.409 for every skeleton).
    #[arg(long, value_name = "CM")]
    pub height: Option<f64>,
    /// Also move the Hips onto their smoothed trajectory (Savitzky–Golay 41/2). This moves the
    /// whole body, hands and head included, by the smoothing correction.
    #[arg(long)]
    pub smooth_root: bool,
}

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

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// A diffusion run to generate with (default: the embedded demo model).
    #[arg(long, value_name = "RUN")]
    pub run: Option<PathBuf>,
    /// Port to listen on (0 picks a free one and prints it).
    #[arg(long, default_value_t = 8080)]
    pub port: u16,
    /// Address to bind. The default serves this machine only; anything else exposes the
    /// generator to the network.
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// Largest WAV upload accepted, in MB.
    #[arg(long, default_value_t = 20.0, value_name = "MB")]
    pub max_upload_mb: f64,
    /// Longest speech accepted for generation, in seconds.
    #[arg(long, default_value_t = 120.0, value_name = "S")]
    pub max_seconds: f64,
    /// A BVH file (and --audio) the page opens with.
    #[arg(long, value_name = "BVH")]
    pub bvh: Option<PathBuf>,
    /// The speech of --bvh.
    #[arg(long, value_name = "WAV", requires = "bvh")]
    pub audio: Option<PathBuf>,
    /// For a run trained on WavLM features: the same checkpoint.
    #[command(flatten)]
    pub features: FeatureArgs,
}
