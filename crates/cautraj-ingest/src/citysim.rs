//! The CitySim reader: one 48-column CSV per video (docs/FORMATS.md section 1.3) → a
//! [`Recording`] in the road frame at 5 Hz.
//!
//! What the format lacks and how it is made up (docs/DESIGN.md sections 3–4):
//! - **Road frame.** Positions are the `…ft` columns (feet, image orientation, y down),
//!   converted to metres. The road axis need not be the image x axis: each lane's principal
//!   direction is estimated from its points ([`LanePoints::direction`]), lanes with agreeing
//!   directions form a carriageway whose axis is their weighted mean
//!   ([`carriageway_axes`]); `s` / `d` are the projections on that axis and on the driver's
//!   left normal. The carriageway heading more towards +x is `Direction::Lower` (highD's
//!   direction 2), the other `Upper`. A vehicle belongs to the carriageway of most of its
//!   lane-labelled samples (by its motion direction if it has none). Straight sections are
//!   assumed: a curved site would need each lane's centre line.
//! - **Lane boundaries** from the laneId labels
//!   ([`lane_bounds`](crate::roadframe::lane_bounds)); `laneId = −1` (no lane polygon) is
//!   not a driving lane.
//! - **Speeds and accelerations**: not published (the `speed` column, mph, is not needed):
//!   Savitzky–Golay first and second derivatives of `s` and `d` at 30 fps (default window
//!   15 frames = 0.5 s, degree 2; [`CitysimOptions`]), then every 6th frame (30 → 5 Hz,
//!   `t = frameNum / 30`).
//! - **Vehicle size** from the rotated bounding box: the mean of each pair of opposite
//!   sides, the pair more parallel to tail → head being the length; the track's median.
//!   The road-frame box extents are this length and width.
//! - **Class**: not published; longer than 7 m is a truck, otherwise a car.
//! - **Neighbour ids**: not published; derived from lane and order along `s`
//!   ([`derive_neighbours`]).
//! - **Integers** (`frameNum`, `carId`, `laneId`) may be written as `2.0`; a fraction is an
//!   error.
//! - **Ids**: `carId` is kept, shifted by +1 for the whole file if a `carId` 0 occurs (0
//!   means "none" in neighbour ids). Gaps of up to 1 s are interpolated; a longer gap splits
//!   the track and later pieces get fresh ids above the largest id.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use cautraj_core::{Direction, Recording, SourceError, Track, TrajectorySource, VehicleClass};
use rayon::prelude::*;

use crate::csvscan::{f64s, float, scan};
use crate::error::IngestError;
use crate::roadframe::{
    Axis, LanePoints, RawSample, Resample, carriageway_axes, carriageways_from_tracks,
    derive_neighbours, resample,
};
use crate::smooth::SavitzkyGolay;

/// CitySim frame rate (fps).
pub const CITYSIM_FPS: f64 = 30.0;
/// Metres per foot.
pub const M_PER_FT: f64 = 0.3048;
/// Lane width assumed for a carriageway with a single lane (m).
pub const DEFAULT_LANE_WIDTH: f64 = 3.7;
/// Vehicles longer than this are trucks (CitySim publishes no class), m.
pub const TRUCK_LENGTH: f64 = 7.0;

/// Reader options with documented defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CitysimOptions {
    /// Savitzky–Golay half window in frames (window `2m + 1`). Default 7 (0.5 s at 30 fps).
    pub sg_half_window: usize,
    /// Savitzky–Golay polynomial degree. Default 2.
    pub sg_degree: usize,
    /// Longest gap (missing frames) filled by interpolation. Default 30 (1 s).
    pub max_gap_frames: i64,
}

impl Default for CitysimOptions {
    fn default() -> Self {
        Self {
            sg_half_window: 7,
            sg_degree: 2,
            max_gap_frames: 30,
        }
    }
}

