//! A synthetic left lane change on a straight two-lane road (3.75 m lanes), for examples,
//! docs and tests of planners: the LCV at 25 m/s, a slower FO 40 m ahead in its own lane
//! (22 m/s), an FT ahead in the target lane (27 m/s) and a BT 40 m behind in it (24 m/s),
//! every vehicle at constant speed. It is not data; the evaluation against human driving
//! uses real (or simulated) lane changes.

use cautraj_core::{Scenario, SvTrajectory, VehicleState};

/// A 4.5 m × 1.8 m car at `(s, d)` moving at constant longitudinal speed `v` (lane 2).
pub fn constant_speed_state(t: f64, s: f64, d: f64, v: f64) -> VehicleState {
    VehicleState {
        t,
        s,
        d,
        vs: v,
        vd: 0.0,
        a_s: 0.0,
        a_d: 0.0,
        length: 4.5,
        width: 1.8,
        lane: 2,
    }
}

/// The left lane change over `steps` steps of 0.2 s with the FT `ft_ahead` metres ahead of
/// the LCV; the destination is the target-lane centre at the distance covered at 25 m/s,
/// the desired speed 26 m/s.
pub fn left_lane_change(steps: usize, ft_ahead: f64) -> Scenario {
    let dt = 0.2;
    let sv = |role: &str, s0: f64, d: f64, v: f64| SvTrajectory {
        role: role.into(),
        states: (0..=steps)
            .map(|k| {
                let t = k as f64 * dt;
                constant_speed_state(t, s0 + v * t, d, v)
            })
            .collect(),
    };
    Scenario {
        ego: constant_speed_state(0.0, 0.0, 0.0, 25.0),
        destination: (25.0 * steps as f64 * dt, 3.75),
        desired_speed: 26.0,
        steps,
        dt,
        surrounding: vec![
            sv("fo", 40.0, 0.0, 22.0),
            sv("ft", ft_ahead, 3.75, 27.0),
            sv("bt", -40.0, 3.75, 24.0),
        ],
        road_edges: (-1.875, 5.625),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vehicles_move_at_constant_speed_in_their_lanes() {
        let s = left_lane_change(30, 70.0);
        assert_eq!(s.destination, (150.0, 3.75));
        for sv in &s.surrounding {
            assert_eq!(sv.states.len(), 31);
            let (a, b) = (&sv.states[0], &sv.states[30]);
            assert!((b.s - a.s - a.vs * 6.0).abs() < 1e-9, "{}", sv.role);
            assert_eq!(a.d, b.d);
        }
        assert_eq!(s.surrounding[1].states[0].s, 70.0);
    }
}
