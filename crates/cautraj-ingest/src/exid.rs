//! The exiD reader (docs/FORMATS.md section 1.2, levelX format): `XX_recordingMeta.csv`,
//! `XX_tracksMeta.csv`, `XX_tracks.csv` → a [`Recording`] in the road frame at 5 Hz.
//!
//! - **Ids.** levelX `trackId`s start at 0, which means "none" in neighbour ids here, so
//!   track id = `trackId + 1`; neighbour ids likewise, the `−1` sentinel becoming 0. The
//!   `leftAlongsideId` / `rightAlongsideId` cells are `;`-separated lists: the first element
//!   is the alongside vehicle.
//! - **Road frame.** Positions are centroids in a metric plane with **y up**. Carriageways
//!   are found as for CitySim ([`carriageway_axes`]), with vehicles grouped by heading
//!   (30° bins) instead of lanes; a track belongs to the carriageway its mean heading points
//!   along. `s`, `d` are projections of the centroid on the carriageway axis and its left
//!   normal; `vs, vd, a_s, a_d` are the projections of the published x/y velocity and
//!   acceleration (no differentiation needed). Straight sections are assumed.
//! - **Lanes.** The lanelet map is not part of the files. Each sample's lane centre is
//!   `d − σ · latLaneCenterOffset`; the sign `σ = ±1` is taken from the data (the one that
//!   keeps lane centres constant along tracks between lane changes: smallest sum of squared
//!   successive differences). Lane centres of one carriageway are clustered (a gap of more
//!   than half the median `laneWidth` starts a new lane); a lane's boundaries are its median
//!   centre ± half its median `laneWidth`. Lane ids are ordinals from the right: 1, 2, … on
//!   `Direction::Lower`, 11, 12, … on `Upper`. **Lane changes from `laneChange`:** a track's
//!   lane is the cluster of its first sample and is updated only on samples flagged
//!   `laneChange = 1`, so `laneletId` changes along the road (new lanelet, same lane) never
//!   count as lane changes.
//! - `frameRate` (25 Hz) must be a multiple of 5; every `frameRate / 5`-th frame is kept.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use cautraj_core::{
    Carriageway, Direction, Lane, Neighbours, Recording, SAMPLE_DT, SAMPLE_RATE_HZ, SourceError,
    Track, TrajectorySource, VehicleClass, VehicleState,
};
use rayon::prelude::*;

use crate::csvscan::{f64s, float, i64s, int, scan, string, strs};
use crate::error::IngestError;
use crate::roadframe::{Axis, LanePoints, carriageway_axes};

/// The three files of one exiD recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExidFiles {
    pub id: u32,
    pub recording_meta: PathBuf,
    pub tracks_meta: PathBuf,
    pub tracks: PathBuf,
}

impl ExidFiles {
    pub fn in_dir(dir: &Path, id: u32) -> Self {
        let p = |suffix: &str| dir.join(format!("{id:02}_{suffix}.csv"));
        Self {
            id,
            recording_meta: p("recordingMeta"),
            tracks_meta: p("tracksMeta"),
            tracks: p("tracks"),
        }
    }
}

/// Recordings of an exiD folder (or of its `data/` subfolder), sorted by id. A recording with
/// only some of its three files is an error naming the missing ones.
pub fn discover_exid(dir: &Path) -> Result<Vec<ExidFiles>, IngestError> {
    let sub = dir.join("data");
    let dir = if sub.is_dir() { sub } else { dir.to_path_buf() };
    let files: Vec<ExidFiles> = crate::dataset::numbered_recordings(&dir, None)?
        .into_iter()
        .map(|id| ExidFiles::in_dir(&dir, id))
        .collect();
    if files.is_empty() {
        return Err(IngestError::NoFiles {
            dir,
            dataset: "exiD",
            expected: "XX_recordingMeta.csv, XX_tracksMeta.csv, XX_tracks.csv",
        });
    }
    Ok(files)
}

/// An exiD folder as a [`TrajectorySource`].
#[derive(Debug, Clone)]
pub struct ExidSource {
    pub dir: PathBuf,
}

impl TrajectorySource for ExidSource {
    fn name(&self) -> &str {
        "exid"
    }
    fn recordings(&self) -> Result<Vec<Recording>, SourceError> {
        discover_exid(&self.dir)?
            .par_iter()
            .map(read_exid)
            .collect::<Result<Vec<_>, _>>()
            .map_err(SourceError::from)
    }
}

fn class_of(s: &str) -> VehicleClass {
    match s.trim().to_ascii_lowercase().as_str() {
        "car" | "van" => VehicleClass::Car,
        "truck" | "bus" | "truck_bus" | "trailer" => VehicleClass::Truck,
        "motorcycle" => VehicleClass::Motorcycle,
        _ => VehicleClass::Other,
    }
}

