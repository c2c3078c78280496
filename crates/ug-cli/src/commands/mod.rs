//! The subcommands. Each returns the process exit code; errors bubble up as `anyhow` chains and
//! are printed on one line by `main`.

pub mod bench;
pub mod bvh;
pub mod data;
pub mod diffusion;
pub mod eval;
pub mod http;
pub mod ik;
pub mod import;
pub mod profile;
pub mod render;
pub mod retarget;
pub mod serve;
pub mod stream;

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use ug_motion::{Profile, ProfileSet, Skeleton};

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

/// The options every training stage shares.
#[derive(Debug, Args)]
pub struct TrainingArgs {
    /// The run directory (created; it records the configuration, seed, statistics, checkpoints
    /// and losses).
    #[arg(long, value_name = "RUN")]
    pub run: PathBuf,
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

/// The devices of a data-parallel training stage: `--devices` (whose first becomes the process's
/// device), else the process's device.
pub fn training_devices(list: Option<&str>) -> anyhow::Result<Vec<ug_models::burn::tensor::Device>> {
    use ug_models::device;
    let Some(list) = list else { return Ok(vec![ug_models::default_device()]) };
    let names = device::parse_devices(list).map_err(|e| anyhow::anyhow!("--devices: {e}"))?;
    device::choose(names[0])?;
    Ok(names.iter().map(|n| n.device()).collect::<Result<_, _>>()?)
}

/// See [`retarget::RetargetNetArgs::layout`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum OutputLayout {
    /// Exact decoder output with `_virtual` joints.
    Virtual,
    /// The profile's joints (a branching joint takes the bone-length-weighted average of its
    /// copies; its children absorb the difference).
    Skeleton,
}

impl From<OutputLayout> for ug_data::representation::Layout {
    fn from(l: OutputLayout) -> Self {
        match l {
            OutputLayout::Virtual => Self::Virtual,
            OutputLayout::Skeleton => Self::Skeleton,
        }
    }
}

/// What every command may need.
pub struct Context {
    /// Built-in profiles plus those in --profile-dir and UNIGESTURE_PROFILES folders.
    pub profiles: ProfileSet,
    /// No progress bars or summaries.
    pub quiet: bool,
}

/// The WavLM featuriser `--features wavlm:PATH [--layer N]` asks for (None for the built-in
/// FBANK96, also spelt `--features fbank96`).
pub fn wavlm_features(args: &FeatureArgs) -> anyhow::Result<Option<ug_generate::features::WavLmFeatures>> {
    wavlm_features_for(args, None)
}

/// [`wavlm_features`] for a run trained on `trained`: unless --normalize-waveform says
/// otherwise, the waveform is normalised as it was for the run.
pub fn wavlm_features_for(
    args: &FeatureArgs,
    trained: Option<&ug_generate::features::FeatureSpec>,
) -> anyhow::Result<Option<ug_generate::features::WavLmFeatures>> {
    let Some(spec) = &args.features else { return Ok(None) };
    let run_normalizes = match trained {
        Some(ug_generate::features::FeatureSpec::Wavlm { normalize, .. }) => Some(*normalize),
        _ => None,
    };
    if spec == "fbank96" {
        anyhow::ensure!(args.layer.is_none(), "--layer needs --features wavlm:PATH");
        return Ok(None);
    }
    let path = spec
        .strip_prefix("wavlm:")
        .filter(|p| !p.is_empty())
        .with_context(|| format!("--features {spec}: expected wavlm:PATH (or fbank96)"))?;
    let normalize = args.normalize_waveform.or(run_normalizes);
    let features = ug_generate::features::WavLmFeatures::open(Path::new(path), args.layer, normalize)
        .map_err(|e| if args.layer.is_some() { anyhow::anyhow!("--layer: {e}") } else { anyhow::Error::msg(e) })?;
    Ok(Some(features))
}

