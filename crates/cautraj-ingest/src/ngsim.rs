//! The NGSIM reader (docs/FORMATS.md section 1.4): the 25-column combined DOT CSV (header row,
//! comma separated) and the original 18-column per-period text files (whitespace
//! separated, no header) → [`Recording`]s in the road frame at 5 Hz. docs/DATASETS.md
//! says the same for users.
//!
//! - **Road frame.** `Local_X` / `Local_Y` are the front centre, in feet, from the left edge
//!   and the entry edge of the section in the direction of travel, so `d = −0.3048 Local_X`
//!   (left positive) and `s = 0.3048 Local_Y − length/2` (box centre). Every NGSIM freeway
//!   site is one carriageway; it is reported as `Direction::Lower`.
//! - **Locations.** The combined CSV holds `us-101`, `i-80`, `lankershim` and `peachtree`
//!   (`Location` column). [`NgsimOptions::locations`] selects some (names
//!   case-insensitive); by default every location except the two arterial ones
//!   ([`ARTERIAL_LOCATIONS`]: intersections, turning movements and their own lane
//!   numbering do not fit the highway lane-change model) is read. A selected location that
//!   the file does not hold is an error listing the ones it does. A text file is one
//!   location and period by itself and is always read whole.
//! - **Lanes.** `Lane_ID` (1 = leftmost); the driving lanes are [`NgsimOptions::driving_lanes`],
//!   default 1–6: US-101's five main lanes and its auxiliary lane 6 (it runs between the
//!   on- and the off-ramp, and vehicles change into and out of it like any lane), I-80's six
//!   lanes (lane 1 is the HOV lane). US-101's on-ramp 7 and off-ramp 8 and I-80's on-ramp 7
//!   are not lanes: vehicles there stay in the recording but have no neighbours, are never
//!   FO/FT/BT, and a laneId change to or from a ramp is rejected as `not_a_driving_lane`
//!   (a merge is not a lane change between two lanes). Lane boundaries are estimated from
//!   the labels ([`lane_bounds`](crate::roadframe::lane_bounds)).
//! - **Motorcycles** (`v_Class` 1) are dropped by default ([`NgsimOptions::motorcycles`]):
//!   they are few, ride between lanes, and their lane labels and boxes are the least
//!   reliable of the data; kept, a lane-splitting motorcycle would become the FO, FT or BT
//!   of cars it passes.
//! - **Speeds and accelerations**: `v_Vel` / `v_Acc` have no lateral component and are
//!   noisy; both components come from Savitzky–Golay first and second derivatives of `s`
//!   and `d` at 10 Hz (default window 11 frames = 1.1 s, degree 2), then every 2nd frame
//!   (`Global_Time` on the 200 ms grid) is kept.
//! - **Reused ids and periods.** `Vehicle_ID` is unique only within one location and period
//!   ("repeats are not associated"), and in the combined CSV the rows of two vehicles that
//!   share an id can share a `Global_Time` (when two periods overlap). Every period has its
//!   own frame clock: `Global_Time − 100 ms · Frame_ID` is constant along a period's rows.
//!   A vehicle is therefore the rows of one (`Location`, `Vehicle_ID`, `Total_Frames`) whose
//!   clock offsets chain within 1 s of each other; vehicles whose offsets chain within 1 s
//!   form one period, and every (location, period) is its own recording, labelled with the
//!   location (`us-101`) or, when a location has several periods, `us-101#1`, `us-101#2`,
//!   … in time order. A vehicle's rows are split where `Global_Time` jumps by more than
//!   1 s; later pieces and later vehicles with an id already used in the recording get
//!   fresh ids above the recording's largest `Vehicle_ID`. Exact duplicate rows are
//!   dropped; two different rows of one vehicle at one time are an error.
//! - `Time_Headway` = 9999.99, `Space_Headway`, `Preceding`, `Following` and the
//!   arterial-only columns (empty on freeways) are not used: neighbour ids are derived
//!   from lane and order along the lane ([`derive_neighbours`]), like for CitySim.
//! - **Recordings.** In location-name order, then period order; the `k`-th file of a source
//!   (0-based) gives ids `1000 k + 1`, `1000 k + 2`, …. `t = (Global_Time − t₀) / 1000`
//!   with `t₀` the recording's first `Global_Time` rounded down to 200 ms. A text file's
//!   label is its name without extension.
//! - Rows are 1-based data rows; for the header-less text files that is the line number.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use cautraj_core::{Direction, Recording, SourceError, Track, TrajectorySource, VehicleClass};

