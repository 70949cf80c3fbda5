//! `ttfs._ttfs`: the Rust core of the `ttfs` Python package. Thin by design: the environments
//! are `trainer::env::FormationEnv` (the plant, the control law, the rewards, the terminations
//! and the resets that train and fly), built from a config as `trainer` builds it
//! (`trainer::training_eval::make_env`); the vector env steps K of them in lanes
//! (`trainer::vec_env::VecEnv`); the policy functions are the flight format's own
//! (`msgs::policy`, `controller::policy_cli`, `controller::keys`). The Python side (`ttfs/`)
//! adds the Gymnasium classes and their registration only.
//!
//! A Rust panic inside a call comes back as a Python `RuntimeError` (never an abort): every
//! entry point runs its work under [`guarded`].
use std::panic::{catch_unwind, AssertUnwindSafe};

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;

mod build;
mod envs;
mod policy;
mod vector;

/// Runs `f`, turning a panic into a `RuntimeError` that says what failed.
pub(crate) fn guarded<T>(what: &str, f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(p) => {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "a panic without a message".into());
            Err(PyRuntimeError::new_err(format!(
                "{what} failed inside the ttfs core: {msg}; the object is in an unknown state, \
                 make a new one"
            )))
        }
    }
}

#[pymodule]
fn _ttfs(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    envs::register(m)?;
    vector::register(m)?;
    policy::register(m)?;
    Ok(())
}
