//! What the plant's gateway measured about the link, in the run folder: `link.json` (the
//! counts, merged over the gateway's restarts) and `link.csv` (one row per command that came
//! back across the link: its round trip on the wire).
use std::io::Write as _;
use std::path::Path;

use msgs::folder::run::{LINK, LINK_CSV, LINK_TMP};
use serde::{Deserialize, Serialize};

/// The columns of [`LINK_CSV`] (times on the plant host's monotonic clock).
pub const LINK_HEADER: &str =
    "step,state_published_ns,forwarded_ns,command_received_ns,remote_held_ns,link_round_trip_ns";

/// One time the other host's gateway was gone (its session closed) and came back.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gap {
    /// When the session closed, after the gateway started [s].
    pub lost_at_s: f64,
    /// When it was open again [s]; `None`: it never came back.
    pub back_at_s: Option<f64>,
    /// The last plant step forwarded before the loss.
    pub last_step_before: Option<u64>,
}

/// The link as the plant's gateway saw it (summed over its restarts).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LinkReport {
    /// The endpoint given on the command line.
    pub endpoint: String,
    /// Mutual TLS (else plain TCP).
    pub tls: bool,
    /// Every message carries a tag under the run's key from the link's secret (`--link-key`).
    pub authenticated: bool,
    /// How the link is protected, in words ([`crate::link::protection`]); a plain link
    /// without a key says `--insecure`.
    pub protection: String,
    /// Times the gateway started (1 + its restarts).
    pub starts: u64,
    /// States sent onto the link, each step once: as many as the steps the plant published.
    pub states_sent: u64,
    /// The plant's republications of a step's state (a lockstep plant's after 100 ms without
    /// an answer), sent marked as such and not counted in `states_sent`.
    #[serde(default)]
    pub states_republished: u64,
    /// Commands received from the link and published to the plant.
    pub commands_received: u64,
    /// States the controller's gateway found missing (gaps in their sequence numbers).
    pub states_lost: u64,
    /// Commands this gateway found missing.
    pub commands_lost: u64,
    /// Messages received twice or out of order (not published again).
    pub out_of_order: u64,
    /// Messages of another run, or not a message of this link at all: dropped.
    pub foreign_messages: u64,
    /// Messages without the run's tag (a peer without the link key): dropped, never
    /// published.
    pub unauthenticated: u64,
    /// Peers refused during the TLS handshake (no certificate of the run's CA).
    pub refused_peers: u64,
    /// Times the controller's gateway was lost and came back ([`Gap`]s).
    pub disconnects: u64,
    pub reconnects: u64,
    pub gaps: Vec<Gap>,
    /// Longest time between two commands while the run went [s].
    pub longest_silence_s: f64,
    /// Policy files forwarded to the controller's host, and their outcomes.
    pub policy_pushes: u64,
    pub policy_push_failures: u64,
}

impl LinkReport {
    /// Reads `link.json` in `out`, if a gateway of this run wrote one before.
    pub fn read(out: &Path) -> Option<LinkReport> {
        let text = std::fs::read_to_string(out.join(LINK)).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// Writes `link.json` into `out` (through a temporary file, so a reader never sees half).
    pub fn write(&self, out: &Path) -> std::io::Result<()> {
        let tmp = out.join(LINK_TMP);
        let text = serde_json::to_string_pretty(self).expect("the report always serialises");
        std::fs::write(&tmp, text + "\n")?;
        std::fs::rename(&tmp, out.join(LINK))
    }
}

/// One row of [`LINK_CSV`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkRow {
    pub step: u64,
    pub state_published_ns: u64,
    pub forwarded_ns: u64,
    pub command_received_ns: u64,
    pub remote_held_ns: u64,
}

impl LinkRow {
    /// The time the messages spent on the wire, both ways [ns]: from the state's departure to
    /// the command's arrival, less the time the controller's host held it.
    pub fn round_trip_ns(&self) -> u64 {
        self.command_received_ns
            .saturating_sub(self.forwarded_ns)
            .saturating_sub(self.remote_held_ns)
    }

    pub fn write(&self, w: &mut impl std::io::Write) -> std::io::Result<()> {
        writeln!(
            w,
            "{},{},{},{},{},{}",
            self.step,
            self.state_published_ns,
            self.forwarded_ns,
            self.command_received_ns,
            self.remote_held_ns,
            self.round_trip_ns()
        )
    }

    /// Parses one line of [`LINK_CSV`] (`None` for the header or a torn last line).
    pub fn parse(line: &str) -> Option<LinkRow> {
        let v: Vec<u64> = line
            .split(',')
            .map(|f| f.trim().parse().ok())
            .collect::<Option<_>>()?;
        (v.len() == 6).then(|| LinkRow {
            step: v[0],
            state_published_ns: v[1],
            forwarded_ns: v[2],
            command_received_ns: v[3],
            remote_held_ns: v[4],
        })
    }
}

/// Opens `link.csv` in `out` for appending, writing the header when the file is new.
pub fn open_csv(out: &Path) -> std::io::Result<std::io::BufWriter<std::fs::File>> {
    let p = out.join(LINK_CSV);
    let new = !p.exists();
    let f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&p)?;
    let mut w = std::io::BufWriter::new(f);
    if new {
        writeln!(w, "{LINK_HEADER}")?;
    }
    Ok(w)
}

/// The rows of `link.csv` in `out` (none when it is missing).
pub fn read_csv(out: &Path) -> Vec<LinkRow> {
    std::fs::read_to_string(out.join(LINK_CSV))
        .map(|t| t.lines().filter_map(LinkRow::parse).collect())
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_row_reads_back_and_its_round_trip_leaves_out_the_remote_hold() {
        let r = LinkRow {
            step: 3,
            state_published_ns: 100,
            forwarded_ns: 150,
            command_received_ns: 1150,
            remote_held_ns: 400,
        };
        let mut b = Vec::new();
        r.write(&mut b).unwrap();
        let line = String::from_utf8(b).unwrap();
        assert_eq!(line, "3,100,150,1150,400,600\n");
        assert_eq!(LinkRow::parse(line.trim()), Some(r));
        assert_eq!(LinkRow::parse(LINK_HEADER), None);
        assert_eq!(LinkRow::parse("3,100,150"), None);
    }
}
