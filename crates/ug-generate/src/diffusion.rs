//! A diffusion run: its configuration (`RUN/config.toml`) and the trained denoiser in use.
//! Generation: speech → primal latent (windows of 4.8 s sampled in turn by a [`WindowStream`],
//! each seeded with the previous window's last frames, spliced with a cross-fade) → motion of
//! the chosen skeleton through the retargeting decoder. [`crate::Generator`] wraps it with the
//! output layout and the IK.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use ug_audio::Fbank96;
use ug_data::Style;
use ug_models::ModelError;
use ug_models::diffusion::{
    Condition, CosineSchedule, Denoiser, DenoiserEngine, Guidance, Network, Sampler, sample_traced_from,
    sample_traced_on, splice, splice_compat, window_count,
};

use crate::features::{FeatureSpec, SAMPLES_PER_FRAME, window_speech};
use crate::retarget::RetargetRun;
use crate::run::{RunDir, RunError};
use crate::vq::VqRun;

pub use ug_config::{DiffusionTrainConfig, DistillConfig};

/// A diffusion run's standardisation statistics (`audio_stats.safetensors`,
/// `x0_mean.safetensors`): what its network's inputs were standardised with in training.
#[derive(Clone, Debug)]
pub struct Standardisation {
    /// Per-dimension audio feature mean.
    pub audio_mean: Vec<f32>,
    /// Per-dimension audio feature standard deviation.
    pub audio_std: Vec<f32>,
    /// The average gesture.
    pub x0_mean: Vec<f32>,
    /// The per-dimension target scale, for a run with standardised targets.
    pub x0_scale: Option<Vec<f32>>,
}

impl Standardisation {
    /// Reads the statistics of the run in `run` configured by `config`.
    pub fn read(run: &RunDir, config: &DiffusionTrainConfig) -> Result<Standardisation, RunError> {
        let [audio_mean, audio_std] = run.read_tensors("audio_stats.safetensors", ["mean", "std"])?;
        let (x0_mean, x0_scale) = if config.standardise_target {
            let [mean, scale] = run.read_tensors("x0_mean.safetensors", ["mean", "scale"])?;
            (mean, Some(scale))
        } else {
            let [mean] = run.read_tensors("x0_mean.safetensors", ["mean"])?;
            (mean, None)
        };
        Ok(Standardisation { audio_mean, audio_std, x0_mean, x0_scale })
    }
}

/// The folder of a diffusion run that holds its distilled few-step student.
pub const DISTILLED_DIR: &str = "distilled";

/// A diffusion run's distilled few-step student, sampled by [`Sampler::Distilled`].
struct Student {
    /// Network evaluations per window it was distilled for.
    steps: usize,
    model: Denoiser,
    engine: Option<DenoiserEngine>,
}

/// Standardises `frames × dims` features in place.
pub fn standardise(features: &mut [f32], mean: &[f32], std: &[f32]) {
    let d = mean.len();
    for (i, v) in features.iter_mut().enumerate() {
        *v = (*v - mean[i % d]) / std[i % d];
    }
}

/// A trained diffusion run with its retargeting run, ready to generate.
pub struct DiffusionRun {
    /// Its configuration.
    pub config: DiffusionTrainConfig,
    /// The retargeting run whose decoders produce the motion.
    pub retarget: RetargetRun,
    /// The step of the loaded weights.
    pub step: usize,
    model: Denoiser,
    /// The CPU inference engine sampling with [`Self::model`] uses (`None`: burn's forward).
    engine: Option<DenoiserEngine>,
    audio_mean: Vec<f32>,
    audio_std: Vec<f32>,
    x0_mean: Vec<f32>,
    /// The per-dimension scale of a standardised target (`None`: the model works on raw targets).
    x0_scale: Option<Vec<f32>>,
    device: Device,
    /// The VQ-VAE that re-quantises the upper body after diffusion (`RUN/vqvae`, or attached).
    pub vq: Option<VqRun>,
    /// The distilled few-step student (`RUN/distilled`), when the run has one.
    student: Option<Student>,
}

