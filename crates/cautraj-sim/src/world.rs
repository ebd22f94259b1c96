//! The simulation core: arrivals, IDM/MOBIL dynamics, lateral profiles, collision check,
//! per-frame recording of highD rows, and the final assembly into a [`SimOutput`].

use std::collections::{HashMap, VecDeque};
use std::sync::Arc;

use cautraj_core::{Side, VehicleClass};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::config::{ClassConfig, SimConfig};
use crate::driver::{Driver, idm, min_jerk};
use crate::geometry::Geometry;
use crate::output::{LaneChangeLogEntry, SimOutput, SimTrack, TrackRow};
use crate::reactive::{self, DriverBehaviour, Traits};
use crate::{DT, FRAME_RATE, SimError};

/// Random stream of a vehicle's reactive traits: `REACTIVE_STREAM | index`, apart from the
/// stream of its IDM/MOBIL parameters (`index`) so that both behaviours share those.
const REACTIVE_STREAM: u64 = 1 << 41;

/// Lateral speed threshold of the start detector (docs/FORMATS.md 2.2).
pub(crate) const V_THRESHOLD: f64 = 0.1;

/// Rounds to two decimals, the precision of the written highD files.
pub(crate) fn round2(v: f64) -> f64 {
    let r = (v * 100.0).round();
    if r == 0.0 { 0.0 } else { r / 100.0 }
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct Arrival {
    frame: i64,
    dir: usize,
    lane: usize,
    truck: bool,
}

#[derive(Debug, Clone)]
pub(crate) struct LcState {
    from: usize,
    to: usize,
    tau: f64,
    rate: f64,
    d_from: f64,
    d_to: f64,
    /// The box has left the original lane: it no longer occupies it.
    released: bool,
    log: usize,
    /// Reactive behaviour only.
    react: Option<Manoeuvre>,
}

/// A reactive driver's running lane change: fixed at the start of the move from the
/// conditions then (stage 1), except the lateral rate multiplier.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Manoeuvre {
    desire: f64,
    /// Response frequency to BT (rad/s).
    omega: f64,
    /// Lateral rate multiplier (1: the planned profile; below 1 while yielding to BT).
    hes: f64,
}

/// A reactive driver's lane-change plan before the move.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Prep {
    target: usize,
    since: i64,
    desire: f64,
}

/// The headway relaxation after a reactive driver's lane change.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Relax {
    at_end: f64,
    since: i64,
}

/// MOBIL's evaluation of one target lane, with its leader and follower there.
#[derive(Debug, Clone, Copy)]
struct Mobil {
    margin: f64,
    safe: bool,
    lead: Option<usize>,
    foll: Option<usize>,
}

#[derive(Debug, Clone)]
pub(crate) struct Veh {
    pub idx: u32,
    pub dir: usize,
    pub truck: bool,
    pub len: f64,
    pub wid: f64,
    pub drv: Driver,
    pub s: f64,
    pub v: f64,
    pub acc: f64,
    pub lane: usize,
    base_d: f64,
    base_vd: f64,
    base_ad: f64,
    pub d: f64,
    pub vd: f64,
    pub ad: f64,
    pub lc: Option<LcState>,
    next_decision: i64,
    cooldown_until: i64,
    drift_off: f64,
    drift_rate: f64,
    drift_until: i64,
    rng: ChaCha8Rng,
    lc_min: f64,
    lc_max: f64,
    /// Reactive behaviour only: the driver's traits, its plan and its headway relaxation.
    react: Option<Traits>,
    prep: Option<Prep>,
    relax: Option<Relax>,
}

impl Veh {
    fn front(&self) -> f64 {
        self.s + 0.5 * self.len
    }
    fn rear(&self) -> f64 {
        self.s - 0.5 * self.len
    }
    fn occupies(&self, j: usize) -> bool {
        match &self.lc {
            Some(lc) => lc.to == j || (lc.from == j && !lc.released),
            None => self.lane == j,
        }
    }
}

/// Raw lane change as the dynamics see it (internal indices, simulation frames).
#[derive(Debug, Clone)]
pub(crate) struct RawLc {
    idx: u32,
    dir: usize,
    from: usize,
    to: usize,
    start_frame: i64,
    end_frame: Option<i64>,
    duration: f64,
}

/// A modification applied when the simulation reaches `frame` (interventions).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Action {
    pub frame: i64,
    pub idx: u32,
    pub kind: ActionKind,
}

#[derive(Debug, Clone, Copy)]
pub(crate) enum ActionKind {
    /// Offset the speed and the IDM desired speed (m/s).
    Speed(f64),
    /// Change the mean lateral speed of the running lane change by this much (m/s) by
    /// scaling the profile's rate.
    LcLateral(f64),
    /// Add a lateral velocity (m/s, positive = driver's left) until frame `until`.
    Drift { rate: f64, until: i64 },
}

/// The complete dynamic state; cloning it is a snapshot.
#[derive(Debug, Clone)]
pub(crate) struct World {
    pub cfg: Arc<SimConfig>,
    pub geo: Arc<Geometry>,
    pub seed: u64,
    arrivals: Arc<Vec<Arrival>>,
    next_arrival: usize,
    queues: Vec<VecDeque<Veh>>,
    pub vehicles: Vec<Veh>,
    /// Frame of the current state (frames ≤ 0 are warm-up).
    pub frame: i64,
    lcs: Vec<RawLc>,
    lists: Vec<Vec<usize>>,
    /// Scratch of [`World::build_lists`]: `(s, index, position)` of one lane's vehicles.
    keyed: Vec<(f64, u32, usize)>,
    acc: Vec<f64>,
    /// Per vehicle, the target of the lateral rate multiplier (reactive behaviour; NaN:
    /// none).
    hes: Vec<f64>,
    /// When set, only this carriageway is simulated ([`World::keep_direction`]).
    only_dir: Option<usize>,
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

impl World {
    pub fn new(cfg: &SimConfig, seed: u64) -> Result<World, SimError> {
        cfg.validate()?;
        let (upper, lower) = cfg.markings();
        let geo = Geometry::new(cfg.lanes, cfg.section_length, upper, lower);
        let warm = (cfg.warmup_s * FRAME_RATE as f64).round() as i64;
        let end = cfg.num_frames() as i64;
        let mut arrivals = Vec::new();
        let wc = cfg.lane_weights(false);
        let wt = cfg.lane_weights(true);
        let (sc, st) = (wc.iter().sum::<f64>(), wt.iter().sum::<f64>());
        for dir in 0..2 {
            for lane in 0..cfg.lanes {
                // per-lane demand split by class; headways follow Cowan's M3 model: a share
                // of bunched vehicles arriving right behind their leader (they enter as soon
                // as the spawn gap allows, i.e. in car following), the rest free with a
                // shifted exponential headway
                let q_truck = cfg.flow_veh_h[dir] / 3600.0 * cfg.truck_share * wt[lane] / st;
                let q_car = cfg.flow_veh_h[dir] / 3600.0 * (1.0 - cfg.truck_share) * wc[lane] / sc;
                let rate = q_truck + q_car;
                if rate <= 0.0 {
                    continue;
                }
                let p_truck = q_truck / rate;
                let bunched = cfg.bunched_share;
                let shift = cfg.min_headway_s;
                let free_mean = ((1.0 / rate - bunched * cfg.bunched_headway_s) / (1.0 - bunched)
                    - shift)
                    .max(0.1);
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                rng.set_stream(1 << 40 | (dir * 16 + lane) as u64);
                let mut t = -warm as f64 * DT;
                loop {
                    let u: f64 = rng.random::<f64>();
                    let h = if rng.random::<f64>() < bunched {
                        cfg.bunched_headway_s
                    } else {
                        shift - (1.0 - u).ln() * free_mean
                    };
                    t += h;
                    let frame = (t * FRAME_RATE as f64).ceil() as i64;
                    if frame > end {
                        break;
                    }
                    let truck = rng.random::<f64>() < p_truck;
                    arrivals.push(Arrival {
                        frame: frame.max(-warm + 1),
                        dir,
                        lane,
                        truck,
                    });
                }
            }
        }
        arrivals.sort_by_key(|a| (a.frame, a.dir, a.lane));
        Ok(World {
            cfg: Arc::new(cfg.clone()),
            geo: Arc::new(geo),
            seed,
            arrivals: Arc::new(arrivals),
            next_arrival: 0,
            queues: vec![VecDeque::new(); 2 * cfg.lanes],
            vehicles: Vec::new(),
            frame: -warm,
            lcs: Vec::new(),
            lists: vec![Vec::new(); 2 * cfg.lanes],
            keyed: Vec::new(),
            acc: Vec::new(),
            hes: Vec::new(),
            only_dir: None,
        })
    }

