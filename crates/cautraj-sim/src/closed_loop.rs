//! Closed-loop evaluation of a lane-change planner inside reacting traffic.
//!
//! A recorded (or simulated) lane change is re-driven from its stage-2 start `t_s` to the
//! end of its window (`t_e + 1 s`, or the lateral settling when that comes later): a
//! [`Planner`] is in charge of the LCV and re-plans every
//! 0.2 s from the closed-loop state; the surrounding vehicles (FO, FT, BT and, when the
//! whole [`Recording`] is given, every vehicle of the LCV's carriageway that comes near it)
//! are *replayed humans*: they follow their recorded trajectories until the planned LCV
//! would make that recorded motion unsafe, and from then on the simulator's IDM driver
//! drives them (the pattern of the NGSIM replay environments and of nuPlan's reactive
//! agents). Everything is deterministic: no step draws random numbers.
//!
//! **Handover rule** (a gap rule). At every integration sub-step (25 Hz) each replayed
//! vehicle F looks for its leader: the nearest vehicle ahead (by box centre) that shares a
//! lane with it, a vehicle occupying every lane its box overlaps laterally. F hands over,
//! for good, when that leader is the LCV or a vehicle that has already handed over, and
//! the bumper gap is both below F's IDM desired gap `s* = s0 + max(0, v T + v Δv / (2 √(a b)))`
//! and smaller than the recorded gap between the same two vehicles at the same time (by
//! more than [`ClosedLoopConfig::gap_tolerance`]; infinite when the leader was not ahead of
//! F in a shared lane in the recording). The second condition makes the rule blame the
//! planner only: a recorded driver who accepted a short gap to the human LCV keeps
//! replaying as long as the planned LCV leaves at least that gap, so a planner that
//! reproduces the human trajectory never causes a handover.
//!
//! **Handed-over drivers** use the simulator's improved IDM with the calibrated class
//! means of [`SimConfig::default`] (time headway, minimum gap, acceleration, comfortable
//! deceleration; class from the recording, else by length), the speed at the handover as
//! desired speed (as the NGSIM replay environments do), accelerations clamped to
//! `[−max_decel, a]`, integrated at 25 Hz like the simulator. They keep their recorded path:
//! the lateral position follows the recorded `d` as a function of `s`, so only the speed
//! reacts (no MOBIL lane changes: a handed-over vehicle changing lanes would change the
//! roles of the case).
//!
//! **Re-planning.** At `t_k = t_s + 0.2 k` the planner gets a [`Scenario`]: the LCV's
//! closed-loop state (box centre, road frame; heading and yaw rate follow from `vd`, `vs`,
//! `a_d`), the caller's [`Goal`] (destination, desired speed, road edges), and FO/FT/BT: the
//! recorded future for those still replaying, a constant-velocity prediction from the
//! current state for those that handed over. Before the goal's arrival time (the human's
//! `t_e`) `steps` runs up to it, as in the open-loop evaluation; from then on the
//! destination slides ahead along its lateral position (lane keeping,
//! [`ClosedLoopConfig::destination_lead_s`] of travel ahead) and `steps` runs to the end of
//! the run. The same slide keeps the destination ahead should the LCV reach it early. A
//! configured look-ahead caps `steps`. The planner is asked for the first
//! [`ClosedLoopConfig::plan_steps`] steps of that plan only ([`Planner::plan_prefix`]: the
//! MPCs stop their receding horizon early, with the same steps). The LCV then advances to
//! the plan's second step (`t_k + 0.2 s`): the planner's own rollout, no separate vehicle model; position and
//! velocity are the step's box centre (`x`, `y`, `vs`, `vd`), the acceleration the plan's
//! velocity change to its third step. If a re-plan
//! fails, the previous plan's next step is used (counted); with no plan left the case
//! fails.
//!
//! **Metrics** ([`CaseMetrics`]) follow nuPlan's closed-loop metrics where they exist:
//! collisions classified as in `no_ego_at_fault_collisions`, the time to collision of
//! `time_to_collision_within_bound`, the progress ratio of `ego_progress_along_expert_route`,
//! the bounds of `ego_is_comfortable`; plus lane-change completion, handovers and the
//! handed-over vehicles' braking and interaction strength. The human-likeness deviations
//! of the open-loop evaluation are left to its own code (the run's [`ClosedLoopRun::lcv`]
//! against [`ClosedLoopRun::human`]), so both judge a trajectory the same way.
//!
//! Geometry: boxes are axis-aligned in the road frame (as the datasets' boxes and the
//! simulator's collision check are).

use cautraj_core::{
    InteractionRisk, Lane, LaneChange, Plan, PlanStep, Planner, Recording, Role, SAMPLE_DT,
    Scenario, Stage, SvTrajectory, VehicleClass, VehicleState,
};
use serde::{Deserialize, Serialize};

use crate::SimError;
use crate::config::SimConfig;
use crate::driver::{Driver, idm};

/// IDM parameters of a handed-over driver (the desired speed is its speed at the handover).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandoverDriver {
    /// Desired time headway T (s).
    pub time_headway: f64,
    /// Minimum gap s0 (m).
    pub min_gap: f64,
    /// Maximum acceleration a (m/s²).
    pub accel: f64,
    /// Comfortable deceleration b (m/s²).
    pub decel: f64,
}

/// nuPlan's `time_to_collision_within_bound` settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TtcConfig {
    /// A sample with TTC below this counts as "below the bound" (s); nuPlan: 0.95.
    pub threshold: f64,
    /// Projection horizon (s); nuPlan: 3.
    pub horizon: f64,
    /// Projection step (s); nuPlan: 0.1.
    pub step: f64,
}

impl Default for TtcConfig {
    fn default() -> Self {
        Self {
            threshold: 0.95,
            horizon: 3.0,
            step: 0.1,
        }
    }
}

/// The bounds of nuPlan's `ego_is_comfortable` (its default configuration).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ComfortLimits {
    /// Longitudinal acceleration bounds (m/s²): nuPlan −4.05 and 2.40.
    pub min_lon_accel: f64,
    pub max_lon_accel: f64,
    /// |lateral acceleration| (m/s²): 4.89.
    pub max_abs_lat_accel: f64,
    /// |jerk vector| (m/s³): 8.37.
    pub max_abs_jerk: f64,
    /// |longitudinal jerk| (m/s³): 4.13.
    pub max_abs_lon_jerk: f64,
    /// |yaw rate| (rad/s): 0.95.
    pub max_abs_yaw_rate: f64,
    /// |yaw acceleration| (rad/s²): 1.93.
    pub max_abs_yaw_accel: f64,
}

impl Default for ComfortLimits {
    fn default() -> Self {
        Self {
            min_lon_accel: -4.05,
            max_lon_accel: 2.40,
            max_abs_lat_accel: 4.89,
            max_abs_jerk: 8.37,
            max_abs_lon_jerk: 4.13,
            max_abs_yaw_rate: 0.95,
            max_abs_yaw_accel: 1.93,
        }
    }
}

/// Settings of the closed loop (serde; every field has a documented default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClosedLoopConfig {
    /// Caps the seconds of plan asked for at each re-plan (`None`: up to the goal's arrival
    /// time, then to the end of the run). The LCV only ever applies the first step, so for a
    /// receding-horizon planner a short look-ahead saves time; a planner that plans to
    /// arrive within `steps` must not be capped.
    pub lookahead_s: Option<f64>,
    /// Steps of each re-plan asked for ([`Planner::plan_prefix`]): the LCV applies the
    /// first and keeps the others as the fallback should later re-plans fail (at least 2;
    /// the problem posed is unchanged, a receding-horizon planner just stops early).
    pub plan_steps: usize,
    /// Integration sub-steps per 0.2 s step (5: the simulator's 25 Hz).
    pub substeps: usize,
    /// With a recording: vehicles of the LCV's carriageway whose centre comes within this
    /// distance along `s` of the recorded LCV during the run take part (m).
    pub neighbourhood_m: f64,
    /// Handed-over cars and trucks.
    pub car: HandoverDriver,
    pub truck: HandoverDriver,
    /// Without a vehicle class (cases read without their recording), vehicles longer than
    /// this are trucks (m).
    pub truck_length: f64,
    /// Braking limit of a handed-over driver (m/s²; the simulator's `max_decel`).
    pub max_decel: f64,
    /// A handed-over vehicle braking harder than this counts as hard braking (m/s²; the
    /// simulator's MOBIL safe deceleration).
    pub hard_braking: f64,
    /// The closed-loop gap must fall this far below the recorded one to hand over (m): a
    /// guard against rounding, not a behavioural parameter.
    pub gap_tolerance: f64,
    /// After the goal's arrival time, or once the LCV has reached the destination, the
    /// destination given to the planner lies this many seconds of travel ahead (at least
    /// `destination_lead_m`) at the destination's lateral position.
    pub destination_lead_s: f64,
    pub destination_lead_m: f64,
    /// Speeds at or below this count as stopped (m/s); nuPlan: 0.05.
    pub stopped_speed: f64,
    /// nuPlan's progress threshold: when the human advances less than this, the progress
    /// ratio is 1 (m).
    pub progress_threshold_m: f64,
    /// The extractor's completion fallback: lateral speed towards the target lane below
    /// this ends the lane change when the box never fits the lane (m/s).
    pub completion_lateral_speed: f64,
    pub ttc: TtcConfig,
    pub comfort: ComfortLimits,
}

