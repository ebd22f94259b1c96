//! Closed-loop runs on synthetic lane changes with scripted planners: a planner that
//! reproduces the human changes nothing, one that brakes in front of BT makes BT hand over
//! and brake, one that drives into FO collides at fault; runs are deterministic.

use std::cell::Cell;

use cautraj_core::{
    Carriageway, CaseId, CompletionRule, Direction, InteractionRisk, Lane, LaneChange, Plan,
    PlanError, PlanStep, Planner, Recording, Role, SAMPLE_DT, Scenario, Side, Track, VehicleClass,
    VehicleState,
};
use cautraj_sim::{ClosedLoopCase, ClosedLoopConfig, ClosedLoopSummary, CollisionKind, Goal};
use proptest::prelude::*;

const W: f64 = 3.75;

/// A symmetric proximity score in [0, 1] (stands in for the risk crate's IS).
struct Proximity;

impl InteractionRisk for Proximity {
    fn strength(&self, a: &VehicleState, b: &VehicleState) -> f64 {
        let d = (a.s - b.s).hypot(2.0 * (a.d - b.d));
        (-d / 20.0).exp()
    }
    fn potential(&self, v: &VehicleState, s: f64, d: f64) -> f64 {
        (-(s - v.s).hypot(2.0 * (d - v.d)) / 20.0).exp()
    }
}

/// A left lane change on lanes `[0, W]` → `[W, 2W]`: every vehicle at constant speed, the
/// LCV moving laterally with a minimum-jerk profile during stage 2.
#[derive(Debug, Clone, Copy)]
struct Params {
    lc_speed: f64,
    duration: f64,
    fo: (f64, f64),
    ft: (f64, f64),
    bt: (f64, f64),
}

impl Default for Params {
    fn default() -> Self {
        Params {
            lc_speed: 25.0,
            duration: 4.0,
            fo: (45.0, 25.0),
            ft: (40.0, 26.0),
            bt: (-22.0, 25.0),
        }
    }
}

fn state(t: f64, s: f64, d: f64, vs: f64, vd: f64, ad: f64, length: f64) -> VehicleState {
    VehicleState {
        t,
        s,
        d,
        vs,
        vd,
        a_s: 0.0,
        a_d: ad,
        length,
        width: 1.9,
        lane: if d < W { 1 } else { 2 },
    }
}

fn case(p: &Params) -> LaneChange {
    let n1 = LaneChange::stage1_len();
    let n2 = (p.duration / SAMPLE_DT).round() as usize + 1;
    let n = n1 + n2 + LaneChange::stage3_len();
    let t0 = 100.0;
    let times: Vec<f64> = (0..n).map(|k| t0 + k as f64 * SAMPLE_DT).collect();
    let (t_s, t_e) = (times[n1], times[n1 + n2 - 1]);
    let (d0, d1) = (0.5 * W, 1.5 * W);
    let lc = times
        .iter()
        .map(|&t| {
            let u = ((t - t_s) / (t_e - t_s)).clamp(0.0, 1.0);
            let span = t_e - t_s;
            let pp = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
            let dp = 30.0 * u * u * (1.0 - u) * (1.0 - u) / span;
            let ddp = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (span * span);
            let s = p.lc_speed * (t - t0);
            state(
                t,
                s,
                d0 + (d1 - d0) * pp,
                p.lc_speed,
                (d1 - d0) * dp,
                (d1 - d0) * ddp,
                4.6,
            )
        })
        .collect();
    let sv = |(off, v): (f64, f64), d: f64| -> Vec<VehicleState> {
        times
            .iter()
            .map(|&t| state(t, off + v * (t - t0), d, v, 0.0, 0.0, 4.4))
            .collect()
    };
    let states = [lc, sv(p.fo, d0), sv(p.ft, d1), sv(p.bt, d1)];
    LaneChange {
        id: CaseId {
            source: "test".into(),
            recording: 7,
            lcv: 10,
            crossing_sample: 0,
            label: String::new(),
        },
        fo: 11,
        ft: 12,
        bt: 13,
        side: Side::Left,
        original_lane: Lane {
            id: 1,
            d_right: 0.0,
            d_left: W,
        },
        target_lane: Lane {
            id: 2,
            d_right: W,
            d_left: 2.0 * W,
        },
        t_s,
        t_c: t_s + 0.5 * (t_e - t_s),
        t_e,
        completion: CompletionRule::BoxInLane,
        // the quintic comes to rest laterally at t_e
        t_settle: Some(t_e),
        times,
        states,
    }
}

