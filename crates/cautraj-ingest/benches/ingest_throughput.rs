//! End-to-end ingest throughput over a folder of highD recordings, both cores:
//! `cargo bench -p cautraj-ingest --bench ingest_throughput -- DIR`
//! (`cautraj simulate --recordings 8 --out DIR` makes such a folder).

use std::time::Instant;

use cautraj_ingest::{ExtractConfig, discover, extract_recording, read_recording};
use rayon::prelude::*;

fn main() {
    // `cargo bench` without a folder (every bench target at once) has nothing to read
    let Some(dir) = std::env::args().filter(|a| a != "--bench").nth(1) else {
        eprintln!("usage: ingest_throughput DIR (skipped)");
        return;
    };
    let files = discover(std::path::Path::new(&dir)).expect("recordings");
    let cfg = ExtractConfig::default();
    let t0 = Instant::now();
    let out: Vec<(usize, usize)> = files
        .par_iter()
        .map(|f| {
            let rec = read_recording(f).expect("readable");
            let ex = extract_recording(&rec, &cfg);
            (rec.rows_read, ex.lane_changes.len())
        })
        .collect();
    let dt = t0.elapsed().as_secs_f64();
    let rows: usize = out.iter().map(|x| x.0).sum();
    let valid: usize = out.iter().map(|x| x.1).sum();
    println!(
        "{} recordings, {rows} rows, {valid} valid lane changes in {dt:.3} s: {:.2} M rows/s",
        files.len(),
        rows as f64 / dt / 1e6
    );
}
