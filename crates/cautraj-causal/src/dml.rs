//! Double machine learning (paper eqs. 11–13): cross-fitted nuisances, residuals, and the
//! two final stages (causal forest, LinearDML), with leaf size and sample fraction of the
//! forest chosen by out-of-fold R-loss.

use cautraj_core::{DynRegressor, FitError, Mat, MatRef, Predict, Regressor};
use nalgebra::DMatrix;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::CausalError;
use crate::forest::{CausalForest, ForestConfig, fold_assignment};
use crate::linalg::{lstsq, mean, norm_quantile, pinv_sym, sd};

/// Fits `learner` on the training rows and predicts the test rows, checking that every
/// prediction is there and finite (the nuisance step of eq. 11 with any regressor).
pub fn fit_predict_nuisance(
    learner: &dyn DynRegressor,
    x_train: MatRef<'_>,
    y_train: &[f64],
    x_test: MatRef<'_>,
) -> Result<Vec<f64>, CausalError> {
    let m = learner
        .fit_boxed(x_train, y_train)
        .map_err(|e| CausalError::Nuisance(e.to_string()))?;
    let p = m.predict(x_test);
    if p.len() != x_test.nrows() || p.iter().any(|v| !v.is_finite()) {
        return Err(CausalError::Nuisance(format!(
            "{} returned invalid predictions",
            learner.regressor_name()
        )));
    }
    Ok(p)
}

/// Ridge regression on standardised features with an unpenalised intercept — a cheap,
/// deterministic nuisance learner (and the fallback when no tree learner is wanted).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Ridge {
    pub lambda: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct RidgeModel {
    mean: Vec<f64>,
    scale: Vec<f64>,
    coef: Vec<f64>,
    intercept: f64,
}

impl Predict for RidgeModel {
    fn predict(&self, x: MatRef<'_>) -> Vec<f64> {
        (0..x.nrows())
            .map(|i| {
                self.intercept
                    + x.row(i)
                        .iter()
                        .enumerate()
                        .map(|(j, v)| self.coef[j] * (v - self.mean[j]) / self.scale[j])
                        .sum::<f64>()
            })
            .collect()
    }
}

impl Regressor for Ridge {
    type Model = RidgeModel;
    fn name(&self) -> String {
        "ridge".into()
    }
    #[allow(clippy::needless_range_loop)]
    fn fit(&self, x: MatRef<'_>, y: &[f64]) -> Result<RidgeModel, FitError> {
        let (n, p) = (x.nrows(), x.ncols());
        if n == 0 {
            return Err(FitError::Empty);
        }
        if y.len() != n {
            return Err(FitError::Length {
                rows: n,
                targets: y.len(),
            });
        }
        if let Some(row) = y.iter().position(|v| !v.is_finite()) {
            return Err(FitError::NonFinite {
                what: "target",
                row,
            });
        }
        if !x.all_finite() {
            return Err(FitError::NonFinite {
                what: "features",
                row: 0,
            });
        }
        if self.lambda.is_nan() || self.lambda < 0.0 {
            return Err(FitError::Config("ridge lambda must be ≥ 0".into()));
        }
        let mut mu = vec![0.0; p];
        let mut sc = vec![0.0; p];
        for j in 0..p {
            let c = x.column(j);
            mu[j] = mean(&c);
            let s = sd(&c);
            sc[j] = if s > 1e-12 { s } else { 1.0 };
        }
        let ym = mean(y);
        let mut a = DMatrix::<f64>::zeros(p, p);
        let mut b = nalgebra::DVector::<f64>::zeros(p);
        let mut z = vec![0.0; p];
        for i in 0..n {
            for j in 0..p {
                z[j] = (x.get(i, j) - mu[j]) / sc[j];
            }
            for j in 0..p {
                b[j] += z[j] * (y[i] - ym);
                for k in j..p {
                    a[(j, k)] += z[j] * z[k];
                }
            }
        }
        for j in 0..p {
            for k in 0..j {
                a[(j, k)] = a[(k, j)];
            }
            a[(j, j)] += self.lambda;
        }
        let coef = pinv_sym(&a) * b;
        Ok(RidgeModel {
            mean: mu,
            scale: sc,
            coef: coef.iter().copied().collect(),
            intercept: ym,
        })
    }
}

