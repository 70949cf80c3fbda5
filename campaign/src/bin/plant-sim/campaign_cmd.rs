//! `plant-sim campaign`: the subcommands `run`, `merge`, `tune` and `replay`, each a function
//! over the `campaign` crate.
use std::path::{Path, PathBuf};

use campaign::tune::{self, PositionTarget, TuneOptions};
use campaign::{self, RunOptions, Shard, Spec};

#[derive(clap::Subcommand)]
pub enum Cmd {
    /// Flies every sample of the spec (or of one shard) with every arm, on every core.
    Run {
        /// Campaign spec (TOML): base scenario, samples, seed, [dispersion], [arms].
        #[arg(long)]
        spec: PathBuf,
        /// Folder for samples.jsonl, summary.json, report.md and the plots.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// This process's shard, I/N (0-based). Without it: SLURM_ARRAY_TASK_ID /
        /// SLURM_ARRAY_TASK_COUNT, or JOB_COMPLETION_INDEX with --shard-count, or all.
        #[arg(long, value_name = "I/N")]
        shard: Option<String>,
        /// The number of shards of a Kubernetes Indexed Job (its completions).
        #[arg(long, value_name = "N")]
        shard_count: Option<u64>,
        /// Worker threads; default every core.
        #[arg(long, value_name = "J")]
        jobs: Option<usize>,
        /// Samples each worker flies at once, in lanes (the plants integrated together, the
        /// policy forwards batched); samples.jsonl is the same for any count.
        #[arg(long, value_name = "K", default_value_t = campaign::DEFAULT_LANES)]
        lanes: usize,
        /// No progress bar or progress lines.
        #[arg(long)]
        quiet: bool,
        /// Replace an earlier campaign's files in --out (refused without it).
        #[arg(long)]
        force: bool,
    },
    /// Merges shard folders into the samples.jsonl and summary.json of one unsharded run.
    Merge {
        /// Folder for the merged outputs.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// The shards' --out folders.
        #[arg(required = true, value_name = "SHARD_DIR")]
        shards: Vec<PathBuf>,
        /// Replace the campaign files --out already holds (refused without it).
        #[arg(long)]
        force: bool,
    },
    /// Picks the fixed extra satellite gain a control engineer would fly: a kp x kd grid
    /// flown over the spec's samples in place of one arm's satellite policy, widened and
    /// refined until the pick is bracketed; rule: among the gains whose median steady-state
    /// position error is at most --position-target, the lowest median ISV. Writes
    /// tune.json, tune.md and tune-pareto.png. Tune on a training dispersion
    /// (campaigns/training.toml), never on the one the arms are evaluated on. On an arm
    /// with a reel_law (--arm NAME) the grid is the reel law's kp [V/m] and kd [V s/m] in
    /// place of a tether policy, and the rule the fewest failed samples, then the lowest
    /// median tether length error, then the lower median position error; it writes
    /// tune.json and tune.md.
    Tune {
        /// Campaign spec (TOML); its arms fly the same samples, for comparison.
        #[arg(long)]
        spec: PathBuf,
        /// Folder for tune.json, tune.md and tune-pareto.png.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// The arm whose tether level the gains fly with; default the spec's first arm
        /// with a fixed_gain. On an arm with a scheduled_gain the gains are its stiff
        /// gain (its soft gain and its ramp as the arm sets them).
        #[arg(long)]
        arm: Option<String>,
        /// The first grid's kp values [s^-2], comma-separated.
        #[arg(long, value_name = "KP,..", default_value = tune::DEFAULT_KP, allow_hyphen_values = true)]
        kp: String,
        /// The first grid's kd values [s^-1], comma-separated.
        #[arg(long, value_name = "KD,..", default_value = tune::DEFAULT_KD, allow_hyphen_values = true)]
        kd: String,
        /// Refinements around the pick (each halves the grid's log step there).
        #[arg(long, default_value_t = tune::DEFAULT_REFINE)]
        refine: u32,
        /// Values the grid may grow by past each edge while the pick sits on it.
        #[arg(long, default_value_t = tune::DEFAULT_MAX_EXTEND)]
        max_extend: u32,
        /// The median steady-state position error a gain must meet: metres (0.01) or a
        /// share of the spec's first arm's median (2%).
        #[arg(long, value_name = "M|P%", default_value = tune::DEFAULT_TARGET, allow_hyphen_values = true)]
        position_target: String,
        /// Fly the spec's first N samples only (default all).
        #[arg(long, value_name = "N")]
        samples: Option<u64>,
        /// Worker threads; default every core.
        #[arg(long, value_name = "J")]
        jobs: Option<usize>,
        /// Samples each worker flies at once, in lanes; the figures are the same for any
        /// count.
        #[arg(long, value_name = "K", default_value_t = campaign::DEFAULT_LANES)]
        lanes: usize,
        /// No progress lines.
        #[arg(long)]
        quiet: bool,
    },
    /// Writes sample K's scenario, and per arm its trace and report.
    Replay {
        #[arg(long)]
        spec: PathBuf,
        /// The sample's index (samples.jsonl's `index`).
        #[arg(long, value_name = "K")]
        index: u64,
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
}

/// `--NAME` as a comma-separated list of gains, each finite and >= 0.
fn gains(name: &str, list: &str, unit: &str) -> Result<Vec<f64>, String> {
    let v: Vec<f64> = list
        .split(',')
        .map(|x| {
            let t = x.trim();
            t.parse::<f64>()
                .ok()
                .filter(|g| g.is_finite() && *g >= 0.0)
                .ok_or_else(|| {
                    format!(
                        "--{name} {t} is not allowed: give comma-separated gains [{unit}], \
                         each finite and >= 0 (e.g. --{name} 1,3,10)"
                    )
                })
        })
        .collect::<Result<_, _>>()?;
    Ok(v)
}

fn jobs_or_cores(jobs: Option<usize>) -> Result<usize, String> {
    match jobs {
        Some(0) => Err("--jobs 0 is not allowed: give at least 1".into()),
        Some(j) => Ok(j),
        None => Ok(std::thread::available_parallelism().map_or(1, |n| n.get())),
    }
}

fn check_lanes(lanes: usize) -> Result<(), String> {
    if lanes == 0 {
        return Err(
            "--lanes 0 is not allowed: give at least 1 (1 flies one sample at a time)".into(),
        );
    }
    Ok(())
}

pub fn main(cmd: Cmd) -> Result<(), Box<dyn std::error::Error>> {
    match cmd {
        Cmd::Run {
            spec,
            out,
            shard,
            shard_count,
            jobs,
            lanes,
            quiet,
            force,
        } => run(
            &spec,
            out,
            shard.as_deref(),
            shard_count,
            jobs,
            lanes,
            quiet,
            force,
        ),
        Cmd::Merge { out, shards, force } => merge(&out, &shards, force),
        Cmd::Tune {
            spec,
            out,
            arm,
            kp,
            kd,
            refine,
            max_extend,
            position_target,
            samples,
            jobs,
            lanes,
            quiet,
        } => {
            check_lanes(lanes)?;
            let opts = TuneOptions {
                kp: gains("kp", &kp, "s^-2")?,
                kd: gains("kd", &kd, "s^-1")?,
                target: PositionTarget::parse(&position_target)?,
                jobs: jobs_or_cores(jobs)?,
                lanes,
                out,
                arm,
                refine,
                max_extend,
                samples,
                progress: !quiet,
            };
            tune(&spec, &opts)
        }
        Cmd::Replay { spec, index, out } => replay(&spec, index, &out),
    }
}

/// `campaign run`: every sample of the spec (or of one shard) with every arm.
#[allow(clippy::too_many_arguments)]
fn run(
    spec: &Path,
    out: PathBuf,
    shard: Option<&str>,
    shard_count: Option<u64>,
    jobs: Option<usize>,
    lanes: usize,
    quiet: bool,
    force: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    check_lanes(lanes)?;
    let shard = Shard::resolve(shard, shard_count, |k| std::env::var(k).ok())?;
    let spec = Spec::load(spec)?;
    let jobs = jobs_or_cores(jobs)?;
    let range = shard.range(spec.samples);
    eprintln!(
        "campaign {}: samples {}..{} of {} (shard {}/{}), arms {}, jobs {jobs}, lanes {lanes}",
        spec.path.display(),
        range.start,
        range.end,
        spec.samples,
        shard.index,
        shard.count,
        spec.arms
            .iter()
            .map(|a| a.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    let stats = campaign::run(
        &spec,
        &RunOptions {
            out: out.clone(),
            shard,
            jobs,
            lanes,
            progress: !quiet,
            force,
        },
    )?;
    println!(
        "campaign: {} samples x {} arms in {:.2} s ({:.1} samples/s, {:.1} runs/s, jobs {}); \
         wrote {}/samples.jsonl, summary.json, report.md",
        stats.samples,
        stats.arms,
        stats.seconds,
        stats.samples as f64 / stats.seconds.max(1e-9),
        (stats.samples as usize * stats.arms) as f64 / stats.seconds.max(1e-9),
        stats.jobs,
        out.display()
    );
    Ok(())
}

/// `campaign merge`: shard folders into one unsharded run's files.
fn merge(out: &Path, shards: &[PathBuf], force: bool) -> Result<(), Box<dyn std::error::Error>> {
    let n = campaign::merge(out, shards, force)?;
    println!(
        "campaign merge: {n} samples from {} shard folders into {}",
        shards.len(),
        out.display()
    );
    Ok(())
}

/// `campaign tune`: the gain (or reel law) picked on the spec's samples, and its line.
fn tune(spec: &Path, opts: &TuneOptions) -> Result<(), Box<dyn std::error::Error>> {
    let spec = Spec::load(spec)?;
    let t = campaign::tune::tune(&spec, opts)?;
    let best = t.search.best();
    if let Some(law) = t.reel_law {
        println!(
            "campaign tune: {} reel laws x {} samples ({} runs) in {:.1} s, jobs {}; \
             pick {} (median tether length error {:.4e} m, median position error \
             {:.4e} m, median ISV {:.4} m^2/s^3), {}; wrote {}/tune.json, tune.md",
            t.search.points.len(),
            t.samples,
            t.runs,
            t.seconds,
            opts.jobs,
            law.label(),
            best.figures.tether[1],
            best.figures.position[1],
            best.figures.isv[1],
            t.search.bracket.verdict(),
            opts.out.display()
        );
        return Ok(());
    }
    println!(
        "campaign tune: {} gains x {} samples ({} runs) in {:.1} s, jobs {}; pick kp {} \
         kd {} (median position error {:.4e} m, target {:.4e} m; median ISV {:.4} \
         m^2/s^3), {}: {}; wrote {}/tune.json, tune.md, tune-pareto.png",
        t.search.points.len(),
        t.samples,
        t.runs,
        t.seconds,
        opts.jobs,
        best.gain.kp,
        best.gain.kd,
        best.figures.position[1],
        t.target_m,
        best.figures.isv[1],
        t.search.bracket.verdict(),
        t.spec_line(),
        opts.out.display()
    );
    Ok(())
}

/// `campaign replay`: sample `index`'s scenario, and per arm its trace and report.
fn replay(spec: &Path, index: u64, out: &Path) -> Result<(), Box<dyn std::error::Error>> {
    let spec = Spec::load(spec)?;
    for r in campaign::replay(&spec, index, out)? {
        let rep = &r.outcome.report;
        println!(
            "sample {index}, arm {}: position error (t >= settle) {:.4} m, tether length \
             error {:.4} m, ISV {:.4} m^2/s^3{}",
            r.arm,
            rep.position_error.ss_max_abs,
            rep.tether_length_error.ss_max_abs,
            rep.isv,
            if r.outcome.reasons.is_empty() {
                String::new()
            } else {
                format!(", FAILED: {}", r.outcome.reasons.join("; "))
            }
        );
        println!(
            "  {}/trace.csv, run.mcap, report.json; again: plant-sim simulate --scenario {}/scenario.toml",
            r.dir.display(),
            r.dir.display()
        );
    }
    Ok(())
}
