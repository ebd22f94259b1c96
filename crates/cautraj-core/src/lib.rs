//! # cautraj-core
//!
//! Shared vocabulary of the cautraj workspace: the road-frame types every stage exchanges
//! ([`VehicleState`], [`Track`], [`Recording`], [`LaneChange`], [`FeatureTable`]) and the
//! thin traits that wire the stages together ([`TrajectorySource`], [`InteractionRisk`],
//! [`Regressor`]/[`Predict`], [`EffectEstimator`], [`Planner`]).
//!
//! Conventions (docs/DESIGN.md section 3): SI units; for each carriageway `s` runs along the
//! direction of travel and `d` points to the driver's left; the reference point of a vehicle
//! is its bounding-box centre; downstream of ingest everything is sampled at 5 Hz.
//!
//! ## Example
//!
//! A feature table, and a risk measure plugged in through the [`InteractionRisk`] trait
//! (any implementation serves wherever the pipeline needs one):
//!
//! ```
//! use cautraj_core::{FeatureTable, InteractionRisk, VehicleState};
//!
//! let mut table = FeatureTable::new();
//! table.push_column("v_lc_s", vec![20.0, 25.0, 30.0]).unwrap();
//! table.push_column("y", vec![0.10, 0.30, 0.20]).unwrap();
//! assert!(table.push_column("short", vec![1.0]).is_err()); // every column has n rows
//! let x = table.matrix(&["v_lc_s", "y"]).unwrap();
//! assert_eq!((x.nrows(), x.ncols(), x.get(1, 0)), (3, 2, 25.0));
//!
//! /// Risk that decays with the bumper-to-bumper gap.
//! struct GapDecay;
//! impl InteractionRisk for GapDecay {
//!     fn strength(&self, a: &VehicleState, b: &VehicleState) -> f64 {
//!         let gap = (a.s - b.s).abs() - 0.5 * (a.length + b.length);
//!         (-gap.max(0.0) / 10.0).exp()
//!     }
//!     // what a planner's reference path keeps clear of: a bump around the vehicle
//!     fn potential(&self, v: &VehicleState, s: f64, d: f64) -> f64 {
//!         (-((s - v.s) / 10.0).powi(2) - ((d - v.d) / 2.0).powi(2)).exp()
//!     }
//! }
//! let car = |s: f64| VehicleState {
//!     t: 0.0, s, d: 0.0, vs: 25.0, vd: 0.0, a_s: 0.0, a_d: 0.0,
//!     length: 4.5, width: 1.8, lane: 2,
//! };
//! let risk: &dyn InteractionRisk = &GapDecay;
//! assert!(risk.strength(&car(0.0), &car(10.0)) > risk.strength(&car(0.0), &car(40.0)));
//! ```
//!
//! What this crate must not do: depend on anything heavy (no polars, no solver, no linear
//! algebra crate), perform I/O, or contain stage logic. It only holds data types, small
//! helpers on them and trait definitions; all dependencies point from other crates to it.

pub mod effect;
pub mod lane_change;
pub mod learn;
pub mod matrix;
pub mod plan;
pub mod risk;
pub mod rng;
pub mod source;
pub mod stats;
pub mod table;
pub mod types;

pub use effect::{
    DoseResponse, EffectEstimate, EffectEstimator, EffectProblem, EstimateError, Refutation,
    RefuteSpec, TuningPoint,
};
pub use lane_change::{
    CaseId, CompletionRule, LaneChange, Role, STAGE1_SECONDS, STAGE3_SECONDS, Side, Stage,
};
pub use learn::{DynRegressor, FitError, Predict, Regressor};
pub use matrix::{Mat, MatRef, ShapeError};
pub use plan::{Plan, PlanError, PlanStep, Planner, Scenario, SolverStats, SvTrajectory};
pub use risk::{InteractionRisk, SharedRisk};
pub use source::{ReadUnit, SourceError, SourceUnit, TrajectorySource};
pub use table::{FeatureTable, TableError};
pub use types::{
    Carriageway, Direction, Lane, Neighbours, Recording, SAMPLE_DT, SAMPLE_RATE_HZ, Track,
    VehicleClass, VehicleState,
};
