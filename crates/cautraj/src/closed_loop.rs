//! `cautraj closed-loop`: every extracted lane change re-driven closed loop with the
//! baseline, causal-prior or quintic planner in charge of the LCV, against the human lane
//! change replayed through the same machinery. The runs are
//! [`cautraj_pipeline::closed_loop`]; this module reads the cases, writes
//! `closed_loop.json`, `cases.csv` and a time–space figure, and renders the reproduce
//! report's closed-loop section ([`report_section`], [`write_comparison`]).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use cautraj_core::{LaneChange, Role};
use cautraj_pipeline::closed_loop::{
    ClosedLoopSettings, Comparison, PlannerKind, PlannerRuns, Planners, replay_all, run_planner,
};
use cautraj_prior::evaluate::TrajMetrics;
use cautraj_sim::{CaseMetrics, ClosedLoopRun};
use clap::{Args, ValueEnum};
use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use crate::extract::Bars;
use crate::figures::color;
use crate::report::{Report, num};

/// The planner in charge of the LCV (the command line's names for
/// [`PlannerKind`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum PlannerArg {
    /// The baseline MPC (potential-field reference + LTV-MPC).
    Baseline,
    /// The causal-prior MPC (needs `--prior`).
    Causal,
    /// The quintic-polynomial (minimum-jerk) lane-change planner.
    Quintic,
}

impl From<PlannerArg> for PlannerKind {
    fn from(a: PlannerArg) -> Self {
        match a {
            PlannerArg::Baseline => PlannerKind::Baseline,
            PlannerArg::Causal => PlannerKind::Causal,
            PlannerArg::Quintic => PlannerKind::Quintic,
        }
    }
}

#[derive(Args, Debug)]
pub struct ClosedLoopArgs {
    /// Output folder of `cautraj extract` (cases.parquet, trajectories.parquet,
    /// lane_changes.parquet).
    #[arg(long)]
    pub cases: PathBuf,
    /// Only this case (0-based row of cases.parquet).
    #[arg(long)]
    pub case: Option<usize>,
    /// The planner in charge of the LCV.
    #[arg(long, value_enum, default_value = "baseline")]
    pub planner: PlannerArg,
    /// Trained prior of `cautraj weights` (JSON); needed by the causal planner.
    #[arg(long)]
    pub prior: Option<PathBuf>,
    /// The recordings the cases were extracted from (`highd:DIR`, `citysim:DIR`,
    /// `ngsim:FILE`, `exid:DIR`): every vehicle near the LCV then takes part, not only
    /// FO, FT and BT.
    #[arg(long)]
    pub data: Option<String>,
    /// Settings as JSON (fields of `closed_loop` = the simulator's ClosedLoopConfig and
    /// `causal` = the causal planner's CausalMpcConfig).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The case drawn in the time–space figure (default: the one with the most handovers).
    #[arg(long)]
    pub figure_case: Option<usize>,
    /// Output folder (closed_loop.json, cases.csv, time_space.svg).
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long)]
    pub quiet: bool,
}

/// `closed_loop.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClosedLoopOutput {
    pub n_cases: usize,
    /// Whether every nearby vehicle of the recordings took part (else FO, FT, BT).
    pub with_recordings: bool,
    pub settings: ClosedLoopSettings,
    /// The human lane change replayed, then the planner.
    pub human: PlannerRuns,
    pub planner: PlannerRuns,
}

