//! Solver-setting exploration on the benchmark scenario: for each variant runs the closed
//! loop `REPS` times and prints QP size, mean iterations, median solve time and median
//! whole-step time (from the loop's own statistics).
//!
//! `cargo bench -p cautraj-mpc --bench solver_explore [-- VARIANT]`

use cautraj_mpc::{BenchmarkScenario, Formulation, MpcQp, SolverConfig};

const SCENARIO: &str = include_str!("../../../fixtures/mpc-benchmark/scenario_lane_change.json");
const REPS: usize = 40;

fn main() {
    let only = std::env::args().filter(|a| a != "--bench").nth(1);
    // every QP through clarabel, except in the last variant
    let base = SolverConfig {
        unconstrained_first: false,
        ..SolverConfig::default()
    };
    let sparse = SolverConfig {
        formulation: Formulation::Sparse,
        ..base.clone()
    };
    let noscreen = SolverConfig {
        screen_rows: false,
        ..base.clone()
    };
    let sparse_ns = SolverConfig {
        screen_rows: false,
        ..sparse.clone()
    };
    let variants = vec![
        (
            "NOSCREEN_sparse_noequil_noir",
            SolverConfig {
                equilibrate: false,
                iterative_refinement: false,
                ..sparse_ns.clone()
            },
        ),
        (
            "NOSCREEN_condensed_noequil_noir",
            SolverConfig {
                equilibrate: false,
                iterative_refinement: false,
                ..noscreen.clone()
            },
        ),
        ("NOSCREEN_condensed_equil", noscreen.clone()),
        (
            "sparse_slackrows_equil",
            SolverConfig {
                slack_nonneg_rows: true,
                ..sparse.clone()
            },
        ),
        ("sparse_equil", sparse.clone()),
        (
            "sparse_noequil",
            SolverConfig {
                equilibrate: false,
                ..sparse.clone()
            },
        ),
        (
            "condensed_slackrows_equil",
            SolverConfig {
                slack_nonneg_rows: true,
                ..base.clone()
            },
        ),
        ("condensed_equil", base.clone()),
        (
            "condensed_noequil",
            SolverConfig {
                equilibrate: false,
                ..base.clone()
            },
        ),
        (
            "condensed_noequil_noir",
            SolverConfig {
                equilibrate: false,
                iterative_refinement: false,
                ..base.clone()
            },
        ),
        (
            "condensed_noequil_tol1e-6",
            SolverConfig {
                equilibrate: false,
                tol: 1e-6,
                ..base.clone()
            },
        ),
        (
            "condensed_noequil_noir_tol1e-6",
            SolverConfig {
                equilibrate: false,
                iterative_refinement: false,
                tol: 1e-6,
                ..base.clone()
            },
        ),
        (
            "condensed_noequil_noir_msf.999",
            SolverConfig {
                equilibrate: false,
                iterative_refinement: false,
                max_step_fraction: 0.999,
                ..base.clone()
            },
        ),
        (
            "condensed_equil_noir",
            SolverConfig {
                iterative_refinement: false,
                ..base.clone()
            },
        ),
        (
            "sparse_noequil_noir",
            SolverConfig {
                equilibrate: false,
                iterative_refinement: false,
                ..sparse.clone()
            },
        ),
        (
            "sparse_noequil_noir_tol1e-6",
            SolverConfig {
                equilibrate: false,
                iterative_refinement: false,
                tol: 1e-6,
                ..sparse.clone()
            },
        ),
        ("DEFAULT_unconstrained_first", SolverConfig::default()),
    ];
    println!(
        "{:<28} {:>4} {:>4} {:>5} {:>5} {:>7} {:>10} {:>10}",
        "variant", "n", "m", "nnzP", "nnzA", "iters", "solve_us", "step_us"
    );
    for (name, solver) in variants {
        if only.as_deref().is_some_and(|o| o != name) {
            continue;
        }
        let sc = BenchmarkScenario::from_json(SCENARIO, solver).expect("scenario");
        let (n, m, np, na) = MpcQp::new(&sc.config).expect("qp").size();
        let mut solve = Vec::new();
        let mut step = Vec::new();
        let mut iters = 0.0;
        for _ in 0..REPS {
            let (_, st) = sc.run().expect("runs");
            solve.push(st.solve_us_median);
            step.push(st.step_us_median);
            iters = st.iterations_mean;
        }
        solve.sort_by(f64::total_cmp);
        step.sort_by(f64::total_cmp);
        println!(
            "{name:<28} {n:>4} {m:>4} {np:>5} {na:>5} {iters:>7.2} {:>10.1} {:>10.1}",
            solve[REPS / 2],
            step[REPS / 2]
        );
    }
}
