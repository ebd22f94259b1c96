//! The workspace's one set of descriptive statistics, with one policy for undefined values:
//! **a statistic that is not defined on its input is NaN** — the mean, median or a quantile
//! of nothing, the sample standard deviation of fewer than two values, Pearson's r with
//! fewer than two pairs or a constant side. NaN values in the input propagate. A caller
//! that wants a fallback says so where it calls ([`or`]), so the fallback is visible in the
//! code that relies on it instead of hidden in a helper.

/// `v`, or `fallback` when `v` is NaN: the explicit fallback of the NaN policy.
pub fn or(v: f64, fallback: f64) -> f64 {
    if v.is_nan() { fallback } else { v }
}

/// Arithmetic mean; NaN for an empty slice.
pub fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.iter().sum::<f64>() / v.len() as f64
}

/// Sample standard deviation (n − 1 in the denominator); NaN for fewer than two values.
pub fn sd(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return f64::NAN;
    }
    let m = mean(v);
    (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

/// Median (the mean of the two middle values for an even count); NaN for an empty slice.
/// Values are ordered by [`f64::total_cmp`].
pub fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// Linearly interpolated quantile (Hyndman and Fan's type 7, R's and NumPy's default) of
/// unsorted data; `q` is clamped to [0, 1]; NaN for an empty slice.
pub fn quantile(v: &[f64], q: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    quantile_sorted(&s, q)
}

/// [`quantile`] of data already sorted ascending.
pub fn quantile_sorted(s: &[f64], q: f64) -> f64 {
    if s.is_empty() {
        return f64::NAN;
    }
    let h = q.clamp(0.0, 1.0) * (s.len() - 1) as f64;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(s.len() - 1);
    s[lo] + (h - lo as f64) * (s[hi] - s[lo])
}

/// Pearson's correlation of the pairs `(a[i], b[i])` over the shorter length; NaN with
/// fewer than two pairs or when either side is constant.
pub fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    if n < 2 {
        return f64::NAN;
    }
    let (ma, mb) = (mean(&a[..n]), mean(&b[..n]));
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a[..n].iter().zip(&b[..n]) {
        let (da, db) = (x - ma, y - mb);
        sab += da * db;
        saa += da * da;
        sbb += db * db;
    }
    if saa > 0.0 && sbb > 0.0 {
        sab / (saa * sbb).sqrt()
    } else {
        f64::NAN
    }
}

/// Tukey's box of the finite values of `v`: `[lower whisker, q1, median, q3, upper
/// whisker]` with type-7 quartiles and whiskers at the most extreme values within 1.5 IQR
/// of the box; `None` without finite values.
pub fn tukey_box(v: &[f64]) -> Option<[f64; 5]> {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return None;
    }
    s.sort_by(f64::total_cmp);
    let (q1, q2, q3) = (
        quantile_sorted(&s, 0.25),
        quantile_sorted(&s, 0.5),
        quantile_sorted(&s, 0.75),
    );
    let iqr = q3 - q1;
    let lo = s
        .iter()
        .copied()
        .find(|x| *x >= q1 - 1.5 * iqr)
        .unwrap_or(s[0]);
    let hi = s
        .iter()
        .rev()
        .copied()
        .find(|x| *x <= q3 + 1.5 * iqr)
        .unwrap_or(s[s.len() - 1]);
    Some([lo, q1, q2, q3, hi])
}

