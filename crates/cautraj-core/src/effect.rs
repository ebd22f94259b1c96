//! Causal effect estimation problems, their results and their refutation.
//!
//! An [`EffectEstimator`] answers one treatment's [`EffectProblem`] with an
//! [`EffectEstimate`] that carries everything a report of the effect needs: the average
//! effect with its interval and standard error, per-row conditional effects, the
//! dose–response curve of an estimator built on one, fit diagnostics, the tuning it did,
//! and the refuters' re-estimates ([`EffectEstimator::estimate_refuted`]).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::matrix::Mat;
use crate::rng::SplitMix64;

#[derive(Debug, Error, PartialEq)]
pub enum EstimateError {
    #[error("empty problem")]
    Empty,
    #[error("shape mismatch: {0}")]
    Shape(String),
    #[error("non-finite value in {0}")]
    NonFinite(String),
    #[error("estimation failed: {0}")]
    Failed(String),
}

/// One treatment's estimation problem: outcome `y`, treatment `t`, effect modifiers `x`
/// (the Table 3 conditional variables) and adjustment set `w` (from the causal graph).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EffectProblem {
    pub treatment: String,
    pub y: Vec<f64>,
    pub t: Vec<f64>,
    pub x: Mat,
    pub x_names: Vec<String>,
    pub w: Mat,
    pub w_names: Vec<String>,
}

/// A dose–response curve `μ(t)` on a grid of treatment values, with a pointwise band.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DoseResponse {
    pub grid: Vec<f64>,
    pub mu: Vec<f64>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
}

/// One candidate an estimator scored while tuning itself (lower scores are better).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TuningPoint {
    /// The candidate's settings, by name.
    pub settings: Vec<(String, f64)>,
    pub score: f64,
    /// The same candidate under an alternative estimate (e.g. a local-linear one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alt_score: Option<f64>,
}

/// A refuter's re-estimates of the average effect.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Refutation {
    /// [`Refutation::PLACEBO_PERMUTATION`], [`Refutation::PLACEBO_NOISE`],
    /// [`Refutation::RANDOM_COMMON_CAUSE`], [`Refutation::DATA_SUBSET`], or an estimator's
    /// own kind.
    pub kind: String,
    /// The estimate being refuted.
    pub real: f64,
    /// One re-estimate per refit.
    pub effects: Vec<f64>,
}

impl Refutation {
    /// The treatment replaced by a random permutation of itself: the effect should vanish.
    pub const PLACEBO_PERMUTATION: &'static str = "placebo_permutation";
    /// The treatment replaced by independent normal noise of its mean and sd.
    pub const PLACEBO_NOISE: &'static str = "placebo_noise";
    /// An independent N(0, 1) column added to the adjustment set: the effect should stay.
    pub const RANDOM_COMMON_CAUSE: &'static str = "random_common_cause";
    /// A random subset of the rows: the effect should stay.
    pub const DATA_SUBSET: &'static str = "data_subset";
}

/// Which refuters to run and how often (0 = not at all).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RefuteSpec {
    pub placebo: usize,
    pub placebo_noise: bool,
    pub random_common_cause: usize,
    pub subset: usize,
    pub subset_fraction: f64,
    /// Seed of the refuters' draws.
    pub seed: u64,
}

impl RefuteSpec {
    /// No refuter at all.
    pub fn none() -> Self {
        Self {
            placebo: 0,
            placebo_noise: false,
            random_common_cause: 0,
            subset: 0,
            subset_fraction: 0.8,
            seed: 0,
        }
    }
}

/// Result of an estimator: the average effect with its interval and, for conditional
/// estimators, one effect per row with pointwise intervals, plus what a report needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EffectEstimate {
    pub method: String,
    pub ate: f64,
    pub ate_lower: f64,
    pub ate_upper: f64,
    /// Per-row effect θ(x_i), empty for average-only estimators.
    pub cate: Vec<f64>,
    pub cate_lower: Vec<f64>,
    pub cate_upper: Vec<f64>,
    /// Standard error of the ATE, for an estimator that has one.
    #[serde(default)]
    pub ate_se: Option<f64>,
    /// The learner of the nuisance functions, for an estimator that has them.
    #[serde(default)]
    pub learner: Option<String>,
    /// The dose–response curve, for an estimator built on one.
    #[serde(default)]
    pub dose_response: Option<DoseResponse>,
    /// Diagnostics by name (out-of-fold R² of the nuisances, R-loss, chosen settings).
    #[serde(default)]
    pub diagnostics: BTreeMap<String, f64>,
    /// The candidates of the estimator's own tuning.
    #[serde(default)]
    pub tuning: Vec<TuningPoint>,
    /// Refuters' re-estimates (filled by [`EffectEstimator::estimate_refuted`]).
    #[serde(default)]
    pub refutations: Vec<Refutation>,
}

