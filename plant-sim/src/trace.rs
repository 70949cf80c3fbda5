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

/// One recorded step: the state at t_k, its tensions, the command computed from it.
#[derive(Debug, Clone, Copy)]
pub struct Row<'a> {
    pub state: &'a State,
    pub tensions: &'a [f64; 3],
    pub command: &'a Command,
    pub reference: &'a Reference,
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
}

impl<W: Write> TraceWriter<W> {
    /// Starts a trace and writes its header.
    pub fn new(sink: W) -> io::Result<TraceWriter<W>> {
        let mut out = io::BufWriter::with_capacity(1 << 16, sink);
        let header: Vec<&str> = REQUIRED_COLUMNS
            .iter()
            .chain(EXTRA_COLUMNS.iter())
            .copied()
            .collect();
        writeln!(out, "{}", header.join(","))?;
        Ok(TraceWriter {
            out,
            fmt: ryu::Buffer::new(),
            line: Vec::with_capacity(1024),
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
        self.line.push(b'\n');
        self.out.write_all(&self.line)
    }

    /// Flushes the buffer and returns the sink.
    pub fn finish(self) -> io::Result<W> {
        self.out.into_inner().map_err(|e| e.into_error())
    }
}
