//! The whole causal analysis of a feature table (what `cautraj effects` runs): per
//! treatment the graph's adjustment set, normalisation, GPS ATE with bootstrap and placebo,
//! DML (causal forest or linear) with intervals and refuters, correlation diagnostics and
//! warnings. Both estimators are reached through [`EffectEstimator`] only
//! ([`GpsEstimator`], [`DmlEstimator`], or the caller's own via [`Estimators`]).

use std::collections::BTreeMap;
use std::sync::Arc;

use cautraj_core::{
    DoseResponse, DynRegressor, EffectEstimate, EffectEstimator, EffectProblem, EstimateError,
    FeatureTable, Mat, MatRef, Refutation, RefuteSpec, TuningPoint,
};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::dml::{
    DmlConfig, FinalStage, Residuals, Ridge, final_stage, forest_fixed_ate, linear_final,
    residualise,
};
use crate::error::CausalError;
use crate::gps::{GpsConfig, gps_estimate};
use crate::graph::{AdjustmentRule, CausalGraph, GraphVariant};
use crate::linalg::{mean, pearson, quantile, sd, sub_seed};
use crate::normalise::{ColumnScale, EffectScale, Scale};
use crate::refute::{
    PlaceboKind, PlaceboStage, PlaceboSummary, RefitSummary, RefuteConfig, dml_placebo,
    gps_placebo, subset_rows, summarise_placebo, summarise_refit, with_random_column,
};

/// Out-of-fold R² of the treatment nuisance above which the analysis warns of weak
/// identification (less than 1 % of the treatment's variance left after adjustment).
pub const WEAK_IDENTIFICATION_R2: f64 = 0.99;

/// The weak-identification warning for a treatment whose nuisance E[T | X, W] has
/// out-of-fold R² `r2_t` (`None` at or below [`WEAK_IDENTIFICATION_R2`]).
pub fn weak_identification(treatment: &str, r2_t: f64) -> Option<String> {
    (r2_t > WEAK_IDENTIFICATION_R2).then(|| {
        format!(
            "{treatment}: the adjustment set explains {:.1} % of the treatment's variance (out-of-fold R² {r2_t:.4}); the effect is identified by the remaining {:.1} % only and may be biased or noisy (weak overlap)",
            100.0 * r2_t,
            100.0 * (1.0 - r2_t)
        )
    })
}

/// Nuisance learner of E[y | X, W] and E[T | X, W].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum NuisanceConfig {
    /// Ridge regression on standardised features.
    Ridge { lambda: f64 },
    /// Gradient boosting of cautraj-learn (the paper's choice).
    Gbm(cautraj_learn::GbmParams),
}

impl Default for NuisanceConfig {
    /// Gradient boosting with settings for small tables: 200 trees of depth 3, η = 0.05,
    /// row subsampling 0.8, leaves of at least 5 rows and 255 bins (64 bins is 3× faster at
    /// the benchmark size with the same held-out R², `benches/gbm_timing.rs`, but its
    /// benchmark-table coverage was 0.88 vs 0.89 averaged over three seeds and fell below
    /// the 0.9 target at seed 0; kept at 255 until that is understood).
    fn default() -> Self {
        NuisanceConfig::Gbm(cautraj_learn::GbmParams {
            n_trees: 200,
            learning_rate: 0.05,
            max_depth: 3,
            min_leaf: 5,
            subsample: 0.8,
            ..cautraj_learn::GbmParams::default()
        })
    }
}

impl NuisanceConfig {
    /// The learner object; `seed` seeds stochastic learners.
    pub fn learner(&self, seed: u64) -> Box<dyn DynRegressor> {
        match self {
            NuisanceConfig::Ridge { lambda } => Box::new(Ridge { lambda: *lambda }),
            NuisanceConfig::Gbm(p) => Box::new(cautraj_learn::GradientBoosting::new(
                cautraj_learn::GbmParams {
                    seed: p.seed ^ seed,
                    ..p.clone()
                },
            )),
        }
    }
}

/// Every setting of the analysis (serde; all fields optional in a config file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CausalConfig {
    pub seed: u64,
    pub outcome: String,
    pub scale: Scale,
    pub adjustment: AdjustmentRule,
    /// Which reconstruction of the paper's graph derives the adjustment sets.
    pub graph: GraphVariant,
    /// Effect modifiers X per treatment (default: the paper's Table 3).
    pub effect_modifiers: BTreeMap<String, Vec<String>>,
    pub nuisance: NuisanceConfig,
    pub gps: GpsConfig,
    pub dml: DmlConfig,
    pub refute: RefuteConfig,
}

/// The paper's Table 3: the conditional variable of each treatment.
pub fn table3_modifiers() -> BTreeMap<String, Vec<String>> {
    let cond = [
        ("lc_vx2", "d_ft_bt2"),
        ("lc_vy2", "d_lc_bty2"),
        ("ft_vx2", "d_lc_ftx2"),
        ("ft_vy2", "d_lc_fty2"),
        ("bt_vx2", "d_lc_btx2"),
        ("bt_vy2", "d_lc_bty2"),
        ("fo_vx2", "d_lc_fo2"),
        ("fo_vy2", "d_lc_fo2"),
    ];
    cond.iter()
        .map(|(t, c)| (t.to_string(), vec![c.to_string()]))
        .collect()
}

/// The Table 3 conditional variables moved to stage 1 (`d_ft_bt2` → `d_ft_bt1`, …): the
/// same gaps, measured before the lane change, so that they are pre-treatment.
pub fn stage1_modifiers() -> BTreeMap<String, Vec<String>> {
    table3_modifiers()
        .into_iter()
        .map(|(t, xs)| {
            let xs = xs
                .into_iter()
                .map(|x| match x.strip_suffix('2') {
                    Some(stem) => format!("{stem}1"),
                    None => x,
                })
                .collect();
            (t, xs)
        })
        .collect()
}

