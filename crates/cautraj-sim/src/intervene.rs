//! Interventions: re-run a logged lane change from a snapshot with one stage-2 variable
//! shifted, everything upstream identical (same state, same per-vehicle random streams).
//!
//! The output window starts 4 s before the stage-2 start (`t_s`, the logged
//! `detected_start_frame`, falling back to `start_frame`). Until `t_s` a re-run would repeat
//! the baseline bit for bit, so the window's rows before `t_s` are copied from the baseline
//! and the simulation restarts from the exact simulator state just before `t_s`, applying
//! the shift from `t_s` on:
//! - `LongSpeed(role)`: the role's speed and its IDM desired speed are offset by δ (m/s);
//! - `LatSpeed(Lc)`: the mean lateral speed of the running lane change is changed by δ
//!   toward the target lane by scaling the rate of its lateral profile (its duration);
//! - `LatSpeed(Fo | Ft | Bt)`: the SV gets an extra lateral velocity δ toward the side of
//!   the lane change (the LC's target side) during stage 2 (`t_s` to the insertion frame);
//!   the drift stops early if the SV's box would leave its lane (large δ), so the realised
//!   shift of the stage-2 mean can be smaller than δ (see [`true_effects_measured`]).
//!
//! Lateral shifts are therefore side-normalised: +δ always means "more toward the side the
//! LC moves to"; for a right change that is a more negative road-frame `v_d`.

use std::collections::HashMap;
use std::str::FromStr;

use cautraj_core::Role;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::output::{LaneChangeLogEntry, SimOutput};
use crate::world::{Action, ActionKind, Recorder, World, finalize};
use crate::{FRAME_RATE, SimError};

/// Which stage-2 variable is shifted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Treatment {
    /// Longitudinal speed (`<role>_vx2`).
    LongSpeed(Role),
    /// Lateral speed (`<role>_vy2`), side-normalised.
    LatSpeed(Role),
}

impl Treatment {
    /// The eight treatments of the paper's Table 3, in its order.
    pub const PAPER: [Treatment; 8] = [
        Treatment::LongSpeed(Role::Lc),
        Treatment::LatSpeed(Role::Lc),
        Treatment::LongSpeed(Role::Ft),
        Treatment::LatSpeed(Role::Ft),
        Treatment::LongSpeed(Role::Bt),
        Treatment::LatSpeed(Role::Bt),
        Treatment::LongSpeed(Role::Fo),
        Treatment::LatSpeed(Role::Fo),
    ];
    /// The paper's variable name, e.g. `ft_vx2`.
    pub fn name(self) -> String {
        match self {
            Treatment::LongSpeed(r) => format!("{}_vx2", r.prefix()),
            Treatment::LatSpeed(r) => format!("{}_vy2", r.prefix()),
        }
    }
    pub fn role(self) -> Role {
        match self {
            Treatment::LongSpeed(r) | Treatment::LatSpeed(r) => r,
        }
    }
}

impl FromStr for Treatment {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, SimError> {
        Treatment::PAPER
            .into_iter()
            .find(|t| t.name() == s.trim())
            .ok_or_else(|| {
                SimError::Config(format!(
                    "unknown treatment `{s}` (expected e.g. lc_vx2, ft_vy2)"
                ))
            })
    }
}

/// One re-run: lane change number `case` of the baseline's log, a treatment and its shift.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InterventionRequest {
    pub case: usize,
    pub treatment: Treatment,
    pub delta: f64,
}

/// Frames recorded before the stage-2 start: stage 1 (2 s) plus 2 s of margin.
const PRE_FRAMES: i64 = 4 * FRAME_RATE as i64;
/// Frames recorded after the baseline completion: stage 3 (1 s) plus 2 s of margin.
const POST_FRAMES: i64 = 3 * FRAME_RATE as i64;

struct Plan {
    window_start: i64,
    horizon: i64,
    /// Carriageway (0-based driving direction) of the intervened vehicle.
    dir: usize,
    actions: Vec<Action>,
}

