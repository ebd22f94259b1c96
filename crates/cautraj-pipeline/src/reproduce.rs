//! The reproduction: the paper's pipeline end to end on one data set — lane changes, the
//! outcome `y`, the causal effects under three adjustment sets and two surrounding-vehicle
//! rules, the prior, the planners against the human trajectory, the causal-prior experiment
//! per driver behaviour and, optionally, the closed loop — as one typed
//! [`Reproduction`]. On simulated data every estimate meets the simulator's true effect
//! ([`TruthComparison`]).
//!
//! [`run`] computes; it writes only the simulated recordings it reads back (under
//! [`ReproduceConfig::work_dir`]). The command line renders the report from the result and
//! writes the tables; [`Reproduction::summary`] is the headline numbers of `summary.json`.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use cautraj_causal::{Analysis, CausalConfig, Estimators, GraphVariant, TreatmentEffects};
use cautraj_core::table::TREATMENTS;
use cautraj_core::{
    DynRegressor, EffectEstimator, FeatureTable, InteractionRisk, LaneChange, Plan, Planner,
    SharedRisk, TrajectorySource, stats,
};
use cautraj_ingest::{Aggregate, ExtractConfig, Extraction, feature_table};
use cautraj_mpc::{
    BaselineConfig, BaselineMpc, BaselineOutcome, CaseWindow, MpcError, QuinticPlanner, WindowEnd,
    case_window,
};
use cautraj_prior::{
    EvalConfig, Evaluation, ExtraPlanner, GainGrid, GainSearch, PlannerRow, PriorConfig,
    PriorWeights, RmseTable, TargetMode, evaluate, evaluate_targets, train_prior_with, tune_gains,
};
use cautraj_risk::{FieldKind, RiskConfig};
use cautraj_sim::{DriverBehaviour, SimConfig, Treatment};
use serde::{Deserialize, Serialize};

use crate::closed_loop::{ClosedLoopSettings, Comparison, compare_planners};
use crate::experiment::{ArmSettings, ArmsRun, PlanningArm, oracle_theta, run_arms};
use crate::{Observer, PipelineError, Responses, TruthMap, case_key};

/// The paper's reported ATEs (its Fig. 9 and section III.B.a), in [`TREATMENTS`] order.
pub const PAPER_ATE: [f64; 8] = [1.03, 0.32, 0.84, 0.23, 0.38, -0.15, -0.62, -0.04];
/// The paper's CATE means (its Fig. 10), in [`TREATMENTS`] order.
pub const PAPER_CATE_MEAN: [f64; 8] = [0.56, 0.36, 0.93, 0.12, 1.25, -0.47, -0.2, 0.0];

/// Fewest valid lane changes the reproduction analyses.
pub const MIN_LANE_CHANGES: usize = 20;
/// Fewest strict-rule cases for which the effects are estimated.
pub const MIN_STRICT_CASES: usize = 20;
/// Fewest cases the experiment runs on: a behaviour's data with fewer valid lane changes
/// is simulated again (same seeds, more recordings) up to this many.
pub const MIN_ARMS_CASES: usize = 160;
/// Quantile bins of the effect modifier for the binned truth of [`TruthComparison`].
pub const TRUTH_BINS: usize = 10;

/// Where the lane changes come from.
#[derive(Clone)]
pub enum DataSource {
    /// The embedded simulator (highD format, with interventional truth), simulated until
    /// [`ReproduceConfig::target_cases`] valid lane changes are found.
    Simulated,
    /// Any data set read through [`TrajectorySource`] (no truth): a built-in format
    /// ([`cautraj_ingest::Dataset`], or by name with [`cautraj_ingest::Formats`]) or one of
    /// the caller's own.
    Source(Arc<dyn TrajectorySource>),
}

impl std::fmt::Debug for DataSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DataSource::Simulated => f.write_str("Simulated"),
            DataSource::Source(s) => write!(f, "Source({})", s.describe()),
        }
    }
}

/// Settings of [`run`].
#[derive(Debug, Clone)]
pub struct ReproduceConfig {
    pub data: DataSource,
    /// Folder for the simulated recordings (`data/`, and `data_<behaviour>/` for the
    /// experiment's other behaviours).
    pub work_dir: PathBuf,
    /// A small run: about 100 cases and 10 placebo refits instead of 880 and 50.
    pub quick: bool,
    /// Fewest valid lane changes to simulate (`None`: 880, quick 100).
    pub cases: Option<usize>,
    pub seed: u64,
    /// Also drive every held-out case closed loop.
    pub closed_loop: bool,
    /// Driver behaviours of the causal-prior experiment on simulated data; the main
    /// reproduction runs on the first.
    pub behaviours: Vec<DriverBehaviour>,
    /// Arm settings of the experiment, one run per entry (their seeds are replaced by
    /// [`ReproduceConfig::seed`]).
    pub baselines: Vec<ArmSettings>,
    /// Parts of the caller's own, plugged in through the core traits.
    pub plugins: Plugins,
}

