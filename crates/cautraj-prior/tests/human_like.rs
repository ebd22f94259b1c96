//! The baseline MPC's plans against the simulated human lane changes, over several simulator
//! seeds (aggregate thresholds): the human-likeness targets of the planner, the comparison
//! with the minimum-jerk quintic that gets the same information, and the causes of the
//! earlier zig-zag plans (each one reverted alone makes the plans measurably worse).

use std::sync::OnceLock;

use cautraj_core::{FeatureTable, LaneChange};
use cautraj_ingest::{ExtractConfig, extract_recording};
use cautraj_mpc::{InitialInput, ReferenceKind, Weights, WindowEnd};
use cautraj_prior::{EvalConfig, Evaluation, PlannerRow, evaluate};
use cautraj_sim::{SimConfig, simulate_recording, to_recording};

/// Two 10-minute recordings of the reproduction's 800 m section for each of three seeds.
fn cases() -> &'static [LaneChange] {
    static CASES: OnceLock<Vec<LaneChange>> = OnceLock::new();
    CASES.get_or_init(simulate)
}

/// The default evaluation of [`cases`], computed once.
fn default_evaluation() -> &'static Evaluation {
    static EVAL: OnceLock<Evaluation> = OnceLock::new();
    EVAL.get_or_init(|| run(cases(), EvalConfig::default()))
}

fn simulate() -> Vec<LaneChange> {
    let cfg = SimConfig {
        duration_s: 600.0,
        section_length: 800.0,
        ..SimConfig::default()
    };
    let ex = ExtractConfig::default();
    let mut cases = Vec::new();
    for seed in [21u64, 22, 23] {
        for id in 1..=2u32 {
            let sim = simulate_recording(&cfg, seed * 1000 + id as u64, id).expect("simulation");
            cases.extend(extract_recording(&to_recording(&sim), &ex).lane_changes);
        }
    }
    cases
}

fn run(cases: &[LaneChange], cfg: EvalConfig) -> Evaluation {
    let cfg = EvalConfig {
        keep_traces: false,
        ..cfg
    };
    evaluate(cases, None, &FeatureTable::new(), &cfg).expect("evaluation")
}

fn row<'a>(e: &'a Evaluation, planner: &str) -> &'a PlannerRow {
    e.planner(planner)
        .unwrap_or_else(|| panic!("no {planner} row"))
}

#[test]
fn baseline_plans_are_human_like_and_at_least_as_close_as_the_quintic() {
    let cases = cases();
    assert!(cases.len() >= 150, "{} cases", cases.len());
    let e = default_evaluation();
    let f = e.failures;
    assert_eq!(
        (
            f.invalid_case,
            f.baseline,
            f.baseline_with_fallbacks,
            f.quintic
        ),
        (0, 0, 0, 0),
        "{f:?}"
    );
    assert!(
        e.settled_cases * 10 >= cases.len() * 9,
        "most windows end at the settling"
    );
    let (h, b, q) = (row(e, "human"), row(e, "baseline"), row(e, "quintic"));
    assert_eq!(b.n, cases.len());
    // the targets
    assert!(b.pos_dev_max_median <= 0.35, "{b:?}");
    assert!(b.lat_speed_dev_mean_mean <= 0.20, "{b:?}");
    assert!(b.lat_speed_dev_max_median <= 0.45, "{b:?}");
    assert!(
        b.yaw_rate_std_mean <= 2.0 * h.yaw_rate_std_mean,
        "{b:?} vs {h:?}"
    );
    assert!(b.max_is_mean <= 1.1 * h.max_is_mean, "{b:?} vs {h:?}");
    assert_eq!(b.collision_cases, 0);
    // at least as close to the human as the quintic with the same information
    assert!(
        b.pos_dev_max_median <= q.pos_dev_max_median,
        "{b:?} vs {q:?}"
    );
    assert!(b.pos_dev_mean_mean <= q.pos_dev_mean_mean, "{b:?} vs {q:?}");
    assert!(
        b.lat_speed_dev_max_median <= q.lat_speed_dev_max_median,
        "{b:?} vs {q:?}"
    );
    assert!(
        (b.yaw_rate_std_mean - h.yaw_rate_std_mean).abs()
            <= (q.yaw_rate_std_mean - h.yaw_rate_std_mean).abs() + 1e-3,
        "{b:?} vs {q:?}"
    );
    // the acceleration: the quintic's spread (std) is nearer the human's, the one metric
    // where it is, but sample by sample the MPC follows the human's speed changes more
    // closely
    assert!(
        b.accel_dev_mean_mean < q.accel_dev_mean_mean,
        "{b:?} vs {q:?}"
    );
    // and far closer than lane keeping, the floor
    let k = row(e, "lane_keeping");
    assert!(k.pos_dev_max_median > 5.0 * b.pos_dev_max_median);
}

#[test]
fn each_cause_of_the_old_plans_reverted_alone_makes_them_worse() {
    let cases = cases();
    let b = row(default_evaluation(), "baseline").clone();
    let with = |f: &dyn Fn(&mut EvalConfig)| {
        let mut c = EvalConfig {
            references: false,
            ..EvalConfig::default()
        };
        f(&mut c);
        row(&run(cases, c), "baseline").clone()
    };
    // the greedy search's near-chord reference: no S-curve to track
    let greedy = with(&|c| c.causal.baseline.reference.kind = ReferenceKind::Greedy);
    assert!(
        greedy.pos_dev_max_median > 2.0 * b.pos_dev_max_median,
        "{greedy:?}"
    );
    assert!(greedy.lat_speed_dev_max_median > 3.0 * b.lat_speed_dev_max_median);
    // tiny input-rate weights: the QP steers hard and zig-zags
    let paper = with(&|c| c.causal.baseline.mpc.weights = Weights::paper_like());
    assert!(
        paper.lat_speed_dev_mean_mean > 1.1 * b.lat_speed_dev_mean_mean,
        "{paper:?}"
    );
    // heading and speed references not shifted half a step for forward Euler
    let euler = with(&|c| c.causal.baseline.euler_consistent = false);
    assert!(
        euler.lon_dev_mean_mean > 1.1 * b.lon_dev_mean_mean,
        "{euler:?}"
    );
    assert!(euler.pos_dev_max_median > b.pos_dev_max_median, "{euler:?}");
    // the end of the longitudinal profile forced to zero acceleration
    let zero = with(&|c| {
        c.causal.baseline.reference.lattice.end_acceleration =
            cautraj_mpc::reference::lattice::EndAcceleration::Zero
    });
    assert!(
        zero.lon_dev_mean_mean > 1.5 * b.lon_dev_mean_mean,
        "{zero:?}"
    );
    // zero initial steering while the LCV already turns
    let steer = with(&|c| c.causal.baseline.initial_input = InitialInput::ZeroSteering);
    assert!(
        steer.lat_speed_dev_max_median > b.lat_speed_dev_max_median,
        "{steer:?}"
    );
    assert!(
        steer.lat_speed_dev_mean_mean > b.lat_speed_dev_mean_mean,
        "{steer:?}"
    );
    // planning only to t_e at lateral rest: the wrong problem, for every planner
    let stage2 = run(
        cases,
        EvalConfig {
            window: WindowEnd::StageTwo,
            ..EvalConfig::default()
        },
    );
    let (b2, q2) = (row(&stage2, "baseline"), row(&stage2, "quintic"));
    assert!(b2.pos_dev_max_median > 2.0 * b.pos_dev_max_median, "{b2:?}");
    assert!(
        q2.lat_speed_dev_max_median > 3.0 * b.lat_speed_dev_max_median,
        "{q2:?}"
    );
}
