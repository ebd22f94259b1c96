//! Rough rows-per-second of each reader in the profile the tests run in (ignored by
//! default; `cargo test -p cautraj-ingest --test throughput -- --ignored --nocapture`).
//! The criterion bench `benches/readers.rs` measures the same in the bench profile.

use std::time::Instant;

use cautraj_ingest::{
    CitysimOptions, ExidFiles, HighdFiles, NgsimOptions, read_citysim, read_exid, read_ngsim,
    read_recording,
};
use cautraj_sim::{
    CitysimLayout, ExidLayout, SimConfig, simulate_recording, to_ngsim_csv, to_ngsim_txt,
    write_citysim_with, write_exid, write_highd,
};

#[test]
#[ignore]
fn rows_per_second() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = SimConfig {
        duration_s: 120.0,
        ..SimConfig::default()
    };
    let sim = simulate_recording(&cfg, 1, 1).unwrap();
    let d = dir.path();
    write_highd(d, 1, &sim).unwrap();
    let cs = write_citysim_with(&d.join("cs"), "Sim-01", &sim, &CitysimLayout::default()).unwrap();
    let ng = d.join("ngsim.csv");
    std::fs::write(&ng, to_ngsim_csv(&sim, 0)).unwrap();
    let txt = d.join("trajectories.txt");
    std::fs::write(&txt, to_ngsim_txt(&sim, 2, 0)).unwrap();
    write_exid(&d.join("exid"), 1, &sim, &ExidLayout::default()).unwrap();
    let time = |name: &str, f: &dyn Fn() -> usize| {
        f(); // warm the page cache
        let reps = 3;
        let t0 = Instant::now();
        let mut rows = 0;
        for _ in 0..reps {
            rows = f();
        }
        let dt = t0.elapsed().as_secs_f64() / reps as f64;
        println!(
            "{name:<10} {rows:>8} rows  {:>10.0} rows/s",
            rows as f64 / dt
        );
    };
    let hf = HighdFiles::in_dir(d, 1);
    time("highd", &|| read_recording(&hf).unwrap().rows_read);
    time("citysim", &|| {
        read_citysim(&cs, 1, &CitysimOptions::default())
            .unwrap()
            .rows_read
    });
    time("ngsim csv", &|| {
        read_ngsim(&ng, 1, &NgsimOptions::default())
            .unwrap()
            .iter()
            .map(|r| r.rows_read)
            .sum()
    });
    time("ngsim txt", &|| {
        read_ngsim(&txt, 1, &NgsimOptions::default())
            .unwrap()
            .iter()
            .map(|r| r.rows_read)
            .sum()
    });
    let ef = ExidFiles::in_dir(&d.join("exid"), 1);
    time("exid", &|| read_exid(&ef).unwrap().rows_read);
}
