//! `cautraj effects`: ATE (GPS) and CATE (DML + causal forest) with refuters, from any table
//! with the paper's column names.

use std::path::{Path, PathBuf};

use anyhow::Result;
use cautraj_causal::{Analysis, CausalConfig, analyse_with_progress};
use cautraj_core::FeatureTable;
use clap::Args;

use crate::extract::progress;

#[derive(Args, Debug)]
pub struct EffectsArgs {
    /// Feature table (.parquet or .csv) with the paper's column names and `y`.
    #[arg(long)]
    pub table: PathBuf,
    /// Output folder: effects.json, cate.parquet, cate.csv, graph.dot, graph.mmd.
    #[arg(long)]
    pub out: PathBuf,
    /// Treatments (default: the eight of the paper's Table 3).
    #[arg(long, value_delimiter = ',')]
    pub treatments: Option<Vec<String>>,
    /// Placebo refits per kind (default from the config: 50).
    #[arg(long)]
    pub placebo: Option<usize>,
    /// Settings as JSON (fields of cautraj_causal::CausalConfig).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Adjust for the stage-1 variables only, with the Table 3 gaps at stage 1 as effect
    /// modifiers, instead of the paper's graph (overrides the config's `adjustment` and
    /// `effect_modifiers`; see `CausalConfig::pre_treatment`).
    #[arg(long)]
    pub pre_treatment: bool,
    #[arg(long)]
    pub quiet: bool,
}

pub fn load_config(path: Option<&PathBuf>) -> Result<CausalConfig> {
    crate::load_json(path.map(PathBuf::as_path), "causal config")
}

/// Runs the analysis with a progress bar over treatments.
pub fn run_analysis(
    table: &FeatureTable,
    treatments: &[&str],
    cfg: &CausalConfig,
    quiet: bool,
) -> Result<Analysis> {
    let total = if treatments.is_empty() {
        cautraj_core::table::TREATMENTS.len()
    } else {
        treatments.len()
    };
    let pb = progress(total as u64, "effects", quiet);
    let analysis = analyse_with_progress(table, treatments, cfg, &|p| {
        pb.set_position(p.index as u64);
        pb.set_message(format!("{} {}", p.treatment, p.step));
    })?;
    pb.finish_and_clear();
    Ok(analysis)
}

/// Writes effects.json, cate.parquet / .csv (analysis scale and raw units), graph.dot/.mmd.
pub fn write_analysis(dir: &Path, table: &FeatureTable, analysis: &Analysis) -> Result<()> {
    let write = |name: &str, text: &str| {
        cautraj_ingest::output::write_atomic(&dir.join(name), |f| {
            std::io::Write::write_all(f, text.as_bytes()).map_err(|e| e.to_string())
        })
    };
    write("effects.json", &analysis.to_json()?)?;
    write("graph.dot", &analysis.graph.to_dot())?;
    write("graph.mmd", &analysis.graph.to_mermaid())?;
    let mut cate = FeatureTable::new();
    cate.ids = table.ids.clone();
    for (name, col) in analysis.cate_table(false) {
        cate.push_column(&name, col)?;
    }
    for (name, col) in analysis.cate_table(true) {
        cate.push_column(&format!("{name}_raw"), col)?;
    }
    cautraj_ingest::write_table_parquet(&dir.join("cate.parquet"), &cate)?;
    cautraj_ingest::write_table_csv(&dir.join("cate.csv"), &cate)?;
    Ok(())
}

pub fn print_table(analysis: &Analysis) {
    println!(
        "{:<8} {:>9} {:>21} {:>9} {:>21} {:>8} {:>8}   (scale: {:?})",
        "T", "GPS", "95 % CI", "DML", "95 % CI", "r(T,y)", "plc p", analysis.scale
    );
    for t in &analysis.treatments {
        let p = t.dml.placebo.as_ref().map_or(f64::NAN, |p| p.p_value);
        println!(
            "{:<8} {:>9.4} [{:>9.4},{:>9.4}] {:>9.4} [{:>9.4},{:>9.4}] {:>8.3} {:>8.3}",
            t.treatment,
            t.gps.ate.estimate,
            t.gps.ate.lower,
            t.gps.ate.upper,
            t.dml.ate.estimate,
            t.dml.ate.lower,
            t.dml.ate.upper,
            t.correlation,
            p
        );
    }
    for w in &analysis.warnings {
        println!("warning: {w}");
    }
}

pub fn run(a: &EffectsArgs) -> Result<()> {
    let mut cfg = load_config(a.config.as_ref())?;
    if let Some(n) = a.placebo {
        cfg.refute.placebo = n;
    }
    if a.pre_treatment {
        let pre = CausalConfig::pre_treatment();
        cfg.adjustment = pre.adjustment;
        cfg.effect_modifiers = pre.effect_modifiers;
    }
    let table = cautraj_ingest::read_table(&a.table)?;
    let names: Vec<&str> = a.treatments.iter().flatten().map(String::as_str).collect();
    let analysis = run_analysis(&table, &names, &cfg, a.quiet)?;
    write_analysis(&a.out, &table, &analysis)?;
    print_table(&analysis);
    println!("wrote {}", a.out.join("effects.json").display());
    Ok(())
}
