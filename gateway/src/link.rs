//! The zenoh session of a gateway: a peer that listens on, or connects to, one endpoint given
//! on the command line; nothing is scouted. `tcp/HOST:PORT` is a plain link, `tls/HOST:PORT`
//! a TLS link with mutual authentication: both sides show a certificate of the run's CA
//! (`ttfs-gateway certs`), and a peer without one is refused during the handshake.
//!
//! The lease is short (1 s by default): a cut link closes the session within a lease, both
//! sides see the other's liveliness token go, and the connecting side opens the session again
//! as soon as the link is back (retrying every 250 ms, at most 1 s apart).
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use serde_json::json;
use zenoh::{Session, Wait};

use crate::auth::{LinkKey, Seal};
use crate::{zerr, GatewayError};

/// How a gateway reaches its peer.
#[derive(Debug, Clone, clap::Args)]
pub struct LinkArgs {
    /// Listen for the other host's gateway on ENDPOINT (`tcp/0.0.0.0:7447`, or
    /// `tls/0.0.0.0:7447` with --tls).
    #[arg(
        long,
        value_name = "ENDPOINT",
        conflicts_with = "connect",
        required_unless_present = "connect"
    )]
    pub listen: Option<String>,
    /// Connect to the other host's gateway at ENDPOINT (`tcp/10.0.0.1:7447`, or
    /// `tls/plant-host:7447` with --tls).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Option<String>,
    /// Folder with this side's ca.pem, cert.pem and key.pem (from `ttfs-gateway certs`): the
    /// link is mutual TLS, and the endpoint must be a tls/ one.
    #[arg(long, value_name = "DIR")]
    pub tls: Option<PathBuf>,
    /// Lease of the zenoh session [ms]: a link silent this long is closed and opened again.
    #[arg(long, value_name = "MS", default_value_t = 1000)]
    pub lease_ms: u64,
    /// The link's secret (64 hex digits, mode 0600; `ttfs-gateway link-key --out FILE` writes
    /// one), the same file on both hosts: every message carries a tag under a key of the run
    /// derived from it, and what lacks the tag is dropped. A tcp/ link needs it (or
    /// --insecure); a tls/ link may add it.
    #[arg(long, value_name = "FILE")]
    pub link_key: Option<PathBuf>,
    /// A plain tcp/ link without a key: any peer that reaches the endpoint can read the states
    /// and send commands. Only for a network no one else is on; link.json and the run's
    /// report say so.
    #[arg(long)]
    pub insecure: bool,
}

/// The link's secret of `args` (`--link-key`), checked against the endpoint: a tcp/ link takes
/// a key or, asked by name, `--insecure`; `None` for a link without one.
pub fn link_key(args: &LinkArgs) -> Result<Option<LinkKey>, GatewayError> {
    let (ep, _) = endpoint(args)?;
    let tls = ep.starts_with("tls/");
    match (&args.link_key, args.insecure) {
        (Some(_), true) => Err(GatewayError::Usage(
            "--link-key and --insecure: a link is keyed or it is not; drop one".into(),
        )),
        (Some(f), false) => LinkKey::read(f).map(Some),
        (None, true) if tls => Err(GatewayError::Usage(format!(
            "--insecure is for a plain tcp/ link, and endpoint {ep} is TLS: drop --insecure"
        ))),
        (None, true) => {
            eprintln!(
                "ttfs-gateway: {ep} is a plain TCP link without a key (--insecure): any peer \
                 that reaches it can read the states and send commands"
            );
            Ok(None)
        }
        (None, false) if tls => Ok(None),
        (None, false) => Err(GatewayError::Usage(format!(
            "endpoint {ep} is a plain TCP link: give --link-key FILE, the link's secret \
             (`ttfs-gateway link-key --out FILE` writes one; copy it to the other host), so \
             that only the two gateways can drive the link; or --insecure to let any peer \
             that reaches {ep} send commands"
        ))),
    }
}

/// The seal of run `prefix` (its prefix on the plant's host) under `key`.
pub fn seal(key: Option<&LinkKey>, prefix: &str) -> Seal {
    key.map_or(Seal::Untagged, |k| Seal::Keyed(k.for_run(prefix)))
}

