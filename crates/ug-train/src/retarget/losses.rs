//! The retargeting losses (SPEC §4.7): reconstruction, latent consistency, end-effector velocity
//! and the LSGAN terms, over all (source, destination) skeleton pairs, plus two terms that make
//! the skeletons' latents one space:
//!
//! - **Latent alignment** (`align`): for every pair of skeletons, the squared difference of the
//!   per-channel mean and standard deviation of their batches' latents (over windows and
//!   frames), each divided by the channel's pooled variance (held constant in the gradient), and
//!   averaged over channels. The batches are unpaired draws of the same kind of motion, so their
//!   latent distributions should agree; without this term nothing ties them together, each
//!   encoder moves its skeleton's latents by its own offset injection, and another skeleton's
//!   decoder reads them as a different pose (a lunge where the source stood).
//! - **End-effector position** (`ee_pos`): for cross pairs, 100 × the MSE between the source's
//!   and the retargeted motion's end effectors, each measured from the joint where its chain
//!   leaves the body (the root for the feet, the chest for the head and hands) and divided by
//!   that chain's length. Chain-length normalisation keeps the term true for skeletons of other
//!   proportions: the same joint rotations give the same normalised vector.

use burn::tensor::{Device, Int, Tensor, TensorData};
use ug_generate::run::RunError;
use ug_models::fk::TensorFk;
use ug_models::retarget::{Discriminators, RetargetModel, SkeletonSpec, Statics};

pub use ug_generate::retarget::LossWeights;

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
    /// Σ latent alignment over skeleton pairs.
    pub align: f64,
    /// Σ end-effector position over cross pairs.
    pub ee_pos: f64,
}

