//! Panels of time series sharing a time axis, one PNG (`sil run`'s tracking, tethers and
//! commands figures).
use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::axis::{range, tick_decimals, tick_label};
use crate::style::{color, register_font, DynErr, FONT};

/// One panel of time series sharing an axis.
fn panel(
    area: &DrawingArea<BitMapBackend, Shift>,
    title: &str,
    y_desc: &str,
    t: &[f64],
    series: &[(&str, Vec<f64>)],
) -> Result<(), DynErr> {
    let t_max = t.last().copied().unwrap_or(1.0).max(1e-9);
    let values: Vec<Vec<f64>> = series.iter().map(|(_, v)| v.clone()).collect();
    let (lo, hi) = range(&values);
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 18))
        .margin(8)
        .x_label_area_size(32)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t_max, lo..hi)?;
    let decimals = tick_decimals(hi - lo);
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc(y_desc)
        .y_label_formatter(&|v| tick_label(*v, decimals))
        .label_style((FONT, 12))
        .draw()?;
    // Curves that lie on each other (three tethers deploying alike) stay apart: the first is
    // drawn widest and each next one narrower on top, so every colour shows as a band.
    let n = series.len();
    for (i, (name, v)) in series.iter().enumerate() {
        let color = color(i);
        chart
            .draw_series(LineSeries::new(
                t.iter()
                    .zip(v)
                    .filter(|(_, y)| y.is_finite())
                    .map(|(&x, &y)| (x, y)),
                color.stroke_width(1 + 2 * (n - 1 - i) as u32),
            ))?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color));
    }
    chart
        .configure_series_labels()
        .label_font((FONT, 12))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    Ok(())
}

/// A panel: title, y axis description, named series.
pub type Panel<'a> = (&'a str, &'a str, Vec<(&'a str, Vec<f64>)>);

/// Panels of time series over the same times `t` [s], one above the other, as one PNG.
pub fn time_plot(path: &Path, t: &[f64], panels: &[Panel]) -> Result<(), DynErr> {
    register_font();
    let root = BitMapBackend::new(path, (1100, 380 * panels.len() as u32)).into_drawing_area();
    root.fill(&WHITE)?;
    let areas = root.split_evenly((panels.len(), 1));
    for (area, (title, y, series)) in areas.iter().zip(panels) {
        panel(area, title, y, t, series)?;
    }
    root.present()?;
    Ok(())
}