/// Parts of a run supplied by the caller through the core traits alone, replacing or
/// joining the built-in ones for the whole run (the default: none).
#[derive(Clone, Default)]
pub struct Plugins {
    /// The one risk model of the run ([`InteractionRisk`]): `y` (and so the simulator's
    /// true effects on it), the evaluation's and the experiment's IS metrics, the closed
    /// loop's, and the potential every planner's reference path avoids. `None`: the
    /// interaction strength of the data's lane width.
    pub risk: Option<SharedRisk>,
    /// The DML nuisance learner of every analysis, the experiment's included (any
    /// [`cautraj_core::Regressor`]). `None`: the configured gradient boosting.
    pub nuisance: Option<Arc<dyn DynRegressor>>,
    /// The conditional-effect estimator of every analysis (any [`EffectEstimator`]; its
    /// per-row effects feed the prior). `None`: DML with the causal forest.
    pub cate_estimator: Option<Arc<dyn EffectEstimator>>,
    /// The average-effect estimator of every analysis. `None`: GPS.
    pub ate_estimator: Option<Arc<dyn EffectEstimator>>,
    /// The regressor of the prior's three models, the experiment's included (any
    /// [`cautraj_core::Regressor`]; the RMSE table still compares the built-in ones).
    /// `None`: the configured gradient boosting.
    pub prior_model: Option<Arc<dyn DynRegressor>>,
    /// Planners evaluated on the held-out cases beside the built-in ones (any
    /// [`cautraj_core::Planner`]; one planner-table row each).
    pub planners: Vec<ExtraPlanner>,
}

impl std::fmt::Debug for Plugins {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Plugins")
            .field("risk", &self.risk)
            .field(
                "nuisance",
                &self.nuisance.as_ref().map(|n| n.regressor_name()),
            )
            .field(
                "cate_estimator",
                &self.cate_estimator.as_ref().map(|_| "custom"),
            )
            .field(
                "ate_estimator",
                &self.ate_estimator.as_ref().map(|_| "custom"),
            )
            .field(
                "prior_model",
                &self.prior_model.as_ref().map(|n| n.regressor_name()),
            )
            .field("planners", &self.planners)
            .finish()
    }
}

impl Plugins {
    /// The analysis's estimators: the plugged ones, the built-in for the rest.
    pub fn estimators(&self) -> Estimators<'_> {
        Estimators {
            average: self.ate_estimator.as_deref(),
            conditional: self.cate_estimator.as_deref(),
            nuisance: self.nuisance.clone(),
        }
    }
}

impl Default for ReproduceConfig {
    /// Simulated data, seed 1, both behaviours, the tuned baseline, no closed loop.
    fn default() -> Self {
        Self {
            data: DataSource::Simulated,
            work_dir: PathBuf::from("target/reproduce"),
            quick: false,
            cases: None,
            seed: 1,
            closed_loop: false,
            behaviours: DriverBehaviour::ALL.to_vec(),
            baselines: vec![ArmSettings::default()],
            plugins: Plugins::default(),
        }
    }
}

impl ReproduceConfig {
    /// Fewest valid lane changes to simulate.
    pub fn target_cases(&self) -> usize {
        self.cases.unwrap_or(if self.quick { 100 } else { 880 })
    }
    /// The main reproduction's driver behaviour (the first of [`Self::behaviours`]).
    pub fn main_behaviour(&self) -> DriverBehaviour {
        self.behaviours
            .first()
            .copied()
            .unwrap_or(DriverBehaviour::LeaderOnly)
    }
}

/// One treatment under the paper's and the strict surrounding-vehicle rule (DML, each
/// rule's own normalised scale, and raw units).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RuleEffect {
    pub treatment: String,
    pub default_ate: f64,
    pub default_lower: f64,
    pub default_upper: f64,
    pub default_raw: f64,
    /// `None` when the strict rule leaves too few cases.
    pub strict_ate: Option<f64>,
    pub strict_lower: Option<f64>,
    pub strict_upper: Option<f64>,
    pub strict_raw: Option<f64>,
}

/// Valid cases and effects under both surrounding-vehicle rules (part of `summary.json`):
/// the paper's (FO / FT / BT fixed at the start of the manoeuvre, the default) and the
/// strict one (every SV keeps its role up to `t_e + 1 s`, [`crate::strict_rule`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RuleComparison {
    pub default_valid: usize,
    pub strict_valid: usize,
    /// Cases the strict rule rejects as `sv_changed`.
    pub sv_changed: usize,
    pub effects: Vec<RuleEffect>,
}

