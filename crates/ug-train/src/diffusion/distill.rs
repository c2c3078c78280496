//! Progressive distillation (Salimans & Ho, 2022) of a trained denoiser into a few-step student.
//!
//! Round r has a teacher sampling N = `teacher_steps`/2^r trailing DDIM steps and a student
//! (initialised from the teacher) that learns to take them two at a time: for x_t at a student
//! step t = τ_{2k+1} (of the teacher's grid), the teacher's two deterministic DDIM steps
//! t → τ_{2k} → τ_{2k−1} give x'', and the student's target is the x̃0 for which its single
//! DDIM step t → τ_{2k−1} lands on x'' exactly: x̃0 = (x'' − b·x_t)/a with the step's own
//! coefficients (x'' itself after the last step). The student of one round teaches the next.
//! The teacher runs on the CPU inference engine; the student trains on burn, with the run's
//! Huber loss on x0 and its condition dropout.

use std::path::Path;

use burn::module::Module;
use burn::nn::loss::{HuberLossConfig, Reduction};
use burn::optim::{AdamWConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor, TensorData};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use ug_generate::diffusion::{DISTILLED_DIR, DistillConfig, Standardisation};
use ug_models::diffusion::sampler::normal;
use ug_models::diffusion::{CosineSchedule, Denoiser, DenoiserEngine};

use super::DiffusionTrainConfig;
use super::data::{DiffusionData, load};
use crate::run::{Progress, RunDir, RunError, RunMeta, Schedule, TrainReport, run_steps, start_session};

fn other(e: impl std::fmt::Display) -> RunError {
    RunError::Other(e.to_string())
}

/// The per-sample draws of one distillation batch.
struct Draw {
    picks: Vec<usize>,
    /// Index k of each sample's student step on the student's grid.
    k: Vec<usize>,
    keep_style: Vec<f32>,
    keep_seed: Vec<f32>,
    noise: Vec<f32>,
}

/// The teacher of a round: its module (for the condition embeddings) and its engine.
struct Teacher {
    module: Denoiser,
    engine: DenoiserEngine,
}

impl Teacher {
    fn new(module: Denoiser, config: &DiffusionTrainConfig) -> Teacher {
        let engine = module.engine(&config.model);
        Teacher { module, engine }
    }
}

/// One batch: the student's inputs and the teacher's targets, channel-major `(b, x_dim, frames)`.
struct Problem {
    x_t: Vec<f32>,
    steps: Vec<usize>,
    target: Vec<f32>,
    audio: Vec<f32>,
    style: Vec<f32>,
    seed: Vec<f32>,
}

