//! Evaluation of the planners against the human trajectory (paper section III.C, Figs.
//! 11–15).
//!
//! For every lane change: cut the planning problem with [`cautraj_mpc::case_window`] (from
//! the start of stage 2 to the lateral settling by default, FO/FT/BT replayed), plan it with
//! the baseline MPC, the causal-prior MPC (when weights are given) and the two reference
//! planners (the minimum-jerk quintic and lane keeping, which get exactly the same
//! problem), and compare every plan with the human at the same times.

use std::collections::HashMap;
use std::sync::Arc;
use std::time::Instant;

use cautraj_core::{
    CaseId, FeatureTable, InteractionRisk, LaneChange, Plan, Planner, SharedRisk, VehicleState,
};
use cautraj_mpc::reference::{ReferencePath, boxes_may_overlap};
pub use cautraj_mpc::{CaseWindow, WindowEnd};
use cautraj_mpc::{LaneKeeping, QuinticPlanner, case_window};
use cautraj_risk::InteractionStrength;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use statrs::distribution::{Binomial, ContinuousCDF, DiscreteCDF, StudentsT};

use crate::causal_mpc::{CausalMpc, CausalMpcConfig, TargetMode};
use crate::error::PriorError;
use crate::prior::{PriorWeights, SvWeights, train_test_split};

/// The planning problem of a lane change as the evaluation poses it (see
/// [`cautraj_mpc::case_window`]).
pub fn scenario_from_case(lc: &LaneChange, end: WindowEnd) -> Result<CaseWindow, PriorError> {
    case_window(lc, end).map_err(|e| PriorError::Case {
        case: lc.id.to_string(),
        reason: e.to_string(),
    })
}

/// The metrics of one trajectory (a plan, or the human one with zero deviations).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrajMetrics {
    /// Euclidean distance to the human position at matching times (m): max and mean.
    pub pos_dev_max: f64,
    pub pos_dev_mean: f64,
    /// Mean |Δs| (longitudinal) and mean |Δd| (lateral) parts of the position deviation (m).
    pub lon_dev_mean: f64,
    pub lat_dev_mean: f64,
    /// The same over the stage-2 samples (`t_s` to `t_e`) only.
    pub lon_dev_mean_stage2: f64,
    pub lat_dev_mean_stage2: f64,
    /// The same over the samples after `t_e` (`None` when the window ends at `t_e`).
    pub lon_dev_mean_after: Option<f64>,
    pub lat_dev_mean_after: Option<f64>,
    /// |v_lat − v_lat,human| of the box centre (m/s): max and mean.
    pub lat_speed_dev_max: f64,
    pub lat_speed_dev_mean: f64,
    /// Std of the yaw angle (rad) and of the yaw rate (rad/s); yaw is the direction of the
    /// box centre's velocity, as a dataset gives it.
    pub yaw_std: f64,
    pub yaw_rate_std: f64,
    /// Std of the longitudinal acceleration (m/s²).
    pub accel_std: f64,
    /// Mean |a − a_human| of the longitudinal acceleration at matching times (m/s²): how
    /// closely the plan's speed changes follow the human's, sample by sample, where the
    /// std above only compares their spread.
    #[serde(default)]
    pub accel_dev_mean: f64,
    /// Minimum bumper gap to a laterally overlapping SV (m; `None` if never overlapping).
    pub min_gap: Option<f64>,
    /// Minimum time to collision with a laterally overlapping, closing SV (s).
    pub min_ttc: Option<f64>,
    /// Maximum interaction strength with FO/FT/BT along the trajectory.
    pub max_is: f64,
    /// Samples at which the LCV's box (turned by its yaw) overlaps an SV's box.
    pub collisions: usize,
    /// MPC steps where the solver failed and the previous plan was used.
    pub fallbacks: usize,
}

/// Samples of a trajectory at the box centre: time, position, velocity (`vx` along `s`,
/// `vy` along `d`), yaw (direction of the velocity), longitudinal acceleration and speed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TraceRow {
    pub t: f64,
    pub x: f64,
    pub y: f64,
    pub vx: f64,
    pub vy: f64,
    pub yaw: f64,
    pub a: f64,
    pub v: f64,
}

fn std(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return 0.0;
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

/// The human trajectory as trace rows.
pub fn human_trace(h: &[VehicleState]) -> Vec<TraceRow> {
    h.iter()
        .map(|s| TraceRow {
            t: s.t,
            x: s.s,
            y: s.d,
            vx: s.vs,
            vy: s.vd,
            yaw: s.heading(),
            a: s.a_s,
            v: s.vs.hypot(s.vd),
        })
        .collect()
}

/// A plan as trace rows (its box-centre position and velocity).
pub fn plan_trace(p: &Plan) -> Vec<TraceRow> {
    p.steps
        .iter()
        .map(|s| TraceRow {
            t: s.t,
            x: s.x,
            y: s.y,
            vx: s.vs,
            vy: s.vd,
            yaw: s.vd.atan2(s.vs),
            a: s.a,
            v: s.vs.hypot(s.vd),
        })
        .collect()
}

fn as_state(r: &TraceRow, like: &VehicleState) -> VehicleState {
    VehicleState {
        t: r.t,
        s: r.x,
        d: r.y,
        vs: r.vx,
        vd: r.vy,
        a_s: r.a,
        a_d: 0.0,
        ..*like
    }
}

/// Metrics of `trace` against the human trace (same times, index by index).
pub fn metrics(
    trace: &[TraceRow],
    human: &[TraceRow],
    window: &CaseWindow,
    risk: &dyn InteractionRisk,
    fallbacks: usize,
) -> TrajMetrics {
    let n = trace.len().min(human.len());
    let dev: Vec<f64> = (0..n)
        .map(|k| (trace[k].x - human[k].x).hypot(trace[k].y - human[k].y))
        .collect();
    let ldev: Vec<f64> = (0..n).map(|k| (trace[k].vy - human[k].vy).abs()).collect();
    let dx: Vec<f64> = (0..n).map(|k| (trace[k].x - human[k].x).abs()).collect();
    let dy: Vec<f64> = (0..n).map(|k| (trace[k].y - human[k].y).abs()).collect();
    let max = |v: &[f64]| v.iter().copied().fold(0.0f64, f64::max);
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let n2 = window.stage2_samples.min(n);
    let after = |v: &[f64]| (n > n2).then(|| mean(&v[n2..]));
    let yaw: Vec<f64> = trace[..n].iter().map(|r| r.yaw).collect();
    let dt = window.scenario.dt;
    let yaw_rate: Vec<f64> = yaw.windows(2).map(|w| (w[1] - w[0]) / dt).collect();
    let acc: Vec<f64> = trace[..n].iter().map(|r| r.a).collect();
    let adev: Vec<f64> = (0..n).map(|k| (trace[k].a - human[k].a).abs()).collect();
    let ego = &window.scenario.ego;
    let mut min_gap: Option<f64> = None;
    let mut min_ttc: Option<f64> = None;
    let mut max_is = 0.0f64;
    let mut collisions = 0usize;
    for (k, r) in trace[..n].iter().enumerate() {
        let e = as_state(r, ego);
        let mut hit = false;
        for sv in &window.scenario.surrounding {
            let Some(o) = sv.states.get(k) else { continue };
            let is = risk.strength(&e, o);
            if is.is_finite() {
                max_is = max_is.max(is);
            }
            hit |= boxes_may_overlap(
                (e.s, e.d, e.length, e.width, r.yaw),
                (o.s, o.d, o.length, o.width, o.heading()),
                0.0,
            );
            let lat_overlap = (e.d - o.d).abs() < 0.5 * (e.width + o.width);
            if !lat_overlap {
                continue;
            }
            let dx = o.s - e.s;
            let gap = dx.abs() - 0.5 * (e.length + o.length);
            min_gap = Some(min_gap.map_or(gap, |g| g.min(gap)));
            let closing = if dx >= 0.0 { e.vs - o.vs } else { o.vs - e.vs };
            if closing > 1e-6 && gap > 0.0 {
                let ttc = gap / closing;
                min_ttc = Some(min_ttc.map_or(ttc, |g| g.min(ttc)));
            }
        }
        collisions += usize::from(hit);
    }
    TrajMetrics {
        pos_dev_max: max(&dev),
        pos_dev_mean: mean(&dev),
        lon_dev_mean: mean(&dx),
        lat_dev_mean: mean(&dy),
        lon_dev_mean_stage2: mean(&dx[..n2]),
        lat_dev_mean_stage2: mean(&dy[..n2]),
        lon_dev_mean_after: after(&dx),
        lat_dev_mean_after: after(&dy),
        lat_speed_dev_max: max(&ldev),
        lat_speed_dev_mean: mean(&ldev),
        yaw_std: std(&yaw),
        yaw_rate_std: std(&yaw_rate),
        accel_std: std(&acc),
        accel_dev_mean: mean(&adev),
        min_gap,
        min_ttc,
        max_is,
        collisions,
        fallbacks,
    }
}

/// Evaluation settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalConfig {
    /// The causal planner's configuration; its `baseline` field also configures the
    /// baseline planner, so both share reference path, weights and limits.
    pub causal: CausalMpcConfig,
    /// Without a prior: run the causal planner with uniform weights and these gains
    /// (`None`: baseline only).
    pub uniform_gains: Option<(f64, f64)>,
    /// Keep the trajectories of every case in memory for the figures.
    pub keep_traces: bool,
    /// Where the planning window ends (default: at the lateral settling).
    pub window: WindowEnd,
    /// Also plan every case with the reference planners (quintic, lane keeping).
    pub references: bool,
    /// The quintic reference planner.
    pub quintic: QuinticPlanner,
    /// The run's one risk model: the IS metrics of the human and every planner, and the
    /// potential of the planners' reference path. The data's own, the one its `y` was
    /// computed with, so that the metrics, the plans and `y` agree (`None`:
    /// [`InteractionStrength::default`], a 3.75 m lane). Set by the caller, not read from a
    /// settings file; it replaces whatever `causal.baseline.risk` holds.
    #[serde(skip)]
    pub risk: Option<SharedRisk>,
    /// Planners of the caller's own, planned on every case through [`Planner`] alone and
    /// reported beside the built-in ones (one planner-table row each, on the cases where
    /// it, the human and the baseline all have metrics). Not read from a settings file.
    #[serde(skip)]
    pub extra_planners: Vec<ExtraPlanner>,
}

