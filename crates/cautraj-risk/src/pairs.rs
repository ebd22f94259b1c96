//! `cautraj risk`: interaction strength of vehicle pairs read from a CSV file.
//!
//! Input columns (any order, extra columns are passed through):
//! `s_i,d_i,vs_i,vd_i,as_i,ad_i,length_i,width_i`, the same with `_j`, and `lane_width`.
//! The output repeats every input column and adds `rol,re_i,re_j,is`. A bad cell (not a
//! number, NaN or infinite, a size or lane width that is not positive) is an error naming
//! its row and column; the output is written to a temporary file beside the target and
//! renamed only when every row succeeded, so a failure never leaves a partial file.

use std::fs;
use std::io::{Read, Write};
use std::path::Path;

use cautraj_core::VehicleState;

use crate::error::RiskError;
use crate::field::{Field, FieldKind, RiskConfig};
use crate::interaction::interaction_unchecked;

/// The per-vehicle input columns, without the `_i` / `_j` suffix.
pub const VEHICLE_COLUMNS: [&str; 8] = ["s", "d", "vs", "vd", "as", "ad", "length", "width"];
/// The columns the output adds.
pub const OUTPUT_COLUMNS: [&str; 4] = ["rol", "re_i", "re_j", "is"];

fn csv_err(e: csv::Error) -> RiskError {
    RiskError::Csv(e.to_string())
}

/// Reads pairs from `input`, writes them with `rol, re_i, re_j, is` to `output`, with the
/// field of `config` (its lane width is replaced by each row's `lane_width`). Returns the
/// number of rows.
pub fn process_pairs<R: Read, W: Write>(
    input: R,
    output: W,
    config: &RiskConfig,
) -> Result<usize, RiskError> {
    let mut field = config.build()?;
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(input);
    let headers = rdr.headers().map_err(csv_err)?.clone();
    let find = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| RiskError::Csv(format!("missing column `{name}`")))
    };
    for name in OUTPUT_COLUMNS {
        if headers.iter().any(|h| h == name) {
            return Err(RiskError::Csv(format!(
                "input already has the output column `{name}`"
            )));
        }
    }
    let mut cols_i = [0usize; 8];
    let mut cols_j = [0usize; 8];
    for (k, base) in VEHICLE_COLUMNS.iter().enumerate() {
        cols_i[k] = find(&format!("{base}_i"))?;
        cols_j[k] = find(&format!("{base}_j"))?;
    }
    let col_lane = find("lane_width")?;

    let mut wtr = csv::Writer::from_writer(output);
    let mut out_header = headers.clone();
    for name in OUTPUT_COLUMNS {
        out_header.push_field(name);
    }
    wtr.write_record(&out_header).map_err(csv_err)?;

    let mut record = csv::StringRecord::new();
    let mut rows = 0usize;
    while rdr.read_record(&mut record).map_err(csv_err)? {
        rows += 1;
        let row = rows;
        let cell = |col: usize| -> Result<f64, RiskError> {
            let name = &headers[col];
            let raw = record.get(col).unwrap_or("");
            let v: f64 = raw.parse().map_err(|_| RiskError::Cell {
                row,
                column: name.to_string(),
                message: format!("`{raw}` is not a number"),
            })?;
            if !v.is_finite() {
                return Err(RiskError::Cell {
                    row,
                    column: name.to_string(),
                    message: format!("{v} is not finite"),
                });
            }
            Ok(v)
        };
        let positive = |col: usize| -> Result<f64, RiskError> {
            let v = cell(col)?;
            if v <= 0.0 {
                return Err(RiskError::Cell {
                    row,
                    column: headers[col].to_string(),
                    message: format!("{v} must be > 0"),
                });
            }
            Ok(v)
        };
        let vehicle = |c: &[usize; 8]| -> Result<VehicleState, RiskError> {
            Ok(VehicleState {
                t: 0.0,
                s: cell(c[0])?,
                d: cell(c[1])?,
                vs: cell(c[2])?,
                vd: cell(c[3])?,
                a_s: cell(c[4])?,
                a_d: cell(c[5])?,
                length: positive(c[6])?,
                width: positive(c[7])?,
                lane: 0,
            })
        };
        let a = vehicle(&cols_i)?;
        let b = vehicle(&cols_j)?;
        let lane_width = positive(col_lane)?;
        field.set_lane_width(lane_width);
        let r = interaction_unchecked(&field, &a, &b);
        let mut out = record.clone();
        for v in [r.rol, r.re_i, r.re_j, r.is] {
            out.push_field(&format!("{v}"));
        }
        wtr.write_record(&out).map_err(csv_err)?;
    }
    wtr.flush().map_err(|e| RiskError::Csv(e.to_string()))?;
    Ok(rows)
}

/// `cautraj risk --in INPUT --out OUTPUT [--field NAME]`: [`process_pairs`] between files,
/// with the default parameters of the chosen field. Writes `OUTPUT` atomically (temporary
/// file in the same directory, then rename). Returns the number of rows.
pub fn pairs_csv(input: &Path, output: &Path, kind: FieldKind) -> Result<usize, RiskError> {
    let config = RiskConfig {
        field: kind,
        ..RiskConfig::default()
    };
    pairs_csv_with(input, output, &config)
}

/// [`pairs_csv`] with a full configuration.
pub fn pairs_csv_with(
    input: &Path,
    output: &Path,
    config: &RiskConfig,
) -> Result<usize, RiskError> {
    let io = |what: &str, p: &Path, e: std::io::Error| {
        RiskError::Csv(format!("{what} {}: {e}", p.display()))
    };
    let reader = fs::File::open(input).map_err(|e| io("cannot open", input, e))?;
    if output.file_name().is_none() {
        return Err(RiskError::Csv(format!(
            "{} is not a file name",
            output.display()
        )));
    }
    let dir = cautraj_io::folder_of(output);
    // a uniquely named temporary file beside the output, renamed into place when complete
    // (removed on any error)
    let mut tmp = cautraj_io::temp_builder()
        .tempfile_in(dir)
        .map_err(|e| io("cannot create in", dir, e))?;
    let rows = process_pairs(
        std::io::BufReader::new(reader),
        std::io::BufWriter::new(tmp.as_file_mut()),
        config,
    )?;
    tmp.persist(output)
        .map_err(|e| io("cannot rename to", output, e.error))?;
    Ok(rows)
}
