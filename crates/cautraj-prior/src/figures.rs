//! SVG figures of the evaluation (plotters, SVG backend only): deviation box plots per case
//! and pooled over all samples (the paper's Fig. 12 analogue), and trajectory, lateral-speed
//! and yaw overlays of the best, median and worst case (Figs. 13–15 analogues). Files are
//! written atomically.

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use crate::error::PriorError;
use crate::evaluate::{CaseResult, Evaluation, TraceRow, TrajMetrics};

fn fig_err<E: std::fmt::Display>(e: E) -> PriorError {
    PriorError::Figure(e.to_string())
}

/// Quartiles and whiskers (1.5 IQR, clipped to the data) of `v`
/// ([`cautraj_core::stats::tukey_box`]).
pub fn box_stats(v: &[f64]) -> Option<[f64; 5]> {
    cautraj_core::stats::tukey_box(v)
}

type Get = fn(&TrajMetrics) -> f64;

/// Colour and dash of a planner in every figure (dashed lines stay visible on top of a
/// solid line they coincide with).
fn style(planner: &str) -> (RGBColor, bool) {
    match planner {
        "human" => (RGBColor(0, 0, 0), false),
        "baseline" => (RGBColor(31, 119, 180), false),
        "causal" => (RGBColor(214, 39, 40), true),
        "quintic" => (RGBColor(44, 160, 44), true),
        _ => (RGBColor(127, 127, 127), true),
    }
}

/// The planners shown in the box plots and overlays: every planned one but lane keeping
/// (its deviations are an order of magnitude larger; it is in the tables).
fn shown(eval: &Evaluation) -> Vec<&'static str> {
    let mut v = vec!["baseline"];
    if eval.causal_run {
        v.push("causal");
    }
    if eval.cases.iter().any(|c| c.quintic.is_some()) {
        v.push("quintic");
    }
    v
}

