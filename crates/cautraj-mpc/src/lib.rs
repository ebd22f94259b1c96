//! # cautraj-mpc
//!
//! The lane-change planner of cautraj (DESIGN.md section 8, paper eqs. 14–41): a kinematic
//! bicycle at the rear axle ([`model`], eqs. 16–20), its linearisation (eqs. 21–25, with the
//! paper's misprinted A[3,2] and C[3] corrected), the QP of one MPC step on clarabel with a
//! fixed sparsity pattern reused through data updates ([`qp`], eqs. 29–40), iterated
//! linearisation with fallback and the closed loop ([`mpc`]), the benchmark scenario
//! ([`benchmark`]), a synthetic example lane change ([`example`]) and the baseline planner
//! ([`baseline`]) implementing
//! [`cautraj_core::Planner`]. The cost has an extension point ([`ExtraStateCost`]) for the
//! causal-prior terms of eq. 41.
//!
//! What this crate must not do: read datasets or compute interaction risk (it receives
//! reference paths and surrounding vehicles through [`ReferenceProvider`] and
//! [`cautraj_core::Scenario`]), panic on bad input or solver failure, or return NaN.

// Index loops mirror the matrix formulas of the paper; iterator chains would obscure them.
#![allow(clippy::needless_range_loop)]

pub mod baseline;
pub mod benchmark;
pub mod config;
pub mod error;
pub mod example;
pub mod model;
pub mod mpc;
pub mod qp;
pub mod stress;

pub use baseline::{
    BaselineConfig, BaselineMpc, BaselineOutcome, ExtraCostFn, PathReference, ReferenceSampling,
};
pub use benchmark::{BenchmarkScenario, plan_command, run_benchmark_scenario};
pub use config::{Formulation, Iteration, Limits, MpcConfig, SolverConfig, Weights};
pub use error::MpcError;
pub use model::{Bicycle, Input, Linearisation, State};
pub use mpc::{
    FnReference, Mpc, PlanRow, QpStat, ReferenceProvider, Stats, StepResult, StepStats,
    TableReference, closed_loop, plant_step, write_plan_csv,
};
pub use qp::{ExtraStateCost, MpcQp, QpData, QpSolution, QpStatus};
pub use stress::{RandomScenario, StressSummary, random_scenario, run_stress};
