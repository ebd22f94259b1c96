//! The pipeline's extension points, end to end: a risk model, a regressor and a planner of
//! this test's own go into `reproduce::run` through the core traits alone (no enum, no CLI),
//! and every stage that should use them does.

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use cautraj_core::{
    EffectEstimate, EffectEstimator, EffectProblem, EstimateError, FitError, InteractionRisk,
    MatRef, Plan, PlanError, PlanStep, Planner, Predict, Regressor, Scenario, SharedRisk,
    VehicleState,
};
use cautraj_pipeline::Silent;
use cautraj_pipeline::reproduce::{DataSource, Plugins, ReproduceConfig, run};
use cautraj_prior::ExtraPlanner;
use cautraj_sim::DriverBehaviour;

/// Risk that decays with the distance between the box centres (lateral distance counted
/// twice), with a matching bump as its potential; counts its calls.
#[derive(Default)]
struct Proximity {
    strengths: AtomicUsize,
    potentials: AtomicUsize,
}

impl InteractionRisk for Proximity {
    fn strength(&self, a: &VehicleState, b: &VehicleState) -> f64 {
        self.strengths.fetch_add(1, Ordering::Relaxed);
        (-(a.s - b.s).hypot(2.0 * (a.d - b.d)) / 15.0).exp()
    }
    fn potential(&self, v: &VehicleState, s: f64, d: f64) -> f64 {
        self.potentials.fetch_add(1, Ordering::Relaxed);
        (-(s - v.s).hypot(2.0 * (d - v.d)) / 15.0).exp()
    }
}

/// The mean target of the `k` nearest training rows (Euclidean); counts its fits.
struct Knn {
    k: usize,
    fits: Arc<AtomicUsize>,
}

struct KnnModel {
    k: usize,
    x: Vec<Vec<f64>>,
    y: Vec<f64>,
}

impl Predict for KnnModel {
    fn predict(&self, x: MatRef<'_>) -> Vec<f64> {
        (0..x.nrows())
            .map(|i| {
                let q = x.row(i);
                let mut d: Vec<(f64, f64)> = self
                    .x
                    .iter()
                    .zip(&self.y)
                    .map(|(r, &y)| (r.iter().zip(q).map(|(a, b)| (a - b).powi(2)).sum(), y))
                    .collect();
                d.sort_by(|a, b| a.0.total_cmp(&b.0));
                let k = self.k.min(d.len());
                d[..k].iter().map(|p| p.1).sum::<f64>() / k as f64
            })
            .collect()
    }
}

impl Regressor for Knn {
    type Model = KnnModel;
    fn name(&self) -> String {
        "knn".into()
    }
    fn fit(&self, x: MatRef<'_>, y: &[f64]) -> Result<KnnModel, FitError> {
        if y.is_empty() {
            return Err(FitError::Empty);
        }
        self.fits.fetch_add(1, Ordering::Relaxed);
        Ok(KnnModel {
            k: self.k,
            x: (0..x.nrows()).map(|i| x.row(i).to_vec()).collect(),
            y: y.to_vec(),
        })
    }
}

/// Straight to the destination at constant velocity; counts its plans.
#[derive(Default)]
struct Straight {
    plans: AtomicUsize,
}

impl Planner for Straight {
    fn plan(&self, sc: &Scenario) -> Result<Plan, PlanError> {
        self.plans.fetch_add(1, Ordering::Relaxed);
        if sc.steps == 0 {
            return Err(PlanError::Scenario("no steps".into()));
        }
        let span = sc.steps as f64 * sc.dt;
        let (vs, vd) = (
            (sc.destination.0 - sc.ego.s) / span,
            (sc.destination.1 - sc.ego.d) / span,
        );
        let steps = (0..=sc.steps)
            .map(|k| {
                let t = k as f64 * sc.dt;
                PlanStep {
                    t: sc.ego.t + t,
                    x: sc.ego.s + vs * t,
                    y: sc.ego.d + vd * t,
                    v: vs.hypot(vd),
                    phi: vd.atan2(vs),
                    a: 0.0,
                    delta: 0.0,
                    vs,
                    vd,
                }
            })
            .collect();
        Ok(Plan {
            steps,
            fallbacks: 0,
            solver: None,
        })
    }
}

