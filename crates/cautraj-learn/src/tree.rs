//! The histogram tree engine shared by gradient boosting, random forests and (in
//! `cautraj-causal`) the generalised random forest.
//!
//! A tree is grown from
//! - a [`BinnedMatrix`] (features quantised by a [`BinMapper`], ≤ 255 bins),
//! - a list of sample indices (rows of that matrix; duplicates allowed, e.g. a bootstrap),
//! - a [`SplitRule`], which owns the targets and decides what a split is worth, and
//! - [`TreeParams`] limits (depth, leaf size, balance, features per split, minimum gain).
//!
//! Split search accumulates, per feature and bin, a sample count plus the rule's
//! `n_stats()` sufficient statistics; candidate splits "bin ≤ b" are scored from prefix sums.
//! When the labels do not change between nodes (`relabel_per_node() == false`) and every
//! feature is a candidate, only the smaller child's histogram is built and the larger
//! child's is the parent's minus it (histogram subtraction). Nodes with fewer than 128
//! samples sort their samples per feature instead of scanning all bins; both paths consider
//! exactly the same candidate splits.
//!
//! Honesty: when [`GrowOptions::estimation`] is given, the tree structure is chosen on
//! `samples` and the leaves are then populated with the estimation samples; leaves left empty
//! are pruned (the parent is replaced by its other child, as grf does). The populating
//! samples of every leaf can be kept ([`GrowOptions::keep_leaf_samples`]) and read back with
//! [`Tree::leaf_samples`], which is what forest weights need.

use serde::{Deserialize, Serialize};

use crate::binning::{BinMapper, BinnedMatrix};
use crate::rng::SplitMix64;

/// Nodes with fewer samples than this use the sort-based split search.
const SMALL_NODE: usize = 128;
/// Histogram builds with at least this many (sample, feature) pairs run on rayon.
const PAR_WORK: usize = 1 << 15;
/// Sibling subtrees are grown in parallel (by [`grow_tree_parallel`]) when both children
/// have at least this many (sample, feature) pairs.
const PAR_SUBTREE: usize = 1 << 13;
/// Leaf values are computed on rayon (by [`grow_tree_parallel`]) for trees of at least this
/// many populating samples.
const PAR_LEAVES: usize = 4096;
/// Nodes of at least this many samples are partitioned in two halves on rayon (by
/// [`grow_tree_parallel`]).
const PAR_PARTITION: usize = 4096;
thread_local! {
    /// Histogram buffers left over by the thread's previous tree (all of one width).
    static HIST_POOL: std::cell::RefCell<Vec<Vec<f64>>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Flag marking right-child entries while `partition` computes new positions.
const RIGHT: u32 = 1 << 31;

/// Aggregated statistics of a set of samples: how many (with multiplicity) and the sums of
/// the rule's per-sample statistics (`sums.len() == n_stats()`).
#[derive(Debug, Clone, Copy)]
pub struct NodeStats<'a> {
    pub count: usize,
    pub sums: &'a [f64],
}

/// Splitting rule + relabeling + leaf estimate: the pluggable part of the engine
/// (grf's `RelabelingStrategy` × `SplittingRule` × leaf prediction).
///
/// The rule owns whatever per-sample data it needs (targets, gradients, residuals, weights)
/// and is addressed by sample index (a row of the training matrix).
///
/// # Example: a causal-forest style rule (grf's instrumental/causal relabeling)
///
/// At every node the samples are relabeled with the influence function of the local
/// moment `E[(ỹ − θ T̃) T̃] = 0`, `ρ_i = (T̃_i − T̄)((ỹ_i − ȳ) − θ_P (T̃_i − T̄)) / Var(T̃)`,
/// and the split maximises the between-children variance of ρ, i.e.
/// `S_L²/n_L + S_R²/n_R` with `S` the sum of ρ. The honest leaves are kept so that forest
/// weights `α_i(x)` give `θ(x) = Σ α_i T̃_i ỹ_i / Σ α_i T̃_i²`.
///
/// ```
/// use cautraj_core::Mat;
/// use cautraj_learn::tree::{NodeStats, SplitRule};
/// use cautraj_learn::forest::{Forest, ForestParams, Sampling};
///
/// struct CausalRule { y: Vec<f64>, t: Vec<f64> }
///
/// impl SplitRule for CausalRule {
///     fn n_stats(&self) -> usize { 1 }
///     fn relabel_per_node(&self) -> bool { true }
///     fn relabel(&self, samples: &[u32], out: &mut [f64]) -> bool {
///         let n = samples.len() as f64;
///         let tm = samples.iter().map(|&i| self.t[i as usize]).sum::<f64>() / n;
///         let ym = samples.iter().map(|&i| self.y[i as usize]).sum::<f64>() / n;
///         let (mut stt, mut sty) = (0.0, 0.0);
///         for &i in samples {
///             let (dt, dy) = (self.t[i as usize] - tm, self.y[i as usize] - ym);
///             stt += dt * dt;
///             sty += dt * dy;
///         }
///         if stt <= 1e-12 { return false; } // no treatment variation: make a leaf
///         let theta = sty / stt;
///         let var = stt / n;
///         for (o, &i) in out.iter_mut().zip(samples) {
///             let (dt, dy) = (self.t[i as usize] - tm, self.y[i as usize] - ym);
///             *o = dt * (dy - theta * dt) / var;
///         }
///         true
///     }
///     fn split_gain(&self, p: NodeStats, l: NodeStats, r: NodeStats) -> Option<f64> {
///         let sq = |s: NodeStats| s.sums[0] * s.sums[0] / s.count as f64;
///         Some(sq(l) + sq(r) - sq(p))
///     }
///     fn leaf_value(&self, samples: &[u32]) -> f64 {
///         // local θ from the leaf's (honest) samples; forests use weights instead
///         let (mut stt, mut sty) = (0.0, 0.0);
///         for &i in samples {
///             stt += self.t[i as usize] * self.t[i as usize];
///             sty += self.t[i as usize] * self.y[i as usize];
///         }
///         if stt > 0.0 { sty / stt } else { 0.0 }
///     }
/// }
///
/// // toy data: θ(x) = 1 + x0
/// let n = 400;
/// let mut rng = cautraj_learn::rng::SplitMix64::new(7);
/// let x: Vec<f64> = (0..n * 2).map(|_| rng.next_f64()).collect();
/// let t: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
/// let y: Vec<f64> = (0..n).map(|i| (1.0 + x[2 * i]) * t[i] + 0.1 * rng.normal()).collect();
/// let xm = Mat::from_row_major(n, 2, x).unwrap();
///
/// let params = ForestParams {
///     n_trees: 40,
///     sampling: Sampling::Subsample { fraction: 0.4 },
///     honesty: Some(0.5),      // half of each subsample splits, the other half fills leaves
///     ci_group_size: 2,        // little bags: trees come in pairs sharing a half-sample
///     keep_leaf_samples: true, // needed for `weights`
///     seed: 42,
///     ..ForestParams::default()
/// };
/// let rule = CausalRule { y: y.clone(), t: t.clone() };
/// let forest = Forest::fit(xm.as_ref(), &rule, &params).unwrap();
///
/// // forest weights α_i(x) over training rows, then θ(x) = Σα T̃ ỹ / Σα T̃²
/// let x0 = [0.9, 0.5];
/// let w = forest.weights(&x0);
/// let (num, den) = w.iter().fold((0.0, 0.0), |(a, b), &(i, wi)| {
///     (a + wi * t[i as usize] * y[i as usize], b + wi * t[i as usize] * t[i as usize])
/// });
/// let theta = num / den;
/// assert!((theta - 1.9).abs() < 0.5, "{theta}");
/// // per-tree access for little-bag variance: forest.leaf_samples_of(&x0) yields (tree, members)
/// assert_eq!(forest.leaf_samples_of(&x0).count(), 40);
/// ```
pub trait SplitRule: Sync {
    /// Number of per-sample statistics summed into each histogram bin.
    fn n_stats(&self) -> usize;

    /// `false` (default): `relabel` is called once per tree on the root samples and the
    /// engine may use histogram subtraction. `true`: `relabel` is called at every node with
    /// that node's samples (grf-style relabeling); histograms are rebuilt per node.
    fn relabel_per_node(&self) -> bool {
        false
    }

    /// Writes `n_stats()` statistics per sample into `out` (`out.len() == samples.len() *
    /// n_stats()`, sample-major). Returning `false` turns the node into a leaf.
    fn relabel(&self, samples: &[u32], out: &mut [f64]) -> bool;

    /// Improvement of splitting `parent` into `left` and `right`; `None` when the split is not
    /// admissible (e.g. a minimum child weight). Larger is better; a split is only made if its
    /// gain exceeds [`TreeParams::min_gain`].
    fn split_gain(
        &self,
        parent: NodeStats<'_>,
        left: NodeStats<'_>,
        right: NodeStats<'_>,
    ) -> Option<f64>;

    /// Value of a leaf populated by `samples` (the estimation samples of an honest tree).
    /// Must be finite, also for an empty slice.
    fn leaf_value(&self, samples: &[u32]) -> f64;

    /// Index of a statistic that is exactly `1.0` for every sample, so that its sums are the
    /// sample counts (e.g. unit hessians of squared loss). The engine then keeps no separate
    /// count channel in its histograms. An optimisation only: the counts are the same exact
    /// integers either way. The default is `None`.
    fn count_statistic(&self) -> Option<usize> {
        None
    }

    /// Optional fast path of the split search: the parent-only part of
    /// [`SplitRule::split_gain`], computed once per node before its candidate splits are
    /// scored with [`SplitRule::split_gain_given`]. The default computes nothing.
    fn parent_term(&self, parent: NodeStats<'_>) -> f64 {
        let _ = parent;
        0.0
    }

    /// [`SplitRule::split_gain`] given the node's [`SplitRule::parent_term`] (what the engine
    /// calls). Overriding it together with `parent_term` is an optimisation only: it must
    /// return exactly what `split_gain` returns. The default calls `split_gain`.
    fn split_gain_given(
        &self,
        parent_term: f64,
        parent: NodeStats<'_>,
        left: NodeStats<'_>,
        right: NodeStats<'_>,
    ) -> Option<f64> {
        let _ = parent_term;
        self.split_gain(parent, left, right)
    }
}

/// Growth limits of one tree.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TreeParams {
    /// Maximum depth (root = depth 0).
    pub max_depth: usize,
    /// Minimum number of (splitting) samples in each child.
    pub min_leaf: usize,
    /// Nodes with fewer samples are not split.
    pub min_split: usize,
    /// Balance limit: each child keeps at least this fraction of its parent's samples
    /// (grf's `alpha`; 0 disables).
    pub balance: f64,
    /// Number of candidate features drawn per node (`None`: all allowed features).
    pub mtry: Option<usize>,
    /// A split is made only if its gain is strictly larger than this.
    pub min_gain: f64,
}

impl Default for TreeParams {
    fn default() -> Self {
        Self {
            max_depth: 64,
            min_leaf: 1,
            min_split: 2,
            balance: 0.0,
            mtry: None,
            min_gain: 0.0,
        }
    }
}

