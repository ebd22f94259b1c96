//! Wall and CPU time of the causal stage's speed targets, with the machine's load average:
//!
//! 1. the whole eight-treatment analysis of the 880-row benchmark table with the default
//!    settings (GPS + bootstrap B = 200 + 2 × 50 placebo refits, DML forest + intervals +
//!    2 × 50 placebo refits, one random-common-cause and one data-subset refit);
//! 2. the same without the random-common-cause and data-subset refits (the components the
//!    9 s target lists);
//! 3. one forest DML fit (cross-fitted GBM nuisances, R-loss-tuned causal forest, OOB
//!    intervals) at 10 000 rows of synthetic partially linear data.
//!
//! `cargo bench -p cautraj-causal --bench timing -- [repeats]`

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Instant;

use cautraj_causal::analysis::NuisanceConfig;
use cautraj_causal::{CausalConfig, DmlEstimator, analyse, synthetic};
use cautraj_core::EffectEstimator;

/// Process CPU time (user + system) in seconds, from /proc (Linux; 0 elsewhere).
fn cpu_seconds() -> f64 {
    let Ok(s) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    let f: Vec<&str> = s
        .rsplit(')')
        .next()
        .unwrap_or("")
        .split_whitespace()
        .collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}

fn load() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

fn timed<T>(what: &str, f: impl Fn() -> T, repeats: usize) {
    let mut walls = Vec::new();
    for _ in 0..repeats {
        let (l, c0, t0) = (load(), cpu_seconds(), Instant::now());
        std::hint::black_box(f());
        let (wall, cpu) = (t0.elapsed().as_secs_f64(), cpu_seconds() - c0);
        println!("{what}: {wall:.2} s wall, {cpu:.2} s CPU (load average before: {l})");
        walls.push(wall);
    }
    walls.sort_by(f64::total_cmp);
    println!("{what}: best {:.2} s of {repeats}", walls[0]);
}

fn main() {
    let repeats: usize = std::env::args()
        .filter(|a| a != "--bench")
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    println!("rayon threads: {}", rayon::current_num_threads());
    let table = common::read_table(&common::fixture("benchmark_n880.csv"));
    let cfg = CausalConfig::default();
    timed(
        "880 rows, 8 treatments, default refuters",
        || analyse(&table, &[], &cfg).expect("analysis"),
        repeats,
    );
    let mut lean = CausalConfig::default();
    lean.refute.random_common_cause = 0;
    lean.refute.subset = 0;
    timed(
        "880 rows, 8 treatments, GPS+bootstrap+placebo, DML+intervals+placebo",
        || analyse(&table, &[], &lean).expect("analysis"),
        repeats,
    );
    let (problem, _) = synthetic::partially_linear(10_000, 10, 1);
    let est = DmlEstimator {
        nuisance: NuisanceConfig::default(),
        ..DmlEstimator::default()
    };
    timed(
        "10 000 rows, one forest DML fit",
        || est.estimate(&problem).expect("fit"),
        repeats,
    );
}
