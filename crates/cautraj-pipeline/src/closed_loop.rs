//! Closed-loop evaluation of the planners: every lane change re-driven by the simulator's
//! [`cautraj_sim::closed_loop`] mode with the baseline, causal-prior or quintic planner in
//! charge of the LCV, against the human lane change replayed through the same machinery,
//! and the open-loop evaluation's human-likeness deviations of each run
//! ([`cautraj_prior::evaluate::metrics`] over the case's planning window).

use std::str::FromStr;
use std::time::Instant;

use cautraj_core::{
    FeatureTable, InteractionRisk, LaneChange, Planner, Recording, Role, SharedRisk,
};
use cautraj_mpc::{BaselineMpc, CaseWindow, QuinticPlanner, WindowEnd, case_window};
use cautraj_prior::evaluate::{TrajMetrics, human_trace, metrics};
use cautraj_prior::{CausalMpc, CausalMpcConfig, PriorWeights, SvWeights, match_rows};
use cautraj_sim::{
    CaseMetrics, ClosedLoopCase, ClosedLoopConfig, ClosedLoopRun, ClosedLoopSummary,
    CollisionEvent, Goal, Handover,
};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::{Observer, PipelineError};

/// The planner in charge of the LCV.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlannerKind {
    /// The baseline MPC (potential-field reference + LTV-MPC).
    Baseline,
    /// The causal-prior MPC (needs a prior).
    Causal,
    /// The quintic-polynomial (minimum-jerk) lane-change planner.
    Quintic,
}

impl PlannerKind {
    pub const ALL: [PlannerKind; 3] = [
        PlannerKind::Baseline,
        PlannerKind::Causal,
        PlannerKind::Quintic,
    ];
    pub fn name(self) -> &'static str {
        match self {
            PlannerKind::Baseline => "baseline",
            PlannerKind::Causal => "causal",
            PlannerKind::Quintic => "quintic",
        }
    }
}

impl FromStr for PlannerKind {
    type Err = PipelineError;
    fn from_str(s: &str) -> Result<Self, PipelineError> {
        PlannerKind::ALL
            .into_iter()
            .find(|k| k.name() == s.trim())
            .ok_or_else(|| {
                PipelineError::Config(format!(
                    "unknown planner `{s}` (baseline, causal or quintic)"
                ))
            })
    }
}

/// Settings of a closed-loop evaluation (the `closed-loop` command reads them as JSON with
/// `--config`; every field has a default).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClosedLoopSettings {
    /// The closed loop: look-ahead, handover drivers, metric thresholds.
    pub closed_loop: ClosedLoopConfig,
    /// The causal planner's configuration; its `baseline` field also configures the
    /// baseline planner (as in `plan --cases`).
    pub causal: CausalMpcConfig,
    /// The quintic reference planner (as in `plan --cases`).
    pub quintic: QuinticPlanner,
    /// Where each case's planning window ends (as in `plan --cases`; default: the lateral
    /// settling). Its last state is the planner's goal; the run covers the window and at
    /// least stage 3.
    pub window: WindowEnd,
}

/// One case of one planner's run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseRow {
    /// Index into the case list.
    pub index: usize,
    pub id: String,
    pub metrics: Option<CaseMetrics>,
    /// The open-loop evaluation's metrics of the closed-loop LCV against the human over the
    /// planning window (`plan --cases`' own code): the human-likeness deviations. Its gap,
    /// TTC, IS and collision fields are against the *recorded* FO/FT/BT; the closed-loop ones
    /// are in `metrics`.
    pub deviations: Option<TrajMetrics>,
    /// Vehicles that handed over: id, role, the handover.
    pub handovers: Vec<(u32, Option<Role>, Handover)>,
    pub collisions: Vec<CollisionEvent>,
    pub error: Option<String>,
}

/// Everything one planner's closed-loop evaluation produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannerRuns {
    /// `human` for the replay of the recorded lane change, else the planner's name.
    pub planner: String,
    pub summary: ClosedLoopSummary,
    pub deviations: DeviationSummary,
    pub cases: Vec<CaseRow>,
    /// Wall time of the runs (s).
    pub seconds: f64,
    /// The full runs (for the figure; not serialised).
    #[serde(skip)]
    pub runs: Vec<Option<ClosedLoopRun>>,
}

