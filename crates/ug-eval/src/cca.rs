//! Canonical correlation analysis with one component (SPEC §9.2).
//!
//! Each sequence is flattened to `(T, J·3)`; a pair is truncated to its common length. The score
//! is the correlation of the first pair of canonical variates, computed in closed form as the
//! largest singular value of `R_xx^{−1/2} R_xy R_yy^{−1/2}` on standardised data (correlation
//! matrices), with a pseudo-inverse square root: eigenvalues below `1e-10 ×` the largest are
//! treated as zero, so duplicated joints (the virtual joints of the output layout) do no harm.
//! Dimensions with a standard deviation ≤ 1e-8 are dropped on each side first.
//!
//! Pairs are summarised by their [`Moments`] (count, means, centred cross-products), which merge
//! exactly; global CCA over many pairs and its bootstrap only add moments.

use nalgebra::{DMatrix, DVector, SymmetricEigen};

use crate::{MeanStd, Positions};

/// Count, means and centred second moments of paired rows `(x, y)`.
#[derive(Clone, Debug)]
pub struct Moments {
    /// Rows.
    pub n: f64,
    /// Mean of x.
    pub mean_x: DVector<f64>,
    /// Mean of y.
    pub mean_y: DVector<f64>,
    /// Σ (x − x̄)(x − x̄)ᵀ.
    pub sxx: DMatrix<f64>,
    /// Σ (y − ȳ)(y − ȳ)ᵀ.
    pub syy: DMatrix<f64>,
    /// Σ (x − x̄)(y − ȳ)ᵀ.
    pub sxy: DMatrix<f64>,
}

impl Moments {
    /// Moments of `rows` paired rows, `x` row-major `rows × dx`, `y` row-major `rows × dy`.
    pub fn of(x: &[f64], y: &[f64], rows: usize) -> Moments {
        let (dx, dy) = (x.len() / rows.max(1), y.len() / rows.max(1));
        let xm = DMatrix::from_row_slice(rows, dx, &x[..rows * dx]);
        let ym = DMatrix::from_row_slice(rows, dy, &y[..rows * dy]);
        let n = rows as f64;
        let mean_x: DVector<f64> = xm.row_mean().transpose();
        let mean_y: DVector<f64> = ym.row_mean().transpose();
        let mut xc = xm;
        let mut yc = ym;
        for mut r in xc.row_iter_mut() {
            r -= mean_x.transpose();
        }
        for mut r in yc.row_iter_mut() {
            r -= mean_y.transpose();
        }
        Moments { n, sxx: xc.transpose() * &xc, syy: yc.transpose() * &yc, sxy: xc.transpose() * &yc, mean_x, mean_y }
    }

    /// Moments of a (prediction, ground truth) pair, truncated to the common length.
    pub fn of_pair(pred: &Positions, gt: &Positions) -> Moments {
        let t = pred.frames().min(gt.frames());
        Moments::of(&pred.data[..t * 3 * pred.joints()], &gt.data[..t * 3 * gt.joints()], t)
    }

    /// The moments of the union of several sets (Chan et al.'s pairwise combination).
    pub fn merge<'a>(parts: impl IntoIterator<Item = &'a Moments>) -> Option<Moments> {
        let mut acc: Option<Moments> = None;
        for m in parts {
            acc = Some(match acc {
                None => m.clone(),
                Some(a) => {
                    let n = a.n + m.n;
                    let dx = &m.mean_x - &a.mean_x;
                    let dy = &m.mean_y - &a.mean_y;
                    let f = a.n * m.n / n;
                    Moments {
                        sxx: &a.sxx + &m.sxx + &dx * dx.transpose() * f,
                        syy: &a.syy + &m.syy + &dy * dy.transpose() * f,
                        sxy: &a.sxy + &m.sxy + &dx * dy.transpose() * f,
                        mean_x: &a.mean_x + &dx * (m.n / n),
                        mean_y: &a.mean_y + &dy * (m.n / n),
                        n,
                    }
                }
            });
        }
        acc
    }

    /// The first canonical correlation of these moments (0 when either side is constant).
    pub fn score(&self) -> f64 {
        let denom = (self.n - 1.0).max(1.0);
        let keep = |s: &DMatrix<f64>| -> Vec<usize> {
            (0..s.nrows()).filter(|&i| (s[(i, i)] / denom).max(0.0).sqrt() > 1e-8).collect()
        };
        let (kx, ky) = (keep(&self.sxx), keep(&self.syy));
        if kx.is_empty() || ky.is_empty() {
            return 0.0;
        }
        let sub = |m: &DMatrix<f64>, rows: &[usize], cols: &[usize]| {
            DMatrix::from_fn(rows.len(), cols.len(), |r, c| m[(rows[r], cols[c])])
        };
        let (sxx, syy, sxy) = (sub(&self.sxx, &kx, &kx), sub(&self.syy, &ky, &ky), sub(&self.sxy, &kx, &ky));
        // Standardise: correlation matrices.
        let dx: Vec<f64> = (0..kx.len()).map(|i| 1.0 / sxx[(i, i)].sqrt()).collect();
        let dy: Vec<f64> = (0..ky.len()).map(|i| 1.0 / syy[(i, i)].sqrt()).collect();
        let rxx = DMatrix::from_fn(kx.len(), kx.len(), |r, c| sxx[(r, c)] * dx[r] * dx[c]);
        let ryy = DMatrix::from_fn(ky.len(), ky.len(), |r, c| syy[(r, c)] * dy[r] * dy[c]);
        let rxy = DMatrix::from_fn(kx.len(), ky.len(), |r, c| sxy[(r, c)] * dx[r] * dy[c]);
        let k = inverse_sqrt(rxx) * rxy * inverse_sqrt(ryy);
        let s = k.singular_values().iter().copied().fold(0.0, f64::max);
        s.min(1.0)
    }
}