/// Cross-fitted out-of-fold predictions of a nuisance: fold k is predicted by a model
/// fitted on the other folds (the DML sample splitting that removes own-observation
/// overfitting bias), by learn's one cross-fitting loop ([`cautraj_learn::cross_fit_by`]).
pub fn cross_fit_nuisance(
    learner: &dyn DynRegressor,
    features: MatRef<'_>,
    target: &[f64],
    folds: &[usize],
    k: usize,
) -> Result<Vec<f64>, CausalError> {
    let n = features.nrows();
    if target.len() != n || folds.len() != n {
        return Err(CausalError::Shape(
            "cross-fit: rows, targets and folds differ".into(),
        ));
    }
    cautraj_learn::cross_fit_by(
        folds,
        |train, test| {
            let xtr = features.select_rows(train);
            let xte = features.select_rows(test);
            let ytr: Vec<f64> = train.iter().map(|&i| target[i]).collect();
            fit_predict_nuisance(learner, xtr.as_ref(), &ytr, xte.as_ref())
        },
        |_| CausalError::TooFewRows {
            got: n,
            need: 2 * k,
        },
    )
}

/// Cross-fitted constant (fold-wise training mean): the exact nuisance of a treatment that is
/// independent of X and W by construction (placebo treatments).
pub fn cross_fit_mean(target: &[f64], folds: &[usize], k: usize) -> Vec<f64> {
    let mut sums = vec![0.0; k];
    let mut counts = vec![0usize; k];
    for (v, &f) in target.iter().zip(folds) {
        sums[f] += v;
        counts[f] += 1;
    }
    let (tot, cnt): (f64, usize) = (sums.iter().sum(), counts.iter().sum());
    folds
        .iter()
        .map(|&f| {
            let c = cnt - counts[f];
            if c == 0 {
                0.0
            } else {
                (tot - sums[f]) / c as f64
            }
        })
        .collect()
}

/// Residuals ỹ = y − m̂(X, W), T̃ = T − ê(X, W) with their cross-fitted predictions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Residuals {
    pub y_res: Vec<f64>,
    pub t_res: Vec<f64>,
    pub y_hat: Vec<f64>,
    pub t_hat: Vec<f64>,
    pub folds: Vec<usize>,
    pub k: usize,
}

/// Cross-fits both nuisances on `features` = [X, W] (eq. 11 and the first DML stage).
pub fn residualise(
    y: &[f64],
    t: &[f64],
    features: MatRef<'_>,
    outcome: &dyn DynRegressor,
    treatment: &dyn DynRegressor,
    k: usize,
    seed: u64,
) -> Result<Residuals, CausalError> {
    let n = features.nrows();
    if k < 2 {
        return Err(CausalError::Config("DML needs at least 2 folds".into()));
    }
    if n < 2 * k {
        return Err(CausalError::TooFewRows {
            got: n,
            need: 2 * k,
        });
    }
    let folds = fold_assignment(n, k, seed);
    // the two nuisances are independent: their 2K fits share the thread pool
    let (y_hat, t_hat) = rayon::join(
        || cross_fit_nuisance(outcome, features, y, &folds, k),
        || cross_fit_nuisance(treatment, features, t, &folds, k),
    );
    let (y_hat, t_hat) = (y_hat?, t_hat?);
    Ok(Residuals {
        y_res: y.iter().zip(&y_hat).map(|(a, b)| a - b).collect(),
        t_res: t.iter().zip(&t_hat).map(|(a, b)| a - b).collect(),
        y_hat,
        t_hat,
        folds,
        k,
    })
}

/// Final stage of DML.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FinalStage {
    /// Causal forest (grf) on X.
    #[default]
    Forest,
    /// θ(x) = [1, x]ᵀβ by least squares on the residuals (LinearDML).
    Linear,
}

