//! The per-line checksum of `samples.jsonl`: each line is a JSON object whose last field is
//! `"crc32":"XXXXXXXX"`, the CRC-32 (`msgs::policy::crc32`, IEEE) of the line's bytes as they
//! read without that field (`{...}`). `campaign merge` checks every line, so a line edited by
//! hand after the campaign wrote it is refused, naming the file and the line. The field is
//! plain JSON: every reader of the lines sees one more key.

/// The checksum's field name.
pub const FIELD: &str = "crc32";

/// What the last field looks like: `,"crc32":"` + 8 hex digits + `"}`.
const PREFIX: &str = ",\"crc32\":\"";
const SUFFIX_LEN: usize = PREFIX.len() + 8 + 2;

/// `body` (a non-empty JSON object's text, `{...}`, on one line) with its checksum as the last
/// field.
pub fn seal(body: &str) -> String {
    debug_assert!(body.starts_with('{') && body.ends_with('}') && body.len() > 2);
    let crc = msgs::policy::crc32(body.as_bytes());
    format!("{}{PREFIX}{crc:08x}\"}}", &body[..body.len() - 1])
}

/// Why a line of `samples.jsonl` fails [`check`]; its Display follows the file and line
/// (`FILE line N ...`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LineError {
    /// The line does not end in its checksum field.
    NoChecksum,
    /// The checksum is not 8 hex digits.
    NotHex(String),
    /// The line's bytes do not give the checksum it says.
    Mismatch { said: u32, got: u32 },
}

impl std::fmt::Display for LineError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LineError::NoChecksum => write!(
                f,
                "has no checksum (each line ends in ,\"{FIELD}\":\"XXXXXXXX\"}}, the CRC-32 of the \
                 line without it)"
            ),
            LineError::NotHex(said) => {
                write!(f, "has a checksum {said:?} that is not 8 hex digits")
            }
            LineError::Mismatch { said, got } => write!(
                f,
                "fails its checksum (the line says {said:08x}, its bytes give {got:08x}): it was \
                 changed after the campaign wrote it"
            ),
        }
    }
}

impl std::error::Error for LineError {}

/// Checks a line [`seal`] wrote: `Err` says what is wrong with it.
pub fn check(line: &str) -> Result<(), LineError> {
    let tail = line
        .len()
        .checked_sub(SUFFIX_LEN)
        .and_then(|at| line.get(at..).map(|t| (at, t)));
    let Some((at, tail)) = tail.filter(|(_, t)| t.starts_with(PREFIX) && t.ends_with("\"}")) else {
        return Err(LineError::NoChecksum);
    };
    let said = &tail[PREFIX.len()..PREFIX.len() + 8];
    let said = u32::from_str_radix(said, 16).map_err(|_| LineError::NotHex(said.to_string()))?;
    let body = format!("{}}}", &line[..at]);
    let got = msgs::policy::crc32(body.as_bytes());
    if got != said {
        return Err(LineError::Mismatch { said, got });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{check, seal, LineError};

    #[test]
    fn a_sealed_line_checks_and_stays_json_and_any_edit_fails() {
        let body = r#"{"arms":{"pd":{"isv":1.5}},"index":3}"#;
        let line = seal(body);
        assert_eq!(check(&line), Ok(()));
        let v: serde_json::Value = serde_json::from_str(&line).unwrap();
        assert_eq!(v["index"], 3);
        assert_eq!(v["arms"]["pd"]["isv"], 1.5);
        assert_eq!(
            v["crc32"],
            format!("{:08x}", msgs::policy::crc32(body.as_bytes()))
        );
        let edited = line.replace("1.5", "1.4");
        let why = |l: &str| check(l).unwrap_err().to_string();
        assert!(why(&edited).contains("fails its checksum"));
        assert!(why(body).contains("has no checksum"));
        assert!(why("").contains("has no checksum"));
        let bad_hex = format!("{}zzzzzzzz\"}}", &line[..line.len() - 10]);
        assert_eq!(check(&bad_hex), Err(LineError::NotHex("zzzzzzzz".into())));
        assert!(why(&bad_hex).contains("not 8 hex digits"));
    }
}
