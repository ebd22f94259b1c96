//! The causal-prior experiment: does causal knowledge make the plans more human-like, and
//! what part of any gain is the causal content?
//!
//! One run takes the lane changes of one data set (one simulated driver behaviour), its
//! feature table and, for simulated data, the simulator's true per-case effects, and
//! splits the cases three ways with a seed: a **training** split, on which alone the DML
//! analysis estimates the conditional effects θ of the FO, FT and BT speeds and the prior
//! learns θ from the stage-1 conditions; a **validation** split, on which the eq. 41 gains
//! `α_0, β_0` are searched; and a **test** split, on which every arm plans the same cases.
//! No test case's outcome reaches the analysis, the prior or the gain search.
//!
//! Arms, per information setting ([`Information`]):
//!
//! | arm | eq. 41 weights |
//! |---|---|
//! | `baseline` | none (α_0 = β_0 = 0) |
//! | `literal_mapping` | the paper's literal reading: α_i = β_i = predicted normalised θ_i (gains 1, no tuning) |
//! | `tuned` | predicted θ with the gains the search takes (kept at 0 unless the grid minimum beats the baseline by [`GainGrid::min_improvement_se`] paired standard errors), once per causal target |
//! | `grid_min` | predicted θ with the grid minimum's gains, whether or not the search took them, once per causal target |
//! | `uniform` | the grid minimum's gains split equally over the three SVs |
//! | `permuted` | predicted θ shuffled across the test cases, the grid minimum's gains |
//! | `oracle` | the simulator's true per-case θ, the grid minimum's gains |
//! | `quintic` | the minimum-jerk reference planner |
//!
//! `uniform`, `permuted` and `oracle` use the safe-gap target's grid minimum. Each row
//! compares the arm with the baseline case by case (paired sign test on the per-case mean
//! position deviation).

use cautraj_causal::CausalConfig;
use cautraj_core::{FeatureTable, InteractionRisk, LaneChange, Planner, SharedRisk};
use cautraj_learn::rng::SplitMix64;
use cautraj_mpc::{CaseWindow, Information, QuinticPlanner, WindowEnd, case_window_with};
use cautraj_prior::{
    CausalMpc, GainGrid, GainSearch, PRIOR_TREATMENTS, PriorConfig, RmseTable, SvWeights,
    TargetMode, TrajMetrics, human_trace, match_rows, metrics, paired_tests, plan_trace,
    search_gains_configs, train_prior_with, train_test_split,
};
use cautraj_sim::Treatment;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::data::{TruthMap, case_key};
use crate::{Observer, PipelineError};

/// Settings of [`run_arms`].
#[derive(Debug, Clone, PartialEq)]
pub struct ArmSettings {
    /// Seed of the three-way split (the analysis and the prior keep their own seeds).
    pub seed: u64,
    /// Shares of the cases in the test and the validation split; the rest trains.
    pub test_fraction: f64,
    pub validation_fraction: f64,
    /// The causal analysis on the training split (refuters are not needed and switched off
    /// by [`ArmSettings::default`]).
    pub causal: CausalConfig,
    /// The prior's regressor (fitted on the training split).
    pub prior: PriorConfig,
    /// Gains searched on the validation split.
    pub grid: GainGrid,
    /// The causal MPC (its `target` is the one of `uniform`, `permuted`, `oracle` and the
    /// `literal_mapping` arm; `tuned` and `grid_min` run for both safe-gap and literal).
    pub planner: cautraj_prior::CausalMpcConfig,
    /// Name of the baseline's configuration in `planner.baseline` (`tuned`: the default
    /// human-like weights; `paper`: [`cautraj_mpc::Weights::paper_like`], the under-damped
    /// kind of baseline the paper's figures show), reported in every row.
    pub baseline: String,
    /// Where each planning window ends.
    pub window: WindowEnd,
    /// The information settings to plan with (`av` first: the experiment's main table).
    pub information: Vec<Information>,
}