use crate::csvscan::{f64s, float, i64s, int, read_header, scan, string};
use crate::error::IngestError;
use crate::roadframe::{
    RawSample, Resample, carriageways_from_tracks, derive_neighbours, resample,
};
use crate::smooth::SavitzkyGolay;

/// Metres per foot.
pub const M_PER_FT: f64 = 0.3048;

/// Locations of the combined CSV that are urban arterials, not read unless selected.
pub const ARTERIAL_LOCATIONS: [&str; 2] = ["lankershim", "peachtree"];

/// Reader options with documented defaults.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NgsimOptions {
    /// Locations of the combined CSV to read (its `Location` values, case-insensitive).
    /// Default empty: every location except [`ARTERIAL_LOCATIONS`]. Not used for text
    /// files.
    pub locations: Vec<String>,
    /// Keep motorcycles (`v_Class` 1) as vehicles of the recording. Default false.
    pub motorcycles: bool,
    /// Lane_IDs that are driving lanes. Default 1..=6.
    pub driving_lanes: Vec<i32>,
    /// Savitzky–Golay half window in 10 Hz frames. Default 5 (1.1 s).
    pub sg_half_window: usize,
    /// Savitzky–Golay degree. Default 2.
    pub sg_degree: usize,
}

impl Default for NgsimOptions {
    fn default() -> Self {
        Self {
            locations: Vec::new(),
            motorcycles: false,
            driving_lanes: (1..=6).collect(),
            sg_half_window: 5,
            sg_degree: 2,
        }
    }
}

/// An NGSIM file (combined CSV or text file) or a folder of them as a
/// [`TrajectorySource`].
#[derive(Debug, Clone)]
pub struct NgsimSource {
    pub path: PathBuf,
    pub options: NgsimOptions,
}

impl NgsimSource {
    pub fn new(path: impl Into<PathBuf>) -> Self {
        Self {
            path: path.into(),
            options: NgsimOptions::default(),
        }
    }
    /// The files read: `path` itself, or the `.csv` / `.txt` files of the folder by name.
    pub fn files(&self) -> Result<Vec<PathBuf>, IngestError> {
        if !self.path.is_dir() {
            if !self.path.exists() {
                return Err(IngestError::file(&self.path, "file not found"));
            }
            return Ok(vec![self.path.clone()]);
        }
        let entries = std::fs::read_dir(&self.path).map_err(|source| IngestError::Io {
            file: self.path.clone(),
            source,
        })?;
        let mut files: Vec<PathBuf> = entries
            .flatten()
            .map(|e| e.path())
            .filter(|p| {
                let hidden = p
                    .file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with('.'));
                !hidden
                    && p.extension().is_some_and(|x| {
                        x.eq_ignore_ascii_case("csv") || x.eq_ignore_ascii_case("txt")
                    })
            })
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(IngestError::NoFiles {
                dir: self.path.clone(),
                dataset: "NGSIM",
                expected: "the combined CSV or trajectories-*.txt files",
            });
        }
        Ok(files)
    }
    /// Reads every file; the `k`-th file (0-based) gives recordings `1000 k + 1`, … (one per
    /// location).
    pub fn read_all(&self) -> Result<Vec<Recording>, IngestError> {
        let mut out = Vec::new();
        for (k, f) in self.files()?.iter().enumerate() {
            out.extend(read_ngsim(f, 1000 * k as u32 + 1, &self.options)?);
        }
        Ok(out)
    }
}

impl TrajectorySource for NgsimSource {
    fn name(&self) -> &str {
        "ngsim"
    }
    fn recordings(&self) -> Result<Vec<Recording>, SourceError> {
        self.read_all().map_err(SourceError::from)
    }
}

