//! The trace: one CSV row per recorded control step, numbers printed so that they parse back
//! to the same f64 (shortest round-trip form).
use std::io::{self, Write};

use controller::Reference;
use msgs::{Command, State, TETHER_ENDS};

/// The columns every trace starts with, in this order.
pub const REQUIRED_COLUMNS: [&str; 31] = [
    "t", "x1", "y1", "x2", "y2", "x3", "y3", "vx1", "vy1", "vx2", "vy2", "vx3", "vy3", "l12",
    "l23", "l13", "l12dot", "l23dot", "l13dot", "T12", "T23", "T13", "nu1", "nu2", "nu3", "ux1",
    "uy1", "ux2", "uy2", "ux3", "uy3",
];

/// The columns that follow: desired length, the largest position error of any axis, the three
/// elongations dist/l - 1, the step index, the command flags and the active policy hash.
pub const EXTRA_COLUMNS: [&str; 8] = [
    "ld", "pos_err", "elong12", "elong23", "elong13", "step", "flags", "policy",
];

/// The columns a trace of a run with the navigation filter on (`[estimator] enabled = true`)
/// adds after [`EXTRA_COLUMNS`]: the filter's estimate of each state value, in the state's
/// order (NaN on a step whose applied command carried no estimate of that step: a held or safe
/// command in realtime SIL).
pub const ESTIMATE_COLUMNS: [&str; 18] = [
    "x1_est",
    "y1_est",
    "x2_est",
    "y2_est",
    "x3_est",
    "y3_est",
    "vx1_est",
    "vy1_est",
    "vx2_est",
    "vy2_est",
    "vx3_est",
    "vy3_est",
    "l12_est",
    "l23_est",
    "l13_est",
    "l12dot_est",
    "l23dot_est",
    "l13dot_est",
];

/// One recorded step: the state at t_k, its tensions, the command computed from it.
#[derive(Debug, Clone, Copy)]
pub struct Row<'a> {
    /// The true state.
    pub state: &'a State,
    pub tensions: &'a [f64; 3],
    pub command: &'a Command,
    pub reference: &'a Reference,
    /// The state the controller's sensors gave (the true state without `[sensors]`).
    pub measured: &'a State,
    /// The navigation filter's estimate of the state, when the run flies the filter (NaN
    /// values when the applied command carried no estimate of this step).
    pub estimate: Option<&'a [f64; msgs::STATE_DIM]>,
}

impl Row<'_> {
    /// The largest |state - reference| over the six position components [m].
    pub fn position_error(&self) -> f64 {
        let pos = self.state.positions();
        (0..6).fold(0.0, |m: f64, k| m.max((pos[k] - self.reference.r[k]).abs()))
    }

    /// dist/l - 1 for each tether.
    pub fn elongations(&self) -> [f64; 3] {
        let mut e = [0.0; 3];
        for (j, &(a, b)) in TETHER_ENDS.iter().enumerate() {
            let (ra, rb) = (self.state.position(a), self.state.position(b));
            let d = ((ra[0] - rb[0]).powi(2) + (ra[1] - rb[1]).powi(2)).sqrt();
            e[j] = d / self.state.tether_length(j) - 1.0;
        }
        e
    }
}

/// Writes trace rows to a buffered sink.
pub struct TraceWriter<W: Write> {
    out: io::BufWriter<W>,
    fmt: ryu::Buffer,
    line: Vec<u8>,
    estimate: bool,
}

impl<W: Write> TraceWriter<W> {
    /// Starts a trace and writes its header.
    pub fn new(sink: W) -> io::Result<TraceWriter<W>> {
        TraceWriter::with_estimate(sink, false)
    }

    /// Starts a trace and writes its header, with the [`ESTIMATE_COLUMNS`] when `estimate`.
    pub fn with_estimate(sink: W, estimate: bool) -> io::Result<TraceWriter<W>> {
        let mut out = io::BufWriter::with_capacity(1 << 16, sink);
        let extra: &[&str] = if estimate { &ESTIMATE_COLUMNS } else { &[] };
        let header: Vec<&str> = REQUIRED_COLUMNS
            .iter()
            .chain(EXTRA_COLUMNS.iter())
            .chain(extra.iter())
            .copied()
            .collect();
        writeln!(out, "{}", header.join(","))?;
        Ok(TraceWriter {
            out,
            fmt: ryu::Buffer::new(),
            line: Vec::with_capacity(1024),
            estimate,
        })
    }

    fn num(&mut self, v: f64) {
        if v.is_finite() {
            let s = self.fmt.format_finite(v);
            self.line.extend_from_slice(s.as_bytes());
        } else if v.is_nan() {
            self.line.extend_from_slice(b"NaN");
        } else if v > 0.0 {
            self.line.extend_from_slice(b"inf");
        } else {
            self.line.extend_from_slice(b"-inf");
        }
    }

    fn nums(&mut self, vs: &[f64]) {
        for &v in vs {
            self.line.push(b',');
            self.num(v);
        }
    }

    /// Appends one row.
    pub fn write(&mut self, row: &Row<'_>) -> io::Result<()> {
        self.line.clear();
        self.num(row.state.t);
        self.nums(&row.state.y);
        self.nums(row.tensions);
        self.nums(&row.command.nu);
        self.nums(&row.command.u);
        self.nums(&[row.reference.l, row.position_error()]);
        self.nums(&row.elongations());
        use std::io::Write as _;
        write!(
            self.line,
            ",{},{},{:08x}",
            row.state.step, row.command.flags, row.command.policy_hash
        )?;
        if self.estimate {
            self.nums(row.estimate.unwrap_or(&[f64::NAN; msgs::STATE_DIM]));
        }
        self.line.push(b'\n');
        self.out.write_all(&self.line)
    }

