//! Forward kinematics on tensors of the per-edge representation (SPEC §2.6), differentiable,
//! for the retargeting losses and the discriminator.

use burn::tensor::{Device, Tensor, TensorData};

/// Forward kinematics of one skeleton (joint 0 the root, parents before children).
#[derive(Clone, Debug)]
pub struct TensorFk {
    parents: Vec<usize>,
    /// `(joints, 3)` rest offsets.
    offsets: Vec<[f32; 3]>,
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
        TensorFk {
            parents: parents.iter().map(|&p| usize::try_from(p).unwrap_or(0)).collect(),
            offsets: offsets.iter().map(|o| o.map(|x| x as f32)).collect(),
        }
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
    pub fn forward(&self, motion: Tensor<3>) -> FkOutput {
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
        for j in 1..n {
            let p = self.parents[j];
            global.push(global[p].clone() + local[j].clone());
            let base = if p == 0 { local[j].clone() } else { relative[p].clone() + local[j].clone() };
            relative.push(base);
        }
        FkOutput { local: Tensor::stack(local, 2), global: Tensor::stack(global, 2), root_relative: Tensor::stack(relative, 2) }
    }
}

fn offset_tensor(o: [f32; 3], device: &Device) -> Tensor<4> {
    Tensor::<2>::from_data(TensorData::new(o.to_vec(), [3, 1]), device).unsqueeze_dims(&[0, 0])
}
