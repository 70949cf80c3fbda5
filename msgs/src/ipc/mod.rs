//! The transport of a SIL run, declared once for every process (feature `ipc`).
//!
//! Every iceoryx2 service of ttfs is named, configured and opened here, beside the messages
//! that travel on it:
//! - `<prefix>/state` ([`State`], plant -> controller) and `<prefix>/command` ([`Command`],
//!   controller -> plant): each name carries a publish-subscribe service (the message) and an
//!   event service (the wake-up that follows every send), opened by [`plant_ports`] and
//!   [`controller_ports`];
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
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::{Command, State};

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

/// The environment variable that puts a process's iceoryx2 files under a domain of their own
/// (see [`config`]).
pub const DOMAIN_ENV: &str = "TTFS_IOX2_DOMAIN";

/// The configuration every ttfs node uses (explicit, so no config file is searched for).
///
/// With `TTFS_IOX2_DOMAIN=NAME` (1 to 32 of A-Z a-z 0-9 _ -) the process's iceoryx2 files live
/// apart from every other domain's: its shared memory is named with the prefix `ttfs_NAME_`
/// (/dev/shm is one for the whole machine, network namespaces too) and its node, service and
/// event files lie under `/tmp/iceoryx2-NAME/`. Two processes see each other only in the same
/// domain: the two "hosts" of a run across network namespaces on one machine each take one.
/// An invalid name is ignored with a line on stderr (the default domain is used).
pub fn config() -> Config {
    let mut c = Config::default();
    if let Some(name) = std::env::var_os(DOMAIN_ENV) {
        match domain_paths(&name.to_string_lossy()) {
            Ok((prefix, root)) => {
                c.global.prefix = prefix;
                c.global.set_root_path(&root);
            }
            Err(why) => eprintln!("{DOMAIN_ENV}: {why}; using the default iceoryx2 domain"),
        }
    }
    c
}

/// Why a name is not an iceoryx2 domain ([`DOMAIN_ENV`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DomainError {
    /// Empty, over 32 characters, or a character other than A-Z a-z 0-9 _ -.
    BadName { name: String },
    /// iceoryx2 takes no file prefix made of it (its error, as it prints it).
    NoPrefix { name: String, error: String },
    /// iceoryx2 takes no root folder made of it (its error, as it prints it).
    NoRoot { name: String, error: String },
}

impl fmt::Display for DomainError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DomainError::BadName { name } => write!(
                f,
                "{name:?} is not a domain name (use 1 to 32 of A-Z a-z 0-9 _ -)"
            ),
            DomainError::NoPrefix { name, error } => {
                write!(f, "{name:?} makes no file prefix: {error}")
            }
            DomainError::NoRoot { name, error } => {
                write!(f, "{name:?} makes no root folder: {error}")
            }
        }
    }
}

impl std::error::Error for DomainError {}

/// The shared-memory prefix and the root folder of the iceoryx2 domain `name`.
fn domain_paths(name: &str) -> Result<(FileName, Path), DomainError> {
    let ok = !name.is_empty()
        && name.len() <= 32
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-'));
    if !ok {
        return Err(DomainError::BadName { name: name.into() });
    }
    let prefix =
        FileName::new(format!("ttfs_{name}_").as_bytes()).map_err(|e| DomainError::NoPrefix {
            name: name.into(),
            error: format!("{e:?}"),
        })?;
    let root = Path::new(format!("/tmp/iceoryx2-{name}/").as_bytes()).map_err(|e| {
        DomainError::NoRoot {
            name: name.into(),
            error: format!("{e:?}"),
        }
    })?;
    Ok((prefix, root))
}

