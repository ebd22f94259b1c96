//! The simulator's true interventional effects of the stage-2 treatments on `y`: each
//! simulated lane change is re-run with one variable shifted by ±δ (cautraj-sim), and
//! treatment and outcome are measured through the same extraction (cautraj-ingest) and risk
//! model (any [`InteractionRisk`]) that the estimators see. Composed here so that the
//! simulator stays free of the other stages.
//!
//! The same re-runs also measure how every other stage-2 column responds to the shift
//! ([`Responses`]): a column that moves with the treatment is a descendant of it, and a
//! back-door adjustment set must not contain it.

use std::path::Path;

use cautraj_core::table::TABLE2_COLUMNS;
use cautraj_core::{CaseId, FeatureTable, InteractionRisk, LaneChange};
use cautraj_ingest::{Aggregate, ExtractConfig, extract_recording, feature_table};
use cautraj_sim::{
    LaneChangeLogEntry, SimOutput, Treatment, measure_interventions_side_only, resimulate,
    simulated_recordings, to_recording,
};

use crate::{Observer, PipelineError};

/// Shifts of the longitudinal and lateral speed treatments (m/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Deltas {
    pub long: f64,
    pub lat: f64,
}

/// One case's true effect of one treatment, and the response of the stage-2 columns.
#[derive(Debug, Clone, PartialEq)]
pub struct CaseTruth {
    /// `(y(+δ) − y(−δ)) / (T(+δ) − T(−δ))`, T as measured on the re-runs.
    pub effect: f64,
    /// `(W(+δ) − W(−δ)) / (T(+δ) − T(−δ))` for every Table 2 column W, in
    /// [`TABLE2_COLUMNS`] order (the treatment's own entry is 1); NaN where W is undefined
    /// in a re-run (e.g. a vehicle that does not exist).
    pub responses: Vec<f64>,
}

/// Responses of the stage-2 columns to each treatment, accumulated over cases: per
/// (treatment, column) the count, mean and standard error of dW/dT.
#[derive(Debug, Clone, PartialEq)]
pub struct Responses {
    pub treatments: Vec<String>,
    pub variables: Vec<String>,
    n: Vec<Vec<usize>>,
    sum: Vec<Vec<f64>>,
    sum_sq: Vec<Vec<f64>>,
}

/// One (treatment, column) entry of [`Responses`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Response {
    pub n: usize,
    /// Mean dW/dT over the cases (raw units of W per unit of T).
    pub mean: f64,
    /// Standard error of that mean.
    pub se: f64,
}

