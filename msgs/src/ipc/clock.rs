//! The monotonic clock every SIL process stamps its messages with.
//!
//! `CLOCK_MONOTONIC` is one clock for the whole machine, so a time stamp taken in the plant and
//! one taken in the controller can be subtracted.

/// Nanoseconds on `CLOCK_MONOTONIC` (one `clock_gettime`, vDSO: no kernel entry on Linux).
pub fn monotonic_ns() -> u64 {
    let t = rustix::time::clock_gettime(rustix::time::ClockId::Monotonic);
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

/// Sleeps until `deadline_ns` on `CLOCK_MONOTONIC` (an absolute deadline, as cyclictest does).
/// Returns at once when the deadline has passed; a signal does not cut the sleep short (the
/// caller checks its signal flag after the deadline).
pub fn sleep_until_ns(deadline_ns: u64) {
    let request = rustix::time::Timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as _,
        tv_nsec: (deadline_ns % 1_000_000_000) as _,
    };
    while let Err(rustix::io::Errno::INTR) =
        rustix::thread::clock_nanosleep_absolute(rustix::thread::ClockId::Monotonic, &request)
    {}
}

/// Locks the process's current and future memory (mlockall), so page faults do not stall a
/// real-time loop. Needs root or CAP_IPC_LOCK.
pub fn lock_memory() -> std::io::Result<()> {
    use rustix::mm::{mlockall, MlockAllFlags};
    mlockall(MlockAllFlags::CURRENT | MlockAllFlags::FUTURE).map_err(std::io::Error::from)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_moves_forward_and_sleeps_reach_their_deadline() {
        let a = monotonic_ns();
        sleep_until_ns(a + 2_000_000);
        let b = monotonic_ns();
        assert!(b >= a + 2_000_000, "woke before the deadline: {a} -> {b}");
        sleep_until_ns(a); // a past deadline returns at once
    }
}
