//! Shapes (SPEC T6), mask locality, gradients against finite differences, upsampling against
//! PyTorch's definition, and tensor FK against ug-motion's FK.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use burn::tensor::{Device, Distribution, Tensor, TensorData};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use ug_models::fk::TensorFk;
use ug_models::retarget::layers::{SkeletalConv, upsample2};
use ug_models::retarget::{Discriminators, RetargetConfig, RetargetModel, SkeletonSpec};
use ug_motion::{Motion, ProfileSet};

fn spec(name: &str) -> SkeletonSpec {
    let profile = ProfileSet::builtin().resolve(name).unwrap();
    let s = profile.rest_skeleton().unwrap();
    SkeletonSpec {
        name: name.into(),
        parents: s.parent_array(),
        offsets: s.joints().iter().map(|j| [j.offset.x, j.offset.y, j.offset.z]).collect(),
        height: profile.height(&s).unwrap(),
        profile,
    }
}

fn values(t: Tensor<3>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

#[test]
fn paper_shapes_match_t6() {
    let dev = Device::flex();
    let specs = [spec("trinity"), spec("zeggs")];
    let model = RetargetModel::new(&RetargetConfig::paper(), &specs, 1, &dev).unwrap();
    let disc = Discriminators::new(&RetargetConfig::paper(), &specs, 1, &dev).unwrap();
    for (k, (s, channels, joints)) in [(&specs[0], 103, 26), (&specs[1], 107, 27)].into_iter().enumerate() {
        assert_eq!(s.channels(), channels);
        let nets = &model.skeletons[k];
        let statics = nets.statics.forward(SkeletonSpec::static_input(&s.offsets, &dev).repeat_dim(0, 2));
        assert_eq!(statics.level1.dims(), [2, 90]);
        assert_eq!(statics.level2.dims(), [2, 180]);
        let x = Tensor::<3>::random([2, channels, 64], Distribution::Normal(0.0, 1.0), &dev);
        let latent = nets.encoder.forward(x, &statics);
        assert_eq!(latent.dims(), [2, 112, 16]);
        assert_eq!(nets.decoder.forward(latent, &statics).dims(), [2, channels, 64]);
        let positions = Tensor::<3>::random([2, 3 * joints, 64], Distribution::Normal(0.0, 1.0), &dev);
        assert_eq!(disc.skeletons[k].forward(positions).dims(), [2, 108, 9]);
    }
}

/// Output node i of a skeletal convolution depends only on its neighbours' input channels.
#[test]
fn skeletal_convolution_only_sees_neighbours() {
    let dev = Device::flex().autodiff();
    let neighbours = vec![vec![0, 1], vec![0, 1, 2], vec![1, 2]];
    let conv = SkeletalConv::new(&neighbours, (2, 3), (5, 1, 2), true, &mut ChaCha8Rng::seed_from_u64(3), &dev);
    let x = Tensor::<3>::random([1, 6, 16], Distribution::Normal(0.0, 1.0), &dev).require_grad();
    // Output node 0 (channels 0..3) must not depend on input node 2 (channels 4..6).
    let out = conv.forward(x.clone()).narrow(1, 0, 3).sum();
    let grads = out.backward();
    let g = x.grad(&grads).unwrap().into_data().try_to_vec::<f32>().unwrap();
    assert!(g[4 * 16..].iter().all(|v| *v == 0.0));
    assert!(g[..4 * 16].iter().any(|v| *v != 0.0));
}

/// d(loss)/d(input) of a reflection-padded strided skeletal convolution against central
/// differences.
#[test]
fn skeletal_convolution_gradient_matches_finite_differences() {
    let dev = Device::flex().autodiff();
    let neighbours = vec![vec![0, 1], vec![0, 1]];
    let conv = SkeletalConv::new(&neighbours, (2, 2), (5, 2, 2), true, &mut ChaCha8Rng::seed_from_u64(5), &dev);
    let base: Vec<f32> = (0..4 * 12).map(|i| ((i * 37 % 17) as f32 - 8.0) / 7.0).collect();
    let loss_of = |v: &[f32]| -> (Tensor<1>, Tensor<3>) {
        let x = Tensor::<3>::from_data(TensorData::new(v.to_vec(), [1, 4, 12]), &dev).require_grad();
        (conv.forward(x.clone()).square().sum(), x)
    };
    let (loss, x) = loss_of(&base);
    let grads = loss.backward();
    let analytic = x.grad(&grads).unwrap().into_data().try_to_vec::<f32>().unwrap();
    let eps = 1e-2;
    for i in [0, 1, 5, 11, 12, 23, 30, 47] {
        let mut plus = base.clone();
        plus[i] += eps;
        let mut minus = base.clone();
        minus[i] -= eps;
        let f = |v: &[f32]| loss_of(v).0.into_scalar::<f32>();
        let numeric = (f(&plus) - f(&minus)) / (2.0 * eps);
        assert!(
            (numeric - analytic[i]).abs() < 2e-2 * numeric.abs().max(1.0),
            "input {i}: {numeric} vs {}",
            analytic[i]
        );
    }
}

/// PyTorch's `Upsample(scale_factor=2, mode="linear", align_corners=False)` of [1, 2, 4] is
/// [1, 1.25, 1.75, 2.5, 3.5, 4].
#[test]
fn upsampling_matches_pytorch_linear() {
    let dev = Device::flex();
    let x = Tensor::<3>::from_data(TensorData::new(vec![1.0f32, 2.0, 4.0], [1, 1, 3]), &dev);
    let y = values(upsample2(x));
    for (a, b) in y.iter().zip([1.0, 1.25, 1.75, 2.5, 3.5, 4.0]) {
        assert!((a - b).abs() < 1e-6, "{y:?}");
    }
}

/// Tensor FK of the per-edge representation equals ug-motion's FK of the same motion.
#[test]
fn tensor_fk_matches_motion_fk() {
    let dev = Device::flex();
    let s = spec("zeggs");
    let skeleton = s.skeleton().unwrap();
    let frames = 8;
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let rotations: Vec<_> = (0..frames * skeleton.len())
        .map(|_| {
            use rand::RngExt;
            let a = [rng.random_range(-60.0..60.0), rng.random_range(-60.0..60.0), rng.random_range(-60.0..60.0)];
            ug_motion::rotation::euler_to_quat(ug_motion::RotationOrder::Zyx, a)
        })
        .collect();
    let root = (0..frames).map(|f| ug_motion::Vec3::new(f as f64, 90.0, -2.0 * f as f64)).collect();
    let mut tracks = vec![None; skeleton.len()];
    tracks[0] = Some(root);
    let m = Motion::new(
        skeleton.clone(),
        vec![ug_motion::RotationOrder::Zyx; skeleton.len()],
        1.0 / 30.0,
        rotations,
        tracks,
    )
    .unwrap();
    // (frames, channels) → (1, channels, frames)
    let rows: Vec<f32> = ug_data::representation::edge_frames(&m);
    let c = s.channels();
    let x = Tensor::<2>::from_data(TensorData::new(rows, [frames, c]), &dev).transpose().unsqueeze_dim::<3>(0);
    let fk_t = TensorFk::new(&s.parents, &s.offsets);
    let (fast, slow) = (fk_t.forward(x.clone()), fk_t.forward_reference(x.clone()));
    for (a, b) in
        [(fast.local, slow.local), (fast.global, slow.global.clone()), (fast.root_relative, slow.root_relative)]
    {
        let (a, b) = (a.into_data().try_to_vec::<f32>().unwrap(), b.into_data().try_to_vec::<f32>().unwrap());
        assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-3), "level-by-level FK differs from the reference");
    }
    let out = fk_t.forward(x);
    let global = out.global.into_data().try_to_vec::<f32>().unwrap();
    let fk = m.fk();
    for f in 0..frames {
        for j in 0..skeleton.len() {
            let p = fk.position(f, j);
            let q = &global[(f * skeleton.len() + j) * 3..][..3];
            for (a, b) in [p.x, p.y, p.z].iter().zip(q) {
                assert!((a - f64::from(*b)).abs() < 1e-4 * a.abs().max(1.0), "frame {f} joint {j}: {p:?} vs {q:?}");
            }
        }
    }
    // Local slot j is joint j minus its parent; root-relative slots exclude the root position.
    let local = out.local.into_data().try_to_vec::<f32>().unwrap();
    let rel = out.root_relative.into_data().try_to_vec::<f32>().unwrap();
    let (j, parent) = (3, 2);
    let d = fk.position(0, j) - fk.position(0, parent);
    assert!((f64::from(local[j * 3]) - d.x).abs() < 1e-4);
    let r = fk.position(0, j) - fk.position(0, 0);
    assert!((f64::from(rel[j * 3 + 1]) - r.y).abs() < 1e-3);
}
