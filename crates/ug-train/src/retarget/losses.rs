//! The retargeting losses (SPEC §4.7): reconstruction, latent consistency, end-effector velocity
//! and the LSGAN terms, over all (source, destination) skeleton pairs.

use burn::tensor::{Device, Int, Tensor, TensorData};
use serde::{Deserialize, Serialize};
use ug_models::fk::TensorFk;
use ug_models::retarget::{Discriminators, RetargetModel, SkeletonSpec, Statics};

/// Weights of the loss terms (paper: 1, 1, 2, 0.25).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LossWeights {
    /// Reconstruction.
    pub rec: f64,
    /// Latent consistency.
    pub latent: f64,
    /// End-effector velocity.
    pub ee: f64,
    /// Adversarial (generator side).
    pub adv: f64,
}

impl LossWeights {
    /// The paper's weights.
    pub fn paper() -> LossWeights {
        LossWeights { rec: 1.0, latent: 1.0, ee: 2.0, adv: 0.25 }
    }
}

/// The loss values of one step, by name.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Losses {
    /// Weighted generator total.
    pub total: f64,
    /// Σ reconstruction.
    pub rec: f64,
    /// Σ latent consistency.
    pub latent: f64,
    /// Σ end-effector velocity.
    pub ee: f64,
    /// Σ generator adversarial.
    pub adv: f64,
    /// Σ discriminator.
    pub disc: f64,
}

impl Losses {
    /// Column names, in [`Losses::values`] order.
    pub const NAMES: [&'static str; 6] = ["total", "rec", "latent", "ee", "adv", "disc"];

    /// The values in [`Losses::NAMES`] order.
    pub fn values(&self) -> Vec<f64> {
        vec![self.total, self.rec, self.latent, self.ee, self.adv, self.disc]
    }
}

/// Constants of one skeleton on the training device.
pub struct SkeletonCtx {
    /// `(1, 3·J)` static input.
    pub static_input: Tensor<2>,
    /// `(1, C, 1)` mean and standard deviation.
    pub mean: Tensor<3>,
    /// See `mean`.
    pub std: Tensor<3>,
    /// FK.
    pub fk: TensorFk,
    /// Height h.
    pub height: f64,
    /// End-effector joints.
    pub effectors: Tensor<1, Int>,
    /// Discriminator node order: joints 1…J−1, then the root.
    pub disc_order: Tensor<1, Int>,
    /// Channels.
    pub channels: usize,
}

impl SkeletonCtx {
    /// Builds the constants of a skeleton.
    pub fn new(spec: &SkeletonSpec, mean: &[f32], std: &[f32], device: &Device) -> Result<SkeletonCtx, String> {
        let c = spec.channels();
        let col = |v: &[f32]| Tensor::<1>::from_data(TensorData::new(v.to_vec(), [c]), device).reshape([1, c, 1]);
        let ints = |v: Vec<i64>| Tensor::<1, Int>::from_data(TensorData::new(v.clone(), [v.len()]), device);
        let j = spec.parents.len() as i64;
        Ok(SkeletonCtx {
            static_input: SkeletonSpec::static_input(&spec.offsets, device),
            mean: col(mean),
            std: col(std),
            fk: TensorFk::new(&spec.parents, &spec.offsets),
            height: spec.height,
            effectors: ints(spec.end_effectors()?.iter().map(|&e| e as i64).collect()),
            disc_order: ints((1..j).chain([0]).collect()),
            channels: c,
        })
    }

    /// Normalised → denormalised motion.
    pub fn denormalise(&self, x: Tensor<3>) -> Tensor<3> {
        x * self.std.clone() + self.mean.clone()
    }

