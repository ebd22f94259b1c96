//! The analysis runs treatments, folds, refits and trees in parallel; every random draw is
//! seeded by its task (treatment, fold, refit, tree) and results are gathered in a fixed
//! order, so the output must depend neither on the number of threads nor on which other
//! treatments are analysed.

mod common;

use cautraj_causal::analysis::NuisanceConfig;
use cautraj_causal::{CausalConfig, analyse};

/// Small but complete settings: gradient-boosted nuisances, tuned forest, placebo refits.
fn small_config(placebo: usize) -> CausalConfig {
    let mut cfg = CausalConfig::default();
    cfg.nuisance = match cfg.nuisance {
        NuisanceConfig::Gbm(p) => {
            NuisanceConfig::Gbm(cautraj_learn::GbmParams { n_trees: 20, ..p })
        }
        other => other,
    };
    cfg.dml.forest.n_trees = 40;
    cfg.dml.tune.n_trees = 10;
    cfg.dml.tune.min_leaf = vec![10, 50];
    cfg.dml.tune.sample_fraction = vec![0.35];
    cfg.gps.bootstrap = 10;
    cfg.refute.placebo = placebo;
    cfg.refute.placebo_trees = 10;
    cfg
}

#[test]
fn analysis_is_identical_on_one_and_two_threads() {
    let table = common::read_table(&common::fixture("benchmark_n880.csv"));
    let cfg = small_config(4);
    let treatments = ["lc_vx2", "fo_vy2", "bt_vy2"];
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("thread pool");
        pool.install(|| analyse(&table, &treatments, &cfg).expect("analysis"))
    };
    let (one, two) = (run(1), run(2));
    assert_eq!(one.to_json().unwrap(), two.to_json().unwrap());
    assert_eq!(one.cate_table(false), two.cate_table(false));
}

#[test]
fn a_treatments_estimate_does_not_depend_on_the_others_requested() {
    let table = common::read_table(&common::fixture("benchmark_n880.csv"));
    let cfg = small_config(2);
    let alone = analyse(&table, &["bt_vy2"], &cfg).expect("analysis");
    let with_others = analyse(&table, &["fo_vy2", "lc_vx2", "bt_vy2"], &cfg).expect("analysis");
    let json = |a: &cautraj_causal::Analysis| {
        serde_json::to_string(a.get("bt_vy2").expect("bt_vy2")).expect("json")
    };
    assert_eq!(json(&alone), json(&with_others));
    // and the streams differ between treatments: two treatments do not share their draws
    let other = with_others.get("lc_vx2").expect("lc_vx2");
    assert_ne!(other.dml.ate, alone.get("bt_vy2").unwrap().dml.ate);
}
