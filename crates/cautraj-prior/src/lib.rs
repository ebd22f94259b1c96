//! # cautraj-prior
//!
//! The causal prior of cautraj and the planner it guides (docs/DESIGN.md sections 7–8, paper
//! section II.C.c, eq. 41 and section III.C):
//!
//! - [`prior`]: a regressor (gradient boosting by default, random forest, SVR, all from
//!   `cautraj-learn`) from the stage-1 variables of Table 1 to the CATE of each treatment,
//!   with the paper's 75/25 RMSE table plus K-fold cross-validation ([`train_prior`]), and
//!   the serialisable [`PriorWeights`] mapping the predicted CATEs of the SVs'
//!   longitudinal speeds to eq. 41's weights (`w_i = |θ_i| / Σ|θ_k|`, `α_i = α_0 w_i`,
//!   `β_i = β_0 w_i`);
//! - [`causal_mpc`]: [`CausalMpc`], the baseline planner of `cautraj-mpc` plus eq. 41's
//!   `Σ α_i (x − xo_i)² + β_i (v − vo_i)²` through its extra-cost hook;
//! - [`evaluate`](mod@evaluate): the baseline and causal-prior planners and the reference planners
//!   (quintic, lane keeping) against the human trajectory of every lane change
//!   ([`evaluate()`]), the grid search of `α_0, β_0` on a validation split ([`tune_gains`]);
//! - [`figures`]: SVG box plots (per case and pooled) and overlays ([`write_figures`]).
//!
//! ## Example
//!
//! eq. 41's weights from the predicted effects of the three SVs' speeds, and the causal
//! planner they configure:
//!
//! ```
//! use cautraj_core::Planner;
//! use cautraj_mpc::example::left_lane_change;
//! use cautraj_prior::{CausalMpcConfig, CausalMpc, SvWeights};
//!
//! // θ of FO, FT and BT: the FT's speed matters most
//! let w = SvWeights::from_theta([0.01, -0.03, 0.01], 2.0, 1.0);
//! assert!((w.w.iter().sum::<f64>() - 1.0).abs() < 1e-12 && (w.w[1] - 0.6).abs() < 1e-12);
//! let planner = CausalMpc::new(CausalMpcConfig::default(), w).unwrap();
//! let plan = planner.plan(&left_lane_change(25, 30.0)).unwrap();
//! assert_eq!(plan.steps.len(), 26);
//! ```
//!
//! What this crate must not do: read datasets (it takes `&[LaneChange]` and a
//! `FeatureTable`), estimate causal effects (it takes the CATE columns), change the QP
//! structure of the baseline (only diagonal and linear state terms are added), or panic
//! on bad input: errors are [`PriorError`], per-case failures are counted, never fatal.

pub mod causal_mpc;
pub mod error;
pub mod evaluate;
pub mod figures;
pub mod prior;

pub use causal_mpc::{CausalMpc, CausalMpcConfig, TargetMode, role_slot, target_position};
pub use error::PriorError;
pub use evaluate::{
    CaseResult, CaseTraces, CaseWindow, EvalConfig, Evaluation, ExtraPlanner, Failures, GainGrid,
    GainSearch, MetricSummary, PLANNERS, PlannerRow, TraceRow, TrajMetrics, WindowEnd,
    check_extra_planners, evaluate, evaluate_targets, evaluate_with_progress, human_trace,
    match_rows, metrics, paired_tests, plan_trace, planner_rows, scenario_from_case, search_gains,
    search_gains_configs, tune_gains,
};
pub use figures::{
    boxplots_svg, evaluation_figures, overlay_cases, overlay_svg, pooled_boxplots_svg,
    write_boxplots, write_figures, write_overlay, write_pooled_boxplots,
};
pub use prior::{
    CustomModels, PRIOR_MAX_BINS, PRIOR_TREATMENTS, PriorConfig, PriorWeights, RmseRow, RmseTable,
    SvWeights, features_matrix, prior_model, train_prior, train_prior_with, train_test_split,
};
