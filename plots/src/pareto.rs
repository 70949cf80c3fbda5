//! The Pareto plots: the campaign's arms at their medians with p5-p95 whiskers
//! (`pareto.png`), the arms' median position error against their share of samples no worse
//! than the first arm (`pareto-share.png`), and `campaign tune`'s gains, front, target and pick
//! (`tune-pareto.png`).
use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::axis::{axis_range, Axis};
use crate::style::{color, register_font, DynErr, FONT};

/// One point of a Pareto plot: a name, (p5, p50, p95) on x and on y (NaN ends: no whisker),
/// and whether another point dominates it.
pub struct ParetoPoint {
    pub name: String,
    pub x: [f64; 3],
    pub y: [f64; 3],
    pub dominated: bool,
}

/// Binds `$e` to the marker of point `$i` of `$n` at `$at` and evaluates `$body`: a shape by
/// `$i % 4`, earlier points larger (so a later point on top of one leaves a visible ring),
/// filled unless `$hollow`.
macro_rules! with_marker {
    ($at:expr, $i:expr, $n:expr, $color:expr, $hollow:expr, |$e:ident| $body:expr) => {{
        let size = 6 + 2 * ($n - 1 - $i) as i32;
        let style = if $hollow {
            $color.stroke_width(2)
        } else {
            $color.filled()
        };
        match $i % 4 {
            0 => {
                let $e = EmptyElement::at($at) + Circle::new((0, 0), size, style);
                $body
            }
            1 => {
                let $e = EmptyElement::at($at)
                    + Rectangle::new([(-size, -size), (size, size)], style);
                $body
            }
            2 => {
                let $e = EmptyElement::at($at) + TriangleMarker::new((0, 0), size + 2, style);
                $body
            }
            _ => {
                let d = size + 2;
                let corners = vec![(0, -d), (d, 0), (0, d), (-d, 0), (0, -d)];
                if $hollow {
                    let $e = EmptyElement::at($at) + PathElement::new(corners, style);
                    $body
                } else {
                    let $e = EmptyElement::at($at) + Polygon::new(corners, style);
                    $body
                }
            }
        }
    }};
}

/// Draws `$p`, point `$i` of `$n`, on `$chart`: its p5-p95 whiskers where both ends are
/// positive (cut at the axes' high ends `$x1`, `$y1`), its marker (hollow when `$hollow`) and
/// its name beside it; nothing when its middle is not positive or lies past those ends.
macro_rules! named_point {
    ($chart:ident, $p:expr, $i:expr, $n:expr, $hollow:expr, ($x1:expr, $y1:expr)) => {{
        let (p, i): (&ParetoPoint, usize) = ($p, $i);
        let color = color(i);
        let ok = |v: f64| v.is_finite() && v > 0.0;
        let (mx, my) = (p.x[1], p.y[1]);
        if ok(mx) && ok(my) && mx <= $x1 && my <= $y1 {
            let line = color.stroke_width(2);
            if ok(p.x[0]) && ok(p.x[2]) {
                $chart.draw_series(std::iter::once(PathElement::new(
                    vec![(p.x[0], my), (p.x[2].min($x1), my)],
                    line,
                )))?;
            }
            if ok(p.y[0]) && ok(p.y[2]) {
                $chart.draw_series(std::iter::once(PathElement::new(
                    vec![(mx, p.y[0]), (mx, p.y[2].min($y1))],
                    line,
                )))?;
            }
            with_marker!((mx, my), i, $n, color, $hollow, |e| {
                $chart.draw_series(std::iter::once(e))?;
            });
            // The name beside the point, staggered so that neighbours do not overwrite.
            let dy = -22 + 15 * (i % 4) as i32;
            $chart.draw_series(std::iter::once(
                EmptyElement::at((mx, my))
                    + Text::new(
                        p.name.clone(),
                        (14, dy),
                        (FONT, 14).into_font().color(&color),
                    ),
            ))?;
        }
    }};
}

