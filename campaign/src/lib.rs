//! Monte Carlo campaigns: every sample of a dispersed scenario flown by every arm (a paired
//! comparison), in-process on every core, sharded across processes or machines and merged.
//!
//! - [`arm`]: one arm (what flies with PD) and its table in the spec, checked key by key.
//! - [`spec`]: the campaign spec, the dispersion and sample k's scenario, which depends only on
//!   (seed, k), never on the shard split or the job count.
//! - [`fly`]: one sample flown by one arm: its report, and whether it failed.
//! - [`shard`]: which samples one process flies.
//! - [`records`]: `campaign.json` and the lines of `samples.jsonl` as serde structs, with the
//!   version of the campaign files.
//! - [`line`]: the checksum each line of `samples.jsonl` carries, which a merge checks.
//! - [`summary`]: `summary.json` (percentiles, paired counts, worst samples) from the lines of
//!   `samples.jsonl`, the same for one run and a merge of its shards; [`fault_summary`] its
//!   faults section, [`stats`] the percentiles and rank correlation.
//! - [`merge`]: shard folders into the files of one unsharded run.
//! - [`replay`]: one sample flown again, with the files `plant-sim simulate` flies it from.
//! - [`plots`]: `report.md` with the arms' Pareto plot and dominance verdict (median position
//!   error against median ISV), CDF plots of the main figures and the worst figure's scatter,
//!   drawn by the `plots` crate (as `campaign tune`'s plot is).
//! - [`chart`]: the units those PNGs name on their axes.
//! - [`tune`]: `campaign tune`, the fixed gain (or a reel law) picked on a spec's samples by a
//!   written rule; [`spread`]: the figures it compares, over the samples.
//! - [`gain_search`]: the grid search of a fixed gain that `campaign tune` and `trainer eval`
//!   share.
//! - [`fault_bound`]: what a sample's fault asks of its actuators against what they have, on
//!   its line.
use std::fmt;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use std::collections::BTreeMap;

use msgs::folder::campaign as files;
use serde::Deserialize;
use serde_json::{json, Map, Value};

pub mod arm;
mod chart;
pub mod fault_bound;
pub mod fault_summary;
pub mod fly;
pub mod gain_search;
pub mod line;
pub mod merge;
pub mod plots;
pub mod records;
pub mod replay;
pub mod shard;
pub mod spec;
pub mod spread;
pub mod stats;
pub mod summary;
pub mod tune;

pub use merge::merge;
pub use records::{CampaignMeta, SampleLine, ShardRecord};
pub use replay::{replay, Replayed};
pub use shard::Shard;
pub use spec::{Sample, Spec};

/// Why a campaign could not run, merge or replay.
#[derive(Debug)]
pub enum CampaignError {
    /// The spec file is not valid TOML or has an unknown key.
    Parse { path: PathBuf, message: String },
    /// A spec key has a value that cannot run; `key` is its dotted path.
    Spec { key: String, message: String },
    /// `--shard` (or the array variables) is not a shard of the campaign.
    Shard(String),
    /// Shard folders that do not make one campaign.
    Merge(String),
    /// A command-line value that cannot run (the message names the flag and the value).
    Usage(String),
    /// A file could not be read or written.
    Io { what: String, error: String },
    /// The `--out` folder is another run's or holds an earlier campaign's files.
    Out(msgs::file::OutFolderError),
}