/// Estimates the effects on the strict cases with `cfg` (refuters off) and sets them beside
/// the default analysis.
pub fn compare_rules(
    default_valid: usize,
    default: &Analysis,
    strict: &Extraction,
    risk: &dyn InteractionRisk,
    cfg: &CausalConfig,
    estimators: &Estimators<'_>,
    observer: &dyn Observer,
) -> Result<RuleComparison, PipelineError> {
    let strict_an = if strict.lane_changes.len() >= MIN_STRICT_CASES {
        let table = feature_table(&strict.lane_changes, Aggregate::Mean, Some(risk));
        Some(analyse_with(
            &table,
            &without_refuters(cfg),
            estimators,
            observer,
        )?)
    } else {
        None
    };
    let effects = TREATMENTS
        .iter()
        .filter_map(|t| {
            let d = default.get(t)?;
            let s = strict_an.as_ref().and_then(|a| a.get(t));
            Some(RuleEffect {
                treatment: t.to_string(),
                default_ate: d.dml.ate.estimate,
                default_lower: d.dml.ate.lower,
                default_upper: d.dml.ate.upper,
                default_raw: d.dml.ate_raw.estimate,
                strict_ate: s.map(|s| s.dml.ate.estimate),
                strict_lower: s.map(|s| s.dml.ate.lower),
                strict_upper: s.map(|s| s.dml.ate.upper),
                strict_raw: s.map(|s| s.dml.ate_raw.estimate),
            })
        })
        .collect();
    Ok(RuleComparison {
        default_valid,
        strict_valid: strict.lane_changes.len(),
        sv_changed: strict
            .rejection_counts()
            .get("sv_changed")
            .copied()
            .unwrap_or(0),
        effects,
    })
}

/// `cfg` with every refuter switched off.
fn without_refuters(cfg: &CausalConfig) -> CausalConfig {
    let mut c = cfg.clone();
    c.refute.placebo = 0;
    c.refute.random_common_cause = 0;
    c.refute.subset = 0;
    c
}

/// The causal analysis of the paper's eight treatments, one observer step per treatment
/// (stage `effects`).
pub fn analyse(
    table: &FeatureTable,
    cfg: &CausalConfig,
    observer: &dyn Observer,
) -> Result<Analysis, PipelineError> {
    analyse_with(table, cfg, &Estimators::default(), observer)
}

/// [`analyse`] with estimators of the caller's own (default: those of `cfg`).
pub fn analyse_with(
    table: &FeatureTable,
    cfg: &CausalConfig,
    estimators: &Estimators<'_>,
    observer: &dyn Observer,
) -> Result<Analysis, PipelineError> {
    observer.start("effects", Some(TREATMENTS.len() as u64));
    let done = AtomicU64::new(0);
    let analysis = cautraj_causal::analyse_with_estimators(table, &[], cfg, estimators, &|p| {
        let now = p.index as u64;
        let before = done.fetch_max(now, Ordering::Relaxed);
        if now > before {
            observer.advance(now - before);
        }
    });
    observer.finish();
    Ok(analysis?)
}

/// An estimate against the simulator's per-case truth, for one treatment and one analysis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VersusTruth {
    /// Pearson r of the per-case θ with the per-case true effect.
    pub r: f64,
    /// Share of the cases whose true effect lies inside their θ's 95 % interval.
    pub coverage: f64,
}

/// One treatment's estimates against the simulator's true per-case effects.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TruthComparison {
    /// Mean true effect over the cases with one, raw (per unit of T, in units of y) and on
    /// the analysis' normalised scale.
    pub ate_raw: f64,
    pub ate: f64,
    /// The paper-like graph's and the pre-treatment set's CATE against the truth.
    pub paper: VersusTruth,
    pub pre_treatment: VersusTruth,
    /// What any function of the effect modifier alone can reach: the Pearson r of the truth
    /// with its own mean over the other cases of the same [`TRUTH_BINS`]-quantile bin of
    /// the first effect modifier (leave one out).
    pub ceiling: f64,
    /// Pearson r of θ with the truth's mean per bin: how well θ tracks the effect's
    /// dependence on the modifier.
    pub r_binned: f64,
}

/// `te`'s per-case effects against the true column `truth` (aligned with the table rows,
/// NaN where a case has none).
pub fn versus_truth(te: &TreatmentEffects, truth: &[f64]) -> VersusTruth {
    let idx: Vec<usize> = (0..truth.len()).filter(|&i| truth[i].is_finite()).collect();
    let tr: Vec<f64> = idx.iter().map(|&i| truth[i]).collect();
    let th: Vec<f64> = idx
        .iter()
        .map(|&i| te.cate.theta[i] * te.raw_factor)
        .collect();
    let covered = idx
        .iter()
        .zip(&tr)
        .filter(|&(&i, t)| {
            let (a, b) = (
                te.cate.lower[i] * te.raw_factor,
                te.cate.upper[i] * te.raw_factor,
            );
            *t >= a.min(b) && *t <= a.max(b)
        })
        .count();
    VersusTruth {
        r: stats::pearson(&th, &tr),
        coverage: covered as f64 / idx.len().max(1) as f64,
    }
}