fn index_of(human: &[VehicleState], t: f64) -> Result<usize, PlanError> {
    human
        .iter()
        .position(|h| (h.t - t).abs() < 1e-6)
        .ok_or_else(|| PlanError::Scenario(format!("no human state at {t}")))
}

/// Returns the human trajectory from the scenario's time on; records the steps asked for.
struct HumanPlanner {
    human: Vec<VehicleState>,
    t_e: f64,
    max_steps_seen: Cell<usize>,
    /// Steps asked for by the first re-plan at or after `t_e`, and its destination's `s`
    /// ahead of the LCV.
    steps_after_arrival: Cell<Option<usize>>,
    lead_after_arrival: Cell<Option<f64>>,
}

impl HumanPlanner {
    fn new(lc: &LaneChange) -> Self {
        Self {
            human: lc.role(Role::Lc).to_vec(),
            t_e: lc.t_e,
            max_steps_seen: Cell::new(0),
            steps_after_arrival: Cell::new(None),
            lead_after_arrival: Cell::new(None),
        }
    }
}

impl Planner for HumanPlanner {
    fn plan(&self, sc: &Scenario) -> Result<Plan, PlanError> {
        self.max_steps_seen
            .set(self.max_steps_seen.get().max(sc.steps));
        if sc.ego.t > self.t_e - 1e-6 && self.steps_after_arrival.get().is_none() {
            self.steps_after_arrival.set(Some(sc.steps));
            self.lead_after_arrival
                .set(Some(sc.destination.0 - sc.ego.s));
        }
        let k = index_of(&self.human, sc.ego.t)?;
        let steps = self.human[k..]
            .iter()
            .take(sc.steps + 1)
            .map(|h| PlanStep {
                t: h.t,
                x: h.s,
                y: h.d,
                v: h.vs.hypot(h.vd),
                phi: h.vd.atan2(h.vs),
                a: h.a_s,
                delta: 0.0,
                vs: h.vs,
                vd: h.vd,
            })
            .collect();
        Ok(Plan {
            steps,
            fallbacks: 0,
            solver: None,
        })
    }
}

/// Follows the human's lateral path in time but brakes at `decel` from the current state;
/// or, with `keep_lane`, keeps its lateral position and accelerates at `-decel`.
struct Scripted {
    human: Vec<VehicleState>,
    decel: f64,
    keep_lane: bool,
}

impl Planner for Scripted {
    fn plan(&self, sc: &Scenario) -> Result<Plan, PlanError> {
        let k = index_of(&self.human, sc.ego.t)?;
        let e = sc.ego;
        let steps = (0..=sc.steps)
            .map(|j| {
                let tau = j as f64 * sc.dt;
                let v = (e.vs - self.decel * tau).max(0.0);
                let tstop = if self.decel > 0.0 {
                    (e.vs / self.decel).min(tau)
                } else {
                    tau
                };
                let x = e.s + e.vs * tstop - 0.5 * self.decel * tstop * tstop;
                let h = self.human[(k + j).min(self.human.len() - 1)];
                let (y, vy) = if self.keep_lane {
                    (e.d, 0.0)
                } else {
                    (h.d, h.vd)
                };
                PlanStep {
                    t: e.t + tau,
                    x,
                    y,
                    v: v.hypot(vy),
                    phi: vy.atan2(v.max(0.1)),
                    a: -self.decel,
                    delta: 0.0,
                    vs: v,
                    vd: vy,
                }
            })
            .collect();
        Ok(Plan {
            steps,
            fallbacks: 0,
            solver: None,
        })
    }
}

/// Fails on every call whose index is in `fail`.
struct Flaky<P> {
    inner: P,
    calls: Cell<usize>,
    fail: fn(usize) -> bool,
}

