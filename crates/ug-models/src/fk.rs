//! Forward kinematics on tensors of the per-edge representation (SPEC §2.6), differentiable,
//! for the retargeting losses and the discriminator.

use burn::tensor::{Device, Int, Tensor, TensorData};

/// Forward kinematics of one skeleton (joint 0 the root, parents before children).
///
/// [`TensorFk::forward`] accumulates rotations one tree level at a time and sums positions with
/// one ancestor-matrix product; [`TensorFk::forward_reference`] walks joint by joint and is what
/// the fast path is tested against.
#[derive(Clone, Debug)]
pub struct TensorFk {
    parents: Vec<usize>,
    /// `(joints, 3)` rest offsets.
    offsets: Vec<[f32; 3]>,
    /// Non-root joints by depth (depth 1 = children of the root).
    levels: Vec<Vec<usize>>,
}

/// Positions of every frame: `(batch, time, joints, 3)`.
pub struct FkOutput {
    /// Slot 0 is the root position; slot j ≥ 1 is joint j's offset rotated into world space
    /// (the "local" output the discriminator reads).
    pub local: Tensor<4>,
    /// World positions (root included).
    pub global: Tensor<4>,
    /// Positions relative to the root, except slot 0 which keeps the root position (the W(·) of
    /// the reconstruction loss).
    pub root_relative: Tensor<4>,
}

impl TensorFk {
    /// FK of a skeleton given its parent array (−1 or any negative for the root) and offsets.
    pub fn new(parents: &[i64], offsets: &[[f64; 3]]) -> TensorFk {
        let parents: Vec<usize> = parents.iter().map(|&p| usize::try_from(p).unwrap_or(0)).collect();
        let mut depth = vec![0usize; parents.len()];
        for j in 1..parents.len() {
            depth[j] = depth[parents[j]] + 1;
        }
        let max = depth.iter().copied().max().unwrap_or(0);
        let levels = (1..=max).map(|d| (1..parents.len()).filter(|&j| depth[j] == d).collect()).collect();
        TensorFk { parents, offsets: offsets.iter().map(|o| o.map(|x| x as f32)).collect(), levels }
    }

    /// Number of joints.
    pub fn joints(&self) -> usize {
        self.parents.len()
    }

    /// Rotation matrices `(batch, time, edges, 3, 3)` of normalised quaternions `(…, 4)`.
    fn matrices(q: Tensor<4>) -> Tensor<5> {
        let [b, t, e, _] = q.dims();
        let norm = q.clone().square().sum_dim(3).add_scalar(1e-8).sqrt();
        let q = q / norm;
        let c = |i: usize| q.clone().narrow(3, i, 1);
        let (w, x, y, z) = (c(0), c(1), c(2), c(3));
        let two = |a: Tensor<4>, b: Tensor<4>| (a * b) * 2.0;
        let entries = vec![
            (y.clone().square() + z.clone().square()) * -2.0 + 1.0,
            two(x.clone(), y.clone()) - two(w.clone(), z.clone()),
            two(x.clone(), z.clone()) + two(w.clone(), y.clone()),
            two(x.clone(), y.clone()) + two(w.clone(), z.clone()),
            (x.clone().square() + z.clone().square()) * -2.0 + 1.0,
            two(y.clone(), z.clone()) - two(w.clone(), x.clone()),
            two(x.clone(), z.clone()) - two(w.clone(), y.clone()),
            two(y.clone(), z.clone()) + two(w.clone(), x.clone()),
            (x.square() + y.square()) * -2.0 + 1.0,
        ];
        Tensor::cat(entries, 3).reshape([b, t, e, 3, 3])
    }

