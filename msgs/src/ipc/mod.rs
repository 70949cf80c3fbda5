//! The transport of a SIL run, declared once for every process (feature `ipc`).
//!
//! Every iceoryx2 service of ttfs is named, configured and opened here, beside the messages
//! that travel on it:
//! - `<prefix>/state` ([`State`], plant -> controller) and `<prefix>/command`
//!   ([`Command`](crate::Command), controller -> plant): each name carries a publish-subscribe
//!   service (the message) and an event service (the wake-up that follows every send), opened
//!   by [`plant_ports`] and [`controller_ports`];
//! - `<prefix>/policy` (a policy file as `[u8]`, answered by a [`swap::PolicyAck`]): the
//!   request-response service of a policy swap, opened by [`swap::policy_service`] for the
//!   controller's loader (the server) and every sender (the clients);
//! - a read-only watch of `<prefix>/state` by a third party ([`PlantClock`]).
//!
//! [`clock`] is the monotonic clock every process stamps its messages with, and [`wait`] says
//! how a process waits for its peer ([`WaitMode`]: a bounded spin before the sleep by
//! default). Because both sides open the services through this module, they ask for the same
//! settings; iceoryx2 refuses a mismatch at open.
//!
//! Runs are isolated by the service-name prefix, not by iceoryx2's global file prefix: all
//! ttfs runs share one iceoryx2 namespace so that every new node cleans the resources that a
//! killed run left behind (iceoryx2 does that when a node is created).
use std::fmt;

use iceoryx2::node::NodeView;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::State;

pub mod clock;
pub mod wait;

pub use wait::{Spinner, WaitMode};

/// The iceoryx2 service flavour every ttfs process uses (inter-process, single-threaded ports).
pub type Ipc = ipc::Service;

/// Which side of the link a process is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Plant,
    Controller,
}

impl Role {
    fn as_str(self) -> &'static str {
        match self {
            Role::Plant => "plant",
            Role::Controller => "controller",
        }
    }
}

/// Why the link could not be set up or used.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkError {
    /// The prefix is not usable as a service-name prefix.
    BadPrefix { prefix: String, why: &'static str },
    /// iceoryx2 refused an operation; `what` says which.
    Ipc { what: String, detail: String },
    /// Another process already holds the one publisher port of `service` (a run's state and
    /// command services take one publisher each: the plant's and the controller's).
    PortTaken {
        service: String,
        /// The holders as `pid N (command line)`, as far as they could be found.
        holders: Vec<String>,
    },
    /// `service` already has as many processes attached as it admits (`max` nodes); one may
    /// be let in once another detaches.
    ServiceFull { service: String, max: usize },
}

impl fmt::Display for LinkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LinkError::BadPrefix { prefix, why } => write!(
                f,
                "prefix {prefix:?} is not allowed: {why} (use 1 to 64 characters from \
                 A-Z a-z 0-9 _ - ., e.g. `ttfs-run1`)"
            ),
            LinkError::PortTaken { service, holders } => write!(
                f,
                "another process already publishes on {service}: {}; a run takes one publisher \
                 per direction (the plant's states, the controller's commands), so this one \
                 cannot start. Stop that process, or start the run with another prefix",
                if holders.is_empty() {
                    "its process could not be found".to_string()
                } else {
                    holders.join(", ")
                }
            ),
            LinkError::ServiceFull { service, max } => write!(
                f,
                "{service} already has the {max} processes attached that it admits; try again \
                 when a sender has finished"
            ),
            LinkError::Ipc { what, detail } => write!(
                f,
                "iceoryx2 could not {what}: {detail} (stale files of a killed run are cleaned \
                 at the next start; if this persists, check /dev/shm and /tmp/iceoryx2)"
            ),
        }
    }
}

impl std::error::Error for LinkError {}

impl LinkError {
    /// iceoryx2 refused to `what`, with `e` its error (every crate's iceoryx2 failures that no
    /// caller branches on are made here).
    pub fn ipc(what: impl Into<String>, e: impl fmt::Debug) -> LinkError {
        LinkError::Ipc {
            what: what.into(),
            detail: format!("{e:?}"),
        }
    }
}

macro_rules! ipc_try {
    ($e:expr, $what:expr) => {
        $e.map_err(|e| LinkError::ipc($what, e))?
    };
}

mod domain;
mod ports;
mod services;
mod waiter;

pub use domain::{config, quiet_logs, DomainError, DOMAIN_ENV};
pub use ports::{controller_ports, plant_ports, send, ControllerPorts, PlantPorts};
pub use services::BUFFER;
pub use waiter::{Next, StateWaiter};

/// Checks that `prefix` can name a run's services.
pub fn check_prefix(prefix: &str) -> Result<(), LinkError> {
    let bad = |why| {
        Err(LinkError::BadPrefix {
            prefix: prefix.to_string(),
            why,
        })
    };
    if prefix.is_empty() {
        return bad("it is empty");
    }
    if prefix.len() > 64 {
        return bad("it is longer than 64 characters");
    }
    if !prefix
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))
    {
        return bad("it holds a character other than A-Z a-z 0-9 _ - .");
    }
    Ok(())
}

