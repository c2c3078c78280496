//! The denoiser's inference engine on the CPU: the same network as [`Denoiser`](super::Denoiser) with its weights
//! copied into plain row-major buffers, run layer by layer on [`crate::kernels`] — one GEMM per
//! projection over the whole batch (bias folded into the product, the fusion layer split so
//! that its audio part is computed once per window), attention per head on contiguous copies,
//! and no tensor bookkeeping between operations. It gives what [`Denoiser::forward`](super::Denoiser::forward) gives (to
//! float rounding; see the parity tests) at a fraction of the time, for sampling only:
//! training, and anything that needs gradients, stays on burn.

use rayon::prelude::*;

use super::denoiser::Condition;
use crate::kernels::{self, Dense, rows_on};
use crate::values;

/// Layer-norm ε of the stack (burn's and PyTorch's default, which the denoiser uses).
const LN_EPS: f32 = 1e-5;

/// One post-LN transformer layer's weights.
#[derive(Clone, Debug)]
pub(super) struct EngineLayer {
    pub(super) in_proj: Dense,
    pub(super) out_proj: Dense,
    pub(super) linear1: Dense,
    pub(super) linear2: Dense,
    pub(super) norm1: (Vec<f32>, Vec<f32>),
    pub(super) norm2: (Vec<f32>, Vec<f32>),
}

/// The denoiser's weights and sizes, ready for [`DenoiserEngine::forward`].
#[derive(Clone, Debug)]
pub struct DenoiserEngine {
    pub(super) d: usize,
    pub(super) x_dim: usize,
    pub(super) window: usize,
    pub(super) heads: usize,
    pub(super) local_heads: usize,
    pub(super) local_window: usize,
    /// Rotary embedding on q and k in every layer (paper) or once on the tokens (compat).
    pub(super) rope_in_layers: bool,
    pub(super) rotate_values: bool,
    pub(super) rotate_blocks: usize,
    pub(super) time1: Dense,
    pub(super) time2: Dense,
    pub(super) pose: Dense,
    /// The fusion layer's rows for the conditioning token (with the layer's bias).
    pub(super) fusion_c: Dense,
    /// Its rows for the pose tokens (no bias).
    pub(super) fusion_h: Dense,
    /// Its rows for the audio embedding (no bias).
    pub(super) fusion_a: Dense,
    pub(super) output: Dense,
    pub(super) layers: Vec<EngineLayer>,
    /// `(steps, d)` sinusoidal timestep encodings.
    pub(super) timestep_table: Vec<f32>,
    /// Rotary tables `(window, d/local_heads)` of the cross-local attention.
    pub(super) local_cos: Vec<f32>,
    pub(super) local_sin: Vec<f32>,
    /// Rotary tables `(window + 1, width)` of the stack.
    pub(super) stack_cos: Vec<f32>,
    pub(super) stack_sin: Vec<f32>,
    pub(super) stack_width: usize,
}

/// The step-independent conditioning in the engine's layout, from a [`Condition`].
#[derive(Clone, Debug)]
pub struct EngineCondition {
    batch: usize,
    /// `(batch, d)`: style and seed tokens side by side.
    token: Vec<f32>,
    /// `(batch · frames, d)`: the audio embedding through the fusion layer's audio rows.
    audio: Vec<f32>,
}

impl EngineCondition {
    /// Rows of the batch.
    pub fn batch(&self) -> usize {
        self.batch
    }

    /// Stacks conditions along the batch.
    pub fn cat(parts: &[&EngineCondition]) -> EngineCondition {
        EngineCondition {
            batch: parts.iter().map(|p| p.batch).sum(),
            token: parts.iter().flat_map(|p| p.token.iter().copied()).collect(),
            audio: parts.iter().flat_map(|p| p.audio.iter().copied()).collect(),
        }
    }
}

impl DenoiserEngine {
    /// The engine's form of `cond` (computed once per window, reused at every step).
    pub fn condition(&self, cond: &Condition) -> EngineCondition {
        let [batch, se] = cond.style.dims();
        let [_, sd] = cond.seed.dims();
        let [_, frames, ae] = cond.audio.dims();
        assert_eq!(frames, self.window, "the condition covers {frames} frames, the network {}", self.window);
        let (style, seed, audio) = (values(cond.style.clone()), values(cond.seed.clone()), values(cond.audio.clone()));
        let token = (0..batch)
            .flat_map(|r| style[r * se..(r + 1) * se].iter().chain(&seed[r * sd..(r + 1) * sd]).copied())
            .collect();
        debug_assert_eq!(ae, self.fusion_a.input);
        EngineCondition { batch, token, audio: self.fusion_a.forward(&audio, batch * frames) }
    }

