//! What it teaches: how the potential-field reference path is chosen (paper eqs. 26–28).
//! The lattice search builds candidate lane changes (minimum-jerk quintics of several
//! lateral durations, end offsets and end speeds), scores each on the risk field of the
//! surrounding vehicles (the potential of cautraj-risk's default `InteractionStrength`, a `GaussianField`, eq. 26) plus the attraction to the
//! destination (eq. 27) and a comfort term, and takes the valley of `E_sum` (eq. 28).
//!
//! The figure shows the field of the surrounding vehicles at mid-window as a heat map, with
//! their boxes at that time, every candidate of the default lattice (grey when clear, red
//! when it meets a vehicle's box) and the chosen reference. Each candidate is the lattice
//! path of a one-candidate lattice, so only the public API is used.
//!
//! Run: `cargo run -p cautraj-mpc --example plot_reference -- OUT.svg`
//! (default `target/examples/plot_reference.svg`).

use std::error::Error;
use std::path::{Path, PathBuf};

use cautraj_core::InteractionRisk;
use cautraj_mpc::example::left_lane_change;
use cautraj_mpc::reference::{lattice_path, state_at};
use cautraj_mpc::{LatticeConfig, ReferencePath};
use cautraj_risk::InteractionStrength;
use plotters::prelude::*;

fn main() -> Result<(), Box<dyn Error>> {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "target/examples/plot_reference.svg".into()),
    );
    // an FT 30 m ahead: close enough for its field to shape the choice
    let sc = left_lane_change(30, 30.0);
    let field = InteractionStrength::default();
    let cfg = LatticeConfig::default();
    let chosen = lattice_path(&sc, &cfg, &field)?;
    let mut candidates: Vec<ReferencePath> = Vec::new();
    for &f in &cfg.duration_fractions {
        for &dd in &cfg.lateral_offsets {
            for &ds in &cfg.longitudinal_offsets {
                for &dv in &cfg.speed_offsets {
                    let one = LatticeConfig {
                        duration_fractions: vec![f],
                        lateral_offsets: vec![dd],
                        longitudinal_offsets: vec![ds],
                        speed_offsets: vec![dv],
                        ..cfg.clone()
                    };
                    candidates.push(lattice_path(&sc, &one, &field)?);
                }
            }
        }
    }
    let t_mid = sc.ego.t + 0.5 * sc.steps as f64 * sc.dt;
    let svs: Vec<_> = sc
        .surrounding
        .iter()
        .map(|sv| state_at(&sv.states, t_mid))
        .collect();
    let (s_range, d_range) = ((-20.0, 220.0), sc.road_edges);
    let (ns, nd) = (120, 30);
    let (cs, cd) = (
        (s_range.1 - s_range.0) / ns as f64,
        (d_range.1 - d_range.0) / nd as f64,
    );
    let mut cells = Vec::with_capacity(ns * nd);
    for a in 0..ns {
        for b in 0..nd {
            let (s, d) = (
                s_range.0 + (a as f64 + 0.5) * cs,
                d_range.0 + (b as f64 + 0.5) * cd,
            );
            cells.push((
                s,
                d,
                svs.iter().map(|v| field.potential(v, s, d)).sum::<f64>(),
            ));
        }
    }
    let peak = cells.iter().map(|c| c.2).fold(f64::MIN_POSITIVE, f64::max);

    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1200, 520)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!("lattice reference (eqs. 26-28): {} candidates over the risk field at t = {t_mid:.1} s", candidates.len()),
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(50)
            .build_cartesian_2d(s_range.0..s_range.1, d_range.0..d_range.1)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("s (m)")
            .y_desc("d (m)")
            .draw()?;
        chart.draw_series(cells.iter().map(|&(s, d, e)| {
            let u = (e / peak).sqrt().clamp(0.0, 1.0);
            let shade = |lo: f64, hi: f64| (lo + (hi - lo) * u) as u8;
            let colour = RGBColor(shade(255.0, 250.0), shade(255.0, 140.0), shade(255.0, 0.0));
            Rectangle::new(
                [(s - 0.5 * cs, d - 0.5 * cd), (s + 0.5 * cs, d + 0.5 * cd)],
                colour.filled(),
            )
        }))?;
        for v in &svs {
            let body = [
                (v.s - 0.5 * v.length, v.d - 0.5 * v.width),
                (v.s + 0.5 * v.length, v.d + 0.5 * v.width),
            ];
            chart.draw_series(std::iter::once(Rectangle::new(body, BLACK.filled())))?;
        }
        let grey = RGBColor(90, 90, 90).mix(0.5);
        let red = RGBColor(214, 39, 40).mix(0.6);
        for (k, p) in candidates.iter().enumerate() {
            let style = if p.collision_free {
                grey.stroke_width(1)
            } else {
                red.stroke_width(1)
            };
            let line =
                chart.draw_series(LineSeries::new(p.knots().iter().map(|k| (k.x, k.y)), style))?;
            if k == 0 {
                line.label("candidate (grey clear, red blocked)")
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], grey.stroke_width(2))
                    });
            }
        }
        let blue = RGBColor(31, 119, 180);
        chart
            .draw_series(LineSeries::new(
                chosen.knots().iter().map(|k| (k.x, k.y)),
                blue.stroke_width(4),
            ))?
            .label("chosen reference (least cost)")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], blue.stroke_width(4))
            });
        chart
            .draw_series(std::iter::once(Cross::new(
                sc.destination,
                8,
                BLACK.stroke_width(3),
            )))?
            .label("destination")
            .legend(|(x, y)| Cross::new((x + 9, y), 5, BLACK.stroke_width(3)));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
    }
    write_svg(&out, &svg)?;
    let blocked = candidates.iter().filter(|p| !p.collision_free).count();
    println!(
        "wrote {}: {} candidates, {blocked} blocked; chosen path {:.1} m long, collision-free {}",
        out.display(),
        candidates.len(),
        chosen.length(),
        chosen.collision_free
    );
    Ok(())
}

/// Writes `svg` to `out` atomically (a temporary file beside it, then a rename), creating
/// its folder.
fn write_svg(out: &Path, svg: &str) -> Result<(), Box<dyn Error>> {
    std::fs::create_dir_all(cautraj_io::folder_of(out))?;
    cautraj_io::write_bytes(out, svg.as_bytes())?;
    Ok(())
}
