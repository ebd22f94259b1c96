//! K-fold cross-fitting: out-of-fold predictions for any [`Regressor`], the building block of
//! double machine learning (paper eqs. 11–13: the nuisances E[y | X, W] and E[T | X, W] are
//! predicted for each row by a model that never saw that row).

use cautraj_core::{FitError, MatRef, Predict, Regressor};
use serde::{Deserialize, Serialize};

use crate::rng::SplitMix64;

/// Seeded fold assignment: a random permutation of the rows dealt round-robin into `k` folds
/// (fold sizes differ by at most one).
pub fn kfold_assignment(n: usize, k: usize, seed: u64) -> Vec<usize> {
    let mut order: Vec<usize> = (0..n).collect();
    SplitMix64::stream(seed, 0xF01D).shuffle(&mut order);
    let mut folds = vec![0; n];
    for (pos, &row) in order.iter().enumerate() {
        folds[row] = pos % k.max(1);
    }
    folds
}

/// Out-of-fold predictions and the fold of each row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CrossFit {
    pub predictions: Vec<f64>,
    pub folds: Vec<usize>,
}

/// `k`-fold cross-fitting with seeded folds (`2 <= k <= n`).
pub fn cross_fit<R: Regressor>(
    reg: &R,
    x: MatRef<'_>,
    y: &[f64],
    k: usize,
    seed: u64,
) -> Result<CrossFit, FitError> {
    if x.nrows() == 0 {
        return Err(FitError::Empty);
    }
    if k < 2 || k > x.nrows() {
        return Err(FitError::Config(format!(
            "cross-fitting needs 2 <= k <= n, got k = {k} with n = {}",
            x.nrows()
        )));
    }
    let folds = kfold_assignment(x.nrows(), k, seed);
    let predictions = cross_fit_with_folds(reg, x, y, None, &folds)?;
    Ok(CrossFit { predictions, folds })
}

/// What [`cross_fit_by`] reports when a fold holds every row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NothingToTrain;

/// The workspace's one cross-fitting loop: for every fold `f` of `folds` (values `0..k`),
/// `fit_predict(train, test)` fits on the rows not in `f` and returns its predictions of
/// the rows in `f`, in `test` order; folds run in parallel, and the out-of-fold
/// predictions come back in row order. Empty folds are skipped; a fold holding every row
/// gives `nothing_to_train(NothingToTrain)`.
pub fn cross_fit_by<E: Send>(
    folds: &[usize],
    fit_predict: impl Fn(&[usize], &[usize]) -> Result<Vec<f64>, E> + Sync,
    nothing_to_train: impl Fn(NothingToTrain) -> E + Sync,
) -> Result<Vec<f64>, E> {
    use rayon::prelude::*;
    let n = folds.len();
    let k = folds.iter().max().map_or(0, |m| m + 1);
    let parts: Vec<(Vec<usize>, Vec<f64>)> = (0..k)
        .into_par_iter()
        .map(|f| {
            let test: Vec<usize> = (0..n).filter(|&i| folds[i] == f).collect();
            if test.is_empty() {
                return Ok((test, Vec::new()));
            }
            let train: Vec<usize> = (0..n).filter(|&i| folds[i] != f).collect();
            if train.is_empty() {
                return Err(nothing_to_train(NothingToTrain));
            }
            let p = fit_predict(&train, &test)?;
            Ok((test, p))
        })
        .collect::<Result<_, E>>()?;
    let mut out = vec![0.0; n];
    for (idx, p) in parts {
        for (i, v) in idx.into_iter().zip(p) {
            out[i] = v;
        }
    }
    Ok(out)
}

/// Cross-fitting of a [`Regressor`] with a given fold per row (e.g. grouped folds) and
/// optional weights ([`cross_fit_by`]).
pub fn cross_fit_with_folds<R: Regressor>(
    reg: &R,
    x: MatRef<'_>,
    y: &[f64],
    weights: Option<&[f64]>,
    folds: &[usize],
) -> Result<Vec<f64>, FitError> {
    crate::check_training(x, y, weights)?;
    if folds.len() != y.len() {
        return Err(FitError::Length {
            rows: y.len(),
            targets: folds.len(),
        });
    }
    cross_fit_by(
        folds,
        |train, test| {
            let xt = x.select_rows(train);
            let yt: Vec<f64> = train.iter().map(|&i| y[i]).collect();
            let model = match weights {
                None => reg.fit(xt.as_ref(), &yt)?,
                Some(w) => {
                    let wt: Vec<f64> = train.iter().map(|&i| w[i]).collect();
                    reg.fit_weighted(xt.as_ref(), &yt, &wt)?
                }
            };
            Ok(model.predict(x.select_rows(test).as_ref()))
        },
        |_| FitError::Config("a fold contains every row: nothing left to train on".into()),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use cautraj_core::Mat;

    /// A "regressor" that remembers its training rows and predicts 1 for a row it has seen.
    struct Memorise;
    struct Memory(Vec<Vec<f64>>);
    impl Predict for Memory {
        fn predict(&self, x: MatRef<'_>) -> Vec<f64> {
            (0..x.nrows())
                .map(|i| f64::from(self.0.iter().any(|r| r.as_slice() == x.row(i))))
                .collect()
        }
    }
    impl Regressor for Memorise {
        type Model = Memory;
        fn fit(&self, x: MatRef<'_>, _y: &[f64]) -> Result<Memory, FitError> {
            Ok(Memory((0..x.nrows()).map(|i| x.row(i).to_vec()).collect()))
        }
    }

    #[test]
    fn never_predicts_a_row_with_a_model_trained_on_it() {
        let n = 53;
        let x = Mat::from_columns(&[&(0..n).map(|i| i as f64).collect::<Vec<_>>()]).unwrap();
        let y = vec![0.0; n];
        for k in [2, 5, 10] {
            let cf = cross_fit(&Memorise, x.as_ref(), &y, k, 9).unwrap();
            assert!(cf.predictions.iter().all(|&p| p == 0.0));
            let mut sizes = vec![0; k];
            for &f in &cf.folds {
                sizes[f] += 1;
            }
            assert!(sizes.iter().max().unwrap() - sizes.iter().min().unwrap() <= 1);
        }
        assert_eq!(kfold_assignment(n, 5, 1), kfold_assignment(n, 5, 1));
        assert_ne!(kfold_assignment(n, 5, 1), kfold_assignment(n, 5, 2));
        assert!(cross_fit(&Memorise, x.as_ref(), &y, 1, 0).is_err());
    }
}