impl Default for ClosedLoopConfig {
    /// Handover drivers: the class means of the calibrated [`SimConfig::default`].
    fn default() -> Self {
        let sim = SimConfig::default();
        let driver = |c: &crate::ClassConfig| HandoverDriver {
            time_headway: c.time_headway.mean,
            min_gap: c.min_gap.mean,
            accel: c.accel.mean,
            decel: c.decel.mean,
        };
        Self {
            lookahead_s: None,
            plan_steps: 2,
            substeps: 5,
            neighbourhood_m: 200.0,
            car: driver(&sim.car),
            truck: driver(&sim.truck),
            truck_length: sim.car.length.max,
            max_decel: sim.max_decel,
            hard_braking: sim.safe_decel,
            gap_tolerance: 1e-3,
            destination_lead_s: 1.0,
            destination_lead_m: 10.0,
            stopped_speed: 0.05,
            progress_threshold_m: 2.0,
            completion_lateral_speed: 0.1,
            ttc: TtcConfig::default(),
            comfort: ComfortLimits::default(),
        }
    }
}

impl ClosedLoopConfig {
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |m: &str| Err(SimError::Config(format!("closed loop: {m}")));
        let pos = |x: f64| x.is_finite() && x > 0.0;
        if let Some(l) = self.lookahead_s
            && !(l.is_finite() && l >= SAMPLE_DT)
        {
            return bad("lookahead_s must be at least 0.2 s");
        }
        if self.plan_steps < 2 {
            return bad("plan_steps must be at least 2");
        }
        if self.substeps == 0 || self.substeps > 100 {
            return bad("substeps must be in 1..=100");
        }
        for d in [&self.car, &self.truck] {
            if ![d.time_headway, d.min_gap, d.accel, d.decel]
                .into_iter()
                .all(pos)
            {
                return bad("handover driver parameters must be finite and > 0");
            }
        }
        if ![
            self.neighbourhood_m,
            self.truck_length,
            self.max_decel,
            self.hard_braking,
            self.destination_lead_s,
            self.destination_lead_m,
            self.ttc.threshold,
            self.ttc.horizon,
            self.ttc.step,
        ]
        .into_iter()
        .all(pos)
        {
            return bad("distances, limits and TTC settings must be finite and > 0");
        }
        if ![
            self.gap_tolerance,
            self.stopped_speed,
            self.progress_threshold_m,
            self.completion_lateral_speed,
        ]
        .into_iter()
        .all(|x| x.is_finite() && x >= 0.0)
        {
            return bad("tolerances and thresholds must be finite and >= 0");
        }
        let c = &self.comfort;
        if ![
            -c.min_lon_accel,
            c.max_lon_accel,
            c.max_abs_lat_accel,
            c.max_abs_jerk,
            c.max_abs_lon_jerk,
            c.max_abs_yaw_rate,
            c.max_abs_yaw_accel,
        ]
        .into_iter()
        .all(pos)
        {
            return bad("comfort bounds must be finite, min_lon_accel < 0 < the others");
        }
        Ok(())
    }
}

/// What the planner is asked to reach (road frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Goal {
    pub destination: (f64, f64),
    /// When the destination is to be reached (s, recording time).
    pub arrival: f64,
    pub desired_speed: f64,
    /// Lateral road edges (min d, max d).
    pub road_edges: (f64, f64),
}

impl Goal {
    /// The goal of an open-loop planning problem: its destination, desired speed and road
    /// edges, arrival at its last step (`ego.t + steps dt`). With the planning window of a
    /// case this is the open-loop evaluation's goal, whatever end that window has.
    pub fn from_scenario(sc: &Scenario) -> Goal {
        Goal {
            destination: sc.destination,
            arrival: sc.ego.t + sc.steps as f64 * sc.dt,
            desired_speed: sc.desired_speed,
            road_edges: sc.road_edges,
        }
    }
    /// The goal at the end of stage 2: the LCV's recorded position and speed at `t_e` (last
    /// stage-2 sample), arrival at `t_e`, road edges the outer markings of the original and
    /// target lanes (the planning window that ends at `t_e`).
    pub fn from_case(lc: &LaneChange) -> Result<Goal, SimError> {
        let bad = |m: &str| SimError::ClosedLoop {
            case: lc.id.to_string(),
            reason: m.to_string(),
        };
        let r = lc.stage_range(Stage::Two);
        let last = if r.is_empty() {
            None
        } else {
            lc.role(Role::Lc).get(r.end - 1)
        }
        .ok_or_else(|| bad("no stage-2 sample"))?;
        let (lo, hi) = lc.road_edges();
        if !(last.s.is_finite() && last.d.is_finite() && last.vs.is_finite() && last.vs > 0.0) {
            return Err(bad("the LCV's state at t_e is not usable as a goal"));
        }
        if !(lo.is_finite() && hi.is_finite() && hi > lo) {
            return Err(bad("lane markings are not usable road edges"));
        }
        Ok(Goal {
            destination: (last.s, last.d),
            arrival: last.t,
            desired_speed: last.vs,
            road_edges: (lo, hi),
        })
    }
}

/// How a collision of the LCV with another vehicle happened (nuPlan's collision types).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CollisionKind {
    /// The LCV was (close to) standing.
    StoppedEgo,
    /// The other vehicle was (close to) standing.
    StoppedTrack,
    /// The other vehicle's centre lies in the 60° cone behind the LCV's centre.
    ActiveRear,
    /// The LCV's front bumper touches the other box.
    ActiveFront,
    /// Anything else: side contact.
    ActiveLateral,
}

/// First contact of the LCV's box with one vehicle (a vehicle is counted once).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CollisionEvent {
    pub t: f64,
    pub vehicle: u32,
    pub role: Option<Role>,
    pub kind: CollisionKind,
    /// nuPlan's rule: front and stopped-track collisions, and lateral ones while the LCV's
    /// box is not inside a single lane (changing lanes), are the LCV's fault.
    pub at_fault: bool,
    /// |Δv| between the two vehicles at the contact (m/s).
    pub delta_v: f64,
}

/// A vehicle handing over from its recording to the IDM driver.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Handover {
    pub t: f64,
    /// Id of the leader that triggered it (the LCV's id, or a handed-over vehicle's).
    pub leader: u32,
    /// Closed-loop gap, desired gap s* and recorded gap at the handover (m).
    pub gap: f64,
    pub desired_gap: f64,
    pub recorded_gap: Option<f64>,
    /// Hardest IDM acceleration after the handover (m/s², negative = braking).
    pub min_accel: f64,
}

/// One vehicle other than the LCV, at the run's samples (`None` = not present).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleTrace {
    pub id: u32,
    pub role: Option<Role>,
    pub handover: Option<Handover>,
    pub closed_loop: Vec<Option<VehicleState>>,
    pub replay: Vec<Option<VehicleState>>,
}

/// The nuPlan-style and human-likeness metrics of one closed-loop run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CaseMetrics {
    /// Vehicles the LCV touched, and those of them at the LCV's fault.
    pub collisions: usize,
    pub at_fault_collisions: usize,
    /// Minimum time to collision over the run samples (s; `None`: no projected collision
    /// within the horizon at any sample), seconds with TTC below the threshold, and whether
    /// the minimum stays at or above it (nuPlan `time_to_collision_within_bound`).
    pub min_ttc: Option<f64>,
    pub time_below_ttc: f64,
    pub ttc_within_bound: bool,
    /// Minimum bumper gap to a laterally overlapping vehicle (m; negative = overlap).
    pub min_gap: Option<f64>,
    /// Progress along `s` from `t_s` to the end of the run (m), the human's, and their
    /// ratio (1 when the human advances less than the threshold).
    pub progress: f64,
    pub human_progress: f64,
    pub progress_ratio: f64,
    /// Comfort over the run (body frame, finite differences of the 5 Hz velocities):
    /// longitudinal acceleration range, max |lateral acceleration|, max |jerk|, max
    /// |longitudinal jerk|, max |yaw rate|, max |yaw acceleration|; all within nuPlan's bounds.
    pub min_lon_accel: f64,
    pub max_lon_accel: f64,
    pub max_abs_lat_accel: f64,
    pub max_abs_jerk: f64,
    pub max_abs_lon_jerk: f64,
    pub max_abs_yaw_rate: f64,
    pub max_abs_yaw_accel: f64,
    pub comfortable: bool,
    /// The lane change completes as the extractor defines it: once the LCV's centre is in
    /// the target lane, the first sample with the box inside that lane, else the first with
    /// lateral speed towards it below the threshold. Its time after `t_s`, and the human's
    /// by the same rule (`t_e − t_s` when the completion lies inside the run).
    pub lane_change_completed: bool,
    pub completion_time: Option<f64>,
    pub human_completion_time: Option<f64>,
    /// Vehicles that handed over (all, and FO/FT/BT among them), the hardest braking of a
    /// handed-over vehicle (m/s², ≥ 0) and how many braked harder than the limit.
    pub handovers: usize,
    pub sv_handovers: usize,
    pub max_handover_braking: f64,
    pub hard_braking: usize,
    /// Interaction strength of the LCV with FO/FT/BT: max over the run, and max over stage 3
    /// (the outcome `y` of the paper, closed loop).
    pub max_is: f64,
    pub y: f64,
    /// Re-plans that failed (the previous plan's next step was used) and the planners' own
    /// solver fallbacks summed over all re-plans.
    pub replan_failures: usize,
    pub plan_fallbacks: usize,
    /// Number of re-plans.
    pub replans: usize,
}

