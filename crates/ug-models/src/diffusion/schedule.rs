//! The cosine noise schedule (T = 1000, s = 0.008, β clipped at 0.999) and the DDPM and DDIM
//! update rules (SPEC §5.5–5.6), independent of the network. Code index i is the paper's step
//! i + 1.

/// Diffusion steps.
pub const STEPS: usize = 1000;

/// Precomputed schedule quantities, in f64.
#[derive(Clone, Debug, PartialEq)]
pub struct CosineSchedule {
    /// β_i.
    pub betas: Vec<f64>,
    /// ᾱ_i = Π_{k≤i} (1 − β_k).
    pub alphas_cumprod: Vec<f64>,
}

/// ᾱ(τ) of the continuous cosine schedule.
pub fn alpha_bar(tau: f64) -> f64 {
    ((tau + 0.008) / 1.008 * std::f64::consts::FRAC_PI_2).cos().powi(2)
}

impl Default for CosineSchedule {
    fn default() -> Self {
        CosineSchedule::new()
    }
}

impl CosineSchedule {
    /// The schedule of SPEC §5.5.
    pub fn new() -> CosineSchedule {
        let t = STEPS as f64;
        let betas: Vec<f64> =
            (0..STEPS).map(|i| (1.0 - alpha_bar((i + 1) as f64 / t) / alpha_bar(i as f64 / t)).min(0.999)).collect();
        let mut alphas_cumprod = Vec::with_capacity(STEPS);
        let mut acc = 1.0;
        for b in &betas {
            acc *= 1.0 - b;
            alphas_cumprod.push(acc);
        }
        CosineSchedule { betas, alphas_cumprod }
    }

    /// ᾱ_{i−1}, with ᾱ_{−1} = 1.
    pub fn alpha_bar_prev(&self, i: usize) -> f64 {
        if i == 0 { 1.0 } else { self.alphas_cumprod[i - 1] }
    }

    /// √ᾱ_i and √(1 − ᾱ_i): the forward process x_i = √ᾱ_i x0 + √(1−ᾱ_i) ε.
    pub fn forward_coefficients(&self, i: usize) -> (f64, f64) {
        let a = self.alphas_cumprod[i];
        (a.sqrt(), (1.0 - a).sqrt())
    }

    /// The "fixed small" posterior variance β̃_i = β_i(1 − ᾱ_{i−1})/(1 − ᾱ_i).
    pub fn posterior_variance(&self, i: usize) -> f64 {
        self.betas[i] * (1.0 - self.alpha_bar_prev(i)) / (1.0 - self.alphas_cumprod[i])
    }

    /// DDPM posterior mean coefficients (c1_i on x̂0, c2_i on x_i).
    pub fn posterior_coefficients(&self, i: usize) -> (f64, f64) {
        let (a, ap, b) = (self.alphas_cumprod[i], self.alpha_bar_prev(i), self.betas[i]);
        (b * ap.sqrt() / (1.0 - a), (1.0 - ap) * (1.0 - b).sqrt() / (1.0 - a))
    }

    /// One DDPM step as (mean coefficient on x̂0, on x_i, noise σ): x_{i−1} = c1·x̂0 + c2·x_i + σ·z,
    /// with σ = 0 at i = 0.
    pub fn ddpm(&self, i: usize) -> DdpmStep {
        let (c1, c2) = self.posterior_coefficients(i);
        let sigma = if i == 0 { 0.0 } else { self.posterior_variance(i).sqrt() };
        DdpmStep { c1, c2, sigma }
    }

    /// The DDIM step from τ to `prev` (None after the last step) with η: coefficients of
    /// x_prev = a·x̂0 + b·x_τ + σ·z.
    pub fn ddim(&self, tau: usize, prev: Option<usize>, eta: f64) -> DdimStep {
        let a_t = self.alphas_cumprod[tau];
        let a_p = prev.map_or(1.0, |p| self.alphas_cumprod[p]);
        let sigma = eta * ((1.0 - a_p) / (1.0 - a_t)).sqrt() * (1.0 - a_t / a_p).max(0.0).sqrt();
        let dir = (1.0 - a_p - sigma * sigma).max(0.0).sqrt();
        // ε̂ = (x_τ − √ᾱ_τ x̂0)/√(1−ᾱ_τ); x_prev = √ᾱ_p x̂0 + dir·ε̂ + σ z.
        let b = dir / (1.0 - a_t).sqrt();
        let a = a_p.sqrt() - b * a_t.sqrt();
        DdimStep { a, b, sigma }
    }

    /// The DDIM step list for S steps: τ_k = k·(1000/S), k = 0 … S−1 (S must divide 1000).
    pub fn ddim_steps(s: usize) -> Option<Vec<usize>> {
        (s > 0 && STEPS.is_multiple_of(s)).then(|| (0..s).map(|k| k * (STEPS / s)).collect())
    }

    /// The "trailing" step list for S steps (1 ≤ S ≤ 1000): τ_k = round(1000·(k+1)/S) − 1,
    /// k = 0 … S−1, so the first step is always 999 (pure noise) and the list for S is every
    /// other entry (τ_1, τ_3, …) of the list for 2S. A distilled student samples on it.
    pub fn trailing_steps(s: usize) -> Option<Vec<usize>> {
        (1..=STEPS)
            .contains(&s)
            .then(|| (0..s).map(|k| ((STEPS * (k + 1)) as f64 / s as f64).round() as usize - 1).collect())
    }
}

