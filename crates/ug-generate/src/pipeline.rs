//! The generation pipeline: speech in, motion of a chosen skeleton out.
//!
//! [`Generator`] holds a diffusion run with its retargeting run (and VQ-VAE, when it has one),
//! or the embedded demo model. [`Generator::generate`] takes [`Speech`] and a [`Request`] and
//! runs every step: speech features, window-by-window sampling ([`WindowStream`]), splicing,
//! the VQ-VAE's re-quantisation of the upper body, decoding on the chosen skeleton, the output
//! skeleton layout and the foot-contact IK. The [`Output`] holds the latent, the motion (joint
//! rotations; world positions by forward kinematics) and writes a BVH.
//!
//! ```
//! use ug_generate::{Generator, Request, Speech};
//!
//! let generator = Generator::demo()?;
//! let speech = Speech::from_wav(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/speech/speech.wav"))?;
//! let request = Request::new(generator.skeleton("zeggs")?);
//! let output = generator.generate(&speech, &request, &|_, _| {})?;
//! let out = std::env::temp_dir().join("ug-generate-doctest.bvh");
//! output.write_bvh(&out)?;
//! assert_eq!(output.motion.frames(), (speech.seconds() * 30.0).round() as usize);
//! # std::fs::remove_file(out).ok();
//! # Ok::<(), ug_generate::GenerateError>(())
//! ```
//!
//! [`WindowStream`]: crate::diffusion::WindowStream

use std::path::{Path, PathBuf};

pub use ug_data::representation::Layout;
use ug_data::representation::{edge_frames, edge_motion};
use ug_motion::ops::{FootIkOptions, FootIkReport, apply_profile, contact_features, foot_ik, resample, unify_with};
use ug_motion::{Motion, Profile, ReadOptions, WriteOptions, read_bvh, write_bvh};

use crate::diffusion::{DiffusionRun, GenerateOptions, Generated};
use crate::run::RunError;

