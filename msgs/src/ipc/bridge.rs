//! A gateway's ports: the ports of one side of a run, split by direction, so that one thread
//! moves what the local process sends onto the wire and another what the wire brings into the
//! local services, each with a node of its own (iceoryx2 ports stay on the thread that made
//! them).
//!
//! On the plant's host a gateway stands where the controller stands ([`state_tap`] reads the
//! plant's states, [`command_feed`] publishes the commands that came over the wire); on the
//! controller's host it stands where the plant stands ([`state_feed`], [`command_tap`]). The
//! services are opened with the settings of [`super::plant_ports`] and
//! [`super::controller_ports`], so the plant and the controller cannot tell the gateway from
//! their usual peer.
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use super::services::{exclusive_publisher, open_services, Services, BUFFER};
use super::{node_name, Ipc, LinkError, Role};
use crate::{Command, State};

/// The node of `role` in the run `prefix` (the name [`super::peer_state`] looks for), leaving
/// signals to its process: a gateway stops its threads itself.
pub fn node_as(prefix: &str, role: Role) -> Result<Node<Ipc>, LinkError> {
    super::check_prefix(prefix)?;
    let name = node_name(prefix, role);
    let nn: NodeName = ipc_try!(name.as_str().try_into(), format!("name a node {name:?}"));
    let node = ipc_try!(
        NodeBuilder::new()
            .name(&nn)
            .config(&super::config())
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>(),
        format!("create the node {name:?}")
    );
    let _ = node.try_cleanup_dead_nodes();
    Ok(node)
}

/// The plant's states as the controller receives them (the plant's host).
pub struct StateTap {
    pub state: Subscriber<Ipc, State, ()>,
    pub state_event: Listener<Ipc>,
}

/// The commands as the controller publishes them (the plant's host). Creating it tells the
/// plant that a controller is connected.
pub struct CommandFeed {
    pub command: Publisher<Ipc, Command, ()>,
    pub command_event: Notifier<Ipc>,
}

/// The states as the plant publishes them (the controller's host).
pub struct StateFeed {
    pub state: Publisher<Ipc, State, ()>,
    pub state_event: Notifier<Ipc>,
}

/// The controller's commands as the plant receives them (the controller's host).
pub struct CommandTap {
    pub command: Subscriber<Ipc, Command, ()>,
    pub command_event: Listener<Ipc>,
    pub(super) command_events: iceoryx2::service::port_factory::event::PortFactory<Ipc>,
}

impl CommandTap {
    /// True while a controller has all its ports (as [`super::PlantPorts::controller_connected`]).
    pub fn controller_connected(&self) -> bool {
        self.command_events.dynamic_config().number_of_notifiers() > 0
    }
}

pub fn state_tap(node: &Node<Ipc>, prefix: &str) -> Result<StateTap, LinkError> {
    StateTap::on(&open_services(node, prefix)?)
}

pub fn command_feed(node: &Node<Ipc>, prefix: &str) -> Result<CommandFeed, LinkError> {
    CommandFeed::on(&open_services(node, prefix)?)
}

pub fn state_feed(node: &Node<Ipc>, prefix: &str) -> Result<StateFeed, LinkError> {
    StateFeed::on(&open_services(node, prefix)?)
}

pub fn command_tap(node: &Node<Ipc>, prefix: &str) -> Result<CommandTap, LinkError> {
    CommandTap::on(open_services(node, prefix)?)
}

// The halves of the ports on opened services, in the order the plant's and the controller's
// ports are made ([`super::plant_ports`], [`super::controller_ports`] are two of them each).

impl StateTap {
    pub(super) fn on(s: &Services) -> Result<StateTap, LinkError> {
        Ok(StateTap {
            state: ipc_try!(
                s.state.subscriber_builder().buffer_size(BUFFER).create(),
                "create the state subscriber"
            ),
            state_event: ipc_try!(
                s.state_ev.listener_builder().create(),
                "create the state listener"
            ),
        })
    }
}

impl CommandFeed {
    pub(super) fn on(s: &Services) -> Result<CommandFeed, LinkError> {
        Ok(CommandFeed {
            command: exclusive_publisher(
                &s.command,
                &s.command_name,
                "create the command publisher",
            )?,
            command_event: ipc_try!(
                s.command_ev.notifier_builder().create(),
                "create the command notifier"
            ),
        })
    }
}

impl StateFeed {
    pub(super) fn on(s: &Services) -> Result<StateFeed, LinkError> {
        Ok(StateFeed {
            state: exclusive_publisher(&s.state, &s.state_name, "create the state publisher")?,
            state_event: ipc_try!(
                s.state_ev.notifier_builder().create(),
                "create the state notifier"
            ),
        })
    }
}

impl CommandTap {
    pub(super) fn on(s: Services) -> Result<CommandTap, LinkError> {
        Ok(CommandTap {
            command: ipc_try!(
                s.command.subscriber_builder().buffer_size(BUFFER).create(),
                "create the command subscriber"
            ),
            command_event: ipc_try!(
                s.command_ev.listener_builder().create(),
                "create the command listener"
            ),
            command_events: s.command_ev,
        })
    }
}

/// Notifies `notifier` (the wake-up that follows every send).
pub fn notify(notifier: &Notifier<Ipc>) -> Result<(), LinkError> {
    notifier
        .notify()
        .map(|_| ())
        .map_err(|e| LinkError::ipc("notify an event", e))
}
