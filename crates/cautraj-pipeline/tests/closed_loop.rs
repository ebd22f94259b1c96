//! The closed-loop comparison as a library call: the human replay and the planners on the
//! same cases, the causal planner left out (with its reason) when there is no prior.

use cautraj_core::{FeatureTable, LaneChange};
use cautraj_pipeline::Silent;
use cautraj_pipeline::closed_loop::{ClosedLoopSettings, PlannerKind, compare_planners};
use cautraj_risk::InteractionStrength;
use cautraj_risk::fixtures::SyntheticCase;

fn cases() -> Vec<LaneChange> {
    (0..3)
        .map(|k| {
            SyntheticCase {
                bt_offset: -14.0 - 8.0 * k as f64,
                ..SyntheticCase::default()
            }
            .lane_change(10 + 4 * k)
        })
        .collect()
}

#[test]
fn the_replay_and_the_available_planners_run_side_by_side() {
    let cases = cases();
    let c = compare_planners(
        &cases,
        None,
        &FeatureTable::new(),
        None,
        &cautraj_core::SharedRisk::new(InteractionStrength::default()),
        &ClosedLoopSettings::default(),
        &Silent,
    );
    let names: Vec<&str> = c.runs.iter().map(|p| p.planner.as_str()).collect();
    assert_eq!(names, ["human", "baseline", "quintic"]);
    assert_eq!(c.skipped.len(), 1);
    assert_eq!(c.skipped[0].0, PlannerKind::Causal);
    assert!(
        c.skipped[0].1.contains("needs a prior"),
        "{}",
        c.skipped[0].1
    );
    // the replay is the human: nobody hands over, nothing deviates
    let human = &c.runs[0];
    assert_eq!(
        (
            human.summary.cases,
            human.summary.failed,
            human.summary.handovers
        ),
        (3, 0, 0)
    );
    assert_eq!(human.deviations.pos_dev_max_mean, 0.0);
    for p in &c.runs[1..] {
        assert_eq!(p.summary.failed, 0, "{}: {:?}", p.planner, p.cases);
        assert_eq!(p.cases.len(), 3);
        assert!(
            p.cases
                .iter()
                .all(|r| r.error.is_none() && r.deviations.is_some())
        );
        // planned, not replayed: close to the human but not on it
        let d = p.deviations.pos_dev_mean_mean;
        assert!(d > 0.0 && d < 1.0, "{}: {d}", p.planner);
        assert!(p.runs.iter().all(Option::is_some));
    }
}

#[test]
fn planner_names_parse_and_bad_ones_are_refused() {
    for k in PlannerKind::ALL {
        assert_eq!(k.name().parse::<PlannerKind>().unwrap(), k);
    }
    let e = "mpc".parse::<PlannerKind>().unwrap_err().to_string();
    assert!(e.contains("mpc") && e.contains("baseline"), "{e}");
}
