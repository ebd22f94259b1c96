//! The prior model (docs/DESIGN.md section 7, paper section II.C.c): stage-1 variables (Table 1)
//! → CATE of each treatment, and the mapping of the predicted CATEs of the SVs'
//! longitudinal speeds to the weights of eq. 41.

use std::path::Path;
use std::sync::Arc;

use cautraj_core::table::TABLE1_COLUMNS;
use cautraj_core::{DynRegressor, FeatureTable, Mat, MatRef, Predict};
use cautraj_learn::rng::SplitMix64;
use cautraj_learn::{AnyModel, ModelConfig, ModelKind, fit_model, kfold_assignment};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::PriorError;

/// Treatments whose CATE drives eq. 41, in the order FO, FT, BT.
pub const PRIOR_TREATMENTS: [&str; 3] = ["fo_vx2", "ft_vx2", "bt_vx2"];

/// Training settings of the prior.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PriorConfig {
    /// Feature columns (default: the 22 stage-1 columns of Table 1).
    pub features: Vec<String>,
    /// Model of the saved prior (default: gradient boosting with its defaults, 64 bins).
    pub model: ModelConfig,
    /// Models compared in the RMSE table (default: gbm, rf, svr with their defaults; the
    /// tree models with [`PRIOR_MAX_BINS`] bins).
    pub compare: Vec<ModelConfig>,
    /// Held-out share of the paper's split (default 0.25).
    pub test_fraction: f64,
    /// Folds of the cross-validated RMSE (default 5; 0 or 1 disables it).
    pub cv_folds: usize,
    /// Seed of the split, the folds and the tree models (default 2024).
    pub seed: u64,
}

/// Histogram bins of the prior's tree models. The tables have about 900 rows; on the
/// simulator's 920 cases 64 bins give the same 75/25 and 5-fold RMSE as learn's default 255
/// (every one of the 24 treatment × model cells within ±0.004, most identical to the shown
/// digits) at about 0.8 × the fitting time.
pub const PRIOR_MAX_BINS: usize = 64;

/// A model kind's defaults with the prior's bin count.
pub fn prior_model(kind: ModelKind) -> ModelConfig {
    match ModelConfig::default_for(kind) {
        ModelConfig::Gbm(mut p) => {
            p.max_bins = PRIOR_MAX_BINS;
            ModelConfig::Gbm(p)
        }
        ModelConfig::Rf(mut p) => {
            p.max_bins = PRIOR_MAX_BINS;
            ModelConfig::Rf(p)
        }
        ModelConfig::Svr(mut p) => {
            p.standardise_target = true;
            ModelConfig::Svr(p)
        }
    }
}

/// The (C, ε, γ·p) grid the prior searches for an SVR by 3-fold cross-validation on the
/// training rows (ε in units of the target's standard deviation, γ as a multiple of
/// 1/p for p features).
pub const SVR_GRID: ([f64; 3], [f64; 3], [f64; 3]) =
    ([1.0, 10.0, 100.0], [0.05, 0.1, 0.3], [0.5, 1.0, 2.0]);

/// An SVR configuration with a standardised target (the prior's, [`prior_model`]) with C,
/// ε and γ chosen by 3-fold cross-validation on `x`, `y` over [`SVR_GRID`] (lowest mean
/// RMSE; ties to the first grid point); any other model, and an SVR on the raw target, is
/// returned unchanged.
fn tune_svr(model: &ModelConfig, x: MatRef<'_>, y: &[f64], seed: u64) -> ModelConfig {
    let ModelConfig::Svr(base) = model else {
        return model.clone();
    };
    if !base.standardise_target {
        return model.clone();
    }
    let n = y.len();
    if n < 6 {
        return model.clone();
    }
    let folds = kfold_assignment(n, 3, seed ^ 0x5E7);
    let p = x.ncols().max(1) as f64;
    let (cs, es, gs) = SVR_GRID;
    let mut points: Vec<(f64, f64, f64)> = Vec::with_capacity(27);
    for c in cs {
        for e in es {
            for g in gs {
                points.push((c, e, g / p));
            }
        }
    }
    let score = |&(c, e, g): &(f64, f64, f64)| -> f64 {
        let cfg = ModelConfig::Svr(cautraj_learn::SvrParams {
            c,
            epsilon: e,
            gamma: Some(g),
            ..base.clone()
        });
        let mut total = 0.0;
        for f in 0..3 {
            let tr: Vec<usize> = (0..n).filter(|&i| folds[i] != f).collect();
            let te: Vec<usize> = (0..n).filter(|&i| folds[i] == f).collect();
            let ytr: Vec<f64> = tr.iter().map(|&i| y[i]).collect();
            let yte: Vec<f64> = te.iter().map(|&i| y[i]).collect();
            let Ok(m) = fit_model(&cfg, x.select_rows(&tr).as_ref(), &ytr) else {
                return f64::INFINITY;
            };
            let Ok(pr) = m.try_predict(x.select_rows(&te).as_ref()) else {
                return f64::INFINITY;
            };
            total += rmse(&pr, &yte);
        }
        total / 3.0
    };
    let scores: Vec<f64> = points.par_iter().map(score).collect();
    let best = (0..points.len())
        .min_by(|&a, &b| scores[a].total_cmp(&scores[b]))
        .unwrap_or(0);
    let (c, e, g) = points[best];
    ModelConfig::Svr(cautraj_learn::SvrParams {
        c,
        epsilon: e,
        gamma: Some(g),
        ..base.clone()
    })
}

