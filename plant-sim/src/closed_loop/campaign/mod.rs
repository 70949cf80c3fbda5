//! Monte Carlo campaigns: every sample of a dispersed scenario flown by every arm (a paired
//! comparison), in-process on every core, sharded across processes or machines and merged.
//!
//! - [`arm`]: one arm (what flies with PD) and its table in the spec, checked key by key.
//! - [`spec`]: the campaign spec, the dispersion and sample k's scenario, which depends only on
//!   (seed, k), never on the shard split or the job count.
//! - [`fly`]: one sample flown by one arm: its report, and whether it failed.
//! - [`line`]: the checksum each line of `samples.jsonl` carries, which a merge checks.
//! - [`summary`]: `summary.json` (percentiles, paired counts, worst samples) from the lines of
//!   `samples.jsonl`, the same for one run and a merge of its shards.
//! - [`plots`]: `report.md` with the arms' Pareto plot and dominance verdict (median position
//!   error against median ISV), CDF plots of the main figures and the worst figure's scatter.
//! - [`pareto`]: the Pareto plots of the arms and of `campaign tune`.
//! - [`tune`]: `campaign tune`, the fixed gain picked on a spec's samples by a written rule.
use std::fmt;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use std::collections::BTreeMap;

use serde::Deserialize;
use serde_json::{json, Map, Value};

pub mod arm;
pub mod fault_summary;
pub mod fly;
pub mod line;
pub mod pareto;
pub mod plots;
pub mod records;
pub mod spec;
pub mod stats;
pub mod summary;
pub mod tune;
pub mod tune_reel;

pub use records::{CampaignMeta, SampleLine, ShardRecord};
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

/// Shard `index` of `count`: the samples [index * n / count, (index + 1) * n / count).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

impl Shard {
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// The sample indices of this shard of `samples`.
    pub fn range(&self, samples: u64) -> std::ops::Range<u64> {
        let at = |i: u64| ((i as u128 * samples as u128) / self.count as u128) as u64;
        at(self.index)..at(self.index + 1)
    }

    /// Parses `I/N`.
    pub fn parse(s: &str) -> Result<Shard, CampaignError> {
        let bad = || {
            CampaignError::Shard(format!(
                "--shard {s} is not allowed: write I/N with 0 <= I < N (e.g. 0/4)"
            ))
        };
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        Shard::new(index, count).map_err(|_| bad())
    }

    fn new(index: u64, count: u64) -> Result<Shard, CampaignError> {
        if count == 0 || index >= count {
            return Err(CampaignError::Shard(format!(
                "shard {index} of {count} is not allowed: need 0 <= index < count"
            )));
        }
        Ok(Shard { index, count })
    }