impl EffectEstimate {
    /// An average effect with its interval and nothing else.
    pub fn average(method: &str, ate: f64, lower: f64, upper: f64) -> Self {
        Self {
            method: method.to_string(),
            ate,
            ate_lower: lower,
            ate_upper: upper,
            cate: Vec::new(),
            cate_lower: Vec::new(),
            cate_upper: Vec::new(),
            ate_se: None,
            learner: None,
            dose_response: None,
            diagnostics: BTreeMap::new(),
            tuning: Vec::new(),
            refutations: Vec::new(),
        }
    }
    /// The refutation of `kind`, if it ran.
    pub fn refutation(&self, kind: &str) -> Option<&Refutation> {
        self.refutations.iter().find(|r| r.kind == kind)
    }
    /// The diagnostic `name`, if reported.
    pub fn diagnostic(&self, name: &str) -> Option<f64> {
        self.diagnostics.get(name).copied()
    }
}

/// ATE and CATE estimators. Called from several threads at once (one treatment each).
pub trait EffectEstimator: Send + Sync {
    fn estimate(&self, problem: &EffectProblem) -> Result<EffectEstimate, EstimateError>;

    /// [`EffectEstimator::estimate`] with the refuters of `spec` in
    /// [`EffectEstimate::refutations`]. The default refits through `estimate`: placebo
    /// treatments (a permutation of `t`, and with `placebo_noise` normal noise of its mean
    /// and sd) and data subsets, seeded by `spec.seed`; it skips the random common cause. An
    /// estimator that can refit more cheaply (reusing its nuisances) overrides it.
    fn estimate_refuted(
        &self,
        problem: &EffectProblem,
        spec: &RefuteSpec,
    ) -> Result<EffectEstimate, EstimateError> {
        let mut est = self.estimate(problem)?;
        let n = problem.t.len();
        let refit = |t: Vec<f64>| -> Result<f64, EstimateError> {
            let p = EffectProblem {
                t,
                ..problem.clone()
            };
            Ok(self.estimate(&p)?.ate)
        };
        let mut rng = SplitMix64::new(spec.seed);
        if spec.placebo > 0 {
            let mut perm = Vec::with_capacity(spec.placebo);
            for _ in 0..spec.placebo {
                let mut t = problem.t.clone();
                rng.shuffle(&mut t);
                perm.push(refit(t)?);
            }
            est.refutations.push(Refutation {
                kind: Refutation::PLACEBO_PERMUTATION.into(),
                real: est.ate,
                effects: perm,
            });
            if spec.placebo_noise {
                let m = crate::stats::mean(&problem.t);
                let s = crate::stats::sd(&problem.t);
                let mut noise = Vec::with_capacity(spec.placebo);
                for _ in 0..spec.placebo {
                    noise.push(refit((0..n).map(|_| m + s * rng.normal()).collect())?);
                }
                est.refutations.push(Refutation {
                    kind: Refutation::PLACEBO_NOISE.into(),
                    real: est.ate,
                    effects: noise,
                });
            }
        }
        if spec.subset > 0 && n > 0 {
            let keep = ((spec.subset_fraction * n as f64).round() as usize).clamp(1, n);
            let mut effects = Vec::with_capacity(spec.subset);
            for _ in 0..spec.subset {
                let mut idx: Vec<usize> = (0..n).collect();
                rng.shuffle(&mut idx);
                idx.truncate(keep);
                idx.sort_unstable();
                let pick = |v: &[f64]| idx.iter().map(|&i| v[i]).collect::<Vec<_>>();
                let p = EffectProblem {
                    treatment: problem.treatment.clone(),
                    y: pick(&problem.y),
                    t: pick(&problem.t),
                    x: problem.x.as_ref().select_rows(&idx),
                    x_names: problem.x_names.clone(),
                    w: if problem.w.ncols() > 0 {
                        problem.w.as_ref().select_rows(&idx)
                    } else {
                        problem.w.clone()
                    },
                    w_names: problem.w_names.clone(),
                };
                effects.push(self.estimate(&p)?.ate);
            }
            est.refutations.push(Refutation {
                kind: Refutation::DATA_SUBSET.into(),
                real: est.ate,
                effects,
            });
        }
        Ok(est)
    }
}
