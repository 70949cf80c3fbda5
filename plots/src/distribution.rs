//! The distribution of a figure over a campaign's samples: its CDF per arm, and its samples
//! against a dispersed parameter.
use std::path::Path;

use plotters::prelude::*;

use crate::axis::{log_tick, positive_range};
use crate::style::{color, register_font, DynErr, FONT};

/// The CDF of `figure` [`unit`] per arm (`cols[i]` are arm `i`'s samples) on a log axis;
/// a sample that is not finite and positive counts in the share but is not drawn. Returns
/// false (nothing drawn) without a positive value.
pub fn cdf_plot(
    path: &Path,
    figure: &str,
    unit: &str,
    arms: &[String],
    cols: &[Vec<f64>],
) -> Result<bool, DynErr> {
    register_font();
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
        .x_desc(format!("{figure} [{unit}] (log)"))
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
        let color = color(i);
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

/// `figure` [its unit] of each arm (`series`: name, one value per sample) against `param`
/// [its unit] (`x`, one value per sample), on a log y axis. Returns false (nothing drawn)
/// without a positive figure.
pub fn scatter_plot(
    path: &Path,
    (figure, unit): (&str, &str),
    (param, param_unit): (&str, &str),
    x: &[f64],
    series: &[(String, Vec<f64>)],
) -> Result<bool, DynErr> {
    register_font();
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
        .x_desc(format!("{param} [{param_unit}]"))
        .y_desc(format!("{figure} [{unit}] (log)"))
        .y_labels(6)
        .y_label_formatter(&|v| log_tick(*v))
        .label_style((FONT, 12))
        .draw()?;
    for (i, (arm, y)) in series.iter().enumerate() {
        let color = color(i);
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
