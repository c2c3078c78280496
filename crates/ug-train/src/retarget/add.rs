//! Adding a skeleton to a trained retargeting run without retraining it: only the new
//! skeleton's static encoder, encoder and decoder are trained, against the frozen networks of
//! the run's skeletons, so that its latent is the run's primal latent and every model trained on
//! that latent (the diffusion model) serves the new skeleton as it is.
//!
//! The new skeleton's takes are unpaired: nothing says which motion of another skeleton matches
//! one of its takes. The losses use only what such takes allow (SPEC §4.7's terms, restricted to
//! pairs whose source is the new skeleton N, and one more cycle):
//!
//! - **reconstruction** `rec`: D_N(E_N(m)) against m, as SPEC §4.7 (normalised channels plus
//!   ×100 of height-normalised root and joint positions);
//! - **cycle reconstruction** `cycle`: for each run skeleton X, D_N(E_X(D_X(E_N(m)))) against m:
//!   N's decoder must read the latents that X's frozen encoder writes;
//! - **latent consistency** `latent`: L1 of E_N(m) against E_X(D_X(E_N(m))) for every X and
//!   against E_N(D_N(E_N(m))): N's latent must be one the frozen networks reproduce;
//! - **end-effector velocity** `ee` (SPEC §4.7: height-normalised, with the ×100 term where the
//!   effector rests) and **end-effector position** `ee_pos` (chain-normalised, as the run's
//!   training) between m and D_X(E_N(m)) for every X: decoded on another skeleton, N's latent
//!   moves hands, head and feet as m does.
//!
//! No discriminator: its adversarial term judges fakes decoded *into* a skeleton, and the only
//! fakes decoded into N come from latents of the run's skeletons, whose motion an unpaired
//! folder of N's takes does not have.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor, TensorData};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use ug_data::representation::edge_frames;
use ug_data::stats::compute_stats;
use ug_generate::retarget::RetargetTrainConfig;
use ug_generate::run::{RunDir, RunError, RunMeta};
use ug_models::retarget::{RetargetModel, SkeletonNets, SkeletonSpec, Statics};
use ug_motion::ops::{Unification, apply_profile, resample, unify_with};
use ug_motion::{Profile, ReadOptions, read_bvh};

use super::data::{SkeletonData, channel_major_window, floor_std, normalise};
use super::losses::{SkeletonCtx, effector_loss, effector_reach, effector_velocity, mse4, reconstruction};
use super::train::{adam, step_rng};
use crate::run::{Progress, Schedule, Stepper, TrainReport, run_steps};

pub use ug_config::{AddSkeletonConfig, AddWeights};

/// The columns of an add-skeleton run's `losses.csv` (then `val`), in [`Stepper::step`] order.
pub const COLUMNS: [&str; 6] = ["total", "rec", "cycle", "latent", "ee", "ee_pos"];

/// File name of the add-skeleton settings in the output run.
pub const ADD_CONFIG: &str = "add_skeleton.toml";

/// The new skeleton's takes, prepared as the run's training takes were.
#[derive(Clone, Debug)]
pub struct NewSkeletonTakes {
    /// The skeleton (its rest offsets from the first take).
    pub spec: SkeletonSpec,
    /// Take names and their per-edge representation (`frames × channels`, 30 fps).
    pub takes: Vec<(String, Vec<f32>)>,
}

fn bvh_files(dir: &Path) -> Result<Vec<PathBuf>, RunError> {
    if !dir.is_dir() {
        return Err(RunError::Other(format!("{}: not a folder of BVH takes", dir.display())));
    }
    let mut files: Vec<PathBuf> = walkdir::WalkDir::new(dir)
        .follow_links(true)
        .into_iter()
        .filter_map(Result::ok)
        .map(|e| e.into_path())
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("bvh")))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(RunError::Other(format!("{}: no .bvh files in the folder", dir.display())));
    }
    Ok(files)
}