/// Means of `y` over `bins` bins of equal counts by the rank of `x` (ties broken by
/// position), per element: `(leave_one_out, own)`, where `own[i]` is the mean of `y` over
/// `i`'s whole bin and `leave_one_out[i]` the mean over the *other* members of the bin (NaN
/// in a bin of one). The leave-one-out mean is an honest prediction of `y` from `x` alone.
pub fn binned_means(x: &[f64], y: &[f64], bins: usize) -> (Vec<f64>, Vec<f64>) {
    let n = x.len().min(y.len());
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
    let (mut loo, mut own) = (vec![f64::NAN; n], vec![f64::NAN; n]);
    for c in order.chunks(n.div_ceil(bins.max(1)).max(1)) {
        let sum: f64 = c.iter().map(|&i| y[i]).sum();
        let m = c.len() as f64;
        for &i in c {
            own[i] = sum / m;
            if c.len() > 1 {
                loo[i] = (sum - y[i]) / (m - 1.0);
            }
        }
    }
    (loo, own)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn undefined_statistics_are_nan_and_fallbacks_are_explicit() {
        assert!(mean(&[]).is_nan());
        assert!(median(&[]).is_nan());
        assert!(quantile(&[], 0.5).is_nan());
        assert!(sd(&[1.0]).is_nan());
        assert!(pearson(&[1.0], &[2.0]).is_nan());
        assert!(pearson(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0]).is_nan());
        assert_eq!(or(mean(&[]), 0.0), 0.0);
        assert_eq!(or(2.5, 0.0), 2.5);
        assert!(mean(&[1.0, f64::NAN]).is_nan(), "NaN input propagates");
    }

    #[test]
    fn values_match_hand_computations() {
        let v = [4.0, 1.0, 3.0, 2.0];
        assert_eq!(mean(&v), 2.5);
        assert_eq!(median(&v), 2.5);
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert!((sd(&v) - (5.0f64 / 3.0).sqrt()).abs() < 1e-15);
        // type 7: h = q (n − 1)
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 1.0), 4.0);
        assert!((quantile(&v, 0.25) - 1.75).abs() < 1e-15);
        assert_eq!(quantile(&v, 7.0), 4.0, "q clamped");
        assert!((pearson(&[1.0, 2.0, 3.0], &[2.0, 4.0, 7.0]) - 0.9933992677987828).abs() < 1e-12);
        assert_eq!(pearson(&[1.0, 2.0, 3.0], &[3.0, 2.0, 1.0]), -1.0);
    }

    #[test]
    fn tukey_boxes_clip_whiskers_at_one_and_a_half_iqr() {
        let v: Vec<f64> = (0..=100).map(f64::from).collect();
        assert_eq!(tukey_box(&v).unwrap(), [0.0, 25.0, 50.0, 75.0, 100.0]);
        let mut w = v.clone();
        w.extend([1000.0, f64::NAN]);
        assert_eq!(
            tukey_box(&w).unwrap()[4],
            100.0,
            "outlier beyond the whisker"
        );
        assert!(tukey_box(&[f64::NAN]).is_none());
        assert!(tukey_box(&[]).is_none());
    }

    #[test]
    fn binned_means_are_per_rank_bin_and_leave_one_out() {
        // x out of order; two bins of three: {0, 1, 2} and {3, 4, 5} by x
        let x = [5.0, 0.0, 4.0, 1.0, 3.0, 2.0];
        let y = [6.0, 1.0, 5.0, 2.0, 4.0, 3.0];
        let (loo, own) = binned_means(&x, &y, 2);
        assert_eq!(own, vec![5.0, 2.0, 5.0, 2.0, 5.0, 2.0]);
        assert_eq!(loo, vec![4.5, 2.5, 5.0, 2.0, 5.5, 1.5]);
        // a y that depends on x only through its bin has a leave-one-out r near 1 ...
        let x: Vec<f64> = (0..200).map(|i| i as f64).collect();
        let y: Vec<f64> = x
            .iter()
            .map(|v| (v / 20.0).floor() + 0.01 * (v * 7.3).sin())
            .collect();
        let (loo, _) = binned_means(&x, &y, 10);
        assert!(pearson(&loo, &y) > 0.99);
        // ... and pure noise one near 0 (leaving one out does not reward overfitting)
        let noise: Vec<f64> = x
            .iter()
            .map(|v| (v * 12.9898).sin() * 43758.5453 % 1.0)
            .collect();
        let (loo, own) = binned_means(&x, &noise, 10);
        assert!(pearson(&loo, &noise) < 0.15, "{}", pearson(&loo, &noise));
        assert!(pearson(&own, &noise) > pearson(&loo, &noise));
        // a bin of one has no leave-one-out mean
        let (loo, own) = binned_means(&[1.0], &[2.0], 3);
        assert!(loo[0].is_nan());
        assert_eq!(own[0], 2.0);
    }

    mod properties {
        use super::super::*;
        use proptest::prelude::*;

        proptest! {
            #[test]
            fn order_statistics_lie_within_the_data(v in prop::collection::vec(-1e6f64..1e6, 1..60), q in 0.0f64..1.0) {
                let (lo, hi) = v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(*x), b.max(*x)));
                for s in [mean(&v), median(&v), quantile(&v, q)] {
                    prop_assert!(s >= lo - 1e-9 && s <= hi + 1e-9);
                }
                prop_assert!((quantile(&v, 0.5) - median(&v)).abs() <= 1e-9 * (1.0 + median(&v).abs()));
            }

            #[test]
            fn pearson_is_bounded_and_symmetric(v in prop::collection::vec((-1e3f64..1e3, -1e3f64..1e3), 2..60)) {
                let (a, b): (Vec<f64>, Vec<f64>) = v.into_iter().unzip();
                let r = pearson(&a, &b);
                prop_assert!(r.is_nan() || (-1.0 - 1e-12..=1.0 + 1e-12).contains(&r));
                let s = pearson(&b, &a);
                prop_assert!((r.is_nan() && s.is_nan()) || (r - s).abs() < 1e-12);
            }
        }
    }
}
