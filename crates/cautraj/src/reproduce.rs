//! `cautraj reproduce`: the paper's pipeline end to end (data → lane changes → y → causal
//! effects → planning) with a report that puts the paper's numbers, ours and — on
//! simulator data — the true interventional effects side by side.

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use cautraj_core::{FeatureTable, table::TREATMENTS};
use cautraj_ingest::{Aggregate, ExtractConfig, Extraction, feature_table, write_outputs};
use cautraj_sim::Treatment;
use clap::Args;

use crate::effects::{run_analysis, write_analysis};
use crate::extract::{build_risk, progress};
use crate::figures::{self, BoxGroup, Line};
use crate::report::{Report, num};
use cautraj_core::Planner;
use cautraj_mpc::{QuinticPlanner, WindowEnd, case_window};
use cautraj_pipeline::{CaseTruth, Responses};
use cautraj_prior::{
    EvalConfig, Evaluation, GainGrid, PlannerRow, PriorConfig, TargetMode, evaluate,
    evaluate_targets, train_prior, tune_gains, write_figures,
};

/// The paper's reported ATEs (Fig. 9 / section III.B.a) and CATE means (Fig. 10).
const PAPER_ATE: [f64; 8] = [1.03, 0.32, 0.84, 0.23, 0.38, -0.15, -0.62, -0.04];
const PAPER_CATE_MEAN: [f64; 8] = [0.56, 0.36, 0.93, 0.12, 1.25, -0.47, -0.2, 0.0];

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

/// Fewest cases the experiment runs on: a behaviour's data with fewer valid lane changes
/// is simulated again (same seeds, more recordings) up to this many.
const MIN_ARMS_CASES: usize = 160;

/// Headline numbers of a run, written to `summary.json` (and pinned by the golden test).
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct Summary {
    pub seed: u64,
    pub quick: bool,
    pub recordings: usize,
    pub candidates: usize,
    pub valid: usize,
    pub rejections: std::collections::BTreeMap<String, usize>,
    pub y_mean: f64,
    pub treatments: Vec<TreatmentSummary>,
    /// Valid cases and DML effects under the paper's and the strict SV rule
    /// ([`crate::sv_rule`]).
    #[serde(default)]
    pub sv_rule: Option<crate::sv_rule::RuleComparison>,
    /// Chosen gains of eq. 41.
    pub alpha0: f64,
    pub beta0: f64,
    /// (metric, baseline mean, causal mean) over the held-out cases.
    pub planning: Vec<(String, f64, Option<f64>)>,
    /// The planner table over the held-out cases, planned to the lateral settling.
    #[serde(default)]
    pub planners: Vec<PlannerRow>,
    /// The same planners with the window ending at `t_e` (stage 2 only).
    #[serde(default)]
    pub planners_stage2: Vec<PlannerRow>,
    /// The causal-prior experiment: every arm, per driver behaviour and information
    /// setting, on its held-out test cases.
    #[serde(default)]
    pub planning_arms: Vec<cautraj_pipeline::PlanningArm>,
}

#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct TreatmentSummary {
    pub treatment: String,
    pub paper_ate: f64,
    pub gps_ate: f64,
    pub dml_ate: f64,
    pub dml_lower: f64,
    pub dml_upper: f64,
    /// NaN (null in JSON) when the data are not simulated.
    pub true_ate: Option<f64>,
    pub cate_r: Option<f64>,
    pub coverage: Option<f64>,
    pub correlation: f64,
    pub gps_placebo_p: f64,
    pub dml_placebo_p: f64,
    /// DML ATE with the pre-treatment adjustment set (stage 1 only, stage-1 effect
    /// modifiers; [`cautraj_causal::CausalConfig::pre_treatment`]).
    pub pre_dml_ate: f64,
    pub pre_dml_lower: f64,
    pub pre_dml_upper: f64,
    pub pre_cate_r: Option<f64>,
    pub pre_coverage: Option<f64>,
    /// DML ATE under the paper-like graph with the cross-vehicle edges of section IV
    /// ([`cautraj_causal::GraphVariant::CrossVehicle`]).
    #[serde(default)]
    pub cross_dml_ate: Option<f64>,
}

