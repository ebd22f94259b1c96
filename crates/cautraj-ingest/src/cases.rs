//! The valid lane changes as files and back: `cases.parquet` (one row per case: keys,
//! surrounding-vehicle ids, side, stage times, completion rule, original and target lane
//! markings) next to `trajectories.parquet` (one row per case, role and 5 Hz sample).
//! Together they hold every field of [`LaneChange`] exactly (Parquet stores `f64` bit for
//! bit), so a later run (`cautraj plan --cases DIR`) plans the very cases that `extract`
//! found without reading the dataset again.

use std::path::Path;

use cautraj_core::{CaseId, CompletionRule, Lane, LaneChange, Role, Side, VehicleState};
use polars::prelude::*;

use crate::error::IngestError;

/// File names inside an extract output folder.
pub const CASES_FILE: &str = "cases.parquet";
pub const TRAJECTORIES_FILE: &str = "trajectories.parquet";

fn completion_str(c: CompletionRule) -> &'static str {
    match c {
        CompletionRule::BoxInLane => "box_in_lane",
        CompletionRule::LateralSpeed => "lateral_speed",
    }
}

/// One row per case, in the order of `cases` (the `case` column of the trajectories).
pub fn cases_frame(cases: &[LaneChange]) -> Result<DataFrame, PolarsError> {
    let n = cases.len();
    let f = |g: &dyn Fn(&LaneChange) -> f64| cases.iter().map(g).collect::<Vec<f64>>();
    let i = |g: &dyn Fn(&LaneChange) -> i64| cases.iter().map(g).collect::<Vec<i64>>();
    let s = |g: &dyn Fn(&LaneChange) -> &str| cases.iter().map(g).collect::<Vec<&str>>();
    let cols = vec![
        Column::new("case".into(), (0..n as i64).collect::<Vec<_>>()),
        Column::new("source".into(), s(&|c| c.id.source.as_str())),
        Column::new("recording".into(), i(&|c| c.id.recording as i64)),
        Column::new(
            crate::output::RECORDING_LABEL.into(),
            s(&|c| c.id.label.as_str()),
        ),
        Column::new("lcv_id".into(), i(&|c| c.id.lcv as i64)),
        Column::new("crossing_sample".into(), i(&|c| c.id.crossing_sample)),
        Column::new("fo_id".into(), i(&|c| c.fo as i64)),
        Column::new("ft_id".into(), i(&|c| c.ft as i64)),
        Column::new("bt_id".into(), i(&|c| c.bt as i64)),
        Column::new("side".into(), s(&|c| c.side.as_str())),
        Column::new("t_s".into(), f(&|c| c.t_s)),
        Column::new("t_c".into(), f(&|c| c.t_c)),
        Column::new("t_e".into(), f(&|c| c.t_e)),
        Column::new("completion".into(), s(&|c| completion_str(c.completion))),
        Column::new(
            "t_settle".into(),
            cases
                .iter()
                .map(|c| c.t_settle)
                .collect::<Vec<Option<f64>>>(),
        ),
        Column::new("original_lane".into(), i(&|c| c.original_lane.id as i64)),
        Column::new("original_d_right".into(), f(&|c| c.original_lane.d_right)),
        Column::new("original_d_left".into(), f(&|c| c.original_lane.d_left)),
        Column::new("target_lane".into(), i(&|c| c.target_lane.id as i64)),
        Column::new("target_d_right".into(), f(&|c| c.target_lane.d_right)),
        Column::new("target_d_left".into(), f(&|c| c.target_lane.d_left)),
    ];
    DataFrame::new(n, cols)
}

fn read_parquet(path: &Path) -> Result<DataFrame, IngestError> {
    if !path.exists() {
        return Err(IngestError::file(path, "file not found"));
    }
    read_parquet_frame(path)
        .map_err(|e| IngestError::file(path, format!("cannot read Parquet: {e}")))
}

/// Every column of the Parquet file at `path`, with polars' eager reader.
pub(crate) fn read_parquet_frame(path: &Path) -> PolarsResult<DataFrame> {
    let file = std::fs::File::open(path)?;
    ParquetReader::new(file).finish()
}

/// Typed column access that names the file and column on every defect.
pub(crate) struct Cols<'a> {
    pub path: &'a Path,
    pub df: &'a DataFrame,
}

