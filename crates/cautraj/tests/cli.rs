//! End-to-end tests of the `cautraj` binary on the bundled fixtures.

use std::path::PathBuf;

mod common;
use common::{bin, failed, fixtures, succeeded};

#[test]
fn extract_writes_tables_with_y() {
    let out = tempfile::tempdir().unwrap();
    let o = bin()
        .args(["extract", "--quiet", "--highd"])
        .arg(fixtures().join("highd"))
        .arg("--out")
        .arg(out.path())
        .output()
        .unwrap();
    let stdout = succeeded(&o);
    assert!(stdout.contains("valid              2"), "{stdout}");
    assert!(stdout.contains("alongside_vehicle"), "{stdout}");
    let t = cautraj_ingest::read_table(&out.path().join("lane_changes.parquet")).unwrap();
    let y = t.column("y").unwrap();
    assert_eq!(y.len(), 2);
    assert!(y.iter().all(|v| (0.0..=1.0).contains(v)));
    for f in [
        "lane_changes.csv",
        "trajectories.parquet",
        "cases.parquet",
        "rejections.json",
    ] {
        assert!(out.path().join(f).exists(), "{f}");
    }
}

#[test]
fn extract_fails_cleanly_on_bad_input() {
    let data = tempfile::tempdir().unwrap();
    for f in ["01_recordingMeta.csv", "01_tracksMeta.csv", "01_tracks.csv"] {
        std::fs::copy(fixtures().join("highd").join(f), data.path().join(f)).unwrap();
    }
    let p = data.path().join("01_tracks.csv");
    let text = std::fs::read_to_string(&p)
        .unwrap()
        .replacen("30.00,", "fast,", 1);
    std::fs::write(&p, text).unwrap();
    let out = tempfile::tempdir().unwrap();
    let o = bin()
        .args(["extract", "--quiet", "--highd"])
        .arg(data.path())
        .arg("--out")
        .arg(out.path().join("res"))
        .output()
        .unwrap();
    let err = failed(&o);
    assert!(
        err.contains("01_tracks.csv") && err.contains("row 1") && err.contains("xVelocity"),
        "{err}"
    );
    assert!(!out.path().join("res").exists(), "no partial output");
}

#[test]
fn plan_reproduces_the_benchmark_reference() {
    let out = tempfile::tempdir().unwrap();
    let plan = out.path().join("plan.csv");
    let o = bin()
        .args(["plan", "--scenario"])
        .arg(fixtures().join("mpc-benchmark/scenario_lane_change.json"))
        .arg("--out")
        .arg(&plan)
        .arg("--stats")
        .arg(out.path().join("stats.json"))
        .output()
        .unwrap();
    succeeded(&o);
    let read = |p: PathBuf| -> Vec<Vec<f64>> {
        std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| l.split(',').take(5).map(|v| v.parse().unwrap()).collect())
            .collect()
    };
    let ours = read(plan);
    let reference = read(fixtures().join("mpc-benchmark/reference_solution.csv"));
    assert_eq!(ours.len(), reference.len());
    for (a, b) in ours.iter().zip(&reference) {
        for k in 1..5 {
            assert!((a[k] - b[k]).abs() < 1e-3, "t = {}: {a:?} vs {b:?}", a[0]);
        }
    }
}

#[test]
fn risk_scores_pairs() {
    let out = tempfile::tempdir().unwrap();
    let p = out.path().join("is.csv");
    let o = bin()
        .args(["risk", "--in"])
        .arg(fixtures().join("risk/pairs.csv"))
        .arg("--out")
        .arg(&p)
        .output()
        .unwrap();
    succeeded(&o);
    let text = std::fs::read_to_string(&p).unwrap();
    let header = text.lines().next().unwrap();
    assert!(header.ends_with("rol,re_i,re_j,is"), "{header}");
}

/// `cautraj config X` prints X's defaults; fed back with `--config` they change nothing.
#[test]
fn printed_defaults_feed_back_unchanged() {
    let out = tempfile::tempdir().unwrap();
    let cfg = out.path().join("risk.json");
    succeeded(
        &bin()
            .args(["config", "risk", "--out"])
            .arg(&cfg)
            .output()
            .unwrap(),
    );
    let stdout = succeeded(&bin().args(["config", "risk"]).output().unwrap());
    assert_eq!(std::fs::read_to_string(&cfg).unwrap(), stdout);
    let score = |extra: &[&std::ffi::OsStr], name: &str| {
        let p = out.path().join(name);
        succeeded(
            &bin()
                .args(["risk", "--in"])
                .arg(fixtures().join("risk/pairs.csv"))
                .arg("--out")
                .arg(&p)
                .args(extra)
                .output()
                .unwrap(),
        );
        std::fs::read(&p).unwrap()
    };
    assert_eq!(
        score(&[], "default.csv"),
        score(&["--config".as_ref(), cfg.as_os_str()], "from_file.csv")
    );
    let effects: serde_json::Value = serde_json::from_str(&succeeded(
        &bin().args(["config", "effects"]).output().unwrap(),
    ))
    .unwrap();
    assert_eq!(effects["dml"]["folds"], 5);
    assert_eq!(effects["adjustment"], "confounders");
    let err = failed(&bin().args(["config", "nonsense"]).output().unwrap());
    assert!(
        err.contains("possible values") && err.contains("effects"),
        "{err}"
    );
}

