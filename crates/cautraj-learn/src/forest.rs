//! Forests on the tree engine, in grf's decomposition of a forest (Athey, Tibshirani & Wager
//! 2019) into a relabelling, a splitting and a prediction strategy: the relabelling and the
//! splitting are the trees' [`SplitRule`], the prediction is a [`PredictionStrategy`] (what
//! is kept of every grown tree: the tree itself for [`Forest`]`<`[`Tree`]`>`, or summaries
//! of its honest leaf samples such as the causal forest's leaf moments), and the forest does
//! what every forest shares: sampling (all rows, bootstrap, subsampling without replacement,
//! optionally by cluster), honesty, little bags (groups of trees sharing a half-sample, for
//! grf's bootstrap-of-little-bags variance), rayon across groups of trees and out-of-bag
//! bookkeeping. A forest of plain trees also predicts (the mean of its trees) and gives the
//! forest weights `α_i(x)`.
//!
//! Determinism: every tree draws from its own random stream and every group from its own
//! ([`Draws`]), so a forest is bit-identical for any thread count.

use cautraj_core::rng::sub_seed;
use cautraj_core::{FitError, MatRef};
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::binning::{BinMapper, BinnedMatrix, MAX_BINS};
use crate::rng::SplitMix64;
use crate::tree::{GrowOptions, SplitRule, Tree, TreeParams, grow_trees};

/// Rows per prediction chunk.
const CHUNK: usize = 256;

/// How each tree draws its sample (of rows, or of clusters when `ForestParams::clusters` is
/// set).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Sampling {
    /// Every unit once.
    All,
    /// As many draws with replacement as there are units in the pool.
    Bootstrap,
    /// `fraction` of all units without replacement (with little bags: from the group's
    /// half-sample, so `fraction <= 0.5`; with [`Draws::ChaCha`] up to 1, capped at the
    /// half-sample).
    Subsample { fraction: f64 },
}

/// The random streams of a forest's draws and how the draws are made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Draws {
    /// The workspace's SplitMix64 streams ([`SplitMix64::stream`] of the seed): with little
    /// bags, group `k` chooses its half-sample of `⌈units / 2⌉` on stream
    /// `1_000_000_007 + k`; tree `t` draws its sample from its pool (the group's half-sample,
    /// or all units), then its honesty split (a shuffle of its distinct units; the drawn
    /// order is kept within each part), then grows, all on stream `t`.
    #[default]
    SplitMix,
    /// grf-style draws on ChaCha8 streams seeded by [`sub_seed`] (the causal forest's; its
    /// pinned numbers depend on these streams): group `k` orders its pool by a partial
    /// Fisher–Yates shuffle of the units on stream `(0xF0, k)`, `⌊units / 2⌋` of them with
    /// little bags and all of them without; tree `j` of group `k` takes
    /// `round(fraction · units)` of its pool (at least 2, at most the pool) by a partial
    /// shuffle on stream `(0xF1 + k, j)`, then draws the seed of the SplitMix64 stream it
    /// grows on and, when honest, shuffles its subsample: the first `round(honesty · m)` of
    /// the `m` units (at least 1, at most `m − 1`) choose the splits, the rest populate the
    /// leaves. Subsampling only.
    ChaCha,
}

/// Settings of a forest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ForestParams {
    pub n_trees: usize,
    pub sampling: Sampling,
    /// `Some(h)`: honest trees; fraction `h` of each tree's sample chooses the splits, the
    /// rest populates the leaves.
    pub honesty: Option<f64>,
    /// Trees per little bag (1 = no little bags). With `g > 1`, consecutive groups of `g`
    /// trees share a half-sample of the units drawn without replacement.
    pub ci_group_size: usize,
    pub tree: TreeParams,
    pub max_bins: usize,
    pub seed: u64,
    /// Keep each leaf's populating samples (needed for [`Forest::weights`]; a
    /// [`PredictionStrategy`] sees them when it summarises the tree).
    pub keep_leaf_samples: bool,
    /// Optional cluster id per training row: sampling then draws whole clusters (honesty
    /// splits by cluster too), so rows of one cluster never straddle the halves.
    pub clusters: Option<Vec<u32>>,
    pub draws: Draws,
}

