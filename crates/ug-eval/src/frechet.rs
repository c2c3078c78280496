//! The Fréchet distance between two Gaussians fitted to feature sets (the "F" of FGD, SPEC §9.3):
//!
//! FD = ‖μ_g − μ_r‖² + Tr(Σ_g + Σ_r − 2(Σ_g Σ_r)^{1/2}), with unbiased covariances.
//!
//! The trace of the square root is computed as Σ √λ over the eigenvalues λ of the symmetric
//! matrix Σ_g^{1/2} Σ_r Σ_g^{1/2}, which has the same eigenvalues as Σ_g Σ_r; both square roots
//! come from nalgebra's symmetric eigendecomposition. Eigenvalues that rounding makes slightly
//! negative count as zero (the "negligible imaginary part" of a general matrix square root). If
//! the result is not finite, 1e-6·I is added to both covariances, as in the reference. A result
//! that rounding makes negative is reported as 0.

use nalgebra::{DMatrix, DVector, SymmetricEigen};

/// Mean and unbiased covariance (divide by n − 1) of feature rows.
#[derive(Clone, Debug)]
pub struct Gaussian {
    /// Mean.
    pub mean: DVector<f64>,
    /// Covariance.
    pub cov: DMatrix<f64>,
}

impl Gaussian {
    /// Fits rows of equal length (at least two rows for a covariance; with one row it is zero).
    pub fn fit(rows: &[Vec<f64>]) -> Gaussian {
        let d = rows.first().map_or(0, Vec::len);
        let n = rows.len();
        let m = DMatrix::from_fn(n, d, |r, c| rows[r][c]);
        let mean: DVector<f64> = m.row_mean().transpose();
        let mut centred = m;
        for mut r in centred.row_iter_mut() {
            r -= mean.transpose();
        }
        let cov = centred.transpose() * &centred / (n.saturating_sub(1).max(1)) as f64;
        Gaussian { mean, cov }
    }
}

fn sqrt_psd(m: &DMatrix<f64>) -> DMatrix<f64> {
    let eig = SymmetricEigen::new(m.clone());
    let d = eig.eigenvalues.map(|l| l.max(0.0).sqrt());
    &eig.eigenvectors * DMatrix::from_diagonal(&d) * eig.eigenvectors.transpose()
}

/// Tr((Σ1 Σ2)^{1/2}) for symmetric positive semi-definite Σ1, Σ2.
pub fn trace_sqrt_product(s1: &DMatrix<f64>, s2: &DMatrix<f64>) -> f64 {
    let r = sqrt_psd(s1);
    let inner = &r * s2 * &r;
    let sym = (&inner + inner.transpose()) * 0.5;
    SymmetricEigen::new(sym).eigenvalues.iter().map(|l| l.max(0.0).sqrt()).sum()
}

/// The Fréchet distance between N(μ1, Σ1) and N(μ2, Σ2).
pub fn frechet_distance(a: &Gaussian, b: &Gaussian) -> f64 {
    let diff = (&a.mean - &b.mean).norm_squared();
    let mut t = trace_sqrt_product(&a.cov, &b.cov);
    if !t.is_finite() {
        let eps = DMatrix::identity(a.cov.nrows(), a.cov.ncols()) * 1e-6;
        t = trace_sqrt_product(&(&a.cov + &eps), &(&b.cov + &eps));
    }
    // Rounding can leave a tiny negative value for identical sets; the distance is ≥ 0.
    (diff + a.cov.trace() + b.cov.trace() - 2.0 * t).max(0.0)
}

/// The Fréchet distance between the Gaussians fitted to two feature sets.
pub fn frechet_of_features(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    frechet_distance(&Gaussian::fit(a), &Gaussian::fit(b))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn g(mean: &[f64], cov: &[f64]) -> Gaussian {
        let d = mean.len();
        Gaussian { mean: DVector::from_row_slice(mean), cov: DMatrix::from_row_slice(d, d, cov) }
    }

    #[test]
    fn spec_t12_values() {
        let eye = g(&[0.0, 0.0], &[1.0, 0.0, 0.0, 1.0]);
        assert!((frechet_distance(&eye, &g(&[1.0, 2.0], &[4.0, 0.0, 0.0, 9.0])) - 10.0).abs() < 1e-12);
        let fd = frechet_distance(&eye, &g(&[0.0, 0.0], &[2.0, 0.5, 0.5, 1.0]));
        assert!((fd - 0.24784204).abs() < 1e-8, "{fd}");
    }

    #[test]
    fn identical_sets_give_zero_and_the_distance_is_symmetric() {
        // Full-rank pseudo-random rows (a linear congruential sequence).
        let mut state = 12345u64;
        let mut next = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let rows: Vec<Vec<f64>> = (0..50).map(|_| (0..4).map(|_| next()).collect()).collect();
        assert!(frechet_of_features(&rows, &rows).abs() < 1e-9, "{}", frechet_of_features(&rows, &rows));
        let other: Vec<Vec<f64>> = rows.iter().map(|r| r.iter().map(|v| 2.0 * v + 0.5).collect()).collect();
        let (ab, ba) = (frechet_of_features(&rows, &other), frechet_of_features(&other, &rows));
        assert!(ab > 0.1 && (ab - ba).abs() < 1e-9 * ab);
    }
}
