//! CitySim reader: round trip through the simulator's CitySim writer (scene rotated in the
//! image, so the road axis is not the image x axis), typed errors, and no panics on
//! mutated bytes.

mod common;

use std::path::Path;

use cautraj_core::TrajectorySource;
use cautraj_ingest::{
    CitysimOptions, CitysimSource, ExtractConfig, IngestError, extract_recording, read_citysim,
};
use cautraj_sim::{CitysimLayout, SimConfig, simulate_recording, to_recording, write_citysim_with};
use proptest::prelude::*;

fn sim_config() -> SimConfig {
    SimConfig {
        duration_s: 240.0,
        section_length: 800.0,
        ..SimConfig::default()
    }
}

#[test]
fn round_trip_recovers_the_simulator_log() {
    let cfg = sim_config();
    let dir = tempfile::tempdir().unwrap();
    let layout = CitysimLayout {
        rotation_deg: 25.0,
        offset_m: (40.0, 15.0),
    };
    let mut total = common::Score::default();
    let mut reference = common::Score::default();
    let mut sims = Vec::new();
    for id in 1..=2u32 {
        let sim = simulate_recording(&cfg, 40 + id as u64, id).unwrap();
        write_citysim_with(dir.path(), &format!("SimFreeway-{id:02}"), &sim, &layout).unwrap();
        sims.push(sim);
    }
    let recs = CitysimSource::new(dir.path()).recordings().unwrap();
    assert_eq!(recs.len(), 2);
    for (rec, sim) in recs.iter().zip(&sims) {
        assert_eq!(rec.source, "citysim");
        assert_eq!(rec.carriageways.len(), 2);
        // lanes recovered within a few centimetres of the simulator's markings (width)
        for cw in &rec.carriageways {
            for l in &cw.lanes {
                assert!((l.width() - 3.9).abs() < 0.15, "{l:?}");
            }
        }
        let ex = extract_recording(rec, &ExtractConfig::default());
        eprintln!(
            "rec {}: candidates {}, valid {}, rejections {:?}",
            rec.id,
            ex.candidates,
            ex.lane_changes.len(),
            ex.rejection_counts()
                .into_iter()
                .filter(|x| x.1 > 0)
                .collect::<Vec<_>>()
        );
        let sc = common::score(&ex, &sim.lane_changes, &|v| v, true);
        total.add(sc);
        // the highD pipeline on the same run, for comparison
        let hx = extract_recording(&to_recording(sim), &ExtractConfig::default());
        reference.add(common::score(&hx, &sim.lane_changes, &|v| v, false));
    }
    eprintln!(
        "citysim: {total:?} precision {:.3} recall {:.3}",
        total.precision(),
        total.recall()
    );
    eprintln!(
        "highd (same runs): {reference:?} precision {:.3} recall {:.3}",
        reference.precision(),
        reference.recall()
    );
    assert!(total.extracted >= 20, "too few cases: {total:?}");
    assert!(total.precision() >= 0.95, "{total:?}");
    assert!(
        total.recall() >= 0.95 * reference.recall(),
        "{total:?} vs {reference:?}"
    );
}

fn small_file(dir: &Path) -> std::path::PathBuf {
    let cfg = SimConfig {
        duration_s: 6.0,
        warmup_s: 20.0,
        ..SimConfig::default()
    };
    let sim = simulate_recording(&cfg, 3, 1).unwrap();
    let p = write_citysim_with(dir, "Small-01", &sim, &CitysimLayout::default()).unwrap();
    // keep the first 400 data rows
    let text = std::fs::read_to_string(&p).unwrap();
    let head: Vec<&str> = text.lines().take(401).collect();
    std::fs::write(&p, head.join("\n") + "\n").unwrap();
    p
}

fn edit(p: &Path, f: impl FnOnce(&mut Vec<String>)) {
    let text = std::fs::read_to_string(p).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    f(&mut lines);
    std::fs::write(p, lines.join("\n") + "\n").unwrap();
}

fn set_field(line: &mut String, col: usize, value: &str) {
    let mut f: Vec<&str> = line.split(',').collect();
    f[col] = value;
    *line = f.join(",");
}

#[test]
fn bad_cells_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let p = small_file(dir.path());
    let opt = CitysimOptions::default();
    read_citysim(&p, 1, &opt).unwrap();
    // column 16 = carCenterXft
    let orig = std::fs::read_to_string(&p).unwrap();
    edit(&p, |l| set_field(&mut l[9], 16, "abc"));
    match read_citysim(&p, 1, &opt).unwrap_err() {
        IngestError::Cell { row, column, .. } => {
            assert_eq!((row, column.as_str()), (9, "carCenterXft"))
        }
        e => panic!("{e}"),
    }
    std::fs::write(&p, &orig).unwrap();
    // integers written as floats are fine, fractions are not (column 47 = laneId)
    edit(&p, |l| {
        let lane = l[4].rsplit(',').next().unwrap().to_string();
        set_field(&mut l[4], 47, &format!("{lane}.0"));
    });
    read_citysim(&p, 1, &opt).unwrap();
    edit(&p, |l| set_field(&mut l[4], 47, "2.5"));
    match read_citysim(&p, 1, &opt).unwrap_err() {
        IngestError::Cell { row, column, .. } => assert_eq!((row, column.as_str()), (4, "laneId")),
        e => panic!("{e}"),
    }
    std::fs::write(&p, &orig).unwrap();
    edit(&p, |l| l[0] = l[0].replace("laneId", "lane"));
    assert!(matches!(
        read_citysim(&p, 1, &opt).unwrap_err(),
        IngestError::MissingColumn { column, .. } if column == "laneId"
    ));
    std::fs::write(&p, &orig).unwrap();
    edit(&p, |l| {
        let dup = l[5].clone();
        l.insert(6, dup);
    });
    let e = read_citysim(&p, 1, &opt).unwrap_err();
    assert!(
        matches!(&e, IngestError::Cell { column, .. } if column == "frameNum"),
        "{e}"
    );
    assert!(e.to_string().contains("Small-01.csv"));
    let empty = tempfile::tempdir().unwrap();
    assert!(matches!(
        CitysimSource::new(empty.path()).files().unwrap_err(),
        IngestError::NoFiles { .. }
    ));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]
    /// The reader never panics on mutated bytes: it returns a recording or an error.
    #[test]
    fn reader_never_panics_on_mutated_bytes(
        edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
        cut in proptest::option::of(any::<prop::sample::Index>()),
    ) {
        let dir = tempfile::tempdir().unwrap();
        let p = small_file(dir.path());
        let mut bytes = std::fs::read(&p).unwrap();
        for (i, b) in edits {
            let k = i.index(bytes.len());
            bytes[k] = b;
        }
        if let Some(c) = cut {
            let k = c.index(bytes.len());
            bytes.truncate(k);
        }
        std::fs::write(&p, &bytes).unwrap();
        match read_citysim(&p, 1, &CitysimOptions::default()) {
            Ok(rec) => {
                let ex = extract_recording(&rec, &Default::default());
                prop_assert!(ex.candidates >= ex.lane_changes.len());
            }
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }
}
