//! CPU kernels of the inference engine: row-major matrix products on the `gemm` crate (the GEMM
//! burn-flex runs, with AVX-512 kernels chosen at run time), and the element-wise pieces of a
//! transformer (layer norm, exact GELU, softmax, rotary embedding) on plain slices, written so
//! the compiler vectorises them.
//!
//! `gemm` exposes raw pointers only; [`matmul`] is its one safe entry point, checking every
//! slice length against the shapes before the call. The element-wise loops run inside
//! `simd!`, which compiles them for the widest vector extension this CPU has (AVX-512,
//! AVX2+FMA, or the baseline) and picks one at run time.

use gemm::Parallelism;

/// Runs `body` compiled for the CPU's widest vector extension (`pulp`'s run-time dispatch):
/// `body` is inlined into a function built with that extension's target features, so the
/// loops in it (and in the `#[inline(always)]` helpers it calls) are vectorised for it.
macro_rules! simd {
    ($name:ident { $($field:ident: $ty:ty),* $(,)? } -> $out:ty $body:block) => {{
        struct $name<'a> { $($field: $ty,)* _life: std::marker::PhantomData<&'a ()> }
        impl pulp::WithSimd for $name<'_> {
            type Output = $out;
            #[inline(always)]
            fn with_simd<S: pulp::Simd>(self, _: S) -> $out {
                let $name { $($field,)* .. } = self;
                $body
            }
        }
        pulp::Arch::new().dispatch($name { $($field,)* _life: std::marker::PhantomData })
    }};
}

/// Below this many multiply–adds a product runs on the calling thread.
const PARALLEL_MACS: usize = 1 << 18;

/// `out (m×n) ← [out +] a (m×k) · b (k×n)`, all row-major. With `accumulate` the product is
/// added to what `out` holds (e.g. a bias broadcast into it beforehand).
///
/// # Panics
/// When a slice is shorter than its shape says.
pub fn matmul(out: &mut [f32], a: &[f32], b: &[f32], m: usize, k: usize, n: usize, accumulate: bool) {
    matmul_strided(out, n, a, k, b, m, k, n, accumulate, true);
}

/// [`matmul`] on the calling thread.
pub fn matmul_serial(out: &mut [f32], a: &[f32], b: &[f32], m: usize, k: usize, n: usize, accumulate: bool) {
    matmul_strided(out, n, a, k, b, m, k, n, accumulate, false);
}

/// `out ← [out +] a · b` with `a`'s rows `lda` apart and `out`'s rows `ldo` apart (both at least
/// the row's width; `a`'s rows may overlap, as the sliding windows of a strided convolution do),
/// `b` `(k × n)` contiguous. With `parallel`, on all threads when the product is large.
///
/// # Panics
/// When a slice is shorter than its shape and strides say, or a stride is below its width.
#[allow(clippy::too_many_arguments)]
pub fn matmul_strided(
    out: &mut [f32],
    ldo: usize,
    a: &[f32],
    lda: usize,
    b: &[f32],
    m: usize,
    k: usize,
    n: usize,
    accumulate: bool,
    parallel: bool,
) {
    if m == 0 || n == 0 {
        return;
    }
    assert!(
        ldo >= n && out.len() >= (m - 1) * ldo + n && a.len() >= (m - 1) * lda + k && b.len() >= k * n,
        "matmul: slices shorter than {m}×{k}·{k}×{n} with row strides {lda} and {ldo}"
    );
    if k == 0 {
        if !accumulate {
            out.chunks_mut(ldo).take(m).for_each(|r| r[..n].fill(0.0));
        }
        return;
    }
    let threads = rayon::current_num_threads();
    let parallelism = if parallel && m * n * k >= PARALLEL_MACS && threads > 1 {
        Parallelism::Rayon(threads)
    } else {
        Parallelism::None
    };
    // SAFETY: the bounds above cover every element addressed (rows of `out` `ldo` apart, of `a`
    // `lda` apart, unit column strides); `out` is borrowed mutably, so it aliases neither
    // operand, and its rows do not overlap (ldo ≥ n).
    #[allow(unsafe_code)]
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            out.as_mut_ptr(),
            1,
            ldo as isize,
            accumulate,
            a.as_ptr(),
            1,
            lda as isize,
            b.as_ptr(),
            1,
            n as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            parallelism,
        );
    }
}

