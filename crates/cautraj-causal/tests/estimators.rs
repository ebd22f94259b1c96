//! The analysis reaches its estimators through `EffectEstimator` only: an estimator of the
//! test's own replaces DML, its refuters come from the trait's default refits, and an
//! estimator that gives no per-row effects is refused with an error that names it.

mod common;

use cautraj_causal::{Analysis, CausalConfig, CausalError, Estimators, analyse_with_estimators};
use cautraj_core::{EffectEstimate, EffectEstimator, EffectProblem, EstimateError};

/// The unadjusted least-squares slope of y on T; per row the same effect when `per_row`.
struct Slope {
    per_row: bool,
}

impl EffectEstimator for Slope {
    fn estimate(&self, p: &EffectProblem) -> Result<EffectEstimate, EstimateError> {
        let n = p.t.len() as f64;
        let (mt, my) = (p.t.iter().sum::<f64>() / n, p.y.iter().sum::<f64>() / n);
        let stt: f64 = p.t.iter().map(|t| (t - mt).powi(2)).sum();
        let sty: f64 = p.t.iter().zip(&p.y).map(|(t, y)| (t - mt) * (y - my)).sum();
        let b = sty / stt;
        let mut e = EffectEstimate::average("slope", b, b - 0.01, b + 0.01);
        if self.per_row {
            e.cate = vec![b; p.t.len()];
            e.cate_lower = vec![b - 0.01; p.t.len()];
            e.cate_upper = vec![b + 0.01; p.t.len()];
        }
        Ok(e)
    }
}

fn small_config() -> CausalConfig {
    let mut cfg = CausalConfig::default();
    cfg.gps.bootstrap = 10;
    cfg.refute.placebo = 6;
    cfg
}

/// `lc_vx2` on the benchmark table with `conditional` in place of DML.
fn analyse_lc_vx2(conditional: &dyn EffectEstimator) -> Result<Analysis, CausalError> {
    let table = common::read_table(&common::fixture("benchmark_n880.csv"));
    let est = Estimators {
        conditional: Some(conditional),
        ..Estimators::default()
    };
    analyse_with_estimators(&table, &["lc_vx2"], &small_config(), &est, &|_| {})
}

#[test]
fn a_custom_conditional_estimator_replaces_dml_with_the_default_refuters() {
    let a = analyse_lc_vx2(&Slope { per_row: true }).expect("analysis");
    let t = &a.treatments[0];
    assert_eq!(t.dml.method, "slope");
    assert!(t.cate.theta.iter().all(|&v| v == t.dml.ate.estimate));
    // the trait's default refuters: 6 permutation and 6 noise placebos, one data subset
    assert_eq!(t.dml.placebo.as_ref().map(|p| p.effects.len()), Some(6));
    assert_eq!(
        t.dml.placebo_noise.as_ref().map(|p| p.effects.len()),
        Some(6)
    );
    assert_eq!(t.dml.subset.as_ref().map(|s| s.effects.len()), Some(1));
    // the random common cause needs the estimator's own nuisances; the default skips it
    assert!(t.dml.random_common_cause.is_none());
    // what the slope does not report is missing, not made up
    assert!(t.dml.r2_outcome.is_nan() && t.dml.min_leaf.is_none() && t.dml.tuning.is_empty());
    // the average effects are still GPS's, with their dose-response curve
    assert!(!t.gps.mu.is_empty());
}

#[test]
fn a_conditional_estimator_without_per_row_effects_is_refused() {
    let err = analyse_lc_vx2(&Slope { per_row: false }).unwrap_err();
    assert!(matches!(err, CausalError::Shape(_)), "{err}");
    assert!(
        err.to_string()
            .contains("`slope` returned 0 per-row effects"),
        "{err}"
    );
}