/// Means over the cases that ran of the human-likeness deviations.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct DeviationSummary {
    pub pos_dev_max_mean: f64,
    pub pos_dev_mean_mean: f64,
    pub lat_speed_dev_mean_mean: f64,
    pub yaw_rate_std_mean: f64,
}

impl DeviationSummary {
    /// The means over `cases`.
    pub fn of(cases: &[CaseRow]) -> Self {
        let ok: Vec<&TrajMetrics> = cases.iter().filter_map(|c| c.deviations.as_ref()).collect();
        let n = ok.len().max(1) as f64;
        let mean = |f: fn(&TrajMetrics) -> f64| ok.iter().map(|m| f(m)).sum::<f64>() / n;
        Self {
            pos_dev_max_mean: mean(|m| m.pos_dev_max),
            pos_dev_mean_mean: mean(|m| m.pos_dev_mean),
            lat_speed_dev_mean_mean: mean(|m| m.lat_speed_dev_mean),
            yaw_rate_std_mean: mean(|m| m.yaw_rate_std),
        }
    }
}

/// Builds the planner of a case: shared planners, or the causal one with the case's own
/// eq. 41 weights.
pub enum Planners {
    Baseline(Box<BaselineMpc>),
    Quintic(QuinticPlanner),
    /// One weight set per case (`Err`: no usable feature row), the shared planner.
    Causal(Vec<Result<SvWeights, String>>, Box<CausalMpc>),
}

impl Planners {
    /// The planners of `kind` for `cases`; the causal planner needs the prior and the
    /// cases' feature table (its rows matched by case id).
    pub fn new(
        kind: PlannerKind,
        settings: &ClosedLoopSettings,
        cases: &[LaneChange],
        table: Option<&FeatureTable>,
        prior: Option<&PriorWeights>,
    ) -> Result<Self, PipelineError> {
        match kind {
            PlannerKind::Baseline => Ok(Planners::Baseline(Box::new(BaselineMpc::new(
                settings.causal.baseline.clone(),
            )?))),
            PlannerKind::Causal => {
                let (Some(prior), Some(table)) = (prior, table) else {
                    return Err(PipelineError::Config(
                        "the causal planner needs a prior (made by `cautraj weights`)".into(),
                    ));
                };
                let planner = CausalMpc::new(settings.causal.clone(), SvWeights::zero())?;
                Ok(Planners::Causal(
                    case_weights(cases, prior, table)?,
                    Box::new(planner),
                ))
            }
            PlannerKind::Quintic => Ok(Planners::Quintic(settings.quintic)),
        }
    }

    /// The planner of case `i` (`Err`: the case has no usable prior weights).
    pub fn for_case(&self, i: usize) -> Result<CasePlanner<'_>, String> {
        match self {
            Planners::Baseline(p) => Ok(CasePlanner::Shared(p)),
            Planners::Quintic(p) => Ok(CasePlanner::Quintic(p)),
            Planners::Causal(w, p) => Ok(CasePlanner::Causal(Box::new(CausalMpc {
                weights: w[i].clone()?,
                ..(**p).clone()
            }))),
        }
    }

    /// Whether case `i`'s planner is the baseline exactly (the causal planner with zero
    /// weights does not install its eq. 41 hook).
    pub fn is_baseline(&self, i: usize) -> bool {
        match self {
            Planners::Baseline(_) => true,
            Planners::Quintic(_) => false,
            Planners::Causal(w, _) => w[i].as_ref().is_ok_and(SvWeights::is_zero),
        }
    }
}

/// The planner of one case: a shared one, or the causal planner with the case's weights.
pub enum CasePlanner<'a> {
    Shared(&'a BaselineMpc),
    Quintic(&'a QuinticPlanner),
    Causal(Box<CausalMpc>),
}

impl CasePlanner<'_> {
    pub fn get(&self) -> &(dyn Planner + Sync) {
        match self {
            CasePlanner::Shared(p) => *p,
            CasePlanner::Quintic(p) => *p,
            CasePlanner::Causal(p) => p.as_ref(),
        }
    }
}

