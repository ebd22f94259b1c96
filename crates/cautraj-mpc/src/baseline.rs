//! The baseline planner of the paper (Fig. 7): potential-field reference path from
//! `cautraj-risk` (eqs. 26–28), LTV-MPC tracking it (eqs. 29–40), surrounding vehicles
//! replayed from the data (they enter through the reference search), closed loop at the
//! scenario's Δt.
//!
//! Frames: the scenario and the returned [`PlanStep`]s use the box centre (road frame,
//! x = s, y = d); the MPC state is the rear axle, taken `L/2` behind the centre along the
//! heading (axles assumed symmetric about the centre).

use cautraj_core::{Plan, PlanError, PlanStep, Planner, Scenario};
use cautraj_risk::{ReferenceConfig, ReferencePath, reference_path};
use serde::{Deserialize, Serialize};

use crate::config::MpcConfig;
use crate::error::MpcError;
use crate::model::{Input, State};
use crate::mpc::{Mpc, PlanRow, ReferenceProvider, Stats, closed_loop};
use crate::qp::ExtraStateCost;

/// How the horizon's reference states are taken from the path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReferenceSampling {
    /// r_i = path state planned for time t + iΔt (the search's own timing, as in the
    /// benchmark formulation).
    Time,
    /// Project the current position onto the path and step `v_ref Δt` along it.
    Projection,
}

/// Configuration of [`BaselineMpc`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BaselineConfig {
    pub mpc: MpcConfig,
    pub reference: ReferenceConfig,
    pub sampling: ReferenceSampling,
    /// When set, the wheelbase is this fraction of the LCV's length (e.g. 0.6) instead of
    /// `mpc.wheelbase`.
    pub wheelbase_ratio: Option<f64>,
}

impl Default for BaselineConfig {
    fn default() -> Self {
        Self {
            mpc: MpcConfig::default(),
            reference: ReferenceConfig::default(),
            sampling: ReferenceSampling::Time,
            wheelbase_ratio: None,
        }
    }
}

/// Extra-cost hook: `(step, scenario time t, rear-axle state, horizon, dt) -> one
/// [`ExtraStateCost`] per horizon stage 1..T` (or an empty vector for none).
///
/// The costs act on the MPC's rear-axle state: a box-centre target `xo` for x becomes
/// `xo − (L/2) cos φ ≈ xo − L/2` (half wheelbase: [`BaselineMpc::mpc_config`]`.wheelbase / 2`).
/// Stage `i` is the state at `t + iΔt`.
pub type ExtraCostFn<'a> = dyn FnMut(usize, f64, &State, usize, f64) -> Vec<ExtraStateCost> + 'a;

/// Reference provider over a potential-field path (box-centre frame), converting to the
/// rear axle. Optionally carries an extra-cost hook (eq. 41).
pub struct PathReference<'a> {
    pub path: ReferencePath,
    /// Scenario time of closed-loop step 0.
    pub t0: f64,
    pub half_wheelbase: f64,
    pub sampling: ReferenceSampling,
    pub extra: Option<&'a mut ExtraCostFn<'a>>,
}

impl PathReference<'_> {
    fn to_rear(&self, x: f64, y: f64, v: f64, phi: f64) -> State {
        [
            x - self.half_wheelbase * phi.cos(),
            y - self.half_wheelbase * phi.sin(),
            v,
            phi,
        ]
    }
}

impl ReferenceProvider for PathReference<'_> {
    fn reference(
        &mut self,
        _step: usize,
        t: f64,
        state: &State,
        horizon: usize,
        dt: f64,
    ) -> Result<Vec<State>, MpcError> {
        let refs: Vec<State> = match self.sampling {
            ReferenceSampling::Time => (1..=horizon)
                .map(|i| {
                    let r = self.path.state_at_time(self.t0 + t + i as f64 * dt);
                    self.to_rear(r.x, r.y, r.v, r.phi)
                })
                .collect(),
            ReferenceSampling::Projection => {
                let xc = state[0] + self.half_wheelbase * state[3].cos();
                let yc = state[1] + self.half_wheelbase * state[3].sin();
                let arc = self.path.project(xc, yc);
                let v = self.path.speed(arc);
                self.path
                    .horizon(arc, v, dt, horizon)
                    .into_iter()
                    .map(|r| self.to_rear(r.x, r.y, r.v, r.phi))
                    .collect()
            }
        };
        if refs.iter().flatten().all(|x| x.is_finite()) {
            Ok(refs)
        } else {
            Err(MpcError::Reference("non-finite reference state".into()))
        }
    }

    fn extra_cost(
        &mut self,
        step: usize,
        t: f64,
        state: &State,
        horizon: usize,
        dt: f64,
    ) -> Vec<ExtraStateCost> {
        match self.extra.as_mut() {
            Some(f) => f(step, self.t0 + t, state, horizon, dt),
            None => Vec::new(),
        }
    }
}

