//! Plan a synthetic left lane change with `BaselineMpc` (potential-field reference from
//! cautraj-risk + LTV-MPC) and plot it as SVG:
//! `cargo run -p cautraj-mpc --example plot_baseline -- out.svg`
//!
//! Top: planned box-centre path, the reference knots and the surrounding vehicles' tracks.
//! Bottom: speed and yaw of the plan.

use cautraj_mpc::BaselineMpc;
use cautraj_mpc::example::left_lane_change;
use plotters::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "target/mpc_baseline_plan.svg".into());
    let sc = left_lane_change(30, 70.0);
    let res = BaselineMpc::default().plan_detailed(&sc)?;
    let root = SVGBackend::new(&out, (1100, 800)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, bottom) = root.split_vertically(420);
    let blue = RGBColor(31, 119, 180);
    let orange = RGBColor(255, 127, 14);
    let red = RGBColor(140, 20, 20);
    let mut chart = ChartBuilder::on(&top)
        .caption(
            "BaselineMpc: planned lane change (box centre)",
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d(-45.0..170.0, -2.5..6.0)?;
    chart
        .configure_mesh()
        .x_desc("s (m)")
        .y_desc("d (m)")
        .draw()?;
    for sv in &sc.surrounding {
        chart
            .draw_series(LineSeries::new(
                sv.states.iter().map(|s| (s.s, s.d)),
                red.stroke_width(3),
            ))?
            .label(format!("SV {}", sv.role))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], red.stroke_width(3)));
    }
    chart
        .draw_series(
            res.reference
                .iter()
                .map(|k| Circle::new((k[1], k[2]), 2, orange.filled())),
        )?
        .label("reference knots")
        .legend(move |(x, y)| Circle::new((x + 9, y), 3, orange.filled()));
    chart
        .draw_series(LineSeries::new(
            res.plan.steps.iter().map(|s| (s.x, s.y)),
            blue.stroke_width(2),
        ))?
        .label("planned")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], blue.stroke_width(2)));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;

    let halves = bottom.split_evenly((1, 2));
    let speed: Vec<(f64, f64)> = res.plan.steps.iter().map(|s| (s.t, s.v)).collect();
    let yaw: Vec<(f64, f64)> = res.plan.steps.iter().map(|s| (s.t, s.phi)).collect();
    for (area, title, data, lo, hi) in [
        (&halves[0], "speed (m/s)", &speed, 20.0, 30.0),
        (&halves[1], "yaw (rad)", &yaw, -0.1, 0.15),
    ] {
        let mut c = ChartBuilder::on(area)
            .caption(title, ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..6.0, lo..hi)?;
        c.configure_mesh().x_desc("t (s)").draw()?;
        c.draw_series(LineSeries::new(data.iter().copied(), blue.stroke_width(2)))?;
    }
    root.present()?;
    println!(
        "wrote {out}: {} steps, {} QP solves, {} fallbacks, final (s, d) = ({:.1}, {:.2}), reference collision-free: {}",
        res.plan.steps.len(),
        res.stats.qp_solves,
        res.plan.fallbacks,
        res.plan.steps.last().map_or(0.0, |s| s.x),
        res.plan.steps.last().map_or(0.0, |s| s.y),
        res.reference_collision_free
    );
    Ok(())
}
