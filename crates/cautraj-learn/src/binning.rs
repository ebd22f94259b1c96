//! Quantile binning of features into at most 255 bins per feature.
//!
//! Bin `b` of feature `f` holds the values in `(edge[b-1], edge[b]]`, so `bin(x) <= b` exactly
//! when `x <= edge[b]`: a split found on bins ("left if bin ≤ b") is the split "left if
//! x ≤ edge\[b\]" on raw values, which is how fitted trees predict new rows. With at most
//! `max_bins` distinct values every distinct value gets its own bin and the split search is
//! exact; otherwise the edges sit at (approximately equal-count) quantiles.

use cautraj_core::{FitError, MatRef};
use serde::{Deserialize, Serialize};

/// Upper bound on bins per feature (bins are stored as `u8`).
pub const MAX_BINS: usize = 255;

/// Per-feature bin edges learned from training data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BinMapper {
    edges: Vec<Vec<f64>>,
}

impl BinMapper {
    /// Learns quantile edges for each column of `x` (`2 <= max_bins <= 255`).
    pub fn fit(x: MatRef<'_>, max_bins: usize) -> Result<Self, FitError> {
        if !(2..=MAX_BINS).contains(&max_bins) {
            return Err(FitError::Config(format!(
                "max_bins must be in 2..=255, got {max_bins}"
            )));
        }
        crate::check_features(x, "features")?;
        let n = x.nrows();
        let edges = (0..x.ncols())
            .map(|j| {
                let mut col = x.column(j);
                col.sort_unstable_by(f64::total_cmp);
                column_edges(&col, n, max_bins)
            })
            .collect();
        Ok(Self { edges })
    }

    pub fn n_features(&self) -> usize {
        self.edges.len()
    }

    /// Number of bins of feature `f` (edges + 1).
    pub fn n_bins(&self, f: usize) -> usize {
        self.edges[f].len() + 1
    }

    /// Upper edge of bin `b` of feature `f` (the raw-value threshold of the split "bin ≤ b").
    pub fn threshold(&self, f: usize, b: usize) -> f64 {
        self.edges[f][b]
    }

    /// Bin of value `v` in feature `f`: the number of edges strictly below `v`.
    pub fn bin_of(&self, f: usize, v: f64) -> u8 {
        self.edges[f].partition_point(|&e| e < v) as u8
    }

    /// Bins every entry of `x` (same columns as at fit time).
    pub fn transform(&self, x: MatRef<'_>) -> Result<BinnedMatrix, FitError> {
        if x.ncols() != self.n_features() {
            return Err(FitError::Config(format!(
                "{} feature columns, the bin mapper was fitted on {}",
                x.ncols(),
                self.n_features()
            )));
        }
        crate::check_features(x, "features")?;
        let n = x.nrows();
        let p = x.ncols();
        let mut bins = vec![0u8; n * p];
        for f in 0..p {
            let col = &mut bins[f * n..(f + 1) * n];
            for (i, b) in col.iter_mut().enumerate() {
                *b = self.bin_of(f, x.get(i, f));
            }
        }
        let mut rows = vec![0u8; n * p];
        for f in 0..p {
            for (i, &b) in bins[f * n..(f + 1) * n].iter().enumerate() {
                rows[i * p + f] = b;
            }
        }
        Ok(BinnedMatrix {
            n_rows: n,
            n_bins: (0..p).map(|f| self.n_bins(f)).collect(),
            bins,
            rows,
        })
    }
}

/// Edges of one sorted column: midpoints between distinct values, at most `max_bins - 1`.
fn column_edges(sorted: &[f64], n: usize, max_bins: usize) -> Vec<f64> {
    let mut distinct: Vec<(f64, usize)> = Vec::new();
    for &v in sorted {
        match distinct.last_mut() {
            Some((last, c)) if *last == v => *c += 1,
            _ => distinct.push((v, 1)),
        }
    }
    let mid = |a: f64, b: f64| {
        let m = a + (b - a) / 2.0;
        if m.is_finite() { m } else { a }
    };
    if distinct.len() <= max_bins {
        return distinct.windows(2).map(|w| mid(w[0].0, w[1].0)).collect();
    }
    // equal-count quantile edges over the distinct values
    let mut edges = Vec::with_capacity(max_bins - 1);
    let mut cum = 0usize;
    let mut next_cut = 1usize;
    for w in distinct.windows(2) {
        cum += w[0].1;
        if edges.len() + 1 >= max_bins {
            break;
        }
        if cum * max_bins >= next_cut * n {
            edges.push(mid(w[0].0, w[1].0));
            while next_cut * n <= cum * max_bins {
                next_cut += 1;
            }
        }
    }
    edges
}