impl Losses {
    /// Column names, in [`Losses::values`] order.
    pub const NAMES: [&'static str; 8] = ["total", "rec", "latent", "ee", "adv", "disc", "align", "ee_pos"];

    /// The values in [`Losses::NAMES`] order.
    pub fn values(&self) -> Vec<f64> {
        vec![self.total, self.rec, self.latent, self.ee, self.adv, self.disc, self.align, self.ee_pos]
    }

    /// Every value times `w`.
    pub fn scaled(&self, w: f64) -> Losses {
        let v: Vec<f64> = self.values().into_iter().map(|x| x * w).collect();
        Losses { total: v[0], rec: v[1], latent: v[2], ee: v[3], adv: v[4], disc: v[5], align: v[6], ee_pos: v[7] }
    }

    /// The sums of two steps' values.
    pub fn plus(&self, o: &Losses) -> Losses {
        Losses {
            total: self.total + o.total,
            rec: self.rec + o.rec,
            latent: self.latent + o.latent,
            ee: self.ee + o.ee,
            adv: self.adv + o.adv,
            disc: self.disc + o.disc,
            align: self.align + o.align,
            ee_pos: self.ee_pos + o.ee_pos,
        }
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
    /// Where each end effector's chain leaves the body (the nearest ancestor with more than one
    /// child, else the root).
    pub chain_starts: Tensor<1, Int>,
    /// `(1, 1, 5, 1)` length of each end effector's chain (cm).
    pub chain_lengths: Tensor<4>,
    /// Channels.
    pub channels: usize,
}

impl SkeletonCtx {
    /// Builds the constants of a skeleton.
    pub fn new(spec: &SkeletonSpec, mean: &[f32], std: &[f32], device: &Device) -> Result<SkeletonCtx, RunError> {
        let c = spec.channels();
        let col = |v: &[f32]| Tensor::<1>::from_data(TensorData::new(v.to_vec(), [c]), device).reshape([1, c, 1]);
        let ints = |v: Vec<i64>| Tensor::<1, Int>::from_data(TensorData::new(v.clone(), [v.len()]), device);
        let j = spec.parents.len() as i64;
        let effectors = spec.end_effectors()?;
        let (starts, lengths) = effector_chains(&spec.parents, &spec.offsets, &effectors);
        let lengths: Vec<f32> = lengths.iter().map(|&l| l.max(1e-3) as f32).collect();
        Ok(SkeletonCtx {
            static_input: SkeletonSpec::static_input(&spec.offsets, device),
            mean: col(mean),
            std: col(std),
            fk: TensorFk::new(&spec.parents, &spec.offsets),
            height: spec.height,
            effectors: ints(effectors.iter().map(|&e| e as i64).collect()),
            disc_order: ints((1..j).chain([0]).collect()),
            chain_starts: ints(starts.iter().map(|&s| s as i64).collect()),
            chain_lengths: Tensor::<1>::from_data(TensorData::new(lengths, [5]), device).reshape([1, 1, 5, 1]),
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

/// For each end effector, the joint where its chain starts (the nearest proper ancestor with
/// more than one child, or the root) and the summed bone length from there to the effector.
pub fn effector_chains(parents: &[i64], offsets: &[[f64; 3]], effectors: &[usize; 5]) -> ([usize; 5], [f64; 5]) {
    let parent = |j: usize| usize::try_from(parents[j]).ok();
    let children = |j: usize| parents.iter().filter(|&&p| p == j as i64).count();
    let mut starts = [0; 5];
    let mut lengths = [0.0; 5];
    for (k, &e) in effectors.iter().enumerate() {
        let mut j = e;
        while let Some(p) = parent(j) {
            lengths[k] += offsets[j].iter().map(|x| x * x).sum::<f64>().sqrt();
            j = p;
            if children(j) > 1 || parent(j).is_none() {
                break;
            }
        }
        starts[k] = j;
    }
    (starts, lengths)
}

/// End effectors measured from their chain starts, over chain lengths: `(B, T, 5, 3)`.
pub(crate) fn effector_reach(ctx: &SkeletonCtx, global: Tensor<4>) -> Tensor<4> {
    let ends = global.clone().select(2, ctx.effectors.clone());
    let starts = global.select(2, ctx.chain_starts.clone());
    (ends - starts) / ctx.chain_lengths.clone()
}

/// Latent alignment of two skeletons' batches `(B, L, T)`: squared differences of per-channel
/// means and standard deviations, over the pooled variance (constant in the gradient), averaged
/// over channels.
fn alignment(a: &Tensor<3>, b: &Tensor<3>) -> Tensor<1> {
    let moments = |z: &Tensor<3>| {
        let [n, l, t] = z.dims();
        let flat = z.clone().swap_dims(1, 2).reshape([n * t, l]);
        let mean = flat.clone().mean_dim(0);
        let var = (flat - mean.clone()).square().mean_dim(0);
        (mean, var)
    };
    let (ma, va) = moments(a);
    let (mb, vb) = moments(b);
    let pooled =
        ((va.clone() + vb.clone()) * 0.5 + (ma.clone() - mb.clone()).square() * 0.25).detach().add_scalar(1e-8);
    let (sa, sb) = (va.add_scalar(1e-8).sqrt(), vb.add_scalar(1e-8).sqrt());
    (((ma - mb).square() + (sa - sb).square()) / pooled).mean()
}

fn mse(a: Tensor<3>, b: Tensor<3>) -> Tensor<1> {
    (a - b).square().mean()
}

pub(crate) fn mse4(a: Tensor<4>, b: Tensor<4>) -> Tensor<1> {
    (a - b).square().mean()
}

/// Reconstruction loss of one skeleton (normalised space, plus ×100·(2.5·root + positions)).
pub(crate) fn reconstruction(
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
pub(crate) fn effector_velocity(ctx: &SkeletonCtx, global: Tensor<4>) -> Tensor<4> {
    let [_, t, _, _] = global.dims();
    let ee = global.select(2, ctx.effectors.clone()) / ctx.height;
    (ee.clone().narrow(1, 1, t - 1) - ee.narrow(1, 0, t - 1)) * 10.0
}

/// MSE of the velocities plus 100 × the MSE over (frame, effector) entries where the reference
/// moves slower than 0.008 (0 when there are none).
pub(crate) fn effector_loss(v_ref: Tensor<4>, v_fake: Tensor<4>) -> Tensor<1> {
    effector_loss_over(v_ref, v_fake, None)
}

/// Where `v_ref`'s effectors rest (speed below 0.008 heights per frame), as 0/1.
fn resting(v_ref: Tensor<4>) -> Tensor<4> {
    v_ref.square().sum_dim(3).sqrt().lower_elem(0.008).float()
}

/// [`effector_loss`] whose resting term divides by `resting_count` instead of the number of
/// resting effectors in `v_ref` (a share of a batch divides by the whole batch's count).
fn effector_loss_over(v_ref: Tensor<4>, v_fake: Tensor<4>, resting_count: Option<f64>) -> Tensor<1> {
    let sq = (v_ref.clone() - v_fake).square();
    let all = sq.clone().mean();
    let slow = resting(v_ref);
    let count = resting_count.unwrap_or_else(|| f64::from(slow.clone().sum().into_scalar::<f32>()));
    if count > 0.0 { all + (sq * slow).sum() / (count * 3.0) * 100.0 } else { all }
}

/// Per skeleton, the number of resting effector samples in its whole batch: what a share of
/// the batch on one of several devices divides its resting term by (times its share), so that
/// the devices' weighted terms add up to the one-device term.
pub fn resting_counts(ctx: &[SkeletonCtx], batch: &[Tensor<3>]) -> Vec<f64> {
    ctx.iter()
        .zip(batch)
        .map(|(c, m)| {
            let fk = c.fk.forward(c.denormalise(m.clone()));
            f64::from(resting(effector_velocity(c, fk.global)).sum().into_scalar::<f32>())
        })
        .collect()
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
    generator_step_of_share(model, discs, ctx, batch, weights, None)
}

/// [`generator_step`] on a share of a batch split between devices: `share` is the whole batch's
/// [`resting_counts`] and this share's fraction of the batch, so that the devices' losses,
/// each weighted by its fraction, add up to the whole batch's (the alignment term excepted: it
/// compares this share's latent moments).
pub fn generator_step_of_share(
    model: &RetargetModel,
    discs: &Discriminators,
    ctx: &[SkeletonCtx],
    batch: &[Tensor<3>],
    weights: &LossWeights,
    share: Option<(&[f64], f64)>,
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
    let (mut align, mut ee_pos) = (zero(), zero());
    let mut fakes = vec![Vec::new(); n];
    for src in 0..n {
        for other in src + 1..n {
            align = align + alignment(&latents[src], &latents[other]);
        }
        let v_ref = effector_velocity(&ctx[src], real_fk[src].global.clone());
        let reach_ref = effector_reach(&ctx[src], real_fk[src].global.clone());
        for dst in 0..n {
            // D_src(latent_src) is both the reconstruction and the identity pair's "fake".
            let fake = model.skeletons[dst].decoder.forward(latents[src].clone(), &statics[dst]);
            let fake_latent = model.skeletons[dst].encoder.forward(fake.clone(), &statics[dst]);
            latent = latent + (latents[src].clone() - fake_latent).abs().mean();
            let fake_fk = ctx[dst].fk.forward(ctx[dst].denormalise(fake.clone()));
            let count = share.map(|(counts, fraction)| counts[src] * fraction);
            ee = ee + effector_loss_over(v_ref.clone(), effector_velocity(&ctx[dst], fake_fk.global.clone()), count);
            if src == dst {
                rec = rec
                    + reconstruction(&ctx[src], &batch[src], fake, &real_fk[src].root_relative, fake_fk.root_relative);
            } else {
                ee_pos = ee_pos + mse4(reach_ref.clone(), effector_reach(&ctx[dst], fake_fk.global)) * 100.0;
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
        + adv.clone() * weights.adv
        + align.clone() * weights.align
        + ee_pos.clone() * weights.ee_pos;
    let scalar = |t: Tensor<1>| f64::from(t.into_scalar::<f32>());
    let losses = Losses {
        total: scalar(total.clone()),
        rec: scalar(rec),
        latent: scalar(latent),
        ee: scalar(ee),
        adv: scalar(adv),
        disc: 0.0,
        align: scalar(align),
        ee_pos: scalar(ee_pos),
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

#[cfg(test)]
mod tests {
    use super::*;

    fn latents(values: Vec<f32>, shape: [usize; 3]) -> Tensor<3> {
        Tensor::<1>::from_data(TensorData::new(values, [shape.iter().product::<usize>()]), &ug_models::default_device())
            .reshape(shape)
    }

    #[test]
    fn alignment_is_zero_for_equal_distributions_and_counts_pooled_deviations() {
        // Two batches of one channel over 4 frames: the same values in another order give 0.
        let a = latents(vec![0.0, 1.0, 2.0, 3.0], [1, 1, 4]);
        let b = latents(vec![3.0, 1.0, 0.0, 2.0], [1, 1, 4]);
        assert!(alignment(&a, &b).into_scalar::<f32>().abs() < 1e-6);
        // Shifted by 1: (Δμ)² / pooled variance, pooled = 1.25 + 0.25 = 1.5 → 1/1.5; the same
        // spread adds nothing.
        let c = latents(vec![1.0, 2.0, 3.0, 4.0], [1, 1, 4]);
        let v = alignment(&a, &c).into_scalar::<f32>();
        assert!((f64::from(v) - 1.0 / 1.5).abs() < 1e-4, "{v}");
    }

    #[test]
    fn effector_chains_start_where_the_limbs_leave_the_body() {
        // Root 0 → spine 1 → chest 2 with two arms (3 → 4, 5 → 6) and a head 7; legs 8 → 9, 10 → 11.
        let parents = [-1, 0, 1, 2, 3, 2, 5, 2, 0, 8, 0, 10];
        let offsets: Vec<[f64; 3]> = (0..12).map(|j| [0.0, if j == 0 { 0.0 } else { 2.0 }, 0.0]).collect();
        let (starts, lengths) = effector_chains(&parents, &offsets, &[9, 11, 7, 4, 6]);
        assert_eq!(starts, [0, 0, 2, 2, 2]);
        assert_eq!(lengths, [4.0, 4.0, 2.0, 4.0, 4.0]);
    }
}
