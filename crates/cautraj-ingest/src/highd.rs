//! The highD reader: `XX_recordingMeta.csv`, `XX_tracksMeta.csv`, `XX_tracks.csv` → a
//! [`Recording`] in the road frame at 5 Hz (docs/FORMATS.md section 1.1).

use std::collections::HashMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use cautraj_core::{
    Carriageway, Direction, Lane, Neighbours, Recording, SAMPLE_RATE_HZ, SourceError, Track,
    TrajectorySource, VehicleClass, VehicleState,
};
use rayon::prelude::*;

use crate::csvscan::{
    Parts, RowMap, Rows, Sampled, Sampling, f64_parts, f64s, float, i64_parts, i64s, int, scan,
    scan_sampled, string, strs,
};
use crate::error::IngestError;

/// The three files of one highD recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HighdFiles {
    pub id: u32,
    pub recording_meta: PathBuf,
    pub tracks_meta: PathBuf,
    pub tracks: PathBuf,
}

impl HighdFiles {
    /// The files of recording `id` in `dir` (`01_recordingMeta.csv`, ...).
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

/// Lists the recordings of a highD folder, sorted by id. A recording with only some of its
/// three files is an error naming the missing ones; a folder without any is
/// [`IngestError::NoRecordings`].
pub fn discover(dir: &Path) -> Result<Vec<HighdFiles>, IngestError> {
    let files: Vec<HighdFiles> = crate::dataset::numbered_recordings(dir, None)?
        .into_iter()
        .map(|id| HighdFiles::in_dir(dir, id))
        .collect();
    if files.is_empty() {
        return Err(IngestError::NoRecordings {
            dir: dir.to_path_buf(),
        });
    }
    Ok(files)
}

/// A highD folder (optionally restricted to some recording ids) as a [`TrajectorySource`].
#[derive(Debug, Clone)]
pub struct HighdSource {
    pub dir: PathBuf,
    pub recordings: Option<Vec<u32>>,
}

impl HighdSource {
    /// The files this source will read.
    pub fn files(&self) -> Result<Vec<HighdFiles>, IngestError> {
        match &self.recordings {
            None => discover(&self.dir),
            Some(ids) => Ok(crate::dataset::numbered_recordings(&self.dir, Some(ids))?
                .into_iter()
                .map(|id| HighdFiles::in_dir(&self.dir, id))
                .collect()),
        }
    }
}

impl TrajectorySource for HighdSource {
    fn name(&self) -> &str {
        "highd"
    }
    fn recordings(&self) -> Result<Vec<Recording>, SourceError> {
        let files = self.files()?;
        files
            .par_iter()
            .map(read_recording)
            .collect::<Result<Vec<_>, _>>()
            .map_err(SourceError::from)
    }
}

/// Recording-level metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingMeta {
    pub id: u32,
    pub frame_rate: f64,
    pub speed_limit: Option<f64>,
    pub duration: f64,
    pub upper_markings: Vec<f64>,
    pub lower_markings: Vec<f64>,
}