/// Automatic choice of the forest's leaf size and sample fraction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TuneConfig {
    pub enabled: bool,
    pub min_leaf: Vec<usize>,
    pub sample_fraction: Vec<f64>,
    /// Folds of the out-of-fold R-loss.
    pub folds: usize,
    /// Trees per candidate forest.
    pub n_trees: usize,
    /// A local-linear penalty to try against the local-constant estimate at the chosen
    /// leaf size and fraction ([`ForestConfig::local_linear`]); taken only when its
    /// out-of-fold R-loss is lower by more than one paired standard error. `None`: keep
    /// the forest's own setting.
    pub local_linear: Option<f64>,
}

impl Default for TuneConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            min_leaf: vec![5, 10, 20, 50, 100],
            sample_fraction: vec![0.2, 0.35, 0.5],
            folds: 3,
            n_trees: 100,
            local_linear: None,
        }
    }
}

/// One candidate of the tuning grid with its mean out-of-fold R-loss.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TuneScore {
    pub min_leaf: usize,
    pub sample_fraction: f64,
    pub r_loss: f64,
    /// The same forests scored with the local-linear estimate ([`TuneConfig::local_linear`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r_loss_local_linear: Option<f64>,
}

/// DML settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DmlConfig {
    pub folds: usize,
    pub final_stage: FinalStage,
    pub forest: ForestConfig,
    pub tune: TuneConfig,
    /// Two-sided level of ATE and CATE intervals.
    pub level: f64,
}

impl Default for DmlConfig {
    fn default() -> Self {
        Self {
            folds: 5,
            final_stage: FinalStage::Forest,
            forest: ForestConfig::default(),
            tune: TuneConfig::default(),
            level: 0.95,
        }
    }
}

/// Result of the DML final stage, on the scale of its inputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DmlFit {
    pub method: String,
    /// Doubly robust ATE: mean of Γ_i = θ(x_i) + T̃_i (ỹ_i − θ(x_i) T̃_i) / V(x_i).
    pub ate: f64,
    pub ate_lower: f64,
    pub ate_upper: f64,
    pub ate_se: f64,
    /// Plain mean of θ(x_i).
    pub mean_theta: f64,
    pub theta: Vec<f64>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    pub se: Vec<f64>,
    pub min_leaf: Option<usize>,
    pub sample_fraction: Option<f64>,
    /// The forest's local-linear penalty when it predicts local-linearly.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub local_linear: Option<f64>,
    pub tuning: Vec<TuneScore>,
    /// Mean R-loss (ỹ − θ T̃)² of the reported θ.
    pub r_loss: f64,
}

fn r_loss(theta: &[f64], res_y: &[f64], res_t: &[f64]) -> f64 {
    let n = theta.len().max(1) as f64;
    theta
        .iter()
        .zip(res_y.iter().zip(res_t))
        .map(|(th, (y, t))| (y - th * t).powi(2))
        .sum::<f64>()
        / n
}

/// Doubly robust average of θ with a normal interval.
fn dr_ate(
    theta: &[f64],
    jac: &[f64],
    y_res: &[f64],
    t_res: &[f64],
    level: f64,
) -> (f64, f64, f64, f64) {
    let vbar = mean(&t_res.iter().map(|t| t * t).collect::<Vec<_>>()).max(1e-300);
    let gamma: Vec<f64> = (0..theta.len())
        .map(|i| {
            let v = jac[i].max(0.05 * vbar);
            theta[i] + t_res[i] * (y_res[i] - theta[i] * t_res[i]) / v
        })
        .collect();
    let ate = mean(&gamma);
    let se = sd(&gamma) / (gamma.len() as f64).sqrt();
    let z = norm_quantile(0.5 + level / 2.0);
    (ate, ate - z * se, ate + z * se, se)
}

fn rows_of(x: MatRef<'_>, idx: &[usize]) -> Mat {
    x.select_rows(idx)
}

/// Per-row out-of-fold R-losses of one candidate: with the forest's own estimate and, when
/// a local-linear alternative is tried, with that.
type OofLosses = (Vec<f64>, Option<Vec<f64>>);

