//! Simulation configuration: geometry, demand, driver populations (serde, documented defaults).

use serde::{Deserialize, Serialize};

use crate::SimError;
use crate::reactive::{DriverBehaviour, ReactiveConfig};

/// A normal distribution truncated by clamping to `[min, max]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Dist {
    pub mean: f64,
    pub sd: f64,
    pub min: f64,
    pub max: f64,
}

impl Dist {
    pub const fn new(mean: f64, sd: f64, min: f64, max: f64) -> Self {
        Dist { mean, sd, min, max }
    }
    /// Value for a standard-normal draw `z`.
    pub fn at(&self, z: f64) -> f64 {
        (self.mean + self.sd * z).clamp(self.min, self.max)
    }
    fn check(&self, name: &str) -> Result<(), SimError> {
        let ok = [self.mean, self.sd, self.min, self.max]
            .iter()
            .all(|v| v.is_finite())
            && self.sd >= 0.0
            && self.min <= self.max;
        if ok {
            Ok(())
        } else {
            Err(SimError::Config(format!(
                "{name}: need finite mean/sd/min/max with sd >= 0 and min <= max"
            )))
        }
    }
}

/// Parameters of one vehicle class (cars or trucks).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassConfig {
    /// Vehicle length (m), the bbox extent along x.
    pub length: Dist,
    /// Vehicle width (m), the bbox extent along y.
    pub width: Dist,
    /// IDM desired speed v0 (m/s).
    pub desired_speed: Dist,
    /// IDM desired time headway T (s).
    pub time_headway: Dist,
    /// IDM minimum gap s0 (m).
    pub min_gap: Dist,
    /// IDM maximum acceleration a (m/s²).
    pub accel: Dist,
    /// IDM comfortable deceleration b (m/s²).
    pub decel: Dist,
    /// MOBIL politeness p.
    pub politeness: Dist,
    /// MOBIL switching threshold Δa_th (m/s²).
    pub threshold: Dist,
    /// MOBIL keep-right bias a_bias (m/s²): added to the threshold of a change to the left,
    /// subtracted from that of a change to the right.
    pub keep_right_bias: Dist,
    /// Driver's mean lane-change duration (s), the duration of the lateral profile.
    pub lc_duration: Dist,
}

/// Full simulator configuration. `SimConfig::default()` is calibrated against highD 01.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SimConfig {
    /// Recorded duration (s); highD 01 lasts 901.56 s.
    pub duration_s: f64,
    /// Length of the recorded section (m).
    pub section_length: f64,
    /// Simulated road upstream of the section, where vehicles enter and settle (m).
    pub upstream_length: f64,
    /// Simulated road downstream of the section, so that vehicles leaving the section keep
    /// reacting to their leaders (m).
    pub downstream_length: f64,
    /// Simulated time before frame 1 so that the section is populated (s).
    pub warmup_s: f64,
    /// Lanes per carriageway (2–4).
    pub lanes: usize,
    /// Upper-carriageway markings (image y, ascending, `lanes + 1` values); `None` = highD 01
    /// for 2 lanes, or generated with `lane_width` otherwise.
    pub upper_markings: Option<Vec<f64>>,
    /// Lower-carriageway markings, same rules.
    pub lower_markings: Option<Vec<f64>>,
    /// Lane width used when markings are generated (m).
    pub lane_width: f64,
    /// Demand of direction 1 (upper, −x) and direction 2 (lower, +x) in vehicles per hour.
    pub flow_veh_h: [f64; 2],
    /// Cowan M3 arrivals per lane: share of bunched vehicles (arriving in car following).
    pub bunched_share: f64,
    /// Headway of a bunched arrival at the upstream edge (s); it enters when the gap allows.
    pub bunched_headway_s: f64,
    /// Minimum headway of a free arrival (s), the shift of the exponential.
    pub min_headway_s: f64,
    /// Share of trucks among entering vehicles.
    pub truck_share: f64,
    /// Relative entry weight of each lane for cars, rightmost lane first (resized to `lanes`
    /// by repeating the last value).
    pub car_lane_weights: Vec<f64>,
    /// Relative entry weight of each lane for trucks, rightmost first.
    pub truck_lane_weights: Vec<f64>,
    pub car: ClassConfig,
    pub truck: ClassConfig,
    /// Safe deceleration of MOBIL: the new follower must not need to brake harder (m/s²).
    pub safe_decel: f64,
    /// Physical braking limit (m/s²).
    pub max_decel: f64,
    /// Minimum time after the end of a lane change before the next decision (s).
    pub lc_cooldown_s: f64,
    /// Interval between two MOBIL decisions of one driver (s).
    pub decision_interval_s: f64,
    /// Per-manoeuvre log-normal spread of the lane-change duration around the driver's mean.
    pub lc_duration_jitter: f64,
    /// Lateral lane-keeping wander amplitude range (m) and period range (s).
    pub wander_amplitude: [f64; 2],
    pub wander_period: [f64; 2],
    /// Standard deviation of the lateral offset from the lane centre a driver settles to (m).
    pub lane_offset_sd: f64,
    /// Metadata written to recordingMeta.
    pub location_id: u32,
    pub speed_limit: Option<f64>,
    pub month: String,
    pub week_day: String,
    pub start_time: String,
    /// How lane changers drive during stages 1 and 2 (`leader-only`, the default, or
    /// `reactive`). Left out of the serialised configuration when leader-only, so that
    /// leader-only files are byte for byte those of a simulator without the field.
    #[serde(skip_serializing_if = "DriverBehaviour::is_leader_only")]
    pub behaviour: DriverBehaviour,
    /// Parameters of the reactive behaviour (left out when they are the defaults).
    #[serde(skip_serializing_if = "ReactiveConfig::is_default")]
    pub reactive: ReactiveConfig,
}