/// A dense layer `y = x·W + b` with `W` stored `(input, output)` row-major, as burn stores it.
#[derive(Clone, Debug)]
pub struct Dense {
    /// `(input, output)` row-major.
    pub weight: Vec<f32>,
    /// `(output)`, zeros when the layer has none.
    pub bias: Vec<f32>,
    /// Input width.
    pub input: usize,
    /// Output width.
    pub output: usize,
}

impl Dense {
    /// `rows × input` → a new `rows × output`.
    pub fn forward(&self, x: &[f32], rows: usize) -> Vec<f32> {
        self.forward_on(x, rows, true)
    }

    /// [`Dense::forward`], on all threads when `parallel` and the product is large, else on the
    /// calling thread.
    pub fn forward_on(&self, x: &[f32], rows: usize, parallel: bool) -> Vec<f32> {
        let o = self.output;
        let mut out = self.bias.repeat(rows);
        matmul_strided(&mut out, o, x, self.input, &self.weight, rows, self.input, o, true, parallel);
        out
    }
}

/// Runs `f` on whole `width`-wide rows of `x`, in parallel blocks of 64 rows when there are more.
pub fn rows_par(x: &mut [f32], width: usize, f: impl Fn(&mut [f32]) + Sync + Send) {
    rows_on(x, width, f, true);
}

/// [`rows_par`] when `parallel`, else `f(x)` on the calling thread.
pub fn rows_on(x: &mut [f32], width: usize, f: impl Fn(&mut [f32]) + Sync + Send, parallel: bool) {
    use rayon::prelude::*;
    const ROWS: usize = 64;
    if !parallel || x.len() <= ROWS * width {
        f(x);
    } else {
        x.par_chunks_mut(ROWS * width).for_each(f);
    }
}

/// eˣ for x ≤ 88 to about one unit in the last place (Cephes' single-precision range reduction
/// and polynomial), branch-free so that loops over it vectorise; 0 below −87.
#[inline(always)]
pub fn exp(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const ROUND: f32 = 12_582_912.0; // 1.5·2²³: adding and subtracting it rounds to an integer.
    let below = x < -87.0;
    let x = x.clamp(-87.0, 88.0);
    let n = (x * LOG2E + ROUND) - ROUND;
    let r = x - n * 0.693_359_4 - n * -2.121_944_4e-4;
    let mut p = 1.987_569_1e-4_f32;
    p = p * r + 1.398_199_9e-3;
    p = p * r + 8.333_452e-3;
    p = p * r + 4.166_579_6e-2;
    p = p * r + 1.666_666_5e-1;
    p = p * r + 5e-1;
    let y = p * r * r + r + 1.0;
    let scale = f32::from_bits(((n as i32 + 127) << 23) as u32);
    if below { 0.0 } else { y * scale }
}

/// erf(x) in single precision: an odd/even rational function on (−3.92, 3.92) (±1 beyond, where
/// erf rounds to ±1), within a few units in the last place.
#[inline(always)]
pub fn erf(x: f32) -> f32 {
    let x = x.clamp(-4.0, 4.0);
    let x2 = x * x;
    let mut p = x2 * -2.726_142_3e-10 + 2.770_681_4e-8;
    p = x2 * p - 2.101_024e-6;
    p = x2 * p - 5.692_506_4e-5;
    p = x2 * p - 7.349_906_3e-4;
    p = x2 * p - 2.954_6e-3;
    p = x2 * p - 1.609_603_3e-2;
    let mut q = x2 * -1.456_607_2e-5 - 2.133_740_6e-4;
    q = x2 * q - 1.682_827e-3;
    q = x2 * q - 7.373_329e-3;
    q = x2 * q - 1.426_474e-2;
    // Beyond ±3.92, erf rounds to ±1 in single precision; the rational function is a few units
    // in the last place short of it, which GELU would scale by x.
    if x.abs() >= 3.92 { 1.0f32.copysign(x) } else { x * p / q }
}

/// Exact (erf) GELU in place: x·½(1 + erf(x/√2)).
pub fn gelu(x: &mut [f32]) {
    simd!(Gelu { x: &'a mut [f32] } -> () {
        for v in x {
            *v = *v * 0.5 * (1.0 + erf(*v * std::f32::consts::FRAC_1_SQRT_2));
        }
    })
}