impl ArmSettings {
    /// The same settings with a wider gain grid (α0 up to 3, β0 up to 3: 40 points instead
    /// of 18, so the searches take about twice as long), for when the default grid's
    /// minimum lies on its largest gain ([`cautraj_prior::GainSearch::minimum_on_edge`]), as
    /// the `av` setting's does on the default simulated data.
    pub fn wide_grid(mut self) -> Self {
        self.grid.alpha0 = vec![0.0, 0.001, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0];
        self.grid.beta0 = vec![0.0, 0.1, 0.3, 1.0, 3.0];
        self
    }

    /// The default settings with the paper-like baseline (`baseline` = `paper`):
    /// [`cautraj_mpc::Weights::paper_like`] (unit-order tracking weights, small input and
    /// input-rate weights) with eq. 35's unit slack weight.
    pub fn paper_baseline() -> Self {
        let mut s = Self::default();
        s.planner.baseline.mpc.weights = cautraj_mpc::Weights {
            slack: 1.0,
            ..cautraj_mpc::Weights::paper_like()
        };
        s.baseline = "paper".into();
        s
    }
}

impl Default for ArmSettings {
    /// Half the cases train, a quarter validate, a quarter test. The gain grid is coarser
    /// than the reproduction's (18 points instead of 36: it runs once per causal target and
    /// information setting) and reaches higher gains, where the minimum of the `av`
    /// setting lies (its deviations are ten times the destination setting's).
    fn default() -> Self {
        let mut causal = CausalConfig::default();
        causal.refute.placebo = 0;
        causal.refute.random_common_cause = 0;
        causal.refute.subset = 0;
        Self {
            seed: 2025,
            test_fraction: 0.25,
            validation_fraction: 0.25,
            causal,
            prior: PriorConfig {
                cv_folds: 0,
                // only the fitted model matters here; its own split RMSE is kept
                compare: vec![PriorConfig::default().model],
                ..PriorConfig::default()
            },
            grid: GainGrid {
                alpha0: vec![0.0, 0.001, 0.01, 0.03, 0.1, 0.3],
                beta0: vec![0.0, 0.1, 0.3],
                validation_fraction: 1.0,
                ..GainGrid::default()
            },
            planner: cautraj_prior::CausalMpcConfig::default(),
            baseline: "tuned".into(),
            window: WindowEnd::Settle,
            information: vec![Information::Av, Information::Destination],
        }
    }
}

/// One arm's result on the test cases: a row of `summary.json`'s `planning_arms`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanningArm {
    /// Driver behaviour of the data (`leader-only`, `reactive`; or the data set's name).
    pub behaviour: String,
    /// `av` or `destination` ([`Information::name`]).
    pub information: String,
    /// The baseline MPC's configuration ([`ArmSettings::baseline`]).
    pub baseline: String,
    pub arm: String,
    /// Causal target of eq. 41 (`safe_gap`, `literal`); `None` for arms without weights.
    pub target: Option<String>,
    pub alpha0: f64,
    pub beta0: f64,
    /// Test cases every arm planned.
    pub n: usize,
    /// Median over cases of the maximum position deviation (m).
    pub pos_dev_max_median: f64,
    /// Means over cases of the per-case mean position deviation (m), mean lateral-speed
    /// deviation (m/s), yaw-rate std (rad/s) and maximum interaction strength.
    pub pos_dev_mean_mean: f64,
    pub lat_speed_dev_mean_mean: f64,
    pub yaw_rate_std_mean: f64,
    pub max_is_mean: f64,
    /// Mean over cases of (arm − baseline) per-case mean position deviation (m).
    pub pos_dev_mean_diff: f64,
    /// Cases where the arm is closer to the human than the baseline (mean position
    /// deviation).
    pub closer_than_baseline: usize,
    /// Two-sided paired sign test against the baseline on the per-case mean position
    /// deviation (ties dropped); `None` for the baseline itself or without untied cases.
    pub p_vs_baseline: Option<f64>,
    /// Mean over cases of (arm − uniform) per-case mean position deviation (m) and the same
    /// sign test against the `uniform` arm: what the weights' causal content adds beyond
    /// the extra terms themselves. `None` for arms without weights and for `uniform`.
    pub diff_vs_uniform: Option<f64>,
    pub p_vs_uniform: Option<f64>,
}

