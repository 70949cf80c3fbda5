//! `report.md` of a campaign and its PNGs: the CDF of each main figure per arm, and the worst
//! figure against the dispersed parameter that explains it best (plotters, bitmap backend, the
//! font shipped in the workspace's `assets/`).
use std::fmt::Write as _;
use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;
use serde_json::Value;

use super::summary::{arm_names, column, param_columns, MAIN_FIGURES, PARETO_FIGURES};

type DynErr = Box<dyn std::error::Error>;

const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../../../../assets/DejaVuSansMono.ttf");

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES);
    });
}

const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

fn unit_of(figure: &str) -> &'static str {
    match figure {
        f if f.starts_with("position_error") || f.starts_with("tether_length") => "m",
        f if f.starts_with("velocity_error") || f.starts_with("reel_speed") => "m/s",
        "isv" => "m^2/s^3",
        "peak_thrust" | "peak_thrust_norm" => "m/s^2",
        "peak_tension" => "N",
        "peak_voltage" => "V",
        _ => "",
    }
}

/// The range of positive finite values, for a log axis; None when there are none.
fn positive_range(cols: &[Vec<f64>]) -> Option<(f64, f64)> {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for v in cols.iter().flatten().filter(|v| v.is_finite() && **v > 0.0) {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    (lo <= hi).then(|| {
        if lo == hi {
            (lo * 0.5, hi * 2.0)
        } else {
            (lo / 1.2, hi * 1.2)
        }
    })
}

fn cdf_plot(path: &Path, figure: &str, arms: &[String], cols: &[Vec<f64>]) -> Result<bool, DynErr> {
    let Some((lo, hi)) = positive_range(cols) else {
        return Ok(false);
    };
    let root = BitMapBackend::new(path, (900, 520)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("CDF of {figure} per arm"), (FONT, 18))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(56)
        .build_cartesian_2d((lo..hi).log_scale(), 0.0..1.0)?;
    chart
        .configure_mesh()
        .x_desc(format!("{figure} [{}] (log)", unit_of(figure)))
        .y_desc("share of samples")
        .label_style((FONT, 12))
        .draw()?;
    for (i, (arm, c)) in arms.iter().zip(cols).enumerate() {
        let mut v: Vec<f64> = c
            .iter()
            .copied()
            .filter(|x| x.is_finite() && *x > 0.0)
            .collect();
        v.sort_by(f64::total_cmp);
        let n = c.len().max(1) as f64;
        let color = COLORS[i % COLORS.len()];
        chart
            .draw_series(LineSeries::new(
                v.iter().enumerate().map(|(k, x)| (*x, (k + 1) as f64 / n)),
                color.stroke_width(2),
            ))?
            .label(arm.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color));
    }
    chart
        .configure_series_labels()
        .label_font((FONT, 13))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()?;
    root.present()?;
    Ok(true)
}

fn scatter_plot(
    path: &Path,
    figure: &str,
    param: &str,
    x: &[f64],
    series: &[(String, Vec<f64>)],
) -> Result<bool, DynErr> {
    let ys: Vec<Vec<f64>> = series.iter().map(|(_, y)| y.clone()).collect();
    let Some((lo, hi)) = positive_range(&ys) else {
        return Ok(false);
    };
    let xs: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
    let (mut x0, mut x1) = xs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    if !(x0.is_finite() && x1.is_finite()) {
        (x0, x1) = (-0.5, 0.5);
    } else if x0 >= x1 {
        (x0, x1) = (x0 - 0.5, x0 + 0.5);
    }
    let pad = 0.03 * (x1 - x0);
    let root = BitMapBackend::new(path, (900, 520)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{figure} against {param}"), (FONT, 18))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(64)
        .build_cartesian_2d((x0 - pad)..(x1 + pad), (lo..hi).log_scale())?;
    chart
        .configure_mesh()
        .x_desc(param)
        .y_desc(format!("{figure} [{}] (log)", unit_of(figure)))
        .label_style((FONT, 12))
        .draw()?;
    for (i, (arm, y)) in series.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        chart
            .draw_series(
                x.iter()
                    .zip(y)
                    .filter(|(a, b)| a.is_finite() && b.is_finite() && **b > 0.0)
                    .map(|(a, b)| Circle::new((*a, *b), 2, color.filled())),
            )?
            .label(arm.as_str())
            .legend(move |(x, y)| Circle::new((x + 8, y), 3, color.filled()));
    }
    chart
        .configure_series_labels()
        .label_font((FONT, 13))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()?;
    root.present()?;
    Ok(true)
}

/// One point of a Pareto plot: a name, (p5, p50, p95) on x and on y, and whether another
/// point dominates it.
pub struct ParetoPoint {
    pub name: String,
    pub x: [f64; 3],
    pub y: [f64; 3],
    pub dominated: bool,
}

