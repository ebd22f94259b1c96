//! The one builder from an observed lane change to a planning problem, used by the
//! evaluation, the examples and the figures alike.
//!
//! The problem starts at the first stage-2 sample (`t_s`, where the LCV generates lateral
//! speed) and ends where the chosen [`WindowEnd`] puts it. Destination and desired speed are
//! the LCV's observed position and longitudinal speed there; FO, FT and BT are replayed over
//! the same samples (an SV with id 0 is left out); the road edges are the outer markings of
//! the original and target lanes. Every planner judged on a case gets exactly this problem.
//!
//! [`Information::Av`] poses the same window with only what an automated vehicle knows at
//! `t_s`: the destination is the centre of the target lane at the distance the stage-1 mean
//! speed covers in the window, and that speed is the desired speed; where and how fast the
//! human ends up is not given. The window's length (the judging horizon) stays the human's.

use cautraj_core::{LaneChange, Role, Scenario, Stage, SvTrajectory, VehicleState};
use serde::{Deserialize, Serialize};

use crate::error::MpcError;

/// Where the planning window of a lane change ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WindowEnd {
    /// At the lateral settling `t_settle`, where the LCV's lateral speed has fallen back
    /// below the initiation threshold: the whole manoeuvre (default). When the settling
    /// was not observed, at the last sample of the case.
    #[default]
    Settle,
    /// At `t_e`, the end of stage 2 ("whole box inside the target lane"), where drivers
    /// typically still move sideways.
    StageTwo,
}

/// What the planner is told about the end of the manoeuvre.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Information {
    /// The human's observed position and longitudinal speed at the window's end (default).
    #[default]
    Destination,
    /// What an automated vehicle knows at `t_s`: the target lane's centre line and the
    /// stage-1 mean speed, at the distance that speed covers in the window.
    Av,
}

impl Information {
    /// The name used in tables and `summary.json` (`destination`, `av`).
    pub fn name(self) -> &'static str {
        match self {
            Information::Destination => "destination",
            Information::Av => "av",
        }
    }
}

/// One planning problem cut from a lane change, and the human trajectory it is judged by.
#[derive(Debug, Clone, PartialEq)]
pub struct CaseWindow {
    pub scenario: Scenario,
    /// The LCV's observed states at the plan's times (`steps + 1` samples from `t_s`).
    pub human: Vec<VehicleState>,
    /// How many of those samples belong to stage 2 (`t_s` to `t_e`).
    pub stage2_samples: usize,
    /// Whether the window ends at an observed settling (`false`: at `t_e`, or at the last
    /// sample because the settling was not observed).
    pub settled: bool,
}

/// The planning problem of `lc` ending at `end` (see the module documentation).
pub fn case_window(lc: &LaneChange, end: WindowEnd) -> Result<CaseWindow, MpcError> {
    case_window_with(lc, end, Information::Destination)
}