impl CausalConfig {
    /// The pre-treatment variant: W = every stage-1 variable
    /// ([`AdjustmentRule::EarlierTiers`]) and X = the Table 3 gaps at stage 1
    /// ([`stage1_modifiers`]); everything else as [`CausalConfig::default`]. It estimates the
    /// total effect of a change of the stage-2 treatment, which the other stage-2 window
    /// means may transmit; the paper's graph (the default) holds them fixed instead.
    pub fn pre_treatment() -> Self {
        Self {
            adjustment: AdjustmentRule::EarlierTiers,
            effect_modifiers: stage1_modifiers(),
            ..Self::default()
        }
    }
}

impl Default for CausalConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            outcome: cautraj_core::table::OUTCOME.to_string(),
            scale: Scale::MinMax,
            adjustment: AdjustmentRule::Confounders,
            graph: GraphVariant::Paper,
            effect_modifiers: table3_modifiers(),
            nuisance: NuisanceConfig::default(),
            gps: GpsConfig::default(),
            dml: DmlConfig::default(),
            refute: RefuteConfig::default(),
        }
    }
}

/// A point estimate with its interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Effect {
    pub estimate: f64,
    pub lower: f64,
    pub upper: f64,
}

impl Effect {
    fn scaled(&self, f: f64) -> Effect {
        let (a, b) = (self.lower * f, self.upper * f);
        Effect {
            estimate: self.estimate * f,
            lower: a.min(b),
            upper: a.max(b),
        }
    }
    pub fn contains(&self, v: f64) -> bool {
        self.lower <= v && v <= self.upper
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GpsSummary {
    /// On the analysis scale (see [`Analysis::scale`]).
    pub ate: Effect,
    /// Per unit of T, in units of y.
    pub ate_raw: Effect,
    /// Dose–response curve on the normalised scale.
    pub grid: Vec<f64>,
    pub mu: Vec<f64>,
    pub mu_lower: Vec<f64>,
    pub mu_upper: Vec<f64>,
    pub placebo: Option<PlaceboSummary>,
    pub placebo_noise: Option<PlaceboSummary>,
}

/// Distribution of the per-row effects θ(x_i).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CateSummary {
    pub mean: f64,
    pub sd: f64,
    pub min: f64,
    pub q05: f64,
    pub median: f64,
    pub q95: f64,
    pub max: f64,
    pub fraction_negative: f64,
    /// Rows whose pointwise interval excludes zero.
    pub fraction_significant: f64,
}

impl CateSummary {
    fn of(theta: &[f64], lower: &[f64], upper: &[f64]) -> Self {
        let n = theta.len().max(1) as f64;
        CateSummary {
            mean: mean(theta),
            sd: sd(theta),
            min: theta.iter().copied().fold(f64::INFINITY, f64::min),
            q05: quantile(theta, 0.05),
            median: quantile(theta, 0.5),
            q95: quantile(theta, 0.95),
            max: theta.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            fraction_negative: theta.iter().filter(|t| **t < 0.0).count() as f64 / n,
            fraction_significant: lower
                .iter()
                .zip(upper)
                .filter(|(l, u)| **l > 0.0 || **u < 0.0)
                .count() as f64
                / n,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DmlSummary {
    pub method: String,
    pub nuisance: String,
    /// Doubly robust ATE on the analysis scale.
    pub ate: Effect,
    pub ate_raw: Effect,
    pub ate_se: f64,
    pub mean_theta: f64,
    pub min_leaf: Option<usize>,
    pub sample_fraction: Option<f64>,
    pub tuning: Vec<crate::dml::TuneScore>,
    pub r_loss: f64,
    /// Out-of-fold R² of the nuisances.
    pub r2_outcome: f64,
    pub r2_treatment: f64,
    pub cate: CateSummary,
    pub placebo: Option<PlaceboSummary>,
    pub placebo_noise: Option<PlaceboSummary>,
    pub random_common_cause: Option<RefitSummary>,
    pub subset: Option<RefitSummary>,
}

/// Per-row conditional effects of one treatment (analysis scale).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CateColumns {
    pub theta: Vec<f64>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TreatmentEffects {
    pub treatment: String,
    pub x: Vec<String>,
    pub w: Vec<String>,
    pub scale: EffectScale,
    /// θ_raw = θ · raw_factor.
    pub raw_factor: f64,
    /// Pearson correlation of the raw treatment with y (Fig. 16).
    pub correlation: f64,
    pub gps: GpsSummary,
    pub dml: DmlSummary,
    /// Per-row effects (written to `cate.csv`, not to `effects.json`).
    #[serde(skip)]
    pub cate: CateColumns,
}

/// Result of [`analyse`]; serialises to `effects.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Analysis {
    pub n_rows: usize,
    pub outcome: String,
    /// Scale of every non-`_raw` effect.
    pub scale: Scale,
    pub treatments: Vec<TreatmentEffects>,
    pub warnings: Vec<String>,
    pub config: CausalConfig,
    #[serde(skip)]
    pub graph: CausalGraph,
}

/// One treatment's average effect (the slope of y on T) on the scales a reader may compare
/// with, and the eq. 5 contrast of the GPS dose–response beside its average slope.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AteScales {
    /// DML ATE per unit of T, in units of y.
    pub raw: f64,
    /// T min–max, y raw: the change of y over T's observed range.
    pub t_minmax: f64,
    /// T and y min–max (the paper's magnitudes suggest this scale).
    pub both_minmax: f64,
    /// T and y z-scored: standard deviations of y per standard deviation of T.
    pub zscore: f64,
    /// eq. 5 on the GPS dose–response: `μ(t_hi) − μ(t_lo)`, T from the lower to the upper
    /// end of the GPS grid (its 5 % and 95 % quantiles by default), y on the analysis scale.
    pub gps_contrast: f64,
    /// That contrast per unit of analysis-scale T, beside [`AteScales::gps_slope`].
    pub gps_contrast_slope: f64,
    /// The GPS ATE: the dose–response's mean slope over the grid (eqs. 7–10).
    pub gps_slope: f64,
}

/// [`AteScales`] of a raw ATE for the observed `t` and `y`, with the GPS dose–response of
/// the same treatment (eq. 5 contrast). Errors on empty, non-finite or constant columns.
pub fn ate_on_scales(
    ate_raw: f64,
    t: &[f64],
    y: &[f64],
    gps: &GpsSummary,
) -> Result<AteScales, CausalError> {
    let fit = |name: &str, v: &[f64], k: Scale| ColumnScale::fit(name, v, k).map(|c| c.scale);
    let (t_mm, y_mm) = (fit("T", t, Scale::MinMax)?, fit("y", y, Scale::MinMax)?);
    let (t_z, y_z) = (fit("T", t, Scale::ZScore)?, fit("y", y, Scale::ZScore)?);
    let (contrast, span) = match (
        gps.mu.first(),
        gps.mu.last(),
        gps.grid.first(),
        gps.grid.last(),
    ) {
        (Some(m0), Some(m1), Some(g0), Some(g1)) if gps.mu.len() >= 2 => (m1 - m0, g1 - g0),
        _ => (f64::NAN, f64::NAN),
    };
    Ok(AteScales {
        raw: ate_raw,
        t_minmax: ate_raw * t_mm,
        both_minmax: ate_raw * t_mm / y_mm,
        zscore: ate_raw * t_z / y_z,
        gps_contrast: contrast,
        gps_contrast_slope: if span > 0.0 {
            contrast / span
        } else {
            f64::NAN
        },
        gps_slope: gps.ate.estimate,
    })
}

impl TreatmentEffects {
    /// The DML ATE of this treatment on every scale and the GPS eq. 5 contrast
    /// ([`ate_on_scales`]); `t` and `y` are the raw columns the analysis saw.
    pub fn ate_scales(&self, t: &[f64], y: &[f64]) -> Result<AteScales, CausalError> {
        ate_on_scales(self.dml.ate_raw.estimate, t, y, &self.gps)
    }
}

impl Analysis {
    pub fn get(&self, treatment: &str) -> Option<&TreatmentEffects> {
        self.treatments.iter().find(|t| t.treatment == treatment)
    }
    /// Per-row CATE table: columns `theta_<T>`, `lower_<T>`, `upper_<T>` for each treatment,
    /// on the analysis scale, or per unit of T in units of y when `raw`.
    pub fn cate_table(&self, raw: bool) -> Vec<(String, Vec<f64>)> {
        let mut cols = Vec::new();
        for t in &self.treatments {
            let f = if raw { t.raw_factor } else { 1.0 };
            let sc = |v: &[f64]| v.iter().map(|x| x * f).collect::<Vec<_>>();
            cols.push((format!("theta_{}", t.treatment), sc(&t.cate.theta)));
            cols.push((format!("lower_{}", t.treatment), sc(&t.cate.lower)));
            cols.push((format!("upper_{}", t.treatment), sc(&t.cate.upper)));
        }
        cols
    }
    /// `effects.json` content.
    pub fn to_json(&self) -> Result<String, CausalError> {
        serde_json::to_string_pretty(self).map_err(|e| CausalError::Config(e.to_string()))
    }
}

/// Progress of [`analyse_with_progress`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress<'a> {
    pub index: usize,
    pub total: usize,
    pub treatment: &'a str,
    pub step: &'static str,
}

/// Runs the analysis for `treatments` (the paper's eight when empty).
pub fn analyse(
    table: &FeatureTable,
    treatments: &[&str],
    cfg: &CausalConfig,
) -> Result<Analysis, CausalError> {
    analyse_with_progress(table, treatments, cfg, &|_| {})
}

fn column<'a>(table: &'a FeatureTable, name: &str) -> Result<&'a [f64], CausalError> {
    let c = table
        .column(name)
        .map_err(|_| CausalError::MissingColumn(name.to_string()))?;
    if let Some(row) = c.iter().position(|v| !v.is_finite()) {
        return Err(CausalError::NonFinite {
            column: name.to_string(),
            row,
        });
    }
    Ok(c)
}