/// How to generate.
#[derive(Clone, Debug)]
pub struct GenerateOptions {
    /// Index of the target skeleton in the retargeting run.
    pub skeleton: usize,
    /// The style.
    pub style: Style,
    /// Blend towards (γ < 1) or beyond (γ > 1) another style: x̂0 = γ·Net(style) + (1−γ)·Net(other).
    pub style_to: Option<(Style, f64)>,
    /// Classifier-free guidance against the unconditional model (style and seed dropped) with this γ.
    pub guidance: Option<f64>,
    /// Seed of the noise.
    pub seed: u64,
    /// Sampler.
    pub sampler: Sampler,
    /// Optional seed gesture: `frames × x_dim` targets whose last frames seed the first window.
    pub seed_gesture: Option<Vec<f32>>,
    /// Re-quantise the upper body through the run's VQ-VAE (when it has one).
    pub use_vq: bool,
    /// Gesture units held fixed: (code position, code); positions are at 3.75 Hz.
    pub force_codes: Vec<(usize, usize)>,
    /// The speech's WavLM features (`frames × dims` at 50 Hz, see [`crate::features`]) when the
    /// run was trained on WavLM; None for FBANK96 runs.
    pub audio_features: Option<std::sync::Arc<Vec<f32>>>,
    /// The WavLM checkpoint itself, for a compat run: the reference runs WavLM on each window's
    /// 4.8 s of speech, not on the whole file.
    pub window_wavlm: Option<WindowWavlm>,
    /// The reference's hard-coded style (compat, SPEC Q26): the one-hot of Relaxed times 3,
    /// whatever `style` says. Off by default.
    pub compat_style_relaxed3: bool,
}

/// A WavLM checkpoint shared by the windows of a compat generation.
#[derive(Clone)]
pub struct WindowWavlm(pub std::sync::Arc<crate::features::WavLmFeatures>);

impl std::fmt::Debug for WindowWavlm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "WindowWavlm({})", self.0.path.display())
    }
}

impl Default for GenerateOptions {
    /// The first skeleton, Neutral, seed 123456, DDIM with 50 deterministic steps, gesture units
    /// when the run has a VQ-VAE: `unigesture generate`'s defaults.
    fn default() -> Self {
        GenerateOptions {
            skeleton: 0,
            style: Style::Neutral,
            style_to: None,
            guidance: None,
            seed: 123456,
            sampler: Sampler::Ddim { steps: 50, eta: 0.0 },
            seed_gesture: None,
            use_vq: true,
            force_codes: Vec::new(),
            audio_features: None,
            window_wavlm: None,
            compat_style_relaxed3: false,
        }
    }
}

/// One sampled window, as the reinforcement-learning stage replays it.
#[derive(Clone, Debug)]
pub struct WindowTrace {
    /// Standardised audio features `window × audio_dim`.
    pub audio: Vec<f32>,
    /// The seed frames `seed_frames × x_dim` (network units).
    pub seed: Vec<f32>,
    /// x at the final denoiser call, `x_dim × window`.
    pub last_input: Vec<f32>,
    /// The step of that call.
    pub last_step: usize,
    /// The sample `window × x_dim` (network units).
    pub x0: Vec<f32>,
    /// The first audio sample of the window (negative before the start).
    pub start_sample: i64,
}

/// A generated motion.
#[derive(Clone, Debug)]
pub struct Generated {
    /// `latent_frames × latent` primal latent (7.5 fps).
    pub latent: Vec<f32>,
    /// `frames × channels` per-edge representation of the target skeleton (30 fps), trimmed to
    /// the audio's duration.
    pub motion: Vec<f32>,
    /// Motion frames.
    pub frames: usize,
    /// The upper-body gesture units (one per two latent frames), when a VQ-VAE was used.
    pub codes: Option<Vec<usize>>,
}

fn other(e: impl std::fmt::Display) -> RunError {
    RunError::Other(e.to_string())
}