impl Default for PriorConfig {
    fn default() -> Self {
        Self {
            features: TABLE1_COLUMNS.iter().map(|s| s.to_string()).collect(),
            model: prior_model(ModelKind::Gbm),
            compare: [ModelKind::Gbm, ModelKind::Rf, ModelKind::Svr]
                .into_iter()
                .map(prior_model)
                .collect(),
            test_fraction: 0.25,
            cv_folds: 5,
            seed: 2024,
        }
    }
}

impl PriorConfig {
    pub fn validate(&self) -> Result<(), PriorError> {
        if self.features.is_empty() {
            return Err(PriorError::Config("no feature columns".into()));
        }
        if !(self.test_fraction > 0.0 && self.test_fraction < 1.0) {
            return Err(PriorError::Config(format!(
                "test_fraction must be in (0, 1), got {}",
                self.test_fraction
            )));
        }
        Ok(())
    }
}

/// One row of the RMSE table: one treatment, one model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RmseRow {
    pub treatment: String,
    pub model: ModelKind,
    /// RMSE on the held-out 25 % after fitting on the 75 % (the paper's table).
    pub split_rmse: f64,
    /// Mean and standard deviation of the per-fold RMSE of K-fold cross-validation
    /// (`None` when disabled).
    pub cv_rmse: Option<f64>,
    pub cv_rmse_sd: Option<f64>,
    /// RMSE on the held-out rows of predicting the training mean (a no-skill reference).
    pub null_rmse: f64,
    /// Support vectors of the 75 % fit (SVR only).
    #[serde(default)]
    pub support_vectors: Option<usize>,
    /// The settings chosen by cross-validation on the training rows (SVR: C, ε in target
    /// standard deviations, γ), used for the split and the K-fold RMSE.
    #[serde(default)]
    pub tuned: Option<String>,
}

/// RMSE per treatment × model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RmseTable {
    pub n_train: usize,
    pub n_test: usize,
    pub cv_folds: usize,
    pub rows: Vec<RmseRow>,
}

impl RmseTable {
    /// Markdown rendering (treatment, model, split RMSE, CV RMSE ± sd, null RMSE).
    pub fn to_markdown(&self) -> String {
        let mut s = format!(
            "n_train = {}, n_test = {}, {}-fold CV\n\n| treatment | model | RMSE (75/25) | RMSE ({}-fold CV) | no-skill RMSE | support vectors | tuned |\n|---|---|---|---|---|---|---|\n",
            self.n_train, self.n_test, self.cv_folds, self.cv_folds
        );
        for r in &self.rows {
            let cv = match (r.cv_rmse, r.cv_rmse_sd) {
                (Some(m), Some(sd)) => format!("{m:.4} ± {sd:.4}"),
                _ => "-".into(),
            };
            s.push_str(&format!(
                "| {} | {} | {:.4} | {} | {:.4} | {} | {} |\n",
                r.treatment,
                r.model,
                r.split_rmse,
                cv,
                r.null_rmse,
                r.support_vectors.map_or("-".into(), |n| n.to_string()),
                r.tuned.as_deref().unwrap_or("-")
            ));
        }
        s
    }
}