fn plan(
    baseline: &SimOutput,
    case: &LaneChangeLogEntry,
    t: Treatment,
    delta: f64,
) -> Result<Plan, SimError> {
    if !delta.is_finite() {
        return Err(SimError::NotApplicable("delta must be finite".into()));
    }
    let id = match t.role() {
        Role::Lc => case.vehicle,
        Role::Fo => case.fo,
        Role::Ft => case.ft,
        Role::Bt => case.bt,
    };
    if id == 0 {
        return Err(SimError::NotApplicable(format!(
            "lane change of vehicle {} has no {}",
            case.vehicle,
            t.role().prefix()
        )));
    }
    let track = baseline
        .track(id)
        .ok_or_else(|| SimError::NotApplicable(format!("vehicle {id} is not in the baseline")))?;
    let ts = case.stage2_frame() as i64;
    let te = case
        .insertion_frame
        .unwrap_or(case.end_frame)
        .max(case.end_frame) as i64;
    let mut stretch = 1.0;
    let kind = match t {
        Treatment::LongSpeed(_) => ActionKind::Speed(delta),
        Treatment::LatSpeed(Role::Lc) => {
            if case.end_frame as i64 <= ts {
                return Err(SimError::NotApplicable(
                    "the lateral profile ends before stage 2".into(),
                ));
            }
            let mean = 3.9 / case.duration_s.max(1.0);
            stretch = (mean / (mean + delta).max(0.2 * mean)).max(1.0);
            ActionKind::LcLateral(delta)
        }
        Treatment::LatSpeed(_) => {
            let sign = case.side.sign();
            let until = case.insertion_frame.unwrap_or(case.end_frame) as i64;
            ActionKind::Drift {
                rate: sign * delta,
                until,
            }
        }
    };
    let window_start = (ts - PRE_FRAMES).max(1);
    let horizon = (ts + ((te - ts) as f64 * stretch).ceil() as i64 + POST_FRAMES)
        .min(baseline.num_frames as i64);
    Ok(Plan {
        window_start,
        horizon,
        dir: (track.driving_direction as usize).saturating_sub(1),
        actions: vec![Action {
            frame: ts,
            idx: track.index,
            kind,
        }],
    })
}

/// The baseline's id maps, built once per batch of re-runs.
struct Ids {
    /// Internal vehicle index → highD id.
    highd: HashMap<u32, u32>,
    /// highD id → internal id (`index + 1`, as in unmapped rows).
    internal: HashMap<u32, u32>,
}

fn id_map(baseline: &SimOutput) -> Ids {
    Ids {
        highd: baseline.tracks.iter().map(|t| (t.index, t.id)).collect(),
        internal: baseline
            .tracks
            .iter()
            .map(|t| (t.id, t.index + 1))
            .collect(),
    }
}

impl Plan {
    /// First frame that can differ from the baseline: the earliest action.
    fn first_changed_frame(&self) -> i64 {
        self.actions
            .iter()
            .map(|a| a.frame)
            .min()
            .unwrap_or(self.horizon)
            .clamp(self.window_start, self.horizon)
    }
}

/// Re-runs `plan` from `w`, the world just before `plan.window_start` or, cheaper, just
/// before [`Plan::first_changed_frame`]; in that case the window's rows before that frame
/// are copied from the baseline, which a re-run repeats bit for bit (tested).
///
/// With [`Scope::OneSide`], only the intervened vehicle's carriageway is simulated
/// ([`World::keep_direction`]) and the other side's rows are copied from the baseline, which
/// the full re-run repeats bit for bit (the sides are independent; tested): the same rows
/// for about half the work. The lane-change log then covers the intervened side only. With
/// [`Scope::SideOnly`] the other side is left out of the output as well.
fn rerun(
    mut w: World,
    plan: &Plan,
    baseline: &SimOutput,
    ids: &Ids,
    every: u32,
    scope: Scope,
) -> Result<SimOutput, SimError> {
    let mut rec = Recorder::new(plan.window_start, plan.horizon).every(every);
    if w.frame + 1 > plan.window_start {
        let side = (scope == Scope::SideOnly).then_some(plan.dir);
        rec.prefill(baseline, w.frame, side, &ids.internal);
    }
    if scope == Scope::OneSide {
        rec.fill_other_side(baseline, w.frame, plan.dir, &ids.internal);
    }
    if scope != Scope::Full {
        w.keep_direction(plan.dir);
    }
    while w.frame < plan.horizon {
        w.step(&plan.actions)?;
        rec.record(&w);
    }
    Ok(finalize(&w, rec, baseline.rec_id, Some(&ids.highd)))
}

/// Runs the baseline's simulation up to the state just before `frame`.
fn world_before(baseline: &SimOutput, frame: i64) -> Result<World, SimError> {
    let mut w = World::new(&baseline.config, baseline.seed)?;
    while w.frame < frame - 1 {
        w.step(&[])?;
    }
    Ok(w)
}

/// Re-simulates one lane change of `baseline` with `treatment` shifted by `delta`.
///
/// Returns the window from 4 s before the stage-2 start to 3 s after the baseline's
/// completion (stretched when the lateral profile is slowed), with the baseline's highD ids.
pub fn intervene(
    baseline: &SimOutput,
    case: &LaneChangeLogEntry,
    treatment: Treatment,
    delta: f64,
) -> Result<SimOutput, SimError> {
    let p = plan(baseline, case, treatment, delta)?;
    let w = world_before(baseline, p.first_changed_frame())?;
    rerun(w, &p, baseline, &id_map(baseline), 1, Scope::Full)
}

/// Many interventions on one baseline: one pass to take all snapshots, then the short
/// re-runs in parallel. Results are in request order and independent of the thread count.
pub fn intervene_batch(
    baseline: &SimOutput,
    requests: &[InterventionRequest],
) -> Vec<Result<SimOutput, SimError>> {
    intervene_batch_every(baseline, requests, 1)
}