/// Coefficients of one DDPM step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DdpmStep {
    /// On x̂0.
    pub c1: f64,
    /// On x_i.
    pub c2: f64,
    /// Noise standard deviation.
    pub sigma: f64,
}

/// Coefficients of one DDIM step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DdimStep {
    /// On x̂0.
    pub a: f64,
    /// On x_τ.
    pub b: f64,
    /// Noise standard deviation.
    pub sigma: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs().max(1e-12)
    }

    /// SPEC §12 T1.
    #[test]
    fn t1_cosine_schedule() {
        let s = CosineSchedule::new();
        let rows = [
            (0, 4.1284224822e-05, 0.99995871578, 0.0, 1.0, 0.0),
            (1, 4.6141752737e-05, 0.99991257593, 2.1789496146e-05, 0.52778140933, 0.47221859043),
            (500, 3.1556914416e-03, 0.49228517245, 3.1460051255e-03, 4.3678668995e-03, 0.99535627946),
            (998, 0.74999939290, 2.4287669070e-06, 0.74999392818, 2.3376761898e-03, 0.49999696395),
            (999, 0.999, 2.4287669070e-09, 0.99899757609, 1.5568917155e-03, 3.1622699874e-02),
        ];
        for (i, beta, abar, var, c1, c2) in rows {
            assert!(close(s.betas[i], beta, 1e-6), "β_{i} {}", s.betas[i]);
            assert!(close(s.alphas_cumprod[i], abar, 1e-6), "ᾱ_{i} {}", s.alphas_cumprod[i]);
            assert!((s.posterior_variance(i) - var).abs() <= 1e-6 * var.max(1e-12), "β̃_{i}");
            let (a, b) = s.posterior_coefficients(i);
            assert!((a - c1).abs() <= 1e-6 * c1.max(1e-9) && (b - c2).abs() <= 1e-6 * c2.max(1e-9), "c_{i}: {a} {b}");
        }
        assert!(close(s.forward_coefficients(0).1, 6.4252801357e-03, 1e-6));
        for (i, v) in [(249, 0.84701216133), (499, 0.49384359044), (749, 0.14427210239)] {
            assert!(close(s.alphas_cumprod[i], v, 1e-6));
        }
        assert!(close(alpha_bar(0.0), 0.9998445910, 1e-8));
        assert!(close(s.betas.iter().sum::<f64>(), 12.441496417, 1e-8));
        assert_eq!(s.betas.iter().filter(|b| **b == 0.999).count(), 1);
    }

    /// SPEC §12 T2 with x_t = 1 and x̂0 = 0.5.
    #[test]
    fn t2_sampling_steps() {
        let s = CosineSchedule::new();
        let ddpm = |i| {
            let st = s.ddpm(i);
            (st.c1 * 0.5 + st.c2 * 1.0, st.sigma)
        };
        let (m, sd) = ddpm(500);
        assert!(close(m, 0.99754021290, 1e-8) && close(sd, 0.05608926034, 1e-8), "{m} {sd}");
        let (m, sd) = ddpm(999);
        assert!(close(m, 0.03240114573, 1e-8) && close(sd, 0.99949866237, 1e-8), "{m} {sd}");
        assert!((ddpm(0).0 - 0.5).abs() < 1e-12 && ddpm(0).1 == 0.0);
        let d = s.ddim(980, Some(960), 0.0);
        assert!(close(d.a * 0.5 + d.b, 1.01418005343, 1e-8), "{}", d.a * 0.5 + d.b);
        let eps = (1.0 - s.alphas_cumprod[980].sqrt() * 0.5) / (1.0 - s.alphas_cumprod[980]).sqrt();
        assert!(close(eps, 0.98562894161, 1e-8));
        let d = s.ddim(20, Some(0), 0.0);
        assert!(close(d.a * 0.5 + d.b, 0.57404001719, 1e-8));
        let d = s.ddim(0, None, 0.0);
        assert!((d.a * 0.5 + d.b - 0.5).abs() < 1e-12);
        let d = s.ddim(500, Some(480), 1.0);
        assert!(
            close(d.a * 0.5 + d.b, 0.95267119130, 1e-8) && close(d.sigma, 0.23638806223, 1e-8),
            "{} {}",
            d.a * 0.5 + d.b,
            d.sigma
        );
        let steps = CosineSchedule::ddim_steps(50).unwrap();
        assert_eq!((steps.len(), steps[1], steps[49]), (50, 20, 980));
        assert!(CosineSchedule::ddim_steps(30).is_none());
    }

    #[test]
    fn trailing_steps_start_at_pure_noise_and_nest() {
        assert_eq!(CosineSchedule::trailing_steps(4).unwrap(), vec![249, 499, 749, 999]);
        assert_eq!(CosineSchedule::trailing_steps(1).unwrap(), vec![999]);
        assert_eq!(CosineSchedule::trailing_steps(3).unwrap(), vec![332, 666, 999]);
        assert_eq!(CosineSchedule::trailing_steps(1000).unwrap(), (0..1000).collect::<Vec<_>>());
        for s in [1, 2, 3, 4, 8, 16, 24, 64, 125] {
            let (n, d) = (CosineSchedule::trailing_steps(s).unwrap(), CosineSchedule::trailing_steps(2 * s).unwrap());
            let odd: Vec<usize> = d.iter().skip(1).step_by(2).copied().collect();
            assert_eq!(n, odd, "S = {s}");
        }
        assert!(CosineSchedule::trailing_steps(0).is_none() && CosineSchedule::trailing_steps(1001).is_none());
    }
}
