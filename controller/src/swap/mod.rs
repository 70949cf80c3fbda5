//! Policy swaps at runtime, in the manner of cFS table services (feature `ipc`).
//!
//! A sender (`controller push-policy`, `sil run --swap`, `trainer ... --push`) sends a policy
//! file as a `[u8]` request on the iceoryx2 request-response service `<prefix>/policy`. The
//! controller's **loader thread** (off the control path) decodes and validates it
//! ([`Mlp::load`](crate::core::policy::Mlp::load): format, CRC, role, shapes, finite weights, bounds, behaviour on canned
//! observations) into an inactive buffer, then hands it to the control thread over a bounded
//! channel. The control loop's [`BetweenSteps`](crate::shell::run::BetweenSteps) hook ([`SwapHook`](service::SwapHook)) activates it between two
//! steps (never inside one, never blocking: a `try_recv` and a pointer swap) and hands the
//! displaced buffer back. The loader then acknowledges the sender with a [`PolicyAck`](msgs::ipc::swap::PolicyAck)
//! (accepted at step k, or rejected with the reason) and records the outcome
//! ([`SwapRecord`](record::SwapRecord)). A rejected policy never reaches the control thread: the active one keeps
//! running and no step is missed.
//!
//! The parts: [`client`] (the sender, [`push_policy`](client::push_policy)), [`service`] (the
//! service and the control-thread hook; its loader thread validates each request, then
//! commits it), [`store`] (the accepted policies a restarted controller resumes
//! with) and [`record`] (the outcome of each request, as `sil run` reads it). The service and
//! its settings are declared with the rest of the transport, in [`msgs::ipc::swap`].
use msgs::ipc::swap::policy_service_name;
use msgs::ipc::LinkError;

pub mod client;
mod loader;
pub mod record;
pub mod service;
pub mod store;

impl From<LinkError> for SwapError {
    fn from(e: LinkError) -> Self {
        SwapError::Link(e)
    }
}

/// Why a swap could not be served or sent.
#[derive(Debug)]
pub enum SwapError {
    /// Bad prefix, unreadable file, or the like.
    Setup(String),
    /// The run's transport failed: a bad prefix, a full service, or iceoryx2 refused an
    /// operation.
    Link(LinkError),
    /// No controller serves `<prefix>/policy`.
    NoController { prefix: String },
    /// The controller did not answer in time.
    Timeout { seconds: f64 },
    /// The controller refused the policy.
    Rejected { reason: String },
    /// The swap record cannot be opened or written.
    Record(record::RecordError),
}

impl std::fmt::Display for SwapError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SwapError::Setup(s) => f.write_str(s),
            SwapError::Link(e) => write!(f, "{e}"),
            SwapError::NoController { prefix } => write!(
                f,
                "no controller serves {}; is `controller run --prefix {prefix}` (or `sil run`) \
                 running with that prefix?",
                policy_service_name(prefix)
            ),
            SwapError::Timeout { seconds } => write!(
                f,
                "the controller did not acknowledge the policy within {seconds:.1} s (is it \
                 stepping? a policy is activated between two steps)"
            ),
            SwapError::Rejected { reason } => f.write_str(reason),
            SwapError::Record(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for SwapError {}