/// Sets iceoryx2's log level from `IOX2_LOG_LEVEL`, or to errors only (its one warning in a
/// normal run says that no config file was found, which is by design: see [`config`]).
pub fn quiet_logs() {
    set_log_level_from_env_or(LogLevel::Error);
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

/// Ports of the plant: publishes states, receives commands.
pub struct PlantPorts {
    pub state: Publisher<Ipc, State, ()>,
    pub state_event: Notifier<Ipc>,
    pub command: Subscriber<Ipc, Command, ()>,
    pub command_event: Listener<Ipc>,
    /// The command event service, to see whether a controller is connected.
    pub command_events: iceoryx2::service::port_factory::event::PortFactory<Ipc>,
}

impl PlantPorts {
    /// True once a controller has all its ports: it creates its command notifier last.
    pub fn controller_connected(&self) -> bool {
        self.command_events.dynamic_config().number_of_notifiers() > 0
    }
}

/// Ports of the controller: receives states, publishes commands.
pub struct ControllerPorts {
    pub state: Subscriber<Ipc, State, ()>,
    pub state_event: Listener<Ipc>,
    pub command: Publisher<Ipc, Command, ()>,
    pub command_event: Notifier<Ipc>,
}

/// Samples a subscriber keeps before the oldest is overwritten (counted as a gap by the reader).
pub const BUFFER: usize = 8;

fn service_name(prefix: &str, topic: &str) -> Result<ServiceName, LinkError> {
    let name = format!("{prefix}/{topic}");
    Ok(ipc_try!(
        name.as_str().try_into(),
        format!("name a service {name:?}")
    ))
}

macro_rules! pubsub {
    ($node:expr, $name:expr, $ty:ty) => {
        ipc_try!(
            $node
                .service_builder(&$name)
                .publish_subscribe::<$ty>()
                // One publisher per direction: only the plant publishes states, only the
                // controller commands; a second publisher is refused at creation.
                .max_publishers(1)
                .max_subscribers(4)
                .max_nodes(8)
                .subscriber_max_buffer_size(BUFFER)
                .history_size(0)
                .enable_safe_overflow(true)
                .open_or_create(),
            format!("open the service {}", $name.as_str())
        )
    };
}

macro_rules! event {
    ($node:expr, $name:expr) => {
        ipc_try!(
            $node
                .service_builder(&$name)
                .event()
                .max_notifiers(4)
                .max_listeners(4)
                .max_nodes(8)
                .open_or_create(),
            format!("open the event service {}", $name.as_str())
        )
    };
}

type PubSubFactory<T> = iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, T, ()>;

/// The one publisher of `service`; [`LinkError::PortTaken`], naming the holder, when another
/// process has it.
fn exclusive_publisher<T: std::fmt::Debug + ZeroCopySend>(
    service: &PubSubFactory<T>,
    name: &ServiceName,
    what: &str,
) -> Result<Publisher<Ipc, T, ()>, LinkError> {
    use iceoryx2::port::publisher::PublisherCreateError;
    match service.publisher_builder().create() {
        Ok(p) => Ok(p),
        Err(PublisherCreateError::ExceedsMaxSupportedPublishers) => {
            let mut holders = Vec::new();
            service.dynamic_config().list_publishers(|d| {
                if let Ok(pid) = d.node_id.pid::<Ipc>() {
                    let pid = pid.value();
                    let cmd = std::fs::read(format!("/proc/{pid}/cmdline"))
                        .map(|b| {
                            String::from_utf8_lossy(&b)
                                .split('\0')
                                .filter(|a| !a.is_empty())
                                .collect::<Vec<_>>()
                                .join(" ")
                        })
                        .unwrap_or_default();
                    holders.push(if cmd.is_empty() {
                        format!("pid {pid}")
                    } else {
                        format!("pid {pid} ({cmd})")
                    });
                }
                CallbackProgression::Continue
            });
            Err(LinkError::PortTaken {
                service: name.as_str().to_string(),
                holders,
            })
        }
        Err(e) => Err(LinkError::ipc(what, e)),
    }
}

/// The four services of a run (state and command, each a publish-subscribe and an event
/// service), opened or created with the settings both sides ask for.
struct Services {
    state_name: ServiceName,
    command_name: ServiceName,
    state: PubSubFactory<State>,
    state_ev: iceoryx2::service::port_factory::event::PortFactory<Ipc>,
    command: PubSubFactory<Command>,
    command_ev: iceoryx2::service::port_factory::event::PortFactory<Ipc>,
}

fn open_services(node: &Node<Ipc>, prefix: &str) -> Result<Services, LinkError> {
    let (s, c) = (
        service_name(prefix, "state")?,
        service_name(prefix, "command")?,
    );
    Ok(Services {
        state: pubsub!(node, s, State),
        state_ev: event!(node, s),
        command: pubsub!(node, c, Command),
        command_ev: event!(node, c),
        state_name: s,
        command_name: c,
    })
}

/// Opens (or creates) the run's services and the plant's ports on them.
pub fn plant_ports(node: &Node<Ipc>, prefix: &str) -> Result<PlantPorts, LinkError> {
    let s = open_services(node, prefix)?;
    let states = bridge::StateFeed::on(&s)?;
    let commands = bridge::CommandTap::on(s)?;
    Ok(PlantPorts {
        state: states.state,
        state_event: states.state_event,
        command: commands.command,
        command_event: commands.command_event,
        command_events: commands.command_events,
    })
}

/// Opens (or creates) the run's services and the controller's ports on them.
pub fn controller_ports(node: &Node<Ipc>, prefix: &str) -> Result<ControllerPorts, LinkError> {
    let s = open_services(node, prefix)?;
    let states = bridge::StateTap::on(&s)?;
    let commands = bridge::CommandFeed::on(&s)?;
    Ok(ControllerPorts {
        state: states.state,
        state_event: states.state_event,
        command: commands.command,
        command_event: commands.command_event,
    })
}

/// What [`StateWaiter::poll`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Next {
    /// The newest state, to be answered (never one older than a state already answered).
    State(State),
    /// Nothing yet; poll again.
    Idle,
    /// The link was silent for a check period: look after the peer's health, then poll again.
    Check {
        /// How long no state has been answered [ns].
        silent_ns: u64,
    },
    /// SIGINT or SIGTERM: stop.
    Stop,
}

