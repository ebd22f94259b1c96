//! The reference paths (lattice and greedy search) on the scenario fixtures: they pass
//! between the surrounding vehicles without entering their bodies, stay on the road, end in
//! the target lane, and their splines match the searched points.

use cautraj_core::{LaneChange, Scenario, SvTrajectory};
use cautraj_mpc::reference::{
    bounding_half_extents, bounding_half_extents_along, boxes_may_overlap, state_at,
};
use cautraj_mpc::{
    MpcError, ReferenceConfig, ReferenceKind, ReferencePath, WindowEnd, case_window, reference_path,
};
use cautraj_risk::InteractionStrength;
use cautraj_risk::fixtures::{SyntheticCase, scenario_fixtures};

const KINDS: [ReferenceKind; 2] = [ReferenceKind::Lattice, ReferenceKind::Greedy];

fn scenario(lc: &LaneChange) -> Scenario {
    case_window(lc, WindowEnd::StageTwo).unwrap().scenario
}

fn config(kind: ReferenceKind) -> ReferenceConfig {
    ReferenceConfig {
        kind,
        ..ReferenceConfig::default()
    }
}

fn path(sc: &Scenario, cfg: &ReferenceConfig) -> Result<ReferencePath, MpcError> {
    reference_path(sc, cfg, &InteractionStrength::default())
}

fn paths() -> Vec<(String, Scenario, ReferencePath)> {
    KINDS
        .iter()
        .flat_map(|&kind| {
            scenario_fixtures().into_iter().map(move |(name, case)| {
                let sc = scenario(&case.lane_change(1));
                let name = format!("{name} ({kind:?})");
                let p = path(&sc, &config(kind)).unwrap_or_else(|e| panic!("{name}: {e}"));
                (name, sc, p)
            })
        })
        .collect()
}

#[test]
fn passes_between_the_svs_without_entering_their_bodies() {
    for (name, sc, path) in paths() {
        assert!(path.reached, "{name}: destination not reached");
        assert!(path.collision_free, "{name}: a step had no free candidate");
        let knots = path.knots();
        // sample the spline ten times per step, at the matching times
        for w in knots.windows(2) {
            for k in 0..10 {
                let u = k as f64 / 10.0;
                let t = w[0].t + u * (w[1].t - w[0].t);
                let st = path.state_at_time(t);
                for sv in &sc.surrounding {
                    let o = state_at(&sv.states, t);
                    assert!(
                        !boxes_may_overlap(
                            (st.x, st.y, sc.ego.length, sc.ego.width, st.phi),
                            (o.s, o.d, o.length, o.width, o.heading()),
                            0.0,
                        ),
                        "{name}: LCV box meets {} at t = {t:.2} (x {:.2}, y {:.2})",
                        sv.role,
                        st.x,
                        st.y
                    );
                }
                let half = 0.5 * sc.ego.width;
                assert!(
                    st.y - half > sc.road_edges.0 - 0.3 && st.y + half < sc.road_edges.1 + 0.3,
                    "{name}: off the road at t = {t:.2}: y = {:.2}",
                    st.y
                );
            }
        }
        // the path ends in the target lane
        let last = knots[knots.len() - 1];
        let (lo, hi) = (sc.destination.1 - 1.875, sc.destination.1 + 1.875);
        assert!(
            last.y - 0.9 > lo && last.y + 0.9 < hi,
            "{name}: ends at y = {:.2}, target lane [{lo:.2}, {hi:.2}]",
            last.y
        );
    }
}

#[test]
fn spline_matches_its_knots_and_the_horizon_follows_the_path() {
    for (name, _, path) in paths() {
        for k in path.knots() {
            let (x, y) = path.position(k.arc);
            assert!((x - k.x).abs() < 1e-9 && (y - k.y).abs() < 1e-9, "{name}");
            assert!((path.state_at_time(k.t).x - k.x).abs() < 1e-9, "{name}");
            assert!(k.energy.is_none_or(f64::is_finite));
        }
        // heading is the tangent of the spline and stays near the searched headings
        let max_phi = path.knots().iter().map(|k| k.phi.abs()).fold(0.0, f64::max);
        for i in 0..200 {
            let arc = path.length() * i as f64 / 199.0;
            let phi = path.heading(arc);
            assert!(
                phi.abs() <= max_phi + 0.05,
                "{name}: heading {phi} at {arc}"
            );
            assert!(path.curvature(arc).is_finite());
        }
        let k = path.knots()[5];
        let arc = path.project(k.x, k.y + 0.01);
        assert!(
            (arc - k.arc).abs() < 0.05,
            "{name}: projection {arc} vs {}",
            k.arc
        );
        let h = path.horizon(arc, k.v, 0.2, 5);
        assert_eq!(h.len(), 5);
        assert!(h.windows(2).all(|w| w[1].x > w[0].x));
        assert!((h[0].x - path.position(arc + 0.2 * k.v).0).abs() < 1e-9);
        // beyond the end the path continues straight at the last speed
        let end = path.knots()[path.knots().len() - 1];
        let later = path.state_at_time(end.t + 1.0);
        assert!((later.x - end.x - end.v).abs() < 0.5, "{name}");
    }
}

