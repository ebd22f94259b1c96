//! Times the true-effect workload (every valid case x the paper's 8 treatments x ±δ) and
//! prints per-treatment means of a transparent *proxy* outcome: the minimum bumper gap
//! between the LC and FO/FT/BT over stage 3 (1 s after insertion). The real outcome (max
//! interaction strength) needs the risk crate and is composed by the `cautraj` binary.
//! `cargo bench -p cautraj-sim --bench truth_timing -- [recordings] [seed] [delta]
//! [leader-only|reactive]`
use std::time::Instant;

use cautraj_sim::recording::recording_seed;
use cautraj_sim::{
    DriverBehaviour, LaneChangeLogEntry, SimConfig, SimOutput, Treatment, simulate_recording,
    true_effects,
};

fn min_gap(sim: &SimOutput, c: &LaneChangeLogEntry) -> Option<f64> {
    let te = c.insertion_frame?;
    let lc = sim.track(c.vehicle)?;
    let mut best = f64::INFINITY;
    for f in te + 1..=te + 25 {
        let a = lc.row_at(f)?;
        for id in [c.fo, c.ft, c.bt] {
            let b = sim.track(id)?.row_at(f)?;
            let gap = (a.x_centre() - b.x_centre()).abs() - 0.5 * (a.width + b.width);
            best = best.min(gap);
        }
    }
    best.is_finite().then_some(best)
}

fn main() {
    let args: Vec<String> = std::env::args().filter(|a| a != "--bench").collect();
    let n: u32 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(4);
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let delta: f64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(0.5);
    let behaviour: DriverBehaviour = args
        .get(4)
        .map_or(Ok(DriverBehaviour::LeaderOnly), |s| s.parse())
        .expect("behaviour: leader-only or reactive");
    let cfg = SimConfig {
        behaviour,
        ..SimConfig::default()
    };
    let t0 = Instant::now();
    let mut sums = [0.0f64; 8];
    let mut counts = [0usize; 8];
    let mut cases = 0;
    for k in 1..=n {
        let sim = simulate_recording(&cfg, recording_seed(seed, k), k).expect("simulation");
        let valid: Vec<usize> = (0..sim.lane_changes.len())
            .filter(|&i| sim.lane_changes[i].has_all_svs())
            .collect();
        cases += valid.len();
        for e in true_effects(&sim, &valid, &Treatment::PAPER, delta, min_gap) {
            let j = Treatment::PAPER
                .iter()
                .position(|t| t.name() == e.treatment)
                .unwrap_or(0);
            sums[j] += e.effect;
            counts[j] += 1;
        }
    }
    let el = t0.elapsed().as_secs_f64();
    println!(
        "{n} recordings ({} drivers), {cases} valid cases, 16 re-runs each: {el:.1} s wall \
         (simulation included)",
        behaviour.name()
    );
    println!("proxy outcome: min bumper gap LC-SV in stage 3 (m); effect per m/s, delta {delta}");
    for (j, t) in Treatment::PAPER.iter().enumerate() {
        println!(
            "{:>7}: mean effect {:+.3} over {} cases",
            t.name(),
            sums[j] / counts[j].max(1) as f64,
            counts[j]
        );
    }
}