/// The teacher's two DDIM steps from x_t and the student target x̃0 that reproduces them, for
/// the round whose teacher samples `teacher_steps` trailing steps.
fn problem(
    teacher: &Teacher,
    data: &DiffusionData,
    windows: &super::data::Windows,
    draw: &Draw,
    teacher_steps: usize,
    train: &DiffusionTrainConfig,
    schedule: &CosineSchedule,
) -> Problem {
    let (b, x_dim, t) = (draw.picks.len(), data.x_dim, train.model.window);
    let n = x_dim * t;
    let grid = CosineSchedule::trailing_steps(teacher_steps).unwrap_or_else(|| (0..1000).collect());
    let x0: Vec<f32> = draw.picks.iter().flat_map(|&i| windows.x0[i].iter().copied()).collect();
    let audio: Vec<f32> = draw.picks.iter().flat_map(|&i| windows.audio[i].iter().copied()).collect();
    let style: Vec<f32> =
        draw.picks.iter().flat_map(|&i| (0..7).map(move |k| if k == windows.style[i] { 1.0 } else { 0.0 })).collect();
    let sf = train.model.seed_frames;
    let seed: Vec<f32> = x0.chunks_exact(t).flat_map(|row| row[..sf].iter().copied()).collect();
    // Steps: the student's t = τ_{2k+1}, the teacher's middle τ_{2k}, the end τ_{2k−1} (or clean).
    let at = |k: usize| grid[2 * k + 1];
    let mid = |k: usize| grid[2 * k];
    let end = |k: usize| (k > 0).then(|| grid[2 * k - 1]);
    let steps: Vec<usize> = draw.k.iter().map(|&k| at(k)).collect();
    let mut x_t = vec![0.0f32; b * n];
    for (r, &s) in steps.iter().enumerate() {
        let (a, sd) = schedule.forward_coefficients(s);
        for j in 0..n {
            x_t[r * n + j] = (f64::from(x0[r * n + j]) * a + f64::from(draw.noise[r * n + j]) * sd) as f32;
        }
    }
    // The teacher's conditions, with the same dropout as the student's.
    let device = ug_models::default_device();
    let tensor3 = |v: &[f32], shape: [usize; 3]| Tensor::<3>::from_data(TensorData::new(v.to_vec(), shape), &device);
    let tensor1 = |v: &[f32]| Tensor::<1>::from_data(TensorData::new(v.to_vec(), [b]), &device);
    let cond = teacher.module.condition(
        tensor3(&audio, [b, t, data.audio_mean.len()]),
        Tensor::<2>::from_data(TensorData::new(style.clone(), [b, 7]), &device),
        tensor3(&seed, [b, x_dim, sf]),
        tensor1(&draw.keep_style),
        tensor1(&draw.keep_seed),
    );
    let ec = teacher.engine.condition(&cond);
    // Two deterministic DDIM steps of the teacher.
    let ddim = |x: &[f32], x0: &[f32], from: &[usize], to: &[Option<usize>]| -> Vec<f32> {
        let mut out = vec![0.0f32; x.len()];
        for r in 0..b {
            let st = schedule.ddim(from[r], to[r], 0.0);
            for j in 0..n {
                out[r * n + j] = (f64::from(x0[r * n + j]) * st.a + f64::from(x[r * n + j]) * st.b) as f32;
            }
        }
        out
    };
    let mids: Vec<usize> = draw.k.iter().map(|&k| mid(k)).collect();
    let ends: Vec<Option<usize>> = draw.k.iter().map(|&k| end(k)).collect();
    let first = teacher.engine.forward(&x_t, &steps, &ec);
    let x_mid = ddim(&x_t, &first, &steps, &mids.iter().map(|&m| Some(m)).collect::<Vec<_>>());
    let second = teacher.engine.forward(&x_mid, &mids, &ec);
    let x_end = ddim(&x_mid, &second, &mids, &ends);
    // x_end = a·x̃0 + b·x_t for the student's one step from t to the end.
    let mut target = vec![0.0f32; b * n];
    for r in 0..b {
        let st = schedule.ddim(steps[r], ends[r], 0.0);
        for j in 0..n {
            target[r * n + j] = ((f64::from(x_end[r * n + j]) - st.b * f64::from(x_t[r * n + j])) / st.a) as f32;
        }
    }
    Problem { x_t, steps, target, audio, style, seed }
}

/// The student's Huber loss on a problem, on `device`.
fn student_loss(model: &Denoiser, p: &Problem, draw: &Draw, data: &DiffusionData, device: &Device) -> Tensor<1> {
    let b = p.steps.len();
    let (x_dim, t) = (data.x_dim, p.x_t.len() / b / data.x_dim);
    let sf = p.seed.len() / b / x_dim;
    let tensor3 = |v: &[f32], shape: [usize; 3]| Tensor::<3>::from_data(TensorData::new(v.to_vec(), shape), device);
    let tensor1 = |v: &[f32]| Tensor::<1>::from_data(TensorData::new(v.to_vec(), [b]), device);
    let cond = model.condition(
        tensor3(&p.audio, [b, t, data.audio_mean.len()]),
        Tensor::<2>::from_data(TensorData::new(p.style.clone(), [b, 7]), device),
        tensor3(&p.seed, [b, x_dim, sf]),
        tensor1(&draw.keep_style),
        tensor1(&draw.keep_seed),
    );
    let pred = model.forward(tensor3(&p.x_t, [b, x_dim, t]), &p.steps, &cond);
    HuberLossConfig::new(1.0).init().forward(pred, tensor3(&p.target, [b, x_dim, t]), Reduction::Mean)
}