/// Fails unless `wavlm` (if given) is the featuriser `run` was trained with.
pub fn check_features(
    run: &ug_generate::diffusion::DiffusionRun,
    wavlm: Option<&ug_generate::features::WavLmFeatures>,
) -> anyhow::Result<()> {
    if let Some(w) = wavlm {
        anyhow::ensure!(
            run.config.features == w.spec(),
            "--features: the run was trained on {}, not on {}",
            run.config.features.describe(),
            w.spec().describe()
        );
    }
    Ok(())
}

impl Context {
    /// The requested profile, or when `required` the best-matching one for `skeleton`.
    pub fn choose_profile(
        &self,
        requested: Option<&str>,
        skeleton: &Skeleton,
        required: bool,
    ) -> anyhow::Result<Option<Profile>> {
        if let Some(name) = requested {
            return Ok(Some(self.profiles.resolve(name)?));
        }
        if !required {
            return Ok(None);
        }
        match self.profiles.matching(skeleton).first() {
            Some(p) => Ok(Some((*p).clone())),
            None => anyhow::bail!(
                "no profile matches this skeleton{}; pass --profile NAME|FILE",
                self.closest_hint(skeleton)
            ),
        }
    }

    /// ", closest: NAME (lacks A, B)" or nothing.
    pub fn closest_hint(&self, skeleton: &Skeleton) -> String {
        match self.closest(skeleton) {
            Some((name, missing)) => format!(" (closest: '{name}', which needs {})", abbreviate(&missing, 5)),
            None => String::new(),
        }
    }

    /// The profile lacking the fewest joints, with those joints.
    pub fn closest(&self, skeleton: &Skeleton) -> Option<(String, Vec<String>)> {
        self.profiles
            .iter()
            .map(|(p, _)| (p.name.clone(), p.missing_joints(skeleton)))
            .min_by_key(|(_, missing)| missing.len())
    }

    pub fn progress(&self, len: usize, what: &str) -> ProgressBar {
        let bar = self.bar("{msg} [{bar:30}] {pos}/{len} files, {per_sec}, ETA {eta}");
        bar.set_length(len as u64);
        bar.set_message(what.to_string());
        bar
    }

