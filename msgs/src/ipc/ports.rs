//! The ports of a run's two sides on its four services (`services.rs`), and [`send`].
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use super::services::open_services;
use super::{bridge, Ipc, LinkError};
use crate::{Command, State};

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

/// Publishes `value` on `publisher` (one loan, one copy into shared memory, one send).
pub fn send<T: Copy + std::fmt::Debug + ZeroCopySend>(
    publisher: &Publisher<Ipc, T, ()>,
    value: T,
) -> Result<(), LinkError> {
    let sample = ipc_try!(publisher.loan_uninit(), "loan a sample");
    ipc_try!(sample.write_payload(value).send(), "send a sample");
    Ok(())
}
