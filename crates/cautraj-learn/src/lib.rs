//! # cautraj-learn
//!
//! The supervised regressors of the causal and prior stages, all behind
//! [`cautraj_core::Regressor`] / [`cautraj_core::Predict`]:
//!
//! - one histogram **tree engine** ([`tree`], [`forest`]): quantile binning (≤ 255 bins),
//!   histogram split search with subtraction, depth / leaf-size / balance limits, a pluggable
//!   [`tree::SplitRule`] (relabel the node's samples, score a split from per-bin sufficient
//!   statistics, leaf estimate), sampling strategies (bootstrap, subsampling, clusters,
//!   honesty, little bags; SplitMix64 or grf-style ChaCha8 draws), a pluggable
//!   [`forest::PredictionStrategy`] (what a forest keeps of each tree's honest leaves),
//!   forest weights; rayon across trees or features, bit-identical for a seed whatever the
//!   thread count; [`tree::grow_trees`] grows the trees of several limits (a leaf-size
//!   grid) on the same samples at once, sharing their common nodes;
//! - **gradient boosting** ([`gbm`]; XGBoost-style second order, squared loss) and a **random
//!   forest** ([`rf`]; bootstrap, mtry, OOB) on that engine;
//! - **SVR** ([`svr`]; RBF, ε-insensitive) on standardised inputs, fitted by the crate's
//!   own SMO solver (libsvm's algorithm: second-order working sets, shrinking, a kernel-row
//!   cache; kernel rows and scans on rayon);
//! - **cross-fitting** ([`crossfit`]): K-fold out-of-fold predictions with seeded folds (the
//!   building block of double machine learning, paper eqs. 11–13);
//! - a serde model configuration and [`fit_predict`] for the `cautraj fit` command
//!   ([`config`]).
//!
//! The causal forest itself lives in `cautraj-causal`, as this crate's [`forest::Forest`]
//! (little bags, honesty, growing, with [`forest::Draws::ChaCha`]) with its own
//! [`tree::SplitRule`] (the residual moment, relabelled per node) and its own
//! [`forest::PredictionStrategy`] (leaf moments, θ(x) and the little-bag variance).
//!
//! ## Example
//!
//! Gradient boosting on Friedman #1, through the core [`cautraj_core::Regressor`]
//! trait:
//!
//! ```
//! use cautraj_core::{Predict, Regressor};
//! use cautraj_learn::gbm::{GbmParams, GradientBoosting};
//! use cautraj_learn::synthetic::{friedman1, rmse};
//!
//! let (x, y) = friedman1(2000, 1.0, 1);
//! let (x_test, y_test) = friedman1(500, 1.0, 2);
//! let model = GradientBoosting::new(GbmParams::default()).fit(x.as_ref(), &y).unwrap();
//! let pred = model.predict(x_test.as_ref());
//! let mean = y_test.iter().sum::<f64>() / y_test.len() as f64;
//! let no_skill = rmse(&vec![mean; y_test.len()], &y_test);
//! assert!(rmse(&pred, &y_test) < 0.5 * no_skill);
//! ```
//!
//! What this crate must not do: read or write files, know about lane changes or stage
//! variables, or panic / return NaN on bad input (non-finite input is a
//! [`FitError::NonFinite`]).

mod awake;
pub mod binning;
pub mod config;
pub mod crossfit;
pub mod forest;
pub mod gbm;
pub mod rf;
pub mod rng;
mod smo;
pub mod svr;
pub mod synthetic;
pub mod tree;

pub use cautraj_core::{FitError, Mat, MatRef, Predict, Regressor};
pub use config::{AnyModel, ModelConfig, ModelKind, fit_model, fit_predict};
pub use crossfit::{
    CrossFit, NothingToTrain, cross_fit, cross_fit_by, cross_fit_with_folds, kfold_assignment,
};
pub use forest::{Draws, Forest, ForestParams, KeepTrees, PredictionStrategy, Sampling};
pub use gbm::{EarlyStopping, GbmModel, GbmParams, GradientBoosting};
pub use rf::{RandomForest, RfModel, RfParams};
pub use svr::{Svr, SvrFitStats, SvrModel, SvrParams};
pub use tree::{GrowOptions, NodeStats, RegressionRule, SplitRule, Tree, TreeParams};

/// Typed error for the first non-finite feature value.
pub(crate) fn check_features(x: MatRef<'_>, what: &'static str) -> Result<(), FitError> {
    if x.all_finite() {
        return Ok(());
    }
    let row = (0..x.nrows())
        .find(|&i| x.row(i).iter().any(|v| !v.is_finite()))
        .unwrap_or(0);
    Err(FitError::NonFinite { what, row })
}

/// Checks a training set: non-empty, matching lengths, finite features, targets and weights,
/// non-negative weights with a positive sum.
pub fn check_training(x: MatRef<'_>, y: &[f64], weights: Option<&[f64]>) -> Result<(), FitError> {
    if x.nrows() == 0 || y.is_empty() {
        return Err(FitError::Empty);
    }
    if x.nrows() != y.len() {
        return Err(FitError::Length {
            rows: x.nrows(),
            targets: y.len(),
        });
    }
    if x.ncols() == 0 {
        return Err(FitError::Config("no feature columns".into()));
    }
    check_features(x, "features")?;
    if let Some(row) = y.iter().position(|v| !v.is_finite()) {
        return Err(FitError::NonFinite {
            what: "target",
            row,
        });
    }
    if let Some(w) = weights {
        if w.len() != y.len() {
            return Err(FitError::Length {
                rows: x.nrows(),
                targets: w.len(),
            });
        }
        if let Some(row) = w.iter().position(|v| !v.is_finite()) {
            return Err(FitError::NonFinite {
                what: "weights",
                row,
            });
        }
        if w.iter().any(|&v| v < 0.0) {
            return Err(FitError::Config("negative sample weight".into()));
        }
        if w.iter().sum::<f64>() <= 0.0 {
            return Err(FitError::Config("sample weights sum to zero".into()));
        }
    }
    Ok(())
}

/// Checks a prediction matrix against the training width.
pub fn check_predict(x: MatRef<'_>, n_features: usize) -> Result<(), FitError> {
    if x.ncols() != n_features {
        return Err(FitError::Config(format!(
            "{} feature columns, the model was fitted on {n_features}",
            x.ncols()
        )));
    }
    check_features(x, "prediction features")
}