/// The pseudo-inverse square root of a symmetric positive semi-definite matrix: eigenvalues
/// below 1e-10 × the largest become zero.
pub fn inverse_sqrt(m: DMatrix<f64>) -> DMatrix<f64> {
    let eig = SymmetricEigen::new(m);
    let top = eig.eigenvalues.iter().copied().fold(0.0, f64::max);
    let d = eig.eigenvalues.map(|l| if l > 1e-10 * top && l > 0.0 { 1.0 / l.sqrt() } else { 0.0 });
    &eig.eigenvectors * DMatrix::from_diagonal(&d) * eig.eigenvectors.transpose()
}

/// CCA of two row-major matrices with `rows` rows each.
pub fn cca(x: &[f64], y: &[f64], rows: usize) -> f64 {
    Moments::of(x, y, rows).score()
}

/// CCA of one (prediction, ground truth) pair, truncated to the common length.
pub fn pair_cca(pred: &Positions, gt: &Positions) -> f64 {
    Moments::of_pair(pred, gt).score()
}

/// Global CCA: one fit over the frames of all pairs.
pub fn global_cca(pairs: &[(&Positions, &Positions)]) -> f64 {
    let moments: Vec<Moments> = pairs.iter().map(|(p, g)| Moments::of_pair(p, g)).collect();
    Moments::merge(&moments).map_or(f64::NAN, |m| m.score())
}

/// CCA refitted on each pair: mean ± population standard deviation (Q55).
pub fn per_sequence_cca(pairs: &[(&Positions, &Positions)]) -> MeanStd {
    let scores: Vec<f64> = pairs.iter().map(|(p, g)| pair_cca(p, g)).collect();
    MeanStd::of(&scores)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn toy() -> (Vec<f64>, Vec<f64>) {
        let x = (0..200).flat_map(|t| {
            let t = t as f64;
            [(0.1 * t).sin(), (0.13 * t).cos(), (0.07 * t + 1.0).sin()]
        });
        let y = (0..200).flat_map(|t| {
            let t = t as f64;
            [(0.1 * t + 0.3).sin(), (0.2 * t).cos(), (0.05 * t).sin()]
        });
        (x.collect(), y.collect())
    }

    #[test]
    fn spec_t12_toy() {
        let (x, y) = toy();
        assert!((cca(&x, &y, 200) - 0.956461020).abs() < 1e-8, "{}", cca(&x, &y, 200));
    }

    #[test]
    fn identical_inputs_give_one_and_duplicated_columns_are_harmless() {
        let (x, _) = toy();
        assert!((cca(&x, &x, 200) - 1.0).abs() < 1e-9);
        // Duplicate every column and add a constant one.
        let d: Vec<f64> = x.chunks(3).flat_map(|r| [r[0], r[1], r[2], r[0], r[2], 5.0]).collect();
        assert!((cca(&d, &x, 200) - 1.0).abs() < 1e-9);
        assert_eq!(cca(&vec![1.0; 200], &x, 200), 0.0);
    }

    #[test]
    fn merged_moments_equal_moments_of_the_union() {
        let (x, y) = toy();
        let a = Moments::of(&x[..300], &y[..300], 100);
        let b = Moments::of(&x[300..], &y[300..], 100);
        let merged = Moments::merge([&a, &b]).unwrap();
        let whole = Moments::of(&x, &y, 200);
        assert!((&merged.sxy - &whole.sxy).abs().max() < 1e-9);
        assert!((&merged.sxx - &whole.sxx).abs().max() < 1e-9);
        assert!((merged.score() - whole.score()).abs() < 1e-12);
    }
}
