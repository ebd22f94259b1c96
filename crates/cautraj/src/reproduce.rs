//! `cautraj reproduce`: the paper's pipeline end to end (data → lane changes → y → causal
//! effects → planning) with a report that puts the paper's numbers, ours and — on
//! simulator data — the true interventional effects side by side.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use cautraj_core::{FeatureTable, table::TREATMENTS};
use cautraj_pipeline::Responses;
use cautraj_pipeline::reproduce::{
    DataSource, PAPER_ATE, PAPER_CATE_MEAN, ReproduceConfig, Reproduction, placebo_p,
};
use cautraj_prior::Evaluation;
use clap::Args;

use crate::effects::write_analysis;
use crate::extract::Bars;
use crate::figures::{self, BoxGroup, Line};
use crate::report::{Report, num};

#[derive(Args, Debug)]
pub struct ReproduceArgs {
    /// `sim` (default: simulate until enough valid lane changes), or a dataset:
    /// `highd:DIR`, `citysim:DIR`, `ngsim:FILE` or `exid:DIR`.
    #[arg(long, default_value = "sim")]
    pub data: String,
    /// Output folder.
    #[arg(long, default_value = "target/reproduce")]
    pub out: PathBuf,
    /// Small run for smoke tests: about 100 cases, 10 placebo refits.
    #[arg(long)]
    pub quick: bool,
    /// Minimum number of valid lane changes to simulate (default 880, quick 100).
    #[arg(long)]
    pub cases: Option<usize>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long)]
    pub quiet: bool,
    /// Also run every held-out case closed loop (the planner drives the LCV, the
    /// surrounding vehicles hand over to IDM when the plan makes their recorded motion
    /// unsafe) and add the closed-loop section to the report. Off by default: the MPC
    /// re-plans every 0.2 s, which adds about 1 CPU-minute on the default data.
    #[arg(long)]
    pub closed_loop: bool,
    /// Simulated driver behaviours of the causal-prior experiment (`both`: leader-only, the
    /// negative control, and reactive). The main reproduction runs on the first one.
    #[arg(long, value_enum, default_value_t = BehaviourArg::Both)]
    pub behaviour: BehaviourArg,
    /// Baseline MPC of the causal-prior experiment: `tuned` (the default human-like
    /// weights), `paper` (the paper-like under-damped weights of eq. 35) or `both`.
    #[arg(long, value_enum, default_value_t = BaselineArg::Tuned)]
    pub baseline: BaselineArg,
    /// Gain grid of the causal-prior experiment's searches: `default` (α0 up to 0.3, β0 up
    /// to 0.3, 18 points) or `wide` (both up to 3, 40 points, about twice the search time).
    #[arg(long, value_enum, default_value_t = GridArg::Default)]
    pub arm_grid: GridArg,
}

/// `--arm-grid` of the reproduction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum GridArg {
    Default,
    Wide,
}

/// `--baseline` of the reproduction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum BaselineArg {
    Tuned,
    Paper,
    Both,
}

impl BaselineArg {
    fn presets(self) -> Vec<cautraj_pipeline::ArmSettings> {
        use cautraj_pipeline::ArmSettings as S;
        match self {
            BaselineArg::Tuned => vec![S::default()],
            BaselineArg::Paper => vec![S::paper_baseline()],
            BaselineArg::Both => vec![S::default(), S::paper_baseline()],
        }
    }
}

/// `--behaviour` of the reproduction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum BehaviourArg {
    LeaderOnly,
    Reactive,
    Both,
}

impl BehaviourArg {
    fn behaviours(self) -> Vec<cautraj_sim::DriverBehaviour> {
        use cautraj_sim::DriverBehaviour as B;
        match self {
            BehaviourArg::LeaderOnly => vec![B::LeaderOnly],
            BehaviourArg::Reactive => vec![B::Reactive],
            BehaviourArg::Both => B::ALL.to_vec(),
        }
    }
}

/// Which of the paper graph's stage-2 adjustment variables move when the simulator shifts
/// the treatment: the evidence for (or against) adjusting for them.
fn response_section(r: &mut Report, resp: &Responses, analysis: &cautraj_causal::Analysis) {
    let mut rows = Vec::new();
    for te in &analysis.treatments {
        let t = te.treatment.as_str();
        let st2: Vec<&String> =
            te.w.iter()
                .filter(|w| cautraj_core::table::TABLE2_COLUMNS.contains(&w.as_str()))
                .collect();
        // (name, response, its standard error, |z|), most significant first
        let mut moved: Vec<(String, f64, f64, f64)> = st2
            .iter()
            .filter_map(|w| {
                let x = resp.get(t, w)?;
                Some((w.to_string(), x.mean, x.se, (x.mean / x.se).abs()))
            })
            .filter(|m| m.3 > 3.0)
            .collect();
        moved.sort_by(|a, b| b.3.total_cmp(&a.3));
        let top: Vec<String> = moved
            .iter()
            .take(3)
            .map(|(w, m, se, _)| format!("`{w}` {} ± {}", num(*m, 3), num(*se, 3)))
            .collect();
        rows.push(vec![
            format!("`{t}`"),
            st2.len().to_string(),
            moved.len().to_string(),
            if top.is_empty() {
                "–".into()
            } else {
                top.join(", ")
            },
        ]);
    }
    r.p("Measured on the simulator's re-runs: each lane change is re-simulated with the treatment shifted by ±δ from the start of stage 2, and every stage-2 column is measured again (`effects/stage2_responses.csv`, dW/dT per case). A column that moves is a descendant of the treatment, which the paper-like graph (a reconstruction) assumes it is not; adjusting for it blocks part of the effect. *Responding*: mean response more than 3 standard errors from 0 over the cases. The most significant are shown as mean dW/dT ± standard error, in raw units (e.g. m per m/s for a gap's response to a speed).");
    r.table(
        &[
            "treatment",
            "stage-2 variables in the paper graph's adjustment set",
            "responding",
            "most significant responses (dW/dT)",
        ],
        rows,
    );
}

