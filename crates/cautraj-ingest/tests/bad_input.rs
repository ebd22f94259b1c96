//! Bad input: every defect yields a typed error naming file, row and column; never a panic.

use std::path::{Path, PathBuf};

use cautraj_ingest::{HighdFiles, IngestError, read_recording};
use proptest::prelude::*;

fn fixture_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/highd")
}

/// Copies the fixture into a temp dir, applying `edit` to the named file's lines.
fn with_edit(file: &str, edit: impl FnOnce(&mut Vec<String>)) -> (tempfile::TempDir, HighdFiles) {
    let dir = tempfile::tempdir().unwrap();
    let mut edit = Some(edit);
    for f in ["01_recordingMeta.csv", "01_tracksMeta.csv", "01_tracks.csv"] {
        let text = std::fs::read_to_string(fixture_dir().join(f)).unwrap();
        let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
        if f == file
            && let Some(edit) = edit.take()
        {
            edit(&mut lines);
        }
        let mut out = lines.join("\n");
        if !out.is_empty() {
            out.push('\n');
        }
        std::fs::write(dir.path().join(f), out).unwrap();
    }
    let files = HighdFiles::in_dir(dir.path(), 1);
    (dir, files)
}

fn set_field(line: &mut String, col: usize, value: &str) {
    let mut f: Vec<&str> = line.split(',').collect();
    f[col] = value;
    *line = f.join(",");
}

fn cell(e: IngestError) -> (String, usize, String, String) {
    match e {
        IngestError::Cell {
            file,
            row,
            column,
            message,
        } => (
            file.file_name().unwrap().to_string_lossy().into_owned(),
            row,
            column,
            message,
        ),
        other => panic!("expected a cell error, got {other}"),
    }
}

/// A recording folder with the meta files but no tracks file (highD and exiD, as published
/// and in exiD's `data/` layout): the error names the recording and the missing file.
#[test]
fn a_missing_tracks_file_is_named() {
    let fixtures = fixture_dir().join("..");
    for (kind, src, sub) in [("highd", "highd", ""), ("exid", "exid", "data")] {
        let dir = tempfile::tempdir().unwrap();
        let target = if sub.is_empty() {
            dir.path().to_path_buf()
        } else {
            dir.path().join(sub)
        };
        std::fs::create_dir_all(&target).unwrap();
        for f in ["01_recordingMeta.csv", "01_tracksMeta.csv"] {
            std::fs::copy(fixtures.join(src).join(f), target.join(f)).unwrap();
        }
        let ds =
            cautraj_ingest::Dataset::parse(&format!("{kind}:{}", dir.path().display())).unwrap();
        let e = ds.read_all().unwrap_err();
        assert!(
            matches!(&e, IngestError::MissingRecordingFiles { recording, missing, .. }
                if recording == "01" && missing == &["01_tracks.csv"]),
            "{kind}: {e}"
        );
        assert_eq!(
            e.to_string(),
            format!(
                "recording 01: 01_tracks.csv not found in {}",
                target.display()
            ),
            "{kind}"
        );
        // with the tracks file the folder reads
        std::fs::copy(
            fixtures.join(src).join("01_tracks.csv"),
            target.join("01_tracks.csv"),
        )
        .unwrap();
        assert_eq!(ds.read_all().unwrap().len(), 1, "{kind}");
    }
}

#[test]
fn missing_column_is_named() {
    let (_d, f) = with_edit("01_tracks.csv", |l| l[0] = l[0].replace("laneId", "lane"));
    let e = read_recording(&f).unwrap_err();
    assert!(
        matches!(&e, IngestError::MissingColumn { column, .. } if column == "laneId"),
        "{e}"
    );
    assert!(e.to_string().contains("01_tracks.csv"));
}

#[test]
fn wrong_type_names_row_and_column() {
    let (_d, f) = with_edit("01_tracks.csv", |l| set_field(&mut l[10], 2, "abc"));
    let (file, row, col, msg) = cell(read_recording(&f).unwrap_err());
    assert_eq!(
        (file.as_str(), row, col.as_str()),
        ("01_tracks.csv", 10, "x")
    );
    assert!(msg.contains("abc"), "{msg}");
    let (_d, f) = with_edit("01_tracks.csv", |l| set_field(&mut l[7], 1, "1.5"));
    let (_, row, col, _) = cell(read_recording(&f).unwrap_err());
    assert_eq!((row, col.as_str()), (7, "id"));
}

#[test]
fn empty_and_header_only_files() {
    let (_d, f) = with_edit("01_tracks.csv", |l| l.clear());
    let e = read_recording(&f).unwrap_err().to_string();
    assert!(e.contains("01_tracks.csv") && e.contains("empty"), "{e}");
    let (_d, f) = with_edit("01_tracksMeta.csv", |l| l.truncate(1));
    let e = read_recording(&f).unwrap_err().to_string();
    assert!(
        e.contains("01_tracksMeta.csv") && e.contains("no data rows"),
        "{e}"
    );
}