/// The columns the reader needs, whatever the file layout.
struct Columns {
    vehicle: Vec<i64>,
    frame: Vec<i64>,
    total_frames: Vec<i64>,
    time: Vec<i64>,
    x: Vec<f64>,
    y: Vec<f64>,
    length: Vec<f64>,
    width: Vec<f64>,
    class: Vec<i64>,
    lane: Vec<i64>,
    /// Location of each row, as an index into `locations` (sorted by name).
    location: Vec<u32>,
    locations: Vec<String>,
    /// Whether `location` comes from a `Location` column (combined CSV) or the file name.
    named_locations: bool,
    /// Column names for error messages: (vehicle, time, x, y, length, width, class, lane,
    /// frame, total frames).
    names: [&'static str; 10],
}

fn is_text_file(path: &Path) -> bool {
    path.extension()
        .is_some_and(|x| x.eq_ignore_ascii_case("txt"))
}

/// 18-column layout of the text files.
const TXT_COLUMNS: [&str; 18] = [
    "Vehicle_ID",
    "Frame_ID",
    "Total_Frames",
    "Global_Time",
    "Local_X",
    "Local_Y",
    "Global_X",
    "Global_Y",
    "v_Length",
    "v_Width",
    "v_Class",
    "v_Vel",
    "v_Acc",
    "Lane_ID",
    "Preceding",
    "Following",
    "Space_Hdwy",
    "Time_Hdwy",
];

fn read_txt(path: &Path) -> Result<Columns, IngestError> {
    let bytes = std::fs::read(path).map_err(|source| IngestError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    let text = std::str::from_utf8(&bytes).map_err(|e| {
        let line = bytes[..e.valid_up_to()]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1;
        IngestError::cell(path, line, "-", "not valid UTF-8")
    })?;
    let location = path
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("ngsim")
        .to_string();
    let mut c = Columns {
        vehicle: Vec::new(),
        frame: Vec::new(),
        total_frames: Vec::new(),
        time: Vec::new(),
        x: Vec::new(),
        y: Vec::new(),
        length: Vec::new(),
        width: Vec::new(),
        class: Vec::new(),
        lane: Vec::new(),
        location: Vec::new(),
        locations: vec![location],
        named_locations: false,
        names: [
            "Vehicle_ID",
            "Global_Time",
            "Local_X",
            "Local_Y",
            "v_Length",
            "v_Width",
            "v_Class",
            "Lane_ID",
            "Frame_ID",
            "Total_Frames",
        ],
    };
    for (i, line) in text.lines().enumerate() {
        let row = i + 1;
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split_ascii_whitespace().collect();
        if f.len() != TXT_COLUMNS.len() {
            let column = TXT_COLUMNS.get(f.len()).copied().unwrap_or("-");
            return Err(IngestError::cell(
                path,
                row,
                column,
                format!("expected {} fields, found {}", TXT_COLUMNS.len(), f.len()),
            ));
        }
        let int = |k: usize| -> Result<i64, IngestError> {
            // integers are sometimes written with a decimal point
            f[k].parse::<i64>()
                .ok()
                .or_else(|| {
                    f[k].parse::<f64>()
                        .ok()
                        .filter(|v| v.fract() == 0.0 && v.abs() < 9.0e15)
                        .map(|v| v as i64)
                })
                .ok_or_else(|| {
                    IngestError::cell(
                        path,
                        row,
                        TXT_COLUMNS[k],
                        format!("`{}` is not an integer", trunc(f[k])),
                    )
                })
        };
        let float = |k: usize| -> Result<f64, IngestError> {
            f[k].parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    IngestError::cell(
                        path,
                        row,
                        TXT_COLUMNS[k],
                        format!("`{}` is not a finite number", trunc(f[k])),
                    )
                })
        };
        c.vehicle.push(int(0)?);
        c.frame.push(int(1)?);
        c.total_frames.push(int(2)?);
        c.time.push(int(3)?);
        c.x.push(float(4)?);
        c.y.push(float(5)?);
        c.length.push(float(8)?);
        c.width.push(float(9)?);
        c.class.push(int(10)?);
        c.lane.push(int(13)?);
    }
    if c.vehicle.is_empty() {
        return Err(IngestError::file(path, "no data rows"));
    }
    c.location = vec![0; c.vehicle.len()];
    Ok(c)
}

fn trunc(s: &str) -> String {
    s.chars().take(40).collect()
}