impl Default for SimConfig {
    /// Calibrated against highD 01 (see [`crate::calibration_table`]; docs/SIMULATOR.md
    /// lists the table).
    fn default() -> Self {
        SimConfig {
            duration_s: 901.56,
            section_length: 420.0,
            upstream_length: 400.0,
            downstream_length: 150.0,
            warmup_s: 60.0,
            lanes: 2,
            upper_markings: None,
            lower_markings: None,
            lane_width: 3.9,
            flow_veh_h: [2400.0, 1775.0],
            bunched_share: 0.65,
            bunched_headway_s: 0.5,
            min_headway_s: 1.0,
            truck_share: 0.176,
            car_lane_weights: vec![0.3, 0.7],
            truck_lane_weights: vec![0.93, 0.07],
            car: ClassConfig {
                length: Dist::new(4.66, 0.85, 3.2, 7.0),
                width: Dist::new(2.0, 0.17, 1.6, 2.45),
                desired_speed: Dist::new(39.0, 4.0, 26.0, 60.0),
                time_headway: Dist::new(0.85, 0.4, 0.25, 2.5),
                min_gap: Dist::new(2.0, 0.5, 1.0, 4.0),
                accel: Dist::new(1.5, 0.3, 0.8, 2.5),
                decel: Dist::new(2.5, 0.5, 1.5, 4.0),
                politeness: Dist::new(0.3, 0.15, 0.0, 0.8),
                threshold: Dist::new(1.05, 0.2, 0.2, 2.0),
                keep_right_bias: Dist::new(0.35, 0.1, 0.05, 0.6),
                lc_duration: Dist::new(5.2, 1.1, 3.0, 8.0),
            },
            truck: ClassConfig {
                length: Dist::new(13.9, 4.4, 6.0, 20.0),
                width: Dist::new(2.51, 0.08, 2.3, 2.6),
                desired_speed: Dist::new(24.8, 2.2, 20.0, 30.0),
                time_headway: Dist::new(1.5, 0.5, 0.6, 3.5),
                min_gap: Dist::new(3.0, 0.7, 2.0, 5.0),
                accel: Dist::new(0.6, 0.15, 0.3, 1.0),
                decel: Dist::new(1.5, 0.3, 1.0, 2.5),
                politeness: Dist::new(0.5, 0.15, 0.1, 0.9),
                threshold: Dist::new(0.5, 0.1, 0.2, 0.8),
                keep_right_bias: Dist::new(0.4, 0.1, 0.2, 0.8),
                lc_duration: Dist::new(6.0, 1.0, 4.0, 8.0),
            },
            safe_decel: 3.0,
            max_decel: 9.0,
            lc_cooldown_s: 4.0,
            decision_interval_s: 0.4,
            lc_duration_jitter: 0.1,
            wander_amplitude: [0.02, 0.1],
            wander_period: [15.0, 40.0],
            lane_offset_sd: 0.08,
            location_id: 2,
            speed_limit: None,
            month: "09.2017".into(),
            week_day: "Tue".into(),
            start_time: "08:38".into(),
            behaviour: DriverBehaviour::LeaderOnly,
            reactive: ReactiveConfig::default(),
        }
    }
}

/// highD recording 01: upper markings (direction 1).
pub const HIGHD01_UPPER: [f64; 3] = [8.51, 12.59, 16.43];
/// highD recording 01: lower markings (direction 2).
pub const HIGHD01_LOWER: [f64; 3] = [21.00, 24.96, 28.80];