impl fmt::Display for CampaignError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CampaignError::Parse { path, message } => write!(
                f,
                "campaign spec {} is not valid: {}",
                path.display(),
                message.trim_end()
            ),
            CampaignError::Spec { key, message } => {
                write!(f, "campaign spec key `{key}` {message}")
            }
            CampaignError::Shard(m) | CampaignError::Merge(m) | CampaignError::Usage(m) => {
                write!(f, "{m}")
            }
            CampaignError::Io { what, error } => write!(f, "{what}: {error}"),
            CampaignError::Out(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for CampaignError {}

/// A spec key whose value cannot run: `key` is its dotted path, `what` says why.
fn invalid(key: &str, what: impl std::fmt::Display) -> CampaignError {
    CampaignError::Spec {
        key: key.to_string(),
        message: what.to_string(),
    }
}

fn io_err(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> CampaignError {
    let what = what.into();
    move |e| CampaignError::Io {
        what,
        error: e.to_string(),
    }
}

/// What identifies a campaign in every folder it writes (`campaign.json`).
pub fn meta(spec: &Spec, shard: Shard) -> CampaignMeta {
    let range = shard.range(spec.samples);
    CampaignMeta {
        arm_flies: spec
            .arms
            .iter()
            .map(|a| (a.name.clone(), a.flies()))
            .collect(),
        arms: spec.arms.iter().map(|a| a.name.clone()).collect(),
        dispersion: spec.dispersion.iter().map(|(k, _)| k.clone()).collect(),
        samples: spec.samples,
        seed: spec.seed,
        shard: ShardRecord {
            count: shard.count,
            end: range.end,
            first: range.start,
            index: shard.index,
        },
        spec: spec.path.display().to_string(),
        spec_hash: format!("{:016x}", spec.hash),
        version: records::VERSION,
    }
}

fn toml_to_json(v: &toml::Value) -> Value {
    match v {
        toml::Value::Float(f) => json!(f),
        toml::Value::Integer(i) => json!(i),
        toml::Value::Boolean(b) => json!(b),
        toml::Value::String(s) => json!(s),
        toml::Value::Array(a) => Value::Array(a.iter().map(toml_to_json).collect()),
        other => json!(other.to_string()),
    }
}

/// Sample `s` flown by every arm of `spec`, one run at a time ([`fly::fly`]): its line of
/// `samples.jsonl` (no newline).
pub fn sample_line(spec: &Spec, s: &Sample) -> Result<String, CampaignError> {
    let mut arms = BTreeMap::new();
    for arm in &spec.arms {
        let (o, _) = fly::fly::<std::io::Sink>(arm, s.scenario_for(arm), None)
            .map_err(io_err(format!("sample {}", s.index)))?;
        arms.insert(arm.name.clone(), o.to_json());
    }
    Ok(line_of(s, arms))
}

/// A sample's line from its arms' figures, with its checksum ([`line::seal`]); a faulted
/// sample's line also gives its fault's bound (`fault_bound`,
/// [`crate::fault_bound`]).
fn line_of(s: &Sample, arms: BTreeMap<String, Map<String, Value>>) -> String {
    let line = SampleLine {
        arms,
        fault_bound: crate::fault_bound::bound(&s.scenario).map(Into::into),
        index: s.index,
        params: s
            .params
            .iter()
            .map(|(k, v)| (k.clone(), toml_to_json(v)))
            .collect(),
        sensor_seed: s.sensor_seed,
        version: records::VERSION,
    };
    line::seal(&serde_json::to_string(&line).unwrap_or_default())
}

/// The samples `samples` flown by every arm of `spec`, all samples of one arm at once in lanes
/// ([`fly::fly_lanes`]): their lines of `samples.jsonl`, in order. Each line is the one
/// [`fly::fly`] gives the sample alone, whatever the samples flown beside it.
pub fn sample_lines(spec: &Spec, samples: &[Sample]) -> Result<Vec<String>, CampaignError> {
    let mut arms: Vec<BTreeMap<String, Map<String, Value>>> = vec![BTreeMap::new(); samples.len()];
    // Every arm of a sample sees the same sensor noise: drawn by the first arm, read by the rest.
    let mut memos = vec![plant_sim::closed_loop::sensors::NormalMemo::default(); samples.len()];
    for arm in &spec.arms {
        let scenarios: Vec<&plant_sim::closed_loop::scenario::Scenario> =
            samples.iter().map(|s| s.scenario_for(arm)).collect();
        let first = samples.first().map_or(0, |s| s.index);
        let outcomes = fly::fly_lanes(arm, &scenarios, &mut memos)
            .map_err(io_err(format!("samples from {first}")))?;
        for (m, o) in arms.iter_mut().zip(outcomes) {
            m.insert(arm.name.clone(), o.to_json());
        }
    }
    Ok(samples
        .iter()
        .zip(arms)
        .map(|(s, arms)| line_of(s, arms))
        .collect())
}

/// Samples flown at once in lanes by default ([`RunOptions::lanes`]): two chunks of the
/// plant's four-wide lanes.
pub const DEFAULT_LANES: usize = 8;

/// How a run is carried out.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub out: PathBuf,
    pub shard: Shard,
    /// Worker threads (>= 1).
    pub jobs: usize,
    /// Samples each worker flies at once, in lanes (>= 1; [`DEFAULT_LANES`]); 1 flies one run
    /// at a time ([`fly::fly`]). Any count writes the same `samples.jsonl`.
    pub lanes: usize,
    /// Progress bar on a terminal, log lines otherwise; `false`: neither.
    pub progress: bool,
    /// Replace an earlier campaign's files in `out` (refused otherwise).
    pub force: bool,
}

/// The files a campaign run writes into its folder whose presence marks an earlier campaign
/// there (`--force` replaces them; the plots are redrawn).
pub const CAMPAIGN_FILES: &[&str] = &[files::SAMPLES, files::META, files::SUMMARY, files::REPORT];

/// What a run did.
#[derive(Debug, Clone)]
pub struct RunStats {
    pub samples: u64,
    pub arms: usize,
    pub seconds: f64,
    pub jobs: usize,
}

struct Progress {
    bar: Option<indicatif::ProgressBar>,
    log: bool,
    total: u64,
    done: AtomicU64,
    started: Instant,
    last_log: Mutex<f64>,
}

impl Progress {
    fn new(total: u64, enabled: bool) -> Progress {
        let tty = enabled && std::io::stderr().is_terminal();
        let bar = tty.then(|| {
            let b = indicatif::ProgressBar::new(total);
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "campaign {bar:40} {pos}/{len} samples, {per_sec}, eta {eta}",
            ) {
                b.set_style(style);
            }
            b
        });
        Progress {
            bar,
            log: enabled && !tty,
            total,
            done: AtomicU64::new(0),
            started: Instant::now(),
            last_log: Mutex::new(0.0),
        }
    }

    fn tick(&self) {
        let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        if let Some(b) = &self.bar {
            b.inc(1);
        } else if self.log {
            let t = self.started.elapsed().as_secs_f64();
            let mut last = self.last_log.lock().unwrap_or_else(|e| e.into_inner());
            if t - *last >= 5.0 || done == self.total {
                *last = t;
                eprintln!(
                    "campaign: {done}/{} samples, {t:.1} s, {:.1} samples/s",
                    self.total,
                    done as f64 / t.max(1e-9)
                );
            }
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// Runs `f` on every index of `range` on `jobs` threads; the results in index order.
fn parallel<T: Send>(
    range: std::ops::Range<u64>,
    jobs: usize,
    f: impl Fn(u64) -> Result<T, CampaignError> + Sync,
) -> Result<Vec<T>, CampaignError> {
    let next = AtomicU64::new(range.start);
    let out: Mutex<Vec<(u64, T)>> = Mutex::new(Vec::new());
    let failed: Mutex<Option<(u64, CampaignError)>> = Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..jobs.max(1) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= range.end {
                    return;
                }
                match f(i) {
                    Ok(v) => out.lock().unwrap_or_else(|e| e.into_inner()).push((i, v)),
                    Err(e) => {
                        let mut g = failed.lock().unwrap_or_else(|e| e.into_inner());
                        if g.as_ref().is_none_or(|(j, _)| i < *j) {
                            *g = Some((i, e));
                        }
                        next.store(range.end, Ordering::Relaxed);
                        return;
                    }
                }
            });
        }
    });
    if let Some((_, e)) = failed.into_inner().unwrap_or_else(|e| e.into_inner()) {
        return Err(e);
    }
    let mut v = out.into_inner().unwrap_or_else(|e| e.into_inner());
    v.sort_by_key(|(i, _)| *i);
    Ok(v.into_iter().map(|(_, t)| t).collect())
}