/// [`intervene_batch`] whose outputs hold only the frames that are multiples of `every`
/// (the simulation itself still runs at 25 Hz, so the kept rows are bit-identical to the
/// full run's). With `every = DECIMATION` the outputs give exactly the same
/// [`crate::to_recording`] as the full outputs, about 5× cheaper to record; their own
/// lane-change logs are then only resolved to 5 Hz.
pub fn intervene_batch_every(
    baseline: &SimOutput,
    requests: &[InterventionRequest],
    every: u32,
) -> Vec<Result<SimOutput, SimError>> {
    batch_impl(baseline, requests, every, Scope::Full)
}

/// [`intervene_batch_every`] simulating only the intervened vehicle's carriageway: every
/// output holds the same tracks and rows (the other side's copied from the baseline, which
/// a full re-run repeats exactly because the two sides never interact), at about half the
/// cost; only the outputs' own lane-change logs are restricted to the intervened side.
pub fn intervene_batch_one_side(
    baseline: &SimOutput,
    requests: &[InterventionRequest],
    every: u32,
) -> Vec<Result<SimOutput, SimError>> {
    batch_impl(baseline, requests, every, Scope::OneSide)
}

/// [`intervene_batch_one_side`] whose outputs hold the intervened vehicle's carriageway
/// only: its tracks and rows are those of a full re-run, bit for bit, and the other side's
/// vehicles are absent (they cannot be affected by the intervention). For a caller that reads
/// only the intervened side, such as the extraction of the intervened lane change with its
/// surrounding vehicles, it saves copying and reading the other side's rows.
pub fn intervene_batch_side_only(
    baseline: &SimOutput,
    requests: &[InterventionRequest],
    every: u32,
) -> Vec<Result<SimOutput, SimError>> {
    batch_impl(baseline, requests, every, Scope::SideOnly)
}

/// What a re-run simulates and what its output holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scope {
    /// Both carriageways simulated and recorded.
    Full,
    /// The intervened carriageway simulated, the other one's rows copied from the baseline.
    OneSide,
    /// The intervened carriageway simulated and recorded, the other one left out.
    SideOnly,
}

fn batch_impl(
    baseline: &SimOutput,
    requests: &[InterventionRequest],
    every: u32,
    scope: Scope,
) -> Vec<Result<SimOutput, SimError>> {
    let plans: Vec<Result<Plan, SimError>> = requests
        .iter()
        .map(|r| match baseline.lane_changes.get(r.case) {
            Some(c) => plan(baseline, c, r.treatment, r.delta),
            None => Err(SimError::NotApplicable(format!(
                "no lane change number {}",
                r.case
            ))),
        })
        .collect();
    let mut frames: Vec<i64> = plans
        .iter()
        .filter_map(|p| p.as_ref().ok().map(Plan::first_changed_frame))
        .collect();
    frames.sort_unstable();
    frames.dedup();
    let mut snaps: HashMap<i64, World> = HashMap::new();
    let mut failure: Option<String> = None;
    match World::new(&baseline.config, baseline.seed) {
        Ok(mut w) => {
            for &f in &frames {
                while w.frame < f - 1 {
                    if let Err(e) = w.step(&[]) {
                        failure = Some(e.to_string());
                        break;
                    }
                }
                if failure.is_some() {
                    break;
                }
                snaps.insert(f, w.clone());
            }
        }
        Err(e) => failure = Some(e.to_string()),
    }
    let ids = id_map(baseline);
    plans
        .into_par_iter()
        .map(|p| {
            let p = p?;
            let w = snaps
                .get(&p.first_changed_frame())
                .cloned()
                .ok_or_else(|| {
                    SimError::NotApplicable(failure.clone().unwrap_or_else(|| "no snapshot".into()))
                })?;
            rerun(w, &p, baseline, &ids, every, scope)
        })
        .collect()
}

/// True effect of one treatment on one case: `(y(+δ) − y(−δ)) / (2δ)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrueEffect {
    /// Index of the case in the baseline's lane-change log.
    pub case: usize,
    /// highD id of the lane-changing vehicle and the crossing frame (to key the case).
    pub vehicle: u32,
    pub crossing_frame: u32,
    /// Treatment name (`lc_vx2`, ...).
    pub treatment: String,
    pub delta: f64,
    pub y_plus: f64,
    pub y_minus: f64,
    /// Measured treatment values under ±δ ([`true_effects_measured`] only).
    pub t_plus: Option<f64>,
    pub t_minus: Option<f64>,
    pub effect: f64,
}

