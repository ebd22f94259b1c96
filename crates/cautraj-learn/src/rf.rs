//! Random forest regression on the tree engine: bootstrap samples, `mtry` candidate features
//! per node, minimum leaf size, CART squared-error splits, out-of-bag predictions and error.

use cautraj_core::{FitError, MatRef, Predict, Regressor};
use serde::{Deserialize, Serialize};

use crate::binning::MAX_BINS;
use crate::forest::{Draws, Forest, ForestParams, Sampling};
use crate::tree::{RegressionRule, TreeParams};

/// Settings of [`RandomForest`]. Defaults: 100 trees, bootstrap, `mtry` = all features
/// (scikit-learn's regression default), min leaf 1, depth ≤ 64, 255 bins.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RfParams {
    pub n_trees: usize,
    /// Candidate features per split (`None`: all).
    pub mtry: Option<usize>,
    pub min_leaf: usize,
    pub max_depth: usize,
    /// `None`: bootstrap; `Some(f)`: subsample a fraction `f` without replacement.
    pub sample_fraction: Option<f64>,
    pub max_bins: usize,
    pub seed: u64,
}

impl Default for RfParams {
    fn default() -> Self {
        Self {
            n_trees: 100,
            mtry: None,
            min_leaf: 1,
            max_depth: 64,
            sample_fraction: None,
            max_bins: MAX_BINS,
            seed: 0,
        }
    }
}

/// Random forest regressor.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RandomForest {
    pub params: RfParams,
}

impl RandomForest {
    pub fn new(params: RfParams) -> Self {
        Self { params }
    }
}

/// A fitted random forest with its out-of-bag predictions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RfModel {
    forest: Forest,
    n_features: usize,
    oob: Vec<Option<f64>>,
    oob_mse: Option<f64>,
}

impl RfModel {
    pub fn forest(&self) -> &Forest {
        &self.forest
    }
    /// OOB prediction per training row (`None` if the row was in every bootstrap).
    pub fn oob_predictions(&self) -> &[Option<f64>] {
        &self.oob
    }
    /// Mean squared OOB error over rows with an OOB prediction.
    pub fn oob_mse(&self) -> Option<f64> {
        self.oob_mse
    }
    pub fn try_predict(&self, x: MatRef<'_>) -> Result<Vec<f64>, FitError> {
        crate::check_predict(x, self.n_features)?;
        Ok(self.predict(x))
    }
}

impl Predict for RfModel {
    fn predict(&self, x: MatRef<'_>) -> Vec<f64> {
        self.forest.predict(x)
    }
}

impl RandomForest {
    fn fit_impl(&self, x: MatRef<'_>, y: &[f64], w: Option<&[f64]>) -> Result<RfModel, FitError> {
        let p = &self.params;
        crate::check_training(x, y, w)?;
        if p.mtry.is_some_and(|m| m == 0 || m > x.ncols()) {
            return Err(FitError::Config(format!(
                "mtry must be in 1..={}",
                x.ncols()
            )));
        }
        let fp = ForestParams {
            n_trees: p.n_trees,
            sampling: match p.sample_fraction {
                None => Sampling::Bootstrap,
                Some(f) => Sampling::Subsample { fraction: f },
            },
            honesty: None,
            ci_group_size: 1,
            tree: TreeParams {
                max_depth: p.max_depth,
                min_leaf: p.min_leaf,
                min_split: 2 * p.min_leaf.max(1),
                balance: 0.0,
                mtry: p.mtry,
                min_gain: 0.0,
            },
            max_bins: p.max_bins,
            seed: p.seed,
            keep_leaf_samples: false,
            clusters: None,
            draws: Draws::SplitMix,
        };
        let rule = RegressionRule { y, weights: w };
        let forest = Forest::fit(x, &rule, &fp)?;
        let oob = forest.oob_predict(x);
        let (se, c) = oob
            .iter()
            .zip(y)
            .filter_map(|(p, y)| p.map(|p| (p - y).powi(2)))
            .fold((0.0, 0usize), |(s, c), e| (s + e, c + 1));
        Ok(RfModel {
            forest,
            n_features: x.ncols(),
            oob,
            oob_mse: (c > 0).then(|| se / c as f64),
        })
    }
}

impl Regressor for RandomForest {
    type Model = RfModel;
    fn name(&self) -> String {
        "random_forest".into()
    }
    fn fit(&self, x: MatRef<'_>, y: &[f64]) -> Result<RfModel, FitError> {
        self.fit_impl(x, y, None)
    }
    fn fit_weighted(&self, x: MatRef<'_>, y: &[f64], weights: &[f64]) -> Result<RfModel, FitError> {
        self.fit_impl(x, y, Some(weights))
    }
}