impl Default for ForestParams {
    fn default() -> Self {
        Self {
            n_trees: 100,
            sampling: Sampling::Bootstrap,
            honesty: None,
            ci_group_size: 1,
            tree: TreeParams::default(),
            max_bins: MAX_BINS,
            seed: 0,
            keep_leaf_samples: false,
            clusters: None,
            draws: Draws::SplitMix,
        }
    }
}

/// grf's prediction strategy: what a forest keeps of each grown tree to predict from (grf
/// precomputes its prediction values per leaf from the leaf's honest samples).
pub trait PredictionStrategy: Sync {
    /// What is kept of one tree.
    type Tree: Send;
    /// Summarises a grown tree; its leaves hold their populating samples when the forest
    /// keeps them ([`ForestParams::keep_leaf_samples`]).
    fn precompute(&self, tree: Tree) -> Self::Tree;
}

/// The strategy of a plain forest: every tree as grown (what [`Forest::fit`] keeps).
#[derive(Debug, Clone, Copy, Default)]
pub struct KeepTrees;

impl PredictionStrategy for KeepTrees {
    type Tree = Tree;
    fn precompute(&self, tree: Tree) -> Tree {
        tree
    }
}

/// A fitted forest: its trees as its [`PredictionStrategy`] keeps them (the trees themselves
/// by default), with the little-bag groups and the out-of-bag bookkeeping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Forest<T = Tree> {
    mapper: BinMapper,
    trees: Vec<T>,
    /// Per tree, bitset over training rows used by the tree (splitting or estimation).
    in_bag: Vec<Vec<u64>>,
    /// Per group, bitset over the training rows of its half-sample (an empty bitset: all
    /// rows); empty when every group holds every row.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    half: Vec<Vec<u64>>,
    ci_group_size: usize,
    n_train: usize,
}

/// One tree's draws, in units (rows or clusters).
struct TreeDraw {
    split: Vec<u32>,
    estimation: Option<Vec<u32>>,
    /// The stream the tree grows on.
    rng: SplitMix64,
}

/// ChaCha8 stream `(a, b)` of `seed` ([`Draws::ChaCha`]).
fn chacha(seed: u64, a: u64, b: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(sub_seed(seed, a, b))
}

impl Draws {
    /// The units group `group` draws its trees' samples from, in the order the trees draw
    /// from (`None`: all units in their order).
    fn pool(self, p: &ForestParams, group: usize, units: &[u32]) -> Option<Vec<u32>> {
        let little_bags = p.ci_group_size > 1;
        match self {
            Self::SplitMix => little_bags.then(|| {
                let mut r = SplitMix64::stream(p.seed, 1_000_000_007 + group as u64);
                r.choose(units, units.len().div_ceil(2))
            }),
            Self::ChaCha => {
                let mut r = chacha(p.seed, 0xF0, group as u64);
                let half = if little_bags {
                    units.len() / 2
                } else {
                    units.len()
                };
                let mut v = units.to_vec();
                Some(v.partial_shuffle(&mut r, half).0.to_vec())
            }
        }
    }