/// The true effects against the paper-like (`te`) and the pre-treatment (`pe`) analysis of
/// one treatment; `x` is the first effect modifier's column.
pub fn compare_with_truth(
    te: &TreatmentEffects,
    pe: &TreatmentEffects,
    truth: &[f64],
    x: Option<&[f64]>,
) -> TruthComparison {
    let finite: Vec<f64> = truth.iter().copied().filter(|v| v.is_finite()).collect();
    let ate_raw = stats::or(stats::mean(&finite), 0.0);
    let (ceiling, r_binned) = match x {
        Some(x) => {
            let idx: Vec<usize> = (0..truth.len())
                .filter(|&i| truth[i].is_finite() && x[i].is_finite())
                .collect();
            let xs: Vec<f64> = idx.iter().map(|&i| x[i]).collect();
            let tr: Vec<f64> = idx.iter().map(|&i| truth[i]).collect();
            let th: Vec<f64> = idx.iter().map(|&i| te.cate.theta[i]).collect();
            let (loo, own) = stats::binned_means(&xs, &tr, TRUTH_BINS);
            (stats::pearson(&loo, &tr), stats::pearson(&th, &own))
        }
        None => (f64::NAN, f64::NAN),
    };
    TruthComparison {
        ate_raw,
        ate: ate_raw / te.raw_factor,
        paper: versus_truth(te, truth),
        pre_treatment: versus_truth(pe, truth),
        ceiling,
        r_binned,
    }
}

/// The example plan of the baseline MPC (the paper's Fig. 11) with the quintic beside it.
#[derive(Debug, Clone)]
pub struct ExamplePlan {
    /// Index of the case in the extraction's lane changes (the first of at least 3 s).
    pub case: usize,
    pub window: CaseWindow,
    pub plan: Result<BaselineOutcome, MpcError>,
    pub quintic: Option<Plan>,
}

/// The experiment's data of one behaviour: the cases every arm ran on.
#[derive(Debug, Clone)]
pub struct ArmsData {
    pub behaviour: String,
    /// Simulated again for the experiment (`None`: the main data served).
    pub simulated: Option<crate::SimulatedData>,
    /// Wall seconds spent simulating `simulated` (with its true effects); 0 without.
    pub simulate_seconds: f64,
}

/// The closed-loop evaluation of the held-out cases.
#[derive(Debug, Clone)]
pub struct ClosedLoop {
    pub settings: ClosedLoopSettings,
    pub comparison: Comparison,
    /// Wall time (s).
    pub seconds: f64,
}

/// Everything one [`run`] produced.
#[derive(Debug, Clone)]
pub struct Reproduction {
    pub config: ReproduceConfig,
    /// What the data are, in words (the report's source line).
    pub source: String,
    pub recordings: usize,
    /// Lane changes under the paper's SV rule and the strict one, on the same recordings.
    pub extraction: Extraction,
    pub strict: Extraction,
    /// The simulator's true effects per case (`None` for a dataset).
    pub truth: Option<TruthMap>,
    /// The run's one risk model: `y`, the evaluation metrics, the reference paths and the
    /// experiment use it ([`Plugins::risk`], or the interaction strength of the data).
    pub risk: SharedRisk,
    /// The feature table of the valid lane changes, with `y`.
    pub table: FeatureTable,
    /// The main analysis (paper-like graph, refuters on).
    pub analysis: Analysis,
    /// The pre-treatment adjustment set and the cross-vehicle graph (no refuters).
    pub pre_treatment: Analysis,
    pub cross_vehicle: Analysis,
    pub sv_rule: RuleComparison,
    /// The true effect per table row, per treatment of [`TREATMENTS`] (NaN where a case has
    /// none); `None` for a dataset.
    pub truth_columns: Option<Vec<Vec<f64>>>,
    /// Per treatment (in [`TREATMENTS`] order, `None` for a dataset or a treatment not
    /// analysed), the estimates against the truth.
    pub truth_comparisons: Vec<Option<TruthComparison>>,
    /// How the stage-2 columns respond to each treatment in the simulator's re-runs.
    pub responses: Option<Responses>,
    pub example: ExamplePlan,
    /// The prior (its gains from the search) and the regressors' RMSE table.
    pub prior: PriorWeights,
    pub rmse: RmseTable,
    pub grid: GainGrid,
    pub search: GainSearch,
    pub eval_config: EvalConfig,
    /// The cases outside the gain search's validation split, which every planner plans.
    pub held_out: Vec<LaneChange>,
    /// Every planner on the held-out cases (safe-gap target, and the literal target), and
    /// with the window ending at `t_e`.
    pub evaluation: Evaluation,
    pub evaluation_literal: Evaluation,
    pub evaluation_stage2: Evaluation,
    /// The causal-prior experiment, per behaviour and arm setting (empty when the data have
    /// fewer than [`crate::experiment::MIN_CASES`] cases).
    pub arms: Vec<ArmsRun>,
    pub arms_data: Vec<ArmsData>,
    pub closed_loop: Option<ClosedLoop>,
    /// Wall time of each stage (s), in order.
    pub timings: Vec<(String, f64)>,
}