/// One panel of box plots, one box per group `(label, values)`.
fn box_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    groups: &[(&str, Vec<f64>)],
) -> Result<(), PriorError>
where
    DB::ErrorType: 'static,
{
    let n = groups.len().max(1) as f64;
    let stats: Vec<Option<[f64; 5]>> = groups.iter().map(|g| box_stats(&g.1)).collect();
    let ymax = stats
        .iter()
        .filter_map(|s| s.map(|s| s[4]))
        .fold(0.0f64, f64::max)
        .max(1e-3)
        * 1.1;
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 16))
        .margin(12)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(0f64..n, 0f64..ymax)
        .map_err(fig_err)?;
    let labels: Vec<String> = groups.iter().map(|g| g.0.to_string()).collect();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(2 * groups.len() + 1)
        .x_label_formatter(&|x| {
            let k = (x - 0.5).round();
            if (x - 0.5 - k).abs() < 0.05 && k >= 0.0 {
                labels.get(k as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .draw()
        .map_err(fig_err)?;
    for (i, ((label, _), st)) in groups.iter().zip(&stats).enumerate() {
        let Some([lo, q1, q2, q3, hi]) = *st else {
            continue;
        };
        let colour = style(label).0;
        let x = i as f64 + 0.5;
        let (x0, x1) = (x - 0.25, x + 0.25);
        chart
            .draw_series([Rectangle::new(
                [(x0, q1), (x1, q3)],
                colour.mix(0.35).filled(),
            )])
            .map_err(fig_err)?;
        chart
            .draw_series([Rectangle::new([(x0, q1), (x1, q3)], colour.stroke_width(2))])
            .map_err(fig_err)?;
        let lines = [
            vec![(x0, q2), (x1, q2)],
            vec![(x, q3), (x, hi)],
            vec![(x, q1), (x, lo)],
            vec![(x - 0.1, hi), (x + 0.1, hi)],
            vec![(x - 0.1, lo), (x + 0.1, lo)],
        ];
        chart
            .draw_series(
                lines
                    .into_iter()
                    .map(|l| PathElement::new(l, colour.stroke_width(2))),
            )
            .map_err(fig_err)?;
    }
    Ok(())
}

/// Box plots of position and lateral-speed deviation (per-case max and mean), one box per
/// planner.
pub fn write_boxplots(path: &Path, eval: &Evaluation) -> Result<(), PriorError> {
    write_svg(path, &boxplots_svg(eval)?)
}

/// The SVG of [`write_boxplots`].
pub fn boxplots_svg(eval: &Evaluation) -> Result<String, PriorError> {
    let panels: [(&str, Get); 4] = [
        ("max position deviation (m)", |m| m.pos_dev_max),
        ("mean position deviation (m)", |m| m.pos_dev_mean),
        ("max lateral-speed deviation (m/s)", |m| m.lat_speed_dev_max),
        ("mean lateral-speed deviation (m/s)", |m| {
            m.lat_speed_dev_mean
        }),
    ];
    let planners = shown(eval);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1400, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(fig_err)?;
        let areas = root.split_evenly((1, 4));
        for ((title, get), area) in panels.iter().zip(areas.iter()) {
            let groups: Vec<(&str, Vec<f64>)> = planners
                .iter()
                .map(|&p| {
                    (
                        p,
                        eval.cases
                            .iter()
                            .filter_map(|c| c.get(p).map(get))
                            .collect(),
                    )
                })
                .collect();
            box_panel(area, title, &groups)?;
        }
        root.present().map_err(fig_err)?;
    }
    Ok(svg)
}

/// The deviation of one plan sample from the human sample at the same time.
type SampleDeviation = fn(&TraceRow, &TraceRow) -> f64;

/// The paper's Fig. 12 reading: position and lateral-speed deviation of every sample of
/// every case pooled, one box per planner (needs the traces).
pub fn write_pooled_boxplots(path: &Path, eval: &Evaluation) -> Result<(), PriorError> {
    write_svg(path, &pooled_boxplots_svg(eval)?)
}

/// The SVG of [`write_pooled_boxplots`].
pub fn pooled_boxplots_svg(eval: &Evaluation) -> Result<String, PriorError> {
    let planners = shown(eval);
    let pooled = |p: &str, f: SampleDeviation| -> Vec<f64> {
        eval.cases
            .iter()
            .filter_map(|c| c.traces.as_ref())
            .flat_map(|t| {
                t.get(p)
                    .iter()
                    .zip(&t.human)
                    .map(|(a, h)| f(a, h))
                    .collect::<Vec<f64>>()
            })
            .collect()
    };
    let panels: [(&str, SampleDeviation); 2] = [
        ("(a) position deviation, all samples (m)", |a, h| {
            (a.x - h.x).hypot(a.y - h.y)
        }),
        ("(b) lateral-speed deviation, all samples (m/s)", |a, h| {
            (a.vy - h.vy).abs()
        }),
    ];
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(fig_err)?;
        let areas = root.split_evenly((1, 2));
        for ((title, f), area) in panels.iter().zip(areas.iter()) {
            let groups: Vec<(&str, Vec<f64>)> =
                planners.iter().map(|&p| (p, pooled(p, *f))).collect();
            box_panel(area, title, &groups)?;
        }
        root.present().map_err(fig_err)?;
    }
    Ok(svg)
}

fn range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = v
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.08).max(0.05);
    (lo - pad, hi + pad)
}

/// Overlay of one case: trajectory (d over s), lateral speed and yaw over time, for the
/// human and every planner shown, each in its own colour (dashed lines on top).
pub fn write_overlay(path: &Path, case: &CaseResult, title: &str) -> Result<(), PriorError> {
    write_svg(path, &overlay_svg(case, title)?)
}

