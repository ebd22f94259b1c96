//! Writer of CitySim-format trajectories (docs/FORMATS.md section 1.3) from a simulated
//! recording, for the CitySim reader's tests: 30 fps (linear interpolation of the 25 Hz
//! highD rows), rotated boxes in pixels and feet, speed in mph, course w.r.t. image x.
//!
//! Choices where the published format is silent (documented, not guessed as facts):
//! `frameNum` counts from 1 with `t = frameNum / 30` (like the highD side of this crate);
//! pixel scale 17.912853 px/m (ExpresswayA); latitude/longitude `NaN` (as for the
//! non-US sites); `heading` = course + 90° mod 360 (image up taken as north); `laneId` is the
//! highD laneId of the box centre at the nearest 25 Hz row (any integer labels lane
//! polygons in CitySim; −1 would mean "no polygon"). [`CitysimLayout`] can rotate and shift
//! the whole scene in the image, so that readers are tested on roads that are not aligned
//! with the image x axis.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::SimError;
use crate::output::SimOutput;

/// The 48 CitySim columns, in order.
pub const CITYSIM_HEADER: &str = "frameNum,carId,carCenterX,carCenterY,headX,headY,tailX,tailY,boundingBox1X,boundingBox1Y,boundingBox2X,boundingBox2Y,boundingBox3X,boundingBox3Y,boundingBox4X,boundingBox4Y,carCenterXft,carCenterYft,headXft,headYft,tailXft,tailYft,boundingBox1Xft,boundingBox1Yft,boundingBox2Xft,boundingBox2Yft,boundingBox3Xft,boundingBox3Yft,boundingBox4Xft,boundingBox4Yft,carCenterLat,carCenterLon,headLat,headLon,tailLat,tailLon,boundingBox1Lat,boundingBox1Lon,boundingBox2Lat,boundingBox2Lon,boundingBox3Lat,boundingBox3Lon,boundingBox4Lat,boundingBox4Lon,speed,heading,course,laneId";

/// CitySim frame rate (fps).
pub const CITYSIM_FPS: u32 = 30;
/// Pixels per metre (ExpresswayA).
pub const PX_PER_M: f64 = 17.912853;
/// Metres per foot.
pub const M_PER_FT: f64 = 0.3048;
/// Metres per second per mile per hour.
pub const MPS_PER_MPH: f64 = 0.44704;

/// Placement of the simulated (highD-frame) scene in the CitySim image: a rotation by
/// `rotation_deg` (image coordinates, y down, so positive turns x towards y) about the
/// image origin, then a shift by `offset_m` (metres).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CitysimLayout {
    pub rotation_deg: f64,
    pub offset_m: (f64, f64),
}

impl CitysimLayout {
    fn place(&self, p: (f64, f64)) -> (f64, f64) {
        let (s, c) = self.rotation_deg.to_radians().sin_cos();
        (
            c * p.0 - s * p.1 + self.offset_m.0,
            s * p.0 + c * p.1 + self.offset_m.1,
        )
    }
}

/// The CitySim CSV of a simulated recording, rows ordered by frame then car id.
pub fn to_citysim_csv(sim: &SimOutput) -> String {
    to_citysim_csv_with(sim, &CitysimLayout::default())
}

/// Like [`to_citysim_csv`], with the scene placed in the image by `layout`.
pub fn to_citysim_csv_with(sim: &SimOutput, layout: &CitysimLayout) -> String {
    let fr = sim.frame_rate as f64;
    let fps = CITYSIM_FPS as f64;
    // (frame, id, line)
    let mut rows: Vec<(u32, u32, String)> = Vec::new();
    for t in &sim.tracks {
        let (Some(first), Some(last)) = (t.rows.first(), t.rows.last()) else {
            continue;
        };
        let (t0, t1) = (first.frame as f64 / fr, last.frame as f64 / fr);
        let j0 = (t0 * fps).ceil() as u32;
        let j1 = (t1 * fps).floor() as u32;
        for j in j0..=j1 {
            let tj = j as f64 / fps;
            // bracketing 25 Hz rows
            let pos = (tj * fr - first.frame as f64).max(0.0);
            let k = (pos.floor() as usize).min(t.rows.len() - 1);
            let k2 = (k + 1).min(t.rows.len() - 1);
            let w = (pos - k as f64).clamp(0.0, 1.0);
            let (a, b) = (&t.rows[k], &t.rows[k2]);
            let lerp = |p: f64, q: f64| p + w * (q - p);
            let xc = lerp(a.x_centre(), b.x_centre());
            let yc = lerp(a.y_centre(), b.y_centre());
            let vx = lerp(a.x_velocity, b.x_velocity);
            let vy = lerp(a.y_velocity, b.y_velocity);
            let lane = if w < 0.5 { a.lane_id } else { b.lane_id };
            let course = vy.atan2(vx) + layout.rotation_deg.to_radians();
            let (xc, yc) = layout.place((xc, yc));
            let (c, s) = (course.cos(), course.sin());
            let (hl, hw) = (0.5 * t.length, 0.5 * t.width);
            let head = (xc + hl * c, yc + hl * s);
            let tail = (xc - hl * c, yc - hl * s);
            // corners: front-left, front-right, rear-right, rear-left (n = normal)
            let n = (-s, c);
            let corners = [
                (head.0 - hw * n.0, head.1 - hw * n.1),
                (head.0 + hw * n.0, head.1 + hw * n.1),
                (tail.0 + hw * n.0, tail.1 + hw * n.1),
                (tail.0 - hw * n.0, tail.1 - hw * n.1),
            ];
            let mut all: Vec<(f64, f64)> = vec![(xc, yc), head, tail];
            all.extend_from_slice(&corners);
            let mut line = String::with_capacity(400);
            let _ = write!(line, "{j},{}", t.id);
            for (x, y) in &all {
                let _ = write!(line, ",{:.3},{:.3}", x * PX_PER_M, y * PX_PER_M);
            }
            for (x, y) in &all {
                let _ = write!(line, ",{:.4},{:.4}", x / M_PER_FT, y / M_PER_FT);
            }
            for _ in 0..14 {
                line.push_str(",NaN");
            }
            let speed = (vx * vx + vy * vy).sqrt() / MPS_PER_MPH;
            let mut course_deg = course.to_degrees();
            if course_deg > 180.0 {
                course_deg -= 360.0;
            } else if course_deg <= -180.0 {
                course_deg += 360.0;
            }
            let heading = (course_deg + 90.0).rem_euclid(360.0);
            let _ = write!(line, ",{speed:.4},{heading:.4},{course_deg:.4},{lane}");
            rows.push((j, t.id, line));
        }
    }
    rows.sort_by_key(|r| (r.0, r.1));
    let mut out = String::with_capacity(rows.len() * 420 + CITYSIM_HEADER.len() + 1);
    out.push_str(CITYSIM_HEADER);
    out.push('\n');
    for (_, _, l) in rows {
        out.push_str(&l);
        out.push('\n');
    }
    out
}

