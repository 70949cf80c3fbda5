//! What became of each swap request, as the loader appends it to the swap record.
use msgs::policy::Role;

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
    /// True when activated.
    pub accepted: bool,
    /// Why it was rejected (empty when accepted).
    pub reason: String,
    /// How its signature was judged (`controller run --trust`).
    pub signature: crate::keys::SignatureNote,
}

impl SwapRecord {
    /// The record as one JSON line (with its newline), as [`SwapService::start_recording`](super::service::SwapService::start_recording)
    /// appends it: `{"at_step":N,"role":"tether"|"satellite"|null,"hash":"8 hex digits",
    /// "outcome":"accepted"|"rejected","reason":"...","signature":"unchecked"|"verified"|
    /// "unsigned"|"foreign-key"|"bad-signature"|"wrong-role"|"replayed"|"",
    /// "signer":"16 hex digits"|null,"counter":N|null}`.
    pub fn json_line(&self) -> String {
        let mut line = serde_json::to_string(&SwapLine::from(self)).expect("a record is JSON");
        line.push('\n');
        line
    }

    /// Reads one line of the record back ([`SwapRecord::json_line`]'s form); `None` for a
    /// line that is not one (a torn last line of a killed controller).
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
    outcome: String,
    reason: String,
    signature: String,
    signer: Option<String>,
    counter: Option<u64>,
}

impl From<&SwapRecord> for SwapLine {
    fn from(r: &SwapRecord) -> Self {
        SwapLine {
            at_step: r.at_step,
            role: r.role.map(|r| r.name().to_string()),
            hash: format!("{:08x}", r.hash),
            outcome: r.outcome().to_string(),
            reason: r.reason.clone(),
            signature: r.signature.status.clone(),
            signer: r.signature.signer.clone(),
            counter: r.signature.counter,
        }
    }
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
            accepted: false,
            reason: "policy rejected: \"x\"\\y\nz\u{1}".into(),
            signature: Default::default(),
        };
        let line = r.json_line();
        assert!(line.ends_with('\n') && line.matches('\n').count() == 1);
        assert_eq!(
            line,
            "{\"at_step\":42,\"role\":null,\"hash\":\"deadbeef\",\"outcome\":\"rejected\",\
             \"reason\":\"policy rejected: \\\"x\\\"\\\\y\\nz\\u0001\",\"signature\":\"\",\
             \"signer\":null,\"counter\":null}\n"
        );
        let ok = SwapRecord {
            at_step: 7,
            role: Some(Role::Tether),
            hash: 1,
            accepted: true,
            reason: String::new(),
            signature: crate::keys::SignatureNote {
                status: "verified".into(),
                signer: Some("0123456789abcdef".into()),
                counter: Some(3),
            },
        };
        assert_eq!(
            ok.json_line(),
            "{\"at_step\":7,\"role\":\"tether\",\"hash\":\"00000001\",\"outcome\":\"accepted\",\"reason\":\"\",\
             \"signature\":\"verified\",\"signer\":\"0123456789abcdef\",\"counter\":3}\n"
        );
        // Each line reads back as the record it was.
        assert_eq!(SwapRecord::parse_line(&line), Some(r));
        assert_eq!(SwapRecord::parse_line(&ok.json_line()), Some(ok));
        assert_eq!(SwapRecord::parse_line("{\"at_step\":4,\"role\":nul"), None);
    }
}