fn read_csv(path: &Path) -> Result<Columns, IngestError> {
    let header = read_header(path)?;
    let has = |n: &str| header.iter().any(|h| h == n);
    let length = if has("v_Length") {
        "v_Length"
    } else {
        "v_length"
    };
    let width = if has("v_width") && !has("v_Width") {
        "v_width"
    } else {
        "v_Width"
    };
    let df = scan(
        path,
        &[
            int("Vehicle_ID"),
            int("Frame_ID"),
            int("Total_Frames"),
            int("Global_Time"),
            float("Local_X"),
            float("Local_Y"),
            float(length),
            float(width),
            int("v_Class"),
            int("Lane_ID"),
            string("Location"),
        ],
    )?;
    // intern the location names (the real file has millions of rows, four names)
    let (location, locations) = {
        let ca = df
            .column("Location")
            .and_then(|c| c.str().cloned())
            .map_err(|e| IngestError::file(path, e.to_string()))?;
        let mut names: Vec<String> = Vec::new();
        let mut raw: Vec<u32> = Vec::with_capacity(ca.len());
        let mut index: HashMap<String, u32> = HashMap::new();
        for v in ca.iter() {
            let v = v.unwrap_or("").trim();
            let k = match index.get(v) {
                Some(&k) => k,
                None => {
                    let k = names.len() as u32;
                    names.push(v.to_string());
                    index.insert(v.to_string(), k);
                    k
                }
            };
            raw.push(k);
        }
        // renumber by name order
        let mut order: Vec<u32> = (0..names.len() as u32).collect();
        order.sort_by(|&a, &b| names[a as usize].cmp(&names[b as usize]));
        let mut rank = vec![0u32; names.len()];
        for (r, &k) in order.iter().enumerate() {
            rank[k as usize] = r as u32;
        }
        let sorted: Vec<String> = order.iter().map(|&k| names[k as usize].clone()).collect();
        (
            raw.into_iter()
                .map(|k| rank[k as usize])
                .collect::<Vec<u32>>(),
            sorted,
        )
    };
    Ok(Columns {
        vehicle: i64s(&df, "Vehicle_ID"),
        frame: i64s(&df, "Frame_ID"),
        total_frames: i64s(&df, "Total_Frames"),
        time: i64s(&df, "Global_Time"),
        x: f64s(&df, "Local_X"),
        y: f64s(&df, "Local_Y"),
        length: f64s(&df, length),
        width: f64s(&df, width),
        class: i64s(&df, "v_Class"),
        lane: i64s(&df, "Lane_ID"),
        location,
        locations,
        named_locations: true,
        names: [
            "Vehicle_ID",
            "Global_Time",
            "Local_X",
            "Local_Y",
            length,
            width,
            "v_Class",
            "Lane_ID",
            "Frame_ID",
            "Total_Frames",
        ],
    })
}

/// Largest spread (ms) of the clock offset `Global_Time − 100 · Frame_ID` between
/// successive rows of one vehicle and between the vehicles of one period.
const CLOCK_TOLERANCE_MS: i64 = 1000;

