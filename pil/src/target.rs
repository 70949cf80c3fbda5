//! The firmware running under QEMU, reached over the board's Ethernet controller (LAN9220):
//! QEMU's `dgram` network backend carries each Ethernet frame as one datagram between two unix
//! sockets, one bound by QEMU and one by this side.
//!
//! One `msgs::frame` frame travels in each Ethernet frame (EtherType [`ETHERTYPE`], to the
//! broadcast address), after a big-endian length of the bytes that follow (firmware/src/board.rs
//! is the other end). A UART link carried the same frames before; the board's UART holds one
//! byte, and QEMU delivered one per turn of its main loop, which made every round trip cost
//! milliseconds of wall time.
use std::io::{self, Read};
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command as Process, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use msgs::frame::{
    self, BadFrames, CommandFrame, Decoder, Frame, FrameError, Report, Request, StateFrame,
    MAX_FRAME,
};
use msgs::State;

/// How to start the target.
#[derive(Debug, Clone)]
pub struct TargetConfig {
    /// The firmware ELF ([`crate::firmware::elf`]).
    pub elf: PathBuf,
    /// The QEMU binary.
    pub qemu: PathBuf,
    /// How long one state may wait for its command (wall time).
    pub step_timeout: Duration,
    /// How long boot (QEMU start, policy decoding) may take before the first report.
    pub boot_timeout: Duration,
}

impl TargetConfig {
    pub fn new(elf: impl Into<PathBuf>) -> TargetConfig {
        TargetConfig {
            elf: elf.into(),
            qemu: PathBuf::from(QEMU),
            step_timeout: Duration::from_secs(2),
            boot_timeout: Duration::from_secs(20),
        }
    }
}

/// The QEMU binary looked up on PATH.
pub const QEMU: &str = "qemu-system-arm";

/// The one command that installs [`QEMU`] (Debian, Ubuntu).
pub const INSTALL_QEMU: &str = "apt-get install qemu-system-arm";

/// Why `qemu` cannot be started, in one line with the command that installs it; `None` when
/// `qemu --version` succeeds.
pub fn qemu_missing(qemu: &Path) -> Option<String> {
    match Process::new(qemu)
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .output()
    {
        Ok(o) if o.status.success() => None,
        Ok(o) => Some(format!(
            "`{} --version` failed ({}: {}); reinstall it with `{INSTALL_QEMU} --reinstall`",
            qemu.display(),
            o.status,
            String::from_utf8_lossy(&o.stderr).trim().replace('\n', " ")
        )),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Some(format!(
            "{} is not installed (not found on PATH); install it with `{INSTALL_QEMU}`",
            qemu.display()
        )),
        Err(e) => Some(format!(
            "{} cannot be started ({e}); install it with `{INSTALL_QEMU}`",
            qemu.display()
        )),
    }
}

/// Why the target could not be started.
#[derive(Debug)]
pub enum StartError {
    /// QEMU could not be spawned.
    Spawn { qemu: PathBuf, source: io::Error },
    /// QEMU exited before its serial socket accepted a connection.
    Exited { status: String, stderr: String },
    /// The socket never accepted a connection.
    NoSocket { path: PathBuf, waited: Duration },
    /// The firmware did not answer the first request.
    NoReport(LinkError),
    /// The firmware refused an embedded policy.
    Policy(String),
}

impl std::fmt::Display for StartError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StartError::Spawn { qemu, source } => write!(
                f,
                "cannot start {} ({source}); install it with `{INSTALL_QEMU}`",
                qemu.display()
            ),
            StartError::Exited { status, stderr } => {
                write!(f, "QEMU exited at start ({status}): {}", stderr.trim())
            }
            StartError::NoSocket { path, waited } => write!(
                f,
                "QEMU's serial socket {} accepted no connection within {waited:?}",
                path.display()
            ),
            StartError::NoReport(e) => write!(f, "the firmware did not report after boot: {e}"),
            StartError::Policy(text) => write!(f, "the firmware refused its policy: {text}"),
        }
    }
}

impl std::error::Error for StartError {}

/// Why a state got no command.
#[derive(Debug)]
pub enum LinkError {
    /// No answer within the timeout.
    Timeout { waited: Duration },
    /// The answer was refused (counted in [`Target::bad_frames`]).
    Bad(FrameError),
    /// The socket closed: QEMU is gone.
    Closed,
    /// Reading or writing the socket failed.
    Io(io::Error),
}