/// A quick leader-only reproduction of 60 cases, seed 3, without the experiment's arms
/// (the pinned reproduction's settings), with `plugins`.
fn quick(dir: &std::path::Path, plugins: Plugins) -> ReproduceConfig {
    ReproduceConfig {
        data: DataSource::Simulated,
        work_dir: dir.to_path_buf(),
        quick: true,
        cases: Some(60),
        seed: 3,
        closed_loop: false,
        behaviours: vec![DriverBehaviour::LeaderOnly],
        baselines: Vec::new(),
        plugins,
    }
}

#[test]
fn a_custom_risk_regressor_and_planner_plug_into_the_whole_pipeline() {
    let risk = Arc::new(Proximity::default());
    let fits = Arc::new(AtomicUsize::new(0));
    let prior_fits = Arc::new(AtomicUsize::new(0));
    let straight = Arc::new(Straight::default());
    let dir = tempfile::tempdir().unwrap();
    let cfg = quick(
        dir.path(),
        Plugins {
            risk: Some(SharedRisk(risk.clone())),
            nuisance: Some(Arc::new(Knn {
                k: 10,
                fits: fits.clone(),
            })),
            prior_model: Some(Arc::new(Knn {
                k: 5,
                fits: prior_fits.clone(),
            })),
            planners: vec![ExtraPlanner {
                name: "straight".into(),
                planner: straight.clone(),
            }],
            cate_estimator: None,
            ate_estimator: None,
        },
    );
    let rep = run(&cfg, &Silent).unwrap();

    // risk: the run's one model is ours, `y` is its stage-3 maximum for every case, and
    // the reference paths read its potential
    assert!(std::ptr::eq(
        Arc::as_ptr(&rep.risk.0) as *const u8,
        Arc::as_ptr(&risk) as *const u8
    ));
    let y = rep.table.column("y").unwrap();
    for (row, id) in rep.table.ids.iter().enumerate() {
        let lc = rep
            .extraction
            .lane_changes
            .iter()
            .find(|lc| lc.id == *id)
            .unwrap();
        assert_eq!(y[row], lc.outcome(risk.as_ref()), "y of {id}");
    }
    assert!(risk.strengths.load(Ordering::Relaxed) > 0);
    assert!(risk.potentials.load(Ordering::Relaxed) > 0);
    // the evaluation's IS metrics: the human's max IS is our model's over the window
    let human = rep.evaluation.planner("human").unwrap();
    assert!(human.max_is_mean > 0.0 && human.max_is_mean <= 1.0);

    // regressor: every analysis's nuisances are ours, and they were fitted
    for an in [&rep.analysis, &rep.pre_treatment, &rep.cross_vehicle] {
        assert!(!an.treatments.is_empty());
        for t in &an.treatments {
            assert_eq!(t.dml.nuisance, "knn", "{}", t.treatment);
            assert!(t.dml.ate.estimate.is_finite());
        }
    }
    // two nuisances × (at least) two folds per treatment and analysis
    assert!(fits.load(Ordering::Relaxed) >= 3 * 8 * 2 * 2);

    // the same kind of regressor as the prior's model: three fits (FO, FT, BT), kept in
    // memory, predicting the validation cases' θ for the gain search
    assert_eq!(prior_fits.load(Ordering::Relaxed), 3);
    let custom = rep
        .prior
        .custom
        .as_ref()
        .expect("the prior's models are ours");
    assert_eq!((custom.name.as_str(), custom.models.len()), ("knn", 3));
    assert!(rep.prior.models.is_empty() && rep.prior.to_json().is_err());
    let theta = rep.prior.predict_table(&rep.table).unwrap();
    assert_eq!(theta.len(), rep.table.nrows());
    assert!(theta.iter().flatten().all(|v| v.is_finite()));

    // planner: planned on every held-out case, with its own planner-table row beside the
    // built-in ones, which keep their names
    let names: Vec<&str> = rep
        .evaluation
        .planners
        .iter()
        .map(|r| r.planner.as_str())
        .collect();
    assert_eq!(names.last(), Some(&"straight"));
    assert!(names.contains(&"baseline") && names.contains(&"quintic"));
    let row = rep.evaluation.planner("straight").unwrap();
    assert!(row.n > 0 && row.pos_dev_mean_mean.is_finite());
    assert!(straight.plans.load(Ordering::Relaxed) >= rep.held_out.len());
    let per_case = rep
        .evaluation
        .cases
        .iter()
        .filter(|c| c.get("straight").is_some())
        .count();
    assert_eq!(per_case, row.n.max(per_case));
}