/// Reads `XX_recordingMeta.csv` (one data row).
pub fn read_recording_meta(path: &Path) -> Result<RecordingMeta, IngestError> {
    let df = scan(
        path,
        &[
            int("id"),
            float("frameRate"),
            float("speedLimit"),
            float("duration"),
            string("upperLaneMarkings"),
            string("lowerLaneMarkings"),
        ],
    )?;
    if df.height() != 1 {
        return Err(IngestError::file(
            path,
            format!("expected exactly one data row, found {}", df.height()),
        ));
    }
    let id = i64s(&df, "id")[0];
    let id = u32::try_from(id)
        .map_err(|_| IngestError::cell(path, 1, "id", format!("`{id}` is not a valid id")))?;
    let frame_rate = f64s(&df, "frameRate")[0];
    if frame_rate <= 0.0 {
        return Err(IngestError::cell(path, 1, "frameRate", "must be positive"));
    }
    let step = frame_rate / SAMPLE_RATE_HZ;
    if (step - step.round()).abs() > 1e-9 || step.round() < 1.0 {
        return Err(IngestError::cell(
            path,
            1,
            "frameRate",
            format!("{frame_rate} Hz is not a multiple of {SAMPLE_RATE_HZ} Hz"),
        ));
    }
    let limit = f64s(&df, "speedLimit")[0];
    let speed_limit = (limit > 0.0).then_some(limit);
    let duration = f64s(&df, "duration")[0];
    let parse_marks = |name: &'static str, raw: &str| -> Result<Vec<f64>, IngestError> {
        let marks = raw
            .split(';')
            .map(|m| m.trim().parse::<f64>())
            .collect::<Result<Vec<_>, _>>()
            .map_err(|_| {
                IngestError::cell(
                    path,
                    1,
                    name,
                    format!("`{raw}` is not a `;`-separated list of numbers"),
                )
            })?;
        if marks.len() < 2 || marks.windows(2).any(|w| w[1] <= w[0] || !w[0].is_finite()) {
            return Err(IngestError::cell(
                path,
                1,
                name,
                "need at least two strictly ascending lane markings",
            ));
        }
        Ok(marks)
    };
    let upper_markings = parse_marks("upperLaneMarkings", &strs(&df, "upperLaneMarkings")[0])?;
    let lower_markings = parse_marks("lowerLaneMarkings", &strs(&df, "lowerLaneMarkings")[0])?;
    if upper_markings.last() >= lower_markings.first() {
        return Err(IngestError::cell(
            path,
            1,
            "lowerLaneMarkings",
            "lower markings must lie below (larger y than) the upper markings",
        ));
    }
    Ok(RecordingMeta {
        id,
        frame_rate,
        speed_limit,
        duration,
        upper_markings,
        lower_markings,
    })
}

/// Per-vehicle metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackMeta {
    pub id: u32,
    pub length: f64,
    pub width: f64,
    pub class: VehicleClass,
    pub direction: Direction,
    pub initial_frame: i64,
    pub final_frame: i64,
}

/// Reads `XX_tracksMeta.csv`.
pub fn read_tracks_meta(path: &Path) -> Result<Vec<TrackMeta>, IngestError> {
    let df = scan(
        path,
        &[
            int("id"),
            float("width"),
            float("height"),
            int("initialFrame"),
            int("finalFrame"),
            string("class"),
            int("drivingDirection"),
        ],
    )?;
    let ids = i64s(&df, "id");
    let w = f64s(&df, "width");
    let h = f64s(&df, "height");
    let f0 = i64s(&df, "initialFrame");
    let f1 = i64s(&df, "finalFrame");
    let class = strs(&df, "class");
    let dir = i64s(&df, "drivingDirection");
    let mut out = Vec::with_capacity(ids.len());
    let mut seen = HashMap::with_capacity(ids.len());
    for i in 0..ids.len() {
        let row = i + 1;
        let id = u32::try_from(ids[i])
            .ok()
            .filter(|&v| v > 0)
            .ok_or_else(|| {
                IngestError::cell(path, row, "id", format!("`{}` is not a valid id", ids[i]))
            })?;
        if let Some(prev) = seen.insert(id, row) {
            return Err(IngestError::cell(
                path,
                row,
                "id",
                format!("duplicate id {id} (first on row {prev})"),
            ));
        }
        if w[i] <= 0.0 {
            return Err(IngestError::cell(
                path,
                row,
                "width",
                "vehicle length must be positive",
            ));
        }
        if h[i] <= 0.0 {
            return Err(IngestError::cell(
                path,
                row,
                "height",
                "vehicle width must be positive",
            ));
        }
        if f1[i] < f0[i] {
            return Err(IngestError::cell(
                path,
                row,
                "finalFrame",
                "final frame before initial frame",
            ));
        }
        let direction = match dir[i] {
            1 => Direction::Upper,
            2 => Direction::Lower,
            other => {
                return Err(IngestError::cell(
                    path,
                    row,
                    "drivingDirection",
                    format!("`{other}` is not 1 or 2"),
                ));
            }
        };
        let class = match class[i].trim() {
            "Car" | "car" => VehicleClass::Car,
            "Truck" | "truck" | "Bus" | "bus" => VehicleClass::Truck,
            "Motorcycle" | "motorcycle" => VehicleClass::Motorcycle,
            _ => VehicleClass::Other,
        };
        out.push(TrackMeta {
            id,
            length: w[i],
            width: h[i],
            class,
            direction,
            initial_frame: f0[i],
            final_frame: f1[i],
        });
    }
    Ok(out)
}

