//! Generalised random forest for the partially linear moment (paper eqs. 12–13).
//!
//! Given residuals ỹ, T̃ and effect modifiers X, the forest solves
//! E[(ỹ − θ(x) T̃) T̃ | X = x] = 0 (eq. 12) with forest weights α_i(x) (the similarity
//! kernel K_x of eq. 13): θ(x) = Σ α_i T̃_i ỹ_i / Σ α_i T̃_i².
//!
//! grf-style construction (Athey, Tibshirani & Wager 2019), in grf's decomposition of a
//! forest into a relabelling, a splitting and a prediction strategy:
//! * the forest is cautraj-learn's ([`cautraj_learn::forest::Forest`]): it draws the little
//!   bags (each group of trees a half-sample of the rows, each tree of the group a subsample
//!   of `sample_fraction · n` rows of that half without replacement), the honesty split of
//!   every tree (one part chooses the splits, the other fills the leaves) — with the
//!   grf-style ChaCha8 draws [`Draws::ChaCha`] — and grows the trees on its histogram engine
//!   (X binned once per forest: ≤ 255 quantile bins per column, exact splits below 255
//!   distinct values, quantile thresholds above);
//! * relabelling and splitting, the [`SplitRule`] below: at every node the moment is
//!   relabelled into pseudo-outcomes ρ_i = T̃_i (ỹ_i − θ_P T̃_i) (the gradient of eq. 12 at
//!   the parent's θ_P) and the CART split maximising Σ_children (Σ ρ)² / n_child is chosen,
//!   with a minimum leaf size and a balance rule (each child gets at least `alpha` of the
//!   parent's rows);
//! * prediction, the [`PredictionStrategy`] below: every tree keeps the means of T̃ỹ and T̃²
//!   over the honest samples of each leaf (and, for the local-linear estimate, of T̃²x, T̃ỹx
//!   and T̃²x²), so that θ(x) = Σ α T̃ỹ / Σ α T̃² (eq. 13) is a mean over trees; its
//!   variance is the between-group variance of the per-group moment, minus the within-group
//!   Monte-Carlo part (debiased to stay positive), over the squared Jacobian Σ α T̃² —
//!   pointwise normal intervals. Out of bag, a row uses the groups whose half-sample
//!   excludes it.

use cautraj_core::MatRef;
use cautraj_learn::binning::{BinMapper, MAX_BINS};
use cautraj_learn::forest::{Draws, Forest, ForestParams, PredictionStrategy, Sampling};
use cautraj_learn::tree::{Node, NodeStats, SplitRule, Tree, TreeParams};
use rand::RngExt;
use rand::seq::SliceRandom;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::CausalError;
use crate::linalg::{norm_quantile, rng};

/// Forest settings (grf names where they exist).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ForestConfig {
    /// Total number of trees (rounded up to a multiple of `group_size`). The pointwise
    /// intervals need many: the little-bag variance is estimated from `n_trees / group_size`
    /// groups, and a noisy variance estimate makes intervals too narrow where it comes out
    /// small. On the 880-row benchmark table (5 seeds) the mean interval coverage was 0.900
    /// with 400 trees, 0.911 with 1000, 0.919 with 2000 and 0.922 with 4000 (before the
    /// debiased little-bag variance); 1000 with the debiased variance gives
    /// 0.915 at 2.5 times the fit time of 400 (grf's default is 2000).
    pub n_trees: usize,
    /// Trees per little bag (≥ 2 for variance estimates).
    pub group_size: usize,
    /// Minimum number of split-half rows per leaf.
    pub min_leaf: usize,
    /// Rows per tree as a fraction of n (at most 0.5 with groups: drawn from a half-sample).
    pub sample_fraction: f64,
    /// Candidate features per split; `None` = min(⌈√p⌉ + 20, p) as in grf.
    pub mtry: Option<usize>,
    pub honesty: bool,
    /// Fraction of a tree's subsample that chooses splits when honest.
    pub honesty_fraction: f64,
    /// Balance rule: each child keeps at least this fraction of its parent's rows.
    pub alpha: f64,
    pub max_depth: usize,
    /// Two-sided level of the pointwise intervals.
    pub level: f64,
    /// Local-linear correction of the leaf estimate (one effect modifier only; `None`:
    /// grf's local-constant estimate θ(x) = Σα T̃ỹ / Σα T̃²). With `Some(λ)`, θ(x) is the
    /// intercept of the forest-weighted least squares ỹ ≈ T̃ (θ + β (x_i − x)) with the
    /// ridge penalty λ · Σα T̃² · Var(x) on the slope β (Friedberg et al., local linear
    /// forests): it removes the first-order bias of local averaging where the effect has a
    /// slope at the edges of X or where X is unevenly dense. With several effect modifiers
    /// the local-constant estimate is used.
    pub local_linear: Option<f64>,
}

impl Default for ForestConfig {
    fn default() -> Self {
        Self {
            n_trees: 1000,
            group_size: 2,
            min_leaf: 5,
            sample_fraction: 0.35,
            mtry: None,
            honesty: true,
            honesty_fraction: 0.5,
            alpha: 0.05,
            max_depth: 24,
            level: 0.95,
            local_linear: None,
        }
    }
}

/// One honest tree of the engine with the leaf means of T̃ỹ and T̃² over its estimation rows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct CausalTree {
    tree: Tree,
    /// Per leaf of `tree`: (mean T̃ỹ, mean T̃²).
    moments: Vec<(f64, f64)>,
    /// Local-linear forests only, per leaf: (mean T̃²x, mean T̃ỹx, mean T̃²x²).
    #[serde(default)]
    ll_moments: Vec<[f64; 3]>,
    /// With a single effect modifier the leaves are intervals of x: the sorted split
    /// thresholds and the moments of each interval (`cuts.len() + 1` of them), so a row is
    /// located by a binary search over a contiguous array instead of a walk down the tree.
    cuts: Vec<f64>,
    interval_moments: Vec<(f64, f64)>,
    #[serde(default)]
    interval_ll: Vec<[f64; 3]>,
    /// Interval of each bin of the forest's bin mapper (one effect modifier only): a value
    /// `v` lies in interval `#{cuts < v}`, and a cut `c = edge[b_c]` is below `v` exactly
    /// when `b_c < bin(v)`, so binned rows need no search.
    bin_interval: Vec<u16>,
}