/// Everything one [`run_arms`] call produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmsRun {
    pub behaviour: String,
    pub n_train: usize,
    pub n_validation: usize,
    pub n_test: usize,
    /// Test cases with a true effect for all three SVs (the oracle arm needs them; the other
    /// arms are planned on the same cases).
    pub n_with_truth: usize,
    /// The prior's regressor on the training split (its own 75/25 split).
    pub rmse: RmseTable,
    /// The gain searches on the validation split: (information, target, search).
    pub searches: Vec<(String, String, GainSearch)>,
    pub rows: Vec<PlanningArm>,
    /// Per arm (in `rows` order), the per-case mean position deviation over the common
    /// test cases, for box plots.
    pub pos_dev_mean: Vec<Vec<f64>>,
    /// Per arm, the position deviation at every sample of every common test case, pooled
    /// (the paper's Fig. 12 pools samples); not serialised.
    #[serde(skip)]
    pub pos_dev_samples: Vec<Vec<f64>>,
    /// Wall seconds of the run's parts, in order: the training split's analysis and prior,
    /// then per information setting its gain search and its arms' plans (not serialised:
    /// the JSON files stay the same from run to run).
    #[serde(skip)]
    pub seconds: Vec<(String, f64)>,
}

/// The true per-case `[θ_FO, θ_FT, θ_BT]` of `cases` (raw units: per m/s of the SV's speed,
/// in units of `y`) from the simulator's truth map, `None` where a case has none.
pub fn oracle_theta(cases: &[LaneChange], truth: &TruthMap) -> Vec<Option<[f64; 3]>> {
    let idx: Vec<Option<usize>> = PRIOR_TREATMENTS
        .iter()
        .map(|t| Treatment::PAPER.iter().position(|p| p.name() == *t))
        .collect();
    cases
        .iter()
        .map(|lc| {
            let row = truth.get(&case_key(&lc.id))?;
            let mut th = [0.0; 3];
            for (k, i) in idx.iter().enumerate() {
                th[k] = row.get((*i)?)?.effect;
            }
            th.iter().all(|v| v.is_finite()).then_some(th)
        })
        .collect()
}

/// How an arm sets a test case's weights.
#[derive(Debug, Clone, Copy)]
enum ArmWeights {
    None,
    Predicted { alpha0: f64, beta0: f64 },
    Permuted { alpha0: f64, beta0: f64 },
    Uniform { alpha0: f64, beta0: f64 },
    Oracle { alpha0: f64, beta0: f64 },
    Quintic,
}

struct ArmSpec {
    name: &'static str,
    target: Option<TargetMode>,
    weights: ArmWeights,
}

fn target_name(t: TargetMode) -> &'static str {
    match t {
        TargetMode::SafeGap => "safe_gap",
        TargetMode::Literal => "literal",
        TargetMode::KeepGap => "keep_gap",
    }
}

/// Median ([`cautraj_core::stats::median`]); NaN for no values.
fn median(v: &[f64]) -> f64 {
    cautraj_core::stats::median(v)
}

/// Mean ([`cautraj_core::stats::mean`]); 0 for no values.
fn mean(v: &[f64]) -> f64 {
    cautraj_core::stats::or(cautraj_core::stats::mean(v), 0.0)
}

/// A seeded permutation of `0..n` (the project's SplitMix64 stream, Fisher–Yates).
fn permutation(n: usize, seed: u64) -> Vec<usize> {
    let mut p: Vec<usize> = (0..n).collect();
    SplitMix64::stream(seed, 0x9E3D).shuffle(&mut p);
    p
}