#[test]
fn nan_and_missing_values() {
    let (_d, f) = with_edit("01_tracks.csv", |l| set_field(&mut l[20], 3, "nan"));
    let (_, row, col, msg) = cell(read_recording(&f).unwrap_err());
    assert_eq!((row, col.as_str()), (20, "y"));
    assert!(msg.contains("finite"));
    let (_d, f) = with_edit("01_tracks.csv", |l| set_field(&mut l[21], 6, ""));
    let (_, row, col, msg) = cell(read_recording(&f).unwrap_err());
    assert_eq!(
        (row, col.as_str(), msg.as_str()),
        (21, "xVelocity", "missing value")
    );
}

#[test]
fn frames_must_increase_and_be_unique() {
    let (_d, f) = with_edit("01_tracks.csv", |l| l.swap(30, 31));
    let (_, row, col, msg) = cell(read_recording(&f).unwrap_err());
    assert_eq!((row, col.as_str()), (31, "frame"));
    assert!(msg.contains("not increasing"), "{msg}");
    let (_d, f) = with_edit("01_tracks.csv", |l| {
        let dup = l[40].clone();
        l.insert(41, dup);
    });
    let (_, row, col, msg) = cell(read_recording(&f).unwrap_err());
    assert_eq!((row, col.as_str()), (41, "frame"));
    assert!(msg.contains("duplicate"), "{msg}");
}

#[test]
fn zero_size_vehicles() {
    let (_d, f) = with_edit("01_tracksMeta.csv", |l| set_field(&mut l[3], 1, "0.00"));
    let (file, row, col, _) = cell(read_recording(&f).unwrap_err());
    assert_eq!(
        (file.as_str(), row, col.as_str()),
        ("01_tracksMeta.csv", 3, "width")
    );
    let (_d, f) = with_edit("01_tracks.csv", |l| set_field(&mut l[5], 5, "0"));
    let (file, row, col, _) = cell(read_recording(&f).unwrap_err());
    assert_eq!(
        (file.as_str(), row, col.as_str()),
        ("01_tracks.csv", 5, "height")
    );
}

/// Only the rows on the 5 Hz grid are parsed; the others (here rows 7 and 8: frames 7 and
/// 8 of id 1) are still checked for what the reader relies on (width and height, frame
/// order, the field count, no empty or non-numeric field), and any such defect is reported
/// exactly as when every row is parsed. A malformed number made of number characters in a
/// skipped row is the one thing that goes unnoticed: the row's values are never used.
#[test]
fn rows_off_the_5_hz_grid_are_checked_not_parsed() {
    let (_d, f) = with_edit("01_tracks.csv", |l| set_field(&mut l[7], 4, "0.00"));
    let (file, row, col, msg) = cell(read_recording(&f).unwrap_err());
    assert_eq!(
        (file.as_str(), row, col.as_str(), msg.as_str()),
        ("01_tracks.csv", 7, "width", "zero-size vehicle")
    );
    let (_d, f) = with_edit("01_tracks.csv", |l| set_field(&mut l[8], 2, "nan"));
    let (_, row, col, msg) = cell(read_recording(&f).unwrap_err());
    assert_eq!((row, col.as_str()), (8, "x"));
    assert!(msg.contains("finite"), "{msg}");
    let (_d, f) = with_edit("01_tracks.csv", |l| set_field(&mut l[8], 2, "1.2.3"));
    let spoilt = read_recording(&f).unwrap();
    let clean = read_recording(&HighdFiles::in_dir(&fixture_dir(), 1)).unwrap();
    assert_eq!(spoilt.tracks, clean.tracks);
    // on the grid, the same value is an error naming its cell
    let (_d, f) = with_edit("01_tracks.csv", |l| set_field(&mut l[10], 2, "1.2.3"));
    let (_, row, col, _) = cell(read_recording(&f).unwrap_err());
    assert_eq!((row, col.as_str()), (10, "x"));
}

/// A vehicle none of whose rows lies on the 5 Hz grid is still a track (without states),
/// and every row of the file counts as read.
#[test]
fn a_vehicle_off_the_grid_is_kept() {
    // id 1 keeps only frames 1 to 4
    let (_d, f) = with_edit("01_tracks.csv", |l| {
        let header = l[0].clone();
        l.retain(|line| {
            let mut it = line.split(',');
            let (frame, id) = (it.next().unwrap(), it.next().unwrap());
            *line == header || id != "1" || frame.parse::<i64>().unwrap() < 5
        });
    });
    let rec = read_recording(&f).unwrap();
    let clean = read_recording(&HighdFiles::in_dir(&fixture_dir(), 1)).unwrap();
    assert_eq!(rec.tracks.len(), clean.tracks.len());
    let t1 = rec.track(1).unwrap();
    assert!(t1.states.is_empty());
    assert_eq!(t1.neighbours.as_deref(), Some(&[][..]));
    assert_eq!(rec.rows_read, clean.rows_read - (298 - 4));
    assert_eq!(rec.tracks[1..], clean.tracks[1..]);
}

