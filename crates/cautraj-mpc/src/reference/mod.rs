//! Reference paths for the MPC (paper eqs. 26–28, Fig. 8): the potential field `E_sum` of
//! the surrounding vehicles, the road edges and the destination, searched for its "valley".
//!
//! Two searches share one result type, [`ReferencePath`] (knots joined by natural cubic
//! splines in the arc length, time-stamped so the MPC can sample it at `t + iΔt`):
//!
//! * [`lattice`] (default): the motion space discretised into candidate lane-change
//!   trajectories (minimum-jerk quintic polynomials in the road frame, of several lateral
//!   durations, end offsets and end speeds); the candidate with the least potential along
//!   its way plus comfort cost is the valley;
//! * [`greedy`]: a step-by-step search that takes the least-potential heading at every step
//!   (the earlier reading of the paper; it leads close to a straight chord to the
//!   destination because the attraction `K_p ‖p − p_des‖` dominates).
//!
//! Coordinates are the road frame (`x = s`, `y = d`) of the box centre the scenario gives.

pub mod greedy;
pub mod lattice;

use cautraj_core::InteractionRisk;
use cautraj_core::{Scenario, VehicleState};
use serde::{Deserialize, Serialize};

use crate::error::{MpcError, check_state};
use crate::spline::CubicSpline;

pub use greedy::{GreedyConfig, greedy_path};
pub use lattice::{LatticeConfig, lattice_path};

/// Which search gives the reference path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReferenceKind {
    /// Candidate quintic trajectories scored on the potential field ([`lattice`]).
    #[default]
    Lattice,
    /// Least-potential heading step by step ([`greedy`]).
    Greedy,
}

/// Settings of the reference path: which search, and each search's parameters.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReferenceConfig {
    pub kind: ReferenceKind,
    pub lattice: LatticeConfig,
    pub greedy: GreedyConfig,
}

impl ReferenceConfig {
    pub fn validate(&self) -> Result<(), MpcError> {
        self.lattice.validate()?;
        self.greedy.validate()
    }
}

/// Checks what every reference search reads of a scenario: a valid LCV state, a finite
/// destination ahead of it, a positive desired speed and step, ordered road edges, and
/// surrounding vehicles with at least one valid state each.
pub fn validate_scenario(scenario: &Scenario) -> Result<(), MpcError> {
    let ego = scenario.ego;
    check_state(&ego)?;
    let bad = |m: &str| Err(MpcError::Reference(m.to_string()));
    let (xd, yd) = scenario.destination;
    if !xd.is_finite() || !yd.is_finite() {
        return bad("destination is not finite");
    }
    if xd <= ego.s {
        return bad("destination is not ahead of the LCV");
    }
    if !(scenario.desired_speed.is_finite() && scenario.desired_speed > 0.0) {
        return bad("desired speed must be finite and > 0");
    }
    if !(scenario.dt.is_finite() && scenario.dt > 0.0) {
        return bad("dt must be finite and > 0");
    }
    let (edge_lo, edge_hi) = scenario.road_edges;
    if !(edge_lo.is_finite() && edge_hi.is_finite() && edge_lo < edge_hi) {
        return bad("road edges must be finite with min < max");
    }
    for sv in &scenario.surrounding {
        if sv.states.is_empty() {
            return Err(MpcError::Reference(format!(
                "surrounding vehicle `{}` has no state",
                sv.role
            )));
        }
        for st in &sv.states {
            check_state(st)
                .map_err(|e| MpcError::Input(format!("surrounding vehicle `{}`: {e}", sv.role)))?;
        }
    }
    Ok(())
}

/// A surrounding vehicle at one sample time with the half-extents of its turned box's
/// axis-aligned bounding box, computed once for all the candidate poses checked against it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct SvBox {
    pub state: VehicleState,
    pub half: (f64, f64),
}

impl SvBox {
    pub(crate) fn new(state: VehicleState) -> Self {
        Self {
            half: bounding_half_extents(state.length, state.width, state.heading()),
            state,
        }
    }
}

