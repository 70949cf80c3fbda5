//! The four services of a run: `<prefix>/state` and `<prefix>/command`, each a
//! publish-subscribe and an event service, opened or created with the settings both sides ask
//! for, and the one publisher each side may hold on them.
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;

use super::{Ipc, LinkError};
use crate::{Command, State};

/// Samples a subscriber keeps before the oldest is overwritten (counted as a gap by the reader).
pub const BUFFER: usize = 8;

pub(super) fn service_name(prefix: &str, topic: &str) -> Result<ServiceName, LinkError> {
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
pub(super) fn exclusive_publisher<T: std::fmt::Debug + ZeroCopySend>(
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
pub(super) struct Services {
    pub(super) state_name: ServiceName,
    pub(super) command_name: ServiceName,
    pub(super) state: PubSubFactory<State>,
    pub(super) state_ev: iceoryx2::service::port_factory::event::PortFactory<Ipc>,
    pub(super) command: PubSubFactory<Command>,
    pub(super) command_ev: iceoryx2::service::port_factory::event::PortFactory<Ipc>,
}

pub(super) fn open_services(node: &Node<Ipc>, prefix: &str) -> Result<Services, LinkError> {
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