/// A planner evaluated beside the built-in ones ([`EvalConfig::extra_planners`]).
#[derive(Clone)]
pub struct ExtraPlanner {
    /// Its name in the planner table (not one of [`PLANNERS`]).
    pub name: String,
    pub planner: Arc<dyn Planner + Send + Sync>,
}

/// Extra planners need names of their own: none of [`PLANNERS`], no two alike.
pub fn check_extra_planners(extra: &[ExtraPlanner]) -> Result<(), PriorError> {
    for (k, e) in extra.iter().enumerate() {
        if PLANNERS.contains(&e.name.as_str()) || extra[..k].iter().any(|o| o.name == e.name) {
            return Err(PriorError::Config(format!(
                "extra planner name `{}` is taken (built-in names: {})",
                e.name,
                PLANNERS.join(", ")
            )));
        }
    }
    Ok(())
}

impl ExtraPlanner {
    pub fn new(name: impl Into<String>, planner: impl Planner + Send + Sync + 'static) -> Self {
        Self {
            name: name.into(),
            planner: Arc::new(planner),
        }
    }
}

impl std::fmt::Debug for ExtraPlanner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ExtraPlanner")
            .field("name", &self.name)
            .finish_non_exhaustive()
    }
}

/// Equal when the names agree and the planner is the same instance.
impl PartialEq for ExtraPlanner {
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name && Arc::ptr_eq(&self.planner, &other.planner)
    }
}

impl EvalConfig {
    /// The risk model of the metrics and the reference path ([`EvalConfig::risk`] or the
    /// default).
    pub fn risk_model(&self) -> SharedRisk {
        self.risk
            .clone()
            .unwrap_or_else(|| SharedRisk::new(InteractionStrength::default()))
    }
    /// `config` with the run's risk model as its reference path's: every causal planner an
    /// evaluation builds goes through this.
    pub fn with_risk(&self, config: &CausalMpcConfig) -> CausalMpcConfig {
        let mut c = config.clone();
        c.baseline.risk = Some(self.risk_model());
        c
    }
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self {
            causal: CausalMpcConfig::default(),
            uniform_gains: None,
            keep_traces: true,
            window: WindowEnd::Settle,
            references: true,
            quintic: QuinticPlanner::default(),
            risk: None,
            extra_planners: Vec::new(),
        }
    }
}

/// The planners of an evaluation, in table order.
pub const PLANNERS: [&str; 5] = ["human", "baseline", "causal", "quintic", "lane_keeping"];

/// Trajectories of one case (not serialised; used for the figures).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CaseTraces {
    pub human: Vec<TraceRow>,
    pub baseline: Vec<TraceRow>,
    pub causal: Vec<TraceRow>,
    pub quintic: Vec<TraceRow>,
    pub lane_keeping: Vec<TraceRow>,
}

impl CaseTraces {
    /// The trace of a planner of [`PLANNERS`] (empty when it did not run).
    pub fn get(&self, planner: &str) -> &[TraceRow] {
        match planner {
            "human" => &self.human,
            "baseline" => &self.baseline,
            "causal" => &self.causal,
            "quintic" => &self.quintic,
            "lane_keeping" => &self.lane_keeping,
            _ => &[],
        }
    }
}

/// Everything about one case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseResult {
    /// Index into the `cases` slice.
    pub index: usize,
    pub id: String,
    /// Predicted `[θ_FO, θ_FT, θ_BT]` and the eq. 41 weights used.
    pub theta: Option<[f64; 3]>,
    pub weights: Option<SvWeights>,
    pub human: Option<TrajMetrics>,
    pub baseline: Option<TrajMetrics>,
    pub causal: Option<TrajMetrics>,
    #[serde(default)]
    pub quintic: Option<TrajMetrics>,
    #[serde(default)]
    pub lane_keeping: Option<TrajMetrics>,
    /// The metrics of each of [`EvalConfig::extra_planners`], by name (`None`: it failed).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub extra: Vec<(String, Option<TrajMetrics>)>,
    /// Samples of the planning window, how many of them are stage 2, and whether it ends at
    /// an observed lateral settling.
    #[serde(default)]
    pub samples: usize,
    #[serde(default)]
    pub stage2_samples: usize,
    #[serde(default)]
    pub settled: bool,
    /// Wall time of planning the baseline and the causal plan, metrics included (ms).
    pub plan_ms: f64,
    pub errors: Vec<String>,
    #[serde(skip)]
    pub traces: Option<CaseTraces>,
}

impl CaseResult {
    /// The metrics of a planner of [`PLANNERS`] or of an extra planner, by name.
    pub fn get(&self, planner: &str) -> Option<&TrajMetrics> {
        match planner {
            "human" => self.human.as_ref(),
            "baseline" => self.baseline.as_ref(),
            "causal" => self.causal.as_ref(),
            "quintic" => self.quintic.as_ref(),
            "lane_keeping" => self.lane_keeping.as_ref(),
            other => self
                .extra
                .iter()
                .find(|(n, _)| n == other)
                .and_then(|(_, m)| m.as_ref()),
        }
    }
}

/// Summary of one metric over the cases where both planners produced it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricSummary {
    pub metric: String,
    pub n: usize,
    pub human_mean: Option<f64>,
    pub baseline_mean: f64,
    pub baseline_median: f64,
    pub causal_mean: Option<f64>,
    pub causal_median: Option<f64>,
    /// Mean of (causal − baseline) and its paired tests (two-sided).
    pub mean_diff: Option<f64>,
    pub causal_lower: Option<usize>,
    pub sign_test_p: Option<f64>,
    pub t_test_p: Option<f64>,
}

/// One row of the planner table: a planner's metrics over the cases every planner of the
/// evaluation planned (per-case maxima summarised by their median, per-case means by their
/// mean, as in the paper's Fig. 12 reading).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannerRow {
    pub planner: String,
    pub n: usize,
    pub pos_dev_max_median: f64,
    pub pos_dev_max_mean: f64,
    pub pos_dev_mean_mean: f64,
    pub lon_dev_mean_mean: f64,
    pub lat_dev_mean_mean: f64,
    pub lon_dev_stage2_mean: f64,
    pub lat_dev_stage2_mean: f64,
    pub lon_dev_after_mean: Option<f64>,
    pub lat_dev_after_mean: Option<f64>,
    pub lat_speed_dev_max_median: f64,
    pub lat_speed_dev_mean_mean: f64,
    pub yaw_std_mean: f64,
    pub yaw_rate_std_mean: f64,
    pub accel_std_mean: f64,
    #[serde(default)]
    pub accel_dev_mean_mean: f64,
    pub max_is_mean: f64,
    /// Cases whose max IS along the plan exceeds the human's by more than 10 % (and 0.01).
    pub max_is_above_human: usize,
    /// Cases with at least one sample of box overlap with an SV.
    pub collision_cases: usize,
    /// Cases with at least one solver fallback step.
    pub fallback_cases: usize,
}

