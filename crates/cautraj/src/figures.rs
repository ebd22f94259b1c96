//! SVG figures of the report (plotters, SVG backend only): box plots, histograms, scatter
//! plots and line panels, each returned as an SVG string.

use plotters::coord::Shift;
use plotters::prelude::*;

type Res<T> = Result<T, Box<dyn std::error::Error>>;

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// The `k`-th colour of the palette.
pub fn color(k: usize) -> RGBColor {
    PALETTE[k % PALETTE.len()]
}

fn range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.08).max(1e-6);
    (lo - pad, hi + pad)
}

/// Quartiles and 1.5-IQR whiskers of a sample ([`cautraj_core::stats::tukey_box`]).
pub fn five_numbers(v: &[f64]) -> Option<[f64; 5]> {
    cautraj_core::stats::tukey_box(v)
}

/// One box-plot group: a label, one or more samples (drawn side by side) and an optional
/// marker value (drawn as a red dot, e.g. the real effect next to its placebo effects).
pub struct BoxGroup {
    pub label: String,
    pub samples: Vec<Vec<f64>>,
    pub marker: Option<f64>,
}

/// Box plots of groups, with a legend naming the samples of each group; whiskers end at the
/// last values within 1.5 IQR of the box and the values beyond them are not drawn.
pub fn box_plot(title: &str, ylabel: &str, groups: &[BoxGroup], series: &[&str]) -> Res<String> {
    let mut svg = String::new();
    {
        let width = (120 + 90 * groups.len()).max(500) as u32;
        let root = SVGBackend::with_string(&mut svg, (width, 420)).into_drawing_area();
        root.fill(&WHITE)?;
        // the axis spans the whiskers and markers: points beyond the whiskers are not drawn,
        // so a few far outliers must not squeeze every box into a line
        let vals = groups.iter().flat_map(|g| {
            g.samples
                .iter()
                .filter_map(|s| five_numbers(s))
                .flat_map(|[lo, _, _, _, hi]| [lo, hi])
                .chain(g.marker)
        });
        let (y0, y1) = range(vals);
        // headroom above the data for the legend (upper right), so it never hides a box
        let y1 = y1 + 0.3 * (y1 - y0);
        let n = groups.len() as f64;
        let labels: Vec<String> = groups.iter().map(|g| g.label.clone()).collect();
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(-0.5..(n - 0.5), y0..y1)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(groups.len())
            .x_label_formatter(&|x: &f64| {
                let k = x.round();
                if (x - k).abs() < 1e-6 && k >= 0.0 && (k as usize) < labels.len() {
                    labels[k as usize].clone()
                } else {
                    String::new()
                }
            })
            .y_desc(ylabel)
            .draw()?;
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(-0.5, 0.0), (n - 0.5, 0.0)],
            BLACK.mix(0.4),
        )))?;
        for (gi, g) in groups.iter().enumerate() {
            let m = g.samples.len().max(1) as f64;
            let w = 0.7 / m;
            for (si, s) in g.samples.iter().enumerate() {
                let Some([lo, q1, q2, q3, hi]) = five_numbers(s) else {
                    continue;
                };
                let c = color(si);
                let xc = gi as f64 - 0.35 + w * (si as f64 + 0.5);
                let (a, b) = (xc - 0.4 * w, xc + 0.4 * w);
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(a, q1), (b, q3)],
                    c.mix(0.3).filled(),
                )))?;
                chart.draw_series(std::iter::once(Rectangle::new([(a, q1), (b, q3)], c)))?;
                for seg in [
                    vec![(a, q2), (b, q2)],
                    vec![(xc, q3), (xc, hi)],
                    vec![(xc, q1), (xc, lo)],
                    vec![(xc - 0.2 * w, hi), (xc + 0.2 * w, hi)],
                    vec![(xc - 0.2 * w, lo), (xc + 0.2 * w, lo)],
                ] {
                    chart.draw_series(std::iter::once(PathElement::new(seg, c.stroke_width(2))))?;
                }
            }
            if let Some(mv) = g.marker {
                chart.draw_series(std::iter::once(Circle::new(
                    (gi as f64, mv),
                    5,
                    RED.filled(),
                )))?;
            }
        }
        for (si, name) in series.iter().enumerate() {
            let c = color(si);
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
                .label(*name)
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 14, y + 5)], c.mix(0.5).filled())
                });
        }
        if groups.iter().any(|g| g.marker.is_some()) {
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
                .label("estimate")
                .legend(|(x, y)| Circle::new((x + 7, y), 5, RED.filled()));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
    }
    Ok(svg)
}

fn histogram_panel(
    area: &DrawingArea<SVGBackend, Shift>,
    title: &str,
    v: &[f64],
    mark: Option<f64>,
) -> Res<()> {
    let (x0, x1) = range(v.iter().copied().chain(mark));
    let bins = 24usize;
    let bw = (x1 - x0) / bins as f64;
    let mut counts = vec![0usize; bins];
    for x in v.iter().filter(|x| x.is_finite()) {
        let k = (((x - x0) / bw) as usize).min(bins - 1);
        counts[k] += 1;
    }
    let total = v.len().max(1) as f64;
    let ymax = counts.iter().copied().max().unwrap_or(1) as f64 / total / bw;
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 15))
        .margin(8)
        .x_label_area_size(28)
        .y_label_area_size(45)
        .build_cartesian_2d(x0..x1, 0.0..(ymax * 1.1).max(1e-9))?;
    chart.configure_mesh().x_labels(5).y_labels(4).draw()?;
    chart.draw_series(counts.iter().enumerate().map(|(k, &c)| {
        let a = x0 + k as f64 * bw;
        Rectangle::new(
            [(a, 0.0), (a + bw, c as f64 / total / bw)],
            color(0).mix(0.6).filled(),
        )
    }))?;
    if let Some(m) = mark {
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(m, 0.0), (m, ymax * 1.05)],
            RED.stroke_width(2),
        )))?;
    }
    Ok(())
}

