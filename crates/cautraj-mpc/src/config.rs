//! Serde configuration of the MPC: horizon, weights τ1…τ6, limits (Table 4), iteration and
//! solver settings. Defaults: Table 4's horizon and limits, weights by Bryson's rule
//! ([`Weights`]).

use serde::{Deserialize, Serialize};

use crate::error::MpcError;

/// Cost weights of eq. 35. `q` = (τ1, τ2, τ3, τ4) on the state errors of stages
/// 1..T−1 (eqs. 29–32), `qf` the same on the terminal stage, `r` on the inputs,
/// `rd` = (τ5, τ6) on input rates (eqs. 33–34), `slack` on ‖ε‖².
///
/// The paper gives no values. The defaults follow Bryson's rule, each weight `1 / m²` for
/// the largest acceptable magnitude `m` of its term: tracking errors of 0.5 m along and
/// 0.1 m across the road, 0.32 m/s and 0.01 rad; inputs of 2 m/s² and 0.05 rad; changes per
/// 0.2 s step of 0.2 m/s² (a jerk of 1 m/s³) and 0.001 rad (at 25 m/s with a 2.7 m
/// wheelbase a lateral jerk of about 1.2 m/s³, the order of a human lane change). Small
/// input-rate weights let the QP steer hard in the first step and zig-zag around the
/// reference: [`Weights::paper_like`] keeps those for comparison.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Weights {
    pub q: [f64; 4],
    pub qf: [f64; 4],
    pub r: [f64; 2],
    pub rd: [f64; 2],
    pub slack: f64,
}

impl Default for Weights {
    fn default() -> Self {
        Self {
            q: [4.0, 100.0, 10.0, 1e4],
            qf: [4.0, 100.0, 10.0, 1e4],
            r: [0.25, 400.0],
            rd: [25.0, 1e6],
            slack: 1000.0,
        }
    }
}

impl Weights {
    /// Unit-order tracking weights with small input and input-rate weights (the weights of
    /// the MPC benchmark scenario): an under-damped tracker like the baseline of the paper's
    /// figures.
    pub fn paper_like() -> Self {
        Self {
            q: [1.0, 1.0, 0.5, 0.5],
            qf: [1.0, 1.0, 0.5, 0.5],
            r: [0.01, 0.01],
            rd: [0.01, 1.0],
            slack: 1000.0,
        }
    }
}

/// Bounds, eqs. 37–40 plus the steering-rate limit of Table 4.
/// Steering, steering rate and acceleration are hard; speed and yaw are soft (slacks).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Limits {
    /// |δ| ≤ max_steer (rad). Table 4: π/4.
    pub max_steer: f64,
    /// |δ_{k+1} − δ_k| ≤ max_steer_rate Δt (rad/s). Table 4: π/6.
    pub max_steer_rate: f64,
    /// a ≤ max_accel (m/s²). Table 4: 6.
    pub max_accel: f64,
    /// a ≥ −max_decel (m/s²). Not in the paper; 6.
    pub max_decel: f64,
    /// v ≥ min_speed − ε (m/s). Table 4: reverse speed 0.
    pub min_speed: f64,
    /// v ≤ max_speed + ε (m/s). Not in the paper; 70 (252 km/h), above the speeds of
    /// highway drivers where the speed is not limited. At 40 m/s, the former default, the
    /// soft bound slowed every faster human: 5 of the reproduction's 1093 cases, starting at
    /// 40–45 m/s, deviated 2.7–6.6 m on average instead of 0.03–0.17 m.
    pub max_speed: f64,
    /// |φ| ≤ max_yaw + ε (rad). Not in the paper; π/4.
    pub max_yaw: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_steer: std::f64::consts::FRAC_PI_4,
            max_steer_rate: std::f64::consts::FRAC_PI_6,
            max_accel: 6.0,
            max_decel: 6.0,
            min_speed: 0.0,
            max_speed: 70.0,
            max_yaw: std::f64::consts::FRAC_PI_4,
        }
    }
}

