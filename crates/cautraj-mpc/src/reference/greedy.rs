//! The greedy potential-field search (paper eqs. 26–28, Fig. 8).
//!
//! ```text
//! E_sum(p, t) = Σ_SV A · E_SV(t)(p) + E_edge(p) + K_p ‖p − p_des‖          (eqs. 26–28)
//! ```
//!
//! From the LCV's current point the search steps forward in time (the scenario's `dt`),
//! moving `v·dt` along one of `n` candidate headings within `±φ̇_max dt` of the current
//! heading (and within `±φ_max` of the road direction), and keeps the candidate with the
//! least `E_sum`: the "valley" of the field. Surrounding vehicles are evaluated at the time
//! the LCV reaches the candidate (replayed from the scenario, constant velocity past its
//! end), so the path threads gaps in space–time. Candidates whose box (inflated by a
//! clearance) would overlap a surrounding vehicle's box or leave the road get an infinite
//! potential: the paper's field is unbounded at a vehicle's body. Once the destination is
//! passed longitudinally the attraction point moves ahead along the destination's lateral
//! position (lane keeping) for a few more steps, so an MPC horizon never runs off the end.
//!
//! The points are joined by the splines of [`ReferencePath`]; `v_ref` ramps from the LCV's
//! speed to the desired speed with a bounded acceleration.
//!
//! With the paper's `K_p = 20` the attraction dominates the vehicles' fields, so away from
//! other vehicles the path is close to the straight chord from the start to the
//! destination: its lateral speed jumps to the chord's at the first step.

use cautraj_core::InteractionRisk;
use cautraj_core::{Scenario, SvTrajectory, VehicleState};
use serde::{Deserialize, Serialize};

use super::{
    RefKnot, ReferencePath, SvBox, bounding_half_extents, box_energy, boxes_may_overlap, state_at,
    validate_scenario,
};
use crate::error::{MpcError, check_param};

/// Parameters of the reference-path search. Every field has a documented default.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GreedyConfig {
    /// Attraction gain `K_p` of eq. 27. Default 20 (the paper's value).
    pub k_p: f64,
    /// Weight `A` of every surrounding vehicle's field in eq. 26 (the field's own peak is
    /// 1 for the Gaussian). Default 1: with `K_p = 20` the path deviates from the direct
    /// line by about `A |∂E/∂d| / K_p` radians, a degree or two beside a vehicle.
    pub sv_weight: f64,
    /// Weight of the road-edge repulsion `w_e (exp(−g_lo/λ) + exp(−g_hi/λ))`, `g` the gaps
    /// between the LCV's box and the edges. Default 5.
    pub edge_weight: f64,
    /// Decay length `λ` of the road-edge repulsion (m). Default 0.5.
    pub edge_decay: f64,
    /// Largest heading relative to the road direction (rad). Default 0.15.
    pub max_heading: f64,
    /// Largest heading change per second (rad/s). Default 0.3.
    pub max_heading_rate: f64,
    /// Number of candidate headings per step (odd keeps "straight on"). Default 15.
    pub candidates: usize,
    /// Acceleration bound of the speed ramp to the desired speed (m/s²). Default 1.
    pub accel: f64,
    /// Deceleration tried when no candidate at the ramp speed is clear (m/s²); the search
    /// tries one and two times this value. Default 3.
    pub brake: f64,
    /// A candidate is clear when, besides its own box, the boxes reached by holding its
    /// heading and speed for this long (s) meet no surrounding vehicle (a time-to-collision
    /// check, so the search brakes before a gap closes rather than after). Default 1.5.
    pub anticipation: f64,
    /// After the destination, the attraction point lies this many seconds of travel ahead
    /// (at least 10 m) at the destination's lateral position. Default 1.
    pub lookahead: f64,
    /// Steps appended after the destination is passed. Default 15 (3 s at 0.2 s).
    pub extra_steps: usize,
    /// Upper bound on the number of search steps. Default 600.
    pub max_steps: usize,
    /// Inflation of the LCV's box in the body check (m). Default 0.1.
    pub clearance: f64,
}