impl TreeParams {
    pub(crate) fn validate(&self) -> Result<(), cautraj_core::FitError> {
        use cautraj_core::FitError::Config;
        if self.min_leaf == 0 {
            return Err(Config("min_leaf must be at least 1".into()));
        }
        if !(0.0..=0.5).contains(&self.balance) {
            return Err(Config(format!(
                "balance must be in [0, 0.5], got {}",
                self.balance
            )));
        }
        if self.mtry == Some(0) {
            return Err(Config("mtry must be at least 1".into()));
        }
        if !self.min_gain.is_finite() {
            return Err(Config("min_gain must be finite".into()));
        }
        Ok(())
    }
}

/// Per-tree growth options beyond the limits.
#[derive(Debug, Clone, Default)]
pub struct GrowOptions<'a> {
    /// Features the tree may split on (`None`: all). Used for column subsampling.
    pub features: Option<&'a [usize]>,
    /// Honest estimation samples: populate the leaves with these instead of the splitting
    /// samples, pruning leaves that receive none.
    pub estimation: Option<&'a [u32]>,
    /// Keep the populating samples of each leaf (for [`Tree::leaf_samples`]).
    pub keep_leaf_samples: bool,
}

/// A node of a fitted tree. `Split` sends `x[feature] <= threshold` (equivalently
/// `bin <= bin`) to `left`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Node {
    Split {
        feature: u32,
        bin: u8,
        threshold: f64,
        left: u32,
        right: u32,
    },
    Leaf {
        leaf: u32,
    },
}

/// A fitted tree.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tree {
    nodes: Vec<Node>,
    root: u32,
    leaf_values: Vec<f64>,
    leaf_counts: Vec<u32>,
    leaf_offsets: Vec<u32>,
    leaf_members: Vec<u32>,
}

impl Tree {
    /// A tree with one leaf.
    pub fn constant(value: f64) -> Self {
        Self {
            nodes: vec![Node::Leaf { leaf: 0 }],
            root: 0,
            leaf_values: vec![value],
            leaf_counts: vec![0],
            leaf_offsets: Vec::new(),
            leaf_members: Vec::new(),
        }
    }

    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }
    pub fn root(&self) -> usize {
        self.root as usize
    }
    pub fn n_leaves(&self) -> usize {
        self.leaf_values.len()
    }
    /// Depth of the deepest leaf.
    pub fn depth(&self) -> usize {
        let mut best = 0;
        let mut stack = vec![(self.root, 0usize)];
        while let Some((i, d)) = stack.pop() {
            match &self.nodes[i as usize] {
                Node::Leaf { .. } => best = best.max(d),
                Node::Split { left, right, .. } => {
                    stack.push((*left, d + 1));
                    stack.push((*right, d + 1));
                }
            }
        }
        best
    }

    /// Leaf reached by the raw feature row `x`. A missing feature (row shorter than the
    /// training width) or NaN goes right.
    pub fn leaf_of(&self, x: &[f64]) -> usize {
        let mut i = self.root as usize;
        loop {
            match &self.nodes[i] {
                Node::Leaf { leaf } => return *leaf as usize,
                Node::Split {
                    feature,
                    threshold,
                    left,
                    right,
                    ..
                } => {
                    let v = x.get(*feature as usize).copied().unwrap_or(f64::NAN);
                    i = if v <= *threshold { *left } else { *right } as usize;
                }
            }
        }
    }

    /// Leaf reached by row `row` of a binned matrix (same bin mapper as at fit time).
    pub fn leaf_of_binned(&self, data: &BinnedMatrix, row: usize) -> usize {
        let mut i = self.root as usize;
        loop {
            match &self.nodes[i] {
                Node::Leaf { leaf } => return *leaf as usize,
                Node::Split {
                    feature,
                    bin,
                    left,
                    right,
                    ..
                } => {
                    i = if data.get(row, *feature as usize) <= *bin {
                        *left
                    } else {
                        *right
                    } as usize;
                }
            }
        }
    }

    pub fn leaf_value(&self, leaf: usize) -> f64 {
        self.leaf_values[leaf]
    }
    pub fn leaf_values(&self) -> &[f64] {
        &self.leaf_values
    }
    /// Scales every leaf value (shrinkage).
    pub fn scale(&mut self, factor: f64) {
        for v in &mut self.leaf_values {
            *v *= factor;
        }
    }
    /// Number of populating samples of a leaf (with multiplicity).
    pub fn leaf_count(&self, leaf: usize) -> usize {
        self.leaf_counts[leaf] as usize
    }
    /// Whether the populating samples were kept.
    pub fn has_leaf_samples(&self) -> bool {
        !self.leaf_offsets.is_empty()
    }
    /// Populating samples of a leaf (training row indices, honest half if honest; with
    /// multiplicity for bootstraps). Empty unless grown with `keep_leaf_samples`.
    pub fn leaf_samples(&self, leaf: usize) -> &[u32] {
        if self.leaf_offsets.is_empty() {
            return &[];
        }
        &self.leaf_members[self.leaf_offsets[leaf] as usize..self.leaf_offsets[leaf + 1] as usize]
    }

    /// The same tree without the kept leaf samples (structure, leaf values and counts only),
    /// e.g. once per-leaf statistics have been computed from them.
    pub fn without_leaf_samples(mut self) -> Self {
        self.leaf_offsets = Vec::new();
        self.leaf_members = Vec::new();
        self
    }

    /// Prediction for a raw feature row.
    pub fn predict_row(&self, x: &[f64]) -> f64 {
        self.leaf_values[self.leaf_of(x)]
    }

    /// Features used by splits, with how often.
    pub fn split_counts(&self, n_features: usize) -> Vec<usize> {
        let mut c = vec![0; n_features];
        for n in &self.nodes {
            if let Node::Split { feature, .. } = n
                && (*feature as usize) < n_features
            {
                c[*feature as usize] += 1;
            }
        }
        c
    }
}

enum BNode {
    Split {
        feature: usize,
        bin: u8,
        left: usize,
        right: usize,
    },
    Leaf {
        lo: usize,
        hi: usize,
    },
    Pending,
}

struct Work {
    node: usize,
    lo: usize,
    hi: usize,
    depth: usize,
    hist: Option<Vec<f64>>,
    /// Small nodes: per allowed feature, the node's `(bin << 32) | position` keys in sorted
    /// order (concatenated, `n` per feature), inherited from the parent by stable partition.
    sorted: Option<Vec<u64>>,
}

/// The state of growing one tree, or one subtree of it: `samples` and `labels` are the
/// rows (and their statistics, `k` per row) from position `base` on, so that positions are
/// the same in a subtree's builder as in the whole tree's.
struct Builder<'a, 'b, R: SplitRule + ?Sized> {
    data: &'a BinnedMatrix,
    rule: &'a R,
    params: &'a TreeParams,
    k: usize,
    /// Histogram cell width: the `k` statistics plus a count unless the rule has one.
    stride: usize,
    /// Position of the count within a cell (0, or the rule's count statistic).
    count_at: usize,
    offsets: Vec<usize>,
    total_bins: usize,
    allowed: Vec<usize>,
    base: usize,
    samples: &'b mut [u32],
    labels: &'b mut [f64],
    nodes: Vec<BNode>,
    scratch_s: Vec<u32>,
    scratch_l: Vec<f64>,
    newpos: Vec<u32>,
    pool: Vec<Vec<f64>>,
}

/// Two zeroed scratch slices of length `k`, on the stack when `k <= 8`.
fn scratch_pair<'a>(
    k: usize,
    lb: &'a mut [f64; 8],
    rb: &'a mut [f64; 8],
    lv: &'a mut Vec<f64>,
    rv: &'a mut Vec<f64>,
) -> (&'a mut [f64], &'a mut [f64]) {
    if k <= 8 {
        (&mut lb[..k], &mut rb[..k])
    } else {
        *lv = vec![0.0; k];
        *rv = vec![0.0; k];
        (lv.as_mut_slice(), rv.as_mut_slice())
    }
}

/// Column sums of sample-major statistics (`out.len()` per sample), each summed in sample
/// order from 0. One and two statistics accumulate in registers.
fn sum_stats(labels: &[f64], out: &mut [f64]) {
    match out.len() {
        1 => out[0] = labels.iter().fold(0.0, |a, v| a + v),
        2 => {
            let (mut a, mut b) = (0.0, 0.0);
            for c in labels.chunks_exact(2) {
                a += c[0];
                b += c[1];
            }
            out[0] = a;
            out[1] = b;
        }
        k => {
            out.iter_mut().for_each(|s| *s = 0.0);
            for chunk in labels.chunks_exact(k.max(1)) {
                for (s, v) in out.iter_mut().zip(chunk) {
                    *s += v;
                }
            }
        }
    }
}

/// Adds one sample to a histogram cell: its count (when the cell has a count channel, the
/// cell's first slot) and its statistics.
#[inline(always)]
fn add_cell(cell: &mut [f64], labels: &[f64]) {
    let so = cell.len() - labels.len();
    if so == 1 {
        cell[0] += 1.0;
    }
    for (c, &v) in cell[so..].iter_mut().zip(labels) {
        *c += v;
    }
}

/// Stable partition of one run of entries by `col[sample] <= bin`, as
/// [`Builder::partition`] does it: the left entries are compacted in place, the right ones
/// written to `right_s` / `right_l`; returns how many went left and right.
fn split_run<const K: usize>(
    col: &[u8],
    bin: u8,
    samples: &mut [u32],
    labels: &mut [[f64; K]],
    right_s: &mut [u32],
    right_l: &mut [[f64; K]],
) -> (usize, usize) {
    let (mut w, mut r) = (0usize, 0usize);
    for pos in 0..samples.len() {
        let s = samples[pos];
        let v = labels[pos];
        let left = col[s as usize] <= bin;
        samples[w] = s;
        labels[w] = v;
        right_s[r] = s;
        right_l[r] = v;
        w += usize::from(left);
        r += usize::from(!left);
    }
    (w, r)
}

/// The build leaf (node index) reached by a row whose bin in feature `f` is `bin_of(f)`.
fn build_leaf(nodes: &[BNode], bin_of: impl Fn(usize) -> u8) -> usize {
    let mut i = 0;
    while let BNode::Split {
        feature,
        bin,
        left,
        right,
    } = &nodes[i]
    {
        i = if bin_of(*feature) <= *bin {
            *left
        } else {
            *right
        };
    }
    i
}

/// Reused buffers of [`Builder::scan_hist_k`]: per non-empty bin the left count (an exact
/// integer in an `f64`, as the histogram holds it), the left statistics and the bin; the
/// gains of the admissible candidates. The per-bin arrays have 256 slots so that an index
/// masked to a `u8` needs no bounds check.
struct ScanScratch<const K: usize> {
    nl: Box<[f64; 256]>,
    left: Box<[[f64; K]; 256]>,
    bin: Box<[u8; 256]>,
    gains: Vec<f64>,
}

impl<const K: usize> ScanScratch<K> {
    fn new() -> Self {
        Self {
            nl: Box::new([0.0; 256]),
            left: Box::new([[0.0; K]; 256]),
            bin: Box::new([0; 256]),
            gains: Vec::new(),
        }
    }
}