    /// FK of `(batch, channels, time)` denormalised motion (4 quaternion channels per edge, then
    /// the root position).
    ///
    /// Quaternion components are kept as separate contiguous `(batch, time, k)` tensors and
    /// composed elementwise, one tree level at a time (a joint's parent is always on the level
    /// above), which is far cheaper than thousands of tiny 3×3 matrix products.
    pub fn forward(&self, motion: Tensor<3>) -> FkOutput {
        let [b, _, t] = motion.dims();
        let n = self.joints();
        let edges = n - 1;
        let device = motion.device();
        let ints = |v: Vec<i64>| Tensor::<1, Int>::from_data(TensorData::new(v.clone(), [v.len()]), &device);
        // (4, batch, time, edges): one contiguous block per component.
        let x = motion.swap_dims(1, 2);
        let q = x.clone().narrow(2, 0, 4 * edges).reshape([b, t, edges, 4]).permute([3, 0, 1, 2]);
        let norm = q.clone().square().sum_dim(0).add_scalar(1e-8).sqrt();
        let q = q / norm;
        let comp = |i: usize| q.clone().narrow(0, i, 1).reshape([b, t, edges]);
        let all = Quat { w: comp(0), x: comp(1), y: comp(2), z: comp(3) };
        let root = x.narrow(2, 4 * edges, 3).unsqueeze_dim::<4>(2);
        let mut previous: Option<(Quat, Vec<usize>)> = None;
        let mut vectors: Vec<Tensor<4>> = Vec::with_capacity(self.levels.len());
        let mut level_order: Vec<usize> = Vec::with_capacity(edges);
        for level in &self.levels {
            let own = all.select(ints(level.iter().map(|&j| j as i64 - 1).collect()));
            let acc = match &previous {
                None => own,
                Some((parents_q, parents)) => {
                    let idx = level
                        .iter()
                        .map(|&j| parents.iter().position(|&p| p == self.parents[j]).unwrap_or(0) as i64)
                        .collect();
                    parents_q.select(ints(idx)).mul(&own)
                }
            };
            let offsets: Vec<f32> = level.iter().flat_map(|&j| self.offsets[j]).collect();
            let o = Tensor::<2>::from_data(TensorData::new(offsets, [level.len(), 3]), &device);
            vectors.push(acc.rotate(o));
            level_order.extend(level);
            previous = Some((acc, level.clone()));
        }
        let Some(_) = previous else {
            return FkOutput { local: root.clone(), global: root.clone(), root_relative: root };
        };
        // Back to joint order, then sum vectors along each chain with the ancestor matrix.
        let in_level_order = Tensor::cat(vectors, 2);
        let v = in_level_order
            .select(2, ints((1..n).map(|j| level_order.iter().position(|&k| k == j).unwrap_or(0) as i64).collect()));
        let mut ancestors = vec![0.0f32; edges * edges];
        for j in 1..n {
            let mut k = j;
            while k != 0 {
                ancestors[(j - 1) * edges + (k - 1)] = 1.0;
                k = self.parents[k];
            }
        }
        let m =
            Tensor::<2>::from_data(TensorData::new(ancestors, [edges, edges]), &device).unsqueeze_dims::<4>(&[0, 0]);
        let relative = m.matmul(v.clone());
        FkOutput {
            local: Tensor::cat(vec![root.clone(), v], 2),
            global: Tensor::cat(vec![root.clone(), relative.clone() + root.clone()], 2),
            root_relative: Tensor::cat(vec![root, relative], 2),
        }
    }