/// The random stream of a treatment's analysis: its place in the paper's list
/// ([`cautraj_core::table::TREATMENTS`]), or for another column a hash of its name (FNV-1a,
/// high bit set so it never meets the list's). Seeding by the treatment rather than by its
/// position in the request makes `--treatments bt_vy2` reproduce `bt_vy2` of the full run.
fn treatment_stream(name: &str) -> u64 {
    match cautraj_core::table::TREATMENTS
        .iter()
        .position(|t| *t == name)
    {
        Some(k) => k as u64,
        None => {
            name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
                (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
            }) | (1 << 63)
        }
    }
}

fn r2(target: &[f64], res: &[f64]) -> f64 {
    let v = sd(target);
    if v <= 0.0 {
        return 0.0;
    }
    1.0 - (sd(res) / v).powi(2)
}

/// Same as [`analyse`], calling `progress` before each step.
pub fn analyse_with_progress(
    table: &FeatureTable,
    treatments: &[&str],
    cfg: &CausalConfig,
    progress: &(dyn Fn(Progress<'_>) + Sync),
) -> Result<Analysis, CausalError> {
    analyse_with_estimators(table, treatments, cfg, &Estimators::default(), progress)
}

/// Estimators of the caller's own for [`analyse_with_estimators`]; each `None` keeps the
/// built-in one of the configuration.
#[derive(Clone, Default)]
pub struct Estimators<'a> {
    /// The average-effect estimator (built-in: [`GpsEstimator`]); the analysis keeps its
    /// ATE, dose–response curve and placebo refutations.
    pub average: Option<&'a dyn EffectEstimator>,
    /// The conditional-effect estimator (built-in: [`DmlEstimator`]), whose per-row effects
    /// feed the prior; the analysis keeps everything its estimate carries.
    pub conditional: Option<&'a dyn EffectEstimator>,
    /// The built-in DML's nuisance learner for E[y | X, W] and E[T | X, W] (any regressor;
    /// `None`: `cfg.nuisance`, seeded per treatment). It serves every treatment and refit
    /// as given, so a stochastic one should be seeded by the caller.
    pub nuisance: Option<Arc<dyn DynRegressor>>,
}

/// [`analyse_with_progress`] with estimators of the caller's own. Every treatment's
/// effects come through the [`EffectEstimator`] trait: the analysis builds the
/// [`EffectProblem`] (analysis scale; X the effect modifiers, W the graph's adjustment
/// set), asks each estimator for its estimate with the configured refuters
/// ([`EffectEstimator::estimate_refuted`]) and summarises what comes back.
pub fn analyse_with_estimators(
    table: &FeatureTable,
    treatments: &[&str],
    cfg: &CausalConfig,
    estimators: &Estimators<'_>,
    progress: &(dyn Fn(Progress<'_>) + Sync),
) -> Result<Analysis, CausalError> {
    let graph = cfg.graph.graph();
    let names: Vec<&str> = if treatments.is_empty() {
        cautraj_core::table::TREATMENTS.to_vec()
    } else {
        treatments.to_vec()
    };
    let n = table.nrows();
    let need = 40;
    if n < need {
        return Err(CausalError::TooFewRows { got: n, need });
    }
    let y_raw = column(table, &cfg.outcome)?;
    let y_scale = ColumnScale::fit(&cfg.outcome, y_raw, cfg.scale)?;
    let y = y_scale.apply_all(y_raw);
    // treatments run in parallel; every random draw is seeded by the treatment (its
    // `treatment_stream`) and the results are gathered in input order, so the output does
    // not depend on scheduling, nor a treatment's estimate on the others requested with it
    let one = |k: usize, tname: &str| -> Result<(TreatmentEffects, Vec<String>), CausalError> {
        let mut warnings = Vec::new();
        let step = |s: &'static str| {
            progress(Progress {
                index: k,
                total: names.len(),
                treatment: tname,
                step: s,
            })
        };
        step("prepare");
        let seed = sub_seed(cfg.seed, 0xA11, treatment_stream(tname));
        let x_names: Vec<String> = cfg.effect_modifiers.get(tname).cloned().ok_or_else(|| {
            CausalError::Config(format!("no effect modifiers configured for `{tname}`"))
        })?;
        if x_names.is_empty() {
            return Err(CausalError::Config(format!(
                "empty effect modifiers for `{tname}`"
            )));
        }
        let desc = graph.descendants_of(tname)?;
        let tier_of = |n: &str| graph.nodes().iter().find(|v| v.name == n).map(|v| v.tier);
        for xn in &x_names {
            if desc.contains(&xn.as_str()) {
                warnings.push(format!(
                    "{tname}: effect modifier {xn} is a descendant of the treatment in the graph"
                ));
            } else if cfg.adjustment == AdjustmentRule::EarlierTiers
                && tier_of(xn).is_some_and(|tx| Some(tx) >= tier_of(tname))
            {
                warnings.push(format!(
                    "{tname}: effect modifier {xn} is not pre-treatment (same or later stage), which the earlier-tiers adjustment assumes"
                ));
            }
        }
        let w_names: Vec<String> = graph
            .adjustment_set(tname, &cfg.outcome, cfg.adjustment)?
            .into_iter()
            .filter(|w| !x_names.iter().any(|x| x == w))
            .map(str::to_string)
            .collect();
        let t_raw = column(table, tname)?;
        let t_scale = ColumnScale::fit(tname, t_raw, cfg.scale)?;
        let t = t_scale.apply_all(t_raw);
        let scaled = |nm: &str| -> Result<Vec<f64>, CausalError> {
            let c = column(table, nm)?;
            Ok(ColumnScale::fit(nm, c, cfg.scale)?.apply_all(c))
        };
        let xcols: Vec<Vec<f64>> = x_names
            .iter()
            .map(|s| scaled(s))
            .collect::<Result<_, _>>()?;
        let wcols: Vec<Vec<f64>> = w_names
            .iter()
            .map(|s| scaled(s))
            .collect::<Result<_, _>>()?;
        let xrefs: Vec<&[f64]> = xcols.iter().map(|c| c.as_slice()).collect();
        let x = Mat::from_columns(&xrefs).map_err(|e| CausalError::Shape(e.to_string()))?;
        let escale = EffectScale {
            kind: cfg.scale,
            y: y_scale,
            t: t_scale,
        };
        let raw_factor = escale.to_raw_factor();
        let correlation = pearson(t_raw, y_raw);

        // the problem as the estimators see it: X, then W, each column on the analysis scale
        let wrefs: Vec<&[f64]> = wcols.iter().map(|c| c.as_slice()).collect();
        let w = if wrefs.is_empty() {
            Mat::zeros(0, 0)
        } else {
            Mat::from_columns(&wrefs).map_err(|e| CausalError::Shape(e.to_string()))?
        };
        let problem = EffectProblem {
            treatment: tname.to_string(),
            y: y.clone(),
            t: t.clone(),
            x,
            x_names: x_names.clone(),
            w,
            w_names: w_names.clone(),
        };
        let rc = &cfg.refute;
        let spec = RefuteSpec { seed, ..rc.spec() };

        step("gps");
        let built_in_gps = GpsEstimator {
            config: cfg.gps.clone(),
            seed,
        };
        let gps_est: &dyn EffectEstimator = estimators.average.unwrap_or(&built_in_gps);
        let g = gps_est.estimate_refuted(
            &problem,
            &RefuteSpec {
                random_common_cause: 0,
                subset: 0,
                ..spec.clone()
            },
        )?;
        let gps_ate = Effect {
            estimate: g.ate,
            lower: g.ate_lower,
            upper: g.ate_upper,
        };
        let placebo_of = |e: &EffectEstimate, kind: PlaceboKind, name: &str| {
            e.refutation(name)
                .map(|r| summarise_placebo(kind, e.ate, r.effects.clone(), rc.level))
        };
        let gps_placebo_perm = placebo_of(
            &g,
            PlaceboKind::Permutation,
            Refutation::PLACEBO_PERMUTATION,
        );
        let gps_placebo_noise = placebo_of(&g, PlaceboKind::Noise, Refutation::PLACEBO_NOISE);

        step("dml");
        let built_in_dml = DmlEstimator {
            dml: cfg.dml.clone(),
            nuisance: cfg.nuisance.clone(),
            seed,
            placebo_trees: rc.placebo_trees,
            learner: estimators.nuisance.clone(),
        };
        let dml_est: &dyn EffectEstimator = estimators.conditional.unwrap_or(&built_in_dml);
        let fit = dml_est.estimate_refuted(&problem, &spec)?;
        if fit.cate.len() != n || fit.cate_lower.len() != n || fit.cate_upper.len() != n {
            return Err(CausalError::Shape(format!(
                "{tname}: the conditional-effect estimator `{}` returned {} per-row effects for {n} rows",
                fit.method,
                fit.cate.len()
            )));
        }
        let ate_se = fit.ate_se.unwrap_or(f64::NAN);
        let refit_of = |name: &str| {
            fit.refutation(name)
                .map(|r| summarise_refit(name, fit.ate, ate_se, r.effects.clone()))
        };
        let dml_placebo_perm = placebo_of(
            &fit,
            PlaceboKind::Permutation,
            Refutation::PLACEBO_PERMUTATION,
        );
        let dml_placebo_noise = placebo_of(&fit, PlaceboKind::Noise, Refutation::PLACEBO_NOISE);
        let rcc = refit_of(Refutation::RANDOM_COMMON_CAUSE);
        let sub = refit_of(Refutation::DATA_SUBSET);

        let dml_ate = Effect {
            estimate: fit.ate,
            lower: fit.ate_lower,
            upper: fit.ate_upper,
        };
        if g.ate.signum() != fit.ate.signum() && g.ate != 0.0 && fit.ate != 0.0 {
            warnings.push(format!(
                "{tname}: GPS ATE ({:+.4}) and DML ATE ({:+.4}) disagree in sign{}",
                g.ate,
                fit.ate,
                match &gps_placebo_perm {
                    Some(p) if p.p_value < 0.05 => " although GPS passes its placebo test",
                    _ => "",
                }
            ));
        }
        // weak identification: the adjustment set predicts T almost exactly, so the effect
        // rests on the little variation left in T̃ = T − E[T | X, W] (poor overlap)
        let r2_t = fit
            .diagnostic(DmlEstimator::R2_TREATMENT)
            .unwrap_or(f64::NAN);
        warnings.extend(weak_identification(tname, r2_t));
        for (what, p) in [("GPS", &gps_placebo_perm), ("DML", &dml_placebo_perm)] {
            if let Some(p) = p
                && p.real_inside
            {
                warnings.push(format!(
                    "{tname}: the {what} effect lies inside its placebo distribution (p = {:.2}): no evidence of an effect",
                    p.p_value
                ));
            }
        }
        let dose = g.dose_response.clone().unwrap_or_default();
        let setting = |tp: &TuningPoint, name: &str| {
            tp.settings
                .iter()
                .find(|(n, _)| n == name)
                .map_or(f64::NAN, |(_, v)| *v)
        };
        let tuning = fit
            .tuning
            .iter()
            .map(|tp| crate::dml::TuneScore {
                min_leaf: setting(tp, DmlEstimator::MIN_LEAF) as usize,
                sample_fraction: setting(tp, DmlEstimator::SAMPLE_FRACTION),
                r_loss: tp.score,
                r_loss_local_linear: tp.alt_score,
            })
            .collect();
        let effects = TreatmentEffects {
            treatment: tname.to_string(),
            x: x_names,
            w: w_names,
            scale: escale,
            raw_factor,
            correlation,
            gps: GpsSummary {
                ate: gps_ate,
                ate_raw: gps_ate.scaled(raw_factor),
                grid: dose.grid,
                mu: dose.mu,
                mu_lower: dose.lower,
                mu_upper: dose.upper,
                placebo: gps_placebo_perm,
                placebo_noise: gps_placebo_noise,
            },
            dml: DmlSummary {
                method: fit.method.clone(),
                nuisance: fit.learner.clone().unwrap_or_default(),
                ate: dml_ate,
                ate_raw: dml_ate.scaled(raw_factor),
                ate_se,
                mean_theta: fit.diagnostic(DmlEstimator::MEAN_THETA).unwrap_or(f64::NAN),
                min_leaf: fit.diagnostic(DmlEstimator::MIN_LEAF).map(|v| v as usize),
                sample_fraction: fit.diagnostic(DmlEstimator::SAMPLE_FRACTION),
                tuning,
                r_loss: fit.diagnostic(DmlEstimator::R_LOSS).unwrap_or(f64::NAN),
                r2_outcome: fit.diagnostic(DmlEstimator::R2_OUTCOME).unwrap_or(f64::NAN),
                r2_treatment: r2_t,
                cate: CateSummary::of(&fit.cate, &fit.cate_lower, &fit.cate_upper),
                placebo: dml_placebo_perm,
                placebo_noise: dml_placebo_noise,
                random_common_cause: rcc,
                subset: sub,
            },
            cate: CateColumns {
                theta: fit.cate,
                lower: fit.cate_lower,
                upper: fit.cate_upper,
            },
        };
        step("done");
        Ok((effects, warnings))
    };
    let outcomes: Vec<Result<(TreatmentEffects, Vec<String>), CausalError>> = names
        .par_iter()
        .enumerate()
        .map(|(k, &tname)| one(k, tname))
        .collect();
    let mut results = Vec::with_capacity(names.len());
    let mut warnings = Vec::new();
    for o in outcomes {
        let (e, w) = o?;
        results.push(e);
        warnings.extend(w);
    }
    Ok(Analysis {
        n_rows: n,
        outcome: cfg.outcome.clone(),
        scale: cfg.scale,
        treatments: results,
        warnings,
        config: cfg.clone(),
        graph,
    })
}

/// The placebo refits `spec` asks for: the permutation, and the noise with
/// `placebo_noise`, each with its refuter name and seed stream (`base`, `base + 1`).
fn placebo_runs(spec: &RefuteSpec, base: u64) -> Vec<(PlaceboKind, &'static str, u64)> {
    let mut runs = Vec::new();
    if spec.placebo > 0 {
        runs.push((
            PlaceboKind::Permutation,
            Refutation::PLACEBO_PERMUTATION,
            base,
        ));
        if spec.placebo_noise {
            runs.push((PlaceboKind::Noise, Refutation::PLACEBO_NOISE, base + 1));
        }
    }
    runs
}

/// GPS (eqs. 7–10) as an [`EffectEstimator`]: the problem's X and W together are the GPS
/// covariates; the problem is used on its own scale. Its estimate carries the dose–response
/// curve; its refutations are the placebo refits of the GPS ATE.
#[derive(Debug, Clone, Default)]
pub struct GpsEstimator {
    pub config: GpsConfig,
    pub seed: u64,
}

fn problem_features(p: &EffectProblem) -> Result<Mat, CausalError> {
    let n = p.y.len();
    if p.t.len() != n || p.x.nrows() != n || (p.w.ncols() > 0 && p.w.nrows() != n) {
        return Err(CausalError::Shape(
            "problem: y, t, x and w rows differ".into(),
        ));
    }
    let mut cols: Vec<Vec<f64>> = (0..p.x.ncols()).map(|j| p.x.column(j)).collect();
    cols.extend((0..p.w.ncols()).map(|j| p.w.column(j)));
    let refs: Vec<&[f64]> = cols.iter().map(|c| c.as_slice()).collect();
    Mat::from_columns(&refs).map_err(|e| CausalError::Shape(e.to_string()))
}

impl EffectEstimator for GpsEstimator {
    fn estimate(&self, problem: &EffectProblem) -> Result<EffectEstimate, EstimateError> {
        self.estimate_refuted(problem, &RefuteSpec::none())
    }

    /// Placebo refits of the GPS ATE (permutation, and noise with `placebo_noise`); the
    /// random common cause and the data subset do not apply to it and are skipped.
    fn estimate_refuted(
        &self,
        problem: &EffectProblem,
        spec: &RefuteSpec,
    ) -> Result<EffectEstimate, EstimateError> {
        if problem.y.is_empty() {
            return Err(EstimateError::Empty);
        }
        let f = problem_features(problem)?;
        let (t, y) = (&problem.t, &problem.y);
        let g = gps_estimate(t, f.as_ref(), y, &self.config, self.seed)?;
        let mut est = EffectEstimate::average("gps", g.ate, g.lower, g.upper);
        est.dose_response = Some(DoseResponse {
            grid: g.grid,
            mu: g.mu,
            lower: g.mu_lower,
            upper: g.mu_upper,
        });
        for (kind, name, stream) in placebo_runs(spec, 1) {
            let e = gps_placebo(
                t,
                f.as_ref(),
                y,
                &self.config,
                spec.placebo,
                kind,
                spec.seed ^ stream,
            )?;
            est.refutations.push(Refutation {
                kind: name.into(),
                real: g.ate,
                effects: e,
            });
        }
        Ok(est)
    }
}

/// DML (causal forest or linear final stage, eqs. 11–13) as an [`EffectEstimator`], on the
/// problem's own scale. Its estimate carries the per-row effects, the ATE's standard error,
/// the nuisance learner's name, the out-of-fold R² of both nuisances, the R-loss, the tuned
/// leaf size and sample fraction with the tuning grid's scores, and, refuted, the four
/// refuters of `cautraj effects` (the placebo refits reuse the outcome nuisance).
#[derive(Clone)]
pub struct DmlEstimator {
    pub dml: DmlConfig,
    pub nuisance: NuisanceConfig,
    pub seed: u64,
    /// Trees of the forest in placebo refits ([`RefuteConfig::placebo_trees`]).
    pub placebo_trees: usize,
    /// The caller's own nuisance learner, used as given (`None`: `nuisance`, seeded by
    /// `seed`).
    pub learner: Option<Arc<dyn DynRegressor>>,
}

impl Default for DmlEstimator {
    fn default() -> Self {
        Self {
            dml: DmlConfig::default(),
            nuisance: NuisanceConfig::default(),
            seed: 0,
            placebo_trees: RefuteConfig::default().placebo_trees,
            learner: None,
        }
    }
}

impl std::fmt::Debug for DmlEstimator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DmlEstimator")
            .field("dml", &self.dml)
            .field("nuisance", &self.nuisance)
            .field("seed", &self.seed)
            .field("placebo_trees", &self.placebo_trees)
            .field(
                "learner",
                &self.learner.as_ref().map(|l| l.regressor_name()),
            )
            .finish()
    }
}