/// Out-of-fold R-loss of the candidates (`min_leaf[j]`, `fc.sample_fraction`), per row:
/// fold f is predicted by forests grown on the other folds (one call of
/// [`CausalForest::fit_leaf_sizes`] per fold: the leaf sizes share the sampling). With
/// `alt_ll`, the same forests are also scored with that local-linear penalty.
fn oof_r_loss(
    x: MatRef<'_>,
    res: &Residuals,
    fc: &ForestConfig,
    min_leaf: &[usize],
    k: usize,
    seed: u64,
    alt_ll: Option<f64>,
) -> Result<Vec<OofLosses>, CausalError> {
    let n = x.nrows();
    let folds = fold_assignment(n, k, seed ^ 0x7E57);
    let mut losses = vec![vec![0.0; n]; min_leaf.len()];
    let mut alt = vec![vec![0.0; if alt_ll.is_some() { n } else { 0 }]; min_leaf.len()];
    let grow = ForestConfig {
        local_linear: fc.local_linear.or(alt_ll),
        ..fc.clone()
    };
    for f in 0..k {
        let test: Vec<usize> = (0..n).filter(|&i| folds[i] == f).collect();
        let train: Vec<usize> = (0..n).filter(|&i| folds[i] != f).collect();
        let pick = |v: &[f64], idx: &[usize]| idx.iter().map(|&i| v[i]).collect::<Vec<_>>();
        let forests = CausalForest::fit_leaf_sizes(
            rows_of(x, &train).as_ref(),
            &pick(&res.y_res, &train),
            &pick(&res.t_res, &train),
            &grow,
            min_leaf,
            seed.wrapping_add(f as u64),
        )?;
        let xt = rows_of(x, &test);
        for ((forest, loss), alt_loss) in forests.iter().zip(&mut losses).zip(&mut alt) {
            let p = forest.predict_theta_with(xt.as_ref(), fc.local_linear)?;
            for (j, &i) in test.iter().enumerate() {
                loss[i] = (res.y_res[i] - p.theta[j] * res.t_res[i]).powi(2);
            }
            if alt_ll.is_some() {
                let p = forest.predict_theta_with(xt.as_ref(), alt_ll)?;
                for (j, &i) in test.iter().enumerate() {
                    alt_loss[i] = (res.y_res[i] - p.theta[j] * res.t_res[i]).powi(2);
                }
            }
        }
    }
    Ok(losses
        .into_iter()
        .zip(alt)
        .map(|(l, a)| (l, alt_ll.is_some().then_some(a)))
        .collect())
}

