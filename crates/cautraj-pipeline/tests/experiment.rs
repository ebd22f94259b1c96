//! The causal-prior experiment on simulated data, over three seeds and both driver
//! behaviours, planned with what an automated vehicle knows (`av`), with the thresholds
//! applied to the pooled test cases of all seeds (never to one seed): what the arms
//! measured against each other, stated as the assertions below (pooled per-case mean
//! position deviations, paired sign tests at 1 %).

use cautraj_core::FeatureTable;
use cautraj_ingest::{Aggregate, feature_table};
use cautraj_mpc::Information;
use cautraj_pipeline::{
    ArmSettings, ArmsRun, Silent, oracle_theta, risk_for_simulation, run_arms, sim_config,
    simulate_data_with,
};
use cautraj_prior::paired_tests;
use cautraj_risk::RiskConfig;
use cautraj_sim::{DriverBehaviour, SimConfig};

const SEEDS: [u64; 3] = [41, 42, 43];
const CASES: usize = 240;

fn arms(behaviour: DriverBehaviour, seed: u64) -> ArmsRun {
    let cfg = SimConfig {
        behaviour,
        ..sim_config()
    };
    let risk = risk_for_simulation(&RiskConfig::default(), &cfg).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let d = simulate_data_with(&cfg, seed, CASES, &risk, dir.path(), &Silent).unwrap();
    let cases = &d.extraction.lane_changes;
    let table: FeatureTable = feature_table(cases, Aggregate::Mean, Some(&risk));
    let oracle = oracle_theta(cases, &d.truth);
    let settings = ArmSettings {
        seed,
        information: vec![Information::Av],
        ..ArmSettings::default()
    };
    run_arms(
        behaviour.name(),
        cases,
        &table,
        &oracle,
        &cautraj_core::SharedRisk::new(risk),
        &Default::default(),
        &settings,
        &Silent,
    )
    .unwrap()
}

/// Per-case mean position deviations of arm `b` and arm `a` (first row of that name, i.e.
/// the safe-gap target), pooled over the runs case by case.
fn pooled(runs: &[ArmsRun], b: &str, a: &str) -> (Vec<f64>, Vec<f64>) {
    let (mut vb, mut va) = (Vec::new(), Vec::new());
    for r in runs {
        let k = |name: &str| r.rows.iter().position(|x| x.arm == name).unwrap();
        vb.extend(&r.pos_dev_mean[k(b)]);
        va.extend(&r.pos_dev_mean[k(a)]);
    }
    (vb, va)
}

#[test]
fn arms_on_both_behaviours_over_three_seeds() {
    for behaviour in DriverBehaviour::ALL {
        let runs: Vec<ArmsRun> = SEEDS.iter().map(|&s| arms(behaviour, s)).collect();
        for r in &runs {
            // every arm planned the same test cases; the shape of the table
            let n = r.rows[0].n;
            assert!(n * 10 >= r.n_test * 9, "{n} of {} test cases", r.n_test);
            assert!(r.rows.iter().all(|a| a.n == n));
            let names: Vec<&str> = r.rows.iter().map(|a| a.arm.as_str()).collect();
            for want in [
                "baseline",
                "literal_mapping",
                "tuned",
                "grid_min",
                "uniform",
                "permuted",
                "oracle",
                "quintic",
            ] {
                assert!(names.contains(&want), "{want} missing from {names:?}");
            }
            assert!(r.rows.iter().all(|a| a.information == "av"));
            assert!(r.rows.iter().all(|a| a.pos_dev_mean_mean.is_finite()));
            assert!(r.n_train > r.n_test && r.n_validation > 0);
            // arms with zero gains are the baseline exactly
            let base = &r.pos_dev_mean[0];
            for (a, dev) in r.rows.iter().zip(&r.pos_dev_mean) {
                if a.target.is_some() && a.alpha0 == 0.0 && a.beta0 == 0.0 {
                    assert_eq!(dev, base, "{} with zero gains", a.arm);
                }
            }
        }
        let compare = |against: &str, arm: &str| {
            let (b, a) = pooled(&runs, against, arm);
            let (diff, closer, p, _) = paired_tests(&b, &a);
            eprintln!(
                "{}: {arm} vs {against}: n {} mean diff {diff:+.4} m, closer {closer}, sign p {p:?}",
                behaviour.name(),
                b.len()
            );
            (diff, p.unwrap_or(1.0))
        };
        for arm in ["tuned", "grid_min", "permuted"] {
            compare("baseline", arm);
        }
        let beats = |(d, p): (f64, f64)| d < 0.0 && p < 0.01;
        let loses = |(d, p): (f64, f64)| d > 0.0 && p < 0.01;
        // the paper's literal mapping (gains 1, no tuning) is further from the human on
        // average; the quintic, which knows no SV at all, is clearly further
        assert!(compare("baseline", "literal_mapping").0 > 0.0);
        assert!(loses(compare("baseline", "quintic")));
        // the extra eq. 41 terms with the grid minimum's gains bring the plans closer to
        // the human on both behaviours, even with uniform weights, so even where BT has no
        // influence on the driver (leader-only): measured pooled sign p 5e-9 (leader-only)
        // and 1e-9 (reactive). The expected negative control (no arm beating the baseline
        // on leader-only drivers) does not hold: the gain is not causal content.
        assert!(beats(compare("baseline", "uniform")));
        match behaviour {
            DriverBehaviour::Reactive => {
                // the true per-case effects beat the baseline (measured p 2e-7) ...
                assert!(beats(compare("baseline", "oracle")));
                // ... and the predicted ones are no worse than uniform weights beyond noise
                // (measured +4 mm, p 0.55)
                assert!(!loses(compare("uniform", "grid_min")));
            }
            DriverBehaviour::LeaderOnly => {
                // no causal content to learn: the true effects are no better than uniform
                // weights beyond noise (measured +19 mm, p 0.13)
                assert!(!beats(compare("uniform", "oracle")));
                assert!(!beats(compare("uniform", "grid_min")));
            }
        }
    }
}