/// The Pareto plot: each point at its middle value with p5-p95 whiskers where its ends are
/// given, a distinct colour, marker and size per point (a later point is drawn smaller on top,
/// so coinciding points stay visible), filled when nothing dominates it and hollow when
/// something does, its name beside it and in a legend panel to the right; log axes where the
/// values span more than a factor 10. Each axis is named by what its points are (`x_name`,
/// e.g. "median position error") and its unit; an axis with whiskers says so. Returns false
/// (nothing drawn) without a positive value.
pub fn pareto_plot(
    path: &Path,
    title: &str,
    (x_name, x_unit): (&str, &str),
    (y_name, y_unit): (&str, &str),
    points: &[ParetoPoint],
) -> Result<bool, DynErr> {
    register_font();
    let (Some((x0, x1, xlog)), Some((y0, y1, ylog))) = (
        axis_range(points.iter().flat_map(|p| p.x)),
        axis_range(points.iter().flat_map(|p| p.y)),
    ) else {
        return Ok(false);
    };
    let root = BitMapBackend::new(path, (1100, 640)).into_drawing_area();
    root.fill(&WHITE)?;
    let (plot, side) = root.split_horizontally(820);
    let scale = |log: bool| if log { " (log)" } else { "" };
    let whiskers = |w: bool| if w { ", whiskers p5-p95" } else { "" };
    let has = |v: &[f64; 3]| v[0].is_finite() && v[2].is_finite();
    let x_desc = format!(
        "{x_name} [{x_unit}]{}{}",
        scale(xlog),
        whiskers(points.iter().any(|p| has(&p.x)))
    );
    let y_desc = format!(
        "{y_name} [{y_unit}]{}{}",
        scale(ylog),
        whiskers(points.iter().any(|p| has(&p.y)))
    );
    let n = points.len();
    macro_rules! draw {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc(x_desc.as_str())
                .y_desc(y_desc.as_str())
                .label_style((FONT, 12))
                .draw()?;
            for (i, p) in points.iter().enumerate() {
                named_point!(chart, p, i, n, p.dominated, (x1, y1));
            }
        }};
    }
    let mut builder = ChartBuilder::on(&plot);
    builder
        .caption(title, (FONT, 18))
        .margin(16)
        .x_label_area_size(44)
        .y_label_area_size(64);
    match (xlog, ylog) {
        (true, true) => {
            draw!(builder.build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())?)
        }
        (true, false) => draw!(builder.build_cartesian_2d((x0..x1).log_scale(), y0..y1)?),
        (false, true) => draw!(builder.build_cartesian_2d(x0..x1, (y0..y1).log_scale())?),
        (false, false) => draw!(builder.build_cartesian_2d(x0..x1, y0..y1)?),
    }
    // The legend: each point's marker and name; hollow = dominated.
    side.draw(&Text::new("arms", (10, 40), (FONT, 15)))?;
    for (i, p) in points.iter().enumerate() {
        let y = 75 + 30 * i as i32;
        let color = color(i);
        with_marker!((20, y), i, n, color, p.dominated, |e| side.draw(&e)?);
        side.draw(&Text::new(
            format!(
                "{}{}",
                p.name,
                if p.dominated { " (dominated)" } else { "" }
            ),
            (44, y - 7),
            (FONT, 14).into_font().color(&color),
        ))?;
    }
    let y = 75 + 30 * n as i32 + 10;
    side.draw(&Text::new("filled: on the front", (10, y), (FONT, 12)))?;
    side.draw(&Text::new(
        "hollow: dominated on both axes",
        (10, y + 18),
        (FONT, 12),
    ))?;
    root.present()?;
    Ok(true)
}

/// What `campaign tune`'s plot shows.
pub struct TunePlot {
    /// Every gain flown: its (median position error, median ISV), whether stable.
    pub gains: Vec<([f64; 2], bool)>,
    /// Indices into `gains` of the front (nothing flown better on both medians), by rising
    /// position error.
    pub front: Vec<usize>,
    /// The gain the rule picked, then the spec's arms on the same samples: each named, with
    /// the p5, p50 and p95 of its position error (`x`) and its ISV (`y`) over the samples
    /// (`dominated` is not read).
    pub named: Vec<ParetoPoint>,
    /// The median position target [m].
    pub target_m: f64,
}

impl TunePlot {
    /// The x (median position error) and y (median ISV) ranges over every point drawn and the
    /// target, each (low, high, log); `None` without a positive value.
    fn ranges(&self) -> Option<(Axis, Axis)> {
        let xs = self
            .gains
            .iter()
            .map(|g| g.0[0])
            .chain(self.named.iter().flat_map(|a| a.x))
            .chain(std::iter::once(self.target_m));
        let ys = self
            .gains
            .iter()
            .map(|g| g.0[1])
            .chain(self.named.iter().flat_map(|a| a.y));
        Some((axis_range(xs)?, axis_range(ys)?))
    }
}

