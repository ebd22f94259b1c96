//! Shared round-trip scoring: an extraction from a dataset-format file written by the
//! simulator against the simulator's own lane-change log (same criteria as the highD round
//! trip in `crates/cautraj/tests/sim_roundtrip.rs`).

#![allow(dead_code)]

use cautraj_core::LaneChange;
use cautraj_ingest::Extraction;
use cautraj_sim::LaneChangeLogEntry;

/// Scores of one round trip.
#[derive(Debug, Default, Clone, Copy)]
pub struct Score {
    /// Lane changes the extraction accepted.
    pub extracted: usize,
    /// Of those, matched to a log entry with the same vehicle, side, FO/FT/BT and `t_s`,
    /// `t_e` within one 5 Hz sample (0.2 s).
    pub matched: usize,
    /// Log entries with FO, FT, BT present and all four vehicles observed over the three
    /// stages (the cases an extractor can accept).
    pub log_valid: usize,
    /// Of those, found among the matched extractions.
    pub recovered: usize,
    /// Largest |Δt_s| and |Δt_e| over the matched cases (s).
    pub max_dts: f64,
    pub max_dte: f64,
}

impl Score {
    pub fn precision(&self) -> f64 {
        self.matched as f64 / self.extracted.max(1) as f64
    }
    pub fn recall(&self) -> f64 {
        self.recovered as f64 / self.log_valid.max(1) as f64
    }
    pub fn add(&mut self, o: Score) {
        self.extracted += o.extracted;
        self.matched += o.matched;
        self.log_valid += o.log_valid;
        self.recovered += o.recovered;
        self.max_dts = self.max_dts.max(o.max_dts);
        self.max_dte = self.max_dte.max(o.max_dte);
    }
}

/// Matches the extraction of one recording against the log; `id_of` maps a log vehicle
/// id to the reader's track id, `dt_log` is the log's frame period (1/25 s).
pub fn score(
    ex: &Extraction,
    log: &[LaneChangeLogEntry],
    id_of: &dyn Fn(u32) -> u32,
    verbose: bool,
) -> Score {
    let fr = 25.0;
    let mut sc = Score {
        extracted: ex.lane_changes.len(),
        ..Score::default()
    };
    let matches = |lc: &LaneChange, e: &LaneChangeLogEntry| -> Option<(f64, f64)> {
        let crossing = (lc.t_c * fr).round() as i64;
        if id_of(e.vehicle) != lc.id.lcv || (e.crossing_frame as i64 - crossing).abs() > 4 {
            return None;
        }
        let dts = (e.detected_start_frame? as f64 / fr - lc.t_s).abs();
        let dte = e
            .insertion_frame
            .map_or(0.0, |f| (f as f64 / fr - lc.t_e).abs());
        let svs = (id_of(e.fo), id_of(e.ft), id_of(e.bt)) == (lc.fo, lc.ft, lc.bt);
        (e.side == lc.side && svs && dts <= 0.2 + 1e-9 && dte <= 0.2 + 1e-9).then_some((dts, dte))
    };
    let mut used = vec![false; log.len()];
    for lc in &ex.lane_changes {
        if let Some((k, (dts, dte))) = log
            .iter()
            .enumerate()
            .find_map(|(k, e)| matches(lc, e).map(|m| (k, m)))
        {
            sc.matched += 1;
            used[k] = true;
            sc.max_dts = sc.max_dts.max(dts);
            sc.max_dte = sc.max_dte.max(dte);
        } else if verbose {
            let e = log.iter().find(|e| id_of(e.vehicle) == lc.id.lcv);
            eprintln!(
                "unmatched {} {:?} fo {} ft {} bt {} ts {:.2} tc {:.2} te {:.2}; log {e:?}",
                lc.id, lc.side, lc.fo, lc.ft, lc.bt, lc.t_s, lc.t_c, lc.t_e
            );
        }
    }
    for (k, e) in log.iter().enumerate() {
        if e.has_all_svs() {
            sc.log_valid += 1;
            sc.recovered += used[k] as usize;
        }
    }
    sc
}