/// Reads every BVH take below `dir` with `profile` (joints kept, rest pose unified by
/// `unification`, resampled to 30 fps, whole latent frames). Every take must have the profile's
/// joints and at least `window` frames; the first failure is the error, naming its file.
pub fn read_new_skeleton(
    dir: &Path,
    profile: &Profile,
    unification: Unification,
    window: usize,
) -> Result<NewSkeletonTakes, RunError> {
    let mut takes = Vec::new();
    let mut first: Option<(ug_motion::Skeleton, PathBuf)> = None;
    for path in bvh_files(dir)? {
        let file = read_bvh(&path, &ReadOptions::default()).map_err(|e| RunError::Other(e.to_string()))?;
        let missing = profile.missing_joints(file.motion.skeleton());
        if !missing.is_empty() {
            return Err(RunError::Other(format!(
                "{}: the profile '{}' needs joints the file lacks: {}",
                path.display(),
                profile.name,
                missing.join(", ")
            )));
        }
        let at = |e: &dyn std::fmt::Display| RunError::Other(format!("{}: {e}", path.display()));
        let kept = apply_profile(&file.motion, profile).map_err(|e| at(&e))?;
        let (unified, _) = unify_with(&kept, profile, unification).map_err(|e| at(&e))?;
        let mut motion = resample(&unified, 30.0).map_err(|e| at(&e))?;
        if motion.frames() < window {
            return Err(RunError::Other(format!(
                "{}: {} frames at 30 fps, shorter than one training window ({window} frames, {:.2} s)",
                path.display(),
                motion.frames(),
                window as f64 / 30.0
            )));
        }
        motion.truncate(motion.frames() / 4 * 4);
        match &first {
            None => first = Some((motion.skeleton().clone(), path.clone())),
            Some((s, p)) if s.parent_array() != motion.skeleton().parent_array() => {
                return Err(RunError::Other(format!(
                    "{}: its joints are connected otherwise than in {}; one skeleton per folder",
                    path.display(),
                    p.display()
                )));
            }
            Some(_) => {}
        }
        let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        takes.push((name, edge_frames(&motion)));
    }
    let Some((skeleton, path)) = first else { unreachable!("bvh_files returns at least one file") };
    let height = profile.height(&skeleton).map_err(|e| RunError::Other(format!("{}: {e}", path.display())))?;
    let spec = SkeletonSpec {
        name: profile.name.clone(),
        profile: profile.clone(),
        parents: skeleton.parent_array(),
        offsets: skeleton.joints().iter().map(|j| j.offset.into()).collect(),
        height,
    };
    Ok(NewSkeletonTakes { spec, takes })
}

/// What [`add_skeleton`] did.
#[derive(Clone, Debug)]
pub struct AddReport {
    /// The training session.
    pub train: TrainReport,
    /// Takes and minutes of motion trained on.
    pub takes: usize,
    /// See `takes`.
    pub minutes: f64,
    /// The new skeleton's index in the output run.
    pub index: usize,
}

fn other(e: impl std::fmt::Display) -> RunError {
    RunError::Other(e.to_string())
}