/// Everything a closed-loop (or replay) run produces.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClosedLoopRun {
    pub id: String,
    /// Sample times `t_s, t_s + 0.2, …` to the end of the case's window.
    pub times: Vec<f64>,
    /// The LCV in the closed loop and as recorded.
    pub lcv: Vec<VehicleState>,
    pub human: Vec<VehicleState>,
    pub vehicles: Vec<VehicleTrace>,
    pub collisions: Vec<CollisionEvent>,
    pub metrics: CaseMetrics,
}

/// One lane change to run closed loop: the case, optionally its whole recording (then every
/// nearby vehicle takes part), and the goal given to the planner.
#[derive(Debug, Clone, Copy)]
pub struct ClosedLoopCase<'a> {
    pub case: &'a LaneChange,
    pub recording: Option<&'a Recording>,
    pub goal: Goal,
}

impl<'a> ClosedLoopCase<'a> {
    /// The case alone (FO, FT and BT react), with [`Goal::from_case`].
    pub fn new(case: &'a LaneChange) -> Result<Self, SimError> {
        Ok(Self {
            case,
            recording: None,
            goal: Goal::from_case(case)?,
        })
    }
    /// Another goal, e.g. [`Goal::from_scenario`] of the case's planning window.
    pub fn with_goal(mut self, goal: Goal) -> Self {
        self.goal = goal;
        self
    }
    /// Every vehicle of the LCV's carriageway near it takes part (the recording must be the
    /// one the case was cut from).
    pub fn with_recording(mut self, recording: &'a Recording) -> Self {
        self.recording = Some(recording);
        self
    }
    /// The planner drives the LCV.
    pub fn run(
        &self,
        planner: &dyn Planner,
        risk: &dyn InteractionRisk,
        cfg: &ClosedLoopConfig,
    ) -> Result<ClosedLoopRun, SimError> {
        simulate_case(self, Some(planner), risk, cfg)
    }
    /// The open-loop replay through the same machinery: the LCV follows its recording, so
    /// nobody hands over and the metrics are those of the human lane change.
    pub fn replay(
        &self,
        risk: &dyn InteractionRisk,
        cfg: &ClosedLoopConfig,
    ) -> Result<ClosedLoopRun, SimError> {
        simulate_case(self, None, risk, cfg)
    }
}

/// Bit mask of the lanes a box overlaps laterally.
fn lane_mask(lanes: &[Lane], st: &VehicleState) -> u64 {
    let (lo, hi) = (st.right_edge(), st.left_edge());
    lanes
        .iter()
        .enumerate()
        .filter(|(_, l)| lo < l.d_left && hi > l.d_right)
        .fold(0, |m, (i, _)| m | (1u64 << i))
}

/// Id of the lane holding the box centre, if any.
fn lane_of(lanes: &[Lane], d: f64) -> Option<i32> {
    lanes
        .iter()
        .find(|l| d >= l.d_right && d < l.d_left)
        .map(|l| l.id)
}

/// Cubic Hermite interpolation of position (with the velocities as slopes), linear for the
/// rest, at fraction `u` of the interval `h` between two states.
fn hermite(a: &VehicleState, b: &VehicleState, u: f64, h: f64, t: f64) -> VehicleState {
    let (u2, u3) = (u * u, u * u * u);
    let (h00, h10, h01, h11) = (
        2.0 * u3 - 3.0 * u2 + 1.0,
        u3 - 2.0 * u2 + u,
        -2.0 * u3 + 3.0 * u2,
        u3 - u2,
    );
    let pos =
        |p0: f64, v0: f64, p1: f64, v1: f64| h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1;
    let lin = |x: f64, y: f64| x + u * (y - x);
    VehicleState {
        t,
        s: pos(a.s, a.vs, b.s, b.vs),
        d: pos(a.d, a.vd, b.d, b.vd),
        vs: lin(a.vs, b.vs),
        vd: lin(a.vd, b.vd),
        a_s: lin(a.a_s, b.a_s),
        a_d: lin(a.a_d, b.a_d),
        length: a.length,
        width: a.width,
        lane: if u < 0.5 { a.lane } else { b.lane },
    }
}

/// A recorded 5 Hz trajectory at any time inside it: the sample itself on the grid, Hermite
/// interpolation between two consecutive samples, `None` outside it or across a gap.
fn record_at(rec: &[VehicleState], t: f64) -> Option<VehicleState> {
    let first = rec.first()?.t;
    let x = (t - first) / SAMPLE_DT;
    let last = (rec.len() - 1) as f64;
    const EPS: f64 = 1e-6;
    if x < -EPS || x > last + EPS {
        return None;
    }
    let on_grid = |k: usize, at: f64| (rec[k].t - at).abs() < 0.25 * SAMPLE_DT;
    let k = x.round();
    if (x - k).abs() < EPS {
        let k = k as usize;
        return on_grid(k, t).then_some(rec[k]);
    }
    let k = x.floor() as usize;
    let t_k = first + k as f64 * SAMPLE_DT;
    (on_grid(k, t_k) && on_grid(k + 1, t_k + SAMPLE_DT))
        .then(|| hermite(&rec[k], &rec[k + 1], x - k as f64, SAMPLE_DT, t))
}

/// Lateral position of a recorded path at longitudinal position `s` and its slope `dd/ds`.
fn path_d(rec: &[VehicleState], s: f64) -> (f64, f64) {
    let p = rec.partition_point(|r| r.s <= s);
    if p == 0 {
        return (rec[0].d, 0.0);
    }
    if p >= rec.len() {
        return (rec[rec.len() - 1].d, 0.0);
    }
    let (a, b) = (&rec[p - 1], &rec[p]);
    let ds = b.s - a.s;
    if ds <= 1e-9 {
        return (b.d, 0.0);
    }
    let slope = (b.d - a.d) / ds;
    (a.d + slope * (s - a.s), slope)
}

#[derive(Debug, Clone)]
struct IdmState {
    drv: Driver,
    s: f64,
    v: f64,
    acc: f64,
    d: f64,
    vd: f64,
    lane: i32,
}

struct Agent<'a> {
    id: u32,
    role: Option<Role>,
    truck: bool,
    length: f64,
    width: f64,
    record: &'a [VehicleState],
    idm: Option<IdmState>,
    handover: Option<Handover>,
    collided: bool,
    closed: Vec<Option<VehicleState>>,
}

impl Agent<'_> {
    fn state_at(&self, t: f64) -> Option<VehicleState> {
        match &self.idm {
            Some(m) => Some(VehicleState {
                t,
                s: m.s,
                d: m.d,
                vs: m.v,
                vd: m.vd,
                a_s: m.acc,
                a_d: 0.0,
                length: self.length,
                width: self.width,
                lane: m.lane,
            }),
            None => record_at(self.record, t),
        }
    }
}

fn desired_gap(p: &HandoverDriver, v: f64, dv: f64) -> f64 {
    p.min_gap + (v * p.time_headway + v * dv / (2.0 * (p.accel * p.decel).sqrt())).max(0.0)
}

/// Leader of `f` among `others` (index, state): nearest centre ahead sharing a lane.
fn leader<'s>(
    lanes: &[Lane],
    f: &VehicleState,
    others: impl Iterator<Item = (usize, &'s VehicleState)>,
) -> Option<(usize, &'s VehicleState)> {
    let mf = lane_mask(lanes, f);
    if mf == 0 {
        return None;
    }
    others
        .filter(|(_, x)| x.s > f.s && lane_mask(lanes, x) & mf != 0)
        .min_by(|a, b| a.1.s.total_cmp(&b.1.s))
}

fn overlap(a: &VehicleState, b: &VehicleState) -> bool {
    a.rear() < b.front()
        && b.rear() < a.front()
        && a.right_edge() < b.left_edge()
        && b.right_edge() < a.left_edge()
}

