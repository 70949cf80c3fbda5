//! Policy pushes across the link. On the plant's host, where `sil run --swap`, `controller
//! push-policy` and `trainer --push` send a policy file to `<prefix>/policy`, the plant's
//! gateway serves that service in the controller's place and forwards each file as a zenoh
//! query; on the controller's host the controller's gateway pushes it to the local controller
//! (`controller::swap::client::push_policy`), which validates it as it validates every push,
//! and its acknowledgement travels back as the query's reply. Both carry the run's tag
//! ([`crate::auth`]) and a push its number: the controller's gateway pushes nothing without
//! them, nor a push it took before, and the plant's takes only the reply to its push.
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use msgs::ipc::{self, swap::PolicyAck};
use msgs::policy::Role;
use zenoh::Wait;

use crate::auth::{Kind, Seal};
use crate::wire::{self, Inbox, PolicyPush, PolicyReply};
use crate::{zerr, GatewayError, StopFlag};

/// How long a push waits for the controller's host across the link.
pub const PUSH_TIMEOUT: Duration = Duration::from_secs(10);

/// The plant side's server of `<prefix>/policy`, forwarding to the link.
pub struct PlantPolicyBridge {
    thread: Option<JoinHandle<()>>,
    done: StopFlag,
    pushes: Arc<AtomicU64>,
    failures: Arc<AtomicU64>,
}

impl PlantPolicyBridge {
    /// Serves `<prefix>/policy` on this host until [`PlantPolicyBridge::stop`].
    pub fn start(
        session: &zenoh::Session,
        prefix: &str,
        stop: &StopFlag,
        seal: &Seal,
        sender: u64,
    ) -> Result<PlantPolicyBridge, GatewayError> {
        let node = ipc::aux_node(prefix, &format!("gateway-policy-{}", std::process::id()))?;
        let service = ipc::swap::policy_service(&node, prefix)?;
        let server = service.server_builder().create().map_err(|e| {
            GatewayError::Ipc(ipc::LinkError::Ipc {
                what: "create the policy server".into(),
                detail: format!("{e:?}"),
            })
        })?;
        drop((server, service, node));
        let done = StopFlag::new();
        let (pushes, failures) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
        let thread = {
            let (session, prefix, stop, done, seal) = (
                session.clone(),
                prefix.to_string(),
                stop.clone(),
                done.clone(),
                seal.clone(),
            );
            let (pushes, failures) = (pushes.clone(), failures.clone());
            std::thread::Builder::new()
                .name("policy".into())
                .spawn(move || {
                    let pusher = Pusher {
                        session: &session,
                        prefix: &prefix,
                        seal: &seal,
                        sender,
                    };
                    if let Err(e) = serve(&pusher, &stop, &done, &pushes, &failures) {
                        eprintln!("ttfs-gateway: policy pushes stop crossing the link: {e}");
                    }
                })
                .expect("a thread can be started")
        };
        Ok(PlantPolicyBridge {
            thread: Some(thread),
            done,
            pushes,
            failures,
        })
    }

    /// Stops serving; returns (pushes forwarded, pushes that got no answer across the link).
    pub fn stop(mut self) -> (u64, u64) {
        self.done.raise();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        (
            self.pushes.load(Ordering::Relaxed),
            self.failures.load(Ordering::Relaxed),
        )
    }
}

fn ipc_err(what: &str, e: impl std::fmt::Debug) -> GatewayError {
    GatewayError::Ipc(ipc::LinkError::Ipc {
        what: what.into(),
        detail: format!("{e:?}"),
    })
}

/// What the plant side pushes across the link with.
struct Pusher<'a> {
    session: &'a zenoh::Session,
    prefix: &'a str,
    seal: &'a Seal,
    sender: u64,
}

fn serve(
    pusher: &Pusher<'_>,
    stop: &StopFlag,
    done: &StopFlag,
    pushes: &AtomicU64,
    failures: &AtomicU64,
) -> Result<(), GatewayError> {
    let prefix = pusher.prefix;
    // Made in this thread: iceoryx2 ports stay on the thread that made them.
    let node = ipc::aux_node(prefix, &format!("gateway-policy-{}", std::process::id()))?;
    let service = ipc::swap::policy_service(&node, prefix)?;
    let server = service
        .server_builder()
        .create()
        .map_err(|e| ipc_err("create the policy server", e))?;
    let mut seq = 0u64;
    while !stop.raised() && !done.raised() {
        let request = match server.receive() {
            Ok(Some(r)) => r,
            Ok(None) => {
                std::thread::sleep(Duration::from_millis(5));
                continue;
            }
            Err(e) => return Err(ipc_err("receive a policy request", e)),
        };
        let bytes: Vec<u8> = request.payload().to_vec();
        pushes.fetch_add(1, Ordering::Relaxed);
        let reply = forward(pusher, seq, bytes);
        seq += 1;
        let ack = match reply {
            Ok(r) => {
                let role = u8::try_from(r.role).ok().and_then(Role::from_code);
                if r.outcome == ipc::swap::ACK_ACCEPTED {
                    PolicyAck::accepted(r.at_step, role.unwrap_or(Role::Tether), r.hash)
                } else {
                    PolicyAck::rejected(r.at_step, role, r.hash, &r.reason)
                }
            }
            Err(why) => {
                failures.fetch_add(1, Ordering::Relaxed);
                eprintln!("ttfs-gateway: a policy push got no answer across the link: {why}");
                PolicyAck::rejected(0, None, 0, &why.to_string())
            }
        };
        let _ = request.send_copy(ack);
    }
    Ok(())
}

