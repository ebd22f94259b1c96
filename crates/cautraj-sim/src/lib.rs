//! # cautraj-sim
//!
//! The embedded data source and causal ground truth of cautraj (docs/DESIGN.md section 9): a
//! straight highway section with both carriageways (2–4 lanes each), per-lane arrivals
//! (Cowan M3: Poisson with a bunched share), cars and trucks with heterogeneous drivers
//! (improved IDM car following, MOBIL lane-change
//! decisions with keep-right bias, minimum-jerk lateral profiles of driver-specific
//! duration), integrated at 25 Hz, collision-checked every step. It writes recordings in the
//! exact highD format (`XX_recordingMeta.csv`, `XX_tracksMeta.csv`, `XX_tracks.csv`, see
//! `docs/FORMATS.md` section 1.1) plus its own lane-change log (`XX_lanechanges.json`), converts a
//! run to a road-frame [`cautraj_core::Recording`] without files, reproduces highD 01's
//! published statistics ([`calibration_table`]), writes CitySim-format files for that
//! reader's tests ([`write_citysim`]) and re-runs lane changes with one stage-2
//! variable shifted ([`intervene()`], [`intervene_batch`]) for true interventional effects,
//! and re-drives a recorded lane change closed loop with a planner in charge of the LCV and
//! the recorded vehicles handing over to its IDM driver when the plan makes their recorded
//! motion unsafe ([`closed_loop`]).
//!
//! Two driver behaviours ([`DriverBehaviour`], `SimConfig::behaviour`): `leader-only`, the
//! default, where a lane changer decides with MOBIL and then only follows its leaders, and
//! `reactive` ([`reactive`]), where it prepares, accepts or rejects the target gap, keeps a
//! relaxed headway to FO and FT, responds to BT during the move and slows its lateral move
//! for a closing BT, with driver-specific sensitivities. Both pass the calibration and both
//! have interventional truth; `docs/SIMULATOR.md` describes the model.
//!
//! ## Example
//!
//! Two simulated minutes of traffic as a road-frame recording, without files:
//!
//! ```
//! use cautraj_sim::{SimConfig, simulate_recording, to_recording};
//!
//! let cfg = SimConfig { duration_s: 120.0, ..SimConfig::default() };
//! let sim = simulate_recording(&cfg, 7, 1).unwrap();
//! let rec = to_recording(&sim);
//! assert!(!rec.tracks.is_empty());
//! // same seed and configuration, same traffic
//! let again = to_recording(&simulate_recording(&cfg, 7, 1).unwrap());
//! assert_eq!(rec.tracks.len(), again.tracks.len());
//! ```
//!
//! What this crate must not do: depend on the ingest or risk crates (the lead composes
//! sim + ingest + risk elsewhere), read datasets, or draw random numbers from shared
//! streams: every vehicle owns its random stream so that an intervention on one vehicle
//! never reshuffles another vehicle's draws. Same seed and configuration, same bytes.

pub mod calibration;
pub mod citysim;
pub mod closed_loop;
pub mod config;
mod driver;
pub mod exid;
mod geometry;
pub mod highd;
pub mod intervene;
pub mod ngsim;
pub mod output;
pub mod reactive;
pub mod recording;
mod world;

pub use calibration::{CalibrationRow, calibration_table, format_calibration_table};
pub use citysim::{
    CitysimLayout, to_citysim_csv, to_citysim_csv_with, write_citysim, write_citysim_with,
};
pub use closed_loop::{
    CaseMetrics, ClosedLoopCase, ClosedLoopConfig, ClosedLoopRun, ClosedLoopSummary,
    CollisionEvent, CollisionKind, Goal, Handover, VehicleTrace,
};
pub use config::{ClassConfig, Dist, SimConfig};
pub use exid::{ExidFiles, ExidLayout, to_exid_files, write_exid};
pub use highd::{
    HighdTexts, SimulationRecord, resimulate, simulated_recordings, to_highd_files, write_highd,
};
pub use intervene::{
    InterventionRequest, PairMeasurement, Treatment, TrueEffect, intervene, intervene_batch,
    intervene_batch_every, intervene_batch_one_side, intervene_batch_side_only,
    measure_interventions, measure_interventions_one_side, measure_interventions_side_only,
    true_effects, true_effects_measured, true_effects_measured_5hz,
};
pub use ngsim::{append_ngsim_csv, to_ngsim_csv, to_ngsim_txt};
pub use output::{LaneChangeLogEntry, SimOutput, SimTrack, TrackRow};
pub use reactive::{DriverBehaviour, ReactiveConfig};
pub use recording::{SimSource, to_recording};

use thiserror::Error;

/// Frame rate of the simulation and of the written recordings (Hz), as in highD.
pub const FRAME_RATE: u32 = 25;
/// Integration step (s).
pub const DT: f64 = 1.0 / FRAME_RATE as f64;

/// Errors of the simulator.
#[derive(Debug, Error)]
pub enum SimError {
    #[error("invalid simulator configuration: {0}")]
    Config(String),
    #[error(
        "collision at frame {frame} between internal vehicles {a} and {b} (direction {direction})"
    )]
    Collision {
        frame: i64,
        a: u32,
        b: u32,
        direction: u8,
    },
    #[error("intervention not applicable: {0}")]
    NotApplicable(String),
    #[error("closed loop, case {case}: {reason}")]
    ClosedLoop { case: String, reason: String },
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{0}")]
    Mismatch(String),
    #[error("json: {0}")]
    Json(#[from] serde_json::Error),
}

/// Simulates one recording with the given configuration and seed.
pub fn simulate(cfg: &SimConfig, seed: u64) -> Result<SimOutput, SimError> {
    world::run_full(cfg, seed, 1)
}

/// Like [`simulate_recording`], calling `progress(done, total)` once per simulated second
/// (warm-up included) so that a command line can drive a progress bar.
pub fn simulate_with_progress(
    cfg: &SimConfig,
    seed: u64,
    rec_id: u32,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<SimOutput, SimError> {
    world::run_full_with(cfg, seed, rec_id, progress)
}

/// Simulates one recording and labels it with recording id `rec_id` (used by the writer and
/// by [`to_recording`]); the random streams depend on `seed` only.
pub fn simulate_recording(cfg: &SimConfig, seed: u64, rec_id: u32) -> Result<SimOutput, SimError> {
    world::run_full(cfg, seed, rec_id)
}