    /// Drops every vehicle (on the road and queued) of the other carriageway and spawns
    /// none there from now on. The carriageways never interact (neighbour lists, MOBIL,
    /// the reactive drivers, spawning and the collision check are all per direction, and
    /// every vehicle draws from its own random stream), so the vehicles of `dir` then move
    /// exactly as in the full world: what a re-run of an intervention on that side needs.
    pub fn keep_direction(&mut self, dir: usize) {
        self.vehicles.retain(|v| v.dir == dir);
        let n = self.cfg.lanes;
        for (q, queue) in self.queues.iter_mut().enumerate() {
            if q / n != dir {
                queue.clear();
            }
        }
        self.only_dir = Some(dir);
    }

    /// Creates the vehicle of arrival `idx` from its own random stream.
    fn make_vehicle(&self, idx: usize) -> Veh {
        let a = self.arrivals[idx];
        let cfg = &self.cfg;
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(idx as u64);
        let c: &ClassConfig = if a.truck { &cfg.truck } else { &cfg.car };
        let mut z = || normal(&mut rng);
        let len = c.length.at(z());
        let wid = c.width.at(z());
        let drv = Driver {
            v0: c.desired_speed.at(z()),
            t_headway: c.time_headway.at(z()),
            s0: c.min_gap.at(z()),
            a: c.accel.at(z()),
            b: c.decel.at(z()),
            politeness: c.politeness.at(z()),
            threshold: c.threshold.at(z()),
            bias: c.keep_right_bias.at(z()),
            lc_duration: c.lc_duration.at(z()),
            wander_amp: 0.0,
            wander_omega: 0.0,
            wander_phase: 0.0,
        };
        let off_sd = cfg.lane_offset_sd;
        let offset = (off_sd * z()).clamp(-2.5 * off_sd, 2.5 * off_sd);
        let mut drv = drv;
        let [a0, a1] = cfg.wander_amplitude;
        let [p0, p1] = cfg.wander_period;
        drv.wander_amp = a0 + (a1 - a0) * rng.random::<f64>();
        drv.wander_omega = 2.0 * std::f64::consts::PI / (p0 + (p1 - p0) * rng.random::<f64>());
        drv.wander_phase = 2.0 * std::f64::consts::PI * rng.random::<f64>();
        let base_d = self.geo.centre(a.dir, a.lane) + offset;
        let interval = (cfg.decision_interval_s * FRAME_RATE as f64)
            .round()
            .max(1.0) as i64;
        let react = (cfg.behaviour == DriverBehaviour::Reactive).then(|| {
            let mut r = ChaCha8Rng::seed_from_u64(self.seed);
            r.set_stream(REACTIVE_STREAM | idx as u64);
            Traits::draw(&cfg.reactive, &mut r)
        });
        if react.is_some() {
            drv.threshold = (drv.threshold - cfg.reactive.threshold_offset).max(0.0);
        }
        Veh {
            idx: idx as u32,
            dir: a.dir,
            truck: a.truck,
            len,
            wid,
            drv,
            s: -cfg.upstream_length,
            v: drv.v0,
            acc: 0.0,
            lane: a.lane,
            base_d,
            base_vd: 0.0,
            base_ad: 0.0,
            d: base_d,
            vd: 0.0,
            ad: 0.0,
            lc: None,
            next_decision: a.frame + (idx as i64 % interval),
            cooldown_until: a.frame + (3.0 * FRAME_RATE as f64) as i64,
            drift_off: 0.0,
            drift_rate: 0.0,
            drift_until: i64::MIN,
            rng,
            lc_min: c.lc_duration.min,
            lc_max: c.lc_duration.max,
            react,
            prep: None,
            relax: None,
        }
    }

    pub fn position_of(&self, idx: u32) -> Option<usize> {
        self.vehicles.binary_search_by_key(&idx, |v| v.idx).ok()
    }

    fn build_lists(&mut self) {
        let n = self.cfg.lanes;
        for l in &mut self.lists {
            l.clear();
        }
        // in reverse: the vehicles are in arrival order, so from downstream to upstream in
        // each lane, and reversed they come nearly sorted by position, the cheap case of
        // the sort below (whose result does not depend on the input order: its keys are
        // unique)
        for (p, v) in self.vehicles.iter().enumerate().rev() {
            for j in 0..n {
                if v.occupies(j) {
                    self.lists[v.dir * n + j].push(p);
                }
            }
        }
        // sorted by (position, index) with the keys beside the vehicles: a comparison then
        // reads no vehicle (the lists are re-sorted every frame)
        let veh = &self.vehicles;
        let keyed = &mut self.keyed;
        for l in &mut self.lists {
            keyed.clear();
            keyed.extend(l.iter().map(|&p| (veh[p].s, veh[p].idx, p)));
            keyed.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            l.clear();
            l.extend(keyed.iter().map(|k| k.2));
        }
    }

    /// IDM acceleration of vehicle `p` behind vehicle `q` (or on a free road).
    fn idm_behind(&self, p: usize, q: Option<usize>) -> f64 {
        let e = &self.vehicles[p];
        let leader = q.map(|q| {
            let l = &self.vehicles[q];
            (l.rear() - e.front(), e.v - l.v)
        });
        idm(&e.drv, e.v, leader)
    }

