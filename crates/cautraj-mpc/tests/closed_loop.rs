//! Closed loop over random scenarios: no panic, no NaN, every step has a status.

use cautraj_mpc::{MpcConfig, run_stress};

#[test]
fn random_closed_loops_300() {
    let s = run_stress(300, 2026, &MpcConfig::default()).unwrap();
    eprintln!("{s:?}");
    assert_eq!(s.scenarios, 300);
    assert_eq!(s.steps, 300 * 35);
    assert_eq!(s.errors, 0);
    assert_eq!(s.non_finite, 0);
    assert_eq!(s.missing_status, 0);
    assert!(s.qp_solves >= s.steps - s.fallbacks);
    // random starts above the speed bound or off the lane exercise the soft bounds
    assert!(s.slack_steps > 0);
}

/// The 10⁴ random closed loops of the stress requirement (release: `cargo test -p cautraj-mpc --release -- --ignored`).
#[test]
#[ignore]
fn random_closed_loops_10k() {
    let s = run_stress(10_000, 2026, &MpcConfig::default()).unwrap();
    eprintln!("{s:?}");
    assert_eq!(s.errors, 0);
    assert_eq!(s.non_finite, 0);
    assert_eq!(s.missing_status, 0);
}