/// Fewest cases [`run_arms`] accepts: the DML analysis on the training half needs 40 rows.
pub const MIN_CASES: usize = 80;

/// The experiment on one data set (see the module documentation). `oracle` is aligned
/// with `cases` (from [`oracle_theta`]; all `None` for data without truth, which drops the
/// oracle arm); `table` must hold a row for every case (matched by case id). Progress: one
/// step per planned test or validation case per information setting, stage `arms`.
/// `risk` is the run's one risk model (metrics and reference paths); `plugins` the
/// caller's estimator, nuisance learner and prior regressor for the training split's
/// analysis and prior (default: those of `settings`; its risk and planners are not used
/// here).
#[allow(clippy::too_many_arguments)]
pub fn run_arms(
    behaviour: &str,
    cases: &[LaneChange],
    table: &FeatureTable,
    oracle: &[Option<[f64; 3]>],
    risk: &SharedRisk,
    plugins: &crate::reproduce::Plugins,
    settings: &ArmSettings,
    observer: &dyn Observer,
) -> Result<ArmsRun, PipelineError> {
    let n = cases.len();
    // every planner of the experiment avoids the potential of the run's one risk model
    let planner_cfg = cautraj_prior::CausalMpcConfig {
        baseline: cautraj_mpc::BaselineConfig {
            risk: Some(risk.clone()),
            ..settings.planner.baseline.clone()
        },
        ..settings.planner.clone()
    };
    if oracle.len() != n {
        return Err(PipelineError::Config(format!(
            "oracle effects for {} cases, but {n} cases",
            oracle.len()
        )));
    }
    let ok_fraction = |f: f64| f > 0.0 && f < 1.0;
    if !(ok_fraction(settings.test_fraction)
        && ok_fraction(settings.validation_fraction)
        && settings.test_fraction + settings.validation_fraction < 1.0)
    {
        return Err(PipelineError::Config(
            "test and validation fractions must be in (0, 1) and sum to less than 1".into(),
        ));
    }
    if n < MIN_CASES {
        return Err(PipelineError::Config(format!(
            "the experiment needs at least {MIN_CASES} cases, got {n}"
        )));
    }
    let rows = match_rows(cases, table);
    if let Some(i) = rows.iter().position(Option::is_none) {
        return Err(PipelineError::Config(format!(
            "case {} has no row in the feature table",
            cases[i].id
        )));
    }
    let rows: Vec<usize> = rows.into_iter().flatten().collect();
    // three-way split: test first, then validation out of the rest
    let (rest, test) = train_test_split(n, settings.test_fraction, settings.seed);
    let (train_r, val_r) = train_test_split(
        rest.len(),
        settings.validation_fraction / (1.0 - settings.test_fraction),
        settings.seed.wrapping_add(1),
    );
    let train: Vec<usize> = train_r.iter().map(|&i| rest[i]).collect();
    let validation: Vec<usize> = val_r.iter().map(|&i| rest[i]).collect();

    // the analysis and the prior see the training split only
    let t_part = std::time::Instant::now();
    observer.start("arms: causal analysis (training split)", None);
    let train_table = table.select_rows(&train.iter().map(|&i| rows[i]).collect::<Vec<_>>());
    let analysis = cautraj_causal::analyse_with_estimators(
        &train_table,
        &PRIOR_TREATMENTS,
        &settings.causal,
        &plugins.estimators(),
        &|_| {},
    )?;
    let (prior, rmse) = train_prior_with(
        &train_table,
        &analysis.cate_table(true),
        &settings.prior,
        plugins.prior_model.as_deref(),
    )?;
    observer.finish();
    let theta_of = |i: usize| -> Result<[f64; 3], PipelineError> {
        let row: Vec<f64> = prior
            .features
            .iter()
            .map(|f| table.column(f).map(|c| c[rows[i]]))
            .collect::<Result<_, _>>()
            .map_err(|e| PipelineError::Config(e.to_string()))?;
        Ok(prior.predict_row(&row)?)
    };
    let theta_val: Vec<[f64; 3]> = validation
        .iter()
        .map(|&i| theta_of(i))
        .collect::<Result<_, _>>()?;
    let theta_test: Vec<[f64; 3]> = test
        .iter()
        .map(|&i| theta_of(i))
        .collect::<Result<_, _>>()?;
    let perm = permutation(test.len(), settings.seed.wrapping_add(2));
    let has_truth = oracle.iter().any(Option::is_some);

    let mut out = ArmsRun {
        behaviour: behaviour.to_string(),
        n_train: train.len(),
        n_validation: validation.len(),
        n_test: test.len(),
        n_with_truth: test.iter().filter(|&&i| oracle[i].is_some()).count(),
        rmse,
        searches: Vec::new(),
        rows: Vec::new(),
        pos_dev_mean: Vec::new(),
        pos_dev_samples: Vec::new(),
        seconds: vec![(
            "analysis and prior (training split)".into(),
            t_part.elapsed().as_secs_f64(),
        )],
    };
    for &info in &settings.information {
        let windows = |idx: &[usize]| -> Vec<Option<CaseWindow>> {
            idx.iter()
                .map(|&i| case_window_with(&cases[i], settings.window, info).ok())
                .collect()
        };
        let val_windows: Vec<Option<(CaseWindow, [f64; 3])>> = windows(&validation)
            .into_iter()
            .zip(&theta_val)
            .map(|(w, th)| w.map(|w| (w, *th)))
            .collect();
        let t_part = std::time::Instant::now();
        observer.start(
            &format!("arms: {behaviour}, {}: gain search", info.name()),
            None,
        );
        // both targets in one search: their α0 = 0 points are the same problems
        let targets = [TargetMode::SafeGap, TargetMode::Literal];
        let cfgs: Vec<cautraj_prior::CausalMpcConfig> = targets
            .iter()
            .map(|&target| cautraj_prior::CausalMpcConfig {
                target,
                ..planner_cfg.clone()
            })
            .collect();
        let searched: Vec<(TargetMode, GainSearch)> = targets
            .into_iter()
            .zip(search_gains_configs(&val_windows, &cfgs, &settings.grid)?)
            .collect();
        observer.finish();
        let grid_min = |t: TargetMode| {
            searched
                .iter()
                .find(|(x, _)| *x == t)
                .and_then(|(_, s)| s.grid_minimum)
                .map_or((0.0, 0.0), |(a, b, _)| (a, b))
        };
        let (ga, gb) = grid_min(settings.planner.target);
        let mut specs = vec![
            ArmSpec {
                name: "baseline",
                target: None,
                weights: ArmWeights::None,
            },
            ArmSpec {
                name: "literal_mapping",
                target: Some(settings.planner.target),
                weights: ArmWeights::Predicted {
                    alpha0: 1.0,
                    beta0: 1.0,
                },
            },
        ];
        for (target, s) in &searched {
            specs.push(ArmSpec {
                name: "tuned",
                target: Some(*target),
                weights: ArmWeights::Predicted {
                    alpha0: s.alpha0,
                    beta0: s.beta0,
                },
            });
            let (a, b) = grid_min(*target);
            specs.push(ArmSpec {
                name: "grid_min",
                target: Some(*target),
                weights: ArmWeights::Predicted {
                    alpha0: a,
                    beta0: b,
                },
            });
        }
        let g = (ga, gb);
        specs.push(ArmSpec {
            name: "uniform",
            target: Some(settings.planner.target),
            weights: ArmWeights::Uniform {
                alpha0: g.0,
                beta0: g.1,
            },
        });
        specs.push(ArmSpec {
            name: "permuted",
            target: Some(settings.planner.target),
            weights: ArmWeights::Permuted {
                alpha0: g.0,
                beta0: g.1,
            },
        });
        if has_truth {
            specs.push(ArmSpec {
                name: "oracle",
                target: Some(settings.planner.target),
                weights: ArmWeights::Oracle {
                    alpha0: g.0,
                    beta0: g.1,
                },
            });
        }
        specs.push(ArmSpec {
            name: "quintic",
            target: None,
            weights: ArmWeights::Quintic,
        });
        for (target, s) in searched {
            out.searches
                .push((info.name().to_string(), target_name(target).to_string(), s));
        }

        out.seconds.push((
            format!(
                "{} information: gain search (validation split)",
                info.name()
            ),
            t_part.elapsed().as_secs_f64(),
        ));
        // plan every arm on every test case
        let t_part = std::time::Instant::now();
        let test_windows = windows(&test);
        observer.start(
            &format!("arms: {behaviour}, {}: planning", info.name()),
            Some(test.len() as u64),
        );
        let quintic = QuinticPlanner::default();
        let planners: Vec<Option<CausalMpc>> = specs
            .iter()
            .map(|s| {
                s.target
                    .map(|target| {
                        CausalMpc::new(
                            cautraj_prior::CausalMpcConfig {
                                target,
                                ..planner_cfg.clone()
                            },
                            SvWeights::zero(),
                        )
                    })
                    .transpose()
            })
            .collect::<Result<_, _>>()?;
        let base = CausalMpc::new(planner_cfg.clone(), SvWeights::zero())?;
        let per_case: Vec<Vec<Option<Measured>>> = (0..test.len())
            .into_par_iter()
            .map(|k| {
                let r = plan_case(
                    k,
                    &test_windows[k],
                    &specs,
                    &planners,
                    &base,
                    &quintic,
                    &theta_test,
                    &perm,
                    oracle[test[k]],
                    has_truth,
                    &**risk,
                );
                observer.advance(1);
                r
            })
            .collect();
        observer.finish();
        out.seconds.push((
            format!("{} information: every arm on the test split", info.name()),
            t_part.elapsed().as_secs_f64(),
        ));
        // the common cases: every arm planned
        let common: Vec<usize> = (0..test.len())
            .filter(|&k| per_case[k].iter().all(Option::is_some))
            .collect();
        let get = |a: usize, f: fn(&TrajMetrics) -> f64| -> Vec<f64> {
            common
                .iter()
                .map(|&k| per_case[k][a].as_ref().map_or(f64::NAN, |m| f(&m.metrics)))
                .collect()
        };
        let pooled = |a: usize| -> Vec<f64> {
            common
                .iter()
                .filter_map(|&k| per_case[k][a].as_ref())
                .flat_map(|m| m.samples.iter().copied())
                .collect()
        };
        let base_dev = get(0, |m| m.pos_dev_mean);
        let uniform_dev = specs
            .iter()
            .position(|s| s.name == "uniform")
            .map(|u| get(u, |m| m.pos_dev_mean));
        for (a, spec) in specs.iter().enumerate() {
            let dev = get(a, |m| m.pos_dev_mean);
            let (alpha0, beta0) = match spec.weights {
                ArmWeights::Predicted { alpha0, beta0 }
                | ArmWeights::Permuted { alpha0, beta0 }
                | ArmWeights::Uniform { alpha0, beta0 }
                | ArmWeights::Oracle { alpha0, beta0 } => (alpha0, beta0),
                ArmWeights::None | ArmWeights::Quintic => (0.0, 0.0),
            };
            let (diff, closer, p) = if a == 0 {
                (0.0, 0, None)
            } else {
                let (d, lower, sign_p, _) = paired_tests(&base_dev, &dev);
                (d, lower, sign_p)
            };
            let (diff_vs_uniform, p_vs_uniform) = match (&uniform_dev, spec.target) {
                (Some(u), Some(_)) if spec.name != "uniform" => {
                    let (d, _, p, _) = paired_tests(u, &dev);
                    (Some(d), p)
                }
                _ => (None, None),
            };
            out.rows.push(PlanningArm {
                behaviour: behaviour.to_string(),
                information: info.name().to_string(),
                baseline: settings.baseline.clone(),
                arm: spec.name.to_string(),
                target: spec.target.map(|t| target_name(t).to_string()),
                alpha0,
                beta0,
                n: common.len(),
                pos_dev_max_median: median(&get(a, |m| m.pos_dev_max)),
                pos_dev_mean_mean: mean(&dev),
                lat_speed_dev_mean_mean: mean(&get(a, |m| m.lat_speed_dev_mean)),
                yaw_rate_std_mean: mean(&get(a, |m| m.yaw_rate_std)),
                max_is_mean: mean(&get(a, |m| m.max_is)),
                pos_dev_mean_diff: diff,
                closer_than_baseline: closer,
                p_vs_baseline: p,
                diff_vs_uniform,
                p_vs_uniform,
            });
            out.pos_dev_mean.push(dev);
            out.pos_dev_samples.push(pooled(a));
        }
    }
    Ok(out)
}

