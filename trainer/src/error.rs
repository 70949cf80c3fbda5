//! The crate's errors, one enum per operation, in one file that imports no other of the
//! crate's modules (so every module can name them without a circle): a run's ([`RunError`]),
//! a checkpoint restore's ([`RestoreError`]), a policy read, made or written ([`ExportError`])
//! and an environment built or reset ([`EnvError`]); with the I/O helpers that make a
//! [`RunError::Io`]. Each is re-exported where it was first named (`config`, `checkpoint`,
//! `export`, `env`).
use std::path::{Path, PathBuf};

use campaign::CampaignError;
use controller::core::policy::LoadError;
use msgs::file::ReadError;
use msgs::policy::{EncodeError, PolicyError, TooLong};

/// Why a run could not start or go on.
#[derive(Debug)]
pub enum RunError {
    /// The configuration is invalid; the text says which key and what to do.
    Config(String),
    /// A file could not be read or written.
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A checkpoint could not be used.
    Checkpoint(String),
    /// A checkpoint's tensors do not fit the agent.
    Restore(RestoreError),
    /// A policy file (the frozen tether policy, an actor file) could not be read, made or
    /// written.
    Policy(ExportError),
    /// An episode could not be drawn (a dispersion sample the scenario checks refuse).
    Env(EnvError),
    /// The run's folder is refused: another run is writing into it, or it holds an earlier
    /// run's files (neither `resume` nor `force` given).
    Out(msgs::file::OutFolderError),
    /// candle failed.
    Tensor(candle_core::Error),
}

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunError::Config(m) => write!(f, "bad training config: {m}"),
            RunError::Io { path, source } => write!(f, "{}: {source}", path.display()),
            RunError::Checkpoint(m) => write!(f, "cannot resume: {m}"),
            RunError::Restore(e) => write!(f, "cannot resume: {e}"),
            // A file the run could not write (a full disk) is not a config error.
            RunError::Policy(e @ ExportError::Write { .. }) => write!(f, "{e}"),
            RunError::Policy(e) => write!(f, "bad training config: {e}"),
            RunError::Env(e) => write!(f, "bad training config: {e}"),
            RunError::Out(e @ msgs::file::OutFolderError::Holds { .. }) => {
                write!(f, "{e}; or continue that run with --resume")
            }
            RunError::Out(e) => write!(f, "{e}"),
            RunError::Tensor(e) => write!(f, "tensor computation failed: {e}"),
        }
    }
}

impl std::error::Error for RunError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            RunError::Io { source, .. } => Some(source),
            RunError::Restore(e) => Some(e),
            RunError::Policy(e) => Some(e),
            RunError::Env(e) => Some(e),
            RunError::Out(e) => Some(e),
            RunError::Tensor(e) => Some(e),
            RunError::Config(_) | RunError::Checkpoint(_) => None,
        }
    }
}

impl From<candle_core::Error> for RunError {
    fn from(e: candle_core::Error) -> Self {
        RunError::Tensor(e)
    }
}

/// The text of `path`, read with a bound ([`msgs::file::read_bounded_text`]) as an I/O result.
pub(crate) fn read_text(path: &Path, limit: u64) -> std::io::Result<String> {
    msgs::file::read_bounded_text(path, limit).map_err(|e| match e {
        msgs::file::ReadError::Io { error, .. } => error,
        e => std::io::Error::other(e.to_string()),
    })
}

pub(crate) fn io<T>(path: &Path, r: std::io::Result<T>) -> Result<T, RunError> {
    r.map_err(|source| RunError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Why a checkpoint's tensors could not be restored into the agent ([`Sac::restore`]).
#[derive(Debug)]
pub enum RestoreError {
    /// A network tensor is not in the checkpoint.
    NoTensor { key: String },
    /// An optimiser moment is not in the checkpoint.
    NoOptimiserTensor { key: String },
    /// The temperature `log_alpha` is not in the checkpoint.
    NoTemperature,
    /// A network tensor has another shape than the network (another network size).
    Shape {
        key: String,
        found: Vec<usize>,
        expected: Vec<usize>,
    },
    /// An optimiser moment holds another number of values than its parameters.
    Length {
        key: String,
        found: usize,
        expected: usize,
    },
    /// candle failed to read or set a tensor.
    Tensor(candle_core::Error),
}

impl std::fmt::Display for RestoreError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RestoreError::NoTensor { key } => write!(f, "checkpoint has no tensor `{key}`"),
            RestoreError::NoOptimiserTensor { key } => {
                write!(f, "checkpoint has no optimiser tensor `{key}`")
            }
            RestoreError::NoTemperature => write!(f, "checkpoint has no `log_alpha`"),
            RestoreError::Shape {
                key,
                found,
                expected,
            } => write!(
                f,
                "checkpoint tensor `{key}` is {found:?}, the network expects {expected:?} \
                 (another network size? use the config saved beside the checkpoint)"
            ),
            RestoreError::Length {
                key,
                found,
                expected,
            } => write!(
                f,
                "optimiser tensor `{key}` has {found} values, expected {expected}"
            ),
            RestoreError::Tensor(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for RestoreError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            RestoreError::Tensor(e) => Some(e),
            _ => None,
        }
    }
}