/// Renders the causal graph as SVG: one column per tier, edges as lines.
fn graph_svg(g: &cautraj_causal::CausalGraph) -> String {
    use std::fmt::Write as _;
    let nodes = g.nodes();
    let mut tiers: Vec<String> = Vec::new();
    for n in nodes {
        let t = format!("{:?}", n.tier);
        if !tiers.contains(&t) {
            tiers.push(t);
        }
    }
    let mut pos = HashMap::new();
    let mut counts = vec![0usize; tiers.len()];
    for n in nodes {
        let ti = tiers
            .iter()
            .position(|t| *t == format!("{:?}", n.tier))
            .unwrap_or(0);
        pos.insert(n.name.as_str(), (ti, counts[ti]));
        counts[ti] += 1;
    }
    let rows = counts.iter().copied().max().unwrap_or(1);
    let (w, h) = (260 * tiers.len() + 40, 24 * rows + 80);
    let xy = |(ti, k): (usize, usize)| {
        let n = counts[ti].max(1);
        let y = 60.0 + (k as f64 + 0.5) * (h as f64 - 80.0) / n as f64;
        (40.0 + 260.0 * ti as f64, y)
    };
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    for (ti, t) in tiers.iter().enumerate() {
        let _ = writeln!(
            s,
            r#"<text x="{}" y="30" font-size="15" font-weight="bold">{t}</text>"#,
            40 + 260 * ti
        );
    }
    for (a, b) in g.edges() {
        if let (Some(&pa), Some(&pb)) = (pos.get(a), pos.get(b)) {
            let ((x1, y1), (x2, y2)) = (xy(pa), xy(pb));
            let _ = writeln!(
                s,
                r##"<line x1="{:.1}" y1="{y1:.1}" x2="{x2:.1}" y2="{y2:.1}" stroke="#7a9cc6" stroke-opacity="0.35"/>"##,
                x1 + 110.0
            );
        }
    }
    for n in nodes {
        let (x, y) = xy(pos[n.name.as_str()]);
        let _ = writeln!(
            s,
            r##"<rect x="{:.1}" y="{:.1}" width="110" height="18" rx="4" fill="#eef3fa" stroke="#4a6fa5"/><text x="{:.1}" y="{:.1}">{}</text>"##,
            x,
            y - 9.0,
            x + 6.0,
            y + 4.0,
            n.name
        );
    }
    s.push_str("</svg>\n");
    s
}

/// The planner table rows of an evaluation as report cells.
fn planner_cells(e: &Evaluation) -> Vec<Vec<String>> {
    e.planners
        .iter()
        .map(|p| {
            let o = |x: Option<f64>| x.map_or("–".into(), |v| num(v, 3));
            vec![
                p.planner.replace('_', " "),
                p.n.to_string(),
                num(p.pos_dev_max_median, 3),
                num(p.pos_dev_mean_mean, 3),
                num(p.lat_dev_stage2_mean, 3),
                o(p.lat_dev_after_mean),
                num(p.lon_dev_stage2_mean, 3),
                o(p.lon_dev_after_mean),
                num(p.lat_speed_dev_max_median, 3),
                num(p.lat_speed_dev_mean_mean, 3),
                num(p.yaw_rate_std_mean, 4),
                num(p.accel_std_mean, 3),
                num(p.accel_dev_mean_mean, 3),
                num(p.max_is_mean, 3),
                p.max_is_above_human.to_string(),
                p.collision_cases.to_string(),
                p.fallback_cases.to_string(),
            ]
        })
        .collect()
}

const PLANNER_HEADER: [&str; 17] = [
    "planner",
    "cases",
    "max position dev., median (m)",
    "mean position dev. (m)",
    "mean lateral dev., stage 2 (m)",
    "mean lateral dev., after t_e (m)",
    "mean longitudinal dev., stage 2 (m)",
    "mean longitudinal dev., after t_e (m)",
    "max lateral-speed dev., median (m/s)",
    "mean lateral-speed dev. (m/s)",
    "yaw-rate std (rad/s)",
    "acceleration std (m/s²)",
    "mean acceleration dev. (m/s²)",
    "max IS, mean",
    "cases IS > 1.1 × human",
    "collision cases",
    "fallback cases",
];