impl Default for GreedyConfig {
    fn default() -> Self {
        Self {
            k_p: 20.0,
            sv_weight: 1.0,
            edge_weight: 5.0,
            edge_decay: 0.5,
            max_heading: 0.15,
            max_heading_rate: 0.3,
            candidates: 15,
            accel: 1.0,
            brake: 3.0,
            anticipation: 1.5,
            lookahead: 1.0,
            extra_steps: 15,
            max_steps: 600,
            clearance: 0.1,
        }
    }
}

impl GreedyConfig {
    pub fn validate(&self) -> Result<(), MpcError> {
        check_param("reference.k_p", self.k_p, false)?;
        check_param("reference.sv_weight", self.sv_weight, false)?;
        check_param("reference.edge_weight", self.edge_weight, false)?;
        check_param("reference.edge_decay", self.edge_decay, true)?;
        check_param("reference.max_heading", self.max_heading, true)?;
        check_param("reference.max_heading_rate", self.max_heading_rate, false)?;
        check_param("reference.accel", self.accel, true)?;
        check_param("reference.brake", self.brake, false)?;
        check_param("reference.anticipation", self.anticipation, false)?;
        check_param("reference.lookahead", self.lookahead, true)?;
        check_param("reference.clearance", self.clearance, false)?;
        if self.candidates == 0 {
            return Err(MpcError::Config("reference.candidates must be >= 1".into()));
        }
        if self.max_steps == 0 {
            return Err(MpcError::Config("reference.max_steps must be >= 1".into()));
        }
        Ok(())
    }
}

/// Evaluates the candidates of one step (eqs. 26–28 plus the body and road checks).
struct Probe<'a> {
    cfg: &'a GreedyConfig,
    field: &'a dyn InteractionRisk,
    surrounding: &'a [SvTrajectory],
    /// The surrounding vehicles at `t_next`.
    svs: &'a [SvBox],
    ego: &'a VehicleState,
    edges: (f64, f64),
    target: (f64, f64),
    t_next: f64,
    dt: f64,
    v_next: f64,
}

type Candidate = (f64, f64, f64, f64); // (E_sum, heading, x, y)

/// The least-energy candidates of one step: clear (free now and ahead), free, any.
struct Best {
    clear: Option<Candidate>,
    free: Option<Candidate>,
    soft: Option<Candidate>,
}

impl Probe<'_> {
    /// `E_sum` at `(qx, qy)` with heading `h`, and whether the box is blocked.
    fn energy(&self, qx: f64, qy: f64, h: f64) -> (f64, bool) {
        let cfg = self.cfg;
        // eq. 27
        let attraction = cfg.k_p * (qx - self.target.0).hypot(qy - self.target.1);
        // eqs. 26, 28
        let (e, blocked) = box_energy(
            self.field,
            self.svs,
            self.edges,
            (qx, qy),
            bounding_half_extents(self.ego.length, self.ego.width, h),
            (
                cfg.sv_weight,
                cfg.edge_weight,
                cfg.edge_decay,
                cfg.clearance,
            ),
        );
        (attraction + e, blocked)
    }

    /// Whether holding heading `h` and speed `v_next` from `(qx, qy)` stays clear of every
    /// surrounding vehicle for `anticipation` seconds.
    fn clear_ahead(&self, qx: f64, qy: f64, h: f64) -> bool {
        let steps = (self.cfg.anticipation / self.dt).ceil() as usize;
        let (sn, cs) = h.sin_cos();
        (1..=steps).all(|m| {
            let tau = m as f64 * self.dt;
            let (px, py) = (qx + self.v_next * tau * cs, qy + self.v_next * tau * sn);
            self.surrounding.iter().all(|sv| {
                let o = state_at(&sv.states, self.t_next + tau);
                !boxes_may_overlap(
                    (px, py, self.ego.length, self.ego.width, h),
                    (o.s, o.d, o.length, o.width, o.heading()),
                    self.cfg.clearance,
                )
            })
        })
    }

    /// The least-energy clear, free and unrestricted candidates.
    fn best(&self, x: f64, y: f64, phi: f64, step: f64, dphi: f64) -> Best {
        let n = self.cfg.candidates;
        let mut clear: Option<Candidate> = None;
        let mut free: Option<Candidate> = None;
        let mut soft: Option<Candidate> = None;
        for i in 0..n {
            let frac = if n == 1 {
                0.0
            } else {
                2.0 * i as f64 / (n - 1) as f64 - 1.0
            };
            let h = (phi + frac * dphi).clamp(-self.cfg.max_heading, self.cfg.max_heading);
            let qx = x + step * h.cos();
            let qy = y + step * h.sin();
            let (e, blocked) = self.energy(qx, qy, h);
            if soft.is_none_or(|b| e < b.0) {
                soft = Some((e, h, qx, qy));
            }
            if blocked {
                continue;
            }
            if free.is_none_or(|b| e < b.0) {
                free = Some((e, h, qx, qy));
            }
            if clear.is_none_or(|b| e < b.0) && self.clear_ahead(qx, qy, h) {
                clear = Some((e, h, qx, qy));
            }
        }
        Best { clear, free, soft }
    }
}

