//! # cautraj-ingest
//!
//! Stage 1 of the pipeline: reads real dataset files (highD, CitySim, NGSIM, exiD; see
//! [`Dataset`]) with polars, normalises them to the road frame of docs/DESIGN.md section 3 at
//! 5 Hz, finds every lane change, splits it into the paper's three stages, picks FO / FT /
//! BT, and builds the feature table of the paper's Tables 1 and 2 (plus `y` through any
//! [`cautraj_core::InteractionRisk`]).
//! It also writes and reads the pipeline's tables (Parquet, CSV, JSON), always atomically.
//!
//! Reading uses polars' eager, public API only (no lazy engine, no crate-internal
//! functions): the dataset CSV files go through `CsvReader` with an explicit schema and a
//! projection onto the needed columns, quote-free files split at line ends and the chunks
//! parsed in parallel (highD tracks: only the rows on the 5 Hz grid, the others checked
//! without being parsed); the pipeline's Parquet tables through `ParquetReader`.
//!
//! ## Example
//!
//! Lane changes of a simulated recording (the same call takes a highD, CitySim, NGSIM or
//! exiD recording read from files), each split into its three stages:
//!
//! ```
//! use cautraj_ingest::{ExtractConfig, extract_recording};
//! use cautraj_sim::{SimConfig, simulate_recording, to_recording};
//!
//! let cfg = SimConfig { duration_s: 300.0, ..SimConfig::default() };
//! let rec = to_recording(&simulate_recording(&cfg, 3, 1).unwrap());
//! let ex = extract_recording(&rec, &ExtractConfig::default());
//! assert!(!ex.lane_changes.is_empty());
//! for lc in &ex.lane_changes {
//!     assert!(lc.t_s < lc.t_c && lc.t_c < lc.t_e);
//! }
//! ```
//!
//! What this crate must not do: compute interaction risk itself (it takes the trait), do
//! any causal or planning work, or panic on bad input: every malformed file yields an
//! [`IngestError`] that names the file, row and column. polars stays confined to this crate.

pub mod cases;
pub mod citysim;
mod csvscan;
pub mod dataset;
pub mod error;
pub mod exid;
pub mod extract;
pub mod features;
pub mod highd;
pub mod ngsim;
pub mod output;
pub mod roadframe;
pub mod smooth;

pub use cases::read_cases;
pub use citysim::{CitysimOptions, CitysimSource, discover_citysim, read_citysim};
pub use dataset::{Dataset, DatasetUnit, Formats, Opener};
pub use error::IngestError;
pub use exid::{ExidFiles, ExidSource, discover_exid, read_exid};
pub use extract::{
    Aggregate, AlongsidePolicy, ExtractConfig, Extraction, RejectedCase, Rejection,
    extract_recording,
};
pub use features::feature_table;
pub use highd::{HighdFiles, HighdSource, discover, read_recording};
pub use ngsim::{NgsimOptions, NgsimSource, read_ngsim};
pub use output::{read_table, write_outputs, write_table_csv, write_table_parquet};
