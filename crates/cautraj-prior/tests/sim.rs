//! The prior and both planners on simulator data: simulated recordings → lane changes
//! (ingest) → CATEs (causal, cheap settings) → prior → gains on a validation split →
//! evaluation of the held-out cases against the human (simulated) trajectories.

use std::collections::HashSet;
use std::sync::OnceLock;

use cautraj_core::{FeatureTable, LaneChange};
use cautraj_ingest::{ExtractConfig, extract_recording, feature_table};
use cautraj_learn::{GbmParams, ModelConfig};
use cautraj_prior::{
    EvalConfig, Evaluation, GainGrid, PriorConfig, PriorWeights, TargetMode, evaluate,
    evaluate_targets, train_prior, tune_gains, write_figures,
};
use cautraj_risk::InteractionStrength;
use cautraj_sim::{SimConfig, simulate_recording, to_recording};

struct Data {
    cases: Vec<LaneChange>,
    table: FeatureTable,
    cate: Vec<(String, Vec<f64>)>,
}

fn data() -> &'static Data {
    static D: OnceLock<Data> = OnceLock::new();
    D.get_or_init(|| {
        let cfg = SimConfig {
            duration_s: 901.56,
            ..SimConfig::default()
        };
        // the strict SV rule (roles kept over the window): the 286 cases the claim below
        // was measured on. With the default rule the same recordings give 496 cases, on
        // which the gain search keeps α0 = β0 = 0 (grid minimum α0 = 0.003, β0 = 0.01,
        // z = −1.86, short of the required −2)
        let ex = ExtractConfig {
            consistency_checks: true,
            ..ExtractConfig::default()
        };
        let mut cases = Vec::new();
        for id in 1..=25u32 {
            let sim = simulate_recording(&cfg, 500 + id as u64, id).expect("simulation");
            cases.extend(extract_recording(&to_recording(&sim), &ex).lane_changes);
        }
        let table = feature_table(&cases, ex.aggregate, Some(&InteractionStrength::default()));
        let mut ccfg = cautraj_causal::CausalConfig::default();
        ccfg.refute.placebo = 0;
        ccfg.refute.random_common_cause = 0;
        ccfg.refute.subset = 0;
        ccfg.dml.final_stage = cautraj_causal::dml::FinalStage::Linear;
        let analysis = cautraj_causal::analyse(&table, &["fo_vx2", "ft_vx2", "bt_vx2"], &ccfg)
            .expect("analysis");
        Data {
            cases,
            table,
            cate: analysis.cate_table(true),
        }
    })
}

fn prior_cfg() -> PriorConfig {
    let gbm = ModelConfig::Gbm(GbmParams {
        n_trees: 60,
        learning_rate: 0.1,
        max_depth: 3,
        ..GbmParams::default()
    });
    PriorConfig {
        model: gbm.clone(),
        compare: vec![gbm],
        cv_folds: 3,
        ..PriorConfig::default()
    }
}

/// The causal prior's claim, on held-out cases (the gains chosen on the validation split
/// with the default grid), measured: against the earlier zig-zag baseline (mean position
/// deviation 0.556 m on these cases) the search took α0 = β0 = 0.01 and the deviation
/// dropped to 0.535 m. Against the human-like baseline (0.1116 m on the validation split)
/// the grid minimum, β0 = 0.01, beats the baseline by 0.5 mm at z = −2.8, so the search
/// takes it; on the held-out cases the causal planner then differs from the baseline by
/// 0.3 mm (0.1095 against 0.1098 m). On these drivers, who follow their leaders only, there
/// is next to nothing left for the prior to improve: the test checks the search's rule and
/// that the held-out difference stays below 2 mm either way.
#[test]
fn against_the_human_like_baseline_the_prior_changes_next_to_nothing() {
    let d = data();
    eprintln!("{} simulated lane changes", d.cases.len());
    assert!(
        d.cases.len() >= 20,
        "enough cases for a paired test: {}",
        d.cases.len()
    );
    let (mut prior, rmse) = train_prior(&d.table, &d.cate, &prior_cfg()).unwrap();
    eprintln!("{}", rmse.to_markdown());
    let cfg = EvalConfig::default();
    let grid = GainGrid {
        validation_fraction: 0.4,
        seed: 5,
        ..GainGrid::default()
    };
    let search = tune_gains(&mut prior, &d.cases, &d.table, &cfg, &grid).unwrap();
    eprintln!(
        "chosen alpha0 = {}, beta0 = {}: {:.4} vs baseline {:?} (grid minimum {:?}, z {:?})",
        search.alpha0,
        search.beta0,
        search.best_deviation,
        search.baseline_deviation,
        search.grid_minimum,
        search.improvement_z
    );
    let val: HashSet<usize> = search.validation.iter().copied().collect();
    let held: Vec<LaneChange> = (0..d.cases.len())
        .filter(|i| !val.contains(i))
        .map(|i| d.cases[i].clone())
        .collect();
    let ev = evaluate(&held, Some(&prior), &d.table, &cfg).unwrap();
    eprintln!("{}", ev.summary_markdown());
    let m = ev.metric("pos_dev_mean").unwrap();
    assert!(m.n >= 10, "{m:?}");
    // the grid was searched and its minimum reported, but it is not clearly better
    let (_, _, min_dev) = search.grid_minimum.expect("grid minimum");
    let base = search.baseline_deviation.expect("baseline on the grid");
    assert!(min_dev <= base && base < 0.2, "{search:?}");
    // non-zero gains only when they beat the baseline by two paired standard errors
    let z = search.improvement_z.expect("paired z of the grid minimum");
    if (search.alpha0, search.beta0) == (0.0, 0.0) {
        assert!(z > -2.0, "{search:?}");
        assert!(ev.cases.iter().all(|c| c.causal == c.baseline));
    } else {
        assert!(z <= -2.0, "{search:?}");
    }
    // and on held-out cases the prior moves the mean position deviation by under 2 mm
    let diff = m.mean_diff.expect("paired difference");
    assert!(diff.abs() < 0.002, "{m:?}");
}

