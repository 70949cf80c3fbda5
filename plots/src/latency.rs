//! Latency histograms on a log count axis (as OSADL's latency plots draw them, so the rare
//! slow samples stay visible) and, below them, the latency of every step over the run
//! (`sil run`'s timing figure).
use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::style::{color, register_font, DynErr, FONT};

/// One histogram: its title and its count per bin (bin `j` holds the samples at or below
/// edge `j` and above edge `j - 1`; the last bin those above the last edge).
pub struct Bins<'a> {
    pub title: String,
    pub counts: &'a [u64],
}

/// One latency over the run: its name and its (simulated time [s], latency [us]) points.
pub type Series<'a> = (&'a str, Vec<(f64, f64)>);

/// The latency over the run: named series, and the time the run ends [s].
pub struct Strip<'a> {
    pub series: &'a [Series<'a>],
    pub t_end: f64,
}

/// The latency over the run, on a log axis: a stall shows as a spike at its place in the run.
fn latency_strip(area: &DrawingArea<BitMapBackend, Shift>, strip: &Strip) -> Result<(), DynErr> {
    let series = strip.series;
    let ys = || series.iter().flat_map(|(_, v)| v.iter().map(|p| p.1));
    let lo = ys().filter(|v| *v > 0.0).fold(f64::INFINITY, f64::min);
    let hi = ys().fold(0.0, f64::max);
    let t_end = strip.t_end;
    if !(lo.is_finite() && hi > 0.0) {
        return Ok(());
    }
    let mut chart = ChartBuilder::on(area)
        .caption("Latency over the run (each answered step)", (FONT, 16))
        .margin(8)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t_end, (lo * 0.8..hi * 1.25).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("simulated time t = k dt [s]")
        .y_desc("[us] (log)")
        .label_style((FONT, 11))
        .draw()?;
    for (i, (name, pts)) in series.iter().enumerate() {
        let color = color(i);
        chart
            .draw_series(
                pts.iter()
                    .filter(|p| p.1 > 0.0)
                    .map(|&p| Circle::new(p, 1, color.filled())),
            )?
            .label(*name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 3), (x + 12, y + 3)], color.filled()));
    }
    chart
        .configure_series_labels()
        .label_font((FONT, 12))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

/// A bin's label on the x axis: "<=50", "<=2ms", ">100ms" past the last edge.
fn bin_label(edges_us: &[f64], i: usize) -> String {
    match edges_us.get(i) {
        Some(e) if *e >= 1000.0 => format!("<={}ms", e / 1000.0),
        Some(e) => format!("<={e}"),
        None if i == edges_us.len() => match edges_us.last() {
            Some(e) if *e >= 1000.0 => format!(">{}ms", e / 1000.0),
            Some(e) => format!(">{e}"),
            None => String::new(),
        },
        None => String::new(),
    }
}

/// The histograms over the bins of `edges_us` [us], one panel each, and below them `strip`
/// when given; nothing is written without a histogram.
pub fn histograms(
    path: &Path,
    edges_us: &[f64],
    shown: &[Bins],
    strip: Option<&Strip>,
) -> Result<(), DynErr> {
    register_font();
    if shown.is_empty() {
        return Ok(());
    }
    let panels = shown.len() + usize::from(strip.is_some());
    let root = BitMapBackend::new(path, (1100, 300 * panels as u32)).into_drawing_area();
    root.fill(&WHITE)?;
    let areas = root.split_evenly((panels, 1));
    if let Some(strip) = strip {
        latency_strip(&areas[shown.len()], strip)?;
    }
    let nbins = edges_us.len() as u32 + 1;
    for (i, (area, h)) in areas.iter().zip(shown).enumerate() {
        let max = h.counts.iter().copied().max().unwrap_or(1).max(1) as f64;
        let mut chart = ChartBuilder::on(area)
            .caption(h.title.as_str(), (FONT, 16))
            .margin(8)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(
                (0u32..nbins).into_segmented(),
                (0.5f64..max * 2.0).log_scale(),
            )?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(nbins as usize + 1)
            .x_label_formatter(&|v| match v {
                SegmentValue::CenterOf(i) | SegmentValue::Exact(i) => {
                    bin_label(edges_us, *i as usize)
                }
                SegmentValue::Last => String::new(),
            })
            .x_desc("latency bin [us]")
            .y_desc("samples (log)")
            .y_label_formatter(&|v| format!("{}", v.round() as u64))
            .label_style((FONT, 11))
            .draw()?;
        let color = color(i);
        chart.draw_series(
            Histogram::vertical(&chart)
                .style(color.filled())
                .margin(3)
                .baseline(0.5)
                .data(
                    h.counts
                        .iter()
                        .enumerate()
                        .filter(|(_, c)| **c > 0)
                        .map(|(j, c)| (j as u32, *c as f64)),
                ),
        )?;
    }
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::bin_label;

    #[test]
    fn bin_labels_name_each_bins_upper_edge_and_the_last_bin_past_it() {
        let edges = [1.0, 50.0, 2000.0, 100000.0];
        let labels: Vec<String> = (0..=edges.len() + 1)
            .map(|i| bin_label(&edges, i))
            .collect();
        assert_eq!(labels, ["<=1", "<=50", "<=2ms", "<=100ms", ">100ms", ""]);
    }
}