    /// Leader and follower of a position `s` in a lane list, skipping vehicle `p` itself.
    fn around(&self, list: &[usize], s: f64, p: usize) -> (Option<usize>, Option<usize>) {
        let mut lead = None;
        let mut foll = None;
        for &q in list {
            if q == p {
                continue;
            }
            if self.vehicles[q].s > s {
                lead = Some(q);
                break;
            }
            foll = Some(q);
        }
        (lead, foll)
    }

    /// Advances the state by one frame, applying the actions scheduled for the new frame.
    pub fn step(&mut self, actions: &[Action]) -> Result<(), SimError> {
        let f = self.frame + 1;
        let n = self.cfg.lanes;
        for a in actions.iter().filter(|a| a.frame == f) {
            if let Some(p) = self.position_of(a.idx) {
                let v = &mut self.vehicles[p];
                match a.kind {
                    ActionKind::Speed(delta) => {
                        v.v = (v.v + delta).max(0.0);
                        v.drv.v0 = (v.drv.v0 + delta).max(1.0);
                    }
                    ActionKind::LcLateral(delta) => {
                        if let Some(lc) = &mut v.lc {
                            let mean = (lc.d_to - lc.d_from).abs() * lc.rate;
                            if mean > 0.0 {
                                lc.rate *= ((mean + delta) / mean).max(0.2);
                            }
                        }
                    }
                    ActionKind::Drift { rate, until } => {
                        v.drift_rate = rate;
                        v.drift_until = until;
                    }
                }
            }
        }
        self.build_lists();
        // accelerations: the minimum over every lane the vehicle occupies
        let mut acc = std::mem::take(&mut self.acc);
        acc.clear();
        let reactive = self.cfg.behaviour == DriverBehaviour::Reactive;
        let mut hes = std::mem::take(&mut self.hes);
        hes.clear();
        for p in 0..self.vehicles.len() {
            if reactive {
                let r = self.reactive_accel(p, f);
                hes.push(r.map_or(f64::NAN, |(_, h)| h));
                if let Some((a, _)) = r {
                    acc.push(a.clamp(-self.cfg.max_decel, self.vehicles[p].drv.a));
                    continue;
                }
            }
            let v = &self.vehicles[p];
            let mut a = f64::INFINITY;
            for j in 0..n {
                if v.occupies(j) {
                    let list = &self.lists[v.dir * n + j];
                    let (lead, _) = self.around(list, v.s, p);
                    a = a.min(self.idm_behind(p, lead));
                }
            }
            let v = &self.vehicles[p];
            acc.push(a.clamp(-self.cfg.max_decel, v.drv.a));
        }
        self.acc = acc;
        self.decide(f);
        // integrate
        let t = f as f64 * DT;
        let cooldown = (self.cfg.lc_cooldown_s * FRAME_RATE as f64).round() as i64;
        let rc = &self.cfg.reactive;
        let geo = &self.geo;
        for p in 0..self.vehicles.len() {
            let a = self.acc[p];
            let v = &mut self.vehicles[p];
            let v_new = v.v + a * DT;
            if v_new < 0.0 {
                if a < 0.0 {
                    v.s += -v.v * v.v / (2.0 * a);
                }
                v.v = 0.0;
                v.acc = if v.v == 0.0 && a < 0.0 { 0.0 } else { a };
            } else {
                v.s += v.v * DT + 0.5 * a * DT * DT;
                v.v = v_new;
                v.acc = a;
            }
            if let Some(lc) = &mut v.lc {
                // the reactive driver's rate multiplier follows its target (first order)
                let rate = match &mut lc.react {
                    Some(m) => {
                        let target = hes.get(p).copied().unwrap_or(f64::NAN);
                        if target.is_finite() {
                            let k = (DT / rc.hesitation_time_s).min(1.0);
                            m.hes += (target - m.hes) * k;
                        }
                        lc.rate * m.hes
                    }
                    None => lc.rate,
                };
                lc.tau += rate * DT;
                let (pp, dp, ddp) = min_jerk(lc.tau);
                let delta = lc.d_to - lc.d_from;
                v.base_d = lc.d_from + delta * pp;
                v.base_vd = delta * dp * rate;
                v.base_ad = delta * ddp * rate * rate;
                let (r, l) = geo.bounds[v.dir][lc.from];
                let d_now = v.base_d + v.drift_off;
                if (lc.to > lc.from && d_now - 0.5 * v.wid >= l)
                    || (lc.to < lc.from && d_now + 0.5 * v.wid <= r)
                {
                    lc.released = true;
                }
                if lc.tau >= 1.0 {
                    v.lane = lc.to;
                    v.base_d = lc.d_to;
                    v.base_vd = 0.0;
                    v.base_ad = 0.0;
                    self.lcs[lc.log].end_frame = Some(f);
                    if let Some(m) = lc.react {
                        v.relax = Some(Relax {
                            at_end: reactive::headway_factor(rc, m.desire),
                            since: f,
                        });
                    }
                    v.lc = None;
                    v.cooldown_until = f + cooldown;
                }
            }
            if let Some(rx) = v.relax
                && (f - rx.since) as f64 * DT >= rc.relaxation_time_s
            {
                v.relax = None;
            }
            let mut drift_vd = 0.0;
            if f <= v.drift_until {
                // the drift stays inside the vehicle's lane (box plus the wander amplitude and
                // 5 cm), so a lateral-speed intervention never pushes a box into a neighbour
                let off = v.drift_off + v.drift_rate * DT;
                let (r, l) = geo.bounds[v.dir][v.lane];
                let half = 0.5 * v.wid + v.drv.wander_amp + 0.05;
                let d_new = v.base_d + off;
                if v.lc.is_some() || (d_new - half >= r && d_new + half <= l) {
                    v.drift_off = off;
                    drift_vd = v.drift_rate;
                } else {
                    v.drift_until = f - 1;
                }
            }
            let w = &v.drv;
            let ph = w.wander_omega * t + w.wander_phase;
            v.d = v.base_d + v.drift_off + w.wander_amp * ph.sin();
            v.vd = v.base_vd + drift_vd + w.wander_amp * w.wander_omega * ph.cos();
            v.ad = v.base_ad - w.wander_amp * w.wander_omega * w.wander_omega * ph.sin();
        }
        self.hes = hes;
        // leave downstream
        let exit = self.cfg.section_length + self.cfg.downstream_length;
        self.vehicles.retain(|v| v.rear() <= exit);
        self.frame = f;
        self.spawn(f);
        self.check_collisions(f)
    }