pub fn run(a: &ClosedLoopArgs) -> Result<()> {
    let settings: ClosedLoopSettings =
        crate::load_json(a.config.as_deref(), "closed-loop settings")?;
    settings.closed_loop.validate().with_context(|| {
        format!(
            "{}",
            a.config
                .as_deref()
                .unwrap_or(Path::new("defaults"))
                .display()
        )
    })?;
    let kind = PlannerKind::from(a.planner);
    let prior = match (kind, &a.prior) {
        (PlannerKind::Causal, Some(p)) => Some(crate::plan::load_prior(p)?),
        (PlannerKind::Causal, None) => {
            bail!("--planner causal needs --prior FILE (made by `cautraj weights`)")
        }
        _ => None,
    };
    let mut cases = cautraj_ingest::read_cases(&a.cases)?;
    // the risk model `extract` computes `y` with by default: the Gaussian field, its
    // lateral margin from the lane width of all the folder's cases (see `plan --cases`)
    let risk = crate::extract::build_risk("gaussian", None, &cases)?;
    let table = match kind {
        PlannerKind::Causal => Some(cautraj_ingest::read_table(
            &a.cases.join("lane_changes.parquet"),
        )?),
        _ => None,
    };
    if let Some(k) = a.case {
        if k >= cases.len() {
            bail!(
                "--case {k}: {} holds {} cases (0 to {})",
                a.cases.display(),
                cases.len(),
                cases.len().saturating_sub(1)
            );
        }
        cases = vec![cases.swap_remove(k)];
    }
    if cases.is_empty() {
        bail!("{}: no valid lane changes to run", a.cases.display());
    }
    let planners = Planners::new(kind, &settings, &cases, table.as_ref(), prior.as_ref())?;
    let recordings = match &a.data {
        None => None,
        Some(spec) => {
            let ds = cautraj_ingest::Dataset::parse(spec).with_context(|| {
                format!("--data must be `highd:DIR`, `citysim:DIR`, `ngsim:FILE` or `exid:DIR` (got `{spec}`)")
            })?;
            Some(ds.read_all()?)
        }
    };
    let human = replay_all(&cases, recordings.as_deref(), &risk, &settings);
    let planner = run_planner(
        kind,
        &planners,
        &cases,
        recordings.as_deref(),
        &risk,
        &settings,
        None,
        &Bars::new(a.quiet),
    );
    let figure_case = match a.figure_case {
        Some(k) if k >= cases.len() => bail!("--figure-case {k}: only {} cases", cases.len()),
        Some(k) => k,
        None => most_handovers(&planner),
    };
    let svg = time_space_svg(
        &format!("Closed loop vs replay, case {}", cases[figure_case].id),
        &[(planner.planner.as_str(), planner.runs[figure_case].as_ref())],
    )
    .map_err(|e| anyhow::anyhow!("time–space figure: {e}"))?;
    let out = ClosedLoopOutput {
        n_cases: cases.len(),
        with_recordings: recordings.is_some(),
        settings: settings.clone(),
        human,
        planner,
    };
    let write_text = |name: &str, text: &str| {
        cautraj_ingest::output::write_atomic(&a.out.join(name), |f| {
            std::io::Write::write_all(f, text.as_bytes()).map_err(|e| e.to_string())
        })
    };
    write_text("closed_loop.json", &serde_json::to_string_pretty(&out)?)?;
    write_text("cases.csv", &cases_csv(&out.human, &out.planner))?;
    write_text("time_space.svg", &svg)?;
    let (header, rows) = summary_table(&[&out.human, &out.planner]);
    println!("| {} |", header.join(" | "));
    println!("|{}|", vec!["---"; header.len()].join("|"));
    for r in rows {
        println!("| {} |", r.join(" | "));
    }
    println!(
        "{} cases closed loop with the {} planner in {:.2} s ({} failed); wrote {} (closed_loop.json, cases.csv, time_space.svg of case {})",
        out.n_cases,
        out.planner.planner,
        out.planner.seconds,
        out.planner.summary.failed,
        a.out.display(),
        figure_case
    );
    for c in out
        .planner
        .cases
        .iter()
        .filter(|c| c.error.is_some())
        .take(10)
    {
        println!(
            "  case {} ({}): {}",
            c.index,
            c.id,
            c.error.as_deref().unwrap_or("")
        );
    }
    Ok(())
}

/// Index of the case with the most handovers (then the hardest braking, then the lowest
/// index); 0 when nobody handed over.
fn most_handovers(p: &PlannerRuns) -> usize {
    p.cases
        .iter()
        .filter_map(|c| c.metrics.map(|m| (c.index, m)))
        .filter(|(_, m)| m.handovers > 0)
        .max_by(|a, b| {
            a.1.handovers
                .cmp(&b.1.handovers)
                .then(
                    a.1.max_handover_braking
                        .total_cmp(&b.1.max_handover_braking),
                )
                .then(b.0.cmp(&a.0))
        })
        .map_or(0, |(i, _)| i)
}