/// A configuration in `run`'s `config.toml` that does not make a run: the file and what is wrong.
pub(crate) fn stored(run: &RunDir, e: ModelError) -> RunError {
    RunError::Format { path: run.path.join("config.toml"), message: e.to_string() }
}

impl DiffusionRun {
    /// Loads a diffusion run (its exported weights, or its newest checkpoint) and the
    /// retargeting run it names (a relative path is taken from the diffusion run's folder when it exists there).
    pub fn open(path: &Path) -> Result<DiffusionRun, RunError> {
        let run = RunDir::open_stage(path, "diffusion", "a diffusion run")?;
        let config: DiffusionTrainConfig = run.read_toml("config.toml")?;
        config.validate_stored().map_err(|e| stored(&run, e))?;
        let retarget_path = {
            let p = PathBuf::from(&config.retarget_run);
            // A relative path is taken from the run's folder first (a shipped or moved run pair).
            if p.is_relative() && path.join(&p).is_dir() { path.join(p) } else { p }
        };
        let retarget = RetargetRun::open(&retarget_path)?;
        let device = ug_models::default_device();
        let fresh = Denoiser::new(&config.model, &device)?;
        let (model, step) = crate::weights::load_latest(fresh, &run, "denoiser.bpk")?;
        let Standardisation { audio_mean, audio_std, x0_mean, x0_scale } = Standardisation::read(&run, &config)?;
        let vq_path = path.join("vqvae");
        let vq = if vq_path.join("config.toml").is_file() { Some(VqRun::open(&vq_path)?) } else { None };
        let engine = ug_models::engine_wanted().then(|| model.engine(&config.model));
        let student_path = path.join(DISTILLED_DIR);
        let student = if student_path.join("config.toml").is_file() {
            let dir = RunDir::open_stage(&student_path, "distill", "a distilled sampler")?;
            let distill: DistillConfig = dir.read_toml("config.toml")?;
            distill.validate().map_err(|e| stored(&dir, e))?;
            let fresh = Denoiser::new(&config.model, &device)?;
            let (model, _) = crate::weights::load_latest(fresh, &dir, "student.bpk")?;
            let engine = ug_models::engine_wanted().then(|| model.engine(&config.model));
            Some(Student { steps: distill.student_steps, model, engine })
        } else {
            None
        };
        let mut run = DiffusionRun {
            retarget,
            step,
            model,
            engine,
            audio_mean,
            audio_std,
            x0_mean,
            x0_scale,
            config,
            device,
            vq: None,
            student,
        };
        if let Some(vq) = vq {
            run.attach_vq(vq)?;
        }
        Ok(run)
    }

    /// Decodes with `retarget` instead of the run's own retargeting run: one that extends it
    /// (`unigesture add-skeleton`), with the same latent and the run's skeletons under the same
    /// names, so that the denoiser's latent means the same on them.
    pub fn use_retarget(&mut self, retarget: RetargetRun, path: &Path) -> Result<(), RunError> {
        let (had, has) = (self.retarget.latent_channels(), retarget.latent_channels());
        if had != has {
            return Err(other(format!(
                "{}: its latent has {has} channels, the diffusion run's retargeting run {had}; pass a run made from it by `unigesture add-skeleton`",
                path.display()
            )));
        }
        for s in &self.retarget.skeletons {
            let same = retarget.skeleton_index(&s.spec.name).is_some_and(|k| {
                let t = &retarget.skeletons[k];
                t.spec.parents == s.spec.parents && t.mean == s.mean && t.std == s.std
            });
            if !same {
                return Err(other(format!(
                    "{} does not extend the diffusion run's retargeting run: its skeleton '{}' is missing or differs; pass a run made from it by `unigesture add-skeleton`",
                    path.display(),
                    s.spec.name
                )));
            }
        }
        self.retarget = retarget;
        Ok(())
    }