/// What the data stage produced.
struct Data {
    source: String,
    extraction: Extraction,
    /// True effects (and stage-2 responses) per case key (recording, lcv, crossing sample),
    /// per treatment.
    truth: Option<HashMap<(u32, u32, i64), Vec<CaseTruth>>>,
    recordings: usize,
    /// The same recordings extracted with the strict SV rule ([`crate::sv_rule`]).
    strict: Extraction,
}

/// The simulated data, rendered as the report's source line.
fn simulated(d: cautraj_pipeline::SimulatedData, seed: u64) -> Data {
    Data {
        source: format!(
            "simulator (default configuration, {} drivers, with an {:.0} m section, {} recordings of {:.0} min, seed {})",
            d.config.behaviour.name(),
            d.config.section_length,
            d.recordings,
            d.config.duration_s / 60.0,
            seed
        ),
        recordings: d.recordings,
        extraction: d.extraction,
        truth: Some(d.truth),
        strict: d.strict,
    }
}

/// A spinner for a stage without countable steps (hidden when quiet).
fn spinner(what: &str, msg: &str, quiet: bool) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let sp = indicatif::ProgressBar::new_spinner();
    sp.set_style(
        indicatif::ProgressStyle::with_template("{prefix:>12} {spinner} {msg} ({elapsed})")
            .expect("valid template"),
    );
    sp.set_prefix(what.to_string());
    sp.set_message(msg.to_string());
    sp.enable_steady_tick(std::time::Duration::from_millis(120));
    sp
}

fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    if a.len() < 2 {
        return f64::NAN;
    }
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma).powi(2);
        sbb += (y - mb).powi(2);
    }
    sab / (saa * sbb).sqrt()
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