/// Per-SV weights of eq. 41 for one lane change, in the order FO, FT, BT.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SvWeights {
    /// Normalised weights `w_i = |θ_i| / Σ|θ_k|` (uniform when all θ are zero).
    pub w: [f64; 3],
    /// `α_i = α_0 w_i` (position terms).
    pub alpha: [f64; 3],
    /// `β_i = β_0 w_i` (speed terms).
    pub beta: [f64; 3],
}

impl SvWeights {
    /// All-zero weights: the causal planner reduces to the baseline.
    pub fn zero() -> Self {
        Self {
            w: [0.0; 3],
            alpha: [0.0; 3],
            beta: [0.0; 3],
        }
    }
    /// Uniform `w_i = 1/3` with gains `α_0`, `β_0`.
    pub fn uniform(alpha0: f64, beta0: f64) -> Self {
        Self::from_theta([0.0; 3], alpha0, beta0)
    }
    /// eq. 41 weights from predicted CATEs: `w_i = |θ_i| / Σ_k |θ_k|` (uniform 1/3 when
    /// the sum is zero or not finite), `α_i = α_0 w_i`, `β_i = β_0 w_i`. Negative or
    /// non-finite gains are treated as 0, so every weight is finite and non-negative.
    pub fn from_theta(theta: [f64; 3], alpha0: f64, beta0: f64) -> Self {
        let a = theta.map(|t| if t.is_finite() { t.abs() } else { 0.0 });
        let sum: f64 = a.iter().sum();
        let w = if sum > 0.0 && sum.is_finite() {
            a.map(|x| x / sum)
        } else {
            [1.0 / 3.0; 3]
        };
        let g = |x: f64| if x.is_finite() && x > 0.0 { x } else { 0.0 };
        let (a0, b0) = (g(alpha0), g(beta0));
        Self {
            w,
            alpha: w.map(|x| a0 * x),
            beta: w.map(|x| b0 * x),
        }
    }
    pub fn is_zero(&self) -> bool {
        self.alpha.iter().chain(&self.beta).all(|&x| x == 0.0)
    }
}

/// A trained prior: one model per SV speed treatment plus the gains of eq. 41.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PriorWeights {
    /// Feature columns, in model order.
    pub features: Vec<String>,
    /// Model settings used to fit `models`.
    pub model: ModelConfig,
    /// Treatments predicted (FO, FT, BT longitudinal speeds).
    pub treatments: Vec<String>,
    /// The fitted models, one per treatment (empty when `custom` holds them).
    pub models: Vec<AnyModel>,
    /// The models in place of `models` when the prior was fitted by a regressor of the
    /// caller's own ([`train_prior_with`]); kept in memory only ([`PriorWeights::save`]
    /// refuses such a prior).
    #[serde(skip)]
    pub custom: Option<CustomModels>,
    /// Gains of eq. 41 (`α_i = α_0 w_i`, `β_i = β_0 w_i`).
    pub alpha0: f64,
    pub beta0: f64,
    /// Result of the gain grid search, when one was run.
    pub tuning: Option<crate::evaluate::GainSearch>,
}

/// Prior models fitted by a regressor of the caller's own, one per treatment.
#[derive(Clone)]
pub struct CustomModels {
    /// The regressor's name ([`DynRegressor::regressor_name`]).
    pub name: String,
    pub models: Vec<Arc<dyn Predict>>,
}

impl std::fmt::Debug for CustomModels {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CustomModels")
            .field("name", &self.name)
            .field("models", &self.models.len())
            .finish()
    }
}

/// Equal when the names agree and every model is the same instance.
impl PartialEq for CustomModels {
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name
            && self.models.len() == other.models.len()
            && self
                .models
                .iter()
                .zip(&other.models)
                .all(|(a, b)| Arc::ptr_eq(a, b))
    }
}

/// Default gains before any grid search.
pub const DEFAULT_ALPHA0: f64 = 1.0;
pub const DEFAULT_BETA0: f64 = 1.0;

impl PriorWeights {
    /// Predicted CATEs `[θ_FO, θ_FT, θ_BT]` of every row of `table`.
    pub fn predict_table(&self, table: &FeatureTable) -> Result<Vec<[f64; 3]>, PriorError> {
        let x = features_matrix(table, &self.features)?;
        self.predict_matrix(x.as_ref())
    }