/// Iterated linearisation: at most `max_iter` QPs per step, stop when Σ|u − ū| ≤ `du_th`.
/// `prox_weight` (per input) adds Σ_t (u_t − ū_t)ᵀ diag(w) (u_t − ū_t) to every QP; 0 = off.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Iteration {
    pub max_iter: usize,
    pub du_th: f64,
    pub prox_weight: [f64; 2],
}

impl Default for Iteration {
    fn default() -> Self {
        Self {
            max_iter: 3,
            du_th: 0.1,
            prox_weight: [0.0, 0.0],
        }
    }
}

/// How the QP is posed to clarabel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Formulation {
    /// Variables [x_1..x_T, u_0..u_{T−1}, ε_1..ε_T], dynamics as equality constraints.
    Sparse,
    /// States eliminated (x = G u + h); variables [u, ε]; dense but small.
    Condensed,
}

/// Settings passed to clarabel (presolve is always off so data updates are allowed, and
/// `verbose` is always off).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SolverConfig {
    pub formulation: Formulation,
    /// Keep the `ε ≥ 0` rows. They are redundant at the optimum (a negative ε only
    /// tightens the bounds and costs more), so dropping them shrinks the problem.
    pub slack_nonneg_rows: bool,
    /// Drop the steering-bound and soft-speed rows for a solve when the rate and
    /// acceleration limits provably imply them (exact; a separate reusable solver per
    /// row set).
    pub screen_rows: bool,
    /// Try the minimiser of the cost alone first (condensed formulation only): when it
    /// satisfies every inequality row, no constraint is active and it is the QP's optimum
    /// (exact, the problem being convex), so clarabel is not called. Otherwise, or when
    /// the Hessian is not positive definite, clarabel solves the QP as usual.
    pub unconstrained_first: bool,
    pub equilibrate: bool,
    pub iterative_refinement: bool,
    /// Absolute/relative gap and feasibility tolerance.
    pub tol: f64,
    pub max_iter: u32,
    /// Interior-point step fraction to the boundary (clarabel default 0.99).
    pub max_step_fraction: f64,
}

impl Default for SolverConfig {
    fn default() -> Self {
        Self {
            formulation: Formulation::Condensed,
            slack_nonneg_rows: false,
            screen_rows: true,
            unconstrained_first: true,
            equilibrate: false,
            iterative_refinement: false,
            tol: 1e-8,
            max_iter: 100,
            max_step_fraction: 0.99,
        }
    }
}

/// Full MPC configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MpcConfig {
    /// Prediction horizon T (Table 4: 5).
    pub horizon: usize,
    /// Step length Δt (Table 4: 0.2 s).
    pub dt: f64,
    /// Wheelbase L (m).
    pub wheelbase: f64,
    pub weights: Weights,
    pub limits: Limits,
    pub iteration: Iteration,
    pub solver: SolverConfig,
}

impl Default for MpcConfig {
    fn default() -> Self {
        Self {
            horizon: 5,
            dt: 0.2,
            wheelbase: 2.7,
            weights: Weights::default(),
            limits: Limits::default(),
            iteration: Iteration::default(),
            solver: SolverConfig::default(),
        }
    }
}

fn finite_nonneg(name: &str, v: f64) -> Result<(), MpcError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(MpcError::Config(format!(
            "{name} must be finite and ≥ 0, got {v}"
        )))
    }
}

