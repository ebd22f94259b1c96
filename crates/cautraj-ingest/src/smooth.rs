//! Savitzky–Golay smoothing and differentiation of uniformly sampled series, for datasets
//! that publish positions but no (or no lateral) velocities and accelerations (CitySim,
//! NGSIM).
//!
//! Savitzky & Golay (1964), "Smoothing and differentiation of data by simplified least
//! squares procedures", Anal. Chem. 36(8): each output sample is the value (or the `q`-th
//! derivative) at that sample of the least-squares polynomial of degree `p` fitted to the
//! `2m + 1` samples of a window. In the interior the window is centred; within `m` samples
//! of either end the first / last full window is used and its polynomial evaluated at the
//! sample's offset (the usual "polynomial fit at the edges" mode), so that no sample is
//! lost and no padding is invented.

/// Least-squares filter coefficients `c_k` (`k = 0..2m+1`) such that
/// `Σ c_k x_k / dt^q` is the `q`-th derivative at offset `e` (in samples, `−m ≤ e ≤ m`,
/// relative to the window centre) of the degree-`p` polynomial fitted to the window:
/// `c = (d^q/dx^q [1, x, …, x^p])(e) · (AᵀA)⁻¹ Aᵀ` with `A_kj = (k − m)^j`.
fn coefficients(m: usize, p: usize, q: usize, e: f64) -> Vec<f64> {
    let n = 2 * m + 1;
    let np = p + 1;
    // normal matrix AᵀA (np × np) and its inverse by Gauss–Jordan elimination
    let mut ata = vec![0.0; np * np];
    for k in 0..n {
        let x = k as f64 - m as f64;
        for i in 0..np {
            for j in 0..np {
                ata[i * np + j] += x.powi((i + j) as i32);
            }
        }
    }
    let mut inv = vec![0.0; np * np];
    for i in 0..np {
        inv[i * np + i] = 1.0;
    }
    for col in 0..np {
        let piv = (col..np)
            .max_by(|&a, &b| ata[a * np + col].abs().total_cmp(&ata[b * np + col].abs()))
            .unwrap_or(col);
        for j in 0..np {
            ata.swap(col * np + j, piv * np + j);
            inv.swap(col * np + j, piv * np + j);
        }
        let d = ata[col * np + col];
        for j in 0..np {
            ata[col * np + j] /= d;
            inv[col * np + j] /= d;
        }
        for r in 0..np {
            if r != col {
                let f = ata[r * np + col];
                for j in 0..np {
                    ata[r * np + j] -= f * ata[col * np + j];
                    inv[r * np + j] -= f * inv[col * np + j];
                }
            }
        }
    }
    // derivative of the monomials at e: d^q/dx^q x^j = j!/(j−q)! x^(j−q)
    let mut g = vec![0.0; np];
    for (j, gj) in g.iter_mut().enumerate().skip(q) {
        let falling: f64 = ((j - q + 1)..=j).map(|v| v as f64).product();
        *gj = falling * e.powi((j - q) as i32);
    }
    // w = g · inv, then c_k = Σ_j w_j x_k^j
    let w: Vec<f64> = (0..np)
        .map(|j| (0..np).map(|i| g[i] * inv[i * np + j]).sum())
        .collect();
    (0..n)
        .map(|k| {
            let x = k as f64 - m as f64;
            w.iter()
                .enumerate()
                .map(|(j, wj)| wj * x.powi(j as i32))
                .sum()
        })
        .collect()
}

/// A Savitzky–Golay filter: half window `m` (window `2m + 1` samples), degree `p`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SavitzkyGolay {
    pub half_window: usize,
    pub degree: usize,
}

impl SavitzkyGolay {
    /// Smoothed values and first and second derivatives of `x` sampled every `dt` seconds
    /// (see the module documentation for the formula and the edge rule). Series shorter
    /// than the window use the longest odd window that fits and a degree below its length;
    /// a single sample has zero derivatives.
    pub fn apply(&self, x: &[f64], dt: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let n = x.len();
        if n <= 1 {
            return (x.to_vec(), vec![0.0; n], vec![0.0; n]);
        }
        let m = self
            .half_window
            .min((n - 1) / 2)
            .max(if n >= 3 { 1 } else { 0 });
        if m == 0 {
            // two samples: a straight line
            let v = (x[1] - x[0]) / dt;
            return (x.to_vec(), vec![v; 2], vec![0.0; 2]);
        }
        let p = self.degree.min(2 * m).max(1);
        let w = 2 * m + 1;
        let mut out = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
        for (q, o) in out.iter_mut().enumerate() {
            if q > p {
                continue;
            }
            let scale = dt.powi(q as i32);
            let centre = coefficients(m, p, q, 0.0);
            for i in m..n - m {
                let acc: f64 = centre
                    .iter()
                    .zip(&x[i - m..i + m + 1])
                    .map(|(c, v)| c * v)
                    .sum();
                o[i] = acc / scale;
            }
            for i in 0..m {
                let c = coefficients(m, p, q, i as f64 - m as f64);
                o[i] = c.iter().zip(&x[..w]).map(|(c, v)| c * v).sum::<f64>() / scale;
                let c = coefficients(m, p, q, m as f64 - i as f64);
                let j = n - 1 - i;
                o[j] = c.iter().zip(&x[n - w..]).map(|(c, v)| c * v).sum::<f64>() / scale;
            }
        }
        let [a, b, c] = out;
        (a, b, c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classic_five_point_coefficients() {
        // SG 1964 table: 5-point quadratic smoothing (−3, 12, 17, 12, −3)/35 and
        // first derivative (−2, −1, 0, 1, 2)/10
        let c = coefficients(2, 2, 0, 0.0);
        let want = [-3.0, 12.0, 17.0, 12.0, -3.0].map(|v| v / 35.0);
        assert!(
            c.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12),
            "{c:?}"
        );
        let c = coefficients(2, 2, 1, 0.0);
        let want = [-2.0, -1.0, 0.0, 1.0, 2.0].map(|v| v / 10.0);
        assert!(
            c.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12),
            "{c:?}"
        );
    }

    #[test]
    fn quadratics_are_differentiated_exactly_edges_included() {
        let dt = 1.0 / 30.0;
        let x: Vec<f64> = (0..40)
            .map(|k| {
                let t = k as f64 * dt;
                1.0 + 2.0 * t + 1.5 * t * t
            })
            .collect();
        let (s, v, a) = SavitzkyGolay {
            half_window: 7,
            degree: 2,
        }
        .apply(&x, dt);
        for k in 0..40 {
            let t = k as f64 * dt;
            assert!((s[k] - x[k]).abs() < 1e-9);
            assert!((v[k] - (2.0 + 3.0 * t)).abs() < 1e-7, "{k}: {}", v[k]);
            assert!((a[k] - 3.0).abs() < 1e-5, "{k}: {}", a[k]);
        }
        // short series do not panic
        for n in 0..6 {
            let (s, v, a) = SavitzkyGolay {
                half_window: 7,
                degree: 2,
            }
            .apply(&x[..n], dt);
            assert_eq!((s.len(), v.len(), a.len()), (n, n, n));
        }
    }
}
