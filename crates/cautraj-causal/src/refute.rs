//! Refuters (paper section II.B, "placebo test by refitting the model"; docs/DESIGN.md section 6):
//! placebo treatments (permutation of T, and independent normal noise), random common cause
//! and data subset.
//!
//! Placebo refits of DML are cheap: the outcome nuisance E[y | X, W] does not depend on T,
//! so its cross-fitted residuals are reused; a placebo treatment is independent of (X, W) by
//! construction, so its exact nuisance is the (cross-fitted) constant mean.

use cautraj_core::{Mat, MatRef};
use rand::seq::SliceRandom;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::dml::{Residuals, cross_fit_mean, forest_fixed_ate, linear_final};
use crate::error::CausalError;
use crate::forest::ForestConfig;
use crate::gps::{GpsConfig, gps_ate_many};
use crate::linalg::{mean, quantile, rng, sd};

/// How a placebo treatment is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlaceboKind {
    /// A random permutation of the observed treatment (same marginal distribution).
    Permutation,
    /// Independent normal noise with the treatment's mean and standard deviation.
    Noise,
}

/// Refuter settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RefuteConfig {
    /// Placebo refits per kind (permutation and noise) and estimator.
    pub placebo: usize,
    pub placebo_noise: bool,
    /// Trees of the forest in placebo refits (the placebo statistic is the doubly robust
    /// ATE, an average over rows, which needs far fewer trees than pointwise intervals).
    pub placebo_trees: usize,
    /// Refits with an added independent N(0, 1) common cause (full nuisance refit).
    pub random_common_cause: usize,
    /// Refits on random subsets of the rows (full nuisance refit).
    pub subset: usize,
    pub subset_fraction: f64,
    /// Level of the placebo acceptance band (central quantile interval).
    pub level: f64,
}

impl Default for RefuteConfig {
    fn default() -> Self {
        Self {
            placebo: 50,
            placebo_noise: true,
            placebo_trees: 100,
            random_common_cause: 1,
            subset: 1,
            subset_fraction: 0.8,
            level: 0.95,
        }
    }
}

impl RefuteConfig {
    /// The estimator-facing part: which refuters run and how often (seed 0; the analysis
    /// sets each treatment's).
    pub fn spec(&self) -> cautraj_core::RefuteSpec {
        cautraj_core::RefuteSpec {
            placebo: self.placebo,
            placebo_noise: self.placebo_noise,
            random_common_cause: self.random_common_cause,
            subset: self.subset,
            subset_fraction: self.subset_fraction,
            seed: 0,
        }
    }
}

/// The distribution of placebo effects next to the real one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlaceboSummary {
    pub kind: PlaceboKind,
    pub real: f64,
    pub effects: Vec<f64>,
    pub mean: f64,
    pub sd: f64,
    pub lower: f64,
    pub upper: f64,
    /// (1 + #{|placebo| ≥ |real|}) / (1 + refits): small when the real effect stands out.
    pub p_value: f64,
    /// Whether the real effect lies inside the central `level` band of the placebo effects.
    pub real_inside: bool,
}

pub fn summarise_placebo(
    kind: PlaceboKind,
    real: f64,
    effects: Vec<f64>,
    level: f64,
) -> PlaceboSummary {
    let a = (1.0 - level) / 2.0;
    let (lower, upper) = (quantile(&effects, a), quantile(&effects, 1.0 - a));
    let exceed = effects.iter().filter(|e| e.abs() >= real.abs()).count();
    PlaceboSummary {
        kind,
        real,
        mean: mean(&effects),
        sd: sd(&effects),
        lower,
        upper,
        p_value: (1 + exceed) as f64 / (1 + effects.len()) as f64,
        real_inside: !effects.is_empty() && lower <= real && real <= upper,
        effects,
    }
}

/// A refit-based refuter (random common cause, data subset): the effects of the refits and
/// how far they move from the real one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RefitSummary {
    pub kind: String,
    pub real: f64,
    pub effects: Vec<f64>,
    pub mean: f64,
    /// max |refit − real|.
    pub max_abs_change: f64,
    /// max |refit − real| over the real estimate's standard error (≲ 2 is reassuring).
    pub max_change_in_se: f64,
}

pub fn summarise_refit(kind: &str, real: f64, real_se: f64, effects: Vec<f64>) -> RefitSummary {
    let max_abs_change = effects.iter().map(|e| (e - real).abs()).fold(0.0, f64::max);
    RefitSummary {
        kind: kind.to_string(),
        real,
        mean: mean(&effects),
        max_abs_change,
        max_change_in_se: if real_se > 0.0 {
            max_abs_change / real_se
        } else {
            0.0
        },
        effects,
    }
}