/// Lanes of both carriageways from the markings, with highD's lane numbering
/// (`laneId = 1 + #markings above the centre`, counting the non-lane areas).
pub fn carriageways(meta: &RecordingMeta) -> Vec<Carriageway> {
    let nu = meta.upper_markings.len() as i32;
    // upper carriageway (direction 1): d = y, lane k between u_k and u_{k+1}
    let upper = Carriageway {
        direction: Direction::Upper,
        lanes: meta
            .upper_markings
            .windows(2)
            .enumerate()
            .map(|(k, w)| Lane {
                id: k as i32 + 2,
                d_right: w[0],
                d_left: w[1],
            })
            .collect(),
    };
    // lower carriageway (direction 2): d = −y, lane k between l_k and l_{k+1}; rightmost
    // lane (smallest d) is the one with the largest y, i.e. the largest lane id
    let mut lower_lanes: Vec<Lane> = meta
        .lower_markings
        .windows(2)
        .enumerate()
        .map(|(k, w)| Lane {
            id: nu + k as i32 + 2,
            d_right: -w[1],
            d_left: -w[0],
        })
        .collect();
    lower_lanes.sort_by(|a, b| a.d_right.total_cmp(&b.d_right));
    let lower = Carriageway {
        direction: Direction::Lower,
        lanes: lower_lanes,
    };
    vec![upper, lower]
}

/// Converts one highD row to the road frame (docs/FORMATS.md §1.1 "recommended normalisation").
#[allow(clippy::too_many_arguments)]
pub fn to_road_frame(
    direction: Direction,
    t: f64,
    x: f64,
    y: f64,
    w: f64,
    h: f64,
    vx: f64,
    vy: f64,
    ax: f64,
    ay: f64,
    lane: i32,
) -> VehicleState {
    let xc = x + 0.5 * w;
    let yc = y + 0.5 * h;
    let sg = match direction {
        Direction::Lower => 1.0,
        Direction::Upper => -1.0,
    };
    VehicleState {
        t,
        s: sg * xc,
        d: -sg * yc,
        vs: sg * vx,
        vd: -sg * vy,
        a_s: sg * ax,
        a_d: -sg * ay,
        length: w,
        width: h,
        lane,
    }
}

const TRACK_COLUMNS: [&str; 19] = [
    "frame",
    "id",
    "x",
    "y",
    "width",
    "height",
    "xVelocity",
    "yVelocity",
    "xAcceleration",
    "yAcceleration",
    "precedingId",
    "followingId",
    "leftPrecedingId",
    "leftAlongsideId",
    "leftFollowingId",
    "rightPrecedingId",
    "rightAlongsideId",
    "rightFollowingId",
    "laneId",
];