    /// Tree `t`'s sample from `pool` and its honesty split.
    fn tree(self, p: &ForestParams, t: usize, pool: &[u32], n_units: usize) -> TreeDraw {
        match self {
            Self::SplitMix => {
                let mut rng = SplitMix64::stream(p.seed, t as u64);
                let drawn: Vec<u32> = match p.sampling {
                    Sampling::All => pool.to_vec(),
                    Sampling::Bootstrap => (0..pool.len())
                        .map(|_| pool[rng.below(pool.len())])
                        .collect(),
                    Sampling::Subsample { fraction } => {
                        let k = ((fraction * n_units as f64).round() as usize).clamp(1, pool.len());
                        rng.choose(pool, k)
                    }
                };
                let (split, estimation) = match p.honesty {
                    None => (drawn, None),
                    Some(h) => {
                        let mut distinct = drawn.clone();
                        distinct.sort_unstable();
                        distinct.dedup();
                        rng.shuffle(&mut distinct);
                        let ns = ((h * distinct.len() as f64).round() as usize)
                            .clamp(1.min(distinct.len()), distinct.len());
                        let mut is_split = distinct[..ns].to_vec();
                        is_split.sort_unstable();
                        let (s, e): (Vec<u32>, Vec<u32>) = drawn
                            .iter()
                            .partition(|u| is_split.binary_search(u).is_ok());
                        (s, Some(e))
                    }
                };
                TreeDraw {
                    split,
                    estimation,
                    rng,
                }
            }
            Self::ChaCha => {
                let g = p.ci_group_size.max(1);
                let fraction = match p.sampling {
                    Sampling::Subsample { fraction } => fraction,
                    // rejected by `validate`
                    Sampling::All | Sampling::Bootstrap => 1.0,
                };
                let mut rt = chacha(p.seed, 0xF1 + (t / g) as u64, (t % g) as u64);
                let s = ((fraction * n_units as f64).round() as usize).clamp(2, pool.len().max(2));
                let mut sub = pool.to_vec();
                let mut chosen = sub.partial_shuffle(&mut rt, s).0.to_vec();
                let tseed = rt.random::<u64>();
                let estimation = p.honesty.map(|h| {
                    chosen.shuffle(&mut rt);
                    let k = ((chosen.len() as f64 * h).round() as usize)
                        .clamp(1, chosen.len().saturating_sub(1).max(1));
                    chosen.split_off(k.min(chosen.len()))
                });
                TreeDraw {
                    split: chosen,
                    estimation,
                    rng: SplitMix64::new(tseed),
                }
            }
        }
    }
}

/// Bitset over `n` rows with `rows` set.
fn bitset(n: usize, rows: impl IntoIterator<Item = u32>) -> Vec<u64> {
    let mut bits = vec![0u64; n.div_ceil(64)];
    for r in rows {
        bits[r as usize / 64] |= 1 << (r % 64);
    }
    bits
}

impl Forest<Tree> {
    /// Bins `x` and grows the forest. `rule` is addressed by row index of `x`.
    pub fn fit<R: SplitRule + ?Sized>(
        x: MatRef<'_>,
        rule: &R,
        params: &ForestParams,
    ) -> Result<Self, FitError> {
        if x.nrows() == 0 {
            return Err(FitError::Empty);
        }
        let mapper = BinMapper::fit(x, params.max_bins)?;
        let data = mapper.transform(x)?;
        Self::fit_binned(mapper, &data, rule, params)
    }

    /// Grows the forest on already binned data.
    pub fn fit_binned<R: SplitRule + ?Sized>(
        mapper: BinMapper,
        data: &BinnedMatrix,
        rule: &R,
        params: &ForestParams,
    ) -> Result<Self, FitError> {
        let mut forests = Self::fit_binned_with(
            &mapper,
            data,
            rule,
            params,
            std::slice::from_ref(&params.tree),
            &KeepTrees,
        )?;
        Ok(forests.pop().expect("one tree setting, one forest"))
    }
}

