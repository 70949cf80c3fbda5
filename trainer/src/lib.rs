//! Hierarchical SAC training of the ttfs compensators on the real plant and control core.
//!
//! `env` (tether and satellite environments), `replay`, `sac` (networks and update), `config`
//! (a run's settings), `dispersion` (episodes drawn from a campaign spec), `run` (the loop),
//! `curves`, `checkpoint`, `training_eval` (evaluation during training), `bench`, `eval`
//! (`trainer eval`: the four-way comparison), `export` and `error` (the crate's error enums).
pub mod bench;
pub mod checkpoint;
pub mod config;
pub mod curves;
pub mod dispersion;
pub mod env;
pub mod error;
pub mod eval;
pub mod export;
pub mod frozen;
pub mod gemm;
pub mod nn;
pub mod optim;
pub mod par;
pub mod plot;
pub mod push;
pub mod replay;
pub mod rng;
pub mod run;
pub mod sac;
pub mod training_eval;
pub mod vec_env;

/// Process settings for training, set once by the `trainer` binary before anything else runs:
///
/// - candle's own element-wise threads are off (`CANDLE_NUM_THREADS=1`): the update's threads
///   are `--threads` ([`par::Threads`]); left on, candle starts a second thread that spins
///   between element-wise ops of 64k values or more (the parameter gradients at hidden 256)
///   and takes a core from the environment or the other update thread;
/// - glibc's allocator keeps freed memory for reuse instead of returning it to the system: an
///   update allocates and frees the same few megabytes of activations and gradients each time,
///   and without this every large block comes back as fresh pages (a page fault per 4 KB: a
///   sixth of an update at hidden 256, by perf). Up to 1 GB of freed memory is kept.
pub fn setup_process() {
    // Edition 2021: set_var is safe; no other thread runs yet.
    std::env::set_var("CANDLE_NUM_THREADS", "1");
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator thresholds; it is called before any thread
    // starts, and a refused setting (return 0) leaves the default in place.
    unsafe {
        // Blocks up to 32 MB (glibc's ceiling) from the heap instead of fresh mappings.
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        // Free memory at the heap's top is trimmed only beyond 1 GB.
        libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30);
    }
}