/// Central finite-difference true effects for every (case, treatment) pair,
/// `(y(+δ) − y(−δ)) / (2δ)`, with the outcome computed by `outcome` on each intervened
/// window (the lead plugs ingest + risk in here; this crate stays free of them). `outcome`
/// gets the intervened output and the baseline's log entry and returns `None` when the case
/// cannot be evaluated (for example the extractor rejects the intervened trajectories);
/// such pairs, and pairs whose re-run fails, are left out. Results are in (case, treatment)
/// order.
pub fn true_effects<F>(
    baseline: &SimOutput,
    cases: &[usize],
    treatments: &[Treatment],
    delta: f64,
    outcome: F,
) -> Vec<TrueEffect>
where
    F: Fn(&SimOutput, &LaneChangeLogEntry) -> Option<f64> + Sync,
{
    effects_impl(baseline, cases, treatments, delta, 1, |sim, case, _| {
        outcome(sim, case).map(|y| (y, None))
    })
}

/// Like [`true_effects`], but `measure` also returns the treatment variable as measured on
/// the intervened trajectories (e.g. the stage-2 mean `ft_vx2` from the extractor), and
/// the effect is `(y(+δ) − y(−δ)) / (T(+δ) − T(−δ))`: the effect per unit of the variable
/// the estimators see. This matters because a shift of δ does not move the stage-2 mean by
/// exactly δ (IDM pulls a constrained vehicle back toward its leader's speed; a scaled
/// lateral profile changes the stage-2 mean lateral speed by about its scale factor).
/// Pairs whose measured treatment difference is below 1e-9 are left out.
pub fn true_effects_measured<F>(
    baseline: &SimOutput,
    cases: &[usize],
    treatments: &[Treatment],
    delta: f64,
    measure: F,
) -> Vec<TrueEffect>
where
    F: Fn(&SimOutput, &LaneChangeLogEntry, Treatment) -> Option<(f64, f64)> + Sync,
{
    effects_impl(baseline, cases, treatments, delta, 1, |sim, case, t| {
        measure(sim, case, t).map(|(y, tv)| (y, Some(tv)))
    })
}

/// [`true_effects_measured`] for a `measure` that reads only the 5 Hz road-frame recording
/// ([`crate::to_recording`], as the extractor does): the intervened outputs it gets hold
/// only the frames that recording keeps, so the effects are identical and the re-runs about
/// twice as fast (recording all 25 Hz frames with their neighbour search costs about as much
/// as simulating them).
pub fn true_effects_measured_5hz<F>(
    baseline: &SimOutput,
    cases: &[usize],
    treatments: &[Treatment],
    delta: f64,
    measure: F,
) -> Vec<TrueEffect>
where
    F: Fn(&SimOutput, &LaneChangeLogEntry, Treatment) -> Option<(f64, f64)> + Sync,
{
    effects_impl(
        baseline,
        cases,
        treatments,
        delta,
        crate::recording::DECIMATION,
        |sim, case, t| measure(sim, case, t).map(|(y, tv)| (y, Some(tv))),
    )
}

/// What a caller measured on the two re-runs of one (case, treatment) pair: the +δ and −δ
/// windows (`None` where the re-run failed or the measurement was not possible).
#[derive(Debug, Clone, PartialEq)]
pub struct PairMeasurement<M> {
    /// Index of the case in the baseline's lane-change log.
    pub case: usize,
    pub treatment: Treatment,
    pub delta: f64,
    pub plus: Option<M>,
    pub minus: Option<M>,
}

/// Re-runs every (case, treatment) pair with the shifts +δ and −δ and applies `measure` to
/// each intervened window: the building block of the true effects, for callers that need
/// more of the re-runs than the outcome (for example how the other stage-2 variables respond
/// to the treatment). `every` keeps only the frames that are multiples of it
/// ([`intervene_batch_every`]; [`crate::recording::DECIMATION`] for a `measure` that reads
/// the 5 Hz road-frame recording). Results are in (case, treatment) order; an invalid δ
/// (not finite or ≤ 0) gives no pairs.
pub fn measure_interventions<M, F>(
    baseline: &SimOutput,
    cases: &[usize],
    treatments: &[Treatment],
    delta: f64,
    every: u32,
    measure: F,
) -> Vec<PairMeasurement<M>>
where
    M: Send,
    F: Fn(&SimOutput, &LaneChangeLogEntry, Treatment) -> Option<M> + Sync,
{
    measure_impl(
        baseline,
        cases,
        treatments,
        delta,
        every,
        Scope::Full,
        measure,
    )
}

/// [`measure_interventions`] on re-runs of the intervened carriageway only
/// ([`intervene_batch_one_side`]): the windows `measure` gets hold the same tracks and rows,
/// so a `measure` that reads the tracks (not the windows' own lane-change logs, which cover
/// the intervened side only) gives the same results at about half the cost.
pub fn measure_interventions_one_side<M, F>(
    baseline: &SimOutput,
    cases: &[usize],
    treatments: &[Treatment],
    delta: f64,
    every: u32,
    measure: F,
) -> Vec<PairMeasurement<M>>
where
    M: Send,
    F: Fn(&SimOutput, &LaneChangeLogEntry, Treatment) -> Option<M> + Sync,
{
    measure_impl(
        baseline,
        cases,
        treatments,
        delta,
        every,
        Scope::OneSide,
        measure,
    )
}