/// Which locations of `c` to read (see the module docs).
fn selected_locations(
    path: &Path,
    c: &Columns,
    opt: &NgsimOptions,
) -> Result<Vec<bool>, IngestError> {
    if !c.named_locations {
        return Ok(vec![true; c.locations.len()]);
    }
    let listed = || {
        c.locations
            .iter()
            .map(|l| format!("`{l}`"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    if opt.locations.is_empty() {
        let keep: Vec<bool> = c
            .locations
            .iter()
            .map(|l| !ARTERIAL_LOCATIONS.iter().any(|a| a.eq_ignore_ascii_case(l)))
            .collect();
        if !keep.contains(&true) {
            return Err(IngestError::file(
                path,
                format!(
                    "no freeway location (the file has {}, which are arterials and read only when selected by name)",
                    listed()
                ),
            ));
        }
        return Ok(keep);
    }
    let wanted = |l: &str| {
        opt.locations
            .iter()
            .any(|w| w.trim().eq_ignore_ascii_case(l))
    };
    for w in &opt.locations {
        if !c.locations.iter().any(|l| l.eq_ignore_ascii_case(w.trim())) {
            return Err(IngestError::file(
                path,
                format!("location `{w}` not found (the file has {})", listed()),
            ));
        }
    }
    Ok(c.locations.iter().map(|l| wanted(l)).collect())
}

/// Checks the cells of row `r` (0-based) that the reader relies on.
fn check_row(path: &Path, c: &Columns, r: usize) -> Result<(), IngestError> {
    let row = r + 1;
    let names = c.names;
    if c.vehicle[r] <= 0 || c.vehicle[r] > (u32::MAX / 4) as i64 {
        return Err(IngestError::cell(
            path,
            row,
            names[0],
            format!("`{}` is not a valid id", c.vehicle[r]),
        ));
    }
    if c.time[r] < 0 || c.time[r] % 100 != 0 || c.time[r] > 1 << 52 {
        return Err(IngestError::cell(
            path,
            row,
            names[1],
            "not a time on the 100 ms grid",
        ));
    }
    if c.frame[r] < 0 || c.frame[r] > 1 << 40 {
        return Err(IngestError::cell(
            path,
            row,
            names[8],
            format!("`{}` is not a frame number", c.frame[r]),
        ));
    }
    if c.total_frames[r] < 1 || c.total_frames[r] > 1 << 40 {
        return Err(IngestError::cell(
            path,
            row,
            names[9],
            format!("`{}` is not a positive frame count", c.total_frames[r]),
        ));
    }
    if c.length[r].is_nan() || c.length[r] <= 0.0 {
        return Err(IngestError::cell(
            path,
            row,
            names[4],
            "vehicle length must be positive",
        ));
    }
    if c.width[r].is_nan() || c.width[r] <= 0.0 {
        return Err(IngestError::cell(
            path,
            row,
            names[5],
            "vehicle width must be positive",
        ));
    }
    if i32::try_from(c.lane[r]).is_err() {
        return Err(IngestError::cell(
            path,
            row,
            names[7],
            "lane id out of range",
        ));
    }
    Ok(())
}

/// The rows of one vehicle: a range of the sorted row order.
struct Vehicle {
    location: u32,
    id: i64,
    rows: std::ops::Range<usize>,
    /// Smallest clock offset and first `Global_Time` of its rows.
    offset: i64,
    first_time: i64,
}

/// Reads one NGSIM file (`.txt`: 18-column text file; otherwise the combined CSV) into
/// one recording per location and period, with ids `first_id`, `first_id + 1`, … (see
/// the module docs).
pub fn read_ngsim(
    path: &Path,
    first_id: u32,
    opt: &NgsimOptions,
) -> Result<Vec<Recording>, IngestError> {
    let c = if is_text_file(path) {
        read_txt(path)?
    } else {
        read_csv(path)?
    };
    let keep_location = selected_locations(path, &c, opt)?;
    let n = c.vehicle.len();
    let mut order: Vec<u32> = Vec::with_capacity(n);
    for r in 0..n {
        if keep_location[c.location[r] as usize] {
            check_row(path, &c, r)?;
            if opt.motorcycles || c.class[r] != 1 {
                order.push(r as u32);
            }
        }
    }
    let offset = |r: usize| c.time[r] - 100 * c.frame[r];
    order.sort_unstable_by_key(|&r| {
        let r = r as usize;
        (
            c.location[r],
            c.vehicle[r],
            c.total_frames[r],
            offset(r),
            c.time[r],
            r,
        )
    });
    // vehicles: one (location, Vehicle_ID, Total_Frames) and a chain of clock offsets
    let mut vehicles: Vec<Vehicle> = Vec::new();
    let mut g = 0;
    while g < order.len() {
        let first = order[g] as usize;
        let key = (c.location[first], c.vehicle[first], c.total_frames[first]);
        let mut h = g + 1;
        while h < order.len() {
            let (p, r) = (order[h - 1] as usize, order[h] as usize);
            if (c.location[r], c.vehicle[r], c.total_frames[r]) != key
                || offset(r) - offset(p) > CLOCK_TOLERANCE_MS
            {
                break;
            }
            h += 1;
        }
        // time order within the vehicle (offsets may drift a little)
        order[g..h].sort_unstable_by_key(|&r| (c.time[r as usize], r));
        vehicles.push(Vehicle {
            location: key.0,
            id: key.1,
            rows: g..h,
            offset: offset(first),
            first_time: c.time[order[g] as usize],
        });
        g = h;
    }
    // periods: per location, vehicles whose clock offsets chain within the tolerance
    let mut by_offset: Vec<usize> = (0..vehicles.len()).collect();
    by_offset.sort_by_key(|&v| (vehicles[v].location, vehicles[v].offset, v));
    let mut periods: Vec<Vec<usize>> = Vec::new();
    for (k, &v) in by_offset.iter().enumerate() {
        let new_period = k == 0 || {
            let p = &vehicles[by_offset[k - 1]];
            p.location != vehicles[v].location || vehicles[v].offset - p.offset > CLOCK_TOLERANCE_MS
        };
        if new_period {
            periods.push(Vec::new());
        }
        periods.last_mut().expect("pushed above").push(v);
    }
    // recordings in location-name order (the readers sort the names), then time order
    let start_of = |p: &Vec<usize>| p.iter().map(|&v| vehicles[v].first_time).min();
    periods.sort_by_key(|p| (vehicles[p[0]].location, start_of(p)));
    let rs = Resample {
        native_hz: 10.0,
        step: 2,
        filter: SavitzkyGolay {
            half_window: opt.sg_half_window,
            degree: opt.sg_degree,
        },
        max_gap: 10,
    };
    let mut out = Vec::with_capacity(periods.len());
    for (k, period) in periods.iter().enumerate() {
        let loc = vehicles[period[0]].location;
        let count = periods
            .iter()
            .filter(|p| vehicles[p[0]].location == loc)
            .count();
        let rank = periods[..k]
            .iter()
            .filter(|p| vehicles[p[0]].location == loc)
            .count();
        let name = &c.locations[loc as usize];
        let label = if count > 1 {
            format!("{name}#{}", rank + 1)
        } else {
            name.clone()
        };
        let mut members = period.clone();
        members.sort_by_key(|&v| (vehicles[v].id, vehicles[v].first_time, v));
        let t0 = start_of(period).unwrap_or(0).div_euclid(200) * 200;
        let max_id = members.iter().map(|&v| vehicles[v].id).max().unwrap_or(0) as u32;
        let mut next = max_id;
        let mut used = std::collections::HashSet::new();
        let mut tracks: Vec<Track> = Vec::new();
        let mut rows_read = 0;
        for &v in &members {
            let veh = &vehicles[v];
            let rows = &order[veh.rows.clone()];
            rows_read += rows.len();
            let mut raw: Vec<RawSample> = Vec::with_capacity(rows.len());
            let mut lens = Vec::with_capacity(rows.len());
            let mut wids = Vec::with_capacity(rows.len());
            let mut class = VehicleClass::Other;
            let mut prev: Option<usize> = None;
            for &r in rows {
                let r = r as usize;
                if let Some(p) = prev
                    && c.time[p] == c.time[r]
                {
                    if c.x[p] == c.x[r] && c.y[p] == c.y[r] && c.lane[p] == c.lane[r] {
                        continue; // exact duplicate
                    }
                    return Err(IngestError::cell(
                        path,
                        p.max(r) + 1,
                        c.names[1],
                        format!(
                            "two different rows for Vehicle_ID {} at Global_Time {} (rows {} and {})",
                            veh.id,
                            c.time[r],
                            p.min(r) + 1,
                            p.max(r) + 1
                        ),
                    ));
                }
                prev = Some(r);
                let len = c.length[r] * M_PER_FT;
                lens.push(len);
                wids.push(c.width[r] * M_PER_FT);
                class = match c.class[r] {
                    1 => VehicleClass::Motorcycle,
                    2 => VehicleClass::Car,
                    3 => VehicleClass::Truck,
                    _ => VehicleClass::Other,
                };
                raw.push(RawSample {
                    frame: (c.time[r] - t0) / 100,
                    s: c.y[r] * M_PER_FT - 0.5 * len,
                    d: -c.x[r] * M_PER_FT,
                    lane: c.lane[r] as i32,
                });
            }
            let med = |v: &mut Vec<f64>| {
                v.sort_by(f64::total_cmp);
                v[v.len() / 2]
            };
            let (length, width) = (med(&mut lens), med(&mut wids));
            for states in resample(&raw, &rs, length, width) {
                let id = if used.insert(veh.id as u32) {
                    veh.id as u32
                } else {
                    next += 1;
                    next
                };
                tracks.push(Track {
                    id,
                    class,
                    direction: Direction::Lower,
                    length,
                    width,
                    states,
                    neighbours: None,
                });
            }
        }
        tracks.sort_by_key(|t| t.id);
        let driving = |_: Direction, l: i32| opt.driving_lanes.contains(&l);
        let carriageways = carriageways_from_tracks(&tracks, &driving, 3.7);
        let mut rec = Recording {
            id: first_id + k as u32,
            source: "ngsim".into(),
            frame_rate: 10.0,
            speed_limit: None,
            carriageways,
            tracks,
            rows_read,
            label,
        };
        derive_neighbours(&mut rec);
        out.push(rec);
    }
    Ok(out)
}