/// The repulsive part of `E_sum` at one pose `(x, y)` of the LCV's box, whose bounding
/// half-extents are `ego_half`: eq. 26 over the surrounding vehicles `svs` (weight `A`
/// each) plus the road-edge repulsion `w_e (exp(−g_lo/λ) + exp(−g_hi/λ))` of the gaps
/// between the box and the edges; and whether the box (inflated by `clearance`) meets a
/// vehicle's box or leaves the road (the test of [`boxes_may_overlap`]).
/// `weights` = `(A, w_e, λ, clearance)`.
pub(crate) fn box_energy(
    field: &dyn InteractionRisk,
    svs: &[SvBox],
    edges: (f64, f64),
    (qx, qy): (f64, f64),
    (ex, ey): (f64, f64),
    (sv_weight, edge_weight, edge_decay, clearance): (f64, f64, f64, f64),
) -> (f64, bool) {
    let mut e = 0.0;
    let mut blocked = false;
    for sv in svs {
        let o = &sv.state;
        e += sv_weight * field.potential(o, qx, qy);
        let (c, d) = sv.half;
        blocked |= (qx - o.s).abs() < ex + c + clearance && (qy - o.d).abs() < ey + d + clearance;
    }
    let gap_lo = qy - ey - edges.0;
    let gap_hi = edges.1 - qy - ey;
    blocked |= gap_lo < 0.0 || gap_hi < 0.0;
    e += edge_weight
        * ((-gap_lo.max(0.0) / edge_decay).exp() + (-gap_hi.max(0.0) / edge_decay).exp());
    (e, blocked)
}

/// The reference path of `scenario` over the risk field `field` with the configured search.
pub fn reference_path(
    scenario: &Scenario,
    cfg: &ReferenceConfig,
    field: &dyn InteractionRisk,
) -> Result<ReferencePath, MpcError> {
    match cfg.kind {
        ReferenceKind::Lattice => lattice_path(scenario, &cfg.lattice, field),
        ReferenceKind::Greedy => greedy_path(scenario, &cfg.greedy, field),
    }
}

/// One point of a reference path.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RefKnot {
    /// Time at which the LCV is planned to be here (s).
    pub t: f64,
    /// Arc length (cumulative chord length) from the start (m).
    pub arc: f64,
    pub x: f64,
    pub y: f64,
    /// Heading at this point (rad; the greedy search: of the step that led here).
    pub phi: f64,
    /// Reference speed (m/s).
    pub v: f64,
    /// `E_sum` at this point; `None` for the start point, which was not chosen, and for
    /// the lattice's knots (it scores whole candidates).
    pub energy: Option<f64>,
}

/// A reference state for the MPC: `[x_ref, y_ref, v_ref, φ_ref]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RefState {
    pub x: f64,
    pub y: f64,
    pub v: f64,
    pub phi: f64,
}

/// A reference path: knots of a valley search and the natural cubic splines `x(σ)`, `y(σ)`
/// through them in the cumulative chord length `σ`; `φ_ref = atan2(y', x')`.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferencePath {
    knots: Vec<RefKnot>,
    sx: CubicSpline,
    sy: CubicSpline,
    /// Whether the path reaches the destination.
    pub reached: bool,
    /// Whether the path keeps clear of every vehicle body and inside the road.
    pub collision_free: bool,
}