/// An axis range over the finite positive values, and whether a log scale helps (they span
/// more than a factor 10).
fn axis_range(v: impl Iterator<Item = f64>) -> Option<(f64, f64, bool)> {
    let (lo, hi) = v
        .filter(|x| x.is_finite() && *x > 0.0)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
    if lo > hi || lo.is_nan() {
        return None;
    }
    let log = hi / lo > 10.0;
    Some(if log {
        (lo / 1.5, hi * 1.5, true)
    } else {
        let pad = 0.08 * (hi - lo).max(0.05 * hi);
        ((lo - pad).max(0.0), hi + pad, false)
    })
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

/// The Pareto plot: each point at its medians with p5-p95 whiskers on both axes, a distinct
/// colour, marker and size per point (a later point is drawn smaller on top, so coinciding
/// points stay visible), filled when nothing dominates it and hollow when something does,
/// its name beside it and in a legend panel to the right; log axes where the values span more
/// than a factor 10. Returns false (nothing drawn) without a positive value.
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
    let x_desc = format!("median {x_name} [{x_unit}]{}, whiskers p5-p95", scale(xlog));
    let y_desc = format!("median {y_name} [{y_unit}]{}, whiskers p5-p95", scale(ylog));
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
                let color = COLORS[i % COLORS.len()];
                let ok = |v: f64| v.is_finite() && v > 0.0;
                let (mx, my) = (p.x[1], p.y[1]);
                if !(ok(mx) && ok(my)) {
                    continue;
                }
                let line = color.stroke_width(2);
                if ok(p.x[0]) && ok(p.x[2]) {
                    chart.draw_series(std::iter::once(PathElement::new(
                        vec![(p.x[0], my), (p.x[2], my)],
                        line,
                    )))?;
                }
                if ok(p.y[0]) && ok(p.y[2]) {
                    chart.draw_series(std::iter::once(PathElement::new(
                        vec![(mx, p.y[0]), (mx, p.y[2])],
                        line,
                    )))?;
                }
                with_marker!((mx, my), i, n, color, p.dominated, |e| {
                    chart.draw_series(std::iter::once(e))?;
                });
                // The name beside the point, staggered so that neighbours do not overwrite.
                let dy = -22 + 15 * (i % 4) as i32;
                chart.draw_series(std::iter::once(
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
        let color = COLORS[i % COLORS.len()];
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
        "hollow: dominated on both medians",
        (10, y + 18),
        (FONT, 12),
    ))?;
    root.present()?;
    Ok(true)
}

fn f(v: &Value) -> String {
    v.as_f64().map_or("-".into(), |x| format!("{x:.4}"))
}