fn speed(s: &VehicleState) -> f64 {
    s.vs.hypot(s.vd)
}

/// Whether `o`'s centre lies within `half_angle` (rad) of the direction `dir` (rad) seen
/// from `e`'s centre.
fn in_cone(e: &VehicleState, o: &VehicleState, dir: f64, half_angle: f64) -> bool {
    let (dx, dy) = (o.s - e.s, o.d - e.d);
    if dx == 0.0 && dy == 0.0 {
        return false;
    }
    let ang = dy.atan2(dx) - dir;
    let ang =
        (ang + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI;
    ang.abs() < half_angle
}

const CONE_AHEAD: f64 = std::f64::consts::PI / 6.0; // nuPlan: 30°
const CONE_BEHIND: f64 = std::f64::consts::PI / 6.0; // nuPlan: behind = more than 150° off

fn is_behind(e: &VehicleState, o: &VehicleState) -> bool {
    in_cone(e, o, e.heading() + std::f64::consts::PI, CONE_BEHIND)
}

fn is_ahead(e: &VehicleState, o: &VehicleState) -> bool {
    in_cone(e, o, e.heading(), CONE_AHEAD)
}

fn in_single_lane(lanes: &[Lane], st: &VehicleState) -> bool {
    lanes
        .iter()
        .any(|l| l.contains_interval(st.right_edge(), st.left_edge()))
}

fn classify(
    lanes: &[Lane],
    e: &VehicleState,
    o: &VehicleState,
    stopped: f64,
) -> (CollisionKind, bool) {
    let kind = if speed(e) <= stopped {
        CollisionKind::StoppedEgo
    } else if speed(o) <= stopped {
        CollisionKind::StoppedTrack
    } else if is_behind(e, o) {
        CollisionKind::ActiveRear
    } else if o.rear() <= e.front()
        && e.front() <= o.front()
        && e.right_edge() < o.left_edge()
        && o.right_edge() < e.left_edge()
    {
        CollisionKind::ActiveFront
    } else {
        CollisionKind::ActiveLateral
    };
    let at_fault = match kind {
        CollisionKind::ActiveFront | CollisionKind::StoppedTrack => true,
        CollisionKind::ActiveLateral => !in_single_lane(lanes, e),
        CollisionKind::StoppedEgo | CollisionKind::ActiveRear => false,
    };
    (kind, at_fault)
}

/// nuPlan-style TTC at one sample: LCV and relevant vehicles projected at constant velocity.
fn ttc_at(
    lanes: &[Lane],
    e: &VehicleState,
    others: &[VehicleState],
    cfg: &ClosedLoopConfig,
) -> Option<f64> {
    if speed(e) <= cfg.stopped_speed {
        return None;
    }
    let between = !in_single_lane(lanes, e);
    let relevant: Vec<&VehicleState> = others
        .iter()
        .filter(|o| is_ahead(e, o) || (between && !is_behind(e, o)))
        .collect();
    if relevant.is_empty() {
        return None;
    }
    let n = ((cfg.ttc.horizon / cfg.ttc.step) - 1e-9).ceil() as usize;
    for i in 1..n {
        let tau = i as f64 * cfg.ttc.step;
        let shift = |s: &VehicleState| VehicleState {
            s: s.s + s.vs * tau,
            d: s.d + s.vd * tau,
            ..*s
        };
        let pe = shift(e);
        if relevant.iter().any(|o| overlap(&pe, &shift(o))) {
            return Some(tau);
        }
    }
    None
}

/// Central differences inside, one-sided at the ends.
fn gradient(x: &[f64], dt: f64) -> Vec<f64> {
    let n = x.len();
    if n < 2 {
        return vec![0.0; n];
    }
    (0..n)
        .map(|k| {
            if k == 0 {
                (x[1] - x[0]) / dt
            } else if k == n - 1 {
                (x[n - 1] - x[n - 2]) / dt
            } else {
                (x[k + 1] - x[k - 1]) / (2.0 * dt)
            }
        })
        .collect()
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

/// Comfort quantities of a 5 Hz trajectory (body frame).
struct Comfort {
    min_lon_accel: f64,
    max_lon_accel: f64,
    max_abs_lat_accel: f64,
    max_abs_jerk: f64,
    max_abs_lon_jerk: f64,
    max_abs_yaw_rate: f64,
    max_abs_yaw_accel: f64,
}

fn comfort(traj: &[VehicleState], dt: f64) -> Comfort {
    let vs: Vec<f64> = traj.iter().map(|s| s.vs).collect();
    let vd: Vec<f64> = traj.iter().map(|s| s.vd).collect();
    let yaw: Vec<f64> = traj.iter().map(|s| s.heading()).collect();
    let (a_s, a_d) = (gradient(&vs, dt), gradient(&vd, dt));
    let lon: Vec<f64> = (0..traj.len())
        .map(|k| a_s[k] * yaw[k].cos() + a_d[k] * yaw[k].sin())
        .collect();
    let lat: Vec<f64> = (0..traj.len())
        .map(|k| -a_s[k] * yaw[k].sin() + a_d[k] * yaw[k].cos())
        .collect();
    let (j_s, j_d) = (gradient(&a_s, dt), gradient(&a_d, dt));
    let jerk: Vec<f64> = j_s.iter().zip(&j_d).map(|(a, b)| a.hypot(*b)).collect();
    let lon_jerk = gradient(&lon, dt);
    let yaw_rate = gradient(&yaw, dt);
    let yaw_acc = gradient(&yaw_rate, dt);
    Comfort {
        min_lon_accel: lon.iter().copied().fold(0.0, f64::min),
        max_lon_accel: lon.iter().copied().fold(0.0, f64::max),
        max_abs_lat_accel: max_abs(&lat),
        max_abs_jerk: max_abs(&jerk),
        max_abs_lon_jerk: max_abs(&lon_jerk),
        max_abs_yaw_rate: max_abs(&yaw_rate),
        max_abs_yaw_accel: max_abs(&yaw_acc),
    }
}

/// Converts plan step `i` to a road-frame state: the box centre's position and velocity as
/// the plan gives them; the acceleration is the plan's own velocity change to the next step
/// (from the previous one at the last step).
fn plan_state(plan: &Plan, i: usize, dt: f64, like: &VehicleState, t: f64) -> VehicleState {
    let st = &plan.steps[i];
    let (a, b) = if i + 1 < plan.steps.len() {
        (st, &plan.steps[i + 1])
    } else if i > 0 {
        (&plan.steps[i - 1], st)
    } else {
        (st, st)
    };
    VehicleState {
        t,
        s: st.x,
        d: st.y,
        vs: st.vs,
        vd: st.vd,
        a_s: (b.vs - a.vs) / dt,
        a_d: (b.vd - a.vd) / dt,
        ..*like
    }
}

fn step_ok(st: &PlanStep) -> bool {
    [st.x, st.y, st.vs, st.vd].iter().all(|x| x.is_finite()) && st.vs >= 0.0
}

fn finite(s: &VehicleState) -> bool {
    [s.t, s.s, s.d, s.vs, s.vd, s.a_s, s.a_d, s.length, s.width]
        .iter()
        .all(|x| x.is_finite())
}

/// The state of one closed-loop run while it is being driven.
struct Run<'a> {
    lc: &'a LaneChange,
    goal: Goal,
    cfg: &'a ClosedLoopConfig,
    lanes: Vec<Lane>,
    agents: Vec<Agent<'a>>,
    /// Sample times, the recorded LCV at them and the closed-loop LCV so far.
    times: Vec<f64>,
    human: Vec<VehicleState>,
    lcv: Vec<VehicleState>,
    /// Collisions and the run sample each one is counted at.
    collisions: Vec<(CollisionEvent, usize)>,
    /// The last plan and how many of its steps have been applied.
    prev_plan: Option<(Plan, usize)>,
    replans: usize,
    replan_failures: usize,
    plan_fallbacks: usize,
}

impl<'a> Run<'a> {
    fn new(c: &ClosedLoopCase<'a>, cfg: &'a ClosedLoopConfig) -> Result<Self, SimError> {
        cfg.validate()?;
        let lc = c.case;
        let bad = |m: String| SimError::ClosedLoop {
            case: lc.id.to_string(),
            reason: m,
        };
        let n_all = lc.times.len();
        if lc.states.iter().any(|s| s.len() != n_all) {
            return Err(bad("every role needs one state per window sample".into()));
        }
        let r = lc.stage_range(Stage::Two);
        if r.len() < 2 {
            return Err(bad("stage 2 needs at least 2 samples".into()));
        }
        let human: Vec<VehicleState> = lc.role(Role::Lc)[r.start..].to_vec();
        if !human.iter().all(finite) {
            return Err(bad("non-finite LCV state".into()));
        }
        let g = c.goal;
        let goal_ok = [
            g.destination.0,
            g.destination.1,
            g.arrival,
            g.desired_speed,
            g.road_edges.0,
            g.road_edges.1,
        ]
        .iter()
        .all(|x| x.is_finite())
            && g.desired_speed > 0.0
            && g.road_edges.0 < g.road_edges.1;
        if !goal_ok {
            return Err(bad(
                "the goal needs finite values, a positive speed and min edge < max edge".into(),
            ));
        }
        let t0 = human[0].t;
        let times: Vec<f64> = (0..human.len())
            .map(|k| t0 + k as f64 * SAMPLE_DT)
            .collect();
        let (lanes, sources) = match c.recording {
            None => case_agents(lc),
            Some(rec) => recording_agents(lc, rec, &human, cfg).map_err(bad)?,
        };
        let mut agents = Vec::with_capacity(sources.len());
        for (id, role, class, record) in sources {
            if !record.iter().all(finite) {
                return Err(bad(format!("non-finite state of vehicle {id}")));
            }
            let (length, width) = (record[0].length, record[0].width);
            let truck = match class {
                Some(c) => c == VehicleClass::Truck,
                None => length > cfg.truck_length,
            };
            agents.push(Agent {
                id,
                role,
                truck,
                length,
                width,
                record,
                idm: None,
                handover: None,
                collided: false,
                closed: vec![None; times.len()],
            });
        }
        agents.sort_by_key(|a| a.id);
        let mut run = Run {
            lc,
            goal: g,
            cfg,
            lanes,
            agents,
            lcv: vec![human[0]],
            times,
            human,
            collisions: Vec::new(),
            prev_plan: None,
            replans: 0,
            replan_failures: 0,
            plan_fallbacks: 0,
        };
        let snap = run.snapshot(&run.lcv[0], run.times[0]);
        run.store(&snap, 0);
        run.check_collisions(&snap, run.times[0], 0);
        Ok(run)
    }

    fn fail(&self, m: String) -> SimError {
        SimError::ClosedLoop {
            case: self.lc.id.to_string(),
            reason: m,
        }
    }

    /// Everyone present at `t` (index 0 = the LCV in state `e`, `i + 1` = agent `i`).
    fn snapshot(&self, e: &VehicleState, t: f64) -> Vec<(usize, VehicleState)> {
        let mut v = Vec::with_capacity(self.agents.len() + 1);
        v.push((0, *e));
        for (i, a) in self.agents.iter().enumerate() {
            if let Some(s) = a.state_at(t) {
                v.push((i + 1, s));
            }
        }
        v
    }

    fn store(&mut self, snap: &[(usize, VehicleState)], sample: usize) {
        for (q, s) in &snap[1..] {
            self.agents[q - 1].closed[sample] = Some(*s);
        }
    }

    fn check_collisions(&mut self, snap: &[(usize, VehicleState)], t: f64, sample: usize) {
        let e = snap[0].1;
        for (q, o) in &snap[1..] {
            let a = &mut self.agents[q - 1];
            if a.collided || !overlap(&e, o) {
                continue;
            }
            a.collided = true;
            let (kind, at_fault) = classify(&self.lanes, &e, o, self.cfg.stopped_speed);
            let event = CollisionEvent {
                t,
                vehicle: a.id,
                role: a.role,
                kind,
                at_fault,
                delta_v: (e.vs - o.vs).hypot(e.vd - o.vd),
            };
            self.collisions.push((event, sample));
        }
    }

    /// The planning problem at sample `k`.
    fn scenario(&self, k: usize) -> Scenario {
        let cur = self.lcv[k];
        let last = self.times.len() - 1;
        let remaining = last - k;
        let dt = SAMPLE_DT;
        let g = &self.goal;
        let to_goal = ((g.arrival - cur.t) / dt).round();
        let lead = (self.cfg.destination_lead_s * cur.vs.max(0.0)).max(self.cfg.destination_lead_m);
        let (destination, steps) = if to_goal >= 1.0 && g.destination.0 > cur.s {
            (g.destination, (to_goal as usize).min(remaining))
        } else {
            (
                (g.destination.0.max(cur.s + lead), g.destination.1),
                remaining,
            )
        };
        let steps = self.cfg.lookahead_s.map_or(steps, |l| {
            (((l / dt) + 1e-9).floor() as usize).clamp(1, steps)
        });
        let surrounding = self
            .agents
            .iter()
            .filter_map(|a| {
                let role = a.role?;
                let now = a.closed[k]?;
                let states: Vec<VehicleState> = match a.idm {
                    // handed over: constant velocity from the current state
                    Some(_) => (0..=remaining)
                        .map(|j| {
                            let tau = j as f64 * dt;
                            VehicleState {
                                t: now.t + tau,
                                s: now.s + now.vs * tau,
                                d: now.d + now.vd * tau,
                                ..now
                            }
                        })
                        .collect(),
                    // still replaying: the recorded future
                    None => self.times[k..]
                        .iter()
                        .map_while(|&t| record_at(a.record, t))
                        .collect(),
                };
                Some(SvTrajectory {
                    role: role.prefix().to_string(),
                    states,
                })
            })
            .collect();
        Scenario {
            ego: cur,
            destination,
            desired_speed: g.desired_speed,
            steps,
            dt,
            surrounding,
            road_edges: g.road_edges,
        }
    }

    /// The LCV's state at sample `k + 1`: the recording, or the plan's second step (the
    /// previous plan's next one when re-planning fails).
    fn next_lcv(
        &mut self,
        k: usize,
        planner: Option<&dyn Planner>,
    ) -> Result<VehicleState, SimError> {
        let cur = self.lcv[k];
        let t1 = self.times[k + 1];
        let mut next = match planner {
            None => self.human[k + 1],
            Some(p) => {
                self.replans += 1;
                let fresh = p
                    .plan_prefix(&self.scenario(k), self.cfg.plan_steps)
                    .ok()
                    .filter(|pl| pl.steps.len() >= 2 && step_ok(&pl.steps[1]));
                let (plan, used) = match fresh {
                    Some(pl) => {
                        self.plan_fallbacks += pl.fallbacks;
                        (pl, 1)
                    }
                    None => {
                        self.replan_failures += 1;
                        let tk = self.times[k];
                        let (pl, used) = self.prev_plan.take().ok_or_else(|| {
                            self.fail(format!(
                                "the planner failed at t = {tk:.1} s with no plan to fall back on"
                            ))
                        })?;
                        if used + 1 >= pl.steps.len() || !step_ok(&pl.steps[used + 1]) {
                            return Err(self.fail(format!(
                                "the planner failed at t = {tk:.1} s and its last plan is used up"
                            )));
                        }
                        (pl, used + 1)
                    }
                };
                let st = plan_state(&plan, used, SAMPLE_DT, &cur, t1);
                self.prev_plan = Some((plan, used));
                st
            }
        };
        if let Some(l) = lane_of(&self.lanes, next.d) {
            next.lane = l;
        }
        next.length = cur.length;
        next.width = cur.width;
        if !finite(&next) {
            return Err(self.fail(format!("non-finite LCV state at t = {t1:.1} s")));
        }
        Ok(next)
    }

    /// Hands over, in id order, every replayed vehicle whose recorded motion the LCV (or a
    /// handed-over vehicle) makes unsafe at `tau` (a later vehicle sees an earlier one's
    /// handover).
    fn handovers(&mut self, snap: &[(usize, VehicleState)], tau: f64) {
        let cfg = self.cfg;
        for (q, f) in &snap[1..] {
            let i = q - 1;
            if self.agents[i].idm.is_some() {
                continue;
            }
            let others = snap.iter().filter(|(p, _)| p != q).map(|(p, s)| (*p, s));
            let Some((li, x)) = leader(&self.lanes, f, others) else {
                continue;
            };
            if li != 0 && self.agents[li - 1].idm.is_none() {
                continue;
            }
            let a = &self.agents[i];
            let p = if a.truck { &cfg.truck } else { &cfg.car };
            let gap = x.rear() - f.front();
            let s_star = desired_gap(p, f.vs, f.vs - x.vs);
            if gap >= s_star {
                continue;
            }
            let (x_record, x_id) = if li == 0 {
                (self.lc.role(Role::Lc), self.lc.id.lcv)
            } else {
                (self.agents[li - 1].record, self.agents[li - 1].id)
            };
            let recorded_gap = match (record_at(a.record, tau), record_at(x_record, tau)) {
                (Some(fr), Some(xr))
                    if xr.s > fr.s
                        && lane_mask(&self.lanes, &xr) & lane_mask(&self.lanes, &fr) != 0 =>
                {
                    Some(xr.rear() - fr.front())
                }
                _ => None,
            };
            if recorded_gap.is_some_and(|r| gap >= r - cfg.gap_tolerance) {
                continue;
            }
            let drv = Driver {
                v0: f.vs.max(1.0),
                t_headway: p.time_headway,
                s0: p.min_gap,
                a: p.accel,
                b: p.decel,
                politeness: 0.0,
                threshold: 0.0,
                bias: 0.0,
                lc_duration: 0.0,
                wander_amp: 0.0,
                wander_omega: 0.0,
                wander_phase: 0.0,
            };
            let a = &mut self.agents[i];
            a.idm = Some(IdmState {
                drv,
                s: f.s,
                v: f.vs.max(0.0),
                acc: f.a_s,
                d: f.d,
                vd: f.vd,
                lane: f.lane,
            });
            a.handover = Some(Handover {
                t: tau,
                leader: x_id,
                gap,
                desired_gap: s_star,
                recorded_gap,
                min_accel: f.a_s.min(0.0),
            });
        }
    }

    /// IDM accelerations of the handed-over vehicles at the snapshot, then the simulator's
    /// ballistic update over `h` seconds; the lateral position follows the recorded path.
    fn idm_step(&mut self, snap: &[(usize, VehicleState)], h: f64) {
        let mut accs: Vec<(usize, f64)> = Vec::new();
        for (q, me) in &snap[1..] {
            let Some(st) = &self.agents[q - 1].idm else {
                continue;
            };
            let others = snap.iter().filter(|(p, _)| p != q).map(|(p, s)| (*p, s));
            let lead =
                leader(&self.lanes, me, others).map(|(_, x)| (x.rear() - me.front(), st.v - x.vs));
            let acc = idm(&st.drv, st.v, lead).clamp(-self.cfg.max_decel, st.drv.a);
            accs.push((q - 1, acc));
        }
        for (i, acc) in accs {
            let a = &mut self.agents[i];
            let Some(st) = a.idm.as_mut() else { continue };
            let v_new = st.v + acc * h;
            if v_new < 0.0 {
                if acc < 0.0 {
                    st.s += -st.v * st.v / (2.0 * acc);
                }
                st.v = 0.0;
                st.acc = 0.0;
            } else {
                st.s += st.v * h + 0.5 * acc * h * h;
                st.v = v_new;
                st.acc = acc;
            }
            let (d, slope) = path_d(a.record, st.s);
            st.d = d;
            st.vd = slope * st.v;
            if let Some(l) = lane_of(&self.lanes, d) {
                st.lane = l;
            }
            if let Some(ho) = a.handover.as_mut() {
                ho.min_accel = ho.min_accel.min(acc);
            }
        }
    }

    /// One 0.2 s step: the LCV moves from sample `k` to its `next` state (Hermite in
    /// between), the others sub-step by sub-step.
    fn advance(&mut self, k: usize, next: VehicleState) {
        let cur = self.lcv[k];
        let m = self.cfg.substeps;
        let dt = SAMPLE_DT;
        let h = dt / m as f64;
        let tk = self.times[k];
        let lcv_at = |j: usize, t: f64| match j {
            0 => cur,
            j if j == m => next,
            j => hermite(&cur, &next, j as f64 / m as f64, dt, t),
        };
        for j in 0..m {
            let tau = tk + j as f64 * h;
            // one snapshot serves the handover checks and the IDM accelerations: a vehicle
            // handing over at tau keeps its recorded position there
            let snap = self.snapshot(&lcv_at(j, tau), tau);
            self.handovers(&snap, tau);
            self.idm_step(&snap, h);
            let t1 = if j + 1 == m {
                self.times[k + 1]
            } else {
                tk + (j + 1) as f64 * h
            };
            let snap = self.snapshot(&lcv_at(j + 1, t1), t1);
            if j + 1 == m {
                self.store(&snap, k + 1);
            }
            self.check_collisions(&snap, t1, k + 1);
        }
        self.lcv.push(next);
    }

    fn finish(self, risk: &dyn InteractionRisk) -> ClosedLoopRun {
        let vehicles: Vec<VehicleTrace> = self
            .agents
            .iter()
            .map(|a| VehicleTrace {
                id: a.id,
                role: a.role,
                handover: a.handover,
                closed_loop: a.closed.clone(),
                replay: self.times.iter().map(|&t| record_at(a.record, t)).collect(),
            })
            .collect();
        let metrics = case_metrics(&self, &vehicles, risk);
        ClosedLoopRun {
            id: self.lc.id.to_string(),
            times: self.times,
            lcv: self.lcv,
            human: self.human,
            vehicles,
            collisions: self.collisions.into_iter().map(|(c, _)| c).collect(),
            metrics,
        }
    }
}

/// A vehicle taking part: id, role, class if known, recorded 5 Hz states.
type AgentSource<'a> = (u32, Option<Role>, Option<VehicleClass>, &'a [VehicleState]);