impl Responses {
    pub fn new(treatments: &[Treatment]) -> Self {
        let (nt, nv) = (treatments.len(), TABLE2_COLUMNS.len());
        Self {
            treatments: treatments.iter().map(|t| t.name()).collect(),
            variables: TABLE2_COLUMNS.iter().map(|s| s.to_string()).collect(),
            n: vec![vec![0; nv]; nt],
            sum: vec![vec![0.0; nv]; nt],
            sum_sq: vec![vec![0.0; nv]; nt],
        }
    }
    /// Adds one case's responses to treatment number `j`; non-finite entries are skipped.
    pub fn add(&mut self, j: usize, c: &CaseTruth) {
        for (k, &r) in c.responses.iter().enumerate().take(self.variables.len()) {
            if r.is_finite() {
                self.n[j][k] += 1;
                self.sum[j][k] += r;
                self.sum_sq[j][k] += r * r;
            }
        }
    }
    /// The response of `variable` to `treatment` (`None` if either is unknown or no case
    /// had it).
    pub fn get(&self, treatment: &str, variable: &str) -> Option<Response> {
        let j = self.treatments.iter().position(|t| t == treatment)?;
        let k = self.variables.iter().position(|v| v == variable)?;
        let n = self.n[j][k];
        if n == 0 {
            return None;
        }
        let nf = n as f64;
        let mean = self.sum[j][k] / nf;
        let var = if n > 1 {
            ((self.sum_sq[j][k] - nf * mean * mean) / (nf - 1.0)).max(0.0)
        } else {
            f64::NAN
        };
        Some(Response {
            n,
            mean,
            se: (var / nf).sqrt(),
        })
    }
    /// Long-format CSV: `treatment,variable,n,mean,se`.
    pub fn to_csv(&self) -> String {
        let mut s = String::from("treatment,variable,n,mean,se\n");
        for t in &self.treatments {
            for v in &self.variables {
                if let Some(r) = self.get(t, v) {
                    s.push_str(&format!("{t},{v},{},{},{}\n", r.n, r.mean, r.se));
                }
            }
        }
        s
    }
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

/// What the truth reads from one re-run: y, the measured treatment and every Table 2 column
/// of the intervened case, as the extractor and `risk` find them (`None` where the case is
/// not found again or y or T is not finite).
fn measure_rerun(
    sim: &SimOutput,
    e: &LaneChangeLogEntry,
    t: Treatment,
    cfg: &ExtractConfig,
    risk: &dyn InteractionRisk,
) -> Option<(f64, f64, Vec<f64>)> {
    let rec = to_recording(sim);
    let ex = extract_recording(&rec, cfg);
    let lc = find_case(&ex.lane_changes, e, sim.frame_rate as f64, 2.0)?;
    let table = feature_table(std::slice::from_ref(lc), Aggregate::Mean, None);
    let tv = table.column(&t.name()).ok()?[0];
    let y = lc.outcome(risk);
    let w: Vec<f64> = TABLE2_COLUMNS
        .iter()
        .map(|c| table.column(c).map_or(f64::NAN, |v| v[0]))
        .collect();
    (y.is_finite() && tv.is_finite()).then_some((y, tv, w))
}

/// True effects for every valid lane change of one simulated recording: the row keys, and
/// per treatment the effect and the stage-2 responses (`None` where the re-run could not be
/// evaluated).
pub fn recording_truth(
    baseline: &SimOutput,
    treatments: &[Treatment],
    delta: Deltas,
    cfg: &ExtractConfig,
    risk: &dyn InteractionRisk,
) -> (Vec<CaseId>, Vec<Vec<Option<CaseTruth>>>) {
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
    let measure =
        |sim: &SimOutput, e: &LaneChangeLogEntry, t: Treatment| measure_rerun(sim, e, t, cfg, risk);
    // longitudinal speeds are shifted by δ, lateral speeds by δ_lat (a lateral shift of the
    // size of a longitudinal one would push an SV into another lane)
    let (long, lat): (Vec<Treatment>, Vec<Treatment>) = treatments
        .iter()
        .partition(|t| matches!(t, Treatment::LongSpeed(_)));
    let every = cautraj_sim::recording::DECIMATION;
    // re-runs of the intervened carriageway only, whose windows hold only that side:
    // `measure` extracts the intervened lane change, whose own and surrounding vehicles'
    // tracks they hold exactly as full re-runs do
    let mut pairs =
        measure_interventions_side_only(baseline, &log_idx, &long, delta.long, every, measure);
    pairs.extend(measure_interventions_side_only(
        baseline, &log_idx, &lat, delta.lat, every, measure,
    ));
    let mut out = vec![vec![None; treatments.len()]; ids.len()];
    for p in pairs {
        let (Some((yp, tp, wp)), Some((ym, tm, wm))) = (p.plus, p.minus) else {
            continue;
        };
        let denom = tp - tm;
        if denom.abs() < 1e-9 {
            continue;
        }
        let effect = (yp - ym) / denom;
        if let (Some(i), Some(j)) = (
            log_idx.iter().position(|&k| k == p.case),
            treatments.iter().position(|t| *t == p.treatment),
        ) && effect.is_finite()
        {
            out[i][j] = Some(CaseTruth {
                effect,
                responses: wp.iter().zip(&wm).map(|(a, b)| (a - b) / denom).collect(),
            });
        }
    }
    (ids, out)
}

/// What [`truth_table`] measured.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthTable {
    /// Keys and one `true_cate_<T>` column per treatment.
    pub table: FeatureTable,
    /// Cases left out because a re-run of some treatment could not be evaluated.
    pub dropped: usize,
    /// The stage-2 responses over the kept cases.
    pub responses: Responses,
}

/// Wide truth table of every simulated recording in `dir` (re-simulated bit for bit from
/// its recorded seed and configuration): keys, `true_cate_<T>` per treatment; cases missing
/// any treatment are dropped (and counted). With the stage-2 responses over the kept cases.
pub fn truth_table(
    dir: &Path,
    treatments: &[Treatment],
    delta: Deltas,
    risk: &dyn InteractionRisk,
    observer: &dyn Observer,
) -> Result<TruthTable, PipelineError> {
    let cfg = ExtractConfig::default();
    let ids_in_dir = simulated_recordings(dir)?;
    if ids_in_dir.is_empty() {
        return Err(PipelineError::NoSimulations(dir.to_path_buf()));
    }
    observer.start("truth", Some(ids_in_dir.len() as u64));
    let mut ids = Vec::new();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); treatments.len()];
    let mut dropped = 0;
    let mut responses = Responses::new(treatments);
    for &id in &ids_in_dir {
        // re-simulated bit for bit from the recorded seed and configuration (checked
        // against the written lane-change log)
        let baseline = resimulate(dir, id)?;
        let (keys, eff) = recording_truth(&baseline, treatments, delta, &cfg, risk);
        for (k, row) in keys.into_iter().zip(eff) {
            if row.iter().all(Option::is_some) {
                ids.push(k);
                for (j, (c, v)) in cols.iter_mut().zip(row).enumerate() {
                    let v = v.expect("checked");
                    responses.add(j, &v);
                    c.push(v.effect);
                }
            } else {
                dropped += 1;
            }
        }
        observer.advance(1);
    }
    observer.finish();
    let mut t = FeatureTable::new();
    t.ids = ids;
    for (tr, c) in treatments.iter().zip(cols) {
        t.push_column(&format!("true_cate_{}", tr.name()), c)?;
    }
    Ok(TruthTable {
        table: t,
        dropped,
        responses,
    })
}

