//! What became of each swap request, as the loader appends it to the swap record, and how a
//! restarted controller reads the record back: only the lines its run's record key tags.
//!
//! Each line the controller writes carries `"tag"`: the HMAC-SHA256, under the run's
//! [`RecordKey`], of the previous line's tag (32 zero bytes before the first) and of the line
//! without its tag. A line edited, added, moved or removed by anyone without the key no longer
//! verifies, and a restarted controller resumes nothing it names ([`read_record`]).
use std::path::Path;

use hmac::{Hmac, Mac as _};
use msgs::policy::Role;
use sha2::{Digest as _, Sha256};

/// A SHA-256 digest: a stored policy's content address, and a record line's tag.
pub type Digest = [u8; 32];

/// The SHA-256 of `bytes`.
pub fn sha256(bytes: &[u8]) -> Digest {
    Sha256::digest(bytes).into()
}

/// `bytes` as lower-case hex digits.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The 32 bytes that 64 lower-case hex digits spell; `None` for anything else.
pub fn parse_digest(s: &str) -> Option<Digest> {
    if s.len() != 64
        || !s
            .bytes()
            .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
    {
        return None;
    }
    let mut d = [0u8; 32];
    for (i, b) in d.iter_mut().enumerate() {
        *b = u8::from_str_radix(&s[2 * i..2 * i + 2], 16).ok()?;
    }
    Some(d)
}

/// The environment variable a controller reads its run's record key from (64 hex digits).
/// `sil run` draws a new key for each run and hands it to every controller it starts, the
/// restarted ones included; it is never written to disk, and an environment is readable only
/// by the processes of its own user.
pub const RECORD_KEY_ENV: &str = "TTFS_SWAP_RECORD_KEY";

/// The secret a run's swap record lines are tagged with (HMAC-SHA256).
#[derive(Clone, PartialEq, Eq)]
pub struct RecordKey([u8; 32]);

impl std::fmt::Debug for RecordKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("RecordKey(..)")
    }
}

/// Why a record key could not be had.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RecordKeyError {
    /// The environment variable does not hold 64 lower-case hex digits.
    Malformed { len: usize },
    /// The operating system gave no randomness.
    NoRandomness { error: String },
}

impl std::fmt::Display for RecordKeyError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RecordKeyError::Malformed { len } => write!(
                f,
                "{RECORD_KEY_ENV} holds {len} characters, not a record key: it must be 64 \
                 lower-case hex digits (32 random bytes, as `sil run` draws for each run); \
                 set it so, or unset it"
            ),
            RecordKeyError::NoRandomness { error } => write!(
                f,
                "the operating system gave no randomness for a swap record key ({error}); set \
                 {RECORD_KEY_ENV} to 64 hex digits"
            ),
        }
    }
}

impl std::error::Error for RecordKeyError {}

impl RecordKey {
    /// A new key from the operating system's randomness.
    pub fn generate() -> Result<RecordKey, RecordKeyError> {
        let mut k = [0u8; 32];
        getrandom::fill(&mut k).map_err(|e| RecordKeyError::NoRandomness {
            error: e.to_string(),
        })?;
        Ok(RecordKey(k))
    }

    /// The key 64 hex digits spell.
    pub fn from_hex(text: &str) -> Result<RecordKey, RecordKeyError> {
        parse_digest(text.trim())
            .map(RecordKey)
            .ok_or(RecordKeyError::Malformed { len: text.len() })
    }

    /// The key as [`RECORD_KEY_ENV`] carries it.
    pub fn to_hex(&self) -> String {
        hex(&self.0)
    }

    /// The key of [`RECORD_KEY_ENV`]; `None` when it is not set.
    pub fn from_env() -> Result<Option<RecordKey>, RecordKeyError> {
        match std::env::var(RECORD_KEY_ENV) {
            Ok(v) => RecordKey::from_hex(&v).map(Some),
            Err(std::env::VarError::NotPresent) => Ok(None),
            Err(std::env::VarError::NotUnicode(v)) => {
                Err(RecordKeyError::Malformed { len: v.len() })
            }
        }
    }

    /// The tag of the line `body` (without its tag) after the line tagged `prev`.
    fn tag(&self, prev: &Digest, body: &str) -> Digest {
        let mut m = <Hmac<Sha256>>::new_from_slice(&self.0).expect("HMAC takes any key length");
        m.update(prev);
        m.update(body.as_bytes());
        m.finalize().into_bytes().into()
    }
}