impl ReferencePath {
    /// The path through `knots` (at least two, strictly increasing arc length and time).
    pub fn from_knots(
        knots: Vec<RefKnot>,
        reached: bool,
        collision_free: bool,
    ) -> Result<Self, MpcError> {
        if knots
            .windows(2)
            .any(|w| w[1].t.partial_cmp(&w[0].t) != Some(std::cmp::Ordering::Greater))
        {
            return Err(MpcError::Reference(
                "reference knots must have increasing times".into(),
            ));
        }
        let arcs: Vec<f64> = knots.iter().map(|k| k.arc).collect();
        let xs: Vec<f64> = knots.iter().map(|k| k.x).collect();
        let ys: Vec<f64> = knots.iter().map(|k| k.y).collect();
        let sx = CubicSpline::natural(&arcs, &xs)?;
        let sy = CubicSpline::natural(&arcs, &ys)?;
        Ok(Self {
            knots,
            sx,
            sy,
            reached,
            collision_free,
        })
    }
    pub fn knots(&self) -> &[RefKnot] {
        &self.knots
    }
    /// Total arc length of the knots (m).
    pub fn length(&self) -> f64 {
        self.knots.last().map_or(0.0, |k| k.arc)
    }
    /// `(x_ref(σ), y_ref(σ))`; straight continuation beyond the ends.
    pub fn position(&self, arc: f64) -> (f64, f64) {
        (self.sx.eval(arc), self.sy.eval(arc))
    }
    /// `φ_ref(σ) = atan2(y'(σ), x'(σ))`.
    pub fn heading(&self, arc: f64) -> f64 {
        self.sy.derivative(arc).atan2(self.sx.derivative(arc))
    }
    /// Curvature `κ(σ) = (x' y'' − y' x'') / (x'² + y'²)^{3/2}`.
    pub fn curvature(&self, arc: f64) -> f64 {
        let (_, dx, ddx) = self.sx.eval_all(arc);
        let (_, dy, ddy) = self.sy.eval_all(arc);
        let n = (dx * dx + dy * dy).powf(1.5);
        if n > 0.0 {
            (dx * ddy - dy * ddx) / n
        } else {
            0.0
        }
    }
    /// `v_ref(σ)`: linear between knots, constant beyond the ends.
    pub fn speed(&self, arc: f64) -> f64 {
        self.interp_knots(arc, |k| k.arc, |k| k.v)
    }
    /// The reference state at arc length `σ`.
    pub fn state_at_arc(&self, arc: f64) -> RefState {
        let (x, y) = self.position(arc);
        RefState {
            x,
            y,
            v: self.speed(arc),
            phi: self.heading(arc),
        }
    }
    /// Arc length planned at time `t` (linear between knots; beyond the last knot the path
    /// continues at the last speed, before the first it is 0).
    pub fn arc_at_time(&self, t: f64) -> f64 {
        let last = self.knots[self.knots.len() - 1];
        if t > last.t {
            return last.arc + last.v * (t - last.t);
        }
        self.interp_knots(t, |k| k.t, |k| k.arc)
    }
    /// The reference state planned for time `t`.
    pub fn state_at_time(&self, t: f64) -> RefState {
        self.state_at_arc(self.arc_at_time(t))
    }
    /// `n` reference states for an MPC horizon: at arc lengths `σ0 + k · speed · dt`,
    /// `k = 1..=n`, each with the path's own `v_ref` and `φ_ref`.
    pub fn horizon(&self, start_arc: f64, speed: f64, dt: f64, n: usize) -> Vec<RefState> {
        (1..=n)
            .map(|k| self.state_at_arc(start_arc + k as f64 * speed.max(0.0) * dt))
            .collect()
    }
    /// Arc length of the point of the path nearest to `(x, y)` (search over the knot
    /// segments, then a few Newton steps on the spline).
    pub fn project(&self, x: f64, y: f64) -> f64 {
        let mut best = (f64::INFINITY, 0.0);
        for w in self.knots.windows(2) {
            let (ax, ay, bx, by) = (w[0].x, w[0].y, w[1].x, w[1].y);
            let (ux, uy) = (bx - ax, by - ay);
            let len2 = ux * ux + uy * uy;
            let u = if len2 > 0.0 {
                (((x - ax) * ux + (y - ay) * uy) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let (px, py) = (ax + u * ux, ay + u * uy);
            let d2 = (px - x).powi(2) + (py - y).powi(2);
            if d2 < best.0 {
                best = (d2, w[0].arc + u * (w[1].arc - w[0].arc));
            }
        }
        let mut arc = best.1;
        for _ in 0..3 {
            let (fx, dx, ddx) = self.sx.eval_all(arc);
            let (fy, dy, ddy) = self.sy.eval_all(arc);
            let g = (fx - x) * dx + (fy - y) * dy;
            let h = dx * dx + dy * dy + (fx - x) * ddx + (fy - y) * ddy;
            if h <= 0.0 {
                break;
            }
            arc = (arc - g / h).clamp(0.0, self.length());
        }
        arc
    }

    fn interp_knots(
        &self,
        at: f64,
        key: impl Fn(&RefKnot) -> f64,
        val: impl Fn(&RefKnot) -> f64,
    ) -> f64 {
        let k = &self.knots;
        let p = k.partition_point(|kn| key(kn) <= at);
        if p == 0 {
            return val(&k[0]);
        }
        if p >= k.len() {
            return val(&k[k.len() - 1]);
        }
        let (a, b) = (&k[p - 1], &k[p]);
        let span = key(b) - key(a);
        if span <= 0.0 {
            return val(b);
        }
        let u = (at - key(a)) / span;
        val(a) + u * (val(b) - val(a))
    }
}

/// The state of a replayed vehicle at time `t`: linear interpolation between its samples,
/// constant-velocity extrapolation beyond them. `states` must be non-empty and sorted by t.
pub fn state_at(states: &[VehicleState], t: f64) -> VehicleState {
    let p = states.partition_point(|s| s.t <= t);
    let extrapolate = |s: &VehicleState| {
        let dt = t - s.t;
        VehicleState {
            t,
            s: s.s + s.vs * dt,
            d: s.d + s.vd * dt,
            ..*s
        }
    };
    if p == 0 {
        return extrapolate(&states[0]);
    }
    if p >= states.len() {
        return extrapolate(&states[states.len() - 1]);
    }
    let (a, b) = (&states[p - 1], &states[p]);
    let span = b.t - a.t;
    let u = if span > 0.0 { (t - a.t) / span } else { 1.0 };
    let l = |x: f64, y: f64| x + u * (y - x);
    VehicleState {
        t,
        s: l(a.s, b.s),
        d: l(a.d, b.d),
        vs: l(a.vs, b.vs),
        vd: l(a.vd, b.vd),
        a_s: l(a.a_s, b.a_s),
        a_d: l(a.a_d, b.a_d),
        length: l(a.length, b.length),
        width: l(a.width, b.width),
        lane: if u < 0.5 { a.lane } else { b.lane },
    }
}

/// Half extents `(along s, along d)` of the axis-aligned box bounding a `length × width`
/// rectangle turned by `heading`.
pub fn bounding_half_extents(length: f64, width: f64, heading: f64) -> (f64, f64) {
    let (sn, cs) = heading.sin_cos();
    let (sn, cs) = (sn.abs(), cs.abs());
    (
        0.5 * length * cs + 0.5 * width * sn,
        0.5 * length * sn + 0.5 * width * cs,
    )
}

/// [`bounding_half_extents`] of a box heading along the velocity `(vs, vd)`, without
/// trigonometry: `|cos φ| = |vs| / v`, `|sin φ| = |vd| / v` (heading 0 at rest, as
/// `atan2(0, 0)` gives).
pub fn bounding_half_extents_along(length: f64, width: f64, vs: f64, vd: f64) -> (f64, f64) {
    let v = vs.hypot(vd);
    let (sn, cs) = if v > 0.0 {
        (vd.abs() / v, vs.abs() / v)
    } else {
        (0.0, 1.0)
    };
    (
        0.5 * length * cs + 0.5 * width * sn,
        0.5 * length * sn + 0.5 * width * cs,
    )
}

/// Whether two turned boxes can overlap (their bounding boxes do; conservative).
pub fn boxes_may_overlap(
    (x1, y1, l1, w1, h1): (f64, f64, f64, f64, f64),
    (x2, y2, l2, w2, h2): (f64, f64, f64, f64, f64),
    clearance: f64,
) -> bool {
    let (a, b) = bounding_half_extents(l1, w1, h1);
    let (c, d) = bounding_half_extents(l2, w2, h2);
    (x1 - x2).abs() < a + c + clearance && (y1 - y2).abs() < b + d + clearance
}