    /// Predicted CATEs for one feature row (columns in [`PriorWeights::features`] order).
    pub fn predict_row(&self, row: &[f64]) -> Result<[f64; 3], PriorError> {
        let x = MatRef::from_row_major(1, row.len(), row)
            .map_err(|e| PriorError::Config(e.to_string()))?;
        Ok(self.predict_matrix(x)?[0])
    }

    fn predict_matrix(&self, x: MatRef<'_>) -> Result<Vec<[f64; 3]>, PriorError> {
        let count = self
            .custom
            .as_ref()
            .map_or(self.models.len(), |c| c.models.len());
        if count != 3 || self.treatments.len() != 3 {
            return Err(PriorError::Config(format!(
                "a prior needs 3 models (FO, FT, BT), got {count}"
            )));
        }
        let mut cols = Vec::with_capacity(3);
        for (k, t) in self.treatments.iter().enumerate() {
            let p = match &self.custom {
                None => self.models[k]
                    .try_predict(x)
                    .map_err(|source| PriorError::Fit {
                        target: t.clone(),
                        source,
                    })?,
                Some(c) => {
                    let p = c.models[k].predict(x);
                    if p.len() != x.nrows() {
                        return Err(PriorError::Config(format!(
                            "{} predicted {} rows of theta_{t} for {}",
                            c.name,
                            p.len(),
                            x.nrows()
                        )));
                    }
                    p
                }
            };
            if let Some(row) = p.iter().position(|v| !v.is_finite()) {
                return Err(PriorError::NonFinite {
                    column: format!("predicted theta_{t}"),
                    row,
                });
            }
            cols.push(p);
        }
        Ok((0..x.nrows())
            .map(|i| [cols[0][i], cols[1][i], cols[2][i]])
            .collect())
    }

    /// eq. 41 weights for predicted CATEs with this prior's gains.
    pub fn weights(&self, theta: [f64; 3]) -> SvWeights {
        SvWeights::from_theta(theta, self.alpha0, self.beta0)
    }

    pub fn to_json(&self) -> Result<String, PriorError> {
        if let Some(c) = &self.custom {
            return Err(PriorError::Config(format!(
                "a prior fitted by a regressor of the caller's own ({}) is kept in memory only and cannot be saved",
                c.name
            )));
        }
        Ok(serde_json::to_string(self)?)
    }
    pub fn from_json(s: &str) -> Result<Self, PriorError> {
        let p: PriorWeights = serde_json::from_str(s)?;
        if p.models.len() != 3 || p.treatments.len() != 3 || p.features.is_empty() {
            return Err(PriorError::Config(
                "prior file must hold 3 models, 3 treatments and the feature names".into(),
            ));
        }
        Ok(p)
    }
    /// Writes the prior as JSON (temporary file in the same directory, then rename).
    pub fn save(&self, path: &Path) -> Result<(), PriorError> {
        write_atomic(path, self.to_json()?.as_bytes())
    }
    pub fn load(path: &Path) -> Result<Self, PriorError> {
        let s = std::fs::read_to_string(path).map_err(|e| PriorError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_json(&s)
    }
}

/// Writes `bytes` to `path` through a temporary sibling file and a rename.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), PriorError> {
    let io = |e: std::io::Error| PriorError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    std::fs::create_dir_all(cautraj_io::folder_of(path)).map_err(io)?;
    cautraj_io::write_bytes(path, bytes).map_err(io)
}

/// Feature matrix of `names`, checking presence and finiteness.
pub fn features_matrix(table: &FeatureTable, names: &[String]) -> Result<Mat, PriorError> {
    for n in names {
        let c = table
            .column(n)
            .map_err(|_| PriorError::MissingColumn(n.clone()))?;
        if let Some(row) = c.iter().position(|v| !v.is_finite()) {
            return Err(PriorError::NonFinite {
                column: n.clone(),
                row,
            });
        }
    }
    let refs: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
    table
        .matrix(&refs)
        .map_err(|e| PriorError::Config(e.to_string()))
}

