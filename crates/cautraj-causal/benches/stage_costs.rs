//! Single-thread cost of each stage of the causal hot paths (CPU seconds on one rayon
//! thread, so the figures do not depend on the machine's load the way wall times do):
//! the cross-fitted GBM nuisances, the forest tuning, the final forest with out-of-bag
//! intervals at 10 000 rows, and the GPS, nuisance, final-stage and placebo steps of the
//! eight-treatment analysis of the benchmark table.
//!
//! `cargo bench -p cautraj-causal --bench stage_costs`

#[path = "../tests/common/mod.rs"]
mod common;

use std::sync::Mutex;
use std::time::Instant;

use cautraj_causal::analysis::NuisanceConfig;
use cautraj_causal::dml::{DmlConfig, forest_fixed, residualise, tune_forest};
use cautraj_causal::{CausalConfig, analyse_with_progress, synthetic};

fn main() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    pool.install(|| {
        let (p, _) = synthetic::partially_linear(10_000, 10, 1);
        let mut cols: Vec<Vec<f64>> = vec![p.x.column(0)];
        cols.extend((0..p.w.ncols()).map(|j| p.w.column(j)));
        let refs: Vec<&[f64]> = cols.iter().map(|c| c.as_slice()).collect();
        let feats = cautraj_core::Mat::from_columns(&refs).expect("features");
        let cfg = DmlConfig::default();
        let learner = NuisanceConfig::default().learner(0);
        let t0 = Instant::now();
        let res = residualise(
            &p.y,
            &p.t,
            feats.as_ref(),
            learner.as_ref(),
            learner.as_ref(),
            cfg.folds,
            1,
        )
        .expect("nuisances");
        let t1 = Instant::now();
        let (fc, _) =
            tune_forest(p.x.as_ref(), &res, &cfg.forest, &cfg.tune, 1).expect("tuning");
        let t2 = Instant::now();
        let fit = forest_fixed(p.x.as_ref(), &res, &fc, cfg.level, 1, Vec::new()).expect("fit");
        let t3 = Instant::now();
        println!(
            "10 000 rows, 1 thread: GBM nuisances {:.3} s, tuning {:.3} s, forest + OOB {:.3} s (leaf {}, fraction {}, ATE {:.4})",
            (t1 - t0).as_secs_f64(),
            (t2 - t1).as_secs_f64(),
            (t3 - t2).as_secs_f64(),
            fc.min_leaf,
            fc.sample_fraction,
            fit.ate
        );

        let table = common::read_table(&common::fixture("benchmark_n880.csv"));
        let mut acfg = CausalConfig::default();
        acfg.refute.random_common_cause = 0;
        acfg.refute.subset = 0;
        let steps: Mutex<Vec<(usize, &'static str, Instant)>> = Mutex::new(Vec::new());
        let t0 = Instant::now();
        analyse_with_progress(&table, &[], &acfg, &|pr| {
            steps
                .lock()
                .expect("lock")
                .push((pr.index, pr.step, Instant::now()))
        })
        .expect("analysis");
        let total = t0.elapsed().as_secs_f64();
        let steps = steps.into_inner().expect("lock");
        let mut per: std::collections::BTreeMap<&str, f64> = Default::default();
        for k in 0..8 {
            let mine: Vec<_> = steps.iter().filter(|s| s.0 == k).collect();
            for w in mine.windows(2) {
                *per.entry(w[0].1).or_default() += (w[1].2 - w[0].2).as_secs_f64();
            }
        }
        println!("880 rows, 8 treatments, 1 thread: {total:.2} s; per step {per:.2?}");
    });
}
