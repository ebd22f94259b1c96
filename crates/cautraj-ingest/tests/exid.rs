//! exiD reader: round trip through the simulator's exiD writer (rotated scene, y up, ids
//! from 0, −1 sentinels, `;` lists, lanelets that change along the road), typed errors,
//! and no panics on mutated bytes.

mod common;

use std::path::Path;

use cautraj_core::TrajectorySource;
use cautraj_ingest::{ExidFiles, ExidSource, IngestError, extract_recording, read_exid};
use cautraj_sim::{ExidLayout, SimConfig, simulate_recording, to_recording, write_exid};
use proptest::prelude::*;

#[test]
fn round_trip_recovers_the_simulator_log() {
    let cfg = SimConfig {
        duration_s: 240.0,
        section_length: 800.0,
        ..SimConfig::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let layout = ExidLayout {
        rotation_deg: -35.0,
        offset_m: (120.0, -40.0),
    };
    let mut sims = Vec::new();
    for id in 1..=2u32 {
        let sim = simulate_recording(&cfg, 40 + id as u64, id).unwrap();
        write_exid(dir.path(), id, &sim, &layout).unwrap();
        sims.push(sim);
    }
    let recs = ExidSource {
        dir: dir.path().to_path_buf(),
    }
    .recordings()
    .unwrap();
    let mut total = common::Score::default();
    let mut reference = common::Score::default();
    for (rec, sim) in recs.iter().zip(&sims) {
        assert_eq!(rec.source, "exid");
        assert_eq!(rec.carriageways.len(), 2);
        for cw in &rec.carriageways {
            assert_eq!(cw.lanes.len(), cfg.lanes, "{cw:?}");
        }
        let ex = extract_recording(rec, &Default::default());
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
        total.add(common::score(&ex, &sim.lane_changes, &|v| v, true));
        let hx = extract_recording(&to_recording(sim), &Default::default());
        reference.add(common::score(&hx, &sim.lane_changes, &|v| v, false));
    }
    eprintln!(
        "exid: {total:?} precision {:.3} recall {:.3}",
        total.precision(),
        total.recall()
    );
    eprintln!("highd (same runs): {reference:?}");
    assert!(total.extracted >= 20, "{total:?}");
    assert!(total.precision() >= 0.95, "{total:?}");
    assert!(
        total.recall() >= 0.95 * reference.recall(),
        "{total:?} vs {reference:?}"
    );
}

fn small(dir: &Path) -> ExidFiles {
    let cfg = SimConfig {
        duration_s: 6.0,
        warmup_s: 20.0,
        ..SimConfig::default()
    };
    let sim = simulate_recording(&cfg, 3, 1).unwrap();
    write_exid(dir, 1, &sim, &ExidLayout::default()).unwrap();
    let f = ExidFiles::in_dir(dir, 1);
    let text = std::fs::read_to_string(&f.tracks).unwrap();
    let head: Vec<&str> = text.lines().take(301).collect();
    std::fs::write(&f.tracks, head.join("\n") + "\n").unwrap();
    f
}

#[test]
fn bad_cells_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let f = small(dir.path());
    read_exid(&f).unwrap();
    let text = std::fs::read_to_string(&f.tracks).unwrap();
    let edit = |line: usize, col: usize, v: &str| {
        let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
        let mut c: Vec<&str> = lines[line].split(',').collect();
        c[col] = v;
        lines[line] = c.join(",");
        std::fs::write(&f.tracks, lines.join("\n") + "\n").unwrap();
    };
    // column 32 = leftAlongsideId (a list)
    edit(8, 32, "3;x");
    match read_exid(&f).unwrap_err() {
        IngestError::Cell { row, column, .. } => {
            assert_eq!((row, column.as_str()), (8, "leftAlongsideId"))
        }
        e => panic!("{e}"),
    }
    // a list with two ids and a −1 sentinel are fine
    edit(8, 32, "3;4");
    read_exid(&f).unwrap();
    edit(9, 28, "-7");
    match read_exid(&f).unwrap_err() {
        IngestError::Cell { row, column, .. } => assert_eq!((row, column.as_str()), (9, "leadId")),
        e => panic!("{e}"),
    }
    edit(10, 4, "");
    match read_exid(&f).unwrap_err() {
        IngestError::Cell { row, column, .. } => {
            assert_eq!((row, column.as_str()), (10, "xCenter"))
        }
        e => panic!("{e}"),
    }
    let empty = tempfile::tempdir().unwrap();
    assert!(
        ExidSource {
            dir: empty.path().to_path_buf()
        }
        .recordings()
        .is_err()
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]
    /// The reader never panics on mutated bytes of any of the three files.
    #[test]
    fn reader_never_panics_on_mutated_bytes(
        which in 0usize..3,
        edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
        cut in proptest::option::of(any::<prop::sample::Index>()),
    ) {
        let dir = tempfile::tempdir().unwrap();
        let f = small(dir.path());
        let p = [&f.recording_meta, &f.tracks_meta, &f.tracks][which];
        let mut bytes = std::fs::read(p).unwrap();
        for (i, v) in edits {
            let k = i.index(bytes.len());
            bytes[k] = v;
        }
        if let Some(c) = cut {
            let k = c.index(bytes.len());
            bytes.truncate(k);
        }
        std::fs::write(p, &bytes).unwrap();
        match read_exid(&f) {
            Ok(rec) => {
                let ex = extract_recording(&rec, &Default::default());
                prop_assert!(ex.candidates >= ex.lane_changes.len());
            }
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }
}
