//! Writer of exact highD recordings (docs/FORMATS.md section 1.1), in memory or atomically to disk.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::SimError;
use crate::config::SimConfig;
use crate::output::{LaneChangeLogEntry, SimOutput};

/// Header of `XX_recordingMeta.csv` (15 columns).
pub const RECORDING_META_HEADER: &str = "id,frameRate,locationId,speedLimit,month,weekDay,startTime,duration,totalDrivenDistance,totalDrivenTime,numVehicles,numCars,numTrucks,upperLaneMarkings,lowerLaneMarkings";
/// Header of `XX_tracksMeta.csv` (16 columns).
pub const TRACKS_META_HEADER: &str = "id,width,height,initialFrame,finalFrame,numFrames,class,drivingDirection,traveledDistance,minXVelocity,maxXVelocity,meanXVelocity,minDHW,minTHW,minTTC,numLaneChanges";
/// Header of `XX_tracks.csv` (25 columns).
pub const TRACKS_HEADER: &str = "frame,id,x,y,width,height,xVelocity,yVelocity,xAcceleration,yAcceleration,frontSightDistance,backSightDistance,dhw,thw,ttc,precedingXVelocity,precedingId,followingId,leftPrecedingId,leftAlongsideId,leftFollowingId,rightPrecedingId,rightAlongsideId,rightFollowingId,laneId";

/// The contents of one recording's highD files as text (the ingest crate's `HighdFiles` holds
/// the paths of such files).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HighdTexts {
    pub recording_meta: String,
    pub tracks_meta: String,
    pub tracks: String,
    /// The simulator's lane-change log as JSON (`XX_lanechanges.json`).
    pub lane_changes_json: String,
}

/// Appends `v` with exactly two decimals (never `-0.00`).
fn push2(buf: &mut String, v: f64) {
    let n = (v * 100.0).round();
    if !n.is_finite() || n.abs() > 9.0e15 {
        buf.push_str("0.00");
        return;
    }
    let mut n = n as i64;
    if n < 0 {
        buf.push('-');
        n = -n;
    }
    push_u64(buf, (n / 100) as u64);
    buf.push('.');
    let frac = (n % 100) as u8;
    buf.push((b'0' + frac / 10) as char);
    buf.push((b'0' + frac % 10) as char);
}

