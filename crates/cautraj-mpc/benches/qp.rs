//! Criterion benches: one QP solve and one whole MPC step on the benchmark scenario
//! (step 12, in the middle of the lane change), for each solver variant.

use cautraj_mpc::{BenchmarkScenario, Formulation, Input, Mpc, MpcQp, QpData, SolverConfig, State};
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

const SCENARIO: &str = include_str!("../../../fixtures/mpc-benchmark/scenario_lane_change.json");
const STEP: usize = 12;

fn variants() -> Vec<(&'static str, SolverConfig)> {
    // clarabel's own settings (equilibration + iterative refinement), every row kept
    let plain = SolverConfig {
        equilibrate: true,
        iterative_refinement: true,
        screen_rows: false,
        unconstrained_first: false,
        ..SolverConfig::default()
    };
    let sparse = SolverConfig {
        formulation: Formulation::Sparse,
        ..plain.clone()
    };
    // every QP through clarabel
    let tuned = SolverConfig {
        unconstrained_first: false,
        ..SolverConfig::default()
    };
    vec![
        (
            "1_sparse_slackrows_clarabeldefaults",
            SolverConfig {
                slack_nonneg_rows: true,
                ..sparse.clone()
            },
        ),
        ("2_sparse_clarabeldefaults", sparse.clone()),
        ("3_condensed_clarabeldefaults", plain.clone()),
        (
            "4_condensed_noequil",
            SolverConfig {
                equilibrate: false,
                ..plain.clone()
            },
        ),
        (
            "5_condensed_noequil_noir",
            SolverConfig {
                equilibrate: false,
                iterative_refinement: false,
                ..plain.clone()
            },
        ),
        ("6_condensed_noequil_noir_screen", tuned.clone()),
        (
            "7_default_tol1e-6",
            SolverConfig {
                tol: 1e-6,
                ..tuned.clone()
            },
        ),
        (
            "8_sparse_noequil_noir_screen",
            SolverConfig {
                formulation: Formulation::Sparse,
                ..tuned.clone()
            },
        ),
        // the unconstrained minimiser first, clarabel only when a bound is active
        ("9_unconstrained_first_DEFAULT", SolverConfig::default()),
    ]
}

/// QP data of benchmark step `STEP`: state, previous input, references, and the
/// linearisation inputs (the applied inputs of the following steps, a close stand-in for
/// the shifted previous plan).
fn step_data(sc: &BenchmarkScenario) -> (State, Input, Vec<State>, Vec<Input>) {
    let (rows, _) = sc.run().expect("benchmark runs");
    let t = sc.config.horizon;
    let r = &rows[STEP];
    let x0 = [r.x, r.y, r.v, r.yaw];
    let p = &rows[STEP - 1];
    let u_prev = [p.a.unwrap_or(0.0), p.delta.unwrap_or(0.0)];
    let ubar: Vec<Input> = (0..t)
        .map(|i| {
            let q = &rows[(STEP + i).min(rows.len() - 2)];
            [q.a.unwrap_or(0.0), q.delta.unwrap_or(0.0)]
        })
        .collect();
    let refs = sc.reference[STEP + 1..=STEP + t].to_vec();
    (x0, u_prev, refs, ubar)
}

fn bench(c: &mut Criterion) {
    for (name, solver) in variants() {
        let sc = BenchmarkScenario::from_json(SCENARIO, solver).unwrap();
        let (x0, u_prev, refs, ubar) = step_data(&sc);
        let mpc = Mpc::new(&sc.config).unwrap();
        let model = *mpc.model();
        let xbar = model.rollout(&x0, &ubar, sc.config.dt);
        let lin: Vec<_> = (0..sc.config.horizon)
            .map(|t| model.linearise(&xbar[t], &ubar[t], sc.config.dt))
            .collect();
        let data = QpData {
            x0,
            u_prev,
            lin: &lin,
            refs: &refs,
            ubar: &ubar,
            extra: &[],
        };
        let mut qp = MpcQp::new(&sc.config).unwrap();
        let first = qp.solve(&data);
        assert!(first.status.is_ok(), "{name}: {:?}", first.status);
        let (n, m, nnzp, nnza) = qp.size();
        eprintln!(
            "{name}: n={n} m={m} nnzP={nnzp} nnzA={nnza} iterations={} closed form: {}",
            first.iterations, first.unconstrained
        );
        c.bench_function(&format!("qp_solve/{name}"), |b| {
            b.iter(|| {
                let s = qp.solve(black_box(&data));
                black_box(s.status)
            })
        });
        let mut mpc = Mpc::new(&sc.config).unwrap();
        c.bench_function(&format!("mpc_step/{name}"), |b| {
            b.iter(|| {
                let r = mpc.step(black_box(&x0), &u_prev, &refs, &[]).unwrap();
                black_box(r.input)
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
