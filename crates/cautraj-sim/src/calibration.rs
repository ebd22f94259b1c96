//! Calibration against the published statistics of highD recording 01.

use cautraj_core::stats;
use serde::{Deserialize, Serialize};

use crate::output::SimOutput;

/// One statistic: highD 01's value next to the simulated one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationRow {
    pub statistic: String,
    pub highd01: f64,
    pub simulated: f64,
}

impl CalibrationRow {
    /// (simulated − highD) / highD.
    pub fn relative_error(&self) -> f64 {
        (self.simulated - self.highd01) / self.highd01
    }
}

/// Duration of highD 01 (s); count statistics are scaled to it.
pub const HIGHD01_DURATION_S: f64 = 901.56;

/// Mean and sample standard deviation; 0 where undefined (no values; one value's sd).
fn mean_sd(v: &[f64]) -> (f64, f64) {
    let m = stats::or(stats::mean(v), 0.0);
    (m, stats::or(stats::sd(v), 0.0))
}

/// Linear-interpolation quantile (type 7) of sorted data; 0 for none.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    stats::or(stats::quantile_sorted(sorted, q), 0.0)
}

/// The published statistics of highD recording 01 (docs/SIMULATOR.md), computed on the simulated recordings
/// (pooled; counts are per 901.56 s, the duration of highD 01).
pub fn calibration_table(sims: &[SimOutput]) -> Vec<CalibrationRow> {
    let duration: f64 = sims.iter().map(|s| s.duration_s()).sum();
    let scale = if duration > 0.0 {
        HIGHD01_DURATION_S / duration
    } else {
        0.0
    };
    let tracks = || sims.iter().flat_map(|s| s.tracks.iter());
    let count = |f: &dyn Fn(&crate::SimTrack) -> bool| tracks().filter(|t| f(t)).count() as f64;
    let n = count(&|_| true);
    let dir1 = count(&|t| t.driving_direction == 1);
    let dir2 = count(&|t| t.driving_direction == 2);
    let trucks = count(&|t| t.class_name() == "Truck");
    let field = |truck: bool, f: &dyn Fn(&crate::SimTrack) -> f64| -> Vec<f64> {
        tracks()
            .filter(|t| (t.class_name() == "Truck") == truck)
            .map(f)
            .collect()
    };
    let (car_v, car_v_sd) = mean_sd(&field(false, &|t| t.x_velocity_stats().2));
    let (truck_v, truck_v_sd) = mean_sd(&field(true, &|t| t.x_velocity_stats().2));
    let (car_l, car_l_sd) = mean_sd(&field(false, &|t| t.length));
    let (car_w, car_w_sd) = mean_sd(&field(false, &|t| t.width));
    let (truck_l, truck_l_sd) = mean_sd(&field(true, &|t| t.length));
    let (truck_w, _) = mean_sd(&field(true, &|t| t.width));
    let lcs: f64 = tracks().map(|t| t.num_lane_changes() as f64).sum();
    let lc_veh = count(&|t| t.num_lane_changes() > 0);
    let mut thw: Vec<f64> = tracks().map(|t| t.min_thw()).filter(|v| *v > 0.0).collect();
    thw.sort_by(f64::total_cmp);
    let rows = [
        ("vehicles per 901.56 s", 1047.0, n * scale),
        ("direction 1 vehicles", 594.0, dir1 * scale),
        ("direction 2 vehicles", 453.0, dir2 * scale),
        ("truck share", 0.176, if n > 0.0 { trucks / n } else { 0.0 }),
        ("car mean speed (m/s)", 32.8, car_v),
        ("car speed sd (m/s)", 4.9, car_v_sd),
        ("truck mean speed (m/s)", 23.7, truck_v),
        ("truck speed sd (m/s)", 2.0, truck_v_sd),
        ("car length (m)", 4.66, car_l),
        ("car length sd (m)", 0.85, car_l_sd),
        ("car width (m)", 2.00, car_w),
        ("car width sd (m)", 0.17, car_w_sd),
        ("truck length (m)", 13.7, truck_l),
        ("truck length sd (m)", 3.8, truck_l_sd),
        ("truck width (m)", 2.51, truck_w),
        ("lane changes", 139.0, lcs * scale),
        ("vehicles changing lanes", 134.0, lc_veh * scale),
        ("min THW 10 % (s)", 0.56, quantile(&thw, 0.1)),
        ("min THW median (s)", 1.34, quantile(&thw, 0.5)),
        ("min THW 90 % (s)", 5.16, quantile(&thw, 0.9)),
    ];
    rows.into_iter()
        .map(|(s, h, v)| CalibrationRow {
            statistic: s.to_string(),
            highd01: h,
            simulated: v,
        })
        .collect()
}

/// The table as aligned text (statistic, highD 01, simulated, relative error).
pub fn format_calibration_table(rows: &[CalibrationRow]) -> String {
    let mut s = format!(
        "{:<28} {:>10} {:>10} {:>8}\n",
        "statistic", "highD 01", "simulated", "error"
    );
    for r in rows {
        s.push_str(&format!(
            "{:<28} {:>10.3} {:>10.3} {:>7.1}%\n",
            r.statistic,
            r.highd01,
            r.simulated,
            100.0 * r.relative_error()
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_and_moments() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile(&v, 0.5), 3.0);
        assert!((quantile(&v, 0.1) - 1.4).abs() < 1e-12);
        let (m, sd) = mean_sd(&v);
        assert_eq!(m, 3.0);
        assert!((sd - 2.5f64.sqrt()).abs() < 1e-12);
        assert_eq!(mean_sd(&[]), (0.0, 0.0));
    }
}