/// One swap request and what became of it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SwapRecord {
    /// Accepted: the first step run with the new policy; rejected: the step the controller was
    /// at (it kept running the old policy).
    pub at_step: u64,
    /// The slot, if the file said.
    pub role: Option<Role>,
    /// The file's CRC-32 (its policy hash), 0 if unreadable.
    pub hash: u32,
    /// The SHA-256 of the file's bytes: the name the policy store keeps it under.
    pub digest: Digest,
    /// True when activated.
    pub accepted: bool,
    /// Why it was rejected (empty when accepted).
    pub reason: String,
    /// How its signature was judged (`controller run --trust`).
    pub signature: crate::keys::SignatureNote,
}

/// A start policy a controller flew, as it notes it in the swap record: a controller
/// restarted in the same run may fly it again though a later counter was accepted since
/// (the counter state's rollback check, [`Trust::check_start`](crate::keys::Trust::check_start)).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Started {
    pub role: Role,
    pub digest: Digest,
    /// Its signature's counter, `None` when unsigned.
    pub counter: Option<u64>,
}

/// A start line on disk.
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct StartLine {
    started: String,
    sha256: String,
    counter: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    tag: Option<String>,
}

impl Started {
    fn line(&self) -> String {
        serde_json::to_string(&StartLine {
            started: self.role.name().to_string(),
            sha256: hex(&self.digest),
            counter: self.counter,
            tag: None,
        })
        .expect("a start line is JSON")
    }

    fn parse(line: &str) -> Option<(Started, Option<String>)> {
        let l: StartLine = serde_json::from_str(line).ok()?;
        Some((
            Started {
                role: Role::from_name(&l.started)?,
                digest: parse_digest(&l.sha256)?,
                counter: l.counter,
            },
            l.tag,
        ))
    }
}

/// `body` (one JSON object, no newline) with its tag after `prev`, and the tag.
fn tagged(key: &RecordKey, prev: &Digest, body: &str) -> (String, Digest) {
    let tag = key.tag(prev, body);
    let open = body.strip_suffix('}').unwrap_or(body);
    (format!("{open},\"tag\":\"{}\"}}\n", hex(&tag)), tag)
}

/// The line without its tag, and the tag, when `line` ends with one as [`tagged`] writes it.
fn split_tag(line: &str) -> Option<(String, Digest)> {
    const TAIL: usize = ",\"tag\":\"".len() + 64 + "\"}".len();
    let at = line.len().checked_sub(TAIL)?;
    let tail = line.get(at..)?;
    let digits = tail.strip_prefix(",\"tag\":\"")?.strip_suffix("\"}")?;
    Some((format!("{}}}", &line[..at]), parse_digest(digits)?))
}

impl SwapRecord {
    /// The record as one JSON line (with its newline), untagged: `{"at_step":N,"role":
    /// "tether"|"satellite"|null,"hash":"8 hex digits","sha256":"64 hex digits","outcome":
    /// "accepted"|"rejected","reason":"...","signature":"unchecked"|"verified"|"unsigned"|
    /// "foreign-key"|"bad-signature"|"wrong-role"|"replayed"|"","signer":"16 hex
    /// digits"|null,"counter":N|null}`. [`RecordWriter`] appends it with its `"tag"`.
    pub fn json_line(&self) -> String {
        let mut line = self.body();
        line.push('\n');
        line
    }

    fn body(&self) -> String {
        serde_json::to_string(&SwapLine::from(self)).expect("a record is JSON")
    }

    /// Reads one line of the record back ([`SwapRecord::json_line`]'s form, tagged or not:
    /// the tag is not checked here, [`read_record`] does); `None` for a line that is not one
    /// (a torn last line of a killed controller, a start line).
    pub fn parse_line(line: &str) -> Option<SwapRecord> {
        let l: SwapLine = serde_json::from_str(line).ok()?;
        let role = match l.role.as_deref() {
            None => None,
            Some(name) => Some(Role::from_name(name)?),
        };
        Some(SwapRecord {
            at_step: l.at_step,
            role,
            hash: u32::from_str_radix(&l.hash, 16).ok()?,
            digest: match l.sha256.as_deref() {
                None => [0; 32],
                Some(d) => parse_digest(d)?,
            },
            accepted: match l.outcome.as_str() {
                "accepted" => true,
                "rejected" => false,
                _ => return None,
            },
            reason: l.reason,
            signature: crate::keys::SignatureNote {
                status: l.signature,
                signer: l.signer,
                counter: l.counter,
            },
        })
    }

    /// "accepted" or "rejected", as the record and summary.json say it.
    pub fn outcome(&self) -> &'static str {
        if self.accepted {
            "accepted"
        } else {
            "rejected"
        }
    }
}

