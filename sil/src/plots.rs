//! PNG plots of a SIL run (plotters, bitmap backend, a font shipped in the workspace's `assets/`: no
//! system font or library is needed).
use std::collections::HashMap;
use std::path::Path;

use msgs::folder::run;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::stats::{Latency, BIN_EDGES_US};
use plant_sim::closed_loop::timing::Applied;
use plant_sim::closed_loop::timing::TimingRow;
use plant_sim::closed_loop::trace::TraceFile;

type DynErr = Box<dyn std::error::Error>;

use plant_sim::plot_style::{register_font, FONT};

const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Columns of a trace, by name.
struct Trace {
    cols: HashMap<String, Vec<f64>>,
}

impl Trace {
    fn read(path: &Path) -> Result<Trace, DynErr> {
        // The policy hash is hex; anything unparsable becomes NaN and is not drawn.
        Ok(Trace {
            cols: TraceFile::read(path)?.columns(),
        })
    }

    fn col(&self, name: &str) -> &[f64] {
        self.cols.get(name).map_or(&[], Vec::as_slice)
    }
}

fn range(series: &[Vec<f64>]) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in series.iter().flatten().filter(|v| v.is_finite()) {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    (lo - pad, hi + pad)
}

/// Decimals that tell apart the ticks of an axis spanning `span`.
fn tick_decimals(span: f64) -> usize {
    if !(span.is_finite() && span > 0.0) {
        return 1;
    }
    (1.0 - span.log10().floor()).clamp(0.0, 6.0) as usize
}

/// A tick label with `decimals` decimals; never "-0.0" (a tick at zero reads "0").
fn tick_label(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        "0".to_string()
    } else {
        s
    }
}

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
        let color = COLORS[i % COLORS.len()];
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
type Panel<'a> = (&'a str, &'a str, Vec<(&'a str, Vec<f64>)>);

fn time_plot(path: &Path, trace: &Trace, panels: &[Panel]) -> Result<(), DynErr> {
    let root = BitMapBackend::new(path, (1100, 380 * panels.len() as u32)).into_drawing_area();
    root.fill(&WHITE)?;
    let areas = root.split_evenly((panels.len(), 1));
    let t = trace.col("t");
    for (area, (title, y, series)) in areas.iter().zip(panels) {
        panel(area, title, y, t, series)?;
    }
    root.present()?;
    Ok(())
}

fn cols(trace: &Trace, names: &[&'static str]) -> Vec<(&'static str, Vec<f64>)> {
    names.iter().map(|n| (*n, trace.col(n).to_vec())).collect()
}

/// Round trip and controller wake-up of every answered step against the simulated time
/// t = k dt [us], on a log axis: a stall shows as a spike at its place in the run.
fn latency_strip(
    area: &DrawingArea<BitMapBackend, Shift>,
    rows: &[TimingRow],
    dt: f64,
) -> Result<(), DynErr> {
    let us = |a: u64, b: u64| (a as f64 - b as f64) * 1e-3;
    let answered: Vec<&TimingRow> = rows
        .iter()
        .filter(|r| r.applied == Applied::Answer)
        .collect();
    let series: [(&str, Vec<(f64, f64)>); 2] = [
        (
            "round_trip_us",
            answered
                .iter()
                .map(|r| {
                    (
                        r.step as f64 * dt,
                        us(r.plant_received_ns, r.state_published_ns),
                    )
                })
                .collect(),
        ),
        (
            "controller_wake_us",
            answered
                .iter()
                .map(|r| {
                    (
                        r.step as f64 * dt,
                        us(r.ctrl_received_ns, r.state_published_ns),
                    )
                })
                .collect(),
        ),
    ];
    let ys = || series.iter().flat_map(|(_, v)| v.iter().map(|p| p.1));
    let lo = ys().filter(|v| *v > 0.0).fold(f64::INFINITY, f64::min);
    let hi = ys().fold(0.0, f64::max);
    let t_end = rows.last().map_or(1.0, |r| r.step as f64 * dt).max(dt);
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
        let color = COLORS[i % COLORS.len()];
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

/// The latency histograms (a log count axis, as OSADL's latency plots draw them, so the rare
/// slow samples stay visible) and, below, the latency over the run.
fn histograms(
    path: &Path,
    lat: &[(&str, Latency)],
    rows: &[TimingRow],
    dt: f64,
) -> Result<(), DynErr> {
    let shown: Vec<&(&str, Latency)> = lat.iter().filter(|(_, l)| l.count > 0).collect();
    if shown.is_empty() {
        return Ok(());
    }
    let strip = !rows.is_empty();
    let panels = shown.len() + usize::from(strip);
    let root = BitMapBackend::new(path, (1100, 300 * panels as u32)).into_drawing_area();
    root.fill(&WHITE)?;
    let areas = root.split_evenly((panels, 1));
    if strip {
        latency_strip(&areas[shown.len()], rows, dt)?;
    }
    let nbins = BIN_EDGES_US.len() as u32 + 1;
    for (i, (area, (name, l))) in areas.iter().zip(&shown).enumerate() {
        let max = l
            .histogram
            .iter()
            .map(|b| b.count)
            .max()
            .unwrap_or(1)
            .max(1) as f64;
        let title = format!(
            "{name}: p50 {:.1}, p99 {:.1}, max {:.1} us ({} samples)",
            l.p50, l.p99, l.max, l.count
        );
        let mut chart = ChartBuilder::on(area)
            .caption(title, (FONT, 16))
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
                    match BIN_EDGES_US.get(*i as usize) {
                        Some(e) if *e >= 1000.0 => format!("<={}ms", e / 1000.0),
                        Some(e) => format!("<={e}"),
                        None if *i as usize == BIN_EDGES_US.len() => ">100ms".to_string(),
                        None => String::new(),
                    }
                }
                SegmentValue::Last => String::new(),
            })
            .x_desc("latency bin [us]")
            .y_desc("samples (log)")
            .y_label_formatter(&|v| format!("{}", v.round() as u64))
            .label_style((FONT, 11))
            .draw()?;
        let color = COLORS[i % COLORS.len()];
        chart.draw_series(
            Histogram::vertical(&chart)
                .style(color.filled())
                .margin(3)
                .baseline(0.5)
                .data(
                    l.histogram
                        .iter()
                        .enumerate()
                        .filter(|(_, b)| b.count > 0)
                        .map(|(j, b)| (j as u32, b.count as f64)),
                ),
        )?;
    }
    root.present()?;
    Ok(())
}

