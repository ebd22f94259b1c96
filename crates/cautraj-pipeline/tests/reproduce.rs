//! The reproduction in-process, through the library alone: the typed result is complete and
//! consistent, and its headline numbers are those the command line pins for the same seed
//! (`fixtures/reproduce/quick_summary.json`, written by `cautraj reproduce --quick --cases
//! 60 --seed 3`).

use cautraj_core::table::TREATMENTS;
use cautraj_pipeline::reproduce::{ReproduceConfig, run};
use cautraj_pipeline::{DataSource, Silent};
use cautraj_sim::DriverBehaviour;

fn golden() -> serde_json::Value {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/reproduce/quick_summary.json");
    serde_json::from_slice(&std::fs::read(path).expect("golden summary exists")).unwrap()
}

/// Numbers equal to a relative 1e-9, everything else exactly; `planning_arms` is skipped
/// (this run has no experiment).
fn assert_close(a: &serde_json::Value, b: &serde_json::Value, path: &str) {
    use serde_json::Value as V;
    match (a, b) {
        (V::Number(x), V::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!(
                (x - y).abs() <= 1e-9 * y.abs().max(1.0),
                "{path}: {x} vs golden {y}"
            );
        }
        (V::Array(x), V::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{path}: length");
            for (k, (p, q)) in x.iter().zip(y).enumerate() {
                assert_close(p, q, &format!("{path}[{k}]"));
            }
        }
        (V::Object(x), V::Object(y)) => {
            for (k, q) in y {
                if k == "planning_arms" {
                    continue;
                }
                let p = x.get(k).unwrap_or_else(|| panic!("{path}.{k} missing"));
                assert_close(p, q, &format!("{path}.{k}"));
            }
        }
        _ => assert_eq!(a, b, "{path}"),
    }
}

#[test]
fn the_library_reproduction_is_complete_and_matches_the_pinned_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = ReproduceConfig {
        data: DataSource::Simulated,
        work_dir: dir.path().to_path_buf(),
        quick: true,
        cases: Some(60),
        seed: 3,
        closed_loop: false,
        behaviours: vec![DriverBehaviour::LeaderOnly],
        // no experiment arms: the golden numbers below do not depend on them
        baselines: Vec::new(),
        plugins: Default::default(),
    };
    let rep = run(&cfg, &Silent).unwrap();

    // the simulated recordings the reader saw are in the work folder
    assert!(dir.path().join("data/01_tracks.csv").exists());
    // one table row per valid lane change; truth for every treatment
    let n = rep.extraction.lane_changes.len();
    assert!(n >= 60);
    assert_eq!(rep.table.nrows(), n);
    let tc = rep
        .truth_columns
        .as_ref()
        .expect("simulated data have truth");
    assert_eq!(tc.len(), TREATMENTS.len());
    assert!(tc.iter().all(|c| c.len() == n));
    assert_eq!(rep.truth_comparisons.len(), TREATMENTS.len());
    for (t, c) in TREATMENTS.iter().zip(&rep.truth_comparisons) {
        let c = c.unwrap_or_else(|| panic!("{t}: no comparison with the truth"));
        assert!(
            c.ate.is_finite() && (0.0..=1.0).contains(&c.paper.coverage),
            "{t}"
        );
    }
    // the held-out cases are exactly those outside the gain search's validation split
    assert_eq!(rep.held_out.len() + rep.search.validation.len(), n);
    assert_eq!(rep.evaluation.n_cases, rep.held_out.len());
    assert!(rep.arms.is_empty() && rep.closed_loop.is_none());
    assert!(rep.example.plan.is_ok());
    // every stage timed, in order
    let stages: Vec<&str> = rep.timings.iter().map(|(k, _)| k.as_str()).collect();
    assert_eq!(
        stages.first(),
        Some(&"data (simulate + read + extract + truth)")
    );
    assert!(
        stages
            .iter()
            .any(|s| s.starts_with("causal-prior experiment"))
    );

    // the command line's pinned numbers, from the library alone
    let summary = serde_json::to_value(rep.summary()).unwrap();
    assert_close(&summary, &golden(), "summary");
}