/// Headline numbers of a run (`summary.json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub seed: u64,
    pub quick: bool,
    pub recordings: usize,
    pub candidates: usize,
    pub valid: usize,
    pub rejections: std::collections::BTreeMap<String, usize>,
    pub y_mean: f64,
    pub treatments: Vec<TreatmentSummary>,
    /// Valid cases and DML effects under the paper's and the strict SV rule.
    #[serde(default)]
    pub sv_rule: Option<RuleComparison>,
    /// Chosen gains of eq. 41.
    pub alpha0: f64,
    pub beta0: f64,
    /// (metric, baseline mean, causal mean) over the held-out cases.
    pub planning: Vec<(String, f64, Option<f64>)>,
    /// The planner table over the held-out cases, planned to the lateral settling.
    #[serde(default)]
    pub planners: Vec<PlannerRow>,
    /// The same planners with the window ending at `t_e` (stage 2 only).
    #[serde(default)]
    pub planners_stage2: Vec<PlannerRow>,
    /// The causal-prior experiment: every arm, per driver behaviour and information
    /// setting, on its held-out test cases.
    #[serde(default)]
    pub planning_arms: Vec<PlanningArm>,
}

/// One treatment's row of [`Summary`].
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TreatmentSummary {
    pub treatment: String,
    pub paper_ate: f64,
    pub gps_ate: f64,
    pub dml_ate: f64,
    pub dml_lower: f64,
    pub dml_upper: f64,
    /// `None` when the data are not simulated.
    pub true_ate: Option<f64>,
    pub cate_r: Option<f64>,
    pub coverage: Option<f64>,
    pub correlation: f64,
    pub gps_placebo_p: f64,
    pub dml_placebo_p: f64,
    /// DML ATE with the pre-treatment adjustment set (stage 1 only, stage-1 effect
    /// modifiers; [`CausalConfig::pre_treatment`]).
    pub pre_dml_ate: f64,
    pub pre_dml_lower: f64,
    pub pre_dml_upper: f64,
    pub pre_cate_r: Option<f64>,
    pub pre_coverage: Option<f64>,
    /// DML ATE under the paper-like graph with the cross-vehicle edges of section IV
    /// ([`GraphVariant::CrossVehicle`]).
    #[serde(default)]
    pub cross_dml_ate: Option<f64>,
}

/// The placebo p-value of a refuter, NaN when it did not run.
pub fn placebo_p(p: &Option<cautraj_causal::refute::PlaceboSummary>) -> f64 {
    p.as_ref().map_or(f64::NAN, |p| p.p_value)
}

impl Reproduction {
    /// The headline numbers (`summary.json`).
    pub fn summary(&self) -> Summary {
        let ex = &self.extraction;
        let y = self.table.column("y").unwrap_or(&[]);
        let mut treatments = Vec::new();
        for (j, tname) in TREATMENTS.iter().enumerate() {
            let (Some(te), Some(pe), Some(ce)) = (
                self.analysis.get(tname),
                self.pre_treatment.get(tname),
                self.cross_vehicle.get(tname),
            ) else {
                continue;
            };
            let tc = self.truth_comparisons.get(j).copied().flatten();
            treatments.push(TreatmentSummary {
                treatment: tname.to_string(),
                paper_ate: PAPER_ATE[j],
                gps_ate: te.gps.ate.estimate,
                dml_ate: te.dml.ate.estimate,
                dml_lower: te.dml.ate.lower,
                dml_upper: te.dml.ate.upper,
                true_ate: tc.map(|c| c.ate),
                cate_r: tc.map(|c| c.paper.r),
                coverage: tc.map(|c| c.paper.coverage),
                correlation: te.correlation,
                gps_placebo_p: placebo_p(&te.gps.placebo),
                dml_placebo_p: placebo_p(&te.dml.placebo),
                pre_dml_ate: pe.dml.ate.estimate,
                pre_dml_lower: pe.dml.ate.lower,
                pre_dml_upper: pe.dml.ate.upper,
                pre_cate_r: tc.map(|c| c.pre_treatment.r),
                pre_coverage: tc.map(|c| c.pre_treatment.coverage),
                cross_dml_ate: Some(ce.dml.ate.estimate),
            });
        }
        Summary {
            seed: self.config.seed,
            quick: self.config.quick,
            recordings: self.recordings,
            candidates: ex.candidates,
            valid: ex.lane_changes.len(),
            rejections: ex
                .rejection_counts()
                .into_iter()
                .map(|(k, v)| (k.to_string(), v))
                .collect(),
            y_mean: stats::or(stats::mean(y), 0.0),
            treatments,
            sv_rule: Some(self.sv_rule.clone()),
            alpha0: self.prior.alpha0,
            beta0: self.prior.beta0,
            planning: self
                .evaluation
                .summary
                .iter()
                .map(|m| (m.metric.clone(), m.baseline_mean, m.causal_mean))
                .collect(),
            planners: self.evaluation.planners.clone(),
            planners_stage2: self.evaluation_stage2.planners.clone(),
            planning_arms: self.arms.iter().flat_map(|r| r.rows.clone()).collect(),
        }
    }

