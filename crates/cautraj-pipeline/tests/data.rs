//! The simulated data of a reproduction against its own files: the true effects measured on
//! the in-memory runs equal those measured again from the written recordings, progress is
//! reported through the observer, and bad folders are clear errors.

use std::sync::Mutex;

use cautraj_pipeline::data::{TRUTH_DELTAS, lane_width_of, sim_config};
use cautraj_pipeline::{
    Observer, PipelineError, Silent, case_key, risk_for_simulation, simulate_data, truth_table,
};
use cautraj_risk::RiskConfig;
use cautraj_sim::Treatment;

/// Counts what the pipeline reports.
#[derive(Default)]
struct Counter {
    started: Mutex<Vec<(String, Option<u64>)>>,
    advanced: Mutex<u64>,
    finished: Mutex<usize>,
}

impl Observer for Counter {
    fn start(&self, stage: &str, total: Option<u64>) {
        self.started
            .lock()
            .unwrap()
            .push((stage.to_string(), total));
    }
    fn advance(&self, n: u64) {
        *self.advanced.lock().unwrap() += n;
    }
    fn finish(&self) {
        *self.finished.lock().unwrap() += 1;
    }
}

#[test]
fn the_truth_of_the_written_files_equals_the_in_memory_truth() {
    let dir = tempfile::tempdir().unwrap();
    let risk = risk_for_simulation(&RiskConfig::default(), &sim_config()).unwrap();
    let obs = Counter::default();
    let data = simulate_data(11, 25, &risk, dir.path(), &obs).unwrap();
    let n = data.extraction.lane_changes.len();
    assert!(n >= 25, "{n}");
    assert_eq!(data.recordings % 2, 0, "two recordings per batch");
    // every lane change is reported once, in one stage
    assert_eq!(
        *obs.started.lock().unwrap(),
        [("simulating".to_string(), Some(25))]
    );
    assert_eq!(*obs.advanced.lock().unwrap(), n as u64);
    assert_eq!(*obs.finished.lock().unwrap(), 1);
    // most cases have a truth for all eight treatments
    assert!(
        data.truth.len() * 10 >= n * 8,
        "{} of {n}",
        data.truth.len()
    );
    assert!(
        data.truth
            .values()
            .all(|r| r.len() == Treatment::PAPER.len())
    );
    // the strict rule keeps a subset
    assert!(data.strict.lane_changes.len() <= n);

    let files = truth_table(dir.path(), &Treatment::PAPER, TRUTH_DELTAS, &risk, &Silent).unwrap();
    assert_eq!(files.table.nrows(), data.truth.len());
    for (j, t) in Treatment::PAPER.iter().enumerate() {
        let col = files
            .table
            .column(&format!("true_cate_{}", t.name()))
            .unwrap();
        for (id, v) in files.table.ids.iter().zip(col) {
            let mem = &data.truth[&case_key(id)][j];
            assert_eq!(mem.effect.to_bits(), v.to_bits(), "{id:?} {}", t.name());
        }
    }
    // the responses are accumulated over the same cases
    let lc = Treatment::PAPER[0].name();
    let r = files.responses.get(&lc, &lc).unwrap();
    assert_eq!(r.n, data.truth.len());
    assert!(
        (r.mean - 1.0).abs() < 1e-9,
        "a treatment responds 1:1 to itself: {r:?}"
    );
}

#[test]
fn a_folder_without_simulations_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("01_tracks.csv"), "id\n").unwrap();
    let risk = risk_for_simulation(&RiskConfig::default(), &sim_config()).unwrap();
    let e = truth_table(dir.path(), &Treatment::PAPER, TRUTH_DELTAS, &risk, &Silent).unwrap_err();
    assert!(matches!(e, PipelineError::NoSimulations(_)), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.contains(&dir.path().display().to_string()) && msg.contains("XX_simulation.json"),
        "{msg}"
    );
    let missing = dir.path().join("nope");
    let e = truth_table(&missing, &Treatment::PAPER, TRUTH_DELTAS, &risk, &Silent).unwrap_err();
    assert!(e.to_string().contains("nope"), "{e}");
}

#[test]
fn the_simulated_road_sets_the_risk_models_lane_width() {
    let w = lane_width_of(&sim_config());
    assert!((3.0..4.5).contains(&w), "{w}");
    let a = risk_for_simulation(&RiskConfig::default(), &sim_config()).unwrap();
    let b = cautraj_risk::InteractionStrength::new(
        RiskConfig::default()
            .build_kind(cautraj_risk::FieldKind::Gaussian)
            .unwrap(),
    )
    .with_lane_width(w)
    .unwrap();
    assert_eq!(a, b);
}
