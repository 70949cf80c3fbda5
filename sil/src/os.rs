//! What `sil` asks of the operating system: scheduling, CPU affinity, signals, run conditions.
//! Every request reports whether the OS granted it; a refusal never stops a run.
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Once, OnceLock};

use serde::Serialize;

/// The SCHED_FIFO priority `--rt` asks for (cyclictest's usual choice).
pub const RT_PRIORITY: i32 = 80;

/// A scheduling request the OS refused (the run goes on without it).
#[derive(Debug)]
pub enum SchedError {
    /// `sched_setscheduler(SCHED_FIFO)` was refused.
    Fifo {
        priority: i32,
        source: std::io::Error,
    },
    /// `sched_setaffinity` was refused.
    Affinity {
        cpus: Vec<usize>,
        source: rustix::io::Errno,
    },
}

impl std::fmt::Display for SchedError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SchedError::Fifo { priority, source } => write!(
                f,
                "SCHED_FIFO {priority} refused: {source}; it needs root, CAP_SYS_NICE or an \
                 rtprio limit of at least {priority} (ulimit -r)"
            ),
            SchedError::Affinity { cpus, source } => write!(
                f,
                "CPUs {cpus:?} refused: {source}; give CPUs this process may use (taskset -p \
                 $$ lists them)"
            ),
        }
    }
}

impl std::error::Error for SchedError {}

/// Puts thread/process `pid` (0 = the calling thread) under SCHED_FIFO at `priority`.
pub fn set_fifo(pid: i32, priority: i32) -> Result<(), SchedError> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid, initialised sched_param that outlives the call; the kernel
    // only reads it.
    let r = unsafe { libc::sched_setscheduler(pid, libc::SCHED_FIFO, &param) };
    if r == 0 {
        Ok(())
    } else {
        Err(SchedError::Fifo {
            priority,
            source: std::io::Error::last_os_error(),
        })
    }
}

/// The scheduling policy and priority of `pid` (0 = the calling thread), e.g. ("SCHED_FIFO", 80).
pub fn scheduling_of(pid: i32) -> (String, i32) {
    // SAFETY: sched_getscheduler takes a plain pid and touches no memory of ours.
    let policy = unsafe { libc::sched_getscheduler(pid) };
    let mut param = libc::sched_param { sched_priority: 0 };
    // SAFETY: `param` is a valid sched_param the kernel writes into; it lives across the call.
    let _ = unsafe { libc::sched_getparam(pid, &mut param) };
    let name = match policy {
        libc::SCHED_OTHER => "SCHED_OTHER",
        libc::SCHED_FIFO => "SCHED_FIFO",
        libc::SCHED_RR => "SCHED_RR",
        libc::SCHED_BATCH => "SCHED_BATCH",
        libc::SCHED_IDLE => "SCHED_IDLE",
        _ => "unknown",
    };
    (name.to_string(), param.sched_priority)
}

/// Pins `pid` (None = the calling thread) to the CPUs in `cpus`.
pub fn pin(pid: Option<u32>, cpus: &[usize]) -> Result<(), SchedError> {
    let mut set = rustix::thread::CpuSet::new();
    for &c in cpus {
        set.set(c);
    }
    let pid = pid.and_then(|p| rustix::thread::Pid::from_raw(p as i32));
    rustix::thread::sched_setaffinity(pid, &set).map_err(|source| SchedError::Affinity {
        cpus: cpus.to_vec(),
        source,
    })
}

/// The CPUs `pid` (None = the calling thread) may run on.
pub fn affinity_of(pid: Option<u32>) -> Vec<usize> {
    let pid = pid.and_then(|p| rustix::thread::Pid::from_raw(p as i32));
    match rustix::thread::sched_getaffinity(pid) {
        Ok(set) => (0..rustix::thread::CpuSet::MAX_CPU)
            .filter(|&c| set.is_set(c))
            .collect(),
        Err(_) => Vec::new(),
    }
}

/// Sends `signal` to `pid`; an already gone process is not an error.
pub fn signal(pid: u32, signal: i32) {
    // SAFETY: kill takes plain integers and touches no memory of ours.
    let _ = unsafe { libc::kill(pid as i32, signal) };
}

/// The stop signal caught so far (0: none), set by signal-hook's handler.
fn stop_flag() -> &'static Arc<AtomicUsize> {
    static FLAG: OnceLock<Arc<AtomicUsize>> = OnceLock::new();
    FLAG.get_or_init(|| Arc::new(AtomicUsize::new(0)))
}

/// Catches SIGINT and SIGTERM from now on: they set a flag that [`stop_signal`] reads. A
/// signal that cannot be caught is reported (sil then stops as the signal's default says).
pub fn catch_stop_signals() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            if let Err(e) =
                signal_hook::flag::register_usize(sig, Arc::clone(stop_flag()), sig as usize)
            {
                eprintln!("sil: cannot catch signal {sig} ({e}); it will stop sil at once");
            }
        }
    });
}

/// The SIGINT/SIGTERM caught so far, if any.
pub fn stop_signal() -> Option<i32> {
    match stop_flag().load(Ordering::SeqCst) {
        0 => None,
        s => Some(s as i32),
    }
}

/// Where and how a run ran, for timing.json (its fields in the order of their names, as the
/// file's keys stand).
#[derive(Debug, Clone, Serialize)]
pub struct Conditions {
    pub controller_cpus: Vec<usize>,
    pub controller_scheduling: (String, i32),
    pub cpus_online: usize,
    pub floor_scheduling: Option<(String, i32)>,
    pub kernel: String,
    pub load_average: String,
    pub mlockall: String,
    pub plant_cpus: Vec<usize>,
    pub plant_scheduling: (String, i32),
    /// Requests the OS refused, in words.
    pub refused: Vec<String>,
    /// Whether `--rt` was given (what the OS granted: the scheduling, `mlockall`, `refused`).
    pub rt_requested: bool,
    /// How the pair waited for each other: `spin` (a bounded spin, then the event), `event`
    /// (iceoryx2 listener wake-ups) or `busy-poll`.
    pub wait: String,
}

fn read_trim(path: &str) -> String {
    msgs::file::read_bounded_text(std::path::Path::new(path), msgs::file::MAX_TEXT_LEN)
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|e| format!("unreadable ({e})"))
}

/// The running kernel's release.
pub fn kernel() -> String {
    read_trim("/proc/sys/kernel/osrelease")
}

/// /proc/loadavg's first three fields.
pub fn load_average() -> String {
    read_trim("/proc/loadavg")
        .split_whitespace()
        .take(3)
        .collect::<Vec<_>>()
        .join(" ")
}

/// CPUs online.
pub fn cpus_online() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Makes the child `cmd` starts receive SIGTERM when sil dies (Linux `PR_SET_PDEATHSIG`), so a
/// SIGKILLed sil leaves no plant or controller flying on: they stop and write their files.
pub fn die_with_parent(cmd: &mut std::process::Command) {
    use std::os::unix::process::CommandExt;
    // SAFETY: the closure runs in the forked child before exec and only calls prctl, which is
    // async-signal-safe; it touches no memory of the parent.
    unsafe {
        cmd.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}