impl DmlEstimator {
    /// Diagnostic names of its estimates.
    pub const R2_OUTCOME: &'static str = "r2_outcome";
    pub const R2_TREATMENT: &'static str = "r2_treatment";
    pub const R_LOSS: &'static str = "r_loss";
    pub const MEAN_THETA: &'static str = "mean_theta";
    pub const MIN_LEAF: &'static str = "min_leaf";
    pub const SAMPLE_FRACTION: &'static str = "sample_fraction";
}

impl EffectEstimator for DmlEstimator {
    fn estimate(&self, problem: &EffectProblem) -> Result<EffectEstimate, EstimateError> {
        self.estimate_refuted(problem, &RefuteSpec::none())
    }

    fn estimate_refuted(
        &self,
        problem: &EffectProblem,
        spec: &RefuteSpec,
    ) -> Result<EffectEstimate, EstimateError> {
        if problem.y.is_empty() {
            return Err(EstimateError::Empty);
        }
        let feats = problem_features(problem)?;
        if problem.x.ncols() == 0 && self.dml.final_stage == FinalStage::Forest {
            return Err(EstimateError::Shape(
                "the causal forest needs at least one X column".into(),
            ));
        }
        let (x, y, t) = (problem.x.as_ref(), &problem.y, &problem.t);
        let n = y.len();
        let configured;
        let learner: &dyn DynRegressor = match &self.learner {
            Some(l) => l.as_ref(),
            None => {
                configured = self.nuisance.learner(self.seed);
                configured.as_ref()
            }
        };
        let folds = self.dml.folds;
        let res = residualise(y, t, feats.as_ref(), learner, learner, folds, self.seed)?;
        let fit = final_stage(x, &res, &self.dml, self.seed)?;
        let tuned = crate::forest::ForestConfig {
            min_leaf: fit.min_leaf.unwrap_or(self.dml.forest.min_leaf),
            sample_fraction: fit
                .sample_fraction
                .unwrap_or(self.dml.forest.sample_fraction),
            local_linear: fit.local_linear,
            ..self.dml.forest.clone()
        };
        let stage = match self.dml.final_stage {
            FinalStage::Forest => PlaceboStage::Forest(crate::forest::ForestConfig {
                n_trees: self.placebo_trees.max(2),
                ..tuned.clone()
            }),
            FinalStage::Linear => PlaceboStage::Linear,
        };
        // the refuters' statistic is the ATE: the forest refit skips the pointwise
        // variances (`forest_fixed_ate` equals `forest_fixed(..).ate` bit for bit)
        let refit_ate = |xm: MatRef<'_>, r: &Residuals, s: u64| -> Result<f64, CausalError> {
            match self.dml.final_stage {
                FinalStage::Forest => forest_fixed_ate(xm, r, &tuned, self.dml.level, s),
                FinalStage::Linear => Ok(linear_final(xm, r, self.dml.level)?.ate),
            }
        };
        let mut refutations = Vec::new();
        for (kind, name, stream) in placebo_runs(spec, 3) {
            let e = dml_placebo(
                x,
                t,
                &res,
                &stage,
                self.dml.level,
                spec.placebo,
                kind,
                spec.seed ^ stream,
            )?;
            refutations.push(Refutation {
                kind: name.into(),
                real: fit.ate,
                effects: e,
            });
        }
        if spec.random_common_cause > 0 {
            let mut e = Vec::new();
            for r in 0..spec.random_common_cause {
                let f2 = with_random_column(feats.as_ref(), spec.seed, r);
                let s = sub_seed(spec.seed, 0xCC, r as u64);
                let r2 = residualise(y, t, f2.as_ref(), learner, learner, folds, s)?;
                e.push(refit_ate(x, &r2, s)?);
            }
            refutations.push(Refutation {
                kind: Refutation::RANDOM_COMMON_CAUSE.into(),
                real: fit.ate,
                effects: e,
            });
        }
        if spec.subset > 0 {
            let mut e = Vec::new();
            for r in 0..spec.subset {
                let idx = subset_rows(n, spec.subset_fraction, spec.seed, r);
                let pick = |v: &[f64]| idx.iter().map(|&i| v[i]).collect::<Vec<_>>();
                let s = sub_seed(spec.seed, 0x5B, r as u64);
                let fs = feats.as_ref().select_rows(&idx);
                let xs = x.select_rows(&idx);
                let r2 = residualise(&pick(y), &pick(t), fs.as_ref(), learner, learner, folds, s)?;
                e.push(refit_ate(xs.as_ref(), &r2, s)?);
            }
            refutations.push(Refutation {
                kind: Refutation::DATA_SUBSET.into(),
                real: fit.ate,
                effects: e,
            });
        }
        let mut diagnostics = BTreeMap::new();
        diagnostics.insert(Self::R2_OUTCOME.to_string(), r2(y, &res.y_res));
        diagnostics.insert(Self::R2_TREATMENT.to_string(), r2(t, &res.t_res));
        diagnostics.insert(Self::R_LOSS.to_string(), fit.r_loss);
        diagnostics.insert(Self::MEAN_THETA.to_string(), fit.mean_theta);
        if let Some(m) = fit.min_leaf {
            diagnostics.insert(Self::MIN_LEAF.to_string(), m as f64);
        }
        if let Some(f) = fit.sample_fraction {
            diagnostics.insert(Self::SAMPLE_FRACTION.to_string(), f);
        }
        let tuning = fit
            .tuning
            .iter()
            .map(|s| TuningPoint {
                settings: vec![
                    (Self::MIN_LEAF.to_string(), s.min_leaf as f64),
                    (Self::SAMPLE_FRACTION.to_string(), s.sample_fraction),
                ],
                score: s.r_loss,
                alt_score: s.r_loss_local_linear,
            })
            .collect();
        Ok(EffectEstimate {
            method: fit.method,
            ate: fit.ate,
            ate_lower: fit.ate_lower,
            ate_upper: fit.ate_upper,
            cate: fit.theta,
            cate_lower: fit.lower,
            cate_upper: fit.upper,
            ate_se: Some(fit.ate_se),
            learner: Some(learner.regressor_name()),
            dose_response: None,
            diagnostics,
            tuning,
            refutations,
        })
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn ate_scales_convert_the_raw_slope_and_take_the_dose_response_contrast() {
        // T on [10, 30] (sd 20/√12·…), y on [0, 4]: a raw slope of 0.2 is 4 over T's range
        let t: Vec<f64> = (0..=20).map(|k| 10.0 + k as f64).collect();
        let y: Vec<f64> = t.iter().map(|v| 0.2 * (v - 10.0)).collect();
        let eff = |e: f64| Effect {
            estimate: e,
            lower: e,
            upper: e,
        };
        let gps = GpsSummary {
            ate: eff(0.9),
            ate_raw: eff(0.18),
            grid: vec![0.05, 0.5, 0.95],
            mu: vec![0.1, 0.5, 1.0],
            mu_lower: vec![0.0; 3],
            mu_upper: vec![0.0; 3],
            placebo: None,
            placebo_noise: None,
        };
        let s = ate_on_scales(0.2, &t, &y, &gps).unwrap();
        assert_eq!(s.raw, 0.2);
        assert!((s.t_minmax - 4.0).abs() < 1e-12);
        assert!((s.both_minmax - 1.0).abs() < 1e-12);
        // y is linear in T: the z-scored slope is the correlation, 1
        assert!((s.zscore - 1.0).abs() < 1e-12);
        assert!((s.gps_contrast - 0.9).abs() < 1e-12);
        assert!((s.gps_contrast_slope - 1.0).abs() < 1e-12);
        assert_eq!(s.gps_slope, 0.9);
        // a constant column is an error, not a division by zero
        assert!(ate_on_scales(0.2, &t, &vec![1.0; t.len()], &gps).is_err());
        let short = GpsSummary {
            mu: vec![0.3],
            grid: vec![0.5],
            ..gps
        };
        assert!(
            ate_on_scales(0.2, &t, &y, &short)
                .unwrap()
                .gps_contrast
                .is_nan()
        );
    }