/// The CitySim CSV files of a folder (or of its `Trajectories/` subfolder), sorted by name.
pub fn discover_citysim(dir: &Path) -> Result<Vec<PathBuf>, IngestError> {
    let sub = dir.join("Trajectories");
    let dir = if sub.is_dir() { sub } else { dir.to_path_buf() };
    let entries = std::fs::read_dir(&dir).map_err(|source| IngestError::Io {
        file: dir.clone(),
        source,
    })?;
    let mut files: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.extension().is_some_and(|x| x.eq_ignore_ascii_case("csv"))
                && !p
                    .file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with('.'))
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(IngestError::NoFiles {
            dir,
            dataset: "CitySim",
            expected: "one CSV per video, e.g. FreewayC-01.csv",
        });
    }
    Ok(files)
}

/// A folder of CitySim CSV files as a [`TrajectorySource`]; recording ids are 1, 2, … in
/// file-name order.
#[derive(Debug, Clone)]
pub struct CitysimSource {
    pub dir: PathBuf,
    pub options: CitysimOptions,
}

impl CitysimSource {
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self {
            dir: dir.into(),
            options: CitysimOptions::default(),
        }
    }
    /// `(recording id, file)` pairs this source reads.
    pub fn files(&self) -> Result<Vec<(u32, PathBuf)>, IngestError> {
        Ok(discover_citysim(&self.dir)?
            .into_iter()
            .enumerate()
            .map(|(k, p)| (k as u32 + 1, p))
            .collect())
    }
}

impl TrajectorySource for CitysimSource {
    fn name(&self) -> &str {
        "citysim"
    }
    fn recordings(&self) -> Result<Vec<Recording>, SourceError> {
        let files = self.files()?;
        files
            .par_iter()
            .map(|(id, p)| read_citysim(p, *id, &self.options))
            .collect::<Result<Vec<_>, _>>()
            .map_err(SourceError::from)
    }
}