/// Chooses min_leaf and sample_fraction by out-of-fold R-loss with the one-standard-error
/// rule: among the candidates whose loss exceeds the minimum by less than one paired
/// standard error (per-row loss differences, the same folds for all candidates), the most
/// regularised one (largest leaf, then smallest R-loss) is taken — R-loss differences
/// between leaf sizes are small and noisy, and the minimum alone favours noisy small leaves.
pub fn tune_forest(
    x: MatRef<'_>,
    res: &Residuals,
    base: &ForestConfig,
    tune: &TuneConfig,
    seed: u64,
) -> Result<(ForestConfig, Vec<TuneScore>), CausalError> {
    let n = x.nrows();
    let k = tune.folds.max(2);
    let train_n = n - n.div_ceil(k);
    let mut cands = Vec::new();
    for &ml in &tune.min_leaf {
        for &sf in &tune.sample_fraction {
            // a candidate must allow at least one split on the split half of a tree
            let split_rows = (sf.min(0.5) * train_n as f64 * base.honesty_fraction) as usize;
            if ml >= 1 && sf > 0.0 && sf <= 1.0 && split_rows >= 2 * ml {
                cands.push((ml, sf));
            }
        }
    }
    if cands.is_empty() {
        return Ok((base.clone(), Vec::new()));
    }
    // the candidates of one sample fraction share their forests' sampling: one task per
    // fraction grows all its leaf sizes together
    let mut fractions: Vec<f64> = Vec::new();
    for &(_, sf) in &cands {
        if !fractions.iter().any(|f| f.to_bits() == sf.to_bits()) {
            fractions.push(sf);
        }
    }
    // a local-linear alternative is only meaningful with one effect modifier
    let alt_ll = tune
        .local_linear
        .filter(|_| x.ncols() == 1 && base.local_linear.is_none());
    let by_fraction: Vec<(Vec<usize>, Vec<OofLosses>)> = fractions
        .par_iter()
        .map(|&sf| {
            let members: Vec<usize> = (0..cands.len())
                .filter(|&c| cands[c].1.to_bits() == sf.to_bits())
                .collect();
            let leaf_sizes: Vec<usize> = members.iter().map(|&c| cands[c].0).collect();
            let fc = ForestConfig {
                min_leaf: leaf_sizes[0],
                sample_fraction: sf,
                n_trees: tune.n_trees.max(1),
                group_size: 1,
                ..base.clone()
            };
            oof_r_loss(x, res, &fc, &leaf_sizes, k, seed, alt_ll).map(|l| (members, l))
        })
        .collect::<Result<_, _>>()?;
    let mut slots: Vec<Option<OofLosses>> = vec![None; cands.len()];
    for (members, losses) in by_fraction {
        for (c, l) in members.into_iter().zip(losses) {
            slots[c] = Some(l);
        }
    }
    type Rows = (Vec<(usize, f64, Vec<f64>)>, Vec<Option<Vec<f64>>>);
    let (per_row, alt_rows): Rows = cands
        .iter()
        .zip(slots)
        .map(|(&(ml, sf), l)| {
            let (l, a) = l.expect("every candidate has a fraction");
            ((ml, sf, l), a)
        })
        .unzip();
    let scores: Vec<TuneScore> = per_row
        .iter()
        .zip(&alt_rows)
        .map(|((ml, sf, l), a)| TuneScore {
            min_leaf: *ml,
            sample_fraction: *sf,
            r_loss: mean(l),
            r_loss_local_linear: a.as_deref().map(mean),
        })
        .collect();
    let imin = (0..scores.len())
        .min_by(|&a, &b| scores[a].r_loss.total_cmp(&scores[b].r_loss))
        .expect("non-empty candidate list");
    let eligible = |c: usize| {
        let d: Vec<f64> = per_row[c]
            .2
            .iter()
            .zip(&per_row[imin].2)
            .map(|(a, b)| a - b)
            .collect();
        mean(&d) <= sd(&d) / (d.len() as f64).sqrt()
    };
    let best_c = (0..scores.len())
        .filter(|&c| eligible(c))
        .max_by(|&a, &b| {
            scores[a]
                .min_leaf
                .cmp(&scores[b].min_leaf)
                .then(scores[b].r_loss.total_cmp(&scores[a].r_loss))
        })
        .unwrap_or(imin);
    let best = &scores[best_c];
    let sf = if base.group_size > 1 {
        best.sample_fraction.min(0.5)
    } else {
        best.sample_fraction
    };
    // the local-linear estimate at the chosen leaf size and fraction, when it is better by
    // more than one paired standard error
    let local_linear = match &alt_rows[best_c] {
        Some(alt) => {
            let d: Vec<f64> = per_row[best_c]
                .2
                .iter()
                .zip(alt)
                .map(|(lc, ll)| lc - ll)
                .collect();
            let better = mean(&d) > sd(&d) / (d.len() as f64).sqrt();
            if better { alt_ll } else { base.local_linear }
        }
        None => base.local_linear,
    };
    Ok((
        ForestConfig {
            min_leaf: best.min_leaf,
            sample_fraction: sf,
            local_linear,
            ..base.clone()
        },
        scores,
    ))
}

/// Causal-forest final stage with out-of-bag θ(x_i), pointwise intervals and the doubly
/// robust ATE (eqs. 12–13).
pub fn forest_final(
    x: MatRef<'_>,
    res: &Residuals,
    cfg: &DmlConfig,
    seed: u64,
) -> Result<DmlFit, CausalError> {
    let (fc, tuning) = if cfg.tune.enabled {
        tune_forest(x, res, &cfg.forest, &cfg.tune, seed)?
    } else {
        (cfg.forest.clone(), Vec::new())
    };
    forest_fixed(x, res, &fc, cfg.level, seed, tuning)
}