/// The teacher's steps in round `round`.
fn teacher_steps(config: &DistillConfig, round: usize) -> usize {
    config.teacher_steps >> round
}

/// The data of a distillation, standardised with the diffusion run's own statistics.
fn data_of(run: &RunDir, train: &DiffusionTrainConfig, config: &DistillConfig) -> Result<DiffusionData, RunError> {
    let latents = if config.latents.is_empty() { &train.latents } else { &config.latents };
    load(Path::new(latents), train, Some(&Standardisation::read(run, train)?))
}

fn step_rng(seed: u64, step: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xD157);
    rng.set_stream(step as u64 + 1);
    rng
}

fn draw(rng: &mut ChaCha8Rng, windows: usize, config: &DistillConfig, student_steps: usize, n: usize) -> Draw {
    let picks: Vec<usize> = (0..config.batch_size).map(|_| rng.random_range(0..windows)).collect();
    let k = picks.iter().map(|_| rng.random_range(0..student_steps)).collect();
    let mut keep = || -> Vec<f32> {
        picks.iter().map(|_| if rng.random_bool(config.condition_dropout) { 0.0 } else { 1.0 }).collect()
    };
    let (keep_style, keep_seed) = (keep(), keep());
    let noise = normal(rng, picks.len() * n);
    Draw { picks, k, keep_style, keep_seed, noise }
}

/// The student and its teacher between steps.
struct Distiller<'a> {
    student: Option<Denoiser>,
    optim: ModuleOptimizer,
    /// The teacher and the round it teaches.
    teacher: (Teacher, usize),
    /// The run's own network: round 0's teacher.
    base: Denoiser,
    data: &'a DiffusionData,
    train: &'a DiffusionTrainConfig,
    config: &'a DistillConfig,
    schedule: CosineSchedule,
    device: Device,
}

fn adamw() -> ModuleOptimizer {
    AdamWConfig::new().with_weight_decay(0.0).with_beta_1(0.9).with_beta_2(0.999).init()
}

/// What a distillation session did.
pub type DistillReport = TrainReport;

/// Distils the diffusion run at `run_path` into a few-step student in `RUN/distilled`
/// (resuming a stopped distillation with `resume`). Generation then samples it with
/// `Sampler::Distilled` (`unigesture generate --sampler distilled`).
pub fn distill(
    run_path: &Path,
    config: &DistillConfig,
    resume: bool,
    progress: &dyn Progress,
) -> Result<DistillReport, RunError> {
    let parent = RunDir::open_stage(run_path, "diffusion", "a diffusion run")?;
    let train: DiffusionTrainConfig = parent.read_toml("config.toml")?;
    config.validate().map_err(other)?;
    let data = data_of(&parent, &train, config)?;
    let (run, config) = start_session(&run_path.join(DISTILLED_DIR), config, resume)?;
    if !resume {
        run.write_toml("config.toml", &config)?;
        run.write_json("meta.json", &RunMeta::now("distill", config.seed))?;
    }
    let device = ug_models::default_device().autodiff();
    device.seed(config.seed);
    let fresh = Denoiser::new(&train.model, &device).map_err(other)?;
    let (student, _) = ug_generate::weights::load_latest(fresh, &parent, "denoiser.bpk")?;
    let base = student.valid();
    let teacher = (Teacher::new(base.clone(), &train), 0);
    let mut distiller = Distiller {
        student: Some(student),
        optim: adamw(),
        teacher,
        base,
        data: &data,
        train: &train,
        config: &config,
        schedule: CosineSchedule::new(),
        device,
    };
    let total = config.rounds() * config.steps;
    let plan = Schedule::new("distillation losses", total, config.checkpoint_every, config.keep_checkpoints);
    let report = run_steps(&run, &mut distiller, resume, &plan, progress)?;
    crate::weights::export(&distiller.student()?.valid(), &run, report.started_at + report.steps_run)?;
    Ok(report)
}

