//! # cautraj-mpc
//!
//! The lane-change planners of cautraj (paper eqs. 14–41):
//!
//! * [`case`]: the one builder from an observed lane change to a planning problem;
//! * [`reference`](mod@reference): the potential-field reference path (eqs. 26–28): a lattice of
//!   minimum-jerk candidates scored on the field (default), or the greedy step-by-step
//!   search, joined by natural cubic splines ([`spline`]);
//! * [`model`]: the kinematic bicycle at the rear axle (eqs. 16–20) and its linearisation
//!   (eqs. 21–25, the paper's misprinted A\[3,2\] and C\[3\] corrected);
//! * [`qp`]: the QP of one MPC step on clarabel with a fixed sparsity pattern reused through
//!   data updates (eqs. 29–40), with an extension point ([`ExtraStateCost`]) for the
//!   causal-prior terms of eq. 41; a QP whose unconstrained minimiser meets every
//!   constraint is solved in closed form instead (exact: no constraint is active);
//! * [`mpc`]: iterated linearisation with fallback and the closed loop;
//! * [`baseline`]: the baseline planner (reference + MPC) implementing
//!   [`cautraj_core::Planner`];
//! * [`quintic`]: the reference planners it is judged against (minimum-jerk quintic, lane
//!   keeping), on [`poly`]'s polynomial profiles;
//! * [`benchmark`], [`example`], [`stress`]: the benchmark scenario, a synthetic example lane
//!   change, random scenarios.
//!
//! ## Example
//!
//! The baseline planner on a synthetic left lane change, through the core
//! [`Planner`](cautraj_core::Planner) trait:
//!
//! ```
//! use cautraj_core::Planner;
//! use cautraj_mpc::baseline::{BaselineConfig, BaselineMpc};
//! use cautraj_mpc::example::left_lane_change;
//!
//! let scenario = left_lane_change(25, 30.0); // 5 s, FT 30 m ahead
//! let planner = BaselineMpc::new(BaselineConfig::default()).unwrap();
//! let plan = planner.plan(&scenario).unwrap();
//! assert_eq!(plan.steps.len(), scenario.steps + 1);
//! let end = plan.steps.last().unwrap();
//! assert!((end.y - scenario.destination.1).abs() < 0.5, "ends near the target lane");
//! // within the steering limit of the paper's Table 4
//! assert!(plan.steps.iter().all(|s| s.delta.abs() <= std::f64::consts::FRAC_PI_4 + 1e-9));
//! ```
//!
//! What this crate must not do: read datasets, compute the outcome `y` (it reads the risk
//! field only for the reference path's potential), panic on bad input or solver failure, or
//! return NaN.

// Index loops mirror the matrix formulas of the paper; iterator chains would obscure them.
#![allow(clippy::needless_range_loop)]

pub mod baseline;
pub mod benchmark;
pub mod case;
pub mod config;
pub mod error;
pub mod example;
pub mod model;
pub mod mpc;
pub mod poly;
pub mod qp;
pub mod quintic;
pub mod reference;
pub mod spline;
pub mod stress;

pub use baseline::{
    BaselineConfig, BaselineMpc, BaselineOutcome, ExtraCostFn, InitialInput, PathReference,
    ReferenceSampling, centre_velocities, initial_state,
};
pub use benchmark::{BenchmarkScenario, plan_command, run_benchmark_scenario};
pub use case::{CaseWindow, Information, WindowEnd, case_window, case_window_with};
pub use config::{Formulation, Iteration, Limits, MpcConfig, SolverConfig, Weights};
pub use error::MpcError;
pub use model::{Bicycle, Input, Linearisation, State};
pub use mpc::{
    FnReference, Mpc, PlanRow, QpStat, ReferenceProvider, Stats, StepResult, StepStats,
    TableReference, closed_loop, plant_step, write_plan_csv,
};
pub use qp::{ExtraStateCost, MpcQp, QpData, QpSolution, QpStatus};
pub use quintic::{LaneKeeping, Longitudinal, QuinticPlanner};
pub use reference::{
    GreedyConfig, LatticeConfig, RefKnot, RefState, ReferenceConfig, ReferenceKind, ReferencePath,
    reference_path,
};
pub use spline::CubicSpline;
pub use stress::{RandomScenario, StressSummary, random_scenario, run_stress};