impl CausalTree {
    fn new(
        tree: Tree,
        moments: Vec<(f64, f64)>,
        ll_moments: Vec<[f64; 3]>,
        one_feature_bins: Option<usize>,
    ) -> Self {
        /// In-order walk: leaves left to right, a node's threshold (and bin) between its
        /// subtrees.
        fn walk(tree: &Tree, i: usize, cuts: &mut Vec<(f64, u8)>, leaves: &mut Vec<usize>) {
            match &tree.nodes()[i] {
                Node::Leaf { leaf } => leaves.push(*leaf as usize),
                Node::Split {
                    threshold,
                    bin,
                    left,
                    right,
                    ..
                } => {
                    walk(tree, *left as usize, cuts, leaves);
                    cuts.push((*threshold, *bin));
                    walk(tree, *right as usize, cuts, leaves);
                }
            }
        }
        let (mut cuts, mut leaves) = (Vec::new(), Vec::new());
        if one_feature_bins.is_some() {
            walk(&tree, tree.root(), &mut cuts, &mut leaves);
        }
        // thresholds of a one-feature tree increase left to right; anything else keeps the walk
        let intervals = one_feature_bins.is_some()
            && cuts.windows(2).all(|w| w[0].0 < w[1].0 && w[0].1 < w[1].1)
            && cuts.len() < usize::from(u16::MAX);
        let (interval_moments, interval_ll, bin_interval) = if intervals {
            let bins = one_feature_bins.unwrap_or(0);
            let table = (0..bins)
                .map(|b| cuts.partition_point(|c| usize::from(c.1) < b) as u16)
                .collect();
            let ll = if ll_moments.is_empty() {
                Vec::new()
            } else {
                leaves.iter().map(|&l| ll_moments[l]).collect()
            };
            (leaves.iter().map(|&l| moments[l]).collect(), ll, table)
        } else {
            cuts.clear();
            (Vec::new(), Vec::new(), Vec::new())
        };
        Self {
            tree,
            moments,
            ll_moments,
            cuts: cuts.into_iter().map(|c| c.0).collect(),
            interval_moments,
            interval_ll,
            bin_interval,
        }
    }
    /// Index of the row's leaf: into `interval_moments` when `.1`, else into `moments`.
    fn leaf_index(&self, bin: Option<u8>, x: &[f64]) -> (usize, bool) {
        match bin {
            Some(b) if !self.bin_interval.is_empty() => {
                (usize::from(self.bin_interval[usize::from(b)]), true)
            }
            _ if !self.interval_moments.is_empty() => {
                let v = x[0];
                let k = if v.is_nan() {
                    self.cuts.len()
                } else {
                    self.cuts.partition_point(|&c| c < v)
                };
                (k, true)
            }
            _ => (self.tree.leaf_of(x), false),
        }
    }
    /// The local-linear moments of the row's leaf (local-linear forests only).
    fn leaf_ll(&self, bin: Option<u8>, x: &[f64]) -> [f64; 3] {
        match self.leaf_index(bin, x) {
            (k, true) => self.interval_ll[k],
            (k, false) => self.ll_moments[k],
        }
    }
    fn leaf(&self, x: &[f64]) -> (f64, f64) {
        if !self.interval_moments.is_empty() {
            let v = x[0];
            let k = if v.is_nan() {
                self.cuts.len()
            } else {
                self.cuts.partition_point(|&c| c < v)
            };
            return self.interval_moments[k];
        }
        self.moments[self.tree.leaf_of(x)]
    }
    /// [`CausalTree::leaf`] of a row given its bin under the forest's mapper (`None` for NaN).
    fn leaf_binned(&self, bin: Option<u8>, x: &[f64]) -> (f64, f64) {
        match bin {
            Some(b) if !self.bin_interval.is_empty() => {
                self.interval_moments[usize::from(self.bin_interval[usize::from(b)])]
            }
            _ => self.leaf(x),
        }
    }
}

/// The split rule of eq. 12 on the engine: at every node the samples are relabelled into
/// the pseudo-outcomes ρ_i = T̃_i (ỹ_i − θ_P T̃_i) (the gradient of the moment at the
/// parent's θ_P = Σ T̃ỹ / Σ T̃²), and a split is worth Σ_children (Σ ρ)² / n_child minus the
/// parent's (Σ ρ)² / n (the CART criterion on ρ).
struct MomentRule<'a> {
    yr: &'a [f64],
    tr: &'a [f64],
}

impl SplitRule for MomentRule<'_> {
    fn n_stats(&self) -> usize {
        1
    }
    fn relabel_per_node(&self) -> bool {
        true
    }
    fn relabel(&self, samples: &[u32], out: &mut [f64]) -> bool {
        let (mut sa, mut sb) = (0.0, 0.0);
        for &i in samples {
            let (t, y) = (self.tr[i as usize], self.yr[i as usize]);
            sa += t * y;
            sb += t * t;
        }
        if sb <= 0.0 {
            return false;
        }
        let theta_p = sa / sb;
        for (o, &i) in out.iter_mut().zip(samples) {
            let (t, y) = (self.tr[i as usize], self.yr[i as usize]);
            *o = t * (y - theta_p * t);
        }
        true
    }
    fn split_gain(&self, p: NodeStats<'_>, l: NodeStats<'_>, r: NodeStats<'_>) -> Option<f64> {
        self.split_gain_given(self.parent_term(p), p, l, r)
    }
    fn parent_term(&self, p: NodeStats<'_>) -> f64 {
        p.sums[0] * p.sums[0] / p.count as f64
    }
    fn split_gain_given(
        &self,
        parent: f64,
        _p: NodeStats<'_>,
        l: NodeStats<'_>,
        r: NodeStats<'_>,
    ) -> Option<f64> {
        let sq = |s: NodeStats<'_>| s.sums[0] * s.sums[0] / s.count as f64;
        // a relative tolerance keeps rounding noise from making splits of a flat moment
        Some(sq(l) + sq(r) - parent - 1e-14 * parent.abs())
    }
    fn leaf_value(&self, samples: &[u32]) -> f64 {
        let (a, b) = leaf_moments(self, samples);
        if b > 0.0 { a / b } else { 0.0 }
    }
}

/// Means of T̃ỹ and T̃² over a leaf's estimation rows (the pieces of θ(x), eq. 13).
fn leaf_moments(rule: &MomentRule<'_>, rows: &[u32]) -> (f64, f64) {
    if rows.is_empty() {
        return (0.0, 0.0);
    }
    let (mut a, mut b) = (0.0, 0.0);
    for &i in rows {
        let (t, y) = (rule.tr[i as usize], rule.yr[i as usize]);
        a += t * y;
        b += t * t;
    }
    let n = rows.len() as f64;
    (a / n, b / n)
}

/// Means of T̃²x, T̃ỹx and T̃²x² over a leaf's estimation rows (the local-linear pieces).
fn leaf_ll_moments(rule: &MomentRule<'_>, x: &[f64], rows: &[u32]) -> [f64; 3] {
    if rows.is_empty() {
        return [0.0; 3];
    }
    let mut m = [0.0; 3];
    for &i in rows {
        let i = i as usize;
        let (t, y, v) = (rule.tr[i], rule.yr[i], x[i]);
        m[0] += t * t * v;
        m[1] += t * y * v;
        m[2] += t * t * v * v;
    }
    let n = rows.len() as f64;
    m.map(|v| v / n)
}

/// One row's (θ, se, Jacobian).
type RowPrediction = (f64, f64, f64);

/// A fitted causal forest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CausalForest {
    cfg: ForestConfig,
    p: usize,
    /// The trees with their leaf moments, their little-bag groups and the groups'
    /// half-samples (for out-of-bag prediction), on the bins of X they were grown on.
    forest: Forest<CausalTree>,
    /// Local-linear forests: the training variance of the effect modifier (scales the
    /// slope penalty).
    #[serde(default)]
    x_var: f64,
}

/// Pointwise forest predictions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ForestPrediction {
    pub theta: Vec<f64>,
    pub se: Vec<f64>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    /// Forest estimate of E[T̃² | X = x] (the Jacobian of the moment).
    pub jacobian: Vec<f64>,
}

impl CausalForest {
    /// Grows the forest on effect modifiers `x` and residuals `y_res`, `t_res`.
    pub fn fit(
        x: MatRef<'_>,
        y_res: &[f64],
        t_res: &[f64],
        cfg: &ForestConfig,
        seed: u64,
    ) -> Result<Self, CausalError> {
        let mut forests = Self::fit_leaf_sizes(x, y_res, t_res, cfg, &[cfg.min_leaf], seed)?;
        Ok(forests.pop().expect("one leaf size, one forest"))
    }

