//! Random closed-loop scenarios for robustness runs: speeds 0–45 m/s, lateral offsets up to
//! a lane, random limits, wheelbase and reference lane changes. Deterministic per seed
//! (the workspace's SplitMix64, [`cautraj_core::rng`]).

use cautraj_core::rng::SplitMix64;
use serde::{Deserialize, Serialize};

use crate::config::MpcConfig;
use crate::error::MpcError;
use crate::model::{Input, State};
use crate::mpc::{Mpc, TableReference, closed_loop};

/// The scenario sampler: SplitMix64 with uniform draws.
#[derive(Debug, Clone)]
struct Sampler(SplitMix64);

impl Sampler {
    /// Uniform in [lo, hi).
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.0.next_f64()
    }
}

/// One random closed-loop problem.
#[derive(Debug, Clone, PartialEq)]
pub struct RandomScenario {
    pub config: MpcConfig,
    pub x0: State,
    pub u0: Input,
    /// Time-indexed reference, row k for t = k Δt.
    pub reference: Vec<State>,
    pub n_steps: usize,
}

/// Minimum-jerk lateral shift `W (10 s³ − 15 s⁴ + 6 s⁵)` and its slope.
fn quintic(x: f64, x_start: f64, length: f64, w: f64) -> (f64, f64) {
    let s = ((x - x_start) / length).clamp(0.0, 1.0);
    let y = w * (10.0 * s.powi(3) - 15.0 * s.powi(4) + 6.0 * s.powi(5));
    let dy = if (0.0..1.0).contains(&s) && x >= x_start {
        w * (30.0 * s * s - 60.0 * s.powi(3) + 30.0 * s.powi(4)) / length
    } else {
        0.0
    };
    (y, dy)
}

/// Draw scenario number `index` of the stream `seed`, starting from `base`'s weights and
/// solver settings.
pub fn random_scenario(seed: u64, index: u64, base: &MpcConfig) -> RandomScenario {
    let mut r = Sampler(SplitMix64::new(
        seed ^ index.wrapping_mul(0xA24B_AED4_963E_E407),
    ));
    let mut cfg = base.clone();
    cfg.wheelbase = r.uniform(2.2, 3.5);
    let l = &mut cfg.limits;
    l.max_steer = r.uniform(0.2, 0.785);
    l.max_steer_rate = r.uniform(0.2, 1.0);
    l.max_accel = r.uniform(1.0, 8.0);
    l.max_decel = r.uniform(1.0, 9.0);
    l.min_speed = 0.0;
    l.max_speed = r.uniform(20.0, 45.0);
    l.max_yaw = r.uniform(0.2, 0.8);
    let n_steps = 35;
    let v_ref = r.uniform(0.0, 45.0);
    let w = r.uniform(-3.75, 3.75);
    let x_start = r.uniform(0.0, 30.0);
    let length = r.uniform(40.0, 150.0);
    let reference: Vec<State> = (0..=n_steps + cfg.horizon)
        .map(|k| {
            let x = v_ref * k as f64 * cfg.dt;
            let (y, dy) = quintic(x, x_start, length, w);
            [x, y, v_ref, dy.atan()]
        })
        .collect();
    let x0 = [
        r.uniform(-2.0, 2.0),
        r.uniform(-3.75, 3.75),
        r.uniform(0.0, 45.0),
        r.uniform(-0.2, 0.2),
    ];
    let u0 = [
        r.uniform(-cfg.limits.max_decel, cfg.limits.max_accel),
        r.uniform(-cfg.limits.max_steer, cfg.limits.max_steer),
    ];
    RandomScenario {
        config: cfg,
        x0,
        u0,
        reference,
        n_steps,
    }
}

/// Outcome of a batch of random closed loops.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StressSummary {
    pub scenarios: usize,
    pub steps: usize,
    pub qp_solves: usize,
    /// Steps that fell back to the shifted previous plan.
    pub fallbacks: usize,
    /// Scenarios with at least one fallback.
    pub fallback_scenarios: usize,
    /// Steps whose plan used a positive slack (soft bound active).
    pub slack_steps: usize,
    /// Non-finite numbers found in any output row (must be 0).
    pub non_finite: usize,
    /// Steps without any solver status (must be 0).
    pub missing_status: usize,
    /// Closed loops that returned an error (must be 0).
    pub errors: usize,
    pub solve_us_max: f64,
}

/// Run `n` random closed loops of stream `seed`.
pub fn run_stress(n: usize, seed: u64, base: &MpcConfig) -> Result<StressSummary, MpcError> {
    base.validate()?;
    let mut out = StressSummary::default();
    for i in 0..n {
        let sc = random_scenario(seed, i as u64, base);
        // the limits change per scenario, so each gets its own controller
        let mut m = Mpc::new(&sc.config)?;
        out.scenarios += 1;
        let mut reference = TableReference(sc.reference.clone());
        match closed_loop(&mut m, sc.x0, sc.u0, sc.n_steps, &mut reference) {
            Ok((rows, stats)) => {
                out.steps += stats.steps;
                out.qp_solves += stats.qp_solves;
                out.fallbacks += stats.fallbacks;
                out.fallback_scenarios += usize::from(stats.fallbacks > 0);
                out.slack_steps += stats.slack_steps;
                out.solve_us_max = out.solve_us_max.max(stats.solve_us_max);
                out.missing_status += stats
                    .per_step
                    .iter()
                    .filter(|s| s.qps.is_empty() && !s.fallback)
                    .count();
                out.missing_status += sc.n_steps.saturating_sub(stats.per_step.len());
                for r in &rows {
                    let vals = [r.t, r.x, r.y, r.v, r.yaw];
                    out.non_finite += vals.iter().filter(|x| !x.is_finite()).count();
                    out.non_finite += [r.a, r.delta]
                        .iter()
                        .flatten()
                        .filter(|x| !x.is_finite())
                        .count();
                }
            }
            Err(_) => out.errors += 1,
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scenarios_are_deterministic_and_in_range() {
        let base = MpcConfig::default();
        let a = random_scenario(7, 3, &base);
        let b = random_scenario(7, 3, &base);
        assert_eq!(a, b);
        let c = random_scenario(7, 4, &base);
        assert_ne!(a, c);
        for i in 0..200 {
            let s = random_scenario(11, i, &base);
            s.config.validate().unwrap();
            assert!((0.0..=45.0).contains(&s.x0[2]));
            assert!(s.x0[1].abs() <= 3.75);
            assert_eq!(s.reference.len(), s.n_steps + s.config.horizon + 1);
            assert!(s.reference.iter().flatten().all(|x| x.is_finite()));
        }
    }

    #[test]
    fn quintic_endpoints() {
        assert_eq!(quintic(0.0, 10.0, 100.0, 3.5), (0.0, 0.0));
        let (y, dy) = quintic(110.0, 10.0, 100.0, 3.5);
        assert!((y - 3.5).abs() < 1e-12 && dy == 0.0);
        let (y, dy) = quintic(60.0, 10.0, 100.0, 3.5);
        assert!((y - 1.75).abs() < 1e-12);
        assert!((dy - 3.5 * 1.875 / 100.0).abs() < 1e-12);
    }
}