impl std::fmt::Display for LinkError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LinkError::Timeout { waited } => write!(f, "no answer from the target in {waited:?}"),
            LinkError::Bad(e) => write!(f, "{e}"),
            LinkError::Closed => write!(f, "the target's serial line closed (QEMU exited)"),
            LinkError::Io(e) => write!(f, "serial line: {e}"),
        }
    }
}

impl std::error::Error for LinkError {}

/// The link's EtherType (IEEE 802 local experimental 1).
pub const ETHERTYPE: u16 = 0x88B5;
/// This side's address on the link (locally administered).
const HOST_MAC: [u8; 6] = [0x02, 0x00, 0x00, 0x00, 0x00, 0x02];
/// Destination, source, EtherType and the payload's length [bytes].
const HEADER: usize = 6 + 6 + 2 + 2;
/// How often the boot report is asked for again while the firmware does not answer (it
/// switches the link on only once its policies are decoded, and drops what came before).
const BOOT_ASK_EVERY: Duration = Duration::from_millis(250);
/// How long a second boot report is waited for and dropped after the first.
const BOOT_SPARE_WAIT: Duration = Duration::from_millis(50);

/// A running firmware: QEMU is killed when this is dropped.
pub struct Target {
    child: Child,
    link: UnixDatagram,
    /// QEMU's socket (the link sends there) and this side's.
    qemu_socket: PathBuf,
    socket: PathBuf,
    decoder: Decoder,
    rx: Vec<u8>,
    rx_at: usize,
    step_timeout: Duration,
    stale: u64,
    boot: Report,
}

/// QEMU's command line: the mps2-an386 board with the firmware, counting instructions, its
/// Ethernet on the datagram socket pair; stderr kept for a failed start.
fn spawn_qemu(
    config: &TargetConfig,
    qemu_socket: &std::path::Path,
    socket: &std::path::Path,
) -> Result<std::process::Child, StartError> {
    let mut qemu = Process::new(&config.qemu);
    die_with_parent(&mut qemu);
    qemu.args(["-machine", "mps2-an386", "-cpu", "cortex-m4"])
        .args(["-icount", "shift=0"])
        .args(["-display", "none", "-monitor", "none", "-nodefaults"])
        .arg("-netdev")
        .arg(format!(
            "dgram,id=n0,local.type=unix,local.path={},remote.type=unix,remote.path={}",
            qemu_socket.display(),
            socket.display()
        ))
        .args(["-net", "nic,netdev=n0,model=lan9118", "-kernel"])
        .arg(&config.elf)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|source| StartError::Spawn {
            qemu: config.qemu.clone(),
            source,
        })
}

