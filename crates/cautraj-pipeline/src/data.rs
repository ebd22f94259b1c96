//! The embedded data of a reproduction: simulated highD recordings written to disk, read
//! back through the highD reader, extracted under the default and the strict
//! surrounding-vehicle rule, with the true interventional effects of every valid lane
//! change.

use std::collections::HashMap;
use std::path::Path;

use cautraj_core::{CaseId, InteractionRisk};
use cautraj_ingest::{ExtractConfig, Extraction, HighdFiles, extract_recording, read_recording};
use cautraj_sim::{SimConfig, Treatment, simulate_recording, write_highd};
use rayon::prelude::*;

use crate::truth::{CaseTruth, Deltas, recording_truth};
use crate::{Observer, PipelineError};

/// Most recordings [`simulate_data`] simulates before it gives up.
pub const MAX_RECORDINGS: u32 = 400;

/// Shifts of the truth re-runs: 0.5 m/s for longitudinal speeds, 0.1 m/s for lateral ones
/// (a lateral shift of the size of a longitudinal one would push an SV into another lane).
pub const TRUTH_DELTAS: Deltas = Deltas {
    long: 0.5,
    lat: 0.1,
};

/// The simulator configuration of the reproduction: the calibrated default, with an 800 m
/// section instead of highD's 420 m. On the short section 9 % of the candidates are
/// observed over all three stages with FO, FT and BT; on 800 m about 23 %, so the 880 cases
/// of the paper need 14 instead of about 76 simulated recordings. Traffic and drivers are
/// unchanged.
pub fn sim_config() -> SimConfig {
    SimConfig {
        section_length: 800.0,
        ..SimConfig::default()
    }
}

/// Mean lane width of a simulated road (both carriageways), the lateral margin of the
/// risk model on simulated data.
pub fn lane_width_of(cfg: &SimConfig) -> f64 {
    let (u, l) = cfg.markings();
    let w: Vec<f64> = u
        .windows(2)
        .chain(l.windows(2))
        .map(|w| w[1] - w[0])
        .collect();
    w.iter().sum::<f64>() / w.len().max(1) as f64
}

/// The strict surrounding-vehicle rule: the same extraction with the consistency checks
/// on (FO, FT and BT must stay the same vehicles through the stages).
pub fn strict_rule(cfg: &ExtractConfig) -> ExtractConfig {
    ExtractConfig {
        consistency_checks: true,
        ..cfg.clone()
    }
}

/// Key of a case in the truth map: recording, LCV and crossing sample.
pub fn case_key(id: &CaseId) -> (u32, u32, i64) {
    (id.recording, id.lcv, id.crossing_sample)
}

/// True effects (and stage-2 responses) per [`case_key`], one entry per treatment of
/// [`Treatment::PAPER`].
pub type TruthMap = HashMap<(u32, u32, i64), Vec<CaseTruth>>;

/// What [`simulate_data`] produced.
#[derive(Debug, Clone, Default)]
pub struct SimulatedData {
    /// The configuration every recording was simulated with.
    pub config: SimConfig,
    /// Recordings simulated.
    pub recordings: usize,
    /// Lane changes under the default rule.
    pub extraction: Extraction,
    /// The same recordings under [`strict_rule`].
    pub strict: Extraction,
    /// True effects (and stage-2 responses) per [`case_key`], one entry per treatment of
    /// [`Treatment::PAPER`]; cases with any re-run that could not be evaluated are absent.
    pub truth: TruthMap,
}

/// Simulates recordings `1, 2, ...` of [`sim_config`] with seeds `seed · 1000 + id` until
/// at least `target` valid lane changes are found (at most [`MAX_RECORDINGS`]). Each one is
/// written to `dir` in the highD format and read back through the highD reader, so the
/// pipeline sees exactly the files; its true effects are measured with `risk`.
///
/// Two recordings at a time (each one's re-runs are parallel inside): a fixed batch keeps
/// the set of simulated recordings, and so every result, the same on any number of cores,
/// and bounds memory. Progress: one step per valid lane change, stage `simulating`.
pub fn simulate_data(
    seed: u64,
    target: usize,
    risk: &dyn InteractionRisk,
    dir: &Path,
    observer: &dyn Observer,
) -> Result<SimulatedData, PipelineError> {
    simulate_data_with(&sim_config(), seed, target, risk, dir, observer)
}

/// [`simulate_data`] with another simulator configuration, e.g. [`sim_config`] with the
/// `reactive` driver behaviour.
pub fn simulate_data_with(
    cfg: &SimConfig,
    seed: u64,
    target: usize,
    risk: &dyn InteractionRisk,
    dir: &Path,
    observer: &dyn Observer,
) -> Result<SimulatedData, PipelineError> {
    let cfg = cfg.clone();
    let ecfg = ExtractConfig::default();
    let strict_cfg = strict_rule(&ecfg);
    let treatments = Treatment::PAPER.to_vec();
    let batch = 2u32;
    observer.start("simulating", Some(target as u64));
    let mut out = SimulatedData {
        config: cfg.clone(),
        ..SimulatedData::default()
    };
    let mut next = 1u32;
    while out.extraction.lane_changes.len() < target {
        if next > MAX_RECORDINGS {
            observer.finish();
            return Err(PipelineError::TooFewCases {
                recordings: MAX_RECORDINGS,
                found: out.extraction.lane_changes.len(),
                wanted: target,
            });
        }
        let ids: Vec<u32> = (next..(next + batch).min(MAX_RECORDINGS + 1)).collect();
        next += ids.len() as u32;
        let parts = ids
            .par_iter()
            .map(|&id| {
                let sim =
                    simulate_recording(&cfg, seed.wrapping_mul(1000).wrapping_add(id as u64), id)?;
                write_highd(dir, id, &sim)?;
                let rec = read_recording(&HighdFiles::in_dir(dir, id))?;
                let e = extract_recording(&rec, &ecfg);
                let s = extract_recording(&rec, &strict_cfg);
                let (keys, eff) = recording_truth(&sim, &treatments, TRUTH_DELTAS, &ecfg, risk);
                observer.advance(e.lane_changes.len() as u64);
                Ok::<_, PipelineError>((e, s, keys, eff))
            })
            .collect::<Result<Vec<_>, _>>()?;
        for (e, s, keys, eff) in parts {
            out.recordings += 1;
            out.extraction.merge(e);
            out.strict.merge(s);
            for (k, row) in keys.iter().zip(eff) {
                if row.iter().all(Option::is_some) {
                    out.truth
                        .insert(case_key(k), row.into_iter().flatten().collect());
                }
            }
        }
    }
    observer.finish();
    Ok(out)
}