    /// MOBIL decisions (Kesting, Treiber & Helbing 2007) with keep-right bias; for reactive
    /// drivers a decision starts, keeps, starts the move of or abandons a plan
    /// ([`World::decide_reactive`]).
    fn decide(&mut self, f: i64) {
        let n = self.cfg.lanes;
        let interval = (self.cfg.decision_interval_s * FRAME_RATE as f64)
            .round()
            .max(1.0) as i64;
        let s_min = -self.cfg.upstream_length + 30.0;
        let s_max = self.cfg.section_length + self.cfg.downstream_length - 60.0;
        let reactive = self.cfg.behaviour == DriverBehaviour::Reactive;
        for p in 0..self.vehicles.len() {
            let e = &self.vehicles[p];
            let in_range = e.s >= s_min && e.s <= s_max;
            if reactive && e.prep.is_some() && !in_range {
                self.vehicles[p].prep = None;
                continue;
            }
            if e.lc.is_some() || f < e.next_decision || f < e.cooldown_until || !in_range {
                continue;
            }
            if reactive {
                self.decide_reactive(p, f, interval);
                continue;
            }
            let own = self.around(&self.lists[e.dir * n + e.lane], e.s, p);
            let mut best: Option<(f64, usize)> = None;
            for target in [e.lane + 1, e.lane.wrapping_sub(1)] {
                if target >= n {
                    continue;
                }
                let m = self.mobil(p, target, own, self.acc[p]);
                if m.safe && m.margin > 0.0 && best.is_none_or(|(b, _)| m.margin > b) {
                    best = Some((m.margin, target));
                }
            }
            self.vehicles[p].next_decision = f + interval;
            if let Some((_, target)) = best {
                self.start_lane_change(p, target, f, None);
            }
        }
    }

    /// MOBIL's incentive and safety criteria for a change of vehicle `p` to lane `target`;
    /// `own` are its leader and follower in its lane and `a_own` its acceleration there.
    fn mobil(
        &self,
        p: usize,
        target: usize,
        own: (Option<usize>, Option<usize>),
        a_own: f64,
    ) -> Mobil {
        let n = self.cfg.lanes;
        let safe_decel = self.cfg.safe_decel;
        let e = &self.vehicles[p];
        let list = &self.lists[e.dir * n + target];
        let (lead, foll) = self.around(list, e.s, p);
        let mut safe = true;
        if let Some(q) = lead {
            let l = &self.vehicles[q];
            if l.rear() - e.front() < e.drv.s0 {
                safe = false;
            }
        }
        let a_new = self.idm_behind(p, lead);
        if a_new < -safe_decel {
            safe = false;
        }
        let mut gain_f = 0.0;
        if let Some(q) = foll {
            let b = &self.vehicles[q];
            let gap = e.rear() - b.front();
            if gap < b.drv.s0 {
                safe = false;
            }
            let a_f_new = idm(&b.drv, b.v, Some((gap, b.v - e.v)));
            if a_f_new < -safe_decel {
                safe = false;
            }
            gain_f = a_f_new - self.acc[q];
        }
        let (own_lead, own_foll) = own;
        let mut gain_o = 0.0;
        if let Some(q) = own_foll {
            let o = &self.vehicles[q];
            let lead_o = own_lead.map(|l| {
                let l = &self.vehicles[l];
                (l.rear() - o.front(), o.v - l.v)
            });
            gain_o = idm(&o.drv, o.v, lead_o) - self.acc[q];
        }
        let incentive = a_new - a_own + e.drv.politeness * (gain_f + gain_o);
        let need = if target > e.lane {
            e.drv.threshold + e.drv.bias
        } else {
            e.drv.threshold - e.drv.bias
        };
        Mobil {
            margin: incentive - need,
            safe,
            lead,
            foll,
        }
    }

    /// Starts the lateral move of vehicle `p` to lane `target` at frame `f` (duration and
    /// final lane offset drawn from its own stream).
    fn start_lane_change(&mut self, p: usize, target: usize, f: i64, react: Option<Manoeuvre>) {
        let n = self.cfg.lanes;
        let e = &mut self.vehicles[p];
        let k = e.dir;
        let z: f64 = normal(&mut e.rng);
        let z2: f64 = normal(&mut e.rng);
        let dur =
            (e.drv.lc_duration * (self.cfg.lc_duration_jitter * z).exp()).clamp(e.lc_min, e.lc_max);
        // millisecond resolution: the logged value is exactly the one used
        let dur = (dur * 1000.0).round() / 1000.0;
        let sd = self.cfg.lane_offset_sd;
        let off = (sd * z2).clamp(-2.5 * sd, 2.5 * sd);
        let log = self.lcs.len();
        self.lcs.push(RawLc {
            idx: e.idx,
            dir: k,
            from: e.lane,
            to: target,
            start_frame: f,
            end_frame: None,
            duration: dur,
        });
        e.lc = Some(LcState {
            from: e.lane,
            to: target,
            tau: 0.0,
            rate: 1.0 / dur,
            d_from: e.base_d,
            d_to: self.geo.centre(k, target) + off,
            released: false,
            log,
            react,
        });
        e.prep = None;
        // later deciders of this frame see the vehicle in its target lane
        let s = e.s;
        let veh = &self.vehicles;
        let list = &mut self.lists[k * n + target];
        let pos = list.partition_point(|&q| veh[q].s < s);
        list.insert(pos, p);
    }

    /// A reactive driver's decision: without a plan, MOBIL's best incentive (safe or not:
    /// a blocked driver waits for a gap) starts one; with a plan, the move starts once the
    /// preparation time has passed, MOBIL's safety criteria hold and both gaps exceed
    /// their critical values; a plan whose incentive vanished, or that waited too long, is
    /// abandoned.
    fn decide_reactive(&mut self, p: usize, f: i64, interval: i64) {
        let n = self.cfg.lanes;
        let e = &self.vehicles[p];
        let Some(tr) = e.react else {
            return;
        };
        let own = self.around(&self.lists[e.dir * n + e.lane], e.s, p);
        let a_own = self.idm_behind(p, own.0);
        let rc = &self.cfg.reactive;
        let Some(pr) = e.prep else {
            let mut best: Option<(f64, usize)> = None;
            for target in [e.lane + 1, e.lane.wrapping_sub(1)] {
                if target >= n {
                    continue;
                }
                let m = self.mobil(p, target, own, a_own);
                if m.margin > 0.0 && best.is_none_or(|(b, _)| m.margin > b) {
                    best = Some((m.margin, target));
                }
            }
            let prep = best.map(|(margin, target)| Prep {
                target,
                since: f,
                desire: reactive::desire(rc, margin),
            });
            let e = &mut self.vehicles[p];
            e.next_decision = f + interval;
            e.prep = prep;
            return;
        };
        let m = self.mobil(p, pr.target, own, a_own);
        let waited = (f - pr.since) as f64 * DT;
        if m.margin <= -rc.plan_hysteresis || waited > rc.max_wait_s {
            let cooldown = (self.cfg.lc_cooldown_s * FRAME_RATE as f64).round() as i64;
            let gave_up = m.margin > -rc.plan_hysteresis;
            let e = &mut self.vehicles[p];
            e.prep = None;
            e.next_decision = f + interval;
            if gave_up {
                e.cooldown_until = f + cooldown;
            }
            return;
        }
        let d = reactive::desire(rc, m.margin);
        if waited >= tr.prep_s && m.safe && self.gaps_accepted(p, &m, &tr, d) {
            let man = self.manoeuvre(p, pr.target, &tr, d);
            self.vehicles[p].next_decision = f + interval;
            self.start_lane_change(p, pr.target, f, Some(man));
        } else {
            let e = &mut self.vehicles[p];
            e.next_decision = f + interval;
            e.prep = Some(Prep { desire: d, ..pr });
        }
    }

