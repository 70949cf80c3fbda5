//! The iceoryx2 configuration of every ttfs node, and the domain (`TTFS_IOX2_DOMAIN`) that
//! keeps a process's iceoryx2 files apart.
use std::fmt;

use iceoryx2::prelude::*;

/// The environment variable that puts a process's iceoryx2 files under a domain of their own
/// (see [`config`]).
pub const DOMAIN_ENV: &str = "TTFS_IOX2_DOMAIN";

/// The configuration every ttfs node uses (explicit, so no config file is searched for).
///
/// With `TTFS_IOX2_DOMAIN=NAME` (1 to 32 of A-Z a-z 0-9 _ -) the process's iceoryx2 files live
/// apart from every other domain's: its shared memory is named with the prefix `ttfs_NAME_`
/// (/dev/shm is one for the whole machine, network namespaces too) and its node, service and
/// event files lie under `/tmp/iceoryx2-NAME/`. Two processes see each other only in the same
/// domain: the two "hosts" of a run across network namespaces on one machine each take one.
/// An invalid name is ignored with a line on stderr (the default domain is used).
pub fn config() -> Config {
    let mut c = Config::default();
    if let Some(name) = std::env::var_os(DOMAIN_ENV) {
        match domain_paths(&name.to_string_lossy()) {
            Ok((prefix, root)) => {
                c.global.prefix = prefix;
                c.global.set_root_path(&root);
            }
            Err(why) => eprintln!("{DOMAIN_ENV}: {why}; using the default iceoryx2 domain"),
        }
    }
    c
}

/// Why a name is not an iceoryx2 domain ([`DOMAIN_ENV`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DomainError {
    /// Empty, over 32 characters, or a character other than A-Z a-z 0-9 _ -.
    BadName { name: String },
    /// iceoryx2 takes no file prefix made of it (its error, as it prints it).
    NoPrefix { name: String, error: String },
    /// iceoryx2 takes no root folder made of it (its error, as it prints it).
    NoRoot { name: String, error: String },
}

impl fmt::Display for DomainError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DomainError::BadName { name } => write!(
                f,
                "{name:?} is not a domain name (use 1 to 32 of A-Z a-z 0-9 _ -)"
            ),
            DomainError::NoPrefix { name, error } => {
                write!(f, "{name:?} makes no file prefix: {error}")
            }
            DomainError::NoRoot { name, error } => {
                write!(f, "{name:?} makes no root folder: {error}")
            }
        }
    }
}

impl std::error::Error for DomainError {}

/// The shared-memory prefix and the root folder of the iceoryx2 domain `name`.
fn domain_paths(name: &str) -> Result<(FileName, Path), DomainError> {
    let ok = !name.is_empty()
        && name.len() <= 32
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-'));
    if !ok {
        return Err(DomainError::BadName { name: name.into() });
    }
    let prefix =
        FileName::new(format!("ttfs_{name}_").as_bytes()).map_err(|e| DomainError::NoPrefix {
            name: name.into(),
            error: format!("{e:?}"),
        })?;
    let root = Path::new(format!("/tmp/iceoryx2-{name}/").as_bytes()).map_err(|e| {
        DomainError::NoRoot {
            name: name.into(),
            error: format!("{e:?}"),
        }
    })?;
    Ok((prefix, root))
}

/// Sets iceoryx2's log level from `IOX2_LOG_LEVEL`, or to errors only (its one warning in a
/// normal run says that no config file was found, which is by design: see [`config`]).
pub fn quiet_logs() {
    set_log_level_from_env_or(LogLevel::Error);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_domain_names_its_own_shared_memory_prefix_and_root() {
        let (prefix, root) = domain_paths("plant-1").unwrap();
        assert_eq!(prefix.as_bytes(), b"ttfs_plant-1_");
        assert_eq!(root.as_bytes(), b"/tmp/iceoryx2-plant-1/");
        assert_eq!(
            domain_paths("a/b").unwrap_err().to_string(),
            "\"a/b\" is not a domain name (use 1 to 32 of A-Z a-z 0-9 _ -)"
        );
        assert!(domain_paths("").is_err());
        assert!(domain_paths(&"x".repeat(33)).is_err());
    }
}
