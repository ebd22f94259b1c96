//! Writing and reading the pipeline's tables. Every file is written to a temporary file in
//! the destination folder and renamed into place, so a crash never leaves a partial output.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use cautraj_core::{FeatureTable, InteractionRisk, LaneChange, Role};
use polars::prelude::*;
use serde::Serialize;

use crate::error::IngestError;
use crate::extract::{Extraction, RejectedCase};

/// Column of every output table with the recording's own name ([`cautraj_core::Recording::label`]).
pub const RECORDING_LABEL: &str = "recording_label";

/// Writes `write`'s output to `path` atomically ([`cautraj_io::write_atomic`]: a temporary
/// file in the same folder, then a rename), creating the folder if needed.
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut std::fs::File) -> Result<(), String>,
) -> Result<(), IngestError> {
    let dir = cautraj_io::folder_of(path);
    std::fs::create_dir_all(dir).map_err(|e| IngestError::write(dir, e))?;
    cautraj_io::write_atomic(path, |f| write(f).map_err(std::io::Error::other))
        .map_err(|e| IngestError::write(path, e))
}

fn table_frame(table: &FeatureTable, with_ids: bool) -> Result<DataFrame, PolarsError> {
    let mut cols: Vec<Column> = Vec::new();
    if with_ids && table.ids.len() == table.nrows() && !table.ids.is_empty() {
        cols.push(Column::new(
            "source".into(),
            table
                .ids
                .iter()
                .map(|i| i.source.as_str())
                .collect::<Vec<_>>(),
        ));
        cols.push(Column::new(
            "recording".into(),
            table
                .ids
                .iter()
                .map(|i| i.recording as i64)
                .collect::<Vec<_>>(),
        ));
        cols.push(Column::new(
            RECORDING_LABEL.into(),
            table
                .ids
                .iter()
                .map(|i| i.label.as_str())
                .collect::<Vec<_>>(),
        ));
        cols.push(Column::new(
            "lcv_id".into(),
            table.ids.iter().map(|i| i.lcv as i64).collect::<Vec<_>>(),
        ));
        cols.push(Column::new(
            "crossing_sample".into(),
            table
                .ids
                .iter()
                .map(|i| i.crossing_sample)
                .collect::<Vec<_>>(),
        ));
    }
    for name in table.names() {
        let v = table.column(name).expect("listed column").to_vec();
        cols.push(Column::new(name.as_str().into(), v));
    }
    DataFrame::new(table.nrows(), cols)
}

/// Writes a feature table (with its identifiers) as Parquet.
pub fn write_table_parquet(path: &Path, table: &FeatureTable) -> Result<(), IngestError> {
    let mut df = table_frame(table, true).map_err(|e| IngestError::write(path, e))?;
    write_atomic(path, |f| {
        ParquetWriter::new(f)
            .finish(&mut df)
            .map(|_| ())
            .map_err(|e| e.to_string())
    })
}

/// Writes a feature table (with its identifiers) as CSV.
pub fn write_table_csv(path: &Path, table: &FeatureTable) -> Result<(), IngestError> {
    let mut df = table_frame(table, true).map_err(|e| IngestError::write(path, e))?;
    write_atomic(path, |f| {
        CsvWriter::new(f)
            .include_header(true)
            .finish(&mut df)
            .map_err(|e| e.to_string())
    })
}