    /// The example's lane change.
    pub fn example_case(&self) -> &LaneChange {
        &self.extraction.lane_changes[self.example.case]
    }
}

/// The simulated data's source line.
fn simulated_source(d: &crate::SimulatedData, seed: u64) -> String {
    format!(
        "simulator (default configuration, {} drivers, with an {:.0} m section, {} recordings of {:.0} min, seed {})",
        d.config.behaviour.name(),
        d.config.section_length,
        d.recordings,
        d.config.duration_s / 60.0,
        seed
    )
}

/// Runs the reproduction (see the module documentation). Progress goes to `observer`.
pub fn run(cfg: &ReproduceConfig, observer: &dyn Observer) -> Result<Reproduction, PipelineError> {
    let mut timings: Vec<(String, f64)> = Vec::new();
    let mut time =
        |name: &str, t0: Instant| timings.push((name.to_string(), t0.elapsed().as_secs_f64()));
    let target = cfg.target_cases();
    cautraj_prior::check_extra_planners(&cfg.plugins.planners)?;

    // 1. data
    let t0 = Instant::now();
    let (source, recordings, extraction, strict, truth, risk) = match &cfg.data {
        DataSource::Simulated => {
            let risk = match &cfg.plugins.risk {
                Some(r) => r.clone(),
                None => SharedRisk::new(crate::risk_for_simulation(
                    &RiskConfig::default(),
                    &crate::sim_config(),
                )?),
            };
            let d = crate::simulate_data_with(
                &SimConfig {
                    behaviour: cfg.main_behaviour(),
                    ..crate::sim_config()
                },
                cfg.seed,
                target,
                &*risk,
                &cfg.work_dir.join("data"),
                observer,
            )?;
            let source = simulated_source(&d, cfg.seed);
            (
                source,
                d.recordings,
                d.extraction,
                d.strict,
                Some(d.truth),
                risk,
            )
        }
        DataSource::Source(src) => {
            let ecfg = ExtractConfig::default();
            let mut both = crate::extract::extract_sources(
                &[src.as_ref()],
                None,
                &[ecfg.clone(), crate::strict_rule(&ecfg)],
                observer,
            )?;
            let (ex, strict) = (both.remove(0), both.remove(0));
            let risk = match &cfg.plugins.risk {
                Some(r) => r.clone(),
                None => SharedRisk::new(crate::risk_for_cases(
                    FieldKind::Gaussian,
                    &RiskConfig::default(),
                    &ex.lane_changes,
                )?),
            };
            let n = ex.recordings;
            (src.describe(), n, ex, strict, None, risk)
        }
    };
    time("data (simulate + read + extract + truth)", t0);
    if extraction.lane_changes.len() < MIN_LANE_CHANGES {
        return Err(PipelineError::TooFewLaneChanges {
            found: extraction.lane_changes.len(),
            needed: MIN_LANE_CHANGES,
            what: "the causal analysis".into(),
        });
    }
    let cases = &extraction.lane_changes;

    // 2. features and y
    let t0 = Instant::now();
    let table = feature_table(cases, Aggregate::Mean, Some(&*risk));
    time("features + y", t0);

    // 3. causal effects: the paper-like graph with refuters, the pre-treatment set and the
    // cross-vehicle graph without, and the strict SV rule
    let t0 = Instant::now();
    let mut ccfg = CausalConfig {
        seed: cfg.seed,
        ..Default::default()
    };
    ccfg.refute.placebo = if cfg.quick { 10 } else { 50 };
    let estimators = cfg.plugins.estimators();
    let analysis = analyse_with(&table, &ccfg, &estimators, observer)?;
    time("causal effects (GPS, DML, refuters)", t0);
    let t0 = Instant::now();
    let pre_cfg = without_refuters(&CausalConfig {
        seed: cfg.seed,
        ..CausalConfig::pre_treatment()
    });
    let pre_treatment = analyse_with(&table, &pre_cfg, &estimators, observer)?;
    time("causal effects, pre-treatment adjustment (DML, GPS)", t0);
    let t0 = Instant::now();
    let cross_cfg = CausalConfig {
        graph: GraphVariant::CrossVehicle,
        refute: pre_cfg.refute.clone(),
        ..ccfg.clone()
    };
    let cross_vehicle = analyse_with(&table, &cross_cfg, &estimators, observer)?;
    time("causal effects, cross-vehicle graph (DML, GPS)", t0);
    let t0 = Instant::now();
    let sv_rule = compare_rules(
        cases.len(),
        &analysis,
        &strict,
        &*risk,
        &ccfg,
        &estimators,
        observer,
    )?;
    time("causal effects, strict SV rule (DML, GPS)", t0);

    // truth aligned with the table rows, and the stage-2 responses
    let truth_columns: Option<Vec<Vec<f64>>> = truth.as_ref().map(|m| {
        (0..TREATMENTS.len())
            .map(|j| {
                table
                    .ids
                    .iter()
                    .map(|id| m.get(&case_key(id)).map_or(f64::NAN, |r| r[j].effect))
                    .collect()
            })
            .collect()
    });
    let truth_comparisons = TREATMENTS
        .iter()
        .enumerate()
        .map(|(j, t)| {
            let tc = truth_columns.as_ref()?;
            let (te, pe) = (analysis.get(t)?, pre_treatment.get(t)?);
            let x = te.x.first().and_then(|c| table.column(c).ok());
            Some(compare_with_truth(te, pe, &tc[j], x))
        })
        .collect();
    let responses = truth.as_ref().map(|m| {
        let mut r = Responses::new(&Treatment::PAPER);
        for row in table.ids.iter().filter_map(|id| m.get(&case_key(id))) {
            for (j, c) in row.iter().enumerate() {
                r.add(j, c);
            }
        }
        r
    });

    // 4. an example plan of the baseline MPC, the quintic reference beside it
    let t0 = Instant::now();
    let case = cases
        .iter()
        .position(|lc| lc.duration() >= 3.0)
        .unwrap_or(0);
    let planner = BaselineMpc::new(BaselineConfig::default())?.with_risk(risk.clone());
    let window = case_window(&cases[case], WindowEnd::Settle)?;
    let example = ExamplePlan {
        case,
        plan: planner.plan_detailed(&window.scenario),
        quintic: QuinticPlanner::default().plan(&window.scenario).ok(),
        window,
    };
    time("example plan", t0);

    // 5. the prior (stage-1 conditions → CATE), its gains, and every planner on the cases
    // outside the gain search
    let t0 = Instant::now();
    let pcfg = PriorConfig {
        seed: cfg.seed,
        ..PriorConfig::default()
    };
    observer.start("prior", None);
    let (mut prior, rmse) = train_prior_with(
        &table,
        &analysis.cate_table(true),
        &pcfg,
        cfg.plugins.prior_model.as_deref(),
    )?;
    time(
        "prior: regressors (75/25 + 5-fold RMSE table, saved models)",
        t0,
    );
    let t0 = Instant::now();
    // the IS metrics of the evaluation with the data's own risk model, the one of `y`
    let eval_config = EvalConfig {
        risk: Some(risk.clone()),
        extra_planners: cfg.plugins.planners.clone(),
        ..EvalConfig::default()
    };
    let grid = GainGrid {
        seed: cfg.seed,
        ..GainGrid::default()
    };
    let search = tune_gains(&mut prior, cases, &table, &eval_config, &grid)?;
    observer.finish();
    time(
        "prior: gain search (α0, β0 grid on the validation split)",
        t0,
    );
    let t0 = Instant::now();
    let validation: std::collections::HashSet<usize> = search.validation.iter().copied().collect();
    let held_out: Vec<LaneChange> = (0..cases.len())
        .filter(|i| !validation.contains(i))
        .map(|i| cases[i].clone())
        .collect();
    observer.start("planning", Some(held_out.len() as u64));
    // the baseline is planned once per case for both causal targets
    let mut evals = evaluate_targets(
        &held_out,
        Some(&prior),
        &table,
        &eval_config,
        &[eval_config.causal.target, TargetMode::Literal],
        &|| observer.advance(1),
    )?;
    observer.finish();
    let (Some(evaluation_literal), Some(evaluation)) = (evals.pop(), evals.pop()) else {
        return Err(PipelineError::Config(
            "the evaluation returned fewer than two targets".into(),
        ));
    };
    // the same cases with the window ending at t_e (the stage-2-only posing)
    let evaluation_stage2 = evaluate(
        &held_out,
        None,
        &table,
        &EvalConfig {
            window: WindowEnd::StageTwo,
            keep_traces: false,
            ..eval_config.clone()
        },
    )?;
    time(
        "planners on every held-out case (two causal targets, stage-2 window)",
        t0,
    );

    // 6. the causal-prior experiment, per simulated driver behaviour (or on the data set)
    let t0 = Instant::now();
    let (arms, arms_data) = run_arms_all(
        cfg,
        &extraction,
        &table,
        truth.as_ref(),
        &risk,
        target,
        observer,
    )?;
    time("causal-prior experiment (arms per behaviour)", t0);

    // 7. the closed loop on the held-out cases
    let closed_loop = if cfg.closed_loop {
        let t0 = Instant::now();
        let settings = ClosedLoopSettings {
            causal: eval_config.causal.clone(),
            quintic: eval_config.quintic,
            window: eval_config.window,
            ..Default::default()
        };
        let comparison = compare_planners(
            &held_out,
            None,
            &table,
            Some(&prior),
            &risk,
            &settings,
            observer,
        );
        let seconds = t0.elapsed().as_secs_f64();
        time("closed loop: replay, baseline, causal, quintic", t0);
        Some(ClosedLoop {
            settings,
            comparison,
            seconds,
        })
    } else {
        None
    };

    Ok(Reproduction {
        config: cfg.clone(),
        source,
        recordings,
        extraction,
        strict,
        truth,
        risk,
        table,
        analysis,
        pre_treatment,
        cross_vehicle,
        sv_rule,
        truth_columns,
        truth_comparisons,
        responses,
        example,
        prior,
        rmse,
        grid,
        search,
        eval_config,
        held_out,
        evaluation,
        evaluation_literal,
        evaluation_stage2,
        arms,
        arms_data,
        closed_loop,
        timings,
    })
}