/// A grid of histograms (density scale), each with an optional red vertical line.
pub fn histograms(
    title: &str,
    panels: &[(String, Vec<f64>, Option<f64>)],
    cols: usize,
) -> Res<String> {
    let mut svg = String::new();
    {
        let rows = panels.len().div_ceil(cols.max(1));
        let root = SVGBackend::with_string(&mut svg, (300 * cols as u32, 40 + 230 * rows as u32))
            .into_drawing_area();
        root.fill(&WHITE)?;
        let (top, rest) = root.split_vertically(40);
        top.titled(title, ("sans-serif", 18))?;
        let cells = rest.split_evenly((rows, cols));
        for (cell, (name, v, mark)) in cells.iter().zip(panels) {
            histogram_panel(cell, name, v, *mark)?;
        }
        root.present()?;
    }
    Ok(svg)
}

/// Labelled scatter points with a diagonal-free zero cross, e.g. correlation vs effect.
pub fn scatter(title: &str, xlabel: &str, ylabel: &str, pts: &[(String, f64, f64)]) -> Res<String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (620, 460)).into_drawing_area();
        root.fill(&WHITE)?;
        let (x0, x1) = range(pts.iter().map(|p| p.1).chain([0.0]));
        let (y0, y1) = range(pts.iter().map(|p| p.2).chain([0.0]));
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc(xlabel)
            .y_desc(ylabel)
            .draw()?;
        chart.draw_series([
            PathElement::new(vec![(x0, 0.0), (x1, 0.0)], BLACK.mix(0.4)),
            PathElement::new(vec![(0.0, y0), (0.0, y1)], BLACK.mix(0.4)),
        ])?;
        for (k, (name, x, y)) in pts.iter().enumerate() {
            chart.draw_series(std::iter::once(Circle::new((*x, *y), 5, color(k).filled())))?;
            chart.draw_series(std::iter::once(Text::new(
                name.clone(),
                (*x, *y),
                ("sans-serif", 13).into_font(),
            )))?;
        }
        root.present()?;
    }
    Ok(svg)
}

/// Line series in one panel.
pub struct Line<'a> {
    pub name: &'a str,
    pub points: Vec<(f64, f64)>,
    pub dashed: bool,
}

/// Several panels of line plots stacked vertically (one title per panel).
pub fn line_panels(panels: &[(&str, &str, &str, Vec<Line<'_>>)]) -> Res<String> {
    let mut svg = String::new();
    {
        let root =
            SVGBackend::with_string(&mut svg, (760, 250 * panels.len() as u32)).into_drawing_area();
        root.fill(&WHITE)?;
        let areas = root.split_evenly((panels.len(), 1));
        for (area, (title, xl, yl, lines)) in areas.iter().zip(panels) {
            let (x0, x1) = range(lines.iter().flat_map(|l| l.points.iter().map(|p| p.0)));
            let (y0, y1) = range(lines.iter().flat_map(|l| l.points.iter().map(|p| p.1)));
            let mut chart = ChartBuilder::on(area)
                .caption(*title, ("sans-serif", 16))
                .margin(10)
                .x_label_area_size(32)
                .y_label_area_size(55)
                .build_cartesian_2d(x0..x1, y0..y1)?;
            chart.configure_mesh().x_desc(*xl).y_desc(*yl).draw()?;
            for (k, l) in lines.iter().enumerate() {
                let c = color(k);
                let style = c.stroke_width(if l.dashed { 1 } else { 2 });
                if l.dashed {
                    chart
                        .draw_series(l.points.iter().map(|p| Circle::new(*p, 2, c.filled())))?
                        .label(l.name)
                        .legend(move |(x, y)| Circle::new((x + 7, y), 3, c.filled()));
                } else {
                    chart
                        .draw_series(LineSeries::new(l.points.iter().copied(), style))?
                        .label(l.name)
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], style));
                }
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()?;
        }
        root.present()?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn five_numbers_of_a_ramp() {
        let v: Vec<f64> = (0..=100).map(f64::from).collect();
        assert_eq!(five_numbers(&v).unwrap(), [0.0, 25.0, 50.0, 75.0, 100.0]);
        assert!(five_numbers(&[]).is_none());
    }

    #[test]
    fn figures_render_to_svg() {
        let g = vec![BoxGroup {
            label: "a".into(),
            samples: vec![vec![0.1, 0.2, -0.1], vec![0.0, 0.05]],
            marker: Some(0.5),
        }];
        let s = box_plot("t", "y", &g, &["perm", "noise"]).unwrap();
        assert!(s.starts_with("<svg") && s.contains("</svg>"));
        let h = histograms("h", &[("x".into(), vec![1.0, 2.0, 2.5], Some(2.0))], 2).unwrap();
        assert!(h.contains("<rect"));
        let sc = scatter("s", "r", "ate", &[("lc_vx2".into(), 0.3, 0.8)]).unwrap();
        assert!(sc.contains("lc_vx2"));
        let l = line_panels(&[(
            "p",
            "t",
            "y",
            vec![Line {
                name: "a",
                points: vec![(0.0, 1.0), (1.0, 2.0)],
                dashed: false,
            }],
        )])
        .unwrap();
        assert!(l.contains("<polyline") || l.contains("<path"));
    }
}