/// How a link is protected, as link.json's `protection` and the run's report say it.
pub fn protection(tls: bool, keyed: bool) -> &'static str {
    match (tls, keyed) {
        (true, true) => "mutual TLS and the link key",
        (true, false) => "mutual TLS",
        (false, true) => "TCP, every message tagged under the link key",
        (false, false) => "plain TCP, unauthenticated (--insecure)",
    }
}

/// The endpoint and whether this side listens; refuses a protocol other than tcp and tls and
/// a tls endpoint without --tls (or --tls with a tcp endpoint).
fn endpoint(args: &LinkArgs) -> Result<(String, bool), GatewayError> {
    let (ep, listen) = match (&args.listen, &args.connect) {
        (Some(l), None) => (l.clone(), true),
        (None, Some(c)) => (c.clone(), false),
        _ => {
            return Err(GatewayError::Usage(
                "give one of --listen ENDPOINT or --connect ENDPOINT".into(),
            ))
        }
    };
    let tls = ep.starts_with("tls/");
    if !tls && !ep.starts_with("tcp/") {
        return Err(GatewayError::Usage(format!(
            "endpoint {ep:?} is not tcp/HOST:PORT or tls/HOST:PORT"
        )));
    }
    match (tls, &args.tls) {
        (true, None) => Err(GatewayError::Usage(format!(
            "endpoint {ep} is a TLS link: give --tls DIR with this side's ca.pem, cert.pem and \
             key.pem (`ttfs-gateway certs --out DIR --host NAME` writes them)"
        ))),
        (false, Some(_)) => Err(GatewayError::Usage(format!(
            "--tls is given but endpoint {ep} is a plain TCP link: use tls/{}",
            ep.trim_start_matches("tcp/")
        ))),
        _ => Ok((ep, listen)),
    }
}

fn set(c: &mut zenoh::Config, key: &str, value: serde_json::Value) -> Result<(), GatewayError> {
    c.insert_json5(key, &value.to_string())
        .map_err(|e| GatewayError::Zenoh {
            what: format!("set {key} = {value}"),
            detail: e.to_string(),
        })
}

