//! What it teaches: the interaction strength `IS_ij = ROL_ij (RE_i + RE_j) / 2` (paper
//! eqs. 1–4) of two vehicles, and the outcome `y` it defines on a lane change.
//!
//! Top: IS between an LCV at (0, 0) driving at 25 m/s and a second car at 22 m/s placed at
//! every (s, d) of a grid, as a heat map, with the LCV's influence region `R_i` (eq. 2's
//! rectangles come from `Field::region`). IS is zero where the regions do not overlap and
//! grows with the overlap share ROL and the potential shares RE_i, RE_j inside it.
//! Bottom: IS of the LCV against FO, FT and BT over a synthetic left lane change; `y` is
//! the maximum over stage 3 (the shaded window after `t_e`).
//!
//! Run: `cargo run -p cautraj-risk --example plot_interaction -- OUT.svg`
//! (default `target/examples/plot_interaction.svg`).

use std::error::Error;
use std::path::{Path, PathBuf};

use cautraj_core::{STAGE3_SECONDS, VehicleState};
use cautraj_risk::fixtures::SyntheticCase;
use cautraj_risk::{Field, InteractionStrength};
use plotters::prelude::*;

fn car(s: f64, d: f64, vs: f64) -> VehicleState {
    VehicleState {
        t: 0.0,
        s,
        d,
        vs,
        vd: 0.0,
        a_s: 0.0,
        a_d: 0.0,
        length: 4.5,
        width: 1.8,
        lane: 2,
    }
}

fn main() -> Result<(), Box<dyn Error>> {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "target/examples/plot_interaction.svg".into()),
    );
    let is = InteractionStrength::default();
    let lcv = car(0.0, 0.0, 25.0);
    let (ns, nd, s_range, d_range) = (90, 32, (-60.0, 80.0), (-6.0, 6.0));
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
            cells.push((s, d, is.interaction(&lcv, &car(s, d, 22.0))?.is));
        }
    }
    let peak = cells.iter().map(|c| c.2).fold(0.0, f64::max);
    let lc = SyntheticCase::default().lane_change(1);
    let series = lc.interaction_series(&is);

    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1000, 820)).into_drawing_area();
        root.fill(&WHITE)?;
        let (top, bottom) = root.split_vertically(430);
        let mut map = ChartBuilder::on(&top)
            .caption(
                format!("IS (eqs. 1-4) of a 22 m/s car around an LCV at 25 m/s (max {peak:.2})"),
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(50)
            .build_cartesian_2d(s_range.0..s_range.1, d_range.0..d_range.1)?;
        map.configure_mesh()
            .disable_mesh()
            .x_desc("s of the second car (m)")
            .y_desc("d (m)")
            .draw()?;
        map.draw_series(cells.iter().filter(|c| c.2 > 0.0).map(|&(s, d, v)| {
            let u = (v / peak).clamp(0.0, 1.0);
            let shade = |lo: f64, hi: f64| (lo + (hi - lo) * u) as u8;
            let colour = RGBColor(shade(255.0, 165.0), shade(245.0, 0.0), shade(235.0, 38.0));
            Rectangle::new(
                [(s - 0.5 * cs, d - 0.5 * cd), (s + 0.5 * cs, d + 0.5 * cd)],
                colour.filled(),
            )
        }))?;
        let r = is.field().region(&lcv);
        map.draw_series(std::iter::once(Rectangle::new(
            [(r.s0, r.d0), (r.s1, r.d1)],
            BLUE.stroke_width(2),
        )))?
        .label("influence region R_i of the LCV")
        .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 18, y + 5)], BLUE.stroke_width(2)));
        map.draw_series(std::iter::once(Rectangle::new(
            [(-2.25, -0.9), (2.25, 0.9)],
            BLACK.filled(),
        )))?
        .label("LCV body")
        .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 18, y + 5)], BLACK.filled()));
        map.configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;

        let t_end = lc.t_e + STAGE3_SECONDS;
        let mut ts = ChartBuilder::on(&bottom)
            .caption(
                format!(
                    "IS over a synthetic lane change; y = {:.3}",
                    lc.outcome(&is)
                ),
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(50)
            .build_cartesian_2d(lc.times[0]..lc.times[lc.times.len() - 1], 0.0..(1.2 * peak))?;
        ts.configure_mesh().x_desc("t (s)").y_desc("IS").draw()?;
        ts.draw_series(std::iter::once(Rectangle::new(
            [(lc.t_e, 0.0), (t_end, 1.2 * peak)],
            RGBColor(200, 200, 200).mix(0.4).filled(),
        )))?;
        let colours = [
            RGBColor(31, 119, 180),
            RGBColor(255, 127, 14),
            RGBColor(44, 160, 44),
        ];
        for ((name, values), colour) in ["FO", "FT", "BT"].iter().zip(&series).zip(colours) {
            let pts = lc.times.iter().copied().zip(values.iter().copied());
            ts.draw_series(LineSeries::new(pts, colour.stroke_width(2)))?
                .label(format!("LCV vs {name}"))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                });
        }
        for (t, name) in [(lc.t_s, "t_s"), (lc.t_c, "t_c"), (lc.t_e, "t_e")] {
            ts.draw_series(LineSeries::new([(t, 0.0), (t, 1.2 * peak)], BLACK.mix(0.5)))?;
            ts.draw_series(std::iter::once(Text::new(
                name,
                (t, 1.15 * peak),
                ("sans-serif", 14),
            )))?;
        }
        ts.configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
    }
    write_svg(&out, &svg)?;
    let max_is = |k: usize| series[k].iter().copied().fold(0.0, f64::max);
    println!(
        "wrote {}: peak IS on the grid {peak:.3}; over the lane change max IS vs FO {:.3}, FT {:.3}, BT {:.3}; y = {:.3}",
        out.display(),
        max_is(0),
        max_is(1),
        max_is(2),
        lc.outcome(&is)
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
