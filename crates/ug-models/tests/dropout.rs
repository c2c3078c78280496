//! The bulk-drawn dropout against burn's own (the slow reference path): the same switches, the
//! same kept values, the keep rate, gradients, seeding, and masks independent of the thread count.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use burn::module::Module;
use burn::nn::DropoutConfig;
use burn::tensor::{Device, Distribution, Tensor};
use ug_models::dropout::{Dropout, dropout_mask};

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

#[test]
fn masks_keep_at_the_rate_asked_and_do_not_depend_on_the_threads() {
    let n = 1_000_003;
    for keep in [0.9, 0.5, 0.25] {
        let mask = dropout_mask(n, keep, 17);
        let scale = (1.0 / keep) as f32;
        assert!(mask.iter().all(|&m| m == 0.0 || m == scale));
        let kept = mask.iter().filter(|&&m| m != 0.0).count() as f64;
        let sd = (n as f64 * keep * (1.0 - keep)).sqrt();
        assert!((kept - n as f64 * keep).abs() < 5.0 * sd, "keep {keep}: {kept} of {n}");
        // Neighbours are independent: kept-after-kept at the rate keep².
        let pairs = mask.windows(2).filter(|w| w[0] != 0.0 && w[1] != 0.0).count() as f64;
        let sd2 = (n as f64 * keep * keep * (1.0 - keep * keep)).sqrt();
        assert!((pairs - n as f64 * keep * keep).abs() < 6.0 * sd2, "keep {keep}: {pairs} kept pairs");
    }
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap().install(|| dropout_mask(300_000, 0.9, 5));
    let three =
        rayon::ThreadPoolBuilder::new().num_threads(3).build().unwrap().install(|| dropout_mask(300_000, 0.9, 5));
    assert_eq!(one, three);
    assert_ne!(dropout_mask(300_000, 0.9, 5), dropout_mask(300_000, 0.9, 6));
    // Every block is its own stream: no two blocks of one mask repeat each other.
    let m = dropout_mask(4 << 16, 0.5, 9);
    let blocks: Vec<&[f32]> = m.chunks(1 << 16).collect();
    for i in 0..blocks.len() {
        for j in i + 1..blocks.len() {
            assert_ne!(blocks[i], blocks[j]);
        }
    }
}

#[test]
fn dropout_matches_burns_where_it_keeps_and_is_off_where_burns_is() {
    let device = Device::flex().autodiff();
    let p = 0.1;
    let x = Tensor::<3>::random([8, 37, 256], Distribution::Normal(0.0, 1.0), &device);
    let ours = Dropout::new(p);
    let burns = DropoutConfig::new(p).init();
    device.seed(3);
    let y = values(ours.forward(x.clone()));
    let scaled = values(x.clone() * (1.0 / (1.0 - p)));
    let base = values(burns.forward(x.clone()));
    let (mut kept, mut kept_burn) = (0usize, 0usize);
    for i in 0..y.len() {
        assert!(y[i] == 0.0 || y[i] == scaled[i], "element {i}: {} vs {}", y[i], scaled[i]);
        kept += usize::from(y[i] != 0.0);
        kept_burn += usize::from(base[i] != 0.0);
        // burn's kept values are the same products.
        assert!(base[i] == 0.0 || base[i] == scaled[i]);
    }
    let n = y.len() as f64;
    let sd = (n * 0.9 * 0.1).sqrt();
    assert!((kept as f64 - 0.9 * n).abs() < 5.0 * sd && (kept_burn as f64 - 0.9 * n).abs() < 5.0 * sd);
    // The device's seed fixes the mask.
    device.seed(3);
    assert_eq!(values(ours.forward(x.clone())), y);
    device.seed(4);
    assert_ne!(values(ours.forward(x.clone())), y);
    // Off: inference device, probability 0, a frozen layer.
    let plain = Tensor::<3>::random([2, 5, 7], Distribution::Normal(0.0, 1.0), &Device::flex());
    assert_eq!(values(ours.forward(plain.clone())), values(plain.clone()));
    let z = x.clone();
    assert_eq!(values(Dropout::new(0.0).forward(z.clone())), values(z.clone()));
    assert_eq!(values(Dropout::new(p).freeze().forward(z.clone())), values(z));
}

#[test]
fn the_gradient_is_the_mask() {
    let device = Device::flex().autodiff();
    let x = Tensor::<2>::random([64, 300], Distribution::Normal(0.0, 1.0), &device).require_grad();
    device.seed(11);
    let y = Dropout::new(0.25).forward(x.clone());
    let (yv, xv) = (values(y.clone()), values(x.clone()));
    let grads = y.sum().backward();
    let g = values(x.grad(&grads).unwrap());
    for i in 0..g.len() {
        let expect = if yv[i] == 0.0 && xv[i] != 0.0 { 0.0 } else { (1.0 / 0.75) as f32 };
        assert_eq!(g[i], expect, "element {i}");
    }
}