    /// One forest per minimum leaf size in `min_leaf`, all with the settings of `cfg`
    /// otherwise: each equals, bit for bit, `fit` with that leaf size (the leaf size does
    /// not enter the sampling), but the binning of X, the half-samples, the subsamples and
    /// the honesty splits are drawn once and shared — what a tuning grid over leaf sizes
    /// needs.
    pub fn fit_leaf_sizes(
        x: MatRef<'_>,
        y_res: &[f64],
        t_res: &[f64],
        cfg: &ForestConfig,
        min_leaf: &[usize],
        seed: u64,
    ) -> Result<Vec<Self>, CausalError> {
        let n = x.nrows();
        if y_res.len() != n || t_res.len() != n {
            return Err(CausalError::Shape(format!(
                "forest: {n} rows of X, {} outcome and {} treatment residuals",
                y_res.len(),
                t_res.len()
            )));
        }
        if x.ncols() == 0 {
            return Err(CausalError::Config(
                "forest needs at least one effect modifier".into(),
            ));
        }
        if !x.all_finite() || !y_res.iter().chain(t_res).all(|v| v.is_finite()) {
            return Err(CausalError::NonFinite {
                column: "forest input".into(),
                row: 0,
            });
        }
        let g = cfg.group_size.max(1);
        if cfg.n_trees == 0
            || min_leaf.is_empty()
            || min_leaf.contains(&0)
            || !(cfg.sample_fraction > 0.0 && cfg.sample_fraction <= 1.0)
        {
            return Err(CausalError::Config(
                "forest: n_trees, min_leaf ≥ 1 and sample_fraction in (0, 1]".into(),
            ));
        }
        let unit = |v: f64| v > 0.0 && v < 1.0;
        if !unit(cfg.level) || !unit(cfg.honesty_fraction) {
            return Err(CausalError::Config(
                "forest: level and honesty_fraction in (0, 1)".into(),
            ));
        }
        let half = if g > 1 { n / 2 } else { n };
        let need = if cfg.honesty { 4 } else { 2 };
        if n < need.max(2 * g) || half < need {
            return Err(CausalError::TooFewRows {
                got: n,
                need: need.max(2 * g) * 2,
            });
        }
        let n_groups = cfg.n_trees.div_ceil(g);
        let mapper = BinMapper::fit(x, MAX_BINS).map_err(|e| CausalError::Config(e.to_string()))?;
        let binned = mapper
            .transform(x)
            .map_err(|e| CausalError::Config(e.to_string()))?;
        let rule = MomentRule {
            yr: y_res,
            tr: t_res,
        };
        if cfg
            .local_linear
            .is_some_and(|l| !(l >= 0.0 && l.is_finite()))
        {
            return Err(CausalError::Config(
                "forest: local_linear penalty must be finite and ≥ 0".into(),
            ));
        }
        // the local-linear moments need the (single) effect modifier of every row
        let ll_x: Option<Vec<f64>> =
            (cfg.local_linear.is_some() && x.ncols() == 1).then(|| x.column(0));
        let x_var = ll_x.as_deref().map_or(0.0, crate::linalg::sd).powi(2);
        let p = x.ncols();
        let mtry = cfg
            .mtry
            .unwrap_or_else(|| ((p as f64).sqrt().ceil() as usize + 20).min(p))
            .clamp(1, p);
        let cfgs: Vec<ForestConfig> = min_leaf
            .iter()
            .map(|&ml| ForestConfig {
                min_leaf: ml,
                ..cfg.clone()
            })
            .collect();
        let params: Vec<TreeParams> = cfgs
            .iter()
            .map(|c| TreeParams {
                max_depth: c.max_depth,
                min_leaf: c.min_leaf,
                min_split: 2 * c.min_leaf,
                balance: c.alpha.clamp(0.0, 0.5),
                mtry: (mtry < p).then_some(mtry),
                min_gain: 0.0,
            })
            .collect();
        let forest = ForestParams {
            n_trees: n_groups * g,
            sampling: Sampling::Subsample {
                fraction: cfg.sample_fraction,
            },
            honesty: cfg.honesty.then_some(cfg.honesty_fraction),
            ci_group_size: g,
            // (the trees grow with the settings of `params`, one forest each)
            tree: params[0].clone(),
            max_bins: MAX_BINS,
            seed,
            keep_leaf_samples: true,
            clusters: None,
            draws: Draws::ChaCha,
        };
        let strategy = MomentStrategy {
            rule: &rule,
            ll_x: ll_x.as_deref(),
            one_feature_bins: (p == 1).then(|| binned.n_bins(0)),
        };
        let forests = Forest::fit_binned_with(&mapper, &binned, &rule, &forest, &params, &strategy)
            .map_err(|e| CausalError::Config(e.to_string()))?;
        Ok(cfgs
            .into_iter()
            .zip(forests)
            .map(|(c, forest)| Self {
                cfg: c,
                p,
                forest,
                x_var,
            })
            .collect())
    }

    pub fn n_trees(&self) -> usize {
        self.forest.n_trees()
    }
    /// The slope penalty when the forest predicts local-linearly (one effect modifier and
    /// [`ForestConfig::local_linear`] set).
    fn local_linear(&self) -> Option<f64> {
        self.cfg.local_linear.filter(|_| self.has_local_linear())
    }
    fn has_local_linear(&self) -> bool {
        self.p == 1 && self.forest.trees().iter().all(|t| !t.ll_moments.is_empty())
    }
    pub fn mean_leaves(&self) -> f64 {
        let trees = self.forest.trees();
        trees.iter().map(|t| t.tree.n_leaves() as f64).sum::<f64>() / trees.len().max(1) as f64
    }

    /// θ(x) with pointwise intervals for new rows (all trees).
    pub fn predict(&self, x: MatRef<'_>) -> Result<ForestPrediction, CausalError> {
        self.predict_impl(x, false, true, self.local_linear())
    }

    /// θ(x) for new rows without intervals, local-linear with penalty `ll` (when the forest
    /// has the local-linear moments, see [`ForestConfig::local_linear`]) or local-constant
    /// (`None`): what a tuning grid compares.
    pub fn predict_theta_with(
        &self,
        x: MatRef<'_>,
        ll: Option<f64>,
    ) -> Result<ForestPrediction, CausalError> {
        let ll = ll.filter(|_| self.has_local_linear());
        self.predict_impl(x, false, false, ll)
    }

    /// Out-of-bag θ(x_i) for the training rows: row i uses only the groups whose
    /// half-sample excludes it (honest out-of-sample effects and variances).
    pub fn predict_oob(&self, x: MatRef<'_>) -> Result<ForestPrediction, CausalError> {
        self.check_training_rows(x)?;
        self.predict_impl(x, true, true, self.local_linear())
    }

    fn check_training_rows(&self, x: MatRef<'_>) -> Result<(), CausalError> {
        if x.nrows() != self.forest.n_train() {
            return Err(CausalError::Shape(format!(
                "out-of-bag prediction needs the {} training rows, got {}",
                self.forest.n_train(),
                x.nrows()
            )));
        }
        Ok(())
    }

    /// [`CausalForest::predict_oob`] without the little-bag variances: θ and the Jacobian
    /// only (bit-identical to those of `predict_oob`; `se` is zero and the intervals are
    /// points). What a statistic of θ alone needs, e.g. the doubly robust ATE of a placebo
    /// refit.
    pub fn predict_oob_theta(&self, x: MatRef<'_>) -> Result<ForestPrediction, CausalError> {
        self.check_training_rows(x)?;
        self.predict_impl(x, true, false, self.local_linear())
    }

