//! The lattice search of the reference path (paper eqs. 26–28 and Fig. 8, read as "the
//! vehicle motion space is discretised into all possible movements, and the movement in the
//! valley of the potential field is taken").
//!
//! Every candidate is a lane-change trajectory in the road frame, the classic Frenét-frame
//! lattice of Werling et al. (2010):
//!
//! * lateral `d(t)`: the minimum-jerk quintic from the LCV's lateral position, speed and
//!   acceleration to rest at `d_des + Δd` after `f · T` (then lane keeping), for every
//!   duration fraction `f` and lateral end offset `Δd`;
//! * longitudinal `s(t)`: the quintic from the LCV's position, speed and acceleration to
//!   `(s_des + Δs, v_des + Δv, 0)` at `T`, for every end offset `Δs` and speed offset `Δv`;
//!
//! with `T = steps · dt` the planning window and `(s_des, d_des)`, `v_des` the scenario's
//! destination and desired speed. Each candidate is scored
//!
//! ```text
//! J = K_p ‖p(T) − p_des‖ + K_p · 1 s · |v(T) − v_des|                       (eq. 27 at T)
//!   + (1/T) ∫_0^T [ A Σ_SV E_SV(t)(p(t)) + E_edge(p(t)) ] dt                  (eq. 26)
//!   + K_j ∫_0^T (s⃛² + d⃛²) dt                                                 (comfort)
//! ```
//!
//! with the surrounding vehicles replayed at the candidate's times (so it threads gaps in
//! space–time); a candidate whose box meets a vehicle's box or leaves the road before
//! `T + anticipation` (lane keeping after `T`) is blocked.
//! The least `J` among the unblocked candidates is the valley (with every candidate
//! blocked: the one blocked at the fewest samples, and the path is flagged). Its samples at
//! the scenario's `dt`, plus `extra_steps` of lane keeping so an MPC horizon never runs off
//! the end, are the knots of the [`ReferencePath`].
//!
//! Without surrounding vehicles near its way the nominal candidate (`f = 1`, no offsets)
//! wins: it reaches the destination exactly with the least jerk. That is the human-like
//! S-curve: lateral speed rising from the LCV's own, peaking mid-way, back to zero at the
//! destination.

use cautraj_core::InteractionRisk;
use cautraj_core::Scenario;
use serde::{Deserialize, Serialize};

use super::{
    RefKnot, ReferencePath, SvBox, bounding_half_extents_along, box_energy, state_at,
    validate_scenario,
};
use crate::error::{MpcError, check_param};
use crate::poly::Profile;

/// The end acceleration of the lattice's longitudinal profiles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndAcceleration {
    /// Zero at `T` (the profile ends in steady speed).
    Zero,
    /// Free: the minimum-jerk profile with zero jerk at `T` (default).
    #[default]
    Free,
}

/// Parameters of the lattice search. Every field has a documented default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LatticeConfig {
    /// Lateral durations as fractions of the planning window `T` (each in (0, 1]).
    /// Default `[1.0, 0.85, 0.7]`.
    pub duration_fractions: Vec<f64>,
    /// Lateral end offsets `Δd` from the destination (m). Default `[0, −0.3, 0.3]`.
    pub lateral_offsets: Vec<f64>,
    /// Longitudinal end offsets `Δs` from the destination (m). Default `[0, −5, 5, −10]`.
    pub longitudinal_offsets: Vec<f64>,
    /// End-speed offsets `Δv` from the desired speed (m/s). Default `[0, −2]`.
    pub speed_offsets: Vec<f64>,
    /// End acceleration of the longitudinal profiles. Default free.
    pub end_acceleration: EndAcceleration,
    /// Attraction gain `K_p` of eq. 27. Default 20 (the paper's value).
    pub k_p: f64,
    /// Weight `A` of every surrounding vehicle's field in eq. 26. Default 1.
    pub sv_weight: f64,
    /// Weight of the road-edge repulsion `w_e (exp(−g_lo/λ) + exp(−g_hi/λ))`. Default 5.
    pub edge_weight: f64,
    /// Decay length `λ` of the road-edge repulsion (m). Default 0.5.
    pub edge_decay: f64,
    /// Weight `K_j` of the jerk integral (s⁵/m²). Default 1: a lateral duration 15 %
    /// shorter than the window costs as much as missing the destination by 0.2 m.
    pub jerk_weight: f64,
    /// Inflation of the LCV's box in the body check (m). Default 0: only an overlap of the
    /// boxes blocks a candidate (the human's own trajectory must stay possible).
    pub clearance: f64,
    /// The body check continues this long after `T` (s), so a candidate that would run
    /// into a vehicle right after the window is blocked too. Default 1.
    pub anticipation: f64,
    /// Knots of lane keeping appended after `T`. Default 15 (3 s at 0.2 s).
    pub extra_steps: usize,
}