/// Treatments by name (`lc_vx2`, ...); the eight of the paper's Table 3 when `None`.
pub fn parse_treatments(names: Option<&[String]>) -> Result<Vec<Treatment>, PipelineError> {
    match names {
        None => Ok(Treatment::PAPER.to_vec()),
        Some(v) => v.iter().map(|s| Ok(s.parse::<Treatment>()?)).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The truth's measurements on windows that hold the intervened carriageway only equal
    /// those on full re-runs, bit for bit, on both driver behaviours and both sides.
    #[test]
    fn side_only_reruns_measure_what_full_reruns_measure() {
        let risk = cautraj_risk::InteractionStrength::default();
        let cfg = ExtractConfig::default();
        let mut compared = 0;
        for behaviour in cautraj_sim::DriverBehaviour::ALL {
            let sim_cfg = cautraj_sim::SimConfig {
                duration_s: 240.0,
                behaviour,
                ..crate::sim_config()
            };
            let b = cautraj_sim::simulate(&sim_cfg, 7).unwrap();
            let cases: Vec<usize> = (0..b.lane_changes.len()).collect();
            let treatments = [
                Treatment::LongSpeed(cautraj_core::Role::Ft),
                Treatment::LatSpeed(cautraj_core::Role::Lc),
                Treatment::LatSpeed(cautraj_core::Role::Bt),
            ];
            let measure = |sim: &SimOutput, e: &LaneChangeLogEntry, t: Treatment| {
                measure_rerun(sim, e, t, &cfg, &risk)
            };
            let every = cautraj_sim::recording::DECIMATION;
            let full =
                cautraj_sim::measure_interventions(&b, &cases, &treatments, 0.3, every, measure);
            let only =
                measure_interventions_side_only(&b, &cases, &treatments, 0.3, every, measure);
            // bit patterns: undefined Table 2 columns are NaN on both
            type Bits = Option<(u64, u64, Vec<u64>)>;
            let bits = |m: &Option<(f64, f64, Vec<f64>)>| -> Bits {
                m.as_ref().map(|(y, t, w)| {
                    (
                        y.to_bits(),
                        t.to_bits(),
                        w.iter().map(|v| v.to_bits()).collect(),
                    )
                })
            };
            let key = |ps: &[cautraj_sim::PairMeasurement<(f64, f64, Vec<f64>)>]| {
                ps.iter()
                    .map(|p| (p.case, p.treatment, bits(&p.plus), bits(&p.minus)))
                    .collect::<Vec<_>>()
            };
            assert_eq!(key(&full), key(&only), "{behaviour:?}");
            let sides: std::collections::BTreeSet<u8> = full
                .iter()
                .filter(|p| p.plus.is_some() && p.minus.is_some())
                .map(|p| b.lane_changes[p.case].driving_direction)
                .collect();
            assert_eq!(sides.len(), 2, "{behaviour:?}: cases on both sides");
            compared += full.iter().filter(|p| p.plus.is_some()).count();
        }
        assert!(compared >= 20, "only {compared} measured re-runs");
    }

    #[test]
    fn responses_average_per_treatment_and_skip_undefined_columns() {
        let mut r = Responses::new(&[Treatment::LongSpeed(cautraj_core::Role::Lc)]);
        let case = |w0: f64, w1: f64| {
            let mut responses = vec![f64::NAN; TABLE2_COLUMNS.len()];
            responses[0] = w0;
            responses[1] = w1;
            CaseTruth {
                effect: 0.0,
                responses,
            }
        };
        r.add(0, &case(1.0, 2.0));
        r.add(0, &case(1.0, 4.0));
        r.add(0, &case(1.0, f64::NAN));
        let (c0, c1) = (TABLE2_COLUMNS[0], TABLE2_COLUMNS[1]);
        let a = r.get("lc_vx2", c0).unwrap();
        assert_eq!((a.n, a.mean, a.se), (3, 1.0, 0.0));
        let b = r.get("lc_vx2", c1).unwrap();
        assert_eq!(b.n, 2);
        assert!((b.mean - 3.0).abs() < 1e-12);
        // sd of {2, 4} is √2, se = √2 / √2 = 1
        assert!((b.se - 1.0).abs() < 1e-12, "{}", b.se);
        // never-defined columns and unknown names have no entry
        assert!(r.get("lc_vx2", TABLE2_COLUMNS[2]).is_none());
        assert!(r.get("ft_vx2", c0).is_none());
        let csv = r.to_csv();
        assert_eq!(csv.lines().count(), 3, "{csv}");
        assert!(csv.starts_with("treatment,variable,n,mean,se\n"));
    }
}