/// [`measure_interventions`] on re-runs whose windows hold the intervened carriageway only
/// ([`intervene_batch_side_only`]): a `measure` that reads only that side's tracks (the
/// intervened lane change and its surrounding vehicles, as the extractor finds them) gives
/// the same results as on full windows, with less to copy and to read.
pub fn measure_interventions_side_only<M, F>(
    baseline: &SimOutput,
    cases: &[usize],
    treatments: &[Treatment],
    delta: f64,
    every: u32,
    measure: F,
) -> Vec<PairMeasurement<M>>
where
    M: Send,
    F: Fn(&SimOutput, &LaneChangeLogEntry, Treatment) -> Option<M> + Sync,
{
    measure_impl(
        baseline,
        cases,
        treatments,
        delta,
        every,
        Scope::SideOnly,
        measure,
    )
}

fn measure_impl<M, F>(
    baseline: &SimOutput,
    cases: &[usize],
    treatments: &[Treatment],
    delta: f64,
    every: u32,
    scope: Scope,
    measure: F,
) -> Vec<PairMeasurement<M>>
where
    M: Send,
    F: Fn(&SimOutput, &LaneChangeLogEntry, Treatment) -> Option<M> + Sync,
{
    if !(delta.is_finite() && delta > 0.0) {
        return Vec::new();
    }
    let mut reqs = Vec::with_capacity(cases.len() * treatments.len() * 2);
    for &case in cases {
        for &treatment in treatments {
            for d in [delta, -delta] {
                reqs.push(InterventionRequest {
                    case,
                    treatment,
                    delta: d,
                });
            }
        }
    }
    let runs = batch_impl(baseline, &reqs, every, scope);
    let mut ms: Vec<Option<M>> = runs
        .par_iter()
        .zip(reqs.par_iter())
        .map(|(r, q)| {
            let sim = r.as_ref().ok()?;
            let case = baseline.lane_changes.get(q.case)?;
            measure(sim, case, q.treatment)
        })
        .collect();
    let mut out = Vec::with_capacity(reqs.len() / 2);
    let mut it = ms.drain(..);
    for q in reqs.chunks(2) {
        let (plus, minus) = (it.next().flatten(), it.next().flatten());
        out.push(PairMeasurement {
            case: q[0].case,
            treatment: q[0].treatment,
            delta,
            plus,
            minus,
        });
    }
    out
}