impl<P: Planner> Planner for Flaky<P> {
    fn plan(&self, sc: &Scenario) -> Result<Plan, PlanError> {
        let c = self.calls.get();
        self.calls.set(c + 1);
        if (self.fail)(c) {
            return Err(PlanError::Failed("scripted failure".into()));
        }
        self.inner.plan(sc)
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-7 * (1.0 + a.abs().max(b.abs()))
}

fn close_opt(a: Option<f64>, b: Option<f64>) -> bool {
    match (a, b) {
        (Some(x), Some(y)) => close(x, y),
        (None, None) => true,
        _ => false,
    }
}

fn assert_same_metrics(a: &cautraj_sim::CaseMetrics, b: &cautraj_sim::CaseMetrics) {
    let pairs = [
        ("progress", a.progress, b.progress),
        ("human_progress", a.human_progress, b.human_progress),
        ("progress_ratio", a.progress_ratio, b.progress_ratio),
        ("time_below_ttc", a.time_below_ttc, b.time_below_ttc),
        ("min_lon_accel", a.min_lon_accel, b.min_lon_accel),
        ("max_lon_accel", a.max_lon_accel, b.max_lon_accel),
        (
            "max_abs_lat_accel",
            a.max_abs_lat_accel,
            b.max_abs_lat_accel,
        ),
        ("max_abs_jerk", a.max_abs_jerk, b.max_abs_jerk),
        ("max_abs_lon_jerk", a.max_abs_lon_jerk, b.max_abs_lon_jerk),
        ("max_abs_yaw_rate", a.max_abs_yaw_rate, b.max_abs_yaw_rate),
        (
            "max_abs_yaw_accel",
            a.max_abs_yaw_accel,
            b.max_abs_yaw_accel,
        ),
        ("max_is", a.max_is, b.max_is),
        ("y", a.y, b.y),
    ];
    for (name, x, y) in pairs {
        assert!(close(x, y), "{name}: {x} vs {y}");
    }
    for (name, x, y) in [
        ("min_ttc", a.min_ttc, b.min_ttc),
        ("min_gap", a.min_gap, b.min_gap),
        ("completion_time", a.completion_time, b.completion_time),
        (
            "human_completion_time",
            a.human_completion_time,
            b.human_completion_time,
        ),
    ] {
        assert!(close_opt(x, y), "{name}: {x:?} vs {y:?}");
    }
    assert_eq!(a.collisions, b.collisions);
    assert_eq!(a.at_fault_collisions, b.at_fault_collisions);
    assert_eq!(a.ttc_within_bound, b.ttc_within_bound);
    assert_eq!(a.comfortable, b.comfortable);
    assert_eq!(a.lane_change_completed, b.lane_change_completed);
    assert_eq!(a.handovers, b.handovers);
    assert_eq!(a.max_handover_braking, b.max_handover_braking);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, .. ProptestConfig::default() })]

    /// A planner that reproduces the human trajectory: nobody hands over and every metric
    /// equals the open-loop replay's; the replay itself deviates by exactly 0.
    #[test]
    fn reproducing_the_human_changes_nothing(
        lc_speed in 15.0f64..35.0,
        duration in 2.0f64..7.0,
        fo in (8.0f64..80.0, 10.0f64..38.0),
        ft in (5.0f64..80.0, 10.0f64..38.0),
        bt in (-80.0f64..-6.0, 10.0f64..38.0),
    ) {
        let lc = case(&Params { lc_speed, duration, fo, ft, bt });
        let cl = ClosedLoopCase::new(&lc).unwrap();
        let cfg = ClosedLoopConfig::default();
        let replay = cl.replay(&Proximity, &cfg).unwrap();
        let run = cl.run(&HumanPlanner::new(&lc), &Proximity, &cfg).unwrap();
        prop_assert_eq!(run.metrics.handovers, 0);
        prop_assert_eq!(replay.metrics.handovers, 0);
        prop_assert_eq!(&replay.lcv, &replay.human);
        let dev = run
            .lcv
            .iter()
            .zip(&run.human)
            .map(|(a, b)| (a.s - b.s).hypot(a.d - b.d).max((a.vd - b.vd).abs()))
            .fold(0.0, f64::max);
        prop_assert!(dev < 1e-9, "{dev}");
        assert_same_metrics(&run.metrics, &replay.metrics);
        prop_assert_eq!(run.metrics.replan_failures, 0);
        prop_assert_eq!(run.metrics.replans, run.times.len() - 1);
        // the others are exactly their recordings
        for v in &run.vehicles {
            prop_assert_eq!(&v.closed_loop, &v.replay);
        }
    }
}