    /// The shard: `--shard` when given; else a Slurm array task (`SLURM_ARRAY_TASK_ID` less
    /// `SLURM_ARRAY_TASK_MIN`, of `SLURM_ARRAY_TASK_COUNT`); else a Kubernetes Indexed Job
    /// (`JOB_COMPLETION_INDEX` of `--shard-count`); else the whole campaign. `env` reads a
    /// variable (`std::env::var` in the binary).
    pub fn resolve(
        flag: Option<&str>,
        shard_count: Option<u64>,
        env: impl Fn(&str) -> Option<String>,
    ) -> Result<Shard, CampaignError> {
        if let Some(s) = flag {
            return Shard::parse(s);
        }
        let num = |name: &str| -> Result<Option<u64>, CampaignError> {
            env(name)
                .map(|v| {
                    v.trim().parse::<u64>().map_err(|_| {
                        CampaignError::Shard(format!(
                            "{name}={v} is not a whole number; unset it or pass --shard I/N"
                        ))
                    })
                })
                .transpose()
        };
        if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
            let count = num("SLURM_ARRAY_TASK_COUNT")?.ok_or_else(|| {
                CampaignError::Shard(
                    "SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not; pass --shard I/N"
                        .into(),
                )
            })?;
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            return Shard::new(id.saturating_sub(min), count);
        }
        if let Some(i) = num("JOB_COMPLETION_INDEX")? {
            let count = shard_count.ok_or_else(|| {
                CampaignError::Shard(
                    "JOB_COMPLETION_INDEX is set: pass --shard-count N (the Job's completions)"
                        .into(),
                )
            })?;
            return Shard::new(i, count);
        }
        match shard_count {
            Some(_) => Err(CampaignError::Shard(
                "--shard-count needs JOB_COMPLETION_INDEX (a Kubernetes Indexed Job); \
                 elsewhere pass --shard I/N"
                    .into(),
            )),
            None => Ok(Shard::WHOLE),
        }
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
/// [`crate::closed_loop::fault_bound`]).
fn line_of(s: &Sample, arms: BTreeMap<String, Map<String, Value>>) -> String {
    let line = SampleLine {
        arms,
        fault_bound: crate::closed_loop::fault_bound::bound(&s.scenario).map(Into::into),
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
    let mut memos = vec![crate::closed_loop::sensors::NormalMemo::default(); samples.len()];
    for arm in &spec.arms {
        let scenarios: Vec<&crate::closed_loop::scenario::Scenario> =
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
pub const CAMPAIGN_FILES: &[&str] = &[
    "samples.jsonl",
    "campaign.json",
    "summary.json",
    "report.md",
];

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
        let p = out.join("campaign.json");
        std::fs::write(
            &p,
            (serde_json::to_string_pretty(meta).unwrap_or_default() + "\n").as_bytes(),
        )
        .map_err(io_err(format!("cannot write {}", p.display())))?;
        let path = out.join("samples.jsonl");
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
                    "{} line {} is not a line of samples.jsonl: {e}",
                    path.display(),
                    n + 1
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
            "summary.json",
            (serde_json::to_string_pretty(&summary).unwrap_or_default() + "\n").as_bytes(),
        )?;
        let (meta, summary) = (to_json(meta), to_json(&summary));
        let md = plots::report(out, &meta, &summary, &json).map_err(|e| CampaignError::Io {
            what: format!("cannot draw the plots in {}", out.display()),
            error: e.to_string(),
        })?;
        write("report.md", md.as_bytes())?;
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

/// The `campaign.json` at `p`.
fn read_meta(p: &Path) -> Result<CampaignMeta, CampaignError> {
    let text = msgs::file::read_bounded_text(p, msgs::file::MAX_TEXT_LEN).map_err(|e| {
        CampaignError::Io {
            what: format!("cannot read {}", p.display()),
            error: e.to_string(),
        }
    })?;
    let meta: CampaignMeta = serde_json::from_str(&text).map_err(|e| {
        CampaignError::Merge(format!(
            "{} is not the campaign.json of a `campaign run`: {e}",
            p.display()
        ))
    })?;
    meta.check_version()
        .map_err(|e| CampaignError::Merge(format!("{} {e}", p.display())))?;
    Ok(meta)
}

/// Merges shard folders into `out`: the same `samples.jsonl` (sorted by index), `summary.json`
/// and report as one unsharded run. The shards must come from one spec and cover every sample
/// exactly once. An `out` that already holds a campaign's files is refused unless `force`
/// (then they are replaced), so a merge never overwrites a campaign silently.
pub fn merge(out: &Path, shards: &[PathBuf], force: bool) -> Result<u64, CampaignError> {
    let no_shards =
        || CampaignError::Merge("campaign merge needs at least one shard folder".into());
    if shards.is_empty() {
        return Err(no_shards());
    }
    let held: Vec<&str> = [
        "samples.jsonl",
        "campaign.json",
        "summary.json",
        "report.md",
    ]
    .into_iter()
    .filter(|f| std::fs::symlink_metadata(out.join(f)).is_ok())
    .collect();
    if !held.is_empty() && !force {
        return Err(CampaignError::Merge(format!(
            "--out {} already holds a campaign's files ({}); give another --out, or add --force \
             to replace them",
            out.display(),
            held.join(", ")
        )));
    }
    let mut first: Option<CampaignMeta> = None;
    let mut lines: Vec<(u64, String)> = Vec::new();
    for dir in shards {
        let mut m = read_meta(&dir.join("campaign.json"))?;
        // Shards of one campaign differ only in their shard.
        m.shard = ShardRecord::whole(m.samples);
        match &first {
            None => first = Some(m),
            Some(f) if *f == m => {}
            Some(f) => {
                return Err(CampaignError::Merge(format!(
                "{} is another campaign than {} (spec {:?} hash {:?} against {:?} hash {:?}): merge the \
                     shards of one spec only",
                dir.display(),
                shards[0].display(),
                m.spec,
                m.spec_hash,
                f.spec,
                f.spec_hash
            )))
            }
        }
        let p = dir.join("samples.jsonl");
        let text = msgs::file::read_bounded_text(&p, msgs::file::MAX_RECORD_LEN).map_err(|e| {
            CampaignError::Io {
                what: format!("cannot read {}", p.display()),
                error: e.to_string(),
            }
        })?;
        for (n, l) in text.lines().enumerate() {
            line::check(l).map_err(|why| {
                CampaignError::Merge(format!(
                    "{} line {} {why}; fly that shard again with `campaign run` (a merge takes \
                     only the lines a campaign wrote)",
                    p.display(),
                    n + 1
                ))
            })?;
            let v: SampleLine = serde_json::from_str(l).map_err(|e| {
                CampaignError::Merge(format!("{} line {}: {e}", p.display(), n + 1))
            })?;
            v.check_version()
                .map_err(|e| CampaignError::Merge(format!("{} line {} {e}", p.display(), n + 1)))?;
            lines.push((v.index, l.to_string()));
        }
    }
    let meta = first.ok_or_else(no_shards)?;
    let samples = meta.samples;
    lines.sort_by_key(|(i, _)| *i);
    for w in lines.windows(2) {
        if w[0].0 == w[1].0 {
            return Err(CampaignError::Merge(format!(
                "sample {} is in two shard folders: merge each shard once",
                w[0].0
            )));
        }
    }
    let have: Vec<u64> = lines.iter().map(|(i, _)| *i).collect();
    if have.len() as u64 != samples || have.iter().enumerate().any(|(k, i)| k as u64 != *i) {
        let missing = (0..samples).find(|i| have.binary_search(i).is_err());
        return Err(CampaignError::Merge(format!(
            "the shards hold {} of the campaign's {samples} samples (first missing: {}); merge \
             every shard's folder",
            have.len(),
            missing.map_or("none".into(), |i| i.to_string())
        )));
    }
    std::fs::create_dir_all(out).map_err(io_err(format!("cannot create {}", out.display())))?;
    let mut file = SamplesFile::create(out, &meta)?;
    let lines: Vec<String> = lines.into_iter().map(|(_, l)| l).collect();
    file.write(&lines)?;
    drop(lines);
    file.finish(out, &meta)?;
    Ok(samples)
}

/// What `campaign replay` wrote for one arm.
#[derive(Debug, Clone)]
pub struct Replayed {
    pub arm: String,
    pub dir: PathBuf,
    pub outcome: fly::Outcome,
}

/// Replays sample `index` into `out`: `scenario.toml` (the sample's scenario), `sample.json`
/// (its line of `samples.jsonl`) and, per arm, `ARM/scenario.toml` (the same with the arm's
/// `[policies]`, so `plant-sim simulate --scenario ARM/scenario.toml` flies it again),
/// `ARM/trace.csv` and `ARM/report.json`.
pub fn replay(spec: &Spec, index: u64, out: &Path) -> Result<Vec<Replayed>, CampaignError> {
    if index >= spec.samples {
        return Err(CampaignError::Shard(format!(
            "--index {index} is not a sample of this campaign (0..{})",
            spec.samples
        )));
    }
    let s = spec.sample(index)?;
    std::fs::create_dir_all(out).map_err(io_err(format!("cannot create {}", out.display())))?;
    let write = |p: PathBuf, bytes: &[u8]| {
        std::fs::write(&p, bytes).map_err(io_err(format!("cannot write {}", p.display())))
    };
    write(out.join("scenario.toml"), s.toml.as_bytes())?;
    let mut done = Vec::new();
    let mut arms = BTreeMap::new();
    for arm in &spec.arms {
        let dir = out.join(&arm.name);
        std::fs::create_dir_all(&dir)
            .map_err(io_err(format!("cannot create {}", dir.display())))?;
        let text = match arm.estimator {
            Some(on) => spec::with_estimator(&s.toml, on).map_err(|e| CampaignError::Io {
                what: "the sample's scenario".into(),
                error: e,
            })?,
            None => s.toml.clone(),
        };
        let mut table: toml::Table = toml::from_str(&text).map_err(|e| CampaignError::Io {
            what: "the sample's scenario".into(),
            error: e.to_string(),
        })?;
        let slot = |p: &Option<crate::closed_loop::policies::StartPolicy>| {
            toml::Value::String(p.as_ref().map_or("none".into(), |p| {
                p.file
                    .canonicalize()
                    .unwrap_or(p.file.clone())
                    .display()
                    .to_string()
            }))
        };
        let mut pol = toml::Table::new();
        pol.insert("tether".into(), slot(&arm.plan.tether));
        pol.insert("satellite".into(), slot(&arm.plan.satellite));
        if let Some(g) = arm.plan.fixed_gain {
            let mut t = toml::Table::new();
            t.insert("kp".into(), toml::Value::Float(g.kp));
            t.insert("kd".into(), toml::Value::Float(g.kd));
            pol.insert("fixed_gain".into(), toml::Value::Table(t));
        }
        if let Some(r) = arm.plan.reel_law {
            let mut t = toml::Table::new();
            t.insert("kp".into(), toml::Value::Float(r.kp));
            t.insert("kd".into(), toml::Value::Float(r.kd));
            t.insert("feed_forward".into(), toml::Value::Boolean(r.feed_forward));
            pol.insert("reel_law".into(), toml::Value::Table(t));
        }
        if let Some(l) = arm.plan.satellite_law {
            pol.insert(l.key().into(), l.to_toml());
        }
        if let Some(b) = arm.plan.satellite_base {
            pol.insert(
                crate::closed_loop::control::SatelliteBase::KEY.into(),
                b.to_toml(),
            );
        }
        table.insert("policies".into(), toml::Value::Table(pol));
        write(
            dir.join("scenario.toml"),
            toml::to_string(&table).unwrap_or_default().as_bytes(),
        )?;
        let tp = dir.join("trace.csv");
        let file = std::fs::File::create(&tp)
            .map_err(io_err(format!("cannot create {}", tp.display())))?;
        let scenario = s.scenario_for(arm);
        let mp = dir.join(crate::closed_loop::runlog::FILE_NAME);
        let log = crate::closed_loop::runlog::RunLog::new(scenario, false)
            .with_mcap_file(&mp)
            .map_err(io_err(format!("cannot create {}", mp.display())))?;
        let (outcome, _) = fly::fly_logged(arm, scenario, Some(file), Some(log)).map_err(
            io_err(format!("cannot write {} or {}", tp.display(), mp.display())),
        )?;
        let j = outcome.to_json();
        write(
            dir.join("report.json"),
            (serde_json::to_string_pretty(&j).unwrap_or_default() + "\n").as_bytes(),
        )?;
        arms.insert(arm.name.clone(), j);
        done.push(Replayed {
            arm: arm.name.clone(),
            dir,
            outcome,
        });
    }
    let line = line_of(&s, arms);
    write(out.join("sample.json"), (line + "\n").as_bytes())?;
    Ok(done)
}

/// The command that replays sample `index` of the campaign at `spec`.
pub fn replay_command(spec: &str, index: u64) -> String {
    format!("plant-sim campaign replay --spec {spec} --index {index} --out out/replay-{index}")
}

#[cfg(test)]
mod tests;
