//! Writes the highD recording the `ingest` criterion bench reads (simulated, seed 1, 15 min,
//! ~1 000 vehicles, ~350 000 track rows) into a folder, so that a peer implementation such
//! as `benches/pandas_peer.py` can read the very same files:
//! `cargo bench -p cautraj-ingest --bench bench_recording -- DIR [N]`. With `N`, recordings
//! 1 to N (seed k for recording k; recording 1 is the bench's) for a comparison over
//! several recordings.

fn main() {
    // `cargo bench` without a folder (every bench target at once) has nothing to write
    let args: Vec<String> = std::env::args().filter(|a| a != "--bench").collect();
    let Some(dir) = args.get(1) else {
        eprintln!("usage: bench_recording DIR [N] (skipped)");
        return;
    };
    let n: u32 = args
        .get(2)
        .map_or(1, |a| a.parse().expect("N, a number of recordings"));
    for k in 1..=n {
        let sim = cautraj_sim::simulate_recording(&cautraj_sim::SimConfig::default(), k.into(), k)
            .expect("simulation");
        let files = cautraj_sim::write_highd(std::path::Path::new(dir), k, &sim).expect("written");
        for f in files {
            println!("{}", f.display());
        }
    }
}