    /// Uses `vq` to re-quantise the upper body of generated latents; it must have been trained
    /// on latents of this run's retargeting network (same channel layout).
    pub fn attach_vq(&mut self, vq: VqRun) -> Result<(), RunError> {
        let l = self.retarget.latent_channels();
        if vq.config.upper[1] > l || vq.config.node_channels * 7 != l {
            return Err(other(format!(
                "the VQ-VAE {} was trained on latents of {} channels, this run's are {l}",
                vq.path.display(),
                vq.config.node_channels * 7
            )));
        }
        self.vq = Some(vq);
        Ok(())
    }

    /// Replaces the upper-body channels of `latent` (`frames × l`) by their VQ-VAE reconstruction,
    /// holding `force` codes fixed; returns the codes.
    pub(crate) fn requantise(
        &self,
        vq: &VqRun,
        latent: &mut [f32],
        force: &[(usize, usize)],
    ) -> Result<Vec<usize>, RunError> {
        let l = self.retarget.latent_channels();
        let [lo, hi] = vq.config.upper;
        let frames = latent.len() / l;
        // An even number of frames: the last one repeated if needed.
        let even = frames.div_ceil(2) * 2;
        let upper: Vec<f32> =
            (0..even).flat_map(|f| latent[f.min(frames - 1) * l + lo..f.min(frames - 1) * l + hi].to_vec()).collect();
        let mut codes = vq.encode_codes(&upper);
        for &(i, c) in force {
            if i >= codes.len() || c >= vq.codes() {
                return Err(other(format!(
                    "forced code {c} at position {i}: the motion has {} code positions and the codebook {} codes",
                    codes.len(),
                    vq.codes()
                )));
            }
            codes[i] = c;
        }
        let decoded = vq.decode_codes(&codes);
        for f in 0..frames {
            latent[f * l + lo..f * l + hi].copy_from_slice(&decoded[f * (hi - lo)..(f + 1) * (hi - lo)]);
        }
        Ok(codes)
    }

    fn style_tensor(&self, s: Style) -> Tensor<2> {
        Tensor::from_data(TensorData::new(s.one_hot().to_vec(), [1, 7]), &self.device)
    }

    fn keep(&self, v: f32) -> Tensor<1> {
        Tensor::from_data(TensorData::new(vec![v], [1]), &self.device)
    }

    /// Samples the windows of 16 kHz mono `audio` with `model` (the run's own, or a policy being
    /// fine-tuned), each seeded with the previous one's last frames: a loop over a
    /// [`WindowStream`]. `on_window(i, of)` reports progress.
    pub fn rollout(
        &self,
        model: &Denoiser,
        audio: &[f32],
        options: &GenerateOptions,
        on_window: &dyn Fn(usize, usize),
    ) -> Result<Vec<WindowTrace>, RunError> {
        let k = self.windows_for(audio.len());
        let mut stream = WindowStream::new(self, model, options)?;
        let mut traces: Vec<WindowTrace> = Vec::with_capacity(k);
        for i in 0..k {
            on_window(i, k);
            traces.push(stream.next_window(audio)?);
        }
        on_window(k, k);
        Ok(traces)
    }

    /// The number of windows that cover `samples` samples of 16 kHz speech.
    pub fn windows_for(&self, samples: usize) -> usize {
        let c = &self.config.model;
        // compat drops the speech after the last whole window (Q30); at least one window.
        window_count(c.profile, latent_frames_for(samples), c.new_frames()).max(1)
    }

    /// Whether the run follows the reference's numerics.
    pub fn is_compat(&self) -> bool {
        self.config.model.profile.is_compat()
    }

    /// x0 frames (`frames × x_dim`) in the latent's own units (undoing the
    /// target standardisation when the run uses it).
    pub fn unstandardise(&self, frames: &mut [f32]) {
        let x_dim = self.config.model.x_dim;
        if let Some(scale) = &self.x0_scale {
            for (i, v) in frames.iter_mut().enumerate() {
                *v = *v * scale[i % x_dim] + self.x0_mean[i % x_dim];
            }
        }
    }

    /// Standardises `frames × dims` speech features with the run's statistics.
    pub fn standardise_audio(&self, features: &mut [f32]) {
        standardise(features, &self.audio_mean, &self.audio_std);
    }

