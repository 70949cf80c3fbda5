//! What can stop a comparison run or `trainer eval`.
use std::path::{Path, PathBuf};

use controller::core::policy::LoadError;
use plant_sim::closed_loop::runner::RunError;

/// Why a comparison run or `trainer eval` could not be done.
#[derive(Debug)]
pub enum EvalError {
    /// A policy (`"tether"` or `"satellite"`) does not load into the controller.
    Policy {
        role: &'static str,
        source: LoadError,
    },
    /// A fixed gain was asked for beside a satellite policy.
    FixedWithPolicy,
    /// The run failed: the plant diverged, or its log could not be written.
    Flight(RunError),
    /// The run's recorder or its `run.mcap` could not be started or finished.
    Record(std::io::Error),
    /// The folder is refused: another command is writing into it, or it holds an earlier
    /// evaluation's files and `force` was not given.
    Out(msgs::file::OutFolderError),
    /// `eval.json` could not be written.
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

impl std::fmt::Display for EvalError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EvalError::Policy { role, source } => write!(f, "{role} policy: {source}"),
            EvalError::FixedWithPolicy => write!(
                f,
                "a fixed gain flies in place of the satellite policy: give it without one"
            ),
            EvalError::Flight(e @ RunError::Control { step, .. }) => {
                write!(f, "the plant diverged at step {step} ({e})")
            }
            EvalError::Flight(e) => write!(f, "{e}"),
            EvalError::Record(e) => write!(f, "{e}"),
            EvalError::Out(e) => write!(f, "{e}"),
            EvalError::Write { path, source } => write!(f, "{}: {source}", path.display()),
        }
    }
}

impl std::error::Error for EvalError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            EvalError::Policy { source, .. } => Some(source),
            EvalError::FixedWithPolicy => None,
            EvalError::Flight(e) => Some(e),
            EvalError::Out(e) => Some(e),
            EvalError::Record(e) | EvalError::Write { source: e, .. } => Some(e),
        }
    }
}

pub(super) fn written(path: &Path, r: std::io::Result<()>) -> Result<(), EvalError> {
    r.map_err(|source| EvalError::Write {
        path: path.to_path_buf(),
        source,
    })
}
