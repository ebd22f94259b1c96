//! `cautraj truth`: the true interventional effects of the stage-2 treatments on `y`, by
//! re-running simulated lane changes with one variable shifted (cautraj-sim) and measuring
//! treatment and outcome through the same extraction (cautraj-ingest) and risk model
//! (cautraj-risk) that the estimators see. Composed here so that the simulator stays free of
//! the other stages.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use cautraj_core::{CaseId, FeatureTable, InteractionRisk, LaneChange};
use cautraj_ingest::{Aggregate, ExtractConfig, extract_recording, feature_table};
use cautraj_sim::{
    LaneChangeLogEntry, SimOutput, Treatment, resimulate, simulated_recordings, to_recording,
    true_effects_measured_5hz,
};
use clap::Args;

use crate::extract::progress;

/// Shifts of the longitudinal and lateral speed treatments (m/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Deltas {
    pub long: f64,
    pub lat: f64,
}

#[derive(Args, Debug)]
pub struct TruthArgs {
    /// Folder written by `cautraj simulate` (with its XX_simulation.json files).
    #[arg(long)]
    pub sim: PathBuf,
    /// Output table (.parquet or .csv): one row per valid case, one `true_cate_<T>` column
    /// per treatment.
    #[arg(long)]
    pub out: PathBuf,
    /// Treatments (default: the eight of the paper's Table 3).
    #[arg(long, value_delimiter = ',')]
    pub treatments: Option<Vec<String>>,
    /// Shift δ of the longitudinal-speed treatments (m/s).
    #[arg(long, default_value_t = 0.5)]
    pub delta: f64,
    /// Shift δ of the lateral-speed treatments (m/s).
    #[arg(long, default_value_t = 0.1)]
    pub delta_lat: f64,
    /// Interaction-strength field for y.
    #[arg(long, default_value = "gaussian")]
    pub field: String,
    #[arg(long)]
    pub quiet: bool,
}

/// The lane change of `cases` that matches a log entry: same vehicle, crossing closest to
/// the logged one and within `tol_s` seconds (an intervention on the lateral speed moves the
/// crossing).
fn find_case<'a>(
    cases: &'a [LaneChange],
    e: &LaneChangeLogEntry,
    fr: f64,
    tol_s: f64,
) -> Option<&'a LaneChange> {
    let off = |lc: &LaneChange| (lc.t_c - e.crossing_frame as f64 / fr).abs();
    cases
        .iter()
        .filter(|lc| lc.id.lcv == e.vehicle && off(lc) <= tol_s)
        .min_by(|a, b| off(a).total_cmp(&off(b)))
}

/// True effects for every valid lane change of one simulated recording: the row keys, and
/// per treatment the effect (`None` where the re-run could not be evaluated).
pub fn recording_truth(
    baseline: &SimOutput,
    treatments: &[Treatment],
    delta: Deltas,
    cfg: &ExtractConfig,
    risk: &dyn InteractionRisk,
) -> (Vec<CaseId>, Vec<Vec<Option<f64>>>) {
    let fr = baseline.frame_rate as f64;
    let rec = to_recording(baseline);
    let ex = extract_recording(&rec, cfg);
    let mut ids = Vec::new();
    let mut log_idx = Vec::new();
    for lc in &ex.lane_changes {
        if let Some(k) = baseline.lane_changes.iter().position(|e| {
            e.vehicle == lc.id.lcv && ((lc.t_c * fr).round() - e.crossing_frame as f64).abs() <= 4.0
        }) {
            ids.push(lc.id.clone());
            log_idx.push(k);
        }
    }
    let measure = |sim: &SimOutput, e: &LaneChangeLogEntry, t: Treatment| {
        let rec = to_recording(sim);
        let ex = extract_recording(&rec, cfg);
        let lc = find_case(&ex.lane_changes, e, fr, 2.0)?;
        let table = feature_table(std::slice::from_ref(lc), Aggregate::Mean, None);
        let tv = table.column(&t.name()).ok()?[0];
        Some((lc.outcome(risk), tv))
    };
    // longitudinal speeds are shifted by δ, lateral speeds by δ_lat (a lateral shift of the
    // size of a longitudinal one would push an SV into another lane)
    let (long, lat): (Vec<Treatment>, Vec<Treatment>) = treatments
        .iter()
        .partition(|t| matches!(t, Treatment::LongSpeed(_)));
    let mut effects = true_effects_measured_5hz(baseline, &log_idx, &long, delta.long, measure);
    effects.extend(true_effects_measured_5hz(
        baseline, &log_idx, &lat, delta.lat, measure,
    ));
    let mut out = vec![vec![None; treatments.len()]; ids.len()];
    for e in effects {
        if let (Some(i), Some(j)) = (
            log_idx.iter().position(|&k| k == e.case),
            treatments.iter().position(|t| t.name() == e.treatment),
        ) && e.effect.is_finite()
        {
            out[i][j] = Some(e.effect);
        }
    }
    (ids, out)
}