/// Samples whose draws are checked before a run takes its folder: a refused draw among them
/// leaves nothing written. Later samples are drawn as they fly, so memory does not grow with
/// the campaign's size.
pub const CHECKED_FIRST: u64 = 1024;

/// Runs `f` on every index of `0..groups` on `jobs` threads and hands each result to `sink`
/// in index order, as soon as it and those before it are done. At most `window` groups are
/// taken past the first one not yet handed on, so the results held wait in a bounded queue
/// whatever the count. The first failure (of `f` at the lowest index, or of `sink`) stops
/// the taking of new groups; the results before it are still handed on, then it is returned.
fn stream<T: Send>(
    groups: u64,
    jobs: usize,
    window: u64,
    f: impl Fn(u64) -> Result<T, CampaignError> + Sync,
    mut sink: impl FnMut(T) -> Result<(), CampaignError>,
) -> Result<(), CampaignError> {
    struct State<T> {
        next_take: u64,
        next_give: u64,
        in_flight: usize,
        done: std::collections::BTreeMap<u64, T>,
        failed: Option<(u64, CampaignError)>,
        /// No more groups are taken.
        stop: bool,
    }
    let state = Mutex::new(State {
        next_take: 0,
        next_give: 0,
        in_flight: 0,
        done: std::collections::BTreeMap::new(),
        failed: None,
        stop: false,
    });
    let changed = std::sync::Condvar::new();
    let lock = || state.lock().unwrap_or_else(|e| e.into_inner());
    let window = window.max(1);
    std::thread::scope(|s| {
        for _ in 0..jobs.max(1) {
            s.spawn(|| loop {
                let g = {
                    let mut st = lock();
                    while !st.stop && st.next_take < groups && st.next_take >= st.next_give + window
                    {
                        st = changed.wait(st).unwrap_or_else(|e| e.into_inner());
                    }
                    if st.stop || st.next_take >= groups {
                        return;
                    }
                    st.next_take += 1;
                    st.in_flight += 1;
                    st.next_take - 1
                };
                let r = f(g);
                let mut st = lock();
                st.in_flight -= 1;
                match r {
                    Ok(v) => {
                        st.done.insert(g, v);
                    }
                    Err(e) => {
                        if st.failed.as_ref().is_none_or(|(j, _)| g < *j) {
                            st.failed = Some((g, e));
                        }
                        st.stop = true;
                    }
                }
                changed.notify_all();
            });
        }
        // This thread hands the results on, in order.
        loop {
            let mut st = lock();
            let next = st.next_give;
            if next == groups {
                return Ok(());
            }
            match st.done.remove(&next) {
                Some(v) => {
                    drop(st);
                    let r = sink(v);
                    let mut st = lock();
                    st.next_give += 1;
                    if let Err(e) = r {
                        st.stop = true;
                        changed.notify_all();
                        return Err(e);
                    }
                    changed.notify_all();
                }
                None if st.failed.as_ref().is_some_and(|(j, _)| *j <= next)
                    || (st.failed.is_some() && st.in_flight == 0) =>
                {
                    let (_, e) = st.failed.take().expect("a failure");
                    return Err(e);
                }
                None => drop(changed.wait(st).unwrap_or_else(|e| e.into_inner())),
            }
        }
    })
}

