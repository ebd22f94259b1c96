//! What it teaches: double machine learning with a causal forest recovers a heterogeneous
//! effect θ(x) with honest pointwise intervals (paper eqs. 11–13).
//!
//! The data (`synthetic::partially_linear`): Y = θ(x) T + g(W) + ε with T confounded by W
//! and θ(x) = 0.5 + 1{x > 0.5} + x. Step one cross-fits the nuisances E[Y | X, W] and
//! E[T | X, W] by gradient boosting and keeps the residuals ỹ, T̃ (eq. 11); step two grows
//! a causal forest on x that splits on the residual moment E[(ỹ − θ(x) T̃) T̃ | x] = 0
//! (eqs. 12–13) and predicts θ(x) with its interval on a grid of x.
//!
//! Run: `cargo run -p cautraj-causal --example plot_forest -- OUT.svg`
//! (default `target/examples/plot_forest.svg`).

use std::error::Error;
use std::path::{Path, PathBuf};

use cautraj_causal::NuisanceConfig;
use cautraj_causal::dml::residualise;
use cautraj_causal::forest::{CausalForest, ForestConfig};
use cautraj_causal::synthetic::partially_linear;
use cautraj_core::Mat;
use plotters::prelude::*;

fn true_theta(x: f64) -> f64 {
    0.5 + if x > 0.5 { 1.0 } else { 0.0 } + x
}

fn main() -> Result<(), Box<dyn Error>> {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "target/examples/plot_forest.svg".into()),
    );
    let (p, _) = partially_linear(3000, 3, 7);
    // eq. 11: cross-fitted nuisances on [X, W], residuals ỹ and T̃
    let mut cols = vec![p.x.column(0)];
    cols.extend((0..p.w.ncols()).map(|j| p.w.column(j)));
    let refs: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
    let features = Mat::from_columns(&refs)?;
    let learner = NuisanceConfig::default().learner(1);
    let res = residualise(&p.y, &p.t, features.as_ref(), &*learner, &*learner, 5, 1)?;
    // eqs. 12–13: the forest on the effect modifier x alone
    let cfg = ForestConfig {
        n_trees: 500,
        min_leaf: 20,
        ..ForestConfig::default()
    };
    let forest = CausalForest::fit(p.x.as_ref(), &res.y_res, &res.t_res, &cfg, 1)?;
    let grid: Vec<f64> = (0..=100).map(|k| k as f64 / 100.0).collect();
    let pred = forest.predict(Mat::from_columns(&[grid.as_slice()])?.as_ref())?;

    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 560)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "DML causal forest (eqs. 11-13): θ(x) with 95 % intervals",
                ("sans-serif", 20),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(0.0..1.0, 0.0..3.5)?;
        chart
            .configure_mesh()
            .x_desc("effect modifier x")
            .y_desc("θ(x)")
            .draw()?;
        let green = RGBColor(44, 160, 44);
        let band: Vec<(f64, f64)> = grid
            .iter()
            .zip(&pred.upper)
            .map(|(&x, &u)| (x, u))
            .chain(grid.iter().zip(&pred.lower).rev().map(|(&x, &l)| (x, l)))
            .collect();
        chart
            .draw_series(std::iter::once(Polygon::new(band, green.mix(0.2).filled())))?
            .label("95 % interval")
            .legend(move |(x, y)| {
                Rectangle::new([(x, y - 5), (x + 18, y + 5)], green.mix(0.2).filled())
            });
        let truth = grid.iter().map(|&x| (x, true_theta(x)));
        chart
            .draw_series(LineSeries::new(truth, BLACK.stroke_width(2)))?
            .label("true θ(x) = 0.5 + 1{x > 0.5} + x")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.stroke_width(2)));
        let est = grid.iter().copied().zip(pred.theta.iter().copied());
        chart
            .draw_series(LineSeries::new(est, green.stroke_width(3)))?
            .label("forest estimate θ̂(x)")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], green.stroke_width(3))
            });
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
    }
    write_svg(&out, &svg)?;
    let covered = grid
        .iter()
        .zip(pred.lower.iter().zip(&pred.upper))
        .filter(|&(&x, (&l, &u))| l <= true_theta(x) && true_theta(x) <= u)
        .count();
    println!(
        "wrote {}: {} trees, {:.1} leaves per tree; the interval covers the truth at {covered} of {} grid points",
        out.display(),
        forest.n_trees(),
        forest.mean_leaves(),
        grid.len()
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