impl Distiller<'_> {
    fn student(&self) -> Result<&Denoiser, RunError> {
        self.student.as_ref().ok_or_else(|| other("the student was lost in a failed step"))
    }
}

impl crate::run::Stepper for Distiller<'_> {
    fn step(&mut self, step: usize) -> Result<Vec<f64>, RunError> {
        let config = self.config;
        let round = step / config.steps;
        if round != self.teacher.1 {
            // The student of the last round teaches this one, with a fresh optimiser.
            self.teacher = (Teacher::new(self.student()?.valid(), self.train), round);
            self.optim = adamw();
        }
        let steps = teacher_steps(config, round);
        let mut rng = step_rng(config.seed, step);
        self.device.seed(rng.random::<u64>());
        let n = self.data.x_dim * self.train.model.window;
        let d = draw(&mut rng, self.data.train.len(), config, steps / 2, n);
        let p = problem(&self.teacher.0, self.data, &self.data.train, &d, steps, self.train, &self.schedule);
        let model = self.student.take().ok_or_else(|| other("the student was lost in a failed step"))?;
        let l = student_loss(&model, &p, &d, self.data, &self.device);
        let value = f64::from(l.clone().into_scalar::<f32>());
        let grads = GradientsParams::from_grads(l.backward(), &model);
        self.student = Some(self.optim.step(config.learning_rate, model, grads));
        Ok(vec![value])
    }

    /// The distillation loss of the current round on up to 64 held-out windows (fixed draws,
    /// full conditions).
    fn validate(&mut self) -> f64 {
        let Ok(student) = self.student() else { return f64::NAN };
        let student = student.valid();
        let windows = if self.data.val.is_empty() { &self.data.train } else { &self.data.val };
        let steps = teacher_steps(self.config, self.teacher.1);
        let mut rng = ChaCha8Rng::seed_from_u64(self.config.seed ^ 0x7A1);
        let n = self.data.x_dim * self.train.model.window;
        let (mut total, mut count) = (0.0, 0);
        let all: Vec<usize> = (0..windows.len().min(64)).collect();
        for chunk in all.chunks(16) {
            let k = chunk.iter().map(|_| rng.random_range(0..steps / 2)).collect();
            let ones = vec![1.0; chunk.len()];
            let noise = normal(&mut rng, chunk.len() * n);
            let d = Draw { picks: chunk.to_vec(), k, keep_style: ones.clone(), keep_seed: ones, noise };
            let p = problem(&self.teacher.0, self.data, windows, &d, steps, self.train, &self.schedule);
            let l = student_loss(&student, &p, &d, self.data, &ug_models::default_device());
            total += f64::from(l.into_scalar::<f32>()) * chunk.len() as f64;
            count += chunk.len();
        }
        total / count.max(1) as f64
    }

    fn save(&self, dir: &Path) -> Result<(), RunError> {
        self.student()?.clone().save_file(dir.join("student.bpk")).map_err(other)?;
        self.optim.save(dir.join("optim.bpk")).map_err(other)?;
        if self.teacher.1 > 0 {
            self.teacher.0.module.clone().save_file(dir.join("teacher.bpk")).map_err(other)?;
        }
        std::fs::write(dir.join("round.txt"), self.teacher.1.to_string()).map_err(other)
    }

    fn load(&mut self, dir: &Path) -> Result<(), RunError> {
        let model = self.student.take().ok_or_else(|| other("the student was lost in a failed step"))?;
        self.student = Some(model.try_load_file(dir.join("student.bpk")).map_err(other)?);
        self.optim = std::mem::replace(&mut self.optim, adamw()).load(dir.join("optim.bpk")).map_err(other)?;
        let round: usize = std::fs::read_to_string(dir.join("round.txt"))
            .map_err(other)?
            .trim()
            .parse()
            .map_err(|_| other(format!("{}: round.txt is not a round number", dir.display())))?;
        let module = if round == 0 {
            self.base.clone()
        } else {
            self.base.clone().try_load_file(dir.join("teacher.bpk")).map_err(other)?
        };
        self.teacher = (Teacher::new(module, self.train), round);
        Ok(())
    }
}