/// Index and value of the first maximum of `gains` (strictly larger than every earlier
/// value), `None` when every value is −∞. Callers store inadmissible and non-finite gains
/// as −∞, so this is the first finite maximum. Four interleaved lanes keep the comparisons
/// independent; each lane keeps its first maximum and ties between lanes go to the lowest
/// index, which is the first maximum of the whole slice.
fn first_max(gains: &[f64]) -> Option<(usize, f64)> {
    const L: usize = 4;
    let mut bv = [f64::NEG_INFINITY; L];
    let mut bi = [usize::MAX; L];
    let chunks = gains.chunks_exact(L);
    let rest = chunks.remainder();
    for (c, chunk) in chunks.enumerate() {
        for l in 0..L {
            let g = chunk[l];
            let take = g > bv[l];
            bv[l] = if take { g } else { bv[l] };
            bi[l] = if take { c * L + l } else { bi[l] };
        }
    }
    let base = gains.len() - rest.len();
    for (l, &g) in rest.iter().enumerate() {
        if g > bv[l] {
            bv[l] = g;
            bi[l] = base + l;
        }
    }
    let mut best: Option<(usize, f64)> = None;
    for l in 0..L {
        if bi[l] != usize::MAX && best.is_none_or(|(i, v)| bv[l] > v || (bv[l] == v && bi[l] < i)) {
            best = Some((bi[l], bv[l]));
        }
    }
    best
}

/// A gain as [`first_max`] expects it: inadmissible (`None`) and non-finite gains become −∞.
fn gain_key(g: Option<f64>) -> f64 {
    match g {
        Some(v) if v.is_finite() => v,
        _ => f64::NEG_INFINITY,
    }
}

#[derive(Clone, Copy)]
struct Best {
    gain: f64,
    feature: usize,
    bin: u8,
}

/// Grows one tree on `samples` (rows of `data`). `mapper` must be the mapper that produced
/// `data`; it supplies the raw-value thresholds. `rng` drives the per-node feature draws.
pub fn grow_tree<R: SplitRule + ?Sized>(
    mapper: &BinMapper,
    data: &BinnedMatrix,
    rule: &R,
    samples: &[u32],
    params: &TreeParams,
    opts: &GrowOptions<'_>,
    rng: &mut SplitMix64,
) -> Tree {
    grow_tree_with(mapper, data, rule, samples, params, opts, rng, false)
}

/// [`grow_tree`] with the two subtrees of large nodes grown in parallel on rayon: the same
/// tree bit for bit, whatever the thread count. Subtrees are grown in parallel only when no
/// node draws features (`mtry` unset or at least the allowed features), since the draws
/// come from one `rng` in node order. For callers that grow one tree at a time (boosting);
/// forests already keep the threads busy with whole trees.
pub fn grow_tree_parallel<R: SplitRule + ?Sized>(
    mapper: &BinMapper,
    data: &BinnedMatrix,
    rule: &R,
    samples: &[u32],
    params: &TreeParams,
    opts: &GrowOptions<'_>,
    rng: &mut SplitMix64,
) -> Tree {
    grow_tree_with(mapper, data, rule, samples, params, opts, rng, true)
}

#[allow(clippy::too_many_arguments)]
fn grow_tree_with<R: SplitRule + ?Sized>(
    mapper: &BinMapper,
    data: &BinnedMatrix,
    rule: &R,
    samples: &[u32],
    params: &TreeParams,
    opts: &GrowOptions<'_>,
    rng: &mut SplitMix64,
    parallel: bool,
) -> Tree {
    let n = samples.len();
    let mut rows = samples.to_vec();
    let mut labels = vec![0.0; n * rule.n_stats()];
    let mut b = Builder::new(data, rule, &mut rows, &mut labels, params, opts);
    b.pool = HIST_POOL.with(|p| std::mem::take(&mut *p.borrow_mut()));
    let splittable = n > 0 && (rule.relabel_per_node() || rule.relabel(b.samples, b.labels));
    if splittable {
        let draws = params.mtry.is_some_and(|m| m < b.allowed.len());
        let root = Work {
            node: 0,
            lo: 0,
            hi: n,
            depth: 0,
            hist: None,
            sorted: None,
        };
        b.grow(root, rng, parallel && !draws);
    } else {
        b.nodes[0] = BNode::Leaf { lo: 0, hi: n };
    }
    // keep the histogram buffers for the thread's next tree (large buffers would otherwise
    // be mapped, page-faulted and zeroed again for every tree of a boosted ensemble)
    let mut pool = std::mem::take(&mut b.pool);
    pool.truncate(8);
    HIST_POOL.with(|p| *p.borrow_mut() = pool);
    b.finish(mapper, opts, parallel)
}

/// Grows one tree per entry of `params` on the same `samples`, each exactly (bit for bit)
/// the tree [`grow_tree`] grows with that entry and a copy of `rng`, but sharing the work of
/// the nodes the trees have in common: relabeling, histograms and sorting run once per node
/// for all trees that reached it with the same samples, and only the split decision is made
/// per tree. This is what a tuning grid over leaf sizes needs (the trees of the different
/// sizes agree near the root, where nodes are largest).
///
/// Sharing needs per-node relabeling (no histogram subtraction) and no feature draws
/// (`mtry` unset or at least the allowed features); otherwise the trees are grown one by
/// one with [`grow_tree`].
pub fn grow_trees<R: SplitRule + ?Sized>(
    mapper: &BinMapper,
    data: &BinnedMatrix,
    rule: &R,
    samples: &[u32],
    params: &[TreeParams],
    opts: &GrowOptions<'_>,
    rng: &SplitMix64,
) -> Vec<Tree> {
    let n_allowed = allowed_features(opts, data.n_features()).len();
    let shareable = rule.relabel_per_node()
        && params.len() > 1
        && !samples.is_empty()
        && params.iter().all(|p| p.mtry.is_none_or(|m| m >= n_allowed));
    if !shareable {
        return params
            .iter()
            .map(|p| grow_tree(mapper, data, rule, samples, p, opts, &mut rng.clone()))
            .collect();
    }
    let k = rule.n_stats();
    let mut rows: Vec<Vec<u32>> = params.iter().map(|_| samples.to_vec()).collect();
    let mut labels: Vec<Vec<f64>> = params
        .iter()
        .map(|_| vec![0.0; samples.len() * k])
        .collect();
    let mut bs: Vec<Builder<'_, '_, R>> = params
        .iter()
        .zip(rows.iter_mut().zip(labels.iter_mut()))
        .map(|(p, (s, l))| Builder::new(data, rule, s, l, p, opts))
        .collect();
    bs[0].pool = HIST_POOL.with(|p| std::mem::take(&mut *p.borrow_mut()));
    grow_shared(&mut bs);
    let mut pool = std::mem::take(&mut bs[0].pool);
    pool.truncate(8);
    HIST_POOL.with(|p| *p.borrow_mut() = pool);
    bs.into_iter()
        .map(|b| b.finish(mapper, opts, false))
        .collect()
}

/// A node reached by several trees with the same samples in the same order.
struct SharedWork {
    /// (tree, node index in that tree)
    members: Vec<(usize, usize)>,
    lo: usize,
    hi: usize,
    depth: usize,
    sorted: Option<Vec<u64>>,
}

/// [`Builder::grow`] for several builders in lockstep (see [`grow_trees`]). Each tree's
/// nodes are created in the same order as by its own `grow` (depth first, left first), and
/// each tree's `samples` are partitioned exactly as its own `grow` partitions them, so every
/// builder ends in the state its own `grow` leaves. Labels are recomputed at every node
/// (per-node relabeling), so only the node's leader holds them.
fn grow_shared<R: SplitRule + ?Sized>(bs: &mut [Builder<'_, '_, R>]) {
    let k = bs[0].k;
    let mut stack = vec![SharedWork {
        members: (0..bs.len()).map(|t| (t, 0)).collect(),
        lo: 0,
        hi: bs[0].samples.len(),
        depth: 0,
        sorted: None,
    }];
    let mut parent_sums = vec![0.0; k];
    let (mut scratch1, mut scratch2) = (ScanScratch::<1>::new(), ScanScratch::<2>::new());
    let mut active: Vec<(usize, usize)> = Vec::new();
    let mut decisions: Vec<Option<(usize, u8)>> = Vec::new();
    while let Some(w) = stack.pop() {
        let n = w.hi - w.lo;
        active.clear();
        for &(t, node) in &w.members {
            let p = bs[t].params;
            if w.depth >= p.max_depth
                || n < p.min_split.max(2 * p.min_leaf)
                || bs[t].allowed.is_empty()
            {
                bs[t].nodes[node] = BNode::Leaf { lo: w.lo, hi: w.hi };
            } else {
                active.push((t, node));
            }
        }
        let Some(&(lead, _)) = active.first() else {
            continue;
        };
        let ok = {
            let b = &mut bs[lead];
            b.rule
                .relabel(&b.samples[w.lo..w.hi], &mut b.labels[w.lo * k..w.hi * k])
        };
        if !ok {
            for &(t, node) in &active {
                bs[t].nodes[node] = BNode::Leaf { lo: w.lo, hi: w.hi };
            }
            continue;
        }
        let b = &mut bs[lead];
        let cands = b.allowed.clone();
        sum_stats(&b.labels[w.lo * k..w.hi * k], &mut parent_sums);
        let (hist, sorted) = b.scan_input(w.lo, w.hi, &cands, None, w.sorted);
        let pt = b.rule.parent_term(NodeStats {
            count: n,
            sums: &parent_sums,
        });
        decisions.clear();
        for &(t, _) in &active {
            let p = bs[t].params;
            let best = bs[lead]
                .best_split(
                    hist.as_deref(),
                    sorted.as_deref(),
                    &cands,
                    &parent_sums,
                    pt,
                    n,
                    min_child(p, n),
                    &mut scratch1,
                    &mut scratch2,
                )
                .filter(|b| b.gain > p.min_gain);
            decisions.push(best.map(|b| (b.feature, b.bin)));
        }
        if let Some(h) = hist {
            bs[lead].pool.push(h);
        }
        for (&(t, node), d) in active.iter().zip(&decisions) {
            if d.is_none() {
                bs[t].nodes[node] = BNode::Leaf { lo: w.lo, hi: w.hi };
            }
        }
        // one partition per distinct split; the trees that chose it follow together
        let mut done = vec![false; active.len()];
        for i in 0..active.len() {
            let Some((feature, bin)) = decisions[i] else {
                continue;
            };
            if done[i] {
                continue;
            }
            let group: Vec<(usize, usize)> = (i..active.len())
                .filter(|&j| decisions[j] == Some((feature, bin)))
                .inspect(|&j| done[j] = true)
                .map(|j| active[j])
                .collect();
            let g0 = group[0].0;
            let mid = bs[g0].partition(w.lo, w.hi, feature, bin, sorted.is_some());
            let (nl, nr) = (mid - w.lo, w.hi - mid);
            let (mut sl, mut sr) = (None, None);
            if let Some(keys) = &sorted {
                let splittable = |c: usize| {
                    group.iter().any(|&(t, _)| {
                        let p = bs[t].params;
                        c >= p.min_split.max(2 * p.min_leaf) && w.depth + 1 < p.max_depth
                    })
                };
                let (want_l, want_r) = (splittable(nl), splittable(nr));
                let (a, c) = bs[g0].split_keys(keys, w.lo, mid, w.hi, want_l, want_r);
                sl = a;
                sr = c;
            }
            for &(t, _) in &group[1..] {
                let (src, dst) = if g0 < t {
                    let (a, b) = bs.split_at_mut(t);
                    (&a[g0], &mut b[0])
                } else {
                    let (a, b) = bs.split_at_mut(g0);
                    (&b[0], &mut a[t])
                };
                dst.samples[w.lo..w.hi].copy_from_slice(&src.samples[w.lo..w.hi]);
            }
            let mut left_members = Vec::with_capacity(group.len());
            let mut right_members = Vec::with_capacity(group.len());
            for &(t, node) in &group {
                let b = &mut bs[t];
                let left = b.nodes.len();
                b.nodes.push(BNode::Pending);
                b.nodes.push(BNode::Pending);
                b.nodes[node] = BNode::Split {
                    feature,
                    bin,
                    left,
                    right: left + 1,
                };
                left_members.push((t, left));
                right_members.push((t, left + 1));
            }
            stack.push(SharedWork {
                members: right_members,
                lo: mid,
                hi: w.hi,
                depth: w.depth + 1,
                sorted: sr,
            });
            stack.push(SharedWork {
                members: left_members,
                lo: w.lo,
                hi: mid,
                depth: w.depth + 1,
                sorted: sl,
            });
        }
    }
}

