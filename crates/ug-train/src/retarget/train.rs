//! The training loop: per step a generator update (discriminators frozen) then a discriminator
//! update, with checkpoints that `resume` continues from exactly.

use std::path::Path;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer, MultiGradientsParams};
use burn::tensor::{Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use ug_data::corpus::{tensors_from_bytes, tensors_to_bytes};
use ug_data::{Corpus, Split};
use ug_models::retarget::{Discriminators, RetargetModel, SkeletonSpec};

use super::RetargetTrainConfig;
use super::data::{SkeletonData, load_windows};
use super::losses::{Losses, SkeletonCtx, discriminator_loss, generator_step, generator_step_of_share, resting_counts};
use super::pool::ImagePool;
use crate::run::{LossLog, RunDir, RunError, RunMeta, TrainReport, start_session};

/// Progress callbacks of a training run.
pub trait TrainProgress {
    /// Training starts at `step` of `total`.
    fn start(&self, step: usize, total: usize);
    /// A step finished with these losses.
    fn step(&self, step: usize, losses: &Losses);
    /// A checkpoint was written.
    fn checkpoint(&self, step: usize, path: &Path);
}

fn other(e: impl std::fmt::Display) -> RunError {
    RunError::Other(e.to_string())
}

/// A per-step random stream that depends only on the seed and the step, so a resumed run draws
/// the same batches as an uninterrupted one.
pub(super) fn step_rng(seed: u64, step: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(step as u64 + 1);
    rng
}

pub(super) fn adam() -> ModuleOptimizer {
    AdamConfig::new().with_beta_1(0.9).with_beta_2(0.999).init()
}

struct State {
    model: RetargetModel,
    discs: Discriminators,
    optim_g: ModuleOptimizer,
    optim_d: ModuleOptimizer,
    pools: Vec<ImagePool>,
    step: usize,
}

fn save_checkpoint(run: &RunDir, state: &State, log: &LossLog, keep: usize) -> Result<std::path::PathBuf, RunError> {
    run.checkpoint(state.step, keep, |dir| {
        log.save_in_checkpoint(dir)?;
        state.model.clone().save_file(dir.join("generator.bpk")).map_err(other)?;
        state.discs.clone().save_file(dir.join("discriminators.bpk")).map_err(other)?;
        state.optim_g.save(dir.join("optim_generator.bpk")).map_err(other)?;
        state.optim_d.save(dir.join("optim_discriminators.bpk")).map_err(other)?;
        let mut named = Vec::new();
        for (k, pool) in state.pools.iter().enumerate() {
            for (i, s) in pool.samples.iter().enumerate() {
                named.push((format!("pool{k}.{i:03}"), vec![pool.shape[0], pool.shape[1]], s.as_slice()));
            }
        }
        let refs: Vec<(&str, Vec<usize>, &[f32])> = named.iter().map(|(n, s, v)| (n.as_str(), s.clone(), *v)).collect();
        let bytes = tensors_to_bytes(&refs, &state.step.to_string()).map_err(other)?;
        std::fs::write(dir.join("pools.safetensors"), bytes)
            .map_err(|source| RunError::Io { path: dir.join("pools.safetensors"), source })
    })
}

fn load_pools(path: &Path, skeletons: usize, capacity: usize) -> Result<Vec<ImagePool>, RunError> {
    let bytes = std::fs::read(path).map_err(|source| RunError::Io { path: path.into(), source })?;
    let mut tensors = tensors_from_bytes(&bytes).map_err(other)?;
    // Names are pool<k>.<index>, zero-padded, so sorting restores the order of the samples.
    let mut names: Vec<String> = tensors.keys().cloned().collect();
    names.sort();
    let mut pools: Vec<ImagePool> = (0..skeletons).map(|_| ImagePool::new(capacity)).collect();
    for name in names {
        let k: usize = name
            .strip_prefix("pool")
            .and_then(|r| r.split('.').next())
            .and_then(|s| s.parse().ok())
            .filter(|&k| k < skeletons)
            .ok_or_else(|| other(format!("bad pool tensor '{name}'")))?;
        let Some((shape, values)) = tensors.remove(&name) else { continue };
        let mut samples = std::mem::take(&mut pools[k].samples);
        samples.push(values);
        pools[k] = ImagePool::with_samples(capacity, [shape[0], shape[1]], samples);
    }
    Ok(pools)
}

fn init_state(
    config: &RetargetTrainConfig,
    specs: &[SkeletonSpec],
    run: &RunDir,
    resume: bool,
    device: &Device,
) -> Result<(State, Option<std::path::PathBuf>), RunError> {
    let model = RetargetModel::new(&config.model, specs, config.seed, device).map_err(other)?;
    let discs = Discriminators::new(&config.model, specs, config.seed, device).map_err(other)?;
    let fresh = State {
        model,
        discs,
        optim_g: adam(),
        optim_d: adam(),
        pools: (0..specs.len()).map(|_| ImagePool::new(config.pool_size)).collect(),
        step: 0,
    };
    if !resume {
        return Ok((fresh, None));
    }
    let loaded = crate::run::resume_checkpoint(run, |dir| {
        Ok(State {
            model: fresh.model.clone().try_load_file(dir.join("generator.bpk")).map_err(other)?,
            discs: fresh.discs.clone().try_load_file(dir.join("discriminators.bpk")).map_err(other)?,
            optim_g: adam().load(dir.join("optim_generator.bpk")).map_err(other)?,
            optim_d: adam().load(dir.join("optim_discriminators.bpk")).map_err(other)?,
            pools: load_pools(&dir.join("pools.safetensors"), specs.len(), config.pool_size)?,
            step: 0,
        })
    })?;
    Ok(match loaded {
        Some((step, dir, state)) => (State { step, ..state }, Some(dir)),
        None => (fresh, None),
    })
}

/// Writes what describes a new run: config, metadata, skeletons and normalisation statistics.
fn describe_run(run: &RunDir, config: &RetargetTrainConfig, data: &[SkeletonData]) -> Result<(), RunError> {
    run.write_toml("config.toml", config)?;
    run.write_json("meta.json", &RunMeta::now("retarget", config.seed))?;
    let specs: Vec<&SkeletonSpec> = data.iter().map(|d| &d.spec).collect();
    run.write_json("skeletons.json", &specs)?;
    std::fs::create_dir_all(run.path.join("stats"))
        .map_err(|source| RunError::Io { path: run.path.join("stats"), source })?;
    for d in data {
        let c = d.channels;
        let tensors = [("mean", vec![c], d.mean.as_slice()), ("std", vec![c], d.std.as_slice())];
        run.write_tensors(&format!("stats/{}.safetensors", d.spec.name), &tensors, &d.spec.name)?;
    }
    Ok(())
}

/// Trains (or, with `resume`, continues training) the retargeting model of `run`.
///
/// A new run needs an empty or new directory; `resume` reads the run's own `config.toml` (the
/// `steps` of `config` may extend it) and continues from its newest checkpoint, giving the same
/// losses as an uninterrupted run.
pub fn train_retarget(
    run_path: &Path,
    config: &RetargetTrainConfig,
    resume: bool,
    progress: &dyn TrainProgress,
) -> Result<TrainReport, RunError> {
    train_retarget_on(run_path, config, resume, progress, &[ug_models::default_device()])
}

/// [`train_retarget`] with the generator data-parallel on `devices`: each skeleton's batch is
/// split between them in order, each device's replica computes its share's generator losses
/// (weighted by its share of the batch), and burn's optimiser gathers and sums the gradients
/// ([`ModuleOptimizer::step_multi`]). The discriminators train on the first device, on every
/// device's real and fake motion gathered in batch order, so their update is the one-device
/// run's. Two generator terms see batch moments and so each device's share alone: the
/// latent-alignment term, and the adversarial term through the discriminator's batch norm
/// (unsynchronised, as in most data-parallel GAN training). Every other term matches the
/// one-device run up to floating-point summation order (the end-effector term's resting part
/// divides by the whole batch's count of resting effectors, [`resting_counts`]).
pub fn train_retarget_on(
    run_path: &Path,
    config: &RetargetTrainConfig,
    resume: bool,
    progress: &dyn TrainProgress,
    devices: &[Device],
) -> Result<TrainReport, RunError> {
    let (run, config) = start_session(run_path, config, resume)?;
    let devices = crate::run::training_devices(devices, config.batch_size)?;
    let corpus = Corpus::open(&config.corpus).map_err(other)?;
    let floors = (config.quaternion_std_floor, config.root_std_floor);
    let data = load_windows(&corpus, config.window, config.stride, Split::Train, floors).map_err(other)?;
    if !resume {
        describe_run(&run, &config, &data)?;
    }
    let device = devices[0].clone();
    let specs: Vec<SkeletonSpec> = data.iter().map(|d| d.spec.clone()).collect();
    let ctx: Vec<Vec<SkeletonCtx>> = devices
        .iter()
        .map(|dev| data.iter().map(|d| SkeletonCtx::new(&d.spec, &d.mean, &d.std, dev)).collect::<Result<Vec<_>, _>>())
        .collect::<Result<_, _>>()
        .map_err(other)?;
    let (mut state, resumed_from) = init_state(&config, &specs, &run, resume, &device)?;
    let started_at = state.step;
    let mut log = match &resumed_from {
        Some(dir) => LossLog::open_resumed(run.path.join("losses.csv"), dir, &Losses::NAMES, started_at)?,
        None => LossLog::open(run.path.join("losses.csv"), &Losses::NAMES, started_at)?,
    };
    progress.start(started_at, config.steps);
    let clock = std::time::Instant::now();
    while state.step < config.steps {
        let losses = train_step(&mut state, &config, &data, &ctx, &devices);
        log.push(state.step, losses.values());
        state.step += 1;
        progress.step(state.step, &losses);
        if state.step % config.checkpoint_every == 0 || state.step == config.steps {
            let path = save_checkpoint(&run, &state, &log, config.keep_checkpoints)?;
            log.save()?;
            log.plot(&run.path.join("losses.png"), "retargeting losses")?;
            progress.checkpoint(state.step, &path);
        }
    }
    log.save()?;
    crate::weights::export(&state.model, &run, state.step)?;
    Ok(TrainReport {
        started_at,
        steps_run: state.step - started_at,
        seconds: clock.elapsed().as_secs_f64(),
        losses: log.rows().to_vec(),
        untrained_val: None,
    })
}

fn train_step(
    state: &mut State,
    config: &RetargetTrainConfig,
    data: &[SkeletonData],
    ctx: &[Vec<SkeletonCtx>],
    devices: &[Device],
) -> Losses {
    let mut rng = step_rng(config.seed, state.step);
    let batch: Vec<Tensor<3>> =
        data.iter().map(|d| d.batch(config.batch_size, config.reverse_probability, &mut rng, &devices[0])).collect();
    let (g, real, fakes) = if devices.len() == 1 {
        let g = generator_step(&state.model, &state.discs, &ctx[0], &batch, &config.weights);
        let grads = GradientsParams::from_grads(g.total.backward(), &state.model);
        state.model = state.optim_g.step(config.learning_rate, state.model.clone(), grads);
        (
            g.losses,
            g.real,
            g.fakes.into_iter().map(|f| if f.is_empty() { None } else { Some(Tensor::cat(f, 0)) }).collect(),
        )
    } else {
        data_parallel_generator(state, config, ctx, &batch, devices)
    };
    // Skeletons that received fakes (all of them when there are two or more).
    let mut reals = Vec::new();
    let mut queried = Vec::new();
    for ((f, pool), r) in fakes.into_iter().zip(state.pools.iter_mut()).zip(real) {
        if let Some(f) = f {
            queried.push(pool.query(f, &mut rng));
            reals.push(r);
        }
    }
    if queried.is_empty() {
        return Losses { disc: 0.0, ..g };
    }
    let d_loss = discriminator_loss(&state.discs, &reals, &queried);
    let disc = f64::from(d_loss.clone().into_scalar::<f32>());
    let grads = GradientsParams::from_grads(d_loss.backward(), &state.discs);
    state.discs = state.optim_d.step(config.learning_rate, state.discs.clone(), grads);
    Losses { disc, ..g }
}

/// The generator update of [`train_retarget_on`] on several devices; returns the losses (summed
/// over devices, each weighted by its share of the batch) and every skeleton's real and fake
/// discriminator inputs gathered on the first device in the one-device run's order.
#[allow(clippy::type_complexity)]
fn data_parallel_generator(
    state: &mut State,
    config: &RetargetTrainConfig,
    ctx: &[Vec<SkeletonCtx>],
    batch: &[Tensor<3>],
    devices: &[Device],
) -> (Losses, Vec<Tensor<3>>, Vec<Option<Tensor<3>>>) {
    let (b, n) = (config.batch_size, batch.len());
    let mut grads = MultiGradientsParams::default();
    let mut losses: Vec<Losses> = Vec::new();
    // Per skeleton: the devices' real inputs; per target skeleton and source: the devices' fakes.
    let mut real: Vec<Vec<Tensor<3>>> = vec![Vec::new(); n];
    let mut fakes: Vec<Vec<Vec<Tensor<3>>>> = vec![Vec::new(); n];
    let counts = resting_counts(&ctx[0], batch);
    for (k, (device, range)) in devices.iter().zip(crate::run::shards(b, devices.len())).enumerate() {
        let share = range.len() as f64 / b as f64;
        let part: Vec<Tensor<3>> =
            batch.iter().map(|x| x.clone().narrow(0, range.start, range.len()).to_device(device)).collect();
        let replica = state.model.clone().fork(device);
        let discs = state.discs.clone().fork(device);
        let g = generator_step_of_share(&replica, &discs, &ctx[k], &part, &config.weights, Some((&counts, share)));
        grads.grads.push((GradientsParams::from_grads((g.total * share).backward(), &replica), device.clone()));
        losses.push(g.losses.scaled(share));
        for (s, r) in g.real.into_iter().enumerate() {
            real[s].push(r.to_device(&devices[0]));
        }
        for (dst, f) in g.fakes.into_iter().enumerate() {
            if fakes[dst].is_empty() {
                fakes[dst] = vec![Vec::new(); f.len()];
            }
            for (i, t) in f.into_iter().enumerate() {
                fakes[dst][i].push(t.to_device(&devices[0]));
            }
        }
    }
    state.model = state.optim_g.step_multi(config.learning_rate, state.model.clone(), grads).fork(&devices[0]);
    let total = losses.into_iter().reduce(|a, l| a.plus(&l)).unwrap_or_default();
    let real = real.into_iter().map(|r| Tensor::cat(r, 0)).collect();
    let fakes = fakes
        .into_iter()
        .map(|per_source| {
            let parts: Vec<Tensor<3>> = per_source.into_iter().map(|shards| Tensor::cat(shards, 0)).collect();
            if parts.is_empty() { None } else { Some(Tensor::cat(parts, 0)) }
        })
        .collect();
    (total, real, fakes)
}
