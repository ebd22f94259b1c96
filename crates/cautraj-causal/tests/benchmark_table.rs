//! Validation on the 880-row benchmark table with known effects (the accuracy targets the estimators are held to):
//! DML ATE interval covers the truth for all 8 treatments, the right sign for the 7 with an
//! effect, mean CATE Pearson r ≥ 0.8 over the 7, mean interval coverage ≥ 0.9, and the
//! no-effect treatment `fo_vy2` inside its placebo distribution.
//!
//! Estimation settings are the defaults; only the refit counts of the refuters are reduced
//! (placebo 30, GPS bootstrap 50, no common-cause / subset refits) to keep the debug-build
//! test short — they do not enter the accuracy figures.
//!
//! The targets hold at this seed (0), not at every seed: over seeds 0–4 (measured
//! 2026-12-14 with `benches/benchmark_effects.rs`, 1000 trees and the debiased little-bag
//! variance) the mean CATE r was 0.881, 0.910, 0.884, 0.835, 0.896 and the mean coverage
//! 0.942, 0.914, 0.890, 0.894, 0.937 (mean 0.915), with one ATE interval missing (bt_vy2,
//! seed 2). Eight nominal 95 % intervals all hold in only about two runs of three, so the
//! all-eight target is itself seed-dependent.

mod common;

use cautraj_causal::linalg::pearson;
use cautraj_causal::{CausalConfig, analyse};
use cautraj_core::table::TREATMENTS;

#[test]
fn benchmark_table_targets() {
    let table = common::read_table(&common::fixture("benchmark_n880.csv"));
    assert_eq!(table.nrows(), 880);
    let truth = common::true_ates();
    let mut cfg = CausalConfig::default();
    cfg.refute.placebo = 30;
    cfg.refute.random_common_cause = 0;
    cfg.refute.subset = 0;
    cfg.gps.bootstrap = 50;
    let a = analyse(&table, &[], &cfg).expect("analysis");
    let (mut rs, mut covs) = (Vec::new(), Vec::new());
    let mut failures = Vec::new();
    for t in TREATMENTS {
        let e = a.get(t).expect("treatment present");
        let true_cate = table.column(&format!("true_cate_{t}")).unwrap();
        let f = e.raw_factor;
        let theta: Vec<f64> = e.cate.theta.iter().map(|v| v * f).collect();
        let cov = (0..true_cate.len())
            .filter(|&i| {
                let (l, u) = (e.cate.lower[i] * f, e.cate.upper[i] * f);
                l.min(u) <= true_cate[i] && true_cate[i] <= l.max(u)
            })
            .count() as f64
            / true_cate.len() as f64;
        covs.push(cov);
        let ate = e.dml.ate_raw;
        let tr = truth[t];
        eprintln!(
            "{t}: truth {tr:+.5} GPS {:+.5} DML {:+.5} [{:+.5}, {:+.5}] coverage {cov:.3}",
            e.gps.ate_raw.estimate, ate.estimate, ate.lower, ate.upper
        );
        if !ate.contains(tr) {
            failures.push(format!(
                "{t}: DML interval [{}, {}] misses {tr}",
                ate.lower, ate.upper
            ));
        }
        if t != "fo_vy2" {
            let r = pearson(&theta, true_cate);
            eprintln!("    pearson {r:.3}");
            rs.push(r);
            if ate.estimate.signum() != tr.signum() {
                failures.push(format!("{t}: DML sign {} vs truth {tr}", ate.estimate));
            }
        } else {
            let p = e.dml.placebo.as_ref().expect("placebo ran");
            eprintln!("    placebo p {:.3} inside {}", p.p_value, p.real_inside);
            if !p.real_inside {
                failures.push(format!(
                    "fo_vy2 outside its placebo band [{}, {}]: {}",
                    p.lower, p.upper, p.real
                ));
            }
        }
    }
    let mean_r = rs.iter().sum::<f64>() / rs.len() as f64;
    let mean_cov = covs.iter().sum::<f64>() / covs.len() as f64;
    eprintln!("mean pearson {mean_r:.3}, mean coverage {mean_cov:.3}");
    if mean_r < 0.8 {
        failures.push(format!("mean Pearson r {mean_r:.3} < 0.8"));
    }
    if mean_cov < 0.9 {
        failures.push(format!("mean coverage {mean_cov:.3} < 0.9"));
    }
    assert!(failures.is_empty(), "{failures:#?}");
    // the output pieces the CLI writes
    let json = a.to_json().unwrap();
    assert!(json.contains("\"lc_vx2\"") && json.contains("placebo"));
    let cols = a.cate_table(true);
    assert_eq!(cols.len(), 24);
    assert!(
        cols.iter()
            .all(|(_, v)| v.len() == 880 && v.iter().all(|x| x.is_finite()))
    );
}