/// Counts of per-case failures (the run never aborts on one case).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Failures {
    /// No planning problem could be cut from the case, or its feature row was missing.
    pub invalid_case: usize,
    pub baseline: usize,
    pub causal: usize,
    /// Plans with at least one solver fallback step.
    pub baseline_with_fallbacks: usize,
    pub causal_with_fallbacks: usize,
    #[serde(default)]
    pub quintic: usize,
    #[serde(default)]
    pub lane_keeping: usize,
}

/// Result of [`evaluate`]; serialises to JSON (summary + per-case table).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    pub n_cases: usize,
    pub causal_run: bool,
    pub target: crate::causal_mpc::TargetMode,
    pub alpha0: Option<f64>,
    pub beta0: Option<f64>,
    #[serde(default)]
    pub window: WindowEnd,
    /// Cases whose window ends at an observed lateral settling.
    #[serde(default)]
    pub settled_cases: usize,
    pub failures: Failures,
    /// Baseline versus causal, metric by metric, with paired tests.
    pub summary: Vec<MetricSummary>,
    /// Every planner (and the human) on the common cases.
    #[serde(default)]
    pub planners: Vec<PlannerRow>,
    pub cases: Vec<CaseResult>,
    /// Wall time of the whole evaluation (s).
    pub seconds: f64,
}

/// Paired comparison of `b` (baseline) and `c` (causal): mean difference c − b, number of
/// cases with c < b, two-sided sign-test p (ties dropped) and paired t-test p.
pub fn paired_tests(b: &[f64], c: &[f64]) -> (f64, usize, Option<f64>, Option<f64>) {
    let d: Vec<f64> = b.iter().zip(c).map(|(x, y)| y - x).collect();
    let n = d.len();
    let mean = d.iter().sum::<f64>() / n.max(1) as f64;
    let lower = d.iter().filter(|&&x| x < 0.0).count();
    let higher = d.iter().filter(|&&x| x > 0.0).count();
    let m = (lower + higher) as u64;
    let sign_p = if m > 0 {
        Binomial::new(0.5, m).ok().map(|bin| {
            let k = lower.min(higher) as u64;
            (2.0 * bin.cdf(k)).min(1.0)
        })
    } else {
        None
    };
    let sd = std(&d);
    let t_p = if n >= 2 && sd > 0.0 {
        let t = mean / (sd / (n as f64).sqrt());
        StudentsT::new(0.0, 1.0, (n - 1) as f64)
            .ok()
            .map(|st| (2.0 * (1.0 - st.cdf(t.abs()))).clamp(0.0, 1.0))
    } else {
        None
    };
    (mean, lower, sign_p, t_p)
}

type Getter = fn(&TrajMetrics) -> Option<f64>;

const METRICS: [(&str, Getter); 19] = [
    ("pos_dev_max", |m| Some(m.pos_dev_max)),
    ("pos_dev_mean", |m| Some(m.pos_dev_mean)),
    ("lon_dev_mean", |m| Some(m.lon_dev_mean)),
    ("lat_dev_mean", |m| Some(m.lat_dev_mean)),
    ("lon_dev_mean_stage2", |m| Some(m.lon_dev_mean_stage2)),
    ("lat_dev_mean_stage2", |m| Some(m.lat_dev_mean_stage2)),
    ("lon_dev_mean_after", |m| m.lon_dev_mean_after),
    ("lat_dev_mean_after", |m| m.lat_dev_mean_after),
    ("lat_speed_dev_max", |m| Some(m.lat_speed_dev_max)),
    ("lat_speed_dev_mean", |m| Some(m.lat_speed_dev_mean)),
    ("yaw_std", |m| Some(m.yaw_std)),
    ("yaw_rate_std", |m| Some(m.yaw_rate_std)),
    ("accel_std", |m| Some(m.accel_std)),
    ("accel_dev_mean", |m| Some(m.accel_dev_mean)),
    ("min_gap", |m| m.min_gap),
    ("min_ttc", |m| m.min_ttc),
    ("max_is", |m| Some(m.max_is)),
    ("collisions", |m| Some(m.collisions as f64)),
    ("fallbacks", |m| Some(m.fallbacks as f64)),
];

/// Median ([`cautraj_core::stats::median`]); 0 for no values.
fn median(v: &[f64]) -> f64 {
    cautraj_core::stats::or(cautraj_core::stats::median(v), 0.0)
}

/// Mean ([`cautraj_core::stats::mean`]); 0 for no values.
fn mean(v: &[f64]) -> f64 {
    cautraj_core::stats::or(cautraj_core::stats::mean(v), 0.0)
}

fn summarise(cases: &[CaseResult], causal_run: bool) -> Vec<MetricSummary> {
    METRICS
        .iter()
        .map(|(name, get)| {
            let mut b = Vec::new();
            let mut c = Vec::new();
            let mut h = Vec::new();
            for r in cases {
                let Some(bm) = r.baseline.as_ref().and_then(get) else {
                    continue;
                };
                if causal_run {
                    let Some(cm) = r.causal.as_ref().and_then(get) else {
                        continue;
                    };
                    c.push(cm);
                }
                b.push(bm);
                if let Some(hm) = r.human.as_ref().and_then(get) {
                    h.push(hm);
                }
            }
            let (diff, lower, sp, tp) = if causal_run && !b.is_empty() {
                let (d, l, s, t) = paired_tests(&b, &c);
                (Some(d), Some(l), s, t)
            } else {
                (None, None, None, None)
            };
            MetricSummary {
                metric: name.to_string(),
                n: b.len(),
                human_mean: (!h.is_empty()).then(|| mean(&h)),
                baseline_mean: mean(&b),
                baseline_median: median(&b),
                causal_mean: (causal_run && !c.is_empty()).then(|| mean(&c)),
                causal_median: (causal_run && !c.is_empty()).then(|| median(&c)),
                mean_diff: diff,
                causal_lower: lower,
                sign_test_p: sp,
                t_test_p: tp,
            }
        })
        .collect()
}

/// The planner table over the cases every planner in `planners` planned.
pub fn planner_rows(cases: &[CaseResult], planners: &[&str]) -> Vec<PlannerRow> {
    let common: Vec<&CaseResult> = cases
        .iter()
        .filter(|c| planners.iter().all(|p| c.get(p).is_some()))
        .collect();
    planners
        .iter()
        .map(|&p| {
            let m: Vec<&TrajMetrics> = common.iter().filter_map(|c| c.get(p)).collect();
            let col = |f: fn(&TrajMetrics) -> f64| m.iter().map(|x| f(x)).collect::<Vec<f64>>();
            let opt_mean = |f: fn(&TrajMetrics) -> Option<f64>| {
                let v: Vec<f64> = m.iter().filter_map(|x| f(x)).collect();
                (!v.is_empty()).then(|| mean(&v))
            };
            let above = common
                .iter()
                .filter(|c| match (c.get(p), c.human.as_ref()) {
                    (Some(x), Some(h)) => x.max_is > 1.1 * h.max_is && x.max_is > h.max_is + 0.01,
                    _ => false,
                })
                .count();
            PlannerRow {
                planner: p.to_string(),
                n: m.len(),
                pos_dev_max_median: median(&col(|x| x.pos_dev_max)),
                pos_dev_max_mean: mean(&col(|x| x.pos_dev_max)),
                pos_dev_mean_mean: mean(&col(|x| x.pos_dev_mean)),
                lon_dev_mean_mean: mean(&col(|x| x.lon_dev_mean)),
                lat_dev_mean_mean: mean(&col(|x| x.lat_dev_mean)),
                lon_dev_stage2_mean: mean(&col(|x| x.lon_dev_mean_stage2)),
                lat_dev_stage2_mean: mean(&col(|x| x.lat_dev_mean_stage2)),
                lon_dev_after_mean: opt_mean(|x| x.lon_dev_mean_after),
                lat_dev_after_mean: opt_mean(|x| x.lat_dev_mean_after),
                lat_speed_dev_max_median: median(&col(|x| x.lat_speed_dev_max)),
                lat_speed_dev_mean_mean: mean(&col(|x| x.lat_speed_dev_mean)),
                yaw_std_mean: mean(&col(|x| x.yaw_std)),
                yaw_rate_std_mean: mean(&col(|x| x.yaw_rate_std)),
                accel_std_mean: mean(&col(|x| x.accel_std)),
                accel_dev_mean_mean: mean(&col(|x| x.accel_dev_mean)),
                max_is_mean: mean(&col(|x| x.max_is)),
                max_is_above_human: above,
                collision_cases: m.iter().filter(|x| x.collisions > 0).count(),
                fallback_cases: m.iter().filter(|x| x.fallbacks > 0).count(),
            }
        })
        .collect()
}