#[test]
fn simulate_then_extract() {
    let dir = tempfile::tempdir().unwrap();
    let o = bin()
        .args([
            "simulate",
            "--quiet",
            "--minutes",
            "3",
            "--seed",
            "5",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    succeeded(&o);
    assert!(dir.path().join("01_simulation.json").exists());
    assert!(dir.path().join("01_tracks.csv").exists());
    let out = dir.path().join("ex");
    let o = bin()
        .args(["extract", "--quiet", "--highd"])
        .arg(dir.path())
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    succeeded(&o);
    assert!(out.join("lane_changes.parquet").exists());
}

/// `plan --cases` plans every lane change that `extract` wrote, reading them back from
/// cases.parquet + trajectories.parquet, and refuses bad requests with a clear message.
#[test]
fn plan_every_extracted_case() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("sim.json");
    std::fs::write(&cfg, r#"{"section_length": 800.0}"#).unwrap();
    let data = dir.path().join("data");
    let o = bin()
        .args([
            "simulate",
            "--quiet",
            "--minutes",
            "6",
            "--seed",
            "2",
            "--config",
        ])
        .arg(&cfg)
        .arg("--out")
        .arg(&data)
        .output()
        .unwrap();
    succeeded(&o);
    let ex = dir.path().join("ex");
    let o = bin()
        .args(["extract", "--quiet", "--highd"])
        .arg(&data)
        .arg("--out")
        .arg(&ex)
        .output()
        .unwrap();
    succeeded(&o);
    let n = cautraj_ingest::read_table(&ex.join("lane_changes.parquet"))
        .unwrap()
        .nrows();
    assert!(n >= 5, "{n} cases");

    let plan = dir.path().join("plan");
    let o = bin()
        .args(["plan", "--quiet", "--cases"])
        .arg(&ex)
        .arg("--out")
        .arg(&plan)
        .output()
        .unwrap();
    succeeded(&o);
    let eval: serde_json::Value =
        serde_json::from_slice(&std::fs::read(plan.join("evaluation.json")).unwrap()).unwrap();
    assert_eq!(eval["n_cases"], n);
    assert_eq!(eval["failures"]["invalid_case"], 0);
    assert_eq!(eval["causal_run"], false);
    let csv = std::fs::read_to_string(plan.join("cases.csv")).unwrap();
    assert_eq!(csv.lines().count(), n + 1);
    assert!(plan.join("deviation_boxplots.svg").exists());

    // one case only
    let one = dir.path().join("one");
    let o = bin()
        .args(["plan", "--quiet", "--case", "1", "--cases"])
        .arg(&ex)
        .arg("--out")
        .arg(&one)
        .output()
        .unwrap();
    succeeded(&o);
    let eval: serde_json::Value =
        serde_json::from_slice(&std::fs::read(one.join("evaluation.json")).unwrap()).unwrap();
    assert_eq!(eval["n_cases"], 1);

    // errors: a case out of range, the causal planner without a prior
    for (extra, msg) in [
        (vec!["--case", "100000"], "--case 100000"),
        (vec!["--planner", "causal"], "needs --prior"),
    ] {
        let o = bin()
            .args(["plan", "--quiet", "--cases"])
            .arg(&ex)
            .args(&extra)
            .arg("--out")
            .arg(dir.path().join("bad"))
            .output()
            .unwrap();
        let err = failed(&o);
        assert!(err.contains(msg), "{err}");
    }
    assert!(!dir.path().join("bad").exists(), "no output on error");
}

/// `reproduce --data` takes every dataset spec; on the tiny CitySim fixture it gets as far
/// as the extraction and stops with a clear message, and a bad spec lists the forms.
#[test]
fn reproduce_reads_other_datasets_and_rejects_bad_specs() {
    let out = tempfile::tempdir().unwrap();
    let spec = format!("citysim:{}", fixtures().join("citysim").display());
    let o = bin()
        .args(["reproduce", "--quiet", "--quick", "--data", &spec, "--out"])
        .arg(out.path())
        .output()
        .unwrap();
    let err = failed(&o);
    assert!(err.contains("only 2 valid lane changes"), "{err}");
    let o = bin()
        .args(["reproduce", "--quiet", "--data", "kitti:/x", "--out"])
        .arg(out.path())
        .output()
        .unwrap();
    let err = failed(&o);
    assert!(
        err.contains("citysim:DIR") && err.contains("kitti"),
        "{err}"
    );
}

/// `simulate --format citysim|exid` writes files that `extract` reads with the matching
/// reader, finding the same lane changes as in the highD format.
#[test]
fn simulate_in_other_formats_then_extract() {
    let dir = tempfile::tempdir().unwrap();
    let mut valid = Vec::new();
    for (format, flag) in [
        ("highd", "--highd"),
        ("citysim", "--citysim"),
        ("exid", "--exid"),
    ] {
        let data = dir.path().join(format);
        let o = bin()
            .args([
                "simulate",
                "--quiet",
                "--minutes",
                "4",
                "--seed",
                "3",
                "--format",
                format,
            ])
            .arg("--out")
            .arg(&data)
            .output()
            .unwrap();
        succeeded(&o);
        let out = dir.path().join(format!("ex-{format}"));
        let o = bin()
            .args(["extract", "--quiet", flag])
            .arg(&data)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{format}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let t = cautraj_ingest::read_table(&out.join("lane_changes.parquet")).unwrap();
        let mut ids: Vec<u32> = t.ids.iter().map(|i| i.lcv).collect();
        ids.sort();
        valid.push(ids);
    }
    assert!(!valid[0].is_empty());
    assert_eq!(valid[1], valid[0], "citysim finds the highD cases");
    assert_eq!(valid[2], valid[0], "exid finds the highD cases");
}