/// The features a tree may split on: `opts.features` below `p`, sorted and deduplicated
/// (all `p` without a list).
fn allowed_features(opts: &GrowOptions<'_>, p: usize) -> Vec<usize> {
    match opts.features {
        Some(fs) => {
            let mut v: Vec<usize> = fs.iter().copied().filter(|&f| f < p).collect();
            v.sort_unstable();
            v.dedup();
            v
        }
        None => (0..p).collect(),
    }
}

/// The smallest admissible child of a node of `n` samples.
fn min_child(params: &TreeParams, n: usize) -> usize {
    params
        .min_leaf
        .max((params.balance * n as f64).ceil() as usize)
        .max(1)
}

impl<'a, 'b, R: SplitRule + ?Sized> Builder<'a, 'b, R> {
    fn new(
        data: &'a BinnedMatrix,
        rule: &'a R,
        samples: &'b mut [u32],
        labels: &'b mut [f64],
        params: &'a TreeParams,
        opts: &GrowOptions<'_>,
    ) -> Self {
        let p = data.n_features();
        let mut offsets = Vec::with_capacity(p + 1);
        let mut total = 0;
        for f in 0..p {
            offsets.push(total);
            total += data.n_bins(f);
        }
        offsets.push(total);
        let k = rule.n_stats();
        let count_stat = rule.count_statistic().filter(|&j| j < k);
        let allowed = allowed_features(opts, p);
        Builder {
            data,
            rule,
            params,
            k,
            stride: if count_stat.is_some() { k } else { k + 1 },
            count_at: count_stat.unwrap_or(0),
            offsets,
            total_bins: total,
            allowed,
            base: 0,
            samples,
            labels,
            nodes: vec![BNode::Pending],
            scratch_s: Vec::new(),
            scratch_l: Vec::new(),
            newpos: Vec::new(),
            pool: Vec::new(),
        }
    }

    /// The best admissible split of the node `lo..hi` (`n` samples) over `cands`, from its
    /// histogram or its sorted keys.
    #[allow(clippy::too_many_arguments)]
    fn best_split(
        &self,
        hist: Option<&[f64]>,
        sorted: Option<&[u64]>,
        cands: &[usize],
        parent_sums: &[f64],
        pt: f64,
        n: usize,
        min_child: usize,
        scratch1: &mut ScanScratch<1>,
        scratch2: &mut ScanScratch<2>,
    ) -> Option<Best> {
        let k = self.k;
        let mut best: Option<Best> = None;
        for &f in cands {
            let cand = match (hist, sorted) {
                (Some(h), _) if k == 2 && self.stride == 3 => {
                    self.scan_hist_k::<2, 3>(h, f, parent_sums, pt, n, min_child, scratch2)
                }
                (Some(h), _) if k == 2 && self.stride == 2 => {
                    self.scan_hist_k::<2, 2>(h, f, parent_sums, pt, n, min_child, scratch2)
                }
                (Some(h), _) if k == 1 && self.stride == 2 => {
                    self.scan_hist_k::<1, 2>(h, f, parent_sums, pt, n, min_child, scratch1)
                }
                (Some(h), _) => self.scan_hist(h, f, parent_sums, pt, n, min_child),
                (None, Some(keys)) => {
                    let a = self
                        .allowed
                        .binary_search(&f)
                        .expect("candidate is allowed");
                    self.sweep(&keys[a * n..(a + 1) * n], f, parent_sums, pt, min_child)
                }
                (None, None) => None,
            };
            if let Some(c) = cand
                && best.is_none_or(|b| c.gain > b.gain)
            {
                best = Some(c);
            }
        }
        best
    }
}

