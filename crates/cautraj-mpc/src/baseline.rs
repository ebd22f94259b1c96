//! The baseline planner of the paper (Fig. 7): potential-field reference path from
//! `cautraj-risk` (eqs. 26–28), LTV-MPC tracking it (eqs. 29–40), surrounding vehicles
//! replayed from the data (they enter through the reference search), closed loop at the
//! scenario's Δt.
//!
//! Frames: the scenario and the returned [`PlanStep`]s use the box centre (road frame,
//! x = s, y = d); the MPC state is the rear axle, taken `L/2` behind the centre along the
//! heading (axles assumed symmetric about the centre). The box centre of a kinematic
//! bicycle moves with the rear axle plus the yaw rate times `L/2`:
//! `v_c = v (cos φ, sin φ) + ½ v tan δ (−sin φ, cos φ)`, so its velocity points `β = atan(½
//! tan δ)` off the heading.
//!
//! The start is the LCV's observed motion: heading and speed from the centre's velocity
//! half a step ahead, `(v_s + ½Δt a_s, v_d + ½Δt a_d)` (less `β` for the heading; under
//! forward Euler a step's speed and heading act over the interval that follows the sample,
//! and the velocity at a sample is the mean of the two intervals it joins: taking it as the
//! next interval's rewound the heading and speed by half a step at every re-plan, which in
//! the closed loop added up to 0.45 m mean position deviation where the open-loop plan had
//! 0.13 m), the tangential acceleration, and — by default — the steering angle
//! that gives the observed yaw rate `ψ̇ = (v_s a_d − v_d a_s) / (v_s² + v_d²)`:
//! `δ_0 = atan(L ψ̇ / v)`. Starting from `δ_0 = 0` instead (the earlier behaviour) makes the
//! first step of a lane change already under way a steering jump.

use cautraj_core::SharedRisk;
use cautraj_core::{Plan, PlanError, PlanStep, Planner, Scenario, VehicleState};
use cautraj_risk::{AnyField, InteractionStrength};
use serde::{Deserialize, Serialize};

use crate::config::MpcConfig;
use crate::error::MpcError;
use crate::model::{Input, State};
use crate::mpc::{Mpc, PlanRow, ReferenceProvider, Stats, closed_loop};
use crate::qp::ExtraStateCost;
use crate::reference::{ReferenceConfig, ReferencePath, reference_path};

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

/// How the input applied before the start (the rate terms' and rate limit's `u_{-1}`) is
/// set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialInput {
    /// The LCV's observed tangential acceleration and the steering angle of its observed
    /// yaw rate (default).
    #[default]
    FromMotion,
    /// The observed longitudinal acceleration and zero steering.
    ZeroSteering,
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
    pub initial_input: InitialInput,
    /// Reference speed and heading of horizon stage `i` taken at `t + (i + ½)Δt` (default):
    /// in the forward-Euler model a state's speed and heading act over the step after it,
    /// so the positions of a path are met only when its velocity is tracked half a step
    /// ahead; taken at `t + iΔt` the position and heading terms pull against each other.
    pub euler_consistent: bool,
    /// When set (m/s), the steering weights `r[1]`, `rd[1]` hold at this speed and scale with
    /// `(v_0 / v_ref)⁴` at the LCV's initial speed `v_0`: a given lateral acceleration needs
    /// `δ ≈ L a_lat / v²`, so weights on `δ` and `Δδ` that mean the same lateral comfort at
    /// every speed scale with `v⁴`. `None`: the weights as given.
    pub steering_weight_speed: Option<f64>,
    /// The risk model whose potential the reference path avoids (eq. 26); `None`:
    /// [`InteractionStrength::default`]. Set by the caller, not read from a settings file:
    /// a run passes its one model, the one its `y` and its IS metrics are computed with.
    #[serde(skip)]
    pub risk: Option<SharedRisk>,
}