/// Without a recording: the case's two lanes and FO, FT, BT.
fn case_agents(lc: &LaneChange) -> (Vec<Lane>, Vec<AgentSource<'_>>) {
    let mut lanes = vec![lc.original_lane, lc.target_lane];
    lanes.sort_by(|a, b| a.d_right.total_cmp(&b.d_right));
    lanes.dedup_by(|a, b| a.id == b.id);
    let agents = Role::SURROUNDING
        .iter()
        .zip([lc.fo, lc.ft, lc.bt])
        .filter(|(_, id)| *id != 0)
        .map(|(&r, id)| (id, Some(r), None, lc.role(r)))
        .collect();
    (lanes, agents)
}

/// With the recording: the LCV's carriageway and every vehicle of it that comes within
/// the neighbourhood of the recorded LCV during the run (FO, FT, BT always).
fn recording_agents<'a>(
    lc: &LaneChange,
    rec: &'a Recording,
    human: &[VehicleState],
    cfg: &ClosedLoopConfig,
) -> Result<(Vec<Lane>, Vec<AgentSource<'a>>), String> {
    if rec.id != lc.id.recording {
        return Err(format!(
            "recording {} is not the case's recording {}",
            rec.id, lc.id.recording
        ));
    }
    let me = rec
        .track(lc.id.lcv)
        .ok_or_else(|| format!("recording {} has no track {}", rec.id, lc.id.lcv))?;
    let cw = rec
        .carriageway(me.direction)
        .ok_or("the LCV's carriageway is not in the recording")?;
    let mut lanes = cw.lanes.clone();
    lanes.sort_by(|a, b| a.d_right.total_cmp(&b.d_right));
    if lanes.len() > 64 {
        return Err("more than 64 lanes".into());
    }
    let role_of = |id: u32| {
        Role::SURROUNDING
            .iter()
            .zip([lc.fo, lc.ft, lc.bt])
            .find(|(_, x)| *x == id && id != 0)
            .map(|(r, _)| *r)
    };
    let near = |t: &cautraj_core::Track| {
        human.iter().any(|h| {
            t.state_at(h.t)
                .is_some_and(|s| (s.s - h.s).abs() <= cfg.neighbourhood_m)
        })
    };
    let agents = rec
        .tracks
        .iter()
        .filter(|t| t.id != lc.id.lcv && t.direction == me.direction && !t.states.is_empty())
        .filter(|t| role_of(t.id).is_some() || near(t))
        .map(|t| (t.id, role_of(t.id), Some(t.class), t.states.as_slice()))
        .collect();
    Ok((lanes, agents))
}

