//! The ttfs gateway: one process on each host of a run split across two machines.
//!
//! The plant and the controller stay as they are and talk iceoryx2 to the gateway on their own
//! host. The plant's gateway ([`plant_side`]) stands where the controller stands (it reads the
//! plant's states and publishes the commands that come back); the controller's gateway
//! ([`controller_side`]) stands where the plant stands. Between them, zenoh carries the states
//! and commands in their `msgs` postcard encoding ([`wire`]) with the run prefix, the step and a
//! sequence number per sender, so every message lost on the link is counted.
//!
//! [`link`] sets up the zenoh session (a listening and a connecting peer, TCP or mutual TLS,
//! a short lease so that a cut link is noticed and the session opened again) and [`certs`] writes
//! the certificates of a TLS link. Every envelope carries a tag under a key of the run
//! ([`auth`]), derived from the link's secret both gateways are given: what lacks it is
//! dropped and counted, so only the two gateways can drive the link. What the plant's gateway measured goes to `link.json` and
//! `link.csv` in the run folder ([`report`]), which `sil run` reads into summary.json.
pub mod auth;
pub mod certs;
pub mod controller_side;
pub mod link;
pub mod plant_side;
pub mod policy;
pub mod report;
pub mod wire;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Why a gateway stopped with an error.
#[derive(Debug)]
pub enum GatewayError {
    /// The local iceoryx2 services.
    Ipc(msgs::ipc::LinkError),
    /// zenoh refused the session or a declaration; `what` says which.
    Zenoh { what: String, detail: String },
    /// The command line asks for something that cannot work.
    Usage(String),
    /// A file could not be read or written.
    Io {
        path: String,
        source: std::io::Error,
    },
}

impl std::fmt::Display for GatewayError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            GatewayError::Ipc(e) => write!(f, "{e}"),
            GatewayError::Zenoh { what, detail } => write!(f, "zenoh could not {what}: {detail}"),
            GatewayError::Usage(s) => write!(f, "{s}"),
            GatewayError::Io { path, source } => write!(f, "{path}: {source}"),
        }
    }
}

impl std::error::Error for GatewayError {}

impl From<msgs::ipc::LinkError> for GatewayError {
    fn from(e: msgs::ipc::LinkError) -> Self {
        GatewayError::Ipc(e)
    }
}

/// A zenoh error as a [`GatewayError`] naming what failed.
pub(crate) fn zerr(what: &str) -> impl FnOnce(zenoh::Error) -> GatewayError + '_ {
    move |e| GatewayError::Zenoh {
        what: what.to_string(),
        detail: e.to_string(),
    }
}

/// Waits up to 50 ms for `event`, then hands each sample `sub` holds to `take`, until none is
/// left or `take` says to stop (false). `what` names the samples in the errors.
pub(crate) fn drain<T: std::fmt::Debug + Copy + iceoryx2::prelude::ZeroCopySend>(
    event: &iceoryx2::port::listener::Listener<msgs::ipc::Ipc>,
    sub: &iceoryx2::port::subscriber::Subscriber<msgs::ipc::Ipc, T, ()>,
    what: &str,
    mut take: impl FnMut(T) -> Result<bool, GatewayError>,
) -> Result<(), GatewayError> {
    use iceoryx2::port::listener::ListenerWaitError;
    let err =
        |w: String, e: &dyn std::fmt::Debug| GatewayError::Ipc(msgs::ipc::LinkError::ipc(w, e));
    match event.timed_wait(|_| {}, std::time::Duration::from_millis(50)) {
        Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
        Err(e) => return Err(err(format!("wait for the {what} event"), &e)),
    }
    loop {
        match sub.receive() {
            Ok(Some(sample)) => {
                if !take(*sample)? {
                    return Ok(());
                }
            }
            Ok(None) => return Ok(()),
            Err(e) => return Err(err(format!("receive a {what}"), &e)),
        }
    }
}

/// Set by SIGTERM or SIGINT; every loop of the gateway looks at it.
#[derive(Clone, Default)]
pub struct StopFlag(Arc<AtomicBool>);

impl StopFlag {
    /// A flag raised by SIGTERM and SIGINT.
    pub fn on_signals() -> StopFlag {
        let flag = Arc::new(AtomicBool::new(false));
        for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
            // Registration fails only for a forbidden signal, which these are not.
            let _ = signal_hook::flag::register(sig, flag.clone());
        }
        StopFlag(flag)
    }

    /// A flag no signal raises.
    pub fn new() -> StopFlag {
        StopFlag::default()
    }

    pub fn raised(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }

    pub fn raise(&self) {
        self.0.store(true, Ordering::Relaxed)
    }
}
