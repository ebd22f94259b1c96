//! Least squares on top of nalgebra, seeded sub-streams and small statistics helpers.

use cautraj_core::stats;
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::error::CausalError;

/// Ordinary least squares `argmin ‖A β − y‖²` for a row-major `n × p` design, by SVD with
/// a relative singular-value cut-off (collinear columns get the minimum-norm solution).
pub fn lstsq(
    design: &[f64],
    n: usize,
    p: usize,
    y: &[f64],
    what: &str,
) -> Result<Vec<f64>, CausalError> {
    if design.len() != n * p || y.len() != n {
        return Err(CausalError::Shape(format!(
            "{what}: design {} values for {n} x {p}, {} targets",
            design.len(),
            y.len()
        )));
    }
    if n == 0 || p == 0 {
        return Err(CausalError::TooFewRows {
            got: n,
            need: p.max(1),
        });
    }
    let a = DMatrix::from_row_slice(n, p, design);
    let b = DVector::from_column_slice(y);
    // normal equations when well conditioned (fast), SVD otherwise
    let ata = a.tr_mul(&a);
    let atb = a.tr_mul(&b);
    let scale = (0..p)
        .map(|j| ata[(j, j)])
        .fold(0.0f64, f64::max)
        .max(1e-300);
    let beta = if let Some(ch) = nalgebra::Cholesky::new(ata.clone()) {
        let diag_min = (0..p)
            .map(|j| ch.l_dirty()[(j, j)].powi(2))
            .fold(f64::INFINITY, f64::min);
        if diag_min > 1e-10 * scale {
            Some(ch.solve(&atb))
        } else {
            None
        }
    } else {
        None
    };
    let beta = match beta {
        Some(b) => b,
        None => {
            let svd = a.svd(true, true);
            let smax = svd.singular_values.max();
            svd.solve(&b, 1e-10 * smax.max(1e-300))
                .map_err(|_| CausalError::Singular(what.to_string()))?
        }
    };
    if beta.iter().any(|v| !v.is_finite()) {
        return Err(CausalError::Singular(what.to_string()));
    }
    Ok(beta.iter().copied().collect())
}

/// Inverse of a small symmetric positive (semi-)definite matrix by SVD pseudo-inverse.
pub fn pinv_sym(m: &DMatrix<f64>) -> DMatrix<f64> {
    let svd = m.clone().svd(true, true);
    let smax = svd.singular_values.max();
    svd.pseudo_inverse(1e-12 * smax.max(1e-300))
        .unwrap_or_else(|_| DMatrix::zeros(m.nrows(), m.ncols()))
}

/// A deterministic child seed for stream `a`, item `b` (splitmix64 mixing).
pub use cautraj_core::rng::sub_seed;

pub fn rng(seed: u64, a: u64, b: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(sub_seed(seed, a, b))
}

// The statistics below are core's ([`cautraj_core::stats`]), with the causal stage's
// fallback for undefined values made explicit: 0 (an empty or constant column adds nothing
// to a sum of effects, a correlation or an interval).

/// Mean; 0 for an empty slice.
pub fn mean(v: &[f64]) -> f64 {
    stats::or(stats::mean(v), 0.0)
}

/// Sample standard deviation (n − 1); 0 for fewer than two values.
pub fn sd(v: &[f64]) -> f64 {
    stats::or(stats::sd(v), 0.0)
}

/// Pearson correlation; 0 when either side is constant or there are fewer than two pairs.
pub fn pearson(a: &[f64], b: &[f64]) -> f64 {
    stats::or(stats::pearson(a, b), 0.0)
}

/// Linear-interpolated quantile (type 7) of unsorted data; `q` clamped to [0, 1]; 0 for an
/// empty slice.
pub fn quantile(v: &[f64], q: f64) -> f64 {
    stats::or(stats::quantile(v, q), 0.0)
}

/// [`quantile`] of sorted data.
pub fn quantile_sorted(s: &[f64], q: f64) -> f64 {
    stats::or(stats::quantile_sorted(s, q), 0.0)
}

/// Standard normal quantile (statrs' inverse CDF); `p` clamped to [1e-15, 1 − 1e-15] so
/// the tails stay finite.
pub fn norm_quantile(p: f64) -> f64 {
    use statrs::distribution::{ContinuousCDF, Normal};
    let p = p.clamp(1e-15, 1.0 - 1e-15);
    Normal::standard().inverse_cdf(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lstsq_recovers_coefficients_and_handles_collinearity() {
        let n = 50;
        let mut d = Vec::new();
        let mut y = Vec::new();
        for i in 0..n {
            let x = i as f64 / 10.0;
            d.extend_from_slice(&[1.0, x, x * x]);
            y.push(2.0 - 0.5 * x + 0.25 * x * x);
        }
        let b = lstsq(&d, n, 3, &y, "t").unwrap();
        assert!(
            (b[0] - 2.0).abs() < 1e-8 && (b[1] + 0.5).abs() < 1e-8 && (b[2] - 0.25).abs() < 1e-8
        );
        // duplicated column: minimum-norm split of the coefficient
        let mut d2 = Vec::new();
        for i in 0..n {
            let x = i as f64;
            d2.extend_from_slice(&[1.0, x, x]);
        }
        let y2: Vec<f64> = (0..n).map(|i| 1.0 + 2.0 * i as f64).collect();
        let b2 = lstsq(&d2, n, 3, &y2, "t").unwrap();
        assert!((b2[1] + b2[2] - 2.0).abs() < 1e-6 && (b2[1] - b2[2]).abs() < 1e-6);
        assert!(lstsq(&d2, n, 2, &y2, "t").is_err());
    }

    #[test]
    fn stats_helpers() {
        assert!((norm_quantile(0.975) - 1.959_963_984_540_054).abs() < 1e-12);
        assert!((norm_quantile(0.025) + 1.959_963_984_540_054).abs() < 1e-12);
        assert!(norm_quantile(0.0).is_finite() && norm_quantile(1.0).is_finite());
        assert!((norm_quantile(0.5)).abs() < 1e-9);
        assert!((quantile(&[3.0, 1.0, 2.0], 0.5) - 2.0).abs() < 1e-12);
        assert!((pearson(&[1.0, 2.0, 3.0], &[2.0, 4.0, 6.5]) - 0.997_949).abs() < 1e-5);
        assert_eq!(pearson(&[1.0, 1.0], &[1.0, 2.0]), 0.0);
        assert_ne!(sub_seed(1, 2, 3), sub_seed(1, 3, 2));
    }
}