#[test]
fn an_extra_planner_may_not_take_a_built_in_name() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = quick(
        dir.path(),
        Plugins {
            planners: vec![ExtraPlanner::new("baseline", Straight::default())],
            ..Plugins::default()
        },
    );
    let err = run(&cfg, &Silent).expect_err("a taken name is an error");
    assert!(err.to_string().contains("`baseline` is taken"), "{err}");
}

/// The unadjusted least-squares slope of y on T as a constant conditional effect, with a
/// naive normal interval; its refuters are the trait's default refits.
struct Slope;

impl EffectEstimator for Slope {
    fn estimate(&self, p: &EffectProblem) -> Result<EffectEstimate, EstimateError> {
        let n = p.t.len();
        if n < 3 {
            return Err(EstimateError::Empty);
        }
        let m = |v: &[f64]| v.iter().sum::<f64>() / n as f64;
        let (mt, my) = (m(&p.t), m(&p.y));
        let stt: f64 = p.t.iter().map(|t| (t - mt).powi(2)).sum();
        let sty: f64 = p.t.iter().zip(&p.y).map(|(t, y)| (t - mt) * (y - my)).sum();
        let b = sty / stt;
        let rss: f64 =
            p.t.iter()
                .zip(&p.y)
                .map(|(t, y)| (y - my - b * (t - mt)).powi(2))
                .sum();
        let se = (rss / (n as f64 - 2.0) / stt).sqrt();
        let mut e = EffectEstimate::average("slope", b, b - 1.96 * se, b + 1.96 * se);
        e.ate_se = Some(se);
        e.cate = vec![b; n];
        e.cate_lower = vec![b - 1.96 * se; n];
        e.cate_upper = vec![b + 1.96 * se; n];
        Ok(e)
    }
}

#[test]
fn a_custom_effect_estimator_serves_every_analysis_and_the_prior() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = quick(
        dir.path(),
        Plugins {
            cate_estimator: Some(Arc::new(Slope)),
            ..Plugins::default()
        },
    );
    let rep = run(&cfg, &Silent).unwrap();
    let t = rep.analysis.get("fo_vx2").unwrap();
    assert_eq!(t.dml.method, "slope");
    // the trait's default refuters ran: 10 permutation and 10 noise placebos in a quick run
    let placebo = t.dml.placebo.as_ref().expect("placebo refits");
    assert_eq!(placebo.effects.len(), 10);
    assert!(t.dml.placebo_noise.is_some() && t.dml.subset.is_some());
    // a permuted treatment has (almost) no slope: the placebo effects centre near zero
    assert!(placebo.mean.abs() < placebo.real.abs().max(3.0 * placebo.sd));
    // the per-row effects are the estimator's: constant, equal to its ATE
    assert!(t.cate.theta.iter().all(|&v| v == t.dml.ate.estimate));
    // the pre-treatment analysis and the prior's targets went through it too
    assert_eq!(rep.pre_treatment.get("fo_vx2").unwrap().dml.method, "slope");
    assert!(rep.rmse.rows.iter().any(|r| r.treatment.contains("fo_vx2")));
    // the GPS (average) estimator stays the built-in one
    assert!(!t.gps.mu.is_empty());
}