/// The SVG of [`write_overlay`].
pub fn overlay_svg(case: &CaseResult, title: &str) -> Result<String, PriorError> {
    let tr = case
        .traces
        .as_ref()
        .ok_or_else(|| PriorError::Figure(format!("case {} has no traces", case.id)))?;
    let series: Vec<(&str, &[TraceRow])> = ["human", "baseline", "causal", "quintic"]
        .into_iter()
        .map(|p| (p, tr.get(p)))
        .filter(|(_, rows)| !rows.is_empty())
        .collect();
    let t0 = tr.human.first().map_or(0.0, |r| r.t);
    type Pick = fn(&TraceRow, f64) -> (f64, f64);
    let panels: [(String, &str, &str, Pick); 3] = [
        (format!("{title}: trajectory"), "s (m)", "d (m)", |r, _| {
            (r.x, r.y)
        }),
        (
            "lateral speed".into(),
            "t − t_s (s)",
            "v_d (m/s)",
            |r, t0| (r.t - t0, r.vy),
        ),
        ("yaw".into(), "t − t_s (s)", "rad", |r, t0| {
            (r.t - t0, r.yaw)
        }),
    ];
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1500, 440)).into_drawing_area();
        root.fill(&WHITE).map_err(fig_err)?;
        let areas = root.split_evenly((1, 3));
        for ((caption, xd, yd, pick), area) in panels.iter().zip(areas.iter()) {
            let all = || series.iter().flat_map(|s| s.1.iter().map(|r| pick(r, t0)));
            let (x0, x1) = range(all().map(|p| p.0));
            let (y0, y1) = range(all().map(|p| p.1));
            let mut c = ChartBuilder::on(area)
                .caption(caption, ("sans-serif", 15))
                .margin(12)
                .x_label_area_size(35)
                .y_label_area_size(55)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(fig_err)?;
            c.configure_mesh()
                .x_desc(*xd)
                .y_desc(*yd)
                .draw()
                .map_err(fig_err)?;
            for (name, rows) in &series {
                let (col, dashed) = style(name);
                let pts: Vec<(f64, f64)> = rows.iter().map(|r| pick(r, t0)).collect();
                let legend = move |(x, y): (i32, i32)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2))
                };
                if dashed {
                    c.draw_series(DashedLineSeries::new(pts, 6, 4, col.stroke_width(2)))
                        .map_err(fig_err)?
                        .label(*name)
                        .legend(legend);
                } else {
                    c.draw_series(LineSeries::new(pts, col.stroke_width(2)))
                        .map_err(fig_err)?
                        .label(*name)
                        .legend(legend);
                }
            }
            c.configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(fig_err)?;
        }
        root.present().map_err(fig_err)?;
    }
    Ok(svg)
}

/// The overlay cases: among cases with a baseline plan and traces, the best, the median and
/// the worst by the baseline's maximum position deviation, as `(label, case)`.
pub fn overlay_cases(eval: &Evaluation) -> Vec<(&'static str, &CaseResult)> {
    let mut ok: Vec<(&CaseResult, f64)> = eval
        .cases
        .iter()
        .filter(|c| c.traces.is_some())
        .filter_map(|c| Some((c, c.baseline?.pos_dev_max)))
        .collect();
    if ok.is_empty() {
        return Vec::new();
    }
    ok.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.index.cmp(&b.0.index)));
    vec![
        ("best", ok[0].0),
        ("median", ok[ok.len() / 2].0),
        ("worst", ok[ok.len() - 1].0),
    ]
}

/// Writes an SVG string atomically (temporary file in the same folder, then rename).
fn write_svg(path: &Path, svg: &str) -> Result<(), PriorError> {
    cautraj_io::write_bytes(path, svg.as_bytes()).map_err(|e| PriorError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

/// The figures of an evaluation as `(file name, SVG)`: `deviation_boxplots.svg` (per
/// case), `deviation_boxplots_pooled.svg` (all samples, with traces) and
/// `overlay_{best,median,worst}.svg`.
pub fn evaluation_figures(eval: &Evaluation) -> Result<Vec<(String, String)>, PriorError> {
    let mut out = vec![("deviation_boxplots.svg".to_string(), boxplots_svg(eval)?)];
    if eval.cases.iter().any(|c| c.traces.is_some()) {
        out.push((
            "deviation_boxplots_pooled.svg".into(),
            pooled_boxplots_svg(eval)?,
        ));
    }
    for (label, c) in overlay_cases(eval) {
        out.push((
            format!("overlay_{label}.svg"),
            overlay_svg(c, &format!("{label} case {}", c.id))?,
        ));
    }
    Ok(out)
}

/// Writes [`evaluation_figures`] into `dir`; returns the paths written.
pub fn write_figures(dir: &Path, eval: &Evaluation) -> Result<Vec<PathBuf>, PriorError> {
    std::fs::create_dir_all(dir).map_err(|e| PriorError::Io {
        path: dir.display().to_string(),
        message: e.to_string(),
    })?;
    let mut out = Vec::new();
    for (name, svg) in evaluation_figures(eval)? {
        let p = dir.join(name);
        write_svg(&p, &svg)?;
        out.push(p);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_stats_quartiles() {
        let v: Vec<f64> = (0..=100).map(|i| i as f64).collect();
        let s = box_stats(&v).unwrap();
        assert_eq!(s, [0.0, 25.0, 50.0, 75.0, 100.0]);
        let mut w = v.clone();
        w.push(1000.0);
        assert_eq!(
            box_stats(&w).unwrap()[4],
            100.0,
            "outlier beyond the whisker"
        );
        assert!(box_stats(&[f64::NAN]).is_none());
    }
}
