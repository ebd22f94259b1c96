//! The CitySim, NGSIM and exiD fixtures (`fixtures/{citysim,ngsim,exid}/`): the scripted
//! highD fixture (`fixtures/highd`, analytic minimum-jerk lane changes) converted by the
//! simulator's writers into each exact format, restricted to the vehicles of its two valid
//! cases and the first 12 s to stay small. Each reader must find those two cases with the
//! same vehicles and stage times (within one 5 Hz sample) as the highD reader.
//!
//! Regenerate with `cargo test -p cautraj-ingest --test fixtures -- --ignored regenerate`.

use std::path::PathBuf;

use cautraj_core::{Recording, Side, VehicleClass};
use cautraj_ingest::{
    CitysimOptions, ExidFiles, NgsimOptions, extract_recording, read_citysim, read_exid, read_ngsim,
};
use cautraj_sim::{
    CitysimLayout, ExidLayout, SimConfig, SimOutput, SimTrack, TrackRow, to_citysim_csv_with,
    to_exid_files, to_ngsim_csv, to_ngsim_txt,
};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures")
}

const KEEP: [u32; 8] = [1, 2, 3, 4, 11, 12, 13, 14];
const LAST_FRAME: u32 = 300;

/// The highD fixture as a simulator output (rows exactly as written).
fn highd_fixture() -> SimOutput {
    let dir = root().join("highd");
    let meta = std::fs::read_to_string(dir.join("01_tracksMeta.csv")).unwrap();
    let rows = std::fs::read_to_string(dir.join("01_tracks.csv")).unwrap();
    let mut tracks: Vec<SimTrack> = Vec::new();
    for l in meta.lines().skip(1) {
        let c: Vec<&str> = l.split(',').collect();
        let id: u32 = c[0].parse().unwrap();
        if !KEEP.contains(&id) {
            continue;
        }
        tracks.push(SimTrack {
            id,
            index: id,
            class: if c[6] == "Truck" {
                VehicleClass::Truck
            } else {
                VehicleClass::Car
            },
            driving_direction: c[7].parse().unwrap(),
            length: c[1].parse().unwrap(),
            width: c[2].parse().unwrap(),
            rows: Vec::new(),
        });
    }
    for l in rows.lines().skip(1) {
        let c: Vec<&str> = l.split(',').collect();
        let f = |k: usize| c[k].parse::<f64>().unwrap();
        let u = |k: usize| c[k].parse::<u32>().unwrap();
        let (frame, id) = (u(0), u(1));
        if frame > LAST_FRAME || !KEEP.contains(&id) {
            continue;
        }
        let row = TrackRow {
            frame,
            x: f(2),
            y: f(3),
            width: f(4),
            height: f(5),
            x_velocity: f(6),
            y_velocity: f(7),
            x_acceleration: f(8),
            y_acceleration: f(9),
            front_sight_distance: f(10),
            back_sight_distance: f(11),
            dhw: f(12),
            thw: f(13),
            ttc: f(14),
            preceding_x_velocity: f(15),
            preceding_id: u(16),
            following_id: u(17),
            left_preceding_id: u(18),
            left_alongside_id: u(19),
            left_following_id: u(20),
            right_preceding_id: u(21),
            right_alongside_id: u(22),
            right_following_id: u(23),
            lane_id: c[24].parse().unwrap(),
        };
        tracks
            .iter_mut()
            .find(|t| t.id == id)
            .unwrap()
            .rows
            .push(row);
    }
    let config = SimConfig {
        duration_s: LAST_FRAME as f64 / 25.0,
        ..SimConfig::default()
    };
    SimOutput {
        rec_id: 1,
        seed: 0,
        config,
        frame_rate: 25,
        num_frames: LAST_FRAME,
        first_frame: 1,
        last_frame: LAST_FRAME,
        upper_markings: vec![8.51, 12.59, 16.43],
        lower_markings: vec![21.00, 24.96, 28.80],
        tracks,
        lane_changes: Vec::new(),
    }
}