type Column = (&'static str, fn(&CaseMetrics) -> String);

fn f(x: f64) -> String {
    format!("{x:.6}")
}
fn fo(x: Option<f64>) -> String {
    x.map_or(String::new(), f)
}

/// The per-case columns of `cases.csv`, in [`CaseMetrics`] order.
const COLUMNS: [Column; 29] = [
    ("collisions", |m| m.collisions.to_string()),
    ("at_fault_collisions", |m| m.at_fault_collisions.to_string()),
    ("min_ttc", |m| fo(m.min_ttc)),
    ("time_below_ttc", |m| f(m.time_below_ttc)),
    ("ttc_within_bound", |m| m.ttc_within_bound.to_string()),
    ("min_gap", |m| fo(m.min_gap)),
    ("progress", |m| f(m.progress)),
    ("human_progress", |m| f(m.human_progress)),
    ("progress_ratio", |m| f(m.progress_ratio)),
    ("min_lon_accel", |m| f(m.min_lon_accel)),
    ("max_lon_accel", |m| f(m.max_lon_accel)),
    ("max_abs_lat_accel", |m| f(m.max_abs_lat_accel)),
    ("max_abs_jerk", |m| f(m.max_abs_jerk)),
    ("max_abs_lon_jerk", |m| f(m.max_abs_lon_jerk)),
    ("max_abs_yaw_rate", |m| f(m.max_abs_yaw_rate)),
    ("max_abs_yaw_accel", |m| f(m.max_abs_yaw_accel)),
    ("comfortable", |m| m.comfortable.to_string()),
    ("lane_change_completed", |m| {
        m.lane_change_completed.to_string()
    }),
    ("completion_time", |m| fo(m.completion_time)),
    ("human_completion_time", |m| fo(m.human_completion_time)),
    ("handovers", |m| m.handovers.to_string()),
    ("sv_handovers", |m| m.sv_handovers.to_string()),
    ("max_handover_braking", |m| f(m.max_handover_braking)),
    ("hard_braking", |m| m.hard_braking.to_string()),
    ("max_is", |m| f(m.max_is)),
    ("y", |m| f(m.y)),
    ("replan_failures", |m| m.replan_failures.to_string()),
    ("plan_fallbacks", |m| m.plan_fallbacks.to_string()),
    ("replans", |m| m.replans.to_string()),
];

type DevColumn = (&'static str, fn(&TrajMetrics) -> String);

/// The human-likeness columns of `cases.csv` (the open-loop evaluation's metrics).
const DEV_COLUMNS: [DevColumn; 8] = [
    ("pos_dev_max", |m| f(m.pos_dev_max)),
    ("pos_dev_mean", |m| f(m.pos_dev_mean)),
    ("lon_dev_mean", |m| f(m.lon_dev_mean)),
    ("lat_dev_mean", |m| f(m.lat_dev_mean)),
    ("lat_speed_dev_max", |m| f(m.lat_speed_dev_max)),
    ("lat_speed_dev_mean", |m| f(m.lat_speed_dev_mean)),
    ("yaw_std", |m| f(m.yaw_std)),
    ("yaw_rate_std", |m| f(m.yaw_rate_std)),
];

/// One row per case: index, id, the planner's metrics, the human replay's, the error.
fn cases_csv(human: &PlannerRuns, planner: &PlannerRuns) -> String {
    let mut head = vec!["index".to_string(), "id".to_string()];
    for who in [planner.planner.as_str(), "human"] {
        head.extend(COLUMNS.iter().map(|(n, _)| format!("{who}_{n}")));
        head.extend(DEV_COLUMNS.iter().map(|(n, _)| format!("{who}_{n}")));
    }
    head.push("error".into());
    let mut s = head.join(",") + "\n";
    for (p, h) in planner.cases.iter().zip(&human.cases) {
        let mut row = vec![p.index.to_string(), format!("\"{}\"", p.id)];
        for c in [p, h] {
            row.extend(
                COLUMNS
                    .iter()
                    .map(|(_, get)| c.metrics.as_ref().map_or(String::new(), get)),
            );
            row.extend(
                DEV_COLUMNS
                    .iter()
                    .map(|(_, get)| c.deviations.as_ref().map_or(String::new(), get)),
            );
        }
        let err = [&p.error, &h.error]
            .iter()
            .filter_map(|e| e.as_deref())
            .collect::<Vec<_>>()
            .join("; ");
        row.push(format!("\"{}\"", err.replace('"', "'")));
        s.push_str(&(row.join(",") + "\n"));
    }
    s
}

/// Rows of the summary table (one column per run set).
fn summary_table(sets: &[&PlannerRuns]) -> (Vec<String>, Vec<Vec<String>>) {
    let mut header = vec!["closed loop".to_string()];
    header.extend(sets.iter().map(|s| s.planner.clone()));
    type Cell = fn(&PlannerRuns) -> String;
    let rows: [(&str, Cell); 19] = [
        ("cases (failed)", |s| {
            format!("{} ({})", s.summary.cases, s.summary.failed)
        }),
        ("collisions (at fault)", |s| {
            format!(
                "{} ({})",
                s.summary.collisions, s.summary.at_fault_collisions
            )
        }),
        ("cases with an at-fault collision", |s| {
            s.summary.cases_at_fault.to_string()
        }),
        ("TTC within bound (≥ 0.95 s)", |s| {
            format!("{:.1} %", 100.0 * s.summary.ttc_within_bound)
        }),
        ("time below the TTC bound, mean (s)", |s| {
            num(s.summary.time_below_ttc_mean, 3)
        }),
        ("min TTC, mean where defined (s)", |s| {
            s.summary.min_ttc_mean.map_or("–".into(), |x| num(x, 2))
        }),
        ("progress ratio vs human, mean", |s| {
            num(s.summary.progress_ratio_mean, 3)
        }),
        ("comfortable (nuPlan bounds)", |s| {
            format!("{:.1} %", 100.0 * s.summary.comfortable)
        }),
        ("lane change completed", |s| {
            format!("{:.1} %", 100.0 * s.summary.lane_change_completed)
        }),
        ("completion time, mean (s)", |s| {
            s.summary
                .completion_time_mean
                .map_or("–".into(), |x| num(x, 2))
        }),
        ("vehicles handed over (cases)", |s| {
            format!(
                "{} ({})",
                s.summary.handovers, s.summary.cases_with_handover
            )
        }),
        ("hard braking (> 3 m/s²)", |s| {
            s.summary.hard_braking.to_string()
        }),
        ("hardest handover braking (m/s²)", |s| {
            num(s.summary.max_handover_braking, 2)
        }),
        ("max IS with FO/FT/BT, mean", |s| {
            num(s.summary.max_is_mean, 3)
        }),
        ("y (max IS over stage 3), mean", |s| {
            num(s.summary.y_mean, 3)
        }),
        ("position deviation max, mean (m)", |s| {
            num(s.deviations.pos_dev_max_mean, 3)
        }),
        ("position deviation mean, mean (m)", |s| {
            num(s.deviations.pos_dev_mean_mean, 3)
        }),
        ("lateral-speed deviation, mean (m/s)", |s| {
            num(s.deviations.lat_speed_dev_mean_mean, 3)
        }),
        ("yaw-rate std, mean (rad/s)", |s| {
            num(s.deviations.yaw_rate_std_mean, 4)
        }),
    ];
    let body = rows
        .iter()
        .map(|(name, cell)| {
            let mut r = vec![name.to_string()];
            r.extend(sets.iter().map(|s| cell(s)));
            r
        })
        .collect();
    (header, body)
}

/// A vehicle's line in the time–space diagram: label, colour, replay and closed-loop `(t, s)`.
type Line = (String, RGBColor, Vec<(f64, f64)>, Vec<(f64, f64)>);

/// Time–space diagram of one case: `s` over `t` of the LCV and the other vehicles, replay
/// dashed, closed loop solid, handovers marked; one panel per run.
pub fn time_space_svg(
    title: &str,
    panels: &[(&str, Option<&ClosedLoopRun>)],
) -> Result<String, Box<dyn std::error::Error>> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (760, 40 + 380 * panels.len().max(1) as u32))
            .into_drawing_area();
        root.fill(&WHITE)?;
        let (top, rest) = root.split_vertically(40);
        top.titled(title, ("sans-serif", 18))?;
        let areas = rest.split_evenly((panels.len().max(1), 1));
        for (area, (name, run)) in areas.iter().zip(panels) {
            let Some(run) = run else {
                area.titled(&format!("{name}: the case failed"), ("sans-serif", 15))?;
                continue;
            };
            let mut lines: Vec<Line> = vec![(
                "LCV".into(),
                color(0),
                run.human.iter().map(|s| (s.t, s.s)).collect(),
                run.lcv.iter().map(|s| (s.t, s.s)).collect(),
            )];
            for v in &run.vehicles {
                let (label, c) = match v.role {
                    Some(Role::Fo) => ("FO".to_string(), color(1)),
                    Some(Role::Ft) => ("FT".to_string(), color(2)),
                    Some(Role::Bt) => ("BT".to_string(), color(3)),
                    _ => (format!("#{}", v.id), RGBColor(150, 150, 150)),
                };
                let pts = |x: &[Option<cautraj_core::VehicleState>]| -> Vec<(f64, f64)> {
                    x.iter().flatten().map(|s| (s.t, s.s)).collect()
                };
                lines.push((label, c, pts(&v.replay), pts(&v.closed_loop)));
            }
            let all = lines.iter().flat_map(|l| l.2.iter().chain(&l.3));
            let (mut t0, mut t1, mut s0, mut s1) = (
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
            );
            for &(t, s) in all {
                t0 = t0.min(t);
                t1 = t1.max(t);
                s0 = s0.min(s);
                s1 = s1.max(s);
            }
            if !(t0.is_finite() && s0.is_finite()) {
                continue;
            }
            let pad = 0.04 * (s1 - s0).max(1.0);
            let mut chart = ChartBuilder::on(area)
                .caption(
                    format!("{name}: solid = closed loop, dashed = replay, ● = handover"),
                    ("sans-serif", 15),
                )
                .margin(10)
                .x_label_area_size(32)
                .y_label_area_size(60)
                .build_cartesian_2d(t0..t1.max(t0 + 0.2), (s0 - pad)..(s1 + pad))?;
            chart
                .configure_mesh()
                .x_desc("t (s)")
                .y_desc("s (m)")
                .draw()?;
            for (label, c, replay, closed) in &lines {
                let c = *c;
                chart.draw_series(DashedLineSeries::new(
                    replay.iter().copied(),
                    6,
                    4,
                    c.stroke_width(1),
                ))?;
                chart
                    .draw_series(LineSeries::new(closed.iter().copied(), c.stroke_width(2)))?
                    .label(label.as_str())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2))
                    });
            }
            for v in &run.vehicles {
                let Some(h) = v.handover else { continue };
                let s = v
                    .closed_loop
                    .iter()
                    .flatten()
                    .min_by(|a, b| (a.t - h.t).abs().total_cmp(&(b.t - h.t).abs()))
                    .map(|s| s.s);
                if let Some(s) = s {
                    chart.draw_series(std::iter::once(Circle::new((h.t, s), 4, BLACK.filled())))?;
                }
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperLeft)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()?;
        }
        root.present()?;
    }
    Ok(svg)
}

