//! The benchmark scenario reproduces the independent reference solution to 1e-3.

use cautraj_mpc::{BenchmarkScenario, Formulation, SolverConfig, run_benchmark_scenario};

const SCENARIO: &str = include_str!("../../../fixtures/mpc-benchmark/scenario_lane_change.json");
const REFERENCE: &str = include_str!("../../../fixtures/mpc-benchmark/reference_solution.csv");

fn reference_rows() -> Vec<[f64; 7]> {
    REFERENCE
        .lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f64> = l
                .split(',')
                .map(|c| c.trim().parse::<f64>().unwrap_or(f64::NAN))
                .collect();
            [v[0], v[1], v[2], v[3], v[4], v[5], v[6]]
        })
        .collect()
}

fn max_state_error(rows: &[cautraj_mpc::PlanRow]) -> f64 {
    let refs = reference_rows();
    assert_eq!(rows.len(), refs.len(), "row count");
    let mut worst = 0.0_f64;
    for (r, e) in rows.iter().zip(&refs) {
        assert!((r.t - e[0]).abs() < 1e-9);
        for (a, b) in [r.x, r.y, r.v, r.yaw].iter().zip(&e[1..5]) {
            worst = worst.max((a - b).abs());
        }
    }
    worst
}

#[test]
fn benchmark_states_within_1e3() {
    let (rows, stats) = run_benchmark_scenario(SCENARIO).expect("runs");
    let err = max_state_error(&rows);
    eprintln!(
        "max state error {err:.3e}, stats: qps {} fallbacks {} median solve {:.1} us iters {:.2}",
        stats.qp_solves, stats.fallbacks, stats.solve_us_median, stats.iterations_mean
    );
    assert!(err < 1e-3, "max state error {err}");
    assert_eq!(stats.fallbacks, 0);
    assert_eq!(stats.steps, 35);
    for r in &rows {
        for x in [r.t, r.x, r.y, r.v, r.yaw] {
            assert!(x.is_finite());
        }
    }
    assert!(
        rows[..rows.len() - 1]
            .iter()
            .all(|r| r.a.is_some() && r.delta.is_some())
    );
    assert!(rows.last().unwrap().a.is_none());
}

#[test]
fn both_formulations_and_settings_agree_on_the_benchmark() {
    for form in [Formulation::Sparse, Formulation::Condensed] {
        for slack_rows in [false, true] {
            for eq in [false, true] {
                let solver = SolverConfig {
                    formulation: form,
                    slack_nonneg_rows: slack_rows,
                    equilibrate: eq,
                    ..SolverConfig::default()
                };
                let sc = BenchmarkScenario::from_json(SCENARIO, solver).unwrap();
                let (rows, stats) = sc.run().unwrap();
                let err = max_state_error(&rows);
                eprintln!(
                    "{form:?} slack_rows={slack_rows} equilibrate={eq}: err {err:.3e} iters {:.2}",
                    stats.iterations_mean
                );
                assert!(err < 1e-3, "{form:?}: {err}");
            }
        }
    }
    // every QP through clarabel, a looser interior-point tolerance (one iteration fewer)
    // and clarabel's own defaults
    for solver in [
        SolverConfig {
            unconstrained_first: false,
            ..SolverConfig::default()
        },
        SolverConfig {
            tol: 1e-6,
            ..SolverConfig::default()
        },
        SolverConfig {
            equilibrate: true,
            iterative_refinement: true,
            screen_rows: false,
            ..SolverConfig::default()
        },
    ] {
        let (rows, _) = BenchmarkScenario::from_json(SCENARIO, solver.clone())
            .unwrap()
            .run()
            .unwrap();
        let err = max_state_error(&rows);
        eprintln!("{solver:?}: err {err:.3e}");
        assert!(err < 1e-3);
    }
}

#[test]
fn malformed_scenarios_are_errors() {
    assert!(run_benchmark_scenario("{").is_err());
    assert!(run_benchmark_scenario("{}").is_err());
    let short = SCENARIO.replace("\"n_steps\": 35", "\"n_steps\": 400");
    assert!(
        run_benchmark_scenario(&short).is_err(),
        "reference table too short"
    );
    let bad = SCENARIO.replace("\"dt\": 0.2", "\"dt\": -0.2");
    assert!(run_benchmark_scenario(&bad).is_err());
}
