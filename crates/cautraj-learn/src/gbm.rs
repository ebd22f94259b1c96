//! Gradient boosting on the tree engine: XGBoost-style second-order boosting of squared
//! loss with shrinkage, L2 leaf regularisation, minimum child weight, minimum split gain,
//! row and column subsampling and early stopping on a seeded validation split.
//!
//! Iteration m fits a tree to gradients `g_i = w_i (F_{m-1}(x_i) − y_i)` and hessians
//! `h_i = w_i`; a split's gain is `½ [G_L²/(H_L+λ) + G_R²/(H_R+λ) − G²/(H+λ)]` and must exceed
//! γ; a leaf's value is `−η G/(H+λ)`.

use cautraj_core::{FitError, MatRef, Predict, Regressor};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::awake::Awake;
use crate::binning::{BinMapper, MAX_BINS};
use crate::rng::SplitMix64;
use crate::tree::{GrowOptions, NodeStats, SplitRule, Tree, TreeParams, grow_tree_parallel};

/// Rows per parallel chunk of the gradient update.
const GRAD_CHUNK: usize = 2048;

/// Early stopping on a held-out validation split of the training rows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EarlyStopping {
    /// Fraction of the rows held out (seeded draw).
    pub validation_fraction: f64,
    /// Stop after this many rounds without a validation improvement; keep the best round.
    pub patience: usize,
}

impl Default for EarlyStopping {
    fn default() -> Self {
        Self {
            validation_fraction: 0.1,
            patience: 50,
        }
    }
}

/// Settings of [`GradientBoosting`]. Defaults (tuned on Friedman #1, see the crate README /
/// `examples/friedman.rs`): 500 trees, η = 0.05, depth 4, λ = 1, γ = 0, min child weight 1,
/// no subsampling, 255 bins, no early stopping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GbmParams {
    pub n_trees: usize,
    pub learning_rate: f64,
    pub max_depth: usize,
    /// L2 regularisation λ of leaf values.
    pub lambda: f64,
    /// Minimum split gain γ.
    pub gamma: f64,
    /// Minimum hessian sum (= weight sum for squared loss) in each child.
    pub min_child_weight: f64,
    /// Minimum number of rows in each child.
    pub min_leaf: usize,
    /// Fraction of rows drawn (without replacement) per tree.
    pub subsample: f64,
    /// Fraction of features drawn per tree.
    pub colsample: f64,
    pub max_bins: usize,
    pub early_stopping: Option<EarlyStopping>,
    pub seed: u64,
}

impl Default for GbmParams {
    fn default() -> Self {
        Self {
            n_trees: 500,
            learning_rate: 0.05,
            max_depth: 4,
            lambda: 1.0,
            gamma: 0.0,
            min_child_weight: 1.0,
            min_leaf: 1,
            subsample: 1.0,
            colsample: 1.0,
            max_bins: MAX_BINS,
            early_stopping: None,
            seed: 0,
        }
    }
}

/// Gradient boosting regressor (squared loss).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GradientBoosting {
    pub params: GbmParams,
}

impl GradientBoosting {
    pub fn new(params: GbmParams) -> Self {
        Self { params }
    }
}

/// A fitted boosted ensemble.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GbmModel {
    base: f64,
    trees: Vec<Tree>,
    n_features: usize,
    /// Validation loss (weighted MSE) per round when early stopping was on.
    valid_loss: Vec<f64>,
}

impl GbmModel {
    pub fn base_score(&self) -> f64 {
        self.base
    }
    pub fn trees(&self) -> &[Tree] {
        &self.trees
    }
    pub fn n_features(&self) -> usize {
        self.n_features
    }
    /// Validation MSE per round (empty without early stopping).
    pub fn valid_loss(&self) -> &[f64] {
        &self.valid_loss
    }
    pub fn predict_row(&self, x: &[f64]) -> f64 {
        self.base + self.trees.iter().map(|t| t.predict_row(x)).sum::<f64>()
    }
    /// Checked prediction: typed error on a width mismatch or non-finite input.
    pub fn try_predict(&self, x: MatRef<'_>) -> Result<Vec<f64>, FitError> {
        crate::check_predict(x, self.n_features)?;
        Ok(self.predict(x))
    }
}

impl Predict for GbmModel {
    /// Chunks of rows, tree by tree (cache-friendly); per row the trees are summed in order,
    /// exactly as [`GbmModel::predict_row`].
    fn predict(&self, x: MatRef<'_>) -> Vec<f64> {
        const CHUNK: usize = 256;
        let mut out = vec![0.0; x.nrows()];
        out.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, chunk)| {
                let start = c * CHUNK;
                let mut sums = vec![0.0; chunk.len()];
                for tree in &self.trees {
                    for (j, s) in sums.iter_mut().enumerate() {
                        *s += tree.predict_row(x.row(start + j));
                    }
                }
                for (o, s) in chunk.iter_mut().zip(sums) {
                    *o = self.base + s;
                }
            });
        out
    }
}