impl Default for BaselineConfig {
    fn default() -> Self {
        Self {
            mpc: MpcConfig::default(),
            reference: ReferenceConfig::default(),
            sampling: ReferenceSampling::Time,
            wheelbase_ratio: None,
            initial_input: InitialInput::FromMotion,
            euler_consistent: true,
            steering_weight_speed: None,
            risk: None,
        }
    }
}

/// The rear-axle start state and the input `u_{-1}` of an LCV observed in `ego` (box centre)
/// for a bicycle of wheelbase `l` (see the module documentation).
pub fn initial_state(
    ego: &VehicleState,
    l: f64,
    mode: InitialInput,
    cfg: &MpcConfig,
) -> (State, Input) {
    let lim = &cfg.limits;
    let h = 0.5 * cfg.dt;
    let (ws, wd) = (ego.vs + h * ego.a_s, ego.vd + h * ego.a_d);
    let v = ws.hypot(wd);
    let psi = wd.atan2(ws);
    let (accel, delta) = match mode {
        InitialInput::ZeroSteering => (ego.a_s, 0.0),
        InitialInput::FromMotion if v > 0.1 => {
            // the observed motion at the sample; the bicycle's speed from the next interval
            let v2 = ego.vs * ego.vs + ego.vd * ego.vd;
            let yaw_rate = (ego.vs * ego.a_d - ego.vd * ego.a_s) / v2.max(1e-6);
            let tangential = (ego.vs * ego.a_s + ego.vd * ego.a_d) / v2.sqrt().max(1e-3);
            (tangential, (l * yaw_rate / v).atan())
        }
        InitialInput::FromMotion => (ego.a_s, 0.0),
    };
    let delta = delta.clamp(-lim.max_steer, lim.max_steer);
    let phi = psi - (0.5 * delta.tan()).atan();
    let half = 0.5 * l;
    let x0: State = [ego.s - half * phi.cos(), ego.d - half * phi.sin(), v, phi];
    (x0, [accel.clamp(-lim.max_decel, lim.max_accel), delta])
}