/// levelX id (−1 = none) → our id (0 = none).
fn nb_id(v: i64, path: &Path, row: usize, column: &str) -> Result<u32, IngestError> {
    match v {
        -1 => Ok(0),
        v if v >= 0 && v < (u32::MAX / 2) as i64 => Ok(v as u32 + 1),
        v => Err(IngestError::cell(
            path,
            row,
            column,
            format!("`{v}` is not a track id or −1"),
        )),
    }
}

/// First element of a `;`-separated id list (empty = none); every element must be an id.
fn first_of_list(s: &str, path: &Path, row: usize, column: &str) -> Result<u32, IngestError> {
    let bad = || {
        IngestError::cell(
            path,
            row,
            column,
            format!(
                "`{}` is not a `;`-separated list of ids",
                s.chars().take(40).collect::<String>()
            ),
        )
    };
    let mut first = None;
    for item in s.split(';').map(str::trim) {
        if item.is_empty() {
            if s.trim().is_empty() {
                break;
            }
            return Err(bad());
        }
        let v = item
            .parse::<i64>()
            .ok()
            .or_else(|| {
                item.parse::<f64>()
                    .ok()
                    .filter(|v| v.fract() == 0.0 && v.abs() < 1e12)
                    .map(|v| v as i64)
            })
            .ok_or_else(bad)?;
        let id = nb_id(v, path, row, column)?;
        first.get_or_insert(id);
    }
    Ok(first.unwrap_or(0))
}

const NB_INT: [&str; 6] = [
    "leadId",
    "rearId",
    "leftLeadId",
    "leftRearId",
    "rightLeadId",
    "rightRearId",
];

