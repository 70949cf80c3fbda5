//! The files of a SIL run, by concern:
//! - [`trace`]: the trace check (rows, non-finite values, malformed lines, envelope exits);
//! - [`pass`]: the steady state a short run does not have (the `[pass]` criteria are judged by
//!   `plant_sim::closed_loop::pass`, as in campaigns);
//! - `summary`: summary.json, written whole or not at all;
//! - `timing`: the latency figures and timing.json;
//! - `report`: report.md;
//! - `console`: the lines `sil run` prints.
//!
//! [`write_all`] reads back what the processes left (plant.json, timing.csv, trace.csv,
//! controller.log, pil.json), judges the run and writes the files; the plots come from
//! [`crate::plots`]. What the launcher knows of the run comes in as plain data
//! ([`Collected`]): this module does not reach back into the launcher.
use std::path::{Path, PathBuf};

use msgs::folder::run;
use plant_sim::closed_loop::pass::{PassFigures, PassJudge};
use plant_sim::closed_loop::policies::PolicyPlan;
use plant_sim::closed_loop::record::PlantRecord;
use plant_sim::closed_loop::scenario::Scenario;
use plant_sim::closed_loop::serve::TimeMode;
use plant_sim::closed_loop::timing::{TimingFile, TimingRow};
use serde_json::Value;

use crate::os;
use crate::record::{PolicySwap, ProcessExit, Summary};
use crate::run::{ControllerKind, TrustPlan};
use trace::TraceCheck;

mod console;
mod link;
pub mod pass;
mod report;
mod summary;
mod timing;
pub mod trace;

/// A log or record the run's processes left, read with a bound; empty when missing or refused.
pub(crate) fn read_run_file(p: &std::path::Path) -> String {
    msgs::file::read_bounded_text(p, msgs::file::MAX_RECORD_LEN).unwrap_or_default()
}

fn num(v: &Value, path: &[&str]) -> Option<f64> {
    let mut v = v;
    for p in path {
        v = v.get(p)?;
    }
    v.as_f64()
}

/// What the launcher hands to the output writers: what the run was asked and what the
/// launcher saw while it flew.
pub struct Collected<'a> {
    pub controller: ControllerKind,
    pub mode: TimeMode,
    /// `--no-mcap`: the plant wrote no run.mcap.
    pub no_mcap: bool,
    /// `--remote`: the controller flew on another host, and the plant's gateway left the
    /// link's files.
    pub remote: bool,
    /// `--quiet`: the short report is not printed.
    pub quiet: bool,
    /// Where the bridge of a `--controller pil` run writes pil.json (nothing there in a SIL
    /// run).
    pub pil_record: PathBuf,
    pub policies: &'a PolicyPlan,
    /// The firmware ELF a `--controller pil` run flies (`None`: a SIL run).
    pub firmware: Option<&'a pil::firmware::Identity>,
    /// The key the controller trusts (`[policies] trust`); `None`: unsigned policies fly.
    pub trust: Option<&'a TrustPlan>,
    pub policy_swaps: &'a [PolicySwap],
    pub scenario: &'a Scenario,
    pub scenario_path: Option<&'a Path>,
    pub out: &'a Path,
    pub prefix: &'a str,
    pub wall_s: f64,
    pub restarts: u32,
    pub controller_events: Vec<ProcessExit>,
    pub failures: Vec<String>,
    pub floor_us: Vec<f64>,
    pub conditions: os::Conditions,
}

/// A run's result: the exit code `sil` should return, and where the files are.
#[derive(Debug)]
pub struct RunResult {
    pub out: PathBuf,
    pub passed: bool,
    pub summary: Summary,
}

/// A file of the run that could not be written.
#[derive(Debug)]
pub struct WriteError {
    pub path: PathBuf,
    pub source: std::io::Error,
}

impl std::fmt::Display for WriteError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "cannot write {}: {}", self.path.display(), self.source)
    }
}

impl std::error::Error for WriteError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.source)
    }
}