/// Draws placebo treatment `r` of `kind` (seeded).
pub fn placebo_treatment(t: &[f64], kind: PlaceboKind, seed: u64, r: usize) -> Vec<f64> {
    let mut g = rng(seed, 0x91AC, r as u64);
    match kind {
        PlaceboKind::Permutation => {
            let mut p = t.to_vec();
            p.shuffle(&mut g);
            p
        }
        PlaceboKind::Noise => {
            let (m, s) = (mean(t), sd(t).max(1e-12));
            (0..t.len())
                .map(|_| {
                    let z: f64 = StandardNormal.sample(&mut g);
                    m + s * z
                })
                .collect()
        }
    }
}

/// Which DML final stage the placebo refits use.
#[derive(Debug, Clone, PartialEq)]
pub enum PlaceboStage {
    Forest(ForestConfig),
    Linear,
}

/// Placebo ATEs of DML, reusing the outcome residuals of `res`.
#[allow(clippy::too_many_arguments)]
pub fn dml_placebo(
    x: MatRef<'_>,
    t: &[f64],
    res: &Residuals,
    stage: &PlaceboStage,
    level: f64,
    refits: usize,
    kind: PlaceboKind,
    seed: u64,
) -> Result<Vec<f64>, CausalError> {
    (0..refits)
        .into_par_iter()
        .map(|r| {
            let tp = placebo_treatment(t, kind, seed, r);
            let th = cross_fit_mean(&tp, &res.folds, res.k);
            let pres = Residuals {
                t_res: tp.iter().zip(&th).map(|(a, b)| a - b).collect(),
                t_hat: th,
                ..res.clone()
            };
            match stage {
                PlaceboStage::Forest(fc) => {
                    forest_fixed_ate(x, &pres, fc, level, seed ^ (r as u64 + 1))
                }
                PlaceboStage::Linear => Ok(linear_final(x, &pres, level)?.ate),
            }
        })
        .collect()
}

/// Placebo ATEs of GPS (eqs. 7–10 refitted with the placebo treatment).
pub fn gps_placebo(
    t: &[f64],
    w: MatRef<'_>,
    y: &[f64],
    cfg: &GpsConfig,
    refits: usize,
    kind: PlaceboKind,
    seed: u64,
) -> Result<Vec<f64>, CausalError> {
    let ts: Vec<Vec<f64>> = (0..refits)
        .map(|r| placebo_treatment(t, kind, seed, r))
        .collect();
    gps_ate_many(&ts, w, y, cfg)
}

/// Appends an independent N(0, 1) column (the random common cause) to `m`.
pub fn with_random_column(m: MatRef<'_>, seed: u64, r: usize) -> Mat {
    let mut g = rng(seed, 0xCC, r as u64);
    let (n, p) = (m.nrows(), m.ncols());
    let mut data = Vec::with_capacity(n * (p + 1));
    for i in 0..n {
        data.extend_from_slice(m.row(i));
        let z: f64 = StandardNormal.sample(&mut g);
        data.push(z);
    }
    Mat::from_row_major(n, p + 1, data).expect("shape by construction")
}

/// Random row subset of size ⌈fraction · n⌉ (sorted).
pub fn subset_rows(n: usize, fraction: f64, seed: u64, r: usize) -> Vec<usize> {
    let mut g = rng(seed, 0x5B, r as u64);
    let mut idx: Vec<usize> = (0..n).collect();
    idx.shuffle(&mut g);
    let k = ((fraction.clamp(0.0, 1.0) * n as f64).ceil() as usize).clamp(1, n);
    let mut s = idx[..k].to_vec();
    s.sort_unstable();
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn placebo_summary_p_value() {
        let eff = vec![-0.1, 0.05, 0.0, 0.02, -0.03];
        let s = summarise_placebo(PlaceboKind::Permutation, 1.0, eff.clone(), 0.95);
        assert!((s.p_value - 1.0 / 6.0).abs() < 1e-12);
        assert!(!s.real_inside);
        let s0 = summarise_placebo(PlaceboKind::Noise, 0.01, eff, 0.95);
        assert!(s0.real_inside && s0.p_value > 0.5);
    }

    #[test]
    fn placebo_draws_are_seeded_and_keep_the_marginal() {
        let t: Vec<f64> = (0..100).map(|i| i as f64).collect();
        let a = placebo_treatment(&t, PlaceboKind::Permutation, 3, 1);
        assert_eq!(a, placebo_treatment(&t, PlaceboKind::Permutation, 3, 1));
        assert_ne!(a, placebo_treatment(&t, PlaceboKind::Permutation, 3, 2));
        let mut s = a.clone();
        s.sort_by(f64::total_cmp);
        assert_eq!(s, t);
        let nz = placebo_treatment(&t, PlaceboKind::Noise, 3, 1);
        assert!((mean(&nz) - mean(&t)).abs() < 10.0);
        assert_eq!(subset_rows(10, 0.8, 1, 0).len(), 8);
        let m = with_random_column(Mat::zeros(4, 2).as_ref(), 1, 0);
        assert_eq!(m.ncols(), 3);
    }
}
