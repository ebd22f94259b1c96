//! # cautraj-risk
//!
//! The risk model of cautraj (docs/DESIGN.md sections 5 and 8, paper eqs. 1–4 and 26–28):
//!
//! * [`Field`]: a vehicle's influence rectangle and potential; [`GaussianField`] (default,
//!   closed-form erf integrals) and [`SafetyField`] (driving safety field of Wang et al.,
//!   Gauss–Legendre quadrature), selected by name through [`FieldKind`] / [`RiskConfig`];
//! * [`InteractionStrength`]: `IS_ij = ROL_ij (RE_i + RE_j)/2` with the general rectangle
//!   overlap, implementing [`cautraj_core::InteractionRisk`] (the outcome `y` and the
//!   per-sample IS series are computed through that trait by
//!   [`cautraj_core::LaneChange::outcome`] and [`cautraj_core::LaneChange::interaction_series`]);
//! * [`pairs_csv`]: the `cautraj risk` command's work, IS for vehicle pairs in a CSV file;
//! * [`fixtures`]: deterministic synthetic lane changes for tests, benches and examples.
//!
//! The potential field of the planner's reference path (eqs. 26–28) is built from these
//! fields by `cautraj-mpc`.
//!
//! ## Example
//!
//! The interaction strength of two cars in adjacent lanes falls as their gap grows:
//!
//! ```
//! use cautraj_core::{InteractionRisk, VehicleState};
//! use cautraj_risk::InteractionStrength;
//!
//! let car = |s: f64, d: f64, vs: f64| VehicleState {
//!     t: 0.0, s, d, vs, vd: 0.0, a_s: 0.0, a_d: 0.0,
//!     length: 4.5, width: 1.8, lane: 2,
//! };
//! let is = InteractionStrength::default();
//! let lcv = car(0.0, 0.0, 25.0);
//! let near = is.strength(&lcv, &car(12.0, 3.75, 22.0));
//! let far = is.strength(&lcv, &car(90.0, 3.75, 22.0));
//! assert!(near > far && far >= 0.0 && near.is_finite());
//! ```
//!
//! What this crate must not do: read datasets or write tables (ingest does), plan or solve
//! optimisation problems (mpc does), or depend on anything heavy (no polars, no solver).
//! Invalid input is a typed [`RiskError`], never a panic or a NaN.

pub mod error;
pub mod field;
pub mod fixtures;
pub mod geometry;
pub mod interaction;
pub mod pairs;
pub mod quad;
pub mod region;

pub use error::{RiskError, validate_lane_width, validate_state};
pub use field::{
    AnyField, Field, FieldKind, GaussianField, GaussianParams, RiskConfig, SafetyField,
    SafetyFieldParams,
};
pub use geometry::Rect;
pub use interaction::{Interaction, InteractionStrength, interaction_unchecked};
pub use pairs::{pairs_csv, pairs_csv_with, process_pairs};
pub use region::RegionConfig;