    /// The per-dimension (mean, scale) of a standardised target, when the run uses one.
    pub fn target_scale(&self) -> Option<(&[f32], &[f32])> {
        self.x0_scale.as_deref().map(|s| (self.x0_mean.as_slice(), s))
    }

    /// The style one-hot `(1, 7)` and a keep mask `(1)` on the run's device.
    pub fn style_and_keep(&self, s: Style) -> (Tensor<2>, Tensor<1>) {
        (self.style_tensor(s), self.keep(1.0))
    }

    /// The run's denoiser.
    pub fn model(&self) -> &Denoiser {
        &self.model
    }

    /// Whether sampling with the run's own network uses the CPU inference engine
    /// ([`DenoiserEngine`], the default on the CPU; `UNIGESTURE_ENGINE=burn` turns it off) rather
    /// than burn's forward pass.
    pub fn uses_engine(&self) -> bool {
        self.engine.is_some()
    }

    /// Switches the CPU inference engine on or off for this run.
    pub fn set_engine(&mut self, on: bool) {
        self.engine = on.then(|| self.model.engine(&self.config.model));
        if let Some(s) = &mut self.student {
            s.engine = on.then(|| s.model.engine(&self.config.model));
        }
    }

    /// The network evaluations per window of the run's distilled student
    /// ([`Sampler::Distilled`]), when it has one (`unigesture train distill`).
    pub fn distilled_steps(&self) -> Option<usize> {
        self.student.as_ref().map(|s| s.steps)
    }

    /// The sampler `--sampler distilled` means for this run: its student's, or an error that
    /// says how to make one.
    pub fn distilled_sampler(&self) -> Result<Sampler, RunError> {
        self.distilled_steps().map(|steps| Sampler::Distilled { steps }).ok_or_else(|| {
            other("this diffusion run has no distilled sampler: make one with `unigesture train distill --run RUN`")
        })
    }

    /// Generates motion for 16 kHz mono `audio`. `on_window(i, of)` reports progress.
    pub fn generate(
        &self,
        audio: &[f32],
        options: &GenerateOptions,
        on_window: &dyn Fn(usize, usize),
    ) -> Result<Generated, RunError> {
        let c = &self.config.model;
        let (x_dim, window, seed_frames) = (c.x_dim, c.window, c.seed_frames);
        let seconds = audio.len() as f64 / 16_000.0;
        let windows: Vec<Vec<f32>> =
            self.rollout(&self.model, audio, options, on_window)?.into_iter().map(|t| t.x0).collect();
        let mut x0 = if self.is_compat() {
            // The reference's chaining: each window's first 30 frames, a one-frame blend (Q28, Q29).
            splice_compat(&windows, x_dim, c.new_frames())
        } else {
            splice(&windows, x_dim, seed_frames, window, latent_frames_for(audio.len()))
        };
        self.unstandardise(&mut x0);
        let l = self.retarget.latent_channels();
        let mut latent: Vec<f32> = x0.chunks_exact(x_dim).flat_map(|f| f[..l].iter().copied()).collect();
        let codes = match (&self.vq, options.use_vq) {
            (Some(vq), true) => Some(self.requantise(vq, &mut latent, &options.force_codes)?),
            _ if !options.force_codes.is_empty() => {
                return Err(RunError::NoVq);
            }
            _ => None,
        };
        let mut motion = self.retarget.decode(options.skeleton, &latent, None);
        let channels = self.retarget.skeletons[options.skeleton].spec.channels();
        // compat keeps every decoded frame, as the reference writes them (Q29, Q30).
        let frames = if self.is_compat() {
            motion.len() / channels
        } else {
            ((seconds * 30.0).round() as usize).clamp(1, motion.len() / channels)
        };
        motion.truncate(frames * channels);
        Ok(Generated { latent, motion, frames, codes })
    }

