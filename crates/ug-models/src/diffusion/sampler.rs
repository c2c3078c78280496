//! The sampling loops: DDPM ancestral sampling and DDIM, each with optional classifier-free
//! combination x̂0 = γ·Net(c1) + (1 − γ)·Net(c2) (paper Eq. 11). Noise comes from a seeded
//! ChaCha stream, so the same seed gives the same motion on every machine.

use burn::tensor::{Device, Tensor, TensorData};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::denoiser::{Condition, Denoiser};
use super::engine::{DenoiserEngine, EngineCondition};
use super::schedule::{CosineSchedule, STEPS};
use crate::values;

/// Which sampler.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Sampler {
    /// DDPM ancestral sampling over all 1000 steps (the paper's).
    Ddpm,
    /// DDIM over `steps` steps (dividing 1000) with noise scale `eta`.
    Ddim {
        /// Steps.
        steps: usize,
        /// η (0: deterministic).
        eta: f64,
    },
    /// A distilled student's sampler: deterministic DDIM over the `steps` trailing steps
    /// ([`CosineSchedule::trailing_steps`], the first from pure noise at step 999), one network
    /// evaluation each. Meant for a network distilled for exactly these steps
    /// (`unigesture train distill`); with the base network it is plain few-step DDIM.
    Distilled {
        /// Network evaluations per window (1 ≤ steps ≤ 1000).
        steps: usize,
    },
}

impl Sampler {
    /// The steps the sampler calls the network at, in increasing order (all 1000 for DDPM).
    pub fn grid(&self) -> Vec<usize> {
        match *self {
            Sampler::Ddpm => (0..STEPS).collect(),
            Sampler::Ddim { steps, .. } => CosineSchedule::ddim_steps(steps).unwrap_or_else(|| (0..STEPS).collect()),
            Sampler::Distilled { steps } => {
                CosineSchedule::trailing_steps(steps).unwrap_or_else(|| (0..STEPS).collect())
            }
        }
    }

    /// Network evaluations per window.
    pub fn evaluations(&self) -> usize {
        match *self {
            Sampler::Ddpm => STEPS,
            Sampler::Ddim { steps, .. } | Sampler::Distilled { steps } => steps,
        }
    }

    /// A short name: `DDPM-1000`, `DDIM-50`, `distilled-4`.
    pub fn label(&self) -> String {
        match *self {
            Sampler::Ddpm => "DDPM-1000".into(),
            Sampler::Ddim { steps, .. } => format!("DDIM-{steps}"),
            Sampler::Distilled { steps } => format!("distilled-{steps}"),
        }
    }
}

/// Classifier-free combination with a second condition.
#[derive(Clone, Debug)]
pub struct Guidance {
    /// The second condition c2 (unconditional, or another style).
    pub other: Condition,
    /// γ: 1 gives c1 alone, 0 gives c2 alone.
    pub gamma: f64,
}

/// Standard normal samples from the stream (Box–Muller).
pub fn normal(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(n + 1);
    while out.len() < n {
        let u1: f64 = rng.random::<f64>().max(1e-300);
        let u2: f64 = rng.random();
        let r = (-2.0 * u1.ln()).sqrt();
        out.push((r * (std::f64::consts::TAU * u2).cos()) as f32);
        out.push((r * (std::f64::consts::TAU * u2).sin()) as f32);
    }
    out.truncate(n);
    out
}

fn noise(rng: &mut ChaCha8Rng, shape: [usize; 3], device: &Device) -> Tensor<3> {
    Tensor::from_data(TensorData::new(normal(rng, shape.iter().product()), shape), device)
}

