//! The causal-prior planner (paper eq. 41, docs/DESIGN.md section 8): the baseline planner of
//! `cautraj-mpc` plus `Σ_i α_i (x − xo_i)² + β_i (v − vo_i)²` on every horizon stage,
//! through the baseline's extra-cost hook (same QP structure: only diagonal and linear
//! terms change, same solver path).

use cautraj_core::{Plan, PlanError, Planner, Scenario, SvTrajectory, VehicleState};
use cautraj_mpc::reference::{ReferencePath, state_at};
use cautraj_mpc::{BaselineConfig, BaselineMpc, BaselineOutcome, ExtraStateCost, State};
use serde::{Deserialize, Serialize};

use crate::error::PriorError;
use crate::prior::SvWeights;

/// Where the position term of eq. 41 pulls the LCV.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetMode {
    /// `xo_i` = the SV's position shifted by its safe gap: behind FO and FT by
    /// `(l_i + l_LC)/2 + s0 + v_LC T_h`, ahead of BT by `(l_i + l_LC)/2 + s0 + v_BT T_h`
    /// (the follower's speed sets the time gap). Default.
    SafeGap,
    /// The literal reading of eq. 41: `xo_i` = the SV's own position (pulls the LCV onto
    /// the SV; kept for comparison).
    Literal,
    /// Keep the initial relative position: `xo_i(t) = x_LC(t0) + s_i(t) − s_i(t0)`, the
    /// LCV moving with SV i (an alternative reading, not in the paper).
    KeepGap,
}

/// Configuration of [`CausalMpc`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CausalMpcConfig {
    /// The underlying baseline planner (reference path, MPC weights and limits).
    pub baseline: BaselineConfig,
    pub target: TargetMode,
    /// Standstill gap `s0` of the safe gap (m); default 2 m.
    pub standstill_gap: f64,
    /// Time headway `T_h` of the safe gap (s); default 1.0 s (the LCV accepts shorter
    /// gaps during the manoeuvre than in steady car following).
    pub time_headway: f64,
}

impl Default for CausalMpcConfig {
    fn default() -> Self {
        Self {
            baseline: BaselineConfig::default(),
            target: TargetMode::SafeGap,
            standstill_gap: 2.0,
            time_headway: 1.0,
        }
    }
}

impl CausalMpcConfig {
    pub fn validate(&self) -> Result<(), PriorError> {
        if !(self.standstill_gap.is_finite() && self.standstill_gap >= 0.0) {
            return Err(PriorError::Config(format!(
                "standstill_gap must be finite and >= 0, got {}",
                self.standstill_gap
            )));
        }
        if !(self.time_headway.is_finite() && self.time_headway >= 0.0) {
            return Err(PriorError::Config(format!(
                "time_headway must be finite and >= 0, got {}",
                self.time_headway
            )));
        }
        Ok(())
    }
}

/// Index of an SV role label in the FO, FT, BT order of [`SvWeights`].
pub fn role_slot(role: &str) -> Option<usize> {
    match role.to_ascii_lowercase().as_str() {
        "fo" => Some(0),
        "ft" => Some(1),
        "bt" => Some(2),
        _ => None,
    }
}

/// Target position `xo_i` (box centre) of eq. 41 for the SV in `slot` (0 FO, 1 FT, 2 BT)
/// with state `sv`, for an LCV of length `ego_len` at speed `ego_v`.
///
/// [`TargetMode::KeepGap`] needs the initial positions; this function returns the SV
/// position for it (the shift is applied by [`CausalMpc::stage_costs`]).
pub fn target_position(
    mode: TargetMode,
    slot: usize,
    sv: &VehicleState,
    ego_len: f64,
    ego_v: f64,
    s0: f64,
    t_h: f64,
) -> f64 {
    match mode {
        TargetMode::Literal | TargetMode::KeepGap => sv.s,
        TargetMode::SafeGap => {
            let half = 0.5 * (sv.length.max(0.0) + ego_len.max(0.0));
            if slot == 2 {
                sv.s + half + s0 + sv.vs.max(0.0) * t_h
            } else {
                sv.s - half - s0 - ego_v.max(0.0) * t_h
            }
        }
    }
}

/// The causal-prior planner: [`BaselineMpc`] plus eq. 41 with the weights of one lane
/// change.
#[derive(Debug, Clone, PartialEq)]
pub struct CausalMpc {
    pub baseline: BaselineMpc,
    pub config: CausalMpcConfig,
    pub weights: SvWeights,
}

impl CausalMpc {
    pub fn new(config: CausalMpcConfig, weights: SvWeights) -> Result<Self, PriorError> {
        config.validate()?;
        let all = weights.alpha.iter().chain(&weights.beta);
        if !all.clone().all(|x| x.is_finite() && *x >= 0.0) {
            return Err(PriorError::Config(
                "eq. 41 weights must be finite and >= 0".into(),
            ));
        }
        Ok(Self {
            baseline: BaselineMpc::new(config.baseline.clone())?,
            config,
            weights,
        })
    }