    /// x̂0 `(batch, x_dim, frames)` row-major from x_t of the same layout at code steps `steps`
    /// (one per batch row), as [`Denoiser::forward`](super::Denoiser::forward).
    ///
    /// # Panics
    /// When `x` or `cond` do not hold `steps.len()` rows of this network's sizes.
    pub fn forward(&self, x: &[f32], steps: &[usize], cond: &EngineCondition) -> Vec<f32> {
        let (b, t, xd, d) = (steps.len(), self.window, self.x_dim, self.d);
        assert!(x.len() == b * xd * t && cond.batch == b, "engine input: {} values for batch {b}", x.len());
        let threads = rayon::current_num_threads().min(b);
        if threads < 2 {
            return self.forward_rows(x, steps, &cond.token, &cond.audio, true);
        }
        // Batch rows are independent: one contiguous part per thread, each run on its thread
        // alone, so that no operation inside the step waits for another thread.
        let per = b.div_ceil(threads);
        let starts: Vec<usize> = (0..b).step_by(per).collect();
        let parts: Vec<Vec<f32>> = starts
            .into_par_iter()
            .map(|r0| {
                let r1 = (r0 + per).min(b);
                self.forward_rows(
                    &x[r0 * xd * t..r1 * xd * t],
                    &steps[r0..r1],
                    &cond.token[r0 * d..r1 * d],
                    &cond.audio[r0 * t * d..r1 * t * d],
                    false,
                )
            })
            .collect();
        parts.concat()
    }

    /// [`DenoiserEngine::forward`] of `steps.len()` rows with the condition's token and audio
    /// rows; each product and row-wise operation on all threads when `par`, else on this one.
    fn forward_rows(&self, x: &[f32], steps: &[usize], token: &[f32], audio: &[f32], par: bool) -> Vec<f32> {
        let (b, t, xd, d) = (steps.len(), self.window, self.x_dim, self.d);
        let t1 = t + 1;
        // The conditioning token c = [style, seed] + MLP(PE(step)).
        let mut pe = Vec::with_capacity(b * d);
        for &s in steps {
            pe.extend_from_slice(&self.timestep_table[s * d..(s + 1) * d]);
        }
        let mut e = self.time1.forward_on(&pe, b, par);
        kernels::silu(&mut e);
        let mut c = self.time2.forward_on(&e, b, par);
        for (ci, ti) in c.iter_mut().zip(token) {
            *ci += ti;
        }
        // Pose tokens: x_t transposed to (batch·frames, x_dim), projected.
        let mut xt = vec![0.0; b * t * xd];
        for r in 0..b {
            for j in 0..xd {
                let src = &x[(r * xd + j) * t..(r * xd + j + 1) * t];
                for (f, v) in src.iter().enumerate() {
                    xt[(r * t + f) * xd + j] = *v;
                }
            }
        }
        let h = self.pose.forward_on(&xt, b * t, par);
        // Fusion: the token's part once per row, the audio part from the condition.
        let cc = self.fusion_c.forward_on(&c, b, par);
        let mut u = audio.to_vec();
        for r in 0..b {
            for row in u[r * t * d..(r + 1) * t * d].chunks_exact_mut(d) {
                for (v, a) in row.iter_mut().zip(&cc[r * d..(r + 1) * d]) {
                    *v += a;
                }
            }
        }
        kernels::matmul_strided(&mut u, d, &h, d, &self.fusion_h.weight, b * t, d, d, true, par);
        // Cross-local attention (parameter-free) over the frames of every row.
        let lw = d / self.local_heads;
        let o = self.attention(b, t, self.local_heads, par, |r, head, q, k, v| {
            for i in 0..t {
                let src = &u[(r * t + i) * d + head * lw..][..lw];
                kernels::rope_into(
                    &mut q[i * lw..(i + 1) * lw],
                    src,
                    &self.local_cos[i * lw..],
                    &self.local_sin[i * lw..],
                );
                if self.rotate_values {
                    v[i * lw..(i + 1) * lw].copy_from_slice(&q[i * lw..(i + 1) * lw]);
                } else {
                    v[i * lw..(i + 1) * lw].copy_from_slice(src);
                }
            }
            k.copy_from_slice(q);
            Some(self.local_window)
        });
        // The stack's tokens: [c; o] per row.
        let mut v = vec![0.0; b * t1 * d];
        for r in 0..b {
            v[r * t1 * d..r * t1 * d + d].copy_from_slice(&c[r * d..(r + 1) * d]);
            v[(r * t1 + 1) * d..(r + 1) * t1 * d].copy_from_slice(&o[r * t * d..(r + 1) * t * d]);
        }
        if self.rotate_blocks > 0 {
            let w = self.stack_width;
            let mut tmp = vec![0.0; w];
            for r in 0..b {
                for p in 0..t1 {
                    for blk in 0..self.rotate_blocks {
                        let at = (r * t1 + p) * d + blk * w;
                        tmp.copy_from_slice(&v[at..at + w]);
                        kernels::rope_into(
                            &mut v[at..at + w],
                            &tmp,
                            &self.stack_cos[p * w..],
                            &self.stack_sin[p * w..],
                        );
                    }
                }
            }
        }
        for layer in &self.layers {
            v = self.layer(layer, v, b, t1, par);
        }
        // Output projection of the frame tokens, back to (batch, x_dim, frames).
        let mut frames = vec![0.0; b * t * d];
        for r in 0..b {
            frames[r * t * d..(r + 1) * t * d].copy_from_slice(&v[(r * t1 + 1) * d..(r + 1) * t1 * d]);
        }
        let y = self.output.forward_on(&frames, b * t, par);
        let mut out = vec![0.0; b * xd * t];
        for r in 0..b {
            for f in 0..t {
                for (j, val) in y[(r * t + f) * xd..(r * t + f + 1) * xd].iter().enumerate() {
                    out[(r * xd + j) * t + f] = *val;
                }
            }
        }
        out
    }

