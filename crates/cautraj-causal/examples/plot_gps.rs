//! What it teaches: the generalised-propensity-score estimate of a continuous treatment's
//! dose–response μ(t) = E[Y(t)] (paper eqs. 7–10) recovers a known curve that the naive
//! regression of Y on T gets wrong, because the confounders W drive both T and Y.
//!
//! The synthetic table: W ~ N(0, I₂), T = 1 + 0.8 W₁ − 0.5 W₂ + ν with ν ~ N(0, 1), and
//! Y = 0.5 T − 0.15 T² + 3 r(T, W) + ε, where r(t, w) is the normal density of T given W
//! (eq. 8): W confounds T and Y through the score, as the GPS model assumes, so the
//! quadratic outcome model of eq. 9 is correctly specified. The true dose–response is
//! μ(t) = 0.5 t − 0.15 t² + 3 mean_i r(t, W_i). `gps_estimate` fits T | W (eq. 8), the
//! outcome model in T and the estimated score R (eq. 9) and averages it over the sample at
//! every grid point (eq. 10), with a bootstrap band.
//!
//! Run: `cargo run -p cautraj-causal --example plot_gps -- OUT.svg`
//! (default `target/examples/plot_gps.svg`).

use std::error::Error;
use std::path::{Path, PathBuf};

use cautraj_causal::GpsConfig;
use cautraj_causal::gps::gps_estimate;
use cautraj_causal::linalg::rng;
use cautraj_core::Mat;
use plotters::prelude::*;
use rand_distr::{Distribution, StandardNormal};

/// The density of T given W, r(t, w) (eq. 8 with the true α and σ = 1).
fn score(t: f64, w1: f64, w2: f64) -> f64 {
    let z = t - (1.0 + 0.8 * w1 - 0.5 * w2);
    (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt()
}

fn main() -> Result<(), Box<dyn Error>> {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "target/examples/plot_gps.svg".into()),
    );
    let n = 2000;
    let mut r = rng(7, 0, 0);
    let mut normal = || -> f64 { StandardNormal.sample(&mut r) };
    let mut w = Mat::zeros(n, 2);
    let (mut t, mut y) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for i in 0..n {
        let (w1, w2) = (normal(), normal());
        w.set(i, 0, w1);
        w.set(i, 1, w2);
        let ti = 1.0 + 0.8 * w1 - 0.5 * w2 + normal();
        t.push(ti);
        y.push(0.5 * ti - 0.15 * ti * ti + 3.0 * score(ti, w1, w2) + 0.3 * normal());
    }
    let cfg = GpsConfig {
        grid_points: 25,
        bootstrap: 100,
        ..GpsConfig::default()
    };
    let est = gps_estimate(&t, w.as_ref(), &y, &cfg, 1)?;
    let true_mu = |t: f64| {
        let mean_score = (0..n)
            .map(|i| score(t, w.get(i, 0), w.get(i, 1)))
            .sum::<f64>();
        0.5 * t - 0.15 * t * t + 3.0 * mean_score / n as f64
    };

    // the naive curve: mean of Y in ten equal-count bins of T (confounded by W₁)
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| t[a].total_cmp(&t[b]));
    let naive: Vec<(f64, f64)> = order
        .chunks(n / 10)
        .map(|c| {
            let m = c.len() as f64;
            let ti = c.iter().map(|&i| t[i]).sum::<f64>() / m;
            (ti, c.iter().map(|&i| y[i]).sum::<f64>() / m)
        })
        .collect();

    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 560)).into_drawing_area();
        root.fill(&WHITE)?;
        let (lo, hi) = (est.grid[0] - 0.3, est.grid[est.grid.len() - 1] + 0.3);
        let ys = est.mu_lower.iter().chain(&est.mu_upper).copied();
        let ys = ys
            .chain(naive.iter().map(|p| p.1))
            .chain([true_mu(lo), true_mu(hi)]);
        let (y_lo, y_hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
            (a.min(y), b.max(y))
        });
        let (y_lo, y_hi) = (y_lo - 0.2, y_hi + 0.2);
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "GPS dose-response (eqs. 7-10): estimate vs truth",
                ("sans-serif", 20),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(lo..hi, y_lo..y_hi)?;
        chart
            .configure_mesh()
            .x_desc("treatment t")
            .y_desc("μ(t)")
            .draw()?;
        let blue = RGBColor(31, 119, 180);
        let band: Vec<(f64, f64)> = est
            .grid
            .iter()
            .zip(&est.mu_upper)
            .map(|(&g, &u)| (g, u))
            .chain(
                est.grid
                    .iter()
                    .zip(&est.mu_lower)
                    .rev()
                    .map(|(&g, &l)| (g, l)),
            )
            .collect();
        chart
            .draw_series(std::iter::once(Polygon::new(band, blue.mix(0.2).filled())))?
            .label("95 % bootstrap band")
            .legend(move |(x, y)| {
                Rectangle::new([(x, y - 5), (x + 18, y + 5)], blue.mix(0.2).filled())
            });
        let truth = (0..=100).map(|k| lo + (hi - lo) * k as f64 / 100.0);
        chart
            .draw_series(LineSeries::new(
                truth.map(|x| (x, true_mu(x))),
                BLACK.stroke_width(2),
            ))?
            .label("true μ(t)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.stroke_width(2)));
        let gps = est.grid.iter().copied().zip(est.mu.iter().copied());
        chart
            .draw_series(LineSeries::new(gps, blue.stroke_width(3)))?
            .label("GPS estimate μ̂(t)")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], blue.stroke_width(3))
            });
        let red = RGBColor(214, 39, 40);
        chart
            .draw_series(naive.iter().map(|&p| Circle::new(p, 4, red.filled())))?
            .label("naive: mean Y in bins of T")
            .legend(move |(x, y)| Circle::new((x + 9, y), 4, red.filled()));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerMiddle)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
    }
    write_svg(&out, &svg)?;
    let (lo_t, hi_t) = (est.grid[0], est.grid[est.grid.len() - 1]);
    println!(
        "wrote {}: mean slope {:.3} [{:.3}, {:.3}], true secant slope over the grid {:.3}; largest gap to the truth {:.3}",
        out.display(),
        est.ate,
        est.lower,
        est.upper,
        (true_mu(hi_t) - true_mu(lo_t)) / (hi_t - lo_t),
        est.grid
            .iter()
            .zip(&est.mu)
            .map(|(&g, &m)| (m - true_mu(g)).abs())
            .fold(0.0, f64::max)
    );
    Ok(())
}

/// Writes `svg` to `out` atomically (a temporary file beside it, then a rename), creating
/// its folder.
fn write_svg(out: &Path, svg: &str) -> Result<(), Box<dyn Error>> {
    std::fs::create_dir_all(cautraj_io::folder_of(out))?;
    cautraj_io::write_bytes(out, svg.as_bytes())?;
    Ok(())
}