    fn predict_impl(
        &self,
        x: MatRef<'_>,
        oob: bool,
        variance: bool,
        local_linear: Option<f64>,
    ) -> Result<ForestPrediction, CausalError> {
        if x.ncols() != self.p {
            return Err(CausalError::Shape(format!(
                "forest fitted on {} columns, got {}",
                self.p,
                x.ncols()
            )));
        }
        // one effect modifier, not out of bag: a row's prediction depends on its bin only
        // (every tree looks its leaf up by bin), so predict one row per bin and copy
        if !oob
            && local_linear.is_none()
            && self.p == 1
            && x.nrows() > 32
            && self
                .forest
                .trees()
                .iter()
                .all(|t| !t.bin_interval.is_empty())
        {
            let mut rep_of_bin = [usize::MAX; 256];
            let mut reps: Vec<usize> = Vec::new();
            let mut which: Vec<usize> = Vec::with_capacity(x.nrows());
            for i in 0..x.nrows() {
                let v = x.row(i)[0];
                if v.is_nan() {
                    which.push(reps.len());
                    reps.push(i);
                    continue;
                }
                let b = usize::from(self.forest.mapper().bin_of(0, v));
                if rep_of_bin[b] == usize::MAX {
                    rep_of_bin[b] = reps.len();
                    reps.push(i);
                }
                which.push(rep_of_bin[b]);
            }
            if 2 * reps.len() <= x.nrows() {
                let p = self.predict_impl(x.select_rows(&reps).as_ref(), false, variance, None)?;
                let spread = |v: &[f64]| which.iter().map(|&r| v[r]).collect::<Vec<f64>>();
                return Ok(ForestPrediction {
                    theta: spread(&p.theta),
                    lower: spread(&p.lower),
                    upper: spread(&p.upper),
                    se: spread(&p.se),
                    jacobian: spread(&p.jacobian),
                });
            }
        }
        let z = norm_quantile(0.5 + self.cfg.level / 2.0);
        let out = if oob && self.oob_by_bin_applies(local_linear) {
            self.oob_by_bin(x, variance)
        } else {
            self.predict_rows(x, oob, variance, local_linear)
        };
        let theta: Vec<f64> = out.iter().map(|o| o.0).collect();
        let se: Vec<f64> = out.iter().map(|o| o.1).collect();
        Ok(ForestPrediction {
            lower: theta.iter().zip(&se).map(|(t, s)| t - z * s).collect(),
            upper: theta.iter().zip(&se).map(|(t, s)| t + z * s).collect(),
            jacobian: out.iter().map(|o| o.2).collect(),
            theta,
            se,
        })
    }

    /// Whether [`CausalForest::oob_by_bin`] can serve an out-of-bag prediction: one effect
    /// modifier, the local-constant estimate, every tree's leaves indexed by bin, and whole
    /// groups.
    fn oob_by_bin_applies(&self, local_linear: Option<f64>) -> bool {
        let g = self.cfg.group_size.max(1);
        local_linear.is_none()
            && self.p == 1
            && self.forest.n_trees() == self.forest.n_groups() * g
            && self
                .forest
                .trees()
                .iter()
                .all(|t| !t.bin_interval.is_empty())
    }

    /// Out-of-bag (θ, se, Jacobian) of the training rows with one effect modifier, per bin.
    ///
    /// A tree's leaf moment depends only on the row's bin, so per bin each group is reduced
    /// once to the sums the little-bag variance needs (its mean moments and the within-group
    /// squares around a per-bin reference θ₀), and a row adds up the sums of the groups it
    /// is out of bag for. With ψ = a − θ b and m_g the group mean of ψ, both
    /// Σ_g m_g² and Σ_g Σ_t (ψ_t − m_g)² are quadratics in d = θ − θ₀, so one pass over the
    /// groups gives every row its own θ and variance (the same quantities as the row-by-row
    /// [`little_bag_variance`], up to rounding). Expanding around θ₀ (close to every row's
    /// θ) keeps the quadratics free of cancellation.
    fn oob_by_bin(&self, x: MatRef<'_>, variance: bool) -> Vec<RowPrediction> {
        let g = self.cfg.group_size.max(1);
        let mapper = self.forest.mapper();
        let nb = mapper.n_bins(0);
        // rows by bin; NaN rows (one leaf per tree, reached by the tree walk) get bin `nb`
        let mut rows_of: Vec<Vec<usize>> = vec![Vec::new(); nb + 1];
        for i in 0..x.nrows() {
            let v = x.row(i)[0];
            let b = if v.is_nan() {
                nb
            } else {
                usize::from(mapper.bin_of(0, v)).min(nb - 1)
            };
            rows_of[b].push(i);
        }
        /// Per group: mean a, mean b, m₀ = ā − θ₀ b̄, and with p_t = (a_t − ā) − θ₀ (b_t − b̄),
        /// q_t = b_t − b̄: Σ p², Σ p q, Σ q².
        #[derive(Clone, Copy, Default)]
        struct GroupSums {
            a: f64,
            b: f64,
            m0: f64,
            pp: f64,
            pq: f64,
            qq: f64,
        }
        /// What a row accumulates over its groups.
        #[derive(Clone, Copy, Default)]
        struct RowSums {
            k: usize,
            a: f64,
            b: f64,
            m: f64,
            mm: f64,
            mb: f64,
            bb: f64,
            pp: f64,
            pq: f64,
            qq: f64,
        }
        impl RowSums {
            fn add(&mut self, s: &GroupSums) {
                self.k += 1;
                self.a += s.a;
                self.b += s.b;
                self.m += s.m0;
                self.mm += s.m0 * s.m0;
                self.mb += s.m0 * s.b;
                self.bb += s.b * s.b;
                self.pp += s.pp;
                self.pq += s.pq;
                self.qq += s.qq;
            }
        }
        let per_bin: Vec<Vec<(usize, RowPrediction)>> = rows_of
            .par_iter()
            .enumerate()
            .filter(|(_, rows)| !rows.is_empty())
            .map(|(b, rows)| {
                let bin = (b < nb).then_some(b as u8);
                let xrow = x.row(rows[0]);
                let moments: Vec<(f64, f64)> = self
                    .forest
                    .trees()
                    .iter()
                    .map(|t| t.leaf_binned(bin, xrow))
                    .collect();
                let (sa, sb) = moments
                    .iter()
                    .fold((0.0, 0.0), |(sa, sb), m| (sa + m.0, sb + m.1));
                let theta0 = if sb > 0.0 { sa / sb } else { 0.0 };
                let groups: Vec<GroupSums> = moments
                    .chunks_exact(g)
                    .map(|c| {
                        let a = c.iter().map(|m| m.0).sum::<f64>() / g as f64;
                        let bm = c.iter().map(|m| m.1).sum::<f64>() / g as f64;
                        let mut s = GroupSums {
                            a,
                            b: bm,
                            m0: a - theta0 * bm,
                            ..Default::default()
                        };
                        for m in c {
                            let q = m.1 - bm;
                            let p = (m.0 - a) - theta0 * q;
                            s.pp += p * p;
                            s.pq += p * q;
                            s.qq += q * q;
                        }
                        s
                    })
                    .collect();
                let mut acc = vec![RowSums::default(); rows.len()];
                let mut all = RowSums::default();
                for (gi, s) in groups.iter().enumerate() {
                    all.add(s);
                    for (r, &i) in acc.iter_mut().zip(rows) {
                        if !self.forest.in_half(gi, i) {
                            r.add(s);
                        }
                    }
                }
                rows.iter()
                    .zip(&acc)
                    .map(|(&i, r)| {
                        // every group saw this row (tiny forests): fall back to all trees
                        let r = if r.k == 0 { &all } else { r };
                        let k = r.k as f64;
                        let bbar = (r.b / k).max(1e-300);
                        let theta = (r.a / k) / bbar;
                        let var = if variance && g > 1 && r.k >= 2 {
                            let d = theta - theta0;
                            let overall = (r.m - d * r.b) / k;
                            let between = ((r.mm - 2.0 * d * r.mb + d * d * r.bb) / k
                                - overall * overall)
                                .max(0.0);
                            let within = ((r.pp - 2.0 * d * r.pq + d * d * r.qq)
                                / ((g - 1) as f64 * k))
                                .max(0.0);
                            debiased_variance(between, within / g as f64, r.k) / (bbar * bbar)
                        } else {
                            0.0
                        };
                        (i, (theta, var.max(0.0).sqrt(), bbar))
                    })
                    .collect()
            })
            .collect();
        let mut out = vec![(0.0, 0.0, 0.0); x.nrows()];
        for (i, o) in per_bin.into_iter().flatten() {
            out[i] = o;
        }
        out
    }

