//! The vectorised GELU against burn's (libm `erff` and `expf`, element by element: the slow
//! reference path): values and gradients on flex with and without autodiff, across several
//! parallel chunks, with large and tiny inputs; and the kernel against an f64 formula.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use burn::tensor::activation;
use burn::tensor::{Device, Distribution, Tensor, TensorData};
use ug_models::gelu::gelu;
use ug_models::kernels;

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

/// Inputs of every size class: N(0, 3²) draws, then exact zeros, large and tiny magnitudes.
fn input(device: &Device) -> Tensor<3> {
    let shape = [3, 41, 1000];
    let mut v = values(Tensor::<3>::random(shape, Distribution::Normal(0.0, 3.0), &Device::flex()));
    for (i, x) in [0.0, -0.0, 12.0, -12.0, 40.0, -40.0, 1e-30, -1e-30, 5.5, -5.5].iter().enumerate() {
        v[i * 997] = *x;
    }
    Tensor::from_data(TensorData::new(v, shape), device)
}

fn close(a: &[f32], b: &[f32], tol: f32, what: &str) {
    assert_eq!(a.len(), b.len());
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!((x - y).abs() <= tol * (1.0 + y.abs()), "{what}, element {i}: {x} vs {y}");
    }
}

#[test]
fn gelu_matches_burns_in_value_without_autodiff() {
    let x = input(&Device::flex());
    close(&values(gelu(x.clone())), &values(activation::gelu(x)), 2e-6, "value");
}

#[test]
fn gelu_matches_burns_in_value_and_gradient_under_autodiff() {
    let device = Device::flex().autodiff();
    let x = input(&device).require_grad();
    let w = Tensor::<3>::random(x.shape(), Distribution::Normal(0.0, 1.0), &device);
    let ours = gelu(x.clone());
    let theirs = activation::gelu(x.clone());
    close(&values(ours.clone()), &values(theirs.clone()), 2e-6, "value");
    let g_ours = values(x.grad(&(ours * w.clone()).sum().backward()).unwrap());
    let g_theirs = values(x.grad(&(theirs * w).sum().backward()).unwrap());
    close(&g_ours, &g_theirs, 1e-5, "gradient");
    // The gradient is not the constant one of x·Φ(x) alone: at x = 1, Φ(1) + φ(1) ≈ 1.083316.
    let one = Tensor::<1>::from_data(TensorData::new(vec![1.0f32], [1]), &device).require_grad();
    let g = values(one.grad(&gelu(one.clone()).sum().backward()).unwrap());
    assert!((g[0] - 1.083_316).abs() < 1e-5, "{}", g[0]);
}

#[test]
fn the_kernel_matches_an_f64_formula() {
    let x: Vec<f32> = (-9_000..9_000).map(|i| i as f32 * 1e-3).collect();
    let (mut y, mut d) = (vec![0f32; x.len()], vec![0f32; x.len()]);
    kernels::gelu_and_derivative(&x, &mut y, &mut d);
    for ((&x, &y), &d) in x.iter().zip(&y).zip(&d) {
        let v = f64::from(x);
        let cdf = 0.5 * (1.0 + erf64(v / std::f64::consts::SQRT_2));
        let pdf = (-0.5 * v * v).exp() / (2.0 * std::f64::consts::PI).sqrt();
        assert!((f64::from(y) - v * cdf).abs() < 2e-6 * (1.0 + v.abs()), "{x}: {y}");
        assert!((f64::from(d) - (cdf + v * pdf)).abs() < 2e-6, "{x}: {d}");
    }
}

/// erf in f64 by its Maclaurin series (|x| ≤ 3) and continued fraction beyond.
fn erf64(x: f64) -> f64 {
    let a = x.abs();
    let r = if a <= 3.0 {
        let (mut term, mut sum, mut n) = (a, a, 0.0);
        while term.abs() > 1e-17 * sum.abs() {
            n += 1.0;
            term *= -a * a / n;
            sum += term / (2.0 * n + 1.0);
        }
        sum * 2.0 / std::f64::consts::PI.sqrt()
    } else {
        // erfc(a) = exp(−a²)/√π · 1/(a + 1/2/(a + 1/(a + 3/2/(a + …)))).
        let mut f = a;
        for k in (1..60).rev() {
            f = a + (k as f64 / 2.0) / f;
        }
        1.0 - (-a * a).exp() / std::f64::consts::PI.sqrt() / f
    };
    r.copysign(x)
}