/// `u8` bin codes of a feature matrix, held both column-major (what partitioning by one
/// feature and sorting read) and row-major (what histogram building reads: all features of
/// a sample at once).
#[derive(Debug, Clone)]
pub struct BinnedMatrix {
    n_rows: usize,
    n_bins: Vec<usize>,
    bins: Vec<u8>,
    rows: Vec<u8>,
}

impl BinnedMatrix {
    pub fn n_rows(&self) -> usize {
        self.n_rows
    }
    pub fn n_features(&self) -> usize {
        self.n_bins.len()
    }
    pub fn n_bins(&self, f: usize) -> usize {
        self.n_bins[f]
    }
    /// Bin codes of feature `f` for all rows.
    pub fn column(&self, f: usize) -> &[u8] {
        &self.bins[f * self.n_rows..(f + 1) * self.n_rows]
    }
    pub fn get(&self, row: usize, f: usize) -> u8 {
        self.bins[f * self.n_rows + row]
    }
    /// Bin codes of all features of row `row`.
    pub fn row(&self, row: usize) -> &[u8] {
        let p = self.n_bins.len();
        &self.rows[row * p..(row + 1) * p]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cautraj_core::Mat;

    #[test]
    fn few_distinct_values_get_own_bins() {
        let m = Mat::from_columns(&[&[3.0, 1.0, 2.0, 2.0, 1.0]]).unwrap();
        let bm = BinMapper::fit(m.as_ref(), 255).unwrap();
        assert_eq!(bm.n_bins(0), 3);
        assert_eq!(bm.threshold(0, 0), 1.5);
        let b = bm.transform(m.as_ref()).unwrap();
        assert_eq!(b.column(0), &[2, 0, 1, 1, 0]);
        assert_eq!(b.row(2), &[1]);
    }

    #[test]
    fn many_values_are_capped_and_consistent() {
        let v: Vec<f64> = (0..10_000).map(|i| ((i * 7919) % 10_007) as f64).collect();
        let m = Mat::from_columns(&[&v]).unwrap();
        let bm = BinMapper::fit(m.as_ref(), 255).unwrap();
        assert!(
            bm.n_bins(0) <= 255 && bm.n_bins(0) > 200,
            "{}",
            bm.n_bins(0)
        );
        let b = bm.transform(m.as_ref()).unwrap();
        for (i, &x) in v.iter().enumerate() {
            let bin = b.get(i, 0) as usize;
            if bin + 1 < bm.n_bins(0) {
                assert!(x <= bm.threshold(0, bin));
            }
            if bin > 0 {
                assert!(x > bm.threshold(0, bin - 1));
            }
        }
        // roughly equal counts
        let mut counts = vec![0usize; bm.n_bins(0)];
        for &c in b.column(0) {
            counts[c as usize] += 1;
        }
        assert!(counts.iter().all(|&c| c <= 90), "{counts:?}");
    }

    /// The row-major copy holds the column-major codes.
    #[test]
    fn rows_and_columns_agree() {
        let m = Mat::from_columns(&[&[3.0, 1.0, 2.0], &[0.5, 0.5, 9.0]]).unwrap();
        let b = BinMapper::fit(m.as_ref(), 255)
            .unwrap()
            .transform(m.as_ref())
            .unwrap();
        for i in 0..3 {
            assert_eq!(b.row(i), &[b.get(i, 0), b.get(i, 1)]);
        }
        assert_eq!(b.row(2), &[1, 1]);
    }

    #[test]
    fn constant_column_has_one_bin() {
        let m = Mat::from_columns(&[&[4.0; 6]]).unwrap();
        let bm = BinMapper::fit(m.as_ref(), 16).unwrap();
        assert_eq!(bm.n_bins(0), 1);
    }
}
