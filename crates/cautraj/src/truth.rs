//! `cautraj truth`: the true interventional effects of the stage-2 treatments on `y`, by
//! re-running simulated lane changes with one variable shifted; the measurement is
//! [`cautraj_pipeline::truth`], this module parses, prints and writes.

use std::path::PathBuf;

use anyhow::{Result, bail};
use cautraj_pipeline::{Deltas, parse_treatments, truth_table};
use clap::Args;

use crate::extract::Bars;

#[derive(Args, Debug)]
pub struct TruthArgs {
    /// Folder written by `cautraj simulate` (with its XX_simulation.json files).
    #[arg(long)]
    pub sim: PathBuf,
    /// Output table (.parquet or .csv): one row per valid case, one `true_cate_<T>` column
    /// per treatment.
    #[arg(long)]
    pub out: PathBuf,
    /// Treatments (default: the eight of the paper's Table 3).
    #[arg(long, value_delimiter = ',')]
    pub treatments: Option<Vec<String>>,
    /// Shift δ of the longitudinal-speed treatments (m/s).
    #[arg(long, default_value_t = 0.5)]
    pub delta: f64,
    /// Shift δ of the lateral-speed treatments (m/s).
    #[arg(long, default_value_t = 0.1)]
    pub delta_lat: f64,
    /// Interaction-strength field for y.
    #[arg(long, default_value = "gaussian")]
    pub field: String,
    /// Also write how each stage-2 column responds to each treatment (CSV: treatment,
    /// variable, n, mean and standard error of dW/dT over the cases, raw units).
    #[arg(long)]
    pub responses: Option<PathBuf>,
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(a: &TruthArgs) -> Result<()> {
    for (name, d) in [("--delta", a.delta), ("--delta-lat", a.delta_lat)] {
        if !(d.is_finite() && d > 0.0) {
            bail!("{name} must be a positive number");
        }
    }
    let deltas = Deltas {
        long: a.delta,
        lat: a.delta_lat,
    };
    let treatments = parse_treatments(a.treatments.as_deref())?;
    let risk = crate::extract::build_risk(&a.field, None, &[])?;
    let truth = truth_table(&a.sim, &treatments, deltas, &risk, &Bars::new(a.quiet))?;
    let (table, dropped, responses) = (truth.table, truth.dropped, truth.responses);
    if a.out.extension().is_some_and(|e| e == "csv") {
        cautraj_ingest::write_table_csv(&a.out, &table)?;
    } else {
        cautraj_ingest::write_table_parquet(&a.out, &table)?;
    }
    if let Some(p) = &a.responses {
        let csv = responses.to_csv();
        cautraj_ingest::output::write_atomic(p, |f| {
            std::io::Write::write_all(f, csv.as_bytes()).map_err(|e| e.to_string())
        })?;
        println!("wrote {}", p.display());
    }
    println!(
        "{} cases ({dropped} dropped: a re-run could not be evaluated), delta {} m/s, lateral {} m/s",
        table.nrows(),
        a.delta,
        a.delta_lat
    );
    println!("{:<10} {:>12}", "treatment", "true ATE");
    for tr in &treatments {
        let c = table.column(&format!("true_cate_{}", tr.name()))?;
        let m = c.iter().sum::<f64>() / c.len().max(1) as f64;
        println!("{:<10} {:>12.5}", tr.name(), m);
    }
    println!("wrote {}", a.out.display());
    Ok(())
}