fn effects_impl<F>(
    baseline: &SimOutput,
    cases: &[usize],
    treatments: &[Treatment],
    delta: f64,
    every: u32,
    eval: F,
) -> Vec<TrueEffect>
where
    F: Fn(&SimOutput, &LaneChangeLogEntry, Treatment) -> Option<(f64, Option<f64>)> + Sync,
{
    let pairs = measure_interventions(baseline, cases, treatments, delta, every, |sim, case, t| {
        eval(sim, case, t).filter(|(y, t)| y.is_finite() && t.is_none_or(|t| t.is_finite()))
    });
    pairs
        .into_iter()
        .filter_map(|p| {
            let ((yp, tp), (ym, tm)) = (p.plus?, p.minus?);
            let denom = match (tp, tm) {
                (Some(a), Some(b)) => a - b,
                _ => 2.0 * delta,
            };
            if denom.abs() < 1e-9 {
                return None;
            }
            let case = &baseline.lane_changes[p.case];
            Some(TrueEffect {
                case: p.case,
                vehicle: case.vehicle,
                crossing_frame: case.crossing_frame,
                treatment: p.treatment.name(),
                delta,
                y_plus: yp,
                y_minus: ym,
                t_plus: tp,
                t_minus: tm,
                effect: (yp - ym) / denom,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::SimConfig;

    fn base() -> SimOutput {
        let cfg = SimConfig {
            duration_s: 180.0,
            warmup_s: 40.0,
            ..SimConfig::default()
        };
        crate::simulate(&cfg, 11).unwrap()
    }

    /// A logged lane change with FO, FT and BT and a detected stage-2 start.
    fn case_of(b: &SimOutput) -> (usize, LaneChangeLogEntry) {
        let (k, c) = b
            .lane_changes
            .iter()
            .enumerate()
            .find(|(_, c)| c.fo != 0 && c.ft != 0 && c.bt != 0 && c.detected_start_frame.is_some())
            .expect("a lane change with all SVs");
        (k, c.clone())
    }

    fn window_rows(sim: &SimOutput, from: u32, to: u32) -> Vec<(u32, Vec<crate::TrackRow>)> {
        sim.tracks
            .iter()
            .map(|t| {
                (
                    t.id,
                    t.rows
                        .iter()
                        .filter(|r| r.frame >= from && r.frame <= to)
                        .copied()
                        .collect::<Vec<_>>(),
                )
            })
            .filter(|(_, r)| !r.is_empty())
            .collect()
    }

    #[test]
    fn treatment_names_parse() {
        for t in Treatment::PAPER {
            assert_eq!(t.name().parse::<Treatment>().unwrap(), t);
        }
        assert!("xx_vx2".parse::<Treatment>().is_err());
    }

    #[test]
    fn zero_shift_reproduces_the_baseline_window() {
        let b = base();
        let (k, case) = case_of(&b);
        let case = &case;
        let reqs: Vec<_> = Treatment::PAPER
            .iter()
            .map(|&t| InterventionRequest {
                case: k,
                treatment: t,
                delta: 0.0,
            })
            .collect();
        let single = intervene(&b, case, Treatment::LongSpeed(Role::Ft), 0.0).unwrap();
        let expect = window_rows(&b, single.first_frame, single.last_frame);
        assert_eq!(
            window_rows(&single, single.first_frame, single.last_frame),
            expect
        );
        for r in intervene_batch(&b, &reqs) {
            let r = r.unwrap();
            assert_eq!(
                window_rows(&r, r.first_frame, r.last_frame),
                window_rows(&b, r.first_frame, r.last_frame)
            );
        }
    }

    #[test]
    fn a_shift_changes_the_future_but_not_the_past() {
        let b = base();
        let (_, case) = case_of(&b);
        let ts = case.stage2_frame();
        let r = intervene(&b, &case, Treatment::LongSpeed(Role::Lc), 2.0).unwrap();
        let before = |s: &SimOutput| window_rows(s, r.first_frame, ts - 1);
        assert_eq!(before(&r), before(&b));
        let lc_b = b
            .track(case.vehicle)
            .unwrap()
            .row_at(ts + 10)
            .unwrap()
            .x_velocity
            .abs();
        let lc_r = r
            .track(case.vehicle)
            .unwrap()
            .row_at(ts + 10)
            .unwrap()
            .x_velocity
            .abs();
        assert!(lc_r > lc_b + 0.5, "speed offset visible: {lc_b} -> {lc_r}");
    }

    #[test]
    fn a_rerun_from_the_intervention_with_copied_rows_equals_a_full_rerun() {
        let b = base();
        let (_, case) = case_of(&b);
        for t in [
            Treatment::LongSpeed(Role::Ft),
            Treatment::LatSpeed(Role::Lc),
        ] {
            let p = plan(&b, &case, t, 0.7).unwrap();
            assert!(p.first_changed_frame() > p.window_start + 50);
            for every in [1, crate::recording::DECIMATION] {
                let full = rerun(
                    world_before(&b, p.window_start).unwrap(),
                    &p,
                    &b,
                    &id_map(&b),
                    every,
                    Scope::Full,
                )
                .unwrap();
                let spliced = rerun(
                    world_before(&b, p.first_changed_frame()).unwrap(),
                    &p,
                    &b,
                    &id_map(&b),
                    every,
                    Scope::Full,
                )
                .unwrap();
                assert_eq!(full.tracks, spliced.tracks, "{t:?} every {every}");
                assert_eq!(full.lane_changes, spliced.lane_changes);
                assert_eq!(
                    (full.first_frame, full.last_frame),
                    (spliced.first_frame, spliced.last_frame)
                );
            }
        }
    }

    #[test]
    fn a_vehicle_without_causal_path_has_no_effect() {
        // shift a vehicle on the other carriageway: the case's vehicles are unchanged
        let b = base();
        let (_, case) = case_of(&b);
        let ts = case.stage2_frame() as i64;
        let other = b
            .tracks
            .iter()
            .find(|t| {
                t.driving_direction != case.driving_direction && t.row_at(ts as u32).is_some()
            })
            .unwrap();
        let mut p = plan(&b, &case, Treatment::LongSpeed(Role::Lc), 1.0).unwrap();
        p.actions[0].idx = other.index;
        let w = world_before(&b, p.window_start).unwrap();
        let r = rerun(w, &p, &b, &id_map(&b), 1, Scope::Full).unwrap();
        for id in [case.vehicle, case.fo, case.ft, case.bt] {
            let got: Vec<_> = r.track(id).unwrap().rows.clone();
            let want: Vec<_> = b
                .track(id)
                .unwrap()
                .rows
                .iter()
                .filter(|x| x.frame >= r.first_frame && x.frame <= r.last_frame)
                .copied()
                .collect();
            assert_eq!(got, want);
        }
        // while the shifted vehicle itself did change
        let moved = r
            .track(other.id)
            .unwrap()
            .row_at(ts as u32 + 5)
            .unwrap()
            .x_velocity;
        let base_v = other.row_at(ts as u32 + 5).map(|x| x.x_velocity);
        assert_ne!(Some(moved), base_v);
    }

    /// A smooth outcome for tests: the LC's mean gap to FT over 1 s after the baseline's
    /// insertion (the real outcome, max IS, lives in the risk crate).
    fn gap_outcome(sim: &SimOutput, case: &LaneChangeLogEntry) -> Option<f64> {
        let te = case.insertion_frame?;
        let lc = sim.track(case.vehicle)?;
        let ft = sim.track(case.ft)?;
        let mut sum = 0.0;
        for f in te + 1..=te + 25 {
            let (a, b) = (lc.row_at(f)?, ft.row_at(f)?);
            sum += (a.x_centre() - b.x_centre()).abs() - 0.5 * (a.width + b.width);
        }
        Some(sum / 25.0)
    }

    #[test]
    fn finite_differences_converge_as_delta_shrinks() {
        let b = base();
        let k = (0..b.lane_changes.len())
            .find(|&k| {
                let c = &b.lane_changes[k];
                c.fo != 0
                    && c.ft != 0
                    && c.detected_start_frame.is_some()
                    && gap_outcome(&b, c).is_some()
            })
            .expect("a case with an observable outcome");
        let t = [
            Treatment::LongSpeed(Role::Ft),
            Treatment::LongSpeed(Role::Lc),
        ];
        let e: Vec<Vec<f64>> = [0.4, 0.2, 0.1]
            .iter()
            .map(|&d| {
                true_effects(&b, &[k], &t, d, gap_outcome)
                    .iter()
                    .map(|e| e.effect)
                    .collect()
            })
            .collect();
        for row in &e {
            assert_eq!(row.len(), 2);
        }
        for (j, sign_positive) in [true, false].into_iter().enumerate() {
            let (e1, e2, e3) = (e[0][j], e[1][j], e[2][j]);
            // a faster FT opens the gap, a faster LC closes it
            if sign_positive {
                assert!(e3 > 0.0, "ft_vx2 effect {e3}");
            } else {
                assert!(e3 < 0.0, "lc_vx2 effect {e3}");
            }
            // successive estimates get closer (δ → 0 limit is stable)
            assert!(
                (e2 - e3).abs() <= (e1 - e2).abs() + 0.05 * e3.abs(),
                "{e1} {e2} {e3}"
            );
        }
        assert!(true_effects(&b, &[k], &t, 0.0, gap_outcome).is_empty());
    }

    #[test]
    fn one_side_and_side_only_reruns_hold_the_rows_of_full_reruns() {
        for behaviour in crate::DriverBehaviour::ALL {
            let cfg = SimConfig {
                duration_s: 180.0,
                warmup_s: 40.0,
                behaviour,
                ..SimConfig::default()
            };
            let b = crate::simulate(&cfg, 11).unwrap();
            let reqs: Vec<InterventionRequest> = b
                .lane_changes
                .iter()
                .enumerate()
                .filter(|(_, c)| c.fo != 0 && c.ft != 0 && c.bt != 0)
                .fold(Vec::new(), |mut v: Vec<(usize, &LaneChangeLogEntry)>, x| {
                    // three cases per side
                    let side = x.1.driving_direction;
                    if v.iter()
                        .filter(|(_, c)| c.driving_direction == side)
                        .count()
                        < 3
                    {
                        v.push(x);
                    }
                    v
                })
                .into_iter()
                .flat_map(|(case, _)| {
                    [
                        (Treatment::LongSpeed(Role::Bt), 0.5),
                        (Treatment::LongSpeed(Role::Lc), -0.5),
                        (Treatment::LatSpeed(Role::Lc), 0.1),
                        (Treatment::LatSpeed(Role::Ft), -0.1),
                    ]
                    .map(|(treatment, delta)| InterventionRequest {
                        case,
                        treatment,
                        delta,
                    })
                })
                .collect();
            assert!(reqs.len() >= 8, "{behaviour:?}: too few cases");
            let dirs: std::collections::BTreeSet<u8> = reqs
                .iter()
                .map(|r| b.lane_changes[r.case].driving_direction)
                .collect();
            assert_eq!(dirs.len(), 2, "{behaviour:?}: both sides intervened");
            for every in [1, crate::recording::DECIMATION] {
                let full = intervene_batch_every(&b, &reqs, every);
                let one = intervene_batch_one_side(&b, &reqs, every);
                let only = intervene_batch_side_only(&b, &reqs, every);
                for (q, ((f, o), s)) in reqs.iter().zip(full.iter().zip(&one).zip(&only)) {
                    let (f, o, s) = (
                        f.as_ref().unwrap(),
                        o.as_ref().unwrap(),
                        s.as_ref().unwrap(),
                    );
                    assert_eq!(f.tracks, o.tracks, "{behaviour:?} {q:?} every {every}");
                    assert_eq!((f.first_frame, f.last_frame), (o.first_frame, o.last_frame));
                    let side = b.lane_changes[q.case].driving_direction;
                    let own: Vec<_> = f
                        .lane_changes
                        .iter()
                        .filter(|e| e.driving_direction == side)
                        .cloned()
                        .collect();
                    assert_eq!(own, o.lane_changes);
                    // side only: exactly the full re-run's tracks of the intervened side
                    let own_tracks: Vec<_> = f
                        .tracks
                        .iter()
                        .filter(|t| t.driving_direction == side)
                        .cloned()
                        .collect();
                    assert!(own_tracks.len() < f.tracks.len(), "{behaviour:?} {q:?}");
                    assert_eq!(own_tracks, s.tracks, "{behaviour:?} {q:?} every {every}");
                    assert_eq!((f.first_frame, f.last_frame), (s.first_frame, s.last_frame));
                    assert_eq!(own, s.lane_changes);
                }
            }
        }
    }

    #[test]
    fn decimated_reruns_give_the_same_5hz_recording() {
        let b = base();
        let (k, _) = case_of(&b);
        let reqs: Vec<InterventionRequest> = [
            Treatment::LongSpeed(Role::Ft),
            Treatment::LatSpeed(Role::Lc),
        ]
        .into_iter()
        .map(|treatment| InterventionRequest {
            case: k,
            treatment,
            delta: 0.5,
        })
        .collect();
        let full = intervene_batch(&b, &reqs);
        let five = intervene_batch_every(&b, &reqs, crate::recording::DECIMATION);
        for (f, d) in full.iter().zip(&five) {
            let (f, d) = (f.as_ref().unwrap(), d.as_ref().unwrap());
            assert!(
                d.num_rows() * 4 < f.num_rows(),
                "{} vs {}",
                d.num_rows(),
                f.num_rows()
            );
            let (rf, rd) = (crate::to_recording(f), crate::to_recording(d));
            assert_eq!(rf.tracks, rd.tracks);
        }
    }

    #[test]
    fn measured_effects_use_the_realised_treatment_difference() {
        let b = base();
        let k = (0..b.lane_changes.len())
            .find(|&k| {
                let c = &b.lane_changes[k];
                c.ft != 0 && c.detected_start_frame.is_some() && gap_outcome(&b, c).is_some()
            })
            .unwrap();
        // treatment variable: FT's mean speed over stage 2 (detected start to insertion)
        let measure = |sim: &SimOutput, c: &LaneChangeLogEntry, _t: Treatment| {
            let ft = sim.track(c.ft)?;
            let (a, z) = (c.stage2_frame(), c.insertion_frame?);
            let v: Vec<f64> = (a..=z)
                .map(|f| ft.row_at(f).map(|r| r.x_velocity.abs()))
                .collect::<Option<_>>()?;
            Some((gap_outcome(sim, c)?, v.iter().sum::<f64>() / v.len() as f64))
        };
        let t = [Treatment::LongSpeed(Role::Ft)];
        let m = true_effects_measured(&b, &[k], &t, 0.5, measure);
        let plain = true_effects(&b, &[k], &t, 0.5, gap_outcome);
        assert_eq!(m.len(), 1);
        let e = &m[0];
        let dt = e.t_plus.unwrap() - e.t_minus.unwrap();
        // the stage-2 mean moved by at most the applied shift and in its direction
        assert!(dt > 0.0 && dt <= 1.0 + 1e-9, "realised shift {dt}");
        assert!((e.effect * dt - plain[0].effect * 1.0).abs() < 1e-9);
    }

    #[test]
    fn a_large_lateral_shift_of_an_sv_stays_in_its_lane() {
        let b = base();
        let (_, case) = case_of(&b);
        for t in [Treatment::LatSpeed(Role::Ft), Treatment::LatSpeed(Role::Bt)] {
            let r = intervene(&b, &case, t, 2.0).unwrap();
            let id = if t.role() == Role::Ft {
                case.ft
            } else {
                case.bt
            };
            let base_rows = &b.track(id).unwrap().rows;
            let tr = r.track(id).unwrap();
            let ts = case.stage2_frame();
            // it moved toward the LC's side (image y sign differs by direction) ...
            let moved = tr
                .rows
                .iter()
                .zip(
                    base_rows
                        .iter()
                        .skip_while(|x| x.frame < tr.initial_frame()),
                )
                .any(|(a, o)| (a.y - o.y).abs() > 0.1);
            assert!(moved, "{}", t.name());
            // ... but never changed its laneId in stage 2
            let lane0 = tr.row_at(ts).unwrap().lane_id;
            let te = case.insertion_frame.unwrap_or(case.end_frame);
            assert!(
                tr.rows
                    .iter()
                    .filter(|x| x.frame >= ts && x.frame <= te)
                    .all(|x| x.lane_id == lane0)
            );
        }
    }

    #[test]
    fn missing_sv_is_refused() {
        let b = base();
        let mut case = b.lane_changes[0].clone();
        case.ft = 0;
        assert!(matches!(
            intervene(&b, &case, Treatment::LongSpeed(Role::Ft), 1.0),
            Err(SimError::NotApplicable(_))
        ));
        assert!(
            intervene(
                &b,
                &b.lane_changes[0],
                Treatment::LongSpeed(Role::Lc),
                f64::NAN
            )
            .is_err()
        );
    }
}
