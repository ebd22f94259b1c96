//! ε-insensitive support vector regression with an RBF kernel on standardised inputs,
//! fitted by the crate's own SMO solver (module `smo`: libsvm's algorithm with
//! second-order working-set selection, shrinking, an LRU kernel-row cache and kernel rows
//! computed on rayon).
//!
//! The fitted model predicts `f(x) = b + Σ_i w_i exp(−γ ‖z(x) − s_i‖²)`, `z` the
//! standardisation learned at fit time, `s_i` the support vectors (the training points with
//! `w_i = α⁺_i − α⁻_i ≠ 0`) and `b = −ρ`.

use cautraj_core::{FitError, MatRef, Predict, Regressor};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::smo::{RbfKernel, SmoParams, SmoSolution, solve_eps_svr};

/// Settings of [`Svr`]. Defaults: C = 10, ε = 0.1, γ = 1/p (scikit-learn's `"scale"` on
/// standardised inputs), tolerance 1e-3, shrinking on, a 200 MB kernel cache (libsvm's and
/// scikit-learn's defaults for the last three).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SvrParams {
    pub c: f64,
    pub epsilon: f64,
    /// RBF γ; `None`: 1 / number of features.
    pub gamma: Option<f64>,
    /// Stopping tolerance on the maximal KKT violation `m(α) − M(α)`.
    pub tol: f64,
    /// Set aside bounded variables that are unlikely to move (libsvm's shrinking).
    pub shrinking: bool,
    /// Memory for cached kernel rows, in MB (rows are stored in single precision; at
    /// least two rows are always cached).
    pub cache_mb: f64,
    /// Standardise the target before the fit (its mean and standard deviation, kept by
    /// the model to map predictions back): `c` and `epsilon` are then in units of the
    /// target's standard deviation, so the same settings suit targets of any size (an
    /// absolute ε of 0.1 on targets of size 10⁻² fits a constant). Off by default.
    pub standardise_target: bool,
}

impl Default for SvrParams {
    fn default() -> Self {
        Self {
            c: 10.0,
            epsilon: 0.1,
            gamma: None,
            tol: 1e-3,
            shrinking: true,
            cache_mb: 200.0,
            standardise_target: false,
        }
    }
}

/// RBF support vector regressor.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Svr {
    pub params: SvrParams,
}

impl Svr {
    pub fn new(params: SvrParams) -> Self {
        Self { params }
    }
}

/// A fitted SVR: standardisation, support vectors (standardised, row-major), coefficients.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SvrModel {
    mean: Vec<f64>,
    scale: Vec<f64>,
    gamma: f64,
    support: Vec<f64>,
    coef: Vec<f64>,
    intercept: f64,
    /// The target's standardisation (`y = y_mean + y_scale · f`); 0 and 1 when the target
    /// was not standardised.
    #[serde(default)]
    y_mean: f64,
    #[serde(default = "one")]
    y_scale: f64,
}

fn one() -> f64 {
    1.0
}

impl SvrModel {
    /// A prediction on the standardised target scale mapped back to the target's units
    /// (the identity, bit for bit, when the target was not standardised).
    fn unscale(&self, f: f64) -> f64 {
        if self.y_mean == 0.0 && self.y_scale == 1.0 {
            f
        } else {
            self.y_mean + self.y_scale * f
        }
    }
    pub fn n_support(&self) -> usize {
        self.coef.len()
    }
    pub fn n_features(&self) -> usize {
        self.mean.len()
    }
    pub fn predict_row(&self, x: &[f64]) -> f64 {
        let p = self.mean.len();
        let z: Vec<f64> = (0..p)
            .map(|j| (x.get(j).copied().unwrap_or(self.mean[j]) - self.mean[j]) / self.scale[j])
            .collect();
        let mut f = self.intercept;
        for (sv, w) in self.support.chunks_exact(p.max(1)).zip(&self.coef) {
            let d2: f64 = sv.iter().zip(&z).map(|(a, b)| (a - b) * (a - b)).sum();
            f += w * (-self.gamma * d2).exp();
        }
        self.unscale(if f.is_finite() { f } else { self.intercept })
    }
    pub fn try_predict(&self, x: MatRef<'_>) -> Result<Vec<f64>, FitError> {
        crate::check_predict(x, self.n_features())?;
        Ok(self.predict(x))
    }
}