fn push_u64(buf: &mut String, mut v: u64) {
    let mut tmp = [0u8; 20];
    let mut i = tmp.len();
    loop {
        i -= 1;
        tmp[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    for &c in &tmp[i..] {
        buf.push(c as char);
    }
}

fn push_i64(buf: &mut String, v: i64) {
    if v < 0 {
        buf.push('-');
    }
    push_u64(buf, v.unsigned_abs());
}

/// C-style `%e` with six decimals and a two-digit signed exponent (`9.015600e+02`).
pub(crate) fn sci(v: f64) -> String {
    let s = format!("{v:.6e}");
    match s.split_once('e') {
        Some((m, e)) => {
            let e: i32 = e.parse().unwrap_or(0);
            format!("{m}e{}{:02}", if e < 0 { '-' } else { '+' }, e.abs())
        }
        None => s,
    }
}

fn markings(m: &[f64]) -> String {
    let mut s = String::new();
    for (k, v) in m.iter().enumerate() {
        if k > 0 {
            s.push(';');
        }
        push2(&mut s, *v);
    }
    s
}

/// Builds the three highD tables and the lane-change log in memory.
pub fn to_highd_files(rec_id: u32, sim: &SimOutput) -> Result<HighdTexts, SimError> {
    let cfg = &sim.config;
    let fr = sim.frame_rate as f64;
    let total_dist: f64 = sim.tracks.iter().map(|t| t.traveled_distance()).sum();
    let total_time: f64 = sim.tracks.iter().map(|t| t.num_frames() as f64 / fr).sum();
    let trucks = sim
        .tracks
        .iter()
        .filter(|t| t.class_name() == "Truck")
        .count();
    let mut rm = String::new();
    rm.push_str(RECORDING_META_HEADER);
    rm.push('\n');
    let _ = write!(rm, "{rec_id},{},{},", sim.frame_rate, cfg.location_id);
    push2(&mut rm, cfg.speed_limit.unwrap_or(-1.0));
    let _ = write!(
        rm,
        ",{},{},{},{},",
        cfg.month,
        cfg.week_day,
        cfg.start_time,
        sci(sim.num_frames as f64 / fr)
    );
    push2(&mut rm, total_dist);
    rm.push(',');
    push2(&mut rm, total_time);
    let _ = writeln!(
        rm,
        ",{},{},{},{},{}",
        sim.tracks.len(),
        sim.tracks.len() - trucks,
        trucks,
        markings(&sim.upper_markings),
        markings(&sim.lower_markings)
    );

    let mut tm = String::with_capacity(100 * (sim.tracks.len() + 1));
    tm.push_str(TRACKS_META_HEADER);
    tm.push('\n');
    for t in &sim.tracks {
        let (lo, hi, mean) = t.x_velocity_stats();
        push_u64(&mut tm, t.id as u64);
        for v in [t.length, t.width] {
            tm.push(',');
            push2(&mut tm, v);
        }
        for v in [t.initial_frame(), t.final_frame(), t.num_frames()] {
            tm.push(',');
            push_u64(&mut tm, v as u64);
        }
        let _ = write!(tm, ",{},{}", t.class_name(), t.driving_direction);
        for v in [
            t.traveled_distance(),
            lo,
            hi,
            mean,
            t.min_dhw(),
            t.min_thw(),
            t.min_ttc(),
        ] {
            tm.push(',');
            push2(&mut tm, v);
        }
        tm.push(',');
        push_u64(&mut tm, t.num_lane_changes() as u64);
        tm.push('\n');
    }

    let mut tr = String::with_capacity(150 * (sim.num_rows() + 1));
    tr.push_str(TRACKS_HEADER);
    tr.push('\n');
    for t in &sim.tracks {
        for r in &t.rows {
            push_u64(&mut tr, r.frame as u64);
            tr.push(',');
            push_u64(&mut tr, t.id as u64);
            for v in [
                r.x,
                r.y,
                r.width,
                r.height,
                r.x_velocity,
                r.y_velocity,
                r.x_acceleration,
                r.y_acceleration,
                r.front_sight_distance,
                r.back_sight_distance,
                r.dhw,
                r.thw,
                r.ttc,
                r.preceding_x_velocity,
            ] {
                tr.push(',');
                push2(&mut tr, v);
            }
            for id in [
                r.preceding_id,
                r.following_id,
                r.left_preceding_id,
                r.left_alongside_id,
                r.left_following_id,
                r.right_preceding_id,
                r.right_alongside_id,
                r.right_following_id,
            ] {
                tr.push(',');
                push_u64(&mut tr, id as u64);
            }
            tr.push(',');
            push_i64(&mut tr, r.lane_id as i64);
            tr.push('\n');
        }
    }
    let lane_changes_json = serde_json::to_string_pretty(&sim.lane_changes)?;
    Ok(HighdTexts {
        recording_meta: rm,
        tracks_meta: tm,
        tracks: tr,
        lane_changes_json,
    })
}

/// Writes `dir/name` atomically: a uniquely named temporary file in `dir`, renamed into
/// place (so a reader never sees half a file, and concurrent writers never share a
/// temporary name).
pub(crate) fn write_atomic(dir: &Path, name: &str, contents: &str) -> Result<PathBuf, SimError> {
    let path = dir.join(name);
    cautraj_io::write_bytes(&path, contents.as_bytes()).map_err(|e| SimError::Io {
        path: path.display().to_string(),
        source: e,
    })?;
    Ok(path)
}

/// What is needed to re-create a written recording bit for bit (`XX_simulation.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimulationRecord {
    pub rec_id: u32,
    pub seed: u64,
    pub config: SimConfig,
    /// Version of this crate that wrote the recording.
    pub simulator: String,
}

/// Writes `XX_recordingMeta.csv`, `XX_tracksMeta.csv`, `XX_tracks.csv` and
/// `XX_lanechanges.json` into `dir` (created if missing), each through a temporary file
/// renamed into place; for a whole recording (not an intervention window) also
/// `XX_simulation.json` (seed and configuration, see [`resimulate`]). Returns the paths.
pub fn write_highd(dir: &Path, rec_id: u32, sim: &SimOutput) -> Result<Vec<PathBuf>, SimError> {
    std::fs::create_dir_all(dir).map_err(|e| SimError::Io {
        path: dir.display().to_string(),
        source: e,
    })?;
    let files = to_highd_files(rec_id, sim)?;
    let p = format!("{rec_id:02}_");
    let mut extra = Vec::new();
    if sim.first_frame == 1 && sim.last_frame == sim.num_frames {
        let record = SimulationRecord {
            rec_id,
            seed: sim.seed,
            config: sim.config.clone(),
            simulator: env!("CARGO_PKG_VERSION").to_string(),
        };
        let json = serde_json::to_string_pretty(&record)?;
        extra.push(write_atomic(dir, &format!("{p}simulation.json"), &json)?);
    }
    let mut paths = vec![
        write_atomic(dir, &format!("{p}recordingMeta.csv"), &files.recording_meta)?,
        write_atomic(dir, &format!("{p}tracksMeta.csv"), &files.tracks_meta)?,
        write_atomic(dir, &format!("{p}tracks.csv"), &files.tracks)?,
        write_atomic(
            dir,
            &format!("{p}lanechanges.json"),
            &files.lane_changes_json,
        )?,
    ];
    paths.extend(extra);
    Ok(paths)
}

fn read(path: &Path) -> Result<String, SimError> {
    std::fs::read_to_string(path).map_err(|e| SimError::Io {
        path: path.display().to_string(),
        source: e,
    })
}

/// Re-creates recording `rec_id` written into `dir` from its `XX_simulation.json` (the
/// simulator is deterministic) and checks it against the written `XX_lanechanges.json`;
/// the result is the baseline that [`crate::intervene()`] and friends need.
pub fn resimulate(dir: &Path, rec_id: u32) -> Result<SimOutput, SimError> {
    let p = format!("{rec_id:02}_");
    let rec_path = dir.join(format!("{p}simulation.json"));
    let record: SimulationRecord = serde_json::from_str(&read(&rec_path)?)?;
    let sim = crate::simulate_recording(&record.config, record.seed, rec_id)?;
    let log_path = dir.join(format!("{p}lanechanges.json"));
    let log: Vec<LaneChangeLogEntry> = serde_json::from_str(&read(&log_path)?)?;
    if log != sim.lane_changes {
        return Err(SimError::Mismatch(format!(
            "{}: the re-simulated lane changes differ from the written log (written by \
             simulator {}, this is {})",
            log_path.display(),
            record.simulator,
            env!("CARGO_PKG_VERSION")
        )));
    }
    Ok(sim)
}

/// Recording ids with an `XX_simulation.json` in `dir`, ascending.
pub fn simulated_recordings(dir: &Path) -> Result<Vec<u32>, SimError> {
    let entries = std::fs::read_dir(dir).map_err(|e| SimError::Io {
        path: dir.display().to_string(),
        source: e,
    })?;
    let mut ids: Vec<u32> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            name.strip_suffix("_simulation.json")?.parse().ok()
        })
        .collect();
    ids.sort_unstable();
    Ok(ids)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn number_formats_match_highd() {
        assert_eq!(sci(901.56), "9.015600e+02");
        assert_eq!(sci(0.5), "5.000000e-01");
        let mut s = String::new();
        for v in [-1.0, 0.0, -0.004, 8.51, 12.5, -40.85, 418549.19] {
            push2(&mut s, v);
            s.push(' ');
        }
        assert_eq!(s, "-1.00 0.00 0.00 8.51 12.50 -40.85 418549.19 ");
        assert_eq!(markings(&[21.0, 24.96, 28.8]), "21.00;24.96;28.80");
    }

    #[test]
    fn written_recordings_can_be_resimulated() {
        let cfg = SimConfig {
            duration_s: 30.0,
            warmup_s: 30.0,
            ..SimConfig::default()
        };
        let sim = crate::simulate_recording(&cfg, 77, 3).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let paths = write_highd(dir.path(), 3, &sim).unwrap();
        assert_eq!(paths.len(), 5);
        assert_eq!(simulated_recordings(dir.path()).unwrap(), vec![3]);
        assert_eq!(resimulate(dir.path(), 3).unwrap(), sim);
        // a tampered log is detected
        let log = dir.path().join("03_lanechanges.json");
        std::fs::write(&log, "[]").unwrap();
        if !sim.lane_changes.is_empty() {
            assert!(matches!(
                resimulate(dir.path(), 3),
                Err(SimError::Mismatch(_))
            ));
        }
        assert!(matches!(
            resimulate(dir.path(), 4),
            Err(SimError::Io { .. })
        ));
    }

    #[test]
    fn headers_have_the_published_column_counts() {
        assert_eq!(RECORDING_META_HEADER.split(',').count(), 15);
        assert_eq!(TRACKS_META_HEADER.split(',').count(), 16);
        assert_eq!(TRACKS_HEADER.split(',').count(), 25);
    }
}