/// A record's line on disk.
#[derive(serde::Serialize, serde::Deserialize)]
struct SwapLine {
    at_step: u64,
    role: Option<String>,
    hash: String,
    /// Absent from the lines of earlier versions.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    sha256: Option<String>,
    outcome: String,
    reason: String,
    signature: String,
    signer: Option<String>,
    counter: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    tag: Option<String>,
}

impl From<&SwapRecord> for SwapLine {
    fn from(r: &SwapRecord) -> Self {
        SwapLine {
            at_step: r.at_step,
            role: r.role.map(|r| r.name().to_string()),
            hash: format!("{:08x}", r.hash),
            sha256: Some(hex(&r.digest)),
            outcome: r.outcome().to_string(),
            reason: r.reason.clone(),
            signature: r.signature.status.clone(),
            signer: r.signature.signer.clone(),
            counter: r.signature.counter,
            tag: None,
        }
    }
}

/// Appends tagged lines to a swap record.
pub struct RecordWriter {
    file: std::fs::File,
    key: RecordKey,
    prev: Digest,
}

impl RecordWriter {
    /// Opens `path` for appending (never through a link) and goes on from `read`, the record
    /// as [`read_record`] found it with `key` (its last verified tag; a torn last line is
    /// ended first, so the next line starts on its own).
    pub fn open(
        path: &Path,
        key: RecordKey,
        read: &CheckedRecord,
    ) -> Result<RecordWriter, RecordError> {
        let open = |error| RecordError::Open {
            path: path.to_path_buf(),
            error,
        };
        let mut file = msgs::file::create_nofollow(path, true).map_err(open)?;
        if read.ends_torn {
            use std::io::Write as _;
            file.write_all(b"\n").map_err(open)?;
        }
        Ok(RecordWriter {
            file,
            key,
            prev: read.last_tag,
        })
    }

    /// Appends `r`, tagged, and flushes it.
    pub fn append(&mut self, r: &SwapRecord) -> std::io::Result<()> {
        self.write(&r.body())
    }

    /// Appends the start line of `s`, tagged, and flushes it.
    pub fn append_started(&mut self, s: &Started) -> std::io::Result<()> {
        self.write(&s.line())
    }

    fn write(&mut self, body: &str) -> std::io::Result<()> {
        use std::io::Write as _;
        let (line, tag) = tagged(&self.key, &self.prev, body);
        self.file.write_all(line.as_bytes())?;
        self.file.flush()?;
        self.prev = tag;
        Ok(())
    }
}

/// Why a line of a swap record is not believed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LineRefusal {
    /// Not a record line at all.
    NotALine,
    /// A record line without a tag (written by an earlier version, or by hand).
    Untagged,
    /// Its tag is not the one the run's key gives it after the line before: written, edited,
    /// moved or replayed by anyone without the key, or a line before it was removed.
    BadTag,
    /// No record key to check the tag with.
    NoKey,
}

impl std::fmt::Display for LineRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            LineRefusal::NotALine => "it is not a swap record line",
            LineRefusal::Untagged => {
                "it carries no tag (a record of an earlier version, or a line added by hand)"
            }
            LineRefusal::BadTag => {
                "its tag does not verify under this run's record key (the line was written, \
                 edited or moved by someone else, or a line before it was removed)"
            }
            LineRefusal::NoKey => {
                "no record key to check its tag with (TTFS_SWAP_RECORD_KEY is not set; `sil \
                 run` sets it for each run)"
            }
        })
    }
}

/// A swap record as read back: the lines that verified under the run's key, in order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CheckedRecord {
    /// The swap lines that verified.
    pub swaps: Vec<SwapRecord>,
    /// The start lines that verified.
    pub started: Vec<Started>,
    /// Each complete line that did not verify: its number (from 1) and why.
    pub refused: Vec<(usize, LineRefusal)>,
    /// The tag of the last line that verified (zeros when none): the next line follows it.
    pub last_tag: Digest,
    /// True when the file's last line has no newline (a controller killed while writing it).
    pub ends_torn: bool,
}

impl CheckedRecord {
    /// The accepted swaps, in order.
    pub fn accepted(&self) -> impl Iterator<Item = &SwapRecord> {
        self.swaps.iter().filter(|r| r.accepted)
    }

    /// One sentence on the lines refused, for the log; `None` when none was.
    pub fn refusal_summary(&self) -> Option<String> {
        let (n, why) = self.refused.first()?;
        Some(format!(
            "{} line(s) of the swap record are not believed, the first (line {n}) because {why}; \
             nothing they name is resumed",
            self.refused.len()
        ))
    }
}

