//! Statistics of figures over repeated runs (a sweep of road seeds): the mean,
//! the sample standard deviation and the 95 % confidence interval of the mean
//! from Student's t distribution, which suits the tens of seeds a sweep has.

use serde::Serialize;
use statrs::distribution::{ContinuousCDF, StudentsT};

/// A figure over `n` runs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanInterval {
    /// Runs.
    pub n: usize,
    /// Their mean.
    pub mean: f64,
    /// Sample standard deviation (n - 1 in the denominator).
    pub sd: f64,
    /// Lower end of the 95 % confidence interval of the mean.
    pub low: f64,
    /// Upper end.
    pub high: f64,
}

/// The two-sided 95 % quantile of Student's t with `dof` degrees of freedom.
pub fn t_975(dof: usize) -> f64 {
    StudentsT::new(0.0, 1.0, dof as f64)
        .map(|t| t.inverse_cdf(0.975))
        .unwrap_or(f64::NAN)
}

/// The estimate of `x`'s mean; None for fewer than two finite values (no spread to say).
pub fn estimate(x: &[f64]) -> Option<MeanInterval> {
    let v: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
    let n = v.len();
    if n < 2 {
        return None;
    }
    let mean = v.iter().sum::<f64>() / n as f64;
    let sd = (v.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
    let half = t_975(n - 1) * sd / (n as f64).sqrt();
    Some(MeanInterval {
        n,
        mean,
        sd,
        low: mean - half,
        high: mean + half,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn t_quantiles_match_the_published_table() {
        // Two-sided 95 % critical values of Student's t (any statistics table).
        for (dof, t) in [
            (1, 12.706),
            (2, 4.303),
            (9, 2.262),
            (29, 2.045),
            (49, 2.010),
            (1000, 1.962),
        ] {
            assert!(
                (t_975(dof) - t).abs() < 1e-3,
                "dof {dof}: {} vs {t}",
                t_975(dof)
            );
        }
    }

    #[test]
    fn an_interval_worked_by_hand() {
        // 1..=5: mean 3, sd sqrt(2.5), half-width 2.776 * sqrt(2.5) / sqrt(5).
        let e = estimate(&[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        assert_eq!((e.n, e.mean), (5, 3.0));
        assert!((e.sd - 2.5f64.sqrt()).abs() < 1e-12);
        let half = 2.776_445 * 2.5f64.sqrt() / 5f64.sqrt();
        assert!(
            (e.high - 3.0 - half).abs() < 1e-5 && (3.0 - e.low - half).abs() < 1e-5,
            "{e:?}"
        );
        assert!(estimate(&[1.0]).is_none());
    }

    #[test]
    fn the_interval_covers_the_true_mean_about_95_times_in_100() {
        // Uniform samples on [0, 1) from a fixed LCG: mean 0.5.
        let mut seed = 7u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let trials = 2000;
        let covered = (0..trials)
            .filter(|_| {
                let x: Vec<f64> = (0..10).map(|_| next()).collect();
                let e = estimate(&x).unwrap();
                e.low <= 0.5 && 0.5 <= e.high
            })
            .count();
        let rate = covered as f64 / trials as f64;
        assert!((rate - 0.95).abs() < 0.02, "coverage {rate}");
    }
}