/// The node name of `role` in the run `prefix`.
pub fn node_name(prefix: &str, role: Role) -> String {
    format!("{prefix}/{}", role.as_str())
}

/// Creates the node of `role` for the run `prefix` (cleaning dead nodes of earlier runs).
pub fn node(prefix: &str, role: Role) -> Result<Node<Ipc>, LinkError> {
    check_prefix(prefix)?;
    let name = node_name(prefix, role);
    let node_name: NodeName = ipc_try!(name.as_str().try_into(), format!("name a node {name:?}"));
    let node = ipc_try!(
        NodeBuilder::new()
            .name(&node_name)
            .config(&config())
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<Ipc>(),
        format!("create the node {name:?}")
    );
    // Every node cleans dead ones on creation; this also reports nothing when there were none.
    let _ = node.try_cleanup_dead_nodes();
    Ok(node)
}

/// What a node of the run `prefix` with `role` looks like in the node list.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PeerState {
    /// A live node of that name exists.
    Alive,
    /// Its process died without cleaning up (SIGKILL, crash).
    Dead,
    /// No node of that name exists (it exited cleanly or never started).
    Absent,
}

/// Looks up the peer `role` of the run `prefix` in iceoryx2's node list.
pub fn peer_state(prefix: &str, role: Role) -> Result<PeerState, LinkError> {
    let wanted = node_name(prefix, role);
    let mut found = PeerState::Absent;
    let named = |d: &Option<iceoryx2::node::NodeDetails>| {
        d.as_ref().is_some_and(|d| d.name().as_str() == wanted)
    };
    ipc_try!(
        Node::<Ipc>::list(&config(), |state| {
            match &state {
                NodeState::Alive(v) if named(v.details()) => {
                    found = PeerState::Alive;
                    return CallbackProgression::Stop;
                }
                NodeState::Dead(v) if named(v.details()) => found = PeerState::Dead,
                _ => {}
            }
            CallbackProgression::Continue
        }),
        "list the nodes"
    );
    Ok(found)
}

// The policy swap of a run (`<prefix>/policy`): its service and its reply.
pub mod swap;

// A gateway's halves of the two sides' ports (one thread each way).
pub mod bridge;

/// Creates a helper node `<prefix>/<who>` of the run `prefix` (a policy loader, a sender, a
/// watcher). It leaves signals to its process, unlike the plant's and the controller's node.
pub fn aux_node(prefix: &str, who: &str) -> Result<Node<Ipc>, LinkError> {
    check_prefix(prefix)?;
    let name = format!("{prefix}/{who}");
    let nn: NodeName = ipc_try!(name.as_str().try_into(), format!("name a node {name:?}"));
    Ok(ipc_try!(
        NodeBuilder::new()
            .name(&nn)
            .config(&config())
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>(),
        format!("create the node {name:?}")
    ))
}

/// Watches a run's `<prefix>/state` service (as a third, read-only party) to learn how far the
/// plant has got: `sil run --swap SECONDS:FILE` pushes when the plant's time reaches SECONDS.
pub struct PlantClock {
    _node: Node<Ipc>,
    subscriber: Subscriber<Ipc, State, ()>,
    latest: Option<(u64, f64)>,
}

impl PlantClock {
    /// Subscribes to the states of run `prefix` (the service must exist or be created by the
    /// plant with the link's settings; only the type is checked here).
    pub fn open(prefix: &str) -> Result<PlantClock, LinkError> {
        let who = format!("plant-clock-{}-{}", std::process::id(), unique());
        let node = aux_node(prefix, &who)?;
        let name = format!("{prefix}/state");
        let sn: ServiceName = ipc_try!(
            name.as_str().try_into(),
            format!("name the service {name:?}")
        );
        let service = ipc_try!(
            node.service_builder(&sn)
                .publish_subscribe::<State>()
                .open(),
            format!("open the service {name:?}")
        );
        let subscriber = ipc_try!(
            service.subscriber_builder().create(),
            "create the plant-clock subscriber"
        );
        Ok(PlantClock {
            _node: node,
            subscriber,
            latest: None,
        })
    }

    /// Drains the subscriber; returns the newest (step, t) seen so far.
    pub fn poll(&mut self) -> Option<(u64, f64)> {
        while let Ok(Some(s)) = self.subscriber.receive() {
            self.latest = Some((s.step, s.t));
        }
        self.latest
    }
}

/// A number no earlier call in this process returned (to name helper nodes apart).
pub fn unique() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    N.fetch_add(1, Ordering::Relaxed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_prefixes_are_refused_with_the_reason() {
        assert!(check_prefix("ttfs-run.1_a").is_ok());
        assert_eq!(
            check_prefix("a/b").unwrap_err().to_string(),
            "prefix \"a/b\" is not allowed: it holds a character other than A-Z a-z 0-9 _ - . \
             (use 1 to 64 characters from A-Z a-z 0-9 _ - ., e.g. `ttfs-run1`)"
        );
        assert!(check_prefix("").is_err());
        assert!(check_prefix(&"x".repeat(65)).is_err());
    }
}