/// Adds the skeleton of `profile`, from the BVH takes in `config.bvh`, to the retargeting run
/// `config.base_run`, writing a retargeting run with one more skeleton to `out`. The base run's
/// networks are frozen and written unchanged; `resume` continues a stopped run from its newest
/// checkpoint (same batches, same losses). Everything is checked before anything is written.
pub fn add_skeleton(
    out: &Path,
    profile: &Profile,
    config: &AddSkeletonConfig,
    resume: bool,
    progress: &dyn Progress,
) -> Result<AddReport, RunError> {
    let config = if resume {
        let saved: AddSkeletonConfig = RunDir::open(out)?.read_toml(ADD_CONFIG)?;
        AddSkeletonConfig { steps: saved.steps.max(config.steps), ..saved }
    } else {
        if out.join("config.toml").exists() {
            return Err(RunError::Exists { path: out.to_path_buf() });
        }
        config.clone()
    };
    config.validate()?;
    let base_dir = RunDir::open_stage(&config.base_run, "retarget", "a retargeting run")?;
    let base_config: RetargetTrainConfig = base_dir.read_toml("config.toml")?;
    let base_specs: Vec<SkeletonSpec> = base_dir.read_json("skeletons.json")?;
    if base_specs.iter().any(|s| s.name.eq_ignore_ascii_case(&profile.name)) {
        return Err(RunError::Other(format!(
            "{} already has a skeleton named '{}'; give the profile another name",
            base_dir.path.display(),
            profile.name
        )));
    }
    let unification = if base_config.profile.is_compat() { Unification::Compat } else { Unification::Paper };
    let window = base_config.window;
    let new = read_new_skeleton(Path::new(&config.bvh), profile, unification, window)?;
    // The new skeleton's graph must pool to the run's seven primal nodes.
    let graph = new.spec.graph(&base_config.model).map_err(|e| {
        RunError::Other(format!(
            "the profile '{}' does not give the run's latent layout (7 primal nodes: legs, spine, head, arms, root): {e}",
            profile.name
        ))
    })?;

    let c = new.spec.channels();
    let rows: Vec<&[f32]> = new.takes.iter().map(|(_, m)| m.as_slice()).collect();
    let mut stats = compute_stats(&rows, c);
    floor_std(&mut stats.std, base_config.quaternion_std_floor, base_config.root_std_floor);
    let mut windows = Vec::new();
    for (_, take) in &new.takes {
        let mut m = take.clone();
        normalise(&mut m, &stats.mean, &stats.std);
        let frames = m.len() / c;
        let starts = (0..).map(|i| i * base_config.stride).take_while(|s| s + window <= frames);
        windows.extend(starts.map(|s| channel_major_window(&m, c, s, window)));
    }
    // Every tenth window is held out for the validation loss (when there are ten or more).
    let (mut train, mut val) = (Vec::new(), Vec::new());
    for (i, w) in windows.into_iter().enumerate() {
        if i % 10 == 9 { val.push(w) } else { train.push(w) }
    }
    if val.is_empty() {
        val = train.iter().take(4).cloned().collect();
    }
    let data = SkeletonData {
        spec: new.spec.clone(),
        mean: stats.mean.clone(),
        std: stats.std.clone(),
        channels: c,
        windows: train,
    };

    // Everything checked: write the run's description.
    let run = RunDir::new(out)?;
    if !resume {
        let specs: Vec<&SkeletonSpec> = base_specs.iter().chain([&new.spec]).collect();
        run.write_toml("config.toml", &base_config)?;
        run.write_toml(ADD_CONFIG, &config)?;
        run.write_json("meta.json", &RunMeta::now("retarget", config.seed))?;
        run.write_json("skeletons.json", &specs)?;
        std::fs::create_dir_all(run.path.join("stats"))
            .map_err(|source| RunError::Io { path: run.path.join("stats"), source })?;
        for s in &base_specs {
            let name = format!("stats/{}.safetensors", s.name);
            std::fs::copy(base_dir.path.join(&name), run.path.join(&name))
                .map_err(|source| RunError::Io { path: base_dir.path.join(&name), source })?;
        }
        let tensors = [("mean", vec![c], stats.mean.as_slice()), ("std", vec![c], stats.std.as_slice())];
        run.write_tensors(&format!("stats/{}.safetensors", new.spec.name), &tensors, &new.spec.name)?;
    } else {
        run.write_toml(ADD_CONFIG, &config)?;
    }

    let device = ug_models::default_device().autodiff();
    let fresh = RetargetModel::new(&base_config.model, &base_specs, base_config.seed, &device).map_err(other)?;
    let (base, _) = ug_generate::weights::load_latest(fresh, &base_dir, "generator.bpk")?;
    let base = base.no_grad();
    let mut ctx = Vec::new();
    for s in &base_specs {
        let [mean, std] = base_dir.read_tensors(&format!("stats/{}.safetensors", s.name), ["mean", "std"])?;
        ctx.push(SkeletonCtx::new(s, &mean, &std, &device)?);
    }
    let new_ctx = SkeletonCtx::new(&new.spec, &stats.mean, &stats.std, &device)?;
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0xADD5);
    let nets = SkeletonNets::new(&graph, &base_config.model, c, &mut rng, &device);
    let val_batch = batch_of(&val, c, window, &device);
    let mut stepper = AddStepper {
        base,
        nets,
        optim: adam(),
        ctx,
        new_ctx,
        data,
        val: val_batch,
        config: config.clone(),
        reverse: base_config.reverse_probability,
        run: run.clone(),
        device,
    };
    let schedule = Schedule::new("add-skeleton losses", config.steps, config.checkpoint_every, config.keep_checkpoints);
    let train = run_steps(&run, &mut stepper, resume, &schedule, progress)?;
    stepper.export()?;
    let frames: usize = new.takes.iter().map(|(_, m)| m.len() / c).sum();
    Ok(AddReport { train, takes: new.takes.len(), minutes: frames as f64 / 30.0 / 60.0, index: base_specs.len() })
}

fn batch_of(windows: &[Vec<f32>], c: usize, window: usize, device: &Device) -> Tensor<3> {
    let values: Vec<f32> = windows.iter().flatten().copied().collect();
    Tensor::from_data(TensorData::new(values, [windows.len(), c, window]), device)
}

struct AddStepper {
    base: RetargetModel,
    nets: SkeletonNets,
    optim: ModuleOptimizer,
    /// The run's skeletons, in model order.
    ctx: Vec<SkeletonCtx>,
    new_ctx: SkeletonCtx,
    data: SkeletonData,
    val: Tensor<3>,
    config: AddSkeletonConfig,
    reverse: f64,
    run: RunDir,
    device: Device,
}

/// The loss terms of one batch, unweighted.
struct Terms {
    rec: Tensor<1>,
    cycle: Tensor<1>,
    latent: Tensor<1>,
    ee: Tensor<1>,
    ee_pos: Tensor<1>,
}