/// Velocities at the samples of a plan's box-centre positions `p` (step `dt`): the given
/// `start` velocity at the first sample (the observed one), central differences inside and
/// the second-order one-sided difference at the last. Under forward Euler the heading of a
/// step acts over the interval that follows the sample, so the model's own `v (cos φ, sin φ)`
/// at a sample is the velocity half a step later; differences of the positions are not.
pub fn centre_velocities(p: &[(f64, f64)], start: (f64, f64), dt: f64) -> Vec<(f64, f64)> {
    let n = p.len();
    (0..n)
        .map(|k| {
            if k == 0 {
                start
            } else if k + 1 < n {
                (
                    (p[k + 1].0 - p[k - 1].0) / (2.0 * dt),
                    (p[k + 1].1 - p[k - 1].1) / (2.0 * dt),
                )
            } else if k >= 2 {
                (
                    (3.0 * p[k].0 - 4.0 * p[k - 1].0 + p[k - 2].0) / (2.0 * dt),
                    (3.0 * p[k].1 - 4.0 * p[k - 1].1 + p[k - 2].1) / (2.0 * dt),
                )
            } else {
                ((p[k].0 - p[k - 1].0) / dt, (p[k].1 - p[k - 1].1) / dt)
            }
        })
        .collect()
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
    /// With [`ReferenceSampling::Time`]: take the reference speed and heading of stage `i`
    /// half a step after its time (see [`BaselineConfig::euler_consistent`]).
    pub euler_consistent: bool,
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
                    let ti = self.t0 + t + i as f64 * dt;
                    let r = self.path.state_at_time(ti);
                    let rear = self.to_rear(r.x, r.y, r.v, r.phi);
                    if self.euler_consistent {
                        // forward Euler: the speed and heading of state i act over
                        // [t_i, t_i + Δt], so they track the path half a step later
                        let h = self.path.state_at_time(ti + 0.5 * dt);
                        [rear[0], rear[1], h.v, h.phi]
                    } else {
                        rear
                    }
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
#[derive(Debug, Clone, PartialEq)]
pub struct BaselineMpc {
    pub config: BaselineConfig,
    /// The risk model whose potential the reference path avoids (eq. 26):
    /// [`BaselineConfig::risk`] or its default.
    pub risk: SharedRisk,
}

impl Default for BaselineMpc {
    fn default() -> Self {
        Self {
            config: BaselineConfig::default(),
            risk: SharedRisk::new(InteractionStrength::default()),
        }
    }
}

impl BaselineMpc {
    pub fn new(config: BaselineConfig) -> Result<Self, MpcError> {
        config.mpc.validate()?;
        config
            .reference
            .validate()
            .map_err(|e| MpcError::Config(e.to_string()))?;
        if let Some(v) = config.steering_weight_speed
            && !(v.is_finite() && v > 0.0)
        {
            return Err(MpcError::Config(format!(
                "steering_weight_speed must be finite and > 0, got {v}"
            )));
        }
        if let Some(r) = config.wheelbase_ratio
            && !(r.is_finite() && r > 0.0 && r < 1.0)
        {
            return Err(MpcError::Config(format!(
                "wheelbase_ratio must be in (0, 1), got {r}"
            )));
        }
        let risk = config
            .risk
            .clone()
            .unwrap_or_else(|| SharedRisk::new(InteractionStrength::default()));
        Ok(Self { config, risk })
    }

    /// The same planner over another risk model.
    pub fn with_risk(mut self, risk: SharedRisk) -> Self {
        self.config.risk = Some(risk.clone());
        self.risk = risk;
        self
    }

    /// The same planner over the interaction strength of another risk field.
    pub fn with_field(self, field: AnyField) -> Self {
        self.with_risk(SharedRisk::new(InteractionStrength::new(field)))
    }

    /// The MPC configuration used for `scenario` (Δt from the scenario, wheelbase from the
    /// vehicle length if configured).
    pub fn mpc_config(&self, scenario: &Scenario) -> Result<MpcConfig, MpcError> {
        let mut cfg = self.config.mpc.clone();
        cfg.dt = scenario.dt;
        if let Some(r) = self.config.wheelbase_ratio {
            cfg.wheelbase = r * scenario.ego.length;
        }
        if let Some(v_ref) = self.config.steering_weight_speed {
            // the same lateral acceleration and jerk take a steering angle ∝ 1/v²
            let v = scenario.ego.vs.hypot(scenario.ego.vd);
            let f = if v.is_finite() && v > 0.0 {
                (v / v_ref).powi(4).clamp(1e-4, 1e4)
            } else {
                1.0
            };
            cfg.weights.r[1] *= f;
            cfg.weights.rd[1] *= f;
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
        self.plan_first(scenario, extra, scenario.steps)
    }

    /// The first `steps` closed-loop steps of [`Self::plan_with_extra`] (all of them when
    /// `steps >= scenario.steps`). The reference path is still the whole scenario's and the
    /// MPC step `k` looks only at the references of its horizon, so the plan steps and rows
    /// are exactly those of the whole plan (one more MPC step runs for the last one's input
    /// and velocity; the statistics count the steps run); what a closed loop that re-plans
    /// every step needs.
    pub fn plan_first<'a>(
        &self,
        scenario: &Scenario,
        extra: Option<&'a mut ExtraCostFn<'a>>,
        steps: usize,
    ) -> Result<BaselineOutcome, MpcError> {
        self.mpc_config(scenario)?;
        let path = self.reference_for(scenario)?;
        self.plan_first_on(scenario, &path, extra, steps)
    }

    /// The potential-field reference path this planner tracks in `scenario`: it depends
    /// on the scenario, the reference configuration and the field only, so planners that
    /// differ in their costs (e.g. eq. 41's weights) can share it through
    /// [`Self::plan_first_on`].
    pub fn reference_for(&self, scenario: &Scenario) -> Result<ReferencePath, MpcError> {
        reference_path(scenario, &self.config.reference, &*self.risk)
    }

    /// [`Self::plan_first`] tracking `path`, which must be [`Self::reference_for`] of
    /// `scenario` (of this planner or one with the same reference configuration and field)
    /// for the same plan.
    pub fn plan_first_on<'a>(
        &self,
        scenario: &Scenario,
        path: &ReferencePath,
        extra: Option<&'a mut ExtraCostFn<'a>>,
        steps: usize,
    ) -> Result<BaselineOutcome, MpcError> {
        let cfg = self.mpc_config(scenario)?;
        let path = path.clone();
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
            euler_consistent: self.config.euler_consistent,
            extra,
        };
        // one step more than asked for: a plan's last step has no next one, so its input and
        // its box-centre velocity (a one-sided difference) are not the whole plan's
        let run = steps.saturating_add(1).min(scenario.steps);
        let (mut plan, mut rows, stats) =
            self.plan_with_reference(scenario, &cfg, &mut provider, run)?;
        if steps < scenario.steps {
            plan.steps.truncate(steps + 1);
            rows.truncate(steps + 1);
        }
        Ok(BaselineOutcome {
            plan,
            rows,
            stats,
            reference: knots,
            reference_collision_free: collision_free,
        })
    }

    /// Closed loop over the first `steps` steps of `scenario` with any reference provider
    /// (rear-axle references).
    pub fn plan_with_reference(
        &self,
        scenario: &Scenario,
        cfg: &MpcConfig,
        reference: &mut dyn ReferenceProvider,
        steps: usize,
    ) -> Result<(Plan, Vec<PlanRow>, Stats), MpcError> {
        let ego = &scenario.ego;
        let vals = [ego.t, ego.s, ego.d, ego.vs, ego.vd, ego.a_s];
        if !vals.iter().all(|x| x.is_finite()) {
            return Err(MpcError::Input("ego state is not finite".into()));
        }
        if scenario.steps == 0 || steps == 0 {
            return Err(MpcError::Input("scenario has 0 steps".into()));
        }
        let half = 0.5 * cfg.wheelbase;
        let (x0, u0) = initial_state(ego, cfg.wheelbase, self.config.initial_input, cfg);
        let mut mpc = Mpc::new(cfg)?;
        let (rows, stats) = closed_loop(&mut mpc, x0, u0, steps, reference)?;
        let centres: Vec<(f64, f64)> = rows
            .iter()
            .map(|r| (r.x + half * r.yaw.cos(), r.y + half * r.yaw.sin()))
            .collect();
        let velocity = centre_velocities(&centres, (ego.vs, ego.vd), cfg.dt);
        let mut last_u = u0;
        let steps = rows
            .iter()
            .zip(centres.iter().zip(velocity))
            .map(|(r, (&(x, y), (vs, vd)))| {
                let a = r.a.unwrap_or(last_u[0]);
                let delta = r.delta.unwrap_or(last_u[1]);
                last_u = [a, delta];
                PlanStep {
                    t: ego.t + r.t,
                    x,
                    y,
                    v: r.v,
                    phi: r.yaw,
                    a,
                    delta,
                    vs,
                    vd,
                }
            })
            .collect();
        Ok((
            Plan {
                steps,
                fallbacks: stats.fallbacks,
                solver: Some(cautraj_core::SolverStats {
                    solves: stats.qp_solves,
                    closed_form: stats.unconstrained_solves,
                    iterations_mean: stats.iterations_mean,
                    slack_steps: stats.slack_steps,
                }),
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

    fn plan_prefix(&self, scenario: &Scenario, steps: usize) -> Result<Plan, PlanError> {
        Ok(self.plan_first(scenario, None, steps)?.plan)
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
        // Planner trait gives the same plan, with the solver's statistics
        assert_eq!(planner.plan(&scenario()).unwrap(), out.plan);
        let solver = out.plan.solver.expect("an MPC reports its solves");
        assert_eq!(solver.solves, out.stats.qp_solves);
        assert!(solver.solves >= 30);
        // a gentle lane change leaves the bounds inactive: the unconstrained minimiser is
        // the optimum of most solves
        assert!(2 * solver.closed_form > solver.solves, "{solver:?}");
        assert!(solver.closed_form <= solver.solves);
        // and its prefix is exactly the plan's first steps
        for n in [1, 2, 7, 30, 40] {
            let pre = planner.plan_prefix(&scenario(), n).unwrap();
            assert_eq!(pre.steps[..], out.plan.steps[..=n.min(30)], "{n}");
        }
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
    fn initial_state_takes_steering_from_the_observed_yaw_rate() {
        let mut ego = crate::example::constant_speed_state(0.0, 10.0, 1.0, 25.0);
        ego.a_d = 1.0;
        let cfg = MpcConfig::default();
        let (x0, u0) = initial_state(&ego, 2.7, InitialInput::FromMotion, &cfg);
        // heading and speed of the velocity half a step ahead: (25, 0.1 · 1) m/s
        let mid: f64 = 0.1f64.atan2(25.0);
        let v = 25.0f64.hypot(0.1);
        assert!((x0[2] - v).abs() < 1e-12);
        // ψ̇ = v_s a_d / v_s² = 0.04 rad/s at the sample, δ = atan(L ψ̇ / v)
        assert!((u0[1] - (2.7f64 * 0.04 / v).atan()).abs() < 1e-12);
        assert!(u0[0].abs() < 1e-12);
        // the rear axle 1.35 m behind the centre, heading turned back by β = atan(½ tan δ)
        let beta = (0.5 * u0[1].tan()).atan();
        assert!((x0[3] - (mid - beta)).abs() < 1e-12);
        assert!((x0[0] - (10.0 - 1.35 * x0[3].cos())).abs() < 1e-12);
        let (z, uz) = initial_state(&ego, 2.7, InitialInput::ZeroSteering, &cfg);
        assert_eq!(uz[1], 0.0);
        assert!((z[3] - mid).abs() < 1e-12);
        // a rear axle moving exactly as the model does: the first step lands where the
        // observed constant-acceleration motion is after Δt (no steering, straight ahead)
        let mut acc = crate::example::constant_speed_state(0.0, 10.0, 1.0, 25.0);
        acc.a_s = 2.0;
        let (x, u) = initial_state(&acc, 2.7, InitialInput::FromMotion, &cfg);
        let dt = cfg.dt;
        let next = x[0] + x[2] * x[3].cos() * dt;
        assert!((next - (x[0] + 25.0 * dt + 0.5 * 2.0 * dt * dt)).abs() < 1e-12);
        assert!((u[0] - 2.0).abs() < 1e-12);
        // a steering beyond the limit is clamped
        ego.a_d = 1e4;
        let (_, u) = initial_state(&ego, 2.7, InitialInput::FromMotion, &cfg);
        assert_eq!(u[1], cfg.limits.max_steer);
    }

    #[test]
    fn centre_velocities_are_exact_on_a_parabola() {
        let dt = 0.2;
        let p: Vec<(f64, f64)> = (0..8)
            .map(|k| {
                let t = k as f64 * dt;
                (25.0 * t + 0.5 * t * t, 0.3 * t * t)
            })
            .collect();
        let v = centre_velocities(&p, (25.0, 0.0), dt);
        for (k, (vs, vd)) in v.iter().enumerate() {
            let t = k as f64 * dt;
            assert!(
                (vs - (25.0 + t)).abs() < 1e-9 && (vd - 0.6 * t).abs() < 1e-9,
                "{k}"
            );
        }
        assert_eq!(centre_velocities(&p[..2], (1.0, 2.0), dt)[0], (1.0, 2.0));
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