/// The experiment on every behaviour of the configuration (simulated data), or once on a
/// data set without truth. The main data serve the first behaviour when they have
/// [`MIN_ARMS_CASES`] cases; otherwise, and for the other behaviours, the simulator runs
/// again with the same seeds into `data_<behaviour>`.
fn run_arms_all(
    cfg: &ReproduceConfig,
    ex: &Extraction,
    table: &FeatureTable,
    truth: Option<&TruthMap>,
    risk: &SharedRisk,
    target: usize,
    observer: &dyn Observer,
) -> Result<(Vec<ArmsRun>, Vec<ArmsData>), PipelineError> {
    let presets: Vec<ArmSettings> = cfg
        .baselines
        .iter()
        .map(|s| ArmSettings {
            seed: cfg.seed,
            ..s.clone()
        })
        .collect();
    let (mut runs, mut data) = (Vec::new(), Vec::new());
    let Some(truth) = truth else {
        if ex.lane_changes.len() < crate::experiment::MIN_CASES {
            return Ok((runs, data));
        }
        let none = vec![None; ex.lane_changes.len()];
        let name = match &cfg.data {
            DataSource::Source(src) => src.name(),
            DataSource::Simulated => "data",
        };
        for settings in &presets {
            runs.push(run_arms(
                name,
                &ex.lane_changes,
                table,
                &none,
                risk,
                &cfg.plugins,
                settings,
                observer,
            )?);
        }
        data.push(ArmsData {
            behaviour: name.to_string(),
            simulated: None,
            simulate_seconds: 0.0,
        });
        return Ok((runs, data));
    };
    for (k, b) in cfg.behaviours.iter().enumerate() {
        let reuse = k == 0 && ex.lane_changes.len() >= MIN_ARMS_CASES;
        let t_sim = Instant::now();
        let sim = if reuse {
            None
        } else {
            Some(crate::simulate_data_with(
                &SimConfig {
                    behaviour: *b,
                    ..crate::sim_config()
                },
                cfg.seed,
                target.max(MIN_ARMS_CASES),
                &**risk,
                &cfg.work_dir.join(format!("data_{}", b.name())),
                observer,
            )?)
        };
        let simulate_seconds = if reuse {
            0.0
        } else {
            t_sim.elapsed().as_secs_f64()
        };
        let (cases, t, oracle) = match &sim {
            None => (
                &ex.lane_changes,
                table.clone(),
                oracle_theta(&ex.lane_changes, truth),
            ),
            Some(d) => {
                let cases = &d.extraction.lane_changes;
                (
                    cases,
                    feature_table(cases, Aggregate::Mean, Some(&**risk)),
                    oracle_theta(cases, &d.truth),
                )
            }
        };
        for settings in &presets {
            runs.push(run_arms(
                b.name(),
                cases,
                &t,
                &oracle,
                risk,
                &cfg.plugins,
                settings,
                observer,
            )?);
        }
        data.push(ArmsData {
            behaviour: b.name().to_string(),
            simulated: sim,
            simulate_seconds,
        });
    }
    Ok((runs, data))
}
