//! 10⁴ random closed loops with the default solver settings and with
//! clarabel's own defaults (equilibration and iterative refinement on) for comparison.
//!
//! `cargo bench -p cautraj-mpc --bench stress [-- N]`

use cautraj_mpc::{MpcConfig, SolverConfig, run_stress};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let n: usize = std::env::args()
        .filter(|a| a != "--bench")
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(10_000);
    let tuned = MpcConfig::default();
    let clarabel_defaults = MpcConfig {
        solver: SolverConfig {
            equilibrate: true,
            iterative_refinement: true,
            ..SolverConfig::default()
        },
        ..MpcConfig::default()
    };
    for (name, cfg) in [
        ("default (tuned)", tuned),
        ("equilibrate+refinement", clarabel_defaults),
    ] {
        let t = std::time::Instant::now();
        let s = run_stress(n, 2026, &cfg)?;
        println!(
            "{name}: {} scenarios, {} steps, {} QP solves, fallbacks {} (in {} scenarios), slack steps {}, non-finite {}, missing status {}, errors {}, max solve {:.0} us, wall {:.1} s",
            s.scenarios,
            s.steps,
            s.qp_solves,
            s.fallbacks,
            s.fallback_scenarios,
            s.slack_steps,
            s.non_finite,
            s.missing_status,
            s.errors,
            s.solve_us_max,
            t.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
