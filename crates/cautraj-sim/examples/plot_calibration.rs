//! What it teaches: how the simulator is calibrated. It simulates highway traffic and
//! compares the distributions the calibration targets describe with highD recording 01's
//! published statistics, the targets `calibration_table` exposes (docs/SIMULATOR.md).
//!
//! Left: histograms of the mean speed per vehicle, cars and trucks, against normal curves
//! with highD 01's mean and standard deviation. Right: the empirical distribution of the
//! minimum time headway per vehicle, with highD 01's 10 %, 50 % and 90 % quantiles.
//! Arguments: output path, number of 15-minute recordings (default 2), seed (default 1).
//!
//! Run: `cargo run -p cautraj-sim --example plot_calibration -- OUT.svg [recordings] [seed]`
//! (default `target/examples/plot_calibration.svg`).

use std::error::Error;
use std::path::{Path, PathBuf};

use cautraj_sim::{CalibrationRow, SimConfig, SimSource, calibration_table};
use plotters::prelude::*;

fn target(rows: &[CalibrationRow], name: &str) -> Result<f64, Box<dyn Error>> {
    let row = rows.iter().find(|r| r.statistic == name);
    Ok(row.ok_or(format!("no calibration row `{name}`"))?.highd01)
}

fn main() -> Result<(), Box<dyn Error>> {
    let args: Vec<String> = std::env::args().collect();
    let out = PathBuf::from(
        args.get(1)
            .map_or("target/examples/plot_calibration.svg", |s| s),
    );
    let recordings: u32 = args.get(2).map_or(Ok(2), |s| s.parse())?;
    let seed: u64 = args.get(3).map_or(Ok(1), |s| s.parse())?;
    let source = SimSource {
        config: SimConfig::default(),
        seed,
        recordings,
    };
    let sims = source.simulate_all()?;
    let rows = calibration_table(&sims);
    let tracks: Vec<_> = sims.iter().flat_map(|s| s.tracks.iter()).collect();
    let speeds = |truck: bool| -> Vec<f64> {
        let of_class = tracks
            .iter()
            .filter(|t| (t.class_name() == "Truck") == truck);
        of_class.map(|t| t.x_velocity_stats().2).collect()
    };
    let (cars, trucks) = (speeds(false), speeds(true));
    let mut thw: Vec<f64> = tracks
        .iter()
        .map(|t| t.min_thw())
        .filter(|v| *v > 0.0)
        .collect();
    thw.sort_by(f64::total_cmp);

    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1200, 520)).into_drawing_area();
        root.fill(&WHITE)?;
        let (left, right) = root.split_horizontally(620);
        let bin = 1.0;
        let mut hist = ChartBuilder::on(&left)
            .caption("mean speed per vehicle vs highD 01", ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(50)
            .build_cartesian_2d(10.0..50.0, 0.0..0.25)?;
        hist.configure_mesh()
            .x_desc("speed (m/s)")
            .y_desc("density (1/(m/s))")
            .draw()?;
        let classes = [
            (
                "car",
                &cars,
                RGBColor(31, 119, 180),
                "car mean speed (m/s)",
                "car speed sd (m/s)",
            ),
            (
                "truck",
                &trucks,
                RGBColor(255, 127, 14),
                "truck mean speed (m/s)",
                "truck speed sd (m/s)",
            ),
        ];
        for (name, values, colour, mean_row, sd_row) in classes {
            let mut counts = vec![0usize; 40];
            for v in values.iter() {
                let k = ((v - 10.0) / bin).floor();
                if (0.0..40.0).contains(&k) {
                    counts[k as usize] += 1;
                }
            }
            let n = values.len().max(1) as f64;
            hist.draw_series(counts.iter().enumerate().map(|(k, &c)| {
                let x0 = 10.0 + k as f64 * bin;
                Rectangle::new(
                    [(x0, 0.0), (x0 + bin, c as f64 / n / bin)],
                    colour.mix(0.35).filled(),
                )
            }))?
            .label(format!("simulated {name}s ({})", values.len()))
            .legend(move |(x, y)| {
                Rectangle::new([(x, y - 5), (x + 18, y + 5)], colour.mix(0.35).filled())
            });
            let (m, sd) = (target(&rows, mean_row)?, target(&rows, sd_row)?);
            let pdf = |x: f64| {
                (-0.5 * ((x - m) / sd).powi(2)).exp() / (sd * (2.0 * std::f64::consts::PI).sqrt())
            };
            let curve = (0..=200)
                .map(|k| 10.0 + 0.2 * k as f64)
                .map(|x| (x, pdf(x)));
            hist.draw_series(LineSeries::new(curve, colour.stroke_width(2)))?
                .label(format!("highD 01 {name}s: N({m}, {sd}²)"))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                });
        }
        hist.configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;

        let mut cdf = ChartBuilder::on(&right)
            .caption("minimum time headway per vehicle", ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..8.0, 0.0..1.0)?;
        cdf.configure_mesh()
            .x_desc("min THW (s)")
            .y_desc("share of vehicles")
            .draw()?;
        let n = thw.len() as f64;
        let steps = thw
            .iter()
            .enumerate()
            .map(|(i, &v)| (v.min(8.0), (i + 1) as f64 / n));
        cdf.draw_series(LineSeries::new(
            steps,
            RGBColor(44, 160, 44).stroke_width(2),
        ))?
        .label(format!("simulated ({} vehicles)", thw.len()))
        .legend(|(x, y)| {
            PathElement::new(
                vec![(x, y), (x + 18, y)],
                RGBColor(44, 160, 44).stroke_width(2),
            )
        });
        let quantiles = [
            ("min THW 10 % (s)", 0.1),
            ("min THW median (s)", 0.5),
            ("min THW 90 % (s)", 0.9),
        ];
        let mut targets = Vec::new();
        for (row, q) in quantiles {
            targets.push((target(&rows, row)?, q));
        }
        cdf.draw_series(
            targets
                .iter()
                .map(|&p| Cross::new(p, 7, RED.stroke_width(3))),
        )?
        .label("highD 01 quantiles (10 %, 50 %, 90 %)")
        .legend(|(x, y)| Cross::new((x + 9, y), 5, RED.stroke_width(3)));
        cdf.configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
    }
    write_svg(&out, &svg)?;
    println!("wrote {}", out.display());
    for r in rows
        .iter()
        .filter(|r| r.statistic.contains("speed") || r.statistic.contains("THW"))
    {
        println!(
            "  {:<24} highD 01 {:>6.2}  simulated {:>6.2}",
            r.statistic, r.highd01, r.simulated
        );
    }
    Ok(())
}

/// Writes `svg` to `out` atomically (a temporary file beside it, then a rename), creating
/// its folder.
fn write_svg(out: &Path, svg: &str) -> Result<(), Box<dyn Error>> {
    std::fs::create_dir_all(cautraj_io::folder_of(out))?;
    cautraj_io::write_bytes(out, svg.as_bytes())?;
    Ok(())
}