/// Means of `y` over `bins` quantile bins of `x` (ranks split into equal runs; ties in
/// rank order): per case (the mean over the *other* cases of its bin, the mean over its
/// whole bin). The leave-one-out mean is an honest prediction of `y` from `x` alone.
fn binned_means(x: &[f64], y: &[f64], bins: usize) -> (Vec<f64>, Vec<f64>) {
    let n = x.len();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
    let (mut loo, mut own) = (vec![f64::NAN; n], vec![f64::NAN; n]);
    for c in order.chunks(n.div_ceil(bins.max(1)).max(1)) {
        let sum: f64 = c.iter().map(|&i| y[i]).sum();
        let m = c.len() as f64;
        for &i in c {
            own[i] = sum / m;
            loo[i] = if c.len() > 1 {
                (sum - y[i]) / (m - 1.0)
            } else {
                f64::NAN
            };
        }
    }
    (loo, own)
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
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

/// The experiment of `cautraj_pipeline::experiment` on every behaviour of
/// `--behaviour` (simulated data), or once on a data set without truth. The main data
/// serve the first behaviour when they have [`MIN_ARMS_CASES`] cases; otherwise, and for
/// the other behaviours, the simulator runs again with the same seeds into `data_<name>`.
fn run_arms_all(
    a: &ReproduceArgs,
    ex: &Extraction,
    table: &FeatureTable,
    truth: Option<&cautraj_pipeline::TruthMap>,
    risk: &dyn cautraj_core::InteractionRisk,
    target: usize,
) -> Result<Vec<cautraj_pipeline::ArmsRun>> {
    let presets: Vec<cautraj_pipeline::ArmSettings> = a
        .baseline
        .presets()
        .into_iter()
        .map(|s| cautraj_pipeline::ArmSettings { seed: a.seed, ..s })
        .collect();
    let bars = crate::extract::Bars::new(a.quiet);
    let mut runs = Vec::new();
    let Some(truth) = truth else {
        if ex.lane_changes.len() < cautraj_pipeline::experiment::MIN_CASES {
            return Ok(runs);
        }
        let none = vec![None; ex.lane_changes.len()];
        let name = a.data.split(':').next().unwrap_or("data");
        for settings in &presets {
            runs.push(cautraj_pipeline::run_arms(
                name,
                &ex.lane_changes,
                table,
                &none,
                risk,
                settings,
                &bars,
            )?);
        }
        return Ok(runs);
    };
    for (k, b) in a.behaviour.behaviours().into_iter().enumerate() {
        let reuse = k == 0 && ex.lane_changes.len() >= MIN_ARMS_CASES;
        let sim = if reuse {
            None
        } else {
            Some(cautraj_pipeline::simulate_data_with(
                &cautraj_sim::SimConfig {
                    behaviour: b,
                    ..cautraj_pipeline::sim_config()
                },
                a.seed,
                target.max(MIN_ARMS_CASES),
                risk,
                &a.out.join(format!("data_{}", b.name())),
                &bars,
            )?)
        };
        let (cases, t, oracle) = match &sim {
            None => (
                &ex.lane_changes,
                table.clone(),
                cautraj_pipeline::oracle_theta(&ex.lane_changes, truth),
            ),
            Some(d) => {
                let cases = &d.extraction.lane_changes;
                (
                    cases,
                    feature_table(cases, Aggregate::Mean, Some(risk)),
                    cautraj_pipeline::oracle_theta(cases, &d.truth),
                )
            }
        };
        for settings in &presets {
            runs.push(cautraj_pipeline::run_arms(
                b.name(),
                cases,
                &t,
                &oracle,
                risk,
                settings,
                &bars,
            )?);
        }
    }
    Ok(runs)
}

pub fn run(a: &ReproduceArgs) -> Result<()> {
    let t_all = Instant::now();
    let mut timings: Vec<(&str, f64)> = Vec::new();
    let target = a.cases.unwrap_or(if a.quick { 100 } else { 880 });
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("{}: cannot create", a.out.display()))?;

    // 1. data
    let t0 = Instant::now();
    let (data, risk) = if a.data == "sim" {
        let risk = cautraj_pipeline::risk_for_simulation(
            &cautraj_risk::RiskConfig::default(),
            &cautraj_pipeline::sim_config(),
        )?;
        let d = cautraj_pipeline::simulate_data_with(
            &cautraj_sim::SimConfig {
                behaviour: a.behaviour.behaviours()[0],
                ..cautraj_pipeline::sim_config()
            },
            a.seed,
            target,
            &risk,
            &a.out.join("data"),
            &crate::extract::Bars::new(a.quiet),
        )?;
        (simulated(d, a.seed), risk)
    } else {
        let ds = cautraj_ingest::Dataset::parse(&a.data).with_context(|| {
            format!(
                "--data must be `sim`, `highd:DIR`, `citysim:DIR`, `ngsim:FILE` or `exid:DIR` (got `{}`)",
                a.data
            )
        })?;
        let ecfg = ExtractConfig::default();
        let mut both = crate::extract::extract_datasets_with(
            std::slice::from_ref(&ds),
            None,
            &[ecfg.clone(), crate::sv_rule::strict(&ecfg)],
            a.quiet,
        )?;
        let (ex, strict) = (both.remove(0), both.remove(0));
        let risk = build_risk("gaussian", None, &ex.lane_changes)?;
        let n = ex.recordings;
        (
            Data {
                source: ds.to_string(),
                extraction: ex,
                truth: None,
                recordings: n,
                strict,
            },
            risk,
        )
    };
    timings.push((
        "data (simulate + read + extract + truth)",
        t0.elapsed().as_secs_f64(),
    ));
    let ex = &data.extraction;
    if ex.lane_changes.len() < 20 {
        bail!(
            "only {} valid lane changes: too few for the causal analysis",
            ex.lane_changes.len()
        );
    }

    // 2. features and y
    let t0 = Instant::now();
    let table = feature_table(&ex.lane_changes, Aggregate::Mean, Some(&risk));
    write_outputs(&a.out.join("extract"), ex, &table, Some(&risk))?;
    timings.push(("features + y + outputs", t0.elapsed().as_secs_f64()));

    // 3. causal effects
    let t0 = Instant::now();
    let mut ccfg = cautraj_causal::CausalConfig {
        seed: a.seed,
        ..Default::default()
    };
    ccfg.refute.placebo = if a.quick { 10 } else { 50 };
    let analysis = run_analysis(&table, &[], &ccfg, a.quiet)?;
    write_analysis(&a.out.join("effects"), &table, &analysis)?;
    timings.push((
        "causal effects (GPS, DML, refuters)",
        t0.elapsed().as_secs_f64(),
    ));
    // the same estimators with the pre-treatment adjustment set, for comparison (no
    // refuters: only the estimates and intervals are reported)
    let t0 = Instant::now();
    let mut pre_cfg = cautraj_causal::CausalConfig {
        seed: a.seed,
        ..cautraj_causal::CausalConfig::pre_treatment()
    };
    pre_cfg.refute.placebo = 0;
    pre_cfg.refute.random_common_cause = 0;
    pre_cfg.refute.subset = 0;
    let pre = run_analysis(&table, &[], &pre_cfg, a.quiet)?;
    write_analysis(&a.out.join("effects_pre_treatment"), &table, &pre)?;
    timings.push((
        "causal effects, pre-treatment adjustment (DML, GPS)",
        t0.elapsed().as_secs_f64(),
    ));
    // the paper-like graph with the cross-vehicle edges of its section IV (no refuters)
    let t0 = Instant::now();
    let cross_cfg = cautraj_causal::CausalConfig {
        graph: cautraj_causal::GraphVariant::CrossVehicle,
        refute: pre_cfg.refute.clone(),
        ..ccfg.clone()
    };
    let cross = run_analysis(&table, &[], &cross_cfg, a.quiet)?;
    write_analysis(&a.out.join("effects_cross_vehicle"), &table, &cross)?;
    timings.push((
        "causal effects, cross-vehicle graph (DML, GPS)",
        t0.elapsed().as_secs_f64(),
    ));
    // the strict surrounding-vehicle rule on the same recordings, for comparison
    let t0 = Instant::now();
    let sv_rule = crate::sv_rule::compare(
        ex.lane_changes.len(),
        &analysis,
        &data.strict,
        &risk,
        &ccfg,
        a.quiet,
    )?;
    timings.push((
        "causal effects, strict SV rule (DML, GPS)",
        t0.elapsed().as_secs_f64(),
    ));

    // truth aligned with the table rows
    let truth_cols: Option<Vec<Vec<f64>>> = data.truth.as_ref().map(|m| {
        (0..TREATMENTS.len())
            .map(|j| {
                table
                    .ids
                    .iter()
                    .map(|id| {
                        m.get(&cautraj_pipeline::case_key(id))
                            .map_or(f64::NAN, |r| r[j].effect)
                    })
                    .collect()
            })
            .collect()
    });
    if let Some(tc) = &truth_cols {
        let mut t = FeatureTable::new();
        t.ids = table.ids.clone();
        for (name, c) in TREATMENTS.iter().zip(tc) {
            t.push_column(&format!("true_cate_{name}"), c.clone())?;
        }
        cautraj_ingest::write_table_csv(&a.out.join("effects/true_effects.csv"), &t)?;
    }
    // how the stage-2 columns respond to each treatment, over the table's cases
    let responses: Option<Responses> = data.truth.as_ref().map(|m| {
        let mut r = Responses::new(&Treatment::PAPER);
        for row in table
            .ids
            .iter()
            .filter_map(|id| m.get(&cautraj_pipeline::case_key(id)))
        {
            for (j, c) in row.iter().enumerate() {
                r.add(j, c);
            }
        }
        r
    });
    if let Some(r) = &responses {
        let csv = r.to_csv();
        cautraj_ingest::output::write_atomic(&a.out.join("effects/stage2_responses.csv"), |f| {
            std::io::Write::write_all(f, csv.as_bytes()).map_err(|e| e.to_string())
        })?;
    }

    // 4. an example plan of the baseline MPC (Fig. 11), the quintic reference beside it
    let t0 = Instant::now();
    let example = ex
        .lane_changes
        .iter()
        .find(|lc| lc.duration() >= 3.0)
        .unwrap_or(&ex.lane_changes[0]);
    let planner = cautraj_mpc::BaselineMpc::new(cautraj_mpc::BaselineConfig::default())?;
    let example_window = case_window(example, WindowEnd::Settle)?;
    let plan = planner.plan_detailed(&example_window.scenario);
    let example_quintic = QuinticPlanner::default()
        .plan(&example_window.scenario)
        .ok();
    timings.push(("example plan", t0.elapsed().as_secs_f64()));

    // 5. prior weights (stage-1 conditions → CATE) and both planners on every case
    let t0 = Instant::now();
    let cate_raw = analysis.cate_table(true);
    let pcfg = PriorConfig {
        seed: a.seed,
        ..PriorConfig::default()
    };
    let sp = spinner("prior", "regressors: split + 5-fold RMSE table", a.quiet);
    let (mut prior, rmse) = train_prior(&table, &cate_raw, &pcfg)?;
    timings.push((
        "prior: regressors (75/25 + 5-fold RMSE table, saved models)",
        t0.elapsed().as_secs_f64(),
    ));
    let t0 = Instant::now();
    sp.set_message("gain search (α0, β0) on the validation split");
    let eval_cfg = EvalConfig::default();
    let grid = GainGrid {
        seed: a.seed,
        ..GainGrid::default()
    };
    let search = tune_gains(&mut prior, &ex.lane_changes, &table, &eval_cfg, &grid)?;
    sp.finish_and_clear();
    let json = serde_json::to_vec_pretty(&prior)?;
    cautraj_ingest::output::write_atomic(&a.out.join("prior.json"), |f| {
        std::io::Write::write_all(f, &json).map_err(|e| e.to_string())
    })?;
    timings.push((
        "prior: gain search (α0, β0 grid on the validation split)",
        t0.elapsed().as_secs_f64(),
    ));
    let t0 = Instant::now();
    let validation: std::collections::HashSet<usize> = search.validation.iter().copied().collect();
    let held: Vec<_> = (0..ex.lane_changes.len())
        .filter(|i| !validation.contains(i))
        .map(|i| ex.lane_changes[i].clone())
        .collect();
    let pb = progress(held.len() as u64, "planning", a.quiet);
    // the baseline is planned once per case for both causal targets
    let mut evals = evaluate_targets(
        &held,
        Some(&prior),
        &table,
        &eval_cfg,
        &[eval_cfg.causal.target, TargetMode::Literal],
        &|| pb.inc(1),
    )?;
    pb.finish_and_clear();
    let eval_literal = evals.pop().context("literal-target evaluation")?;
    let eval = evals.pop().context("default-target evaluation")?;
    // the same cases with the window ending at t_e (the stage-2-only posing)
    let eval_stage2 = evaluate(
        &held,
        None,
        &table,
        &EvalConfig {
            window: WindowEnd::StageTwo,
            keep_traces: false,
            ..eval_cfg.clone()
        },
    )?;
    let eval_dir = a.out.join("planning");
    let fig_paths = write_figures(&eval_dir, &eval)?;
    let write_text = |name: &str, text: &str| {
        cautraj_ingest::output::write_atomic(&eval_dir.join(name), |f| {
            std::io::Write::write_all(f, text.as_bytes()).map_err(|e| e.to_string())
        })
    };
    write_text("evaluation.json", &eval.to_json()?)?;
    write_text("cases.csv", &eval.cases_csv())?;
    write_text("evaluation_literal.json", &eval_literal.to_json()?)?;
    write_text("evaluation_stage2.json", &eval_stage2.to_json()?)?;
    timings.push((
        "planners on every held-out case (two causal targets, stage-2 window)",
        t0.elapsed().as_secs_f64(),
    ));

    // 5. report
    let t0 = Instant::now();
    let mut r = Report::default();
    r.h(1, "cautraj reproduction report");
    r.p(format!(
        "Data: {}. {} valid lane changes. Seed {}. Generated by `cautraj reproduce{}` (cautraj {}).",
        data.source,
        ex.lane_changes.len(),
        a.seed,
        if a.quick { " --quick" } else { "" },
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
            data.recordings.to_string(),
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
    let mut ys = y.to_vec();
    ys.sort_by(f64::total_cmp);
    let q = |p: f64| ys[((ys.len() - 1) as f64 * p).round() as usize];
    r.p(format!(
        "Outcome y (max IS over stage 3): min {}, quartiles {} / {} / {}, max {}, zeros {:.1} %.",
        num(ys[0], 3),
        num(q(0.25), 3),
        num(q(0.5), 3),
        num(q(0.75), 3),
        num(ys[ys.len() - 1], 3),
        100.0 * ys.iter().filter(|v| **v == 0.0).count() as f64 / ys.len() as f64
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
    let mut summary = Summary {
        seed: a.seed,
        quick: a.quick,
        recordings: data.recordings,
        candidates: ex.candidates,
        valid: ex.lane_changes.len(),
        rejections: ex
            .rejection_counts()
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect(),
        y_mean: mean(y),
        treatments: Vec::new(),
        sv_rule: Some(sv_rule.clone()),
        alpha0: prior.alpha0,
        beta0: prior.beta0,
        planning: eval
            .summary
            .iter()
            .map(|m| (m.metric.clone(), m.baseline_mean, m.causal_mean))
            .collect(),
        planners: eval.planners.clone(),
        planners_stage2: eval_stage2.planners.clone(),
        planning_arms: Vec::new(),
    };
    for (j, tname) in TREATMENTS.iter().enumerate() {
        let (Some(te), Some(pe), Some(ce)) =
            (analysis.get(tname), pre.get(tname), cross.get(tname))
        else {
            continue;
        };
        let truth = truth_cols.as_ref().map(|tc| &tc[j]);
        // (true ATE raw, true ATE normalised, Pearson r of θ with the per-case truth,
        // interval coverage of the per-case truth)
        let versus_truth = |te: &cautraj_causal::TreatmentEffects| match truth {
            Some(tc) => {
                let idx: Vec<usize> = (0..tc.len()).filter(|&i| tc[i].is_finite()).collect();
                let tr: Vec<f64> = idx.iter().map(|&i| tc[i]).collect();
                let th: Vec<f64> = idx
                    .iter()
                    .map(|&i| te.cate.theta[i] * te.raw_factor)
                    .collect();
                let (lo, hi): (Vec<f64>, Vec<f64>) = idx
                    .iter()
                    .map(|&i| {
                        let (a, b) = (
                            te.cate.lower[i] * te.raw_factor,
                            te.cate.upper[i] * te.raw_factor,
                        );
                        (a.min(b), a.max(b))
                    })
                    .unzip();
                let cov = idx
                    .iter()
                    .enumerate()
                    .filter(|(k, _)| tr[*k] >= lo[*k] && tr[*k] <= hi[*k])
                    .count() as f64
                    / idx.len().max(1) as f64;
                let tm = mean(&tr);
                (tm, tm / te.raw_factor, pearson(&th, &tr), cov)
            }
            None => (f64::NAN, f64::NAN, f64::NAN, f64::NAN),
        };
        let (truth_raw, truth_norm, r_cate, cover) = versus_truth(te);
        let (_, _, pre_r, pre_cover) = versus_truth(pe);
        let pl = |p: &Option<cautraj_causal::refute::PlaceboSummary>| {
            p.as_ref().map_or(f64::NAN, |p| p.p_value)
        };
        let known = truth.is_some();
        summary.treatments.push(TreatmentSummary {
            treatment: tname.to_string(),
            paper_ate: PAPER_ATE[j],
            gps_ate: te.gps.ate.estimate,
            dml_ate: te.dml.ate.estimate,
            dml_lower: te.dml.ate.lower,
            dml_upper: te.dml.ate.upper,
            true_ate: known.then_some(truth_norm),
            cate_r: known.then_some(r_cate),
            coverage: known.then_some(cover),
            correlation: te.correlation,
            gps_placebo_p: pl(&te.gps.placebo),
            dml_placebo_p: pl(&te.dml.placebo),
            pre_dml_ate: pe.dml.ate.estimate,
            pre_dml_lower: pe.dml.ate.lower,
            pre_dml_upper: pe.dml.ate.upper,
            pre_cate_r: known.then_some(pre_r),
            pre_coverage: known.then_some(pre_cover),
            cross_dml_ate: Some(ce.dml.ate.estimate),
        });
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
        // what an effect of X alone can reach: the truth's own binned mean on X
        let (ceiling, r_binned) = match (truth, te.x.first().and_then(|c| table.column(c).ok())) {
            (Some(tc), Some(x)) => {
                let idx: Vec<usize> = (0..tc.len())
                    .filter(|&i| tc[i].is_finite() && x[i].is_finite())
                    .collect();
                let xs: Vec<f64> = idx.iter().map(|&i| x[i]).collect();
                let tr: Vec<f64> = idx.iter().map(|&i| tc[i]).collect();
                let th: Vec<f64> = idx.iter().map(|&i| te.cate.theta[i]).collect();
                let (loo, own) = binned_means(&xs, &tr, 10);
                (pearson(&loo, &tr), pearson(&th, &own))
            }
            _ => (f64::NAN, f64::NAN),
        };
        cate_rows.push(vec![
            format!("`{tname}`"),
            num(PAPER_CATE_MEAN[j], 2),
            num(mean(&te.cate.theta), 3),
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
    if truth_cols.is_none() {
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
    crate::sv_rule::section(&mut r, &sv_rule);
    if let Some(resp) = &responses {
        response_section(&mut r, resp, &analysis);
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
    if truth_cols.is_some() {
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
    match &plan {
        Ok(out) => {
            let human = &example_window.human;
            let p = &out.plan.steps;
            let q: &[cautraj_core::PlanStep] = example_quintic.as_ref().map_or(&[], |q| &q.steps);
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

    planner_section(&mut r, &eval, &eval_stage2);

    // the causal-prior experiment, per simulated driver behaviour (or on the data set)
    let t_arms = Instant::now();
    let arm_runs = run_arms_all(a, ex, &table, data.truth.as_ref(), &risk, target)?;
    summary.planning_arms = arm_runs.iter().flat_map(|r| r.rows.clone()).collect();
    if arm_runs.is_empty() {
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
        crate::arms::report_section(&mut r, &a.out.join("planning"), &arm_runs)?;
    }
    let arms_s = t_arms.elapsed().as_secs_f64();
    timings.push(("causal-prior experiment (arms per behaviour)", arms_s));

    if a.closed_loop {
        let cl_settings = cautraj_pipeline::closed_loop::ClosedLoopSettings {
            causal: eval_cfg.causal.clone(),
            quintic: eval_cfg.quintic,
            window: eval_cfg.window,
            ..Default::default()
        };
        let cl = crate::closed_loop::report_section(
            &mut r,
            &a.out.join("closed_loop"),
            &held,
            None,
            &table,
            Some(&prior),
            &risk,
            &cl_settings,
            a.quiet,
        )?;
        timings.push(("closed loop: replay, baseline, causal, quintic", cl.seconds));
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
    r.table(&header, metric_rows(&eval));
    r.p("Literal reading of eq. 41 (xo = the SV's own position):");
    r.table(&header, metric_rows(&eval_literal));
    for p in &fig_paths {
        if let (Some(name), Ok(svg)) = (
            p.file_name().and_then(|n| n.to_str()),
            std::fs::read_to_string(p),
        ) {
            let caption = if name.contains("pooled") {
                "Fig. 12 analogue: deviations from the human trajectory over all samples of all held-out cases pooled (as the paper plots them)"
            } else if name.contains("box") {
                "Deviations from the human trajectory, one value per case (maximum and mean over the case)"
            } else if name.contains("best") {
                "Figs. 13–15 analogue: the case with the smallest maximum position deviation of the baseline"
            } else if name.contains("median") {
                "Figs. 13–15 analogue: the case with the median maximum position deviation of the baseline"
            } else {
                "Figs. 13–15 analogue: the case with the largest maximum position deviation of the baseline"
            };
            r.figure(&format!("planning_{name}"), caption, svg);
        }
    }

    // the report's own time, without the experiment and the closed loop run inside it
    let inside: f64 = timings
        .iter()
        .filter(|(k, _)| k.starts_with("causal-prior experiment") || k.starts_with("closed loop"))
        .map(|(_, v)| v)
        .sum();
    timings.push(("report", t0.elapsed().as_secs_f64() - inside));
    r.h(2, "Run");
    let mut trows: Vec<Vec<String>> = timings
        .iter()
        .map(|(k, v)| vec![k.to_string(), format!("{v:.2}")])
        .collect();
    trows.push(vec![
        "total".into(),
        format!("{:.2}", t_all.elapsed().as_secs_f64()),
    ]);
    r.table(&["stage", "seconds"], trows);
    r.p(format!(
        "Machine: {} logical cores ({} rayon threads), {} {}.",
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        rayon::current_num_threads(),
        std::env::consts::OS,
        std::env::consts::ARCH
    ));
    r.write(&a.out)?;
    let json = serde_json::to_vec_pretty(&summary)?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binned_means_are_per_quantile_bin_and_leave_one_out() {
        // x out of order; two bins of three: {0, 1, 2} and {3, 4, 5} by x
        let x = [5.0, 0.0, 4.0, 1.0, 3.0, 2.0];
        let y = [6.0, 1.0, 5.0, 2.0, 4.0, 3.0];
        let (loo, own) = binned_means(&x, &y, 2);
        // low bin: y 1, 2, 3 (mean 2); high bin: y 4, 5, 6 (mean 5)
        assert_eq!(own, vec![5.0, 2.0, 5.0, 2.0, 5.0, 2.0]);
        // leave one out: the mean of the other two of the bin
        assert_eq!(loo, vec![4.5, 2.5, 5.0, 2.0, 5.5, 1.5]);
        // a y that depends on x only through its bin has a leave-one-out r near 1 ...
        let x: Vec<f64> = (0..200).map(|i| i as f64).collect();
        let y: Vec<f64> = x
            .iter()
            .map(|v| (v / 20.0).floor() + 0.01 * (v * 7.3).sin())
            .collect();
        let (loo, _) = binned_means(&x, &y, 10);
        assert!(pearson(&loo, &y) > 0.99);
        // ... and pure noise one near 0 (leave one out does not reward overfitting)
        let noise: Vec<f64> = x
            .iter()
            .map(|v| (v * 12.9898).sin() * 43758.5453 % 1.0)
            .collect();
        let (loo, own) = binned_means(&x, &noise, 10);
        assert!(pearson(&loo, &noise) < 0.15, "{}", pearson(&loo, &noise));
        assert!(pearson(&own, &noise) > pearson(&loo, &noise));
    }
}