/// Writes the PNGs into `out` and returns `report.md`.
pub fn report(
    out: &Path,
    meta: &Value,
    summary: &Value,
    lines: &[Value],
) -> Result<String, DynErr> {
    register_font();
    let arms = arm_names(meta);
    let mut md = String::new();
    writeln!(md, "# Campaign {}\n", meta["spec"].as_str().unwrap_or(""))?;
    writeln!(
        md,
        "{} samples, seed {}, spec hash {}; arms {} (each flies every sample; the later arms are \
         compared with `{}` sample by sample).\n",
        lines.len(),
        meta["seed"],
        meta["spec_hash"].as_str().unwrap_or(""),
        arms.iter()
            .map(|a| format!("`{a}`"))
            .collect::<Vec<_>>()
            .join(", "),
        arms.first().map_or("", |a| a.as_str())
    )?;
    writeln!(md, "## Figures per arm (t >= settle time for the errors)\n")?;
    writeln!(
        md,
        "| arm | figure | p50 | p95 | p99 | max |\n|---|---|---|---|---|---|"
    )?;
    for arm in &arms {
        for fig in MAIN_FIGURES.iter().chain(["clipped_commands"].iter()) {
            let s = &summary["arms"][arm]["figures"][*fig];
            writeln!(
                md,
                "| {arm} | {fig} | {} | {} | {} | {} |",
                f(&s["p50"]),
                f(&s["p95"]),
                f(&s["p99"]),
                f(&s["max"])
            )?;
        }
    }
    writeln!(
        md,
        "\nFailures (a `[pass]` criterion or a termination limit crossed):"
    )?;
    for arm in &arms {
        writeln!(
            md,
            "- `{arm}`: {} of {}",
            summary["arms"][arm]["failures"],
            lines.len()
        )?;
    }
    if arms.len() > 1 {
        writeln!(md, "\n## Paired comparison\n")?;
        writeln!(md, "| arms | figure | better | worse | worst ratio | at sample |\n|---|---|---|---|---|---|")?;
        for arm in &arms[1..] {
            let key = format!("{arm} vs {}", arms[0]);
            for fig in MAIN_FIGURES {
                let p = &summary["paired"][&key]["figures"][fig];
                writeln!(
                    md,
                    "| {key} | {fig} | {} | {} | {} | {} |",
                    p["better"],
                    p["worse"],
                    f(&p["worst_ratio"]),
                    p["worst_index"]
                )?;
            }
        }
    }
    for arm in arms.iter().skip(1) {
        let key = format!("{arm} vs {}", arms[0]);
        writeln!(
            md,
            "\n`{arm}` is worse than `{}` on at least one main figure in {} of {} samples.",
            arms[0],
            summary["paired"][&key]["worse_on_any_main_figure"],
            lines.len()
        )?;
    }
    pareto_section(&mut md, out, summary, &arms)?;
    writeln!(md, "\n## CDFs\n")?;
    for fig in MAIN_FIGURES {
        let cols: Vec<Vec<f64>> = arms.iter().map(|a| column(lines, a, fig)).collect();
        let name = format!("cdf-{}.png", fig.replace('.', "-"));
        if cdf_plot(&out.join(&name), fig, &arms, &cols)? {
            writeln!(md, "![{fig}]({name})\n")?;
        }
    }
    let w = &summary["worst_figure"];
    if let (Some(fig), Some(param)) = (w["figure"].as_str(), w["parameter"].as_str()) {
        let x = param_columns(lines, meta)
            .into_iter()
            .find(|(n, _)| n == param)
            .map(|(_, c)| c)
            .unwrap_or_default();
        let series: Vec<(String, Vec<f64>)> = arms
            .iter()
            .map(|a| (a.clone(), column(lines, a, fig)))
            .collect();
        writeln!(
            md,
            "## Worst figure\n\n`{fig}` of `{}` (worst ratio against `{}`: {}) is explained best by \
             `{param}` (Spearman {}).\n",
            w["arm"].as_str().unwrap_or(""),
            arms.first().map_or("", |a| a.as_str()),
            f(&w["worst_ratio"]),
            f(&w["spearman"])
        )?;
        if scatter_plot(&out.join("worst-scatter.png"), fig, param, &x, &series)? {
            writeln!(md, "![worst figure](worst-scatter.png)\n")?;
        }
    }
    writeln!(md, "## Worst samples by position error\n")?;
    for arm in &arms {
        writeln!(md, "`{arm}`:\n")?;
        for e in summary["worst"][arm]
            .as_array()
            .into_iter()
            .flatten()
            .take(5)
        {
            writeln!(
                md,
                "- sample {}: {} m{}: `{}`",
                e["index"],
                f(&e[super::summary::RANK_FIGURE]),
                if e["failed"].as_bool() == Some(true) {
                    " (failed)"
                } else {
                    ""
                },
                e["replay"].as_str().unwrap_or("")
            )?;
        }
        writeln!(md)?;
    }
    Ok(md)
}

/// report.md's Pareto section: the table, the dominance verdict and `pareto.png`.
fn pareto_section(
    md: &mut String,
    out: &Path,
    summary: &Value,
    arms: &[String],
) -> Result<(), DynErr> {
    let p = &summary["pareto"];
    let [xf, yf] = PARETO_FIGURES;
    writeln!(
        md,
        "\n## Pareto: median position error against median ISV\n\nOne point per arm at its \
         medians over the samples, whiskers from p5 to p95 on both axes. {}.\n",
        p["rule"].as_str().unwrap_or("")
    )?;
    writeln!(
        md,
        "| arm | position error p50 [m] | p5-p95 | ISV p50 [m^2/s^3] | p5-p95 | dominated by |\n\
         |---|---|---|---|---|---|"
    )?;
    let band = |a: &str, fig: &str| {
        let b = &p["arms"][a][fig];
        [&b["p5"], &b["p50"], &b["p95"]].map(|v| v.as_f64().unwrap_or(f64::NAN))
    };
    let names = |v: &Value| -> Vec<String> {
        v.as_array()
            .into_iter()
            .flatten()
            .filter_map(|x| x.as_str().map(|s| format!("`{s}`")))
            .collect()
    };
    let mut points = Vec::new();
    for arm in arms {
        let (x, y) = (band(arm, xf), band(arm, yf));
        let by = names(&p["arms"][arm]["dominated_by"]);
        writeln!(
            md,
            "| {arm} | {:.4e} | {:.3e} .. {:.3e} | {:.4} | {:.4} .. {:.4} | {} |",
            x[1],
            x[0],
            x[2],
            y[1],
            y[0],
            y[2],
            if by.is_empty() {
                "-".to_string()
            } else {
                by.join(", ")
            }
        )?;
        points.push(ParetoPoint {
            name: arm.clone(),
            x,
            y,
            dominated: !by.is_empty(),
        });
    }
    writeln!(md)?;
    for arm in arms {
        let by = names(&p["arms"][arm]["dominated_by"]);
        if by.is_empty() {
            writeln!(md, "- `{arm}` is not dominated.")?;
        } else {
            writeln!(md, "- `{arm}` is dominated by {}.", by.join(", "))?;
        }
    }
    if pareto_plot(
        &out.join("pareto.png"),
        "Arms: median position error against median ISV",
        ("position error, t >= settle", unit_of(xf)),
        ("ISV (Eq. 63)", unit_of(yf)),
        &points,
    )? {
        writeln!(md, "\n![Pareto](pareto.png)")?;
    }
    Ok(())
}

