//! Why `sil run` could not start a run (or finish writing it).
use std::fmt;
use std::path::PathBuf;

use plant_sim::closed_loop::policies::PolicyError;
use plant_sim::closed_loop::scenario::ScenarioError;

/// Why a run could not start; `sil` prints it and exits with 2.
#[derive(Debug)]
pub enum LaunchError {
    /// The `plant-sim` or `controller` binary is not where sil looks for it.
    MissingBinary {
        name: String,
        path: PathBuf,
        /// sil was built with `--release` (the binaries must be too).
        release: bool,
    },
    /// sil's own path (to find the binaries beside it) is unknown.
    OwnPath(Option<std::io::Error>),
    /// The scenario was refused (or its `--duration`).
    Scenario(ScenarioError),
    /// A start policy cannot be read or is not valid for its slot.
    Policy(PolicyError),
    /// `--pin` names a CPU this machine does not have.
    PinOutOfRange { cpu: usize, cpus: usize },
    /// A file or folder of the run could not be written or opened.
    Io {
        action: &'static str,
        path: String,
        source: std::io::Error,
    },
    /// A file of the run could not be written at its end (summary.json, report.md, ...).
    Output(crate::outputs::WriteError),
    /// A process could not be started.
    Spawn {
        binary: PathBuf,
        source: std::io::Error,
    },
    /// A child process could not be waited for.
    Wait(std::io::Error),
    /// The `--out` folder is another run's, holds an earlier run's files without `--force`,
    /// or could not be taken.
    Out(msgs::file::OutFolderError),
    /// A `--swap` file cannot be read or is not a policy.
    BadSwap {
        seconds: f64,
        file: PathBuf,
        reason: String,
    },
    /// `--controller pil` cannot fly this run.
    Pil(String),
    /// The scenario's `[policies] trust` key cannot be read, or a start policy is not signed
    /// by it.
    Trust(String),
    /// `--live` or `--live-rate` cannot serve this run.
    Live(String),
    /// `--remote` (or `sil run-controller`) cannot run as asked.
    Remote(String),
    /// No key could be drawn for the run's swap record.
    RecordKey(controller::swap::record::RecordKeyError),
}

impl LaunchError {
    pub(crate) fn io(
        action: &'static str,
        path: impl fmt::Display,
        source: std::io::Error,
    ) -> LaunchError {
        LaunchError::Io {
            action,
            path: path.to_string(),
            source,
        }
    }
}

impl fmt::Display for LaunchError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LaunchError::MissingBinary {
                name,
                path,
                release,
            } => write!(
                f,
                "the `{name}` binary is missing: sil looks for it beside itself, at {}. Build \
                 both with `cargo build{} -p campaign -p {} --bins` (the same profile as sil)",
                path.display(),
                if *release { " --release" } else { "" },
                if name == "pil-bridge" {
                    "pil"
                } else {
                    "controller"
                }
            ),
            LaunchError::OwnPath(Some(e)) => write!(f, "cannot find sil's own path: {e}"),
            LaunchError::OwnPath(None) => f.write_str("sil's own path has no folder"),
            LaunchError::Scenario(e) => write!(f, "{e}"),
            LaunchError::Policy(e) => write!(f, "{e}"),
            LaunchError::PinOutOfRange { cpu, cpus } => write!(
                f,
                "--pin {cpu} is not allowed: this machine has CPUs 0 to {}",
                cpus - 1
            ),
            LaunchError::Io {
                action,
                path,
                source,
            } => write!(f, "cannot {action} {path}: {source}"),
            LaunchError::Spawn { binary, source } => {
                write!(f, "cannot start {}: {source}", binary.display())
            }
            LaunchError::Wait(e) => write!(f, "{e}"),
            LaunchError::Output(e) => write!(f, "{e}"),
            LaunchError::RecordKey(e) => write!(f, "{e}; nothing was started"),
            LaunchError::Out(e) => write!(f, "{e}"),
            LaunchError::BadSwap {
                seconds,
                file,
                reason,
            } => write!(
                f,
                "--swap {seconds}:{}: {reason}; nothing was started",
                file.display()
            ),
            LaunchError::Pil(why) => write!(f, "--controller pil: {why}"),
            LaunchError::Trust(why) => write!(f, "[policies] trust: {why}; nothing was started"),
            LaunchError::Live(why) => write!(f, "{why}; nothing was started"),
            LaunchError::Remote(why) => write!(f, "{why}; nothing was started"),
        }
    }
}

impl std::error::Error for LaunchError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            LaunchError::OwnPath(Some(e))
            | LaunchError::Io { source: e, .. }
            | LaunchError::Spawn { source: e, .. }
            | LaunchError::Wait(e) => Some(e),
            LaunchError::Scenario(e) => Some(e),
            LaunchError::Policy(e) => Some(e),
            LaunchError::Output(e) => Some(e),
            _ => None,
        }
    }
}

impl From<msgs::file::OutFolderError> for LaunchError {
    fn from(e: msgs::file::OutFolderError) -> Self {
        LaunchError::Out(e)
    }
}

impl From<crate::outputs::WriteError> for LaunchError {
    fn from(e: crate::outputs::WriteError) -> Self {
        LaunchError::Output(e)
    }
}

impl From<PolicyError> for LaunchError {
    fn from(e: PolicyError) -> Self {
        LaunchError::Policy(e)
    }
}

impl From<ScenarioError> for LaunchError {
    fn from(e: ScenarioError) -> Self {
        LaunchError::Scenario(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_binary_says_where_sil_looked_and_how_to_build_it() {
        let e = LaunchError::MissingBinary {
            name: "plant-sim".into(),
            path: PathBuf::from("/t/release/plant-sim"),
            release: true,
        };
        assert_eq!(
            e.to_string(),
            "the `plant-sim` binary is missing: sil looks for it beside itself, at \
             /t/release/plant-sim. Build both with `cargo build --release -p campaign -p \
             controller --bins` (the same profile as sil)"
        );
        let e = LaunchError::MissingBinary {
            name: "pil-bridge".into(),
            path: PathBuf::from("/t/release/pil-bridge"),
            release: true,
        };
        assert!(
            e.to_string()
                .ends_with("Build both with `cargo build --release -p campaign -p pil --bins` (the same profile as sil)"),
            "{e}"
        );
        let pin = LaunchError::PinOutOfRange { cpu: 4, cpus: 2 };
        assert_eq!(
            pin.to_string(),
            "--pin 4 is not allowed: this machine has CPUs 0 to 1"
        );
    }
}