/// Writes the plots into `out` and returns their file names; a plot that fails is skipped
/// with a warning on stderr.
pub fn write_all(out: &Path, rows: &[TimingRow], lat: &[(&str, Latency)], dt: f64) -> Vec<String> {
    register_font();
    let mut written = Vec::new();
    let mut attempt = |name: &str, f: &dyn Fn(&Path) -> Result<(), DynErr>| match f(&out.join(name))
    {
        Ok(()) if out.join(name).is_file() => written.push(name.to_string()),
        Ok(()) => {}
        Err(e) => eprintln!("sil: plot {name} skipped: {e}"),
    };
    let trace = match Trace::read(&out.join(run::TRACE)) {
        Ok(t) if !t.col("t").is_empty() => Some(t),
        _ => None,
    };
    if let Some(trace) = &trace {
        let ld = trace.col("ld");
        let len_err = |n: &'static str| -> (&'static str, Vec<f64>) {
            (n, trace.col(n).iter().zip(ld).map(|(l, d)| l - d).collect())
        };
        attempt(run::TRACKING_PLOT, &|p| {
            time_plot(
                p,
                trace,
                &[
                    (
                        "Largest satellite position error (any axis)",
                        "|r - r_d| [m]",
                        cols(trace, &["pos_err"]),
                    ),
                    (
                        "Tether length error l - l_d",
                        "[m]",
                        vec![len_err("l12"), len_err("l23"), len_err("l13")],
                    ),
                ],
            )
        });
        attempt(run::TETHERS_PLOT, &|p| {
            time_plot(
                p,
                trace,
                &[
                    (
                        "Elongation dist/l - 1",
                        "[-]",
                        cols(trace, &["elong12", "elong23", "elong13"]),
                    ),
                    ("Tension", "[N]", cols(trace, &["T12", "T23", "T13"])),
                ],
            )
        });
        attempt(run::COMMANDS_PLOT, &|p| {
            time_plot(
                p,
                trace,
                &[
                    (
                        "Thrust accelerations",
                        "[m/s^2]",
                        cols(trace, &["ux1", "uy1", "ux2", "uy2", "ux3", "uy3"]),
                    ),
                    ("Reel voltages", "[V]", cols(trace, &["nu1", "nu2", "nu3"])),
                ],
            )
        });
    }
    attempt(run::TIMING_PLOT, &|p| histograms(p, lat, rows, dt));
    written
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_tell_ticks_apart_and_never_read_minus_zero() {
        assert_eq!(tick_label(-0.0001, tick_decimals(2.0)), "0");
        assert_eq!(tick_label(-0.0, 1), "0");
        assert_eq!(tick_label(-0.2, tick_decimals(1.0)), "-0.2");
        assert_eq!(tick_label(50.0, tick_decimals(100.0)), "50");
        assert_eq!(tick_label(0.015, tick_decimals(0.02)), "0.015");
        assert_eq!(tick_decimals(f64::NAN), 1);
    }
}
