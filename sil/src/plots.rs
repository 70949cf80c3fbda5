//! PNG plots of a SIL run: what each figure shows, from the trace and the timing rows; the
//! `plots` crate draws them (a font shipped in the workspace's `assets/`: no system font or
//! library is needed).
use std::collections::HashMap;
use std::path::Path;

use msgs::folder::run;
use plots::latency::{histograms, Bins, Series, Strip};
use plots::timeseries::time_plot;
use plots::DynErr;

use crate::stats::{Latency, BIN_EDGES_US};
use plant_sim::closed_loop::timing::Applied;
use plant_sim::closed_loop::timing::TimingRow;
use plant_sim::closed_loop::trace::TraceFile;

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

fn cols(trace: &Trace, names: &[&'static str]) -> Vec<(&'static str, Vec<f64>)> {
    names.iter().map(|n| (*n, trace.col(n).to_vec())).collect()
}

/// Round trip and controller wake-up of every answered step against the simulated time
/// t = k dt [us]; the run's end [s].
fn latency_over_run(rows: &[TimingRow], dt: f64) -> ([Series<'static>; 2], f64) {
    let us = |a: u64, b: u64| (a as f64 - b as f64) * 1e-3;
    let answered: Vec<&TimingRow> = rows
        .iter()
        .filter(|r| r.applied == Applied::Answer)
        .collect();
    let series = [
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
    let t_end = rows.last().map_or(1.0, |r| r.step as f64 * dt).max(dt);
    (series, t_end)
}

/// The latency histograms of the channels with samples and, below, the latency over the run.
fn timing_plot(
    path: &Path,
    lat: &[(&str, Latency)],
    rows: &[TimingRow],
    dt: f64,
) -> Result<(), DynErr> {
    let counts: Vec<(String, Vec<u64>)> = lat
        .iter()
        .filter(|(_, l)| l.count > 0)
        .map(|(name, l)| {
            let title = format!(
                "{name}: p50 {:.1}, p99 {:.1}, max {:.1} us ({} samples)",
                l.p50, l.p99, l.max, l.count
            );
            (title, l.histogram.iter().map(|b| b.count).collect())
        })
        .collect();
    let shown: Vec<Bins> = counts
        .iter()
        .map(|(title, c)| Bins {
            title: title.clone(),
            counts: c,
        })
        .collect();
    let (series, t_end) = latency_over_run(rows, dt);
    let strip = Strip {
        series: &series,
        t_end,
    };
    histograms(
        path,
        &BIN_EDGES_US,
        &shown,
        (!rows.is_empty()).then_some(&strip),
    )
}

/// Writes the plots into `out` and returns their file names; a plot that fails is skipped
/// with a warning on stderr.
pub fn write_all(out: &Path, rows: &[TimingRow], lat: &[(&str, Latency)], dt: f64) -> Vec<String> {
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
                trace.col("t"),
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
                trace.col("t"),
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
                trace.col("t"),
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
    attempt(run::TIMING_PLOT, &|p| timing_plot(p, lat, rows, dt));
    written
}