/// The network a sampling loop calls: burn's module, or its CPU inference engine (the same
/// function, faster; no gradients).
#[derive(Clone, Copy, Debug)]
pub enum Network<'a> {
    /// [`Denoiser::forward`].
    Burn(&'a Denoiser),
    /// [`DenoiserEngine::forward`].
    Engine(&'a DenoiserEngine),
}

fn predict(
    net: Network<'_>,
    x: &Tensor<3>,
    step: usize,
    cond: &Condition,
    guidance: Option<&Guidance>,
    engine_cond: Option<&EngineCondition>,
) -> Tensor<3> {
    let model = match (net, engine_cond) {
        (Network::Engine(e), Some(ec)) => {
            let (dims, xv) = (x.dims(), values(x.clone()));
            let out = match guidance {
                None => e.forward(&xv, &[step], ec),
                Some(g) => {
                    let both: Vec<f32> = xv.iter().chain(&xv).copied().collect();
                    let y = e.forward(&both, &[step, step], ec);
                    let (n, gamma) = (xv.len(), g.gamma as f32);
                    (0..n).map(|i| y[i] * gamma + y[n + i] * (1.0 - gamma)).collect()
                }
            };
            return Tensor::from_data(TensorData::new(out, dims), &x.device());
        }
        (Network::Burn(m), _) => m,
        (Network::Engine(_), None) => unreachable!("the engine's condition is made before the loop"),
    };
    match guidance {
        None => model.forward(x.clone(), &[step], cond),
        Some(g) => {
            // Both branches as one batch of two.
            let both = model.forward(
                Tensor::cat(vec![x.clone(), x.clone()], 0),
                &[step, step],
                &Condition::cat(vec![cond.clone(), g.other.clone()]),
            );
            let (a, b) = (both.clone().narrow(0, 0, 1), both.narrow(0, 1, 1));
            a * g.gamma + b * (1.0 - g.gamma)
        }
    }
}

/// Samples one window `(1, x_dim, frames)` for the condition `cond` (batch 1), on its device.
pub fn sample(
    model: &Denoiser,
    schedule: &CosineSchedule,
    sampler: Sampler,
    cond: &Condition,
    guidance: Option<&Guidance>,
    shape: [usize; 2],
    rng: &mut ChaCha8Rng,
) -> Tensor<3> {
    sample_traced(model, schedule, sampler, cond, guidance, shape, rng).sample
}

/// A sample with the input of its final denoiser call.
pub struct Traced {
    /// The sample `(1, x_dim, frames)`.
    pub sample: Tensor<3>,
    /// x at the final denoiser call.
    pub last_input: Tensor<3>,
    /// The step index of that call (0 for both samplers).
    pub last_step: usize,
}

/// [`sample`], also returning the input and step of the final denoiser call (what the
/// reinforcement-learning stage differentiates through).
pub fn sample_traced(
    model: &Denoiser,
    schedule: &CosineSchedule,
    sampler: Sampler,
    cond: &Condition,
    guidance: Option<&Guidance>,
    shape: [usize; 2],
    rng: &mut ChaCha8Rng,
) -> Traced {
    sample_traced_on(Network::Burn(model), schedule, sampler, cond, guidance, shape, rng)
}

/// [`sample_traced`] on either form of the network: the same noise stream and arithmetic, so
/// both give the same motion to float rounding.
pub fn sample_traced_on(
    net: Network<'_>,
    schedule: &CosineSchedule,
    sampler: Sampler,
    cond: &Condition,
    guidance: Option<&Guidance>,
    shape: [usize; 2],
    rng: &mut ChaCha8Rng,
) -> Traced {
    let start = noise(rng, [1, shape[0], shape[1]], &cond.audio.device());
    sample_traced_from(net, schedule, sampler, cond, guidance, start, rng)
}

/// [`sample_traced_on`] from a given start `(1, x_dim, frames)` instead of fresh noise: a
/// streaming caller gives each absolute frame the same starting noise in every window that
/// covers it. `rng` draws the noise a stochastic sampler adds on the way.
pub fn sample_traced_from(
    net: Network<'_>,
    schedule: &CosineSchedule,
    sampler: Sampler,
    cond: &Condition,
    guidance: Option<&Guidance>,
    start: Tensor<3>,
    rng: &mut ChaCha8Rng,
) -> Traced {
    let engine_cond = match net {
        Network::Engine(e) => Some(match guidance {
            None => e.condition(cond),
            Some(g) => EngineCondition::cat(&[&e.condition(cond), &e.condition(&g.other)]),
        }),
        Network::Burn(_) => None,
    };
    sample_from(net, engine_cond.as_ref(), schedule, sampler, cond, guidance, start, rng)
}

#[allow(clippy::too_many_arguments)]
fn sample_from(
    net: Network<'_>,
    ec: Option<&EngineCondition>,
    schedule: &CosineSchedule,
    sampler: Sampler,
    cond: &Condition,
    guidance: Option<&Guidance>,
    start: Tensor<3>,
    rng: &mut ChaCha8Rng,
) -> Traced {
    let device = &cond.audio.device();
    let shape = start.dims();
    let mut x = start;
    let (mut last_input, mut last_step) = (x.clone(), 0);
    match sampler {
        Sampler::Ddpm => {
            for i in (0..STEPS).rev() {
                (last_input, last_step) = (x.clone(), i);
                let x0 = predict(net, &x, i, cond, guidance, ec);
                let st = schedule.ddpm(i);
                x = x0 * st.c1 + x * st.c2;
                if st.sigma > 0.0 {
                    x = x + noise(rng, shape, device) * st.sigma;
                }
            }
        }
        Sampler::Ddim { .. } | Sampler::Distilled { .. } => {
            let (taus, eta) = (sampler.grid(), if let Sampler::Ddim { eta, .. } = sampler { eta } else { 0.0 });
            for k in (0..taus.len()).rev() {
                (last_input, last_step) = (x.clone(), taus[k]);
                let x0 = predict(net, &x, taus[k], cond, guidance, ec);
                let st = schedule.ddim(taus[k], k.checked_sub(1).map(|p| taus[p]), eta);
                x = x0 * st.a + x * st.b;
                if st.sigma > 0.0 {
                    x = x + noise(rng, shape, device) * st.sigma;
                }
            }
        }
    }
    Traced { sample: x, last_input, last_step }
}
