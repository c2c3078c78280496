//! Exact (erf) GELU for the networks' training and burn forward passes.
//!
//! burn-flex evaluates GELU and its derivative element by element with libm's scalar `erff` and
//! `expf`. On the flex device this module computes both in one vectorised pass
//! ([`kernels::gelu_and_derivative`]) and hands autodiff the derivative as a constant factor:
//! `y = GELU(x) + (x − detach(x)) ⊙ GELU′(x)`, whose value is `GELU(x)` exactly (the bracket is
//! zero) and whose gradient with respect to `x` is `GELU′(x)`. Other devices keep burn's GELU.

use burn::tensor::activation;
use burn::tensor::{DType, Device, Tensor, TensorData};
use rayon::prelude::*;

use crate::kernels;

/// Elements per parallel task.
const CHUNK: usize = 1 << 15;

/// `x·½(1 + erf(x/√2))`, element-wise; equal to burn's `gelu` in value and gradient (to the
/// kernels' single-precision error).
pub fn gelu<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    let device = x.device();
    if device.clone().without_autodiff() != Device::flex() || x.dtype() != DType::F32 {
        return activation::gelu(x);
    }
    let shape = x.shape();
    let tracked = device.is_autodiff();
    let input = x.clone().detach().into_data();
    let Ok(values) = input.as_slice::<f32>() else { return activation::gelu(x) };
    let n = values.len();
    let mut y = vec![0f32; n];
    if !tracked {
        y.par_chunks_mut(CHUNK).zip(values.par_chunks(CHUNK)).for_each(|(y, v)| {
            y.copy_from_slice(v);
            kernels::gelu(y);
        });
        return Tensor::from_data(TensorData::new(y, shape), &device);
    }
    let mut d = vec![0f32; n];
    y.par_chunks_mut(CHUNK).zip(d.par_chunks_mut(CHUNK)).zip(values.par_chunks(CHUNK)).for_each(|((y, d), v)| {
        kernels::gelu_and_derivative(v, y, d);
    });
    let y = Tensor::<D>::from_data(TensorData::new(y, shape.clone()), &device);
    let d = Tensor::<D>::from_data(TensorData::new(d, shape), &device);
    y + (x.clone() - x.detach()) * d
}