fn simulate_case(
    c: &ClosedLoopCase,
    planner: Option<&dyn Planner>,
    risk: &dyn InteractionRisk,
    cfg: &ClosedLoopConfig,
) -> Result<ClosedLoopRun, SimError> {
    let mut run = Run::new(c, cfg)?;
    for k in 0..run.times.len() - 1 {
        let next = run.next_lcv(k, planner)?;
        run.advance(k, next);
    }
    Ok(run.finish(risk))
}

fn case_metrics(run: &Run, vehicles: &[VehicleTrace], risk: &dyn InteractionRisk) -> CaseMetrics {
    let (lc, lanes, times, lcv, human, cfg) = (
        run.lc, &run.lanes, &run.times, &run.lcv, &run.human, run.cfg,
    );
    let collisions = &run.collisions;
    let dt = SAMPLE_DT;
    let n = times.len();
    // TTC per sample, collided vehicles dropped after their collision
    let mut min_ttc: Option<f64> = None;
    let mut below = 0usize;
    let mut min_gap: Option<f64> = None;
    for (k, e) in lcv.iter().enumerate().take(n) {
        let at_fault_now = collisions.iter().any(|(c, s)| c.at_fault && *s == k);
        let others: Vec<VehicleState> = vehicles
            .iter()
            .filter(|v| !collisions.iter().any(|(c, s)| c.vehicle == v.id && *s < k))
            .filter_map(|v| v.closed_loop[k])
            .collect();
        let ttc = if at_fault_now {
            Some(0.0)
        } else {
            ttc_at(lanes, e, &others, cfg)
        };
        if let Some(t) = ttc {
            min_ttc = Some(min_ttc.map_or(t, |m| m.min(t)));
            if t < cfg.ttc.threshold {
                below += 1;
            }
        }
        for o in vehicles.iter().filter_map(|v| v.closed_loop[k]) {
            if (e.d - o.d).abs() < 0.5 * (e.width + o.width) {
                let gap = (o.s - e.s).abs() - 0.5 * (e.length + o.length);
                min_gap = Some(min_gap.map_or(gap, |g| g.min(gap)));
            }
        }
    }
    let progress = lcv[n - 1].s - lcv[0].s;
    let human_progress = human[n - 1].s - human[0].s;
    let progress_ratio = if human_progress < cfg.progress_threshold_m {
        1.0
    } else {
        progress / human_progress
    };
    let cm = comfort(lcv, dt);
    let lim = &cfg.comfort;
    let comfortable = cm.min_lon_accel >= lim.min_lon_accel
        && cm.max_lon_accel <= lim.max_lon_accel
        && cm.max_abs_lat_accel <= lim.max_abs_lat_accel
        && cm.max_abs_jerk <= lim.max_abs_jerk
        && cm.max_abs_lon_jerk <= lim.max_abs_lon_jerk
        && cm.max_abs_yaw_rate <= lim.max_abs_yaw_rate
        && cm.max_abs_yaw_accel <= lim.max_abs_yaw_accel;
    let tl = lc.target_lane;
    let sg = lc.side.sign();
    // the extractor's rule: from the crossing (centre in the target lane) the first sample
    // with the box inside the target lane, else the first whose lateral speed towards it
    // fell below the threshold
    let done = |traj: &[VehicleState]| {
        let c = traj
            .iter()
            .position(|s| s.d >= tl.d_right && s.d < tl.d_left)?;
        traj[c..]
            .iter()
            .find(|s| tl.contains_interval(s.right_edge(), s.left_edge()))
            .or_else(|| {
                traj[c..]
                    .iter()
                    .find(|s| s.vd * sg < cfg.completion_lateral_speed)
            })
            .map(|s| s.t - traj[0].t)
    };
    let completion_time = done(lcv);
    let human_completion_time = done(human);
    let handed: Vec<&Handover> = vehicles
        .iter()
        .filter_map(|v| v.handover.as_ref())
        .collect();
    let max_handover_braking = handed.iter().map(|h| -h.min_accel).fold(0.0, f64::max);
    // interaction strength with FO/FT/BT
    let t_e = lc.t_e;
    let (mut max_is, mut y) = (0.0f64, 0.0f64);
    for v in vehicles.iter().filter(|v| v.role.is_some()) {
        for (k, o) in v.closed_loop.iter().enumerate() {
            let Some(o) = o else { continue };
            let is = risk.strength(&lcv[k], o);
            if !is.is_finite() {
                continue;
            }
            max_is = max_is.max(is);
            if times[k] > t_e + 1e-6 {
                y = y.max(is);
            }
        }
    }
    CaseMetrics {
        collisions: collisions.len(),
        at_fault_collisions: collisions.iter().filter(|(c, _)| c.at_fault).count(),
        min_ttc,
        time_below_ttc: below as f64 * dt,
        ttc_within_bound: min_ttc.is_none_or(|t| t >= cfg.ttc.threshold),
        min_gap,
        progress,
        human_progress,
        progress_ratio,
        min_lon_accel: cm.min_lon_accel,
        max_lon_accel: cm.max_lon_accel,
        max_abs_lat_accel: cm.max_abs_lat_accel,
        max_abs_jerk: cm.max_abs_jerk,
        max_abs_lon_jerk: cm.max_abs_lon_jerk,
        max_abs_yaw_rate: cm.max_abs_yaw_rate,
        max_abs_yaw_accel: cm.max_abs_yaw_accel,
        comfortable,
        lane_change_completed: completion_time.is_some(),
        completion_time,
        human_completion_time,
        handovers: handed.len(),
        sv_handovers: vehicles
            .iter()
            .filter(|v| v.role.is_some() && v.handover.is_some())
            .count(),
        max_handover_braking,
        hard_braking: handed
            .iter()
            .filter(|h| -h.min_accel > cfg.hard_braking)
            .count(),
        max_is,
        y,
        replan_failures: run.replan_failures,
        plan_fallbacks: run.plan_fallbacks,
        replans: run.replans,
    }
}