/// The zenoh configuration of `args`.
pub fn config(args: &LinkArgs) -> Result<zenoh::Config, GatewayError> {
    let (ep, listen) = endpoint(args)?;
    if args.lease_ms < 100 {
        return Err(GatewayError::Usage(format!(
            "--lease-ms {} is too short: give at least 100",
            args.lease_ms
        )));
    }
    let mut c = zenoh::Config::default();
    set(&mut c, "mode", json!("peer"))?;
    set(&mut c, "scouting/multicast/enabled", json!(false))?;
    set(&mut c, "scouting/gossip/enabled", json!(false))?;
    set(
        &mut c,
        "listen/endpoints",
        json!(if listen { vec![ep.clone()] } else { vec![] }),
    )?;
    set(
        &mut c,
        "connect/endpoints",
        json!(if listen { vec![] } else { vec![ep.clone()] }),
    )?;
    set(&mut c, "connect/timeout_ms", json!(-1))?;
    set(&mut c, "connect/exit_on_failure", json!(false))?;
    set(
        &mut c,
        "connect/retry",
        json!({"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2.0}),
    )?;
    set(&mut c, "transport/link/tx/lease", json!(args.lease_ms))?;
    set(&mut c, "transport/link/tx/keep_alive", json!(4))?;
    // A message waits for the wire at most a lease, then the session closes (the default
    // would hold a blocked send for 5 s).
    set(
        &mut c,
        "transport/link/tx/queue/congestion_control/block/wait_before_close",
        json!(args.lease_ms * 1000),
    )?;
    set(
        &mut c,
        "transport/link/protocols",
        json!(if args.tls.is_some() { ["tls"] } else { ["tcp"] }),
    )?;
    if let Some(dir) = &args.tls {
        let [ca, cert, key] = crate::certs::tls_files(dir);
        for f in [&ca, &cert, &key] {
            if !f.is_file() {
                return Err(GatewayError::Usage(format!(
                    "--tls {}: {} is missing (`ttfs-gateway certs --out DIR --host NAME` writes \
                     ca.pem, cert.pem and key.pem for each side)",
                    dir.display(),
                    f.display()
                )));
            }
        }
        let s = |p: &PathBuf| json!(p.display().to_string());
        set(&mut c, "transport/link/tls/root_ca_certificate", s(&ca))?;
        set(&mut c, "transport/link/tls/enable_mtls", json!(true))?;
        set(
            &mut c,
            "transport/link/tls/verify_name_on_connect",
            json!(true),
        )?;
        if listen {
            set(&mut c, "transport/link/tls/listen_certificate", s(&cert))?;
            set(&mut c, "transport/link/tls/listen_private_key", s(&key))?;
        } else {
            set(&mut c, "transport/link/tls/connect_certificate", s(&cert))?;
            set(&mut c, "transport/link/tls/connect_private_key", s(&key))?;
        }
    }
    Ok(c)
}

/// Opens the session of `args` for the gateway of `side` (`plant` or `controller`, one of
/// [`crate::certs::SIDES`]): on a TLS link its folder must be that side's
/// ([`crate::certs::check_folder`]).
pub fn open(args: &LinkArgs, side: &str) -> Result<Session, GatewayError> {
    let c = config(args)?;
    if let Some(dir) = &args.tls {
        crate::certs::check_folder(dir, side)?;
    }
    zenoh::open(c).wait().map_err(zerr("open the session"))
}

/// A gateway's two ends of the run `prefix` on the link: the subscriber of what it takes off
/// (`take`: the states on the controller's side, the commands on the plant's) and the
/// publisher of what it puts on (`put`, each payload in its kind's encoding). Each message goes
/// out at once (express, real-time priority) and waits for the wire rather than being dropped.
pub fn ends(
    session: &Session,
    prefix: &str,
    take: crate::auth::Kind,
    put: crate::auth::Kind,
) -> Result<(crate::wire::Sub, zenoh::pubsub::Publisher<'static>), GatewayError> {
    use crate::wire::{encoding, key, topic};
    use zenoh::qos::{CongestionControl, Priority};
    let failed = |what: String| {
        move |e: zenoh::Error| GatewayError::Zenoh {
            what,
            detail: e.to_string(),
        }
    };
    let sub = session
        .declare_subscriber(key(prefix, topic(take)))
        .wait()
        .map_err(failed(format!("subscribe to the {}s", take.noun())))?;
    let publisher = session
        .declare_publisher(key(prefix, topic(put)))
        .encoding(encoding(put))
        .congestion_control(CongestionControl::Block)
        .priority(Priority::RealTime)
        .express(true)
        .wait()
        .map_err(failed(format!("declare the {} publisher", put.noun())))?;
    Ok((sub, publisher))
}

/// TLS handshakes the listening side refused (a peer without a certificate of the run's CA):
/// zenoh reports each as a warning of its TLS link, which [`LogCounter`] counts here.
pub static REFUSED_HANDSHAKES: AtomicU64 = AtomicU64::new(0);

/// A minimal `tracing` subscriber: prints zenoh's warnings and errors to stderr (one line each)
/// and counts the refused TLS handshakes ([`REFUSED_HANDSHAKES`]).
pub struct LogCounter {
    next_id: AtomicU64,
}

impl LogCounter {
    /// Installs it for the process (once; later calls do nothing).
    pub fn install() {
        let _ = tracing::subscriber::set_global_default(LogCounter {
            next_id: AtomicU64::new(1),
        });
    }
}

struct Message(String);

impl tracing::field::Visit for Message {
    fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn std::fmt::Debug) {
        use std::fmt::Write as _;
        if field.name() == "message" {
            let _ = write!(self.0, "{value:?}");
        } else {
            let _ = write!(self.0, " {}={value:?}", field.name());
        }
    }
}

/// True for the warning zenoh's TLS listener logs when a handshake fails: the peer's
/// certificate refused here ("invalid peer certificate: UnknownIssuer", "peer sent no
/// certificates"), or ours refused by the peer (its fatal alert).
pub fn is_refused_handshake(target: &str, message: &str) -> bool {
    target.starts_with("zenoh_link_tls")
        && ["alert", "ertificate", "andshake"]
            .iter()
            .any(|w| message.contains(w))
}

impl tracing::Subscriber for LogCounter {
    fn enabled(&self, m: &tracing::Metadata<'_>) -> bool {
        *m.level() <= tracing::Level::WARN
    }
    fn new_span(&self, _: &tracing::span::Attributes<'_>) -> tracing::span::Id {
        tracing::span::Id::from_u64(self.next_id.fetch_add(1, Ordering::Relaxed))
    }
    fn record(&self, _: &tracing::span::Id, _: &tracing::span::Record<'_>) {}
    fn record_follows_from(&self, _: &tracing::span::Id, _: &tracing::span::Id) {}
    fn event(&self, e: &tracing::Event<'_>) {
        let mut m = Message(String::new());
        e.record(&mut m);
        let target = e.metadata().target();
        if *e.metadata().level() == tracing::Level::WARN && is_refused_handshake(target, &m.0) {
            REFUSED_HANDSHAKES.fetch_add(1, Ordering::Relaxed);
            eprintln!("ttfs-gateway: refused a peer: {}", m.0);
        } else {
            eprintln!(
                "ttfs-gateway: zenoh {} {target}: {}",
                e.metadata().level(),
                m.0
            );
        }
    }
    fn enter(&self, _: &tracing::span::Id) {}
    fn exit(&self, _: &tracing::span::Id) {}
}

/// A counter shared between a gateway's threads.
pub type Counter = Arc<AtomicU64>;

/// Adds one to `c`.
pub fn bump(c: &Counter) {
    c.fetch_add(1, Ordering::Relaxed);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(listen: Option<&str>, connect: Option<&str>, tls: Option<&str>) -> LinkArgs {
        LinkArgs {
            listen: listen.map(Into::into),
            connect: connect.map(Into::into),
            tls: tls.map(Into::into),
            lease_ms: 1000,
            link_key: None,
            insecure: false,
        }
    }

    #[test]
    fn a_plain_link_takes_a_key_or_insecure_by_name() {
        let plain = args(Some("tcp/0.0.0.0:7447"), None, None);
        let e = link_key(&plain).unwrap_err().to_string();
        assert!(
            e.contains("give --link-key FILE") && e.contains("--insecure"),
            "{e}"
        );
        let insecure = LinkArgs {
            insecure: true,
            ..plain.clone()
        };
        assert_eq!(link_key(&insecure).unwrap(), None);
        let both = LinkArgs {
            link_key: Some("/nonexistent".into()),
            ..insecure.clone()
        };
        assert!(link_key(&both)
            .unwrap_err()
            .to_string()
            .contains("drop one"));
        let missing = LinkArgs {
            insecure: false,
            ..both
        };
        let e = link_key(&missing).unwrap_err().to_string();
        assert!(e.contains("--link-key /nonexistent"), "{e}");
        let tls = args(Some("tls/0.0.0.0:7447"), None, Some("/x"));
        assert_eq!(link_key(&tls).unwrap(), None);
        let e = link_key(&LinkArgs {
            insecure: true,
            ..tls
        })
        .unwrap_err()
        .to_string();
        assert!(e.contains("drop --insecure"), "{e}");
    }

    #[test]
    fn a_failed_tls_accept_counts_as_a_refused_peer() {
        let t = "zenoh_link_tls::unicast";
        for m in [
            "received fatal alert: DecryptError. Hint: increase the system open file limit.",
            "invalid peer certificate: UnknownIssuer. Hint: increase the system open file limit.",
            "peer sent no certificates",
        ] {
            assert!(is_refused_handshake(t, m), "{m}");
        }
        assert!(!is_refused_handshake("zenoh::net::routing", "certificate"));
        assert!(!is_refused_handshake(
            t,
            "Can not accept TLS connections: address in use"
        ));
    }

    #[test]
    fn endpoints_and_tls_must_agree() {
        assert!(config(&args(Some("tcp/0.0.0.0:7447"), None, None)).is_ok());
        let e = config(&args(None, Some("tls/10.0.0.1:7447"), None)).unwrap_err();
        assert!(e.to_string().contains("give --tls DIR"), "{e}");
        let e = config(&args(None, Some("tcp/10.0.0.1:7447"), Some("/x"))).unwrap_err();
        assert!(e.to_string().contains("use tls/10.0.0.1:7447"), "{e}");
        let e = config(&args(None, Some("udp/10.0.0.1:7447"), None)).unwrap_err();
        assert!(e.to_string().contains("not tcp/HOST:PORT"), "{e}");
        let e = config(&args(None, Some("tls/10.0.0.1:7447"), Some("/nonexistent"))).unwrap_err();
        assert!(e.to_string().contains("ca.pem is missing"), "{e}");
    }
}