/// Reads one recording's three files into a [`Recording`] at 5 Hz.
pub fn read_recording(files: &HighdFiles) -> Result<Recording, IngestError> {
    let path = files.tracks.as_path();
    let specs: Vec<_> = TRACK_COLUMNS
        .iter()
        .map(|&c| match c {
            "x" | "y" | "width" | "height" | "xVelocity" | "yVelocity" | "xAcceleration"
            | "yAcceleration" => float(c),
            _ => int(c),
        })
        .collect();
    // the recording meta file first: its frame rate says which rows are kept
    let meta = read_recording_meta(&files.recording_meta)?;
    let step = (meta.frame_rate / SAMPLE_RATE_HZ).round() as i64;
    let sampling = Sampling {
        frame: "frame",
        id: "id",
        positive: &["width", "height"],
        step,
    };
    // the tracks meta file is read while the tracks are parsed (otherwise one core idles
    // through it); its errors still come first, as when it was read first
    let (tmeta, sampled) = rayon::join(
        || read_tracks_meta(&files.tracks_meta),
        || scan_sampled(path, &specs, &sampling),
    );
    let (tmeta, sampled) = (tmeta?, sampled?);
    let Sampled {
        mut df,
        lines: rows_read,
        rows: file_rows,
        ids,
    } = sampled;
    let n = df.height();
    let rows = Rows::of(&mut df);
    let cols = TrackColumns {
        path,
        file_rows: &file_rows,
        rows: &rows,
        frame: i64_parts(&df, "frame"),
        x: f64_parts(&df, "x"),
        y: f64_parts(&df, "y"),
        w: f64_parts(&df, "width"),
        h: f64_parts(&df, "height"),
        vx: f64_parts(&df, "xVelocity"),
        vy: f64_parts(&df, "yVelocity"),
        ax: f64_parts(&df, "xAcceleration"),
        ay: f64_parts(&df, "yAcceleration"),
        lane: i64_parts(&df, "laneId"),
        nb: TRACK_COLUMNS[10..18]
            .iter()
            .map(|c| i64_parts(&df, c))
            .collect(),
        frame_rate: meta.frame_rate,
        step,
    };
    // ids are read once per row by the grouping below, so they get one contiguous copy
    let id = i64s(&df, "id");

    let meta_index: HashMap<u32, usize> =
        tmeta.iter().enumerate().map(|(k, m)| (m.id, k)).collect();

    // group rows by id, keeping file order within an id (stable sort of row indices), so
    // a track's rows are ascending in the file
    let mut order: Vec<u32> = (0..n as u32).collect();
    let sorted = id.windows(2).all(|p| p[0] <= p[1]);
    if !sorted {
        order.sort_by_key(|&r| id[r as usize]);
    }
    let mut spans = Vec::new();
    let mut start = 0;
    while start < n {
        let vid = id[order[start] as usize];
        let mut end = start + 1;
        while end < n && id[order[end] as usize] == vid {
            end += 1;
        }
        spans.push(start..end);
        start = end;
    }
    // the tracks in id order, each with the file row it starts on: the spans of the rows
    // read and, where rows were skipped, the ids none of whose rows was read (a track
    // without states, as when every row is read and none is on the 5 Hz grid)
    let groups: Vec<(i64, usize, Option<Range<usize>>)> = match &ids {
        None => spans
            .into_iter()
            .map(|span| {
                let first = order[span.start] as usize;
                (id[first], file_rows.line(first), Some(span))
            })
            .collect(),
        Some(all) => {
            let mut spans = spans.into_iter().peekable();
            all.iter()
                .map(|&(vid, row)| {
                    let read = spans.next_if(|s| id[order[s.start] as usize] == vid);
                    (vid, row as usize + 1, read)
                })
                .collect()
        }
    };
    // tracks are independent, so they are built in parallel; the first error in track
    // order is the one the serial loop over the tracks would have met first
    let built: Vec<Result<Track, IngestError>> = groups
        .into_par_iter()
        .map(|(raw, row, span)| {
            let vid = as_id(path, raw, row, "id")?;
            let Some(&mk) = meta_index.get(&vid) else {
                return Err(IngestError::cell(
                    path,
                    row,
                    "id",
                    format!(
                        "track id {vid} is not listed in {}",
                        files.tracks_meta.display()
                    ),
                ));
            };
            cols.track(vid, &tmeta[mk], span.map_or(&[][..], |s| &order[s]))
        })
        .collect();
    let tracks = built.into_iter().collect::<Result<Vec<_>, _>>()?;
    Ok(Recording {
        id: meta.id,
        source: "highd".into(),
        frame_rate: meta.frame_rate,
        speed_limit: meta.speed_limit,
        carriageways: carriageways(&meta),
        tracks,
        rows_read,
        label: format!("{:02}", files.id),
    })
}