#[test]
fn braking_in_front_of_bt_makes_it_hand_over_and_brake() {
    let lc = case(&Params::default());
    let cl = ClosedLoopCase::new(&lc).unwrap();
    let cfg = ClosedLoopConfig::default();
    let planner = Scripted {
        human: lc.role(Role::Lc).to_vec(),
        decel: 4.0,
        keep_lane: false,
    };
    let run = cl.run(&planner, &Proximity, &cfg).unwrap();
    let bt = run
        .vehicles
        .iter()
        .find(|v| v.role == Some(Role::Bt))
        .unwrap();
    let ho = bt.handover.expect("BT hands over");
    assert_eq!(ho.leader, lc.id.lcv);
    assert!(ho.gap < ho.desired_gap);
    assert!(ho.min_accel < -2.0, "BT brakes: {}", ho.min_accel);
    // it ends up behind its recorded position, slower
    let (last, rec) = (
        bt.closed_loop.last().unwrap().unwrap(),
        bt.replay.last().unwrap().unwrap(),
    );
    assert!(last.s < rec.s - 5.0 && last.vs < rec.vs - 2.0);
    // FO and FT are ahead and never react
    for v in run.vehicles.iter().filter(|v| v.role != Some(Role::Bt)) {
        assert!(v.handover.is_none());
        assert_eq!(v.closed_loop, v.replay);
    }
    let m = &run.metrics;
    assert_eq!((m.handovers, m.sv_handovers), (1, 1));
    assert!(close(m.max_handover_braking, -ho.min_accel));
    assert!(m.progress_ratio < 0.9);
    assert!(
        !m.comfortable,
        "the sudden braking jerks beyond nuPlan's bound: {m:?}"
    );
    // the replay of the same case: BT keeps replaying
    let replay = cl.replay(&Proximity, &cfg).unwrap();
    assert_eq!(replay.metrics.handovers, 0);
}

#[test]
fn driving_into_fo_is_an_at_fault_front_collision() {
    let lc = case(&Params {
        fo: (30.0, 20.0),
        ..Params::default()
    });
    let cl = ClosedLoopCase::new(&lc).unwrap();
    let planner = Scripted {
        human: lc.role(Role::Lc).to_vec(),
        decel: -2.0,
        keep_lane: true,
    };
    let run = cl
        .run(&planner, &Proximity, &ClosedLoopConfig::default())
        .unwrap();
    let c = run
        .collisions
        .iter()
        .find(|c| c.role == Some(Role::Fo))
        .expect("collides with FO");
    assert_eq!(c.kind, CollisionKind::ActiveFront);
    assert!(c.at_fault && c.delta_v > 1.0);
    let m = &run.metrics;
    assert!(m.at_fault_collisions >= 1 && m.collisions >= m.at_fault_collisions);
    assert_eq!(m.min_ttc, Some(0.0));
    assert!(!m.ttc_within_bound && m.time_below_ttc > 0.0);
    assert!(m.min_gap.unwrap() < 0.0);
    assert!(!m.lane_change_completed);
    // the human lane change of the same case is collision free
    let replay = cl.replay(&Proximity, &ClosedLoopConfig::default()).unwrap();
    assert_eq!(replay.metrics.collisions, 0);
    assert!(replay.metrics.lane_change_completed);
}

