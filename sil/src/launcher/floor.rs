//! The machine floor of a realtime run, measured beside the pair.
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use msgs::ipc::clock::{monotonic_ns, sleep_until_ns};

use crate::os;

/// The floor thread's result: lateness samples [us], its scheduling, a refusal if any.
pub(super) type FloorResult = (Vec<f64>, (String, i32), Option<String>);

pub(super) struct Floor {
    pub(super) stop: Arc<AtomicBool>,
    pub(super) handle: std::thread::JoinHandle<FloorResult>,
}

/// The machine floor, measured as cyclictest does: a thread at the pair's priority sleeping to
/// absolute 1 ms deadlines on CLOCK_MONOTONIC; its lateness is the floor.
pub(super) fn start_floor(rt: bool, cpu: Option<usize>, expected: usize) -> Floor {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let handle = std::thread::spawn(move || {
        let mut refused = None;
        if rt {
            if let Err(e) = os::set_fifo(0, os::RT_PRIORITY) {
                refused = Some(format!("the floor thread's {e}"));
            }
        }
        if let Some(c) = cpu {
            let _ = os::pin(None, &[c]);
        }
        let sched = os::scheduling_of(0);
        let mut late = Vec::with_capacity(expected);
        const PERIOD: u64 = 1_000_000;
        let mut next = monotonic_ns() + PERIOD;
        while !s.load(Ordering::Relaxed) {
            sleep_until_ns(next);
            let now = monotonic_ns();
            late.push(now.saturating_sub(next) as f64 * 1e-3);
            next += PERIOD;
            if next < now {
                next = now + PERIOD; // overran a whole period: start again from now
            }
        }
        (late, sched, refused)
    });
    Floor { stop, handle }
}