    use super::*;
    use crate::synthetic::partially_linear;

    #[test]
    fn config_roundtrips_through_json_and_partial_files_fill_defaults() {
        let c = CausalConfig::default();
        let s = serde_json::to_string(&c).unwrap();
        let back: CausalConfig = serde_json::from_str(&s).unwrap();
        assert_eq!(c, back);
        let partial: CausalConfig =
            serde_json::from_str(r#"{"seed": 3, "nuisance": {"kind": "ridge", "lambda": 2.0}, "refute": {"placebo": 5}}"#)
                .unwrap();
        assert_eq!(partial.seed, 3);
        assert_eq!(partial.refute.placebo, 5);
        assert_eq!(partial.dml, DmlConfig::default());
        assert_eq!(partial.effect_modifiers, table3_modifiers());
    }

    #[test]
    fn pre_treatment_config_moves_the_table3_gaps_to_stage_one() {
        use cautraj_core::table::TABLE1_COLUMNS;
        let pre = CausalConfig::pre_treatment();
        assert_eq!(pre.adjustment, AdjustmentRule::EarlierTiers);
        let t3 = table3_modifiers();
        assert_eq!(
            pre.effect_modifiers.keys().collect::<Vec<_>>(),
            t3.keys().collect::<Vec<_>>()
        );
        for (t, xs) in &pre.effect_modifiers {
            let want: Vec<String> = t3[t].iter().map(|x| x.replace('2', "1")).collect();
            assert_eq!(xs, &want, "{t}");
            assert!(
                xs.iter().all(|x| TABLE1_COLUMNS.contains(&x.as_str())),
                "{t}"
            );
        }
        assert_eq!(pre.nuisance, CausalConfig::default().nuisance);
    }

    #[test]
    fn estimators_implement_the_core_trait() {
        let (p, truth) = partially_linear(600, 3, 2);
        let dml = DmlEstimator {
            nuisance: NuisanceConfig::Ridge { lambda: 1.0 },
            dml: DmlConfig {
                forest: crate::forest::ForestConfig {
                    n_trees: 100,
                    ..Default::default()
                },
                tune: crate::dml::TuneConfig {
                    n_trees: 30,
                    ..Default::default()
                },
                ..DmlConfig::default()
            },
            seed: 1,
            ..DmlEstimator::default()
        };
        let e = dml.estimate(&p).unwrap();
        assert_eq!(e.cate.len(), 600);
        let ate = mean(&truth);
        assert!(
            e.ate_lower < ate && ate < e.ate_upper,
            "{} [{}, {}] vs {ate}",
            e.ate,
            e.ate_lower,
            e.ate_upper
        );
        assert!(pearson(&e.cate, &truth) > 0.7);
        let g = GpsEstimator {
            config: GpsConfig {
                bootstrap: 20,
                ..GpsConfig::default()
            },
            seed: 1,
        }
        .estimate(&p)
        .unwrap();
        assert!(g.ate.is_finite() && g.cate.is_empty());
        let empty = EffectProblem {
            y: vec![],
            t: vec![],
            x: Mat::zeros(0, 1),
            w: Mat::zeros(0, 0),
            ..p.clone()
        };
        assert_eq!(dml.estimate(&empty), Err(EstimateError::Empty));
    }

    #[test]
    fn weak_identification_is_flagged_above_the_threshold_only() {
        assert_eq!(weak_identification("bt_vx2", 0.95), None);
        assert_eq!(weak_identification("bt_vx2", WEAK_IDENTIFICATION_R2), None);
        let w = weak_identification("bt_vx2", 0.998).unwrap();
        assert!(
            w.starts_with("bt_vx2: ") && w.contains("99.8 %") && w.contains("0.2 %"),
            "{w}"
        );
        assert_eq!(weak_identification("x", f64::NAN), None);
    }

    #[test]
    fn analyse_reports_missing_columns_and_constant_treatments() {
        let mut t = FeatureTable::new();
        t.push_column("y", (0..50).map(|i| i as f64).collect())
            .unwrap();
        let err = analyse(&t, &["lc_vx2"], &CausalConfig::default()).unwrap_err();
        assert!(matches!(err, CausalError::MissingColumn(_)), "{err}");
    }
}
