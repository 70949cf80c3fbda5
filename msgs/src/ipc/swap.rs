//! The policy swap protocol of a run: a sender (`controller push-policy`, `sil run --swap`,
//! `trainer --push`) sends a policy file as a `[u8]` request on `<prefix>/policy`, and the
//! controller's loader answers with a [`PolicyAck`] (accepted from a step, or rejected with the
//! reason). The file itself is [`crate::policy`]'s format.
use iceoryx2::prelude::*;
use iceoryx2::service::builder::request_response::{
    RequestResponseOpenError, RequestResponseOpenOrCreateError,
};

use super::{Ipc, LinkError};
use crate::policy::{self, Role};

/// The service name of the policy swap of run `prefix`.
pub fn policy_service_name(prefix: &str) -> String {
    format!("{prefix}/policy")
}

/// Largest request a sender may make: a policy file of the largest capacity, with room.
pub const MAX_POLICY_REQUEST_LEN: usize = 4 * policy::Role::Satellite.param_capacity() + 16 * 1024;

/// The request-response service of a policy swap: a policy file in, a [`PolicyAck`] out.
pub type PolicyService =
    iceoryx2::service::port_factory::request_response::PortFactory<Ipc, [u8], (), PolicyAck, ()>;

/// Opens (or creates) `<prefix>/policy` with the settings both sides use.
pub fn policy_service(node: &Node<Ipc>, prefix: &str) -> Result<PolicyService, LinkError> {
    let name = policy_service_name(prefix);
    let sn: ServiceName = ipc_try!(
        name.as_str().try_into(),
        format!("name the service {name:?}")
    );
    let opened = node
        .service_builder(&sn)
        .request_response::<[u8], PolicyAck>()
        // Senders beyond these wait for a free place (`controller::swap::client::push_policy`).
        .max_nodes(POLICY_SERVICE_MAX_NODES)
        .max_clients(32)
        .max_servers(1)
        .max_active_requests_per_client(1)
        .max_response_buffer_size(1)
        .open_or_create();
    match opened {
        Ok(service) => Ok(service),
        Err(RequestResponseOpenOrCreateError::RequestResponseOpenError(
            RequestResponseOpenError::ExceedsMaxNumberOfNodes,
        )) => Err(LinkError::ServiceFull {
            service: name,
            max: POLICY_SERVICE_MAX_NODES,
        }),
        Err(e) => Err(LinkError::ipc(format!("open the service {name:?}"), e)),
    }
}

/// Processes the policy service admits at once (the controller and the senders).
pub const POLICY_SERVICE_MAX_NODES: usize = 64;

/// Longest reason a [`PolicyAck`] carries [bytes of UTF-8].
pub const ACK_REASON_LEN: usize = 240;

/// [`PolicyAck::outcome`]: the policy is active from `at_step` on.
pub const ACK_ACCEPTED: u32 = 1;
/// [`PolicyAck::outcome`]: the policy was refused; the old one keeps running.
pub const ACK_REJECTED: u32 = 2;

/// The controller's answer to a pushed policy file (`<prefix>/policy` request-response).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("ttfs::PolicyAck")]
#[repr(C)]
pub struct PolicyAck {
    /// Accepted: the first step computed with the new policy. Rejected: the next step the
    /// controller computes (with the old policy).
    pub at_step: u64,
    /// The pushed file's CRC-32 (its policy hash); 0 if the file was too broken to tell.
    pub hash: u32,
    /// [`ACK_ACCEPTED`] or [`ACK_REJECTED`].
    pub outcome: u32,
    /// [`Role::code`] of the slot, 0 when unknown.
    pub role: u32,
    /// Bytes of `reason` in use.
    pub reason_len: u32,
    /// Why it was rejected (UTF-8, truncated to [`ACK_REASON_LEN`] bytes); empty when accepted.
    pub reason: [u8; ACK_REASON_LEN],
}

const _: () = assert!(core::mem::size_of::<PolicyAck>() == 8 + 4 * 4 + ACK_REASON_LEN);

impl PolicyAck {
    /// An acceptance of `role` policy `hash`, active from `at_step`.
    pub fn accepted(at_step: u64, role: Role, hash: u32) -> PolicyAck {
        PolicyAck {
            at_step,
            hash,
            outcome: ACK_ACCEPTED,
            role: role.code() as u32,
            reason_len: 0,
            reason: [0; ACK_REASON_LEN],
        }
    }

    /// A rejection with `reason` (cut at a character boundary to fit).
    pub fn rejected(at_step: u64, role: Option<Role>, hash: u32, reason: &str) -> PolicyAck {
        let mut n = reason.len().min(ACK_REASON_LEN);
        while !reason.is_char_boundary(n) {
            n -= 1;
        }
        let mut r = [0u8; ACK_REASON_LEN];
        r[..n].copy_from_slice(&reason.as_bytes()[..n]);
        PolicyAck {
            at_step,
            hash,
            outcome: ACK_REJECTED,
            role: role.map_or(0, |r| r.code() as u32),
            reason_len: n as u32,
            reason: r,
        }
    }

    /// True when the policy was accepted.
    pub fn is_accepted(&self) -> bool {
        self.outcome == ACK_ACCEPTED
    }

    /// The reason text (empty when accepted).
    pub fn reason(&self) -> &str {
        let n = (self.reason_len as usize).min(ACK_REASON_LEN);
        core::str::from_utf8(&self.reason[..n]).unwrap_or("(reason is not UTF-8)")
    }

    /// The slot's role, if known.
    pub fn role(&self) -> Option<Role> {
        u8::try_from(self.role).ok().and_then(Role::from_code)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_ack_carries_its_reason_cut_to_fit() {
        let a = PolicyAck::accepted(12, Role::Tether, 7);
        assert!(a.is_accepted());
        assert_eq!(
            (a.at_step, a.role(), a.reason()),
            (12, Some(Role::Tether), "")
        );
        let long = "é".repeat(200);
        let r = PolicyAck::rejected(3, None, 0, &long);
        assert!(!r.is_accepted());
        assert_eq!(r.role(), None);
        assert_eq!(r.reason(), "é".repeat(ACK_REASON_LEN / 2));
    }

    #[test]
    fn a_policy_service_with_every_place_taken_says_it_is_full() {
        let prefix = format!("ttfs-full-{}", std::process::id());
        let mut held = Vec::new();
        for k in 0..POLICY_SERVICE_MAX_NODES {
            let node = crate::ipc::aux_node(&prefix, &format!("n{k}")).unwrap();
            let service = policy_service(&node, &prefix).unwrap();
            held.push((service, node));
        }
        let node = crate::ipc::aux_node(&prefix, "one-more").unwrap();
        let Err(e) = policy_service(&node, &prefix) else {
            panic!("a place was left");
        };
        assert_eq!(
            e,
            LinkError::ServiceFull {
                service: format!("{prefix}/policy"),
                max: POLICY_SERVICE_MAX_NODES,
            }
        );
        // A place that is given up is taken again.
        held.pop();
        assert!(policy_service(&node, &prefix).is_ok());
    }
}
