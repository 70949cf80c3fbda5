//! Line charts of named series on shared axes, one PNG each: linear ([`lines`]) or with a
//! logarithmic y axis ([`lines_log`]); the training curves and `trainer eval`'s figures.
use std::path::Path;

use plotters::prelude::*;

use crate::axis::range_of;
use crate::style::{register_font, FONT};

type PlotResult = Result<(), Box<dyn std::error::Error>>;

/// One named line of a figure: (label, points, colour).
pub type Series = (String, Vec<(f64, f64)>, RGBColor);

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