/// Connects the link to QEMU's socket once QEMU made it; a QEMU that ended or a socket that
/// never came within the boot timeout is an error.
fn connect_link(
    config: &TargetConfig,
    child: &mut std::process::Child,
    link: &UnixDatagram,
    qemu_socket: &std::path::Path,
    socket: &std::path::Path,
    started: Instant,
) -> Result<(), StartError> {
    loop {
        if let Ok(Some(status)) = child.try_wait() {
            let mut stderr = String::new();
            if let Some(mut e) = child.stderr.take() {
                let _ = e.read_to_string(&mut stderr);
            }
            return Err(StartError::Exited {
                status: status.to_string(),
                stderr,
            });
        }
        if link.connect(qemu_socket).is_ok() {
            return Ok(());
        }
        if started.elapsed() > config.boot_timeout {
            let _ = child.kill();
            let _ = child.wait();
            let _ = std::fs::remove_file(socket);
            return Err(StartError::NoSocket {
                path: qemu_socket.to_path_buf(),
                waited: config.boot_timeout,
            });
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

static STARTS: AtomicU32 = AtomicU32::new(0);

impl Target {
    /// Starts QEMU with the firmware, connects to its Ethernet link and waits for the first
    /// report.
    pub fn start(config: &TargetConfig) -> Result<Target, StartError> {
        let n = STARTS.fetch_add(1, Ordering::Relaxed);
        let stem = format!(
            "ttfs-pil-{}-{n}-{}",
            std::process::id(),
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.subsec_nanos())
        );
        let socket = std::env::temp_dir().join(format!("{stem}-host.sock"));
        let qemu_socket = std::env::temp_dir().join(format!("{stem}-qemu.sock"));
        let _ = std::fs::remove_file(&socket);
        let _ = std::fs::remove_file(&qemu_socket);
        let link = UnixDatagram::bind(&socket).map_err(|e| StartError::Spawn {
            qemu: config.qemu.clone(),
            source: io::Error::new(
                e.kind(),
                format!("binding the link's socket {}: {e}", socket.display()),
            ),
        })?;
        let mut child = spawn_qemu(config, &qemu_socket, &socket)?;
        let started = Instant::now();
        connect_link(config, &mut child, &link, &qemu_socket, &socket, started)?;
        let mut t = Target {
            child,
            link,
            qemu_socket,
            socket,
            decoder: Decoder::new(),
            rx: Vec::with_capacity(4096),
            rx_at: 0,
            step_timeout: config.step_timeout,
            stale: 0,
            boot: Report {
                steps: 0,
                stack_used: 0,
                stack_size: 0,
                bad_frames: BadFrames::default(),
                tether_hash: 0,
                satellite_hash: 0,
                policy_hash: 0,
                instructions_per_tick: 0,
                error: Default::default(),
                config_version: 0,
                config_error: Default::default(),
                estimator_on: false,
                fault_detector_on: false,
                trust_key_id: None,
                verify_instructions: 0,
            },
        };
        t.boot = t.first_report(config, started)?;
        Ok(t)
    }

    /// Asks for the firmware's first report until it answers (it drops what comes before its
    /// link is up), within the boot timeout from `started`; a policy it refused is an error.
    fn first_report(
        &mut self,
        config: &TargetConfig,
        started: Instant,
    ) -> Result<Report, StartError> {
        let mut asks = 0u32;
        let boot = loop {
            asks += 1;
            let left = config.boot_timeout.saturating_sub(started.elapsed());
            match self.exchange(
                &Frame::Request(Request::Report),
                left.min(BOOT_ASK_EVERY),
                |f| matches!(f, Frame::Report(_)),
            ) {
                Ok(f) => break f,
                Err(LinkError::Timeout { .. }) if !left.is_zero() && self.is_running() => {}
                Err(LinkError::Timeout { .. }) => {
                    return Err(StartError::NoReport(LinkError::Timeout {
                        waited: config.boot_timeout,
                    }))
                }
                Err(e) => return Err(StartError::NoReport(e)),
            }
        };
        let Frame::Report(boot) = boot else {
            unreachable!("exchange returns a frame the predicate accepted")
        };
        if asks > 1 {
            // An earlier ask may have come in just before its answer was given up on: its
            // report follows this one at once. It answers nothing: not counted as unexpected.
            self.drop_spare_reports(BOOT_SPARE_WAIT);
        }
        if !boot.error.is_empty() {
            return Err(StartError::Policy(boot.error.to_string()));
        }
        Ok(boot)
    }

    /// The report the firmware gave at boot.
    pub fn boot_report(&self) -> &Report {
        &self.boot
    }

    /// Sends `state` and waits for the command answering it. A refused answer is an error
    /// (no command), never a command for another step.
    pub fn step(&mut self, state: &State) -> Result<CommandFrame, LinkError> {
        let step = state.step;
        let f = self.exchange(
            &Frame::State(StateFrame::of(state)),
            self.step_timeout,
            |f| matches!(f, Frame::Command(c) if c.answers_step == step),
        )?;
        match f {
            Frame::Command(c) => Ok(c),
            _ => unreachable!("exchange returns a frame the predicate accepted"),
        }
    }

    /// Sends a request and waits for the report (as long as a step may take).
    pub fn request(&mut self, request: Request) -> Result<Report, LinkError> {
        self.request_within(request, self.step_timeout)
    }

    /// Sends a request and waits up to `timeout` for the report (a configuration with the
    /// navigation filter solves its Riccati equations on the target, in software floating
    /// point).
    pub fn request_within(
        &mut self,
        request: Request,
        timeout: Duration,
    ) -> Result<Report, LinkError> {
        match self.exchange(&Frame::Request(request), timeout, |f| {
            matches!(f, Frame::Report(_))
        })? {
            Frame::Report(r) => Ok(r),
            _ => unreachable!("exchange returns a frame the predicate accepted"),
        }
    }

    /// Frames from the target this side refused, by kind (`unexpected` counts well-formed
    /// answers to another step or of another kind).
    pub fn bad_frames(&self) -> BadFrames {
        self.decoder.bad_frames()
    }

    /// Well-formed frames that answered nothing asked (e.g. a late answer after a timeout).
    pub fn stale_frames(&self) -> u64 {
        self.stale
    }

    /// True while QEMU runs.
    pub fn is_running(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }

    /// QEMU's process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Reads what arrives within `wait` and drops the reports in it (other frames cannot come
    /// before a state was sent).
    fn drop_spare_reports(&mut self, wait: Duration) {
        let deadline = Instant::now() + wait;
        let mut buf = [0u8; 4096];
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() || self.link.set_read_timeout(Some(left)).is_err() {
                return;
            }
            let Ok(k) = self.link.recv(&mut buf) else {
                return;
            };
            if k < HEADER || buf[12..14] != ETHERTYPE.to_be_bytes() {
                continue;
            }
            let m = usize::from(u16::from_be_bytes([buf[14], buf[15]]));
            let mut d = Decoder::new();
            for &b in buf.get(HEADER..HEADER + m).unwrap_or_default() {
                if let Some(Ok(f)) = d.push(b) {
                    if !matches!(f, Frame::Report(_)) {
                        self.stale += 1;
                        self.decoder.count_unexpected();
                    }
                }
            }
        }
    }

    /// No answer within `timeout`: a datagram link does not close, so a silent QEMU may be a
    /// dead one ([`LinkError::Closed`]).
    fn timed_out(&mut self, timeout: Duration) -> LinkError {
        if self.is_running() {
            LinkError::Timeout { waited: timeout }
        } else {
            LinkError::Closed
        }
    }

    fn exchange(
        &mut self,
        frame: &Frame,
        timeout: Duration,
        wanted: impl Fn(&Frame) -> bool,
    ) -> Result<Frame, LinkError> {
        let mut out = [0u8; MAX_FRAME];
        let n = frame::encode(frame, &mut out).map_err(|e| {
            LinkError::Io(io::Error::new(io::ErrorKind::InvalidInput, e.to_string()))
        })?;
        let mut packet = [0u8; HEADER + MAX_FRAME];
        packet[0..6].copy_from_slice(&[0xFF; 6]);
        packet[6..12].copy_from_slice(&HOST_MAC);
        packet[12..14].copy_from_slice(&ETHERTYPE.to_be_bytes());
        packet[14..16].copy_from_slice(&(n as u16).to_be_bytes());
        packet[HEADER..HEADER + n].copy_from_slice(&out[..n]);
        self.link.send(&packet[..HEADER + n]).map_err(io_error)?;
        let deadline = Instant::now() + timeout;
        loop {
            while self.rx_at < self.rx.len() {
                let b = self.rx[self.rx_at];
                self.rx_at += 1;
                match self.decoder.push(b) {
                    None => {}
                    Some(Err(e)) => return Err(LinkError::Bad(e)),
                    Some(Ok(f)) if wanted(&f) => return Ok(f),
                    Some(Ok(_)) => {
                        self.stale += 1;
                        self.decoder.count_unexpected();
                    }
                }
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(self.timed_out(timeout));
            }
            self.link
                .set_read_timeout(Some(left))
                .map_err(LinkError::Io)?;
            self.rx.resize(4096, 0);
            self.rx_at = 0;
            match self.link.recv(&mut self.rx) {
                Ok(k) => {
                    // One link frame: keep its payload, drop anything else on the wire.
                    let payload = (k >= HEADER && self.rx[12..14] == ETHERTYPE.to_be_bytes())
                        .then(|| usize::from(u16::from_be_bytes([self.rx[14], self.rx[15]])))
                        .filter(|&m| HEADER + m <= k);
                    match payload {
                        Some(m) => {
                            self.rx.truncate(HEADER + m);
                            self.rx_at = HEADER;
                        }
                        None => self.rx.clear(),
                    }
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                    ) =>
                {
                    self.rx.clear();
                    return Err(self.timed_out(timeout));
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => self.rx.clear(),
                Err(e) => {
                    self.rx.clear();
                    return Err(io_error(e));
                }
            }
        }
    }
}

/// Makes QEMU get SIGKILL when the process that started it dies (Linux `PR_SET_PDEATHSIG`): a
/// bridge that is SIGKILLed (its `Drop` never runs) leaves no emulator behind.
fn die_with_parent(cmd: &mut Process) {
    use std::os::unix::process::CommandExt;
    // SAFETY: the closure runs in the forked child before exec and only calls prctl, which is
    // async-signal-safe; it touches no memory of the parent.
    unsafe {
        cmd.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                return Err(io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

fn io_error(e: io::Error) -> LinkError {
    match e.kind() {
        io::ErrorKind::BrokenPipe
        | io::ErrorKind::ConnectionReset
        | io::ErrorKind::ConnectionRefused => LinkError::Closed,
        _ => LinkError::Io(e),
    }
}

impl Drop for Target {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_file(&self.socket);
        let _ = std::fs::remove_file(&self.qemu_socket);
    }
}
