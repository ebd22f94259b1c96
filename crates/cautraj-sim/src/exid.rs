//! Writer of exiD-format recordings (docs/FORMATS.md section 1.2: levelX format, exiD variant)
//! from a simulated recording, for the exiD reader's tests: `XX_recordingMeta.csv` (CRLF
//! line ends, like the real file), `XX_tracksMeta.csv`, `XX_tracks.csv`, 25 Hz.
//!
//! Mapping (choices where the format leaves room are marked): positions are box centroids
//! with **y up** (`yCenter = −y_image`), the scene optionally rotated by `rotation_deg`
//! (counter-clockwise) and shifted; `heading` in degrees in `[0, 360)`; `trackId = highD id −
//! 1` (levelX ids start at 0); frames are the simulator's (from 1); neighbour ids `−1` when
//! none, `leftAlongsideId` / `rightAlongsideId` written as `;`-separated lists (one element);
//! `latLaneCenterOffset` = lateral offset of the centroid from its lane centre, positive to the
//! driver's left (*choice*); `laneletId` = a lanelet per lane and 50 m segment, so it also
//! changes without a lane change; `laneChange` = 1 on the first frame in a new lane, else 0;
//! `odrRoadId` 1, `odrSectionNo` 0, `odrLaneId` = −(lane index from the right + 1)
//! (*choices*).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::SimError;
use crate::geometry::Geometry;
use crate::output::SimOutput;

/// Header of `XX_recordingMeta.csv`.
pub const EXID_RECORDING_META_HEADER: &str = "recordingId,locationId,frameRate,speedLimit,weekday,startTime,duration,numTracks,numVehicles,numVRUs,latLocation,lonLocation,xUtmOrigin,yUtmOrigin,orthoPxToMeter";
/// Header of `XX_tracksMeta.csv`.
pub const EXID_TRACKS_META_HEADER: &str =
    "recordingId,trackId,initialFrame,finalFrame,numFrames,width,length,class";
/// Header of `XX_tracks.csv` (39 columns).
pub const EXID_TRACKS_HEADER: &str = "recordingId,trackId,frame,trackLifetime,xCenter,yCenter,heading,width,length,xVelocity,yVelocity,xAcceleration,yAcceleration,lonVelocity,latVelocity,lonAcceleration,latAcceleration,traveledDistance,latLaneCenterOffset,laneWidth,laneletId,laneChange,lonLaneletPos,laneletLength,leadDHW,leadDV,leadTHW,leadTTC,leadId,rearId,leftLeadId,leftRearId,leftAlongsideId,rightLeadId,rightRearId,rightAlongsideId,odrRoadId,odrSectionNo,odrLaneId";

/// Placement of the scene in the exiD plane (y up): rotation (degrees, counter-clockwise)
/// about the origin, then a shift (m).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ExidLayout {
    pub rotation_deg: f64,
    pub offset_m: (f64, f64),
}

/// The three files' contents.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExidFiles {
    pub recording_meta: String,
    pub tracks_meta: String,
    pub tracks: String,
}

fn id_or_none(id: u32) -> i64 {
    id as i64 - 1
}