impl<T: Send> Forest<T> {
    /// Grows one forest per tree setting of `settings` (e.g. the leaf sizes of a tuning
    /// grid; `params.tree` is not used) and keeps every tree as `strategy` summarises it.
    /// The forests share their draws (binning, half-samples, samples, honesty splits and
    /// growing streams), and the nodes their trees have in common are grown once
    /// ([`grow_trees`]): each forest equals, bit for bit, the one grown with its setting
    /// alone.
    pub fn fit_binned_with<R, S>(
        mapper: &BinMapper,
        data: &BinnedMatrix,
        rule: &R,
        params: &ForestParams,
        settings: &[TreeParams],
        strategy: &S,
    ) -> Result<Vec<Self>, FitError>
    where
        R: SplitRule + ?Sized,
        S: PredictionStrategy<Tree = T>,
    {
        validate(params, settings, data.n_rows())?;
        let n = data.n_rows();
        // units: rows or clusters
        let (units, members): (Vec<u32>, Vec<Vec<u32>>) = match &params.clusters {
            None => ((0..n as u32).collect(), Vec::new()),
            Some(c) => {
                let mut ids: Vec<u32> = c.clone();
                ids.sort_unstable();
                ids.dedup();
                let mut members = vec![Vec::new(); ids.len()];
                for (row, cid) in c.iter().enumerate() {
                    let u = ids.binary_search(cid).expect("present");
                    members[u].push(row as u32);
                }
                ((0..ids.len() as u32).collect(), members)
            }
        };
        let n_units = units.len();
        let g = params.ci_group_size.max(1);
        let n_groups = params.n_trees.div_ceil(g);
        let expand = |us: &[u32]| -> Vec<u32> {
            if members.is_empty() {
                us.to_vec()
            } else {
                us.iter()
                    .flat_map(|&u| members[u as usize].iter().copied())
                    .collect()
            }
        };
        // per group: its half-sample's bitset (empty: every row) and, per tree, the trees of
        // every setting with the tree's in-bag bitset
        type GroupTrees<T> = (Vec<u64>, Vec<(Vec<T>, Vec<u64>)>);
        let grown: Vec<GroupTrees<T>> = (0..n_groups)
            .into_par_iter()
            .map(|grp| {
                let pool = params.draws.pool(params, grp, &units);
                let pool_units: &[u32] = pool.as_deref().unwrap_or(&units);
                let half = if pool_units.len() < n_units {
                    bitset(n, expand(pool_units))
                } else {
                    Vec::new()
                };
                let trees = (grp * g..((grp + 1) * g).min(params.n_trees))
                    .map(|t| {
                        let draw = params.draws.tree(params, t, pool_units, n_units);
                        let split_rows = expand(&draw.split);
                        let est_rows = draw.estimation.as_deref().map(expand);
                        let bag = bitset(
                            n,
                            split_rows.iter().chain(est_rows.iter().flatten()).copied(),
                        );
                        let trees = grow_trees(
                            mapper,
                            data,
                            rule,
                            &split_rows,
                            settings,
                            &GrowOptions {
                                features: None,
                                estimation: est_rows.as_deref(),
                                keep_leaf_samples: params.keep_leaf_samples,
                            },
                            &draw.rng,
                        );
                        let kept = trees.into_iter().map(|t| strategy.precompute(t)).collect();
                        (kept, bag)
                    })
                    .collect();
                (half, trees)
            })
            .collect();
        let mut half = Vec::with_capacity(n_groups);
        let mut in_bag = Vec::with_capacity(params.n_trees);
        let mut per_setting: Vec<Vec<T>> = settings
            .iter()
            .map(|_| Vec::with_capacity(params.n_trees))
            .collect();
        for (h, trees) in grown {
            half.push(h);
            for (kept, bag) in trees {
                in_bag.push(bag);
                for (dst, tree) in per_setting.iter_mut().zip(kept) {
                    dst.push(tree);
                }
            }
        }
        if half.iter().all(Vec::is_empty) {
            half.clear();
        }
        let last = per_setting.len().saturating_sub(1);
        Ok(per_setting
            .into_iter()
            .enumerate()
            .map(|(k, trees)| Self {
                mapper: mapper.clone(),
                trees,
                in_bag: if k == last {
                    std::mem::take(&mut in_bag)
                } else {
                    in_bag.clone()
                },
                half: half.clone(),
                ci_group_size: g,
                n_train: n,
            })
            .collect())
    }
}