/// `campaign tune`'s plot: every gain flown as a small grey point (a cross when past the
/// sampled loop's stability limit), the front joined by a line, the target as a dashed
/// vertical line, the pick and the spec's arms at their medians with p5-p95 whiskers (as in
/// the campaign's Pareto plot). Returns false (nothing drawn) without a positive value.
pub fn tune_plot(path: &Path, t: &TunePlot) -> Result<bool, DynErr> {
    register_font();
    let Some(((x0, x1, xlog), (y0, y1, ylog))) = t.ranges() else {
        return Ok(false);
    };
    let root = BitMapBackend::new(path, (1100, 640)).into_drawing_area();
    root.fill(&WHITE)?;
    let (plot, side) = root.split_horizontally(820);
    let scale = |log: bool| if log { " (log)" } else { "" };
    let x_desc = format!("median position error, t >= settle [m]{}", scale(xlog));
    let y_desc = format!("median ISV (Eq. 63) [m^2/s^3]{}", scale(ylog));
    let ok = |v: f64| v.is_finite() && v > 0.0;
    let in_range = |x: f64, y: f64| ok(x) && ok(y) && x <= x1 && y <= y1;
    let named = &t.named;
    let n = named.len();
    macro_rules! draw {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc(x_desc.as_str())
                .y_desc(y_desc.as_str())
                .label_style((FONT, 12))
                .draw()?;
            let grey = RGBColor(150, 150, 150);
            for (m, stable) in &t.gains {
                if !in_range(m[0], m[1]) {
                    continue;
                }
                if *stable {
                    chart.draw_series(std::iter::once(Circle::new(
                        (m[0], m[1]),
                        3,
                        grey.filled(),
                    )))?;
                } else {
                    chart.draw_series(std::iter::once(Cross::new(
                        (m[0], m[1]),
                        4,
                        grey.stroke_width(1),
                    )))?;
                }
            }
            let front: Vec<(f64, f64)> = t
                .front
                .iter()
                .map(|&i| (t.gains[i].0[0], t.gains[i].0[1]))
                .filter(|&(x, y)| in_range(x, y))
                .collect();
            chart.draw_series(std::iter::once(PathElement::new(
                front,
                BLACK.stroke_width(1),
            )))?;
            chart.draw_series(DashedLineSeries::new(
                vec![(t.target_m, y0), (t.target_m, y1)],
                6,
                4,
                BLACK.stroke_width(1),
            ))?;
            for (i, p) in named.iter().enumerate() {
                named_point!(chart, p, i, n, false, (x1, y1));
            }
        }};
    }
    let mut builder = ChartBuilder::on(&plot);
    builder
        .caption("Fixed gains flown over the samples", (FONT, 18))
        .margin(16)
        .x_label_area_size(44)
        .y_label_area_size(64);
    match (xlog, ylog) {
        (true, true) => {
            draw!(builder.build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())?)
        }
        (true, false) => draw!(builder.build_cartesian_2d((x0..x1).log_scale(), y0..y1)?),
        (false, true) => draw!(builder.build_cartesian_2d(x0..x1, (y0..y1).log_scale())?),
        (false, false) => draw!(builder.build_cartesian_2d(x0..x1, y0..y1)?),
    }
    tune_legend(&side, named, t.target_m)?;
    root.present()?;
    Ok(true)
}

/// The side panel of `campaign tune`'s plot: the pick's and the arms' markers and names, then
/// what the grey points, the black line and the dashed line (the target `target_m` [m]) are.
fn tune_legend(
    side: &DrawingArea<BitMapBackend, Shift>,
    named: &[ParetoPoint],
    target_m: f64,
) -> Result<(), DynErr> {
    let n = named.len();
    side.draw(&Text::new("medians, p5-p95 whiskers", (10, 40), (FONT, 15)))?;
    for (i, p) in named.iter().enumerate() {
        let y = 75 + 30 * i as i32;
        let color = color(i);
        with_marker!((20, y), i, n, color, false, |e| side.draw(&e)?);
        side.draw(&Text::new(
            p.name.clone(),
            (44, y - 7),
            (FONT, 14).into_font().color(&color),
        ))?;
    }
    let y = 75 + 30 * n as i32 + 10;
    for (k, line) in [
        "grey dot: a gain flown".to_string(),
        "grey cross: past the stability limit".into(),
        "black line: the gains' front".into(),
        format!("dashed: the target {target_m:.3e} m"),
    ]
    .iter()
    .enumerate()
    {
        side.draw(&Text::new(
            line.as_str(),
            (10, y + 18 * k as i32),
            (FONT, 12),
        ))?;
    }
    Ok(())
}