impl<'a, R: SplitRule + ?Sized> Builder<'a, '_, R> {
    /// Grows the subtree of `root` depth first, left first. With `parallel` (only when no
    /// node draws features, so `rng` is not used), the two subtrees of a node whose children
    /// are both large are grown by two builders on rayon and their nodes appended to this
    /// one's; a subtree's nodes do not depend on where they are grown, and `finish` numbers
    /// the tree's nodes and leaves from the structure alone.
    fn grow(&mut self, root: Work, rng: &mut SplitMix64, parallel: bool) {
        let subtraction = !self.rule.relabel_per_node()
            && self.params.mtry.is_none_or(|m| m >= self.allowed.len());
        let parallel = parallel && rayon::current_num_threads() > 1;
        let mut stack = vec![root];
        let mut parent_sums = vec![0.0; self.k];
        let (mut scratch1, mut scratch2) = (ScanScratch::<1>::new(), ScanScratch::<2>::new());
        while let Some(w) = stack.pop() {
            let n = w.hi - w.lo;
            let leaf = BNode::Leaf { lo: w.lo, hi: w.hi };
            if w.depth >= self.params.max_depth
                || n < self.params.min_split.max(2 * self.params.min_leaf)
                || self.allowed.is_empty()
            {
                self.nodes[w.node] = leaf;
                if let Some(h) = w.hist {
                    self.pool.push(h);
                }
                continue;
            }
            let k = self.k;
            if self.rule.relabel_per_node()
                && !self.rule.relabel(
                    &self.samples[w.lo - self.base..w.hi - self.base],
                    &mut self.labels[(w.lo - self.base) * k..(w.hi - self.base) * k],
                )
            {
                self.nodes[w.node] = leaf;
                continue;
            }
            let cands: Vec<usize> = match self.params.mtry {
                Some(m) if m < self.allowed.len() => {
                    let mut c = rng.choose(&self.allowed, m);
                    c.sort_unstable();
                    c
                }
                _ => self.allowed.clone(),
            };
            sum_stats(
                &self.labels[(w.lo - self.base) * k..(w.hi - self.base) * k],
                &mut parent_sums,
            );
            let min_child = min_child(self.params, n);
            let (mut hist, sorted) = self.scan_input(w.lo, w.hi, &cands, w.hist, w.sorted);
            let pt = self.rule.parent_term(NodeStats {
                count: n,
                sums: &parent_sums,
            });
            let best = self.best_split(
                hist.as_deref(),
                sorted.as_deref(),
                &cands,
                &parent_sums,
                pt,
                n,
                min_child,
                &mut scratch1,
                &mut scratch2,
            );
            let Some(best) = best.filter(|b| b.gain > self.params.min_gain) else {
                self.nodes[w.node] = leaf;
                if let Some(h) = hist {
                    self.pool.push(h);
                }
                continue;
            };
            let mid = if parallel && sorted.is_none() && n >= PAR_PARTITION {
                match self.k {
                    2 => self.partition_par::<2>(w.lo, w.hi, best.feature, best.bin),
                    1 => self.partition_par::<1>(w.lo, w.hi, best.feature, best.bin),
                    _ => self.partition(w.lo, w.hi, best.feature, best.bin, false),
                }
            } else {
                self.partition(w.lo, w.hi, best.feature, best.bin, sorted.is_some())
            };
            let (nl, nr) = (mid - w.lo, w.hi - mid);
            let (mut hl, mut hr) = (None, None);
            let (mut sl, mut sr) = (None, None);
            // whether a child will be split (otherwise it becomes a leaf as soon as it is
            // popped, and needs neither histogram nor sorted keys)
            let min_split = self.params.min_split.max(2 * self.params.min_leaf);
            let splittable = |c: usize| c >= min_split && w.depth + 1 < self.params.max_depth;
            if let Some(keys) = &sorted {
                let (a, b) = self.split_keys(keys, w.lo, mid, w.hi, splittable(nl), splittable(nr));
                sl = a;
                sr = b;
            }
            // subtraction pays when building the larger child directly would cost more than
            // one pass over the histogram, and when a child will use its histogram
            let worth = (splittable(nl) || splittable(nr))
                && nl.max(nr) >= SMALL_NODE
                // (cells counted with a count channel whether or not the histogram has one:
                // which children are built directly decides the rounding of their sums)
                && 2 * nl.max(nr) * self.allowed.len() >= self.total_bins * (self.k + 1);
            if subtraction && worth && hist.is_some() {
                let mut parent = hist.take().expect("checked");
                let (slo, shi) = if nl <= nr { (w.lo, mid) } else { (mid, w.hi) };
                let buf = self.take_buf();
                let allowed = std::mem::take(&mut self.allowed);
                let small = self.build_hist(slo, shi, &allowed, buf);
                self.allowed = allowed;
                for (pv, sv) in parent.iter_mut().zip(&small) {
                    *pv -= sv;
                }
                if nl <= nr {
                    hl = Some(small);
                    hr = Some(parent);
                } else {
                    hl = Some(parent);
                    hr = Some(small);
                }
            }
            if let Some(h) = hist {
                self.pool.push(h);
            }
            let left = self.nodes.len();
            self.nodes.push(BNode::Pending);
            self.nodes.push(BNode::Pending);
            self.nodes[w.node] = BNode::Split {
                feature: best.feature,
                bin: best.bin,
                left,
                right: left + 1,
            };
            let lw = Work {
                node: left,
                lo: w.lo,
                hi: mid,
                depth: w.depth + 1,
                hist: hl,
                sorted: sl,
            };
            let rw = Work {
                node: left + 1,
                lo: mid,
                hi: w.hi,
                depth: w.depth + 1,
                hist: hr,
                sorted: sr,
            };
            let big = |c: usize| splittable(c) && c * self.allowed.len() >= PAR_SUBTREE;
            if parallel && big(nl) && big(nr) {
                self.grow_pair(lw, rw, rng);
            } else {
                stack.push(rw);
                stack.push(lw);
            }
        }
    }

    /// Grows the subtrees of two sibling nodes (`left` ends where `right` begins) in
    /// parallel, each by a builder of its own, and appends their nodes to this builder's.
    fn grow_pair(&mut self, left: Work, right: Work, rng: &SplitMix64) {
        debug_assert_eq!(left.hi, right.lo);
        let (k, base) = (self.k, self.base);
        let (n_left, n) = (left.hi - left.lo, right.hi - left.lo);
        let (ln, rn) = (left.node, right.node);
        let samples = std::mem::take(&mut self.samples);
        let labels = std::mem::take(&mut self.labels);
        let mut pool = std::mem::take(&mut self.pool);
        let right_pool = pool.split_off(pool.len() / 2);
        let (lnodes, rnodes) = {
            let at = left.lo - base;
            let (ls, rs) = samples[at..at + n].split_at_mut(n_left);
            let (ll, rl) = labels[at * k..(at + n) * k].split_at_mut(n_left * k);
            let mut lb = self.sub_builder(left.lo, ls, ll, pool);
            let mut rb = self.sub_builder(right.lo, rs, rl, right_pool);
            // each subtree's root is node 0 of its builder
            let (lw, rw) = (Work { node: 0, ..left }, Work { node: 0, ..right });
            rayon::join(
                || lb.grow(lw, &mut rng.clone(), true),
                || rb.grow(rw, &mut rng.clone(), true),
            );
            lb.pool.append(&mut rb.pool);
            self.pool = std::mem::take(&mut lb.pool);
            (lb.nodes, rb.nodes)
        };
        self.samples = samples;
        self.labels = labels;
        self.append_subtree(ln, lnodes);
        self.append_subtree(rn, rnodes);
    }

    /// A builder for the subtree whose rows start at position `base`, with this builder's
    /// settings.
    fn sub_builder<'s>(
        &self,
        base: usize,
        samples: &'s mut [u32],
        labels: &'s mut [f64],
        pool: Vec<Vec<f64>>,
    ) -> Builder<'a, 's, R> {
        Builder {
            data: self.data,
            rule: self.rule,
            params: self.params,
            k: self.k,
            stride: self.stride,
            count_at: self.count_at,
            offsets: self.offsets.clone(),
            total_bins: self.total_bins,
            allowed: self.allowed.clone(),
            base,
            samples,
            labels,
            nodes: vec![BNode::Pending],
            scratch_s: Vec::new(),
            scratch_l: Vec::new(),
            newpos: Vec::new(),
            pool,
        }
    }

    /// Puts a subtree grown by another builder (its root at index 0) in place of the
    /// pending node `at`.
    fn append_subtree(&mut self, at: usize, mut sub: Vec<BNode>) {
        let off = self.nodes.len() - 1; // sub[0] goes to `at`, sub[i] to `off + i`
        let map = |i: usize| if i == 0 { at } else { off + i };
        for node in &mut sub {
            if let BNode::Split { left, right, .. } = node {
                *left = map(*left);
                *right = map(*right);
            }
        }
        let mut sub = sub.into_iter();
        self.nodes[at] = sub.next().expect("a subtree has a root");
        self.nodes.extend(sub);
    }

    /// What a node's split search scans: its histogram over `cands` (kept from the parent's
    /// subtraction when given; built for nodes of at least `SMALL_NODE` rows), else its
    /// sorted keys (kept when given).
    fn scan_input(
        &mut self,
        lo: usize,
        hi: usize,
        cands: &[usize],
        mut hist: Option<Vec<f64>>,
        mut sorted: Option<Vec<u64>>,
    ) -> (Option<Vec<f64>>, Option<Vec<u64>>) {
        if hist.is_none() && hi - lo >= SMALL_NODE {
            let buf = self.take_buf();
            hist = Some(self.build_hist(lo, hi, cands, buf));
        }
        if hist.is_none() && sorted.is_none() {
            sorted = Some(self.sort_keys(lo, hi));
        }
        (hist, sorted)
    }

    /// A zeroed histogram buffer, reused from finished nodes when possible.
    fn take_buf(&mut self) -> Vec<f64> {
        let width = self.total_bins * self.stride;
        match self.pool.pop().filter(|v| v.len() == width) {
            Some(mut v) => {
                v.fill(0.0);
                v
            }
            None => vec![0.0; width],
        }
    }

    /// Adds the node's samples to the histogram sections of `feats` (increasing), reading
    /// each sample's bins row-major: its labels are loaded once for all features. Every bin
    /// receives its samples in node order, whatever the layout or thread split, so the sums
    /// are those of a per-feature pass. Large nodes split the features into two halves on
    /// rayon (disjoint histogram sections).
    fn build_hist(&self, lo: usize, hi: usize, feats: &[usize], mut hist: Vec<f64>) -> Vec<f64> {
        let stride = self.stride;
        let (lo, hi) = (lo - self.base, hi - self.base);
        let samples = &self.samples[lo..hi];
        let labels = &self.labels[lo * self.k..hi * self.k];
        if feats.len() >= 2
            && samples.len() * feats.len() >= PAR_WORK
            && rayon::current_num_threads() > 1
        {
            let mid = feats.len() / 2;
            let cut = self.offsets[feats[mid]] * stride;
            let (a, b) = hist.split_at_mut(cut);
            rayon::join(
                || self.fill_hist(samples, labels, &feats[..mid], a, 0),
                || self.fill_hist(samples, labels, &feats[mid..], b, cut),
            );
        } else {
            self.fill_hist(samples, labels, feats, &mut hist, 0);
        }
        hist
    }

    /// [`Builder::build_hist`] on one group of features; `sec` is the histogram from cell
    /// offset `base` on. A run of consecutive features (the usual case: all of them, or a
    /// half) reads each sample's bins as one slice of its row; other feature sets go
    /// feature by feature down the columns.
    fn fill_hist(
        &self,
        samples: &[u32],
        labels: &[f64],
        feats: &[usize],
        sec: &mut [f64],
        base: usize,
    ) {
        let (k, stride) = (self.k, self.stride);
        let offs: Vec<usize> = feats
            .iter()
            .map(|&f| self.offsets[f] * stride - base)
            .collect();
        let (Some(&first), Some(&last)) = (feats.first(), feats.last()) else {
            return;
        };
        if last + 1 - first != feats.len() {
            for (&f, &off) in feats.iter().zip(&offs) {
                let col = self.data.column(f);
                for (pos, &s) in samples.iter().enumerate() {
                    let o = off + col[s as usize] as usize * stride;
                    add_cell(&mut sec[o..o + stride], &labels[pos * k..pos * k + k]);
                }
            }
            return;
        }
        let rows = |s: u32| &self.data.row(s as usize)[first..=last];
        if k == 2 && stride == 2 {
            for (&s, l) in samples.iter().zip(labels.chunks_exact(2)) {
                let (l0, l1) = (l[0], l[1]);
                for (&b, &off) in rows(s).iter().zip(&offs) {
                    let o = off + b as usize * 2;
                    sec[o] += l0;
                    sec[o + 1] += l1;
                }
            }
        } else if k == 2 && stride == 3 {
            for (&s, l) in samples.iter().zip(labels.chunks_exact(2)) {
                let (l0, l1) = (l[0], l[1]);
                for (&b, &off) in rows(s).iter().zip(&offs) {
                    let o = off + b as usize * 3;
                    sec[o] += 1.0;
                    sec[o + 1] += l0;
                    sec[o + 2] += l1;
                }
            }
        } else {
            for (pos, &s) in samples.iter().enumerate() {
                let l = &labels[pos * k..pos * k + k];
                for (&b, &off) in rows(s).iter().zip(&offs) {
                    let o = off + b as usize * stride;
                    add_cell(&mut sec[o..o + stride], l);
                }
            }
        }
    }

    /// [`Builder::scan_hist`] for a fixed number of statistics, in three branch-light
    /// passes: prefix sums over the bins, kept only at non-empty bins (an empty bin repeats
    /// the previous candidate exactly, and an equal gain never replaces the best under the
    /// strict comparison, so skipping it changes nothing); the gains of the admissible
    /// candidates (no loop-carried work but the index, so consecutive divisions overlap);
    /// the first strict maximum. Same candidates, same arithmetic and the same choice as
    /// scoring each bin in order with [`Builder::consider`].
    #[allow(clippy::too_many_arguments)]
    fn scan_hist_k<const K: usize, const S: usize>(
        &self,
        hist: &[f64],
        f: usize,
        parent: &[f64],
        pt: f64,
        n: usize,
        min_child: usize,
        scratch: &mut ScanScratch<K>,
    ) -> Option<Best> {
        debug_assert!(self.k == K && self.stride == S && (S == K || S == K + 1));
        let stride = S;
        let so = S - K; // statistics start after the count channel, if any
        let ci = self.count_at;
        let nb = self.offsets[f + 1] - self.offsets[f];
        let sec = &hist[self.offsets[f] * stride..self.offsets[f + 1] * stride];
        let nc = nb.saturating_sub(1);
        let mut par = [0.0; K];
        par.copy_from_slice(parent);
        // pass 1: prefix sums, compacted to the non-empty bins (branch-free write); the
        // counts stay in f64 like the histogram's (exact small integers)
        let mut left = [0.0; K];
        let mut nl = 0.0f64;
        let mut m = 0usize;
        for (b, cell) in sec.chunks_exact(stride).take(nc.min(255)).enumerate() {
            nl += cell[ci];
            for j in 0..K {
                left[j] += cell[so + j];
            }
            let slot = m & 0xFF; // m <= b < 255
            scratch.nl[slot] = nl;
            scratch.left[slot] = left;
            scratch.bin[slot] = b as u8;
            m += usize::from(cell[ci] != 0.0);
        }
        // admissible candidates: nl grows with the index, so they form one run
        let (nf, mc) = (n as f64, min_child as f64);
        let lo = scratch.nl[..m].partition_point(|&c| c < mc);
        let hi = lo + scratch.nl[lo..m].partition_point(|&c| nf - c >= mc);
        // pass 2: gains
        let parent_stats = NodeStats {
            count: n,
            sums: &par,
        };
        scratch.gains.clear();
        for (&nl, left) in scratch.nl[lo..hi].iter().zip(&scratch.left[lo..hi]) {
            let nl = nl as usize;
            let mut right = [0.0; K];
            for j in 0..K {
                right[j] = par[j] - left[j];
            }
            let g = self.rule.split_gain_given(
                pt,
                parent_stats,
                NodeStats {
                    count: nl,
                    sums: left,
                },
                NodeStats {
                    count: n - nl,
                    sums: &right,
                },
            );
            scratch.gains.push(gain_key(g));
        }
        // pass 3: the first maximum
        first_max(&scratch.gains).map(|(i, gain)| Best {
            gain,
            feature: f,
            bin: scratch.bin[lo + i],
        })
    }

    fn scan_hist(
        &self,
        hist: &[f64],
        f: usize,
        parent: &[f64],
        pt: f64,
        n: usize,
        min_child: usize,
    ) -> Option<Best> {
        let k = self.k;
        let nb = self.offsets[f + 1] - self.offsets[f];
        let sec = &hist[self.offsets[f] * self.stride..self.offsets[f + 1] * self.stride];
        let (mut lb, mut rb) = ([0.0; 8], [0.0; 8]);
        let (mut lv, mut rv) = (Vec::new(), Vec::new());
        let (left, right) = scratch_pair(k, &mut lb, &mut rb, &mut lv, &mut rv);
        let mut nl = 0usize;
        let mut best: Option<Best> = None;
        for b in 0..nb.saturating_sub(1) {
            let cell = &sec[b * self.stride..(b + 1) * self.stride];
            let c = cell[self.count_at] as usize; // exact: counts are small integers
            if c == 0 {
                continue;
            }
            nl += c;
            for (l, v) in left.iter_mut().zip(&cell[self.stride - k..]) {
                *l += v;
            }
            let nr = n.saturating_sub(nl);
            if nl < min_child {
                continue;
            }
            if nr < min_child {
                break;
            }
            for ((r, p), l) in right.iter_mut().zip(parent).zip(left.iter()) {
                *r = p - l;
            }
            self.consider(&mut best, f, b as u8, pt, parent, n, left, nl, right, nr);
        }
        best
    }

    /// Sorted `(bin << 32) | position` keys of `lo..hi` for every allowed feature.
    fn sort_keys(&self, lo: usize, hi: usize) -> Vec<u64> {
        let n = hi - lo;
        let mut keys = Vec::with_capacity(n * self.allowed.len());
        for &f in &self.allowed {
            let col = self.data.column(f);
            let start = keys.len();
            keys.extend((lo..hi).map(|pos| {
                (u64::from(col[self.samples[pos - self.base] as usize]) << 32) | pos as u64
            }));
            keys[start..].sort_unstable();
        }
        keys
    }

    /// Children's sorted keys from the parent's, after `partition` filled `newpos`: a stable
    /// split keeps every list sorted, so no child sorts again.
    fn split_keys(
        &self,
        keys: &[u64],
        lo: usize,
        mid: usize,
        hi: usize,
        want_left: bool,
        want_right: bool,
    ) -> (Option<Vec<u64>>, Option<Vec<u64>>) {
        if !want_left && !want_right {
            return (None, None);
        }
        let n = hi - lo;
        let mut left = Vec::with_capacity(if want_left {
            (mid - lo) * self.allowed.len()
        } else {
            0
        });
        let mut right = Vec::with_capacity(if want_right {
            (hi - mid) * self.allowed.len()
        } else {
            0
        });
        for list in keys.chunks_exact(n.max(1)) {
            for &key in list {
                let old = (key & 0xFFFF_FFFF) as usize;
                let np = self.newpos[old - lo] as u64;
                let nk = (key & !0xFFFF_FFFF) | np;
                if (np as usize) < mid {
                    if want_left {
                        left.push(nk);
                    }
                } else if want_right {
                    right.push(nk);
                }
            }
        }
        (want_left.then_some(left), want_right.then_some(right))
    }

    /// Best split of feature `f` from the node's sorted keys.
    fn sweep(
        &self,
        keys: &[u64],
        f: usize,
        parent: &[f64],
        pt: f64,
        min_child: usize,
    ) -> Option<Best> {
        let k = self.k;
        let n = keys.len();
        let (mut lb, mut rb) = ([0.0; 8], [0.0; 8]);
        let (mut lv, mut rv) = (Vec::new(), Vec::new());
        let (left, right) = scratch_pair(k, &mut lb, &mut rb, &mut lv, &mut rv);
        let mut best = None;
        for (i, &key) in keys.iter().enumerate() {
            let (bin, pos) = ((key >> 32) as u8, (key & 0xFFFF_FFFF) as usize);
            let at = pos - self.base;
            for (l, v) in left.iter_mut().zip(&self.labels[at * k..at * k + k]) {
                *l += v;
            }
            let nl = i + 1;
            if nl == n || (keys[i + 1] >> 32) as u8 == bin {
                continue;
            }
            let nr = n - nl;
            if nl < min_child {
                continue;
            }
            if nr < min_child {
                break;
            }
            for ((r, p), l) in right.iter_mut().zip(parent).zip(left.iter()) {
                *r = p - l;
            }
            self.consider(&mut best, f, bin, pt, parent, n, left, nl, right, nr);
        }
        best
    }

    #[allow(clippy::too_many_arguments)]
    fn consider(
        &self,
        best: &mut Option<Best>,
        f: usize,
        bin: u8,
        pt: f64,
        parent: &[f64],
        n: usize,
        left: &[f64],
        nl: usize,
        right: &[f64],
        nr: usize,
    ) {
        let g = self.rule.split_gain_given(
            pt,
            NodeStats {
                count: n,
                sums: parent,
            },
            NodeStats {
                count: nl,
                sums: left,
            },
            NodeStats {
                count: nr,
                sums: right,
            },
        );
        if let Some(g) = g
            && g.is_finite()
            && best.is_none_or(|b| g > b.gain)
        {
            *best = Some(Best {
                gain: g,
                feature: f,
                bin,
            });
        }
    }

    /// Stable partition of `lo..hi` by `bin(feature) <= bin`; returns the split position.
    /// With `track`, `newpos` receives every entry's new position (what [`Builder::split_keys`]
    /// needs). Branch-free: each entry is written both to the next left slot (in place, never
    /// ahead of the read position) and to the next right slot of the scratch buffers, and
    /// only the matching cursor advances.
    fn partition(&mut self, lo: usize, hi: usize, feature: usize, bin: u8, track: bool) -> usize {
        match self.k {
            2 => self.partition_k::<2>(lo, hi, feature, bin, track),
            1 => self.partition_k::<1>(lo, hi, feature, bin, track),
            _ => self.partition_any(lo, hi, feature, bin, track),
        }
    }

    /// Grows the partition's scratch buffers to `n` samples with `k` statistics each (they
    /// only grow: every slot is written before it is read).
    fn grow_scratch(&mut self, n: usize, k: usize) {
        if self.scratch_s.len() < n {
            self.scratch_s.resize(n, 0);
        }
        if self.scratch_l.len() < n * k {
            self.scratch_l.resize(n * k, 0.0);
        }
    }

    /// [`Builder::partition`] without `track`, the two halves of the node on rayon: each
    /// half is split as [`split_run`] splits it, then the left entries of the second half
    /// move behind those of the first and the right entries follow from the scratch
    /// buffers, which is the stable partition of the whole node.
    fn partition_par<const K: usize>(
        &mut self,
        lo: usize,
        hi: usize,
        feature: usize,
        bin: u8,
    ) -> usize {
        let col = self.data.column(feature);
        let n = hi - lo;
        self.grow_scratch(n, K);
        let at = lo - self.base;
        let samples = &mut self.samples[at..at + n];
        let (labels, _) = self.labels[at * K..(at + n) * K].as_chunks_mut::<K>();
        let (right_l, _) = self.scratch_l[..n * K].as_chunks_mut::<K>();
        let right_s = &mut self.scratch_s[..n];
        let h = n / 2;
        let ((wa, ra), (wb, rb)) = {
            let (sa, sb) = samples.split_at_mut(h);
            let (la, lb) = labels.split_at_mut(h);
            let (rsa, rsb) = right_s.split_at_mut(h);
            let (rla, rlb) = right_l.split_at_mut(h);
            rayon::join(
                || split_run(col, bin, sa, la, rsa, rla),
                || split_run(col, bin, sb, lb, rsb, rlb),
            )
        };
        samples.copy_within(h..h + wb, wa);
        labels.copy_within(h..h + wb, wa);
        let w = wa + wb;
        samples[w..w + ra].copy_from_slice(&right_s[..ra]);
        samples[w + ra..].copy_from_slice(&right_s[h..h + rb]);
        labels[w..w + ra].copy_from_slice(&right_l[..ra]);
        labels[w + ra..].copy_from_slice(&right_l[h..h + rb]);
        lo + w
    }

    /// [`Builder::partition`] with `K` statistics per sample (moved as one array). The
    /// scratch buffers only grow: every slot is written before it is read.
    fn partition_k<const K: usize>(
        &mut self,
        lo: usize,
        hi: usize,
        feature: usize,
        bin: u8,
        track: bool,
    ) -> usize {
        let col = self.data.column(feature);
        let n = hi - lo;
        self.grow_scratch(n, K);
        self.newpos.clear();
        let at = lo - self.base;
        let samples = &mut self.samples[at..at + n];
        let (labels, _) = self.labels[at * K..(at + n) * K].as_chunks_mut::<K>();
        let (right_l, _) = self.scratch_l[..n * K].as_chunks_mut::<K>();
        let right_s = &mut self.scratch_s[..n];
        let mut w = 0usize;
        let mut r = 0usize;
        for pos in 0..n {
            let s = samples[pos];
            let v = labels[pos];
            let left = col[s as usize] <= bin;
            samples[w] = s;
            labels[w] = v;
            right_s[r] = s;
            right_l[r] = v;
            if track {
                self.newpos.push(if left {
                    (lo + w) as u32
                } else {
                    RIGHT | r as u32
                });
            }
            w += usize::from(left);
            r += usize::from(!left);
        }
        let mid = lo + w;
        for np in &mut self.newpos {
            if *np & RIGHT != 0 {
                *np = (*np & !RIGHT) + mid as u32;
            }
        }
        samples[w..].copy_from_slice(&right_s[..r]);
        labels[w..].copy_from_slice(&right_l[..r]);
        mid
    }

    fn partition_any(
        &mut self,
        lo: usize,
        hi: usize,
        feature: usize,
        bin: u8,
        track: bool,
    ) -> usize {
        let k = self.k;
        let col = self.data.column(feature);
        let n = hi - lo;
        self.grow_scratch(n, k);
        self.newpos.clear();
        let mut w = lo;
        let mut r = 0usize;
        let b0 = self.base;
        for pos in lo..hi {
            let s = self.samples[pos - b0];
            let left = col[s as usize] <= bin;
            self.samples[w - b0] = s;
            self.scratch_s[r] = s;
            for c in 0..k {
                let v = self.labels[(pos - b0) * k + c];
                self.labels[(w - b0) * k + c] = v;
                self.scratch_l[r * k + c] = v;
            }
            if track {
                self.newpos
                    .push(if left { w as u32 } else { RIGHT | r as u32 });
            }
            w += usize::from(left);
            r += usize::from(!left);
        }
        for np in &mut self.newpos {
            if *np & RIGHT != 0 {
                *np = (*np & !RIGHT) + w as u32;
            }
        }
        self.samples[w - b0..hi - b0].copy_from_slice(&self.scratch_s[..r]);
        self.labels[(w - b0) * k..(hi - b0) * k].copy_from_slice(&self.scratch_l[..r * k]);
        w
    }

    /// The fitted tree: nodes renumbered from the structure, leaf values and populations.
    /// With `parallel`, the values of the leaves of a large tree are computed on rayon
    /// (each by the rule from its own population, as without).
    fn finish(self, mapper: &BinMapper, opts: &GrowOptions<'_>, parallel: bool) -> Tree {
        // populations of the build leaves: node -> range of `flat`
        let mut range: Vec<(usize, usize)> = vec![(0, 0); self.nodes.len()];
        let routed: Vec<u32>;
        let flat: &[u32] = match opts.estimation {
            None => {
                for (i, node) in self.nodes.iter().enumerate() {
                    if let BNode::Leaf { lo, hi } = node {
                        range[i] = (*lo, *hi);
                    }
                }
                self.samples
            }
            Some(est) => {
                // the build leaf of a row depends on its bins only: walk the tree once per
                // bin when there is a single feature, once per row otherwise
                let leaf_of: Vec<usize> = if self.data.n_features() == 1 {
                    let table: Vec<usize> = (0..self.data.n_bins(0))
                        .map(|b| build_leaf(&self.nodes, |_| b as u8))
                        .collect();
                    let col = self.data.column(0);
                    est.iter()
                        .map(|&s| table[col[s as usize] as usize])
                        .collect()
                } else {
                    est.iter()
                        .map(|&s| build_leaf(&self.nodes, |f| self.data.get(s as usize, f)))
                        .collect()
                };
                let mut counts = vec![0usize; self.nodes.len() + 1];
                for &l in &leaf_of {
                    counts[l + 1] += 1;
                }
                for i in 0..self.nodes.len() {
                    counts[i + 1] += counts[i];
                    range[i] = (counts[i], counts[i + 1]);
                }
                let mut next: Vec<usize> = counts[..self.nodes.len()].to_vec();
                let mut buf = vec![0u32; est.len()];
                for (&s, &l) in est.iter().zip(&leaf_of) {
                    buf[next[l]] = s;
                    next[l] += 1;
                }
                routed = buf;
                &routed
            }
        };
        let pop = |i: usize| &flat[range[i].0..range[i].1];
        let prune = opts.estimation.is_some();
        // post-order rebuild, dropping empty leaves when honest
        let mut tree = Tree {
            nodes: Vec::new(),
            root: 0,
            leaf_values: Vec::new(),
            leaf_counts: Vec::new(),
            leaf_offsets: Vec::new(),
            leaf_members: Vec::new(),
        };
        let mut result: Vec<Option<u32>> = vec![None; self.nodes.len()];
        let mut stack = vec![(0usize, false)];
        let mut leaf_pops: Vec<usize> = Vec::new();
        while let Some((i, visited)) = stack.pop() {
            match &self.nodes[i] {
                BNode::Split { left, right, .. } if !visited => {
                    stack.push((i, true));
                    stack.push((*right, false));
                    stack.push((*left, false));
                }
                BNode::Split {
                    feature,
                    bin,
                    left,
                    right,
                } => {
                    result[i] = match (result[*left], result[*right]) {
                        (Some(l), Some(r)) => {
                            tree.nodes.push(Node::Split {
                                feature: *feature as u32,
                                bin: *bin,
                                threshold: mapper.threshold(*feature, *bin as usize),
                                left: l,
                                right: r,
                            });
                            Some(tree.nodes.len() as u32 - 1)
                        }
                        (Some(l), None) => Some(l),
                        (None, r) => r,
                    };
                }
                _ => {
                    if !prune || !pop(i).is_empty() {
                        tree.nodes.push(Node::Leaf {
                            leaf: leaf_pops.len() as u32,
                        });
                        leaf_pops.push(i);
                        result[i] = Some(tree.nodes.len() as u32 - 1);
                    }
                }
            }
        }
        match result[0] {
            Some(r) => tree.root = r,
            None => {
                // no estimation sample at all: a single empty leaf
                tree.nodes.push(Node::Leaf {
                    leaf: leaf_pops.len() as u32,
                });
                tree.root = tree.nodes.len() as u32 - 1;
                leaf_pops.push(usize::MAX);
            }
        }
        let empty: Vec<u32> = Vec::new();
        if opts.keep_leaf_samples {
            tree.leaf_offsets.push(0);
        }
        let pop_of = |bi: usize| {
            if bi == usize::MAX {
                &empty[..]
            } else {
                pop(bi)
            }
        };
        let value = |bi: usize| {
            let v = self.rule.leaf_value(pop_of(bi));
            if v.is_finite() { v } else { 0.0 }
        };
        tree.leaf_values = if parallel && leaf_pops.len() > 1 && flat.len() >= PAR_LEAVES {
            use rayon::prelude::*;
            leaf_pops.par_iter().map(|&bi| value(bi)).collect()
        } else {
            leaf_pops.iter().map(|&bi| value(bi)).collect()
        };
        for &bi in &leaf_pops {
            let pop = pop_of(bi);
            tree.leaf_counts.push(pop.len() as u32);
            if opts.keep_leaf_samples {
                tree.leaf_members.extend_from_slice(pop);
                tree.leaf_offsets.push(tree.leaf_members.len() as u32);
            }
        }
        tree
    }
}