impl Predict for SvrModel {
    /// [`SvrModel::predict_row`] for every row, bit for bit, with the support vectors held
    /// column-major so that the distances of a block of them are computed together.
    fn predict(&self, x: MatRef<'_>) -> Vec<f64> {
        let p = self.mean.len();
        let kernel = RbfKernel::new(&self.support, self.coef.len(), p, self.gamma);
        (0..x.nrows())
            .into_par_iter()
            .with_min_len(64)
            .map(|i| {
                let row = x.row(i);
                let z: Vec<f64> = (0..p)
                    .map(|j| {
                        (row.get(j).copied().unwrap_or(self.mean[j]) - self.mean[j]) / self.scale[j]
                    })
                    .collect();
                let f = kernel.weighted_sum(&z, &self.coef, self.intercept);
                self.unscale(if f.is_finite() { f } else { self.intercept })
            })
            .collect()
    }
}

/// What one SVR fit cost: solver iterations and kernel rows computed (cache misses).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SvrFitStats {
    pub iterations: u64,
    pub kernel_rows: u64,
}

impl Regressor for Svr {
    type Model = SvrModel;
    fn name(&self) -> String {
        "svr".into()
    }
    fn fit(&self, x: MatRef<'_>, y: &[f64]) -> Result<SvrModel, FitError> {
        self.fit_with_stats(x, y).map(|(m, _)| m)
    }
}

impl Svr {
    /// [`Regressor::fit`] with the solver's work counts.
    pub fn fit_with_stats(
        &self,
        x: MatRef<'_>,
        y: &[f64],
    ) -> Result<(SvrModel, SvrFitStats), FitError> {
        let (m, sol) = self.fit_dual(x, y)?;
        Ok((
            m,
            SvrFitStats {
                iterations: sol.iterations,
                kernel_rows: sol.kernel_rows,
            },
        ))
    }

    /// The model and the solver's solution (dual coefficient of every training row).
    fn fit_dual(&self, x: MatRef<'_>, y: &[f64]) -> Result<(SvrModel, SmoSolution), FitError> {
        let p = &self.params;
        crate::check_training(x, y, None)?;
        let pos = |v: f64| v > 0.0 && v.is_finite();
        if !(pos(p.c) && p.epsilon >= 0.0 && p.epsilon.is_finite() && pos(p.tol)) {
            return Err(FitError::Config(
                "SVR needs c > 0, epsilon >= 0 and tol > 0".into(),
            ));
        }
        if p.gamma.is_some_and(|g| !pos(g)) {
            return Err(FitError::Config("SVR gamma must be positive".into()));
        }
        if !(p.cache_mb > 0.0 && p.cache_mb.is_finite()) {
            return Err(FitError::Config("SVR cache_mb must be positive".into()));
        }
        let (n, nf) = (x.nrows(), x.ncols());
        let (mean, scale) = standardisation(x);
        let z = standardise(x, &mean, &scale);
        let gamma = p.gamma.unwrap_or(1.0 / nf as f64);
        let kernel = RbfKernel::new(&z, n, nf, gamma);
        let row_bytes = (n * std::mem::size_of::<f32>()) as f64;
        let (y_mean, y_scale) = if p.standardise_target {
            let m = y.iter().sum::<f64>() / n as f64;
            let sd = (y.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / n as f64).sqrt();
            (m, if sd > 0.0 && sd.is_finite() { sd } else { 1.0 })
        } else {
            (0.0, 1.0)
        };
        let y_fit: Vec<f64>;
        let y_used: &[f64] = if p.standardise_target {
            y_fit = y.iter().map(|v| (v - y_mean) / y_scale).collect();
            &y_fit
        } else {
            y
        };
        let sol = solve_eps_svr(
            &kernel,
            y_used,
            &SmoParams {
                c: p.c,
                epsilon: p.epsilon,
                tol: p.tol,
                shrinking: p.shrinking,
                cache_rows: (p.cache_mb * 1024.0 * 1024.0 / row_bytes) as usize,
            },
        );
        let intercept = if sol.rho.is_finite() { -sol.rho } else { 0.0 };
        let mut support = Vec::new();
        let mut coef = Vec::new();
        for (i, &w) in sol.coef.iter().enumerate() {
            if w != 0.0 {
                support.extend_from_slice(&z[i * nf..(i + 1) * nf]);
                coef.push(w);
            }
        }
        Ok((
            SvrModel {
                mean,
                scale,
                gamma,
                support,
                coef,
                intercept,
                y_mean,
                y_scale,
            },
            sol,
        ))
    }
}

