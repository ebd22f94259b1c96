//! The simulator as a [`TrajectorySource`]: road-frame recordings at 5 Hz without files.

use cautraj_core::{
    Carriageway, Direction, Lane, Neighbours, Recording, SourceError, Track, TrajectorySource,
    VehicleState,
};
use rayon::prelude::*;

use crate::config::SimConfig;
use crate::output::SimOutput;

/// Every `DECIMATION`-th frame is kept: 25 Hz → 5 Hz.
pub const DECIMATION: u32 = 5;

/// Road-frame recording at 5 Hz (frames that are multiples of 5, `t = frame / 25`) built
/// from the written highD values exactly as a reader would (docs/FORMATS.md 1.1 normalisation):
/// direction 1 `s = −xc, d = yc`, direction 2 `s = xc, d = −yc`, with neighbour ids.
pub fn to_recording(sim: &SimOutput) -> Recording {
    let fr = sim.frame_rate as f64;
    let mut carriageways = Vec::new();
    let n = sim.upper_markings.len().saturating_sub(1);
    let mut upper = Vec::new();
    for j in 0..n {
        upper.push(Lane {
            id: 2 + j as i32,
            d_right: sim.upper_markings[j],
            d_left: sim.upper_markings[j + 1],
        });
    }
    carriageways.push(Carriageway {
        direction: Direction::Upper,
        lanes: upper,
    });
    let mut lower = Vec::new();
    for k in (0..n).rev() {
        // y in [lower[k], lower[k+1]] → d in [−lower[k+1], −lower[k]]
        lower.push(Lane {
            id: (n as i32 + 3) + k as i32,
            d_right: -sim.lower_markings[k + 1],
            d_left: -sim.lower_markings[k],
        });
    }
    carriageways.push(Carriageway {
        direction: Direction::Lower,
        lanes: lower,
    });
    let tracks = sim
        .tracks
        .iter()
        .filter_map(|t| {
            let up = t.driving_direction == 1;
            let (sx, sy) = if up { (-1.0, 1.0) } else { (1.0, -1.0) };
            let rows: Vec<_> = t
                .rows
                .iter()
                .filter(|r| r.frame % DECIMATION == 0)
                .collect();
            if rows.is_empty() {
                return None;
            }
            let states = rows
                .iter()
                .map(|r| VehicleState {
                    t: r.frame as f64 / fr,
                    s: sx * r.x_centre(),
                    d: sy * r.y_centre(),
                    vs: sx * r.x_velocity,
                    vd: sy * r.y_velocity,
                    a_s: sx * r.x_acceleration,
                    a_d: sy * r.y_acceleration,
                    length: r.width,
                    width: r.height,
                    lane: r.lane_id,
                })
                .collect();
            let neighbours = rows
                .iter()
                .map(|r| Neighbours {
                    preceding: r.preceding_id,
                    following: r.following_id,
                    left_preceding: r.left_preceding_id,
                    left_alongside: r.left_alongside_id,
                    left_following: r.left_following_id,
                    right_preceding: r.right_preceding_id,
                    right_alongside: r.right_alongside_id,
                    right_following: r.right_following_id,
                })
                .collect();
            Some(Track {
                id: t.id,
                class: t.class,
                direction: if up {
                    Direction::Upper
                } else {
                    Direction::Lower
                },
                length: t.length,
                width: t.width,
                states,
                neighbours: Some(neighbours),
            })
        })
        .collect();
    Recording {
        id: sim.rec_id,
        source: "sim".into(),
        frame_rate: fr,
        speed_limit: sim.config.speed_limit,
        carriageways,
        tracks,
        rows_read: sim.num_rows(),
        // the number of the highD files it is written as (`01_tracks.csv`)
        label: format!("{:02}", sim.rec_id),
    }
}

/// Seed of recording `k` (1-based) of a multi-recording run.
pub fn recording_seed(seed: u64, k: u32) -> u64 {
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(k as u64)
}

/// `recordings` simulated recordings (ids 1..=n, seeds from [`recording_seed`]).
#[derive(Debug, Clone)]
pub struct SimSource {
    pub config: SimConfig,
    pub seed: u64,
    pub recordings: u32,
}

impl SimSource {
    /// Simulates all recordings in parallel (results are independent of the thread count).
    /// Keeps every 25 Hz run in memory (about 60 MB per 15 minutes): for many recordings
    /// simulate, write and drop them one at a time instead.
    pub fn simulate_all(&self) -> Result<Vec<SimOutput>, crate::SimError> {
        (1..=self.recordings)
            .into_par_iter()
            .map(|k| crate::simulate_recording(&self.config, recording_seed(self.seed, k), k))
            .collect()
    }
}

impl TrajectorySource for SimSource {
    fn name(&self) -> &str {
        "sim"
    }
    /// Each run is converted right away and dropped: a 15-minute run holds about 60 MB of
    /// 25 Hz rows, its 5 Hz recording a tenth of that.
    fn recordings(&self) -> Result<Vec<Recording>, SourceError> {
        (1..=self.recordings)
            .into_par_iter()
            .map(|k| {
                crate::simulate_recording(&self.config, recording_seed(self.seed, k), k)
                    .map(|sim| to_recording(&sim))
                    .map_err(|e| SourceError::Other(e.to_string()))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn source_yields_one_recording_per_seed_in_order() {
        let src = SimSource {
            config: SimConfig {
                duration_s: 10.0,
                warmup_s: 20.0,
                ..SimConfig::default()
            },
            seed: 5,
            recordings: 3,
        };
        let recs = src.recordings().unwrap();
        assert_eq!(recs.iter().map(|r| r.id).collect::<Vec<_>>(), vec![1, 2, 3]);
        let direct = crate::simulate_recording(&src.config, recording_seed(5, 2), 2).unwrap();
        assert_eq!(recs[1], to_recording(&direct));
        assert_ne!(recs[0].tracks, recs[1].tracks);
        assert!(
            recs.iter()
                .all(|r| r.source == "sim" && r.carriageways.len() == 2)
        );
        let bad = SimSource {
            config: SimConfig {
                lanes: 7,
                ..SimConfig::default()
            },
            seed: 1,
            recordings: 1,
        };
        assert!(bad.recordings().is_err());
    }
}