impl Evaluation {
    pub fn metric(&self, name: &str) -> Option<&MetricSummary> {
        self.summary.iter().find(|m| m.metric == name)
    }
    /// The planner table row of `planner`.
    pub fn planner(&self, planner: &str) -> Option<&PlannerRow> {
        self.planners.iter().find(|r| r.planner == planner)
    }
    /// Markdown summary table: human / baseline / causal means, difference and p-values.
    pub fn summary_markdown(&self) -> String {
        let f = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.4}"));
        let p = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.2e}"));
        let mut s = format!(
            "{} cases, window {:?} ({} settled), target {:?}, α0 = {}, β0 = {}; failures: {:?}; {:.2} s\n\n| metric | n | human | baseline mean | causal mean | baseline median | causal median | causal lower | sign p | t p |\n|---|---|---|---|---|---|---|---|---|---|\n",
            self.n_cases,
            self.window,
            self.settled_cases,
            self.target,
            f(self.alpha0),
            f(self.beta0),
            self.failures,
            self.seconds
        );
        for m in &self.summary {
            s.push_str(&format!(
                "| {} | {} | {} | {:.4} | {} | {:.4} | {} | {} | {} | {} |\n",
                m.metric,
                m.n,
                f(m.human_mean),
                m.baseline_mean,
                f(m.causal_mean),
                m.baseline_median,
                f(m.causal_median),
                m.causal_lower.map_or("-".into(), |c| c.to_string()),
                p(m.sign_test_p),
                p(m.t_test_p)
            ));
        }
        s
    }
    /// Markdown planner table (rows: planners; columns: the human-likeness targets).
    pub fn planner_markdown(&self) -> String {
        let mut s = String::from(
            "| planner | n | max pos. dev. median (m) | mean pos. dev. (m) | mean lat. dev. (m) | mean lon. dev. (m) | max lat.-speed dev. median (m/s) | mean lat.-speed dev. (m/s) | yaw-rate std (rad/s) | accel. std (m/s²) | mean accel. dev. (m/s²) | max IS mean | IS > 1.1 × human | collision cases | fallback cases |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
        );
        for r in &self.planners {
            s.push_str(&format!(
                "| {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.4} | {:.3} | {:.3} | {:.3} | {} | {} | {} |\n",
                r.planner,
                r.n,
                r.pos_dev_max_median,
                r.pos_dev_mean_mean,
                r.lat_dev_mean_mean,
                r.lon_dev_mean_mean,
                r.lat_speed_dev_max_median,
                r.lat_speed_dev_mean_mean,
                r.yaw_rate_std_mean,
                r.accel_std_mean,
                r.accel_dev_mean_mean,
                r.max_is_mean,
                r.max_is_above_human,
                r.collision_cases,
                r.fallback_cases
            ));
        }
        s
    }
    /// Per-case table as CSV (one row per case, every planner's metrics).
    pub fn cases_csv(&self) -> String {
        let mut head = vec![
            "index".to_string(),
            "id".into(),
            "samples".into(),
            "stage2_samples".into(),
            "settled".into(),
            "w_fo".into(),
            "w_ft".into(),
            "w_bt".into(),
        ];
        for who in PLANNERS {
            for (m, _) in METRICS {
                head.push(format!("{who}_{m}"));
            }
        }
        head.push("errors".into());
        let mut s = head.join(",") + "\n";
        let o = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v:.6}"));
        for r in &self.cases {
            let mut row = vec![
                r.index.to_string(),
                format!("\"{}\"", r.id),
                r.samples.to_string(),
                r.stage2_samples.to_string(),
                r.settled.to_string(),
            ];
            for k in 0..3 {
                row.push(o(r.weights.map(|w| w.w[k])));
            }
            for who in PLANNERS {
                let m = r.get(who);
                for (_, get) in METRICS {
                    row.push(o(m.and_then(get)));
                }
            }
            row.push(format!("\"{}\"", r.errors.join("; ").replace('"', "'")));
            s.push_str(&(row.join(",") + "\n"));
        }
        s
    }
    pub fn to_json(&self) -> Result<String, PriorError> {
        Ok(serde_json::to_string_pretty(self)?)
    }
}

/// Feature rows of `table` for `cases`, matched by [`CaseId`] (or by position when the
/// table has no ids and as many rows as there are cases).
pub fn match_rows(cases: &[LaneChange], table: &FeatureTable) -> Vec<Option<usize>> {
    if table.ids.is_empty() {
        return (0..cases.len())
            .map(|i| (table.nrows() == cases.len()).then_some(i))
            .collect();
    }
    let map: HashMap<&CaseId, usize> = table
        .ids
        .iter()
        .enumerate()
        .map(|(i, id)| (id, i))
        .collect();
    cases.iter().map(|c| map.get(&c.id).copied()).collect()
}

/// Weights of one case: `Err` when its feature row is missing, `None` for baseline only.
type CaseWeights = Result<Option<([f64; 3], SvWeights)>, String>;

/// Per-case eq. 41 weights: from the prior's predicted CATEs, or uniform with the
/// configured gains, or none (baseline only).
fn case_weights(
    cases: &[LaneChange],
    prior: Option<&PriorWeights>,
    table: &FeatureTable,
    cfg: &EvalConfig,
) -> Result<Vec<CaseWeights>, PriorError> {
    match prior {
        Some(p) => {
            let rows = match_rows(cases, table);
            let cols = p
                .features
                .iter()
                .map(|f| {
                    table
                        .column(f)
                        .map_err(|_| PriorError::MissingColumn(f.clone()))
                })
                .collect::<Result<Vec<_>, _>>()?;
            // a row with a non-finite feature fails its own case only
            Ok(rows
                .iter()
                .map(|r| {
                    let i = r.ok_or_else(|| "no feature row for this case".to_string())?;
                    let x: Vec<f64> = cols.iter().map(|c| c[i]).collect();
                    if let Some(k) = x.iter().position(|v| !v.is_finite()) {
                        return Err(format!("feature `{}` is not finite", p.features[k]));
                    }
                    let th = p.predict_row(&x).map_err(|e| e.to_string())?;
                    Ok(Some((th, p.weights(th))))
                })
                .collect())
        }
        None => Ok(cases
            .iter()
            .map(|_| {
                Ok(cfg
                    .uniform_gains
                    .map(|(a, b)| ([0.0; 3], SvWeights::uniform(a, b))))
            })
            .collect()),
    }
}

/// Plans `window` with a reference planner and measures the plan.
fn reference_plan(
    planner: &dyn Planner,
    window: &CaseWindow,
    human: &[TraceRow],
    risk: &dyn InteractionRisk,
) -> Result<(TrajMetrics, Vec<TraceRow>), String> {
    let p = planner.plan(&window.scenario).map_err(|e| e.to_string())?;
    let t = plan_trace(&p);
    Ok((metrics(&t, human, window, risk, p.fallbacks), t))
}

