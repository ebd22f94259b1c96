//! Prints the reference path of every scenario fixture (knots every second).
use cautraj_mpc::{ReferenceConfig, WindowEnd, case_window, reference_path};
use cautraj_risk::GaussianField;
use cautraj_risk::fixtures::scenario_fixtures;

fn main() {
    let cfg = ReferenceConfig::default();
    for (name, case) in scenario_fixtures() {
        let lc = case.lane_change(1);
        let sc = case_window(&lc, WindowEnd::StageTwo)
            .expect("valid case")
            .scenario;
        let p = reference_path(&sc, &cfg, &GaussianField::default()).expect("valid scenario");
        println!(
            "{name}: {} knots, length {:.1} m, reached {}, collision-free {}, dest ({:.1}, {:.2})",
            p.knots().len(),
            p.length(),
            p.reached,
            p.collision_free,
            sc.destination.0,
            sc.destination.1
        );
        for k in p.knots().iter().step_by(5) {
            println!(
                "  t {:5.1}  x {:7.1}  y {:5.2}  phi {:6.3}  v {:5.2}",
                k.t, k.x, k.y, k.phi, k.v
            );
        }
    }
}