#[test]
fn a_closing_leader_gives_a_time_to_collision_inside_the_horizon() {
    // the LCV keeps its lane at 25 m/s behind an FO at 20 m/s, 30 m bumper to bumper at
    // t_s: the gap closes at 5 m/s and the run ends before contact
    let probe = case(&Params::default());
    let lead = probe.t_s - probe.times[0];
    let half_lengths = 0.5 * (4.6 + 4.4);
    let lc = case(&Params {
        fo: (30.0 + half_lengths + 5.0 * lead, 20.0),
        ..Params::default()
    });
    let planner = Scripted {
        human: lc.role(Role::Lc).to_vec(),
        decel: 0.0,
        keep_lane: true,
    };
    let cfg = ClosedLoopConfig::default();
    let run = ClosedLoopCase::new(&lc)
        .unwrap()
        .run(&planner, &Proximity, &cfg)
        .unwrap();
    let m = &run.metrics;
    assert_eq!(m.collisions, 0, "{:?}", run.collisions);
    // the smallest TTC is at the last sample: its gap over the closing speed, to the
    // projection step
    let gap_end = 30.0 - 5.0 * (run.times.last().unwrap() - lc.t_s);
    assert!(
        gap_end > 0.0 && gap_end / 5.0 < cfg.ttc.horizon - 0.2,
        "{gap_end}"
    );
    let ttc = m.min_ttc.expect("a closing leader inside the horizon");
    assert!(
        (ttc - gap_end / 5.0).abs() <= cfg.ttc.step + 1e-9,
        "{ttc} vs {}",
        gap_end / 5.0
    );
    assert_eq!(m.ttc_within_bound, ttc >= cfg.ttc.threshold);
    assert_eq!(m.time_below_ttc > 0.0, ttc < cfg.ttc.threshold);
    let gap = m.min_gap.expect("FO overlaps laterally all along");
    assert!((gap - gap_end).abs() < 0.05, "{gap} vs {gap_end}");
}

#[test]
fn a_follower_that_cannot_brake_hits_the_lcv_from_behind_not_at_fault() {
    let lc = case(&Params::default());
    let cl = ClosedLoopCase::new(&lc).unwrap();
    let cfg = ClosedLoopConfig {
        max_decel: 0.3,
        ..ClosedLoopConfig::default()
    };
    let planner = Scripted {
        human: lc.role(Role::Lc).to_vec(),
        decel: 6.0,
        keep_lane: false,
    };
    let run = cl.run(&planner, &Proximity, &cfg).unwrap();
    let c = run
        .collisions
        .iter()
        .find(|c| c.role == Some(Role::Bt))
        .expect("BT runs into the LCV");
    assert_eq!(c.kind, CollisionKind::ActiveRear, "{c:?}");
    assert!(!c.at_fault);
    assert_eq!(run.metrics.at_fault_collisions, 0);
    assert_eq!(
        run.metrics.hard_braking, 0,
        "BT could brake 0.3 m/s² at most"
    );
}

#[test]
fn runs_are_deterministic() {
    let lc = case(&Params::default());
    let cl = ClosedLoopCase::new(&lc).unwrap();
    let cfg = ClosedLoopConfig::default();
    let planner = Scripted {
        human: lc.role(Role::Lc).to_vec(),
        decel: 3.0,
        keep_lane: false,
    };
    let a = cl.run(&planner, &Proximity, &cfg).unwrap();
    let b = cl.run(&planner, &Proximity, &cfg).unwrap();
    assert_eq!(a, b);
    assert_eq!(
        serde_json::to_string(&a).unwrap(),
        serde_json::to_string(&b).unwrap()
    );
    assert!(a.metrics.handovers > 0, "the run exercises the IDM path");
}