/// Wide truth table: keys, `true_cate_<T>` per treatment; cases missing any treatment are
/// dropped (and counted).
pub fn truth_table(
    dir: &Path,
    treatments: &[Treatment],
    delta: Deltas,
    risk: &dyn InteractionRisk,
    quiet: bool,
) -> Result<(FeatureTable, usize)> {
    let cfg = ExtractConfig::default();
    let ids_in_dir = simulated_recordings(dir)?;
    if ids_in_dir.is_empty() {
        bail!(
            "{}: no simulated recordings (XX_simulation.json) found",
            dir.display()
        );
    }
    let pb = progress(ids_in_dir.len() as u64, "truth", quiet);
    let mut ids = Vec::new();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); treatments.len()];
    let mut dropped = 0;
    for &id in &ids_in_dir {
        // re-simulated bit for bit from the recorded seed and configuration (checked
        // against the written lane-change log)
        let baseline = resimulate(dir, id)?;
        let (keys, eff) = recording_truth(&baseline, treatments, delta, &cfg, risk);
        for (k, row) in keys.into_iter().zip(eff) {
            if row.iter().all(Option::is_some) {
                ids.push(k);
                for (c, v) in cols.iter_mut().zip(row) {
                    c.push(v.expect("checked"));
                }
            } else {
                dropped += 1;
            }
        }
        pb.inc(1);
    }
    pb.finish_and_clear();
    let mut t = FeatureTable::new();
    t.ids = ids;
    for (tr, c) in treatments.iter().zip(cols) {
        t.push_column(&format!("true_cate_{}", tr.name()), c)?;
    }
    Ok((t, dropped))
}

pub fn parse_treatments(names: Option<&Vec<String>>) -> Result<Vec<Treatment>> {
    match names {
        None => Ok(Treatment::PAPER.to_vec()),
        Some(v) => v.iter().map(|s| Ok(s.parse::<Treatment>()?)).collect(),
    }
}

pub fn run(a: &TruthArgs) -> Result<()> {
    for (name, d) in [("--delta", a.delta), ("--delta-lat", a.delta_lat)] {
        if !(d.is_finite() && d > 0.0) {
            bail!("{name} must be a positive number");
        }
    }
    let deltas = Deltas {
        long: a.delta,
        lat: a.delta_lat,
    };
    let treatments = parse_treatments(a.treatments.as_ref())?;
    let risk = crate::extract::build_risk(&a.field, None, &[])?;
    let (table, dropped) = truth_table(&a.sim, &treatments, deltas, &risk, a.quiet)?;
    if a.out.extension().is_some_and(|e| e == "csv") {
        cautraj_ingest::write_table_csv(&a.out, &table)?;
    } else {
        cautraj_ingest::write_table_parquet(&a.out, &table)?;
    }
    println!(
        "{} cases ({dropped} dropped: a re-run could not be evaluated), delta {} m/s, lateral {} m/s",
        table.nrows(),
        a.delta,
        a.delta_lat
    );
    println!("{:<10} {:>12}", "treatment", "true ATE");
    for tr in &treatments {
        let c = table.column(&format!("true_cate_{}", tr.name()))?;
        let m = c.iter().sum::<f64>() / c.len().max(1) as f64;
        println!("{:<10} {:>12.5}", tr.name(), m);
    }
    println!("wrote {}", a.out.display());
    Ok(())
}
