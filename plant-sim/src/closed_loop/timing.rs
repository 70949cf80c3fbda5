//! `timing.csv`: one row per step of a SIL run, as `plant-sim serve` writes it, and its reader
//! (the launcher's latency figures, the plots and the tests read it through [`TimingFile`]).
use std::io::{self, Write};
use std::path::Path;

use msgs::{Command, State};

pub use crate::closed_loop::trace::{ReadError, SkippedLine};

/// The header of `timing.csv`; one row per step, monotonic nanoseconds (0 = did not happen).
pub const TIMING_HEADER: &str = "step,deadline_ns,state_published_ns,ctrl_received_ns,\
compute_ns,cmd_published_ns,plant_received_ns,applied";

/// Which command was applied over a step, in `timing.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Applied {
    /// The controller's answer to this state.
    Answer,
    /// No answer: the last command held.
    Hold,
    /// No answer for `silent_periods`: the safe command.
    Safe,
}

impl Applied {
    /// The word of the `applied` column.
    pub fn as_str(self) -> &'static str {
        match self {
            Applied::Answer => "answer",
            Applied::Hold => "hold",
            Applied::Safe => "safe",
        }
    }

    fn parse(s: &str) -> Option<Applied> {
        match s {
            "answer" => Some(Applied::Answer),
            "hold" => Some(Applied::Hold),
            "safe" => Some(Applied::Safe),
            _ => None,
        }
    }
}

/// One row of timing.csv.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TimingRow {
    pub step: u64,
    pub deadline_ns: u64,
    pub state_published_ns: u64,
    pub ctrl_received_ns: u64,
    pub compute_ns: u64,
    pub cmd_published_ns: u64,
    pub plant_received_ns: u64,
    pub applied: Applied,
}

impl TimingRow {
    /// The row of `state`, published for `deadline_ns` (0 in lockstep), with the `answer`
    /// that arrived for it (the command and when the plant received it).
    pub fn of(
        deadline_ns: u64,
        state: &State,
        answer: Option<(&Command, u64)>,
        applied: Applied,
    ) -> TimingRow {
        // With an answer, its echo of the state's publish time: in lockstep a state may have
        // been published again, and the answer tells which publication it saw.
        let (sent, c, received) = match answer {
            Some((c, r)) => (c.state_published_ns, c.received_ns, r),
            None => (state.published_ns, 0, 0),
        };
        let (compute, published) = answer.map_or((0, 0), |(c, _)| (c.compute_ns, c.published_ns));
        TimingRow {
            step: state.step,
            deadline_ns,
            state_published_ns: sent,
            ctrl_received_ns: c,
            compute_ns: compute,
            cmd_published_ns: published,
            plant_received_ns: received,
            applied,
        }
    }

    /// Writes the row as one line of timing.csv.
    pub fn write<T: Write>(&self, timing: &mut T) -> io::Result<()> {
        writeln!(
            timing,
            "{},{},{},{},{},{},{},{}",
            self.step,
            self.deadline_ns,
            self.state_published_ns,
            self.ctrl_received_ns,
            self.compute_ns,
            self.cmd_published_ns,
            self.plant_received_ns,
            self.applied.as_str()
        )
    }

    fn parse(line: &str) -> Result<TimingRow, RowError> {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 8 {
            return Err(RowError::Fields(f.len()));
        }
        let n = |j: usize| {
            f[j].parse::<u64>().map_err(|_| RowError::NotWhole {
                field: j + 1,
                text: f[j].to_string(),
            })
        };
        Ok(TimingRow {
            step: n(0)?,
            deadline_ns: n(1)?,
            state_published_ns: n(2)?,
            ctrl_received_ns: n(3)?,
            compute_ns: n(4)?,
            cmd_published_ns: n(5)?,
            plant_received_ns: n(6)?,
            applied: Applied::parse(f[7]).ok_or_else(|| RowError::Applied(f[7].to_string()))?,
        })
    }
}

/// Why a line of timing.csv is not a row (kept as the [`SkippedLine`]'s reason).
#[derive(Debug, Clone, PartialEq, Eq)]
enum RowError {
    /// The line has this many fields, not the header's 8.
    Fields(usize),
    /// A time or step field (1-based) does not hold a whole number.
    NotWhole { field: usize, text: String },
    /// The `applied` field holds another word.
    Applied(String),
}

impl std::fmt::Display for RowError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RowError::Fields(n) => write!(f, "{n} fields, the header has 8"),
            RowError::NotWhole { field, text } => {
                write!(f, "field {field} is {text:?}, not a whole number")
            }
            RowError::Applied(w) => write!(f, "`applied` is {w:?}, not answer, hold or safe"),
        }
    }
}

/// timing.csv read back: its rows, and the lines that did not parse.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TimingFile {
    pub rows: Vec<TimingRow>,
    /// Lines that are not rows: a torn last line of a killed plant (`torn`), or damage.
    pub skipped: Vec<SkippedLine>,
}

impl TimingFile {
    /// Reads timing.csv as `plant-sim serve` writes it.
    pub fn read(path: &Path) -> Result<TimingFile, ReadError> {
        let (_header, body) = crate::closed_loop::trace::csv_lines(path)?;
        let mut t = TimingFile::default();
        for crate::closed_loop::trace::CsvLine { line, torn, text } in body {
            match TimingRow::parse(&text) {
                Ok(r) => t.rows.push(r),
                Err(why) => t.skipped.push(SkippedLine {
                    line,
                    torn,
                    why: why.to_string(),
                }),
            }
        }
        Ok(t)
    }

    /// The skipped lines that are not a torn last line: damage worth reporting.
    pub fn malformed(&self) -> impl Iterator<Item = &SkippedLine> {
        self.skipped.iter().filter(|s| !s.torn)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timing_rows_read_back_as_written_and_bad_lines_are_named() {
        let dir = std::env::temp_dir().join(format!("ttfs-timing-read-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(msgs::folder::run::TIMING_CSV);
        let row = TimingRow {
            step: 3,
            deadline_ns: 10,
            state_published_ns: 11,
            ctrl_received_ns: 12,
            compute_ns: 1,
            cmd_published_ns: 13,
            plant_received_ns: 14,
            applied: Applied::Hold,
        };
        let mut text = format!("{TIMING_HEADER}\n").into_bytes();
        row.write(&mut text).unwrap();
        text.extend_from_slice(b"4,1,2,x,4,5,6,answer\n");
        row.write(&mut text).unwrap();
        text.extend_from_slice(b"5,1,2");
        std::fs::write(&p, &text).unwrap();
        let t = TimingFile::read(&p).unwrap();
        assert_eq!(t.rows, [row, row]);
        assert_eq!(t.skipped.len(), 2);
        assert_eq!(
            t.malformed().collect::<Vec<_>>(),
            [&SkippedLine {
                line: 3,
                torn: false,
                why: "field 4 is \"x\", not a whole number".into()
            }]
        );
        assert!(t.skipped[1].torn && t.skipped[1].line == 5);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