/// The whole recording takes part: the vehicle behind BT hands over when BT (handed over
/// itself) brakes; a vehicle in another carriageway or far away does not take part.
#[test]
fn with_the_recording_a_braking_bt_makes_its_follower_hand_over() {
    let lc = case(&Params::default());
    let lane = |id: i32, lo: f64| Lane {
        id,
        d_right: lo,
        d_left: lo + W,
    };
    let track = |id: u32, states: Vec<VehicleState>| Track {
        id,
        class: VehicleClass::Car,
        direction: Direction::Lower,
        length: states[0].length,
        width: states[0].width,
        states,
        neighbours: None,
    };
    let shifted = |role: Role, ds: f64| -> Vec<VehicleState> {
        lc.role(role)
            .iter()
            .map(|s| VehicleState { s: s.s + ds, ..*s })
            .collect()
    };
    let mut tracks = vec![
        track(10, lc.role(Role::Lc).to_vec()),
        track(11, lc.role(Role::Fo).to_vec()),
        track(12, lc.role(Role::Ft).to_vec()),
        track(13, lc.role(Role::Bt).to_vec()),
        // 20 m behind BT, same speed
        track(14, shifted(Role::Bt, -20.0)),
        // far behind: not near the LCV during the run
        track(15, shifted(Role::Bt, -900.0)),
    ];
    let mut other_dir = track(16, shifted(Role::Bt, -20.0));
    other_dir.direction = Direction::Upper;
    tracks.push(other_dir);
    let rec = Recording {
        id: 7,
        source: "test".into(),
        frame_rate: 25.0,
        speed_limit: None,
        carriageways: vec![Carriageway {
            direction: Direction::Lower,
            lanes: vec![lane(1, 0.0), lane(2, W)],
        }],
        tracks,
        rows_read: 0,
        label: String::new(),
    };
    let cl = ClosedLoopCase::new(&lc).unwrap().with_recording(&rec);
    let cfg = ClosedLoopConfig::default();
    let planner = Scripted {
        human: lc.role(Role::Lc).to_vec(),
        decel: 4.0,
        keep_lane: false,
    };
    let run = cl.run(&planner, &Proximity, &cfg).unwrap();
    let ids: Vec<u32> = run.vehicles.iter().map(|v| v.id).collect();
    assert_eq!(ids, vec![11, 12, 13, 14]);
    let by = |id: u32| run.vehicles.iter().find(|v| v.id == id).unwrap();
    assert_eq!(by(13).handover.unwrap().leader, 10);
    let follower = by(14).handover.expect("BT's follower hands over");
    assert_eq!(follower.leader, 13);
    assert!(follower.t > by(13).handover.unwrap().t);
    assert_eq!(run.metrics.handovers, 2);
    assert_eq!(run.metrics.sv_handovers, 1);
    // the same recording replayed: nobody reacts, the follower is only replayed
    let replay = cl.replay(&Proximity, &cfg).unwrap();
    assert_eq!(replay.metrics.handovers, 0);
    // a recording that is not the case's
    let other = Recording {
        id: 8,
        ..rec.clone()
    };
    let err = ClosedLoopCase::new(&lc)
        .unwrap()
        .with_recording(&other)
        .run(&planner, &Proximity, &cfg)
        .unwrap_err();
    assert!(
        err.to_string().contains("not the case's recording"),
        "{err}"
    );
}

#[test]
fn failed_replans_fall_back_on_the_last_plan() {
    let lc = case(&Params::default());
    let cl = ClosedLoopCase::new(&lc).unwrap();
    let cfg = ClosedLoopConfig::default();
    let every_other = Flaky {
        inner: HumanPlanner::new(&lc),
        calls: Cell::new(0),
        fail: |c| c % 2 == 1,
    };
    let run = cl.run(&every_other, &Proximity, &cfg).unwrap();
    let n = run.times.len() - 1;
    assert_eq!(run.metrics.replans, n);
    assert_eq!(run.metrics.replan_failures, n / 2);
    // the fallback is the human plan's next step: still the human trajectory
    for (a, b) in run.lcv.iter().zip(&run.human) {
        assert!((a.s - b.s).hypot(a.d - b.d) < 1e-9, "{a:?} vs {b:?}");
    }
    let first_fails = Flaky {
        inner: HumanPlanner::new(&lc),
        calls: Cell::new(0),
        fail: |c| c == 0,
    };
    let err = cl.run(&first_fails, &Proximity, &cfg).unwrap_err();
    assert!(err.to_string().contains("no plan to fall back on"), "{err}");
}