    /// The same as [`TensorFk::forward`], joint by joint (the slow reference).
    pub fn forward_reference(&self, motion: Tensor<3>) -> FkOutput {
        let [b, _, t] = motion.dims();
        let n = self.joints();
        let edges = n - 1;
        let device = motion.device();
        let x = motion.swap_dims(1, 2);
        let quats = x.clone().narrow(2, 0, 4 * edges).reshape([b, t, edges, 4]);
        let root = x.narrow(2, 4 * edges, 3);
        let rot = Self::matrices(quats);
        let mut accumulated: Vec<Option<Tensor<4>>> = vec![None; n];
        let mut local = vec![root.clone()];
        for j in 1..n {
            let p = self.parents[j];
            let r = rot.clone().narrow(2, j - 1, 1).reshape([b, t, 3, 3]);
            let a = match &accumulated[p] {
                Some(ap) => ap.clone().matmul(r),
                None => r,
            };
            let o = offset_tensor(self.offsets[j], &device);
            local.push(a.clone().matmul(o).reshape([b, t, 3]));
            accumulated[j] = Some(a);
        }
        let mut global = vec![root.clone()];
        let mut relative = vec![root];
        for (v, &p) in local.iter().zip(&self.parents).skip(1) {
            global.push(global[p].clone() + v.clone());
            let base = if p == 0 { v.clone() } else { relative[p].clone() + v.clone() };
            relative.push(base);
        }
        FkOutput {
            local: Tensor::stack(local, 2),
            global: Tensor::stack(global, 2),
            root_relative: Tensor::stack(relative, 2),
        }
    }
}

fn offset_tensor(o: [f32; 3], device: &Device) -> Tensor<4> {
    Tensor::<2>::from_data(TensorData::new(o.to_vec(), [3, 1]), device).unsqueeze_dims(&[0, 0])
}

/// Quaternions as four `(batch, time, k)` component tensors.
struct Quat {
    w: Tensor<3>,
    x: Tensor<3>,
    y: Tensor<3>,
    z: Tensor<3>,
}

impl Quat {
    fn select(&self, idx: Tensor<1, Int>) -> Quat {
        Quat {
            w: self.w.clone().select(2, idx.clone()),
            x: self.x.clone().select(2, idx.clone()),
            y: self.y.clone().select(2, idx.clone()),
            z: self.z.clone().select(2, idx),
        }
    }

    /// The Hamilton product `self ⊗ other`.
    fn mul(&self, o: &Quat) -> Quat {
        let (a, b) = (self, o);
        Quat {
            w: a.w.clone() * b.w.clone()
                - a.x.clone() * b.x.clone()
                - a.y.clone() * b.y.clone()
                - a.z.clone() * b.z.clone(),
            x: a.w.clone() * b.x.clone() + a.x.clone() * b.w.clone() + a.y.clone() * b.z.clone()
                - a.z.clone() * b.y.clone(),
            y: a.w.clone() * b.y.clone() - a.x.clone() * b.z.clone()
                + a.y.clone() * b.w.clone()
                + a.z.clone() * b.x.clone(),
            z: a.w.clone() * b.z.clone() + a.x.clone() * b.y.clone() - a.y.clone() * b.x.clone()
                + a.z.clone() * b.w.clone(),
        }
    }

    /// Rotates the constant vectors `o` (`k × 3`) by each quaternion: `o + w·t + u × t` with
    /// `t = 2·u × o`; returns `(batch, time, k, 3)`.
    fn rotate(&self, o: Tensor<2>) -> Tensor<4> {
        let c = |i: usize| o.clone().narrow(1, i, 1).reshape([1, 1, o.dims()[0]]);
        let (ox, oy, oz) = (c(0), c(1), c(2));
        let (w, x, y, z) = (&self.w, &self.x, &self.y, &self.z);
        let tx = (y.clone() * oz.clone() - z.clone() * oy.clone()) * 2.0;
        let ty = (z.clone() * ox.clone() - x.clone() * oz.clone()) * 2.0;
        let tz = (x.clone() * oy.clone() - y.clone() * ox.clone()) * 2.0;
        let vx = ox + w.clone() * tx.clone() + (y.clone() * tz.clone() - z.clone() * ty.clone());
        let vy = oy + w.clone() * ty.clone() + (z.clone() * tx.clone() - x.clone() * tz.clone());
        let vz = oz + w.clone() * tz + (x.clone() * ty - y.clone() * tx);
        Tensor::stack(vec![vx, vy, vz], 3)
    }
}