/// One case planned with the baseline once, the reference planners once, and the
/// causal-prior planner once per entry of `causal` (e.g. one per [`TargetMode`]); one
/// [`CaseResult`] per entry. With all-zero weights the causal planner is the baseline
/// exactly ([`CausalMpc::plan_detailed`]), so its result is copied instead of planned again.
fn eval_case(
    index: usize,
    lc: &LaneChange,
    weights: CaseWeights,
    causal: &[CausalMpc],
    cfg: &EvalConfig,
    risk: &dyn InteractionRisk,
) -> Vec<CaseResult> {
    let start = Instant::now();
    let mut r = CaseResult {
        index,
        id: lc.id.to_string(),
        theta: None,
        weights: None,
        human: None,
        baseline: None,
        causal: None,
        quintic: None,
        lane_keeping: None,
        extra: Vec::new(),
        samples: 0,
        stage2_samples: 0,
        settled: false,
        plan_ms: 0.0,
        errors: Vec::new(),
        traces: None,
    };
    let all = |r: CaseResult| vec![r; causal.len()];
    let w = match weights {
        Ok(w) => w,
        Err(e) => {
            r.errors.push(e);
            return all(r);
        }
    };
    let window = match case_window(lc, cfg.window) {
        Ok(w) => w,
        Err(e) => {
            r.errors.push(e.to_string());
            return all(r);
        }
    };
    r.samples = window.human.len();
    r.stage2_samples = window.stage2_samples;
    r.settled = window.settled;
    let human = human_trace(&window.human);
    r.human = Some(metrics(&human, &human, &window, risk, 0));
    let mut traces = CaseTraces {
        human: human.clone(),
        ..Default::default()
    };
    let Some(first) = causal.first() else {
        return Vec::new();
    };
    match first.baseline.plan_detailed(&window.scenario) {
        Ok(o) => {
            let t = plan_trace(&o.plan);
            r.baseline = Some(metrics(&t, &human, &window, risk, o.plan.fallbacks));
            traces.baseline = t;
        }
        Err(e) => r.errors.push(format!("baseline: {e}")),
    }
    let baseline_ms = start.elapsed().as_secs_f64() * 1e3;
    if cfg.references {
        let refs: [(&str, &dyn Planner); 2] =
            [("quintic", &cfg.quintic), ("lane_keeping", &LaneKeeping)];
        for (name, planner) in refs {
            match reference_plan(planner, &window, &human, risk) {
                Ok((m, t)) => {
                    if name == "quintic" {
                        r.quintic = Some(m);
                        traces.quintic = t;
                    } else {
                        r.lane_keeping = Some(m);
                        traces.lane_keeping = t;
                    }
                }
                Err(e) => r.errors.push(format!("{name}: {e}")),
            }
        }
    }
    for extra in &cfg.extra_planners {
        let m = match reference_plan(extra.planner.as_ref(), &window, &human, risk) {
            Ok((m, _)) => Some(m),
            Err(e) => {
                r.errors.push(format!("{}: {e}", extra.name));
                None
            }
        };
        r.extra.push((extra.name.clone(), m));
    }
    causal
        .iter()
        .map(|planner| {
            let start = Instant::now();
            let mut r = r.clone();
            let mut traces = traces.clone();
            if let Some((theta, w)) = w {
                r.theta = Some(theta);
                r.weights = Some(w);
                if w.is_zero() && r.baseline.is_some() {
                    r.causal = r.baseline;
                    traces.causal = traces.baseline.clone();
                } else {
                    let planner = CausalMpc {
                        weights: w,
                        ..planner.clone()
                    };
                    match planner.plan_detailed(&window.scenario) {
                        Ok(o) => {
                            let t = plan_trace(&o.plan);
                            r.causal = Some(metrics(&t, &human, &window, risk, o.plan.fallbacks));
                            traces.causal = t;
                        }
                        Err(e) => r.errors.push(format!("causal: {e}")),
                    }
                }
            }
            if cfg.keep_traces {
                r.traces = Some(traces);
            }
            r.plan_ms = baseline_ms + start.elapsed().as_secs_f64() * 1e3;
            r
        })
        .collect()
}

/// Plans every case with the baseline, the reference planners and (with a prior, or
/// `cfg.uniform_gains`) the causal-prior planner, in parallel over cases (rayon), and
/// compares each with the human trajectory. Per-case failures are recorded in the case's
/// `errors` and counted in [`Failures`]; only a configuration error or an unusable prior
/// aborts.
pub fn evaluate(
    cases: &[LaneChange],
    prior: Option<&PriorWeights>,
    table: &FeatureTable,
    cfg: &EvalConfig,
) -> Result<Evaluation, PriorError> {
    evaluate_with_progress(cases, prior, table, cfg, &|| {})
}

/// [`evaluate`], calling `on_case` once after each case is planned (from the worker
/// threads, in any order), e.g. to advance a progress bar.
pub fn evaluate_with_progress(
    cases: &[LaneChange],
    prior: Option<&PriorWeights>,
    table: &FeatureTable,
    cfg: &EvalConfig,
    on_case: &(dyn Fn() + Sync),
) -> Result<Evaluation, PriorError> {
    let mut v = evaluate_targets(cases, prior, table, cfg, &[cfg.causal.target], on_case)?;
    Ok(v.remove(0))
}

/// [`evaluate_with_progress`] for several causal targets at once: the baseline and the
/// reference planners are planned once per case and shared by the evaluations (identical
/// to separate calls with `cfg.causal.target` set to each target). One [`Evaluation`] per
/// entry of `targets`, in order; each one's `seconds` is the wall time of the joint run.
/// `on_case` is called once per case.
pub fn evaluate_targets(
    cases: &[LaneChange],
    prior: Option<&PriorWeights>,
    table: &FeatureTable,
    cfg: &EvalConfig,
    targets: &[TargetMode],
    on_case: &(dyn Fn() + Sync),
) -> Result<Vec<Evaluation>, PriorError> {
    if targets.is_empty() {
        return Err(PriorError::Config("no causal target to evaluate".into()));
    }
    check_extra_planners(&cfg.extra_planners)?;
    let start = Instant::now();
    let planners = targets
        .iter()
        .map(|&target| {
            let mut c = cfg.with_risk(&cfg.causal);
            c.target = target;
            CausalMpc::new(c, SvWeights::zero())
        })
        .collect::<Result<Vec<_>, _>>()?;
    let shared = cfg.risk_model();
    let risk: &dyn InteractionRisk = &*shared;
    let weights = case_weights(cases, prior, table, cfg)?;
    let causal_run = prior.is_some() || cfg.uniform_gains.is_some();
    let per_case: Vec<Vec<CaseResult>> = cases
        .par_iter()
        .zip(weights.into_par_iter())
        .enumerate()
        .map(|(i, (lc, w))| {
            let r = eval_case(i, lc, w, &planners, cfg, risk);
            on_case();
            r
        })
        .collect();
    let (alpha0, beta0) = match (prior, cfg.uniform_gains) {
        (Some(p), _) => (Some(p.alpha0), Some(p.beta0)),
        (None, Some((a, b))) => (Some(a), Some(b)),
        _ => (None, None),
    };
    let table_planners: Vec<&str> = PLANNERS
        .iter()
        .copied()
        .filter(|&p| match p {
            "causal" => causal_run,
            "quintic" | "lane_keeping" => cfg.references,
            _ => true,
        })
        .collect();
    let seconds = start.elapsed().as_secs_f64();
    Ok(targets
        .iter()
        .enumerate()
        .map(|(k, &target)| {
            let results: Vec<CaseResult> = per_case.iter().map(|v| v[k].clone()).collect();
            let failures = count_failures(&results, causal_run, cfg.references);
            let summary = summarise(&results, causal_run);
            let mut planners = planner_rows(&results, &table_planners);
            // each extra planner on its own common cases, so the built-in rows stay the same
            for e in &cfg.extra_planners {
                planners.extend(planner_rows(&results, &["human", "baseline", &e.name]).pop());
            }
            Evaluation {
                n_cases: cases.len(),
                causal_run,
                target,
                alpha0,
                beta0,
                window: cfg.window,
                settled_cases: results.iter().filter(|r| r.settled).count(),
                failures,
                summary,
                planners,
                cases: results,
                seconds,
            }
        })
        .collect())
}

fn count_failures(results: &[CaseResult], causal_run: bool, references: bool) -> Failures {
    let mut failures = Failures::default();
    for r in results {
        if r.human.is_none() {
            failures.invalid_case += 1;
            continue;
        }
        match &r.baseline {
            None => failures.baseline += 1,
            Some(m) if m.fallbacks > 0 => failures.baseline_with_fallbacks += 1,
            _ => {}
        }
        if causal_run {
            match &r.causal {
                None => failures.causal += 1,
                Some(m) if m.fallbacks > 0 => failures.causal_with_fallbacks += 1,
                _ => {}
            }
        }
        if references {
            failures.quintic += usize::from(r.quintic.is_none());
            failures.lane_keeping += usize::from(r.lane_keeping.is_none());
        }
    }
    failures
}