/// Why generation failed.
#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    /// A run could not be read, or sampling failed.
    #[error(transparent)]
    Run(#[from] RunError),
    /// The speech could not be read.
    #[error(transparent)]
    Audio(#[from] ug_audio::LoadError),
    /// The speech could not be brought to 16 kHz.
    #[error(transparent)]
    Resample(#[from] ug_audio::resample::ResampleError),
    /// A BVH file could not be read or written.
    #[error(transparent)]
    Bvh(#[from] ug_motion::BvhError),
    /// A skeleton profile does not fit the motion.
    #[error(transparent)]
    Profile(#[from] ug_motion::ProfileError),
    /// Motion could not be built or resampled.
    #[error(transparent)]
    Motion(#[from] ug_motion::MotionError),
    /// The foot-contact IK failed.
    #[error(transparent)]
    Ik(#[from] ug_motion::ops::IkError),
    /// A file could not be read or written.
    #[error("{path}: {source}", path = path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The input does not fit the model (a message naming the input).
    #[error("{0}")]
    Input(String),
}

/// Speech to gesture to: 16 kHz mono samples.
#[derive(Clone, Debug, Default)]
pub struct Speech {
    /// The samples, 16 kHz mono.
    pub samples: Vec<f32>,
}

impl Speech {
    /// Reads a WAV file (any encoding and rate; stereo is mixed down).
    pub fn from_wav(path: impl AsRef<Path>) -> Result<Speech, GenerateError> {
        Ok(Speech { samples: ug_audio::load_16k(path)? })
    }

    /// Mono samples at `rate` Hz, resampled to 16 kHz.
    pub fn from_samples(samples: &[f32], rate: u32) -> Result<Speech, GenerateError> {
        let target = ug_audio::SAMPLE_RATE;
        let samples = if rate == target { samples.to_vec() } else { ug_audio::resample(samples, rate, target)? };
        Ok(Speech { samples })
    }

    /// The duration in seconds.
    pub fn seconds(&self) -> f64 {
        self.samples.len() as f64 / 16_000.0
    }
}

/// What to generate: the sampling options and what to do with the motion.
#[derive(Clone, Debug, Default)]
pub struct Request {
    /// Skeleton, style, seed, sampler, seed gesture, gesture units and speech features.
    pub options: GenerateOptions,
    /// The joints of the output motion.
    pub layout: Layout,
    /// Post-process with the foot-contact IK: the feet stay put while they touch the ground.
    pub ik: bool,
    /// The profile whose foot joints the IK pins (default: the run's profile of the skeleton).
    pub ik_profile: Option<Profile>,
}

impl Request {
    /// The defaults for skeleton `skeleton` (an index of the run's; [`Generator::skeleton`]
    /// finds it by name): Neutral, seed 123456, DDIM-50, the decoder's layout with `_virtual`
    /// joints, no IK.
    pub fn new(skeleton: usize) -> Request {
        Request { options: GenerateOptions { skeleton, ..GenerateOptions::default() }, ..Request::default() }
    }
}

/// Generated motion.
#[derive(Clone, Debug)]
pub struct Output {
    /// The latent, the decoder's per-edge motion and the gesture units.
    pub generated: Generated,
    /// The motion of the chosen skeleton in the chosen layout (after the IK when asked for).
    pub motion: Motion,
    /// The skeleton's name.
    pub skeleton: String,
    /// What the IK did, when it ran.
    pub ik: Option<IkResult>,
}

/// The foot-contact IK's work on a generated motion.
#[derive(Clone, Debug)]
pub struct IkResult {
    /// Contacts and residuals.
    pub report: FootIkReport,
    /// The motion before the IK.
    pub before: Motion,
}

impl Output {
    /// World positions of every joint in every frame (forward kinematics).
    pub fn positions(&self) -> ug_motion::Fk {
        self.motion.fk()
    }

    /// Writes the motion as a BVH file (atomically; centimetres).
    pub fn write_bvh(&self, path: impl AsRef<Path>) -> Result<(), GenerateError> {
        Ok(write_bvh(path, &self.motion, &WriteOptions::default())?)
    }

    /// The BVH text of the motion.
    pub fn bvh(&self) -> Result<Vec<u8>, GenerateError> {
        let mut out = Vec::new();
        ug_motion::bvh::write_bvh_to(&mut out, &self.motion, &WriteOptions::default())
            .map_err(|source| GenerateError::Io { path: PathBuf::from("<memory>"), source })?;
        Ok(out)
    }
}

/// A model ready to generate: a diffusion run, its retargeting run and its VQ-VAE.
pub struct Generator {
    run: DiffusionRun,
    /// The unpacked embedded model, removed when the generator is dropped.
    _unpacked: Option<tempfile::TempDir>,
}

impl Generator {
    /// Opens a diffusion run made by `unigesture train diffusion` (with the retargeting run it
    /// names and its `vqvae/` folder, when it has one).
    pub fn open(path: impl AsRef<Path>) -> Result<Generator, GenerateError> {
        Ok(Generator { run: DiffusionRun::open(path.as_ref())?, _unpacked: None })
    }

    /// The embedded demo model (zeggs and trinity skeletons, trained on a synthetic corpus).
    pub fn demo() -> Result<Generator, GenerateError> {
        let (dir, path) = crate::demo::unpack()?;
        Ok(Generator { run: DiffusionRun::open(&path)?, _unpacked: Some(dir) })
    }

    /// The runs in use.
    pub fn run(&self) -> &DiffusionRun {
        &self.run
    }

    /// The runs in use, to attach a VQ-VAE ([`DiffusionRun::attach_vq`]).
    pub fn run_mut(&mut self) -> &mut DiffusionRun {
        &mut self.run
    }

    /// The skeletons' names, in index order.
    pub fn skeleton_names(&self) -> Vec<&str> {
        self.run.retarget.skeletons.iter().map(|s| s.spec.name.as_str()).collect()
    }

    /// The index of the skeleton named `name` (case-insensitive).
    pub fn skeleton(&self, name: &str) -> Result<usize, GenerateError> {
        self.run.retarget.skeleton_index(name).ok_or_else(|| {
            GenerateError::Input(format!(
                "unknown skeleton '{name}': the model knows {}",
                self.run.retarget.skeleton_names()
            ))
        })
    }

    /// The x0 frames of a seed gesture: the last 0.8 s of `path`, a BVH on one of the run's
    /// skeletons, seed the first window ([`GenerateOptions::seed_gesture`]).
    pub fn seed_gesture(&self, path: &Path) -> Result<Vec<f32>, GenerateError> {
        let file = read_bvh(path, &ReadOptions::default())?;
        let skeletons = &self.run.retarget.skeletons;
        let k = skeletons
            .iter()
            .position(|s| s.spec.profile.missing_joints(file.motion.skeleton()).is_empty())
            .ok_or_else(|| {
                GenerateError::Input(format!(
                    "{}: its skeleton is none of the run's ({})",
                    path.display(),
                    self.run.retarget.skeleton_names()
                ))
            })?;
        let profile = &skeletons[k].spec.profile;
        let (unified, _) =
            unify_with(&apply_profile(&file.motion, profile)?, profile, self.run.retarget.unification())?;
        let mut m = resample(&unified, 30.0)?;
        let frames = m.frames() / 4 * 4;
        if frames < 24 {
            return Err(GenerateError::Input(format!(
                "{}: a seed gesture needs at least 0.8 s of motion",
                path.display()
            )));
        }
        m.truncate(frames);
        let contact: Vec<f32> = contact_features(&m, profile)?.iter().flat_map(|r| r.map(|x| x as f32)).collect();
        Ok(self.run.targets_of(k, &edge_frames(&m), &contact))
    }

    /// Generates motion for `speech`. `on_window(i, of)` reports progress window by window.
    pub fn generate(
        &self,
        speech: &Speech,
        request: &Request,
        on_window: &dyn Fn(usize, usize),
    ) -> Result<Output, GenerateError> {
        let k = request.options.skeleton;
        let skeletons = &self.run.retarget.skeletons;
        let spec = &skeletons
            .get(k)
            .ok_or_else(|| GenerateError::Input(format!("skeleton {k}: the model has {}", skeletons.len())))?
            .spec;
        let target = spec.skeleton().map_err(RunError::from)?;
        let generated = self.run.generate(&speech.samples, &request.options, on_window)?;
        let mut motion = edge_motion(&generated.motion, &target, request.layout)?;
        let mut ik = None;
        if request.ik {
            let profile = request.ik_profile.as_ref().unwrap_or(&spec.profile);
            let height = profile.height(motion.skeleton())?;
            let (fixed, report) = foot_ik(&motion, profile, &FootIkOptions { height, smooth_root: false })?;
            ik = Some(IkResult { report, before: std::mem::replace(&mut motion, fixed) });
        }
        Ok(Output { generated, motion, skeleton: spec.name.clone(), ik })
    }
}