/// One arm's plan of one case: its metrics and the position deviation from the human at
/// every sample.
#[derive(Debug, Clone)]
struct Measured {
    metrics: TrajMetrics,
    samples: Vec<f64>,
}

/// Every arm of `specs` on one test case (`None` where the arm failed or the case has no
/// window, or, with truth present, no true effect). Arms whose weights are all zero copy
/// the baseline: with zero weights the causal MPC is the baseline exactly.
#[allow(clippy::too_many_arguments)]
fn plan_case(
    k: usize,
    window: &Option<CaseWindow>,
    specs: &[ArmSpec],
    planners: &[Option<CausalMpc>],
    base: &CausalMpc,
    quintic: &QuinticPlanner,
    theta: &[[f64; 3]],
    perm: &[usize],
    oracle: Option<[f64; 3]>,
    has_truth: bool,
    risk: &dyn InteractionRisk,
) -> Vec<Option<Measured>> {
    let none = || vec![None; specs.len()];
    let Some(w) = window else {
        return none();
    };
    if has_truth && oracle.is_none() {
        return none();
    }
    let human = human_trace(&w.human);
    let measure = |p: &cautraj_core::Plan| {
        let t = plan_trace(p);
        let samples = t
            .iter()
            .zip(&human)
            .map(|(a, b)| (a.x - b.x).hypot(a.y - b.y))
            .collect();
        Measured {
            metrics: metrics(&t, &human, w, risk, p.fallbacks),
            samples,
        }
    };
    // one reference path for every MPC arm: it does not depend on the weights
    let path = base.baseline.reference_for(&w.scenario).ok();
    let plan_on = |planner: &CausalMpc| {
        let p = path.as_ref()?;
        planner
            .plan_detailed_on(&w.scenario, p)
            .ok()
            .map(|o| measure(&o.plan))
    };
    let baseline = plan_on(base);
    // arms that plan the same problem share one plan (e.g. `tuned` and `grid_min` when the
    // search takes the grid minimum): same weights and, where the position terms are on,
    // the same target (without them the target does not enter the problem)
    let mut done: Vec<(Option<TargetMode>, SvWeights, Option<Measured>)> = Vec::new();
    specs
        .iter()
        .zip(planners)
        .map(|(spec, planner)| {
            let weights = match spec.weights {
                ArmWeights::None => return baseline.clone(),
                ArmWeights::Quintic => return quintic.plan(&w.scenario).ok().map(|p| measure(&p)),
                ArmWeights::Predicted { alpha0, beta0 } => {
                    SvWeights::from_theta(theta[k], alpha0, beta0)
                }
                ArmWeights::Permuted { alpha0, beta0 } => {
                    SvWeights::from_theta(theta[perm[k]], alpha0, beta0)
                }
                ArmWeights::Uniform { alpha0, beta0 } => SvWeights::uniform(alpha0, beta0),
                ArmWeights::Oracle { alpha0, beta0 } => {
                    SvWeights::from_theta(oracle?, alpha0, beta0)
                }
            };
            if weights.is_zero() {
                return baseline.clone();
            }
            let planner = planner.as_ref()?;
            let key = weights
                .alpha
                .iter()
                .any(|&a| a != 0.0)
                .then_some(planner.config.target);
            if let Some((_, _, m)) = done.iter().find(|(t, wt, _)| *t == key && *wt == weights) {
                return m.clone();
            }
            let planner = CausalMpc {
                weights,
                ..planner.clone()
            };
            let m = plan_on(&planner);
            done.push((key, weights, m.clone()));
            m
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::truth::CaseTruth;
    use cautraj_risk::fixtures::SyntheticCase;
    use proptest::prelude::*;
    use std::collections::HashMap;

    proptest! {
        #[test]
        fn permutation_is_a_seeded_permutation(n in 0usize..200, seed in any::<u64>()) {
            let p = permutation(n, seed);
            let mut s = p.clone();
            s.sort_unstable();
            prop_assert_eq!(s, (0..n).collect::<Vec<_>>());
            prop_assert_eq!(p, permutation(n, seed));
        }
    }

    #[test]
    fn oracle_takes_the_fo_ft_bt_speed_effects_in_prior_order() {
        let lc = SyntheticCase::default().lane_change(1);
        let mut truth = HashMap::new();
        let row: Vec<CaseTruth> = Treatment::PAPER
            .iter()
            .enumerate()
            .map(|(k, _)| CaseTruth {
                effect: k as f64,
                responses: Vec::new(),
            })
            .collect();
        truth.insert(case_key(&lc.id), row);
        let mut other = lc.clone();
        other.id.lcv += 1;
        let th = oracle_theta(&[lc, other], &truth);
        let pos = |n: &str| Treatment::PAPER.iter().position(|t| t.name() == n).unwrap() as f64;
        assert_eq!(th[0], Some([pos("fo_vx2"), pos("ft_vx2"), pos("bt_vx2")]));
        assert_eq!(th[1], None);
    }

    #[test]
    fn bad_inputs_are_errors_not_panics() {
        let cases: Vec<LaneChange> = (1..=MIN_CASES as u32)
            .map(|k| {
                let mut lc = SyntheticCase::default().lane_change(1);
                lc.id.lcv = k;
                lc
            })
            .collect();
        let table = FeatureTable::new();
        let risk = SharedRisk::new(cautraj_risk::InteractionStrength::default());
        let s = ArmSettings::default();
        let run = |cases: &[LaneChange], oracle: &[Option<[f64; 3]>], s: &ArmSettings| {
            run_arms(
                "t",
                cases,
                &table,
                oracle,
                &risk,
                &Default::default(),
                s,
                &crate::Silent,
            )
        };
        let none = vec![None; cases.len()];
        // oracle of the wrong length
        assert!(matches!(
            run(&cases, &none[1..], &s),
            Err(PipelineError::Config(_))
        ));
        // fractions outside their domain
        for (t, v) in [(0.0, 0.25), (0.5, 0.5), (0.25, 1.0), (f64::NAN, 0.2)] {
            let bad = ArmSettings {
                test_fraction: t,
                validation_fraction: v,
                ..s.clone()
            };
            assert!(matches!(
                run(&cases, &none, &bad),
                Err(PipelineError::Config(_))
            ));
        }
        // too few cases
        assert!(matches!(
            run(&cases[..10], &none[..10], &s),
            Err(PipelineError::Config(_))
        ));
        // no feature rows for the cases
        let e = run(&cases, &none, &s).unwrap_err().to_string();
        assert!(e.contains("no row in the feature table"), "{e}");
    }
}