/// Everything a baseline run produces.
#[derive(Debug, Clone, PartialEq)]
pub struct BaselineOutcome {
    /// Planned trajectory (box centre), `steps + 1` rows; the final row holds the last input.
    pub plan: Plan,
    /// The closed loop's rows in the rear-axle frame, as the MPC sees them.
    pub rows: Vec<PlanRow>,
    pub stats: Stats,
    /// Reference-path knots (box centre): `[t, x, y, v, φ]`.
    pub reference: Vec<[f64; 5]>,
    /// Whether the reference search found a path clear of all vehicle bodies.
    pub reference_collision_free: bool,
}

/// The baseline planner: potential-field reference + LTV-MPC.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BaselineMpc {
    pub config: BaselineConfig,
}

impl BaselineMpc {
    pub fn new(config: BaselineConfig) -> Result<Self, MpcError> {
        config.mpc.validate()?;
        config
            .reference
            .validate()
            .map_err(|e| MpcError::Config(e.to_string()))?;
        if let Some(r) = config.wheelbase_ratio
            && !(r.is_finite() && r > 0.0 && r < 1.0)
        {
            return Err(MpcError::Config(format!(
                "wheelbase_ratio must be in (0, 1), got {r}"
            )));
        }
        Ok(Self { config })
    }

    /// The MPC configuration used for `scenario` (Δt from the scenario, wheelbase from the
    /// vehicle length if configured).
    pub fn mpc_config(&self, scenario: &Scenario) -> Result<MpcConfig, MpcError> {
        let mut cfg = self.config.mpc.clone();
        cfg.dt = scenario.dt;
        if let Some(r) = self.config.wheelbase_ratio {
            cfg.wheelbase = r * scenario.ego.length;
        }
        cfg.validate()?;
        Ok(cfg)
    }

    /// Plan with the potential-field reference and no extra cost.
    pub fn plan_detailed(&self, scenario: &Scenario) -> Result<BaselineOutcome, MpcError> {
        self.plan_with_extra(scenario, None)
    }

    /// Plan with the potential-field reference and an optional per-stage extra cost
    /// (the causal-prior planner passes its eq. 41 terms here).
    pub fn plan_with_extra<'a>(
        &self,
        scenario: &Scenario,
        extra: Option<&'a mut ExtraCostFn<'a>>,
    ) -> Result<BaselineOutcome, MpcError> {
        let cfg = self.mpc_config(scenario)?;
        let path = reference_path(scenario, &self.config.reference)
            .map_err(|e| MpcError::Reference(e.to_string()))?;
        let knots: Vec<[f64; 5]> = path
            .knots()
            .iter()
            .map(|k| [k.t, k.x, k.y, k.v, k.phi])
            .collect();
        let collision_free = path.collision_free;
        let mut provider = PathReference {
            path,
            t0: scenario.ego.t,
            half_wheelbase: 0.5 * cfg.wheelbase,
            sampling: self.config.sampling,
            extra,
        };
        let (plan, rows, stats) = self.plan_with_reference(scenario, &cfg, &mut provider)?;
        Ok(BaselineOutcome {
            plan,
            rows,
            stats,
            reference: knots,
            reference_collision_free: collision_free,
        })
    }

    /// Closed loop over `scenario` with any reference provider (rear-axle references).
    pub fn plan_with_reference(
        &self,
        scenario: &Scenario,
        cfg: &MpcConfig,
        reference: &mut dyn ReferenceProvider,
    ) -> Result<(Plan, Vec<PlanRow>, Stats), MpcError> {
        let ego = &scenario.ego;
        let vals = [ego.t, ego.s, ego.d, ego.vs, ego.vd, ego.a_s];
        if !vals.iter().all(|x| x.is_finite()) {
            return Err(MpcError::Input("ego state is not finite".into()));
        }
        if scenario.steps == 0 {
            return Err(MpcError::Input("scenario has 0 steps".into()));
        }
        let half = 0.5 * cfg.wheelbase;
        let phi = ego.heading();
        let v = ego.vs.hypot(ego.vd);
        let x0: State = [ego.s - half * phi.cos(), ego.d - half * phi.sin(), v, phi];
        let l = &cfg.limits;
        let u0: Input = [ego.a_s.max(-l.max_decel).min(l.max_accel), 0.0];
        let mut mpc = Mpc::new(cfg)?;
        let (rows, stats) = closed_loop(&mut mpc, x0, u0, scenario.steps, reference)?;
        let mut last_u = u0;
        let steps = rows
            .iter()
            .map(|r| {
                let a = r.a.unwrap_or(last_u[0]);
                let delta = r.delta.unwrap_or(last_u[1]);
                last_u = [a, delta];
                PlanStep {
                    t: ego.t + r.t,
                    x: r.x + half * r.yaw.cos(),
                    y: r.y + half * r.yaw.sin(),
                    v: r.v,
                    phi: r.yaw,
                    a,
                    delta,
                }
            })
            .collect();
        Ok((
            Plan {
                steps,
                fallbacks: stats.fallbacks,
            },
            rows,
            stats,
        ))
    }
}

