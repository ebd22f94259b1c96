//! Writes the highD recording the `ingest` criterion bench reads (simulated, seed 1, 15 min,
//! ~1 000 vehicles, ~350 000 track rows) into a folder, so that a peer implementation such
//! as `benches/pandas_peer.py` can read the very same files:
//! `cargo bench -p cautraj-ingest --bench bench_recording -- DIR`.

fn main() {
    // `cargo bench` without a folder (every bench target at once) has nothing to write
    let Some(dir) = std::env::args().filter(|a| a != "--bench").nth(1) else {
        eprintln!("usage: bench_recording DIR (skipped)");
        return;
    };
    let sim = cautraj_sim::simulate_recording(&cautraj_sim::SimConfig::default(), 1, 1)
        .expect("simulation");
    let files = cautraj_sim::write_highd(std::path::Path::new(&dir), 1, &sim).expect("written");
    for f in files {
        println!("{}", f.display());
    }
}