/// The controller side's wait for states, shared by every process that stands where the
/// controller stands (`controller run`, `pil-bridge run`): spin briefly on the state
/// subscriber, then sleep on the state event (or only sleep, or only spin: [`WaitMode`]),
/// take the newest state, count the ones overtaken and the stale ones, tell a termination
/// request from any other signal (SIGCONT after a SIGSTOP only interrupts the wait), and say
/// when a silent period calls for a health check.
#[derive(Debug)]
pub struct StateWaiter {
    wait: WaitMode,
    /// The bounded spin before the sleep ([`WaitMode::Spin`]).
    pub spinner: Spinner,
    check_ns: u64,
    last_state_ns: u64,
    next_check_ns: u64,
    last_step: Option<u64>,
    /// States overtaken by a newer one before the waiter woke.
    pub skipped_states: u64,
    /// States older than one already answered (not this run's plant, or replayed).
    pub stale_states: u64,
    /// States published again by a lockstep plant whose answer was slow to come (the answer
    /// was already sent): not answered twice.
    pub repeated_states: u64,
}

impl StateWaiter {
    pub fn new(wait: WaitMode, check_every: std::time::Duration) -> StateWaiter {
        let now = clock::monotonic_ns();
        let check_ns = check_every.as_nanos() as u64;
        StateWaiter {
            wait,
            spinner: Spinner::new(),
            check_ns,
            last_state_ns: now,
            next_check_ns: now + check_ns,
            last_step: None,
            skipped_states: 0,
            stale_states: 0,
            repeated_states: 0,
        }
    }

    /// The step of the last state answered ([`StateWaiter::answered`]).
    pub fn last_step(&self) -> Option<u64> {
        self.last_step
    }

    /// Records that `step` was answered (or given up on) at `done_ns`.
    pub fn answered(&mut self, step: u64, done_ns: u64) {
        self.last_step = Some(step);
        self.served(done_ns);
    }

