//! # cautraj (binary)
//!
//! The command-line front end: each subcommand is a thin layer over the library crates
//! (argument parsing, progress bars, summary tables, exit codes). No pipeline logic lives
//! here beyond composing the stages; library crates never depend on this one.

mod arms;
mod closed_loop;
mod config;
mod effects;
mod extract;
mod figures;
mod fit;
mod plan;
mod report;
mod reproduce;
mod risk;
mod simulate;
mod sv_rule;
mod truth;
mod weights;

use std::path::Path;

use anyhow::Context;
use clap::{Parser, Subcommand};

/// Reads a JSON settings file into `T`, or `T::default()` when no file is given; missing
/// fields take their defaults (every config struct is `#[serde(default)]`).
pub fn load_json<T: serde::de::DeserializeOwned + Default>(
    path: Option<&Path>,
    what: &str,
) -> anyhow::Result<T> {
    match path {
        None => Ok(T::default()),
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("{}: cannot read", p.display()))?;
            serde_json::from_str(&text).with_context(|| format!("{}: invalid {what}", p.display()))
        }
    }
}

#[derive(Parser)]
#[command(
    name = "cautraj",
    version,
    about = "Causal-knowledge-guided lane-change planning from drone trajectories"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Re-drive extracted lane changes closed loop: a planner in charge of the LCV, the
    /// recorded vehicles handing over to IDM drivers when the plan endangers them.
    ClosedLoop(closed_loop::ClosedLoopArgs),
    /// Print a command's default settings as JSON (to edit and pass back with `--config`).
    Config(config::ConfigArgs),
    /// Find lane changes in highD, CitySim, NGSIM or exiD data and write the feature table.
    Extract(extract::ExtractArgs),
    /// Average and conditional causal effects (GPS, DML + causal forest) with refuters.
    Effects(effects::EffectsArgs),
    /// Fit gradient boosting, random forest or SVR on a table and predict another.
    Fit(fit::FitArgs),
    /// Plan lane changes with the baseline or causal-prior MPC (extracted cases, or a scenario).
    Plan(plan::PlanArgs),
    /// The paper's tables and figures end to end, with a report (simulator data by default).
    Reproduce(reproduce::ReproduceArgs),
    /// Interaction strength (IS) of vehicle pairs from a CSV file.
    Risk(risk::RiskArgs),
    /// Simulate highway traffic and write exact highD-format recordings.
    Simulate(simulate::SimulateArgs),
    /// Train the prior model (stage-1 conditions → CATE → eq. 41 weights) and save it.
    Weights(weights::WeightsArgs),
    /// True interventional effects on simulated data (re-run with one variable shifted).
    Truth(truth::TruthArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::ClosedLoop(a) => closed_loop::run(&a),
        Command::Config(a) => config::run(&a),
        Command::Extract(a) => extract::run(&a),
        Command::Simulate(a) => simulate::run(&a),
        Command::Risk(a) => risk::run(&a),
        Command::Effects(a) => effects::run(&a),
        Command::Fit(a) => fit::run(&a),
        Command::Plan(a) => plan::run(&a),
        Command::Reproduce(a) => reproduce::run(&a),
        Command::Truth(a) => truth::run(&a),
        Command::Weights(a) => weights::run(&a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_chain(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

/// The error and its causes joined by `: `, leaving out a cause whose text the message
/// before it already ends with (library errors that print their source themselves).
fn error_chain(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.is_empty() {
            out = text;
        } else if !out.ends_with(&text) {
            out.push_str(": ");
            out.push_str(&text);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::error_chain;
    use super::{Cli, Command};
    use clap::Parser;

    /// `--arm-grid wide` widens every experiment preset's gain grid, and only that.
    #[test]
    fn the_arm_grid_flag_widens_every_preset() {
        let config = |extra: &[&str]| {
            let args = ["cautraj", "reproduce", "--baseline", "both"]
                .iter()
                .chain(extra);
            match Cli::parse_from(args).command {
                Command::Reproduce(a) => a.config().unwrap(),
                _ => unreachable!(),
            }
        };
        let default = config(&[]);
        let wide = config(&["--arm-grid", "wide"]);
        assert_eq!(default.baselines.len(), 2);
        assert_eq!(wide.baselines.len(), 2);
        for (d, w) in default.baselines.iter().zip(&wide.baselines) {
            assert_eq!(d.grid, cautraj_pipeline::ArmSettings::default().grid);
            assert_eq!(w.grid.alpha0.last(), Some(&3.0));
            assert_eq!(w.grid.beta0.last(), Some(&3.0));
            assert!(
                w.grid.alpha0.len() * w.grid.beta0.len() > d.grid.alpha0.len() * d.grid.beta0.len()
            );
            // everything else as the preset has it
            assert_eq!(w.baseline, d.baseline);
            assert_eq!(w.planner, d.planner);
        }
    }

    #[test]
    fn a_cause_already_printed_is_not_repeated() {
        let io = || std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        // the ingest error prints its io source itself
        let lib = cautraj_ingest::IngestError::Io {
            file: "x.csv".into(),
            source: io(),
        };
        let e = anyhow::Error::new(lib).context("highd:DIR: cannot list");
        assert_eq!(
            error_chain(&e),
            "highd:DIR: cannot list: x.csv: cannot read: no such file"
        );
        let e = anyhow::Error::new(io()).context("reading x.csv");
        assert_eq!(error_chain(&e), "reading x.csv: no such file");
    }
}
