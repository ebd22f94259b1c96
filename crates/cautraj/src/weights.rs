//! `cautraj weights`: train the prior model (stage-1 conditions → CATE) and save it.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use cautraj_prior::{EvalConfig, GainGrid, PriorConfig, train_prior, tune_gains};
use clap::Args;

#[derive(Args, Debug)]
pub struct WeightsArgs {
    /// Feature table with the stage-1 columns (lane_changes.parquet of `cautraj extract`).
    #[arg(long)]
    pub table: PathBuf,
    /// Output folder of `cautraj effects` (its cate.parquet holds the per-case effects).
    #[arg(long)]
    pub effects: PathBuf,
    /// The trained prior (JSON).
    #[arg(long)]
    pub out: PathBuf,
    /// Prior settings as JSON (fields of cautraj_prior::PriorConfig).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Output folder of `cautraj extract` with the same cases: choose the gains α0, β0 of
    /// eq. 41 by grid search on a validation split, minimising the mean position deviation
    /// of the causal plan from the human trajectory (without it the defaults are kept).
    #[arg(long)]
    pub cases: Option<PathBuf>,
    /// Gain grid as JSON (fields of cautraj_prior::GainGrid; with `--cases`).
    #[arg(long, requires = "cases")]
    pub grid: Option<PathBuf>,
}

pub fn run(a: &WeightsArgs) -> Result<()> {
    let cfg: PriorConfig = crate::load_json(a.config.as_deref(), "prior config")?;
    let table = cautraj_ingest::read_table(&a.table)?;
    let cate_path = a.effects.join("cate.parquet");
    let cate_table = cautraj_ingest::read_table(&cate_path)?;
    if cate_table.nrows() != table.nrows() {
        bail!(
            "{} has {} rows but {} has {}: they must come from the same extraction",
            cate_path.display(),
            cate_table.nrows(),
            a.table.display(),
            table.nrows()
        );
    }
    if !table.ids.is_empty() && table.ids != cate_table.ids {
        bail!(
            "{} and {} list different cases",
            cate_path.display(),
            a.table.display()
        );
    }
    // raw-unit effects, named like `analysis.cate_table(true)`
    let cate: Vec<(String, Vec<f64>)> = cate_table
        .names()
        .iter()
        .filter_map(|n| {
            let base = n.strip_suffix("_raw")?;
            if !base.starts_with("theta_") {
                return None;
            }
            let col = cate_table.column(n).ok()?.to_vec();
            Some((base.to_string(), col))
        })
        .collect();
    if cate.is_empty() {
        bail!("{}: no theta_<T>_raw columns", cate_path.display());
    }
    let (mut prior, rmse) = train_prior(&table, &cate, &cfg)?;
    if let Some(dir) = &a.cases {
        let cases = cautraj_ingest::read_cases(dir)?;
        let grid: GainGrid = crate::load_json(a.grid.as_deref(), "gain grid")?;
        let s = tune_gains(&mut prior, &cases, &table, &EvalConfig::default(), &grid)?;
        println!(
            "gain search on {} validation cases: α0 = {}, β0 = {}, mean position deviation {:.3} m (baseline {})",
            s.validation.len(),
            s.alpha0,
            s.beta0,
            s.best_deviation,
            s.baseline_deviation
                .map_or("n/a".into(), |d| format!("{d:.3} m"))
        );
        if let (Some((a0, b0, dev)), Some(z)) = (s.grid_minimum, s.improvement_z) {
            println!(
                "grid minimum α0 = {a0}, β0 = {b0}, {dev:.3} m: z = {z:.2} paired standard errors against the baseline (−{} or lower required to take it)",
                grid.min_improvement_se
            );
        }
    }
    let json = serde_json::to_vec_pretty(&prior)?;
    cautraj_ingest::output::write_atomic(&a.out, |f| {
        std::io::Write::write_all(f, &json).map_err(|e| e.to_string())
    })
    .with_context(|| format!("{}", a.out.display()))?;
    print!("{}", rmse.to_markdown());
    println!(
        "wrote {} (gains α0 = {}, β0 = {})",
        a.out.display(),
        prior.alpha0,
        prior.beta0
    );
    Ok(())
}