    /// The x0 targets (`frames × x_dim`) of a motion of skeleton `k` (`frames × channels`,
    /// frames a multiple of 4): encoded latents with their derivatives and the foot features.
    pub fn targets_of(&self, k: usize, motion: &[f32], contact: &[f32]) -> Vec<f32> {
        let latent = self.retarget.encode(k, motion);
        let l = self.retarget.latent_channels();
        let frames = latent.len() / l;
        let aux: Vec<f32> = (0..frames).flat_map(|i| contact[i * 4 * 27..i * 4 * 27 + 27].to_vec()).collect();
        // compat: the reference's negative velocity (Q13), as its denoiser was trained on.
        ug_models::diffusion::x0_target_for(self.config.model.profile, &latent, l, &aux)
    }

    /// Checks that the run can sample with `sampler`: a distilled one needs the run's student,
    /// made for that many steps.
    pub fn check_sampler(&self, sampler: Sampler) -> Result<(), RunError> {
        if let Sampler::Distilled { steps } = sampler {
            let have = self.distilled_sampler()?.evaluations();
            if have != steps {
                return Err(other(format!(
                    "this run's distilled sampler takes {have} steps, not {steps}: distil again with --student-steps {steps}"
                )));
            }
        }
        Ok(())
    }

    /// The seed frames of the first window (`seed_frames × x_dim`, network units): the last
    /// frames of `options`' seed gesture, or the average pose (zeros in compat, Q32).
    pub fn initial_seed(&self, options: &GenerateOptions) -> Result<Vec<f32>, RunError> {
        let run = self;
        let c = &run.config.model;
        let (x_dim, seed_frames) = (c.x_dim, c.seed_frames);
        let mut seed: Vec<f32> = match &options.seed_gesture {
            Some(g) if g.len() >= seed_frames * x_dim => g[g.len() - seed_frames * x_dim..].to_vec(),
            Some(_) => return Err(other(format!("the seed gesture needs at least {seed_frames} latent frames"))),
            // The reference seeds the first window with zeros (Q32).
            None if run.is_compat() => vec![0.0; seed_frames * x_dim],
            None => (0..seed_frames).flat_map(|_| run.x0_mean.iter().copied()).collect(),
        };
        // The network works on standardised targets when the run was trained on them.
        if let Some(scale) = &run.x0_scale {
            for (i, v) in seed.iter_mut().enumerate() {
                *v = (*v - run.x0_mean[i % x_dim]) / scale[i % x_dim];
            }
        }
        Ok(seed)
    }

    /// Samples one window with `model` (the run's own, or a policy being fine-tuned) under
    /// `options`: `features` are the window's standardised audio features (`window ×
    /// audio_dim`), `seed` its seed frames (`seed_frames × x_dim`, network units), `start` the
    /// starting noise (`x_dim × window`; `None` draws it from `rng`). Returns the sample
    /// (`window × x_dim`, network units) and its trace.
    #[allow(clippy::too_many_arguments)]
    pub fn sample_window(
        &self,
        model: &Denoiser,
        options: &GenerateOptions,
        features: &[f32],
        seed: &[f32],
        start: Option<&[f32]>,
        schedule: &CosineSchedule,
        rng: &mut ChaCha8Rng,
    ) -> Result<(Vec<f32>, ug_models::diffusion::Traced), RunError> {
        let run = self;
        let c = &run.config.model;
        let (x_dim, window, seed_frames) = (c.x_dim, c.window, c.seed_frames);
        let a =
            Tensor::<3>::from_data(TensorData::new(features.to_vec(), [1, window, run.audio_mean.len()]), &run.device);
        // seed is frames × x_dim; the network takes (1, x_dim, frames).
        let s = Tensor::<2>::from_data(TensorData::new(seed.to_vec(), [seed_frames, x_dim]), &run.device)
            .transpose()
            .unsqueeze_dim::<3>(0);
        // The run's own network: the distilled student for its sampler, on the inference engine
        // where it is on; any other network (a policy being fine-tuned) on burn.
        let own = std::ptr::eq(model, &run.model);
        let (model, engine) = match (&run.student, options.sampler) {
            (Some(st), Sampler::Distilled { .. }) if own => (&st.model, st.engine.as_ref()),
            _ if own => (model, run.engine.as_ref()),
            _ => (model, None),
        };
        let style_tensor = |style: Style| {
            if options.compat_style_relaxed3 {
                let hot: Vec<f32> = Style::Relaxed.one_hot().iter().map(|v| v * 3.0).collect();
                Tensor::from_data(TensorData::new(hot, [1, 7]), &run.device)
            } else {
                run.style_tensor(style)
            }
        };
        let cond = |style: Style, keep: f32| {
            model.condition(a.clone(), style_tensor(style), s.clone(), run.keep(keep), run.keep(keep))
        };
        let main: Condition = cond(options.style, 1.0);
        let guidance = match (options.style_to, options.guidance) {
            (Some((other_style, gamma)), _) => Some(Guidance { other: cond(other_style, 1.0), gamma }),
            (None, Some(gamma)) => Some(Guidance { other: cond(options.style, 0.0), gamma }),
            (None, None) => None,
        };
        let net = engine.map_or(Network::Burn(model), Network::Engine);
        let t = match start {
            None => sample_traced_on(net, schedule, options.sampler, &main, guidance.as_ref(), [x_dim, window], rng),
            Some(x) => {
                let x = Tensor::<3>::from_data(TensorData::new(x.to_vec(), [1, x_dim, window]), &run.device);
                sample_traced_from(net, schedule, options.sampler, &main, guidance.as_ref(), x, rng)
            }
        };
        let frames =
            t.sample.clone().reshape([x_dim, window]).transpose().into_data().try_to_vec::<f32>().map_err(other)?;
        Ok((frames, t))
    }