/// Forest final stage with fixed hyper-parameters (used by placebo refits).
pub fn forest_fixed(
    x: MatRef<'_>,
    res: &Residuals,
    fc: &ForestConfig,
    level: f64,
    seed: u64,
    tuning: Vec<TuneScore>,
) -> Result<DmlFit, CausalError> {
    let fc = ForestConfig {
        level,
        ..fc.clone()
    };
    let forest = CausalForest::fit(x, &res.y_res, &res.t_res, &fc, seed)?;
    let ll = fc.local_linear.filter(|_| x.ncols() == 1);
    let p = forest.predict_oob(x)?;
    let (ate, lo, hi, se) = dr_ate(&p.theta, &p.jacobian, &res.y_res, &res.t_res, level);
    Ok(DmlFit {
        method: if ll.is_some() {
            "dml_causal_forest_local_linear".into()
        } else {
            "dml_causal_forest".into()
        },
        ate,
        ate_lower: lo,
        ate_upper: hi,
        ate_se: se,
        mean_theta: mean(&p.theta),
        r_loss: r_loss(&p.theta, &res.y_res, &res.t_res),
        theta: p.theta,
        lower: p.lower,
        upper: p.upper,
        se: p.se,
        min_leaf: Some(fc.min_leaf),
        sample_fraction: Some(fc.sample_fraction),
        local_linear: ll,
        tuning,
    })
}

/// The doubly robust ATE of [`forest_fixed`] alone (no pointwise variances): the placebo
/// statistic. Equal, bit for bit, to `forest_fixed(..).ate`.
pub fn forest_fixed_ate(
    x: MatRef<'_>,
    res: &Residuals,
    fc: &ForestConfig,
    level: f64,
    seed: u64,
) -> Result<f64, CausalError> {
    let fc = ForestConfig {
        level,
        ..fc.clone()
    };
    let forest = CausalForest::fit(x, &res.y_res, &res.t_res, &fc, seed)?;
    let p = forest.predict_oob_theta(x)?;
    Ok(dr_ate(&p.theta, &p.jacobian, &res.y_res, &res.t_res, level).0)
}

/// LinearDML final stage: ỹ ≈ T̃ · [1, x]ᵀβ by least squares with a heteroscedasticity-robust
/// (HC0) covariance; θ(x) = [1, x]ᵀβ.
pub fn linear_final(x: MatRef<'_>, res: &Residuals, level: f64) -> Result<DmlFit, CausalError> {
    let (n, p) = (x.nrows(), x.ncols() + 1);
    if n < p + 2 {
        return Err(CausalError::TooFewRows {
            got: n,
            need: p + 2,
        });
    }
    let mut d = Vec::with_capacity(n * p);
    for i in 0..n {
        let t = res.t_res[i];
        d.push(t);
        d.extend(x.row(i).iter().map(|v| v * t));
    }
    let beta = lstsq(&d, n, p, &res.y_res, "LinearDML")?;
    let a = DMatrix::from_row_slice(n, p, &d);
    let bread = pinv_sym(&(a.transpose() * &a));
    let mut meat = DMatrix::<f64>::zeros(p, p);
    for i in 0..n {
        let e = res.y_res[i] - (0..p).map(|j| d[i * p + j] * beta[j]).sum::<f64>();
        let row = a.row(i);
        meat += row.transpose() * row * (e * e);
    }
    let cov = &bread * meat * &bread;
    let z = norm_quantile(0.5 + level / 2.0);
    let phi = |i: usize| {
        let mut v = Vec::with_capacity(p);
        v.push(1.0);
        v.extend_from_slice(x.row(i));
        v
    };
    let quad = |v: &[f64]| {
        let mut s = 0.0;
        for j in 0..p {
            for k in 0..p {
                s += v[j] * cov[(j, k)] * v[k];
            }
        }
        s.max(0.0)
    };
    let mut theta = Vec::with_capacity(n);
    let mut se = Vec::with_capacity(n);
    let mut mbar = vec![0.0; p];
    for i in 0..n {
        let v = phi(i);
        theta.push(v.iter().zip(&beta).map(|(a, b)| a * b).sum::<f64>());
        se.push(quad(&v).sqrt());
        for j in 0..p {
            mbar[j] += v[j] / n as f64;
        }
    }
    let ate = mean(&theta);
    let ate_se = quad(&mbar).sqrt();
    Ok(DmlFit {
        method: "linear_dml".into(),
        ate,
        ate_lower: ate - z * ate_se,
        ate_upper: ate + z * ate_se,
        ate_se,
        mean_theta: ate,
        r_loss: r_loss(&theta, &res.y_res, &res.t_res),
        lower: theta.iter().zip(&se).map(|(t, s)| t - z * s).collect(),
        upper: theta.iter().zip(&se).map(|(t, s)| t + z * s).collect(),
        theta,
        se,
        min_leaf: None,
        sample_fraction: None,
        local_linear: None,
        tuning: Vec::new(),
    })
}

