//! The pipeline's error type: the stage errors it passes on, and its own.

use std::path::PathBuf;

use cautraj_causal::CausalError;
use cautraj_core::TableError;
use cautraj_ingest::IngestError;
use cautraj_mpc::MpcError;
use cautraj_prior::PriorError;
use cautraj_risk::RiskError;
use cautraj_sim::SimError;

#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(transparent)]
    Ingest(#[from] IngestError),
    #[error(transparent)]
    Risk(#[from] RiskError),
    #[error(transparent)]
    Table(#[from] TableError),
    #[error(transparent)]
    Mpc(#[from] MpcError),
    #[error(transparent)]
    Prior(#[from] PriorError),
    #[error(transparent)]
    Causal(#[from] CausalError),
    /// A folder meant to hold simulator output has no `XX_simulation.json`.
    #[error("{}: no simulated recordings (XX_simulation.json) found", .0.display())]
    NoSimulations(PathBuf),
    /// The simulation budget ran out before enough valid lane changes were found.
    #[error(
        "{recordings} simulated recordings gave only {found} valid lane changes ({wanted} wanted)"
    )]
    TooFewCases {
        recordings: u32,
        found: usize,
        wanted: usize,
    },
    /// A dataset whose files cannot be listed.
    #[error("{what}: cannot list the input")]
    Input {
        what: String,
        #[source]
        source: cautraj_core::SourceError,
    },
    /// A data set's file could not be read.
    #[error(transparent)]
    Source(cautraj_core::SourceError),
    /// Too few valid lane changes for an analysis.
    #[error("only {found} valid lane changes: too few for {what} ({needed} needed)")]
    TooFewLaneChanges {
        found: usize,
        needed: usize,
        what: String,
    },
    /// A setting outside its domain.
    #[error("{0}")]
    Config(String),
}