    /// One post-LN layer on `(batch · positions, d)` tokens.
    fn layer(&self, l: &EngineLayer, mut x: Vec<f32>, b: usize, t1: usize, par: bool) -> Vec<f32> {
        let d = self.d;
        let n = b * t1;
        let qkv = l.in_proj.forward_on(&x, n, par);
        let hw = d / self.heads;
        let att = self.attention(b, t1, self.heads, par, |r, head, q, k, v| {
            for i in 0..t1 {
                let row = &qkv[(r * t1 + i) * 3 * d..][..3 * d];
                let (qs, ks) = (&row[head * hw..][..hw], &row[d + head * hw..][..hw]);
                if self.rope_in_layers {
                    let w = self.stack_width;
                    kernels::rope_into(
                        &mut q[i * hw..(i + 1) * hw],
                        qs,
                        &self.stack_cos[i * w..],
                        &self.stack_sin[i * w..],
                    );
                    kernels::rope_into(
                        &mut k[i * hw..(i + 1) * hw],
                        ks,
                        &self.stack_cos[i * w..],
                        &self.stack_sin[i * w..],
                    );
                } else {
                    q[i * hw..(i + 1) * hw].copy_from_slice(qs);
                    k[i * hw..(i + 1) * hw].copy_from_slice(ks);
                }
                v[i * hw..(i + 1) * hw].copy_from_slice(&row[2 * d + head * hw..][..hw]);
            }
            None
        });
        let a = l.out_proj.forward_on(&att, n, par);
        for (xi, ai) in x.iter_mut().zip(&a) {
            *xi += ai;
        }
        rows_on(&mut x, d, |rows| kernels::layer_norm(rows, d, &l.norm1.0, &l.norm1.1, LN_EPS), par);
        let mut f = l.linear1.forward_on(&x, n, par);
        rows_on(&mut f, l.linear1.output, kernels::gelu, par);
        // x + linear2(f), the residual accumulated into the product.
        for row in x.chunks_exact_mut(d) {
            for (v, bias) in row.iter_mut().zip(&l.linear2.bias) {
                *v += bias;
            }
        }
        kernels::matmul_strided(&mut x, d, &f, l.linear2.input, &l.linear2.weight, n, l.linear2.input, d, true, par);
        rows_on(&mut x, d, |rows| kernels::layer_norm(rows, d, &l.norm2.0, &l.norm2.1, LN_EPS), par);
        x
    }