/// The time–space figure of the comparison: the case with the most handovers under the
/// first planner (the baseline), every planner's closed loop against the replay, as
/// `(case index, planner drawn, SVG)`; `None` without planners.
fn time_space_figure(
    cases: &[LaneChange],
    runs: &[PlannerRuns],
) -> Result<Option<(usize, String, String)>> {
    let Some(first) = runs.first() else {
        return Ok(None);
    };
    let fig_runs = runs.get(1).unwrap_or(first);
    let k = most_handovers(fig_runs);
    let panels: Vec<(&str, Option<&ClosedLoopRun>)> = runs[1..]
        .iter()
        .map(|p| (p.planner.as_str(), p.runs.get(k).and_then(Option::as_ref)))
        .collect();
    match cases.get(k) {
        Some(lc) if !panels.is_empty() => {
            let svg = time_space_svg(&format!("Closed loop vs replay, case {}", lc.id), &panels)
                .map_err(|e| anyhow::anyhow!("time–space figure: {e}"))?;
            Ok(Some((k, fig_runs.planner.clone(), svg)))
        }
        _ => Ok(None),
    }
}

/// Writes a closed-loop comparison of `cases` into `dir`: `closed_loop.json` (all
/// planners), `cases_<planner>.csv` and `time_space.svg`.
pub fn write_comparison(
    dir: &Path,
    cases: &[LaneChange],
    with_recordings: bool,
    settings: &ClosedLoopSettings,
    cmp: &Comparison,
) -> Result<()> {
    let Comparison { runs, skipped } = cmp;
    let json = serde_json::json!({
        "n_cases": cases.len(),
        "with_recordings": with_recordings,
        "settings": settings,
        "runs": runs,
        "skipped": skipped.iter().map(|(k, e)| (k.name(), e)).collect::<Vec<_>>(),
    });
    let write_text = |name: &str, text: &str| {
        cautraj_ingest::output::write_atomic(&dir.join(name), |f| {
            std::io::Write::write_all(f, text.as_bytes()).map_err(|e| e.to_string())
        })
    };
    write_text("closed_loop.json", &serde_json::to_string_pretty(&json)?)?;
    if let Some(human) = runs.first() {
        for p in &runs[1..] {
            write_text(&format!("cases_{}.csv", p.planner), &cases_csv(human, p))?;
        }
    }
    if let Some((_, _, svg)) = time_space_figure(cases, runs)? {
        write_text("time_space.svg", &svg)?;
    }
    Ok(())
}