impl<T> Forest<T> {
    /// The trees as the forest's prediction strategy keeps them, in tree order.
    pub fn trees(&self) -> &[T] {
        &self.trees
    }
    pub fn n_trees(&self) -> usize {
        self.trees.len()
    }
    pub fn n_train(&self) -> usize {
        self.n_train
    }
    pub fn mapper(&self) -> &BinMapper {
        &self.mapper
    }
    /// Little-bag group of tree `t` (trees `g·k .. g·(k+1)` share group `k`).
    pub fn tree_group(&self, t: usize) -> usize {
        t / self.ci_group_size
    }
    pub fn ci_group_size(&self) -> usize {
        self.ci_group_size
    }
    pub fn n_groups(&self) -> usize {
        self.trees.len().div_ceil(self.ci_group_size)
    }
    /// Whether training row `row` was used (to split or to populate) by tree `t`.
    pub fn in_bag(&self, t: usize, row: usize) -> bool {
        row < self.n_train && self.in_bag[t][row / 64] >> (row % 64) & 1 == 1
    }
    /// Whether training row `row` is in the half-sample of little-bag group `group` (every
    /// row is when the forest has no little bags or the group's pool is every unit): the
    /// trees of a group are out of bag for the rows outside its half-sample.
    pub fn in_half(&self, group: usize, row: usize) -> bool {
        if row >= self.n_train {
            return false;
        }
        match self.half.get(group) {
            Some(h) if !h.is_empty() => h[row / 64] >> (row % 64) & 1 == 1,
            _ => true,
        }
    }
}

impl Forest<Tree> {
    /// Mean of the trees' leaf values.
    pub fn predict_row(&self, x: &[f64]) -> f64 {
        if self.trees.is_empty() {
            return 0.0;
        }
        self.trees.iter().map(|t| t.predict_row(x)).sum::<f64>() / self.trees.len() as f64
    }