/// Grid of the eq. 41 gains searched by [`tune_gains`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GainGrid {
    pub alpha0: Vec<f64>,
    pub beta0: Vec<f64>,
    /// Share of the cases used as the validation split (seeded).
    pub validation_fraction: f64,
    pub seed: u64,
    /// The grid's best gains are taken only when their mean deviation is below the
    /// baseline's by more than this many paired standard errors (per-case differences on
    /// the validation split); otherwise the gains stay at 0 and the causal planner is the
    /// baseline. The minimum over a grid of noisy means is optimistic: without such a margin
    /// a finely spaced grid picks gains that do not hold on new cases. 0 takes the minimum.
    pub min_improvement_se: f64,
}

impl Default for GainGrid {
    /// Log-spaced gains from 3·10⁻⁴ (α0) and 10⁻² (β0) up: eq. 41's terms are squared
    /// position and speed errors of metres and m/s, so on simulator data the deviation from
    /// the human trajectory is smallest near α0 ≈ 10⁻³–10⁻² and rises steeply beyond 0.03
    /// (a linear grid from 0.05 missed the minimum and always chose 0).
    fn default() -> Self {
        Self {
            alpha0: vec![0.0, 0.0003, 0.001, 0.003, 0.01, 0.03, 0.1, 0.5, 2.0],
            beta0: vec![0.0, 0.01, 0.1, 1.0],
            validation_fraction: 0.25,
            seed: 2024,
            min_improvement_se: 2.0,
        }
    }
}

/// Result of the gain grid search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GainSearch {
    pub alpha_grid: Vec<f64>,
    pub beta_grid: Vec<f64>,
    /// Mean position deviation over the validation cases, `[alpha][beta]` (NaN-free:
    /// `None` where no case planned).
    pub mean_deviation: Vec<Vec<Option<f64>>>,
    pub alpha0: f64,
    pub beta0: f64,
    pub best_deviation: f64,
    /// The baseline's mean position deviation on the same cases.
    pub baseline_deviation: Option<f64>,
    /// Indices (into the `cases` slice) of the validation split.
    pub validation: Vec<usize>,
    /// The grid minimum (α0, β0, mean deviation), whether or not it was taken.
    #[serde(default)]
    pub grid_minimum: Option<(f64, f64, f64)>,
    /// (grid minimum − baseline) / paired standard error over the validation cases
    /// (negative: the minimum is better); `None` without a (0, 0) grid point.
    #[serde(default)]
    pub improvement_z: Option<f64>,
}

impl GainSearch {
    /// The gains whose grid minimum lies on the grid's largest value, where the search
    /// cannot tell whether larger gains do better still: `(α0 on its edge, β0 on its edge)`
    /// (an axis with a single value, or a minimum at 0, is never on the edge).
    pub fn minimum_on_edge(&self) -> (bool, bool) {
        let Some((a, b, _)) = self.grid_minimum else {
            return (false, false);
        };
        let on = |grid: &[f64], v: f64| grid.len() > 1 && v > 0.0 && grid.iter().all(|&g| g <= v);
        (on(&self.alpha_grid, a), on(&self.beta_grid, b))
    }
}

/// Chooses `α_0, β_0` on a seeded validation split of `cases` by grid search, minimising
/// the mean (over cases) of the mean position deviation from the human trajectory; cases
/// where the causal planner fails at some grid point are dropped from every grid point.
/// Sets the prior's gains and `tuning`, and returns the search.
pub fn tune_gains(
    prior: &mut PriorWeights,
    cases: &[LaneChange],
    table: &FeatureTable,
    cfg: &EvalConfig,
    grid: &GainGrid,
) -> Result<GainSearch, PriorError> {
    if !(grid.validation_fraction > 0.0 && grid.validation_fraction <= 1.0) {
        return Err(PriorError::Config(
            "validation_fraction must be in (0, 1]".into(),
        ));
    }
    let validation: Vec<usize> = if grid.validation_fraction >= 1.0 {
        (0..cases.len()).collect()
    } else {
        train_test_split(cases.len(), grid.validation_fraction, grid.seed).1
    };
    if validation.is_empty() {
        return Err(PriorError::NoCases("empty validation split".into()));
    }
    let val_cases: Vec<LaneChange> = validation.iter().map(|&i| cases[i].clone()).collect();
    let rows = match_rows(&val_cases, table);
    let theta = prior.predict_table(table)?;
    let windows: Vec<Option<(CaseWindow, [f64; 3])>> = val_cases
        .iter()
        .zip(&rows)
        .map(|(lc, r)| Some((case_window(lc, cfg.window).ok()?, theta[(*r)?])))
        .collect();
    let mut search = search_gains(&windows, &cfg.with_risk(&cfg.causal), grid)?;
    search.validation = validation;
    prior.alpha0 = search.alpha0;
    prior.beta0 = search.beta0;
    prior.tuning = Some(search.clone());
    Ok(search)
}

/// The grid search of [`tune_gains`] on given planning problems, each with the CATEs
/// `[θ_FO, θ_FT, θ_BT]` that set its eq. 41 weights (`None`: a case without a usable
/// window or feature row, left out): per grid point the mean over cases of the mean
/// position deviation from the human trajectory, the minimum, and the gains taken under
/// `grid.min_improvement_se`. `validation` of the result is left empty.
pub fn search_gains(
    windows: &[Option<(CaseWindow, [f64; 3])>],
    causal_cfg: &CausalMpcConfig,
    grid: &GainGrid,
) -> Result<GainSearch, PriorError> {
    let mut v = search_gains_configs(windows, std::slice::from_ref(causal_cfg), grid)?;
    v.pop()
        .ok_or_else(|| PriorError::Config("no planner configuration".into()))
}

/// [`search_gains`] for several planner configurations on the same problems, one search
/// each, equal to separate calls. Where `α0 = 0` the position terms are off and the
/// target does not enter the problem, so configurations that differ only in their
/// `target` share those grid points' plans.
pub fn search_gains_configs(
    windows: &[Option<(CaseWindow, [f64; 3])>],
    causal_cfgs: &[CausalMpcConfig],
    grid: &GainGrid,
) -> Result<Vec<GainSearch>, PriorError> {
    check_grid(grid)?;
    let planners: Vec<CausalMpc> = causal_cfgs
        .iter()
        .map(|c| CausalMpc::new(c.clone(), SvWeights::zero()))
        .collect::<Result<_, _>>()?;
    let points: Vec<(usize, usize)> = (0..grid.alpha0.len())
        .flat_map(|a| (0..grid.beta0.len()).map(move |b| (a, b)))
        .collect();
    // per (configuration, point): the job whose plans it takes (itself unless an earlier
    // configuration plans the same problems)
    let same_but_target = |j: usize, k: usize| {
        CausalMpcConfig {
            target: causal_cfgs[k].target,
            ..causal_cfgs[j].clone()
        } == causal_cfgs[k]
    };
    let mut jobs: Vec<(usize, usize)> = Vec::new();
    let mut source: Vec<usize> = Vec::with_capacity(causal_cfgs.len() * points.len());
    for k in 0..causal_cfgs.len() {
        for (pi, &(a, _)) in points.iter().enumerate() {
            let shared = (grid.alpha0[a] == 0.0)
                .then(|| (0..k).find(|&j| same_but_target(j, k)))
                .flatten();
            match shared {
                Some(j) => source.push(source[j * points.len() + pi]),
                None => {
                    source.push(jobs.len());
                    jobs.push((k, pi));
                }
            }
        }
    }
    // the reference path of every window, once per distinct baseline planner: it does not
    // depend on the weights
    let mut path_set: Vec<usize> = Vec::with_capacity(planners.len());
    let mut paths: Vec<Vec<Option<ReferencePath>>> = Vec::new();
    for (k, p) in planners.iter().enumerate() {
        match (0..k).find(|&j| planners[j].baseline == p.baseline) {
            Some(j) => path_set.push(path_set[j]),
            None => {
                path_set.push(paths.len());
                paths.push(
                    windows
                        .par_iter()
                        .map(|w| {
                            let (win, _) = w.as_ref()?;
                            p.baseline.reference_for(&win.scenario).ok()
                        })
                        .collect(),
                );
            }
        }
    }
    // per job, per case: mean position deviation (None on failure)
    let devs: Vec<Vec<Option<f64>>> = jobs
        .par_iter()
        .map(|&(k, pi)| {
            let (a, b) = points[pi];
            grid_point_deviations(
                windows,
                &paths[path_set[k]],
                &planners[k],
                grid.alpha0[a],
                grid.beta0[b],
            )
        })
        .collect();
    (0..causal_cfgs.len())
        .map(|k| {
            let d: Vec<&Vec<Option<f64>>> = (0..points.len())
                .map(|pi| &devs[source[k * points.len() + pi]])
                .collect();
            summarise_search(windows.len(), &points, &d, grid)
        })
        .collect()
}