/// Why a policy push forwarded across the link got no usable reply; whether the controller
/// took the policy is then not known on the plant's host.
#[derive(Debug)]
enum PushError {
    /// The query could not be sent.
    Send(String),
    /// No reply within the timeout [s].
    NoAnswer(u64),
    /// The reply does not carry the run's tag.
    Untagged,
    /// The reply answers another push.
    OtherPush { answered: u64, sent: u64 },
    /// The reply is not a policy reply.
    NotAReply,
    /// The controller's host answered with an error.
    Remote(String),
}

impl std::fmt::Display for PushError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PushError::Send(e) => write!(f, "the query could not be sent: {e}"),
            PushError::NoAnswer(s) => write!(
                f,
                "no answer from the controller's host within {s} s across the link (is its \
                 gateway connected?); whether it took the policy is not known here"
            ),
            PushError::Untagged => f.write_str(
                "the answer across the link does not carry the run's tag (not the controller's \
                 gateway); whether the controller took the policy is not known here",
            ),
            PushError::OtherPush { answered, sent } => write!(
                f,
                "the controller's host answered push {answered} instead of push {sent}"
            ),
            PushError::NotAReply => {
                f.write_str("the controller's host answered with no policy reply")
            }
            PushError::Remote(e) => {
                write!(f, "the controller's host answered with an error: {e}")
            }
        }
    }
}

/// Sends the policy file `file` to the controller's host as push `seq` and waits for its reply.
fn forward(p: &Pusher<'_>, seq: u64, file: Vec<u8>) -> Result<PolicyReply, PushError> {
    let push = PolicyPush {
        prefix: p.prefix.to_string(),
        sender: p.sender,
        seq,
        file,
    };
    let replies = p
        .session
        .get(wire::key(p.prefix, wire::POLICY))
        .payload(p.seal.seal(Kind::PolicyPush, wire::encode(&push)))
        .encoding(wire::encoding(Kind::PolicyPush))
        .timeout(PUSH_TIMEOUT)
        .wait()
        .map_err(|e| PushError::Send(e.to_string()))?;
    match replies.recv_timeout(PUSH_TIMEOUT + Duration::from_secs(1)) {
        Ok(Some(reply)) => match reply.result() {
            Ok(sample) => {
                let bytes = sample.payload().to_bytes();
                let body = p
                    .seal
                    .open(Kind::PolicyReply, &bytes)
                    .ok_or(PushError::Untagged)?;
                match wire::decode::<PolicyReply>(body) {
                    Some(r) if r.push_seq == seq => Ok(r),
                    Some(r) => Err(PushError::OtherPush {
                        answered: r.push_seq,
                        sent: seq,
                    }),
                    None => Err(PushError::NotAReply),
                }
            }
            Err(e) => Err(PushError::Remote(
                String::from_utf8_lossy(&e.payload().to_bytes()).into_owned(),
            )),
        },
        _ => Err(PushError::NoAnswer(PUSH_TIMEOUT.as_secs())),
    }
}

/// The controller side's queryable: each policy file is pushed to the local controller.
pub fn serve_controller_side(
    session: &zenoh::Session,
    run: &str,
    local: &str,
    seal: &Seal,
    stop: &StopFlag,
    done: &StopFlag,
) -> Result<JoinHandle<()>, GatewayError> {
    let queryable = session
        .declare_queryable(wire::key(run, wire::POLICY))
        .wait()
        .map_err(zerr("declare the policy queryable"))?;
    let (run, local, stop, done) = (
        run.to_string(),
        local.to_string(),
        stop.clone(),
        done.clone(),
    );
    let mut inbox = Inbox::new(seal.clone(), Kind::PolicyPush);
    let seal = seal.clone();
    Ok(std::thread::Builder::new()
        .name("policy".into())
        .spawn(move || {
            while !stop.raised() && !done.raised() {
                let Ok(Some(query)) = queryable.recv_timeout(Duration::from_millis(100)) else {
                    continue;
                };
                let bytes = query
                    .payload()
                    .map(|p| p.to_bytes().into_owned())
                    .unwrap_or_default();
                let Some(push) = inbox.take::<PolicyPush>(&bytes, &run) else {
                    eprintln!(
                        "ttfs-gateway: refused a policy push across the link: without the \
                         run's tag, of another run, or a push taken before ({} so far)",
                        inbox.unauthenticated + inbox.foreign + inbox.seq.out_of_order
                    );
                    continue;
                };
                let reply =
                    match controller::swap::client::push_policy(&local, &push.file, PUSH_TIMEOUT) {
                        Ok(ack) => PolicyReply {
                            push_seq: push.seq,
                            at_step: ack.at_step,
                            hash: ack.hash,
                            outcome: ack.outcome,
                            role: ack.role,
                            reason: ack.reason().to_string(),
                        },
                        Err(e) => PolicyReply {
                            push_seq: push.seq,
                            at_step: 0,
                            hash: 0,
                            outcome: ipc::swap::ACK_REJECTED,
                            role: 0,
                            reason: format!("on the controller's host: {e}"),
                        },
                    };
                if let Err(e) = query
                    .reply(
                        query.key_expr().clone(),
                        seal.seal(Kind::PolicyReply, wire::encode(&reply)),
                    )
                    .encoding(wire::encoding(Kind::PolicyReply))
                    .wait()
                {
                    eprintln!("ttfs-gateway: answering a policy push: {e}");
                }
            }
        })
        .expect("a thread can be started"))
}
