//! Planning problems for the lane-change planners and their results.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::types::VehicleState;

#[derive(Debug, Error, PartialEq)]
pub enum PlanError {
    #[error("invalid scenario: {0}")]
    Scenario(String),
    #[error("planning failed: {0}")]
    Failed(String),
}

/// A surrounding vehicle replayed from the data (open loop), one state per planner step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SvTrajectory {
    /// `"fo"`, `"ft"`, `"bt"` or any label.
    pub role: String,
    pub states: Vec<VehicleState>,
}

/// One lane change to plan, in the road frame (`x` = s, `y` = d).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    /// The LCV's state at the start of planning (box centre; planners convert to the
    /// rear axle themselves).
    pub ego: VehicleState,
    /// Destination point (x, y) and desired final speed.
    pub destination: (f64, f64),
    pub desired_speed: f64,
    /// Number of closed-loop steps and step length (s).
    pub steps: usize,
    pub dt: f64,
    pub surrounding: Vec<SvTrajectory>,
    /// Lateral road edges (min d, max d) of the carriageway.
    pub road_edges: (f64, f64),
}

/// One closed-loop step of a plan.
///
/// `x`, `y` are the box centre in the road frame and `vs`, `vd` its velocity there (what a
/// dataset records, so plans and human trajectories compare like with like); `v` and `phi`
/// are the planner's own speed and heading (for the bicycle MPC: of the rear axle), `a` and
/// `delta` its inputs from `t` on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlanStep {
    pub t: f64,
    pub x: f64,
    pub y: f64,
    pub v: f64,
    pub phi: f64,
    pub a: f64,
    pub delta: f64,
    /// Box-centre velocity along `s` and `d` (m/s).
    pub vs: f64,
    pub vd: f64,
}

/// A planned trajectory and solver bookkeeping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    pub steps: Vec<PlanStep>,
    /// Steps where the solver failed and the previous plan was shifted instead.
    pub fallbacks: usize,
    /// What the solver did, for a planner that solves optimisation problems (`None` for a
    /// closed-form one), so that a caller going through [`Planner`] keeps the statistics.
    #[serde(default)]
    pub solver: Option<SolverStats>,
}

/// Solver statistics of one plan; deterministic (no wall times), so equal scenarios give
/// equal plans, statistics included.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct SolverStats {
    /// Optimisation problems solved.
    pub solves: usize,
    /// Problems solved in closed form, without the iterative solver (for the MPC: those
    /// whose unconstrained minimiser met every constraint).
    #[serde(default)]
    pub closed_form: usize,
    /// Mean solver iterations per problem (closed-form solves count 0).
    pub iterations_mean: f64,
    /// Steps whose solution needed a positive slack (a softened constraint).
    pub slack_steps: usize,
}

/// Baseline and causal-prior planners.
pub trait Planner {
    fn plan(&self, scenario: &Scenario) -> Result<Plan, PlanError>;

    /// The first `steps` steps of [`Planner::plan`] (`steps + 1` states; the whole plan
    /// when `steps >= scenario.steps`). A closed loop that re-plans every step uses only
    /// the next few states of each plan. The default plans the whole scenario and truncates;
    /// a planner whose step `k` does not depend on the steps after it (a receding-horizon
    /// MPC) overrides this to stop early, with the same steps (its `fallbacks` then count
    /// the steps it ran; the default's count the whole plan's).
    fn plan_prefix(&self, scenario: &Scenario, steps: usize) -> Result<Plan, PlanError> {
        let mut plan = self.plan(scenario)?;
        plan.steps.truncate(steps + 1);
        Ok(plan)
    }
}