    /// Gap acceptance: lead and lag gaps at least their critical values.
    fn gaps_accepted(&self, p: usize, m: &Mobil, tr: &Traits, desire: f64) -> bool {
        let e = &self.vehicles[p];
        let ft = m.lead.map(|q| &self.vehicles[q]);
        let bt = m.foll.map(|q| &self.vehicles[q]);
        let (g_lead, g_lag) = reactive::critical_gaps(
            &self.cfg.reactive,
            tr,
            desire,
            (e.v, e.drv.s0),
            ft.map_or(e.v, |l| l.v),
            bt.map_or((e.v, 0.0), |b| (b.v, b.drv.s0)),
        );
        ft.is_none_or(|l| l.rear() - e.front() >= g_lead)
            && bt.is_none_or(|b| e.rear() - b.front() >= g_lag)
    }

    /// The reactive state of a move that starts now: the desire and the response
    /// frequency, scaled by the lag time gap.
    fn manoeuvre(&self, p: usize, target: usize, tr: &Traits, desire: f64) -> Manoeuvre {
        let n = self.cfg.lanes;
        let e = &self.vehicles[p];
        let (_, bt) = self.around(&self.lists[e.dir * n + target], e.s, p);
        let lag_time_gap = bt.map_or(f64::INFINITY, |q| {
            let b = &self.vehicles[q];
            (e.rear() - b.front()) / b.v.max(1.0)
        });
        Manoeuvre {
            desire,
            omega: reactive::response_frequency(&self.cfg.reactive, tr.omega, lag_time_gap),
            hes: 1.0,
        }
    }

    /// The centre of lane changer `p` has crossed the marking into its target lane.
    fn centre_crossed(&self, p: usize) -> bool {
        let e = &self.vehicles[p];
        let Some(lc) = &e.lc else {
            return false;
        };
        let (r, l) = self.geo.bounds[e.dir][lc.from];
        if lc.to > lc.from { e.d >= l } else { e.d <= r }
    }

    /// Acceleration of a reactive driver that prepares, moves or relaxes (`None` for every
    /// other vehicle: plain IDM) and the target of its lateral rate multiplier (NaN when it
    /// is not moving).
    ///
    /// IDM car following with the relaxed headway on every lane it occupies, the headway to
    /// the original lane's leader shrinking with the lateral progress of the move; while
    /// preparing, capped by the synchronisation with FT; while moving, raised by the
    /// response to BT up to the hard limits of car following (zero time headway).
    fn reactive_accel(&self, p: usize, f: i64) -> Option<(f64, f64)> {
        let e = &self.vehicles[p];
        let tr = e.react.as_ref()?;
        let rc = &self.cfg.reactive;
        let n = self.cfg.lanes;
        // (headway factor, target lane and desire of a plan or a move)
        let (factor, target) = match (&e.lc, &e.prep, &e.relax) {
            (Some(lc), _, _) => {
                let m = lc.react?;
                (
                    reactive::headway_factor(rc, m.desire),
                    Some((lc.to, m.desire)),
                )
            }
            (None, Some(pr), _) => (
                reactive::headway_factor(rc, pr.desire),
                Some((pr.target, pr.desire)),
            ),
            (None, None, Some(rx)) => {
                let k = reactive::relaxed_factor(rc, rx.at_end, (f - rx.since) as f64 * DT);
                if k >= 1.0 {
                    return None;
                }
                (k, None)
            }
            (None, None, None) => return None,
        };
        let mut drv = e.drv;
        drv.t_headway *= factor;
        let mut hard = drv;
        hard.t_headway = 0.0;
        // (original lane, lateral progress, time until the box leaves that lane)
        let progress = e.lc.as_ref().map(|lc| {
            let (r, l) = self.geo.bounds[e.dir][lc.from];
            let edge = if lc.to > lc.from {
                l + 0.5 * e.wid
            } else {
                r - 0.5 * e.wid
            };
            let p_clear = (edge - e.drift_off - lc.d_from) / (lc.d_to - lc.d_from);
            let rate = lc.rate * lc.react.map_or(1.0, |m| m.hes);
            let t_clear = (reactive::min_jerk_inverse(p_clear) - lc.tau).max(0.0) / rate;
            (lc.from, min_jerk(lc.tau).0, t_clear)
        });
        // (soft, hard) car-following limits over the occupied lanes
        let (mut a, mut a_hard) = (f64::INFINITY, f64::INFINITY);
        for j in 0..n {
            if e.occupies(j) {
                let (lead, _) = self.around(&self.lists[e.dir * n + j], e.s, p);
                let leader = lead.map(|q| {
                    let l = &self.vehicles[q];
                    (l.rear() - e.front(), e.v - l.v)
                });
                let mut d = drv;
                let mut limit = idm(&hard, e.v, leader);
                if let Some((from, pr, t_clear)) = progress
                    && from == j
                {
                    d.t_headway *= 1.0 - pr;
                    if let Some((gap, dv)) = leader {
                        limit = reactive::clearance_accel(gap, e.v, e.v - dv, t_clear, d.s0);
                    }
                }
                a = a.min(idm(&d, e.v, leader));
                a_hard = a_hard.min(limit);
            }
        }
        let Some((lane, desire)) = target else {
            return Some((a, f64::NAN));
        };
        let (ft, bt) = self.around(&self.lists[e.dir * n + lane], e.s, p);
        let Some(m) = e.lc.as_ref().and_then(|lc| lc.react) else {
            // preparing: synchronise with FT
            if let Some(q) = ft {
                let l = &self.vehicles[q];
                a = a.min(reactive::sync_accel(
                    rc,
                    &drv,
                    e.v,
                    (l.rear() - e.front(), l.v),
                ));
            }
            return Some((a, f64::NAN));
        };
        let mut hes = 1.0;
        if let Some(q) = bt {
            let b = &self.vehicles[q];
            let gap = e.rear() - b.front();
            let (_, g_lag) =
                reactive::critical_gaps(rc, tr, desire, (e.v, e.drv.s0), e.v, (b.v, b.drv.s0));
            let push = reactive::lag_accel(m.omega, e.v, (gap, b.v), g_lag);
            if push > 0.0 && push > a {
                a = push.min(a_hard).max(a);
            }
            if !self.centre_crossed(p) {
                let braking = reactive::lag_braking(&b.drv, b.v, gap, e.v);
                hes = reactive::hesitation_target(
                    rc,
                    tr.hes_decel,
                    desire,
                    braking,
                    self.cfg.safe_decel,
                );
            }
        }
        Some((a, hes))
    }

