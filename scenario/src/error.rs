//! Why a scenario was refused.
use std::fmt;
use std::path::PathBuf;

/// Why a scenario was refused.
#[derive(Debug)]
pub enum ScenarioError {
    /// The file could not be read.
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The file is not valid TOML or has a key or type this program does not know.
    Parse { origin: String, message: String },
    /// A value is out of its allowed range.
    Invalid {
        key: String,
        value: String,
        allowed: String,
    },
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ScenarioError::Io { path, source } => {
                write!(f, "cannot read scenario {}: {source}", path.display())
            }
            ScenarioError::Parse { origin, message } => {
                write!(f, "scenario {origin} is not valid: {}", message.trim_end())
            }
            // A command-line flag that sets a scenario value (`--duration`) is named as the
            // flag it is.
            ScenarioError::Invalid {
                key,
                value,
                allowed,
            } if key.starts_with("--") => write!(f, "{key} {value} is not allowed: {allowed}"),
            ScenarioError::Invalid {
                key,
                value,
                allowed,
            } => write!(
                f,
                "scenario key `{key}` = {value} is not allowed: {allowed}"
            ),
        }
    }
}

impl std::error::Error for ScenarioError {}