    /// The same planner with other weights (one lane change's prior).
    pub fn with_weights(&self, weights: SvWeights) -> Result<Self, PriorError> {
        Self::new(self.config.clone(), weights)
    }

    /// eq. 41's terms for the horizon stages `i = 1..=horizon` starting at scenario time
    /// `t` from the rear-axle state `state`: `α_i (x − xo_i)² + β_i (v − vo_i)²` summed
    /// over the SVs, with `xo_i` converted to the rear axle (`− L/2 cos φ`).
    pub fn stage_costs(
        &self,
        scenario: &Scenario,
        half_wheelbase: f64,
        t: f64,
        state: &State,
        horizon: usize,
        dt: f64,
    ) -> Vec<ExtraStateCost> {
        let svs: Vec<(usize, &SvTrajectory)> = scenario
            .surrounding
            .iter()
            .filter(|s| !s.states.is_empty())
            .filter_map(|s| role_slot(&s.role).map(|k| (k, s)))
            .collect();
        let shift = half_wheelbase * state[3].cos();
        (1..=horizon)
            .map(|i| {
                let ti = t + i as f64 * dt;
                let mut c = ExtraStateCost::default();
                for &(k, sv) in &svs {
                    let st = state_at(&sv.states, ti);
                    let xo = target_position(
                        self.config.target,
                        k,
                        &st,
                        scenario.ego.length,
                        state[2],
                        self.config.standstill_gap,
                        self.config.time_headway,
                    );
                    let xo = if self.config.target == TargetMode::KeepGap {
                        xo - sv.states[0].s + scenario.ego.s
                    } else {
                        xo
                    };
                    c.add(cautraj_mpc::model::IX, self.weights.alpha[k], xo - shift);
                    c.add(cautraj_mpc::model::IV, self.weights.beta[k], st.vs);
                }
                c
            })
            .collect()
    }

    /// Plan with the eq. 41 terms; with all-zero weights this is exactly
    /// [`BaselineMpc::plan_detailed`] (the hook is not installed).
    pub fn plan_detailed(&self, scenario: &Scenario) -> Result<BaselineOutcome, PriorError> {
        self.plan_first(scenario, scenario.steps)
    }

    /// The first `steps` steps of [`Self::plan_detailed`], exactly (see
    /// [`BaselineMpc::plan_first`]).
    pub fn plan_first(
        &self,
        scenario: &Scenario,
        steps: usize,
    ) -> Result<BaselineOutcome, PriorError> {
        self.baseline.mpc_config(scenario)?;
        let path = self.baseline.reference_for(scenario)?;
        self.plan_first_on(scenario, &path, steps)
    }

    /// [`Self::plan_detailed`] tracking `path`, which must be the baseline's
    /// [`BaselineMpc::reference_for`] of `scenario`: the reference path does not depend on
    /// the eq. 41 weights, so the plans of one problem under many weights (a gain search,
    /// the arms of an experiment) can share it.
    pub fn plan_detailed_on(
        &self,
        scenario: &Scenario,
        path: &ReferencePath,
    ) -> Result<BaselineOutcome, PriorError> {
        self.plan_first_on(scenario, path, scenario.steps)
    }

    fn plan_first_on(
        &self,
        scenario: &Scenario,
        path: &ReferencePath,
        steps: usize,
    ) -> Result<BaselineOutcome, PriorError> {
        if self.weights.is_zero() {
            return Ok(self.baseline.plan_first_on(scenario, path, None, steps)?);
        }
        let cfg = self.baseline.mpc_config(scenario)?;
        let half = 0.5 * cfg.wheelbase;
        let mut hook = |_k: usize, t: f64, s: &State, h: usize, dt: f64| {
            self.stage_costs(scenario, half, t, s, h, dt)
        };
        Ok(self
            .baseline
            .plan_first_on(scenario, path, Some(&mut hook), steps)?)
    }
}

impl Planner for CausalMpc {
    fn plan(&self, scenario: &Scenario) -> Result<Plan, PlanError> {
        self.plan_prefix(scenario, scenario.steps)
    }

