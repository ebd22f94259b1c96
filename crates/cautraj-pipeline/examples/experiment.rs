//! The causal-prior experiment end to end on simulated data, from the library alone:
//! simulate highD recordings with one driver behaviour (written to disk and read back),
//! build the feature table with its outcome, take the simulator's true effects, and run
//! every arm on the held-out cases (`cautraj_pipeline::run_arms`: DML and the prior on a
//! training split, gains on a validation split, the arms on the test split).
//!
//! `cargo run --release -p cautraj-pipeline --example experiment -- [reactive|leader-only] [cases] [seed]`
//!
//! Prints one line per arm and information setting: its median maximum and mean position
//! deviation from the human trajectory, the difference from the baseline and from uniform
//! weights, and the paired sign test against the baseline.

use cautraj_ingest::{Aggregate, feature_table};
use cautraj_pipeline::{
    ArmSettings, Silent, oracle_theta, risk_for_simulation, run_arms, sim_config,
    simulate_data_with,
};
use cautraj_risk::RiskConfig;
use cautraj_sim::{DriverBehaviour, SimConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let behaviour = match args.get(1).map(String::as_str) {
        None | Some("reactive") => DriverBehaviour::Reactive,
        Some("leader-only") => DriverBehaviour::LeaderOnly,
        Some(other) => return Err(format!("unknown behaviour `{other}`").into()),
    };
    let cases: usize = args.get(2).map_or(Ok(300), |s| s.parse())?;
    let seed: u64 = args.get(3).map_or(Ok(1), |s| s.parse())?;

    // the data: simulated recordings with their true interventional effects
    let cfg = SimConfig {
        behaviour,
        ..sim_config()
    };
    let risk = risk_for_simulation(&RiskConfig::default(), &cfg)?;
    let dir = tempfile::tempdir()?;
    let data = simulate_data_with(&cfg, seed, cases, &risk, dir.path(), &Silent)?;
    let lcs = &data.extraction.lane_changes;
    let table = feature_table(lcs, Aggregate::Mean, Some(&risk));
    let oracle = oracle_theta(lcs, &data.truth);
    println!(
        "{} lane changes from {} recordings ({} drivers, seed {seed})",
        lcs.len(),
        data.recordings,
        behaviour.name()
    );

    // the arms
    let settings = ArmSettings {
        seed,
        ..ArmSettings::default()
    };
    let run = run_arms(
        behaviour.name(),
        lcs,
        &table,
        &oracle,
        &cautraj_core::SharedRisk::new(risk),
        &Default::default(),
        &settings,
        &Silent,
    )?;
    println!(
        "{} training, {} validation, {} test cases",
        run.n_train, run.n_validation, run.n_test
    );
    println!(
        "{:<12} {:<16} {:<9} {:>7} {:>7} {:>5} {:>10} {:>10} {:>8} {:>10} {:>8}",
        "information",
        "arm",
        "target",
        "alpha0",
        "beta0",
        "n",
        "max dev md",
        "mean dev",
        "vs base",
        "p",
        "vs unif"
    );
    let p = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.1e}"));
    for a in &run.rows {
        println!(
            "{:<12} {:<16} {:<9} {:>7} {:>7} {:>5} {:>10.4} {:>10.4} {:>+8.4} {:>10} {:>8}",
            a.information,
            a.arm,
            a.target.as_deref().unwrap_or("-"),
            a.alpha0,
            a.beta0,
            a.n,
            a.pos_dev_max_median,
            a.pos_dev_mean_mean,
            a.pos_dev_mean_diff,
            p(a.p_vs_baseline),
            a.diff_vs_uniform
                .map_or("-".to_string(), |d| format!("{d:+.4}")),
        );
    }
    Ok(())
}