/// `samples.jsonl` being written, line by line, with `campaign.json` beside it.
struct SamplesFile {
    path: PathBuf,
    file: std::io::BufWriter<std::fs::File>,
    lines: u64,
}

impl SamplesFile {
    /// Writes `campaign.json` (`meta`) into `out` and starts `samples.jsonl` there.
    fn create(out: &Path, meta: &CampaignMeta) -> Result<SamplesFile, CampaignError> {
        let p = out.join(files::META);
        std::fs::write(
            &p,
            (serde_json::to_string_pretty(meta).unwrap_or_default() + "\n").as_bytes(),
        )
        .map_err(io_err(format!("cannot write {}", p.display())))?;
        let path = out.join(files::SAMPLES);
        let file = std::fs::File::create(&path)
            .map_err(io_err(format!("cannot write {}", path.display())))?;
        Ok(SamplesFile {
            path,
            file: std::io::BufWriter::with_capacity(1 << 16, file),
            lines: 0,
        })
    }

    /// Appends `lines` (a group's) and hands them to the file, so a run stopped later keeps
    /// them.
    fn write(&mut self, lines: &[String]) -> Result<(), CampaignError> {
        use std::io::Write;
        let err = io_err(format!("cannot write {}", self.path.display()));
        let mut put = || -> std::io::Result<()> {
            for l in lines {
                self.file.write_all(l.as_bytes())?;
                self.file.write_all(b"\n")?;
            }
            self.file.flush()
        };
        put().map_err(err)?;
        self.lines += lines.len() as u64;
        Ok(())
    }