    /// Row-by-row (θ, se, Jacobian): every row looks up its leaf in every tree it may use.
    fn predict_rows(
        &self,
        x: MatRef<'_>,
        oob: bool,
        variance: bool,
        local_linear: Option<f64>,
    ) -> Vec<RowPrediction> {
        let g = self.cfg.group_size.max(1);
        // rows in chunks, trees in the outer loop of a chunk (one tree's nodes stay in cache
        // while it routes the chunk's rows); per row the trees are then read in tree order
        const CHUNK: usize = 128;
        let trees = self.forest.trees();
        let nt = trees.len();
        let n_groups = self.forest.n_groups();
        (0..x.nrows().div_ceil(CHUNK))
            .into_par_iter()
            .flat_map_iter(|c| {
                let (lo, hi) = (c * CHUNK, ((c + 1) * CHUNK).min(x.nrows()));
                let mut leaf = vec![(0.0, 0.0); (hi - lo) * nt];
                let mut leaf_ll = vec![
                    [0.0; 3];
                    if local_linear.is_some() {
                        (hi - lo) * nt
                    } else {
                        0
                    }
                ];
                // one effect modifier: bin the chunk's rows once, trees look their bins up
                let bins: Vec<Option<u8>> = (lo..hi)
                    .map(|i| {
                        let v = x.row(i)[0];
                        (self.p == 1 && !v.is_nan()).then(|| self.forest.mapper().bin_of(0, v))
                    })
                    .collect();
                for (ti, t) in trees.iter().enumerate() {
                    for i in lo..hi {
                        leaf[(i - lo) * nt + ti] = t.leaf_binned(bins[i - lo], x.row(i));
                    }
                    if local_linear.is_some() {
                        for i in lo..hi {
                            leaf_ll[(i - lo) * nt + ti] = t.leaf_ll(bins[i - lo], x.row(i));
                        }
                    }
                }
                let mut stats: Vec<(f64, f64)> = Vec::with_capacity(nt);
                let mut stats_ll: Vec<[f64; 3]> = Vec::new();
                (lo..hi)
                    .map(|i| {
                        let row = &leaf[(i - lo) * nt..(i - lo + 1) * nt];
                        let row_ll = if local_linear.is_some() {
                            &leaf_ll[(i - lo) * nt..(i - lo + 1) * nt]
                        } else {
                            &leaf_ll[..0]
                        };
                        stats.clear();
                        stats_ll.clear();
                        let mut groups = 0usize;
                        for gi in 0..n_groups {
                            if oob && self.forest.in_half(gi, i) {
                                continue;
                            }
                            groups += 1;
                            let r = gi * g..(gi * g + g).min(nt);
                            stats.extend_from_slice(&row[r.clone()]);
                            if local_linear.is_some() {
                                stats_ll.extend_from_slice(&row_ll[r]);
                            }
                        }
                        if stats.is_empty() {
                            // every group saw this row (tiny forests): fall back to all trees
                            stats.extend_from_slice(row);
                            stats_ll.extend_from_slice(row_ll);
                            groups = n_groups;
                        }
                        let x0 = x.row(i)[0];
                        if let Some(lambda) = local_linear
                            && !x0.is_nan()
                        {
                            let (theta, var, bbar) = local_linear_estimate(
                                &stats,
                                &stats_ll,
                                x0,
                                lambda * self.x_var,
                                (variance && g > 1 && groups >= 2).then_some(g),
                            );
                            return (theta, var.max(0.0).sqrt(), bbar);
                        }
                        let m = stats.len() as f64;
                        let abar = stats.iter().map(|s| s.0).sum::<f64>() / m;
                        let bbar = stats.iter().map(|s| s.1).sum::<f64>() / m;
                        let bbar = bbar.max(1e-300);
                        let theta = abar / bbar;
                        let var = if variance && g > 1 && groups >= 2 {
                            little_bag_variance(&stats, g, theta) / (bbar * bbar)
                        } else {
                            0.0
                        };
                        (theta, var.max(0.0).sqrt(), bbar)
                    })
                    .collect::<Vec<_>>()
            })
            .collect()
    }
}

/// The local-linear forest estimate at `x0` from the used trees' leaf moments: θ and the
/// slope β solve the forest-weighted normal equations of ỹ ≈ T̃ (θ + β (x − x0)),
///
/// ```text
/// [ S_b   S_c      ] [θ]   [S_a]      S_b = mean T̃²,  S_c = mean T̃²(x − x0),
/// [ S_c   S_f + λ' ] [β] = [S_e],     S_f = mean T̃²(x − x0)², S_a = mean T̃ỹ,
///                                      S_e = mean T̃ỹ(x − x0),  λ' = `penalty` · S_b,
/// ```
///
/// (the means over trees of the leaf means, i.e. the forest weights α of eq. 13). Returns
/// (θ, Var θ, S_b); the variance is the (1, 1) element of M⁻¹ V M⁻ᵀ with V the little-bag
/// covariance of the per-tree estimating equations (`groups` = trees per bag, `None`: no
/// variance). A singular system falls back to the local-constant θ = S_a / S_b.
fn local_linear_estimate(
    stats: &[(f64, f64)],
    stats_ll: &[[f64; 3]],
    x0: f64,
    penalty: f64,
    groups: Option<usize>,
) -> (f64, f64, f64) {
    // per tree: the centred moments
    let centred = |t: usize| {
        let (a, b) = stats[t];
        let [c, e, f] = stats_ll[t];
        (a, b, c - x0 * b, e - x0 * a, f - 2.0 * x0 * c + x0 * x0 * b)
    };
    let mut sums = [0.0; 5];
    for t in 0..stats.len() {
        let (a, b, c, e, f) = centred(t);
        for (s, v) in sums.iter_mut().zip([a, b, c, e, f]) {
            *s += v;
        }
    }
    let m = stats.len() as f64;
    let [sa, sb, sc, se, sf] = sums.map(|v| v / m);
    let sb = sb.max(1e-300);
    let sf = sf + penalty * sb;
    let det = sb * sf - sc * sc;
    // (also catches a NaN determinant)
    let solvable = det > 1e-12 * sb * sf.abs().max(1e-300);
    if !solvable {
        let theta = sa / sb;
        let var = groups.map_or(0.0, |g| little_bag_variance(stats, g, theta) / (sb * sb));
        return (theta, var, sb);
    }
    let theta = (sa * sf - sc * se) / det;
    let beta = (sb * se - sc * sa) / det;
    let Some(g) = groups else {
        return (theta, 0.0, sb);
    };
    // per-tree estimating equations ψ_t = (a − θ b − β c, e − θ c − β f) (centred moments)
    let psi = |t: usize| {
        let (a, b, c, e, f) = centred(t);
        (a - theta * b - beta * c, e - theta * c - beta * f)
    };
    let ng = stats.len() / g;
    if ng < 2 {
        return (theta, 0.0, sb);
    }
    let gm: Vec<(f64, f64)> = (0..ng)
        .map(|k| {
            let (mut u, mut v) = (0.0, 0.0);
            for t in k * g..(k + 1) * g {
                let p = psi(t);
                u += p.0;
                v += p.1;
            }
            (u / g as f64, v / g as f64)
        })
        .collect();
    let ou = gm.iter().map(|p| p.0).sum::<f64>() / ng as f64;
    let ov = gm.iter().map(|p| p.1).sum::<f64>() / ng as f64;
    let mut between = [0.0; 3];
    for p in &gm {
        let (du, dv) = (p.0 - ou, p.1 - ov);
        between[0] += du * du;
        between[1] += du * dv;
        between[2] += dv * dv;
    }
    let mut within = [0.0; 3];
    for (k, p) in gm.iter().enumerate() {
        for t in k * g..(k + 1) * g {
            let q = psi(t);
            let (du, dv) = (q.0 - p.0, q.1 - p.1);
            within[0] += du * du;
            within[1] += du * dv;
            within[2] += dv * dv;
        }
    }
    let between = between.map(|v| v / ng as f64);
    let within = within.map(|v| v / (ng * (g - 1)) as f64);
    // Var θ = first row of M⁻¹ applied to V: r = (sf, −sc) / det
    let (r0, r1) = (sf / det, -sc / det);
    let quad = |v: [f64; 3]| r0 * r0 * v[0] + 2.0 * r0 * r1 * v[1] + r1 * r1 * v[2];
    let corrected = quad([
        between[0] - within[0] / g as f64,
        between[1] - within[1] / g as f64,
        between[2] - within[2] / g as f64,
    ]);
    let var = if corrected > 0.0 {
        corrected
    } else {
        quad(between)
    };
    (theta, var, sb)
}

