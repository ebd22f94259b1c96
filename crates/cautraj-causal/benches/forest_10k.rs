//! Timed forest DML fit (cross-fitted GBM nuisances, R-loss-tuned causal forest, pointwise
//! intervals) at 10 000 rows on synthetic partially linear data, with the split between
//! the nuisance stage and the forest stage.
//!
//! `cargo bench -p cautraj-causal --bench forest_10k -- [n]` (settings from the
//! `CausalConfig` JSON file named by `CAUSAL_CONFIG`, defaults otherwise)

use std::time::Instant;

use cautraj_causal::analysis::NuisanceConfig;
use cautraj_causal::dml::{DmlConfig, forest_fixed, residualise, tune_forest};
use cautraj_causal::linalg::{mean, pearson};
use cautraj_causal::synthetic;

fn main() {
    let n: usize = std::env::args()
        .filter(|a| a != "--bench")
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(10_000);
    let (p, truth) = synthetic::partially_linear(n, 10, 1);
    let mut cols: Vec<Vec<f64>> = vec![p.x.column(0)];
    cols.extend((0..p.w.ncols()).map(|j| p.w.column(j)));
    let refs: Vec<&[f64]> = cols.iter().map(|c| c.as_slice()).collect();
    let feats = cautraj_core::Mat::from_columns(&refs).unwrap();
    // CAUSAL_CONFIG=file.json: a `CausalConfig` whose `dml` and `nuisance` settings are used
    let (cfg, gbm): (DmlConfig, NuisanceConfig) = match std::env::var("CAUSAL_CONFIG") {
        Ok(path) => {
            let c: cautraj_causal::CausalConfig =
                serde_json::from_str(&std::fs::read_to_string(path).expect("config"))
                    .expect("config json");
            (c.dml, c.nuisance)
        }
        Err(_) => (DmlConfig::default(), NuisanceConfig::default()),
    };
    for (name, nuis) in [
        ("gbm", gbm),
        ("ridge", NuisanceConfig::Ridge { lambda: 1.0 }),
    ] {
        let learner = nuis.learner(0);
        let t0 = Instant::now();
        let res = residualise(
            &p.y,
            &p.t,
            feats.as_ref(),
            learner.as_ref(),
            learner.as_ref(),
            cfg.folds,
            1,
        )
        .unwrap();
        let t1 = Instant::now();
        let (fc, tuning) = tune_forest(p.x.as_ref(), &res, &cfg.forest, &cfg.tune, 1).unwrap();
        let tt = Instant::now();
        let fit = forest_fixed(p.x.as_ref(), &res, &fc, cfg.level, 1, tuning).unwrap();
        let t2 = Instant::now();
        let cov = (0..n)
            .filter(|&i| fit.lower[i] <= truth[i] && truth[i] <= fit.upper[i])
            .count() as f64
            / n as f64;
        println!(
            "n {n}, {name} nuisances: nuisances {:.3} s + forest tuning {:.3} s + forest fit and OOB intervals {:.3} s = {:.3} s; \
             ATE {:.3} [{:.3}, {:.3}] (truth {:.3}); CATE r {:.3}; coverage {cov:.3}; leaf {:?} frac {:?}",
            (t1 - t0).as_secs_f64(),
            (tt - t1).as_secs_f64(),
            (t2 - tt).as_secs_f64(),
            (t2 - t0).as_secs_f64(),
            fit.ate,
            fit.ate_lower,
            fit.ate_upper,
            mean(&truth),
            pearson(&fit.theta, &truth),
            fit.min_leaf,
            fit.sample_fraction
        );
    }
}