/// Writes `text` to `out/name` whole or not at all (a full disk leaves no empty summary.json
/// behind), never through a link ([`msgs::file::write_atomic`]).
pub fn write_whole(out: &Path, name: &str, text: String) -> Result<(), WriteError> {
    let path = out.join(name);
    msgs::file::write_atomic(&path, text.as_bytes()).map_err(|source| WriteError { path, source })
}

/// plant.json, or `None` with the failure that it is missing or unreadable (a plant's error
/// joins the failures too).
fn read_plant(out: &Path, failures: &mut Vec<String>) -> Option<PlantRecord> {
    let plant = match PlantRecord::read(out) {
        Ok(Some(r)) => Some(r),
        Ok(None) => {
            failures.push("the plant wrote no plant.json (it was killed or crashed)".into());
            None
        }
        Err(e) => {
            failures.push(e.to_string());
            None
        }
    };
    if let Some(e) = plant.as_ref().and_then(|p| p.error.as_deref()) {
        failures.push(format!("plant: {e}"));
    }
    plant
}

/// timing.csv's rows and how many of its lines are malformed (a failure, as an unreadable
/// file is).
fn read_timing(out: &Path, failures: &mut Vec<String>) -> (Vec<TimingRow>, usize) {
    let timing_file = match TimingFile::read(&out.join(run::TIMING_CSV)) {
        Ok(t) => t,
        Err(e) => {
            failures.push(format!("{e}: the run has no latency figures"));
            TimingFile::default()
        }
    };
    let malformed: Vec<_> = timing_file.malformed().collect();
    if let Some(first) = malformed.first() {
        failures.push(format!(
            "timing.csv has {} malformed line(s), left out of the latency figures (first: line \
             {}, {})",
            malformed.len(),
            first.line,
            first.why
        ));
    }
    let malformed = malformed.len();
    (timing_file.rows, malformed)
}

/// The trace's failures: malformed lines, non-finite values, and a lockstep trace short of
/// its steps (judged only when nothing else failed: a failed process explains it).
fn judge_trace(trace: &TraceCheck, realtime: bool, steps_planned: u64, failures: &mut Vec<String>) {
    if trace.malformed > 0 {
        failures.push(format!(
            "the trace has {} malformed line(s) (not the torn last line of a killed plant)",
            trace.malformed
        ));
    }
    if trace.non_finite > 0 {
        failures.push(format!(
            "the trace holds {} non-finite values",
            trace.non_finite
        ));
    }
    if !realtime && trace.rows != steps_planned && failures.is_empty() {
        failures.push(format!(
            "lockstep trace has {} rows, {} steps were run: telemetry was lost",
            trace.rows, steps_planned
        ));
    }
}

/// The scenario's `[pass]` criteria on the plant's figures (steady-state ones only with a
/// steady state).
fn judge_pass(ctx: &mut Collected, plant: Option<&PlantRecord>, steady: bool) {
    match plant {
        Some(p) => ctx.failures.extend(
            ctx.scenario.pass.failures(&PassFigures {
                report: &p.report,
                steady,
                missed_commands: p.stats.as_ref().map(|s| s.missed_commands),
                safe_mode_steps: p
                    .stats
                    .as_ref()
                    .map_or(p.report.safe_mode_steps, |s| s.safe_mode_steps),
            }),
        ),
        None if !ctx.scenario.pass.is_empty() => ctx
            .failures
            .push("the [pass] criteria cannot be judged without the plant's figures".into()),
        None => {}
    }
}

/// A JSON record another process of the run wrote (pil.json), null when missing or not JSON.
fn read_json(path: &Path) -> Value {
    msgs::file::read_bounded_text(path, msgs::file::MAX_TEXT_LEN)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null)
}