/// Why a swap record could not be read or opened.
#[derive(Debug)]
pub enum RecordError {
    /// It exists but cannot be read (too large, not text, not a regular file, ...).
    Unreadable(msgs::file::ReadError),
    /// It cannot be opened for appending.
    Open {
        path: std::path::PathBuf,
        error: std::io::Error,
    },
    /// A line cannot be appended.
    Write {
        path: std::path::PathBuf,
        error: std::io::Error,
    },
}

impl std::fmt::Display for RecordError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RecordError::Unreadable(e) => write!(
                f,
                "the swap record is unreadable ({e}); move it away to start the run afresh"
            ),
            RecordError::Open { path, error } => write!(
                f,
                "cannot open the swap record {} for appending: {error}",
                path.display()
            ),
            RecordError::Write { path, error } => write!(
                f,
                "cannot append to the swap record {}: {error}; free the disk, or give \
                 --swap-record a writable place",
                path.display()
            ),
        }
    }
}

impl std::error::Error for RecordError {}

/// Largest swap record read at start [bytes]: a record line is about 250 bytes.
pub const MAX_RECORD_LEN: u64 = 16 << 20;

/// Reads the swap record `path` and checks each line's tag with `key`. A missing record is an
/// empty one; a torn last line (no newline) is skipped.
pub fn read_record(path: &Path, key: Option<&RecordKey>) -> Result<CheckedRecord, RecordError> {
    let text = match msgs::file::read_bounded_text(path, MAX_RECORD_LEN) {
        Ok(t) => t,
        Err(msgs::file::ReadError::Io { error, .. })
            if error.kind() == std::io::ErrorKind::NotFound =>
        {
            return Ok(CheckedRecord::default())
        }
        Err(e) => return Err(RecordError::Unreadable(e)),
    };
    let mut out = CheckedRecord {
        ends_torn: !text.is_empty() && !text.ends_with('\n'),
        ..Default::default()
    };
    let complete = match text.rfind('\n') {
        Some(at) => &text[..at],
        None => "",
    };
    if complete.is_empty() {
        return Ok(out);
    }
    for (i, line) in complete.split('\n').enumerate() {
        let n = i + 1;
        let swap = SwapRecord::parse_line(line);
        let start = Started::parse(line);
        if swap.is_none() && start.is_none() {
            if !line.trim().is_empty() {
                out.refused.push((n, LineRefusal::NotALine));
            }
            continue;
        }
        let Some((body, tag)) = split_tag(line) else {
            out.refused.push((n, LineRefusal::Untagged));
            continue;
        };
        let Some(key) = key else {
            out.refused.push((n, LineRefusal::NoKey));
            continue;
        };
        if key.tag(&out.last_tag, &body) != tag {
            out.refused.push((n, LineRefusal::BadTag));
            continue;
        }
        out.last_tag = tag;
        match (swap, start) {
            (Some(r), _) => out.swaps.push(r),
            (None, Some((s, _))) => out.started.push(s),
            (None, None) => unreachable!("checked above"),
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_swap_record_is_one_json_line_with_its_reason_escaped() {
        let r = SwapRecord {
            at_step: 42,
            role: None,
            hash: 0xdead_beef,
            digest: [0xab; 32],
            accepted: false,
            reason: "policy rejected: \"x\"\\y\nz\u{1}".into(),
            signature: Default::default(),
        };
        let line = r.json_line();
        assert!(line.ends_with('\n') && line.matches('\n').count() == 1);
        assert_eq!(
            line,
            format!(
                "{{\"at_step\":42,\"role\":null,\"hash\":\"deadbeef\",\"sha256\":\"{}\",\
                 \"outcome\":\"rejected\",\"reason\":\"policy rejected: \\\"x\\\"\\\\y\\nz\\u0001\",\
                 \"signature\":\"\",\"signer\":null,\"counter\":null}}\n",
                "ab".repeat(32)
            )
        );
        let ok = SwapRecord {
            at_step: 7,
            role: Some(Role::Tether),
            hash: 1,
            digest: [1; 32],
            accepted: true,
            reason: String::new(),
            signature: crate::keys::SignatureNote {
                status: "verified".into(),
                signer: Some("0123456789abcdef".into()),
                counter: Some(3),
            },
        };
        // Each line reads back as the record it was.
        assert_eq!(SwapRecord::parse_line(&line), Some(r));
        assert_eq!(SwapRecord::parse_line(&ok.json_line()), Some(ok.clone()));
        assert_eq!(SwapRecord::parse_line("{\"at_step\":4,\"role\":nul"), None);
        // A line of an earlier version (no sha256) still reads, with a zero digest.
        let old = "{\"at_step\":7,\"role\":\"tether\",\"hash\":\"00000001\",\"outcome\":\
                   \"accepted\",\"reason\":\"\",\"signature\":\"\",\"signer\":null,\"counter\":null}";
        assert_eq!(SwapRecord::parse_line(old).unwrap().digest, [0; 32]);
    }

    fn rec(at_step: u64, accepted: bool) -> SwapRecord {
        SwapRecord {
            at_step,
            role: Some(Role::Tether),
            hash: at_step as u32,
            digest: sha256(&at_step.to_le_bytes()),
            accepted,
            ..Default::default()
        }
    }

    fn written(key: &RecordKey, path: &Path, records: &[SwapRecord]) {
        let read = read_record(path, Some(key)).unwrap();
        let mut w = RecordWriter::open(path, key.clone(), &read).unwrap();
        for r in records {
            w.append(r).unwrap();
        }
    }

    #[test]
    fn only_the_lines_the_runs_key_tagged_in_their_order_are_believed() {
        let dir = std::env::temp_dir().join(format!("ttfs-record-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("policy-swaps.jsonl");
        let key = RecordKey::generate().unwrap();
        // Two controllers of one run, the first killed while writing a line.
        written(&key, &path, &[rec(1, true), rec(2, false)]);
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .unwrap();
        std::io::Write::write_all(&mut f, b"{\"at_step\":3,\"role\":\"tet").unwrap();
        drop(f);
        let read = read_record(&path, Some(&key)).unwrap();
        assert!(read.ends_torn && read.refused.is_empty(), "{read:?}");
        written(&key, &path, &[rec(4, true)]);
        let read = read_record(&path, Some(&key)).unwrap();
        let steps: Vec<u64> = read.swaps.iter().map(|r| r.at_step).collect();
        assert_eq!(steps, [1, 2, 4]);
        assert_eq!(read.refused, [(3, LineRefusal::NotALine)]);
        assert_eq!(read.accepted().count(), 2);
        // Another key, no key: nothing is believed.
        let other = RecordKey::generate().unwrap();
        let r = read_record(&path, Some(&other)).unwrap();
        assert!(
            r.swaps.is_empty()
                && r.refused
                    .iter()
                    .filter(|x| x.1 == LineRefusal::BadTag)
                    .count()
                    == 3
        );
        let r = read_record(&path, None).unwrap();
        assert!(r.swaps.is_empty() && r.refused.iter().any(|x| x.1 == LineRefusal::NoKey));
        // A line edited (its step), moved, removed or added untagged is not believed, and
        // nothing after a removed one is.
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        let check = |t: String| {
            read_record(
                &{
                    std::fs::write(&path, t).unwrap();
                    path.clone()
                },
                Some(&key),
            )
            .unwrap()
        };
        let edited = check(text.replacen("\"at_step\":4", "\"at_step\":5", 1));
        assert_eq!(edited.swaps.len(), 2);
        assert_eq!(edited.refused.last(), Some(&(4, LineRefusal::BadTag)));
        let moved = check(format!("{}\n{}\n{}\n", lines[1], lines[0], lines[3]));
        // The first line still follows the start; the others no longer follow their own.
        let steps: Vec<u64> = moved.swaps.iter().map(|r| r.at_step).collect();
        assert_eq!(steps, [1], "{moved:?}");
        assert_eq!(
            moved.refused,
            [(1, LineRefusal::BadTag), (3, LineRefusal::BadTag)]
        );
        let removed = check(format!("{}\n{}\n", lines[0], lines[3]));
        assert_eq!(removed.swaps.len(), 1);
        let added = check(format!("{text}{}", rec(9, true).json_line()));
        assert_eq!(added.swaps.len(), 3);
        assert_eq!(added.refused.last(), Some(&(5, LineRefusal::Untagged)));
        assert_eq!(
            added.refusal_summary().unwrap(),
            "2 line(s) of the swap record are not believed, the first (line 3) because it is \
             not a swap record line; nothing they name is resumed"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_malformed_record_key_says_what_it_must_be() {
        assert_eq!(
            RecordKey::from_hex("abc").unwrap_err().to_string(),
            "TTFS_SWAP_RECORD_KEY holds 3 characters, not a record key: it must be 64 lower-case \
             hex digits (32 random bytes, as `sil run` draws for each run); set it so, or unset it"
        );
        let k = RecordKey::generate().unwrap();
        assert_eq!(RecordKey::from_hex(&k.to_hex()).unwrap(), k);
        assert_eq!(format!("{k:?}"), "RecordKey(..)");
    }
}