/// Bootstrap of little bags on the moment ψ_b = a_b − θ b_b of each tree, grouped in
/// consecutive runs of `g` trees: between-group variance minus the within-group Monte-Carlo
/// share, debiased to stay positive ([`debiased_variance`]).
fn little_bag_variance(stats: &[(f64, f64)], g: usize, theta: f64) -> f64 {
    let ng = stats.len() / g;
    if ng < 2 {
        return 0.0;
    }
    let psi = |s: &(f64, f64)| s.0 - theta * s.1;
    let groups = || stats.chunks_exact(g);
    let group_mean = |c: &[(f64, f64)]| c.iter().map(psi).sum::<f64>() / g as f64;
    let overall = groups().map(group_mean).sum::<f64>() / ng as f64;
    let between = groups()
        .map(|c| (group_mean(c) - overall).powi(2))
        .sum::<f64>()
        / ng as f64;
    let within = groups()
        .map(|c| {
            let m = group_mean(c);
            c.iter().map(|s| (psi(s) - m).powi(2)).sum::<f64>() / (g - 1) as f64
        })
        .sum::<f64>()
        / ng as f64;
    debiased_variance(between, within / g as f64, ng)
}

/// The between-group variance corrected for the Monte-Carlo noise of finite groups, as the
/// posterior mean of the true variance `S ≥ 0` under a flat prior on `[0, ∞)`.
///
/// The plain correction `ĉ = between − noise` is unbiased but noisy: with a few hundred
/// groups it is often near zero or negative where the noise share is large, and a near-zero
/// variance gives an interval that is far too narrow. Taking `ĉ ~ N(S, se²)` with
/// `se = max(between, noise)·√(2 / groups)` (the chi-square spread of a variance estimated
/// from `groups` group means), the posterior of `S` is that normal truncated to `S ≥ 0`,
/// whose mean `ĉ + se·φ(ĉ/se) / Φ(ĉ/se)` is always positive and tends to `ĉ` when the
/// signal dominates. (The same debiasing is used by the `grf` package.)
fn debiased_variance(between: f64, noise: f64, groups: usize) -> f64 {
    let c = between - noise;
    let se = between.max(noise) * (2.0 / groups as f64).sqrt();
    if se.is_nan() || se <= 0.0 {
        return c.max(0.0);
    }
    let z = c / se;
    // Φ(z) = erfc(−z/√2)/2; for z ≪ 0 the ratio φ/Φ tends to −z (Mills), keep it finite
    let cdf = 0.5 * statrs::function::erf::erfc(-z * std::f64::consts::FRAC_1_SQRT_2);
    let pdf = (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
    if cdf < 1e-300 {
        // posterior mean of a normal truncated far in its tail: ≈ se / |z|
        return se / -z;
    }
    c + se * pdf / cdf
}

/// The causal forest's prediction strategy: every grown tree keeps the means of T̃ỹ and T̃²
/// over the honest samples of each leaf ([`leaf_moments`], the pieces of eq. 13), the
/// local-linear moments when asked for ([`leaf_ll_moments`]), and with one effect modifier
/// the leaves as intervals of x; the leaf samples themselves are dropped.
struct MomentStrategy<'a> {
    rule: &'a MomentRule<'a>,
    /// Local-linear forests: the effect modifier of every training row.
    ll_x: Option<&'a [f64]>,
    /// One effect modifier: its number of bins.
    one_feature_bins: Option<usize>,
}

impl PredictionStrategy for MomentStrategy<'_> {
    type Tree = CausalTree;
    fn precompute(&self, tree: Tree) -> CausalTree {
        let moments = (0..tree.n_leaves())
            .map(|l| leaf_moments(self.rule, tree.leaf_samples(l)))
            .collect();
        let ll = match self.ll_x {
            Some(x) => (0..tree.n_leaves())
                .map(|l| leaf_ll_moments(self.rule, x, tree.leaf_samples(l)))
                .collect(),
            None => Vec::new(),
        };
        CausalTree::new(
            tree.without_leaf_samples(),
            moments,
            ll,
            self.one_feature_bins,
        )
    }
}