/// Builds the exiD tables of a simulated recording.
pub fn to_exid_files(rec_id: u32, sim: &SimOutput, layout: &ExidLayout) -> ExidFiles {
    let geo = Geometry::new(
        sim.config.lanes,
        sim.config.section_length,
        sim.upper_markings.clone(),
        sim.lower_markings.clone(),
    );
    let (sn, cs) = layout.rotation_deg.to_radians().sin_cos();
    let rot = |x: f64, y: f64| (cs * x - sn * y, sn * x + cs * y);
    let fr = sim.frame_rate as f64;
    let mut rm = String::from(EXID_RECORDING_META_HEADER);
    rm.push_str("\r\n");
    let _ = write!(
        rm,
        "{rec_id},{},{},{:.2},Tuesday,08:00,{:.2},{},{},0,50.7,6.1,300000.0,5600000.0,0.0126\r\n",
        sim.config.location_id,
        sim.frame_rate,
        sim.config.speed_limit.unwrap_or(-1.0),
        sim.num_frames as f64 / fr,
        sim.tracks.len(),
        sim.tracks.len()
    );
    let mut tm = String::from(EXID_TRACKS_META_HEADER);
    tm.push('\n');
    let mut tr = String::with_capacity(260 * (sim.num_rows() + 1));
    tr.push_str(EXID_TRACKS_HEADER);
    tr.push('\n');
    for t in &sim.tracks {
        let class = if t.class_name() == "Truck" {
            "truck"
        } else {
            "car"
        };
        let _ = writeln!(
            tm,
            "{rec_id},{},{},{},{},{:.2},{:.2},{class}",
            t.id - 1,
            t.initial_frame(),
            t.final_frame(),
            t.num_frames(),
            t.width,
            t.length
        );
        let k = if t.driving_direction == 1 { 0 } else { 1 };
        let mut travelled = 0.0;
        let mut prev: Option<(f64, f64, i32)> = None;
        for (life, r) in t.rows.iter().enumerate() {
            let (xc, yc) = (r.x_centre(), -r.y_centre());
            let (x, y) = rot(xc, yc);
            let (x, y) = (x + layout.offset_m.0, y + layout.offset_m.1);
            let (vx, vy) = rot(r.x_velocity, -r.y_velocity);
            let (ax, ay) = rot(r.x_acceleration, -r.y_acceleration);
            let heading = vy.atan2(vx);
            let (hc, hs) = (heading.cos(), heading.sin());
            let lon_v = vx * hc + vy * hs;
            let lat_v = -vx * hs + vy * hc;
            let lon_a = ax * hc + ay * hs;
            let lat_a = -ax * hs + ay * hc;
            if let Some((px, py, _)) = prev {
                travelled += (x - px).hypot(y - py);
            }
            // lane geometry in the road frame (d to the driver's left)
            let j = geo.lane_index(k, r.lane_id);
            let d = if k == 0 { r.y_centre() } else { -r.y_centre() };
            let (offset, width) = match j {
                Some(j) => {
                    let (lo, hi) = geo.bounds[k][j];
                    (d - 0.5 * (lo + hi), hi - lo)
                }
                None => (0.0, 0.0),
            };
            let s = if k == 0 {
                geo.section - r.x_centre()
            } else {
                r.x_centre()
            };
            let seg = (s / 50.0).floor().max(0.0) as i64;
            let lanelet = 1000 * (k as i64 + 1) + 100 * j.map_or(9, |j| j as i64) + seg;
            let change = prev.is_some_and(|p| p.2 != r.lane_id) as u8;
            prev = Some((x, y, r.lane_id));
            let (dhw, thw, ttc) = if r.preceding_id != 0 {
                (r.dhw, r.thw, if r.ttc > 0.0 { r.ttc } else { -1.0 })
            } else {
                (-1.0, -1.0, -1.0)
            };
            let dv = if r.preceding_id != 0 {
                r.x_velocity.abs() - r.preceding_x_velocity.abs()
            } else {
                -1.0
            };
            let _ = writeln!(
                tr,
                "{rec_id},{},{},{life},{x:.4},{y:.4},{:.4},{:.2},{:.2},{vx:.4},{vy:.4},{ax:.4},{ay:.4},{lon_v:.4},{lat_v:.4},{lon_a:.4},{lat_a:.4},{travelled:.2},{offset:.4},{width:.2},{lanelet},{change},{:.2},50.00,{dhw:.2},{dv:.2},{thw:.2},{ttc:.2},{},{},{},{},{},{},{},{},1,0,{}",
                t.id - 1,
                r.frame,
                heading.to_degrees().rem_euclid(360.0),
                t.width,
                t.length,
                s - 50.0 * seg as f64,
                id_or_none(r.preceding_id),
                id_or_none(r.following_id),
                id_or_none(r.left_preceding_id),
                id_or_none(r.left_following_id),
                id_or_none(r.left_alongside_id),
                id_or_none(r.right_preceding_id),
                id_or_none(r.right_following_id),
                id_or_none(r.right_alongside_id),
                -(j.map_or(0, |j| j as i64) + 1),
            );
        }
    }
    ExidFiles {
        recording_meta: rm,
        tracks_meta: tm,
        tracks: tr,
    }
}

/// Writes `XX_recordingMeta.csv`, `XX_tracksMeta.csv`, `XX_tracks.csv` into `dir`, each
/// through a temporary file renamed into place.
pub fn write_exid(
    dir: &Path,
    rec_id: u32,
    sim: &SimOutput,
    layout: &ExidLayout,
) -> Result<Vec<PathBuf>, SimError> {
    let io = |p: &Path, e: std::io::Error| SimError::Io {
        path: p.display().to_string(),
        source: e,
    };
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    let f = to_exid_files(rec_id, sim, layout);
    let mut out = Vec::new();
    for (suffix, text) in [
        ("recordingMeta", &f.recording_meta),
        ("tracksMeta", &f.tracks_meta),
        ("tracks", &f.tracks),
    ] {
        let name = format!("{rec_id:02}_{suffix}.csv");
        out.push(crate::highd::write_atomic(dir, &name, text)?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::SimConfig;

    #[test]
    fn exid_columns() {
        let cfg = SimConfig {
            duration_s: 10.0,
            warmup_s: 20.0,
            ..SimConfig::default()
        };
        let sim = crate::simulate(&cfg, 2).unwrap();
        let f = to_exid_files(1, &sim, &ExidLayout::default());
        assert_eq!(EXID_TRACKS_HEADER.split(',').count(), 39);
        for l in f.tracks.lines() {
            assert_eq!(l.split(',').count(), 39, "{l}");
        }
        assert!(f.recording_meta.contains("\r\n"));
        assert_eq!(f.tracks_meta.lines().count(), sim.tracks.len() + 1);
    }
}