impl AddStepper {
    fn terms(&self, m: &Tensor<3>) -> Terms {
        let b = m.dims()[0];
        let statics = |nets: &SkeletonNets, ctx: &SkeletonCtx| -> Statics {
            nets.statics.forward(ctx.static_input.clone().repeat_dim(0, b))
        };
        let n = &self.new_ctx;
        let s_new = statics(&self.nets, n);
        let real_fk = n.fk.forward(n.denormalise(m.clone()));
        let z = self.nets.encoder.forward(m.clone(), &s_new);
        let rec_out = self.nets.decoder.forward(z.clone(), &s_new);
        let rec_fk = n.fk.forward(n.denormalise(rec_out.clone()));
        let zero = || Tensor::<1>::zeros([1], &m.device());
        let rec = reconstruction(n, m, rec_out.clone(), &real_fk.root_relative, rec_fk.root_relative);
        let mut latent = (z.clone() - self.nets.encoder.forward(rec_out, &s_new)).abs().mean();
        let (mut cycle, mut ee, mut ee_pos) = (zero(), zero(), zero());
        let v_ref = effector_velocity(n, real_fk.global.clone());
        let reach_ref = effector_reach(n, real_fk.global.clone());
        for (nets, x) in self.base.skeletons.iter().zip(&self.ctx) {
            let s_x = statics(nets, x);
            let fake = nets.decoder.forward(z.clone(), &s_x);
            let fake_fk = x.fk.forward(x.denormalise(fake.clone()));
            let z_x = nets.encoder.forward(fake, &s_x);
            latent = latent + (z.clone() - z_x.clone()).abs().mean();
            ee = ee + effector_loss(v_ref.clone(), effector_velocity(x, fake_fk.global.clone()));
            ee_pos = ee_pos + mse4(reach_ref.clone(), effector_reach(x, fake_fk.global)) * 100.0;
            let back = self.nets.decoder.forward(z_x, &s_new);
            let back_fk = n.fk.forward(n.denormalise(back.clone()));
            cycle = cycle + reconstruction(n, m, back, &real_fk.root_relative, back_fk.root_relative);
        }
        Terms { rec, cycle, latent, ee, ee_pos }
    }

    fn total(&self, t: &Terms) -> Tensor<1> {
        let w = self.config.weights;
        t.rec.clone() * w.rec
            + t.cycle.clone() * w.cycle
            + t.latent.clone() * w.latent
            + t.ee.clone() * w.ee
            + t.ee_pos.clone() * w.ee_pos
    }

    /// The full model: the base run's networks as loaded, then the new skeleton's.
    fn full(&self) -> RetargetModel {
        let mut skeletons = self.base.skeletons.clone();
        skeletons.push(self.nets.clone());
        RetargetModel { skeletons }
    }

    /// Writes the full model as the run's inference weights, at the newest checkpoint's step.
    fn export(&self) -> Result<(), RunError> {
        let step = self.run.latest_checkpoint()?.map_or(0, |(s, _)| s);
        ug_generate::weights::export(&self.full(), &self.run, step)
    }
}

fn scalar(t: Tensor<1>) -> f64 {
    f64::from(t.into_scalar::<f32>())
}

impl Stepper for AddStepper {
    fn columns(&self) -> &'static [&'static str] {
        &COLUMNS
    }

    fn step(&mut self, step: usize) -> Result<Vec<f64>, RunError> {
        let mut rng = step_rng(self.config.seed, step);
        let m = self.data.batch(self.config.batch_size, self.reverse, &mut rng, &self.device);
        let terms = self.terms(&m);
        let total = self.total(&terms);
        let grads = GradientsParams::from_grads(total.clone().backward(), &self.nets);
        self.nets = self.optim.step(self.config.learning_rate, self.nets.clone(), grads);
        Ok(vec![
            scalar(total),
            scalar(terms.rec),
            scalar(terms.cycle),
            scalar(terms.latent),
            scalar(terms.ee),
            scalar(terms.ee_pos),
        ])
    }

    fn validate(&mut self) -> f64 {
        let terms = self.terms(&self.val);
        scalar(self.total(&terms))
    }

    fn save(&self, dir: &Path) -> Result<(), RunError> {
        // The whole model, so that the run opens like any retargeting run at this checkpoint.
        self.full().save_file(dir.join("generator.bpk")).map_err(other)?;
        self.optim.save(dir.join("optim_generator.bpk")).map_err(other)?;
        Ok(())
    }

    fn load(&mut self, dir: &Path) -> Result<(), RunError> {
        let mut full = self.full().try_load_file(dir.join("generator.bpk")).map_err(other)?;
        self.nets = full.skeletons.pop().ok_or_else(|| other("empty checkpoint"))?;
        self.optim = adam().load(dir.join("optim_generator.bpk")).map_err(other)?;
        Ok(())
    }
}