impl SimConfig {
    /// Parses a (partial) JSON configuration — missing fields take their defaults — and
    /// validates it.
    pub fn from_json(text: &str) -> Result<SimConfig, SimError> {
        let cfg: SimConfig = serde_json::from_str(text)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Number of recorded frames at 25 Hz.
    pub fn num_frames(&self) -> u32 {
        (self.duration_s * crate::FRAME_RATE as f64).round() as u32
    }

    /// The markings actually used: (upper, lower), each `lanes + 1` ascending values.
    pub fn markings(&self) -> (Vec<f64>, Vec<f64>) {
        let n = self.lanes;
        let gen_upper = || {
            (0..=n)
                .map(|k| HIGHD01_UPPER[0] + k as f64 * self.lane_width)
                .collect::<Vec<_>>()
        };
        let upper = match &self.upper_markings {
            Some(m) => m.clone(),
            None if n == 2 => HIGHD01_UPPER.to_vec(),
            None => gen_upper(),
        };
        let lower = match &self.lower_markings {
            Some(m) => m.clone(),
            None if n == 2 => HIGHD01_LOWER.to_vec(),
            None => {
                // keep highD 01's median width (21.00 − 16.43)
                let start =
                    upper.last().copied().unwrap_or(0.0) + (HIGHD01_LOWER[0] - HIGHD01_UPPER[2]);
                (0..=n)
                    .map(|k| start + k as f64 * self.lane_width)
                    .collect()
            }
        };
        (upper, lower)
    }

    /// Checks every value; the simulator refuses invalid configurations instead of panicking.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |m: &str| Err(SimError::Config(m.to_string()));
        if !(2..=4).contains(&self.lanes) {
            return bad("lanes must be 2, 3 or 4");
        }
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !pos(self.duration_s) || self.duration_s > 24.0 * 3600.0 {
            return bad("duration_s must be positive (at most one day)");
        }
        if !pos(self.section_length) || !pos(self.upstream_length) || !pos(self.downstream_length) {
            return bad("section/upstream/downstream lengths must be positive");
        }
        if !(self.warmup_s.is_finite() && self.warmup_s >= 0.0) {
            return bad("warmup_s must be >= 0");
        }
        if !self
            .flow_veh_h
            .iter()
            .all(|f| f.is_finite() && *f >= 0.0 && *f <= 20000.0)
        {
            return bad("flow_veh_h must be in [0, 20000]");
        }
        let arrivals_ok = (0.0..0.95).contains(&self.bunched_share)
            && self.bunched_headway_s.is_finite()
            && self.bunched_headway_s > 0.0
            && self.min_headway_s.is_finite()
            && self.min_headway_s >= 0.0;
        if !arrivals_ok {
            return bad(
                "need bunched_share in [0, 0.95), bunched_headway_s > 0, min_headway_s >= 0",
            );
        }
        if !(0.0..=1.0).contains(&self.truck_share) {
            return bad("truck_share must be in [0, 1]");
        }
        for (name, w) in [
            ("car_lane_weights", &self.car_lane_weights),
            ("truck_lane_weights", &self.truck_lane_weights),
        ] {
            if w.is_empty()
                || w.iter().any(|x| !x.is_finite() || *x < 0.0)
                || w.iter().sum::<f64>() <= 0.0
            {
                return bad(&format!(
                    "{name}: need non-negative weights with a positive sum"
                ));
            }
        }
        for (cname, c) in [("car", &self.car), ("truck", &self.truck)] {
            for (n, d) in [
                ("length", &c.length),
                ("width", &c.width),
                ("desired_speed", &c.desired_speed),
                ("time_headway", &c.time_headway),
                ("min_gap", &c.min_gap),
                ("accel", &c.accel),
                ("decel", &c.decel),
                ("politeness", &c.politeness),
                ("threshold", &c.threshold),
                ("keep_right_bias", &c.keep_right_bias),
                ("lc_duration", &c.lc_duration),
            ] {
                d.check(&format!("{cname}.{n}"))?;
            }
            if c.length.min <= 0.5 || c.width.min <= 0.5 || c.desired_speed.min <= 1.0 {
                return bad(&format!(
                    "{cname}: sizes and desired speeds must be positive"
                ));
            }
            if c.time_headway.min <= 0.05
                || c.min_gap.min < 0.5
                || c.accel.min <= 0.05
                || c.decel.min <= 0.05
            {
                return bad(&format!("{cname}: IDM parameters must be positive"));
            }
            if c.lc_duration.min < 1.0 || c.lc_duration.max > 20.0 {
                return bad(&format!("{cname}: lc_duration must lie in [1, 20] s"));
            }
        }
        if !pos(self.safe_decel) || !pos(self.max_decel) || self.max_decel < self.safe_decel {
            return bad("need 0 < safe_decel <= max_decel");
        }
        let timing_ok = self.lc_cooldown_s.is_finite()
            && self.lc_cooldown_s >= 0.0
            && pos(self.decision_interval_s);
        if !timing_ok {
            return bad("lc_cooldown_s must be >= 0 and decision_interval_s > 0");
        }
        if !(self.lc_duration_jitter.is_finite() && (0.0..=1.0).contains(&self.lc_duration_jitter))
        {
            return bad("lc_duration_jitter must be in [0, 1]");
        }
        let rng_ok =
            |r: [f64; 2]| r[0].is_finite() && r[1].is_finite() && 0.0 <= r[0] && r[0] <= r[1];
        if !rng_ok(self.wander_amplitude)
            || !rng_ok(self.wander_period)
            || self.wander_period[0] <= 1.0
        {
            return bad("wander ranges must be ascending, non-negative, periods > 1 s");
        }
        if self.wander_amplitude[1] > 0.3 || !(0.0..=0.3).contains(&self.lane_offset_sd) {
            return bad("wander amplitude and lane offset sd must be at most 0.3 m");
        }
        if let Some(v) = self.speed_limit
            && !pos(v)
        {
            return bad("speed_limit must be positive when given");
        }
        let (up, lo) = self.markings();
        for (name, m) in [("upper_markings", &up), ("lower_markings", &lo)] {
            if m.len() != self.lanes + 1 {
                return bad(&format!(
                    "{name}: need lanes + 1 = {} values",
                    self.lanes + 1
                ));
            }
            if m.iter().any(|v| !v.is_finite() || *v < 0.0)
                || m.windows(2).any(|w| w[1] - w[0] < 3.0)
            {
                return bad(&format!("{name}: need ascending values at least 3 m apart"));
            }
        }
        if lo[0] <= up[self.lanes] {
            return bad("lower markings must lie below (larger y than) the upper markings");
        }
        self.reactive.validate()?;
        let maxw = self.car.width.max.max(self.truck.width.max);
        let minlane = up
            .windows(2)
            .chain(lo.windows(2))
            .map(|w| w[1] - w[0])
            .fold(f64::INFINITY, f64::min);
        if maxw + 2.0 * (self.wander_amplitude[1] + 2.5 * self.lane_offset_sd) >= minlane {
            return bad("vehicles (width plus lateral wander) must fit in the narrowest lane");
        }
        Ok(())
    }

