//! How a process waits for its peer's next message: the three [`WaitMode`]s and the bounded
//! spin ([`Spinner`]) of the default one.
//!
//! A lockstep hand-off is short: the controller answers a state in microseconds, and the plant
//! integrates a step in tens of them. Sleeping on the peer's event costs the host's wake-up
//! each time (tens of microseconds on a virtual machine, more than the work), so the default
//! [`WaitMode::Spin`] first watches the subscriber for the newest sample, for at most
//! [`SPIN_BUDGET`], and sleeps on the event only when nothing came. A spin that found nothing
//! makes the next waits sleep at once (1, 2, 4 .. [`MAX_BACKOFF`] of them), so a peer that is
//! slow (a realtime period, an idle or stopped peer) costs no core: at most one spin in
//! [`MAX_BACKOFF`] waits. The peer notifies every message in this mode, since the waiter may be
//! asleep; a waiter that took the sample while spinning leaves the event pending, and iceoryx2
//! then skips the system call of the next notifications until the waiter sleeps.
use std::fmt;
use std::str::FromStr;

use super::clock::monotonic_ns;

/// How long [`WaitMode::Spin`] watches for the peer's message before it sleeps [ns].
///
/// It covers the plant's step with its trace and log (~20 us here, ~60 us under load) with
/// room; a wait longer than this is not a lockstep hand-off, and sleeping costs it nothing.
pub const SPIN_BUDGET: u64 = 200_000;

/// The most waits a fruitless spin makes sleep at once before the next spin is tried.
pub const MAX_BACKOFF: u32 = 64;

/// How a process waits for its peer's next message (`--wait`; `--busy-poll` is `busy-poll`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WaitMode {
    /// Watch the subscriber for up to [`SPIN_BUDGET`], then sleep on the peer's event (the
    /// default; the peer notifies). Needs a CPU for each side: on one shared CPU the spin only
    /// delays the peer, so `sil run` sleeps at once ([`WaitMode::Event`]) when it pins both
    /// processes to one CPU.
    #[default]
    Spin,
    /// Sleep on the peer's event (iceoryx2 listener) and wake when the peer notifies.
    Event,
    /// Spin on the subscriber without bound (burns a core; lowest latency). The peer must not
    /// notify.
    BusyPoll,
}

impl WaitMode {
    /// Every mode, in the order `--help` lists them.
    pub const ALL: [WaitMode; 3] = [WaitMode::Spin, WaitMode::Event, WaitMode::BusyPoll];

    /// The word `--wait` takes (and timing.json reports).
    pub fn as_str(self) -> &'static str {
        match self {
            WaitMode::Spin => "spin",
            WaitMode::Event => "event",
            WaitMode::BusyPoll => "busy-poll",
        }
    }

    /// True when the peer must notify after each message (its waiter may sleep).
    pub fn notifies(self) -> bool {
        self != WaitMode::BusyPoll
    }

    /// `Some(mode)` for `--wait`, or `BusyPoll` for `--busy-poll` (which conflicts with it).
    pub fn from_flags(wait: Option<WaitMode>, busy_poll: bool) -> WaitMode {
        if busy_poll {
            WaitMode::BusyPoll
        } else {
            wait.unwrap_or_default()
        }
    }
}

impl fmt::Display for WaitMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Why a word is not a [`WaitMode`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum WaitModeError {
    /// None of the modes' words.
    Unknown { given: String },
}

impl fmt::Display for WaitModeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WaitModeError::Unknown { given } => write!(
                f,
                "--wait {given:?} is not a waiting strategy: give spin (the default), event or \
                 busy-poll"
            ),
        }
    }
}

impl std::error::Error for WaitModeError {}

impl FromStr for WaitMode {
    type Err = WaitModeError;

    fn from_str(s: &str) -> Result<WaitMode, WaitModeError> {
        WaitMode::ALL
            .into_iter()
            .find(|m| m.as_str() == s)
            .ok_or_else(|| WaitModeError::Unknown {
                given: s.to_string(),
            })
    }
}

/// `--wait MODE` of every process that waits on a peer (clap's value parser).
pub fn parse_wait(s: &str) -> Result<WaitMode, WaitModeError> {
    s.parse()
}