/// Column means and standard deviations (1 for constant columns).
fn standardisation(x: MatRef<'_>) -> (Vec<f64>, Vec<f64>) {
    let n = x.nrows() as f64;
    let p = x.ncols();
    let mut mean = vec![0.0; p];
    for i in 0..x.nrows() {
        for (m, v) in mean.iter_mut().zip(x.row(i)) {
            *m += v / n;
        }
    }
    let mut var = vec![0.0; p];
    for i in 0..x.nrows() {
        for ((s, v), m) in var.iter_mut().zip(x.row(i)).zip(&mean) {
            *s += (v - m) * (v - m) / n;
        }
    }
    let scale = var
        .into_iter()
        .map(|v| if v.sqrt() > 1e-12 { v.sqrt() } else { 1.0 })
        .collect();
    (mean, scale)
}

fn standardise(x: MatRef<'_>, mean: &[f64], scale: &[f64]) -> Vec<f64> {
    let mut z = Vec::with_capacity(x.nrows() * x.ncols());
    for i in 0..x.nrows() {
        z.extend(
            x.row(i)
                .iter()
                .zip(mean)
                .zip(scale)
                .map(|((v, m), s)| (v - m) / s),
        );
    }
    z
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;
    use cautraj_core::Mat;
    use proptest::prelude::*;

    fn rbf(a: &[f64], b: &[f64], gamma: f64) -> f64 {
        let d2: f64 = a.iter().zip(b).map(|(u, v)| (u - v) * (u - v)).sum();
        (-gamma * d2).exp()
    }

    /// The KKT conditions of the ε-SVR dual at a fitted model, in double precision: with
    /// `u_k = Σ_i w_i K(z_i, z_k)`, the largest `−y_t ∇_t` over the variables that may grow
    /// (`m`) exceeds the smallest over those that may shrink (`M`) by at most `tol`, and
    /// the intercept lies in `[m − tol, M + tol]`. `slack` covers the single-precision
    /// kernel cache. Returns `m − M`.
    fn kkt_violation(
        model: &SvrModel,
        w: &[f64],
        x: MatRef<'_>,
        y: &[f64],
        c: f64,
        eps: f64,
        slack: f64,
    ) -> f64 {
        let n = x.nrows();
        let z = standardise(x, &model.mean, &model.scale);
        let p = model.n_features();
        let (mut up, mut low) = (f64::NEG_INFINITY, f64::INFINITY);
        for k in 0..n {
            let u: f64 = (0..n)
                .map(|i| w[i] * rbf(&z[i * p..(i + 1) * p], &z[k * p..(k + 1) * p], model.gamma))
                .sum();
            let (ap, am) = (w[k].max(0.0), (-w[k]).max(0.0));
            assert!(ap <= c * (1.0 + 1e-12) && am <= c * (1.0 + 1e-12));
            // α⁺ (y = +1): −y∇ = z − ε − u; α⁻ (y = −1): −y∇ = z + ε − u
            let (vp, vm) = (y[k] - eps - u, y[k] + eps - u);
            if ap < c {
                up = up.max(vp);
            }
            if ap > 0.0 {
                low = low.min(vp);
            }
            if am > 0.0 {
                up = up.max(vm);
            }
            if am < c {
                low = low.min(vm);
            }
        }
        let tol = model_tol();
        assert!(
            model.intercept >= up - tol - slack && model.intercept <= low + tol + slack,
            "intercept {} outside [{up}, {low}]",
            model.intercept
        );
        up - low
    }

    fn model_tol() -> f64 {
        SvrParams::default().tol
    }

    /// The ε-SVR dual in `β = α⁺ − α⁻` solved exactly by enumeration: every point is at 0,
    /// at ±C or free with a sign; for each assignment the free β and the intercept solve
    /// the stationarity equations and the equality constraint, and the first assignment
    /// that satisfies every KKT condition is the (unique, K being positive definite)
    /// optimum. Feasible for a handful of points only (5ⁿ assignments).
    fn brute_dual(k: &[Vec<f64>], z: &[f64], c: f64, eps: f64) -> (Vec<f64>, Option<f64>) {
        let n = z.len();
        let total = 5usize.pow(n as u32);
        for code in 0..total {
            // state per point: 0 → β = 0, 1 → +C, 2 → −C, 3 → free > 0, 4 → free < 0
            let state: Vec<usize> = (0..n).map(|i| code / 5usize.pow(i as u32) % 5).collect();
            let free: Vec<usize> = (0..n).filter(|&i| state[i] >= 3).collect();
            let mut beta: Vec<f64> = state
                .iter()
                .map(|&s| match s {
                    1 => c,
                    2 => -c,
                    _ => 0.0,
                })
                .collect();
            if free.is_empty() {
                // b is not determined by equations: any b in the interval the KKT
                // conditions leave (Σβ = 0 must hold already)
                if beta.iter().sum::<f64>().abs() > 1e-12 {
                    continue;
                }
                let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
                for i in 0..n {
                    let r = z[i] - (0..n).map(|j| k[i][j] * beta[j]).sum::<f64>();
                    match state[i] {
                        0 => {
                            lo = lo.max(r - eps);
                            hi = hi.min(r + eps);
                        }
                        1 => hi = hi.min(r - eps),
                        _ => lo = lo.max(r + eps),
                    }
                }
                if lo <= hi + 1e-9 {
                    return (beta, None);
                }
                continue;
            }
            // unknowns: β_F and b; rows: f_i = z_i − ε s_i for i ∈ F, Σβ = 0
            let m = free.len() + 1;
            let mut a = vec![vec![0.0; m + 1]; m];
            for (r, &i) in free.iter().enumerate() {
                for (cidx, &j) in free.iter().enumerate() {
                    a[r][cidx] = k[i][j];
                }
                a[r][m - 1] = 1.0;
                let s = if state[i] == 3 { 1.0 } else { -1.0 };
                let fixed: f64 = (0..n).map(|j| k[i][j] * beta[j]).sum();
                a[r][m] = z[i] - eps * s - fixed;
            }
            a[m - 1][..free.len()].fill(1.0);
            a[m - 1][m] = -beta.iter().sum::<f64>();
            let Some(sol) = gauss(a) else { continue };
            for (r, &i) in free.iter().enumerate() {
                beta[i] = sol[r];
            }
            let b = sol[m - 1];
            let ok = (0..n).all(|i| {
                let f: f64 = (0..n).map(|j| k[i][j] * beta[j]).sum::<f64>() + b;
                let r = z[i] - f;
                let t = 1e-9;
                match state[i] {
                    0 => r.abs() <= eps + t,
                    1 => r >= eps - t,
                    2 => r <= -eps + t,
                    3 => beta[i] > 0.0 && beta[i] < c,
                    _ => beta[i] < 0.0 && beta[i] > -c,
                }
            });
            if ok {
                return (beta, Some(b));
            }
        }
        panic!("no KKT point found");
    }

    /// Gaussian elimination with partial pivoting on an augmented matrix.
    fn gauss(mut a: Vec<Vec<f64>>) -> Option<Vec<f64>> {
        let m = a.len();
        for col in 0..m {
            let piv = (col..m).max_by(|&r, &s| a[r][col].abs().total_cmp(&a[s][col].abs()))?;
            if a[piv][col].abs() < 1e-12 {
                return None;
            }
            a.swap(col, piv);
            let pivot_row = a[col].clone();
            for (r, row) in a.iter_mut().enumerate() {
                if r != col {
                    let f = row[col] / pivot_row[col];
                    for (v, p) in row[col..].iter_mut().zip(&pivot_row[col..]) {
                        *v -= f * p;
                    }
                }
            }
        }
        Some((0..m).map(|r| a[r][m] / a[r][r]).collect())
    }

    fn random_problem(seed: u64, n: usize, p: usize) -> (Mat, Vec<f64>) {
        let mut r = SplitMix64::new(seed);
        let x: Vec<f64> = (0..n * p).map(|_| r.next_f64() * 3.0).collect();
        let y: Vec<f64> = (0..n)
            .map(|i| 2.0 * x[i * p].sin() + 0.3 * r.normal())
            .collect();
        (Mat::from_row_major(n, p, x).unwrap(), y)
    }

    /// On tiny problems the solver reaches the exact optimum of the dual (found by
    /// enumeration), with bounded and free support vectors among the cases.
    #[test]
    fn equals_the_enumerated_optimum_on_tiny_problems() {
        let (mut n_bounded, mut n_free) = (0, 0);
        for seed in 0..30u64 {
            let n = 2 + seed as usize % 4;
            let (x, y) = random_problem(seed, n, 2);
            let c = [0.5, 2.0, 10.0][seed as usize % 3];
            let eps = [0.05, 0.2][seed as usize % 2];
            let params = SvrParams {
                c,
                epsilon: eps,
                tol: 1e-10,
                ..SvrParams::default()
            };
            let (model, sol) = Svr::new(params).fit_dual(x.as_ref(), &y).unwrap();
            let z = standardise(x.as_ref(), &model.mean, &model.scale);
            let k: Vec<Vec<f64>> = (0..n)
                .map(|i| {
                    (0..n)
                        .map(|j| rbf(&z[i * 2..i * 2 + 2], &z[j * 2..j * 2 + 2], model.gamma))
                        .collect()
                })
                .collect();
            let (beta, b) = brute_dual(&k, &y, c, eps);
            let ours = &sol.coef;
            for (a, e) in ours.iter().zip(&beta) {
                // single-precision kernel rows in the solver
                assert!(
                    (a - e).abs() < 1e-4 * c,
                    "seed {seed}: {ours:?} vs {beta:?}"
                );
            }
            if let Some(b) = b {
                assert!(
                    (model.intercept - b).abs() < 1e-4 * c,
                    "seed {seed}: b {} vs {b}",
                    model.intercept
                );
            }
            n_bounded += beta.iter().filter(|v| v.abs() == c).count();
            n_free += beta.iter().filter(|v| v.abs() > 0.0 && v.abs() < c).count();
        }
        assert!(
            n_bounded > 5 && n_free > 5,
            "{n_bounded} bounded, {n_free} free"
        );
    }

    /// Shrinking and the cache size change the path, not the answer: every variant meets
    /// the stopping rule, and a two-row cache gives the bit-identical model of a full one
    /// (kernel rows are recomputed bit for bit), also on one thread.
    #[test]
    fn shrinking_cache_and_threads_do_not_change_the_solution() {
        let (x, y) = crate::synthetic::friedman1(600, 1.0, 8);
        let fit = |shrinking: bool, cache_mb: f64| {
            Svr::new(SvrParams {
                shrinking,
                cache_mb,
                ..SvrParams::default()
            })
            .fit_dual(x.as_ref(), &y)
            .unwrap()
        };
        let full = fit(true, 200.0);
        let tiny = fit(true, 1e-6);
        assert_eq!(full.0, tiny.0);
        let one_thread = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| fit(true, 200.0));
        assert_eq!(full.0, one_thread.0);
        let plain = fit(false, 200.0);
        let slack = 1e-6 * 600.0 * 10.0;
        for (m, sol) in [&full, &plain] {
            let v = kkt_violation(m, &sol.coef, x.as_ref(), &y, 10.0, 0.1, slack);
            assert!(v <= model_tol() + slack, "violation {v}");
        }
        // fewer kernel rows with shrinking and a large cache than with a two-row cache
        assert!(full.1.kernel_rows < tiny.1.kernel_rows);
        let d = crate::synthetic::rmse(&full.0.predict(x.as_ref()), &plain.0.predict(x.as_ref()));
        assert!(d < 0.01, "{d}");
    }

    #[test]
    fn fits_a_sine_and_round_trips_through_serde() {
        let (x, y) = random_problem(4, 150, 2);
        let model = Svr::default().fit(x.as_ref(), &y).unwrap();
        let pred = model.predict(x.as_ref());
        let truth: Vec<f64> = (0..150).map(|i| 2.0 * x.get(i, 0).sin()).collect();
        let rmse = crate::synthetic::rmse(&pred, &truth);
        assert!(rmse < 0.15, "{rmse}");
        assert!(model.n_support() > 0 && model.n_support() < 150);
        // the batch prediction is the row-by-row one, bit for bit
        let by_row: Vec<f64> = (0..150).map(|i| model.predict_row(x.row(i))).collect();
        assert_eq!(by_row, pred);
        let back: SvrModel = serde_json::from_str(&serde_json::to_string(&model).unwrap()).unwrap();
        // serde_json's float parsing may differ from the written value in the last bit
        for (a, b) in back.predict(x.as_ref()).iter().zip(&pred) {
            assert!((a - b).abs() <= 1e-12 * (1.0 + b.abs()), "{a} vs {b}");
        }
    }

    #[test]
    fn a_standardised_target_makes_the_fit_independent_of_the_target_scale() {
        let (x, y) = random_problem(6, 150, 2);
        let params = SvrParams {
            standardise_target: true,
            ..SvrParams::default()
        };
        let base = Svr::new(params.clone()).fit(x.as_ref(), &y).unwrap();
        let p0 = base.predict(x.as_ref());
        // the same problem with the target shrunk to the size of a CATE (10^-2) and shifted
        let small: Vec<f64> = y.iter().map(|v| 0.01 * v + 3.0).collect();
        let m = Svr::new(params).fit(x.as_ref(), &small).unwrap();
        let p = m.predict(x.as_ref());
        // the same fit up to the solver's tolerance (1e-3 on the standardised scale): the
        // two standardised targets differ in their last bits
        for (a, b) in p.iter().zip(&p0) {
            assert!((a - (0.01 * b + 3.0)).abs() < 1e-4, "{a} vs {b}");
        }
        let (k, k0) = (m.n_support() as f64, base.n_support() as f64);
        assert!((k - k0).abs() <= 0.05 * k0, "{k} vs {k0} support vectors");
        let by_row: Vec<f64> = (0..150).map(|i| m.predict_row(x.row(i))).collect();
        assert_eq!(by_row, p);
        // without it, an absolute ε of 0.1 on that target fits a constant: no support vector
        // moves off the tube and every prediction is the same
        let raw = Svr::default().fit(x.as_ref(), &small).unwrap();
        let pr = raw.predict(x.as_ref());
        assert!(
            pr.iter().all(|v| (v - pr[0]).abs() < 1e-12),
            "{:?}",
            &pr[..3]
        );
        // a model written before the field existed reads back with the identity
        let mut v: serde_json::Value = serde_json::to_value(&raw).unwrap();
        let o = v.as_object_mut().unwrap();
        o.remove("y_mean");
        o.remove("y_scale");
        let old: SvrModel = serde_json::from_value(v).unwrap();
        assert_eq!(old.predict(x.as_ref()), pr);
    }

    #[test]
    fn fewer_rows_than_features() {
        let x = Mat::from_row_major(2, 5, vec![0.0, 1.0, 2.0, 3.0, 4.0, 1.0, 0.0, 2.0, 5.0, 4.0])
            .unwrap();
        let y = [1.0, 3.0];
        let m = Svr::default().fit(x.as_ref(), &y).unwrap();
        let p = m.predict(x.as_ref());
        // the ε-tube (0.1) around both targets is reachable with C = 10
        assert!(
            (p[0] - 1.0).abs() < 0.2 && (p[1] - 3.0).abs() < 0.2,
            "{p:?}"
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 48,
            rng_seed: proptest::test_runner::RngSeed::Fixed(0x5E12),
            ..ProptestConfig::default()
        })]

        /// The stopping rule holds at every solution: KKT conditions within the tolerance,
        /// duplicated rows, constant columns and both cache settings included.
        #[test]
        fn kkt_conditions_hold_at_the_solution(
            n in 1usize..40,
            p in 1usize..4,
            seed in 0u64..1000,
            c in prop_oneof![Just(0.1), Just(1.0), Just(10.0), Just(100.0)],
            eps in prop_oneof![Just(0.0), Just(0.1), Just(0.5)],
            discrete in any::<bool>(),
            shrinking in any::<bool>(),
        ) {
            let mut r = SplitMix64::new(seed);
            let x: Vec<f64> = (0..n * p)
                .map(|_| if discrete { r.below(3) as f64 } else { r.normal() * 5.0 })
                .collect();
            let y: Vec<f64> = (0..n).map(|i| x[i * p] + 2.0 * r.normal()).collect();
            let x = Mat::from_row_major(n, p, x).unwrap();
            let params = SvrParams { c, epsilon: eps, shrinking, ..SvrParams::default() };
            let (model, sol) = Svr::new(params).fit_dual(x.as_ref(), &y).unwrap();
            let slack = 1e-6 * n as f64 * c + 1e-9;
            let v = kkt_violation(&model, &sol.coef, x.as_ref(), &y, c, eps, slack);
            prop_assert!(v <= model_tol() + slack, "violation {}", v);
        }
    }
}