    fn spawn(&mut self, f: i64) {
        while self.next_arrival < self.arrivals.len() && self.arrivals[self.next_arrival].frame <= f
        {
            let a = self.arrivals[self.next_arrival];
            if self.only_dir.is_none_or(|d| d == a.dir) {
                let v = self.make_vehicle(self.next_arrival);
                self.queues[a.dir * self.cfg.lanes + a.lane].push_back(v);
            }
            self.next_arrival += 1;
        }
        let n = self.cfg.lanes;
        for q in 0..self.queues.len() {
            let Some(head) = self.queues[q].front() else {
                continue;
            };
            let (k, j) = (q / n, q % n);
            // the last vehicle occupying the lane
            let last = self
                .vehicles
                .iter()
                .filter(|v| v.dir == k && v.occupies(j))
                .min_by(|a, b| a.s.total_cmp(&b.s));
            let mut speed = head.drv.v0;
            if let Some(l) = last {
                let gap = l.rear() - head.front();
                let need = |v: f64| head.drv.s0 + 0.8 * v * head.drv.t_headway;
                if gap < need(speed) || l.v < speed {
                    speed = speed.min(l.v);
                }
                if gap < need(speed)
                    || idm(&head.drv, speed, Some((gap, speed - l.v))) < -head.drv.b
                {
                    continue;
                }
            }
            let Some(mut v) = self.queues[q].pop_front() else {
                continue;
            };
            v.v = speed;
            let pos = self.vehicles.partition_point(|w| w.idx < v.idx);
            self.vehicles.insert(pos, v);
        }
    }

    fn check_collisions(&self, f: i64) -> Result<(), SimError> {
        for k in 0..2 {
            // upstream first (reversed arrival order, nearly sorted by rear), sorted by
            // (rear, index): the order a stable sort by rear of the arrival order gives
            let mut boxes: Vec<(f64, f64, f64, f64, u32)> = self
                .vehicles
                .iter()
                .rev()
                .filter(|v| v.dir == k)
                .map(|v| {
                    (
                        v.rear(),
                        v.front(),
                        v.d - 0.5 * v.wid,
                        v.d + 0.5 * v.wid,
                        v.idx,
                    )
                })
                .collect();
            boxes.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.4.cmp(&b.4)));
            for i in 0..boxes.len() {
                let a = boxes[i];
                for b in &boxes[i + 1..] {
                    if b.0 >= a.1 {
                        break;
                    }
                    if b.2 < a.3 && a.2 < b.3 {
                        return Err(SimError::Collision {
                            frame: f,
                            a: a.4,
                            b: b.4,
                            direction: k as u8 + 1,
                        });
                    }
                }
            }
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy)]
struct VehMeta {
    truck: bool,
    dir: usize,
    len: f64,
    wid: f64,
}

/// Collects highD rows of visible vehicles for frames in `[from, to]` (neighbour ids are
/// internal `index + 1` until [`finalize`] maps them to highD ids).
pub(crate) struct Recorder {
    pub from: i64,
    pub to: i64,
    /// Only frames that are multiples of `every` are recorded (1: every frame).
    every: i64,
    rows: Vec<Vec<TrackRow>>,
    meta: Vec<Option<VehMeta>>,
    scratch: Vec<(usize, TrackRow, f64)>,
}

impl Recorder {
    pub fn new(from: i64, to: i64) -> Self {
        Recorder {
            from,
            to,
            every: 1,
            rows: Vec::new(),
            meta: Vec::new(),
            scratch: Vec::new(),
        }
    }

    /// Copies the rows of `baseline` for the frames from `self.from` to `until` (those this
    /// recorder keeps) as if they had been recorded here, neighbour ids turned back into
    /// internal ones. An intervened re-run is bit-identical to its baseline before the
    /// intervention, so it only has to simulate from there on.
    /// `internal` maps the baseline's highD ids to internal ids (`index + 1`). With `side`
    /// (0-based driving direction), only that carriageway's rows are copied.
    pub fn prefill(
        &mut self,
        baseline: &SimOutput,
        until: i64,
        side: Option<usize>,
        internal: &HashMap<u32, u32>,
    ) {
        let keep = |d: usize| side.is_none_or(|s| s == d);
        self.copy_rows(baseline, self.from.max(1), until, keep, internal);
    }

    /// Copies the baseline's rows of the carriageway other than `dir` (0-based) for the
    /// frames after `after` up to the end of the window: a re-run that simulates only
    /// `dir` ([`World::keep_direction`]) gets the other side as the full re-run records it,
    /// which is the baseline's (the sides are independent).
    pub fn fill_other_side(
        &mut self,
        baseline: &SimOutput,
        after: i64,
        dir: usize,
        internal: &HashMap<u32, u32>,
    ) {
        let from = self.from.max(1).max(after + 1);
        self.copy_rows(baseline, from, self.to, |d| d != dir, internal);
    }

    /// The rows of `baseline` for the frames `from..=until` that this recorder keeps, of
    /// the tracks whose 0-based driving direction passes `keep_dir`.
    fn copy_rows(
        &mut self,
        baseline: &SimOutput,
        from: i64,
        until: i64,
        keep_dir: impl Fn(usize) -> bool,
        internal: &HashMap<u32, u32>,
    ) {
        for t in &baseline.tracks {
            if (t.final_frame() as i64) < from || (t.initial_frame() as i64) > until {
                continue;
            }
            if !keep_dir((t.driving_direction as usize).wrapping_sub(1)) {
                continue;
            }
            let idx = t.index as usize;
            let mut any = false;
            // rows are in frame order: cut the window by binary search
            let a = t.rows.partition_point(|r| (r.frame as i64) < from);
            let b = t.rows.partition_point(|r| (r.frame as i64) <= until);
            for r in t.rows[a..b.max(a)]
                .iter()
                .filter(|r| r.frame as i64 % self.every == 0)
            {
                if self.meta.len() <= idx {
                    self.meta.resize(idx + 1, None);
                    self.rows.resize_with(idx + 1, Vec::new);
                }
                let mut row = *r;
                for id in row.neighbour_ids_mut() {
                    *id = if *id == 0 {
                        0
                    } else {
                        internal.get(id).copied().unwrap_or(0)
                    };
                }
                self.rows[idx].push(row);
                any = true;
            }
            if any {
                self.meta[idx] = Some(VehMeta {
                    truck: t.class == VehicleClass::Truck,
                    dir: t.driving_direction as usize - 1,
                    len: t.length,
                    wid: t.width,
                });
            }
        }
    }

    /// Records only the frames that are multiples of `every` (e.g. the 5 Hz frames that
    /// [`crate::to_recording`] keeps), skipping the neighbour search of all others.
    pub fn every(mut self, every: u32) -> Self {
        self.every = every.max(1) as i64;
        self
    }