/// XGBoost second-order rule: statistics `[g, h]`.
struct GradRule<'a> {
    g: &'a [f64],
    h: &'a [f64],
    /// Every hessian is exactly 1 (no weights): the hessian sums are the counts.
    unit_h: bool,
    lambda: f64,
    min_child_weight: f64,
    learning_rate: f64,
}

impl SplitRule for GradRule<'_> {
    fn n_stats(&self) -> usize {
        2
    }
    fn relabel(&self, samples: &[u32], out: &mut [f64]) -> bool {
        for (o, &s) in out.chunks_exact_mut(2).zip(samples) {
            o[0] = self.g[s as usize];
            o[1] = self.h[s as usize];
        }
        true
    }
    fn count_statistic(&self) -> Option<usize> {
        self.unit_h.then_some(1)
    }
    fn split_gain(&self, p: NodeStats<'_>, l: NodeStats<'_>, r: NodeStats<'_>) -> Option<f64> {
        self.split_gain_given(self.parent_term(p), p, l, r)
    }
    /// `G²/(H+λ)` of the parent (0 when `H + λ ≤ 0`).
    fn parent_term(&self, p: NodeStats<'_>) -> f64 {
        let h = p.sums[1] + self.lambda;
        if h > 0.0 {
            p.sums[0] * p.sums[0] / h
        } else {
            0.0
        }
    }
    fn split_gain_given(
        &self,
        parent: f64,
        _p: NodeStats<'_>,
        l: NodeStats<'_>,
        r: NodeStats<'_>,
    ) -> Option<f64> {
        let (hl, hr) = (l.sums[1], r.sums[1]);
        if hl < self.min_child_weight || hr < self.min_child_weight {
            return None;
        }
        let lam = self.lambda;
        if hl + lam <= 0.0 || hr + lam <= 0.0 {
            return None;
        }
        let (gl, gr) = (l.sums[0], r.sums[0]);
        Some(0.5 * (gl * gl / (hl + lam) + gr * gr / (hr + lam) - parent))
    }
    fn leaf_value(&self, samples: &[u32]) -> f64 {
        let (mut g, mut h) = (0.0, 0.0);
        for &s in samples {
            g += self.g[s as usize];
            h += self.h[s as usize];
        }
        if h + self.lambda > 0.0 {
            -self.learning_rate * g / (h + self.lambda)
        } else {
            0.0
        }
    }
}

impl GbmParams {
    fn validate(&self) -> Result<(), FitError> {
        use FitError::Config;
        let unit = |v: f64| v > 0.0 && v <= 1.0;
        if self.n_trees == 0 {
            return Err(Config("n_trees must be at least 1".into()));
        }
        if !(self.learning_rate > 0.0 && self.learning_rate.is_finite()) {
            return Err(Config("learning_rate must be positive".into()));
        }
        if !(self.lambda >= 0.0 && self.lambda.is_finite()) {
            return Err(Config("lambda must be non-negative".into()));
        }
        if !(self.gamma >= 0.0 && self.gamma.is_finite()) {
            return Err(Config("gamma must be non-negative".into()));
        }
        if !(self.min_child_weight >= 0.0 && self.min_child_weight.is_finite()) {
            return Err(Config("min_child_weight must be non-negative".into()));
        }
        if self.min_leaf == 0 {
            return Err(Config("min_leaf must be at least 1".into()));
        }
        if !unit(self.subsample) || !unit(self.colsample) {
            return Err(Config("subsample and colsample must be in (0, 1]".into()));
        }
        if let Some(es) = &self.early_stopping {
            if !(es.validation_fraction > 0.0 && es.validation_fraction < 1.0) {
                return Err(Config("validation_fraction must be in (0, 1)".into()));
            }
            if es.patience == 0 {
                return Err(Config("patience must be at least 1".into()));
            }
        }
        Ok(())
    }
}