/// The reproduce report's closed-loop section for a comparison of `cases`: a heading, the
/// human replay and every planner side by side, the planners that could not run, and the
/// time–space figure of the case with the most baseline handovers.
pub fn report_section(
    r: &mut Report,
    cases: &[LaneChange],
    with_recordings: bool,
    cmp: &Comparison,
) -> Result<()> {
    let Comparison { runs, skipped } = cmp;
    r.h(2, "Closed loop: planned lane changes in reacting traffic");
    r.p(format!(
        "Every lane change re-driven from t_s to the end of its planning window (the lateral settling) and at least t_e + 1 s, with the planner re-planning every 0.2 s towards the window's goal; {} replay their recording and hand over to the simulator's IDM driver once the planned LCV, as their leader, leaves a gap below the IDM desired gap and below the recorded one. Metrics follow nuPlan's closed-loop metrics (at-fault collisions, TTC within 0.95 s, progress, comfort bounds); the deviations are those of the open-loop evaluation over the planning window. `human` is the recorded lane change replayed through the same machinery.",
        if with_recordings {
            "all vehicles near the LCV"
        } else {
            "FO, FT and BT"
        }
    ));
    let sets: Vec<&PlannerRuns> = runs.iter().collect();
    let (header, rows) = summary_table(&sets);
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    r.table(&header, rows);
    if !skipped.is_empty() {
        r.p(format!(
            "Not run: {}.",
            skipped
                .iter()
                .map(|(k, e)| format!("{} ({e})", k.name()))
                .collect::<Vec<_>>()
                .join("; ")
        ));
    }
    if let Some((k, planner, svg)) = time_space_figure(cases, runs)? {
        r.figure(
            "closed_loop_time_space.svg",
            format!(
                "Time–space diagram of case {} (the most handovers under the {planner} planner): closed loop solid, replay dashed",
                cases[k].id
            ),
            svg,
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::Block;
    use cautraj_core::FeatureTable;
    use cautraj_pipeline::closed_loop::{CaseRow, DeviationSummary, compare_planners};
    use cautraj_risk::InteractionStrength;
    use cautraj_risk::fixtures::SyntheticCase;
    use cautraj_sim::{ClosedLoopCase, ClosedLoopConfig, ClosedLoopSummary};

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
    fn the_report_section_runs_the_available_planners_side_by_side() {
        let dir = tempfile::tempdir().unwrap();
        let mut r = Report::default();
        let cases = cases();
        let settings = ClosedLoopSettings::default();
        let res = compare_planners(
            &cases,
            None,
            &FeatureTable::new(),
            None,
            &cautraj_core::SharedRisk::new(InteractionStrength::default()),
            &settings,
            &cautraj_pipeline::Silent,
        );
        write_comparison(dir.path(), &cases, false, &settings, &res).unwrap();
        report_section(&mut r, &cases, false, &res).unwrap();
        let names: Vec<&str> = res.runs.iter().map(|p| p.planner.as_str()).collect();
        assert_eq!(names, ["human", "baseline", "quintic"]);
        let skipped: Vec<PlannerKind> = res.skipped.iter().map(|s| s.0).collect();
        assert_eq!(skipped, [PlannerKind::Causal]);
        let human = &res.runs[0].summary;
        assert_eq!((human.cases, human.failed, human.handovers), (3, 0, 0));
        assert_eq!(res.runs[0].deviations.pos_dev_max_mean, 0.0);
        for p in &res.runs[1..] {
            assert_eq!(p.summary.failed, 0, "{}: {:?}", p.planner, p.cases);
            assert!(p.deviations.pos_dev_mean_mean > 0.0, "{}", p.planner);
        }
        for f in [
            "closed_loop.json",
            "cases_baseline.csv",
            "cases_quintic.csv",
            "time_space.svg",
        ] {
            assert!(dir.path().join(f).exists(), "{f}");
        }
        let json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.path().join("closed_loop.json")).unwrap())
                .unwrap();
        assert_eq!(json["runs"].as_array().unwrap().len(), 3);
        assert_eq!(json["runs"][1]["cases"].as_array().unwrap().len(), 3);
        let table = r.blocks.iter().find_map(|b| match b {
            Block::Table(h, rows) => Some((h.clone(), rows.len())),
            _ => None,
        });
        let (header, n) = table.expect("a table");
        assert_eq!(header, ["closed loop", "human", "baseline", "quintic"]);
        assert_eq!(n, 19);
        assert!(r.blocks.iter().any(|b| matches!(b, Block::Figure(..))));
        assert!(r.blocks.iter().any(
            |b| matches!(b, Block::Paragraph(p) if p.starts_with("Not run: causal") && !p.contains("quintic"))
        ));
        // the csv: header + one row per case, both metric sets
        let csv = std::fs::read_to_string(dir.path().join("cases_baseline.csv")).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 4);
        let cols = lines[0].split(',').count();
        assert_eq!(cols, 2 + 2 * (COLUMNS.len() + DEV_COLUMNS.len()) + 1);
        assert!(lines[1..].iter().all(|l| l.split(',').count() == cols));
        assert!(lines[0].starts_with("index,id,baseline_collisions"));
    }

    #[test]
    fn the_figure_draws_replay_and_closed_loop_per_vehicle() {
        let lc = &cases()[0];
        let run = ClosedLoopCase::new(lc)
            .unwrap()
            .replay(
                &InteractionStrength::default(),
                &ClosedLoopConfig::default(),
            )
            .unwrap();
        let svg = time_space_svg("t", &[("human", Some(&run)), ("failed", None)]).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("</svg>"));
        for label in ["LCV", "FO", "FT", "BT", "failed: the case failed"] {
            assert!(svg.contains(label), "{label}");
        }
        // 4 solid lines and 4 dashed ones made of many short pieces
        assert!(svg.matches("<polyline").count() > 8);
    }

    #[test]
    fn the_case_with_the_most_handovers_is_drawn() {
        let m = |handovers: usize, braking: f64| {
            let mut c = ClosedLoopCase::new(&cases()[0])
                .unwrap()
                .replay(
                    &InteractionStrength::default(),
                    &ClosedLoopConfig::default(),
                )
                .unwrap()
                .metrics;
            c.handovers = handovers;
            c.max_handover_braking = braking;
            c
        };
        let rows = |ms: Vec<Option<CaseMetrics>>| PlannerRuns {
            planner: "x".into(),
            summary: ClosedLoopSummary::of(&ms),
            deviations: DeviationSummary::default(),
            cases: ms
                .iter()
                .enumerate()
                .map(|(index, m)| CaseRow {
                    index,
                    id: index.to_string(),
                    metrics: *m,
                    deviations: None,
                    handovers: Vec::new(),
                    collisions: Vec::new(),
                    error: None,
                })
                .collect(),
            seconds: 0.0,
            runs: vec![None; ms.len()],
        };
        assert_eq!(most_handovers(&rows(vec![Some(m(0, 0.0)), None])), 0);
        let p = rows(vec![
            Some(m(1, 2.0)),
            Some(m(2, 1.0)),
            Some(m(2, 3.0)),
            None,
        ]);
        assert_eq!(most_handovers(&p), 2);
    }
}
