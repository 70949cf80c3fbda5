//! PNG figures with plotters' bitmap backend (no system libraries; the font ships in the
//! workspace's `assets/`, DejaVu Sans Mono, its licence beside it).
use std::path::Path;

use plotters::prelude::*;

use crate::curves::EpisodeRow;

use plant_sim::plot_style::{register_font, FONT};

type PlotResult = Result<(), Box<dyn std::error::Error>>;

/// One named line of a figure: (label, points, colour).
pub type Series = (String, Vec<(f64, f64)>, RGBColor);

fn range_of(ys: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for y in ys.filter(|y| y.is_finite()) {
        lo = lo.min(y);
        hi = hi.max(y);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        return (lo - 1.0, hi + 1.0);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// A moving average over `w` points (trailing), for readable training curves.
pub fn smooth(ys: &[f64], w: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(ys.len());
    let mut sum = 0.0;
    for i in 0..ys.len() {
        sum += ys[i];
        if i >= w {
            sum -= ys[i - w];
        }
        out.push(sum / (i + 1).min(w) as f64);
    }
    out
}

/// One or more named series on shared axes; `series` = (label, points, colour).
pub fn lines(
    path: &Path,
    title: &str,
    xlabel: &str,
    ylabel: &str,
    series: &[Series],
) -> PlotResult {
    register_font();
    let root = BitMapBackend::new(path, (1000, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    let (x0, x1) = range_of(series.iter().flat_map(|s| s.1.iter().map(|p| p.0)));
    let (y0, y1) = range_of(series.iter().flat_map(|s| s.1.iter().map(|p| p.1)));
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FONT, 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc(xlabel)
        .y_desc(ylabel)
        .draw()?;
    for (label, pts, colour) in series {
        let c = *colour;
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))?
            .label(label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

/// [`lines`] with a logarithmic y axis, for error magnitudes that span orders of magnitude
/// (metres for PD, millimetres for the learned levels): values below `floor` are drawn at it.
pub fn lines_log(
    path: &Path,
    title: &str,
    xlabel: &str,
    ylabel: &str,
    series: &[Series],
    floor: f64,
) -> PlotResult {
    register_font();
    let root = BitMapBackend::new(path, (1000, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    let (x0, x1) = range_of(series.iter().flat_map(|s| s.1.iter().map(|p| p.0)));
    let hi = series
        .iter()
        .flat_map(|s| s.1.iter().map(|p| p.1))
        .filter(|y| y.is_finite())
        .fold(floor * 10.0, f64::max);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FONT, 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, (floor..hi * 1.5).log_scale())?;
    chart
        .configure_mesh()
        .x_desc(xlabel)
        .y_desc(ylabel)
        .y_label_formatter(&|y| format!("{y:.0e}"))
        .draw()?;
    for (label, pts, colour) in series {
        let c = *colour;
        let pts = pts.iter().map(|&(x, y)| (x, y.max(floor)));
        chart
            .draw_series(LineSeries::new(pts, c.stroke_width(2)))?
            .label(label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

/// The paper's Figs. 9-10: episode reward and episode length per episode (raw and smoothed),
/// written as `<path>` (reward) and `<stem>_length.png`.
pub fn curves_png(path: &Path, level: &str, rows: &[EpisodeRow]) -> PlotResult {
    curves_compare_png(path, level, &[(String::from("main"), rows.to_vec())])
}

/// Training curves of several runs on shared axes (main run and ablations, Fig. 11).
pub fn curves_compare_png(
    path: &Path,
    level: &str,
    runs: &[(String, Vec<EpisodeRow>)],
) -> PlotResult {
    let palette = [BLUE, RED, GREEN, MAGENTA, CYAN, BLACK];
    let mut reward = Vec::new();
    let mut length = Vec::new();
    for (i, (name, rows)) in runs.iter().enumerate() {
        let w = (rows.len() / 50).clamp(1, 100);
        let r: Vec<f64> = rows.iter().map(|r| r.reward).collect();
        let l: Vec<f64> = rows.iter().map(|r| r.length as f64).collect();
        let x: Vec<f64> = rows.iter().map(|r| r.episode as f64).collect();
        let c = palette[i % palette.len()];
        reward.push((
            format!("{name} (moving mean of {w})"),
            x.iter().copied().zip(smooth(&r, w)).collect(),
            c,
        ));
        length.push((
            format!("{name} (moving mean of {w})"),
            x.iter().copied().zip(smooth(&l, w)).collect(),
            c,
        ));
    }
    lines(
        path,
        &format!("{level}: episode reward"),
        "episode",
        "episode reward",
        &reward,
    )?;
    let stem = path
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("curves");
    let lp = path.with_file_name(format!("{stem}_length.png"));
    lines(
        &lp,
        &format!("{level}: episode length"),
        "episode",
        "steps",
        &length,
    )
}