impl MpcConfig {
    /// Check every number; a config that passes cannot make the QP ill-posed.
    pub fn validate(&self) -> Result<(), MpcError> {
        if self.horizon == 0 || self.horizon > 100 {
            return Err(MpcError::Config(format!(
                "horizon must be in 1..=100, got {}",
                self.horizon
            )));
        }
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(MpcError::Config(format!("dt must be > 0, got {}", self.dt)));
        }
        if !(self.wheelbase.is_finite() && self.wheelbase > 0.1) {
            return Err(MpcError::Config(format!(
                "wheelbase must be > 0.1 m, got {}",
                self.wheelbase
            )));
        }
        let w = &self.weights;
        for (i, v) in w.q.iter().chain(&w.qf).enumerate() {
            finite_nonneg(&format!("weights.q/qf[{i}]"), *v)?;
        }
        for (i, v) in w.r.iter().chain(&w.rd).enumerate() {
            finite_nonneg(&format!("weights.r/rd[{i}]"), *v)?;
        }
        if !(w.slack.is_finite() && w.slack > 0.0) {
            return Err(MpcError::Config(format!(
                "weights.slack must be > 0, got {}",
                w.slack
            )));
        }
        let l = &self.limits;
        finite_nonneg("limits.max_steer", l.max_steer)?;
        finite_nonneg("limits.max_steer_rate", l.max_steer_rate)?;
        finite_nonneg("limits.max_accel", l.max_accel)?;
        finite_nonneg("limits.max_decel", l.max_decel)?;
        finite_nonneg("limits.max_yaw", l.max_yaw)?;
        if l.max_steer >= std::f64::consts::FRAC_PI_2 {
            return Err(MpcError::Config("limits.max_steer must be < π/2".into()));
        }
        if !(l.min_speed.is_finite() && l.max_speed.is_finite() && l.min_speed <= l.max_speed) {
            return Err(MpcError::Config(format!(
                "need finite min_speed ≤ max_speed, got {} and {}",
                l.min_speed, l.max_speed
            )));
        }
        let it = &self.iteration;
        if it.max_iter == 0 || it.max_iter > 20 {
            return Err(MpcError::Config(format!(
                "iteration.max_iter must be in 1..=20, got {}",
                it.max_iter
            )));
        }
        finite_nonneg("iteration.du_th", it.du_th)?;
        finite_nonneg("iteration.prox_weight[0]", it.prox_weight[0])?;
        finite_nonneg("iteration.prox_weight[1]", it.prox_weight[1])?;
        let s = &self.solver;
        if !(s.tol.is_finite() && s.tol > 0.0 && s.tol < 1.0) {
            return Err(MpcError::Config(format!(
                "solver.tol must be in (0, 1), got {}",
                s.tol
            )));
        }
        if !(s.max_step_fraction > 0.0 && s.max_step_fraction < 1.0) {
            return Err(MpcError::Config(format!(
                "solver.max_step_fraction must be in (0, 1), got {}",
                s.max_step_fraction
            )));
        }
        if s.max_iter == 0 {
            return Err(MpcError::Config("solver.max_iter must be ≥ 1".into()));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_roundtrip() {
        let c = MpcConfig::default();
        c.validate().unwrap();
        let s = serde_json::to_string(&c).unwrap();
        let back: MpcConfig = serde_json::from_str(&s).unwrap();
        assert_eq!(c, back);
        // partial JSON fills in defaults
        let p: MpcConfig =
            serde_json::from_str(r#"{"horizon": 8, "weights": {"slack": 10}}"#).unwrap();
        assert_eq!(p.horizon, 8);
        assert_eq!(p.weights.slack, 10.0);
        assert_eq!(p.weights.q, Weights::default().q);
    }

    #[test]
    #[allow(clippy::field_reassign_with_default)]
    fn bad_values_are_rejected() {
        let mut c = MpcConfig::default();
        c.dt = f64::NAN;
        assert!(c.validate().is_err());
        let mut c = MpcConfig::default();
        c.limits.min_speed = c.limits.max_speed + 10.0;
        assert!(c.validate().is_err());
        let mut c = MpcConfig::default();
        c.weights.r[1] = -1.0;
        assert!(c.validate().is_err());
        let mut c = MpcConfig::default();
        c.horizon = 0;
        assert!(c.validate().is_err());
    }
}
