//! Hot paths of the causal stage: one forest DML fit (nuisances + tuned forest + intervals) at 880
//! and 10 000 rows, the causal forest alone (fixed settings, fit + out-of-bag intervals) at
//! 10 000 rows, one treatment's full analysis on the benchmark table.
//! `cargo bench -p cautraj-causal -- --warm-up-time 1 --measurement-time 3`
//!
//! The whole eight-treatment analysis is timed by `benches/timing.rs` instead, and the
//! single-thread cost of each stage by `benches/stage_costs.rs`.

use cautraj_causal::analysis::NuisanceConfig;
use cautraj_causal::dml::{Ridge, residualise};
use cautraj_causal::forest::{CausalForest, ForestConfig};
use cautraj_causal::{CausalConfig, DmlEstimator, analyse, synthetic};
use cautraj_core::EffectEstimator;
use criterion::{Criterion, criterion_group, criterion_main};

#[path = "../tests/common/mod.rs"]
mod common;

fn forest_dml(c: &mut Criterion) {
    let mut g = c.benchmark_group("forest_dml_fit");
    g.sample_size(10);
    for n in [880usize, 10_000] {
        let (problem, _) = synthetic::partially_linear(n, 10, 1);
        let est = DmlEstimator {
            nuisance: NuisanceConfig::default(),
            ..DmlEstimator::default()
        };
        g.bench_function(format!("n{n}"), |b| {
            b.iter(|| est.estimate(&problem).unwrap())
        });
    }
    g.finish();
}

fn causal_forest(c: &mut Criterion) {
    let (p, _) = synthetic::partially_linear(10_000, 10, 1);
    let mut cols: Vec<Vec<f64>> = vec![p.x.column(0)];
    cols.extend((0..p.w.ncols()).map(|j| p.w.column(j)));
    let refs: Vec<&[f64]> = cols.iter().map(|c| c.as_slice()).collect();
    let feats = cautraj_core::Mat::from_columns(&refs).unwrap();
    let ridge = Ridge { lambda: 1.0 };
    let res = residualise(&p.y, &p.t, feats.as_ref(), &ridge, &ridge, 5, 1).unwrap();
    let mut g = c.benchmark_group("causal_forest");
    g.sample_size(10);
    for min_leaf in [5usize, 100] {
        let cfg = ForestConfig {
            min_leaf,
            ..ForestConfig::default()
        };
        g.bench_function(format!("n10000_leaf{min_leaf}_fit_oob"), |b| {
            b.iter(|| {
                let f = CausalForest::fit(p.x.as_ref(), &res.y_res, &res.t_res, &cfg, 1).unwrap();
                f.predict_oob(p.x.as_ref()).unwrap()
            })
        });
    }
    g.finish();
}

fn one_treatment(c: &mut Criterion) {
    let table = common::read_table(&common::fixture("benchmark_n880.csv"));
    let cfg = CausalConfig::default();
    let mut g = c.benchmark_group("analysis_880");
    g.sample_size(10);
    g.bench_function("lc_vx2_full", |b| {
        b.iter(|| analyse(&table, &["lc_vx2"], &cfg).unwrap())
    });
    g.finish();
}

criterion_group!(benches, forest_dml, causal_forest, one_treatment);
criterion_main!(benches);