    pub fn record(&mut self, w: &World) {
        let f = w.frame;
        if f < self.from || f > self.to || f < 1 || f % self.every != 0 {
            return;
        }
        let geo = &w.geo;
        let l = geo.section;
        for k in 0..2 {
            self.scratch.clear();
            for v in w.vehicles.iter().filter(|v| v.dir == k) {
                if v.rear() < 0.0 || v.front() > l {
                    continue;
                }
                let xs = Geometry::x_sign(k);
                let ys = Geometry::y_sign(k);
                let xc = geo.x_of(k, v.s);
                let yc = geo.y_of(k, v.d);
                let width = round2(v.len);
                let height = round2(v.wid);
                let x = round2(xc - 0.5 * v.len);
                let y = round2(yc - 0.5 * v.wid);
                let xcw = x + 0.5 * width;
                let (front, back) = if k == 0 {
                    (xcw, l - xcw)
                } else {
                    (l - xcw, xcw)
                };
                let row = TrackRow {
                    frame: f as u32,
                    x,
                    y,
                    width,
                    height,
                    x_velocity: round2(xs * v.v),
                    y_velocity: round2(ys * v.vd),
                    x_acceleration: round2(xs * v.acc),
                    y_acceleration: round2(ys * v.ad),
                    front_sight_distance: round2(front),
                    back_sight_distance: round2(back),
                    dhw: 0.0,
                    thw: 0.0,
                    ttc: 0.0,
                    preceding_x_velocity: 0.0,
                    preceding_id: 0,
                    following_id: 0,
                    left_preceding_id: 0,
                    left_alongside_id: 0,
                    left_following_id: 0,
                    right_preceding_id: 0,
                    right_alongside_id: 0,
                    right_following_id: 0,
                    lane_id: geo.lane_id_of_y(y + 0.5 * height),
                };
                // road-frame centre from the written values
                let s_c = if k == 0 { -xcw } else { xcw };
                self.scratch.push((v.idx as usize, row, s_c));
                let idx = v.idx as usize;
                if self.meta.len() <= idx {
                    self.meta.resize(idx + 1, None);
                    self.rows.resize_with(idx + 1, Vec::new);
                }
                self.meta[idx] = Some(VehMeta {
                    truck: v.truck,
                    dir: k,
                    len: width,
                    wid: height,
                });
            }
            let m = self.scratch.len();
            for i in 0..m {
                let (_, ego, se) = self.scratch[i];
                let half = 0.5 * ego.width;
                let (left_id, right_id) = if k == 0 {
                    (ego.lane_id + 1, ego.lane_id - 1)
                } else {
                    (ego.lane_id - 1, ego.lane_id + 1)
                };
                let left_ok = geo.lane_index(k, left_id).is_some();
                let right_ok = geo.lane_index(k, right_id).is_some();
                // (best distance, index) for: prec, foll, lp, la, lf, rp, ra, rf
                let mut best: [(f64, usize); 8] = [(f64::INFINITY, usize::MAX); 8];
                for jx in 0..m {
                    if jx == i {
                        continue;
                    }
                    let (_, o, so) = self.scratch[jx];
                    let ds = so - se;
                    let overlap = (ds.abs()) < half + 0.5 * o.width;
                    let mut put = |slot: usize, dist: f64| {
                        if dist < best[slot].0 {
                            best[slot] = (dist, jx);
                        }
                    };
                    if o.lane_id == ego.lane_id {
                        if ds > 0.0 {
                            put(0, ds);
                        } else {
                            put(1, -ds);
                        }
                    } else {
                        let base = if left_ok && o.lane_id == left_id {
                            2
                        } else if right_ok && o.lane_id == right_id {
                            5
                        } else {
                            continue;
                        };
                        if overlap {
                            put(base + 1, ds.abs());
                        } else if ds > 0.0 {
                            put(base, ds);
                        } else {
                            put(base + 2, -ds);
                        }
                    }
                }
                let id_of = |slot: usize| -> u32 {
                    let (_, jx) = best[slot];
                    if jx == usize::MAX {
                        0
                    } else {
                        self.scratch[jx].0 as u32 + 1
                    }
                };
                let mut row = ego;
                row.preceding_id = id_of(0);
                row.following_id = id_of(1);
                row.left_preceding_id = id_of(2);
                row.left_alongside_id = id_of(3);
                row.left_following_id = id_of(4);
                row.right_preceding_id = id_of(5);
                row.right_alongside_id = id_of(6);
                row.right_following_id = id_of(7);
                if best[0].1 != usize::MAX {
                    let (_, p, sp) = self.scratch[best[0].1];
                    let gap = ((sp - 0.5 * p.width) - (se + half)).max(0.01);
                    let v = ego.x_velocity.abs();
                    let vp = p.x_velocity.abs();
                    row.dhw = round2(gap);
                    row.thw = if v > 0.01 { round2(gap / v) } else { 0.0 };
                    row.ttc = if v - vp > 0.01 {
                        round2(gap / (v - vp))
                    } else {
                        0.0
                    };
                    row.preceding_x_velocity = p.x_velocity;
                }
                let idx = self.scratch[i].0;
                self.rows[idx].push(row);
            }
        }
    }
}