/// Tracks are built in parallel and the meta files read while the tracks are parsed, yet
/// the error is the first one a reading in order meets: of two bad tracks the earlier one
/// (row 100, id 1, before row 5828, id 20), and a bad tracks meta file before either.
#[test]
fn the_first_defect_is_reported() {
    let spoil = |l: &mut Vec<String>| {
        set_field(&mut l[5828], 4, "0");
        set_field(&mut l[100], 5, "0");
    };
    let (_d, f) = with_edit("01_tracks.csv", spoil);
    let (file, row, col, _) = cell(read_recording(&f).unwrap_err());
    assert_eq!(
        (file.as_str(), row, col.as_str()),
        ("01_tracks.csv", 100, "height")
    );
    let (_d, f) = with_edit("01_tracksMeta.csv", |l| set_field(&mut l[3], 1, "0.00"));
    let text = std::fs::read_to_string(&f.tracks).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    spoil(&mut lines);
    std::fs::write(&f.tracks, lines.join("\n") + "\n").unwrap();
    let (file, row, col, _) = cell(read_recording(&f).unwrap_err());
    assert_eq!(
        (file.as_str(), row, col.as_str()),
        ("01_tracksMeta.csv", 3, "width")
    );
}

#[test]
fn track_ids_must_be_in_tracks_meta() {
    // drop id 2 from tracksMeta (its data row is line 3)
    let (_d, f) = with_edit("01_tracksMeta.csv", |l| {
        l.remove(2);
    });
    let (file, row, col, msg) = cell(read_recording(&f).unwrap_err());
    assert_eq!((file.as_str(), col.as_str()), ("01_tracks.csv", "id"));
    assert!(msg.contains("track id 2"), "{msg}");
    assert!(row > 1);
}

#[test]
fn ragged_rows_and_bad_markings() {
    let (_d, f) = with_edit("01_tracks.csv", |l| {
        let short = l[12].rsplit_once(',').unwrap().0.to_string();
        l[12] = short;
    });
    // a short row: the absent last field is reported as a missing value of that column
    let (_, row, col, msg) = cell(read_recording(&f).unwrap_err());
    assert_eq!(
        (row, col.as_str(), msg.as_str()),
        (12, "laneId", "missing value")
    );
    let (_d, f) = with_edit("01_recordingMeta.csv", |l| {
        set_field(&mut l[1], 13, "8.51;x;16.43")
    });
    let (file, row, col, _) = cell(read_recording(&f).unwrap_err());
    assert_eq!(
        (file.as_str(), row, col.as_str()),
        ("01_recordingMeta.csv", 1, "upperLaneMarkings")
    );
    let (_d, f) = with_edit("01_tracksMeta.csv", |l| set_field(&mut l[4], 7, "3"));
    let (_, row, col, _) = cell(read_recording(&f).unwrap_err());
    assert_eq!((row, col.as_str()), (4, "drivingDirection"));
}

#[test]
fn real_format_details() {
    // the fixture's duration is in scientific notation and its speed limit is −1.00
    let m = cautraj_ingest::highd::read_recording_meta(&fixture_dir().join("01_recordingMeta.csv"))
        .unwrap();
    assert_eq!(m.duration, 45.0);
    assert_eq!(m.speed_limit, None);
    assert_eq!(m.upper_markings, vec![8.51, 12.59, 16.43]);
    let rec = read_recording(&HighdFiles::in_dir(&fixture_dir(), 1)).unwrap();
    // 25 Hz → 5 Hz: every 5th frame, times on the 0.2 s grid
    let tr = rec.track(1).unwrap();
    assert!(
        tr.states
            .windows(2)
            .all(|w| ((w[1].t - w[0].t) - 0.2).abs() < 1e-9)
    );
    // 0 = no neighbour, kept as 0
    assert_eq!(tr.neighbours.as_ref().unwrap()[0].following, 0);
}

/// A small copy of the fixture (first 300 track rows) to mutate.
fn small_fixture(dir: &Path) {
    for f in ["01_recordingMeta.csv", "01_tracksMeta.csv"] {
        std::fs::copy(fixture_dir().join(f), dir.join(f)).unwrap();
    }
    let text = std::fs::read_to_string(fixture_dir().join("01_tracks.csv")).unwrap();
    let head: Vec<&str> = text.lines().take(301).collect();
    std::fs::write(dir.join("01_tracks.csv"), head.join("\n") + "\n").unwrap();
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]
    /// The reader never panics on mutated bytes: it returns a recording or an error.
    #[test]
    fn reader_never_panics_on_mutated_bytes(
        which in 0usize..3,
        edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
        cut in proptest::option::of(any::<prop::sample::Index>()),
    ) {
        let dir = tempfile::tempdir().unwrap();
        small_fixture(dir.path());
        let name = ["01_recordingMeta.csv", "01_tracksMeta.csv", "01_tracks.csv"][which];
        let p = dir.path().join(name);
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
        let files = HighdFiles::in_dir(dir.path(), 1);
        match read_recording(&files) {
            Ok(rec) => {
                let ex = cautraj_ingest::extract_recording(&rec, &Default::default());
                let t = cautraj_ingest::feature_table(&ex.lane_changes, cautraj_ingest::Aggregate::Mean, None);
                prop_assert_eq!(t.nrows(), ex.lane_changes.len());
            }
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }
}