/// Totals over many runs (failed cases excluded from the means, counted apart).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClosedLoopSummary {
    pub cases: usize,
    pub failed: usize,
    pub collisions: usize,
    pub at_fault_collisions: usize,
    /// Cases with at least one at-fault collision (nuPlan `no_ego_at_fault_collisions`
    /// fails).
    pub cases_at_fault: usize,
    /// Share of cases whose minimum TTC stays within the bound.
    pub ttc_within_bound: f64,
    /// Mean over cases of the minimum TTC (cases with a projected collision only) and of
    /// the time below the bound (s).
    pub min_ttc_mean: Option<f64>,
    pub time_below_ttc_mean: f64,
    pub progress_ratio_mean: f64,
    pub comfortable: f64,
    pub lane_change_completed: f64,
    pub completion_time_mean: Option<f64>,
    pub handovers: usize,
    pub cases_with_handover: usize,
    pub hard_braking: usize,
    pub max_handover_braking: f64,
    pub max_is_mean: f64,
    pub y_mean: f64,
    pub replan_failures: usize,
}

impl ClosedLoopSummary {
    /// Summary of per-case metrics (`None` = the case failed).
    pub fn of(cases: &[Option<CaseMetrics>]) -> Self {
        let ok: Vec<&CaseMetrics> = cases.iter().flatten().collect();
        let n = ok.len().max(1) as f64;
        let mean = |f: &dyn Fn(&CaseMetrics) -> f64| ok.iter().map(|m| f(m)).sum::<f64>() / n;
        let share =
            |f: &dyn Fn(&CaseMetrics) -> bool| ok.iter().filter(|m| f(m)).count() as f64 / n;
        let opt_mean = |f: &dyn Fn(&CaseMetrics) -> Option<f64>| {
            let v: Vec<f64> = ok.iter().filter_map(|m| f(m)).collect();
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        };
        Self {
            cases: cases.len(),
            failed: cases.len() - ok.len(),
            collisions: ok.iter().map(|m| m.collisions).sum(),
            at_fault_collisions: ok.iter().map(|m| m.at_fault_collisions).sum(),
            cases_at_fault: ok.iter().filter(|m| m.at_fault_collisions > 0).count(),
            ttc_within_bound: share(&|m| m.ttc_within_bound),
            min_ttc_mean: opt_mean(&|m| m.min_ttc),
            time_below_ttc_mean: mean(&|m| m.time_below_ttc),
            progress_ratio_mean: mean(&|m| m.progress_ratio),
            comfortable: share(&|m| m.comfortable),
            lane_change_completed: share(&|m| m.lane_change_completed),
            completion_time_mean: opt_mean(&|m| m.completion_time),
            handovers: ok.iter().map(|m| m.handovers).sum(),
            cases_with_handover: ok.iter().filter(|m| m.handovers > 0).count(),
            hard_braking: ok.iter().map(|m| m.hard_braking).sum(),
            max_handover_braking: ok
                .iter()
                .map(|m| m.max_handover_braking)
                .fold(0.0, f64::max),
            max_is_mean: mean(&|m| m.max_is),
            y_mean: mean(&|m| m.y),
            replan_failures: ok.iter().map(|m| m.replan_failures).sum(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn st(t: f64, s: f64, d: f64, vs: f64, vd: f64) -> VehicleState {
        VehicleState {
            t,
            s,
            d,
            vs,
            vd,
            a_s: 0.0,
            a_d: 0.0,
            length: 4.0,
            width: 2.0,
            lane: 1,
        }
    }

    fn lanes() -> Vec<Lane> {
        vec![
            Lane {
                id: 1,
                d_right: 0.0,
                d_left: 3.5,
            },
            Lane {
                id: 2,
                d_right: 3.5,
                d_left: 7.0,
            },
        ]
    }

    #[test]
    fn records_are_exact_on_the_grid_and_smooth_between() {
        // s = 2 t² (a = 4): Hermite with exact slopes reproduces a quadratic
        let rec: Vec<VehicleState> = (0..5)
            .map(|k| {
                let t = 10.0 + k as f64 * SAMPLE_DT;
                let u = t - 10.0;
                st(t, 2.0 * u * u, 1.0, 4.0 * u, 0.0)
            })
            .collect();
        assert_eq!(record_at(&rec, 10.4), Some(rec[2]));
        assert_eq!(record_at(&rec, 10.4 + 1e-12), Some(rec[2]));
        let mid = record_at(&rec, 10.3).unwrap();
        assert!((mid.s - 2.0 * 0.09).abs() < 1e-12 && (mid.vs - 1.2).abs() < 1e-12);
        assert_eq!(mid.t, 10.3);
        assert!(record_at(&rec, 9.9).is_none() && record_at(&rec, 10.9).is_none());
        assert!(record_at(&[], 10.0).is_none());
        // a gap in the record: no sample and no interpolation across it
        let gappy = [rec[0], rec[1], rec[3], rec[4]];
        assert_eq!(record_at(&gappy, 10.2), Some(rec[1]));
        assert!(record_at(&gappy, 10.4).is_none() && record_at(&gappy, 10.3).is_none());
    }

    #[test]
    fn recorded_paths_give_d_as_a_function_of_s() {
        let rec = vec![st(0.0, 0.0, 1.0, 10.0, 0.0), st(0.2, 2.0, 2.0, 10.0, 5.0)];
        assert_eq!(path_d(&rec, -1.0), (1.0, 0.0));
        let (d, slope) = path_d(&rec, 1.0);
        assert!((d - 1.5).abs() < 1e-12 && (slope - 0.5).abs() < 1e-12);
        assert_eq!(path_d(&rec, 3.0), (2.0, 0.0));
    }

    #[test]
    fn lanes_leaders_and_desired_gaps() {
        let l = lanes();
        // a box straddling the marking occupies both lanes
        assert_eq!(lane_mask(&l, &st(0.0, 0.0, 1.75, 20.0, 0.0)), 0b01);
        assert_eq!(lane_mask(&l, &st(0.0, 0.0, 3.0, 20.0, 0.0)), 0b11);
        assert_eq!(lane_mask(&l, &st(0.0, 0.0, 9.0, 20.0, 0.0)), 0);
        assert_eq!(lane_of(&l, 3.6), Some(2));
        let f = st(0.0, 0.0, 5.25, 20.0, 0.0);
        let others = [
            (1, st(0.0, 30.0, 5.25, 20.0, 0.0)),
            (2, st(0.0, 12.0, 3.0, 20.0, 0.0)), // straddling: nearest leader
            (3, st(0.0, 8.0, 1.75, 20.0, 0.0)), // other lane only
            (4, st(0.0, -5.0, 5.25, 20.0, 0.0)), // behind
        ];
        let (q, _) = leader(&l, &f, others.iter().map(|(q, s)| (*q, s))).unwrap();
        assert_eq!(q, 2);
        let p = ClosedLoopConfig::default().car;
        // IIDM desired gap: s0 + v T + v Δv / (2 √(ab)), never below s0
        let s = desired_gap(&p, 20.0, 2.0);
        let want = p.min_gap + 20.0 * p.time_headway + 40.0 / (2.0 * (p.accel * p.decel).sqrt());
        assert!((s - want).abs() < 1e-12);
        assert_eq!(desired_gap(&p, 20.0, -100.0), p.min_gap);
    }

    #[test]
    fn ttc_projects_boxes_at_constant_velocity() {
        let cfg = ClosedLoopConfig::default();
        let l = lanes();
        let e = st(0.0, 0.0, 1.75, 20.0, 0.0);
        // 10 m bumper gap, closing at 10 m/s: first overlap after 1.0 s (steps of 0.1)
        let ahead = st(0.0, 14.0, 1.75, 10.0, 0.0);
        let t = ttc_at(&l, &e, &[ahead], &cfg).unwrap();
        assert!((t - 1.1).abs() < 1e-9, "{t}");
        // behind and closing: not the LCV's concern in a single lane
        let behind = st(0.0, -14.0, 1.75, 30.0, 0.0);
        assert_eq!(ttc_at(&l, &e, &[behind], &cfg), None);
        // opening gap, or a stopped LCV: none
        assert_eq!(
            ttc_at(&l, &e, &[st(0.0, 14.0, 1.75, 25.0, 0.0)], &cfg),
            None
        );
        assert_eq!(
            ttc_at(&l, &st(0.0, 0.0, 1.75, 0.0, 0.0), &[ahead], &cfg),
            None
        );
        // while straddling two lanes a vehicle alongside counts
        let e2 = st(0.0, 0.0, 3.5, 20.0, 1.0);
        let side = st(0.0, 2.0, 5.6, 20.0, 0.0);
        assert!(ttc_at(&l, &e2, &[side], &cfg).is_some());
        assert_eq!(ttc_at(&l, &e, &[side], &cfg), None);
    }

    #[test]
    fn collisions_are_classified_like_nuplan() {
        let l = lanes();
        let e = st(0.0, 0.0, 1.75, 20.0, 0.0);
        let kind = |o: VehicleState, e: VehicleState| classify(&l, &e, &o, 0.05);
        // front bumper into a slower leader: at fault
        assert_eq!(
            kind(st(0.0, 3.9, 1.75, 15.0, 0.0), e),
            (CollisionKind::ActiveFront, true)
        );
        // hit from behind: not at fault
        assert_eq!(
            kind(st(0.0, -3.9, 1.75, 25.0, 0.0), e),
            (CollisionKind::ActiveRear, false)
        );
        // side contact inside one lane: not at fault; while changing lanes: at fault
        let side = st(0.0, -0.5, 3.6, 20.0, 0.0);
        let e_edge = st(0.0, 0.0, 2.0, 20.0, 0.0);
        assert_eq!(kind(side, e_edge), (CollisionKind::ActiveLateral, false));
        let changing = st(0.0, 0.0, 3.0, 20.0, 0.5);
        assert_eq!(kind(side, changing), (CollisionKind::ActiveLateral, true));
        // standing vehicles
        assert_eq!(
            kind(st(0.0, 3.9, 1.75, 0.0, 0.0), e),
            (CollisionKind::StoppedTrack, true)
        );
        assert_eq!(
            kind(st(0.0, -3.9, 1.75, 5.0, 0.0), st(0.0, 0.0, 1.75, 0.0, 0.0)),
            (CollisionKind::StoppedEgo, false)
        );
    }

    #[test]
    fn comfort_of_a_braking_trajectory() {
        // constant deceleration of 3 m/s² straight ahead
        let traj: Vec<VehicleState> = (0..11)
            .map(|k| {
                let t = k as f64 * SAMPLE_DT;
                st(t, 20.0 * t - 1.5 * t * t, 1.75, 20.0 - 3.0 * t, 0.0)
            })
            .collect();
        let c = comfort(&traj, SAMPLE_DT);
        assert!((c.min_lon_accel + 3.0).abs() < 1e-9 && c.max_lon_accel == 0.0);
        assert!(c.max_abs_lon_jerk < 1e-9 && c.max_abs_lat_accel < 1e-12);
        assert_eq!(c.max_abs_yaw_rate, 0.0);
        assert_eq!(gradient(&[1.0, 2.0, 4.0], 1.0), vec![1.0, 1.5, 2.0]);
    }

    #[test]
    fn plan_steps_become_road_frame_states() {
        let steps = [(10.0, 0.0), (11.0, 1.0), (13.0, 1.5)].map(|(vs, vd)| PlanStep {
            t: 0.0,
            x: 1.0,
            y: 2.0,
            v: 99.0,
            phi: 9.0,
            a: 99.0,
            delta: 0.0,
            vs,
            vd,
        });
        let plan = Plan {
            steps: steps.to_vec(),
            fallbacks: 0,
            solver: None,
        };
        let like = st(0.0, 0.0, 0.0, 0.0, 0.0);
        // the box centre's velocity, not the planner's own v and phi
        let s = plan_state(&plan, 1, 0.2, &like, 0.2);
        assert_eq!((s.s, s.d, s.vs, s.vd), (1.0, 2.0, 11.0, 1.0));
        // the velocity change to the next step
        assert!((s.a_s - 10.0).abs() < 1e-12 && (s.a_d - 2.5).abs() < 1e-12);
        assert_eq!((s.t, s.length), (0.2, 4.0));
        // at the last step, from the previous one
        let last = plan_state(&plan, 2, 0.2, &like, 0.4);
        assert!((last.a_s - 10.0).abs() < 1e-12 && (last.a_d - 2.5).abs() < 1e-12);
        assert!(step_ok(&steps[0]));
        assert!(!step_ok(&PlanStep {
            vs: f64::NAN,
            ..steps[0]
        }));
        assert!(!step_ok(&PlanStep {
            vs: -1.0,
            ..steps[0]
        }));
    }

    #[test]
    fn default_handover_drivers_are_the_simulator_means() {
        let c = ClosedLoopConfig::default();
        let sim = SimConfig::default();
        assert_eq!(c.car.time_headway, sim.car.time_headway.mean);
        assert_eq!(c.truck.min_gap, sim.truck.min_gap.mean);
        assert_eq!(c.max_decel, sim.max_decel);
        c.validate().unwrap();
        let json = serde_json::to_string(&c).unwrap();
        let back: ClosedLoopConfig = serde_json::from_str(&json).unwrap();
        assert_eq!(back, c);
        let partial: ClosedLoopConfig = serde_json::from_str(r#"{"substeps": 10}"#).unwrap();
        assert_eq!(partial.substeps, 10);
        assert!(serde_json::from_str::<ClosedLoopConfig>(r#"{"nope": 1}"#).is_err());
    }
}