/// The greedy reference path over the field `field` (eqs. 26–28). Errors on invalid
/// scenarios (non-finite or non-positive values, a destination not ahead, empty SV
/// trajectories) or parameters.
pub fn greedy_path(
    scenario: &Scenario,
    cfg: &GreedyConfig,
    field: &dyn InteractionRisk,
) -> Result<ReferencePath, MpcError> {
    cfg.validate()?;
    validate_scenario(scenario)?;
    let ego = scenario.ego;
    let (xd, yd) = scenario.destination;
    let (edge_lo, edge_hi) = scenario.road_edges;

    let dt = scenario.dt;
    let dphi = cfg.max_heading_rate * dt;
    let mut svs: Vec<SvBox> = Vec::with_capacity(scenario.surrounding.len());

    let mut t = ego.t;
    let (mut x, mut y) = (ego.s, ego.d);
    let mut phi = ego.heading().clamp(-cfg.max_heading, cfg.max_heading);
    let mut v = ego.vs.hypot(ego.vd);
    let mut knots = vec![RefKnot {
        t,
        arc: 0.0,
        x,
        y,
        phi,
        v,
        energy: None,
    }];
    let mut reached = false;
    let mut collision_free = true;
    let mut after = 0usize;

    for _ in 0..cfg.max_steps {
        let t_next = t + dt;
        svs.clear();
        svs.extend(
            scenario
                .surrounding
                .iter()
                .map(|sv| SvBox::new(state_at(&sv.states, t_next))),
        );
        let dv = (scenario.desired_speed - v).clamp(-cfg.accel * dt, cfg.accel * dt);
        let speeds = [
            v + dv,
            (v - cfg.brake * dt).max(0.0),
            (v - 2.0 * cfg.brake * dt).max(0.0),
        ];
        // the first speed with a clear candidate; else the hardest braking with a free
        // one; else the least-energy candidate at the ramp speed (collision flagged)
        let mut chosen = None;
        let mut free_any = None;
        let mut fallback = None;
        for &v_next in &speeds {
            let step = 0.5 * (v + v_next) * dt;
            let target = if reached {
                (x + (v_next * cfg.lookahead).max(10.0), yd)
            } else {
                (xd, yd)
            };
            let probe = Probe {
                cfg,
                field,
                surrounding: &scenario.surrounding,
                svs: &svs,
                ego: &ego,
                edges: (edge_lo, edge_hi),
                target,
                t_next,
                dt,
                v_next,
            };
            let best = probe.best(x, y, phi, step, dphi);
            if fallback.is_none() {
                fallback = best.soft.map(|c| (c, v_next));
            }
            if let Some(c) = best.free {
                free_any = Some((c, v_next));
            }
            if let Some(c) = best.clear {
                chosen = Some((c, v_next));
                break;
            }
        }
        let ((e, h, qx, qy), v_next) = match chosen.or(free_any) {
            Some(c) => c,
            None => {
                collision_free = false;
                fallback.expect("at least one candidate")
            }
        };
        let arc = knots[knots.len() - 1].arc + (qx - x).hypot(qy - y);
        t = t_next;
        x = qx;
        y = qy;
        phi = h;
        v = v_next;
        knots.push(RefKnot {
            t,
            arc,
            x,
            y,
            phi,
            v,
            energy: Some(e),
        });
        if reached {
            after += 1;
            if after >= cfg.extra_steps {
                break;
            }
        } else if x >= xd {
            reached = true;
            if cfg.extra_steps == 0 {
                break;
            }
        }
    }

    ReferencePath::from_knots(knots, reached, collision_free)
}