/// The configured final stage.
pub fn final_stage(
    x: MatRef<'_>,
    res: &Residuals,
    cfg: &DmlConfig,
    seed: u64,
) -> Result<DmlFit, CausalError> {
    match cfg.final_stage {
        FinalStage::Forest => forest_final(x, res, cfg, seed),
        FinalStage::Linear => linear_final(x, res, cfg.level),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::rng;
    use rand::RngExt;
    use rand_distr::{Distribution, StandardNormal};

    /// Partially linear model with confounding through w and θ(x) = 1 + 2x.
    fn plm(n: usize, seed: u64) -> (Mat, Mat, Vec<f64>, Vec<f64>, Vec<f64>) {
        let mut r = rng(seed, 21, 0);
        let mut x = Mat::zeros(n, 1);
        let mut f = Mat::zeros(n, 3);
        let (mut y, mut t, mut th) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..n {
            let xi: f64 = r.random();
            let w0: f64 = StandardNormal.sample(&mut r);
            let w1: f64 = StandardNormal.sample(&mut r);
            let e1: f64 = StandardNormal.sample(&mut r);
            let e2: f64 = StandardNormal.sample(&mut r);
            let ti = 0.7 * w0 + 0.3 * w1 + e1;
            let theta = 1.0 + 2.0 * xi;
            let yi = theta * ti + 1.2 * w0 - 0.8 * w1 + 0.5 * xi + 0.5 * e2;
            x.set(i, 0, xi);
            f.set(i, 0, xi);
            f.set(i, 1, w0);
            f.set(i, 2, w1);
            y.push(yi);
            t.push(ti);
            th.push(theta);
        }
        (x, f, y, t, th)
    }

    #[test]
    fn linear_dml_recovers_a_linear_cate() {
        let (x, f, y, t, th) = plm(800, 2);
        let ridge = Ridge { lambda: 1e-3 };
        let res = residualise(&y, &t, f.as_ref(), &ridge, &ridge, 5, 1).unwrap();
        let fit = linear_final(x.as_ref(), &res, 0.95).unwrap();
        assert!((fit.ate - 2.0).abs() < 0.1, "ate {}", fit.ate);
        assert!(fit.ate_lower < 2.0 && fit.ate_upper > 2.0);
        assert!(crate::linalg::pearson(&fit.theta, &th) > 0.99);
        let cov = (0..800)
            .filter(|&i| fit.lower[i] <= th[i] && th[i] <= fit.upper[i])
            .count();
        assert!(cov as f64 / 800.0 > 0.9);
    }

    /// A 200-tree forest final stage tuned with 40-tree forests; `local_linear`: the
    /// tuner's local-linear candidate.
    fn small_forest_config(local_linear: Option<f64>) -> DmlConfig {
        DmlConfig {
            forest: ForestConfig {
                n_trees: 200,
                ..ForestConfig::default()
            },
            tune: TuneConfig {
                n_trees: 40,
                local_linear,
                ..TuneConfig::default()
            },
            ..DmlConfig::default()
        }
    }

    #[test]
    fn forest_dml_recovers_the_ate_and_tunes() {
        let (x, f, y, t, th) = plm(800, 4);
        let ridge = Ridge { lambda: 1e-3 };
        let res = residualise(&y, &t, f.as_ref(), &ridge, &ridge, 5, 1).unwrap();
        let cfg = small_forest_config(None);
        let fit = forest_final(x.as_ref(), &res, &cfg, 3).unwrap();
        let truth = mean(&th);
        assert!(
            fit.ate_lower < truth && truth < fit.ate_upper,
            "{} [{}, {}] vs {truth}",
            fit.ate,
            fit.ate_lower,
            fit.ate_upper
        );
        assert!(crate::linalg::pearson(&fit.theta, &th) > 0.8);
        assert!(!fit.tuning.is_empty());
        assert!(fit.min_leaf.is_some());
    }

    /// The tuner switches to the local-linear estimate on a sloped effect (θ = 1 + 2x), where
    /// it is better out of fold, and keeps the local-constant one on a constant effect.
    #[test]
    fn tuning_takes_local_linear_only_when_it_is_clearly_better() {
        let (x, f, y, t, th) = plm(1500, 6);
        let ridge = Ridge { lambda: 1e-3 };
        let res = residualise(&y, &t, f.as_ref(), &ridge, &ridge, 5, 1).unwrap();
        let cfg = small_forest_config(Some(0.1));
        let fit = forest_final(x.as_ref(), &res, &cfg, 3).unwrap();
        assert_eq!(fit.local_linear, Some(0.1), "{:?}", fit.tuning);
        assert_eq!(fit.method, "dml_causal_forest_local_linear");
        assert!(fit.tuning.iter().all(|s| s.r_loss_local_linear.is_some()));
        let lc = forest_final(
            x.as_ref(),
            &res,
            &DmlConfig {
                tune: TuneConfig {
                    local_linear: None,
                    ..cfg.tune.clone()
                },
                ..cfg.clone()
            },
            3,
        )
        .unwrap();
        assert_eq!(lc.local_linear, None);
        let rmse = |v: &[f64]| {
            (v.iter().zip(&th).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / th.len() as f64).sqrt()
        };
        assert!(
            rmse(&fit.theta) < rmse(&lc.theta),
            "{} vs {}",
            rmse(&fit.theta),
            rmse(&lc.theta)
        );
        // a constant effect: no slope to gain from
        let mut r = rng(7, 21, 1);
        let y_res: Vec<f64> = res
            .t_res
            .iter()
            .map(|t| {
                let e: f64 = StandardNormal.sample(&mut r);
                1.5 * t + 0.5 * e
            })
            .collect();
        let flat = Residuals {
            y_res,
            ..res.clone()
        };
        let fit = forest_final(x.as_ref(), &flat, &cfg, 3).unwrap();
        assert_eq!(fit.local_linear, None, "{:?}", fit.tuning);
    }

    #[test]
    fn placebo_statistic_equals_the_full_fit_ate() {
        let (x, f, y, t, _) = plm(400, 6);
        let ridge = Ridge { lambda: 1e-3 };
        let res = residualise(&y, &t, f.as_ref(), &ridge, &ridge, 5, 1).unwrap();
        let fc = ForestConfig {
            n_trees: 40,
            min_leaf: 10,
            ..ForestConfig::default()
        };
        let full = forest_fixed(x.as_ref(), &res, &fc, 0.9, 7, Vec::new()).unwrap();
        let ate = forest_fixed_ate(x.as_ref(), &res, &fc, 0.9, 7).unwrap();
        assert_eq!(full.ate.to_bits(), ate.to_bits());
    }

    #[test]
    fn cross_fit_mean_excludes_own_fold() {
        let v = vec![1.0, 2.0, 3.0, 4.0];
        let m = cross_fit_mean(&v, &[0, 0, 1, 1], 2);
        assert_eq!(m, vec![3.5, 3.5, 1.5, 1.5]);
    }

    #[test]
    fn ridge_rejects_bad_input() {
        let x = Mat::zeros(3, 2);
        assert!(Ridge { lambda: 1.0 }.fit(x.as_ref(), &[1.0, 2.0]).is_err());
        assert!(
            Ridge { lambda: 1.0 }
                .fit(x.as_ref(), &[1.0, f64::NAN, 2.0])
                .is_err()
        );
        assert!(
            Ridge { lambda: -1.0 }
                .fit(x.as_ref(), &[1.0, 1.0, 2.0])
                .is_err()
        );
    }
}
