//! Rows per second of each reader (highD, CitySim, NGSIM combined CSV and text file,
//! exiD) on files the simulator writes from one recording (5 simulated minutes, 420 m,
//! both carriageways), read + road frame + neighbours, without extraction.

use cautraj_ingest::{
    CitysimOptions, ExidFiles, HighdFiles, NgsimOptions, read_citysim, read_exid, read_ngsim,
    read_recording,
};
use cautraj_sim::{
    CitysimLayout, ExidLayout, SimConfig, simulate_recording, to_ngsim_csv, to_ngsim_txt,
    write_citysim_with, write_exid, write_highd,
};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let cfg = SimConfig {
        duration_s: 300.0,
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
    let hf = HighdFiles::in_dir(d, 1);
    let ef = ExidFiles::in_dir(&d.join("exid"), 1);
    let rows = |r: usize| Throughput::Elements(r as u64);
    let mut g = c.benchmark_group("readers");
    g.sample_size(10);
    g.throughput(rows(read_recording(&hf).unwrap().rows_read));
    g.bench_function("highd", |b| b.iter(|| read_recording(&hf).unwrap()));
    let o = CitysimOptions::default();
    g.throughput(rows(read_citysim(&cs, 1, &o).unwrap().rows_read));
    g.bench_function("citysim", |b| b.iter(|| read_citysim(&cs, 1, &o).unwrap()));
    let o = NgsimOptions::default();
    let n: usize = read_ngsim(&ng, 1, &o)
        .unwrap()
        .iter()
        .map(|r| r.rows_read)
        .sum();
    g.throughput(rows(n));
    g.bench_function("ngsim csv", |b| b.iter(|| read_ngsim(&ng, 1, &o).unwrap()));
    let n: usize = read_ngsim(&txt, 1, &o)
        .unwrap()
        .iter()
        .map(|r| r.rows_read)
        .sum();
    g.throughput(rows(n));
    g.bench_function("ngsim txt", |b| b.iter(|| read_ngsim(&txt, 1, &o).unwrap()));
    g.throughput(rows(read_exid(&ef).unwrap().rows_read));
    g.bench_function("exid", |b| b.iter(|| read_exid(&ef).unwrap()));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