const POINTS: [(&str, &str); 7] = [
    ("carCenterXft", "carCenterYft"),
    ("headXft", "headYft"),
    ("tailXft", "tailYft"),
    ("boundingBox1Xft", "boundingBox1Yft"),
    ("boundingBox2Xft", "boundingBox2Yft"),
    ("boundingBox3Xft", "boundingBox3Yft"),
    ("boundingBox4Xft", "boundingBox4Yft"),
];

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Length and width of a rotated box from its corners (mean of opposite sides; the pair
/// more parallel to `axis` is the length).
fn box_size(c: [(f64, f64); 4], axis: (f64, f64)) -> (f64, f64) {
    let side = |a: (f64, f64), b: (f64, f64)| (b.0 - a.0, b.1 - a.1);
    let s12 = side(c[0], c[1]);
    let s23 = side(c[1], c[2]);
    let s34 = side(c[2], c[3]);
    let s41 = side(c[3], c[0]);
    let len = |v: (f64, f64)| v.0.hypot(v.1);
    let a = 0.5 * (len(s12) + len(s34));
    let b = 0.5 * (len(s23) + len(s41));
    let al = len(axis);
    let par = |v: (f64, f64)| {
        let l = len(v) * al;
        if l > 0.0 {
            ((v.0 * axis.0 + v.1 * axis.1) / l).abs()
        } else {
            0.0
        }
    };
    let a_is_length = if al > 0.0 {
        par(s12) + par(s34) >= par(s23) + par(s41)
    } else {
        a >= b
    };
    if a_is_length { (a, b) } else { (b, a) }
}

/// Reads one CitySim CSV as recording `id` (see the module documentation).
pub fn read_citysim(path: &Path, id: u32, opt: &CitysimOptions) -> Result<Recording, IngestError> {
    // the integer columns are scanned as numbers: files written by pandas may carry `2.0`
    let mut specs = vec![float("frameNum"), float("carId"), float("laneId")];
    for (x, y) in POINTS {
        specs.push(float(x));
        specs.push(float(y));
    }
    let df = scan(path, &specs)?;
    let n = df.height();
    let integers = |name: &str| -> Result<Vec<i64>, IngestError> {
        f64s(&df, name)
            .into_iter()
            .enumerate()
            .map(|(i, v)| {
                if v.fract() == 0.0 && v.abs() < 9.0e15 {
                    Ok(v as i64)
                } else {
                    Err(IngestError::cell(
                        path,
                        i + 1,
                        name,
                        format!("`{v}` is not an integer"),
                    ))
                }
            })
            .collect()
    };
    let frame = integers("frameNum")?;
    let car = integers("carId")?;
    let lane = integers("laneId")?;
    let pts: Vec<(Vec<f64>, Vec<f64>)> = POINTS
        .iter()
        .map(|(x, y)| (f64s(&df, x), f64s(&df, y)))
        .collect();
    drop(df);
    let shift = i64::from(car.contains(&0));
    for r in 0..n {
        if car[r] < 0 || car[r] + shift > u32::MAX as i64 / 2 {
            return Err(IngestError::cell(
                path,
                r + 1,
                "carId",
                format!("`{}` is not a valid id", car[r]),
            ));
        }
        if i32::try_from(lane[r]).is_err() {
            return Err(IngestError::cell(
                path,
                r + 1,
                "laneId",
                "lane id out of range",
            ));
        }
        if frame[r].unsigned_abs() > 1 << 40 {
            return Err(IngestError::cell(
                path,
                r + 1,
                "frameNum",
                "frame out of range",
            ));
        }
    }
    // rows grouped by car, ascending frame (stable: file order breaks no ties)
    let mut order: Vec<u32> = (0..n as u32).collect();
    order.sort_by_key(|&r| (car[r as usize], frame[r as usize]));
    let m = |v: f64| v * M_PER_FT;
    let (cx, cy) = (&pts[0].0, &pts[0].1);
    let mut groups: Vec<(u32, std::ops::Range<usize>)> = Vec::new();
    let mut start = 0;
    while start < n {
        let c = car[order[start] as usize];
        let mut end = start + 1;
        while end < n && car[order[end] as usize] == c {
            let (a, b) = (order[end - 1] as usize, order[end] as usize);
            if frame[a] == frame[b] {
                return Err(IngestError::cell(
                    path,
                    a.max(b) + 1,
                    "frameNum",
                    format!("duplicate (carId {c}, frameNum {})", frame[b]),
                ));
            }
            end += 1;
        }
        groups.push(((c + shift) as u32, start..end));
        start = end;
    }
    // per-lane points and per-track motion for the road axes (metres, y down)
    let mut lanes: HashMap<i32, LanePoints> = HashMap::new();
    let mut motion: Vec<(f64, f64)> = Vec::with_capacity(groups.len());
    for (_, range) in &groups {
        let rows = &order[range.clone()];
        let (a, b) = (rows[0] as usize, rows[rows.len() - 1] as usize);
        let mv = (m(cx[b] - cx[a]), m(cy[b] - cy[a]));
        motion.push(mv);
        for &r in rows {
            let r = r as usize;
            if lane[r] < 0 {
                continue;
            }
            let dir = (pts[1].0[r] - pts[2].0[r], pts[1].1[r] - pts[2].1[r]);
            let dir = if dir.0 == 0.0 && dir.1 == 0.0 {
                mv
            } else {
                dir
            };
            lanes
                .entry(lane[r] as i32)
                .or_default()
                .push(m(cx[r]), m(cy[r]), dir);
        }
    }
    let axes = carriageway_axes(&lanes, true);
    if axes.is_empty() {
        return Err(IngestError::file(
            path,
            "no vehicle moves along a lane (cannot find the road axis)",
        ));
    }
    let lane_cw: HashMap<i32, usize> = axes
        .iter()
        .enumerate()
        .flat_map(|(k, (_, _, ids))| ids.iter().map(move |&l| (l, k)))
        .collect();
    let rs = Resample {
        native_hz: CITYSIM_FPS,
        step: 6,
        filter: SavitzkyGolay {
            half_window: opt.sg_half_window,
            degree: opt.sg_degree,
        },
        max_gap: opt.max_gap_frames,
    };
    let max_id = groups.iter().map(|g| g.0).max().unwrap_or(0);
    let built: Vec<Result<Vec<Track>, IngestError>> = groups
        .par_iter()
        .zip(&motion)
        .map(|((vid, range), mv)| {
            let rows = &order[range.clone()];
            // carriageway: majority of labelled samples, else best motion alignment
            let mut votes = vec![0usize; axes.len()];
            for &r in rows {
                if let Some(&k) = lane_cw.get(&(lane[r as usize] as i32)) {
                    votes[k] += 1;
                }
            }
            let k = if votes.iter().any(|&v| v > 0) {
                (0..axes.len())
                    .max_by_key(|&k| (votes[k], usize::MAX - k))
                    .unwrap_or(0)
            } else {
                (0..axes.len())
                    .max_by(|&a, &b| {
                        let da = axes[a].1.u.0 * mv.0 + axes[a].1.u.1 * mv.1;
                        let db = axes[b].1.u.0 * mv.0 + axes[b].1.u.1 * mv.1;
                        da.total_cmp(&db)
                    })
                    .unwrap_or(0)
            };
            let (direction, axis): (Direction, Axis) = (axes[k].0, axes[k].1);
            let mut lens = Vec::with_capacity(rows.len());
            let mut wids = Vec::with_capacity(rows.len());
            let mut raw = Vec::with_capacity(rows.len());
            for &r in rows {
                let r = r as usize;
                let corner = |j: usize| (m(pts[3 + j].0[r]), m(pts[3 + j].1[r]));
                let ht = (pts[1].0[r] - pts[2].0[r], pts[1].1[r] - pts[2].1[r]);
                let (l, w) = box_size([corner(0), corner(1), corner(2), corner(3)], ht);
                lens.push(l);
                wids.push(w);
                let (x, y) = (m(cx[r]), m(cy[r]));
                raw.push(RawSample {
                    frame: frame[r],
                    s: axis.s(x, y),
                    d: axis.d(x, y),
                    lane: lane[r] as i32,
                });
            }
            let (length, width) = (median(&mut lens), median(&mut wids));
            if !(length > 0.0 && width > 0.0) {
                return Err(IngestError::cell(
                    path,
                    rows[0] as usize + 1,
                    "boundingBox1Xft",
                    format!("carId {vid}: zero-size bounding box"),
                ));
            }
            let class = if length > TRUCK_LENGTH {
                VehicleClass::Truck
            } else {
                VehicleClass::Car
            };
            Ok(resample(&raw, &rs, length, width)
                .into_iter()
                .map(|states| Track {
                    id: *vid,
                    class,
                    direction,
                    length,
                    width,
                    states,
                    neighbours: None,
                })
                .collect())
        })
        .collect();
    let mut tracks = Vec::with_capacity(groups.len());
    let mut next = max_id;
    for b in built {
        for (j, mut t) in b?.into_iter().enumerate() {
            if j > 0 {
                next += 1;
                t.id = next;
            }
            tracks.push(t);
        }
    }
    tracks.sort_by_key(|t| t.id);
    let driving = |dir: Direction, l: i32| lane_cw.get(&l).is_some_and(|&k| axes[k].0 == dir);
    let carriageways = carriageways_from_tracks(&tracks, &driving, DEFAULT_LANE_WIDTH);
    let mut rec = Recording {
        id,
        source: "citysim".into(),
        frame_rate: CITYSIM_FPS,
        speed_limit: None,
        carriageways,
        tracks,
        rows_read: n,
        label: file_label(path),
    };
    derive_neighbours(&mut rec);
    Ok(rec)
}

/// A file's name without its extension (`FreewayC-61` for `FreewayC-61.csv`): the
/// recording label of the one-file-per-video datasets.
pub(crate) fn file_label(path: &Path) -> String {
    path.file_stem().map_or_else(
        || path.display().to_string(),
        |s| s.to_string_lossy().into_owned(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_size_picks_the_side_along_the_vehicle() {
        // a 4.5 × 1.8 box rotated by 30°
        let th = 30f64.to_radians();
        let (u, n) = ((th.cos(), th.sin()), (-th.sin(), th.cos()));
        let p = |a: f64, b: f64| (a * u.0 + b * n.0, a * u.1 + b * n.1);
        let c = [p(2.25, 0.9), p(2.25, -0.9), p(-2.25, -0.9), p(-2.25, 0.9)];
        let (l, w) = box_size(c, u);
        assert!((l - 4.5).abs() < 1e-9 && (w - 1.8).abs() < 1e-9);
        // corner order starting on a long side
        let c = [p(2.25, 0.9), p(-2.25, 0.9), p(-2.25, -0.9), p(2.25, -0.9)];
        let (l, w) = box_size(c, u);
        assert!((l - 4.5).abs() < 1e-9 && (w - 1.8).abs() < 1e-9);
    }
}