/// Writes `<name>.csv` (CitySim format) into `dir` through a temporary file.
pub fn write_citysim(dir: &Path, name: &str, sim: &SimOutput) -> Result<PathBuf, SimError> {
    write_citysim_with(dir, name, sim, &CitysimLayout::default())
}

/// Like [`write_citysim`], with the scene placed in the image by `layout`.
pub fn write_citysim_with(
    dir: &Path,
    name: &str,
    sim: &SimOutput,
    layout: &CitysimLayout,
) -> Result<PathBuf, SimError> {
    let io = |p: &Path, e: std::io::Error| SimError::Io {
        path: p.display().to_string(),
        source: e,
    };
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    crate::highd::write_atomic(
        dir,
        &format!("{name}.csv"),
        &to_citysim_csv_with(sim, layout),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::SimConfig;

    #[test]
    fn citysim_rows_are_consistent_with_the_highd_rows() {
        let cfg = SimConfig {
            duration_s: 20.0,
            warmup_s: 30.0,
            ..SimConfig::default()
        };
        let sim = crate::simulate(&cfg, 2).unwrap();
        let text = to_citysim_csv(&sim);
        let mut lines = text.lines();
        assert_eq!(lines.next().unwrap(), CITYSIM_HEADER);
        assert_eq!(CITYSIM_HEADER.split(',').count(), 48);
        let mut n = 0;
        for l in lines {
            let c: Vec<&str> = l.split(',').collect();
            assert_eq!(c.len(), 48);
            let f = |k: usize| c[k].parse::<f64>().unwrap();
            let (frame, id) = (c[0].parse::<u32>().unwrap(), c[1].parse::<u32>().unwrap());
            let tr = sim.track(id).unwrap();
            // pixels and feet describe the same point
            let ratio = f(2) / f(16);
            assert!((ratio - PX_PER_M * M_PER_FT).abs() < 1e-3 * ratio.abs().max(1.0));
            // the 25 Hz row nearest in time
            let f25 = (frame as f64 * 25.0 / 30.0).round() as u32;
            if let Some(r) = tr.row_at(f25) {
                let xc = f(2) / PX_PER_M;
                assert!(
                    (xc - r.x_centre()).abs() < 1.5,
                    "x {xc} vs {}",
                    r.x_centre()
                );
                let v = f(44) * MPS_PER_MPH;
                assert!((v - r.x_velocity.abs()).abs() < 0.5);
                // course: 180° for direction 1 (−x), 0° for direction 2
                let course = f(46);
                if tr.driving_direction == 1 {
                    assert!(course.abs() > 170.0);
                } else {
                    assert!(course.abs() < 10.0);
                }
                // box length recovered from head and tail
                let len = ((f(4) - f(6)).hypot(f(5) - f(7))) / PX_PER_M;
                assert!((len - tr.length).abs() < 1e-2);
            }
            n += 1;
        }
        let expect = sim.num_rows() as f64 * 30.0 / 25.0;
        assert!((n as f64 - expect).abs() < 0.02 * expect + 2.0 * sim.tracks.len() as f64);
        let dir = tempfile::tempdir().unwrap();
        let p = write_citysim(dir.path(), "SimFreeway-01", &sim).unwrap();
        assert_eq!(std::fs::read_to_string(p).unwrap(), text);
    }
}