/// Validates the grid of [`search_gains`].
fn check_grid(grid: &GainGrid) -> Result<(), PriorError> {
    if grid.alpha0.is_empty()
        || grid.beta0.is_empty()
        || grid
            .alpha0
            .iter()
            .chain(&grid.beta0)
            .any(|x| !(x.is_finite() && *x >= 0.0))
    {
        return Err(PriorError::Config(
            "gain grids must be non-empty, finite and >= 0".into(),
        ));
    }
    if !(grid.min_improvement_se.is_finite() && grid.min_improvement_se >= 0.0) {
        return Err(PriorError::Config(
            "min_improvement_se must be finite and >= 0".into(),
        ));
    }
    Ok(())
}

/// Per case, the mean position deviation from the human trajectory of `causal`'s plan with
/// the gains `alpha0`, `beta0` along the case's reference path in `paths` (`None` where the
/// case has no window or path, or the plan fails).
fn grid_point_deviations(
    windows: &[Option<(CaseWindow, [f64; 3])>],
    paths: &[Option<ReferencePath>],
    causal: &CausalMpc,
    alpha0: f64,
    beta0: f64,
) -> Vec<Option<f64>> {
    windows
        .iter()
        .zip(paths)
        .map(|(w, path)| {
            let (win, th) = w.as_ref()?;
            let planner = CausalMpc {
                weights: SvWeights::from_theta(*th, alpha0, beta0),
                ..causal.clone()
            };
            let p = planner
                .plan_detailed_on(&win.scenario, path.as_ref()?)
                .ok()?;
            let h = human_trace(&win.human);
            let t = plan_trace(&p.plan);
            let n = t.len().min(h.len()).max(1);
            Some(
                (0..t.len().min(h.len()))
                    .map(|k| (t[k].x - h[k].x).hypot(t[k].y - h[k].y))
                    .sum::<f64>()
                    / n as f64,
            )
        })
        .collect()
}