/// The CATE columns of `cate` by treatment: `theta_<T>` (as written by
/// `cautraj_causal::Analysis::cate_table`) or a bare treatment name; `lower_`/`upper_`
/// columns are skipped.
fn cate_targets(
    cate: &[(String, Vec<f64>)],
    n: usize,
) -> Result<Vec<(String, &[f64])>, PriorError> {
    let mut out: Vec<(String, &[f64])> = Vec::new();
    for (name, v) in cate {
        if name.starts_with("lower_") || name.starts_with("upper_") {
            continue;
        }
        let t = name.strip_prefix("theta_").unwrap_or(name).to_string();
        if v.len() != n {
            return Err(PriorError::Length {
                name: name.clone(),
                got: v.len(),
                expected: n,
            });
        }
        if let Some(row) = v.iter().position(|x| !x.is_finite()) {
            return Err(PriorError::NonFinite {
                column: name.clone(),
                row,
            });
        }
        if out.iter().all(|(o, _)| *o != t) {
            out.push((t, v.as_slice()));
        }
    }
    Ok(out)
}

fn rmse(a: &[f64], b: &[f64]) -> f64 {
    if a.is_empty() {
        return 0.0;
    }
    (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
}

/// Seeded 75/25 split: `(train, test)` row indices, each sorted.
pub fn train_test_split(n: usize, test_fraction: f64, seed: u64) -> (Vec<usize>, Vec<usize>) {
    let mut order: Vec<usize> = (0..n).collect();
    SplitMix64::stream(seed, 0x5EED_7E57).shuffle(&mut order);
    let n_test = ((n as f64 * test_fraction).round() as usize)
        .clamp(usize::from(n > 1), n.saturating_sub(1));
    let mut test = order[..n_test].to_vec();
    let mut train = order[n_test..].to_vec();
    test.sort_unstable();
    train.sort_unstable();
    (train, test)
}

fn fit(cfg: &ModelConfig, x: MatRef<'_>, y: &[f64], target: &str) -> Result<AnyModel, PriorError> {
    fit_model(cfg, x, y).map_err(|source| PriorError::Fit {
        target: target.to_string(),
        source,
    })
}

fn predict(m: &AnyModel, x: MatRef<'_>, target: &str) -> Result<Vec<f64>, PriorError> {
    m.try_predict(x).map_err(|source| PriorError::Fit {
        target: target.to_string(),
        source,
    })
}

fn split_and_cv(
    model: &ModelConfig,
    x: &Mat,
    y: &[f64],
    target: &str,
    cfg: &PriorConfig,
    train: &[usize],
    test: &[usize],
) -> Result<RmseRow, PriorError> {
    let xt = x.as_ref().select_rows(train);
    let yt: Vec<f64> = train.iter().map(|&i| y[i]).collect();
    let xv = x.as_ref().select_rows(test);
    let yv: Vec<f64> = test.iter().map(|&i| y[i]).collect();
    // an SVR's C, ε and γ are chosen on the training rows only
    let model = &tune_svr(model, xt.as_ref(), &yt, cfg.seed);
    let tuned = match model {
        ModelConfig::Svr(p) if p.standardise_target => Some(format!(
            "C {}, ε {} sd, γ {:.4}",
            p.c,
            p.epsilon,
            p.gamma.unwrap_or(f64::NAN)
        )),
        _ => None,
    };
    let m = fit(model, xt.as_ref(), &yt, target)?;
    let support_vectors = match &m {
        AnyModel::Svr(s) => Some(s.n_support()),
        _ => None,
    };
    let split_rmse = rmse(&predict(&m, xv.as_ref(), target)?, &yv);
    let mean = yt.iter().sum::<f64>() / yt.len().max(1) as f64;
    let null_rmse = rmse(&vec![mean; yv.len()], &yv);
    let (cv_rmse, cv_rmse_sd) = if cfg.cv_folds >= 2 && cfg.cv_folds <= y.len() {
        let folds = kfold_assignment(y.len(), cfg.cv_folds, cfg.seed ^ 0xC0FF);
        let mut per = Vec::with_capacity(cfg.cv_folds);
        for f in 0..cfg.cv_folds {
            let tr: Vec<usize> = (0..y.len()).filter(|&i| folds[i] != f).collect();
            let te: Vec<usize> = (0..y.len()).filter(|&i| folds[i] == f).collect();
            if tr.is_empty() || te.is_empty() {
                continue;
            }
            let m = fit(
                model,
                x.as_ref().select_rows(&tr).as_ref(),
                &tr.iter().map(|&i| y[i]).collect::<Vec<_>>(),
                target,
            )?;
            let p = predict(&m, x.as_ref().select_rows(&te).as_ref(), target)?;
            per.push(rmse(&p, &te.iter().map(|&i| y[i]).collect::<Vec<_>>()));
        }
        let k = per.len().max(1) as f64;
        let m = per.iter().sum::<f64>() / k;
        let sd = (per.iter().map(|r| (r - m).powi(2)).sum::<f64>() / (k - 1.0).max(1.0)).sqrt();
        (Some(m), Some(sd))
    } else {
        (None, None)
    };
    Ok(RmseRow {
        treatment: target.to_string(),
        model: model.kind(),
        split_rmse,
        cv_rmse,
        cv_rmse_sd,
        null_rmse,
        support_vectors,
        tuned,
    })
}

/// Trains the prior: features = `cfg.features` of `table` (Table 1 stage-1 columns by
/// default), targets = the per-row CATE columns in `cate` (`theta_<T>` or `<T>`). Returns
/// the prior (one `cfg.model` per FO/FT/BT speed treatment, fitted on all rows, default
/// gains [`DEFAULT_ALPHA0`], [`DEFAULT_BETA0`]) and the RMSE table of every treatment in
/// `cate` × every model of `cfg.compare` (75/25 split and K-fold CV, seeded).
pub fn train_prior(
    table: &FeatureTable,
    cate: &[(String, Vec<f64>)],
    cfg: &PriorConfig,
) -> Result<(PriorWeights, RmseTable), PriorError> {
    train_prior_with(table, cate, cfg, None)
}

/// [`train_prior`] with the prior's three models fitted by `model`, any regressor, in
/// place of `cfg.model` (`None`: `cfg.model`). The RMSE table still compares the models
/// of `cfg.compare`; a prior of a custom regressor lives in memory only
/// ([`PriorWeights::custom`]).
pub fn train_prior_with(
    table: &FeatureTable,
    cate: &[(String, Vec<f64>)],
    cfg: &PriorConfig,
    model: Option<&dyn DynRegressor>,
) -> Result<(PriorWeights, RmseTable), PriorError> {
    cfg.validate()?;
    let n = table.nrows();
    if n < 4 {
        return Err(PriorError::NoCases(format!(
            "the prior needs at least 4 rows, got {n}"
        )));
    }
    let x = features_matrix(table, &cfg.features)?;
    let targets = cate_targets(cate, n)?;
    for t in PRIOR_TREATMENTS {
        if targets.iter().all(|(o, _)| o != t) {
            return Err(PriorError::MissingColumn(format!("theta_{t}")));
        }
    }
    let seeded = |m: &ModelConfig| m.clone().with_seed(cfg.seed);
    let (train, test) = train_test_split(n, cfg.test_fraction, cfg.seed);
    let jobs: Vec<(usize, usize)> = (0..targets.len())
        .flat_map(|t| (0..cfg.compare.len()).map(move |m| (t, m)))
        .collect();
    let rows = jobs
        .par_iter()
        .map(|&(t, m)| {
            split_and_cv(
                &seeded(&cfg.compare[m]),
                &x,
                targets[t].1,
                &targets[t].0,
                cfg,
                &train,
                &test,
            )
        })
        .collect::<Result<Vec<_>, _>>()?;
    let target_of = |t: &str| {
        targets
            .iter()
            .find(|(o, _)| o == t)
            .map(|(_, y)| *y)
            .unwrap_or(&[])
    };
    let config = seeded(&cfg.model);
    let (models, custom) = match model {
        None => (
            PRIOR_TREATMENTS
                .par_iter()
                .map(|t| fit(&config, x.as_ref(), target_of(t), t))
                .collect::<Result<Vec<_>, _>>()?,
            None,
        ),
        Some(m) => {
            let fitted = PRIOR_TREATMENTS
                .par_iter()
                .map(|t| {
                    m.fit_boxed(x.as_ref(), target_of(t))
                        .map(Arc::from)
                        .map_err(|source| PriorError::Fit {
                            target: t.to_string(),
                            source,
                        })
                })
                .collect::<Result<Vec<Arc<dyn Predict>>, _>>()?;
            (
                Vec::new(),
                Some(CustomModels {
                    name: m.regressor_name(),
                    models: fitted,
                }),
            )
        }
    };
    Ok((
        PriorWeights {
            features: cfg.features.clone(),
            model: config,
            treatments: PRIOR_TREATMENTS.iter().map(|s| s.to_string()).collect(),
            models,
            custom,
            alpha0: DEFAULT_ALPHA0,
            beta0: DEFAULT_BETA0,
            tuning: None,
        },
        RmseTable {
            n_train: train.len(),
            n_test: test.len(),
            cv_folds: if cfg.cv_folds >= 2 { cfg.cv_folds } else { 0 },
            rows,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use cautraj_learn::GbmParams;
    use proptest::prelude::*;

    pub(crate) fn synthetic_table(n: usize, seed: u64) -> (FeatureTable, Vec<(String, Vec<f64>)>) {
        let mut rng = SplitMix64::new(seed);
        let mut t = FeatureTable::new();
        let mut cols = Vec::new();
        for name in TABLE1_COLUMNS {
            let c: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
            t.push_column(name, c.clone()).unwrap();
            cols.push(c);
        }
        let cate = vec![
            (
                "theta_fo_vx2".to_string(),
                (0..n).map(|i| 0.5 * cols[0][i] + 0.1).collect(),
            ),
            ("lower_fo_vx2".to_string(), vec![0.0; n]),
            (
                "theta_ft_vx2".to_string(),
                (0..n).map(|i| -cols[9][i]).collect(),
            ),
            (
                "theta_bt_vx2".to_string(),
                (0..n).map(|i| 0.2 * cols[13][i].powi(2)).collect(),
            ),
        ];
        (t, cate)
    }

    pub(crate) fn small_cfg() -> PriorConfig {
        let gbm = ModelConfig::Gbm(GbmParams {
            n_trees: 30,
            learning_rate: 0.2,
            max_depth: 3,
            ..GbmParams::default()
        });
        PriorConfig {
            model: gbm.clone(),
            compare: vec![gbm, ModelConfig::default_for(ModelKind::Svr)],
            cv_folds: 3,
            ..PriorConfig::default()
        }
    }

    #[test]
    fn the_svr_learns_cate_sized_targets_that_an_absolute_epsilon_flattens() {
        // targets of the size of raw CATEs (10^-2): with ε = 0.1 in target units every row
        // lies inside the tube and the SVR predicts a constant, no better than no skill
        let (t, cate) = synthetic_table(240, 5);
        let small: Vec<(String, Vec<f64>)> = cate
            .into_iter()
            .map(|(k, v)| (k, v.into_iter().map(|x| 0.01 * x).collect()))
            .collect();
        let run = |svr: ModelConfig| {
            let cfg = PriorConfig {
                compare: vec![svr],
                cv_folds: 0,
                ..small_cfg()
            };
            let (_, table) = train_prior(&t, &small, &cfg).unwrap();
            table
                .rows
                .into_iter()
                .find(|r| r.treatment == "fo_vx2")
                .unwrap()
        };
        let raw = run(ModelConfig::default_for(ModelKind::Svr));
        assert!(raw.split_rmse >= 0.9 * raw.null_rmse, "{raw:?}");
        assert_eq!(raw.support_vectors, Some(0));
        assert_eq!(raw.tuned, None);
        // the prior's SVR: standardised target, C, ε and γ by cross-validation
        let ours = run(prior_model(ModelKind::Svr));
        assert!(ours.split_rmse < 0.5 * ours.null_rmse, "{ours:?}");
        assert!(ours.support_vectors.is_some_and(|k| k > 0));
        assert!(ours.tuned.as_deref().is_some_and(|s| s.starts_with('C')));
    }

    #[test]
    fn trains_reports_and_reloads_identically() {
        let (t, cate) = synthetic_table(120, 3);
        let (prior, table) = train_prior(&t, &cate, &small_cfg()).unwrap();
        // 3 treatments (lower_ skipped) × 2 models
        assert_eq!(table.rows.len(), 6);
        assert_eq!(table.n_test, 30);
        let ft_gbm = table
            .rows
            .iter()
            .find(|r| r.treatment == "ft_vx2" && r.model == ModelKind::Gbm)
            .unwrap();
        // a learnable target: better than predicting the mean
        assert!(ft_gbm.split_rmse < 0.8 * ft_gbm.null_rmse, "{ft_gbm:?}");
        assert!(ft_gbm.cv_rmse.unwrap() < ft_gbm.null_rmse);
        assert!(table.to_markdown().contains("ft_vx2"));
        let p1 = prior.predict_table(&t).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("prior.json");
        prior.save(&path).unwrap();
        let back = PriorWeights::load(&path).unwrap();
        assert_eq!(back, prior);
        let p2 = back.predict_table(&t).unwrap();
        assert_eq!(p1, p2, "identical predictions after reload");
        // deterministic for the seed
        let (again, table2) = train_prior(&t, &cate, &small_cfg()).unwrap();
        assert_eq!(again, prior);
        assert_eq!(table2, table);
        // single row prediction agrees with the table prediction
        let row: Vec<f64> = TABLE1_COLUMNS
            .iter()
            .map(|c| t.column(c).unwrap()[5])
            .collect();
        assert_eq!(prior.predict_row(&row).unwrap(), p1[5]);
    }

    #[test]
    fn missing_and_bad_inputs_are_errors() {
        let (t, mut cate) = synthetic_table(40, 4);
        let cfg = small_cfg();
        let short = vec![cate[0].clone()];
        assert!(matches!(
            train_prior(&t, &short, &cfg),
            Err(PriorError::MissingColumn(_))
        ));
        cate[2].1[3] = f64::NAN;
        assert!(matches!(
            train_prior(&t, &cate, &cfg),
            Err(PriorError::NonFinite { .. })
        ));
        cate[2].1.pop();
        assert!(matches!(
            train_prior(&t, &cate, &cfg),
            Err(PriorError::Length { .. })
        ));
        let bad = PriorConfig {
            test_fraction: 1.5,
            ..small_cfg()
        };
        assert!(train_prior(&t, &cate, &bad).is_err());
        assert!(PriorWeights::from_json("{}").is_err());
    }

    #[test]
    fn split_is_seeded_and_partitions() {
        let (a, b) = train_test_split(100, 0.25, 9);
        assert_eq!(b.len(), 25);
        let mut all: Vec<usize> = a.iter().chain(&b).copied().collect();
        all.sort_unstable();
        assert_eq!(all, (0..100).collect::<Vec<_>>());
        assert_eq!(train_test_split(100, 0.25, 9), (a, b));
    }

    #[test]
    fn uniform_when_all_zero() {
        let w = SvWeights::from_theta([0.0; 3], 2.0, 4.0);
        assert_eq!(w.w, [1.0 / 3.0; 3]);
        assert!((w.alpha.iter().sum::<f64>() - 2.0).abs() < 1e-12);
        assert!((w.beta.iter().sum::<f64>() - 4.0).abs() < 1e-12);
        assert!(SvWeights::zero().is_zero());
        assert!(SvWeights::from_theta([1.0, -2.0, 1.0], 0.0, 0.0).is_zero());
        assert_eq!(
            SvWeights::from_theta([1.0, -2.0, 1.0], 1.0, 1.0).w,
            [0.25, 0.5, 0.25]
        );
    }

    proptest! {
        #[test]
        fn weights_non_negative_and_sum_to_gains(
            th in proptest::array::uniform3(prop_oneof![Just(0.0), -1e6f64..1e6, Just(f64::NAN)]),
            a0 in 0.0f64..100.0,
            b0 in 0.0f64..100.0,
        ) {
            let w = SvWeights::from_theta(th, a0, b0);
            prop_assert!(w.w.iter().all(|&x| x.is_finite() && x >= 0.0));
            prop_assert!((w.w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            prop_assert!(w.alpha.iter().all(|&x| x >= 0.0));
            prop_assert!(w.beta.iter().all(|&x| x >= 0.0));
            prop_assert!((w.alpha.iter().sum::<f64>() - a0).abs() <= 1e-12 * a0.max(1.0));
            prop_assert!((w.beta.iter().sum::<f64>() - b0).abs() <= 1e-12 * b0.max(1.0));
            // larger |θ| never gets a smaller weight
            for i in 0..3 { for j in 0..3 {
                let (ai, aj) = (th[i].abs(), th[j].abs());
                if ai.is_finite() && aj.is_finite() && ai > aj {
                    prop_assert!(w.w[i] >= w.w[j]);
                }
            }}
        }
    }
}