/// GELU and its derivative at every `x`: `y = x·Φ(x)` and `d = Φ(x) + x·φ(x)`, with Φ and φ the
/// standard normal distribution and density.
///
/// # Panics
/// When `y` or `d` is shorter than `x`.
pub fn gelu_and_derivative(x: &[f32], y: &mut [f32], d: &mut [f32]) {
    assert!(y.len() >= x.len() && d.len() >= x.len(), "gelu_and_derivative: output shorter than input");
    simd!(GeluDerivative { x: &'a [f32], y: &'a mut [f32], d: &'a mut [f32] } -> () {
        for ((v, y), d) in x.iter().zip(y.iter_mut()).zip(d.iter_mut()) {
            let cdf = 0.5 * (1.0 + erf(*v * std::f32::consts::FRAC_1_SQRT_2));
            let pdf = 0.398_942_3 * exp(-0.5 * *v * *v);
            *y = *v * cdf;
            *d = cdf + *v * pdf;
        }
    })
}

/// SiLU in place: x·σ(x).
pub fn silu(x: &mut [f32]) {
    simd!(Silu { x: &'a mut [f32] } -> () {
        for v in x {
            *v /= 1.0 + exp(-*v);
        }
    })
}

/// Layer norm of every `width`-wide row in place (biased variance, as burn and PyTorch).
pub fn layer_norm(x: &mut [f32], width: usize, gamma: &[f32], beta: &[f32], eps: f32) {
    simd!(LayerNorm { x: &'a mut [f32], width: usize, gamma: &'a [f32], beta: &'a [f32], eps: f32 } -> () {
        for row in x.chunks_exact_mut(width) {
            let mean = sum(row) / width as f32;
            let mut sq = [0.0f32; 16];
            let chunks = row.chunks_exact(16);
            let tail: f32 = chunks.remainder().iter().map(|v| (v - mean) * (v - mean)).sum();
            for c in chunks {
                for l in 0..16 {
                    sq[l] += (c[l] - mean) * (c[l] - mean);
                }
            }
            let var = (sq.iter().sum::<f32>() + tail) / width as f32;
            let inv = 1.0 / (var + eps).sqrt();
            for ((v, g), b) in row.iter_mut().zip(gamma).zip(beta) {
                *v = (*v - mean) * inv * g + b;
            }
        }
    })
}

