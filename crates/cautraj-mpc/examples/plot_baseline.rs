//! What it teaches: the baseline planner end to end on a synthetic left lane change. The
//! potential-field reference path (eqs. 26–28) is tracked by the LTV-MPC of the kinematic
//! bicycle at the rear axle (state and input eqs. 14–15, prediction eq. 20, linearisation
//! eqs. 21–25, the QP of eqs. 35–40 solved by clarabel at every step).
//!
//! Top: the planned box-centre path, the reference knots and the surrounding vehicles'
//! tracks. Bottom: lateral speed, yaw rate and speed of the plan against the reference
//! (the reference's lateral speed is `v sin φ`, both yaw rates are differences of φ).
//!
//! Run: `cargo run -p cautraj-mpc --example plot_baseline -- OUT.svg`
//! (default `target/examples/plot_baseline.svg`).

use std::error::Error;
use std::path::{Path, PathBuf};

use cautraj_mpc::BaselineMpc;
use cautraj_mpc::example::left_lane_change;
use plotters::coord::Shift;
use plotters::prelude::*;

type Series = Vec<(f64, f64)>;
const BLUE_: RGBColor = RGBColor(31, 119, 180);
const ORANGE: RGBColor = RGBColor(255, 127, 14);

/// Yaw rate by central differences of `(t, φ)`.
fn rate(p: &[(f64, f64)]) -> Series {
    p.windows(3)
        .map(|w| (w[1].0, (w[2].1 - w[0].1) / (w[2].0 - w[0].0)))
        .collect()
}

fn panel(
    area: &DrawingArea<SVGBackend, Shift>,
    title: &str,
    plan: &Series,
    reference: &Series,
) -> Result<(), Box<dyn Error>> {
    let ys = plan.iter().chain(reference).map(|p| p.1);
    let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
        (a.min(y), b.max(y))
    });
    let pad = 0.1 * (hi - lo).max(1e-3);
    let t_end = plan.last().map_or(1.0, |p| p.0);
    let mut c = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))?;
    c.configure_mesh().x_desc("t (s)").draw()?;
    let r = reference.iter().copied().filter(|p| p.0 <= t_end);
    c.draw_series(LineSeries::new(r, ORANGE.stroke_width(2)))?
        .label("reference")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], ORANGE.stroke_width(2)));
    c.draw_series(LineSeries::new(plan.iter().copied(), BLUE_.stroke_width(2)))?
        .label("MPC plan")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLUE_.stroke_width(2)));
    c.configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

fn main() -> Result<(), Box<dyn Error>> {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "target/examples/plot_baseline.svg".into()),
    );
    let sc = left_lane_change(30, 70.0);
    let res = BaselineMpc::default().plan_detailed(&sc)?;
    let steps = &res.plan.steps;
    // reference knots are [t, x, y, v, φ]
    let ref_lat: Series = res
        .reference
        .iter()
        .map(|k| (k[0], k[3] * k[4].sin()))
        .collect();
    let ref_phi: Series = res.reference.iter().map(|k| (k[0], k[4])).collect();
    let ref_v: Series = res.reference.iter().map(|k| (k[0], k[3])).collect();
    let plan_lat: Series = steps.iter().map(|s| (s.t, s.vd)).collect();
    let plan_phi: Series = steps.iter().map(|s| (s.t, s.phi)).collect();
    let plan_v: Series = steps.iter().map(|s| (s.t, s.v)).collect();

    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1200, 820)).into_drawing_area();
        root.fill(&WHITE)?;
        let (top, bottom) = root.split_vertically(420);
        let mut chart = ChartBuilder::on(&top)
            .caption(
                "BaselineMpc: planned lane change (box centre)",
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(50)
            .build_cartesian_2d(-45.0..230.0, -2.5..6.0)?;
        chart
            .configure_mesh()
            .x_desc("s (m)")
            .y_desc("d (m)")
            .draw()?;
        let red = RGBColor(140, 20, 20);
        for sv in &sc.surrounding {
            chart.draw_series(LineSeries::new(
                sv.states.iter().map(|s| (s.s, s.d)),
                red.stroke_width(3),
            ))?;
            let first = &sv.states[0];
            chart.draw_series(std::iter::once(Text::new(
                sv.role.clone(),
                (first.s, first.d + 0.4),
                ("sans-serif", 14),
            )))?;
        }
        chart
            .draw_series(
                res.reference
                    .iter()
                    .map(|k| Circle::new((k[1], k[2]), 2, ORANGE.filled())),
            )?
            .label("reference knots")
            .legend(|(x, y)| Circle::new((x + 9, y), 3, ORANGE.filled()));
        chart
            .draw_series(LineSeries::new(
                steps.iter().map(|s| (s.x, s.y)),
                BLUE_.stroke_width(2),
            ))?
            .label("planned")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLUE_.stroke_width(2)));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
        let cols = bottom.split_evenly((1, 3));
        panel(&cols[0], "lateral speed (m/s)", &plan_lat, &ref_lat)?;
        panel(
            &cols[1],
            "yaw rate (rad/s)",
            &rate(&plan_phi),
            &rate(&ref_phi),
        )?;
        panel(&cols[2], "speed (m/s)", &plan_v, &ref_v)?;
        root.present()?;
    }
    write_svg(&out, &svg)?;
    println!(
        "wrote {}: {} steps, {} QP solves, {} fallbacks, final (s, d) = ({:.1}, {:.2}), reference collision-free: {}",
        out.display(),
        steps.len(),
        res.stats.qp_solves,
        res.plan.fallbacks,
        steps.last().map_or(0.0, |s| s.x),
        steps.last().map_or(0.0, |s| s.y),
        res.reference_collision_free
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
