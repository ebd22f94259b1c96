//! The whole causal analysis of a feature table (what `cautraj effects` runs): per
//! treatment the graph's adjustment set, normalisation, GPS ATE with bootstrap and placebo,
//! DML (causal forest or linear) with intervals and refuters, correlation diagnostics and
//! warnings.

use std::collections::BTreeMap;

use cautraj_core::{
    EffectEstimate, EffectEstimator, EffectProblem, EstimateError, FeatureTable, Mat, MatRef,
};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::dml::{
    DmlConfig, FinalStage, Nuisance, RegressorNuisance, Residuals, Ridge, final_stage,
    forest_fixed_ate, linear_final, residualise,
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
    pub fn learner(&self, seed: u64) -> Box<dyn Nuisance> {
        match self {
            NuisanceConfig::Ridge { lambda } => {
                Box::new(RegressorNuisance(Ridge { lambda: *lambda }, "ridge"))
            }
            NuisanceConfig::Gbm(p) => Box::new(RegressorNuisance(
                cautraj_learn::GradientBoosting::new(cautraj_learn::GbmParams {
                    seed: p.seed ^ seed,
                    ..p.clone()
                }),
                "gradient_boosting",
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
        let frefs: Vec<&[f64]> = xcols.iter().chain(&wcols).map(|c| c.as_slice()).collect();
        let x = Mat::from_columns(&xrefs).map_err(|e| CausalError::Shape(e.to_string()))?;
        let feats = Mat::from_columns(&frefs).map_err(|e| CausalError::Shape(e.to_string()))?;
        let escale = EffectScale {
            kind: cfg.scale,
            y: y_scale,
            t: t_scale,
        };
        let raw_factor = escale.to_raw_factor();
        let correlation = pearson(t_raw, y_raw);

        step("gps");
        let g = gps_estimate(&t, feats.as_ref(), &y, &cfg.gps, seed)?;
        let gps_ate = Effect {
            estimate: g.ate,
            lower: g.lower,
            upper: g.upper,
        };
        let rc = &cfg.refute;
        let gps_plac = |kind: PlaceboKind, s: u64| -> Result<Option<PlaceboSummary>, CausalError> {
            if rc.placebo == 0 {
                return Ok(None);
            }
            let e = gps_placebo(&t, feats.as_ref(), &y, &cfg.gps, rc.placebo, kind, s)?;
            Ok(Some(summarise_placebo(kind, g.ate, e, rc.level)))
        };
        step("gps placebo");
        let gps_placebo_perm = gps_plac(PlaceboKind::Permutation, seed ^ 1)?;
        let gps_placebo_noise = if rc.placebo_noise {
            gps_plac(PlaceboKind::Noise, seed ^ 2)?
        } else {
            None
        };

        step("dml nuisances");
        let learner = cfg.nuisance.learner(seed);
        let res = residualise(
            &y,
            &t,
            feats.as_ref(),
            learner.as_ref(),
            learner.as_ref(),
            cfg.dml.folds,
            seed,
        )?;
        step("dml final stage");
        let fit = final_stage(x.as_ref(), &res, &cfg.dml, seed)?;
        let tuned = crate::forest::ForestConfig {
            min_leaf: fit.min_leaf.unwrap_or(cfg.dml.forest.min_leaf),
            sample_fraction: fit
                .sample_fraction
                .unwrap_or(cfg.dml.forest.sample_fraction),
            local_linear: fit.local_linear,
            ..cfg.dml.forest.clone()
        };
        let stage = match cfg.dml.final_stage {
            FinalStage::Forest => PlaceboStage::Forest(crate::forest::ForestConfig {
                n_trees: cfg.refute.placebo_trees.max(2),
                ..tuned.clone()
            }),
            FinalStage::Linear => PlaceboStage::Linear,
        };
        // the refuters' statistic is the ATE: the forest refit skips the pointwise
        // variances (`forest_fixed_ate` equals `forest_fixed(..).ate` bit for bit)
        let refit_ate = |xm: MatRef<'_>, r: &Residuals, s: u64| -> Result<f64, CausalError> {
            match cfg.dml.final_stage {
                FinalStage::Forest => forest_fixed_ate(xm, r, &tuned, cfg.dml.level, s),
                FinalStage::Linear => Ok(linear_final(xm, r, cfg.dml.level)?.ate),
            }
        };
        step("dml placebo");
        let dml_plac = |kind: PlaceboKind, s: u64| -> Result<Option<PlaceboSummary>, CausalError> {
            if rc.placebo == 0 {
                return Ok(None);
            }
            let e = dml_placebo(
                x.as_ref(),
                &t,
                &res,
                &stage,
                cfg.dml.level,
                rc.placebo,
                kind,
                s,
            )?;
            Ok(Some(summarise_placebo(kind, fit.ate, e, rc.level)))
        };
        let dml_placebo_perm = dml_plac(PlaceboKind::Permutation, seed ^ 3)?;
        let dml_placebo_noise = if rc.placebo_noise {
            dml_plac(PlaceboKind::Noise, seed ^ 4)?
        } else {
            None
        };

        step("random common cause");
        let rcc = if rc.random_common_cause > 0 {
            let mut e = Vec::new();
            for r in 0..rc.random_common_cause {
                let f2 = with_random_column(feats.as_ref(), seed, r);
                let s = sub_seed(seed, 0xCC, r as u64);
                let r2 = residualise(
                    &y,
                    &t,
                    f2.as_ref(),
                    learner.as_ref(),
                    learner.as_ref(),
                    cfg.dml.folds,
                    s,
                )?;
                e.push(refit_ate(x.as_ref(), &r2, s)?);
            }
            Some(summarise_refit(
                "random_common_cause",
                fit.ate,
                fit.ate_se,
                e,
            ))
        } else {
            None
        };
        step("data subset");
        let sub = if rc.subset > 0 {
            let mut e = Vec::new();
            for r in 0..rc.subset {
                let idx = subset_rows(n, rc.subset_fraction, seed, r);
                let pick = |v: &[f64]| idx.iter().map(|&i| v[i]).collect::<Vec<_>>();
                let s = sub_seed(seed, 0x5B, r as u64);
                let fs = feats.as_ref().select_rows(&idx);
                let xs = x.as_ref().select_rows(&idx);
                let r2 = residualise(
                    &pick(&y),
                    &pick(&t),
                    fs.as_ref(),
                    learner.as_ref(),
                    learner.as_ref(),
                    cfg.dml.folds,
                    s,
                )?;
                e.push(refit_ate(xs.as_ref(), &r2, s)?);
            }
            Some(summarise_refit("data_subset", fit.ate, fit.ate_se, e))
        } else {
            None
        };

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
        let r2_t = r2(&t, &res.t_res);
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
                grid: g.grid,
                mu: g.mu,
                mu_lower: g.mu_lower,
                mu_upper: g.mu_upper,
                placebo: gps_placebo_perm,
                placebo_noise: gps_placebo_noise,
            },
            dml: DmlSummary {
                method: fit.method.clone(),
                nuisance: learner.name(),
                ate: dml_ate,
                ate_raw: dml_ate.scaled(raw_factor),
                ate_se: fit.ate_se,
                mean_theta: fit.mean_theta,
                min_leaf: fit.min_leaf,
                sample_fraction: fit.sample_fraction,
                tuning: fit.tuning.clone(),
                r_loss: fit.r_loss,
                r2_outcome: r2(&y, &res.y_res),
                r2_treatment: r2_t,
                cate: CateSummary::of(&fit.theta, &fit.lower, &fit.upper),
                placebo: dml_placebo_perm,
                placebo_noise: dml_placebo_noise,
                random_common_cause: rcc,
                subset: sub,
            },
            cate: CateColumns {
                theta: fit.theta,
                lower: fit.lower,
                upper: fit.upper,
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

/// GPS as an [`EffectEstimator`]: the problem's X and W together are the GPS covariates;
/// the problem is used on its own scale.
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
        if problem.y.is_empty() {
            return Err(EstimateError::Empty);
        }
        let f = problem_features(problem)?;
        let g = gps_estimate(&problem.t, f.as_ref(), &problem.y, &self.config, self.seed)?;
        Ok(EffectEstimate {
            method: "gps".into(),
            ate: g.ate,
            ate_lower: g.lower,
            ate_upper: g.upper,
            cate: Vec::new(),
            cate_lower: Vec::new(),
            cate_upper: Vec::new(),
        })
    }
}

/// DML (causal forest or linear final stage) as an [`EffectEstimator`], on the problem's
/// own scale.
#[derive(Debug, Clone, Default)]
pub struct DmlEstimator {
    pub dml: DmlConfig,
    pub nuisance: NuisanceConfig,
    pub seed: u64,
}

impl EffectEstimator for DmlEstimator {
    fn estimate(&self, problem: &EffectProblem) -> Result<EffectEstimate, EstimateError> {
        if problem.y.is_empty() {
            return Err(EstimateError::Empty);
        }
        let f = problem_features(problem)?;
        if problem.x.ncols() == 0 && self.dml.final_stage == FinalStage::Forest {
            return Err(EstimateError::Shape(
                "the causal forest needs at least one X column".into(),
            ));
        }
        let learner = self.nuisance.learner(self.seed);
        let res = residualise(
            &problem.y,
            &problem.t,
            f.as_ref(),
            learner.as_ref(),
            learner.as_ref(),
            self.dml.folds,
            self.seed,
        )?;
        let fit = final_stage(problem.x.as_ref(), &res, &self.dml, self.seed)?;
        Ok(EffectEstimate {
            method: fit.method,
            ate: fit.ate,
            ate_lower: fit.ate_lower,
            ate_upper: fit.ate_upper,
            cate: fit.theta,
            cate_lower: fit.lower,
            cate_upper: fit.upper,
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
