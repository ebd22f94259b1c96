//! `cautraj plan`: run the MPC planners, either on one scenario file (MPC benchmark format)
//! or on the lane changes found by `cautraj extract` (`--cases DIR`), compared with the
//! human trajectories.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use cautraj_prior::{EvalConfig, PriorWeights, evaluate_with_progress, write_figures};
use clap::{Args, ValueEnum};

use crate::extract::progress;

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum PlannerKind {
    /// The baseline MPC only.
    Baseline,
    /// The baseline and the causal-prior MPC (needs `--prior`).
    Causal,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum WindowArg {
    /// From t_s to the lateral settling (the whole manoeuvre).
    Settle,
    /// From t_s to t_e (stage 2 only).
    StageTwo,
}

#[derive(Args, Debug)]
pub struct PlanArgs {
    /// Scenario JSON in the MPC benchmark format (formulation, weights, limits, reference).
    #[arg(long, conflicts_with_all = ["cases", "case", "prior"], required_unless_present = "cases")]
    pub scenario: Option<PathBuf>,
    /// Output folder of `cautraj extract` (cases.parquet, trajectories.parquet,
    /// lane_changes.parquet): plan every valid lane change and compare with the human.
    #[arg(long)]
    pub cases: Option<PathBuf>,
    /// Only this case (0-based row of cases.parquet).
    #[arg(long, requires = "cases")]
    pub case: Option<usize>,
    /// Which planners to run on the cases (default: causal with `--prior`, else baseline).
    #[arg(long, value_enum, requires = "cases")]
    pub planner: Option<PlannerKind>,
    /// Trained prior of `cautraj weights` (JSON); needed by the causal planner.
    #[arg(long)]
    pub prior: Option<PathBuf>,
    /// Evaluation settings as JSON (fields of cautraj_prior::EvalConfig).
    #[arg(long, requires = "cases")]
    pub config: Option<PathBuf>,
    /// Where each planning window ends: at the lateral settling (default) or at t_e, the
    /// end of stage 2. Overrides the config file's `window`.
    #[arg(long, value_enum, requires = "cases")]
    pub window: Option<WindowArg>,
    /// With `--scenario`: the planned trajectory CSV (t,x,y,v,yaw,a,delta).
    /// With `--cases`: the output folder (evaluation.json, cases.csv, figures).
    #[arg(long)]
    pub out: PathBuf,
    /// Solver statistics JSON (status, iterations and time per step; `--scenario` only).
    #[arg(long, conflicts_with = "cases")]
    pub stats: Option<PathBuf>,
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(a: &PlanArgs) -> Result<()> {
    match (&a.scenario, &a.cases) {
        (Some(s), None) => run_scenario(s, a),
        (None, Some(dir)) => run_cases(dir, a),
        _ => bail!("give either --scenario FILE or --cases DIR"),
    }
}

fn run_scenario(scenario: &Path, a: &PlanArgs) -> Result<()> {
    let stats = cautraj_mpc::plan_command(scenario, &a.out, a.stats.as_deref())?;
    println!(
        "{} steps, {} QP solves, {} fallbacks, median solve {:.1} µs, median step {:.1} µs; wrote {}",
        stats.steps,
        stats.qp_solves,
        stats.fallbacks,
        stats.solve_us_median,
        stats.step_us_median,
        a.out.display()
    );
    Ok(())
}

/// Loads a prior saved by `cautraj weights` (or `reproduce`).
pub fn load_prior(path: &Path) -> Result<PriorWeights> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not a saved prior", path.display()))
}

fn run_cases(dir: &Path, a: &PlanArgs) -> Result<()> {
    let mut cfg: EvalConfig = crate::load_json(a.config.as_deref(), "evaluation config")?;
    match a.window {
        Some(WindowArg::Settle) => cfg.window = cautraj_mpc::WindowEnd::Settle,
        Some(WindowArg::StageTwo) => cfg.window = cautraj_mpc::WindowEnd::StageTwo,
        None => {}
    }
    let kind = a.planner.unwrap_or(if a.prior.is_some() {
        PlannerKind::Causal
    } else {
        PlannerKind::Baseline
    });
    let prior = match (kind, &a.prior) {
        (PlannerKind::Causal, Some(p)) => Some(load_prior(p)?),
        (PlannerKind::Causal, None) => {
            bail!("--planner causal needs --prior FILE (made by `cautraj weights`)")
        }
        (PlannerKind::Baseline, _) => None,
    };
    let mut cases = cautraj_ingest::read_cases(dir)?;
    let table_path = dir.join("lane_changes.parquet");
    let table = cautraj_ingest::read_table(&table_path)?;
    // the IS metrics with the risk model `extract` computes `y` with by default: the
    // Gaussian field, its lateral margin from the lane width of all the folder's cases
    cfg.risk = Some(cautraj_core::SharedRisk::new(crate::extract::build_risk(
        "gaussian", None, &cases,
    )?));
    if let Some(k) = a.case {
        if k >= cases.len() {
            bail!(
                "--case {k}: {} holds {} cases (0 to {})",
                dir.display(),
                cases.len(),
                cases.len().saturating_sub(1)
            );
        }
        cases = vec![cases.swap_remove(k)];
    }
    if cases.is_empty() {
        bail!("{}: no valid lane changes to plan", dir.display());
    }
    let pb = progress(cases.len() as u64, "planning", a.quiet);
    let eval = evaluate_with_progress(&cases, prior.as_ref(), &table, &cfg, &|| pb.inc(1))?;
    pb.finish_and_clear();
    let figs = write_figures(&a.out, &eval)?;
    let write_text = |name: &str, text: &str| {
        cautraj_ingest::output::write_atomic(&a.out.join(name), |f| {
            std::io::Write::write_all(f, text.as_bytes()).map_err(|e| e.to_string())
        })
    };
    write_text("evaluation.json", &eval.to_json()?)?;
    write_text("cases.csv", &eval.cases_csv())?;
    print!("{}\n{}", eval.planner_markdown(), eval.summary_markdown());
    let f = eval.failures;
    println!(
        "{} cases in {:.2} s; failures: {} invalid, {} baseline, {} causal; plans with solver fallbacks: {} baseline, {} causal",
        eval.n_cases,
        eval.seconds,
        f.invalid_case,
        f.baseline,
        f.causal,
        f.baseline_with_fallbacks,
        f.causal_with_fallbacks
    );
    for c in eval.cases.iter().filter(|c| !c.errors.is_empty()).take(10) {
        println!("  case {} ({}): {}", c.index, c.id, c.errors.join("; "));
    }
    println!(
        "wrote {} (evaluation.json, cases.csv, {} figures)",
        a.out.display(),
        figs.len()
    );
    Ok(())
}
