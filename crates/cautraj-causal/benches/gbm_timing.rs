//! Timing of one gradient-boosting nuisance fit at the benchmark size (700 rows, 41
//! features; diagnostic for the nuisance share of the analysis time) for a few bin counts,
//! with the held-out R² of each setting.
//!
//! `cargo bench -p cautraj-causal --bench gbm_timing`
use std::time::Instant;

use cautraj_causal::synthetic;
use cautraj_core::{Predict, Regressor};
use cautraj_learn::{GbmParams, GradientBoosting};

fn main() {
    let (p, _) = synthetic::partially_linear(700, 41, 1);
    let (q, _) = synthetic::partially_linear(2000, 41, 2);
    let r2 = |pred: &[f64], y: &[f64]| {
        let m = y.iter().sum::<f64>() / y.len() as f64;
        let ss: f64 = y.iter().map(|v| (v - m).powi(2)).sum();
        1.0 - pred
            .iter()
            .zip(y)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            / ss
    };
    for (trees, lr, bins) in [
        (200usize, 0.05, 255usize),
        (200, 0.05, 64),
        (200, 0.05, 32),
        (100, 0.1, 64),
    ] {
        let g = GradientBoosting::new(GbmParams {
            n_trees: trees,
            max_depth: 3,
            learning_rate: lr,
            min_leaf: 5,
            subsample: 0.8,
            max_bins: bins,
            ..GbmParams::default()
        });
        let t0 = Instant::now();
        let reps = 5;
        let mut model = None;
        for _ in 0..reps {
            model = Some(g.fit(p.w.as_ref(), &p.y).unwrap());
        }
        let ms = t0.elapsed().as_secs_f64() * 1000.0 / reps as f64;
        let pr = model.unwrap().predict(q.w.as_ref());
        println!(
            "trees {trees} η {lr} bins {bins}: {ms:.1} ms per fit, held-out R² {:.4}",
            r2(&pr, &q.y)
        );
    }
}