    fn plan_prefix(&self, scenario: &Scenario, steps: usize) -> Result<Plan, PlanError> {
        self.plan_first(scenario, steps)
            .map(|o| o.plan)
            .map_err(|e| PlanError::Failed(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cautraj_mpc::example::{constant_speed_state as vs, left_lane_change};

    fn scenario() -> Scenario {
        left_lane_change(25, 60.0)
    }

    #[test]
    fn zero_weights_reproduce_the_baseline_exactly() {
        let s = scenario();
        let base = BaselineMpc::default().plan_detailed(&s).unwrap();
        let c = CausalMpc::new(CausalMpcConfig::default(), SvWeights::zero()).unwrap();
        let out = c.plan_detailed(&s).unwrap();
        assert_eq!(out.plan, base.plan);
        assert_eq!(out.rows, base.rows);
        // gains zero but w non-zero is also the baseline
        let c = CausalMpc::new(
            CausalMpcConfig::default(),
            SvWeights::from_theta([1.0, 2.0, 3.0], 0.0, 0.0),
        )
        .unwrap();
        assert_eq!(c.plan(&s).unwrap(), base.plan);
        // the hook with zero weights adds nothing either (weights are skipped by `add`)
        let costs = c.stage_costs(&s, 1.35, 0.0, &[0.0, 0.0, 25.0, 0.0], 5, 0.2);
        assert!(costs.iter().all(|e| *e == ExtraStateCost::default()));
        // and planning through the hook path (installed, not short-cut) gives the same plan
        let half = 0.5 * c.baseline.mpc_config(&s).unwrap().wheelbase;
        let mut hook = |_k: usize, t: f64, st: &State, h: usize, dt: f64| {
            c.stage_costs(&s, half, t, st, h, dt)
        };
        let hooked = c.baseline.plan_with_extra(&s, Some(&mut hook)).unwrap();
        assert_eq!(hooked.plan, base.plan);
        assert_eq!(hooked.rows, base.rows);
    }

    #[test]
    fn a_shared_reference_path_gives_the_same_plans() {
        let s = scenario();
        let zero = CausalMpc::new(CausalMpcConfig::default(), SvWeights::zero()).unwrap();
        let path = zero.baseline.reference_for(&s).unwrap();
        for (target, w) in [
            (TargetMode::SafeGap, SvWeights::zero()),
            (
                TargetMode::SafeGap,
                SvWeights::from_theta([1.0, 2.0, 3.0], 0.01, 0.3),
            ),
            (
                TargetMode::Literal,
                SvWeights::from_theta([1.0, 2.0, 3.0], 0.01, 0.3),
            ),
        ] {
            let c = CausalMpc::new(
                CausalMpcConfig {
                    target,
                    ..CausalMpcConfig::default()
                },
                w,
            )
            .unwrap();
            // (the statistics hold wall times)
            let (a, b) = (
                c.plan_detailed_on(&s, &path).unwrap(),
                c.plan_detailed(&s).unwrap(),
            );
            assert_eq!(a.plan, b.plan);
            assert_eq!(a.rows, b.rows);
            assert_eq!(a.reference, b.reference);
            assert_eq!(a.stats.fallbacks, b.stats.fallbacks);
        }
    }

    #[test]
    fn speed_terms_pull_towards_the_sv_speeds() {
        let s = scenario();
        let base = BaselineMpc::default().plan(&s).unwrap();
        // all weight on FO (22 m/s) speed: slower than the baseline
        let w = SvWeights {
            w: [1.0, 0.0, 0.0],
            alpha: [0.0; 3],
            beta: [20.0, 0.0, 0.0],
        };
        let c = CausalMpc::new(CausalMpcConfig::default(), w).unwrap();
        let p = c.plan(&s).unwrap();
        // the extra terms act per step: a prefix is exactly the plan's first steps
        let pre = c.plan_prefix(&s, 6).unwrap();
        assert_eq!(pre.steps[..], p.steps[..7]);
        let vb = base.steps.iter().map(|x| x.v).sum::<f64>();
        let vc = p.steps.iter().map(|x| x.v).sum::<f64>();
        assert!(vc < vb - 5.0, "causal {vc} vs baseline {vb}");
        assert!(
            p.steps
                .iter()
                .all(|x| [x.x, x.y, x.v, x.phi].iter().all(|v| v.is_finite()))
        );
    }

    #[test]
    fn safe_gap_targets() {
        let sv = vs(0.0, 100.0, 0.0, 20.0);
        let t = |slot| target_position(TargetMode::SafeGap, slot, &sv, 4.5, 25.0, 2.0, 1.0);
        assert!((t(0) - (100.0 - 4.5 - 2.0 - 25.0)).abs() < 1e-12);
        assert!((t(1) - t(0)).abs() < 1e-12);
        assert!((t(2) - (100.0 + 4.5 + 2.0 + 20.0)).abs() < 1e-12);
        assert_eq!(
            target_position(TargetMode::Literal, 2, &sv, 4.5, 25.0, 2.0, 1.0),
            100.0
        );
        assert_eq!(role_slot("FT"), Some(1));
        assert_eq!(role_slot("xx"), None);
        let bad = CausalMpcConfig {
            time_headway: -1.0,
            ..CausalMpcConfig::default()
        };
        assert!(CausalMpc::new(bad, SvWeights::zero()).is_err());
        let w = SvWeights {
            w: [1.0, 0.0, 0.0],
            alpha: [f64::NAN, 0.0, 0.0],
            beta: [0.0; 3],
        };
        assert!(CausalMpc::new(CausalMpcConfig::default(), w).is_err());
    }
}
