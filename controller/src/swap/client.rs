//! The sender's side of a swap: `controller push-policy`, `sil run --swap`, `trainer --push`.
use std::time::{Duration, Instant};

use iceoryx2::service::port_factory::PortFactory as _;
use msgs::ipc;
use msgs::ipc::swap::{PolicyAck, MAX_POLICY_REQUEST_LEN};

use super::SwapError;

/// Sends `file` to the controller of run `prefix` and waits up to `timeout` for its answer.
/// `Ok` carries the acknowledgement, accepted or rejected.
pub fn push_policy(prefix: &str, file: &[u8], timeout: Duration) -> Result<PolicyAck, SwapError> {
    if file.len() > MAX_POLICY_REQUEST_LEN {
        return Err(SwapError::Setup(format!(
            "the policy file is {} bytes, over the {}-byte limit of a swap; is it a policy?",
            file.len(),
            MAX_POLICY_REQUEST_LEN
        )));
    }
    let who = format!("push-policy-{}-{}", std::process::id(), ipc::unique());
    let node = ipc::aux_node(prefix, &who)?;
    let start = std::time::Instant::now();
    // A flood of senders can fill the service's node table for a moment: wait for a place.
    let service = loop {
        match ipc::swap::policy_service(&node, prefix) {
            Err(ipc::LinkError::ServiceFull { .. }) if start.elapsed() < timeout => {
                std::thread::sleep(Duration::from_millis(5));
            }
            r => break r?,
        }
    };
    if service.dynamic_config().number_of_servers() == 0 {
        return Err(SwapError::NoController {
            prefix: prefix.to_string(),
        });
    }
    // The service takes a bounded number of senders at once; a sender that finds them all
    // taken waits for a free one (within its timeout) instead of failing.
    let client = loop {
        use iceoryx2::service::port_factory::client::ClientCreateError;
        match service
            .client_builder()
            .initial_max_slice_len(file.len().max(1))
            .create()
        {
            Ok(c) => break c,
            Err(ClientCreateError::ExceedsMaxSupportedClients) if start.elapsed() < timeout => {
                std::thread::sleep(Duration::from_millis(5));
            }
            Err(e) => {
                return Err(SwapError::Link(ipc::LinkError::ipc(
                    "create the policy client",
                    e,
                )))
            }
        }
    };
    let request = client
        .loan_slice_uninit(file.len())
        .map_err(|e| SwapError::Link(ipc::LinkError::ipc("loan a request", e)))?;
    let pending = request
        .write_from_slice(file)
        .send()
        .map_err(|e| SwapError::Link(ipc::LinkError::ipc("send the policy", e)))?;
    let start = Instant::now();
    loop {
        match pending.receive() {
            Ok(Some(r)) => return Ok(*r.payload()),
            Ok(None) => {}
            Err(e) => {
                return Err(SwapError::Link(ipc::LinkError::ipc(
                    "receive the acknowledgement",
                    e,
                )))
            }
        }
        if start.elapsed() >= timeout {
            return Err(SwapError::Timeout {
                seconds: timeout.as_secs_f64(),
            });
        }
        if !pending.is_connected() && pending.number_of_server_connections() == 0 {
            return Err(SwapError::NoController {
                prefix: prefix.to_string(),
            });
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}
