//! # cautraj-causal
//!
//! Causal estimation stage of cautraj (paper section II.B, III.B, Fig. 16; docs/DESIGN.md
//! section 6): the staged causal graph with back-door adjustment sets, normalisation, the
//! average effect by generalised propensity score (eqs. 7–10), conditional effects by double
//! machine learning with a causal forest or a linear final stage (eqs. 11–13), refuters
//! (placebo permutation and noise, random common cause, data subset) and diagnostics.
//!
//! ## Example
//!
//! The average effect of a treatment on data with a known effect, by generalised propensity
//! score, through the core [`EffectEstimator`](cautraj_core::EffectEstimator) trait:
//!
//! ```
//! use cautraj_causal::{GpsConfig, GpsEstimator};
//! use cautraj_causal::synthetic::partially_linear;
//! use cautraj_core::EffectEstimator;
//!
//! let (problem, true_theta) = partially_linear(600, 3, 2);
//! let gps = GpsEstimator { config: GpsConfig { bootstrap: 20, ..GpsConfig::default() }, seed: 1 };
//! let est = gps.estimate(&problem).unwrap();
//! let ate = true_theta.iter().sum::<f64>() / true_theta.len() as f64;
//! assert!(est.ate.is_finite() && est.ate_lower <= est.ate && est.ate <= est.ate_upper);
//! assert!((est.ate - ate).abs() < 0.5, "{} vs {ate}", est.ate);
//! ```
//!
//! What this crate must not do: read or write files, print, or depend on polars (the CLI
//! does I/O); panic on bad input or return NaN (errors are [`CausalError`]); use unseeded
//! randomness (every random draw derives from the configured seed).

pub mod analysis;
pub mod dml;
pub mod error;
pub mod forest;
pub mod gps;
pub mod graph;
pub mod linalg;
pub mod normalise;
pub mod refute;
pub mod synthetic;

pub use error::CausalError;

pub use analysis::{
    Analysis, AteScales, CateColumns, CausalConfig, DmlEstimator, DmlSummary, Effect, Estimators,
    GpsEstimator, GpsSummary, NuisanceConfig, Progress, TreatmentEffects, analyse,
    analyse_with_estimators, analyse_with_progress, ate_on_scales, stage1_modifiers,
    table3_modifiers,
};
pub use dml::{DmlConfig, FinalStage, TuneConfig};
pub use forest::{CausalForest, ForestConfig};
pub use gps::GpsConfig;
pub use graph::{AdjustmentRule, CausalGraph, GraphVariant, Tier};
pub use normalise::Scale;
pub use refute::{PlaceboKind, PlaceboSummary, RefitSummary, RefuteConfig};