/// The bounded spin of [`WaitMode::Spin`], with its back-off (see the module text).
#[derive(Debug, Clone)]
pub struct Spinner {
    budget_ns: u64,
    /// Waits the last fruitless spins make sleep at once.
    backoff: u32,
    /// Of those, the ones still to come.
    skip: u32,
    /// Spins that found the message, and spins that ran out.
    pub hits: u64,
    pub misses: u64,
}

impl Spinner {
    /// A spinner of [`SPIN_BUDGET`].
    pub fn new() -> Spinner {
        Spinner::with_budget(SPIN_BUDGET)
    }

    /// A spinner that watches for at most `budget_ns`.
    pub fn with_budget(budget_ns: u64) -> Spinner {
        Spinner {
            budget_ns,
            backoff: 0,
            skip: 0,
            hits: 0,
            misses: 0,
        }
    }

    /// Calls `ready` until it says true (returns true) or the budget is spent (false); false
    /// at once while a fruitless spin's back-off lasts. The caller then sleeps on the event.
    pub fn spin(&mut self, mut ready: impl FnMut() -> bool) -> bool {
        if self.skip > 0 {
            self.skip -= 1;
            return false;
        }
        let start = monotonic_ns();
        let mut n: u32 = 0;
        loop {
            if ready() {
                self.hits += 1;
                self.backoff = 0;
                return true;
            }
            n = n.wrapping_add(1);
            // The clock costs more than a look at the subscriber: read it every 16th round.
            if n.is_multiple_of(16) && monotonic_ns().saturating_sub(start) >= self.budget_ns {
                self.misses += 1;
                self.backoff = (self.backoff * 2).clamp(1, MAX_BACKOFF);
                self.skip = self.backoff;
                return false;
            }
            std::hint::spin_loop();
        }
    }
}

impl Default for Spinner {
    fn default() -> Self {
        Spinner::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_modes_parse_from_their_words_and_a_wrong_one_says_which_exist() {
        for m in WaitMode::ALL {
            assert_eq!(m.as_str().parse::<WaitMode>(), Ok(m));
        }
        assert_eq!(WaitMode::default(), WaitMode::Spin);
        let e = "poll".parse::<WaitMode>().unwrap_err();
        assert_eq!(
            e,
            WaitModeError::Unknown {
                given: "poll".into()
            }
        );
        assert_eq!(
            e.to_string(),
            "--wait \"poll\" is not a waiting strategy: give spin (the default), event or \
             busy-poll"
        );
        assert_eq!(
            WaitMode::from_flags(Some(WaitMode::Event), false),
            WaitMode::Event
        );
        assert_eq!(WaitMode::from_flags(None, true), WaitMode::BusyPoll);
        assert_eq!(WaitMode::from_flags(None, false), WaitMode::Spin);
    }

    #[test]
    fn a_spin_returns_as_soon_as_the_message_is_there() {
        let mut s = Spinner::with_budget(10_000_000_000);
        let mut calls = 0;
        assert!(s.spin(|| {
            calls += 1;
            calls == 3
        }));
        assert_eq!((calls, s.hits, s.misses), (3, 1, 0));
    }

    /// An idle peer costs no core: after fruitless spins the waits sleep at once, doubling
    /// up to MAX_BACKOFF, so at most one spin in MAX_BACKOFF waits runs.
    #[test]
    fn fruitless_spins_back_off_to_one_in_max_backoff_waits() {
        let mut s = Spinner::with_budget(1_000);
        let mut spun = Vec::new();
        for _ in 0..400 {
            let mut looked = false;
            s.spin(|| {
                looked = true;
                false
            });
            spun.push(looked);
        }
        let tries: Vec<usize> = (0..spun.len()).filter(|&i| spun[i]).collect();
        // Tries at 0, then after 1, 2, 4, .. 64 skipped waits, then every 65th.
        assert_eq!(&tries[..8], &[0, 2, 5, 10, 19, 36, 69, 134]);
        assert!(tries
            .windows(2)
            .all(|w| w[1] - w[0] <= MAX_BACKOFF as usize + 1));
        assert_eq!(s.hits, 0);
        assert_eq!(s.misses as usize, tries.len());
        // One success ends the back-off: the next wait spins again.
        let mut s2 = Spinner::with_budget(1_000);
        s2.spin(|| false);
        assert!(!s2.spin(|| true), "in back-off");
        assert!(s2.spin(|| true));
        assert!(s2.spin(|| true), "no back-off after a hit");
    }
}