    /// The device-independent size of the denoiser.
    pub fn parameters(&self) -> usize {
        self.model.num_params()
    }
}

/// Latent frames (7.5 fps, at least one) that cover `samples` samples of 16 kHz speech.
pub(crate) fn latent_frames_for(samples: usize) -> usize {
    (samples as f64 / 16_000.0 * 7.5).ceil().max(1.0) as usize
}

/// The first 16 kHz sample window `index` reads, for windows of `new` new latent frames after
/// `seed` seed frames (negative before the start).
pub fn window_start_sample(index: usize, new: usize, seed: usize) -> i64 {
    ((index * new) as f64 * SAMPLES_PER_FRAME).round() as i64 - (seed as f64 * SAMPLES_PER_FRAME).round() as i64
}

/// Window-by-window sampling: each call samples the next window of latent frames from the
/// speech, seeded with the last frames of the window before (the state this type carries,
/// with the noise generator). Generating a whole file ([`DiffusionRun::rollout`],
/// [`DiffusionRun::generate`]) is a loop over it; a streaming caller feeds the speech as it
/// arrives and calls [`WindowStream::next_window`] once [`WindowStream::samples_needed`]
/// samples are there.
///
/// Window `i` conditions on the speech samples `[i·new − seed, i·new + window − seed)` latent
/// frames (at 16 000 / 7.5 samples each; 4.8 s from 0.8 s before the new frames for the
/// paper's sizes); samples not yet given, or before the start, read as silence.
pub struct WindowStream<'a> {
    run: &'a DiffusionRun,
    model: &'a Denoiser,
    options: &'a GenerateOptions,
    fb: Fbank96,
    schedule: CosineSchedule,
    rng: ChaCha8Rng,
    seed: Vec<f32>,
    precomputed: Option<(std::sync::Arc<Vec<f32>>, usize)>,
    index: usize,
}

