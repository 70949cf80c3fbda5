//! The trainer's threads: a rayon pool of the size `--threads` asks for, entered around each
//! SAC update ([`Threads::install`]). Inside it, [`join`] runs its two halves on two threads;
//! outside it (and with one thread) it runs them one after the other on the calling thread.
//! The work is split into the same pieces whatever the thread count, and each piece computes
//! the same values alone or beside another, so results never depend on it.
use std::sync::Arc;

/// How many threads the SAC update uses.
#[derive(Debug, Clone, Default)]
pub struct Threads {
    pool: Option<Arc<rayon::ThreadPool>>,
}

/// Why [`Threads::new`] refused a thread count.
#[derive(Debug)]
pub enum ThreadsError {
    /// `--threads 0`.
    Zero,
    /// The system could not start a pool of `n` threads.
    Start {
        n: usize,
        source: rayon::ThreadPoolBuildError,
    },
}

impl std::fmt::Display for ThreadsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ThreadsError::Zero => write!(
                f,
                "--threads 0: the update needs at least one thread (1 or 2)"
            ),
            ThreadsError::Start { n, source } => {
                write!(f, "--threads {n}: cannot start the threads: {source}")
            }
        }
    }
}

impl std::error::Error for ThreadsError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ThreadsError::Zero => None,
            ThreadsError::Start { source, .. } => Some(source),
        }
    }
}

impl Threads {
    /// `n` threads (1: the calling thread alone, no pool). Refuses 0 and a pool the system
    /// cannot start.
    pub fn new(n: usize) -> Result<Threads, ThreadsError> {
        match n {
            0 => Err(ThreadsError::Zero),
            1 => Ok(Threads::default()),
            n => rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .thread_name(|i| format!("ttfs-update-{i}"))
                .build()
                .map(|p| Threads {
                    pool: Some(Arc::new(p)),
                })
                .map_err(|source| ThreadsError::Start { n, source }),
        }
    }

    /// The thread count.
    pub fn count(&self) -> usize {
        self.pool.as_ref().map_or(1, |p| p.current_num_threads())
    }

    /// Runs `f` with these threads available to [`join`].
    pub fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        match &self.pool {
            Some(p) => p.install(f),
            None => f(),
        }
    }
}

/// Threads available to [`join`] here: the pool's size inside an installed pool, else 1.
pub fn threads() -> usize {
    if rayon::current_thread_index().is_some() {
        rayon::current_num_threads()
    } else {
        1
    }
}

/// `(a(), b())`, side by side when a second thread is available.
pub fn join<A, B, RA, RB>(a: A, b: B) -> (RA, RB)
where
    A: FnOnce() -> RA + Send,
    B: FnOnce() -> RB + Send,
    RA: Send,
    RB: Send,
{
    if threads() > 1 {
        rayon::join(a, b)
    } else {
        (a(), b())
    }
}

/// `f` on every item, two halves side by side when a second thread is available; the first
/// error (in item order) wins.
pub fn for_each_mut<T, E, F>(items: &mut [T], f: F) -> Result<(), E>
where
    T: Send,
    E: Send,
    F: Fn(&mut T) -> Result<(), E> + Sync,
{
    fn go<T: Send, E: Send, F: Fn(&mut T) -> Result<(), E> + Sync>(
        items: &mut [T],
        f: &F,
    ) -> Result<(), E> {
        match items.len() {
            0 => Ok(()),
            1 => f(&mut items[0]),
            n => {
                let (a, b) = items.split_at_mut(n / 2);
                let (ra, rb) = join(|| go(a, f), || go(b, f));
                ra.and(rb)
            }
        }
    }
    go(items, &f)
}