    /// Lane weights resized to the number of lanes (last value repeated).
    pub(crate) fn lane_weights(&self, truck: bool) -> Vec<f64> {
        let w = if truck {
            &self.truck_lane_weights
        } else {
            &self.car_lane_weights
        };
        (0..self.lanes)
            .map(|k| w.get(k).or(w.last()).copied().unwrap_or(1.0))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_and_matches_highd01() {
        let c = SimConfig::default();
        c.validate().unwrap();
        let (u, l) = c.markings();
        assert_eq!(u, HIGHD01_UPPER.to_vec());
        assert_eq!(l, HIGHD01_LOWER.to_vec());
        assert_eq!(c.num_frames(), 22539);
    }

    #[test]
    fn generated_markings_for_more_lanes() {
        for lanes in [3, 4] {
            let c = SimConfig {
                lanes,
                ..SimConfig::default()
            };
            c.validate().unwrap();
            let (u, l) = c.markings();
            assert_eq!(u.len(), lanes + 1);
            assert_eq!(l.len(), lanes + 1);
            assert!(l[0] > u[lanes]);
        }
    }

    #[test]
    fn invalid_configs_are_refused() {
        let bad = [
            SimConfig {
                lanes: 5,
                ..SimConfig::default()
            },
            SimConfig {
                duration_s: f64::NAN,
                ..SimConfig::default()
            },
            SimConfig {
                truck_share: 1.5,
                ..SimConfig::default()
            },
            SimConfig {
                upper_markings: Some(vec![1.0, 2.0, 3.0]),
                ..SimConfig::default()
            },
            SimConfig {
                car_lane_weights: vec![],
                ..SimConfig::default()
            },
        ];
        for c in bad {
            assert!(matches!(c.validate(), Err(SimError::Config(_))));
        }
    }

    #[test]
    fn config_round_trips_through_json() {
        let c = SimConfig::default();
        let s = serde_json::to_string(&c).unwrap();
        let back: SimConfig = serde_json::from_str(&s).unwrap();
        assert_eq!(back, c);
        let partial = SimConfig::from_json("{\"lanes\": 3}").unwrap();
        assert_eq!(partial.lanes, 3);
        assert!(matches!(
            SimConfig::from_json("{\"lanes\": 9}"),
            Err(SimError::Config(_))
        ));
        assert!(matches!(
            SimConfig::from_json("{\"lanes\": "),
            Err(SimError::Json(_))
        ));
    }
}