impl<'a> WindowStream<'a> {
    /// A stream that samples with `model` (the run's own, [`DiffusionRun::model`], or a policy
    /// being fine-tuned) under `options`, starting from the seed gesture or the average pose.
    pub fn new(
        run: &'a DiffusionRun,
        model: &'a Denoiser,
        options: &'a GenerateOptions,
    ) -> Result<WindowStream<'a>, RunError> {
        if std::ptr::eq(model, &run.model) {
            run.check_sampler(options.sampler)?;
        }
        let seed = run.initial_seed(options)?;
        let precomputed = match (&run.config.features, &options.audio_features) {
            _ if run.is_compat() => {
                if !matches!(run.config.features, FeatureSpec::Wavlm { .. }) || options.window_wavlm.is_none() {
                    return Err(other(format!(
                        "this compat run was made on {}: pass the same checkpoint with --features wavlm:PATH",
                        run.config.features.describe()
                    )));
                }
                None
            }
            (FeatureSpec::Fbank96, None) => None,
            (FeatureSpec::Wavlm { dims, .. }, Some(f)) => Some((f.clone(), *dims)),
            (FeatureSpec::Fbank96, Some(_)) => {
                return Err(RunError::UnwantedFeatures { trained: FeatureSpec::Fbank96.describe() });
            }
            (spec @ FeatureSpec::Wavlm { .. }, None) => {
                return Err(other(format!(
                    "this run was trained on {}: pass the same checkpoint with --features wavlm:PATH",
                    spec.describe()
                )));
            }
        };
        Ok(WindowStream {
            run,
            model,
            options,
            fb: Fbank96::new(),
            schedule: CosineSchedule::new(),
            rng: ChaCha8Rng::seed_from_u64(options.seed),
            seed,
            precomputed,
            index: 0,
        })
    }

    /// The index of the next window.
    pub fn index(&self) -> usize {
        self.index
    }

    /// The first 16 kHz sample the next window reads (negative before the start).
    pub fn start_sample(&self) -> i64 {
        let c = &self.run.config.model;
        window_start_sample(self.index, c.new_frames(), c.seed_frames)
    }

    /// How many samples of speech from the start the next window reads.
    pub fn samples_needed(&self) -> i64 {
        self.start_sample() + (self.run.config.model.window as f64 * SAMPLES_PER_FRAME).round() as i64
    }

    /// Samples the next window from the speech given so far (`audio`, 16 kHz mono, from the
    /// start) and makes its last frames the seed of the one after.
    pub fn next_window(&mut self, audio: &[f32]) -> Result<WindowTrace, RunError> {
        self.next_window_from(audio, 0)
    }

    /// [`WindowStream::next_window`] on part of the speech: `audio` holds the samples from
    /// sample `offset` on, at least up to [`WindowStream::samples_needed`] (or to the end of the
    /// speech). Speech features precomputed for the whole file need `offset` 0.
    pub fn next_window_from(&mut self, audio: &[f32], offset: i64) -> Result<WindowTrace, RunError> {
        let run = self.run;
        let c = &run.config.model;
        let (x_dim, window, new) = (c.x_dim, c.window, c.new_frames());
        // Window i covers samples [64000·i − 12800, 64000·i + 64000) for the paper's sizes.
        let start = self.start_sample();
        if offset > 0 && (self.precomputed.is_some() || start < offset) {
            return Err(other(format!(
                "window {} reads speech from sample {start}, before the {offset} kept (or from precomputed features)",
                self.index
            )));
        }
        let cut = self.precomputed.as_ref().map(|(f, dims)| (f.as_slice(), *dims));
        let local = start - offset;
        let mut features = match &self.options.window_wavlm {
            // The reference: WavLM on the window's own 4.8 s, interpolated to its frames.
            Some(w) if run.is_compat() => w.0.window_features(audio, local, window),
            _ => window_speech(&self.fb, audio, cut, local, window, run.config.pool_audio, run.config.onset_audio),
        };
        standardise(&mut features, &run.audio_mean, &run.audio_std);
        let (frames, t) =
            run.sample_window(self.model, self.options, &features, &self.seed, None, &self.schedule, &mut self.rng)?;
        let last_input = t.last_input.into_data().try_to_vec::<f32>().map_err(other)?;
        let trace = WindowTrace {
            audio: features,
            seed: std::mem::take(&mut self.seed),
            last_input,
            last_step: t.last_step,
            x0: frames.clone(),
            start_sample: start,
        };
        self.seed = frames[new * x_dim..].to_vec();
        self.index += 1;
        Ok(trace)
    }
}