/// A sum in sixteen independent lanes (so that it vectorises without reassociation).
#[inline(always)]
pub fn sum(x: &[f32]) -> f32 {
    let mut acc = [0.0f32; 16];
    let chunks = x.chunks_exact(16);
    let tail: f32 = chunks.remainder().iter().sum();
    for c in chunks {
        for l in 0..16 {
            acc[l] += c[l];
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// Softmax of a row in place.
#[inline(always)]
pub fn softmax(row: &mut [f32]) {
    let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    for v in row.iter_mut() {
        *v = exp(*v - max);
    }
    let inv = 1.0 / sum(row);
    for v in row {
        *v *= inv;
    }
}

/// Softmax of every row of a `(t, t)` score matrix in place; with `window` only the keys a
/// query may see under the local mask (j ≤ i, ⌊j/window⌋ ∈ {⌊i/window⌋ − 1, ⌊i/window⌋}) take
/// part, and the others become 0.
pub fn softmax_rows(s: &mut [f32], t: usize, window: Option<usize>) {
    simd!(SoftmaxRows { s: &'a mut [f32], t: usize, window: Option<usize> } -> () {
        for (i, row) in s.chunks_exact_mut(t).enumerate() {
            let (lo, hi) = match window {
                Some(lw) => ((i / lw).saturating_sub(1) * lw, i + 1),
                None => (0, t),
            };
            row[..lo].fill(0.0);
            row[hi..].fill(0.0);
            softmax(&mut row[lo..hi]);
        }
    })
}

/// Rotary embedding of one head's vector at one position: x·cos + rot_half(x)·sin with
/// rot_half([x1; x2]) = [−x2; x1]; `cos` and `sin` are that position's rows of the tables.
#[inline(always)]
pub fn rope_into(out: &mut [f32], x: &[f32], cos: &[f32], sin: &[f32]) {
    let half = x.len() / 2;
    let (x1, x2) = x.split_at(half);
    let (o1, o2) = out[..2 * half].split_at_mut(half);
    let (c1, c2) = cos[..2 * half].split_at(half);
    let (s1, s2) = sin[..2 * half].split_at(half);
    for k in 0..half {
        o1[k] = x1[k] * c1[k] - x2[k] * s1[k];
        o2[k] = x2[k] * c2[k] + x1[k] * s2[k];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matmul_matches_the_triple_loop() {
        for (m, k, n) in [(1, 1, 1), (3, 5, 7), (37, 256, 77), (80, 130, 260)] {
            let a: Vec<f32> = (0..m * k).map(|i| ((i * 7 % 13) as f32 - 6.0) * 0.1).collect();
            let b: Vec<f32> = (0..k * n).map(|i| ((i * 5 % 11) as f32 - 5.0) * 0.1).collect();
            let mut out = vec![1.0; m * n];
            matmul(&mut out, &a, &b, m, k, n, true);
            for i in 0..m {
                for j in 0..n {
                    let want = 1.0 + (0..k).map(|p| f64::from(a[i * k + p]) * f64::from(b[p * n + j])).sum::<f64>();
                    assert!(
                        (f64::from(out[i * n + j]) - want).abs() < 1e-4 * (1.0 + want.abs()),
                        "{m}×{k}×{n} at {i},{j}"
                    );
                }
            }
            matmul(&mut out, &a, &b, m, k, n, false);
            let want0 = (0..k).map(|p| f64::from(a[p]) * f64::from(b[p * n])).sum::<f64>();
            assert!((f64::from(out[0]) - want0).abs() < 1e-4);
        }
    }

    #[test]
    fn strided_matmul_matches_the_triple_loop() {
        // Overlapping rows of `a` (a stride-2 window of width 5) into every third row of `out`.
        let (m, k, n, lda, ldo) = (9, 5, 4, 2, 7);
        let a: Vec<f32> = (0..(m - 1) * lda + k).map(|i| ((i * 7 % 13) as f32 - 6.0) * 0.1).collect();
        let b: Vec<f32> = (0..k * n).map(|i| ((i * 5 % 11) as f32 - 5.0) * 0.1).collect();
        let mut out = vec![0.5; (m - 1) * ldo + n];
        matmul_strided(&mut out, ldo, &a, lda, &b, m, k, n, true, true);
        for i in 0..m {
            for j in 0..ldo.min(out.len() - i * ldo) {
                let got = out[i * ldo + j];
                let want = if j < n { 0.5 + (0..k).map(|p| a[i * lda + p] * b[p * n + j]).sum::<f32>() } else { 0.5 };
                assert!((got - want).abs() < 1e-5, "row {i} column {j}: {got} vs {want}");
            }
        }
    }

    #[test]
    fn exp_is_within_two_ulp_of_libm() {
        let mut worst = 0.0f64;
        for i in -86_900..88_000 {
            let x = i as f32 * 1e-3;
            let (got, want) = (f64::from(exp(x)), f64::from(x).exp());
            worst = worst.max((got - want).abs() / want);
        }
        assert!(worst < 3e-7, "relative error {worst}");
        assert_eq!(exp(-1e9), 0.0);
        assert_eq!(exp(0.0), 1.0);
    }

    #[test]
    fn erf_is_within_1e6_of_libm() {
        let mut worst = 0.0f64;
        for i in -6_000..6_000 {
            let x = i as f32 * 1e-3;
            worst = worst.max((f64::from(erf(x)) - erf64(f64::from(x))).abs());
        }
        assert!(worst < 1e-6, "absolute error {worst}");
    }

    /// erf by its Taylor series (|x| < 3) and continued fraction beyond, in f64: an independent
    /// reference for the rational approximation.
    fn erf64(x: f64) -> f64 {
        if x.abs() < 3.0 {
            let (mut term, mut sum, x2) = (x, x, x * x);
            for n in 1..200 {
                term *= -x2 / n as f64;
                sum += term / (2 * n + 1) as f64;
            }
            sum * 2.0 / std::f64::consts::PI.sqrt()
        } else {
            // erfc(x) = exp(−x²)/√π · 1/(x + 1/2/(x + 1/(x + 3/2/(x + …)))).
            let a = x.abs();
            let mut f = a;
            for n in (1..60).rev() {
                f = a + (n as f64 / 2.0) / f;
            }
            let erfc = (-a * a).exp() / std::f64::consts::PI.sqrt() / f;
            (1.0 - erfc).copysign(x)
        }
    }

    #[test]
    fn layer_norm_and_softmax() {
        let mut x = vec![1.0, 2.0, 3.0, 4.0];
        layer_norm(&mut x, 4, &[1.0; 4], &[0.5; 4], 0.0);
        let s = (1.25f32).sqrt();
        assert!(x.iter().zip([-1.5 / s, -0.5 / s, 0.5 / s, 1.5 / s]).all(|(a, b)| (a - 0.5 - b).abs() < 1e-6));
        let mut r = vec![0.0, (2.0f32).ln(), 0.0];
        softmax(&mut r);
        assert!((r[1] - 0.5).abs() < 1e-6 && (r[0] - 0.25).abs() < 1e-6);
    }
}
