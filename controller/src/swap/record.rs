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
        let role = self
            .role
            .map_or_else(|| "null".to_string(), |r| format!("\"{}\"", r.name()));
        let sig = &self.signature;
        format!(
            "{{\"at_step\":{},\"role\":{role},\"hash\":\"{:08x}\",\"outcome\":\"{}\",\"reason\":\"{}\",\
             \"signature\":\"{}\",\"signer\":{},\"counter\":{}}}\n",
            self.at_step,
            self.hash,
            if self.accepted { "accepted" } else { "rejected" },
            json_escape(&self.reason),
            json_escape(&sig.status),
            sig.signer
                .as_ref()
                .map_or_else(|| "null".to_string(), |s| format!("\"{}\"", json_escape(s))),
            sig.counter
                .map_or_else(|| "null".to_string(), |c| c.to_string()),
        )
    }
}

/// `s` as the inside of a JSON string.
fn json_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out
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
    }
}