/// Reads a table with the paper's column names from Parquet or CSV: every numeric column
/// becomes an `f64` column; identifier columns written by [`write_table_parquet`] are
/// restored as row keys.
pub fn read_table(path: &Path) -> Result<FeatureTable, IngestError> {
    if !path.exists() {
        return Err(IngestError::file(path, "file not found"));
    }
    let is_parquet = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("parquet"));
    let df = if is_parquet {
        crate::cases::read_parquet_frame(path)
    } else {
        // labels such as `01` are text, not numbers
        let labels: Schema = [Field::new(RECORDING_LABEL.into(), DataType::String)]
            .into_iter()
            .collect();
        CsvReadOptions::default()
            .with_has_header(true)
            .with_infer_schema_length(Some(10_000))
            .with_schema_overwrite(Some(Arc::new(labels)))
            .try_into_reader_with_file_path(Some(path.to_path_buf()))
            .and_then(|r| r.finish())
    }
    .map_err(|e| IngestError::file(path, format!("cannot read table: {e}")))?;
    if df.height() == 0 {
        return Err(IngestError::file(path, "no data rows"));
    }
    let mut t = FeatureTable::new();
    let id_cols = ["source", "recording", "lcv_id", "crossing_sample"];
    for c in df.columns() {
        let name = c.name().as_str();
        if id_cols.contains(&name) || name == RECORDING_LABEL || !c.dtype().is_primitive_numeric() {
            continue;
        }
        let v = crate::cases::Cols { path, df: &df }.f64s(name)?;
        t.push_column(name, v)
            .map_err(|e| IngestError::file(path, e.to_string()))?;
    }
    if id_cols.iter().all(|c| df.column(c).is_ok()) {
        let src = df.column("source").and_then(|c| c.str().cloned());
        let rec = df
            .column("recording")
            .and_then(|c| c.cast(&DataType::Int64));
        let lcv = df.column("lcv_id").and_then(|c| c.cast(&DataType::Int64));
        let cs = df
            .column("crossing_sample")
            .and_then(|c| c.cast(&DataType::Int64));
        // optional: tables written before the label existed have none
        let label = df
            .column(RECORDING_LABEL)
            .and_then(|c| c.cast(&DataType::String))
            .ok();
        let label = label.as_ref().and_then(|c| c.str().ok());
        if let (Ok(src), Ok(rec), Ok(lcv), Ok(cs)) = (src, rec, lcv, cs)
            && let (Ok(rec), Ok(lcv), Ok(cs)) = (rec.i64(), lcv.i64(), cs.i64())
        {
            t.ids = (0..df.height())
                .map(|i| cautraj_core::CaseId {
                    source: src.get(i).unwrap_or("").to_string(),
                    recording: rec.get(i).unwrap_or(0).max(0) as u32,
                    lcv: lcv.get(i).unwrap_or(0).max(0) as u32,
                    crossing_sample: cs.get(i).unwrap_or(0),
                    label: label.and_then(|l| l.get(i)).unwrap_or("").to_string(),
                })
                .collect();
        }
    }
    Ok(t)
}

/// Long-format trajectories of every case: one row per (case, role, sample), with the IS
/// series against FO/FT/BT (repeated on every role's row at that sample) when a risk model
/// is given.
pub fn trajectories_frame(
    cases: &[LaneChange],
    risk: Option<&dyn InteractionRisk>,
) -> Result<DataFrame, PolarsError> {
    let n: usize = cases.iter().map(|c| c.times.len() * 4).sum();
    let mut case = Vec::with_capacity(n);
    let mut label = Vec::with_capacity(n);
    let mut role = Vec::with_capacity(n);
    let mut stage = Vec::with_capacity(n);
    let mut vid = Vec::with_capacity(n);
    let mut cols: [Vec<f64>; 10] = std::array::from_fn(|_| Vec::with_capacity(n));
    let mut is: [Vec<f64>; 3] = std::array::from_fn(|_| Vec::with_capacity(n));
    for (ci, c) in cases.iter().enumerate() {
        let series = risk.map(|r| c.interaction_series(r));
        let r1 = c.stage_range(cautraj_core::Stage::One);
        let r3 = c.stage_range(cautraj_core::Stage::Three);
        for r in Role::ALL {
            let id = match r {
                Role::Lc => c.id.lcv,
                Role::Fo => c.fo,
                Role::Ft => c.ft,
                Role::Bt => c.bt,
            };
            for (k, s) in c.role(r).iter().enumerate() {
                case.push(ci as i64);
                label.push(c.id.label.as_str());
                role.push(r.prefix());
                vid.push(id as i64);
                // 4: the tail after stage 3, up to the lateral settling
                stage.push(if r1.contains(&k) {
                    1i64
                } else if r3.contains(&k) {
                    3
                } else if k >= r3.end {
                    4
                } else {
                    2
                });
                for (dst, v) in cols.iter_mut().zip([
                    s.t,
                    s.s,
                    s.d,
                    s.vs,
                    s.vd,
                    s.a_s,
                    s.a_d,
                    s.lane as f64,
                    s.length,
                    s.width,
                ]) {
                    dst.push(v);
                }
                if let Some(se) = &series {
                    for j in 0..3 {
                        is[j].push(se[j][k]);
                    }
                }
            }
        }
    }
    let mut out = vec![
        Column::new("case".into(), case),
        Column::new(RECORDING_LABEL.into(), label),
        Column::new("role".into(), role),
        Column::new("vehicle_id".into(), vid),
        Column::new("stage".into(), stage),
    ];
    let names = [
        "t", "s", "d", "vs", "vd", "as", "ad", "lane", "length", "width",
    ];
    for (name, v) in names.into_iter().zip(cols) {
        if name == "lane" {
            let lanes: Vec<i32> = v.iter().map(|&x| x as i32).collect();
            out.push(Column::new(name.into(), lanes));
        } else {
            out.push(Column::new(name.into(), v));
        }
    }
    if risk.is_some() {
        for (name, v) in ["is_fo", "is_ft", "is_bt"].into_iter().zip(is) {
            out.push(Column::new(name.into(), v));
        }
    }
    DataFrame::new(n, out)
}

