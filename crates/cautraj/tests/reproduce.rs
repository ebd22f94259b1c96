//! The `--quick` reproduction on a small simulated dataset: every section and figure of the
//! report exists, the numbers are finite, and a fixed seed gives the pinned numbers.

use std::path::PathBuf;
use std::process::Command;

fn golden_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/reproduce/quick_summary.json")
}

#[test]
fn quick_reproduction_writes_a_complete_report() {
    let out = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_cautraj"))
        .args([
            "reproduce",
            "--quick",
            "--cases",
            "60",
            "--seed",
            "3",
            "--closed-loop",
            "--quiet",
            "--out",
        ])
        .arg(out.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.path().join("report.md")).unwrap();
    for section in [
        "## Data and lane changes",
        "## Causal graph",
        "## Average treatment effects (paper Fig. 9)",
        "### Adjustment set: the paper-like graph, its cross-vehicle variant and pre-treatment variables",
        "### The same average effects on every scale",
        "## Does causal knowledge make plans more human-like? (arms on held-out cases)",
        "### Surrounding vehicles: the paper's rule versus the strict rule",
        "## Conditional effects (paper Fig. 10)",
        "## Correlation versus causal effect (paper Fig. 16)",
        "## Example plan of the baseline MPC (paper Fig. 11)",
        "## Prior weights: regressors from stage-1 conditions to the CATE",
        "## Planners against the human trajectory",
        "## Baseline versus causal-prior MPC against the human trajectory (paper Figs. 12–15)",
        "## Closed loop: planned lane changes in reacting traffic",
        "## Run",
    ] {
        assert!(md.contains(section), "missing {section}");
    }
    // the run's times, the experiment's by part: per behaviour, the training split's
    // analysis and prior, and per information setting a gain search and the arms' plans
    let parts = md
        .split("The causal-prior experiment by part:")
        .nth(1)
        .expect("experiment timing table");
    let rows: Vec<&str> = parts
        .lines()
        .skip_while(|l| !l.starts_with("| behaviour"))
        .skip(2)
        .take_while(|l| l.starts_with("| "))
        .collect();
    for b in ["leader-only", "reactive"] {
        let n = |what: &str| {
            rows.iter()
                .filter(|r| r.starts_with(&format!("| {b}")) && r.contains(what))
                .count()
        };
        assert_eq!(n("analysis and prior"), 1, "{b}: {rows:#?}");
        assert_eq!(n("gain search"), 2, "{b}: {rows:#?}");
        assert_eq!(n("every arm"), 2, "{b}: {rows:#?}");
    }
    // the closed loop ran the replay and the three planners on the held-out cases: the
    // replay is the human exactly, nobody hands over to it, and the MPCs collide with no one
    let cl: serde_json::Value = serde_json::from_slice(
        &std::fs::read(out.path().join("closed_loop/closed_loop.json")).unwrap(),
    )
    .unwrap();
    let n = cl["n_cases"].as_u64().unwrap();
    assert!(n > 0);
    let runs = cl["runs"].as_array().unwrap();
    let names: Vec<&str> = runs
        .iter()
        .map(|r| r["planner"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        ["human", "baseline", "causal", "quintic"],
        "{:?}",
        cl["skipped"]
    );
    for r in runs {
        let s = &r["summary"];
        assert_eq!(s["cases"].as_u64(), Some(n), "{}", r["planner"]);
        assert_eq!(s["failed"].as_u64(), Some(0), "{}", r["planner"]);
    }
    assert_eq!(runs[0]["summary"]["handovers"].as_u64(), Some(0));
    assert_eq!(
        runs[0]["deviations"]["pos_dev_mean_mean"].as_f64(),
        Some(0.0)
    );
    for r in &runs[1..3] {
        assert_eq!(
            r["summary"]["collisions"].as_u64(),
            Some(0),
            "{}",
            r["planner"]
        );
        let dev = r["deviations"]["pos_dev_mean_mean"].as_f64().unwrap();
        assert!(dev > 0.0 && dev < 0.3, "{}: {dev}", r["planner"]);
    }
    assert!(out.path().join("closed_loop/time_space.svg").exists());
    // simulated data: the measured responses of the adjusted stage-2 variables, one row
    // per treatment
    let resp = md
        .split("| treatment | stage-2 variables in the paper graph's adjustment set |")
        .nth(1)
        .expect("stage-2 response table");
    let rows: Vec<&str> = resp
        .lines()
        .skip(2) // rest of the header line, separator
        .take_while(|l| l.starts_with("| `"))
        .collect();
    assert_eq!(rows.len(), 8, "{rows:#?}");
    for fig in [
        "causal_graph.svg",
        "fig09_placebo.svg",
        "fig10_cate.svg",
        "fig11_example_plan.svg",
        "fig16_correlation.svg",
    ] {
        let svg = std::fs::read_to_string(out.path().join("figures").join(fig)).unwrap();
        assert!(svg.contains("<svg") && svg.contains("</svg>"), "{fig}");
        assert!(
            md.contains(&format!("figures/{fig}")),
            "{fig} not referenced"
        );
    }
    let html = std::fs::read_to_string(out.path().join("report.html")).unwrap();
    let fig_lines: Vec<&str> = md.lines().filter(|l| l.starts_with("![")).collect();
    assert!(fig_lines.len() >= 7, "{fig_lines:#?}");
    assert_eq!(
        html.matches("<figure><svg").count(),
        fig_lines.len(),
        "figures inline in the HTML: {fig_lines:#?}"
    );
    assert!(out.path().join("prior.json").exists());
    assert!(out.path().join("planning/evaluation.json").exists());
    for f in [
        "effects/effects.json",
        "effects/cate.csv",
        "effects/graph.dot",
        "effects/true_effects.csv",
        "effects/stage2_responses.csv",
        "effects_pre_treatment/effects.json",
        "extract/lane_changes.parquet",
    ] {
        assert!(out.path().join(f).exists(), "{f}");
    }

    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.path().join("summary.json")).unwrap()).unwrap();
    assert!(summary["valid"].as_u64().unwrap() >= 60);
    // the causal-prior experiment: every arm for both behaviours and both information
    // settings, on the same test cases within a run, with finite deviations
    let arms = summary["planning_arms"].as_array().unwrap();
    for b in ["leader-only", "reactive"] {
        for info in ["av", "destination"] {
            let rows: Vec<&serde_json::Value> = arms
                .iter()
                .filter(|a| a["behaviour"] == b && a["information"] == info)
                .collect();
            let names: Vec<&str> = rows.iter().map(|a| a["arm"].as_str().unwrap()).collect();
            for want in [
                "baseline",
                "literal_mapping",
                "tuned",
                "grid_min",
                "uniform",
                "permuted",
                "oracle",
                "quintic",
            ] {
                assert!(names.contains(&want), "{b} {info}: {want} missing");
            }
            let n = rows[0]["n"].as_u64().unwrap();
            assert!(n > 0 && rows.iter().all(|a| a["n"].as_u64() == Some(n)));
            assert!(
                rows.iter()
                    .all(|a| a["pos_dev_mean_mean"].as_f64().unwrap().is_finite())
            );
            assert!(rows.iter().all(|a| a["baseline"] == "tuned"));
        }
    }
    assert!(out.path().join("planning/planning_arms.json").exists());
    // the experiment states its gain grid and whether each search's minimum is on its edge
    assert!(
        md.contains("Gain grid: α0 ∈ {0, 0.001, 0.01, 0.03, 0.1, 0.3}, β0 ∈ {0, 0.1, 0.3}."),
        "the report names the gain grid"
    );
    assert!(md.contains("| minimum on the grid's edge |"));
    // the strict SV rule on the same recordings: the default's cases less the sv_changed
    // ones, with effects for all eight treatments
    let sv = &summary["sv_rule"];
    assert_eq!(sv["default_valid"], summary["valid"]);
    assert_eq!(
        sv["strict_valid"].as_u64().unwrap() + sv["sv_changed"].as_u64().unwrap(),
        summary["valid"].as_u64().unwrap()
    );
    assert!(sv["sv_changed"].as_u64().unwrap() > 0);
    let effects = sv["effects"].as_array().unwrap();
    assert_eq!(effects.len(), 8);
    for e in effects {
        for k in [
            "default_ate",
            "strict_ate",
            "strict_lower",
            "strict_upper",
            "strict_raw",
        ] {
            assert!(e[k].as_f64().is_some_and(f64::is_finite), "{e}");
        }
    }
    assert_eq!(summary["rejections"]["sv_changed"], 0);
    // the planners are evaluated on both windows; the MPC and the quintic follow the human
    // far more closely than a vehicle that never leaves its lane
    for key in ["planners", "planners_stage2"] {
        let rows = summary[key].as_array().unwrap();
        let row = |name: &str| {
            rows.iter()
                .find(|r| r["planner"] == name)
                .unwrap_or_else(|| panic!("{key}: no {name} row"))
        };
        // the causal-prior MPC is evaluated on the default window only
        let names: &[&str] = if key == "planners" {
            &["human", "baseline", "causal", "quintic", "lane_keeping"]
        } else {
            &["human", "baseline", "quintic", "lane_keeping"]
        };
        for &name in names {
            assert!(row(name)["n"].as_u64().unwrap() > 0, "{key} {name}");
        }
        assert_eq!(row("human")["pos_dev_max_mean"].as_f64(), Some(0.0));
        let keep = row("lane_keeping")["pos_dev_mean_mean"].as_f64().unwrap();
        for name in ["baseline", "quintic"] {
            let d = row(name)["pos_dev_mean_mean"].as_f64().unwrap();
            assert!(
                d.is_finite() && d < 0.5 * keep,
                "{key} {name}: {d} vs {keep}"
            );
        }
    }
    for fig in [
        "planning_deviation_boxplots.svg",
        "planning_deviation_boxplots_pooled.svg",
        "planning_overlay_best.svg",
        "planning_overlay_median.svg",
        "planning_overlay_worst.svg",
    ] {
        let svg = std::fs::read_to_string(out.path().join("figures").join(fig)).unwrap();
        assert!(svg.contains("<svg") && svg.contains("</svg>"), "{fig}");
        assert!(
            md.contains(&format!("figures/{fig}")),
            "{fig} not referenced"
        );
    }
    let ts = summary["treatments"].as_array().unwrap();
    assert_eq!(ts.len(), 8);
    for t in ts {
        for k in [
            "gps_ate",
            "dml_ate",
            "dml_lower",
            "dml_upper",
            "true_ate",
            "cate_r",
            "coverage",
            "correlation",
        ] {
            assert!(
                t[k].as_f64().is_some_and(f64::is_finite),
                "{} {k}: {}",
                t["treatment"],
                t[k]
            );
        }
    }

    // golden numbers for seed 3 (regenerate with UPDATE_GOLDEN=1 after an intended change)
    if std::env::var_os("UPDATE_GOLDEN").is_some() {
        std::fs::create_dir_all(golden_path().parent().unwrap()).unwrap();
        std::fs::write(golden_path(), serde_json::to_vec_pretty(&summary).unwrap()).unwrap();
    }
    let gold: serde_json::Value =
        serde_json::from_slice(&std::fs::read(golden_path()).expect("golden summary exists"))
            .unwrap();
    for k in [
        "recordings",
        "candidates",
        "valid",
        "rejections",
        "alpha0",
        "beta0",
    ] {
        assert_eq!(summary[k], gold[k], "{k}");
    }
    let close = |a: &serde_json::Value, b: &serde_json::Value| match (a.as_f64(), b.as_f64()) {
        (Some(x), Some(y)) => (x - y).abs() <= 1e-6 * y.abs().max(1.0),
        _ => a == b,
    };
    assert!(close(&summary["y_mean"], &gold["y_mean"]));
    for k in ["strict_valid", "sv_changed"] {
        assert_eq!(summary["sv_rule"][k], gold["sv_rule"][k], "sv_rule {k}");
    }
    for (e, g) in effects
        .iter()
        .zip(gold["sv_rule"]["effects"].as_array().unwrap())
    {
        assert!(
            close(&e["strict_ate"], &g["strict_ate"]),
            "{e} vs golden {g}"
        );
    }
    let (p, g) = (
        summary["planning"].as_array().unwrap(),
        gold["planning"].as_array().unwrap(),
    );
    assert_eq!(p.len(), g.len());
    for (a, b) in p.iter().zip(g) {
        assert_eq!(a[0], b[0]);
        assert!(
            close(&a[1], &b[1]) && close(&a[2], &b[2]),
            "{a} vs golden {b}"
        );
    }
    for (t, g) in ts.iter().zip(gold["treatments"].as_array().unwrap()) {
        for k in [
            "gps_ate",
            "dml_ate",
            "dml_lower",
            "dml_upper",
            "true_ate",
            "cate_r",
            "coverage",
            "correlation",
            "gps_placebo_p",
            "dml_placebo_p",
            "pre_dml_ate",
            "pre_dml_lower",
            "pre_dml_upper",
            "pre_cate_r",
            "pre_coverage",
        ] {
            assert!(
                close(&t[k], &g[k]),
                "{} {k}: now {} golden {}",
                t["treatment"],
                t[k],
                g[k]
            );
        }
    }
}