impl Cols<'_> {
    fn col(&self, name: &str) -> Result<&Column, IngestError> {
        self.df
            .column(name)
            .map_err(|_| IngestError::MissingColumn {
                file: self.path.to_path_buf(),
                column: name.to_string(),
            })
    }
    /// A numeric column as finite `f64`s (row and column named on a missing or non-finite value).
    pub fn f64s(&self, name: &str) -> Result<Vec<f64>, IngestError> {
        let c = self
            .col(name)?
            .cast(&DataType::Float64)
            .map_err(|e| IngestError::cell(self.path, 1, name, e.to_string()))?;
        let ca = c
            .f64()
            .map_err(|e| IngestError::cell(self.path, 1, name, e.to_string()))?;
        ca.iter()
            .enumerate()
            .map(|(row, x)| match x {
                Some(x) if x.is_finite() => Ok(x),
                Some(_) => Err(IngestError::cell(
                    self.path,
                    row + 1,
                    name,
                    "not a finite number",
                )),
                None => Err(IngestError::cell(self.path, row + 1, name, "missing value")),
            })
            .collect()
    }
    fn ints(&self, name: &str, min: i64, max: i64) -> Result<Vec<i64>, IngestError> {
        let c = self
            .col(name)?
            .cast(&DataType::Int64)
            .map_err(|e| IngestError::cell(self.path, 1, name, e.to_string()))?;
        let ca = c
            .i64()
            .map_err(|e| IngestError::cell(self.path, 1, name, e.to_string()))?;
        ca.iter()
            .enumerate()
            .map(|(row, x)| match x {
                Some(x) if (min..=max).contains(&x) => Ok(x),
                Some(x) => Err(IngestError::cell(
                    self.path,
                    row + 1,
                    name,
                    format!("{x} is outside [{min}, {max}]"),
                )),
                None => Err(IngestError::cell(self.path, row + 1, name, "missing value")),
            })
            .collect()
    }
    /// An optional numeric column: `None` where a value is missing; all `None` when the
    /// column is absent (files written before it existed). Non-finite values are errors.
    fn opt_f64s(&self, name: &str) -> Result<Vec<Option<f64>>, IngestError> {
        let Ok(col) = self.df.column(name) else {
            return Ok(vec![None; self.df.height()]);
        };
        let c = col
            .cast(&DataType::Float64)
            .map_err(|e| IngestError::cell(self.path, 1, name, e.to_string()))?;
        let ca = c
            .f64()
            .map_err(|e| IngestError::cell(self.path, 1, name, e.to_string()))?;
        ca.iter()
            .enumerate()
            .map(|(row, x)| match x {
                Some(x) if !x.is_finite() => Err(IngestError::cell(
                    self.path,
                    row + 1,
                    name,
                    "not a finite number",
                )),
                x => Ok(x),
            })
            .collect()
    }
    fn strs(&self, name: &str) -> Result<Vec<String>, IngestError> {
        let c = self.col(name)?;
        let ca = c
            .str()
            .map_err(|_| IngestError::cell(self.path, 1, name, "expected text"))?;
        ca.iter()
            .enumerate()
            .map(|(row, x)| {
                x.map(str::to_string)
                    .ok_or_else(|| IngestError::cell(self.path, row + 1, name, "missing value"))
            })
            .collect()
    }
}

const U32: i64 = u32::MAX as i64;
/// Lane ids and markings of every case: (ids, right markings, left markings).
type LaneColumns = (Vec<i64>, Vec<f64>, Vec<f64>);
const I32: (i64, i64) = (i32::MIN as i64, i32::MAX as i64);