#[derive(Serialize)]
struct RejectionReport<'a> {
    candidates: usize,
    valid: usize,
    counts: BTreeMap<&'static str, usize>,
    cases: &'a [RejectedCase],
}

/// Paths of the files written by [`write_outputs`].
#[derive(Debug, Clone)]
pub struct OutputPaths {
    pub lane_changes_parquet: PathBuf,
    pub lane_changes_csv: PathBuf,
    pub trajectories: PathBuf,
    /// One row per case: what `trajectories.parquet` needs to restore every [`LaneChange`].
    pub cases: PathBuf,
    pub rejections: PathBuf,
}

/// Writes `lane_changes.parquet` / `.csv`, `trajectories.parquet`, `cases.parquet` and
/// `rejections.json` (read the cases back with [`crate::read_cases`]).
pub fn write_outputs(
    dir: &Path,
    ex: &Extraction,
    table: &FeatureTable,
    risk: Option<&dyn InteractionRisk>,
) -> Result<OutputPaths, IngestError> {
    let paths = OutputPaths {
        lane_changes_parquet: dir.join("lane_changes.parquet"),
        lane_changes_csv: dir.join("lane_changes.csv"),
        trajectories: dir.join(crate::cases::TRAJECTORIES_FILE),
        cases: dir.join(crate::cases::CASES_FILE),
        rejections: dir.join("rejections.json"),
    };
    // build everything first, then write: an error building leaves no file at all
    let mut traj = trajectories_frame(&ex.lane_changes, risk)
        .map_err(|e| IngestError::write(&paths.trajectories, e))?;
    let mut cases = crate::cases::cases_frame(&ex.lane_changes)
        .map_err(|e| IngestError::write(&paths.cases, e))?;
    let report = RejectionReport {
        candidates: ex.candidates,
        valid: ex.lane_changes.len(),
        counts: ex.rejection_counts(),
        cases: &ex.rejected,
    };
    let json =
        serde_json::to_vec_pretty(&report).map_err(|e| IngestError::write(&paths.rejections, e))?;
    write_table_parquet(&paths.lane_changes_parquet, table)?;
    write_table_csv(&paths.lane_changes_csv, table)?;
    write_atomic(&paths.trajectories, |f| {
        ParquetWriter::new(f)
            .finish(&mut traj)
            .map(|_| ())
            .map_err(|e| e.to_string())
    })?;
    write_atomic(&paths.cases, |f| {
        ParquetWriter::new(f)
            .finish(&mut cases)
            .map(|_| ())
            .map_err(|e| e.to_string())
    })?;
    write_atomic(&paths.rejections, |f| {
        f.write_all(&json).map_err(|e| e.to_string())
    })?;
    Ok(paths)
}