impl Default for LatticeConfig {
    fn default() -> Self {
        Self {
            duration_fractions: vec![1.0, 0.85, 0.7],
            lateral_offsets: vec![0.0, -0.3, 0.3],
            longitudinal_offsets: vec![0.0, -5.0, 5.0, -10.0],
            speed_offsets: vec![0.0, -2.0],
            end_acceleration: EndAcceleration::Free,
            k_p: 20.0,
            sv_weight: 1.0,
            edge_weight: 5.0,
            edge_decay: 0.5,
            jerk_weight: 1.0,
            clearance: 0.0,
            anticipation: 1.0,
            extra_steps: 15,
        }
    }
}

impl LatticeConfig {
    pub fn validate(&self) -> Result<(), MpcError> {
        let lists = [
            ("lattice.duration_fractions", &self.duration_fractions),
            ("lattice.lateral_offsets", &self.lateral_offsets),
            ("lattice.longitudinal_offsets", &self.longitudinal_offsets),
            ("lattice.speed_offsets", &self.speed_offsets),
        ];
        for (name, v) in lists {
            if v.is_empty() || v.iter().any(|x| !x.is_finite()) {
                return Err(MpcError::Config(format!(
                    "{name} must be a non-empty list of finite numbers"
                )));
            }
        }
        if self
            .duration_fractions
            .iter()
            .any(|&f| !(f > 0.0 && f <= 1.0))
        {
            return Err(MpcError::Config(
                "lattice.duration_fractions must lie in (0, 1]".into(),
            ));
        }
        check_param("lattice.k_p", self.k_p, false)?;
        check_param("lattice.sv_weight", self.sv_weight, false)?;
        check_param("lattice.edge_weight", self.edge_weight, false)?;
        check_param("lattice.edge_decay", self.edge_decay, true)?;
        check_param("lattice.jerk_weight", self.jerk_weight, false)?;
        check_param("lattice.clearance", self.clearance, false)?;
        check_param("lattice.anticipation", self.anticipation, false)?;
        Ok(())
    }
}

/// One candidate trajectory: lateral and longitudinal profiles from the start time.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    lon: Profile,
    lat: Profile,
}

impl Candidate {
    /// `(s, d, ṡ, ḋ)` at `tau` seconds after the start.
    fn at(&self, tau: f64) -> (f64, f64, f64, f64) {
        let (s, d) = (self.lon.at(tau), self.lat.at(tau));
        (s.p, d.p, s.v, d.v)
    }
}

/// Score of one candidate: blocked samples first, then `J`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Score {
    blocked: usize,
    cost: f64,
}

impl Score {
    fn better_than(&self, other: &Score) -> bool {
        (self.blocked, self.cost) < (other.blocked, other.cost)
            && !(self.blocked == other.blocked && self.cost.is_nan())
    }
}