    /// Restarts the silence clock at `done_ns` without answering (a state that got no answer).
    pub fn served(&mut self, done_ns: u64) {
        self.last_state_ns = done_ns;
        self.next_check_ns = done_ns + self.check_ns;
    }

    /// One round of waiting on `ports` of `node`.
    pub fn poll(&mut self, node: &Node<Ipc>, ports: &ControllerPorts) -> Result<Next, LinkError> {
        use iceoryx2::port::listener::ListenerWaitError;
        // Spin mode: the newest state is often a few microseconds away; watch for it first.
        let arrived = self.wait == WaitMode::Spin
            && self
                .spinner
                .spin(|| ports.state.has_samples().unwrap_or(true));
        if self.wait != WaitMode::BusyPoll && !arrived {
            // A zero timeout would block for good in iceoryx2: wait only while time is left.
            let left = self.next_check_ns.saturating_sub(clock::monotonic_ns());
            if left > 0 {
                match ports
                    .state_event
                    .timed_wait(|_| {}, std::time::Duration::from_nanos(left))
                {
                    Ok(_) => {}
                    Err(ListenerWaitError::InterruptSignal) => {
                        // Any signal interrupts the wait, SIGCONT after a SIGSTOP too; only a
                        // termination request (SIGINT, SIGTERM) stops.
                        if node.wait(std::time::Duration::ZERO).is_err() {
                            return Ok(Next::Stop);
                        }
                    }
                    Err(e) => return Err(LinkError::ipc("wait for the state event", e)),
                }
            }
        }
        let mut newest: Option<State> = None;
        loop {
            match ports.state.receive() {
                Ok(Some(sample)) => {
                    if newest.is_some() {
                        self.skipped_states += 1;
                    }
                    newest = Some(*sample);
                }
                Ok(None) => break,
                Err(e) => return Err(LinkError::ipc("receive a state", e)),
            }
        }
        if let Some(state) = newest {
            if self.last_step.is_some_and(|l| state.step < l) {
                // Older than a state already answered: not this run's plant (or a replay).
                self.stale_states += 1;
            } else if self.last_step == Some(state.step) {
                // The lockstep plant publishes a state again when its answer is slow (it
                // cannot tell a slow controller from a restarted one); the answer is on its
                // way, and a second one would only cost a step.
                self.repeated_states += 1;
            } else {
                return Ok(Next::State(state));
            }
        }
        let now = clock::monotonic_ns();
        if now < self.next_check_ns {
            if self.wait == WaitMode::BusyPoll {
                std::hint::spin_loop();
            }
            return Ok(Next::Idle);
        }
        self.next_check_ns = now + self.check_ns;
        if node.wait(std::time::Duration::ZERO).is_err() {
            return Ok(Next::Stop);
        }
        Ok(Next::Check {
            silent_ns: now.saturating_sub(self.last_state_ns),
        })
    }
}

/// Publishes `value` on `publisher` (one loan, one copy into shared memory, one send).
pub fn send<T: Copy + std::fmt::Debug + ZeroCopySend>(
    publisher: &Publisher<Ipc, T, ()>,
    value: T,
) -> Result<(), LinkError> {
    let sample = ipc_try!(publisher.loan_uninit(), "loan a sample");
    ipc_try!(sample.write_payload(value).send(), "send a sample");
    Ok(())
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

    #[test]
    fn a_domain_names_its_own_shared_memory_prefix_and_root() {
        let (prefix, root) = domain_paths("plant-1").unwrap();
        assert_eq!(prefix.as_bytes(), b"ttfs_plant-1_");
        assert_eq!(root.as_bytes(), b"/tmp/iceoryx2-plant-1/");
        assert_eq!(
            domain_paths("a/b").unwrap_err().to_string(),
            "\"a/b\" is not a domain name (use 1 to 32 of A-Z a-z 0-9 _ -)"
        );
        assert!(domain_paths("").is_err());
        assert!(domain_paths(&"x".repeat(33)).is_err());
    }
}