#[test]
fn the_lookahead_bounds_the_replan_steps_and_the_goal_is_the_human_one() {
    let lc = case(&Params::default());
    let cl = ClosedLoopCase::new(&lc).unwrap();
    let h = lc.role(Role::Lc);
    let k_e = lc
        .times
        .iter()
        .position(|&t| (t - lc.t_e).abs() < 1e-9)
        .unwrap();
    assert_eq!(
        cl.goal,
        Goal {
            destination: (h[k_e].s, h[k_e].d),
            arrival: h[k_e].t,
            desired_speed: h[k_e].vs,
            road_edges: (0.0, 2.0 * W),
        }
    );
    let p = HumanPlanner::new(&lc);
    let full = cl
        .run(&p, &Proximity, &ClosedLoopConfig::default())
        .unwrap();
    // up to the arrival at t_e (stage 2), then stage 3 to the end of the run
    let k_s = lc
        .times
        .iter()
        .position(|&t| (t - lc.t_s).abs() < 1e-9)
        .unwrap();
    assert_eq!(p.max_steps_seen.get(), k_e - k_s);
    assert_eq!(p.steps_after_arrival.get(), Some(LaneChange::stage3_len()));
    let p = HumanPlanner::new(&lc);
    let cfg = ClosedLoopConfig {
        lookahead_s: Some(1.0),
        ..ClosedLoopConfig::default()
    };
    let short = cl.run(&p, &Proximity, &cfg).unwrap();
    assert_eq!(p.max_steps_seen.get(), 5);
    // after the arrival the destination slides: 1 s of travel ahead (25 m/s)
    let lead = p.lead_after_arrival.get().unwrap();
    assert!((lead - 25.0).abs() < 1e-6, "{lead}");
    assert_eq!(short.metrics, full.metrics);
    // bad settings are refused
    for bad in [
        ClosedLoopConfig {
            lookahead_s: Some(0.1),
            ..ClosedLoopConfig::default()
        },
        ClosedLoopConfig {
            substeps: 0,
            ..ClosedLoopConfig::default()
        },
        ClosedLoopConfig {
            plan_steps: 1,
            ..ClosedLoopConfig::default()
        },
        ClosedLoopConfig {
            max_decel: f64::NAN,
            ..ClosedLoopConfig::default()
        },
    ] {
        assert!(cl.replay(&Proximity, &bad).is_err());
    }
    // a summary of the two runs and a failed case
    let s = ClosedLoopSummary::of(&[Some(full.metrics), Some(short.metrics), None]);
    assert_eq!((s.cases, s.failed, s.collisions, s.handovers), (3, 1, 0, 0));
    assert_eq!(s.lane_change_completed, 1.0);
}

/// A case with a tail after stage 3 (the lateral settling comes later) runs to its last
/// sample; with the goal of a planning window that ends there, every re-plan before it
/// plans to arrive at it, and reproducing the human still changes nothing.
#[test]
fn a_window_goal_with_a_tail_plans_to_its_end() {
    let mut lc = case(&Params::default());
    let extra = 6;
    for _ in 0..extra {
        let t = lc.times[lc.times.len() - 1] + SAMPLE_DT;
        lc.times.push(t);
        for r in &mut lc.states {
            let last = r[r.len() - 1];
            r.push(VehicleState {
                t,
                s: last.s + last.vs * SAMPLE_DT,
                ..last
            });
        }
    }
    let n = lc.times.len();
    lc.t_settle = Some(lc.times[n - 1]);
    let k_s = lc.index_of(lc.t_s);
    let h = lc.role(Role::Lc);
    let window = Scenario {
        ego: h[k_s],
        destination: (h[n - 1].s, h[n - 1].d),
        desired_speed: h[n - 1].vs,
        steps: n - 1 - k_s,
        dt: SAMPLE_DT,
        surrounding: Vec::new(),
        road_edges: (0.0, 2.0 * W),
    };
    let goal = Goal::from_scenario(&window);
    assert!((goal.arrival - lc.times[n - 1]).abs() < 1e-9);
    assert_eq!(goal.destination, window.destination);
    let cl = ClosedLoopCase::new(&lc).unwrap().with_goal(goal);
    let cfg = ClosedLoopConfig::default();
    let p = HumanPlanner::new(&lc);
    let run = cl.run(&p, &Proximity, &cfg).unwrap();
    assert_eq!(run.times.len(), n - k_s);
    assert!((run.times[run.times.len() - 1] - lc.times[n - 1]).abs() < 1e-9);
    // the first re-plan asks for the whole window, none goes past it
    assert_eq!(p.max_steps_seen.get(), n - 1 - k_s);
    let replay = cl.replay(&Proximity, &cfg).unwrap();
    assert_same_metrics(&run.metrics, &replay.metrics);
    assert_eq!(run.metrics.handovers, 0);
}