/// Reads one exiD recording (see the module documentation).
pub fn read_exid(files: &ExidFiles) -> Result<Recording, IngestError> {
    // recording meta
    let p = &files.recording_meta;
    let df = scan(
        p,
        &[int("recordingId"), float("frameRate"), float("speedLimit")],
    )?;
    if df.height() != 1 {
        return Err(IngestError::file(
            p,
            format!("expected exactly one data row, found {}", df.height()),
        ));
    }
    let rec_id = u32::try_from(i64s(&df, "recordingId")[0])
        .map_err(|_| IngestError::cell(p, 1, "recordingId", "not a valid id"))?;
    let frame_rate = f64s(&df, "frameRate")[0];
    let step = frame_rate / SAMPLE_RATE_HZ;
    if frame_rate.is_nan()
        || frame_rate <= 0.0
        || (step - step.round()).abs() > 1e-9
        || step.round() < 1.0
    {
        return Err(IngestError::cell(
            p,
            1,
            "frameRate",
            format!("{frame_rate} Hz is not a positive multiple of {SAMPLE_RATE_HZ} Hz"),
        ));
    }
    let step = step.round() as i64;
    let limit = f64s(&df, "speedLimit")[0];
    // tracks meta
    let p = &files.tracks_meta;
    let df = scan(
        p,
        &[
            int("trackId"),
            float("width"),
            float("length"),
            string("class"),
        ],
    )?;
    let mut meta: HashMap<i64, (f64, f64, VehicleClass)> = HashMap::new();
    {
        let (ids, w, l, c) = (
            i64s(&df, "trackId"),
            f64s(&df, "width"),
            f64s(&df, "length"),
            strs(&df, "class"),
        );
        for i in 0..ids.len() {
            let row = i + 1;
            if ids[i] < 0 || ids[i] >= (u32::MAX / 2) as i64 {
                return Err(IngestError::cell(p, row, "trackId", "not a valid id"));
            }
            if w[i].is_nan() || w[i] <= 0.0 {
                return Err(IngestError::cell(
                    p,
                    row,
                    "width",
                    "vehicle width must be positive",
                ));
            }
            if l[i].is_nan() || l[i] <= 0.0 {
                return Err(IngestError::cell(
                    p,
                    row,
                    "length",
                    "vehicle length must be positive",
                ));
            }
            if meta.insert(ids[i], (l[i], w[i], class_of(&c[i]))).is_some() {
                return Err(IngestError::cell(
                    p,
                    row,
                    "trackId",
                    format!("duplicate trackId {}", ids[i]),
                ));
            }
        }
    }
    // tracks
    let path = files.tracks.as_path();
    let mut specs = vec![
        int("trackId"),
        int("frame"),
        float("xCenter"),
        float("yCenter"),
        float("heading"),
        float("xVelocity"),
        float("yVelocity"),
        float("xAcceleration"),
        float("yAcceleration"),
        float("latLaneCenterOffset"),
        float("laneWidth"),
        int("laneChange"),
        string("leftAlongsideId"),
        string("rightAlongsideId"),
    ];
    specs.extend(NB_INT.iter().map(|c| int(c)));
    let df = scan(path, &specs)?;
    let n = df.height();
    let tid = i64s(&df, "trackId");
    let frame = i64s(&df, "frame");
    let (x, y, hd) = (
        f64s(&df, "xCenter"),
        f64s(&df, "yCenter"),
        f64s(&df, "heading"),
    );
    let (vx, vy) = (f64s(&df, "xVelocity"), f64s(&df, "yVelocity"));
    let (ax, ay) = (f64s(&df, "xAcceleration"), f64s(&df, "yAcceleration"));
    let off = f64s(&df, "latLaneCenterOffset");
    let lw = f64s(&df, "laneWidth");
    let lc = i64s(&df, "laneChange");
    let la = strs(&df, "leftAlongsideId");
    let ra = strs(&df, "rightAlongsideId");
    let nbi: Vec<Vec<i64>> = NB_INT.iter().map(|c| i64s(&df, c)).collect();
    drop(df);
    for r in 0..n {
        let row = r + 1;
        if !meta.contains_key(&tid[r]) {
            return Err(IngestError::cell(
                path,
                row,
                "trackId",
                format!(
                    "trackId {} is not listed in {}",
                    tid[r],
                    files.tracks_meta.display()
                ),
            ));
        }
        if !(0..=1).contains(&lc[r]) {
            return Err(IngestError::cell(path, row, "laneChange", "must be 0 or 1"));
        }
        if frame[r].unsigned_abs() > 1 << 40 {
            return Err(IngestError::cell(path, row, "frame", "frame out of range"));
        }
        // every row's ids are checked, not only those kept at 5 Hz
        for (j, c) in NB_INT.iter().enumerate() {
            nb_id(nbi[j][r], path, row, c)?;
        }
        first_of_list(&la[r], path, row, "leftAlongsideId")?;
        first_of_list(&ra[r], path, row, "rightAlongsideId")?;
    }
    let mut order: Vec<u32> = (0..n as u32).collect();
    order.sort_by_key(|&r| (tid[r as usize], frame[r as usize]));
    let mut groups: Vec<std::ops::Range<usize>> = Vec::new();
    let mut start = 0;
    while start < n {
        let mut end = start + 1;
        while end < n && tid[order[end] as usize] == tid[order[start] as usize] {
            let (a, b) = (order[end - 1] as usize, order[end] as usize);
            if frame[a] == frame[b] {
                return Err(IngestError::cell(
                    path,
                    a.max(b) + 1,
                    "frame",
                    format!("duplicate (trackId {}, frame {})", tid[b], frame[b]),
                ));
            }
            end += 1;
        }
        groups.push(start..end);
        start = end;
    }
    // carriageway axes from heading bins
    let mut bins: HashMap<i32, LanePoints> = HashMap::new();
    for r in 0..n {
        let h = hd[r].to_radians();
        let bin = ((hd[r] / 30.0).round() as i64).rem_euclid(12) as i32;
        bins.entry(bin)
            .or_default()
            .push(x[r], y[r], (h.cos(), h.sin()));
    }
    let axes = carriageway_axes(&bins, false);
    if axes.is_empty() {
        return Err(IngestError::file(
            path,
            "no moving vehicle (cannot find the road axis)",
        ));
    }
    // per track: carriageway and native-rate (s, d, lane centre) samples
    let cw_of: Vec<usize> = groups
        .iter()
        .map(|g| {
            let (mut hx, mut hy) = (0.0, 0.0);
            for &r in &order[g.clone()] {
                let h = hd[r as usize].to_radians();
                hx += h.cos();
                hy += h.sin();
            }
            (0..axes.len())
                .max_by(|&a, &b| {
                    let da = axes[a].1.u.0 * hx + axes[a].1.u.1 * hy;
                    let db = axes[b].1.u.0 * hx + axes[b].1.u.1 * hy;
                    da.total_cmp(&db)
                })
                .unwrap_or(0)
        })
        .collect();
    let d_of = |r: usize, k: usize| axes[k].1.d(x[r], y[r]);
    // sign of latLaneCenterOffset from the data
    let mut cost = [0.0f64; 2];
    for (g, &k) in groups.iter().zip(&cw_of) {
        let rows = &order[g.clone()];
        for w in rows.windows(2) {
            let (a, b) = (w[0] as usize, w[1] as usize);
            if lc[b] == 1 {
                continue;
            }
            for (j, sg) in [1.0, -1.0].into_iter().enumerate() {
                let ca = d_of(a, k) - sg * off[a];
                let cb = d_of(b, k) - sg * off[b];
                cost[j] += (cb - ca).powi(2);
            }
        }
    }
    let sigma = if cost[0] <= cost[1] { 1.0 } else { -1.0 };
    // lane-centre clusters per carriageway
    let mut lanes_of: Vec<Vec<(f64, f64)>> = vec![Vec::new(); axes.len()]; // (centre, width)
    for (g, &k) in groups.iter().zip(&cw_of) {
        for &r in &order[g.clone()] {
            let r = r as usize;
            if lw[r] > 0.0 {
                lanes_of[k].push((d_of(r, k) - sigma * off[r], lw[r]));
            }
        }
    }
    let mut carriageways = Vec::new();
    // per carriageway: lanes sorted by d (id, centre, width)
    let mut lane_tables: Vec<Vec<Lane>> = Vec::new();
    for (k, v) in lanes_of.iter_mut().enumerate() {
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut widths: Vec<f64> = v.iter().map(|p| p.1).collect();
        widths.sort_by(f64::total_cmp);
        let wmed = widths.get(widths.len() / 2).copied().unwrap_or(3.5);
        let min_size = (v.len() / 500).max(10);
        let mut lanes = Vec::new();
        let mut i = 0;
        while i < v.len() {
            let mut j = i + 1;
            while j < v.len() && v[j].0 - v[j - 1].0 <= 0.5 * wmed {
                j += 1;
            }
            if j - i >= min_size {
                let c = v[i + (j - i) / 2].0;
                let mut w: Vec<f64> = v[i..j].iter().map(|p| p.1).collect();
                w.sort_by(f64::total_cmp);
                let w = w[w.len() / 2];
                lanes.push((c, w));
            }
            i = j;
        }
        let base = if axes[k].0 == Direction::Lower { 1 } else { 11 };
        let table: Vec<Lane> = lanes
            .iter()
            .enumerate()
            .map(|(j, &(c, w))| Lane {
                id: base + j as i32,
                d_right: c - 0.5 * w,
                d_left: c + 0.5 * w,
            })
            .collect();
        carriageways.push(Carriageway {
            direction: axes[k].0,
            lanes: table.clone(),
        });
        lane_tables.push(table);
    }
    let lane_at = |k: usize, centre: f64| -> i32 {
        lane_tables[k]
            .iter()
            .find(|l| centre >= l.d_right && centre < l.d_left)
            .map_or(-1, |l| l.id)
    };
    let mut tracks = Vec::with_capacity(groups.len());
    for (g, &k) in groups.iter().zip(&cw_of) {
        let rows = &order[g.clone()];
        let id0 = tid[rows[0] as usize];
        let (length, width, class) = meta[&id0];
        let axis: Axis = axes[k].1;
        let mut lane = -1;
        let mut states = Vec::new();
        let mut nbs = Vec::new();
        for (i, &r) in rows.iter().enumerate() {
            let r = r as usize;
            if i == 0 || lc[r] == 1 {
                lane = if lw[r] > 0.0 {
                    lane_at(k, d_of(r, k) - sigma * off[r])
                } else {
                    -1
                };
            }
            if frame[r].rem_euclid(step) != 0 {
                continue;
            }
            let row = r + 1;
            states.push(VehicleState {
                t: (frame[r] / step) as f64 * SAMPLE_DT,
                s: axis.s(x[r], y[r]),
                d: axis.d(x[r], y[r]),
                vs: axis.s(vx[r], vy[r]),
                vd: axis.d(vx[r], vy[r]),
                a_s: axis.s(ax[r], ay[r]),
                a_d: axis.d(ax[r], ay[r]),
                length,
                width,
                lane,
            });
            let g = |j: usize| nb_id(nbi[j][r], path, row, NB_INT[j]);
            nbs.push(Neighbours {
                preceding: g(0)?,
                following: g(1)?,
                left_preceding: g(2)?,
                left_alongside: first_of_list(&la[r], path, row, "leftAlongsideId")?,
                left_following: g(3)?,
                right_preceding: g(4)?,
                right_alongside: first_of_list(&ra[r], path, row, "rightAlongsideId")?,
                right_following: g(5)?,
            });
        }
        if states.is_empty() {
            continue;
        }
        tracks.push(Track {
            id: id0 as u32 + 1,
            class,
            direction: axes[k].0,
            length,
            width,
            states,
            neighbours: Some(nbs),
        });
    }
    tracks.sort_by_key(|t| t.id);
    carriageways.sort_by_key(|c| match c.direction {
        Direction::Upper => 0,
        Direction::Lower => 1,
    });
    Ok(Recording {
        id: rec_id,
        source: "exid".into(),
        frame_rate,
        speed_limit: (limit > 0.0).then_some(limit),
        carriageways,
        tracks,
        rows_read: n,
        label: format!("{:02}", files.id),
    })
}