/// Reads the valid lane changes that `write_outputs` put into `dir` (`cases.parquet` and
/// `trajectories.parquet`). Errors name the file, the row (1-based) and the column.
pub fn read_cases(dir: &Path) -> Result<Vec<LaneChange>, IngestError> {
    let cpath = dir.join(CASES_FILE);
    let tpath = dir.join(TRAJECTORIES_FILE);
    let cdf = read_parquet(&cpath)?;
    let c = Cols {
        path: &cpath,
        df: &cdf,
    };
    let n = cdf.height();
    let case = c.ints("case", 0, n as i64 - 1)?;
    if let Some(row) = case.iter().enumerate().position(|(k, &v)| v != k as i64) {
        return Err(IngestError::cell(
            &cpath,
            row + 1,
            "case",
            format!(
                "cases must be numbered 0, 1, … in order (found {})",
                case[row]
            ),
        ));
    }
    let source = c.strs("source")?;
    let recording = c.ints("recording", 0, U32)?;
    // optional (folders written before the label existed)
    let label = match cdf.column(crate::output::RECORDING_LABEL) {
        Ok(_) => c.strs(crate::output::RECORDING_LABEL)?,
        Err(_) => vec![String::new(); n],
    };
    let lcv = c.ints("lcv_id", 0, U32)?;
    let crossing = c.ints("crossing_sample", i64::MIN, i64::MAX)?;
    let [fo, ft, bt] = ["fo_id", "ft_id", "bt_id"].map(|k| c.ints(k, 0, U32));
    let (fo, ft, bt) = (fo?, ft?, bt?);
    let side = c.strs("side")?;
    let [t_s, t_c, t_e] = ["t_s", "t_c", "t_e"].map(|k| c.f64s(k));
    let (t_s, t_c, t_e) = (t_s?, t_c?, t_e?);
    let completion = c.strs("completion")?;
    let t_settle = c.opt_f64s("t_settle")?;
    let lane = |p: &str| -> Result<LaneColumns, IngestError> {
        Ok((
            c.ints(&format!("{p}_lane"), I32.0, I32.1)?,
            c.f64s(&format!("{p}_d_right"))?,
            c.f64s(&format!("{p}_d_left"))?,
        ))
    };
    let (ol, or, oleft) = lane("original")?;
    let (tl, tr, tleft) = lane("target")?;

    let tdf = read_parquet(&tpath)?;
    let t = Cols {
        path: &tpath,
        df: &tdf,
    };
    let tcase = t.ints("case", 0, n as i64 - 1)?;
    let role = t.strs("role")?;
    let [ts, s, d, vs, vd, a_s, a_d, length, width] =
        ["t", "s", "d", "vs", "vd", "as", "ad", "length", "width"].map(|k| t.f64s(k));
    let (ts, s, d, vs, vd, a_s, a_d, length, width) =
        (ts?, s?, d?, vs?, vd?, a_s?, a_d?, length?, width?);
    let tlane = t.ints("lane", I32.0, I32.1)?;

    let mut states: Vec<[Vec<VehicleState>; 4]> = (0..n).map(|_| Default::default()).collect();
    for r in 0..tdf.height() {
        let Some(ro) = Role::ALL.into_iter().find(|x| x.prefix() == role[r]) else {
            return Err(IngestError::cell(
                &tpath,
                r + 1,
                "role",
                format!("unknown role `{}` (expected lc, fo, ft or bt)", role[r]),
            ));
        };
        states[tcase[r] as usize][ro.index()].push(VehicleState {
            t: ts[r],
            s: s[r],
            d: d[r],
            vs: vs[r],
            vd: vd[r],
            a_s: a_s[r],
            a_d: a_d[r],
            length: length[r],
            width: width[r],
            lane: tlane[r] as i32,
        });
    }
    let mut out = Vec::with_capacity(n);
    for (k, st) in states.into_iter().enumerate() {
        let row = k + 1;
        let side = match side[k].as_str() {
            "left" => Side::Left,
            "right" => Side::Right,
            x => {
                return Err(IngestError::cell(
                    &cpath,
                    row,
                    "side",
                    format!("`{x}` is neither left nor right"),
                ));
            }
        };
        let completion = match completion[k].as_str() {
            "box_in_lane" => CompletionRule::BoxInLane,
            "lateral_speed" => CompletionRule::LateralSpeed,
            x => {
                return Err(IngestError::cell(
                    &cpath,
                    row,
                    "completion",
                    format!("`{x}` is neither box_in_lane nor lateral_speed"),
                ));
            }
        };
        let times: Vec<f64> = st[Role::Lc.index()].iter().map(|v| v.t).collect();
        let consistent = !times.is_empty()
            && st
                .iter()
                .all(|r| r.len() == times.len() && r.iter().zip(&times).all(|(v, &t)| v.t == t))
            && times.windows(2).all(|w| w[1] > w[0]);
        if !consistent {
            return Err(IngestError::file(
                &tpath,
                format!(
                    "case {k}: the four roles must have the same increasing sample times \
                     (rows per role: {:?})",
                    st.iter().map(Vec::len).collect::<Vec<_>>()
                ),
            ));
        }
        if !(times[0] <= t_s[k]
            && t_s[k] <= t_c[k]
            && t_c[k] <= t_e[k]
            && t_e[k] <= times[times.len() - 1])
        {
            return Err(IngestError::cell(
                &cpath,
                row,
                "t_s",
                "stage times must satisfy window start ≤ t_s ≤ t_c ≤ t_e ≤ window end",
            ));
        }
        if let Some(ts) = t_settle[k]
            && !(t_e[k] <= ts && ts <= times[times.len() - 1])
        {
            return Err(IngestError::cell(
                &cpath,
                row,
                "t_settle",
                "the settling time must satisfy t_e ≤ t_settle ≤ window end",
            ));
        }
        out.push(LaneChange {
            id: CaseId {
                source: source[k].clone(),
                recording: recording[k] as u32,
                lcv: lcv[k] as u32,
                crossing_sample: crossing[k],
                label: label[k].clone(),
            },
            fo: fo[k] as u32,
            ft: ft[k] as u32,
            bt: bt[k] as u32,
            side,
            original_lane: Lane {
                id: ol[k] as i32,
                d_right: or[k],
                d_left: oleft[k],
            },
            target_lane: Lane {
                id: tl[k] as i32,
                d_right: tr[k],
                d_left: tleft[k],
            },
            t_s: t_s[k],
            t_c: t_c[k],
            t_e: t_e[k],
            completion,
            t_settle: t_settle[k],
            times,
            states: st,
        });
    }
    Ok(out)
}