    /// Flushes the buffer and returns the sink.
    pub fn finish(self) -> io::Result<W> {
        self.out.into_inner().map_err(|e| e.into_error())
    }
}

/// A trace read back: its header and its rows as text fields, as [`TraceWriter`] wrote them.
///
/// A line whose field count differs from the header's (the torn last line of a killed plant,
/// or a damaged one) is not a row: it is listed in [`TraceFile::skipped`] so that a reader can
/// say so.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TraceFile {
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
    pub skipped: Vec<SkippedLine>,
}

/// A line of a CSV file that was not read as a row.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SkippedLine {
    /// Its line number, 1-based (the header is line 1).
    pub line: usize,
    /// True when it is the file's last line and has no newline: a write cut short.
    pub torn: bool,
    /// What was wrong with it.
    pub why: String,
}

/// Why a CSV file of a run could not be read.
#[derive(Debug)]
pub enum ReadError {
    /// The file could not be read.
    Io {
        path: std::path::PathBuf,
        source: io::Error,
    },
    /// The file has no header line.
    Empty { path: std::path::PathBuf },
}

impl std::fmt::Display for ReadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ReadError::Io { path, source } => write!(f, "cannot read {}: {source}", path.display()),
            ReadError::Empty { path } => write!(
                f,
                "{} is empty: it has no header line (did the plant start?)",
                path.display()
            ),
        }
    }
}

impl std::error::Error for ReadError {}

/// One line after the header of a CSV file.
pub(crate) struct CsvLine {
    /// 1-based line number.
    pub line: usize,
    /// The last line, with no newline at the end of the file.
    pub torn: bool,
    pub text: String,
}

/// The header of the CSV file `path` and the lines after it.
pub(crate) fn csv_lines(path: &std::path::Path) -> Result<(String, Vec<CsvLine>), ReadError> {
    let text = msgs::file::read_bounded_text(path, msgs::file::MAX_RECORD_LEN).map_err(|e| {
        ReadError::Io {
            path: path.to_path_buf(),
            source: match e {
                msgs::file::ReadError::Io { error, .. } => error,
                e => std::io::Error::other(e.to_string()),
            },
        }
    })?;
    let ends_clean = text.ends_with('\n');
    let mut lines = text.lines();
    let header = lines
        .next()
        .ok_or_else(|| ReadError::Empty {
            path: path.to_path_buf(),
        })?
        .to_string();
    let body: Vec<&str> = lines.collect();
    let n = body.len();
    let body = body
        .into_iter()
        .enumerate()
        .map(|(i, l)| CsvLine {
            line: i + 2,
            torn: i + 1 == n && !ends_clean,
            text: l.to_string(),
        })
        .collect();
    Ok((header, body))
}

impl TraceFile {
    /// Reads a trace written by [`TraceWriter`].
    pub fn read(path: &std::path::Path) -> Result<TraceFile, ReadError> {
        let (header, body) = csv_lines(path)?;
        let header: Vec<String> = header.split(',').map(String::from).collect();
        let mut t = TraceFile {
            header,
            ..TraceFile::default()
        };
        for CsvLine { line, torn, text } in body {
            let fields: Vec<String> = text.split(',').map(String::from).collect();
            if fields.len() == t.header.len() {
                t.rows.push(fields);
            } else {
                t.skipped.push(SkippedLine {
                    line,
                    torn,
                    why: format!("{} fields, the header has {}", fields.len(), t.header.len()),
                });
            }
        }
        Ok(t)
    }

    /// The index of column `name`.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h == name)
    }

    /// Column `name` as text, one entry per row (empty when there is no such column).
    pub fn text(&self, name: &str) -> Vec<&str> {
        match self.column(name) {
            Some(i) => self.rows.iter().map(|r| r[i].as_str()).collect(),
            None => Vec::new(),
        }
    }

    /// Column `name` as numbers, one per row; a field that is not a number (the hex policy
    /// hash) is NaN. Empty when there is no such column.
    pub fn numbers(&self, name: &str) -> Vec<f64> {
        self.text(name)
            .into_iter()
            .map(|v| v.parse().unwrap_or(f64::NAN))
            .collect()
    }

    /// Every column by name, as [`TraceFile::numbers`].
    pub fn columns(&self) -> std::collections::HashMap<String, Vec<f64>> {
        self.header
            .iter()
            .map(|h| (h.clone(), self.numbers(h)))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_trace_reads_back_its_rows_and_names_the_lines_it_skipped() {
        let dir = std::env::temp_dir().join(format!("ttfs-trace-read-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(msgs::folder::run::TRACE);
        std::fs::write(
            &p,
            "t,step,policy\n0,0,00000000\n0.01,1\n0.02,2,0000abcd\n0.03,3",
        )
        .unwrap();
        let t = TraceFile::read(&p).unwrap();
        assert_eq!(t.rows.len(), 2);
        assert_eq!(t.numbers("step"), [0.0, 2.0]);
        assert_eq!(t.text("policy"), ["00000000", "0000abcd"]);
        assert!(t.numbers("policy")[1].is_nan());
        assert_eq!(
            t.skipped,
            [
                SkippedLine {
                    line: 3,
                    torn: false,
                    why: "2 fields, the header has 3".into()
                },
                SkippedLine {
                    line: 5,
                    torn: true,
                    why: "2 fields, the header has 3".into()
                }
            ]
        );
        std::fs::write(&p, "").unwrap();
        assert!(TraceFile::read(&p)
            .unwrap_err()
            .to_string()
            .ends_with("is empty: it has no header line (did the plant start?)"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