/// The planner tables: every planner to the lateral settling, and to `t_e`.
fn planner_section(r: &mut Report, eval: &Evaluation, stage2: &Evaluation) {
    r.h(2, "Planners against the human trajectory");
    r.p(format!(
        "Every planner gets the same problem, cut from each held-out lane change: the LCV's state at the start of stage 2 (t_s), its observed position and longitudinal speed where the manoeuvre is complete laterally (t_settle: its lateral speed back below the 0.1 m/s that defines t_s; {} of {} windows end there, the rest at their last observed sample) as destination and desired speed, the window's length, and FO, FT and BT replayed as recorded. The *quintic* is the minimum-jerk lane change in the road frame (lateral: to rest at the destination; longitudinal: to the destination with the desired speed and zero acceleration); *lane keeping* holds the initial lane and speed. The baseline MPC tracks the potential-field reference of a lattice of minimum-jerk candidates (its longitudinal profiles leave the end acceleration free) with the bicycle model and the Table 4 limits. Per-case maxima are summarised by their median, per-case means by their mean; the human row gives its own yaw-rate and acceleration variability and its IS.",
        eval.settled_cases,
        eval.n_cases
    ));
    r.table(&PLANNER_HEADER, planner_cells(eval));
    r.p("The same planners with the window ending at t_e, the end of stage 2 (the whole box inside the target lane): the destination is then the human's position at t_e *at lateral rest*, while drivers there still move sideways, so every planner turns in too early.");
    r.table(&PLANNER_HEADER, planner_cells(stage2));
}

impl ReproduceArgs {
    /// The pipeline's configuration of these arguments.
    pub fn config(&self) -> Result<ReproduceConfig> {
        let data = if self.data == "sim" {
            DataSource::Simulated
        } else {
            DataSource::Source(cautraj_ingest::Formats::default().open(&self.data).with_context(|| {
                format!(
                    "--data must be `sim`, `highd:DIR`, `citysim:DIR`, `ngsim:FILE` or `exid:DIR` (got `{}`)",
                    self.data
                )
            })?)
        };
        Ok(ReproduceConfig {
            data,
            work_dir: self.out.clone(),
            quick: self.quick,
            cases: self.cases,
            seed: self.seed,
            closed_loop: self.closed_loop,
            behaviours: self.behaviour.behaviours(),
            baselines: self
                .baseline
                .presets()
                .into_iter()
                .map(|s| match self.arm_grid {
                    GridArg::Default => s,
                    GridArg::Wide => s.wide_grid(),
                })
                .collect(),
            plugins: Default::default(),
        })
    }
}

pub fn run(a: &ReproduceArgs) -> Result<()> {
    let t_all = Instant::now();
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("{}: cannot create", a.out.display()))?;
    let rep = cautraj_pipeline::reproduce::run(&a.config()?, &Bars::new(a.quiet))?;
    let t0 = Instant::now();
    write_outputs(&a.out, &rep)?;
    let mut timings = rep.timings.clone();
    timings.push((
        "outputs (tables, figures)".into(),
        t0.elapsed().as_secs_f64(),
    ));
    let report = render(&rep, &timings, t_all.elapsed().as_secs_f64())?;
    report.write(&a.out)?;
    let json = serde_json::to_vec_pretty(&rep.summary())?;
    cautraj_ingest::output::write_atomic(&a.out.join("summary.json"), |f| {
        std::io::Write::write_all(f, &json).map_err(|e| e.to_string())
    })?;
    if !a.quiet {
        println!("{:<45} {:>8}", "stage", "seconds");
        for (k, v) in &timings {
            println!("{k:<45} {v:>8.2}");
        }
        println!("{:<45} {:>8.2}", "total", t_all.elapsed().as_secs_f64());
    }
    println!("wrote {}", a.out.join("report.md").display());
    Ok(())
}

/// Writes the run's tables and figures under `out`: `extract/` (lane changes, features,
/// rejections), `effects*/` (each analysis; with the true effects and stage-2 responses on
/// simulated data), `prior.json`, `planning/` (evaluations, per-case table, figures, the
/// experiment's arms) and `closed_loop/`.
pub fn write_outputs(out: &Path, rep: &Reproduction) -> Result<()> {
    let write_text = |path: PathBuf, text: &str| {
        cautraj_ingest::output::write_atomic(&path, |f| {
            std::io::Write::write_all(f, text.as_bytes()).map_err(|e| e.to_string())
        })
    };
    cautraj_ingest::write_outputs(
        &out.join("extract"),
        &rep.extraction,
        &rep.table,
        Some(&*rep.risk),
    )?;
    write_analysis(&out.join("effects"), &rep.table, &rep.analysis)?;
    write_analysis(
        &out.join("effects_pre_treatment"),
        &rep.table,
        &rep.pre_treatment,
    )?;
    write_analysis(
        &out.join("effects_cross_vehicle"),
        &rep.table,
        &rep.cross_vehicle,
    )?;
    if let Some(tc) = &rep.truth_columns {
        let mut t = FeatureTable::new();
        t.ids = rep.table.ids.clone();
        for (name, c) in TREATMENTS.iter().zip(tc) {
            t.push_column(&format!("true_cate_{name}"), c.clone())?;
        }
        cautraj_ingest::write_table_csv(&out.join("effects/true_effects.csv"), &t)?;
    }
    if let Some(r) = &rep.responses {
        write_text(out.join("effects/stage2_responses.csv"), &r.to_csv())?;
    }
    // a prior of a plugged regressor lives in memory only
    if rep.prior.custom.is_none() {
        write_text(
            out.join("prior.json"),
            &serde_json::to_string_pretty(&rep.prior)?,
        )?;
    }
    let planning = out.join("planning");
    cautraj_prior::write_figures(&planning, &rep.evaluation)?;
    write_text(planning.join("evaluation.json"), &rep.evaluation.to_json()?)?;
    write_text(planning.join("cases.csv"), &rep.evaluation.cases_csv())?;
    write_text(
        planning.join("evaluation_literal.json"),
        &rep.evaluation_literal.to_json()?,
    )?;
    write_text(
        planning.join("evaluation_stage2.json"),
        &rep.evaluation_stage2.to_json()?,
    )?;
    if !rep.arms.is_empty() {
        crate::arms::write_json(&planning, &rep.arms)?;
    }
    if let Some(cl) = &rep.closed_loop {
        let dir = out.join("closed_loop");
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("{}: cannot create", dir.display()))?;
        crate::closed_loop::write_comparison(
            &dir,
            &rep.held_out,
            false,
            &cl.settings,
            &cl.comparison,
        )?;
    }
    Ok(())
}