/// The swaps' outcomes and the summary join the plant's MCAP log; the run's other files do
/// not depend on it.
fn complete_mcap(path: &Path, summary: &Value, dt: f64) {
    let swaps = summary["policy_swaps"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    match plant_sim::closed_loop::runlog::complete_sil(path, &swaps, summary, dt) {
        Ok(None) => {}
        Ok(Some(note)) => eprintln!("sil: {note}"),
        Err(e) => eprintln!("sil: {e}; the trace and summary.json are complete"),
    }
}

/// Writes every output file of the run and prints the short report.
pub fn write_all(mut ctx: Collected) -> Result<RunResult, WriteError> {
    let out = ctx.out;
    let plant = read_plant(out, &mut ctx.failures);
    let stats = plant.as_ref().and_then(|p| p.stats.as_ref());
    let mut report = plant.as_ref().map_or(Value::Null, |p| {
        serde_json::to_value(&p.report).unwrap_or(Value::Null)
    });
    let (rows, timing_malformed) = read_timing(out, &mut ctx.failures);
    let trace = trace::check_trace(&out.join(run::TRACE));
    let realtime = ctx.mode == TimeMode::Realtime;
    let steps_planned = ctx.scenario.steps + 1;
    judge_trace(&trace, realtime, steps_planned, &mut ctx.failures);
    let sim_s = trace.rows.saturating_sub(1) as f64 * ctx.scenario.dt;
    let no_steady = pass::no_steady_state(sim_s, ctx.scenario.settle_time, ctx.scenario.dt);
    if no_steady.is_some() {
        pass::drop_steady_figures(&mut report);
    }
    judge_pass(&mut ctx, plant.as_ref(), no_steady.is_none());
    let passed = ctx.failures.is_empty();
    let mode = if realtime { "realtime" } else { "lockstep" };
    let plant_wall = plant.as_ref().map(|p| p.wall_s);
    let log = read_run_file(&out.join(run::CONTROLLER_LOG));
    let monitor_trip = log
        .lines()
        .find(|l| l.contains("safety monitor tripped"))
        .map(|l| l.trim_start_matches("controller: ").to_string());
    let pil = read_json(&ctx.pil_record);
    let mcap_path = out.join(run::MCAP);
    let mcap = (!ctx.no_mcap && mcap_path.exists()).then_some(run::MCAP);
    let live = plant
        .as_ref()
        .and_then(|p| p.live.as_ref())
        .map_or(Value::Null, |l| {
            serde_json::to_value(l).unwrap_or(Value::Null)
        });
    let mut summary = summary::summary(
        &ctx,
        summary::Facts {
            mode,
            pil,
            trace,
            steps_planned,
            stats,
            log: &log,
            timing_malformed,
            plant_wall,
            sim_s,
            passed,
            monitor_trip: monitor_trip.as_deref(),
            no_steady,
            report,
            live,
            mcap,
        },
    );
    let mut timing = timing::timing(&ctx, &rows, stats, mode, realtime);
    if ctx.remote {
        let (link, link_rtt) = link::read(out);
        summary.link = Some(link::summary(
            link,
            &link_rtt,
            &timing.latencies(),
            ctx.restarts,
            &ctx.controller_events,
        ));
        timing.link_round_trip_us = Some(link_rtt);
    }
    let lat = timing.latencies();
    write_whole(out, run::SUMMARY, crate::record::to_file_text(&summary))?;
    // The readers below (the MCAP log's summary, report.md, the printed lines) read it as
    // the file holds it.
    let summary_json = serde_json::to_value(&summary).unwrap_or(Value::Null);
    if mcap.is_some() {
        complete_mcap(&mcap_path, &summary_json, ctx.scenario.dt);
    }
    write_whole(out, run::TIMING, crate::record::to_file_text(&timing))?;
    let plots = crate::plots::write_all(out, &rows, &lat, ctx.scenario.dt);
    let md = report::markdown(&ctx, &summary_json, &lat, &plots, monitor_trip.as_deref());
    write_whole(out, run::REPORT, md)?;
    if !ctx.quiet {
        print!("{}", console::short(&summary_json, &lat, out, ctx.policies));
    }
    Ok(RunResult {
        out: out.to_path_buf(),
        passed,
        summary,
    })
}