    /// Mean of the trees' leaf values for every row of `x`. Rows are processed in chunks,
    /// tree by tree, so that a tree's nodes stay in cache (the sum over trees per row runs
    /// in tree order, as in [`Forest::predict_row`]).
    pub fn predict(&self, x: MatRef<'_>) -> Vec<f64> {
        let b = self.trees.len().max(1) as f64;
        let mut out = vec![0.0; x.nrows()];
        out.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, chunk)| {
                let start = c * CHUNK;
                for tree in &self.trees {
                    for (j, o) in chunk.iter_mut().enumerate() {
                        *o += tree.predict_row(x.row(start + j));
                    }
                }
                chunk.iter_mut().for_each(|o| *o /= b);
            });
        out
    }

    /// Out-of-bag predictions for the training rows `x` (row `i` of `x` is training row
    /// `i`): the mean over trees that did not use the row, `None` if every tree used it.
    pub fn oob_predict(&self, x: MatRef<'_>) -> Vec<Option<f64>> {
        let mut acc = vec![(0.0, 0usize); x.nrows()];
        acc.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, chunk)| {
                let start = c * CHUNK;
                for (t, tree) in self.trees.iter().enumerate() {
                    for (j, (s, k)) in chunk.iter_mut().enumerate() {
                        let row = start + j;
                        if !self.in_bag(t, row) {
                            *s += tree.predict_row(x.row(row));
                            *k += 1;
                        }
                    }
                }
            });
        acc.into_iter()
            .map(|(s, k)| (k > 0).then(|| s / k as f64))
            .collect()
    }

    /// Out-of-bag prediction for training row `row` with features `x`: mean over the trees
    /// that did not use the row; `None` if every tree used it.
    pub fn oob_predict_row(&self, row: usize, x: &[f64]) -> Option<f64> {
        let (s, c) = self
            .trees
            .iter()
            .enumerate()
            .filter(|(t, _)| !self.in_bag(*t, row))
            .fold((0.0, 0usize), |(s, c), (_, tree)| {
                (s + tree.predict_row(x), c + 1)
            });
        (c > 0).then(|| s / c as f64)
    }

    /// `(tree index, populating samples of the leaf x falls in)` for every tree. The samples
    /// are empty unless the forest was grown with `keep_leaf_samples`.
    pub fn leaf_samples_of<'a>(
        &'a self,
        x: &'a [f64],
    ) -> impl Iterator<Item = (usize, &'a [u32])> + 'a {
        self.trees
            .iter()
            .enumerate()
            .map(move |(t, tree)| (t, tree.leaf_samples(tree.leaf_of(x))))
    }

    /// Forest weights `α_i(x) = (1/B') Σ_b 1{i ∈ L_b(x)} / |L_b(x)|` over training rows,
    /// sorted by row and summing to 1 (`B'` = trees whose leaf is non-empty). Requires
    /// `keep_leaf_samples`; otherwise empty.
    pub fn weights(&self, x: &[f64]) -> Vec<(u32, f64)> {
        self.weights_filtered(x, |_| true)
    }

    /// Forest weights from the trees that did not use training row `row` (out-of-bag
    /// weights, for honest in-sample estimates).
    pub fn weights_oob(&self, row: usize, x: &[f64]) -> Vec<(u32, f64)> {
        self.weights_filtered(x, |t| !self.in_bag(t, row))
    }

    /// Forest weights for every row of `x` (in parallel). With `oob`, row `i` of `x` is
    /// taken to be training row `i` and only trees that did not use it contribute
    /// ([`Forest::weights_oob`]).
    pub fn weights_all(&self, x: MatRef<'_>, oob: bool) -> Vec<Vec<(u32, f64)>> {
        (0..x.nrows())
            .into_par_iter()
            .map(|i| {
                if oob {
                    self.weights_oob(i, x.row(i))
                } else {
                    self.weights(x.row(i))
                }
            })
            .collect()
    }

    /// Forest weights from the trees for which `use_tree(tree index)` holds (e.g. one little
    /// bag).
    pub fn weights_filtered(&self, x: &[f64], use_tree: impl Fn(usize) -> bool) -> Vec<(u32, f64)> {
        let mut acc: Vec<(u32, f64)> = Vec::new();
        let mut used = 0usize;
        for (t, tree) in self.trees.iter().enumerate() {
            if !use_tree(t) {
                continue;
            }
            let s = tree.leaf_samples(tree.leaf_of(x));
            if s.is_empty() {
                continue;
            }
            used += 1;
            let w = 1.0 / s.len() as f64;
            acc.extend(s.iter().map(|&i| (i, w)));
        }
        if used == 0 {
            return Vec::new();
        }
        acc.sort_unstable_by_key(|e| e.0);
        let mut out: Vec<(u32, f64)> = Vec::with_capacity(acc.len());
        for (i, w) in acc {
            match out.last_mut() {
                Some((j, v)) if *j == i => *v += w,
                _ => out.push((i, w)),
            }
        }
        let b = used as f64;
        out.iter_mut().for_each(|e| e.1 /= b);
        out
    }
}