impl From<candle_core::Error> for RestoreError {
    fn from(e: candle_core::Error) -> Self {
        RestoreError::Tensor(e)
    }
}

/// Why a policy could not be read, made or written.
#[derive(Debug)]
pub enum ExportError {
    /// A policy, actor or config file could not be read.
    Read(ReadError),
    /// The file is neither a flight policy nor a trainer actor file.
    NotActor {
        path: PathBuf,
        source: serde_json::Error,
    },
    /// A flight policy file does not decode.
    BadPolicy { path: PathBuf, source: PolicyError },
    /// A file could not be written.
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A centralised (ablation) actor has no flight format.
    Central,
    /// The actor's layers do not fit a policy header.
    Header(TooLong),
    /// The policy could not be encoded.
    Encode(EncodeError),
    /// The policy made does not decode.
    Decode(PolicyError),
    /// The controller's network refuses the policy.
    Load(LoadError),
    /// The run's config (`--run-config`) or its scenario is refused.
    Config(Box<RunError>),
    /// The policy could not be signed (the key, the counter).
    Sign(String),
}

impl std::fmt::Display for ExportError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ExportError::Read(e) => write!(f, "{e}"),
            ExportError::NotActor { path, source } => {
                write!(
                    f,
                    "{} is not a trainer actor file: {source}",
                    path.display()
                )
            }
            ExportError::BadPolicy { path, source } => write!(f, "{}: {source}", path.display()),
            ExportError::Write { path, source } => {
                write!(f, "cannot write {}: {source}", path.display())
            }
            ExportError::Central => write!(
                f,
                "a centralised (ablation) actor drives both levels and has no flight format; \
                 export the hierarchical tether and satellite actors instead"
            ),
            ExportError::Header(e) => write!(f, "{e}"),
            ExportError::Encode(e) => write!(f, "{e}"),
            ExportError::Decode(e) => write!(f, "{e}"),
            ExportError::Load(e) => write!(f, "{e}"),
            ExportError::Config(e) => write!(f, "{e}"),
            ExportError::Sign(m) => write!(f, "{m}"),
        }
    }
}

impl std::error::Error for ExportError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ExportError::Read(e) => Some(e),
            ExportError::NotActor { source, .. } => Some(source),
            ExportError::BadPolicy { source, .. } | ExportError::Decode(source) => Some(source),
            ExportError::Write { source, .. } => Some(source),
            ExportError::Header(e) => Some(e),
            ExportError::Encode(e) => Some(e),
            ExportError::Load(e) => Some(e),
            ExportError::Config(e) => Some(e.as_ref()),
            ExportError::Central | ExportError::Sign(_) => None,
        }
    }
}

/// Why an environment could not be built or an episode started.
#[derive(Debug)]
pub enum EnvError {
    /// The satellite level's frozen tether policy does not load into the controller.
    TetherPolicy(LoadError),
    /// The episode's dispersion sample (of the spec at `spec`) is refused.
    Dispersion {
        spec: PathBuf,
        source: CampaignError,
    },
    /// `[env] satellite_base`'s feed-forward gain is one the control core refuses.
    FeedForwardGain(f64),
    /// `[env] satellite_base` feeds the filter's estimate forward, and the run's episodes fly
    /// no navigation filter (`make_env_with` checks).
    FeedForwardWithoutFilter,
    /// The slack charge is on but has no tension floor: none configured and the scenario
    /// has no `[pass] min_peak_tension`.
    NoTensionFloor { slack_charge: f64 },
}

impl std::fmt::Display for EnvError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EnvError::TetherPolicy(e) => write!(f, "the frozen tether policy: {e}"),
            EnvError::Dispersion { spec, source } => {
                write!(f, "--dispersion {}: {source}", spec.display())
            }
            EnvError::FeedForwardGain(g) => write!(
                f,
                "`env.satellite_base.disturbance_feed_forward.gain` = {g} is not allowed: must \
                 be a number from 0 to {} (1: all of the filter's estimated disturbance fed \
                 forward)",
                controller::core::feed_forward::MAX_FEED_FORWARD_GAIN
            ),
            EnvError::FeedForwardWithoutFilter => f.write_str(
                "`env.satellite_base.disturbance_feed_forward` flies the navigation filter's \
                 estimate of the disturbance, and the episodes fly no filter: set \
                 `[dispersion] estimator = true` (without a dispersion, `[estimator] enabled = \
                 true` in the scenario)",
            ),
            EnvError::NoTensionFloor { slack_charge } => write!(
                f,
                "`env.rewards.slack_charge` = {slack_charge} needs a tension floor: the \
                 scenario has no [pass] min_peak_tension; set `env.rewards.tension_floor` [N] \
                 (e.g. 0.01) or give the scenario that criterion"
            ),
        }
    }
}

impl std::error::Error for EnvError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            EnvError::TetherPolicy(e) => Some(e),
            EnvError::Dispersion { source, .. } => Some(source),
            EnvError::FeedForwardGain(_)
            | EnvError::FeedForwardWithoutFilter
            | EnvError::NoTensionFloor { .. } => None,
        }
    }
}