    /// Closes `samples.jsonl` and writes what is computed from all its lines, read back from
    /// the file: `summary.json`, `report.md` and the plots.
    fn finish(self, out: &Path, meta: &CampaignMeta) -> Result<u64, CampaignError> {
        use std::io::{BufRead, Write};
        let SamplesFile {
            path,
            mut file,
            lines,
        } = self;
        file.flush()
            .map_err(io_err(format!("cannot write {}", path.display())))?;
        drop(file);
        let read = std::fs::File::open(&path)
            .map_err(io_err(format!("cannot read {}", path.display())))?;
        // Each line as JSON (what the report's plots read) and typed (what the summary reads).
        let (mut json, mut typed): (Vec<Value>, Vec<SampleLine>) = (Vec::new(), Vec::new());
        for (n, l) in std::io::BufReader::new(read).lines().enumerate() {
            let l = l.map_err(io_err(format!("cannot read {}", path.display())))?;
            let v: Value = serde_json::from_str(&l).map_err(|e| {
                CampaignError::Merge(format!("{} line {}: {e}", path.display(), n + 1))
            })?;
            typed.push(SampleLine::deserialize(&v).map_err(|e| {
                CampaignError::Merge(format!(
                    "{} line {} is not a line of {}: {e}",
                    path.display(),
                    n + 1,
                    files::SAMPLES
                ))
            })?);
            json.push(v);
        }
        let write = |name: &str, bytes: &[u8]| {
            let p = out.join(name);
            std::fs::write(&p, bytes).map_err(io_err(format!("cannot write {}", p.display())))
        };
        let summary = summary::summarize(meta, &typed);
        drop(typed);
        write(
            files::SUMMARY,
            (serde_json::to_string_pretty(&summary).unwrap_or_default() + "\n").as_bytes(),
        )?;
        let (meta, summary) = (to_json(meta), to_json(&summary));
        let md = plots::report(out, &meta, &summary, &json).map_err(|e| CampaignError::Io {
            what: format!("cannot draw the plots in {}", out.display()),
            error: e.to_string(),
        })?;
        write(files::REPORT, md.as_bytes())?;
        Ok(lines)
    }
}

/// Runs this shard of the campaign into `opts.out`: `campaign.json`, `samples.jsonl` (each
/// line written as soon as it and those before it are flown), then `summary.json`, `report.md`
/// and its plots from the lines read back from `samples.jsonl`. The first [`CHECKED_FIRST`]
/// samples' scenarios are drawn and checked before anything is written; each later one is
/// drawn when it flies (a refused draw stops the run, naming the sample, with the lines
/// before it kept). Memory does not grow with the number of samples until the summary.
pub fn run(spec: &Spec, opts: &RunOptions) -> Result<RunStats, CampaignError> {
    let range = opts.shard.range(spec.samples);
    let checked = range.start..range.end.min(range.start + CHECKED_FIRST);
    parallel(checked, opts.jobs, |i| spec.sample(i).map(drop))?;
    let _lock = msgs::file::take_out_folder(&opts.out, CAMPAIGN_FILES, opts.force)
        .map_err(CampaignError::Out)?;
    let meta = meta(spec, opts.shard);
    let mut file = SamplesFile::create(&opts.out, &meta)?;
    let progress = Progress::new(range.end - range.start, opts.progress);
    let started = Instant::now();
    let k = opts.lanes.max(1) as u64;
    let groups = (range.end - range.start).div_ceil(k);
    let jobs = opts.jobs.max(1);
    stream(
        groups,
        jobs,
        2 * jobs as u64,
        |g| {
            let first = range.start + g * k;
            let group = (first..(first + k).min(range.end))
                .map(|i| spec.sample(i))
                .collect::<Result<Vec<Sample>, _>>()?;
            // One lane: the samples fly one run at a time.
            let lines = if k == 1 {
                group.iter().map(|s| sample_line(spec, s)).collect()
            } else {
                sample_lines(spec, &group)
            };
            for _ in &group {
                progress.tick();
            }
            lines
        },
        |lines: Vec<String>| file.write(&lines),
    )?;
    progress.finish();
    let seconds = started.elapsed().as_secs_f64();
    let samples = file.finish(&opts.out, &meta)?;
    Ok(RunStats {
        samples,
        arms: spec.arms.len(),
        seconds,
        jobs: opts.jobs,
    })
}

/// `v` as JSON (what the report's plots read).
fn to_json(v: &impl serde::Serialize) -> Value {
    serde_json::to_value(v).unwrap_or(Value::Null)
}

/// The command that replays sample `index` of the campaign at `spec`.
pub fn replay_command(spec: &str, index: u64) -> String {
    format!("plant-sim campaign replay --spec {spec} --index {index} --out out/replay-{index}")
}

#[cfg(test)]
mod tests;
