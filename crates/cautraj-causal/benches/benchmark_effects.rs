//! Timed run of the whole eight-treatment analysis on the 880-row benchmark table, with
//! the accuracy table against the known truth.
//!
//! `cargo bench -p cautraj-causal --bench benchmark_effects`

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Instant;

use std::sync::Mutex;

use cautraj_causal::{CausalConfig, analyse_with_progress};
use cautraj_core::table::TREATMENTS;

fn main() {
    let table = common::read_table(&common::fixture("benchmark_n880.csv"));
    let truth = common::true_ates();
    let mut cfg = CausalConfig::default();
    if let Ok(path) = std::env::var("CAUSAL_CONFIG") {
        cfg = serde_json::from_str(&std::fs::read_to_string(path).expect("config"))
            .expect("config json");
    }
    let t0 = Instant::now();
    let steps: Mutex<Vec<(usize, &'static str, Instant)>> = Mutex::new(Vec::new());
    let a = analyse_with_progress(&table, &[], &cfg, &|p| {
        steps
            .lock()
            .unwrap()
            .push((p.index, p.step, Instant::now()))
    })
    .expect("analysis");
    let secs = t0.elapsed().as_secs_f64();
    // treatments run in parallel: step durations are taken within each treatment's own
    // sequence of progress calls (wall time of that step, summed over treatments)
    let steps = steps.into_inner().unwrap();
    let mut per_step: std::collections::BTreeMap<&str, f64> = Default::default();
    for k in 0..TREATMENTS.len() {
        let mine: Vec<_> = steps.iter().filter(|s| s.0 == k).collect();
        for w in mine.windows(2) {
            *per_step.entry(w[0].1).or_default() += (w[1].2 - w[0].2).as_secs_f64();
        }
    }
    println!("wall time per step, summed over treatments (they overlap): {per_step:.2?}");
    println!(
        "whole eight-treatment analysis, {} rows: {secs:.2} s (threads: {})",
        a.n_rows,
        rayon::current_num_threads()
    );
    println!(
        "{:8} {:>9} {:>9} {:>9} {:>21} {:>6} {:>6} {:>6} {:>6} {:>5} {:>5}",
        "T",
        "truth",
        "GPS",
        "DML",
        "DML 95% interval",
        "r",
        "cover",
        "pGPS",
        "pDML",
        "leaf",
        "frac"
    );
    for t in TREATMENTS {
        let e = a.get(t).expect("treatment");
        let tc = table
            .column(&format!("true_cate_{t}"))
            .expect("truth column");
        let f = e.raw_factor;
        let theta: Vec<f64> = e.cate.theta.iter().map(|v| v * f).collect();
        let lo: Vec<f64> = e.cate.lower.iter().map(|v| v * f).collect();
        let hi: Vec<f64> = e.cate.upper.iter().map(|v| v * f).collect();
        let r = cautraj_causal::linalg::pearson(&theta, tc);
        let cov = (0..tc.len())
            .filter(|&i| lo[i].min(hi[i]) <= tc[i] && tc[i] <= lo[i].max(hi[i]))
            .count() as f64
            / tc.len() as f64;
        println!(
            "{:8} {:>9.5} {:>9.5} {:>9.5} [{:>9.5},{:>9.5}] {:>6.3} {:>6.3} {:>6.3} {:>6.3} {:>5} {:>5}",
            t,
            truth[t],
            e.gps.ate_raw.estimate,
            e.dml.ate_raw.estimate,
            e.dml.ate_raw.lower,
            e.dml.ate_raw.upper,
            r,
            cov,
            e.gps.placebo.as_ref().map_or(f64::NAN, |p| p.p_value),
            e.dml.placebo.as_ref().map_or(f64::NAN, |p| p.p_value),
            e.dml.min_leaf.unwrap_or(0),
            e.dml.sample_fraction.unwrap_or(0.0),
        );
        // coverage by quintile of the (first) effect modifier: bias shows at the edges
        if let Some(x) = e.x.first().and_then(|m| table.column(m).ok()) {
            let mut order: Vec<usize> = (0..x.len()).collect();
            order.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
            let q: Vec<String> = order
                .chunks(order.len().div_ceil(5))
                .map(|c| {
                    let hit = c
                        .iter()
                        .filter(|&&i| lo[i].min(hi[i]) <= tc[i] && tc[i] <= lo[i].max(hi[i]))
                        .count();
                    format!("{:.2}", hit as f64 / c.len() as f64)
                })
                .collect();
            println!(
                "         coverage by quintile of {}: {}",
                e.x[0],
                q.join(" ")
            );
        }
        println!(
            "         r2 y {:.3} r2 t {:.3}  corr {:+.3}  rcc max Δ/se {:.2}  subset max Δ/se {:.2}  {}",
            e.dml.r2_outcome,
            e.dml.r2_treatment,
            e.correlation,
            e.dml
                .random_common_cause
                .as_ref()
                .map_or(0.0, |s| s.max_change_in_se),
            e.dml.subset.as_ref().map_or(0.0, |s| s.max_change_in_se),
            e.dml.method,
        );
    }
    for w in &a.warnings {
        println!("warning: {w}");
    }
}