    /// Multi-head softmax attention over every row of the batch: `fill(row, head, q, k, v)`
    /// writes the head's `(positions, width)` queries, keys and values and returns the local
    /// window (keys of the same and the previous window, causal) or `None` for all keys. The
    /// result is `(batch · positions, d)` with the heads side by side. Heads run in parallel
    /// when `par`.
    fn attention<F>(&self, b: usize, t: usize, heads: usize, par: bool, fill: F) -> Vec<f32>
    where
        F: Fn(usize, usize, &mut [f32], &mut [f32], &mut [f32]) -> Option<usize> + Sync,
    {
        let d = self.d;
        let hw = d / heads;
        let per_head: Vec<Vec<f32>> = (0..b * heads)
            .into_par_iter()
            .with_min_len(if par { 1 } else { usize::MAX })
            .map(|job| {
                let (r, head) = (job / heads, job % heads);
                let (mut q, mut k, mut v) = (vec![0.0; t * hw], vec![0.0; t * hw], vec![0.0; t * hw]);
                let window = fill(r, head, &mut q, &mut k, &mut v);
                head_attention(&q, &k, &v, t, hw, window)
            })
            .collect();
        let mut out = vec![0.0; b * t * d];
        for (job, o) in per_head.iter().enumerate() {
            let (r, head) = (job / heads, job % heads);
            for i in 0..t {
                out[(r * t + i) * d + head * hw..][..hw].copy_from_slice(&o[i * hw..(i + 1) * hw]);
            }
        }
        out
    }
}

/// One head: softmax(q·kᵀ/√w)·v over `(t, w)` row-major operands, with `window` the local mask
/// (query i sees keys j ≤ i with ⌊j/window⌋ ∈ {⌊i/window⌋ − 1, ⌊i/window⌋}). Both products
/// are GEMMs; the masked scores are zeroed after the softmax of each row's visible keys.
fn head_attention(q: &[f32], k: &[f32], v: &[f32], t: usize, w: usize, window: Option<usize>) -> Vec<f32> {
    let scale = 1.0 / (w as f32).sqrt();
    let mut kt = vec![0.0; w * t];
    for (j, row) in k.chunks_exact(w).enumerate() {
        for (c, val) in row.iter().enumerate() {
            kt[c * t + j] = *val * scale;
        }
    }
    let mut s = vec![0.0; t * t];
    kernels::matmul(&mut s, q, &kt, t, w, t, false);
    kernels::softmax_rows(&mut s, t, window);
    let mut out = vec![0.0; t * w];
    kernels::matmul(&mut out, &s, v, t, t, w, false);
    out
}

#[cfg(test)]
mod tests {
    use burn::tensor::{Device, Tensor, TensorData};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::super::sampler::normal;
    use super::super::{CosineSchedule, Denoiser, DenoiserConfig, Guidance, Network, Sampler, sample_traced_on};
    use super::*;

    fn tensor<const D: usize>(rng: &mut ChaCha8Rng, shape: [usize; D], dev: &Device) -> Tensor<D> {
        Tensor::from_data(TensorData::new(normal(rng, shape.iter().product()), shape), dev)
    }

    fn condition(model: &Denoiser, c: &DenoiserConfig, b: usize, rng: &mut ChaCha8Rng, dev: &Device) -> Condition {
        let keep = |v: Vec<f32>| Tensor::<1>::from_data(TensorData::new(v, [b]), dev);
        let mask: Vec<f32> = (0..b).map(|r| if r % 3 == 2 { 0.0 } else { 1.0 }).collect();
        model.condition(
            tensor(rng, [b, c.window, c.audio_dim], dev),
            tensor(rng, [b, 7], dev),
            tensor(rng, [b, c.x_dim, c.seed_frames], dev),
            keep(mask.clone()),
            keep(mask),
        )
    }

    fn max_diff(a: &[f32], b: &[f32]) -> f32 {
        assert_eq!(a.len(), b.len());
        a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
    }