/// The figure caption of a planning figure, by its file name.
fn planning_caption(name: &str) -> &'static str {
    if name.contains("pooled") {
        "Fig. 12 analogue: deviations from the human trajectory over all samples of all held-out cases pooled (as the paper plots them)"
    } else if name.contains("box") {
        "Deviations from the human trajectory, one value per case (maximum and mean over the case)"
    } else if name.contains("best") {
        "Figs. 13–15 analogue: the case with the smallest maximum position deviation of the baseline"
    } else if name.contains("median") {
        "Figs. 13–15 analogue: the case with the median maximum position deviation of the baseline"
    } else {
        "Figs. 13–15 analogue: the case with the largest maximum position deviation of the baseline"
    }
}

/// The reproduction report of `rep`, with the stage times `timings` and the `total` wall
/// time in its last section. Formats what the run returned: it computes no statistic of
/// its own and writes nothing.
pub fn render(rep: &Reproduction, timings: &[(String, f64)], total: f64) -> Result<Report> {
    let ex = &rep.extraction;
    let table = &rep.table;
    let analysis = &rep.analysis;
    let pre = &rep.pre_treatment;
    let cross = &rep.cross_vehicle;
    let known = rep.truth_columns.is_some();
    let mut r = Report::default();
    r.h(1, "cautraj reproduction report");
    r.p(format!(
        "Data: {}. {} valid lane changes. Seed {}. Generated by `cautraj reproduce{}` (cautraj {}).",
        rep.source,
        ex.lane_changes.len(),
        rep.config.seed,
        if rep.config.quick { " --quick" } else { "" },
        env!("CARGO_PKG_VERSION")
    ));
    r.p("Effects are on the min–max normalised scale of every variable (as the paper's magnitudes suggest) unless marked *raw* (per unit of the treatment, in units of y). Lateral variables are side-normalised: positive means towards the target lane.");

    r.h(2, "Data and lane changes");
    r.table(
        &[
            "recordings",
            "vehicles",
            "track rows",
            "candidates",
            "valid",
        ],
        vec![vec![
            rep.recordings.to_string(),
            ex.vehicles.to_string(),
            ex.rows.to_string(),
            ex.candidates.to_string(),
            ex.lane_changes.len().to_string(),
        ]],
    );
    r.table(
        &["rejection reason", "cases"],
        ex.rejection_counts()
            .into_iter()
            .filter(|(_, n)| *n > 0)
            .map(|(k, n)| vec![format!("`{k}`"), n.to_string()])
            .collect(),
    );
    let y = table.column("y")?;
    let q = |p: f64| cautraj_core::stats::quantile(y, p);
    r.p(format!(
        "Outcome y (max IS over stage 3): min {}, quartiles {} / {} / {}, max {}, zeros {:.1} %.",
        num(q(0.0), 3),
        num(q(0.25), 3),
        num(q(0.5), 3),
        num(q(0.75), 3),
        num(q(1.0), 3),
        100.0 * y.iter().filter(|v| **v == 0.0).count() as f64 / y.len().max(1) as f64
    ));
    r.h(2, "Causal graph");
    r.p(format!(
        "{} variables, {} edges, acyclic: {}. DOT and Mermaid exports: `effects/graph.dot`, `effects/graph.mmd`.",
        analysis.graph.nodes().len(),
        analysis.graph.n_edges(),
        analysis.graph.is_acyclic()
    ));
    r.figure(
        "causal_graph.svg",
        "Staged causal graph (stage 1 → stage 2 → y), a reconstruction of the paper's: it draws the graph but lists no edges",
        graph_svg(&analysis.graph),
    );

    // ATE table
    r.h(2, "Average treatment effects (paper Fig. 9)");
    let mut rows = Vec::new();
    let mut cate_rows = Vec::new();
    let mut pre_rows = Vec::new();
    for (j, tname) in TREATMENTS.iter().enumerate() {
        let (Some(te), Some(pe), Some(ce)) =
            (analysis.get(tname), pre.get(tname), cross.get(tname))
        else {
            continue;
        };
        let tc = rep.truth_comparisons.get(j).copied().flatten();
        let nan = f64::NAN;
        let (truth_raw, truth_norm) = tc.map_or((nan, nan), |c| (c.ate_raw, c.ate));
        let (r_cate, cover) = tc.map_or((nan, nan), |c| (c.paper.r, c.paper.coverage));
        let (pre_r, pre_cover) = tc.map_or((nan, nan), |c| {
            (c.pre_treatment.r, c.pre_treatment.coverage)
        });
        let (ceiling, r_binned) = tc.map_or((nan, nan), |c| (c.ceiling, c.r_binned));
        let pl = placebo_p;
        let holds = |e: &cautraj_causal::Effect| {
            if known {
                (e.lower <= truth_norm && truth_norm <= e.upper).to_string()
            } else {
                "–".into()
            }
        };
        let ci = |e: &cautraj_causal::Effect| {
            format!(
                "{} [{}, {}]",
                num(e.estimate, 3),
                num(e.lower, 3),
                num(e.upper, 3)
            )
        };
        pre_rows.push(vec![
            format!("`{tname}`"),
            num(truth_norm, 3),
            ci(&te.dml.ate),
            holds(&te.dml.ate),
            ci(&ce.dml.ate),
            holds(&ce.dml.ate),
            ci(&pe.dml.ate),
            holds(&pe.dml.ate),
            num(pe.dml.r2_treatment, 3),
            ci(&pe.gps.ate),
            num(r_cate, 3),
            num(pre_r, 3),
            num(cover, 3),
            num(pre_cover, 3),
        ]);
        rows.push(vec![
            format!("`{tname}`"),
            num(PAPER_ATE[j], 2),
            format!(
                "{} [{}, {}]",
                num(te.gps.ate.estimate, 3),
                num(te.gps.ate.lower, 3),
                num(te.gps.ate.upper, 3)
            ),
            format!(
                "{} [{}, {}]",
                num(te.dml.ate.estimate, 3),
                num(te.dml.ate.lower, 3),
                num(te.dml.ate.upper, 3)
            ),
            num(truth_norm, 3),
            num(te.dml.ate_raw.estimate, 4),
            num(truth_raw, 4),
            num(pl(&te.gps.placebo), 3),
            num(pl(&te.dml.placebo), 3),
            num(te.dml.r2_treatment, 3),
        ]);
        cate_rows.push(vec![
            format!("`{tname}`"),
            num(PAPER_CATE_MEAN[j], 2),
            num(cautraj_core::stats::mean(&te.cate.theta), 3),
            num(truth_norm, 3),
            num(r_cate, 3),
            num(ceiling, 3),
            num(r_binned, 3),
            num(cover, 3),
        ]);
    }
    r.table(
        &[
            "treatment",
            "paper ATE",
            "GPS ATE [95 % CI]",
            "DML ATE [95 % CI]",
            "true ATE",
            "DML raw",
            "true raw",
            "GPS placebo p",
            "DML placebo p",
            "R² of T given X, W",
        ],
        rows,
    );
    r.p("The last column is the out-of-fold R² of the treatment nuisance E[T | X, W]: the share of the treatment's variance that the adjustment set explains. DML identifies the effect from the rest; near 1 (stage-2 speeds are almost fixed by the stage-1 speeds) the estimate rests on little variation and can be biased or noisy (weak overlap).");
    if !known {
        r.p("No true effects: the data are not simulated.");
    }
    for w in &analysis.warnings {
        r.p(format!("Warning: {w}"));
    }
    r.h(3, "The same average effects on every scale");
    r.p("The DML ATE above, converted: raw (per unit of T, in units of y), T min–max with y raw (the change of y over T's observed range), both min–max (the scale of the table above and, apparently, of the paper's magnitudes), and both z-scored (standard deviations of y per standard deviation of T). Beside them the GPS dose–response as eq. 5 defines the effect, the contrast μ(q95) − μ(q05) between T's 5 % and 95 % quantiles (min–max y), per unit of min–max T next to the GPS average slope. A sign and a rank are all these numbers can share with the paper's: its scale is not stated.");
    let scale_rows = TREATMENTS
        .iter()
        .filter_map(|t| {
            let te = analysis.get(t)?;
            let s = te.ate_scales(table.column(t).ok()?, y).ok()?;
            Some(vec![
                t.to_string(),
                num(s.raw, 4),
                num(s.t_minmax, 4),
                num(s.both_minmax, 3),
                num(s.zscore, 3),
                num(s.gps_contrast, 3),
                num(s.gps_contrast_slope, 3),
                num(s.gps_slope, 3),
            ])
        })
        .collect();
    r.table(
        &[
            "treatment",
            "DML raw",
            "T min–max, y raw",
            "both min–max",
            "z-score",
            "GPS μ(q95) − μ(q05)",
            "per unit T",
            "GPS mean slope",
        ],
        scale_rows,
    );
    r.h(
        3,
        "Adjustment set: the paper-like graph, its cross-vehicle variant and pre-treatment variables",
    );
    r.p("Every graph here is a reconstruction: the paper draws its causal graph but lists no edges. The *paper-like* graph (above) gives each vehicle's stage-2 motion its own stage-1 state and the gaps it is part of as causes; *+ cross-vehicle edges* adds the paths of the paper's section IV, from the FO, FT and BT stage-2 speeds to the LCV's stage-2 longitudinal acceleration (`GraphVariant::CrossVehicle`), so that for an SV speed the LCV's stage-2 acceleration and speed are mediators and no longer adjusted for (no refuters).");
    r.p("The paper-like graph adjusts for the other stage-2 variables: the gaps, accelerations and the other vehicles' speeds over stage 2. They are window means over the manoeuvre, so a change of the treatment at the start of stage 2 moves them too, and holding them fixed answers a different question than the intervention. The pre-treatment variant adjusts for the 22 stage-1 variables only, with the Table 3 gaps taken at stage 1 as effect modifiers (`CausalConfig::pre_treatment`, no refuters). On simulated data, `holds` says whether the 95 % interval contains the simulator's true effect.");
    r.table(
        &[
            "treatment",
            "true ATE",
            "DML, paper-like graph",
            "holds",
            "DML, + cross-vehicle edges",
            "holds",
            "DML, pre-treatment",
            "holds",
            "R² of T given X, W (pre-treatment)",
            "GPS, pre-treatment",
            "CATE r, paper graph",
            "CATE r, pre-treatment",
            "CATE coverage, paper graph",
            "CATE coverage, pre-treatment",
        ],
        pre_rows,
    );
    for w in &pre.warnings {
        r.p(format!("Warning (pre-treatment): {w}"));
    }
    crate::sv_rule::section(&mut r, &rep.sv_rule);
    if let Some(resp) = &rep.responses {
        response_section(&mut r, resp, analysis);
    }
    let groups: Vec<BoxGroup> = analysis
        .treatments
        .iter()
        .map(|t| BoxGroup {
            label: t.treatment.clone(),
            samples: vec![
                t.gps
                    .placebo
                    .as_ref()
                    .map_or(Vec::new(), |p| p.effects.clone()),
                t.dml
                    .placebo
                    .as_ref()
                    .map_or(Vec::new(), |p| p.effects.clone()),
            ],
            marker: Some(t.dml.ate.estimate),
        })
        .collect();
    r.figure(
        "fig09_placebo.svg",
        "Fig. 9 analogue: placebo effect distributions (GPS, DML; permuted treatment) and the DML estimate (red)",
        figures::box_plot("Placebo refutation", "effect (normalised)", &groups, &["GPS placebo", "DML placebo"]).map_err(|e| anyhow::anyhow!("{e}"))?,
    );

    r.h(2, "Conditional effects (paper Fig. 10)");
    r.table(
        &[
            "treatment",
            "paper CATE mean",
            "our CATE mean",
            "true ATE",
            "Pearson r (θ, truth)",
            "ceiling of that r",
            "Pearson r (θ, binned truth)",
            "95 % interval coverage",
        ],
        cate_rows,
    );
    if known {
        r.p("The per-case truth is one re-run's finite difference: it varies with everything about the case, not only with the effect modifier X that θ(x) is a function of. *Ceiling*: the Pearson r of the truth with its own mean over the other cases of the same decile of X (leave one out), which is about the best any function of X alone can reach. *Binned truth*: the truth's mean per decile of X, what θ(x) estimates; r with it says how well θ tracks the effect's dependence on X. Coverage is of the per-case truth, so it also counts the case-to-case spread the intervals are not meant to cover.");
    }
    let panels: Vec<(String, Vec<f64>, Option<f64>)> = analysis
        .treatments
        .iter()
        .map(|t| (t.treatment.clone(), t.cate.theta.clone(), Some(0.0)))
        .collect();
    r.figure(
        "fig10_cate.svg",
        "Fig. 10 analogue: distributions of the per-case effects θ(x) (normalised scale)",
        figures::histograms("CATE distributions", &panels, 4)
            .map_err(|e| anyhow::anyhow!("{e}"))?,
    );

    r.h(2, "Correlation versus causal effect (paper Fig. 16)");
    let pts: Vec<(String, f64, f64)> = analysis
        .treatments
        .iter()
        .map(|t| (t.treatment.clone(), t.correlation, t.dml.ate.estimate))
        .collect();
    r.table(
        &["treatment", "Pearson r(T, y)", "DML ATE", "same sign"],
        pts.iter()
            .map(|(n, c, e)| {
                vec![
                    format!("`{n}`"),
                    num(*c, 3),
                    num(*e, 3),
                    ((c * e) > 0.0).to_string(),
                ]
            })
            .collect(),
    );
    r.figure(
        "fig16_correlation.svg",
        "Fig. 16 analogue: correlation of each treatment with y against its causal effect",
        figures::scatter(
            "Correlation vs causal effect",
            "Pearson r(T, y)",
            "DML ATE (normalised)",
            &pts,
        )
        .map_err(|e| anyhow::anyhow!("{e}"))?,
    );

    r.h(2, "Example plan of the baseline MPC (paper Fig. 11)");
    let example = rep.example_case();
    let example_window = &rep.example.window;
    match &rep.example.plan {
        Ok(out) => {
            let human = &example_window.human;
            let p = &out.plan.steps;
            let q: &[cautraj_core::PlanStep] =
                rep.example.quintic.as_ref().map_or(&[], |q| &q.steps);
            let lines =
                |f: &dyn Fn(&cautraj_core::PlanStep) -> (f64, f64),
                 g: &dyn Fn(&cautraj_core::VehicleState) -> (f64, f64)| {
                    vec![
                        Line {
                            name: "baseline MPC",
                            points: p.iter().map(f).collect(),
                            dashed: false,
                        },
                        Line {
                            name: "quintic reference",
                            points: q.iter().map(f).collect(),
                            dashed: false,
                        },
                        Line {
                            name: "human",
                            points: human.iter().map(g).collect(),
                            dashed: true,
                        },
                    ]
                };
            let svg = figures::line_panels(&[
                (
                    "(a) trajectory",
                    "s (m)",
                    "d (m)",
                    lines(&|s| (s.x, s.y), &|h| (h.s, h.d)),
                ),
                (
                    "(b) heading (direction of the velocity)",
                    "t (s)",
                    "rad",
                    lines(&|s| (s.t, s.vd.atan2(s.vs)), &|h| (h.t, h.heading())),
                ),
                (
                    "(c) longitudinal speed",
                    "t (s)",
                    "m/s",
                    lines(&|s| (s.t, s.vs), &|h| (h.t, h.vs)),
                ),
                (
                    "(d) lateral speed",
                    "t (s)",
                    "m/s",
                    lines(&|s| (s.t, s.vd), &|h| (h.t, h.vd)),
                ),
                (
                    "(e) acceleration",
                    "t (s)",
                    "m/s²",
                    lines(&|s| (s.t, s.a), &|h| (h.t, h.a_s)),
                ),
            ])
            .map_err(|e| anyhow::anyhow!("{e}"))?;
            r.p(format!(
                "Case {} ({} change, {:.1} s manoeuvre to t_e, {:.1} s to the lateral settling): {} steps, {} QP solves, {} fallbacks, median QP solve {:.0} µs.",
                example.id,
                example.side.as_str(),
                example.duration(),
                example_window.scenario.steps as f64 * example_window.scenario.dt,
                out.stats.steps,
                out.stats.qp_solves,
                out.stats.fallbacks,
                out.stats.solve_us_median
            ));
            r.figure(
                "fig11_example_plan.svg",
                "Fig. 11 analogue: baseline MPC plan and the quintic reference against the human trajectory",
                svg,
            );
        }
        Err(e) => r.p(format!("The example plan failed: {e}")),
    }

    r.h(
        2,
        "Prior weights: regressors from stage-1 conditions to the CATE",
    );
    let (rmse, search, grid) = (&rep.rmse, &rep.search, &rep.grid);
    r.p(format!(
        "{} training and {} test cases (the paper's 75/25 split), plus {}-fold cross-validation. RMSE of the raw CATE (per unit of T, in units of y); the null model predicts the training mean (no skill). The SVR standardises its target (ε and C in units of the target's standard deviation) and takes C, ε and γ from a 27-point grid by 3-fold cross-validation on the training rows; the support vectors are those of the 75 % fit.",
        rmse.n_train, rmse.n_test, rmse.cv_folds
    ));
    r.table(
        &[
            "treatment",
            "model",
            "split RMSE",
            "CV RMSE",
            "null RMSE",
            "support vectors",
            "tuned",
        ],
        rmse.rows
            .iter()
            .map(|row| {
                vec![
                    format!("`{}`", row.treatment),
                    format!("{:?}", row.model),
                    num(row.split_rmse, 5),
                    match (row.cv_rmse, row.cv_rmse_sd) {
                        (Some(m), Some(sd)) => format!("{} ± {}", num(m, 5), num(sd, 5)),
                        _ => "–".into(),
                    },
                    num(row.null_rmse, 5),
                    row.support_vectors
                        .map_or("–".into(), |n| format!("{n} of {}", rmse.n_train)),
                    row.tuned.clone().unwrap_or_else(|| "–".into()),
                ]
            })
            .collect(),
    );
    r.p(format!(
        "Gains of eq. 41 by grid search on {} validation cases (mean position deviation from the human trajectory): α0 = {}, β0 = {}, deviation {} m (baseline {} m). The trained prior is `prior.json`.",
        search.validation.len(),
        search.alpha0,
        search.beta0,
        num(search.best_deviation, 3),
        search.baseline_deviation.map_or("–".into(), |d| num(d, 3))
    ));
    r.p("The whole deviation surface of the search (m; rows α0, columns β0; (0, 0) is the baseline):");
    let beta_heads: Vec<String> = search
        .beta_grid
        .iter()
        .map(|b| format!("β0 = {b}"))
        .collect();
    let mut heads: Vec<&str> = vec!["α0"];
    heads.extend(beta_heads.iter().map(String::as_str));
    r.table(
        &heads,
        search
            .alpha_grid
            .iter()
            .zip(&search.mean_deviation)
            .map(|(a, row)| {
                std::iter::once(a.to_string())
                    .chain(row.iter().map(|d| d.map_or("–".into(), |d| num(d, 3))))
                    .collect()
            })
            .collect(),
    );
    let z = search
        .improvement_z
        .map_or("–".into(), |z| format!("{z:.2}"));
    match search.grid_minimum {
        Some((a0, b0, dev))
            if search.alpha0 == 0.0 && search.beta0 == 0.0 && (a0, b0) != (0.0, 0.0) =>
        {
            r.p(format!(
                "The grid minimum (α0 = {a0}, β0 = {b0}, {} m) is not below the baseline by more than {} paired standard errors over the validation cases (z = {z}), so the search keeps α0 = β0 = 0: below, the causal-prior planner is the baseline (identical columns), not a failure of the run.",
                num(dev, 3),
                grid.min_improvement_se
            ));
        }
        _ if search.alpha0 == 0.0 && search.beta0 == 0.0 => {
            r.p("The search chose α0 = β0 = 0: every positive gain moved the plans further from the human trajectories, so below the causal-prior planner is the baseline (identical columns), not a failure of the run.");
        }
        _ => {
            r.p(format!(
                "The chosen gains beat the baseline on the validation cases: z = {z} paired standard errors of the per-case difference (−{} or lower required).",
                grid.min_improvement_se
            ));
        }
    }

    let (eval, eval_literal) = (&rep.evaluation, &rep.evaluation_literal);
    planner_section(&mut r, eval, &rep.evaluation_stage2);

    // the causal-prior experiment, per simulated driver behaviour (or on the data set)
    if rep.arms.is_empty() {
        r.h(
            2,
            "Does causal knowledge make plans more human-like? (arms on held-out cases)",
        );
        r.p(format!(
            "Not run: the experiment needs at least {} valid lane changes, the data have {}.",
            cautraj_pipeline::experiment::MIN_CASES,
            ex.lane_changes.len()
        ));
    } else {
        crate::arms::report_section(&mut r, &rep.arms)?;
    }
    if let Some(cl) = &rep.closed_loop {
        crate::closed_loop::report_section(&mut r, &rep.held_out, false, &cl.comparison)?;
    }

    r.h(
        2,
        "Baseline versus causal-prior MPC against the human trajectory (paper Figs. 12–15)",
    );
    r.p(format!(
        "{} held-out cases (not used for the gain search); failures: {:?}. Paired tests over the cases (two-sided). The paper reports a maximum position deviation of 1.2 m (baseline) vs 0.2 m (causal), a mean lateral-speed deviation of 0.3 vs 0.12 m/s and 50 % less yaw variability.",
        eval.n_cases, eval.failures
    ));
    let metric_rows = |e: &cautraj_prior::Evaluation| -> Vec<Vec<String>> {
        e.summary
            .iter()
            .map(|m| {
                let o = |x: Option<f64>| x.map_or("–".into(), |v| num(v, 4));
                vec![
                    m.metric.clone(),
                    m.n.to_string(),
                    o(m.human_mean),
                    num(m.baseline_mean, 4),
                    o(m.causal_mean),
                    o(m.mean_diff),
                    m.causal_lower.map_or("–".into(), |c| c.to_string()),
                    m.sign_test_p.map_or("–".into(), |p| format!("{p:.2e}")),
                ]
            })
            .collect()
    };
    let header = [
        "metric",
        "n",
        "human",
        "baseline mean",
        "causal mean",
        "mean difference",
        "cases causal lower",
        "sign-test p",
    ];
    r.p("Causal target xo = the SV's position shifted by its safe gap (default):");
    r.table(&header, metric_rows(eval));
    r.p("Literal reading of eq. 41 (xo = the SV's own position):");
    r.table(&header, metric_rows(eval_literal));
    for (name, svg) in cautraj_prior::evaluation_figures(eval)? {
        r.figure(&format!("planning_{name}"), planning_caption(&name), svg);
    }

    r.h(2, "Run");
    let mut trows: Vec<Vec<String>> = timings
        .iter()
        .map(|(k, v)| vec![k.to_string(), format!("{v:.2}")])
        .collect();
    trows.push(vec!["total".into(), format!("{total:.2}")]);
    r.table(&["stage", "seconds"], trows);
    let mut parts: Vec<Vec<String>> = Vec::new();
    for d in rep.arms_data.iter().filter(|d| d.simulated.is_some()) {
        parts.push(vec![
            d.behaviour.clone(),
            "simulate the data (read back, extract, true effects)".into(),
            format!("{:.2}", d.simulate_seconds),
        ]);
    }
    for run in &rep.arms {
        let who = match run.rows.first() {
            Some(row) => format!("{}, {} baseline", run.behaviour, row.baseline),
            None => run.behaviour.clone(),
        };
        for (part, secs) in &run.seconds {
            parts.push(vec![who.clone(), part.clone(), format!("{secs:.2}")]);
        }
    }
    if !parts.is_empty() {
        r.p("The causal-prior experiment by part:");
        r.table(&["behaviour", "part", "seconds"], parts);
    }
    r.p(format!(
        "Machine: {} logical cores ({} rayon threads), {} {}.",
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        rayon::current_num_threads(),
        std::env::consts::OS,
        std::env::consts::ARCH
    ));
    Ok(r)
}