fn as_id(path: &Path, v: i64, row: usize, column: &str) -> Result<u32, IngestError> {
    u32::try_from(v)
        .map_err(|_| IngestError::cell(path, row, column, format!("`{v}` is not a valid id")))
}

/// The scanned columns of a tracks file, read in place.
struct TrackColumns<'a> {
    path: &'a Path,
    /// The file rows of the frame's rows.
    file_rows: &'a RowMap,
    rows: &'a Rows,
    frame: Parts<'a, i64>,
    x: Parts<'a, f64>,
    y: Parts<'a, f64>,
    w: Parts<'a, f64>,
    h: Parts<'a, f64>,
    vx: Parts<'a, f64>,
    vy: Parts<'a, f64>,
    ax: Parts<'a, f64>,
    ay: Parts<'a, f64>,
    lane: Parts<'a, i64>,
    nb: Vec<Parts<'a, i64>>,
    frame_rate: f64,
    step: i64,
}

impl<'a> TrackColumns<'a> {
    /// The track of vehicle `vid` from its rows (ascending row indices): every row read
    /// checked, the 5 Hz ones in the road frame.
    fn track(&self, vid: u32, m: &TrackMeta, rows: &[u32]) -> Result<Track, IngestError> {
        let path = self.path;
        let step = self.step;
        let mut states = Vec::with_capacity(rows.len() / step as usize + 1);
        let mut neighbours = Vec::with_capacity(states.capacity());
        let mut prev_frame = i64::MIN;
        let mut next_kept: Option<i64> = None;
        let mut k = 0;
        let mut i = 0;
        while i < rows.len() {
            // a run of consecutive rows within one chunk (a whole track of a file sorted by
            // id, bar the chunk boundaries), whose checked columns are read as slices
            let r0 = rows[i] as usize;
            let (kk, j0) = self.rows.locate_from(k, r0);
            k = kk;
            let frames = &self.frame.0[k][j0..];
            let len = rows[i..]
                .iter()
                .zip(r0..)
                .take(frames.len())
                .take_while(|&(&r, want)| r as usize == want)
                .count();
            let frames = &frames[..len];
            let run = |c: &Parts<'a, f64>| c.run(k, j0, len);
            let (ws, hs) = (run(&self.w), run(&self.h));
            // the other columns' slices of the run too, so that a kept row's values are
            // one load each, not three dependent ones through the chunk lists
            let (x, y, vx, vy, ax, ay) = (
                run(&self.x),
                run(&self.y),
                run(&self.vx),
                run(&self.vy),
                run(&self.ax),
                run(&self.ay),
            );
            let lane = self.lane.run(k, j0, len);
            let nb: [&[i64]; 8] = std::array::from_fn(|c| self.nb[c].run(k, j0, len));
            for (q, ((&f, &w), &h)) in frames.iter().zip(ws).zip(hs).enumerate() {
                let row = self.file_rows.line(r0 + q);
                if f == prev_frame {
                    return Err(IngestError::cell(
                        path,
                        row,
                        "frame",
                        format!("duplicate (id {vid}, frame {f})"),
                    ));
                }
                if f < prev_frame {
                    return Err(IngestError::cell(
                        path,
                        row,
                        "frame",
                        format!("frames of id {vid} not increasing ({prev_frame} then {f})"),
                    ));
                }
                prev_frame = f;
                if w <= 0.0 {
                    return Err(IngestError::cell(path, row, "width", "zero-size vehicle"));
                }
                if h <= 0.0 {
                    return Err(IngestError::cell(path, row, "height", "zero-size vehicle"));
                }
                // kept: the frames that are multiples of `step`; `next_kept`, the first
                // multiple after the last frame divided (frames only grow), spares the
                // rows in between a 64-bit division each
                let rem = match next_kept {
                    Some(n) if f < n => continue,
                    Some(n) if f == n => 0,
                    _ => f.rem_euclid(step),
                };
                next_kept = f.checked_sub(rem).and_then(|m| m.checked_add(step));
                if rem != 0 {
                    continue;
                }
                let lane_id = i32::try_from(lane[q])
                    .map_err(|_| IngestError::cell(path, row, "laneId", "lane id out of range"))?;
                states.push(to_road_frame(
                    m.direction,
                    f as f64 / self.frame_rate,
                    x[q],
                    y[q],
                    w,
                    h,
                    vx[q],
                    vy[q],
                    ax[q],
                    ay[q],
                    lane_id,
                ));
                let g = |c: usize| as_id(path, nb[c][q], row, TRACK_COLUMNS[10 + c]);
                neighbours.push(Neighbours {
                    preceding: g(0)?,
                    following: g(1)?,
                    left_preceding: g(2)?,
                    left_alongside: g(3)?,
                    left_following: g(4)?,
                    right_preceding: g(5)?,
                    right_alongside: g(6)?,
                    right_following: g(7)?,
                });
            }
            i += len;
        }
        Ok(Track {
            id: vid,
            class: m.class,
            direction: m.direction,
            length: m.length,
            width: m.width,
            states,
            neighbours: Some(neighbours),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn road_frame_both_directions() {
        // direction 2 drives +x: s = xc, d = −yc
        let s = to_road_frame(
            Direction::Lower,
            1.0,
            10.0,
            22.0,
            4.0,
            2.0,
            30.0,
            -0.5,
            1.0,
            0.2,
            5,
        );
        assert_eq!(
            (s.s, s.d, s.vs, s.vd, s.a_s, s.a_d),
            (12.0, -23.0, 30.0, 0.5, 1.0, -0.2)
        );
        // direction 1 drives −x: s = −xc, d = yc; xVelocity negative gives vs positive
        let s = to_road_frame(
            Direction::Upper,
            1.0,
            10.0,
            9.0,
            4.0,
            2.0,
            -30.0,
            0.5,
            -1.0,
            0.2,
            2,
        );
        assert_eq!(
            (s.s, s.d, s.vs, s.vd, s.a_s, s.a_d),
            (-12.0, 10.0, 30.0, 0.5, 1.0, 0.2)
        );
        assert_eq!((s.length, s.width), (4.0, 2.0));
    }

    #[test]
    fn lanes_from_markings_follow_highd_numbering() {
        let meta = RecordingMeta {
            id: 1,
            frame_rate: 25.0,
            speed_limit: None,
            duration: 900.0,
            upper_markings: vec![8.51, 12.59, 16.43],
            lower_markings: vec![21.00, 24.96, 28.80],
        };
        let cw = carriageways(&meta);
        let up = &cw[0];
        assert_eq!(
            up.lanes.iter().map(|l| l.id).collect::<Vec<_>>(),
            vec![2, 3]
        );
        // direction 1: left = larger y = larger lane id; lanes sorted by d (= y)
        assert_eq!((up.lanes[0].d_right, up.lanes[0].d_left), (8.51, 12.59));
        let lo = &cw[1];
        // direction 2: d = −y, rightmost lane (smallest d) has the largest y: lane 6
        assert_eq!(
            lo.lanes.iter().map(|l| l.id).collect::<Vec<_>>(),
            vec![6, 5]
        );
        assert_eq!((lo.lanes[0].d_right, lo.lanes[0].d_left), (-28.80, -24.96));
        // a box centred at y = 23 (lane 5 in highD numbering) lies in lane 5's d range
        let l5 = lo.lane(5).unwrap();
        assert!(l5.contains_interval(-24.0, -22.0));
        // the left/right rule of docs/FORMATS.md: dir 2, laneId up = right (smaller d)
        assert!(lo.lane(6).unwrap().centre() < lo.lane(5).unwrap().centre());
        assert!(up.lane(3).unwrap().centre() > up.lane(2).unwrap().centre());
    }
}