/// Assembles the output: highD ids (by first frame, or taken from `id_map` of a baseline),
/// neighbour ids mapped, and the lane-change log derived from the written rows.
pub(crate) fn finalize(
    w: &World,
    rec: Recorder,
    rec_id: u32,
    id_map: Option<&HashMap<u32, u32>>,
) -> SimOutput {
    let Recorder {
        from,
        to,
        rows,
        meta,
        ..
    } = rec;
    let mut present: Vec<(u32, u32)> = rows
        .iter()
        .enumerate()
        .filter(|(_, r)| !r.is_empty())
        .map(|(i, r)| (r[0].frame, i as u32))
        .collect();
    present.sort();
    // highD id of every internal vehicle index (0: absent), a dense table because every
    // neighbour id of every row is remapped through it
    let mut map: Vec<u32> = vec![0; rows.len()];
    match id_map {
        None => {
            for (n, &(_, idx)) in present.iter().enumerate() {
                map[idx as usize] = n as u32 + 1;
            }
        }
        Some(base) => {
            let mut next = base.values().copied().max().unwrap_or(0) + 1;
            for &(_, idx) in &present {
                let id = match base.get(&idx) {
                    Some(&id) => id,
                    None => {
                        next += 1;
                        next - 1
                    }
                };
                map[idx as usize] = id;
            }
        }
    }
    let remap = |internal: u32| -> u32 {
        if internal == 0 {
            0
        } else {
            map.get(internal as usize - 1).copied().unwrap_or(0)
        }
    };
    let mut tracks: Vec<SimTrack> = Vec::with_capacity(present.len());
    let mut rows = rows;
    for &(_, idx) in &present {
        let mut r = std::mem::take(&mut rows[idx as usize]);
        for row in &mut r {
            for id in row.neighbour_ids_mut() {
                *id = remap(*id);
            }
        }
        let Some(m) = meta[idx as usize] else {
            continue;
        };
        tracks.push(SimTrack {
            id: map[idx as usize],
            index: idx,
            class: if m.truck {
                VehicleClass::Truck
            } else {
                VehicleClass::Car
            },
            driving_direction: m.dir as u8 + 1,
            length: m.len,
            width: m.wid,
            rows: r,
        });
    }
    tracks.sort_by_key(|t| t.id);
    let by_index: HashMap<u32, usize> = tracks
        .iter()
        .enumerate()
        .map(|(k, t)| (t.index, k))
        .collect();
    let geo = &w.geo;
    let mut merged: Vec<f64> = geo.upper.iter().chain(geo.lower.iter()).copied().collect();
    merged.sort_by(f64::total_cmp);
    let mut log = Vec::new();
    for lc in &w.lcs {
        // a re-run of one carriageway logs that side only
        if w.only_dir.is_some_and(|d| lc.dir != d) {
            continue;
        }
        let Some(&ti) = by_index.get(&lc.idx) else {
            continue;
        };
        let tr = &tracks[ti];
        let from_id = geo.lane_id(lc.dir, lc.from);
        let to_id = geo.lane_id(lc.dir, lc.to);
        let end = lc.end_frame.unwrap_or(i64::MAX);
        let cross = tr.rows.windows(2).position(|p| {
            (p[1].frame as i64) >= lc.start_frame
                && (p[1].frame as i64) <= end
                && p[0].lane_id == from_id
                && p[1].lane_id == to_id
        });
        let Some(ci) = cross.map(|c| c + 1) else {
            continue;
        };
        let crossing = tr.rows[ci].frame;
        let ty0 = merged[(to_id - 2) as usize];
        let ty1 = merged[(to_id - 1) as usize];
        let fy0 = merged[(from_id - 2) as usize];
        let toward = if ty0 > fy0 { 1.0 } else { -1.0 };
        let mut k = ci;
        while k > 0 && tr.rows[k - 1].y_velocity * toward >= V_THRESHOLD {
            k -= 1;
        }
        let detected = (k > 0 && k < ci).then(|| tr.rows[k].frame);
        let insertion = tr.rows[ci..]
            .iter()
            .find(|r| r.y >= ty0 && r.y + r.height <= ty1)
            .map(|r| r.frame);
        let side = if lc.to > lc.from {
            Side::Left
        } else {
            Side::Right
        };
        // SVs at the last frame before stage 2 (the detected start), as an extractor reads
        // them; the manoeuvre counts as seen from its start if the frame before the
        // physical start is visible
        let before = (lc.start_frame - 1).max(0) as u32;
        let seen_start = tr.row_at(before).is_some();
        let sv_row = detected
            .and_then(|d| tr.row_at(d.saturating_sub(1)))
            .or_else(|| tr.row_at(before))
            .unwrap_or(&tr.rows[0]);
        let (ft, bt) = match side {
            Side::Left => (sv_row.left_preceding_id, sv_row.left_following_id),
            Side::Right => (sv_row.right_preceding_id, sv_row.right_following_id),
        };
        let end_frame = lc
            .end_frame
            .map(|e| e as u32)
            .unwrap_or(tr.final_frame())
            .min(tr.final_frame().max(crossing));
        let seen_end = lc.end_frame.is_some_and(|e| tr.row_at(e as u32).is_some());
        log.push(LaneChangeLogEntry {
            vehicle: tr.id,
            driving_direction: lc.dir as u8 + 1,
            side,
            from_lane_id: from_id,
            to_lane_id: to_id,
            start_frame: lc.start_frame.max(1) as u32,
            crossing_frame: crossing,
            end_frame,
            detected_start_frame: detected,
            insertion_frame: insertion,
            duration_s: lc.duration,
            fo: sv_row.preceding_id,
            ft,
            bt,
            sv_frame: sv_row.frame,
            fully_observed: seen_start && seen_end,
            stages_observed: false,
        });
    }
    let by_id: HashMap<u32, usize> = tracks.iter().enumerate().map(|(k, t)| (t.id, k)).collect();
    for e in &mut log {
        let Some((a, b)) = e.stage_window() else {
            continue;
        };
        let covers = |id: u32| {
            by_id.get(&id).is_some_and(|&k| {
                let t = &tracks[k];
                t.initial_frame() <= a && t.final_frame() >= b
            })
        };
        e.stages_observed = [e.vehicle, e.fo, e.ft, e.bt]
            .iter()
            .all(|&id| id != 0 && covers(id));
    }
    log.sort_by_key(|l| (l.crossing_frame, l.vehicle));
    let cfg = (*w.cfg).clone();
    SimOutput {
        rec_id,
        seed: w.seed,
        num_frames: cfg.num_frames(),
        frame_rate: FRAME_RATE,
        first_frame: from.max(1) as u32,
        last_frame: to.min(w.frame).max(0) as u32,
        upper_markings: geo.upper.clone(),
        lower_markings: geo.lower.clone(),
        config: cfg,
        tracks,
        lane_changes: log,
    }
}

/// Runs a whole recording from the warm-up to the last frame.
pub(crate) fn run_full(cfg: &SimConfig, seed: u64, rec_id: u32) -> Result<SimOutput, SimError> {
    run_full_with(cfg, seed, rec_id, &mut |_, _| {})
}

/// [`run_full`] reporting progress once per simulated second.
pub(crate) fn run_full_with(
    cfg: &SimConfig,
    seed: u64,
    rec_id: u32,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<SimOutput, SimError> {
    let mut w = World::new(cfg, seed)?;
    let end = cfg.num_frames() as i64;
    let start = w.frame;
    let total = (end - start) as u64;
    let mut rec = Recorder::new(1, end);
    while w.frame < end {
        w.step(&[])?;
        rec.record(&w);
        if w.frame % FRAME_RATE as i64 == 0 || w.frame == end {
            progress((w.frame - start) as u64, total);
        }
    }
    Ok(finalize(&w, rec, rec_id, None))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn short() -> SimConfig {
        SimConfig {
            duration_s: 60.0,
            warmup_s: 30.0,
            ..SimConfig::default()
        }
    }

    #[test]
    fn rounding_never_writes_negative_zero() {
        assert_eq!(round2(-0.001).to_string(), "0");
        assert_eq!(round2(1.005 + 1e-9), 1.01);
        assert_eq!(round2(-2.499), -2.5);
    }

    #[test]
    fn snapshots_continue_identically() {
        let mut w = World::new(&short(), 7).unwrap();
        for _ in 0..900 {
            w.step(&[]).unwrap();
        }
        let mut a = w.clone();
        let mut b = w;
        for _ in 0..200 {
            a.step(&[]).unwrap();
            b.step(&[]).unwrap();
        }
        let sa: Vec<(u32, f64, f64)> = a.vehicles.iter().map(|v| (v.idx, v.s, v.d)).collect();
        let sb: Vec<(u32, f64, f64)> = b.vehicles.iter().map(|v| (v.idx, v.s, v.d)).collect();
        assert_eq!(sa, sb);
        assert!(!sa.is_empty());
    }

    #[test]
    fn vehicles_stay_in_their_carriageway_and_move_forward() {
        let mut w = World::new(&short(), 3).unwrap();
        let mut last: HashMap<u32, f64> = HashMap::new();
        for _ in 0..1500 {
            w.step(&[]).unwrap();
            for v in &w.vehicles {
                let (lo, hi) = (
                    w.geo.bounds[v.dir][0].0,
                    w.geo.bounds[v.dir][w.cfg.lanes - 1].1,
                );
                assert!(
                    v.d - 0.5 * v.wid > lo && v.d + 0.5 * v.wid < hi,
                    "vehicle leaves the road"
                );
                if let Some(s) = last.get(&v.idx) {
                    assert!(v.s >= *s);
                }
                last.insert(v.idx, v.s);
                assert!(v.v.is_finite() && v.acc.is_finite() && v.d.is_finite());
            }
        }
    }
}
