//! Reference planners for judging the MPC: a quintic-polynomial lane change in the road
//! frame (the classic minimum-jerk model of how people change lanes: the bar a human-like
//! planner must reach) and lane keeping at constant speed (the floor). Both implement
//! [`cautraj_core::Planner`] and read exactly what the MPC reads of a [`Scenario`]: the
//! LCV's state, the destination, the desired speed and the window `T = steps · dt`.
//! Neither looks at the surrounding vehicles.

use cautraj_core::{Plan, PlanError, PlanStep, Planner, Scenario};
use serde::{Deserialize, Serialize};

use crate::error::check_state;
use crate::poly::Profile;

/// What the quintic's longitudinal profile aims at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Longitudinal {
    /// The destination's position with the desired speed at `T` (quintic; default: the
    /// information the MPC's reference uses).
    #[default]
    Destination,
    /// Only the desired speed at `T`, position free (quartic).
    Speed,
}

/// Minimum-jerk lane change: lateral quintic from the LCV's lateral position, speed and
/// acceleration to rest at the destination's `d` at `T`; longitudinal per [`Longitudinal`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QuinticPlanner {
    pub longitudinal: Longitudinal,
    /// Wheelbase of the reported steering angle `δ = atan(L κ)` (m). Default 2.7.
    pub wheelbase: f64,
}

impl Default for QuinticPlanner {
    fn default() -> Self {
        Self {
            longitudinal: Longitudinal::Destination,
            wheelbase: 2.7,
        }
    }
}

/// Lane keeping at the LCV's initial speed and lateral position.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct LaneKeeping;

fn check(scenario: &Scenario) -> Result<(), PlanError> {
    check_state(&scenario.ego).map_err(|e| PlanError::Scenario(e.to_string()))?;
    if scenario.steps == 0 {
        return Err(PlanError::Scenario("scenario has 0 steps".into()));
    }
    if !(scenario.dt.is_finite() && scenario.dt > 0.0) {
        return Err(PlanError::Scenario("dt must be finite and > 0".into()));
    }
    let (x, y) = scenario.destination;
    if !(x.is_finite() && y.is_finite() && scenario.desired_speed.is_finite()) {
        return Err(PlanError::Scenario(
            "destination and desired speed must be finite".into(),
        ));
    }
    Ok(())
}

/// The plan of two road-frame profiles sampled at the scenario's steps.
fn sample(scenario: &Scenario, lon: &Profile, lat: &Profile, wheelbase: f64) -> Plan {
    let t0 = scenario.ego.t;
    let steps = (0..=scenario.steps)
        .map(|k| {
            let tau = k as f64 * scenario.dt;
            let (s, d) = (lon.at(tau), lat.at(tau));
            let v = s.v.hypot(d.v);
            let (a, kappa) = if v > 1e-9 {
                (
                    (s.v * s.a + d.v * d.a) / v,
                    (s.v * d.a - d.v * s.a) / (v * v * v),
                )
            } else {
                (s.a, 0.0)
            };
            PlanStep {
                t: t0 + tau,
                x: s.p,
                y: d.p,
                v,
                phi: d.v.atan2(s.v),
                a,
                delta: (wheelbase * kappa).atan(),
                vs: s.v,
                vd: d.v,
            }
        })
        .collect();
    Plan {
        steps,
        fallbacks: 0,
        solver: None,
    }
}

impl Planner for QuinticPlanner {
    fn plan(&self, scenario: &Scenario) -> Result<Plan, PlanError> {
        check(scenario)?;
        let ego = &scenario.ego;
        let horizon = scenario.steps as f64 * scenario.dt;
        let (s_des, d_des) = scenario.destination;
        let lat = Profile::quintic([ego.d, ego.vd, ego.a_d], [d_des, 0.0, 0.0], horizon);
        let start = [ego.s, ego.vs, ego.a_s];
        let lon = match self.longitudinal {
            Longitudinal::Destination => {
                Profile::quintic(start, [s_des, scenario.desired_speed, 0.0], horizon)
            }
            Longitudinal::Speed => Profile::quartic(start, scenario.desired_speed, 0.0, horizon),
        };
        Ok(sample(scenario, &lon, &lat, self.wheelbase))
    }
}

impl Planner for LaneKeeping {
    fn plan(&self, scenario: &Scenario) -> Result<Plan, PlanError> {
        check(scenario)?;
        let ego = &scenario.ego;
        let lon = Profile::hold([ego.s, ego.vs, 0.0]);
        let lat = Profile::hold([ego.d, 0.0, 0.0]);
        Ok(sample(scenario, &lon, &lat, 2.7))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quintic_reaches_the_destination_at_rest_and_lane_keeping_stays() {
        let sc = crate::example::left_lane_change(25, 40.0);
        let p = QuinticPlanner::default().plan(&sc).unwrap();
        assert_eq!(p.steps.len(), 26);
        let first = p.steps[0];
        assert_eq!((first.x, first.y), (sc.ego.s, sc.ego.d));
        assert!((first.vd - sc.ego.vd).abs() < 1e-12);
        let last = p.steps[25];
        assert!((last.x - sc.destination.0).abs() < 1e-9);
        assert!((last.y - sc.destination.1).abs() < 1e-9);
        assert!(last.vd.abs() < 1e-9 && (last.vs - sc.desired_speed).abs() < 1e-9);
        // speed-only variant: same lateral profile, end speed met, position free
        let q = QuinticPlanner {
            longitudinal: Longitudinal::Speed,
            ..QuinticPlanner::default()
        }
        .plan(&sc)
        .unwrap();
        assert_eq!(q.steps[25].y, last.y);
        assert!((q.steps[25].vs - sc.desired_speed).abs() < 1e-9);
        let k = LaneKeeping.plan(&sc).unwrap();
        assert!(k.steps.iter().all(|s| s.y == sc.ego.d && s.vd == 0.0));
        assert!((k.steps[25].x - (sc.ego.s + sc.ego.vs * 5.0)).abs() < 1e-9);
        let mut bad = sc.clone();
        bad.steps = 0;
        assert!(QuinticPlanner::default().plan(&bad).is_err());
    }
}
