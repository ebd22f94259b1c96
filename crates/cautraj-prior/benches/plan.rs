//! Planning one lane change end to end (planning window cut from the case, plan; metrics
//! not included): the baseline MPC, the causal-prior MPC and the quintic reference on a
//! simulated lane change, and the whole evaluation of a recording's cases.

use std::hint::black_box;

use cautraj_core::Planner;
use cautraj_ingest::{ExtractConfig, extract_recording};
use cautraj_mpc::{QuinticPlanner, WindowEnd, case_window};
use cautraj_prior::{CausalMpc, CausalMpcConfig, EvalConfig, SvWeights, evaluate};
use cautraj_sim::{SimConfig, simulate_recording, to_recording};
use criterion::{Criterion, criterion_group, criterion_main};

fn bench(c: &mut Criterion) {
    let sim = simulate_recording(&SimConfig::default(), 101, 1).expect("simulation");
    let cases = extract_recording(&to_recording(&sim), &ExtractConfig::default()).lane_changes;
    assert!(
        !cases.is_empty(),
        "the simulated recording has lane changes"
    );
    let lc = &cases[0];
    let steps = case_window(lc, WindowEnd::Settle).unwrap().scenario.steps;
    eprintln!("{} cases; case 0 has {steps} steps", cases.len());
    let base = CausalMpc::new(CausalMpcConfig::default(), SvWeights::zero()).unwrap();
    let causal = base
        .with_weights(SvWeights::from_theta([0.2, 0.5, 0.3], 0.2, 1.0))
        .unwrap();
    c.bench_function("baseline_one_lane_change", |b| {
        b.iter(|| {
            let w = case_window(black_box(lc), WindowEnd::Settle).unwrap();
            black_box(base.plan_detailed(&w.scenario).unwrap())
        })
    });
    c.bench_function("causal_one_lane_change", |b| {
        b.iter(|| {
            let w = case_window(black_box(lc), WindowEnd::Settle).unwrap();
            black_box(causal.plan_detailed(&w.scenario).unwrap())
        })
    });
    c.bench_function("quintic_one_lane_change", |b| {
        b.iter(|| {
            let w = case_window(black_box(lc), WindowEnd::Settle).unwrap();
            black_box(QuinticPlanner::default().plan(&w.scenario).unwrap())
        })
    });
    let table = cautraj_core::FeatureTable::new();
    let cfg = EvalConfig {
        uniform_gains: Some((0.2, 1.0)),
        keep_traces: false,
        ..EvalConfig::default()
    };
    let mut g = c.benchmark_group("evaluate");
    g.sample_size(10);
    g.bench_function(format!("all_{}_cases_all_planners", cases.len()), |b| {
        b.iter(|| black_box(evaluate(&cases, None, &table, &cfg).unwrap()))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