/// What `campaign tune`'s plot shows.
pub struct TunePlot {
    /// Every gain flown: the gain, its (median position error, median ISV), whether stable.
    pub gains: Vec<(crate::closed_loop::control::FixedGain, [f64; 2], bool)>,
    /// Indices into `gains` of the front (nothing flown better on both medians), by rising
    /// position error.
    pub front: Vec<usize>,
    /// The gain the rule picked and its spread over the samples.
    pub pick: (crate::closed_loop::control::FixedGain, super::tune::Spread),
    /// The spec's arms on the same samples.
    pub arms: Vec<(String, super::tune::Spread)>,
    /// The median position target [m].
    pub target_m: f64,
}

/// `campaign tune`'s plot: every gain flown as a small grey point (a cross when past the
/// sampled loop's stability limit), the front joined by a line, the target as a dashed
/// vertical line, the pick and the spec's arms at their medians with p5-p95 whiskers (as in
/// the campaign's Pareto plot). Returns false (nothing drawn) without a positive value.
pub fn tune_plot(path: &Path, t: &TunePlot) -> Result<bool, DynErr> {
    register_font();
    let xs = t
        .gains
        .iter()
        .map(|g| g.1[0])
        .chain(t.arms.iter().flat_map(|a| a.1.position))
        .chain(t.pick.1.position)
        .chain(std::iter::once(t.target_m));
    let ys = t
        .gains
        .iter()
        .map(|g| g.1[1])
        .chain(t.arms.iter().flat_map(|a| a.1.isv))
        .chain(t.pick.1.isv);
    let (Some((x0, x1, xlog)), Some((y0, y1, ylog))) = (axis_range(xs), axis_range(ys)) else {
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
    let pick_name = format!("pick kp {} kd {}", t.pick.0.kp, t.pick.0.kd);
    let named: Vec<(String, super::tune::Spread)> = std::iter::once((pick_name, t.pick.1))
        .chain(t.arms.iter().cloned())
        .collect();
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
            for (_, m, stable) in &t.gains {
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
                .map(|&i| (t.gains[i].1[0], t.gains[i].1[1]))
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
            for (i, (name, s)) in named.iter().enumerate() {
                let color = COLORS[i % COLORS.len()];
                let (mx, my) = (s.position[1], s.isv[1]);
                if !in_range(mx, my) {
                    continue;
                }
                let line = color.stroke_width(2);
                if ok(s.position[0]) && ok(s.position[2]) {
                    chart.draw_series(std::iter::once(PathElement::new(
                        vec![(s.position[0], my), (s.position[2].min(x1), my)],
                        line,
                    )))?;
                }
                if ok(s.isv[0]) && ok(s.isv[2]) {
                    chart.draw_series(std::iter::once(PathElement::new(
                        vec![(mx, s.isv[0]), (mx, s.isv[2].min(y1))],
                        line,
                    )))?;
                }
                with_marker!((mx, my), i, n, color, false, |e| {
                    chart.draw_series(std::iter::once(e))?;
                });
                let dy = -22 + 15 * (i % 4) as i32;
                chart.draw_series(std::iter::once(
                    EmptyElement::at((mx, my))
                        + Text::new(name.clone(), (14, dy), (FONT, 14).into_font().color(&color)),
                ))?;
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
    side.draw(&Text::new("medians, p5-p95 whiskers", (10, 40), (FONT, 15)))?;
    for (i, (name, _)) in named.iter().enumerate() {
        let y = 75 + 30 * i as i32;
        let color = COLORS[i % COLORS.len()];
        with_marker!((20, y), i, n, color, false, |e| side.draw(&e)?);
        side.draw(&Text::new(
            name.clone(),
            (44, y - 7),
            (FONT, 14).into_font().color(&color),
        ))?;
    }
    let y = 75 + 30 * n as i32 + 10;
    for (k, line) in [
        "grey dot: a gain flown".to_string(),
        "grey cross: past the stability limit".into(),
        "black line: the gains' front".into(),
        format!("dashed: the target {:.3e} m", t.target_m),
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
    root.present()?;
    Ok(true)
}