/// [`case_window`] with the end of the manoeuvre told as `info` says.
pub fn case_window_with(
    lc: &LaneChange,
    end: WindowEnd,
    info: Information,
) -> Result<CaseWindow, MpcError> {
    let bad = |reason: &str| MpcError::Input(format!("case {}: {reason}", lc.id));
    let n = lc.times.len();
    if lc.states.iter().any(|s| s.len() != n) {
        return Err(bad("every role needs one state per sample"));
    }
    let r2 = lc.stage_range(Stage::Two);
    if r2.len() < 2 {
        return Err(bad("stage 2 needs at least 2 samples"));
    }
    let k0 = r2.start;
    let (k1, settled) = match end {
        WindowEnd::StageTwo => (r2.end - 1, false),
        WindowEnd::Settle => match lc.settle_index() {
            Some(k) => (k.max(r2.end - 1), true),
            None => (n - 1, false),
        },
    };
    let ego_states = &lc.role(Role::Lc)[k0..=k1];
    let finite = |s: &VehicleState| {
        [s.t, s.s, s.d, s.vs, s.vd, s.a_s, s.a_d, s.length, s.width]
            .iter()
            .all(|v| v.is_finite())
    };
    if !ego_states.iter().all(finite) {
        return Err(bad("non-finite LCV state"));
    }
    let ego = ego_states[0];
    let last = ego_states[ego_states.len() - 1];
    if last.vs <= 0.0 {
        return Err(bad("final LCV speed must be positive"));
    }
    let mut surrounding = Vec::with_capacity(3);
    for (role, id) in Role::SURROUNDING.into_iter().zip([lc.fo, lc.ft, lc.bt]) {
        if id == 0 {
            continue;
        }
        let st = lc.role(role)[k0..=k1].to_vec();
        if !st.iter().all(finite) {
            return Err(bad("non-finite SV state"));
        }
        surrounding.push(SvTrajectory {
            role: role.prefix().to_string(),
            states: st,
        });
    }
    let (lo, hi) = lc.road_edges();
    if !(lo.is_finite() && hi.is_finite() && hi > lo) {
        return Err(bad("lane markings are not usable road edges"));
    }
    let dt = lc.times[k0 + 1] - lc.times[k0];
    if !(dt > 0.0 && dt.is_finite()) {
        return Err(bad("sample times are not increasing"));
    }
    let steps = k1 - k0;
    let (destination, desired_speed) = match info {
        Information::Destination => ((last.s, last.d), last.vs),
        Information::Av => {
            let s1 = lc.role_stage(Role::Lc, Stage::One);
            let v1 = if s1.is_empty() {
                ego.vs
            } else {
                s1.iter().map(|s| s.vs).sum::<f64>() / s1.len() as f64
            };
            let lane = &lc.target_lane;
            let centre = 0.5 * (lane.d_left + lane.d_right);
            if !(v1.is_finite() && v1 > 0.0 && centre.is_finite()) {
                return Err(bad("no usable stage-1 speed or target-lane centre"));
            }
            ((ego.s + v1 * steps as f64 * dt, centre), v1)
        }
    };
    Ok(CaseWindow {
        scenario: Scenario {
            ego,
            destination,
            desired_speed,
            steps,
            dt,
            surrounding,
            road_edges: (lo, hi),
        },
        human: ego_states.to_vec(),
        stage2_samples: r2.end - k0,
        settled,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use cautraj_risk::fixtures::SyntheticCase;

    #[test]
    fn both_window_ends_on_a_synthetic_case() {
        let lc = SyntheticCase::default().lane_change(1);
        let r2 = lc.stage_range(Stage::Two);
        let w = case_window(&lc, WindowEnd::StageTwo).unwrap();
        assert_eq!(w.scenario.steps, r2.len() - 1);
        assert_eq!(w.human.len(), r2.len());
        assert_eq!(w.stage2_samples, r2.len());
        assert_eq!(w.scenario.ego, lc.role(Role::Lc)[r2.start]);
        let end = lc.role(Role::Lc)[r2.end - 1];
        assert_eq!(w.scenario.destination, (end.s, end.d));
        assert_eq!(w.scenario.desired_speed, end.vs);
        assert_eq!(w.scenario.surrounding.len(), 3);
        assert!(
            w.scenario
                .surrounding
                .iter()
                .all(|s| s.states.len() == r2.len())
        );
        assert_eq!(w.scenario.road_edges, (0.0, 7.5));
        // the synthetic LCV settles exactly at t_e: the same window
        let s = case_window(&lc, WindowEnd::Settle).unwrap();
        assert!(s.settled);
        assert_eq!(s.scenario, w.scenario);
        // settling later than t_e extends the window past stage 3
        let mut late = lc.clone();
        late.t_settle = Some(lc.times[lc.times.len() - 1]);
        let s = case_window(&late, WindowEnd::Settle).unwrap();
        assert_eq!(s.human.len(), lc.times.len() - r2.start);
        assert_eq!(s.stage2_samples, r2.len());
        // not observed: to the last sample, flagged
        late.t_settle = None;
        let s = case_window(&late, WindowEnd::Settle).unwrap();
        assert!(!s.settled);
        assert_eq!(s.human.len(), lc.times.len() - r2.start);
        // SV with id 0 left out; broken states rejected
        let mut no_bt = lc.clone();
        no_bt.bt = 0;
        let w = case_window(&no_bt, WindowEnd::Settle).unwrap();
        assert_eq!(w.scenario.surrounding.len(), 2);
        let mut bad = lc.clone();
        bad.states[2][r2.start + 2].vs = f64::NAN;
        assert!(case_window(&bad, WindowEnd::Settle).is_err());
        let mut short = lc;
        short.t_e = short.t_s;
        assert!(case_window(&short, WindowEnd::StageTwo).is_err());
    }

    #[test]
    fn the_av_window_does_not_see_where_the_human_ends() {
        let lc = SyntheticCase::default().lane_change(1);
        let d = case_window(&lc, WindowEnd::Settle).unwrap();
        let av = case_window_with(&lc, WindowEnd::Settle, Information::Av).unwrap();
        // same start, horizon, SVs and human trace; only the end of the manoeuvre differs
        assert_eq!(av.scenario.ego, d.scenario.ego);
        assert_eq!(av.scenario.steps, d.scenario.steps);
        assert_eq!(av.scenario.surrounding, d.scenario.surrounding);
        assert_eq!(av.human, d.human);
        let s1 = lc.role_stage(Role::Lc, Stage::One);
        let v1 = s1.iter().map(|s| s.vs).sum::<f64>() / s1.len() as f64;
        assert!((av.scenario.desired_speed - v1).abs() < 1e-12);
        let centre = 0.5 * (lc.target_lane.d_left + lc.target_lane.d_right);
        let t = av.scenario.steps as f64 * av.scenario.dt;
        assert!((av.scenario.destination.0 - (av.scenario.ego.s + v1 * t)).abs() < 1e-9);
        assert!((av.scenario.destination.1 - centre).abs() < 1e-12);
        // moving the human's end (position and speed) leaves the AV problem unchanged
        let mut moved = lc.clone();
        let k = moved.settle_index().unwrap();
        moved.states[0][k].s += 7.0;
        moved.states[0][k].d += 0.4;
        moved.states[0][k].vs += 2.0;
        let a2 = case_window_with(&moved, WindowEnd::Settle, Information::Av).unwrap();
        assert_eq!(a2.scenario, av.scenario);
        let d2 = case_window(&moved, WindowEnd::Settle).unwrap();
        assert_ne!(d2.scenario.destination, d.scenario.destination);
        assert_eq!(Information::Av.name(), "av");
        assert_eq!(Information::default(), Information::Destination);
    }
}