#[test]
fn brakes_when_every_heading_is_blocked() {
    // the LCV boxed in: slow FO ahead in its lane and the target lane filled alongside
    let case = SyntheticCase {
        // 25 m ahead at t_s, closing at 10 m/s
        fo_offset: 45.0,
        fo_speed: 15.0,
        ft_offset: 3.0,
        bt_offset: -3.0,
        ft_speed: 25.0,
        bt_speed: 25.0,
        ..SyntheticCase::default()
    };
    let sc = scenario(&case.lane_change(1));
    let path = path(&sc, &config(ReferenceKind::Greedy)).unwrap();
    let v_min = path
        .knots()
        .iter()
        .map(|k| k.v)
        .fold(f64::INFINITY, f64::min);
    assert!(v_min < sc.ego.vs - 1.0, "no braking: min speed {v_min}");
    for k in path.knots() {
        assert!(k.v.is_finite() && k.x.is_finite() && k.y.is_finite());
    }
}

#[test]
fn bad_scenarios_are_typed_errors() {
    let sc = scenario(&SyntheticCase::default().lane_change(1));
    for kind in KINDS {
        let cfg = config(kind);
        let mut s = sc.clone();
        s.ego.s = f64::NAN;
        assert!(matches!(path(&s, &cfg), Err(MpcError::Input(_))));
        let mut s = sc.clone();
        s.destination.0 = s.ego.s - 1.0;
        assert!(matches!(path(&s, &cfg), Err(MpcError::Reference(_))));
        let mut s = sc.clone();
        s.desired_speed = 0.0;
        assert!(path(&s, &cfg).is_err());
        let mut s = sc.clone();
        s.dt = -0.2;
        assert!(path(&s, &cfg).is_err());
        let mut s = sc.clone();
        s.road_edges = (5.0, 1.0);
        assert!(path(&s, &cfg).is_err());
        let mut s = sc.clone();
        s.surrounding.push(SvTrajectory {
            role: "x".into(),
            states: vec![],
        });
        assert!(path(&s, &cfg).is_err());
        let mut s = sc.clone();
        s.surrounding[0].states[3].width = -1.0;
        assert!(matches!(path(&s, &cfg), Err(MpcError::Input(_))));
    }
    let mut bad = config(ReferenceKind::Greedy);
    bad.greedy.candidates = 0;
    assert!(matches!(path(&sc, &bad), Err(MpcError::Config(_))));
    let mut bad = config(ReferenceKind::Lattice);
    bad.lattice.k_p = -1.0;
    assert!(matches!(path(&sc, &bad), Err(MpcError::Config(_))));
}

proptest::proptest! {
    /// The lattice's trigonometry-free bounding box of a box heading along its velocity is
    /// the one of the heading `atan2(vd, vs)`.
    #[test]
    fn bounding_box_along_the_velocity_is_the_one_of_its_heading(
        vs in -40.0f64..40.0,
        vd in -5.0f64..5.0,
        length in 3.0f64..20.0,
        width in 1.5f64..3.0,
    ) {
        let a = bounding_half_extents_along(length, width, vs, vd);
        let b = bounding_half_extents(length, width, vd.atan2(vs));
        proptest::prop_assert!((a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12, "{a:?} {b:?}");
    }
}

#[test]
fn a_box_at_rest_heads_along_the_road() {
    assert_eq!(
        bounding_half_extents_along(4.5, 1.8, 0.0, 0.0),
        bounding_half_extents(4.5, 1.8, 0.0)
    );
}