/// Draws a random permutation-free subsample helper for tests and tuning folds.
pub(crate) fn fold_assignment(n: usize, k: usize, seed: u64) -> Vec<usize> {
    let mut r = rng(seed, 0xF0D, 0);
    let mut idx: Vec<usize> = (0..n).collect();
    idx.shuffle(&mut r);
    let mut fold = vec![0; n];
    for (pos, &i) in idx.iter().enumerate() {
        fold[i] = pos % k.max(1);
    }
    // randomise the fold labels' order too (keeps sizes balanced)
    let shift = r.random_range(0..k.max(1));
    fold.iter().map(|f| (f + shift) % k.max(1)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use cautraj_core::Mat;
    use rand_distr::{Distribution, StandardNormal};

    /// Residual-scale data with a step-function effect: θ(x) = 1 for x0 > 0.5, else −1.
    fn step_data(n: usize, seed: u64) -> (Mat, Vec<f64>, Vec<f64>, Vec<f64>) {
        let mut r = rng(seed, 9, 0);
        let mut x = Mat::zeros(n, 2);
        let (mut y, mut t, mut truth) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..n {
            let x0: f64 = r.random();
            let x1: f64 = r.random();
            x.set(i, 0, x0);
            x.set(i, 1, x1);
            let th = if x0 > 0.5 { 1.0 } else { -1.0 };
            let ti: f64 = StandardNormal.sample(&mut r);
            let e: f64 = StandardNormal.sample(&mut r);
            t.push(ti);
            y.push(th * ti + 0.5 * e);
            truth.push(th);
        }
        (x, y, t, truth)
    }

    #[test]
    fn learns_a_step_function_effect() {
        let (x, y, t, truth) = step_data(1200, 1);
        let cfg = ForestConfig {
            n_trees: 200,
            min_leaf: 20,
            ..ForestConfig::default()
        };
        let f = CausalForest::fit(x.as_ref(), &y, &t, &cfg, 5).unwrap();
        assert_eq!(f.n_trees(), 200);
        let p = f.predict_oob(x.as_ref()).unwrap();
        let r = crate::linalg::pearson(&p.theta, &truth);
        assert!(r > 0.9, "pearson {r}");
        // away from the step the estimate is close to the truth
        let far: Vec<usize> = (0..1200)
            .filter(|&i| (x.get(i, 0) - 0.5).abs() > 0.15)
            .collect();
        let err = far
            .iter()
            .map(|&i| (p.theta[i] - truth[i]).abs())
            .sum::<f64>()
            / far.len() as f64;
        assert!(err < 0.2, "mean abs error {err}");
        // splits concentrate on the informative feature: new points on either side
        let probe = Mat::from_row_major(2, 2, vec![0.2, 0.5, 0.8, 0.5]).unwrap();
        let q = f.predict(probe.as_ref()).unwrap();
        assert!(q.theta[0] < -0.7 && q.theta[1] > 0.7, "{:?}", q.theta);
        assert!(q.se.iter().all(|s| *s > 0.0 && s.is_finite()));
        // deterministic
        let f2 = CausalForest::fit(x.as_ref(), &y, &t, &cfg, 5).unwrap();
        assert_eq!(f, f2);
    }

    /// Residual-scale data on one coarse-grid feature (ties and empty bins):
    /// x = ⌊U · levels⌋ / per, T ~ N(0, 1), ỹ = θ(x) T + noise · N(0, 1); seeded by
    /// (`seed`, `stream`).
    fn grid_data(
        n: usize,
        seed: u64,
        stream: u64,
        levels: f64,
        per: f64,
        noise: f64,
        theta: impl Fn(f64) -> f64,
    ) -> (Mat, Vec<f64>, Vec<f64>) {
        let mut r = rng(seed, 9, stream);
        let mut x = Mat::zeros(n, 1);
        let (mut y, mut t) = (Vec::new(), Vec::new());
        for i in 0..n {
            let x0 = (r.random::<f64>() * levels).floor() / per;
            x.set(i, 0, x0);
            let ti: f64 = StandardNormal.sample(&mut r);
            let e: f64 = StandardNormal.sample(&mut r);
            t.push(ti);
            y.push(theta(x0) * ti + noise * e);
        }
        (x, y, t)
    }

    /// The leaf sizes of a tuning grid grown together equal separate fits bit for bit; the
    /// variance-free out-of-bag prediction has the same θ and Jacobian; a one-feature tree
    /// finds the same interval from a row's bin as from its raw value.
    #[test]
    fn shared_sampling_and_bin_lookups_change_nothing() {
        let n = 600;
        let (x, y, t) = grid_data(n, 4, 1, 40.0, 4.0, 0.5, |x0| 1.0 + (x0 > 5.0) as u8 as f64);
        let cfg = ForestConfig {
            n_trees: 20,
            ..ForestConfig::default()
        };
        let sizes = [5, 20, 50];
        let many = CausalForest::fit_leaf_sizes(x.as_ref(), &y, &t, &cfg, &sizes, 3).unwrap();
        for (f, &ml) in many.iter().zip(&sizes) {
            let one = CausalForest::fit(
                x.as_ref(),
                &y,
                &t,
                &ForestConfig {
                    min_leaf: ml,
                    ..cfg.clone()
                },
                3,
            )
            .unwrap();
            assert_eq!(f, &one);
        }
        let f = &many[0];
        let full = f.predict_oob(x.as_ref()).unwrap();
        let lean = f.predict_oob_theta(x.as_ref()).unwrap();
        assert_eq!(full.theta, lean.theta);
        assert_eq!(full.jacobian, lean.jacobian);
        assert!(full.se.iter().any(|s| *s > 0.0));
        // bins against raw values, including values between, on and beyond the edges
        assert!(
            f.forest
                .trees()
                .iter()
                .all(|tr| !tr.bin_interval.is_empty())
        );
        let probes = (-8..=48)
            .map(|k| k as f64 / 4.0 - 0.125)
            .chain([0.0, 2.5, 1e9, -1e9]);
        for v in probes {
            let b = Some(f.forest.mapper().bin_of(0, v));
            for tr in f.forest.trees() {
                assert_eq!(tr.leaf_binned(b, &[v]), tr.leaf(&[v]), "value {v}");
            }
        }
        let nan = [f64::NAN];
        let t0 = &f.forest.trees()[0];
        assert_eq!(t0.leaf_binned(None, &nan), t0.leaf(&nan));
        // prediction of many rows (one per bin, then copied) equals row by row, NaN included
        let mut xp = x.clone();
        xp.set(7, 0, f64::NAN);
        let cfg_g = ForestConfig {
            n_trees: 20,
            group_size: 2,
            ..ForestConfig::default()
        };
        let fg = CausalForest::fit(x.as_ref(), &y, &t, &cfg_g, 3).unwrap();
        for forest in [f, &fg] {
            let all = forest.predict(xp.as_ref()).unwrap();
            assert!(all.se.iter().any(|s| *s > 0.0) || forest.cfg.group_size == 1);
            for i in 0..n {
                let one = forest
                    .predict(xp.as_ref().select_rows(&[i]).as_ref())
                    .unwrap();
                assert_eq!(
                    (
                        one.theta[0].to_bits(),
                        one.se[0].to_bits(),
                        one.jacobian[0].to_bits()
                    ),
                    (
                        all.theta[i].to_bits(),
                        all.se[i].to_bits(),
                        all.jacobian[i].to_bits()
                    ),
                    "row {i}"
                );
                assert_eq!(one.lower[0].to_bits(), all.lower[i].to_bits());
                assert_eq!(one.upper[0].to_bits(), all.upper[i].to_bits());
            }
        }
    }

    /// The per-bin out-of-bag path equals the row-by-row one up to rounding: θ, se and the
    /// Jacobian, with ties, a tiny forest whose rows were seen by every group, and θ alone
    /// (training rows are never NaN: the fit rejects them).
    #[test]
    fn out_of_bag_by_bin_equals_row_by_row() {
        let n = 500;
        let (x, y, t) = grid_data(n, 6, 3, 60.0, 6.0, 0.7, |x0| 0.5 + x0.min(5.0) / 5.0);
        for (trees, g) in [(200, 2), (40, 4), (2, 2), (30, 1)] {
            let cfg = ForestConfig {
                n_trees: trees,
                group_size: g,
                min_leaf: 10,
                ..ForestConfig::default()
            };
            let f = CausalForest::fit(x.as_ref(), &y, &t, &cfg, 2).unwrap();
            assert!(f.oob_by_bin_applies(None), "{trees} trees");
            for variance in [true, false] {
                let fast = f.oob_by_bin(x.as_ref(), variance);
                let slow = f.predict_rows(x.as_ref(), true, variance, None);
                for (i, (a, b)) in fast.iter().zip(&slow).enumerate() {
                    let close =
                        |u: f64, v: f64| (u - v).abs() <= 1e-9 * (1.0 + u.abs().max(v.abs()));
                    assert!(
                        close(a.0, b.0) && close(a.1, b.1) && close(a.2, b.2),
                        "{trees} trees, group {g}, row {i}: {a:?} vs {b:?}"
                    );
                }
                if variance && g > 1 && trees > 2 {
                    // rows out of bag for fewer than two groups have no variance
                    let positive = fast.iter().filter(|o| o.1 > 0.0 && o.1.is_finite()).count();
                    assert!(
                        positive as f64 > 0.95 * n as f64,
                        "{trees} trees: {positive}"
                    );
                }
            }
            // the public path takes the per-bin route and keeps θ-only equal to θ
            let full = f.predict_oob(x.as_ref()).unwrap();
            let lean = f.predict_oob_theta(x.as_ref()).unwrap();
            assert_eq!(full.theta, lean.theta);
            assert_eq!(full.jacobian, lean.jacobian);
        }
    }

    /// The debiased little-bag variance is positive, never below the plain correction, and
    /// tends to it when the signal dominates.
    #[test]
    fn debiased_variance_is_positive_and_tends_to_the_plain_correction() {
        // signal dominates: the plain correction
        let v = debiased_variance(1.0, 0.1, 400);
        assert!((v - 0.9).abs() < 1e-12, "{v}");
        // noise swamps the signal: still positive, and at least the plain correction
        for (between, noise) in [(1.0, 1.0), (1.0, 2.0), (0.5, 0.6), (1e-3, 1.0), (0.0, 1.0)] {
            let v = debiased_variance(between, noise, 200);
            assert!(v > 0.0 && v.is_finite(), "{between} {noise}: {v}");
            assert!(v >= between - noise, "{between} {noise}: {v}");
        }
        // at ĉ = 0 the posterior mean of a half-normal: se·√(2/π)
        let se = 1.0 * (2.0f64 / 50.0).sqrt();
        let v = debiased_variance(1.0, 1.0, 50);
        assert!(
            (v - se * (2.0 / std::f64::consts::PI).sqrt()).abs() < 1e-12,
            "{v}"
        );
        // monotone in the between-group variance
        let vs: Vec<f64> = (0..20)
            .map(|k| debiased_variance(k as f64 * 0.1, 1.0, 100))
            .collect();
        assert!(vs.windows(2).all(|w| w[0] < w[1]), "{vs:?}");
        // no noise and no signal: zero
        assert_eq!(debiased_variance(0.0, 0.0, 10), 0.0);
    }

    /// A linear effect θ(x) = 2x on x ~ U(0, 1): the local-constant forest flattens the
    /// slope at the edges of X; the local-linear estimate removes much of that bias (edge
    /// RMSE 0.060 vs 0.094, coverage 0.80 vs 0.77), and tends to the local-constant one as
    /// the penalty grows.
    #[test]
    fn local_linear_removes_the_edge_bias_of_a_sloped_effect() {
        let mut r = rng(8, 9, 2);
        let n = 2000;
        let mut x = Mat::zeros(n, 1);
        let (mut y, mut t, mut truth) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..n {
            let x0: f64 = r.random();
            x.set(i, 0, x0);
            let ti: f64 = StandardNormal.sample(&mut r);
            let e: f64 = StandardNormal.sample(&mut r);
            t.push(ti);
            y.push(2.0 * x0 * ti + 0.5 * e);
            truth.push(2.0 * x0);
        }
        let lc_cfg = ForestConfig {
            n_trees: 200,
            min_leaf: 50,
            ..ForestConfig::default()
        };
        let ll_cfg = ForestConfig {
            local_linear: Some(0.1),
            ..lc_cfg.clone()
        };
        let lc = CausalForest::fit(x.as_ref(), &y, &t, &lc_cfg, 2).unwrap();
        let ll = CausalForest::fit(x.as_ref(), &y, &t, &ll_cfg, 2).unwrap();
        let (plc, pll) = (
            lc.predict_oob(x.as_ref()).unwrap(),
            ll.predict_oob(x.as_ref()).unwrap(),
        );
        // the same trees: the local-constant estimate of the local-linear forest is lc's
        assert_eq!(
            ll.predict_theta_with(x.as_ref(), None).unwrap().theta,
            lc.predict_theta_with(x.as_ref(), None).unwrap().theta
        );
        let edge: Vec<usize> = (0..n)
            .filter(|&i| (x.get(i, 0) - 0.5).abs() > 0.4)
            .collect();
        let rmse = |p: &ForestPrediction, rows: &[usize]| {
            (rows
                .iter()
                .map(|&i| (p.theta[i] - truth[i]).powi(2))
                .sum::<f64>()
                / rows.len() as f64)
                .sqrt()
        };
        let (e_lc, e_ll) = (rmse(&plc, &edge), rmse(&pll, &edge));
        assert!(
            e_ll < 0.7 * e_lc,
            "edge RMSE: local-linear {e_ll}, local-constant {e_lc}"
        );
        let cover = |p: &ForestPrediction| {
            (0..n)
                .filter(|&i| p.lower[i] <= truth[i] && truth[i] <= p.upper[i])
                .count() as f64
                / n as f64
        };
        // pointwise intervals of both ignore the smoothing bias; less bias, better coverage
        let (c_lc, c_ll) = (cover(&plc), cover(&pll));
        assert!(
            c_ll > c_lc && c_ll > 0.75,
            "coverage: local-linear {c_ll}, local-constant {c_lc}"
        );
        assert!(pll.se.iter().all(|s| s.is_finite() && *s > 0.0));
        // a huge penalty pins the slope at zero: the local-constant estimate
        let flat = CausalForest::fit(
            x.as_ref(),
            &y,
            &t,
            &ForestConfig {
                local_linear: Some(1e12),
                ..lc_cfg.clone()
            },
            2,
        )
        .unwrap()
        .predict_oob(x.as_ref())
        .unwrap();
        for i in 0..n {
            assert!((flat.theta[i] - plc.theta[i]).abs() < 1e-6, "row {i}");
        }
        // configuration errors
        let bad = ForestConfig {
            local_linear: Some(-1.0),
            ..lc_cfg
        };
        assert!(CausalForest::fit(x.as_ref(), &y, &t, &bad, 2).is_err());
    }

    #[test]
    fn intervals_cover_on_repeated_draws() {
        // constant effect θ = 0.5: the pointwise interval at a fixed probe covers it in
        // most seeded replications
        let probe = Mat::from_row_major(3, 1, vec![0.2, 0.5, 0.8]).unwrap();
        let (mut hit, mut total) = (0, 0);
        for rep in 0..20u64 {
            let mut r = rng(rep, 77, 0);
            let n = 400;
            let mut x = Mat::zeros(n, 1);
            let (mut y, mut t) = (Vec::new(), Vec::new());
            for i in 0..n {
                let x0: f64 = r.random();
                x.set(i, 0, x0);
                let ti: f64 = StandardNormal.sample(&mut r);
                let e: f64 = StandardNormal.sample(&mut r);
                t.push(ti);
                y.push(0.5 * ti + e);
            }
            let cfg = ForestConfig {
                n_trees: 100,
                min_leaf: 20,
                ..ForestConfig::default()
            };
            let f = CausalForest::fit(x.as_ref(), &y, &t, &cfg, rep).unwrap();
            let p = f.predict(probe.as_ref()).unwrap();
            for k in 0..3 {
                total += 1;
                if p.lower[k] <= 0.5 && 0.5 <= p.upper[k] {
                    hit += 1;
                }
            }
        }
        let cov = hit as f64 / total as f64;
        assert!(cov >= 0.85, "coverage {cov}");
    }

    #[test]
    fn rejects_bad_input() {
        let x = Mat::zeros(10, 1);
        let v = vec![0.0; 10];
        assert!(CausalForest::fit(x.as_ref(), &v[..5], &v, &ForestConfig::default(), 0).is_err());
        let cfg = ForestConfig {
            n_trees: 0,
            ..ForestConfig::default()
        };
        assert!(CausalForest::fit(x.as_ref(), &v, &v, &cfg, 0).is_err());
        let mut bad = v.clone();
        bad[2] = f64::INFINITY;
        assert!(CausalForest::fit(x.as_ref(), &bad, &v, &ForestConfig::default(), 0).is_err());
        let f = CausalForest::fit(
            x.as_ref(),
            &v,
            &v,
            &ForestConfig {
                n_trees: 4,
                min_leaf: 1,
                ..ForestConfig::default()
            },
            0,
        )
        .unwrap();
        let p = f.predict(x.as_ref()).unwrap();
        assert!(p.theta.iter().all(|t| t.is_finite()));
        assert!(f.predict(Mat::zeros(2, 3).as_ref()).is_err());
    }
}