/// The search's table, minimum and taken gains from the per-point, per-case deviations
/// `devs` (in `points` order).
fn summarise_search(
    n_windows: usize,
    points: &[(usize, usize)],
    devs: &[&Vec<Option<f64>>],
    grid: &GainGrid,
) -> Result<GainSearch, PriorError> {
    let ok: Vec<usize> = (0..n_windows)
        .filter(|&i| devs.iter().all(|d| d[i].is_some()))
        .collect();
    if ok.is_empty() {
        return Err(PriorError::NoCases(
            "no validation case planned at every grid point".into(),
        ));
    }
    let mean_of = |d: &Vec<Option<f64>>| {
        ok.iter().map(|&i| d[i].unwrap_or(0.0)).sum::<f64>() / ok.len() as f64
    };
    let mut table_dev = vec![vec![None; grid.beta0.len()]; grid.alpha0.len()];
    let mut best = (f64::INFINITY, 0.0, 0.0);
    for (p, d) in points.iter().zip(devs) {
        let m = mean_of(d);
        table_dev[p.0][p.1] = Some(m);
        if m < best.0 {
            best = (m, grid.alpha0[p.0], grid.beta0[p.1]);
        }
    }
    let base_point = points
        .iter()
        .position(|p| grid.alpha0[p.0] == 0.0 && grid.beta0[p.1] == 0.0);
    let baseline_deviation = base_point.map(|k| mean_of(devs[k]));
    let grid_minimum = Some((best.1, best.2, best.0));
    let best_point = points
        .iter()
        .position(|p| grid.alpha0[p.0] == best.1 && grid.beta0[p.1] == best.2)
        .expect("the minimum is a grid point");
    // paired differences of the minimum against the baseline, case by case
    let improvement_z = base_point.map(|b| {
        let d: Vec<f64> = ok
            .iter()
            .map(|&i| devs[best_point][i].unwrap_or(0.0) - devs[b][i].unwrap_or(0.0))
            .collect();
        let n = d.len() as f64;
        let m = d.iter().sum::<f64>() / n;
        let se = std(&d) / n.sqrt();
        if se > 0.0 {
            m / se
        } else if m < 0.0 {
            f64::NEG_INFINITY
        } else {
            0.0
        }
    });
    if let (Some(z), Some(base)) = (improvement_z, baseline_deviation)
        && z >= -grid.min_improvement_se
    {
        best = (base, 0.0, 0.0);
    }
    Ok(GainSearch {
        alpha_grid: grid.alpha0.clone(),
        beta_grid: grid.beta0.clone(),
        mean_deviation: table_dev,
        alpha0: best.1,
        beta0: best.2,
        best_deviation: best.0,
        baseline_deviation,
        validation: Vec::new(),
        grid_minimum,
        improvement_z,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use cautraj_core::{CompletionRule, Lane, Side};

    #[test]
    fn a_minimum_on_the_largest_gain_is_on_the_edge() {
        let search = |a: f64, b: f64| GainSearch {
            alpha_grid: vec![0.0, 0.1, 0.3],
            beta_grid: vec![0.0, 0.3],
            mean_deviation: Vec::new(),
            alpha0: a,
            beta0: b,
            best_deviation: 1.0,
            baseline_deviation: Some(1.1),
            validation: Vec::new(),
            grid_minimum: Some((a, b, 1.0)),
            improvement_z: Some(-3.0),
        };
        assert_eq!(search(0.3, 0.3).minimum_on_edge(), (true, true));
        assert_eq!(search(0.1, 0.3).minimum_on_edge(), (false, true));
        assert_eq!(search(0.3, 0.0).minimum_on_edge(), (true, false));
        assert_eq!(search(0.0, 0.0).minimum_on_edge(), (false, false));
        // a single-value axis has no edge to lie on, even at a positive value
        let single = GainSearch {
            beta_grid: vec![0.3],
            ..search(0.1, 0.3)
        };
        assert_eq!(single.minimum_on_edge(), (false, false));
        let none = GainSearch {
            grid_minimum: None,
            ..search(0.3, 0.3)
        };
        assert_eq!(none.minimum_on_edge(), (false, false));
    }

    #[test]
    fn the_is_metrics_use_the_callers_risk_model() {
        let cases: Vec<LaneChange> = (0..2)
            .map(|k| {
                cautraj_risk::fixtures::SyntheticCase {
                    bt_offset: -14.0 - 8.0 * k as f64,
                    ..Default::default()
                }
                .lane_change(10 + 4 * k)
            })
            .collect();
        let table = FeatureTable::new();
        let base = EvalConfig {
            references: false,
            keep_traces: false,
            ..EvalConfig::default()
        };
        let default_is = evaluate(&cases, None, &table, &base).unwrap();
        // another field: other IS values for the same human trajectory
        let other = InteractionStrength::new(
            cautraj_risk::RiskConfig::default()
                .build_kind(cautraj_risk::FieldKind::Dsf)
                .unwrap(),
        );
        let cfg = EvalConfig {
            risk: Some(SharedRisk::new(other.clone())),
            ..base
        };
        let other_is = evaluate(&cases, None, &table, &cfg).unwrap();
        let human_is = |e: &Evaluation| e.cases[0].human.as_ref().unwrap().max_is;
        let all = |e: &Evaluation| -> Vec<f64> {
            e.cases
                .iter()
                .map(|c| c.human.as_ref().unwrap().max_is)
                .collect()
        };
        assert_ne!(all(&default_is), all(&other_is));
        // and it is the caller's model exactly: the human's IS recomputed with it
        let w = scenario_from_case(&cases[0], cfg.window).unwrap();
        let h = human_trace(&w.human);
        assert_eq!(human_is(&other_is), metrics(&h, &h, &w, &other, 0).max_is);
    }

    /// The default interaction strength, counting the potential look-ups of reference paths.
    #[derive(Default)]
    struct Counting {
        inner: InteractionStrength,
        potentials: std::sync::atomic::AtomicUsize,
    }
    impl InteractionRisk for Counting {
        fn strength(&self, a: &VehicleState, b: &VehicleState) -> f64 {
            self.inner.strength(a, b)
        }
        fn potential(&self, v: &VehicleState, s: f64, d: f64) -> f64 {
            self.potentials
                .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            self.inner.potential(v, s, d)
        }
    }

    #[test]
    fn the_planners_reference_path_avoids_the_callers_risk_model() {
        let cases = vec![
            cautraj_risk::fixtures::SyntheticCase {
                bt_offset: -14.0,
                ..Default::default()
            }
            .lane_change(10),
        ];
        let counting = Arc::new(Counting::default());
        let cfg = EvalConfig {
            references: false,
            keep_traces: false,
            uniform_gains: Some((0.0, 0.01)),
            risk: Some(SharedRisk(counting.clone())),
            ..EvalConfig::default()
        };
        let with = evaluate(&cases, None, &FeatureTable::new(), &cfg).unwrap();
        let looked_up = counting
            .potentials
            .load(std::sync::atomic::Ordering::Relaxed);
        assert!(
            looked_up > 0,
            "the reference path never asked the caller's model"
        );
        // the same model uncounted gives the same plans: the wrapper changes nothing else
        let plain = EvalConfig {
            risk: None,
            ..cfg.clone()
        };
        let without = evaluate(&cases, None, &FeatureTable::new(), &plain).unwrap();
        let dev = |e: &Evaluation| e.cases[0].baseline.as_ref().unwrap().pos_dev_mean;
        assert_eq!(dev(&with), dev(&without));
        // the gain search plans through the same model
        let before = counting
            .potentials
            .load(std::sync::atomic::Ordering::Relaxed);
        let windows = vec![Some((
            scenario_from_case(&cases[0], cfg.window).unwrap(),
            [0.1; 3],
        ))];
        let grid = GainGrid {
            alpha0: vec![0.0],
            beta0: vec![0.0, 0.01],
            ..GainGrid::default()
        };
        search_gains(&windows, &cfg.with_risk(&cfg.causal), &grid).unwrap();
        assert!(
            counting
                .potentials
                .load(std::sync::atomic::Ordering::Relaxed)
                > before
        );
    }

    fn case(n2: usize) -> LaneChange {
        let n = 10 + n2 + 5;
        let st = |k: usize, s0: f64, d: f64, v: f64| {
            let dt = k as f64 * 0.2;
            cautraj_mpc::example::constant_speed_state(10.0 + dt, s0 + v * dt, d, v)
        };
        LaneChange {
            id: CaseId {
                source: "t".into(),
                recording: 1,
                lcv: 2,
                crossing_sample: 60,
                label: String::new(),
            },
            fo: 3,
            ft: 4,
            bt: 0,
            side: Side::Left,
            original_lane: Lane {
                id: 2,
                d_right: -1.875,
                d_left: 1.875,
            },
            target_lane: Lane {
                id: 3,
                d_right: 1.875,
                d_left: 5.625,
            },
            t_s: 12.0,
            t_c: 14.0,
            t_e: 12.0 + (n2 - 1) as f64 * 0.2,
            completion: CompletionRule::BoxInLane,
            t_settle: None,
            times: (0..n).map(|k| 10.0 + k as f64 * 0.2).collect(),
            states: [
                (0..n)
                    .map(|k| st(k, 0.0, 3.75 * k as f64 / n as f64, 25.0))
                    .collect(),
                (0..n).map(|k| st(k, 40.0, 0.0, 22.0)).collect(),
                (0..n).map(|k| st(k, 60.0, 3.75, 27.0)).collect(),
                (0..n).map(|k| st(k, -40.0, 3.75, 24.0)).collect(),
            ],
        }
    }

    #[test]
    fn scenario_window_matches_stage_two() {
        let lc = case(16);
        let w = scenario_from_case(&lc, WindowEnd::StageTwo).unwrap();
        assert_eq!(w.scenario.steps, 15);
        assert_eq!(w.human.len(), 16);
        assert_eq!(w.scenario.ego, lc.states[0][10]);
        assert_eq!(
            w.scenario.destination,
            (lc.states[0][25].s, lc.states[0][25].d)
        );
        assert_eq!(w.scenario.road_edges, (-1.875, 5.625));
        // BT id 0: left out
        assert_eq!(w.scenario.surrounding.len(), 2);
        assert!(w.scenario.surrounding.iter().all(|s| s.states.len() == 16));
        assert!((w.scenario.dt - 0.2).abs() < 1e-12);
        // settling not observed: the window runs to the last sample
        let s = scenario_from_case(&lc, WindowEnd::Settle).unwrap();
        assert_eq!(s.human.len(), 21);
        assert!(!s.settled);
        assert!(scenario_from_case(&case(1), WindowEnd::StageTwo).is_err());
        let mut bad = case(16);
        bad.states[2][12].vs = f64::INFINITY;
        assert!(scenario_from_case(&bad, WindowEnd::Settle).is_err());
    }

    #[test]
    fn human_metrics_and_paired_tests() {
        let lc = case(16);
        let w = scenario_from_case(&lc, WindowEnd::Settle).unwrap();
        let h = human_trace(&w.human);
        let risk = InteractionStrength::default();
        let m = metrics(&h, &h, &w, &risk, 0);
        assert_eq!(m.pos_dev_max, 0.0);
        assert_eq!(m.lat_speed_dev_mean, 0.0);
        assert_eq!(m.accel_std, 0.0);
        assert_eq!(m.accel_dev_mean, 0.0);
        assert!(m.max_is.is_finite() && m.max_is >= 0.0);
        // shifted copy: constant deviation of 1 m
        let shifted: Vec<TraceRow> = h.iter().map(|r| TraceRow { x: r.x + 1.0, ..*r }).collect();
        let m = metrics(&shifted, &h, &w, &risk, 0);
        assert!((m.pos_dev_mean - 1.0).abs() < 1e-12 && (m.pos_dev_max - 1.0).abs() < 1e-12);
        // an acceleration offset: the std compares spreads only, the deviation sees it
        let harder: Vec<TraceRow> = h.iter().map(|r| TraceRow { a: r.a + 0.5, ..*r }).collect();
        let m2 = metrics(&harder, &h, &w, &risk, 0);
        assert!((m2.accel_dev_mean - 0.5).abs() < 1e-12);
        assert!((m2.accel_std - metrics(&h, &h, &w, &risk, 0).accel_std).abs() < 1e-12);
        // 16 stage-2 samples, 5 after t_e: the per-stage parts
        assert_eq!(w.stage2_samples, 16);
        assert!((m.lon_dev_mean_stage2 - 1.0).abs() < 1e-12 && m.lat_dev_mean_stage2 == 0.0);
        assert_eq!(m.lon_dev_mean_after, Some(1.0));
        assert_eq!(m.lat_dev_mean_after, Some(0.0));
        // a trace driven through FO's own positions makes the boxes overlap
        let fo = &w.scenario.surrounding[0];
        let onto: Vec<TraceRow> = h
            .iter()
            .zip(&fo.states)
            .map(|(r, o)| TraceRow {
                x: o.s,
                y: o.d,
                ..*r
            })
            .collect();
        assert!(metrics(&onto, &h, &w, &risk, 0).collisions > 0);
        assert_eq!(metrics(&h, &h, &w, &risk, 0).collisions, 0);
        // 10 of 10 lower: sign-test p = 2 / 2^10
        let b: Vec<f64> = (0..10).map(|i| 1.0 + i as f64 * 0.1).collect();
        let c: Vec<f64> = b
            .iter()
            .enumerate()
            .map(|(i, x)| x - 0.1 - 0.01 * i as f64)
            .collect();
        let (d, lower, sp, tp) = paired_tests(&b, &c);
        assert!(d < 0.0);
        assert_eq!(lower, 10);
        assert!((sp.unwrap() - 2.0 / 1024.0).abs() < 1e-12);
        assert!(tp.unwrap() < 1e-6);
        let (d, lower, sp, tp) = paired_tests(&b, &b);
        assert_eq!((d, lower, sp, tp), (0.0, 0, None, None));
    }
}