impl GradientBoosting {
    /// The fit; `awake` keeps the pool's threads ready for the short parallel sections of
    /// growing each tree.
    fn fit_impl(
        &self,
        x: MatRef<'_>,
        y: &[f64],
        w: Option<&[f64]>,
        awake: &Awake<'_, '_>,
    ) -> Result<GbmModel, FitError> {
        let p = &self.params;
        p.validate()?;
        crate::check_training(x, y, w)?;
        let n = x.nrows();
        let mapper = BinMapper::fit(x, p.max_bins)?;
        let data = mapper.transform(x)?;
        let wt = |i: usize| w.map_or(1.0, |w| w[i]);

        // train / validation split
        let mut rows: Vec<u32> = (0..n as u32).collect();
        let mut valid: Vec<u32> = Vec::new();
        if let Some(es) = &p.early_stopping
            && n >= 2
        {
            let mut r = SplitMix64::stream(p.seed, u64::MAX);
            r.shuffle(&mut rows);
            let nv = ((es.validation_fraction * n as f64).round() as usize).clamp(1, n - 1);
            valid = rows.split_off(n - nv);
            rows.sort_unstable();
            valid.sort_unstable();
        }
        let (sw, swy) = rows.iter().fold((0.0, 0.0), |(a, b), &i| {
            let i = i as usize;
            (a + wt(i), b + wt(i) * y[i])
        });
        let base = if sw > 0.0 { swy / sw } else { 0.0 };
        let mut pred = vec![base; n];
        let mut g = vec![0.0; n];
        // the hessians of squared loss are the weights, the same in every round
        let h: Vec<f64> = (0..n).map(wt).collect();
        let nf = x.ncols();
        let all_features: Vec<usize> = (0..nf).collect();
        let tree_params = TreeParams {
            max_depth: p.max_depth,
            min_leaf: p.min_leaf,
            min_split: 2 * p.min_leaf,
            balance: 0.0,
            mtry: None,
            min_gain: p.gamma,
        };
        let mut trees: Vec<Tree> = Vec::with_capacity(p.n_trees);
        let mut mark = vec![false; n];
        let mut valid_loss = Vec::new();
        let mut best = (f64::INFINITY, 0usize);
        for m in 0..p.n_trees {
            awake.keep();
            let mut rng = SplitMix64::stream(p.seed, m as u64);
            // the gradients of all rows (only those of the tree's samples are read)
            g.par_chunks_mut(GRAD_CHUNK)
                .enumerate()
                .for_each(|(c, gc)| {
                    for (j, gi) in gc.iter_mut().enumerate() {
                        let i = c * GRAD_CHUNK + j;
                        *gi = wt(i) * (pred[i] - y[i]);
                    }
                });
            let sample: Vec<u32> = if p.subsample < 1.0 {
                let k = ((p.subsample * rows.len() as f64).round() as usize).max(1);
                // the drawn rows in increasing order (what sorting them gives, in O(n))
                let drawn = rng.choose(&rows, k);
                for &i in &drawn {
                    mark[i as usize] = true;
                }
                let mut s = Vec::with_capacity(k);
                for &i in &rows {
                    if std::mem::take(&mut mark[i as usize]) {
                        s.push(i);
                    }
                }
                s
            } else {
                rows.clone()
            };
            let feats: Option<Vec<usize>> = (p.colsample < 1.0).then(|| {
                let k = ((p.colsample * nf as f64).round() as usize).max(1);
                rng.choose(&all_features, k)
            });
            let rule = GradRule {
                g: &g,
                h: &h,
                unit_h: w.is_none(),
                lambda: p.lambda,
                min_child_weight: p.min_child_weight,
                learning_rate: p.learning_rate,
            };
            let tree = grow_tree_parallel(
                &mapper,
                &data,
                &rule,
                &sample,
                &tree_params,
                &GrowOptions {
                    features: feats.as_deref(),
                    estimation: None,
                    keep_leaf_samples: true,
                },
                &mut rng,
            );
            // the rows the tree was grown on already sit in their leaves (the engine's
            // partition is the routing rule); only the others, if any, walk down the tree
            let vals = tree.leaf_values();
            let others = sample.len() < n;
            for (l, &v) in vals.iter().enumerate() {
                for &s in tree.leaf_samples(l) {
                    pred[s as usize] += v;
                    mark[s as usize] = others;
                }
            }
            if others {
                for (i, (pi, seen)) in pred.iter_mut().zip(&mut mark).enumerate() {
                    if !std::mem::take(seen) {
                        *pi += vals[tree.leaf_of_binned(&data, i)];
                    }
                }
            }
            trees.push(tree.without_leaf_samples());
            if let Some(es) = &p.early_stopping
                && !valid.is_empty()
            {
                let (num, den) = valid.iter().fold((0.0, 0.0), |(a, b), &i| {
                    let i = i as usize;
                    (a + wt(i) * (pred[i] - y[i]).powi(2), b + wt(i))
                });
                let loss = if den > 0.0 { num / den } else { 0.0 };
                valid_loss.push(loss);
                if loss < best.0 {
                    best = (loss, m);
                } else if m - best.1 >= es.patience {
                    break;
                }
            }
        }
        if !valid_loss.is_empty() {
            trees.truncate(best.1 + 1);
        }
        Ok(GbmModel {
            base,
            trees,
            n_features: nf,
            valid_loss,
        })
    }
}

impl Regressor for GradientBoosting {
    type Model = GbmModel;
    fn name(&self) -> String {
        "gradient_boosting".into()
    }
    fn fit(&self, x: MatRef<'_>, y: &[f64]) -> Result<GbmModel, FitError> {
        crate::awake::with_pool_awake(|awake| self.fit_impl(x, y, None, awake))
    }
    fn fit_weighted(
        &self,
        x: MatRef<'_>,
        y: &[f64],
        weights: &[f64],
    ) -> Result<GbmModel, FitError> {
        crate::awake::with_pool_awake(|awake| self.fit_impl(x, y, Some(weights), awake))
    }
}