/// Per-case eq. 41 weights from the prior's predicted CATEs (the same rule as the
/// open-loop evaluation: the case's feature row, matched by case id).
fn case_weights(
    cases: &[LaneChange],
    prior: &PriorWeights,
    table: &FeatureTable,
) -> Result<Vec<Result<SvWeights, String>>, PipelineError> {
    let rows = match_rows(cases, table);
    let cols = prior
        .features
        .iter()
        .map(|f| {
            table.column(f).map_err(|_| {
                PipelineError::Config(format!("the feature table lacks the prior's column `{f}`"))
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(rows
        .iter()
        .map(|r| {
            let i = r.ok_or_else(|| "no feature row for this case".to_string())?;
            let x: Vec<f64> = cols.iter().map(|c| c[i]).collect();
            if let Some(k) = x.iter().position(|v| !v.is_finite()) {
                return Err(format!("feature `{}` is not finite", prior.features[k]));
            }
            let theta = prior.predict_row(&x).map_err(|e| e.to_string())?;
            Ok(prior.weights(theta))
        })
        .collect())
}

/// The open-loop evaluation's metrics of the closed-loop LCV over the case's planning
/// window (both start at `t_s`; the run covers the window).
fn deviations(run: &ClosedLoopRun, window: &CaseWindow, risk: &dyn InteractionRisk) -> TrajMetrics {
    let n = window.human.len().min(run.lcv.len());
    metrics(
        &human_trace(&run.lcv[..n]),
        &human_trace(&window.human),
        window,
        risk,
        run.metrics.plan_fallbacks,
    )
}

fn row_of(
    index: usize,
    lc: &LaneChange,
    run: Result<(ClosedLoopRun, CaseWindow), String>,
    risk: &dyn InteractionRisk,
) -> (CaseRow, Option<ClosedLoopRun>) {
    match run {
        Ok((run, window)) => (
            CaseRow {
                index,
                id: lc.id.to_string(),
                metrics: Some(run.metrics),
                deviations: Some(deviations(&run, &window, risk)),
                handovers: run
                    .vehicles
                    .iter()
                    .filter_map(|v| v.handover.map(|h| (v.id, v.role, h)))
                    .collect(),
                collisions: run.collisions.clone(),
                error: None,
            },
            Some(run),
        ),
        Err(e) => (
            CaseRow {
                index,
                id: lc.id.to_string(),
                metrics: None,
                deviations: None,
                handovers: Vec::new(),
                collisions: Vec::new(),
                error: Some(e),
            },
            None,
        ),
    }
}

fn collect(name: &str, rows: Vec<(CaseRow, Option<ClosedLoopRun>)>, seconds: f64) -> PlannerRuns {
    let (cases, runs): (Vec<CaseRow>, Vec<Option<ClosedLoopRun>>) = rows.into_iter().unzip();
    let metrics: Vec<Option<CaseMetrics>> = cases.iter().map(|c| c.metrics).collect();
    PlannerRuns {
        planner: name.to_string(),
        summary: ClosedLoopSummary::of(&metrics),
        deviations: DeviationSummary::of(&cases),
        cases,
        seconds,
        runs,
    }
}

/// The closed-loop case of `lc` with the goal of its planning window (the one
/// `plan --cases` poses), with its recording when one is given.
fn setup<'a>(
    lc: &'a LaneChange,
    recordings: Option<&'a [Recording]>,
    end: WindowEnd,
) -> Result<(ClosedLoopCase<'a>, CaseWindow), String> {
    let window = case_window(lc, end).map_err(|e| e.to_string())?;
    let c = ClosedLoopCase::new(lc)
        .map_err(|e| e.to_string())?
        .with_goal(Goal::from_scenario(&window.scenario));
    let c = match recordings {
        None => c,
        Some(recs) => recs
            .iter()
            .find(|r| r.source == lc.id.source && r.id == lc.id.recording)
            .map(|r| c.with_recording(r))
            .ok_or_else(|| {
                format!(
                    "no recording {} of source `{}` among the given data",
                    lc.id.recording, lc.id.source
                )
            })?,
    };
    Ok((c, window))
}

/// The human lane changes replayed through the closed-loop machinery (open-loop metrics).
pub fn replay_all(
    cases: &[LaneChange],
    recordings: Option<&[Recording]>,
    risk: &dyn InteractionRisk,
    settings: &ClosedLoopSettings,
) -> PlannerRuns {
    let start = Instant::now();
    let rows = cases
        .par_iter()
        .enumerate()
        .map(|(i, lc)| {
            let run = setup(lc, recordings, settings.window).and_then(|(c, w)| {
                let run = c
                    .replay(risk, &settings.closed_loop)
                    .map_err(|e| e.to_string())?;
                Ok((run, w))
            });
            row_of(i, lc, run, risk)
        })
        .collect();
    collect("human", rows, start.elapsed().as_secs_f64())
}

/// One planner on every case, in parallel over cases. With `baseline` given (the baseline's
/// runs of the same cases), a causal case with zero weights reuses its baseline run: the
/// planner is then the baseline exactly.
#[allow(clippy::too_many_arguments)]
pub fn run_planner(
    kind: PlannerKind,
    planners: &Planners,
    cases: &[LaneChange],
    recordings: Option<&[Recording]>,
    risk: &dyn InteractionRisk,
    settings: &ClosedLoopSettings,
    baseline: Option<&PlannerRuns>,
    observer: &dyn Observer,
) -> PlannerRuns {
    let start = Instant::now();
    observer.start(
        &format!("closed loop {}", kind.name()),
        Some(cases.len() as u64),
    );
    let rows = cases
        .par_iter()
        .enumerate()
        .map(|(i, lc)| {
            let reuse = baseline
                .filter(|_| planners.is_baseline(i))
                .map(|b| (b.cases[i].clone(), b.runs[i].clone()));
            let row = match reuse {
                Some(r) => r,
                None => {
                    let run = setup(lc, recordings, settings.window).and_then(|(c, w)| {
                        let p = planners.for_case(i)?;
                        let run = c
                            .run(p.get(), risk, &settings.closed_loop)
                            .map_err(|e| e.to_string())?;
                        Ok((run, w))
                    });
                    row_of(i, lc, run, risk)
                }
            };
            observer.advance(1);
            row
        })
        .collect();
    observer.finish();
    collect(kind.name(), rows, start.elapsed().as_secs_f64())
}

/// The human replay and every planner on the same cases, side by side.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// The human replay first, then each planner that ran, in [`PlannerKind::ALL`] order.
    pub runs: Vec<PlannerRuns>,
    /// Planners that could not run (the causal one without a prior), with the reason.
    pub skipped: Vec<(PlannerKind, String)>,
}

/// The human replay and the baseline, causal (with a prior; per-case weights from the
/// cases' feature rows in `table`) and quintic planners on every case. A causal case with
/// zero weights reuses the baseline's run: the planner is then the baseline exactly.
#[allow(clippy::too_many_arguments)]
pub fn compare_planners(
    cases: &[LaneChange],
    recordings: Option<&[Recording]>,
    table: &FeatureTable,
    prior: Option<&PriorWeights>,
    risk: &SharedRisk,
    settings: &ClosedLoopSettings,
    observer: &dyn Observer,
) -> Comparison {
    // the planners' reference path avoids the potential of the same model that scores them
    let mut settings = settings.clone();
    settings.causal.baseline.risk = Some(risk.clone());
    let settings = &settings;
    let risk: &dyn InteractionRisk = &**risk;
    let mut runs = vec![replay_all(cases, recordings, risk, settings)];
    let mut skipped = Vec::new();
    let mut baseline: Option<PlannerRuns> = None;
    for kind in PlannerKind::ALL {
        let planners = match Planners::new(kind, settings, cases, Some(table), prior) {
            Ok(p) => p,
            Err(e) => {
                skipped.push((kind, e.to_string()));
                continue;
            }
        };
        let out = run_planner(
            kind,
            &planners,
            cases,
            recordings,
            risk,
            settings,
            baseline.as_ref(),
            observer,
        );
        if kind == PlannerKind::Baseline {
            baseline = Some(out.clone());
        }
        runs.push(out);
    }
    Comparison { runs, skipped }
}