    /// A progress bar with an indicatif `template` (hidden with --quiet).
    pub fn bar(&self, template: &str) -> ProgressBar {
        if self.quiet {
            return ProgressBar::hidden();
        }
        let bar = ProgressBar::new(0);
        bar.set_style(
            ProgressStyle::with_template(template)
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar
    }

    /// Runs a training session of a stage driven by `ug_train::run_steps` with its progress bar,
    /// which is cleared when the session ends (successfully or not).
    pub fn with_step_bar<R, E>(&self, train: impl FnOnce(&StepBar) -> Result<R, E>) -> Result<R, E> {
        let bar = StepBar(self.training_bar());
        let result = train(&bar);
        bar.0.finish_and_clear();
        result
    }

    /// The progress bar of a training run, positioned by [`start_steps`].
    pub fn training_bar(&self) -> ProgressBar {
        self.bar("[{bar:25}] {pos}/{len} steps, {per_sec}, ETA {eta} | {msg}")
    }
}

/// Training starts (or resumes) at `step` of `total`.
fn start_steps(bar: &ProgressBar, step: usize, total: usize) {
    bar.set_length(total as u64);
    bar.set_position(step as u64);
    bar.reset_eta();
}

/// The progress bar of a stage trained by `ug_train::run_steps`.
pub struct StepBar(pub ProgressBar);

impl ug_train::Progress for StepBar {
    fn start(&self, step: usize, total: usize) {
        start_steps(&self.0, step, total);
    }
    fn step(&self, step: usize, loss: f64, _: Option<f64>) {
        self.0.set_position(step as u64);
        self.0.set_message(format!("loss {loss:.4}"));
    }
    fn checkpoint(&self, step: usize, path: &Path, val: f64) {
        self.0.println(format!("step {step}: validation loss {val:.4}, checkpoint {}", path.display()));
    }
}

/// The closing line of a training session: steps, time, last and untrained validation loss.
fn training_summary(run: &Path, report: &ug_train::TrainReport) -> String {
    let last_val = report.losses.iter().rev().find_map(|(_, v)| v.last().copied().filter(|x| x.is_finite()));
    format!(
        "{}: {} steps from step {} in {:.1} s ({:.2} steps/s); validation loss {}{}",
        run.display(),
        report.steps_run,
        report.started_at,
        report.seconds,
        report.steps_run as f64 / report.seconds.max(1e-9),
        last_val.map_or("-".into(), |v| format!("{v:.4}")),
        report.untrained_val.filter(|v| v.is_finite()).map_or(String::new(), |v| format!(" (untrained {v:.4})")),
    )
}

/// Overrides a configuration value with a command-line option that was given.
fn set<T: Copy>(value: &mut T, option: Option<T>) {
    if let Some(v) = option {
        *value = v;
    }
}

/// The training values every stage's configuration shares (same names in each), which
/// `--steps`, `--batch`, `--lr`, `--checkpoint-every` and `--seed` override.
pub trait TrainingKnobs {
    /// Steps, batch size, learning rate, checkpoint interval and seed.
    fn knobs(&mut self) -> (&mut usize, &mut usize, &mut f64, &mut usize, &mut u64);
}

macro_rules! training_knobs {
    ($($config:ty),*) => {$(
        impl TrainingKnobs for $config {
            fn knobs(&mut self) -> (&mut usize, &mut usize, &mut f64, &mut usize, &mut u64) {
                (&mut self.steps, &mut self.batch_size, &mut self.learning_rate, &mut self.checkpoint_every, &mut self.seed)
            }
        }
    )*};
}

training_knobs!(
    ug_generate::retarget::RetargetTrainConfig,
    ug_generate::diffusion::DiffusionTrainConfig,
    ug_generate::vq::VqTrainConfig,
    ug_train::reward::RewardTrainConfig,
    ug_eval::fgd::FgdConfig
);

impl TrainingArgs {
    /// Overrides a stage configuration's shared values with the options given.
    fn apply(&self, config: &mut impl TrainingKnobs) {
        let (steps, batch, lr, checkpoint_every, seed) = config.knobs();
        set(steps, self.steps);
        set(batch, self.batch);
        set(lr, self.lr);
        set(checkpoint_every, self.checkpoint_every);
        set(seed, self.seed);
    }
}

/// "A, B, C and 4 more".
pub fn abbreviate(items: &[String], max: usize) -> String {
    let shown = items.iter().take(max).cloned().collect::<Vec<_>>().join(", ");
    if items.len() > max { format!("{shown} and {} more", items.len() - max) } else { shown }
}

/// A BVH file found from the command line, with its path relative to the folder it was found in.
pub struct Found {
    pub path: PathBuf,
    pub relative: PathBuf,
}

/// Files given directly, plus every *.bvh below given folders, in a stable order.
pub fn collect_bvh(paths: &[PathBuf]) -> anyhow::Result<Vec<Found>> {
    let mut out = Vec::new();
    for path in paths {
        if path.is_dir() {
            let mut found: Vec<Found> = walkdir::WalkDir::new(path)
                .follow_links(true)
                .into_iter()
                .filter_map(Result::ok)
                .filter(|e| e.file_type().is_file() && is_bvh(e.path()))
                .map(|e| Found {
                    relative: e.path().strip_prefix(path).unwrap_or(e.path()).to_path_buf(),
                    path: e.path().to_path_buf(),
                })
                .collect();
            anyhow::ensure!(!found.is_empty(), "{}: no .bvh files in this folder", path.display());
            found.sort_by(|a, b| a.path.cmp(&b.path));
            out.extend(found);
        } else {
            let relative = path.file_name().map(PathBuf::from).unwrap_or_else(|| path.clone());
            out.push(Found { path: path.clone(), relative });
        }
    }
    Ok(out)
}

fn is_bvh(p: &Path) -> bool {
    p.extension().is_some_and(|e| e.eq_ignore_ascii_case("bvh"))
}