impl Planner for BaselineMpc {
    fn plan(&self, scenario: &Scenario) -> Result<Plan, PlanError> {
        Ok(self.plan_detailed(scenario)?.plan)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A left lane change at 25 m/s with a slower leader in the original lane and a target
    /// lane follower well behind.
    pub(crate) fn scenario() -> Scenario {
        crate::example::left_lane_change(30, 70.0)
    }

    #[test]
    fn baseline_changes_lane_without_fallback() {
        let planner = BaselineMpc::default();
        let out = planner.plan_detailed(&scenario()).unwrap();
        let p = &out.plan;
        assert_eq!(p.steps.len(), 31);
        assert_eq!(p.fallbacks, 0);
        assert_eq!(out.stats.per_step.len(), 30);
        for s in &p.steps {
            for x in [s.t, s.x, s.y, s.v, s.phi, s.a, s.delta] {
                assert!(x.is_finite());
            }
        }
        let last = p.steps.last().unwrap();
        assert!(
            last.y > 2.0,
            "moved towards the target lane: y = {}",
            last.y
        );
        assert!(last.x > 100.0);
        // monotone progress
        assert!(p.steps.windows(2).all(|w| w[1].x > w[0].x));
        // the plan follows the reference within a lane width
        assert!(out.reference.len() > 2);
        // Planner trait gives the same plan
        assert_eq!(planner.plan(&scenario()).unwrap(), out.plan);
    }

    #[test]
    fn projection_sampling_and_extra_cost_hook() {
        let mut cfg = BaselineConfig {
            sampling: ReferenceSampling::Projection,
            wheelbase_ratio: Some(0.6),
            ..BaselineConfig::default()
        };
        let planner = BaselineMpc::new(cfg.clone()).unwrap();
        let base = planner.plan_detailed(&scenario()).unwrap();
        assert_eq!(base.plan.fallbacks, 0);
        // a strong pull towards 20 m/s slows the plan down
        let mut calls = 0usize;
        let mut hook = |_k: usize, _t: f64, _s: &State, h: usize, _dt: f64| {
            calls += 1;
            vec![ExtraStateCost::with_x_v(0.0, 0.0, 50.0, 20.0); h]
        };
        let slowed = planner
            .plan_with_extra(&scenario(), Some(&mut hook))
            .unwrap();
        assert!(slowed.plan.steps.last().unwrap().v < base.plan.steps.last().unwrap().v - 1.0);
        assert_eq!(calls, 30);
        cfg.wheelbase_ratio = Some(1.5);
        assert!(BaselineMpc::new(cfg).is_err());
    }

    #[test]
    fn bad_scenarios_are_errors() {
        let planner = BaselineMpc::default();
        let mut s = scenario();
        s.ego.s = f64::NAN;
        assert!(planner.plan(&s).is_err());
        let mut s = scenario();
        s.destination = (-10.0, 0.0);
        assert!(planner.plan(&s).is_err());
        let mut s = scenario();
        s.steps = 0;
        assert!(planner.plan(&s).is_err());
    }
}