/// The lattice reference path of `scenario` over the risk field `field` (eqs. 26–28).
/// Errors on invalid scenarios or parameters.
pub fn lattice_path(
    scenario: &Scenario,
    cfg: &LatticeConfig,
    field: &dyn InteractionRisk,
) -> Result<ReferencePath, MpcError> {
    cfg.validate()?;
    validate_scenario(scenario)?;
    if scenario.steps == 0 {
        return Err(MpcError::Input("scenario has 0 steps".into()));
    }
    let ego = scenario.ego;
    let dt = scenario.dt;
    let n = scenario.steps;
    let horizon = n as f64 * dt;
    let (s_des, d_des) = scenario.destination;
    let v_des = scenario.desired_speed;
    let lon_start = [ego.s, ego.vs, ego.a_s];
    let lat_start = [ego.d, ego.vd, ego.a_d];

    // the surrounding vehicles at every sample time, with their bounding boxes, once for
    // all candidates
    let n_check = n + (cfg.anticipation / dt).ceil() as usize;
    let sv_at: Vec<Vec<SvBox>> = (1..=n_check)
        .map(|k| {
            let t = ego.t + k as f64 * dt;
            scenario
                .surrounding
                .iter()
                .map(|sv| SvBox::new(state_at(&sv.states, t)))
                .collect()
        })
        .collect();

    let lons: Vec<(Profile, f64)> = cfg
        .longitudinal_offsets
        .iter()
        .flat_map(|&ds| {
            cfg.speed_offsets.iter().map(move |&dv| {
                let v1 = (v_des + dv).max(0.0);
                let p = match cfg.end_acceleration {
                    EndAcceleration::Zero => {
                        Profile::quintic(lon_start, [s_des + ds, v1, 0.0], horizon)
                    }
                    EndAcceleration::Free => {
                        Profile::quintic_free_accel(lon_start, s_des + ds, v1, horizon)
                    }
                };
                (p, v1)
            })
        })
        .collect();
    let lats: Vec<(Profile, f64)> = cfg
        .duration_fractions
        .iter()
        .flat_map(|&f| {
            cfg.lateral_offsets.iter().map(move |&dd| {
                (
                    Profile::quintic(lat_start, [d_des + dd, 0.0, 0.0], f * horizon),
                    d_des + dd,
                )
            })
        })
        .collect();

    let mut best: Option<(Score, Candidate)> = None;
    for &(lon, v_end) in &lons {
        for &(lat, d_end) in &lats {
            let c = Candidate { lon, lat };
            let mut blocked = 0usize;
            let mut field_sum = 0.0;
            for (k, svs) in sv_at.iter().enumerate() {
                let (s, d, vs, vd) = c.at((k + 1) as f64 * dt);
                if vs < 0.0 {
                    blocked += 1;
                    continue;
                }
                let (e, hit) = box_energy(
                    field,
                    svs,
                    scenario.road_edges,
                    (s, d),
                    bounding_half_extents_along(ego.length, ego.width, vs, vd),
                    (
                        cfg.sv_weight,
                        cfg.edge_weight,
                        cfg.edge_decay,
                        cfg.clearance,
                    ),
                );
                blocked += usize::from(hit);
                if k < n {
                    field_sum += e;
                }
            }
            let miss = (s_des - c.lon.at(horizon).p).hypot(d_des - d_end);
            let cost = cfg.k_p * miss
                + cfg.k_p * (v_end - v_des).abs()
                + field_sum / n as f64
                + cfg.jerk_weight * (lon.jerk_integral() + lat.jerk_integral());
            let score = Score { blocked, cost };
            if best.as_ref().is_none_or(|(b, _)| score.better_than(b)) {
                best = Some((score, c));
            }
        }
    }
    let (score, chosen) =
        best.ok_or_else(|| MpcError::Reference("the lattice has no candidate".into()))?;

    let mut knots = Vec::with_capacity(n + cfg.extra_steps + 1);
    let mut arc = 0.0;
    let mut prev = (ego.s, ego.d);
    for k in 0..=n + cfg.extra_steps {
        let tau = k as f64 * dt;
        let (s, d, vs, vd) = chosen.at(tau);
        if k > 0 {
            arc += (s - prev.0).hypot(d - prev.1);
        }
        prev = (s, d);
        knots.push(RefKnot {
            t: ego.t + tau,
            arc,
            x: s,
            y: d,
            phi: vd.atan2(vs),
            v: vs.hypot(vd),
            energy: None,
        });
    }
    if knots.windows(2).any(|w| w[1].arc <= w[0].arc) {
        return Err(MpcError::Reference(
            "the chosen trajectory stands still (the desired speed is too low for the window)"
                .into(),
        ));
    }
    ReferencePath::from_knots(knots, true, score.blocked == 0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use cautraj_core::{SvTrajectory, VehicleState};
    use cautraj_risk::InteractionStrength;

    fn car(t: f64, s: f64, d: f64, vs: f64) -> VehicleState {
        VehicleState {
            t,
            s,
            d,
            vs,
            vd: 0.0,
            a_s: 0.0,
            a_d: 0.0,
            length: 4.5,
            width: 1.8,
            lane: 2,
        }
    }

    fn scenario(surrounding: Vec<SvTrajectory>) -> Scenario {
        Scenario {
            ego: car(10.0, 0.0, 0.0, 25.0),
            destination: (125.0, 3.5),
            desired_speed: 25.0,
            steps: 25,
            dt: 0.2,
            surrounding,
            road_edges: (-1.75, 5.25),
        }
    }

    #[test]
    fn free_road_gives_the_minimum_jerk_s_curve_to_the_destination() {
        let field = InteractionStrength::default();
        let p = lattice_path(&scenario(vec![]), &LatticeConfig::default(), &field).unwrap();
        assert!(p.reached && p.collision_free);
        let k = p.knots();
        assert_eq!(k.len(), 26 + 15);
        // at the destination at T with the desired speed and no lateral motion
        let end = k[25];
        assert!((end.x - 125.0).abs() < 1e-9 && (end.y - 3.5).abs() < 1e-9);
        assert!((end.v - 25.0).abs() < 1e-9 && end.phi.abs() < 1e-9);
        // lateral speed starts at zero, peaks mid-way at 1.875 D / T, ends at zero
        let vy = |kn: &RefKnot| kn.v * kn.phi.sin();
        assert!(vy(&k[0]).abs() < 1e-12);
        let peak = k.iter().map(vy).fold(0.0, f64::max);
        assert!((vy(&k[12]) - peak).abs() < 0.05 && (peak - 1.875 * 3.5 / 5.0).abs() < 0.02);
        // lane keeping after T
        assert!(k[26..].iter().all(|kn| (kn.y - 3.5).abs() < 1e-9));
    }

    #[test]
    fn a_slow_leader_in_the_original_lane_moves_the_plan() {
        let field = InteractionStrength::default();
        let cfg = LatticeConfig::default();
        // FO 30 m ahead at 14 m/s: the nominal S-curve is still beside the original lane
        // when the LCV reaches it
        let fo: Vec<VehicleState> = (0..=60)
            .map(|k| {
                let t = 10.0 + k as f64 * 0.2;
                car(t, 30.0 + 14.0 * (t - 10.0), 0.0, 14.0)
            })
            .collect();
        let overlaps = |p: &ReferencePath| {
            p.knots()[..=25].iter().any(|kn| {
                let o = state_at(&fo, kn.t);
                (kn.x - o.s).abs() < 4.5 && (kn.y - o.d).abs() < 1.8
            })
        };
        let free = lattice_path(&scenario(vec![]), &cfg, &field).unwrap();
        assert!(
            overlaps(&free),
            "the test needs a nominal path that meets FO"
        );
        let sc = scenario(vec![SvTrajectory {
            role: "fo".into(),
            states: fo.clone(),
        }]);
        let p = lattice_path(&sc, &cfg, &field).unwrap();
        assert!(p.collision_free);
        assert!(!overlaps(&p));
        assert_ne!(p.knots()[10], free.knots()[10]);
    }

    #[test]
    fn bad_settings_and_scenarios_are_errors() {
        let field = InteractionStrength::default();
        let cfg = LatticeConfig {
            duration_fractions: vec![1.5],
            ..LatticeConfig::default()
        };
        assert!(lattice_path(&scenario(vec![]), &cfg, &field).is_err());
        let cfg = LatticeConfig {
            speed_offsets: vec![],
            ..LatticeConfig::default()
        };
        assert!(cfg.validate().is_err());
        let mut sc = scenario(vec![]);
        sc.steps = 0;
        assert!(lattice_path(&sc, &LatticeConfig::default(), &field).is_err());
        let mut sc = scenario(vec![]);
        sc.destination.0 = -5.0;
        assert!(lattice_path(&sc, &LatticeConfig::default(), &field).is_err());
    }
}
