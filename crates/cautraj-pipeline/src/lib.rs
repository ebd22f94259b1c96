//! # cautraj-pipeline
//!
//! cautraj's end-to-end work as a library, for programs that drive the stages themselves
//! instead of the `cautraj` command line: the stage crates composed into runs that no single
//! stage may own.
//!
//! - [`data`]: the reproduction's embedded data: simulated highD recordings written to disk
//!   and read back through the highD reader, extracted under the default and the strict
//!   surrounding-vehicle rule, with the true effects of every valid lane change
//!   ([`simulate_data`]);
//! - [`truth`]: the simulator's true interventional effects of the stage-2 treatments on
//!   `y` and the responses of the other stage-2 columns, from in-memory runs
//!   ([`recording_truth`]) or from a folder of simulated recordings ([`truth_table`]);
//! - [`closed_loop`]: the planners driven closed loop in reacting traffic against the human
//!   replay, with the open-loop evaluation's deviations of every run
//!   ([`closed_loop::compare_planners`]);
//! - [`experiment`]: the causal-prior experiment: baseline, causal arms with predicted,
//!   permuted, uniform and true effects and the quintic on the same held-out cases, with
//!   the analysis, the prior and the gain search on their own splits ([`run_arms`]);
//! - [`reproduce`]: the paper's pipeline end to end on one data set, as one typed
//!   [`Reproduction`] (the CLI's `reproduce` renders it), with the headline
//!   [`Summary`];
//! - [`extract`]: lane changes of one or several [`cautraj_core::TrajectorySource`]s,
//!   their files read in parallel;
//! - [`risk`]: the one interaction-strength model of a data set, its lateral margin from
//!   the data's lane width;
//! - [`Observer`]: progress without printing.
//!
//! ## Example
//!
//! Simulated lane changes with their true effects (the integration tests measure the
//! same effects again from the files the simulation wrote, with [`truth_table`]):
//!
//! ```
//! use cautraj_pipeline::{Silent, case_key, risk_for_simulation, simulate_data, sim_config};
//! use cautraj_risk::RiskConfig;
//!
//! let dir = tempfile::tempdir().unwrap();
//! let risk = risk_for_simulation(&RiskConfig::default(), &sim_config()).unwrap();
//! let data = simulate_data(4, 10, &risk, dir.path(), &Silent).unwrap();
//! assert!(data.extraction.lane_changes.len() >= 10);
//! // the highD files the reader saw, and the seed to re-create them
//! assert!(dir.path().join("01_tracks.csv").exists());
//! assert!(dir.path().join("01_simulation.json").exists());
//! // eight true effects for (nearly) every case
//! let lc = &data.extraction.lane_changes[0];
//! if let Some(effects) = data.truth.get(&case_key(&lc.id)) {
//!     assert_eq!(effects.len(), 8);
//!     assert!(effects.iter().all(|e| e.effect.is_finite()));
//! }
//! ```
//!
//! What this crate must not do: print, parse command-line arguments, draw figures or write
//! reports (the CLI renders what it returns), hold stage logic that belongs in a stage crate
//! (it composes them), or panic on bad input: errors are [`PipelineError`].
pub mod closed_loop;
pub mod data;
pub mod error;
pub mod experiment;
pub mod extract;
pub mod observer;
pub mod reproduce;
pub mod risk;
pub mod truth;

pub use data::{
    SimulatedData, TruthMap, case_key, sim_config, simulate_data, simulate_data_with, strict_rule,
};
pub use error::PipelineError;
pub use experiment::{ArmSettings, ArmsRun, PlanningArm, oracle_theta, run_arms};
pub use extract::extract_sources;
pub use observer::{Observer, Silent};
pub use reproduce::{DataSource, ReproduceConfig, Reproduction, Summary};
pub use risk::{risk_for_cases, risk_for_simulation};
pub use truth::{
    CaseTruth, Deltas, Response, Responses, TruthTable, parse_treatments, recording_truth,
    truth_table,
};