fn validate(p: &ForestParams, settings: &[TreeParams], n: usize) -> Result<(), FitError> {
    use FitError::Config;
    if settings.is_empty() {
        return Err(Config("at least one tree setting".into()));
    }
    for t in settings {
        t.validate()?;
    }
    if n == 0 {
        return Err(FitError::Empty);
    }
    if p.n_trees == 0 {
        return Err(Config("n_trees must be at least 1".into()));
    }
    if p.ci_group_size == 0 {
        return Err(Config("ci_group_size must be at least 1".into()));
    }
    if n > u32::MAX as usize {
        return Err(Config("too many rows".into()));
    }
    if p.draws == Draws::ChaCha && !matches!(p.sampling, Sampling::Subsample { .. }) {
        return Err(Config("ChaCha draws subsample: Sampling::Subsample".into()));
    }
    if let Sampling::Subsample { fraction } = p.sampling {
        let hi = if p.ci_group_size > 1 && p.draws == Draws::SplitMix {
            0.5
        } else {
            1.0
        };
        if !(fraction > 0.0 && fraction <= hi) {
            return Err(Config(format!(
                "subsample fraction must be in (0, {hi}], got {fraction}"
            )));
        }
    }
    if let Some(h) = p.honesty
        && !(h > 0.0 && h < 1.0)
    {
        return Err(Config(format!(
            "honesty fraction must be in (0, 1), got {h}"
        )));
    }
    if let Some(c) = &p.clusters
        && c.len() != n
    {
        return Err(FitError::Length {
            rows: n,
            targets: c.len(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tree::{RegressionRule, SplitRule};
    use cautraj_core::Mat;

    fn data(n: usize, seed: u64) -> (Mat, Vec<f64>) {
        let mut r = SplitMix64::new(seed);
        let x: Vec<f64> = (0..n * 3).map(|_| r.next_f64()).collect();
        let y: Vec<f64> = (0..n).map(|i| 2.0 * x[3 * i] + 0.2 * r.normal()).collect();
        (Mat::from_row_major(n, 3, x).unwrap(), y)
    }

    #[test]
    fn weights_sum_to_one_and_little_bags_share_half_samples() {
        let (x, y) = data(200, 1);
        let rule = RegressionRule {
            y: &y,
            weights: None,
        };
        let p = ForestParams {
            n_trees: 10,
            sampling: Sampling::Subsample { fraction: 0.3 },
            honesty: Some(0.5),
            ci_group_size: 2,
            keep_leaf_samples: true,
            tree: TreeParams {
                min_leaf: 5,
                ..TreeParams::default()
            },
            seed: 3,
            ..ForestParams::default()
        };
        let f = Forest::fit(x.as_ref(), &rule, &p).unwrap();
        let w = f.weights(x.row(0));
        let s: f64 = w.iter().map(|e| e.1).sum();
        assert!((s - 1.0).abs() < 1e-12);
        assert!(w.windows(2).all(|p| p[0].0 < p[1].0));
        // trees of one group draw from the same half: their union covers at most ~half
        for grp in 0..f.n_groups() {
            let used = (0..200)
                .filter(|&r| (0..10).any(|t| f.tree_group(t) == grp && f.in_bag(t, r)))
                .count();
            assert!(used <= 100, "{used}");
        }
        // honest samples fill leaves, and each tree used 0.3·n rows
        for t in 0..10 {
            assert_eq!((0..200).filter(|&r| f.in_bag(t, r)).count(), 60);
        }
        // OOB weights never put mass on the row itself
        let all = f.weights_all(x.as_ref(), true);
        for (i, w) in all.iter().enumerate() {
            assert!(w.iter().all(|e| e.0 as usize != i));
        }
        assert_eq!(f.weights_all(x.as_ref(), false)[0], f.weights(x.row(0)));
        // a rule behind a trait object works too
        let dynrule: &dyn SplitRule = &rule;
        assert!(Forest::fit(x.as_ref(), dynrule, &p).is_ok());
    }

    #[test]
    fn clusters_are_kept_together() {
        let (x, y) = data(120, 2);
        let clusters: Vec<u32> = (0..120).map(|i| i / 4).collect();
        let rule = RegressionRule {
            y: &y,
            weights: None,
        };
        let p = ForestParams {
            n_trees: 6,
            sampling: Sampling::Subsample { fraction: 0.5 },
            honesty: Some(0.5),
            keep_leaf_samples: true,
            clusters: Some(clusters),
            ..ForestParams::default()
        };
        let f = Forest::fit(x.as_ref(), &rule, &p).unwrap();
        for t in 0..6 {
            for c in 0..30 {
                let bag: Vec<bool> = (0..4).map(|k| f.in_bag(t, c * 4 + k)).collect();
                assert!(bag.iter().all(|&b| b == bag[0]));
            }
        }
    }

    /// The grf-style ChaCha draws: half-samples of ⌊n/2⌋ per group, every tree's rows
    /// inside its group's half, `round(fraction · n)` rows per tree split for honesty into
    /// disjoint parts; a grid of tree settings equals separate fits; a custom prediction
    /// strategy sees the honest leaf samples.
    #[test]
    fn chacha_draws_little_bags_and_a_prediction_strategy() {
        let (x, y) = data(240, 4);
        let rule = RegressionRule {
            y: &y,
            weights: None,
        };
        let p = ForestParams {
            n_trees: 12,
            sampling: Sampling::Subsample { fraction: 0.3 },
            honesty: Some(0.5),
            ci_group_size: 3,
            keep_leaf_samples: true,
            seed: 9,
            draws: Draws::ChaCha,
            ..ForestParams::default()
        };
        let f = Forest::fit(x.as_ref(), &rule, &p).unwrap();
        assert_eq!(f.n_groups(), 4);
        for grp in 0..4 {
            assert_eq!((0..240).filter(|&r| f.in_half(grp, r)).count(), 120);
        }
        for t in 0..12 {
            let used: Vec<usize> = (0..240).filter(|&r| f.in_bag(t, r)).collect();
            assert_eq!(used.len(), 72);
            assert!(used.iter().all(|&r| f.in_half(f.tree_group(t), r)));
            // the leaves hold the estimation part: half of the 72 rows
            let tree = &f.trees()[t];
            let filled: usize = (0..tree.n_leaves())
                .map(|l| tree.leaf_samples(l).len())
                .sum();
            assert_eq!(filled, 36);
        }
        // a prediction strategy: per tree, the sizes of its leaves
        struct LeafSizes;
        impl PredictionStrategy for LeafSizes {
            type Tree = Vec<usize>;
            fn precompute(&self, tree: Tree) -> Vec<usize> {
                (0..tree.n_leaves())
                    .map(|l| tree.leaf_samples(l).len())
                    .collect()
            }
        }
        let settings: Vec<TreeParams> = [2, 10]
            .iter()
            .map(|&m| TreeParams {
                min_leaf: m,
                ..TreeParams::default()
            })
            .collect();
        let mapper = BinMapper::fit(x.as_ref(), MAX_BINS).unwrap();
        let binned = mapper.transform(x.as_ref()).unwrap();
        let grid =
            Forest::fit_binned_with(&mapper, &binned, &rule, &p, &settings, &LeafSizes).unwrap();
        for (forest, setting) in grid.iter().zip(&settings) {
            let alone = Forest::fit(
                x.as_ref(),
                &rule,
                &ForestParams {
                    tree: setting.clone(),
                    ..p.clone()
                },
            )
            .unwrap();
            for (sizes, tree) in forest.trees().iter().zip(alone.trees()) {
                assert_eq!(sizes, &LeafSizes.precompute(tree.clone()));
            }
            assert!((0..240).all(|r| (0..4).all(|g| forest.in_half(g, r) == alone.in_half(g, r))));
        }
        // without little bags every group holds every row; other sampling is refused
        let single = ForestParams {
            ci_group_size: 1,
            ..p.clone()
        };
        let f1 = Forest::fit(x.as_ref(), &rule, &single).unwrap();
        assert!((0..240).all(|r| f1.in_half(5, r)));
        let boot = ForestParams {
            sampling: Sampling::Bootstrap,
            ..p
        };
        assert!(matches!(
            Forest::fit(x.as_ref(), &rule, &boot),
            Err(FitError::Config(_))
        ));
    }

    #[test]
    fn bad_settings_are_typed_errors() {
        let (x, y) = data(20, 3);
        let rule = RegressionRule {
            y: &y,
            weights: None,
        };
        let p = ForestParams {
            sampling: Sampling::Subsample { fraction: 0.8 },
            ci_group_size: 2,
            ..ForestParams::default()
        };
        assert!(matches!(
            Forest::fit(x.as_ref(), &rule, &p),
            Err(FitError::Config(_))
        ));
    }
}