    /// The discriminator's input from FK local positions `(B, T, J, 3)` → `(B, 3J, T)`.
    pub fn disc_input(&self, local: Tensor<4>) -> Tensor<3> {
        let [b, t, j, _] = local.dims();
        local.select(2, self.disc_order.clone()).reshape([b, t, 3 * j]).swap_dims(1, 2)
    }
}

fn mse(a: Tensor<3>, b: Tensor<3>) -> Tensor<1> {
    (a - b).square().mean()
}

fn mse4(a: Tensor<4>, b: Tensor<4>) -> Tensor<1> {
    (a - b).square().mean()
}

/// Reconstruction loss of one skeleton (normalised space, plus ×100·(2.5·root + positions)).
fn reconstruction(
    ctx: &SkeletonCtx,
    real: &Tensor<3>,
    rec: Tensor<3>,
    real_fk: &Tensor<4>,
    rec_fk: Tensor<4>,
) -> Tensor<1> {
    let c = ctx.channels;
    let h = ctx.height;
    let plain = mse(real.clone(), rec.clone());
    let (real_d, rec_d) = (ctx.denormalise(real.clone()), ctx.denormalise(rec));
    let root = mse(real_d.narrow(1, c - 3, 3) / h, rec_d.narrow(1, c - 3, 3) / h);
    let positions = mse4(real_fk.clone() / h, rec_fk / h);
    plain + (root * 2.5 + positions) * 100.0
}

/// End-effector velocities `(B, T−1, 5, 3)`: frame differences × 10 of positions / h.
fn effector_velocity(ctx: &SkeletonCtx, global: Tensor<4>) -> Tensor<4> {
    let [_, t, _, _] = global.dims();
    let ee = global.select(2, ctx.effectors.clone()) / ctx.height;
    (ee.clone().narrow(1, 1, t - 1) - ee.narrow(1, 0, t - 1)) * 10.0
}

/// MSE of the velocities plus 100 × the MSE over (frame, effector) entries where the reference
/// moves slower than 0.008 (0 when there are none).
fn effector_loss(v_ref: Tensor<4>, v_fake: Tensor<4>) -> Tensor<1> {
    let sq = (v_ref.clone() - v_fake).square();
    let all = sq.clone().mean();
    let slow = v_ref.square().sum_dim(3).sqrt().lower_elem(0.008).float();
    let count = slow.clone().sum().into_scalar::<f32>();
    if count > 0.0 { all + (sq * slow).sum() / (f64::from(count) * 3.0) * 100.0 } else { all }
}

/// Generator outputs kept for the discriminator step.
pub struct GeneratorStep {
    /// Weighted total to minimise.
    pub total: Tensor<1>,
    /// The unweighted sums.
    pub losses: Losses,
    /// Per skeleton: discriminator input of its real batch (detached).
    pub real: Vec<Tensor<3>>,
    /// Per skeleton: discriminator inputs of the fakes retargeted into it (detached).
    pub fakes: Vec<Vec<Tensor<3>>>,
}

/// The generator's forward pass and losses for one batch per skeleton.
pub fn generator_step(
    model: &RetargetModel,
    discs: &Discriminators,
    ctx: &[SkeletonCtx],
    batch: &[Tensor<3>],
    weights: &LossWeights,
) -> GeneratorStep {
    let n = ctx.len();
    let b = batch[0].dims()[0];
    let statics: Vec<Statics> =
        (0..n).map(|k| model.skeletons[k].statics.forward(ctx[k].static_input.clone().repeat_dim(0, b))).collect();
    let real_fk: Vec<_> = (0..n).map(|k| ctx[k].fk.forward(ctx[k].denormalise(batch[k].clone()))).collect();
    let latents: Vec<Tensor<3>> =
        (0..n).map(|k| model.skeletons[k].encoder.forward(batch[k].clone(), &statics[k])).collect();
    let zero = || Tensor::<1>::zeros([1], &batch[0].device());
    let (mut rec, mut latent, mut ee, mut adv) = (zero(), zero(), zero(), zero());
    let mut fakes = vec![Vec::new(); n];
    for src in 0..n {
        let v_ref = effector_velocity(&ctx[src], real_fk[src].global.clone());
        for dst in 0..n {
            // D_src(latent_src) is both the reconstruction and the identity pair's "fake".
            let fake = model.skeletons[dst].decoder.forward(latents[src].clone(), &statics[dst]);
            let fake_latent = model.skeletons[dst].encoder.forward(fake.clone(), &statics[dst]);
            latent = latent + (latents[src].clone() - fake_latent).abs().mean();
            let fake_fk = ctx[dst].fk.forward(ctx[dst].denormalise(fake.clone()));
            ee = ee + effector_loss(v_ref.clone(), effector_velocity(&ctx[dst], fake_fk.global));
            if src == dst {
                rec = rec
                    + reconstruction(&ctx[src], &batch[src], fake, &real_fk[src].root_relative, fake_fk.root_relative);
            } else {
                let d_in = ctx[dst].disc_input(fake_fk.local);
                let pred = discs.skeletons[dst].forward(d_in.clone());
                adv = adv + (pred - 1.0).square().mean();
                fakes[dst].push(d_in.detach());
            }
        }
    }
    let total = rec.clone() * weights.rec
        + latent.clone() * weights.latent
        + ee.clone() * weights.ee
        + adv.clone() * weights.adv;
    let scalar = |t: Tensor<1>| f64::from(t.into_scalar::<f32>());
    let losses = Losses {
        total: scalar(total.clone()),
        rec: scalar(rec),
        latent: scalar(latent),
        ee: scalar(ee),
        adv: scalar(adv),
        disc: 0.0,
    };
    let real = (0..n).map(|k| ctx[k].disc_input(real_fk[k].local.clone()).detach()).collect();
    GeneratorStep { total, losses, real, fakes }
}

/// The discriminators' LSGAN loss: 0.5·[MSE(D(real), 1) + MSE(D(fake), 0)] per skeleton, summed.
pub fn discriminator_loss(discs: &Discriminators, real: &[Tensor<3>], fakes: &[Tensor<3>]) -> Tensor<1> {
    let mut total = Tensor::<1>::zeros([1], &real[0].device());
    for (k, (r, f)) in real.iter().zip(fakes).enumerate() {
        let d = &discs.skeletons[k];
        let real_term = (d.forward(r.clone()) - 1.0).square().mean();
        let fake_term = d.forward(f.clone()).square().mean();
        total = total + (real_term + fake_term) * 0.5;
    }
    total
}