/// Squared-error regression rule: statistics `[w, w·y]`, gain = weighted SSE reduction
/// `S_L²/W_L + S_R²/W_R − S²/W`, leaf value = weighted mean (the CART criterion).
#[derive(Debug, Clone)]
pub struct RegressionRule<'a> {
    pub y: &'a [f64],
    pub weights: Option<&'a [f64]>,
}

impl SplitRule for RegressionRule<'_> {
    fn n_stats(&self) -> usize {
        2
    }
    fn relabel(&self, samples: &[u32], out: &mut [f64]) -> bool {
        for (o, &s) in out.chunks_exact_mut(2).zip(samples) {
            let w = self.weights.map_or(1.0, |w| w[s as usize]);
            o[0] = w;
            o[1] = w * self.y[s as usize];
        }
        true
    }
    fn split_gain(&self, p: NodeStats<'_>, l: NodeStats<'_>, r: NodeStats<'_>) -> Option<f64> {
        let eps = 1e-12;
        if l.sums[0] <= eps || r.sums[0] <= eps {
            return None;
        }
        let q = |s: NodeStats<'_>| s.sums[1] * s.sums[1] / s.sums[0];
        let parent = if p.sums[0] > eps { q(p) } else { 0.0 };
        Some(q(l) + q(r) - parent)
    }
    fn parent_term(&self, p: NodeStats<'_>) -> f64 {
        if p.sums[0] > 1e-12 {
            p.sums[1] * p.sums[1] / p.sums[0]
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
        let eps = 1e-12;
        if l.sums[0] <= eps || r.sums[0] <= eps {
            return None;
        }
        let q = |s: NodeStats<'_>| s.sums[1] * s.sums[1] / s.sums[0];
        Some(q(l) + q(r) - parent)
    }
    fn leaf_value(&self, samples: &[u32]) -> f64 {
        let (mut sw, mut swy) = (0.0, 0.0);
        for &s in samples {
            let w = self.weights.map_or(1.0, |w| w[s as usize]);
            sw += w;
            swy += w * self.y[s as usize];
        }
        if sw > 0.0 { swy / sw } else { 0.0 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The regression rule relabelled at every node (no histogram subtraction, the causal
    /// forest's path through the engine).
    struct PerNode<'a>(RegressionRule<'a>);
    impl SplitRule for PerNode<'_> {
        fn n_stats(&self) -> usize {
            2
        }
        fn relabel_per_node(&self) -> bool {
            true
        }
        fn relabel(&self, s: &[u32], o: &mut [f64]) -> bool {
            self.0.relabel(s, o)
        }
        fn split_gain(&self, p: NodeStats, l: NodeStats, r: NodeStats) -> Option<f64> {
            self.0.split_gain(p, l, r)
        }
        fn leaf_value(&self, s: &[u32]) -> f64 {
            self.0.leaf_value(s)
        }
    }
    use cautraj_core::Mat;

    fn sse(y: &[f64]) -> f64 {
        let m = y.iter().sum::<f64>() / y.len() as f64;
        y.iter().map(|v| (v - m).powi(2)).sum()
    }

    /// A depth-1 tree finds the split that an exhaustive search over every feature and
    /// every threshold between distinct values finds.
    #[test]
    fn stump_is_the_exhaustive_optimum() {
        let mut rng = SplitMix64::new(11);
        for trial in 0..20 {
            let n = 12 + trial % 5;
            let p = 3;
            let x: Vec<f64> = (0..n * p).map(|_| (rng.below(6) as f64) * 0.5).collect();
            let y: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
            let m = Mat::from_row_major(n, p, x).unwrap();
            let mapper = BinMapper::fit(m.as_ref(), 255).unwrap();
            let data = mapper.transform(m.as_ref()).unwrap();
            let rule = RegressionRule {
                y: &y,
                weights: None,
            };
            let samples: Vec<u32> = (0..n as u32).collect();
            let params = TreeParams {
                max_depth: 1,
                ..TreeParams::default()
            };
            let mut r = SplitMix64::new(0);
            let tree = grow_tree(
                &mapper,
                &data,
                &rule,
                &samples,
                &params,
                &GrowOptions::default(),
                &mut r,
            );
            // exhaustive
            let mut best = f64::INFINITY;
            for f in 0..p {
                let mut vals: Vec<f64> = (0..n).map(|i| m.get(i, f)).collect();
                vals.sort_by(f64::total_cmp);
                vals.dedup();
                for w in vals.windows(2) {
                    let t = (w[0] + w[1]) / 2.0;
                    let l: Vec<f64> = (0..n).filter(|&i| m.get(i, f) <= t).map(|i| y[i]).collect();
                    let rr: Vec<f64> = (0..n).filter(|&i| m.get(i, f) > t).map(|i| y[i]).collect();
                    best = best.min(sse(&l) + sse(&rr));
                }
            }
            let preds: Vec<f64> = (0..n).map(|i| tree.predict_row(m.row(i))).collect();
            let tree_sse: f64 = preds.iter().zip(&y).map(|(a, b)| (a - b).powi(2)).sum();
            assert!(
                (tree_sse - best).abs() < 1e-9,
                "trial {trial}: tree {tree_sse} vs exhaustive {best}"
            );
            assert_eq!(tree.n_leaves(), 2);
        }
    }

    /// The four-lane first maximum equals a plain left-to-right scan with the engine's
    /// strict comparison, ties and non-candidates (−∞) included.
    #[test]
    fn first_max_is_the_first_strict_maximum() {
        let mut rng = SplitMix64::new(3);
        for len in 0..40 {
            for _ in 0..30 {
                // few distinct values so that ties are common
                let g: Vec<f64> = (0..len)
                    .map(|_| match rng.below(5) {
                        0 => f64::NEG_INFINITY,
                        v => v as f64 - 2.0,
                    })
                    .collect();
                let mut want: Option<(usize, f64)> = None;
                for (i, &v) in g.iter().enumerate() {
                    if v.is_finite() && want.is_none_or(|(_, b)| v > b) {
                        want = Some((i, v));
                    }
                }
                assert_eq!(first_max(&g), want, "{g:?}");
            }
        }
        assert_eq!(gain_key(Some(f64::NAN)), f64::NEG_INFINITY);
        assert_eq!(gain_key(Some(f64::INFINITY)), f64::NEG_INFINITY);
        assert_eq!(gain_key(None), f64::NEG_INFINITY);
        assert_eq!(gain_key(Some(-3.0)), -3.0);
    }

    /// Naive greedy CART (exhaustive thresholds at every node, recursion) as a reference.
    fn naive_cart(
        x: &Mat,
        y: &[f64],
        rows: &[usize],
        depth: usize,
        min_leaf: usize,
        at: &[f64],
    ) -> f64 {
        let mean = rows.iter().map(|&i| y[i]).sum::<f64>() / rows.len() as f64;
        if depth == 0 || rows.len() < 2 * min_leaf {
            return mean;
        }
        let sse_of = |r: &[usize]| {
            let m = r.iter().map(|&i| y[i]).sum::<f64>() / r.len() as f64;
            r.iter().map(|&i| (y[i] - m).powi(2)).sum::<f64>()
        };
        let parent = sse_of(rows);
        let mut best: Option<(f64, usize, f64)> = None;
        for f in 0..x.ncols() {
            let mut vals: Vec<f64> = rows.iter().map(|&i| x.get(i, f)).collect();
            vals.sort_by(f64::total_cmp);
            vals.dedup();
            for w in vals.windows(2) {
                let t = w[0] + (w[1] - w[0]) / 2.0;
                let (l, r): (Vec<usize>, Vec<usize>) =
                    rows.iter().partition(|&&i| x.get(i, f) <= t);
                if l.len() < min_leaf || r.len() < min_leaf {
                    continue;
                }
                let gain = parent - sse_of(&l) - sse_of(&r);
                if gain > 1e-9 && best.is_none_or(|b| gain > b.0 + 1e-9) {
                    best = Some((gain, f, t));
                }
            }
        }
        match best {
            None => mean,
            Some((_, f, t)) => {
                let (l, r): (Vec<usize>, Vec<usize>) =
                    rows.iter().partition(|&&i| x.get(i, f) <= t);
                if at[f] <= t {
                    naive_cart(x, y, &l, depth - 1, min_leaf, at)
                } else {
                    naive_cart(x, y, &r, depth - 1, min_leaf, at)
                }
            }
        }
    }

    /// Deeper trees on the sort-based path (keys inherited by stable partition) equal naive
    /// greedy CART.
    #[test]
    fn small_node_path_equals_naive_greedy_cart() {
        let mut rng = SplitMix64::new(21);
        for trial in 0..4 {
            let n = 60 + 15 * trial;
            let x: Vec<f64> = (0..n * 3).map(|_| rng.next_f64()).collect();
            let y: Vec<f64> = (0..n)
                .map(|i| 4.0 * x[3 * i] * x[3 * i + 1] + rng.normal())
                .collect();
            let m = Mat::from_row_major(n, 3, x).unwrap();
            let mapper = BinMapper::fit(m.as_ref(), 255).unwrap();
            let data = mapper.transform(m.as_ref()).unwrap();
            let rule = RegressionRule {
                y: &y,
                weights: None,
            };
            let samples: Vec<u32> = (0..n as u32).collect();
            let params = TreeParams {
                max_depth: 4,
                min_leaf: 3,
                ..TreeParams::default()
            };
            let tree = grow_tree(
                &mapper,
                &data,
                &rule,
                &samples,
                &params,
                &GrowOptions::default(),
                &mut SplitMix64::new(0),
            );
            let rows: Vec<usize> = (0..n).collect();
            for i in 0..n {
                let want = naive_cart(&m, &y, &rows, 4, 3, m.row(i));
                let got = tree.predict_row(m.row(i));
                assert!(
                    (want - got).abs() < 1e-9,
                    "trial {trial} row {i}: {got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn histogram_and_sorted_paths_agree() {
        // n above SMALL_NODE uses histograms at the root; compare with a tree built from a
        // copy that forces the sorted path everywhere through per-node relabeling
        let mut rng = SplitMix64::new(5);
        let n = 300;
        let x: Vec<f64> = (0..n * 2).map(|_| rng.below(40) as f64).collect();
        let y: Vec<f64> = (0..n)
            .map(|i| x[2 * i].sin() + 0.1 * rng.normal())
            .collect();
        let m = Mat::from_row_major(n, 2, x).unwrap();
        let mapper = BinMapper::fit(m.as_ref(), 255).unwrap();
        let data = mapper.transform(m.as_ref()).unwrap();
        let samples: Vec<u32> = (0..n as u32).collect();
        let params = TreeParams {
            max_depth: 4,
            min_leaf: 5,
            ..TreeParams::default()
        };
        let base = RegressionRule {
            y: &y,
            weights: None,
        };
        let t1 = grow_tree(
            &mapper,
            &data,
            &base,
            &samples,
            &params,
            &GrowOptions::default(),
            &mut SplitMix64::new(0),
        );
        let t2 = grow_tree(
            &mapper,
            &data,
            &PerNode(base.clone()),
            &samples,
            &params,
            &GrowOptions::default(),
            &mut SplitMix64::new(0),
        );
        for i in 0..n {
            assert!((t1.predict_row(m.row(i)) - t2.predict_row(m.row(i))).abs() < 1e-9);
        }
    }

    /// `grow_trees` grows, for every entry, exactly the tree `grow_tree` grows: with the
    /// nodes shared (per-node relabeling) and without (the fallback), with and without
    /// honesty, balance limits, depth limits, small nodes and duplicated samples.
    #[test]
    fn shared_growth_equals_growing_each_tree() {
        for seed in 0..12u64 {
            let mut rng = SplitMix64::new(seed);
            let n = 200 + 150 * (seed as usize % 4);
            let p = 1 + seed as usize % 3;
            let x: Vec<f64> = (0..n * p)
                .map(|_| (rng.next_f64() * 60.0).floor())
                .collect();
            let y: Vec<f64> = (0..n)
                .map(|i| (x[p * i] / 7.0).sin() + 0.3 * rng.normal())
                .collect();
            let m = Mat::from_row_major(n, p, x).unwrap();
            let mapper = BinMapper::fit(m.as_ref(), 255).unwrap();
            let data = mapper.transform(m.as_ref()).unwrap();
            // with duplicates (a bootstrap) in half the cases
            let samples: Vec<u32> = if seed % 2 == 0 {
                (0..n as u32).filter(|i| i % 3 != 0).collect()
            } else {
                (0..n).map(|_| rng.below(n) as u32).collect()
            };
            let est: Vec<u32> = (0..n as u32).filter(|i| i % 3 == 0).collect();
            let params: Vec<TreeParams> = [1usize, 3, 5, 10, 20, 50]
                .iter()
                .map(|&min_leaf| TreeParams {
                    max_depth: if seed % 3 == 0 { 4 } else { 24 },
                    min_leaf,
                    min_split: 2 * min_leaf,
                    balance: if seed % 4 == 1 { 0.05 } else { 0.0 },
                    ..TreeParams::default()
                })
                .collect();
            let base = RegressionRule {
                y: &y,
                weights: None,
            };
            let per_node = PerNode(base.clone());
            let opts = GrowOptions {
                features: None,
                estimation: (seed % 2 == 1).then_some(est.as_slice()),
                keep_leaf_samples: true,
            };
            let rules: [&dyn SplitRule; 2] = [&per_node, &base];
            for rule in rules {
                let shared = grow_trees(
                    &mapper,
                    &data,
                    rule,
                    &samples,
                    &params,
                    &opts,
                    &SplitMix64::new(seed),
                );
                assert_eq!(shared.len(), params.len());
                for (pr, tree) in params.iter().zip(&shared) {
                    let alone = grow_tree(
                        &mapper,
                        &data,
                        rule,
                        &samples,
                        pr,
                        &opts,
                        &mut SplitMix64::new(seed),
                    );
                    assert_eq!(&alone, tree, "seed {seed}, min_leaf {}", pr.min_leaf);
                }
                // the leaf sizes do give different trees (the test is not vacuous)
                assert!(shared[0].n_leaves() > shared[5].n_leaves(), "seed {seed}");
            }
        }
    }

    #[test]
    fn honest_leaves_hold_only_estimation_samples_and_limits_hold() {
        let mut rng = SplitMix64::new(9);
        let n = 500;
        let x: Vec<f64> = (0..n * 3).map(|_| rng.next_f64()).collect();
        let y: Vec<f64> = (0..n).map(|i| 3.0 * x[3 * i] + rng.normal()).collect();
        let m = Mat::from_row_major(n, 3, x).unwrap();
        let mapper = BinMapper::fit(m.as_ref(), 255).unwrap();
        let data = mapper.transform(m.as_ref()).unwrap();
        let split: Vec<u32> = (0..n as u32).filter(|i| i % 2 == 0).collect();
        let est: Vec<u32> = (0..n as u32).filter(|i| i % 2 == 1).collect();
        let params = TreeParams {
            min_leaf: 10,
            balance: 0.1,
            max_depth: 6,
            ..TreeParams::default()
        };
        let rule = RegressionRule {
            y: &y,
            weights: None,
        };
        let tree = grow_tree(
            &mapper,
            &data,
            &rule,
            &split,
            &params,
            &GrowOptions {
                estimation: Some(&est),
                keep_leaf_samples: true,
                ..GrowOptions::default()
            },
            &mut SplitMix64::new(1),
        );
        assert!(tree.depth() <= 6);
        let mut seen = 0;
        for l in 0..tree.n_leaves() {
            let s = tree.leaf_samples(l);
            assert!(!s.is_empty());
            assert!(s.iter().all(|i| i % 2 == 1));
            // every member is routed to this leaf
            for &i in s {
                assert_eq!(tree.leaf_of(m.row(i as usize)), l);
            }
            assert!((tree.leaf_value(l) - rule.leaf_value(s)).abs() < 1e-12);
            seen += s.len();
        }
        assert_eq!(seen, est.len());
        // the non-honest version respects min_leaf on its own samples
        let t2 = grow_tree(
            &mapper,
            &data,
            &rule,
            &split,
            &params,
            &GrowOptions {
                keep_leaf_samples: true,
                ..GrowOptions::default()
            },
            &mut SplitMix64::new(1),
        );
        for l in 0..t2.n_leaves() {
            assert!(t2.leaf_count(l) >= 10);
        }
    }

    /// `grow_tree_parallel` grows exactly the tree `grow_tree` grows, on 1 to 3 threads:
    /// with histogram subtraction and per-node relabeling, honesty, a feature subset,
    /// duplicated samples, weights, deep and shallow trees; with feature draws it grows
    /// serially and still agrees.
    #[test]
    fn parallel_growth_equals_serial_growth() {
        for seed in 0..8u64 {
            let mut rng = SplitMix64::new(seed);
            // large enough for subtrees in parallel (at least PAR_SUBTREE pairs per child)
            let (n, p) = (3000 + 500 * seed as usize, 8 + seed as usize % 3);
            let x: Vec<f64> = (0..n * p)
                .map(|_| (rng.next_f64() * 300.0).floor())
                .collect();
            let y: Vec<f64> = (0..n)
                .map(|i| (x[p * i] / 40.0).sin() + x[p * i + 1] / 300.0 + 0.3 * rng.normal())
                .collect();
            let w: Vec<f64> = (0..n).map(|_| 0.5 + rng.next_f64()).collect();
            let m = Mat::from_row_major(n, p, x).unwrap();
            let mapper = BinMapper::fit(m.as_ref(), 255).unwrap();
            let data = mapper.transform(m.as_ref()).unwrap();
            let samples: Vec<u32> = if seed % 2 == 0 {
                (0..n as u32).filter(|i| i % 4 != 0).collect()
            } else {
                (0..n).map(|_| rng.below(n) as u32).collect()
            };
            let est: Vec<u32> = (0..n as u32).filter(|i| i % 4 == 0).collect();
            let features = [0usize, 1, 4, 5, 6, 7];
            let opts = GrowOptions {
                features: (seed % 4 == 3).then_some(&features[..]),
                estimation: (seed % 3 == 1).then_some(est.as_slice()),
                keep_leaf_samples: true,
            };
            let params = TreeParams {
                max_depth: if seed % 2 == 0 { 5 } else { 30 },
                min_leaf: 1 + seed as usize % 3,
                mtry: (seed == 5).then_some(4),
                ..TreeParams::default()
            };
            let base = RegressionRule {
                y: &y,
                weights: (seed % 2 == 1).then_some(w.as_slice()),
            };
            let per_node = PerNode(base.clone());
            let rules: [&dyn SplitRule; 2] = [&base, &per_node];
            for rule in rules {
                let grow = |parallel: bool| {
                    let f = if parallel {
                        grow_tree_parallel
                    } else {
                        grow_tree
                    };
                    f(
                        &mapper,
                        &data,
                        rule,
                        &samples,
                        &params,
                        &opts,
                        &mut SplitMix64::new(seed),
                    )
                };
                let serial = grow(false);
                for threads in 1..=3 {
                    let pool = rayon::ThreadPoolBuilder::new()
                        .num_threads(threads)
                        .build()
                        .unwrap();
                    assert!(
                        pool.install(|| grow(true)) == serial,
                        "seed {seed}, {threads} threads"
                    );
                }
            }
        }
    }
}