#[test]
fn zero_gains_give_the_baseline_on_every_case_and_failures_are_counted() {
    let d = data();
    let (mut prior, _) = train_prior(&d.table, &d.cate, &prior_cfg()).unwrap();
    prior.alpha0 = 0.0;
    prior.beta0 = 0.0;
    let mut cases: Vec<LaneChange> = d.cases.iter().take(12).cloned().collect();
    // a broken case: counted, not fatal
    cases[3].states[0][12].s = f64::NAN;
    // and a non-finite feature of another case's row: that case fails, the run goes on
    let mut table = d.table.clone();
    let mut col = table.column("ft_vx1").unwrap().to_vec();
    let row5 = table.ids.iter().position(|id| *id == cases[5].id).unwrap();
    col[row5] = f64::NAN;
    table.set_column("ft_vx1", col).unwrap();
    let ev = evaluate(&cases, Some(&prior), &table, &EvalConfig::default()).unwrap();
    assert_eq!(ev.n_cases, 12);
    assert_eq!(ev.failures.invalid_case, 2);
    assert!(
        ev.cases[5].errors[0].contains("ft_vx1"),
        "{:?}",
        ev.cases[5].errors
    );
    assert!(!ev.cases[3].errors.is_empty());
    for c in ev.cases.iter().filter(|c| c.baseline.is_some()) {
        assert_eq!(c.baseline, c.causal, "case {}", c.id);
        let w = c.weights.unwrap();
        assert!((w.w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(w.alpha.iter().chain(&w.beta).all(|&x| x == 0.0));
    }
    // serde round trip of the evaluation (traces are not serialised)
    let back: Evaluation = serde_json::from_str(&ev.to_json().unwrap()).unwrap();
    assert_eq!(back.summary, ev.summary);
    assert_eq!(back.cases.len(), 12);
    let csv = ev.cases_csv();
    assert_eq!(csv.lines().count(), 13);
    // figures
    let dir = tempfile::tempdir().unwrap();
    let paths = write_figures(dir.path(), &ev).unwrap();
    // per-case and pooled box plots, best / median / worst overlays
    assert_eq!(paths.len(), 5, "{paths:?}");
    for p in paths {
        let s = std::fs::read_to_string(&p).unwrap();
        assert!(
            s.starts_with("<svg") && s.contains("</svg>"),
            "{}",
            p.display()
        );
    }
    // saved prior reloads to identical predictions on the simulated table
    let path = dir.path().join("prior.json");
    prior.save(&path).unwrap();
    let again = PriorWeights::load(&path).unwrap();
    assert_eq!(
        again.predict_table(&d.table).unwrap(),
        prior.predict_table(&d.table).unwrap()
    );
}

/// What does hold, measured on the same data: a fixed positive gain changes the plans, and
/// the grid search reports the whole deviation surface with the baseline at (0, 0).
#[test]
fn grid_search_reports_the_deviation_surface_with_the_baseline_at_zero() {
    let d = data();
    let (mut prior, _) = train_prior(&d.table, &d.cate, &prior_cfg()).unwrap();
    let grid = GainGrid {
        alpha0: vec![0.0, 0.2],
        beta0: vec![0.0, 1.0],
        validation_fraction: 0.5,
        seed: 5,
        ..GainGrid::default()
    };
    let search = tune_gains(
        &mut prior,
        &d.cases,
        &d.table,
        &EvalConfig::default(),
        &grid,
    )
    .unwrap();
    eprintln!("{:?}", search.mean_deviation);
    assert_eq!(search.mean_deviation.len(), 2);
    let base = search.baseline_deviation.unwrap();
    assert_eq!(search.mean_deviation[0][0], Some(base));
    let (min_a, min_b, min_dev) = search.grid_minimum.unwrap();
    assert!(
        search
            .mean_deviation
            .iter()
            .flatten()
            .all(|v| v.is_some_and(|x| x.is_finite() && x >= min_dev))
    );
    // the minimum is taken only when clearly better than the baseline
    let z = search.improvement_z.unwrap();
    if z < -grid.min_improvement_se {
        assert_eq!((search.alpha0, search.beta0), (min_a, min_b));
        assert_eq!(search.best_deviation, min_dev);
    } else {
        assert_eq!((search.alpha0, search.beta0), (0.0, 0.0));
        assert_eq!(search.best_deviation, base);
    }
    assert_ne!(
        search.mean_deviation[1][1],
        Some(base),
        "positive gains change the plans"
    );
    assert_eq!((prior.alpha0, prior.beta0), (search.alpha0, search.beta0));
    assert_eq!(prior.tuning.as_ref(), Some(&search));
    // without a margin the minimum itself is taken
    let greedy = GainGrid {
        min_improvement_se: 0.0,
        ..grid.clone()
    };
    let s0 = tune_gains(
        &mut prior,
        &d.cases,
        &d.table,
        &EvalConfig::default(),
        &greedy,
    )
    .unwrap();
    assert_eq!(
        (s0.alpha0, s0.beta0, s0.best_deviation),
        (min_a, min_b, min_dev)
    );
    let bad = GainGrid {
        min_improvement_se: -1.0,
        ..grid
    };
    assert!(tune_gains(&mut prior, &d.cases, &d.table, &EvalConfig::default(), &bad).is_err());
}

/// Several targets in one run share the baseline plans and give exactly what separate
/// runs give (plan times and wall seconds aside).
#[test]
fn joint_target_evaluation_equals_separate_runs() {
    let d = data();
    let (mut prior, _) = train_prior(&d.table, &d.cate, &prior_cfg()).unwrap();
    // positive gains, so the causal planner really runs for both targets
    prior.alpha0 = 0.1;
    prior.beta0 = 0.3;
    let cases: Vec<LaneChange> = d.cases.iter().take(10).cloned().collect();
    let cfg = EvalConfig {
        keep_traces: true,
        ..EvalConfig::default()
    };
    let targets = [TargetMode::SafeGap, TargetMode::Literal];
    let joint = evaluate_targets(&cases, Some(&prior), &d.table, &cfg, &targets, &|| {}).unwrap();
    assert_eq!(joint.len(), 2);
    let strip = |mut e: Evaluation| {
        e.seconds = 0.0;
        for c in &mut e.cases {
            c.plan_ms = 0.0;
        }
        e
    };
    for (ev, target) in joint.into_iter().zip(targets) {
        let mut c = cfg.clone();
        c.causal.target = target;
        let alone = evaluate(&cases, Some(&prior), &d.table, &c).unwrap();
        assert_eq!(ev.target, target);
        assert!(
            ev.cases
                .iter()
                .any(|r| r.causal.is_some() && r.causal != r.baseline)
        );
        assert_eq!(strip(ev), strip(alone), "target {target:?}");
    }
    assert!(evaluate_targets(&cases, Some(&prior), &d.table, &cfg, &[], &|| {}).is_err());
}

/// Searching several targets at once shares the plans of the α0 = 0 points (where the
/// target does not enter the problem) and gives exactly the separate searches.
#[test]
fn joint_gain_searches_equal_separate_ones() {
    let d = data();
    let (prior, _) = train_prior(&d.table, &d.cate, &prior_cfg()).unwrap();
    let theta = prior.predict_table(&d.table).unwrap();
    let rows = cautraj_prior::match_rows(&d.cases, &d.table);
    let windows: Vec<_> = d
        .cases
        .iter()
        .zip(&rows)
        .take(24)
        .map(|(lc, r)| {
            Some((
                cautraj_mpc::case_window(lc, cautraj_mpc::WindowEnd::Settle).ok()?,
                theta[(*r)?],
            ))
        })
        .collect();
    let grid = GainGrid {
        alpha0: vec![0.0, 0.01],
        beta0: vec![0.0, 0.3],
        ..GainGrid::default()
    };
    let cfgs: Vec<cautraj_prior::CausalMpcConfig> = [TargetMode::SafeGap, TargetMode::Literal]
        .map(|target| cautraj_prior::CausalMpcConfig {
            target,
            ..Default::default()
        })
        .to_vec();
    let joint = cautraj_prior::search_gains_configs(&windows, &cfgs, &grid).unwrap();
    assert_eq!(joint.len(), 2);
    for (c, j) in cfgs.iter().zip(&joint) {
        assert_eq!(j, &cautraj_prior::search_gains(&windows, c, &grid).unwrap());
    }
    // the targets differ where the position terms are on
    assert_ne!(joint[0].mean_deviation[1], joint[1].mean_deviation[1]);
}