    /// A random network of sizes `c`, its engine, and `b` rows of random input at mixed steps
    /// with burn's output for them.
    fn fixture(
        c: &DenoiserConfig,
        b: usize,
        seed: u64,
    ) -> (DenoiserEngine, EngineCondition, Vec<f32>, Vec<usize>, Vec<f32>) {
        let dev = Device::flex();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let model = Denoiser::new(c, &dev).unwrap();
        let engine = model.engine(c);
        let cond = condition(&model, c, b, &mut rng, &dev);
        let x = tensor(&mut rng, [b, c.x_dim, c.window], &dev);
        let steps: Vec<usize> = (0..b).map(|r| [0, 999, 417, 3][r % 4]).collect();
        let want = values(model.forward(x.clone(), &steps, &cond));
        let ec = engine.condition(&cond);
        (engine, ec, values(x), steps, want)
    }

    /// The engine against burn's forward pass on random weights and inputs.
    fn parity(c: &DenoiserConfig, b: usize) -> f32 {
        let (engine, ec, x, steps, want) = fixture(c, b, 7);
        let got = engine.forward(&x, &steps, &ec);
        let scale = want.iter().map(|v| v.abs()).fold(0.0, f32::max);
        assert!(scale > 0.1, "outputs of size {scale}");
        max_diff(&want, &got)
    }

    #[test]
    fn paper_size_forward_matches_burn() {
        let diff = parity(&DenoiserConfig::paper(363, 96), 3);
        assert!(diff < 1e-4, "max |engine − burn| = {diff}");
    }

    #[test]
    fn compat_forward_matches_burn() {
        let diff = parity(&DenoiserConfig::compat(363, 1024), 2);
        assert!(diff < 1e-4, "max |engine − burn| = {diff}");
    }

    /// The batch split across threads (uneven parts included) against the whole batch on one
    /// thread, and both against burn.
    #[test]
    fn batch_split_matches_one_thread() {
        let (engine, ec, xv, steps, want) = fixture(&DenoiserConfig::paper(30, 12), 5, 3);
        let on = |threads| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| engine.forward(&xv, &steps, &ec))
        };
        let one = on(1);
        assert!(max_diff(&want, &one) < 1e-4, "one thread: {}", max_diff(&want, &one));
        for threads in [2, 3, 8] {
            let split = on(threads);
            assert!(max_diff(&one, &split) < 1e-5, "{threads} threads: {}", max_diff(&one, &split));
        }
    }

    #[test]
    fn tiny_forward_matches_burn() {
        for c in [
            DenoiserConfig::tiny(21, 16),
            DenoiserConfig { profile: crate::RunProfile::Compat, ..DenoiserConfig::tiny(21, 16) },
        ] {
            let diff = parity(&c, 5);
            assert!(diff < 1e-5, "{:?}: max |engine − burn| = {diff}", c.profile);
        }
    }

    /// Whole sampling loops, guided, on both forms of the network: the same noise stream gives
    /// the same window.
    #[test]
    fn guided_sampling_matches_burn() {
        let dev = Device::flex();
        let c = DenoiserConfig::tiny(21, 16);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let model = Denoiser::new(&c, &dev).unwrap();
        let engine = model.engine(&c);
        let cond = condition(&model, &c, 1, &mut rng, &dev);
        let other = condition(&model, &c, 1, &mut rng, &dev);
        let guidance = Guidance { other, gamma: 1.7 };
        let schedule = CosineSchedule::new();
        for sampler in [Sampler::Ddim { steps: 10, eta: 0.5 }, Sampler::Ddpm] {
            let run = |net| {
                let mut r = ChaCha8Rng::seed_from_u64(5);
                let t = sample_traced_on(net, &schedule, sampler, &cond, Some(&guidance), [c.x_dim, c.window], &mut r);
                (values(t.sample), values(t.last_input), t.last_step)
            };
            let (a, b) = (run(Network::Burn(&model)), run(Network::Engine(&engine)));
            assert_eq!(a.2, b.2);
            let diff = max_diff(&a.0, &b.0);
            assert!(diff < 1e-3, "{sampler:?}: max |engine − burn| = {diff}");
            assert!(max_diff(&a.1, &b.1) < 1e-3);
        }
    }
}