const CITYSIM_LAYOUT: CitysimLayout = CitysimLayout {
    rotation_deg: 12.0,
    offset_m: (30.0, 5.0),
};
const EXID_LAYOUT: ExidLayout = ExidLayout {
    rotation_deg: 20.0,
    offset_m: (200.0, -50.0),
};

/// (path relative to `fixtures/`, contents)
fn generated() -> Vec<(&'static str, String)> {
    let sim = highd_fixture();
    let ex = to_exid_files(1, &sim, &EXID_LAYOUT);
    vec![
        (
            "citysim/SimFreeway-01.csv",
            to_citysim_csv_with(&sim, &CITYSIM_LAYOUT),
        ),
        ("ngsim/combined.csv", to_ngsim_csv(&sim, 0)),
        ("ngsim/trajectories-0000-0012.txt", to_ngsim_txt(&sim, 2, 0)),
        ("exid/01_recordingMeta.csv", ex.recording_meta),
        ("exid/01_tracksMeta.csv", ex.tracks_meta),
        ("exid/01_tracks.csv", ex.tracks),
    ]
}

#[test]
#[ignore]
fn regenerate() {
    for (rel, text) in generated() {
        let p = root().join(rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    }
}

#[test]
fn fixtures_are_current() {
    for (rel, text) in generated() {
        let on_disk = std::fs::read_to_string(root().join(rel))
            .unwrap_or_else(|e| panic!("{rel}: {e} (run the ignored `regenerate` test)"));
        assert!(
            on_disk == text,
            "{rel} is stale: run the ignored `regenerate` test"
        );
    }
}

/// The two scripted valid cases: (lcv, fo, ft, bt, t_s, t_c, t_e) from the highD fixture.
const CASES: [(u32, u32, u32, u32, f64, f64, f64); 2] =
    [(1, 2, 3, 4, 4.4, 6.6, 7.2), (11, 12, 13, 14, 4.6, 7.2, 8.0)];

fn check(name: &str, recs: &[Recording]) {
    check_cases(name, recs, &CASES);
}

fn check_cases(name: &str, recs: &[Recording], cases: &[(u32, u32, u32, u32, f64, f64, f64)]) {
    let mut ex = cautraj_ingest::Extraction::default();
    for rec in recs {
        ex.merge(extract_recording(rec, &Default::default()));
    }
    ex.lane_changes.sort_by_key(|c| c.id.lcv);
    let got: Vec<_> = ex
        .lane_changes
        .iter()
        .map(|c| (c.id.lcv, c.side, c.fo, c.ft, c.bt, c.t_s, c.t_c, c.t_e))
        .collect();
    eprintln!("{name}: {got:?}; rejected {:?}", ex.rejected);
    assert_eq!(got.len(), cases.len(), "{name}: {got:?}");
    for ((lcv, side, fo, ft, bt, ts, tc, te), &want) in got.into_iter().zip(cases) {
        assert_eq!(
            (lcv, side, fo, ft, bt),
            (want.0, Side::Left, want.1, want.2, want.3),
            "{name}"
        );
        for (a, b) in [(ts, want.4), (tc, want.5), (te, want.6)] {
            assert!((a - b).abs() <= 0.2 + 1e-9, "{name}: {a} vs {b}");
        }
    }
}

#[test]
fn fixtures_give_the_scripted_cases() {
    let r = root();
    let rec = read_citysim(
        &r.join("citysim/SimFreeway-01.csv"),
        1,
        &CitysimOptions::default(),
    )
    .unwrap();
    check("citysim", &[rec]);
    // one recording per carriageway (location)
    let recs = read_ngsim(&r.join("ngsim/combined.csv"), 1, &NgsimOptions::default()).unwrap();
    assert_eq!(recs.len(), 2);
    check("ngsim csv", &recs);
    let recs = read_ngsim(
        &r.join("ngsim/trajectories-0000-0012.txt"),
        1,
        &NgsimOptions::default(),
    )
    .unwrap();
    // the text file holds direction 2 only: the case of vehicle 1
    check_cases("ngsim txt", &recs, &CASES[..1]);
    let rec = read_exid(&ExidFiles::in_dir(&r.join("exid"), 1)).unwrap();
    check("exid", &[rec]);
}
